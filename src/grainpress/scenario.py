"""Scenario files: TOML in, validated pydantic objects out.

A scenario is one TOML document (or the equivalent nested dict from Python) with a
top-level ``kind`` naming the engine, a ``[run]`` table shared by every engine, and the
engine's own tables::

    kind = "dem"
    [run]
    name = "deposition"
    seed = 1
    [run.output]
    record_every = 100

Every engine defines its scenario as a subclass of :class:`Model` (unknown keys are
errors, ranges are declared on the fields with the unit in the description) and
registers it in :data:`KINDS`.  :func:`load_scenario` and :func:`scenario_from_dict`
are the only ways in, from the command line and from Python alike; both raise
:class:`~grainpress.errors.ScenarioError` with one line per problem, naming the field
path and what is allowed.

A scenario model builds its engine with ``scenario.build()`` (see
:mod:`grainpress.engine`).  Physically impossible set-ups that single-field checks
cannot see (particles larger than the box, unreachable porosity, a time step above the
critical one) are refused in the model's validators or in ``build()`` with a
ScenarioError, before anything runs.
"""

from __future__ import annotations

import importlib
import json
import math
import numbers
import re
import tomllib
import types
import typing
from pathlib import Path
from typing import Annotated, Any, Literal, Union

import annotated_types
import numpy as np
from pydantic import AfterValidator, BaseModel, ConfigDict, Field, GetCoreSchemaHandler, ValidationError, ValidationInfo, model_validator
from pydantic_core import PydanticCustomError, core_schema

from .errors import ScenarioError
from .paths import control_character, name_problem, written_path_problem

#: kind name -> "module:ClassName" of its scenario model.  Engines add themselves here.
KINDS: dict[str, str] = {}
KINDS["layer"] = "grainpress.layer.scenario:LayerScenario"
KINDS["dem"] = "grainpress.dem.scenario:DemScenario"
KINDS["fem"] = "grainpress.fem.scenario:FemScenario"
KINDS["lab"] = "grainpress.protocols.scenario:LabScenario"
KINDS["bonded"] = "grainpress.bonded.scenario:BondedScenario"


#: validation context key: the data comes from a scenario or campaign *file*, whose
#: written paths must be relative and without ``..`` (see :mod:`grainpress.paths`)
CONFINE_PATHS = "grainpress_confine_paths"
_TIGHT = "grainpress_tight"


def _integral(value: Any) -> Any:
    """An integral float (``4e7`` in TOML is a float) or a numpy integer as the int it
    names; others (booleans included, which the strict int refuses) as they are."""
    if isinstance(value, (bool, np.bool_)):
        return value
    if isinstance(value, (float, np.floating)) and math.isfinite(value) and float(value).is_integer():
        return int(value)
    if isinstance(value, numbers.Integral):
        return int(value)
    return value


def _real(value: Any) -> Any:
    """A numpy boolean is refused for a number (the strict float would take it)."""
    if isinstance(value, np.bool_):
        raise PydanticCustomError("float_type", "Input should be a valid number, not a boolean")
    return value


def _boolean(value: Any) -> Any:
    """A numpy boolean as the bool it is (the strict bool takes Python booleans only)."""
    return bool(value) if isinstance(value, np.bool_) else value


def _no_control_characters(value: str) -> str:
    bad = control_character(value)
    if bad is not None:
        raise PydanticCustomError("control_character", "must not contain control characters (found {char} at "
                                  "position {pos})", {"char": repr(bad[1]), "pos": bad[0]})
    return value


_PLAIN_KEYS = {"metadata", "serialization", "default", "default_factory", "ref", "schema_ref", "cls", "function",
               "config", "expected", "custom_error_type", "custom_error_message", "custom_error_context"}


