"""The claims ledger (validation/claims.csv): valid statuses, existing evidence, numeric R
rows within their tolerance, every paper covered, and validation/README.md rendered from it."""

import importlib.util
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("claims", ROOT / "validation" / "claims.py")
claims = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(claims)


@pytest.fixture(scope="module")
def rows():
    return claims.load()


def test_ledger_breaks_no_rule(rows):
    assert claims.problems(rows) == []


def test_every_paper_has_its_claims(rows):
    papers = {p.stem for p in (ROOT.parent / "shared" / "papers").glob("*.txt")} or set(claims.PAPERS)
    assert papers <= set(claims.PAPERS)
    for paper in claims.PAPERS:
        mine = [r for r in rows if r["paper"] == paper]
        assert len(mine) >= 20, paper  # every figure, table and stated number: 39-55 rows today


def test_readme_is_rendered_from_the_ledger(rows):
    assert (ROOT / "validation" / "README.md").read_text(encoding="utf-8") == claims.render(rows), \
        "validation/README.md is stale: run python validation/claims.py render"


def test_each_page_states_the_ledger_counts(rows):
    """Each page's status section gives the same R/P/NR/NA counts as the ledger."""
    for paper, (_, page) in claims.PAPERS.items():
        text = (ROOT / "validation" / page).read_text(encoding="utf-8")
        section = text.split("## Status against the claims ledger", 1)[1].split("\n## ", 1)[0]
        section = " ".join(section.split())  # counts may wrap across lines
        for status in claims.STATUSES:
            n = sum(r["paper"] == paper and r["status"] == status for r in rows)
            assert re.search(rf"\*\*{n} {status}\*\*", section), f"{page}: '**{n} {status}**' missing"


def _row(**kw):
    r = dict(paper="dem-coke-triaxial-failure", id="coke-99", claim="c", paper_value="100", grainpress_value="104",
             status="R", tolerance="rel:0.05 -- read off a figure", conditions="x",
             evidence="validation/coke_triaxial.md")
    r.update(kw)
    return r


@pytest.mark.parametrize("bad,needle", [
    (dict(status="OK"), "status"),
    (dict(grainpress_value="106"), "not within"),
    (dict(grainpress_value="about 104"), "not within"),
    (dict(status="NR"), "marked NR"),
    (dict(tolerance="5 %"), "tolerance"),
    (dict(evidence="validation/nowhere.md; run"), "does not exist"),
    (dict(evidence="validation/coke_triaxial.md#no-such-heading"), "no heading"),
    (dict(id="neo-01"), "prefix"),
    (dict(status="P", grainpress_value=""), "without a grainpress_value"),
])
def test_checker_catches_each_broken_rule(bad, needle):
    assert claims.problems([_row()]) == []
    found = claims.problems([_row(**bad)])
    assert len(found) == 1 and needle in found[0], found


def test_tolerances_are_read_as_stated():
    assert claims.within(_row(paper_value="-13", grainpress_value="-12.5", tolerance="abs:0.5")) is True
    assert claims.within(_row(paper_value="-13", grainpress_value="-12.4", tolerance="abs:0.5")) is False
    assert claims.within(_row(tolerance="trend")) is None
    assert claims.slug("Fig. 2: the three modes (`scenarios/layer`)") == "fig-2-the-three-modes-scenarioslayer"
