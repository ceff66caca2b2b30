"""Property-based: malformed scenarios end in a ScenarioError naming the field, nothing else.

For the toy kind and every kind registered in ``scenario.KINDS`` when the tests run, a
valid base scenario (the model's defaults, or a shipped example) is broken at random:
wrong types and out-of-range values at random fields (one to three at once), unknown keys
in random tables, a table replaced by a value, a missing or unknown ``kind``, missing
required fields, and TOML syntax errors at random lines.  Each goes through
``parse_scenario`` (TOML text) and ``scenario_from_dict``; a share of them through the
command line entry point ``cli.main`` as well.  Validation only: nothing runs.

The second half (issue 25, "no traceback on any input") generates, for every kind and
for campaign files, the classes of that issue: NaN and infinity in scalars and vector
components, booleans for numbers and numbers for booleans, absurd friction, time steps
so small the run could not end, sizes beyond the memory (fixed at MEMORY bytes), names
and written paths that leave the run directory, control characters in strings, and read
files (packings, states, campaign bases) that are missing, directories, binary or
malformed at a given line.  They go through the validation entry points
(``scenario.check_scenario``, ``campaign.sweep.check_campaign``: validation plus the
preflight checks, nothing built); a traceback, a hang (SIGALRM) or a message that does
not name the field (and the line of a bad file) fails.  The cases the issue reported and
the bad command-line counts are listed once each as well.
"""

from __future__ import annotations

import contextlib
import json
import math
import signal
import tomllib
import types
import typing
from datetime import timedelta
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydantic import BaseModel, TypeAdapter, ValidationError

from run_helpers import to_toml
from grainpress import cli
from grainpress import scenario as sc
from grainpress.errors import ScenarioError

ROOT = Path(__file__).resolve().parents[2]
KINDS_UNDER_TEST = ["toy"] + sorted(k for k in sc.KINDS if k != "toy")
_GENERIC_BAD = ["not-a-number", "", [1, "x"], {"unexpected": {"deep": 1}}, -1, 0, -0.5, 2.5, -1e300, 1e300,
                2**62, -(2**62), math.nan, math.inf, -math.inf, True, False, "1e999x", [], {}]


def _model_class(kind):
    if kind == "toy":
        import toy_engine

        return toy_engine.ToyScenario
    return sc.model_class(kind)


def _sub_model(annotation):
    return annotation if isinstance(annotation, type) and issubclass(annotation, BaseModel) else None


def _base(kind):
    """A valid scenario dict of ``kind``: the defaults, else a shipped example file."""
    cls = _model_class(kind)
    try:
        return sc.normalized(cls.model_validate({"kind": kind}))
    except ValidationError:
        pass
    candidates = sorted((ROOT / "src" / "grainpress" / "data").glob("*.toml")) + sorted((ROOT / "scenarios").rglob("*.toml"))
    for path in candidates:
        try:
            data = tomllib.loads(path.read_text())
            if data.get("kind") == kind:
                return sc.normalized(cls.model_validate(data))
        except Exception:
            continue
    return None


def _walk(cls, data, prefix=()):
    """Leaves ``(path, field)`` and tables ``path`` of a normalized scenario dict."""
    leaves, tables = [], [prefix]
    for key, value in data.items():
        field = cls.model_fields.get(key)
        if field is None:
            continue
        sub = _sub_model(field.annotation)
        if sub is not None and isinstance(value, dict):
            more_leaves, more_tables = _walk(sub, value, prefix + (key,))
            leaves += more_leaves
            tables += more_tables
            leaves.append((prefix + (key,), field, True))
        elif key != "kind":
            leaves.append((prefix + (key,), field, False))
    return leaves, tables


def _set(data, path, value):
    node = data
    for p in path[:-1]:
        node = node[p]
    node[path[-1]] = value


def _delete(data, path):
    node = data
    for p in path[:-1]:
        node = node[p]
    del node[path[-1]]


def _copy(d):
    return {k: _copy(v) if isinstance(v, dict) else (list(v) if isinstance(v, list) else v) for k, v in d.items()}


def _invalid_values(cls, base, path, field):
    """Values that make the full scenario invalid when put at ``path``, as two lists:
    those the field itself rejects, and those only a cross-field (model) check rejects.

    A cross-field check runs only once every field is valid, so a cross-field value is
    used as the only fault of a case (with other faults its message may rightly not come).
    """
    candidates = list(_GENERIC_BAD)
    for m in field.metadata:
        for attr, delta in (("ge", -1), ("gt", 0), ("le", 1), ("lt", 0)):
            bound = getattr(m, attr, None)
            if isinstance(bound, (int, float)) and not isinstance(bound, bool):
                candidates += [bound + delta, bound + delta * max(1e-6 * abs(bound), 1e-9)]
                if delta == 0:
                    candidates.append(bound)
    annotation = typing.Annotated[(field.annotation, *field.metadata)] if field.metadata else field.annotation
    adapter = TypeAdapter(annotation)
    bad, cross = [], []
    for value in candidates:
        if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 2**63:
            continue
        try:
            adapter.validate_python(value)
            field_valid = True
        except Exception:
            field_valid = False
        data = _copy(base)
        _set(data, path, value)
        try:
            cls.model_validate(data)
        except Exception:
            (cross if field_valid else bad).append(value)
    return bad, cross