def _tighten(node: Any) -> Any:
    """The core schema with booleans and numbers kept apart and strings free of control
    characters: ``float`` strict (an int is still a float, a bool or a string is not),
    ``bool`` strict (no 0/1, no "true"), ``int`` strict after turning an integral float
    into its int (``4e7`` is 40000000, ``2.5``, ``true`` and ``"3"`` are refused), numpy
    scalars taken as the Python numbers and booleans they are, every ``str`` checked by
    :func:`_no_control_characters`.  NaN and infinity are refused by
    ``allow_inf_nan=False`` in :class:`Model`'s config."""
    if isinstance(node, list):
        return [_tighten(x) for x in node]
    if not isinstance(node, dict):
        return node
    meta = node.get("metadata")
    if isinstance(meta, dict) and meta.get(_TIGHT):
        return node
    out = {k: (v if k in _PLAIN_KEYS else _tighten(v)) for k, v in node.items()}
    kind = out.get("type")
    if kind in ("float", "bool"):
        inner = {**out, "strict": True, "metadata": {**(meta or {}), _TIGHT: True}}
        return core_schema.no_info_before_validator_function(_real if kind == "float" else _boolean, inner,
                                                             metadata={_TIGHT: True})
    elif kind == "int":
        inner = {**out, "strict": True, "metadata": {**(meta or {}), _TIGHT: True}}
        return core_schema.no_info_before_validator_function(_integral, inner, metadata={_TIGHT: True})
    elif kind == "str":
        inner = {**out, "metadata": {**(meta or {}), _TIGHT: True}}
        return core_schema.no_info_after_validator_function(_no_control_characters, inner, metadata={_TIGHT: True})
    return out


class Model(BaseModel):
    """Base of every scenario table: strict keys, validated on assignment too.

    Centrally, for every field of every table (vectors and lists included): NaN and
    infinity are refused, booleans are not numbers and numbers are not booleans, an int
    field takes an integral number only, strings carry no control characters (see
    :func:`_tighten`).
    """

    model_config = ConfigDict(extra="forbid", validate_assignment=True, frozen=False, allow_inf_nan=False)

    @classmethod
    def __get_pydantic_core_schema__(cls, source: Any, handler: GetCoreSchemaHandler) -> core_schema.CoreSchema:
        return _tighten(handler(source))


class StepCountedScenario(Model):
    """Base of a scenario whose time step and end give a step count: a run that could not
    end (a time step far below the stable one, or more steps than :mod:`grainpress.limits`
    allows) is refused at validation with the estimate that ``_steps_problem`` returns;
    the engine checks the exact count again once the time step is known."""

    @model_validator(mode="after")
    def _reasonable_steps(self):
        try:
            problem = self._steps_problem()
        except ArithmeticError:  # an estimate out of float range: the engine checks the exact count
            problem = None
        if problem:
            raise ValueError(problem)
        return self

    def _steps_problem(self) -> str | None:
        return None


def _check_name(value: str) -> str:
    problem = name_problem(value)
    if problem is not None:
        raise PydanticCustomError("name", problem)
    return value


def _check_written_path(value: str, info: ValidationInfo) -> str:
    if info.context and info.context.get(CONFINE_PATHS):
        problem = written_path_problem(value)
        if problem is not None:
            raise PydanticCustomError("written_path", problem)
    return value


class PathRole(str):
    """Marker in the metadata of :data:`OutputPath` ("written") and :data:`InputPath`
    ("read") fields, for tools that list a scenario's files (pydantic ignores it)."""


#: a name that becomes a directory or file name: no separators, no '..', no control characters
Name = Annotated[str, Field(min_length=1, max_length=200), AfterValidator(_check_name)]
#: a path the run writes: in files relative and without '..' (under the run directory or --write-root)
OutputPath = Annotated[str, Field(min_length=1, max_length=4096), AfterValidator(_check_written_path),
                       PathRole("written")]
#: a path the run reads (anywhere readable; checked for existence and format before use)
InputPath = Annotated[str, Field(min_length=1, max_length=4096), PathRole("read")]


