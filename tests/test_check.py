"""``grainpress check``: the stored regression cases pass, and a changed value is caught."""

import pytest

from grainpress import cli
from grainpress.check import compare, load_reference


def test_check_cases_pass(capsys):
    assert cli.main(["check"]) == 0
    out = capsys.readouterr().out
    assert "0 failed" in out
    assert len(load_reference()) >= 2


def test_compare_catches_changes():
    values = {"p": {"value": 100.0, "rtol": 1e-6}, "mode": {"value": "elastic"}}
    assert compare({"p": 100.00001, "mode": "elastic"}, values) == []
    bad = compare({"p": 100.1, "mode": "single_collision"}, values)
    assert len(bad) == 2 and bad[0].startswith("p:") and bad[1].startswith("mode:")
    assert compare({"mode": "elastic"}, values) == ["p: missing from the summary"]


def test_unknown_case_is_a_clear_error(capsys):
    assert cli.main(["check", "no_such_case"]) == 2
    assert "unknown case" in capsys.readouterr().err


def test_tolerances_come_from_the_measured_spread():
    """A value that differs between builds gets SAFETY x its relative spread (floored at
    the default), a count that differs an absolute band, exact values stay exact."""
    from grainpress.check import DEFAULT_RTOL, SAFETY, stored_values

    builds = {"host": {"e": 100.0, "n": 145, "mode": "x", "p": 0.5},
              "generic": {"e": 100.001, "n": 147, "mode": "x", "p": 0.5}}
    v = stored_values(builds, ["e", "n", "mode", "p"])
    assert v["e"]["value"] == 100.0 and v["e"]["spread"] == pytest.approx(1e-5)
    assert v["e"]["rtol"] == pytest.approx(SAFETY * 1e-5)
    assert v["n"] == {"value": 145.0, "spread": pytest.approx(2 / 145), "rtol": pytest.approx(SAFETY * 2 / 145),
                      "atol": SAFETY * 2}
    assert v["mode"] == {"value": "x"}
    assert v["p"]["spread"] == 0.0 and v["p"]["rtol"] == DEFAULT_RTOL


def test_stored_tolerances_still_catch_a_change_of_physics():
    """The set stays a regression test: every stored number is held to 1e-4 or better
    (a chaotic case whose builds drift further apart must be shortened, not loosened)."""
    for name, case in load_reference().items():
        for key, spec in case["values"].items():
            assert spec.get("rtol", 0.0) <= 1e-4 and "atol" not in spec, (name, key, spec)