class KindCase:
    def __init__(self, kind):
        self.kind = kind
        self.cls = _model_class(kind)
        self.base = _base(kind)
        if self.base is None:
            return
        leaves, self.tables = _walk(self.cls, self.base)
        self.leaves = [(p, f) for p, f, is_table in leaves]
        found = {p: _invalid_values(self.cls, self.base, p, f) for p, f in self.leaves}
        self.bad = {p: v[0] for p, v in found.items() if v[0]}
        self.cross = {p: v[1] for p, v in found.items() if v[1]}
        self.required = [p for p, f in self.leaves if f.is_required()]
        self.text = to_toml(self.base)


_CASES: dict[str, KindCase] = {}


def case_for(kind) -> KindCase:
    if kind not in _CASES:
        _CASES[kind] = KindCase(kind)
    return _CASES[kind]


def dotted(path) -> str:
    return ".".join(path)


BROKEN_LINES = ["= 1", "[unclosed", 'x = "unterminated', "x = 1 2", "[[", "key = [1,", "a.b =", "x = tru",
                "x = 1979-13-45", "]", "x = {a = 1", 'kind = "again"', "x = 0x", "= = ="]


@st.composite
def malformed(draw, case: KindCase):
    """``(toml_text or None, dict or None, [paths that the message must name])``."""
    data = _copy(case.base)
    choice = draw(st.sampled_from(["values", "values", "values", "unknown", "table", "kind_missing",
                                   "kind_bad", "required", "syntax", "syntax"]))
    if choice == "values" and case.cross and draw(st.integers(0, 3)) == 0:
        p = draw(st.sampled_from(sorted(case.cross)))
        _set(data, p, draw(st.sampled_from(case.cross[p])))
        return to_toml(data), data, [dotted(p)]
    if choice == "values" and case.bad:
        paths = draw(st.lists(st.sampled_from(sorted(case.bad)), min_size=1, max_size=3, unique=True))
        paths = [p for p in paths if not any(q != p and p[:len(q)] == q for q in paths)]
        for p in paths:
            _set(data, p, draw(st.sampled_from(case.bad[p])))
        return to_toml(data), data, [dotted(p) for p in paths]
    if choice == "unknown" or (choice == "values" and not case.bad):
        table = draw(st.sampled_from(case.tables))
        key = "zz_unknown_" + draw(st.text(alphabet="abcdefghijklmnopqrstuvwxyz_0123456789", min_size=1, max_size=8))
        value = draw(st.sampled_from([1, "x", 2.5, [1, 2], True]))
        node = data
        for p in table:
            node = node[p]
        node[key] = value
        return to_toml(data), data, [dotted(table + (key,))]
    if choice == "table":
        sub_tables = [t for t in case.tables if t]
        if sub_tables:
            t = draw(st.sampled_from(sub_tables))
            _set(data, t, draw(st.sampled_from([5, "text", [1, 2], 0.5])))
            return to_toml(data), data, [dotted(t)]
    if choice == "required" and case.required:
        p = draw(st.sampled_from(case.required))
        _delete(data, p)
        return to_toml(data), data, [dotted(p)]
    if choice == "kind_bad":
        data["kind"] = draw(st.one_of(st.text(alphabet="abcdefghij-", min_size=1, max_size=10).filter(
            lambda s: s not in sc.KINDS and s != "toy"), st.integers(-5, 5), st.just([case.kind])))
        return to_toml(data), data, ["kind"]
    if choice == "syntax":
        lines = case.text.splitlines()
        at = draw(st.integers(0, len(lines)))
        bad = draw(st.sampled_from(BROKEN_LINES))
        if bad == 'kind = "again"':
            at = len(lines)  # a duplicate key (inside the last table it would be a new key)
            lines = ['kind = "again"'] + lines
        else:
            lines.insert(at, bad)
        return "\n".join(lines) + "\n", None, ["line"]
    data.pop("kind", None)
    return to_toml(data), data, ["kind"]


def _names(message: str, path: str) -> bool:
    """The message names ``a.b.c`` as the dotted path, or (a cross-field check of table
    ``a.b``) as the table's location followed by the key ``c`` in its text."""
    if path in message:
        return True
    table, _, key = path.rpartition(".")
    return bool(table) and any(line.strip().startswith(table + ":") and key in line for line in message.splitlines())


def _check(message: str, expected: list[str]):
    for needle in expected:
        assert _names(message, needle), f"message does not name {needle!r}:\n{message}"
    assert "Traceback" not in message