class OutputSettings(Model):
    """What a run writes, and how often."""

    record_every: int = Field(100, ge=1, description="steps between time-series rows [steps]")
    snapshot_every: int = Field(0, ge=0, description="steps between snapshots (HDF5 + VTK); 0 = only the first and last [steps]")
    checkpoint_every_steps: int = Field(0, ge=0, description="steps between checkpoints; 0 = off [steps]")
    checkpoint_every_seconds: float = Field(300.0, ge=0.0, description="wall-clock seconds between checkpoints; 0 = off [s]")
    vtk: bool = Field(True, description="write VTK files for ParaView with every snapshot")
    report: bool = Field(True, description="write report.md with the protocol's figures at the end")


class RunSettings(Model):
    """The ``[run]`` table shared by every engine."""

    name: Name = Field("run", description="a name for the run (used in reports, and as the run directory runs/<name>): "
                                          "no path separators, '..' or control characters")
    seed: int = Field(0, ge=0, le=2**63 - 1, description="seed of numpy.random.default_rng for everything random in the run")
    threads: int = Field(0, ge=0, le=1024, description="numba threads; 0 = all cores")
    output: OutputSettings = Field(default_factory=OutputSettings)


def _format_location(loc: tuple[Any, ...]) -> str:
    parts: list[str] = []
    for item in loc:
        if isinstance(item, int):
            parts.append(f"[{item}]")
        else:
            text = str(item)
            if control_character(text) is not None:  # a key with control characters, shown escaped
                text = repr(text)
            parts.append(("." if parts else "") + text)
    return "".join(parts) or "(top level)"


_UNION_TAG = re.compile(r"^(constrained-|function-|nullable|literal\[|list\[|tuple\[|dict\[|tagged-union|json-or-python)|[\[\]']")


def _strip(ann: Any) -> tuple[Any, list[Any]]:
    """``(annotation without Annotated, its metadata)``."""
    meta: list[Any] = []
    while typing.get_origin(ann) is Annotated:
        args = typing.get_args(ann)
        ann, meta = args[0], meta + list(args[1:])
    return ann, meta


def _is_model(ann: Any) -> bool:
    return isinstance(ann, type) and issubclass(ann, BaseModel)


def _union_members(ann: Any) -> list[Any] | None:
    if typing.get_origin(ann) in (Union, types.UnionType):
        return [a for a in typing.get_args(ann) if a is not type(None)]
    return None


def _pick_member(members: list[Any], tag: Any) -> Any:
    """The member of a union that the location item ``tag`` names (a discriminator value,
    a model name, or pydantic's tag of a member: 'constrained-float', "literal['a']")."""
    for m in members:
        base, _ = _strip(m)
        if _is_model(base):
            if base.__name__ == tag:
                return m
            f = base.model_fields.get("type")
            if f is not None and typing.get_origin(f.annotation) is Literal and tag in typing.get_args(f.annotation):
                return m
    text = str(tag)
    for m in members:
        base, _ = _strip(m)
        name = getattr(base, "__name__", "") or str(typing.get_origin(base) or "")
        origin = typing.get_origin(base)
        if (text.endswith("float") and base is float) or (text.endswith("int") and base is int) \
                or (text == "str" and base is str) or (text.startswith("literal[") and origin is Literal) \
                or (text.startswith("list[") and origin is list) or (text.startswith("dict[") and origin is dict) \
                or (text.startswith("tuple[") and origin is tuple) or text == name:
            return m
    return None


