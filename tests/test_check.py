"""``grainpress check``: the stored regression cases pass, and a changed value is caught."""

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
