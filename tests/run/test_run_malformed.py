"""Property-based: malformed scenarios end in a ScenarioError naming the field, nothing else.

For the toy kind and every kind registered in ``scenario.KINDS`` when the tests run, a
valid base scenario (the model's defaults, or a shipped example) is broken at random:
wrong types and out-of-range values at random fields (one to three at once), unknown keys
in random tables, a table replaced by a value, a missing or unknown ``kind``, missing
required fields, and TOML syntax errors at random lines.  Each goes through
``parse_scenario`` (TOML text) and ``scenario_from_dict``; a share of them through the
command line entry point ``cli.main`` as well.  Validation only: nothing runs.
"""

from __future__ import annotations

import math
import tomllib
import typing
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


@settings(max_examples=1000, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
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