def _locate(cls: type[BaseModel], loc: tuple[Any, ...]) -> tuple[str | None, Any, Any, list[Any], bool, list[Any]]:
    """Follow a validation error's location through the model classes:
    ``(field name, FieldInfo, remaining annotation, its metadata, inside a container,
    location to show)``, field name None when the location is a table (a cross-field
    check) or unknown.  The location to show leaves out pydantic's tags of union members
    (``stages[0].file``, not ``stages[0].save.file``)."""
    ann: Any = cls
    name, field, meta, inside = None, None, [], False
    shown: list[Any] = []

    def rest(i: int) -> list[Any]:
        return shown + [x for x in loc[i:] if not (isinstance(x, str) and _UNION_TAG.search(x))]

    i = 0
    while i < len(loc):
        item = loc[i]
        ann, more = _strip(ann)
        meta = meta + more
        if _is_model(ann):
            if isinstance(item, str) and item in ann.model_fields:
                field = ann.model_fields[item]
                name, ann, meta, inside = item, field.annotation, list(field.metadata), False
                shown.append(item)
                i += 1
                continue
            return None, None, None, [], False, rest(i)
        members = _union_members(ann)
        if members is not None:
            if len(members) == 1:
                ann = members[0]
                continue
            chosen = _pick_member(members, item)
            if chosen is None:
                return name, field, None, meta, inside, rest(i)
            ann = chosen
            i += 1
            continue
        origin = typing.get_origin(ann)
        args = typing.get_args(ann)
        if isinstance(item, str) and _UNION_TAG.search(item):
            i += 1  # a pydantic tag of a schema wrapper
            continue
        if origin in (list, tuple) and isinstance(item, int):
            if origin is tuple and args and args[-1] is not Ellipsis and item < len(args):
                ann = args[item]
            else:
                ann = args[0] if args else Any
            meta, inside = [], True
            shown.append(item)
            i += 1
            continue
        if origin is dict and args:
            ann, meta, inside = args[1], [], True
            shown.append(item)
            i += 1
            continue
        return name, field, None, meta, inside, rest(i)
    ann, more = _strip(ann)
    return name, field, ann, meta + more, inside, shown


def _bounds(meta: list[Any]) -> list[tuple[str, Any]]:
    out: list[tuple[str, Any]] = []
    for m in meta:
        if hasattr(m, "metadata") and isinstance(getattr(m, "metadata"), list):  # a FieldInfo inside Annotated
            out += _bounds(m.metadata)
            continue
        for attr, op in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<=")):
            value = getattr(m, attr, None)
            if isinstance(m, (annotated_types.Gt, annotated_types.Ge, annotated_types.Lt, annotated_types.Le,
                              annotated_types.Interval)) and value is not None:
                out.append((op, value))
    return out


def _number(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def _kind_words(ann: Any) -> str | None:
    members = _union_members(ann)
    if members is not None:
        words = [w for w in (_kind_words(_strip(m)[0]) for m in members) if w]
        return " or ".join(dict.fromkeys(words)) or None
    if ann is float:
        return "a finite number"
    if ann is int:
        return "an integer"
    if ann is bool:
        return "true or false"
    if ann is str:
        return None
    if _is_model(ann):
        return "a table"
    origin, args = typing.get_origin(ann), typing.get_args(ann)
    if origin is tuple and args and args[-1] is not Ellipsis:
        inner = {_strip(a)[0] for a in args}
        if inner <= {float, int}:
            return f"a list of {len(args)} finite numbers"
        if inner == {bool}:
            return f"a list of {len(args)} booleans (true/false)"
        return f"a list of {len(args)} values"
    if origin is list:
        return "a list"
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in args)
    return None


def _shorten(text: str, limit: int = 110) -> str:
    if len(text) <= limit:
        return text
    cut = text[:limit].rsplit(" ", 1)[0]
    units = re.findall(r"\[[^\[\]()]{1,24}\]", text)
    unit = units[0] if units else ""
    return cut + " ..." + (f" {unit}" if unit and unit not in cut else "")