@pytest.fixture(params=KINDS_UNDER_TEST)
def kind_case(request, monkeypatch):
    monkeypatch.setitem(sc.KINDS, "toy", "toy_engine:ToyScenario")
    case = case_for(request.param)
    if case.base is None:
        pytest.skip(f"kind {request.param!r}: no valid base scenario (defaults fail and no example file)")
    return case


@settings(max_examples=500, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                    HealthCheck.too_slow])
@given(data=st.data())
def test_malformed_scenarios_give_a_scenario_error_naming_the_field(kind_case, data):
    text, as_dict, expected = data.draw(malformed(kind_case))
    with pytest.raises(ScenarioError) as err:
        sc.parse_scenario(text, source="case.toml")
    _check(str(err.value), expected)
    if as_dict is not None:
        with pytest.raises(ScenarioError) as err:
            sc.scenario_from_dict(as_dict)
        _check(str(err.value), expected)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                   HealthCheck.too_slow])
@given(data=st.data())
def test_malformed_scenarios_through_the_command_line(kind_case, data, tmp_path_factory, capsys):
    text, _, expected = data.draw(malformed(kind_case))
    path = tmp_path_factory.mktemp("cli") / "case.toml"
    path.write_text(text, encoding="utf-8")
    assert cli.main(["run", str(path), "--validate-only", "-o", str(path.parent / "out")]) == 2
    captured = capsys.readouterr()
    assert captured.err.startswith("grainpress: error: ")
    _check(captured.err, expected)
    assert not (path.parent / "out").exists()


def test_the_generator_covers_every_malformation(kind_case):
    """The cases above are not vacuous: each base is valid, and broken values exist."""
    sc.parse_scenario(kind_case.text)
    assert kind_case.bad and kind_case.tables


@pytest.mark.parametrize("text", ['kind = "toy"\nkey = [1,\n', 'kind = "toy"\n[run\n', 'kind = "toy"\nx = \n',
                                  'kind = "toy"\nkind = "toy"\n', 'kind = "toy"\n[run]\nseed = 1 2\n'])
def test_toml_syntax_errors_name_a_line(text, toy_kind):
    """Found by the property test: tomllib says "at end of document" without a line."""
    with pytest.raises(ScenarioError, match=r"line \d"):
        sc.parse_scenario(text)


# ================================================================== issue 25: no traceback on any input
# The classes of the issue, generated for every kind (and for campaign files) and taken
# through the validation entry points: ``check_scenario`` (parse, validate, preflight: read
# files, memory, step counts, written paths) and ``check_campaign`` (plan and preflight
# every run), a share through ``grainpress run --validate-only``.  A case fails on a
# traceback (any exception but ScenarioError), on a hang (SIGALRM after HANG_S seconds)
# and on a message that does not name the field.  The memory available is fixed at
# MEMORY bytes so that the size checks do not depend on the machine.

MEMORY = 10**9
HANG_S = 10.0
NONFINITE = [math.nan, math.inf, -math.inf]
FRICTION_BAD = [2.5, 9.9, 1e3]
ANGLE_BAD = [math.radians(61.0), math.radians(85.0), 1.48]
TINY = [1e-300, 1e-200, 1e-30]
DT_FIELDS = {"dt", "dt_safety", "load_step", "relaxation_time", "sample_interval"}
DT_COMPANIONS = {"load_step": {"type": "implicit"}}  # a load step only counts for the implicit solver
COUNT_FIELDS = {"count", "n_particles", "n_triangles", "n_micro", "n_macro"}
NAME_BAD = ["../../x", "/abs/path", "a/b", "..", "a\\b", " lead", "..hidden"]
CONTROL = ["a\x00b", "line\nbreak", "\x1b[2J", "x\u202ey", "tab\there", "del\x7f", "\r"]
WRITE_BAD = ["../../x.npz", "/etc/grainpress-x", "a/../../b.npz", "/", "sub/", "~/x"]
FILE = "@FILE@"  # placeholder of a generated read file, replaced by its absolute path


class _Deadline(Exception):
    """Not a ScenarioError: a case that hangs fails the test."""


@contextlib.contextmanager
def time_limit(seconds: float = HANG_S):
    def handler(signum, frame):
        raise _Deadline(f"no answer within {seconds} s: a hang")

    old = signal.signal(signal.SIGALRM, handler)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def _strip_annotated(ann):
    meta = []
    while typing.get_origin(ann) is typing.Annotated:
        args = typing.get_args(ann)
        ann, meta = args[0], meta + list(args[1:])
    return ann, meta


def _shape(field):
    """``(base annotation, metadata)`` of a field, Optional and Annotated removed."""
    ann, meta = _strip_annotated(field.annotation)
    meta = list(field.metadata) + meta
    if typing.get_origin(ann) in (typing.Union, types.UnionType):
        members = [a for a in typing.get_args(ann) if a is not type(None)]
        if len(members) == 1:
            ann, more = _strip_annotated(members[0])
            meta += more
    return ann, meta


