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
import tomllib
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from .errors import ScenarioError

#: kind name -> "module:ClassName" of its scenario model.  Engines add themselves here.
KINDS: dict[str, str] = {}
KINDS["layer"] = "grainpress.layer.scenario:LayerScenario"
KINDS["dem"] = "grainpress.dem.scenario:DemScenario"
KINDS["fem"] = "grainpress.fem.scenario:FemScenario"
KINDS["lab"] = "grainpress.protocols.scenario:LabScenario"
KINDS["bonded"] = "grainpress.bonded.scenario:BondedScenario"


class Model(BaseModel):
    """Base of every scenario table: strict keys, validated on assignment too."""

    model_config = ConfigDict(extra="forbid", validate_assignment=True, frozen=False)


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

    name: str = Field("run", min_length=1, max_length=200, description="a name for the run (used in reports)")
    seed: int = Field(0, ge=0, le=2**63 - 1, description="seed of numpy.random.default_rng for everything random in the run")
    threads: int = Field(0, ge=0, le=1024, description="numba threads; 0 = all cores")
    output: OutputSettings = Field(default_factory=OutputSettings)


def _format_location(loc: tuple[Any, ...]) -> str:
    parts: list[str] = []
    for item in loc:
        if isinstance(item, int):
            parts.append(f"[{item}]")
        else:
            parts.append(("." if parts else "") + str(item))
    return "".join(parts) or "(top level)"


def format_validation_error(err: ValidationError, source: str = "scenario") -> str:
    """One line per problem: ``field.path: what is wrong (got VALUE)``."""
    lines = [f"{source}: {err.error_count()} invalid field(s)"]
    for e in err.errors(include_url=False):
        where = _format_location(tuple(x for x in e["loc"] if not (isinstance(x, str) and x.startswith("function-"))))
        msg = e["msg"]
        if e["type"] == "extra_forbidden":
            msg = "unknown key (check the spelling; allowed keys are the fields of this table)"
        got = e.get("input")
        shown = "" if e["type"] in ("missing", "extra_forbidden") or isinstance(got, dict) else f" (got {got!r})"
        if len(shown) > 120:
            shown = shown[:117] + "...)"
        lines.append(f"  {where}: {msg}{shown}")
    return "\n".join(lines)


def model_class(kind: str) -> type[Model]:
    """The scenario model registered for ``kind``."""
    if kind not in KINDS:
        raise ScenarioError(f"kind: unknown kind {kind!r}; allowed: {', '.join(sorted(KINDS)) or '(none registered)'}")
    module, _, cls = KINDS[kind].partition(":")
    return getattr(importlib.import_module(module), cls)


def scenario_from_dict(data: dict[str, Any], source: str = "scenario") -> Model:
    """Validate a nested dict (as parsed from TOML) into the scenario model of its kind."""
    if not isinstance(data, dict):
        raise ScenarioError(f"{source}: a scenario is a table of keys, got {type(data).__name__}")
    kind = data.get("kind")
    if kind is None:
        raise ScenarioError(f"{source}: kind: missing; allowed: {', '.join(sorted(KINDS))}")
    if not isinstance(kind, str):
        raise ScenarioError(f"{source}: kind: must be a string, one of {', '.join(sorted(KINDS))} (got {kind!r})")
    cls = model_class(kind)
    try:
        return cls.model_validate(data)
    except ValidationError as err:
        raise ScenarioError(format_validation_error(err, source)) from None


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


def parse_scenario(text: str, source: str = "scenario") -> Model:
    """Validate TOML text; syntax errors name the line and column."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        where = f", after line {len(text.splitlines())}" if "end of document" in str(exc) else ""
        raise ScenarioError(f"{source}: TOML syntax error: {exc}{where}") from None
    return scenario_from_dict(data, source)


def normalized(scenario: Model) -> dict[str, Any]:
    """The scenario with every default filled in, as plain JSON-compatible data."""
    return json.loads(scenario.model_dump_json())