def field_hint(cls: type[BaseModel] | None, loc: tuple[Any, ...]) -> str:
    """``allowed: ...; description [unit]`` of the field at ``loc`` of model ``cls`` (empty
    when the location is not a field)."""
    if cls is None:
        return ""
    try:
        name, field, ann, meta, inside, _ = _locate(cls, loc)
    except Exception:  # a location the walker does not know: no hint rather than no message
        return ""
    if field is None:
        return ""
    parts = []
    kind = _kind_words(ann) if ann is not None else None
    bounds = _bounds(meta)
    if bounds:
        who = "each value" if inside else name
        lo = [b for b in bounds if b[0] in (">", ">=")]
        hi = [b for b in bounds if b[0] in ("<", "<=")]
        if lo and hi:
            rng = f"{_number(lo[0][1])} {lo[0][0].replace('>', '<')} {who} {hi[0][0]} {_number(hi[0][1])}"
        else:
            rng = " and ".join(f"{who} {op} {_number(v)}" for op, v in bounds)
        parts.append(f"{kind}, {rng}" if kind else rng)
    elif kind:
        parts.append(kind)
    text = "allowed: " + ", ".join(parts) if parts else ""
    if field.description:
        text += ("; " if text else "") + _shorten(field.description)
    return text


_CONTAINER_TYPES = {"list_type", "dict_type", "tuple_type", "model_type", "model_attributes_type", "string_type"}
_NAMED = re.compile(r"^([a-z_][a-z0-9_]*(?:\[\d+\])?(?:\.[a-z_][a-z0-9_]*(?:\[\d+\])?)*): ")


def format_validation_error(err: ValidationError, source: str = "scenario", cls: type[BaseModel] | None = None) -> str:
    """One line per problem: ``field.path: what is wrong (got VALUE); allowed: range,
    description [unit]`` (the hint when ``cls``, the validated model, is given)."""
    lines = [f"{source}: {err.error_count()} invalid field(s)"]
    merged: dict[str, list[tuple[str, str]]] = {}
    hints: dict[str, str] = {}
    hinted: set[str] = set()
    for e in err.errors(include_url=False):
        loc = tuple(x for x in e["loc"] if not (isinstance(x, str) and x.startswith("function-")))
        shown_loc = tuple(x for x in loc if not (isinstance(x, str) and _UNION_TAG.search(x)))
        if cls is not None:
            try:
                shown_loc = tuple(_locate(cls, loc)[5])
            except Exception:  # keep pydantic's location
                pass
        where = _format_location(shown_loc)
        msg = e["msg"]
        if msg.startswith("Value error, "):
            msg = msg[len("Value error, "):]
        if e["type"] == "extra_forbidden":
            msg = "unknown key (check the spelling; allowed keys are the fields of this table)"
        got = e.get("input")
        shown = "" if e["type"] in ("missing", "extra_forbidden") or isinstance(got, dict) else f" (got {got!r})"
        if len(shown) > 120:
            shown = shown[:117] + "...)"
        merged.setdefault(where, []).append((e["type"], f"{msg}{shown}"))
        # the hint of the first error that is not a union alternative's wrong container type
        if e["type"] != "extra_forbidden" and where not in hinted:
            hints[where] = field_hint(cls, loc)
            if e["type"] not in _CONTAINER_TYPES:
                hinted.add(where)
    for where, found in merged.items():
        hint = hints.get(where, "")
        # of the alternatives of a union, a wrong container type says less than a wrong value
        useful = [m for t, m in found if t not in _CONTAINER_TYPES] or [m for _, m in found]
        text = "; or: ".join(dict.fromkeys(useful))
        named = _NAMED.match(text)
        if named and (where == "(top level)" or named.group(1).startswith(where.split("[")[0])):
            lines.append(f"  {text}")  # a cross-field check that names its field itself
        else:
            lines.append(f"  {where}: {text}" + (f"; {hint}" if hint else ""))
    return "\n".join(lines)


def model_class(kind: str) -> type[Model]:
    """The scenario model registered for ``kind``."""
    if kind not in KINDS:
        raise ScenarioError(f"kind: unknown kind {kind!r}; allowed: {', '.join(sorted(KINDS)) or '(none registered)'}")
    module, _, cls = KINDS[kind].partition(":")
    return getattr(importlib.import_module(module), cls)