def _leaves(cls, data, prefix=()):
    """``(path, base annotation, metadata, field)`` of every field of ``cls`` whose table is
    present in ``data`` (a normalized scenario), sub-tables recursed."""
    for name, field in cls.model_fields.items():
        if name == "kind":
            continue
        ann, meta = _shape(field)
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            if isinstance(data.get(name), dict):
                yield from _leaves(ann, data[name], prefix + (name,))
            continue
        yield prefix + (name,), ann, meta, field


def _is_number(ann):
    if ann in (int, float):
        return True
    if typing.get_origin(ann) in (typing.Union, types.UnionType):
        return any(_strip_annotated(a)[0] in (int, float) for a in typing.get_args(ann))
    return False


def _vector_len(ann, item):
    """Length of a fixed tuple of ``item`` (float or bool), else None."""
    if typing.get_origin(ann) is tuple:
        args = typing.get_args(ann)
        if args and args[-1] is not Ellipsis and all(_strip_annotated(a)[0] is item for a in args):
            return len(args)
    return None


def _role(meta):
    return next((m for m in meta if isinstance(m, sc.PathRole)), None)


def _set_path(data, path, value):
    node = data
    for p in path[:-1]:
        node = node.setdefault(p, {})
    node[path[-1]] = value


def _refused_naming(data, names) -> bool:
    try:
        with time_limit():
            sc.check_scenario(to_toml(data), text=True)
    except ScenarioError as exc:
        return all(_names(str(exc), n) for n in names)
    return False


# read files: (what, contents or a special, the needles its message must hold besides the field)
_GOOD_ROW = "0.01 0.01 0.01 0.001\n"
XYZR_BAD = [
    ("missing", None, ["does not exist"]),
    ("directory", "DIR", ["not a file"]),
    ("binary", b"\x00\xff\xfe\x00\x01", ["line 1"]),
    ("binary after rows", (_GOOD_ROW * 3).encode() + b"\xff\xfe\n", ["line 4"]),
    ("three numbers", _GOOD_ROW * 2 + "1 2 3\n", ["line 3"]),
    ("five numbers", "# x y z r\n" + _GOOD_ROW + "1 2 3 4 5\n", ["line 3"]),
    ("words", "root:x:0:0:root:/root:/bin/bash\n", ["line 1"]),
    ("nan", _GOOD_ROW + "nan 0 0 0.001\n", ["line 2"]),
    ("negative radius", _GOOD_ROW * 4 + "0 0 0 -1\n", ["line 5"]),
    ("empty", "# only a comment\n\n", ["no 'x y z r' rows"]),
]


def _npz_bytes(**arrays) -> bytes:
    import io

    import numpy as np

    buf = io.BytesIO()
    np.savez(buf, **{k: np.asarray(v) for k, v in arrays.items()})
    return buf.getvalue()


def _state_bad():
    import numpy as np

    keys = {k: np.zeros(1) for k in ("lab.material", "lab.container", "lab.lo", "lab.hi", "lab.ref_lengths",
                                     "lab.ref_volume", "dt", "step", "time")}
    return [
        ("missing", None, ["does not exist"]),
        ("directory", "DIR", ["not a file"]),
        ("text", "root:x:0:0:root:/root:/bin/bash\n", ["not an .npz"]),
        ("binary", b"\x89PNG\r\n\x1a\n\x00\x00", ["not an .npz"]),
        ("zip without the arrays", _npz_bytes(a=np.zeros(3)), ["lacks the arrays"]),
        ("wrong shapes", _npz_bytes(**keys, **{"particles.position": np.zeros((4, 2)),
                                               "particles.radius": np.ones(4)}), ["particles.position"]),
        ("nan positions", _npz_bytes(**keys, **{"particles.position": np.full((2, 3), np.nan),
                                                "particles.radius": np.ones(2)}), ["finite"]),
    ]


STATE_BAD = _state_bad()


class FaultCase:
    """The issue-25 faults of one kind: candidate paths per class, found from the model."""

    def __init__(self, case: KindCase):
        self.case, self.kind, self.base = case, case.kind, case.base
        leaves = list(_leaves(case.cls, case.base))
        self.floats = [p for p, a, m, f in leaves if _is_number(a) and a is not int]
        self.numbers = [p for p, a, m, f in leaves if _is_number(a)]
        self.bools = [p for p, a, m, f in leaves if a is bool or _vector_len(a, bool)]
        self.vectors = [(p, _vector_len(a, float)) for p, a, m, f in leaves if _vector_len(a, float)]
        self.pairs = [p for p, a, m, f in leaves
                      if typing.get_origin(a) is list and typing.get_args(a)
                      and _vector_len(_strip_annotated(typing.get_args(a)[0])[0], float)]
        self.frictions = [p for p in self.floats if "friction" in p[-1]]
        self.strings = [p for p, a, m, f in leaves if a is str]
        self.written = [p for p, a, m, f in leaves if _role(m) == "written"]
        self.read = [p for p, a, m, f in leaves if _role(m) == "read"]
        self.stages = "stages" in case.cls.model_fields and self.kind == "lab"
        real = self.kind != "toy"
        # tiny time steps and huge sizes: only those the kind refuses count (the coverage
        # test below says which must be there)
        self.tiny, self.huge = [], []
        if real:
            for p, a, m, f in leaves:
                if p[-1] in DT_FIELDS and _is_number(a):
                    data = _copy(self.base)
                    for k, v in DT_COMPANIONS.get(p[-1], {}).items():
                        _set_path(data, p[:-1] + (k,), v)
                    _set_path(data, p, TINY[0])
                    if _refused_naming(data, [dotted(p)]):
                        self.tiny.append(p)
                if p[-1] in COUNT_FIELDS and a is int:
                    le = next((getattr(x, "le") for x in m if getattr(x, "le", None) is not None), None)
                    if le is not None:
                        data = _copy(self.base)
                        _set_path(data, p, le)
                        if _refused_naming(data, [dotted(p)]):
                            self.huge.append((p, le))

    def classes(self):
        out = ["name", "control"]
        for name, have in (("nonfinite", self.floats), ("vector", self.vectors or self.pairs),
                           ("bool_for_number", self.numbers), ("number_for_bool", self.bools),
                           ("friction", self.frictions), ("tiny_dt", self.tiny), ("huge", self.huge),
                           ("write", self.written or self.stages), ("read", self.read)):
            if have:
                out.append(name)
        return out


_FAULTS: dict[str, FaultCase] = {}


def faults_for(case: KindCase) -> FaultCase:
    if case.kind not in _FAULTS:
        _FAULTS[case.kind] = FaultCase(case)
    return _FAULTS[case.kind]


@st.composite
def issue25_fault(draw, fc: FaultCase):
    """``(scenario dict, [names the message must hold], read file or None)``; the read file
    is ``(contents, needles)`` and the dict holds FILE where its path goes."""
    data = _copy(fc.base)
    which = draw(st.sampled_from(fc.classes()))
    if which == "nonfinite":
        p = draw(st.sampled_from(fc.floats))
        _set_path(data, p, draw(st.sampled_from(NONFINITE)))
        return data, [dotted(p)], None
    if which == "vector":
        choices = [(p, n) for p, n in fc.vectors] + [(p, 2) for p in fc.pairs]
        p, n = draw(st.sampled_from(choices))
        k = draw(st.integers(0, n - 1))
        bad = draw(st.sampled_from(NONFINITE))
        if p in fc.pairs:
            value = [[0.1, 0.5]]
            value[0][k] = bad
        else:
            old = data
            for q in p:
                old = old.get(q) if isinstance(old, dict) else None
            value = list(old) if isinstance(old, (list, tuple)) and len(old) == n else [0.0] * n
            value[k] = bad
        _set_path(data, p, value)
        return data, [dotted(p)], None
    if which == "bool_for_number":
        p = draw(st.sampled_from(fc.numbers))
        _set_path(data, p, draw(st.booleans()))
        return data, [dotted(p)], None
    if which == "number_for_bool":
        p = draw(st.sampled_from(fc.bools))
        bad = draw(st.sampled_from([0, 1, 1.0, 0.0, 2]))
        old = data
        for q in p:
            old = old.get(q) if isinstance(old, dict) else None
        if isinstance(old, (list, tuple)) and old:
            value = list(old)
            value[draw(st.integers(0, len(value) - 1))] = bad
        else:
            value = bad
        _set_path(data, p, value)
        return data, [dotted(p)], None
    if which == "friction":
        p = draw(st.sampled_from(fc.frictions))
        _set_path(data, p, draw(st.sampled_from(ANGLE_BAD if p[-1] == "friction_angle" else FRICTION_BAD)))
        return data, [dotted(p)], None
    if which == "tiny_dt":
        p = draw(st.sampled_from(fc.tiny))
        for k, v in DT_COMPANIONS.get(p[-1], {}).items():
            _set_path(data, p[:-1] + (k,), v)
        _set_path(data, p, draw(st.sampled_from(TINY)))
        return data, [dotted(p)], None
    if which == "huge":
        p, le = draw(st.sampled_from(fc.huge))
        _set_path(data, p, draw(st.sampled_from([le, float(le)])))
        return data, [dotted(p)], None
    if which == "name":
        _set_path(data, ("run", "name"), draw(st.sampled_from(NAME_BAD)))
        return data, ["run.name"], None
    if which == "control":
        p = draw(st.sampled_from(fc.strings or [("run", "name")]))  # names, labels, read and written paths
        prefix = draw(st.sampled_from(["", "ok-"]))
        _set_path(data, p, prefix + draw(st.sampled_from(CONTROL)))
        return data, [dotted(p)], None
    if which == "write":
        bad = draw(st.sampled_from(WRITE_BAD))
        targets = [dotted(p) for p in fc.written] + (["stages"] if fc.stages else [])
        where = draw(st.sampled_from(targets))
        if where == "stages":
            data["stages"] = list(data.get("stages") or []) + [{"type": "save", "file": bad}]
            return data, [f"stages[{len(data['stages']) - 1}].file"], None
        _set_path(data, tuple(where.split(".")), bad)
        return data, [where], None
    # a read file
    p = draw(st.sampled_from(fc.read))
    field = dotted(p)
    if field == "specimen.state_file":
        what, contents, needles = draw(st.sampled_from(STATE_BAD))
        _set_path(data, ("specimen", "method"), "state")
    else:
        what, contents, needles = draw(st.sampled_from(XYZR_BAD))
        if p[0] == "specimen":
            _set_path(data, ("specimen", "method"), "file")
    _set_path(data, p, FILE)
    return data, [field] + needles, (what, contents)