def scenario_from_dict(data: dict[str, Any], source: str = "scenario", *, confine_paths: bool = False) -> Model:
    """Validate a nested dict (as parsed from TOML) into the scenario model of its kind.

    ``confine_paths``: the dict comes from a file (a scenario or a campaign), whose
    written paths must be relative and free of ``..`` (:mod:`grainpress.paths`); from
    Python a written path may be absolute.
    """
    if not isinstance(data, dict):
        raise ScenarioError(f"{source}: a scenario is a table of keys, got {type(data).__name__}")
    kind = data.get("kind")
    if kind is None:
        raise ScenarioError(f"{source}: kind: missing; allowed: {', '.join(sorted(KINDS))}")
    if not isinstance(kind, str):
        raise ScenarioError(f"{source}: kind: must be a string, one of {', '.join(sorted(KINDS))} (got {kind!r})")
    cls = model_class(kind)
    try:
        return cls.model_validate(data, context={CONFINE_PATHS: bool(confine_paths)})
    except ValidationError as err:
        raise ScenarioError(format_validation_error(err, source, cls)) from None


def load_scenario(path: str | Path) -> Model:
    """Read and validate a TOML scenario file."""
    path = Path(path)
    if not path.is_file():
        raise ScenarioError(f"scenario file {str(path)!r} does not exist or is not a file")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"scenario file {str(path)!r} cannot be read: {exc}") from None
    return parse_scenario(text, source=str(path))


def toml_loads(text: str, source: str = "scenario") -> dict[str, Any]:
    """``tomllib.loads`` with every failure a ScenarioError naming ``source`` and the line:
    syntax errors, integers too long to convert (more than 4300 digits), nesting deeper
    than the parser's recursion allows."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        where = f", after line {len(text.splitlines())}" if "end of document" in str(exc) else ""
        raise ScenarioError(f"{source}: TOML syntax error: {exc}{where}") from None
    except ValueError as exc:  # int("1" * 5000): Python's limit on integer digits
        line = next((i for i, ln in enumerate(text.splitlines(), 1) if re.search(r"\d{4000,}", ln)), None)
        raise ScenarioError(f"{source}: TOML value {'at line ' + str(line) + ' ' if line else ''}cannot be read: "
                            f"{str(exc).split(';')[0]}") from None
    except RecursionError:
        raise ScenarioError(f"{source}: TOML arrays or inline tables are nested too deeply to be read") from None


def parse_scenario(text: str, source: str = "scenario") -> Model:
    """Validate TOML text (a file: written paths confined); syntax errors name the line and column."""
    return scenario_from_dict(toml_loads(text, source), source, confine_paths=True)


def preflight(scenario: Model) -> Model:
    """The checks of a valid scenario that look at the machine and the file system: read
    files exist and have the right format, the run fits in the memory available, it ends
    in at most :data:`grainpress.limits.MAX_STEPS` steps, written paths stay under the
    active write root.  Nothing is allocated or run; ScenarioError naming the field.
    Every engine's ``build()`` calls it first; a model without checks passes."""
    check = getattr(scenario, "preflight", None)
    if callable(check):
        check()
    return scenario


def check_scenario(source: str | Path | dict[str, Any] | Model, *, text: bool = False) -> Model:
    """The validation entry point: a scenario (TOML path, TOML text with ``text=True``, a
    dict or a model) validated and preflighted, without building or running anything."""
    if isinstance(source, Model):
        model = source
    elif isinstance(source, dict):
        model = scenario_from_dict(source)
    elif text:
        model = parse_scenario(str(source))
    else:
        model = load_scenario(source)
    return preflight(model)