def _fresh(tmp_path: Path) -> Path:
    """A new directory for one example (the examples of a test share ``tmp_path``)."""
    import uuid

    path = tmp_path / uuid.uuid4().hex[:12]
    path.mkdir()
    return path


def _materialize(data, read, where: Path):
    """The scenario with FILE replaced by the path of the generated read file."""
    if read is None:
        return data
    what, contents = read
    path = where / f"read_{abs(hash((what, str(contents)))) % 10**8}"
    if contents == "DIR":
        path.mkdir(exist_ok=True)
    elif contents is not None:
        path.write_bytes(contents if isinstance(contents, bytes) else contents.encode())
    text = json.dumps(data).replace(json.dumps(FILE), json.dumps(str(path)))
    return json.loads(text)


@pytest.fixture
def fault_case(kind_case, monkeypatch):
    from grainpress import limits

    monkeypatch.setattr(limits, "available_memory", lambda: MEMORY)
    return faults_for(kind_case)


@settings(max_examples=300, deadline=timedelta(seconds=5),
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(data=st.data())
def test_issue25_faults_are_refused_naming_the_field(fault_case, data, tmp_path, capsys):
    scenario, expected, read = data.draw(issue25_fault(fault_case))
    tmp_path = _fresh(tmp_path)
    scenario = _materialize(scenario, read, tmp_path)
    text = to_toml(scenario)
    with time_limit():
        with pytest.raises(ScenarioError) as err:
            sc.check_scenario(text, text=True)
    _check(str(err.value), expected)
    if data.draw(st.integers(0, 7)) == 0:  # a share through the command line
        path = tmp_path / "case.toml"
        path.write_text(text, encoding="utf-8")
        with time_limit():
            code = cli.main(["run", str(path), "--validate-only", "-o", str(tmp_path / "out")])
        captured = capsys.readouterr()
        assert code == 2 and captured.err.startswith("grainpress: error: "), captured
        _check(captured.err, expected)
        assert not (tmp_path / "out").exists()


EXPECTED_TINY = {"dem": {"integration.dt", "integration.dt_safety"}, "lab": {"integration.dt", "integration.dt_safety"},
                 "fem": {"solver.dt_safety", "solver.load_step"}, "bonded": {"loading.dt_safety"},
                 "layer": {"material.relaxation_time", "simulation.sample_interval"}}
EXPECTED_HUGE = {"dem": {"particles.count"}, "lab": {"specimen.count"},
                 "fem": {"geometry.n_particles", "geometry.n_triangles"}, "bonded": {"specimen.n_micro", "specimen.n_macro"}}


def test_issue25_generator_covers_every_class(fault_case):
    """Not vacuous: each kind offers the classes it has fields for, and the tiny time
    steps and huge sizes that must be refused are among the refused ones."""
    fc = fault_case
    classes = set(fc.classes())
    assert {"name", "control", "nonfinite", "bool_for_number"} <= classes
    kind = fc.kind
    assert {dotted(p) for p in fc.tiny} >= EXPECTED_TINY.get(kind, set())
    assert {dotted(p) for p, _ in fc.huge} >= EXPECTED_HUGE.get(kind, set())
    if kind in ("dem", "lab", "fem", "bonded"):
        assert "friction" in classes
    if kind in ("dem", "fem"):
        assert "vector" in classes
    if kind in ("dem", "lab"):
        assert "read" in classes
    if kind == "lab":
        assert "write" in classes


# ------------------------------------------------------------------ campaign files
CAMPAIGN_OUTPUT_BAD = ["/etc/grainpress-campaign", "../../../../../../../../grainpress-x"]


@st.composite
def campaign_fault(draw, fc: FaultCase):
    """``(campaign dict, [names], base file contents or None)``: base FILE is written."""
    base = _copy(fc.base)
    camp = {"campaign": {"name": "c", "repeats": 1}, "base": base, "parameters": {}}
    which = draw(st.sampled_from(["name", "output", "settings", "spec", "values", "huge", "points", "base_file",
                                  "read"] + (["write"] if fc.stages else [])))
    floats = [p for p in fc.floats if p[0] != "run"] or [("run", "seed")]
    if which == "name":
        camp["campaign"]["name"] = draw(st.sampled_from(NAME_BAD + CONTROL))
        return camp, ["campaign.name"], None
    if which == "output":
        camp["campaign"]["output"] = draw(st.sampled_from(CAMPAIGN_OUTPUT_BAD + CONTROL))
        return camp, ["campaign.output"], None
    if which == "settings":
        key = draw(st.sampled_from(["repeats", "samples", "seed", "retries"]))
        camp["campaign"][key] = draw(st.sampled_from([True, False, 1.5, math.nan, math.inf, "3", -1]))
        return camp, [f"campaign.{key}"], None
    if which == "spec":
        p = dotted(draw(st.sampled_from(floats)))
        spec = draw(st.sampled_from([{"linspace": [math.nan, 1.0, 3]}, {"linspace": [0.0, 1.0, 10**8]},
                                     {"logspace": [0.0, math.inf, 3]}, {"logspace": [0.0, 1.0, True]},
                                     {"uniform": [0.0, math.inf]}, {"loguniform": [-1.0, 1.0]},
                                     {"linspace": [0.0, 1.0, 2.5]}, {"integers": [1, True]}]))
        camp["parameters"][p] = spec
        return camp, [f"parameters.{p}"], None
    if which == "values":
        p = draw(st.sampled_from(floats))
        camp["parameters"][dotted(p)] = [draw(st.sampled_from(NONFINITE + [True]))]
        return camp, [dotted(p)], None
    if which == "huge":
        how = draw(st.sampled_from(["repeats", "axis"]))
        if how == "repeats":
            camp["campaign"]["repeats"] = 100_000
            return camp, ["campaign.repeats"], None
        p = dotted(draw(st.sampled_from(floats)))
        camp["parameters"][p] = {"linspace": [0.1, 0.2, 10**6]}
        return camp, [f"parameters.{p}"], None
    if which == "points":
        camp["points"] = [{"run.name": draw(st.sampled_from(NAME_BAD + CONTROL))}]
        return camp, ["run.name"], None
    if which == "base_file":
        contents = draw(st.sampled_from([None, b"\xff\xfe\x00binary", 'kind = "x"\n[unclosed\n', "DIR"]))
        camp["base"] = FILE
        return camp, ["base"], contents
    if which == "read":
        if not fc.read:
            camp["parameters"]["run.name"] = [draw(st.sampled_from(NAME_BAD))]
            return camp, ["run.name"], None
        p = draw(st.sampled_from(fc.read))
        if p[0] == "specimen":
            camp["parameters"]["specimen.method"] = ["state" if p[-1] == "state_file" else "file"]
        camp["parameters"][dotted(p)] = [str(Path("/nonexistent") / "grainpress" / "packing.xyzr")]
        return camp, [dotted(p), "does not exist"], None
    bad = draw(st.sampled_from(WRITE_BAD))
    where = draw(st.sampled_from(["specimen.export", "save"]))
    if where == "save":
        base["stages"] = list(base.get("stages") or []) + [{"type": "save", "file": bad}]
        return camp, [f"stages[{len(base['stages']) - 1}].file"], None
    camp["parameters"]["specimen.export"] = [bad]
    return camp, ["specimen.export"], None


@settings(max_examples=100, deadline=timedelta(seconds=5),
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(data=st.data())
def test_issue25_campaign_faults_are_refused_naming_the_field(fault_case, data, tmp_path):
    from grainpress.campaign.sweep import check_campaign, load_campaign

    camp, expected, contents = data.draw(campaign_fault(fault_case))
    tmp_path = _fresh(tmp_path)
    if camp["base"] == FILE:
        path = tmp_path / "base.toml"
        if contents == "DIR":
            path.mkdir(exist_ok=True)
        elif contents is not None:
            path.write_bytes(contents if isinstance(contents, bytes) else contents.encode())
        camp["base"] = "base.toml"
    path = tmp_path / "campaign.toml"
    path.write_text(to_toml(camp), encoding="utf-8")
    with time_limit():
        with pytest.raises(ScenarioError) as err:
            check_campaign(load_campaign(path))
    _check(str(err.value), expected)


# ------------------------------------------------------------------ the reported cases
REPORTED = [  # (kind, tables, the field the message must name)
    ("dem", {"end": {"duration": math.inf}}, "end.duration"),
    ("dem", {"run": {"name": "a\x00b"}}, "run.name"),
    ("dem", {"run": {"name": "../../x"}}, "run.name"),
    ("dem", {"run": {"name": "/tmp/elsewhere"}}, "run.name"),
    ("dem", {"particles": {"count": 4e7}}, "particles.count"),
    ("dem", {"particles": {"count": True}}, "particles.count"),
    ("dem", {"integration": {"dt": 1e-300}}, "integration.dt"),
    ("dem", {"domain": {"hi": [0.04, 0.04, math.nan]}}, "domain.hi"),
    ("dem", {"integration": {"gravity": [0.0, 0.0, math.inf]}}, "integration.gravity"),
    ("dem", {"walls": [{"point": [0.0, 0.0, math.inf]}]}, "walls[0].point"),
    ("dem", {"material": {"kn": math.inf}}, "material.kn"),
    ("dem", {"material": {"friction": 9.9}}, "material.friction"),
    ("dem", {"particles": {"file": "/etc/passwd"}}, "particles.file"),
    ("fem", {"material": {"young": math.inf}}, "material.young"),
    ("lab", {"material": {"friction_angle": math.radians(85.0)}}, "material.friction_angle"),
    ("lab", {"specimen": {"method": "state", "state_file": "/etc/passwd"}}, "specimen.state_file"),
    ("lab", {"specimen": {"export": "../../packing.xyzr"}}, "specimen.export"),
    ("lab", {"specimen": {"export": "/tmp/packing.xyzr"}}, "specimen.export"),
    ("lab", {"stages": [{"type": "save", "file": "../../state.npz"}]}, "stages[0].file"),
    ("lab", {"stages": [{"type": "save", "file": "/tmp/state.npz"}]}, "stages[0].file"),
    ("layer", {"material": {"relaxation_time": 1e-300}}, "material.relaxation_time"),
]


@pytest.mark.parametrize("kind, tables, field", REPORTED)
def test_issue25_reported_cases_are_refused_naming_the_field(kind, tables, field, monkeypatch):
    from grainpress import limits

    monkeypatch.setattr(limits, "available_memory", lambda: MEMORY)
    data = _copy(case_for(kind).base)
    for table, value in tables.items():
        if isinstance(value, dict):
            data.setdefault(table, {}).update(value)
        else:
            data[table] = value
    if kind == "lab" and "stages" not in tables:
        data["stages"] = [{"type": "consolidate", "pressure": 1e5}]
    with time_limit():
        with pytest.raises(ScenarioError) as err:
            sc.check_scenario(to_toml(data), text=True)
    _check(str(err.value), [field])


def test_issue25_reported_campaign_linspace_is_refused_before_allocation(tmp_path, toy_kind):
    from grainpress.campaign.sweep import load_campaign, plan_runs

    path = tmp_path / "c.toml"
    path.write_text('[base]\nkind = "toy"\n[parameters]\n"toy.dt" = {linspace = [1e-4, 1e-3, 100000000]}\n')
    with time_limit(2.0):
        with pytest.raises(ScenarioError, match=r"parameters\.toy\.dt: .*num must be between 1 and"):
            plan_runs(load_campaign(path))


@pytest.mark.parametrize("argv, option", [
    (["run", "x.toml", "--max-steps", "-5"], "--max-steps"),
    (["run", "x.toml", "--max-steps", "0"], "--max-steps"),
    (["run", "x.toml", "--max-steps", "2.5"], "--max-steps"),
    (["run", "x.toml", "--keep-checkpoints", "0"], "--keep-checkpoints"),
    (["resume", "d", "--keep-checkpoints", "-1"], "--keep-checkpoints"),
    (["run", "x.toml", "--max-wall-seconds", "-1"], "--max-wall-seconds"),
    (["run", "x.toml", "--max-wall-seconds", "nan"], "--max-wall-seconds"),
    (["run", "x.toml", "--max-wall-seconds", "inf"], "--max-wall-seconds"),
    (["sweep", "c.toml", "--workers", "0"], "--workers"),
    (["export", "d", "--format", "vtk", "--step", "-3"], "--step"),
    (["run", "x.toml", "--write-root", ""], "--write-root"),
])
def test_issue25_bad_command_line_counts_are_refused(argv, option, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert f"argument {option}" in err and "Traceback" not in err, err


@pytest.mark.parametrize("text, needle", [
    ('kind = "toy"\n[toy]\nn = ' + "1" * 5000 + "\n", r"line \d"),
    ('kind = "toy"\nx = ' + "[" * 3000 + "]" * 3000 + "\n", "nested too deeply"),
    ('kind = "toy"\nx = ' + "{a = " * 3000 + "1" + "}" * 3000 + "\n", "nested too deeply"),
])
def test_issue25_toml_the_parser_cannot_read_is_a_scenario_error(text, needle, toy_kind, tmp_path):
    """Found while extending the tests: tomllib raises ValueError (more than 4300 digits)
    and RecursionError (deep nesting), not TOMLDecodeError."""
    from grainpress.campaign.sweep import load_campaign

    with pytest.raises(ScenarioError, match=needle):
        sc.parse_scenario(text)
    path = tmp_path / "c.toml"
    path.write_text(text.replace('kind = "toy"', '[base]\nkind = "toy"'))
    with pytest.raises(ScenarioError, match=needle):
        load_campaign(path)