def normalized(scenario: Model) -> dict[str, Any]:
    """The scenario with every default filled in, as plain JSON-compatible data."""
    return json.loads(scenario.model_dump_json())


# --- the generated reference of every field (``grainpress schema``, docs/scenarios.md) ---

SCHEMA_COMMAND = "grainpress schema > docs/scenarios.md"


def _cell(text: str) -> str:
    """Text for one Markdown table cell: one line, pipes escaped."""
    return " ".join(str(text).split()).replace("|", "\\|")


def _toml_value(value: Any) -> str:
    """A default as it would be written in TOML (``None``: not set)."""
    if value is None:
        return "not set"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, float):
        short = f"{value:g}"  # 5e+12 rather than 5000000000000.0, where it is exact
        return short if "e" in short and float(short) == value else repr(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {_toml_value(v)}" for k, v in sorted(value.items())) + "}"
    if isinstance(value, BaseModel):
        return "(table)"
    return str(value)


def _limits(meta: list[Any], what: str) -> list[str]:
    """Bounds and length limits of a field's metadata, as words."""
    words = [f"{op} {_number(v)}" for op, v in _bounds(meta)]
    for m in meta:
        inner = m.metadata if isinstance(getattr(m, "metadata", None), list) else [m]
        for x in inner:
            if isinstance(x, annotated_types.MinLen) and x.min_length > (1 if what == "string" else 0):
                words.append(f"at least {x.min_length} {'characters' if what == 'string' else 'items'}")
            elif isinstance(x, annotated_types.MinLen) and what == "string":
                words.append("not empty")
            elif isinstance(x, annotated_types.MaxLen):
                words.append(f"at most {x.max_length} {'characters' if what == 'string' else 'items'}")
    return words


def _type_words(ann: Any, meta: list[Any] = ()) -> str:
    """The TOML type of an annotation with its allowed values or bounds."""
    ann, more = _strip(ann)
    meta = list(meta) + more
    members = _union_members(ann)
    if members is not None:
        words = " or ".join(dict.fromkeys(_type_words(m) for m in members))
        if len(members) == 1:
            words = _type_words(members[0], meta)
        optional = type(None) in typing.get_args(ann)
        return words + (", optional" if optional else "")
    origin, args = typing.get_origin(ann), typing.get_args(ann)
    if origin is Literal:
        return "one of " + ", ".join(json.dumps(a) for a in args)
    base = {float: "float", int: "integer", bool: "boolean", str: "string"}.get(ann)
    if base is None and origin is tuple and args and args[-1] is not Ellipsis:
        base = f"array [{', '.join(_type_words(a) for a in args)}]"
    elif base is None and origin in (list, tuple):
        base = f"array of {_type_words(args[0]) if args else 'values'}"
    elif base is None and origin is dict:
        base = f"table of {_type_words(args[1]) if len(args) > 1 else 'values'}"
    elif base is None and _is_model(ann):
        base = "table"
    elif base is None:
        base = getattr(ann, "__name__", None) or str(ann)
    limits = _limits(meta, base)
    return base + (f" ({', '.join(limits)})" if limits else "")


def _models_of(ann: Any) -> tuple[str, list[type[BaseModel]]] | None:
    """``("table" | "array", [models])`` when the annotation holds tables: a table, an
    optional table, an array of tables, either of alternative tables (a union)."""
    ann, _ = _strip(ann)
    shape = "table"
    if typing.get_origin(ann) in (list, tuple) and typing.get_args(ann):
        ann, _ = _strip(typing.get_args(ann)[0])
        shape = "array"
    members = _union_members(ann)
    found = [_strip(m)[0] for m in (members if members is not None else [ann])]
    models = [m for m in found if _is_model(m)]
    return (shape, models) if models else None


def _variant_tag(model: type[BaseModel]) -> str | None:
    f = model.model_fields.get("type")
    if f is not None and typing.get_origin(f.annotation) is Literal:
        return ", ".join(json.dumps(a) for a in typing.get_args(f.annotation))
    return None


def _default_words(field: Any) -> str:
    from pydantic_core import PydanticUndefined

    if field.default_factory is not None:
        try:
            value = field.default_factory()
        except TypeError:  # a factory that takes the validated data
            return "computed"
        return _toml_value(value)
    if field.default is PydanticUndefined:
        return "required"
    return _toml_value(field.default)


def _model_tables(model: type[BaseModel], path: str, title: str, out: list[str], depth: int = 0) -> None:
    """Append the Markdown of ``model``'s table at ``path`` and of the tables below it."""
    if depth > 20:  # a model that contains itself: stop rather than recurse forever
        return
    rows, below = [], []
    for name, field in model.model_fields.items():
        here = f"{path}.{name}" if path else name
        tables = _models_of(field.annotation)
        description = field.description or ""
        if tables is not None:
            shape, models = tables
            where = f"[[{here}]]" if shape == "array" else f"[{here}]"
            if len(models) > 1:
                tags = [_variant_tag(m) or m.__name__ for m in models]
                kind_words = (f"array of tables `{where}`, each one of: " if shape == "array"
                              else f"table `{where}`, one of: ") + ", ".join(f"type = {t}" for t in tags)
            else:
                kind_words = f"array of tables `{where}`" if shape == "array" else f"table `{where}`"
            if type(None) in typing.get_args(_strip(field.annotation)[0]):
                kind_words += ", optional"
            doc = ((models[0].__doc__ or "").strip().split("\n\n")[0] if len(models) == 1
                   else "one of the alternative tables below, chosen by its `type`")
            rows.append((name, kind_words, _default_words(field), description or doc))
            for m in models:
                tag = _variant_tag(m) if len(models) > 1 else None
                below.append((m, here, f"`{where}`" + (f" with type = {tag}" if tag else "")))
        else:
            if not description and name == "kind" and depth == 0:
                description = "the engine this scenario is for"
            elif not description and name == "type" and typing.get_origin(field.annotation) is Literal:
                description = "which of the alternative tables this is"
            rows.append((name, _type_words(field.annotation, field.metadata), _default_words(field), description))
    out.append(f"### {title}")
    out.append("")
    doc = (model.__doc__ or "").strip().split("\n\n")[0]
    if doc and depth > 0:
        out += [_cell(doc), ""]
    out.append("| field | type | default | description |")
    out.append("|---|---|---|---|")
    for name, kind_words, default, description in rows:
        out.append(f"| `{name}` | {_cell(kind_words)} | {_cell(default)} | {_cell(description)} |")
    out.append("")
    for m, sub, sub_title in below:
        _model_tables(m, sub, sub_title, out, depth + 1)


def schema_reference(kind: str | None = None) -> str:
    """Markdown reference of every field of the scenario of ``kind`` (default: of every
    registered kind, sorted by name): one section per kind, one table per TOML table
    (dotted path, ``[[x]]`` for arrays of tables, one table per alternative of a union),
    columns field | type (with allowed values and bounds) | default | description.
    Deterministic: the models' field order, kinds sorted.  Unknown kind: ScenarioError."""
    kinds = sorted(KINDS) if kind is None else [kind]
    models = [(k, model_class(k)) for k in kinds]  # an unknown kind raises before anything is written
    out = ["# Scenario fields", "",
           f"Generated from the scenario models by `grainpress schema`; do not edit, regenerate with "
           f"`{SCHEMA_COMMAND}`.", "",
           "Kinds: " + ", ".join(f"[`{k}`](#kind--{k})" for k in kinds) + ".", ""]
    for k, cls in models:
        out += [f"## kind = {k}", ""]
        doc = (cls.__doc__ or "").strip().split("\n\n")[0]
        if doc:
            out += [_cell(doc), ""]
        _model_tables(cls, "", "top level", out)
    return "\n".join(out).rstrip("\n") + "\n"
