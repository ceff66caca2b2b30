"""The claims ledger: every claim of the five papers beside grainpress's value.

``validation/claims.csv`` holds one row per claim (columns :data:`COLUMNS`); this module
reads it, checks it (:func:`problems`) and renders ``validation/README.md`` from it
(:func:`render`), so the page never says more than the ledger::

    python validation/claims.py render     # rewrite validation/README.md from claims.csv
    python validation/claims.py check      # list the rows that break a rule (exit 1 if any)

``tests/test_claims_ledger.py`` runs the check and fails when README.md is stale.

The tolerance column is machine-read: ``rel:X`` (``|ours - paper| <= X |paper|``),
``abs:X`` (``|ours - paper| <= X``) or ``trend``, optionally followed by `` -- `` and the
reason.  A row marked R with a ``rel``/``abs`` tolerance must carry two plain numbers
within it; a row marked NR with one must not (it would then be R).
"""

from __future__ import annotations

import csv
import os
import re
import sys
from collections import Counter
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
LEDGER = HERE / "claims.csv"
README = HERE / "README.md"

COLUMNS = ["paper", "id", "claim", "paper_value", "grainpress_value", "status", "tolerance", "conditions",
           "evidence"]
STATUSES = {
    "R": "reproduced: a number within the row's tolerance of the paper's, or a stated trend that holds in the "
         "same direction beyond the run-to-run (or realisation) scatter, under the paper's conditions or with "
         "the stand-in's effect measured",
    "P": "partly: part of the claim holds (the trend but not the magnitude; one specimen where the paper has "
         "several; only with a stand-in whose effect is not measured; only at another rate); the reason is in "
         "`conditions`",
    "NR": "not reproduced: attempted, and outside the tolerance, or the trend is absent or opposite",
    "NA": "not attempted: no run or analysis made yet",
}
PAPERS = {
    "loose-layer-impact-porosity": ("layer", "loose_layer.md"),
    "dem-coke-triaxial-failure": ("coke", "coke_triaxial.md"),
    "dem-bonded-porous-oedometer": ("bonded", "bonded_oedometer.md"),
    "fem-viscoelastic-lattices": ("visco", "viscoelastic_lattices.md"),
    "fem-neohookean-compaction-friction": ("neo", "neohookean_compaction.md"),
}
_TOL = re.compile(r"^(rel|abs):([0-9.eE+-]+)$")


def load(path: Path = LEDGER) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        if reader.fieldnames != COLUMNS:
            raise ValueError(f"{path}: header {reader.fieldnames} is not {COLUMNS}")
        return list(reader)


def tolerance(text: str) -> tuple[str, float | None]:
    """(``rel``/``abs``/``trend``, X or None) from a tolerance cell."""
    head = text.split(" -- ", 1)[0].strip()
    if head == "trend":
        return "trend", None
    m = _TOL.match(head)
    if not m:
        raise ValueError(f"tolerance {text!r} is not rel:X, abs:X or trend")
    return m.group(1), float(m.group(2))


def _number(text: str) -> float | None:
    try:
        return float(text)
    except ValueError:
        return None


def within(row: dict[str, str]) -> bool | None:
    """Whether the row's two values are within its numeric tolerance (None: not numeric)."""
    kind, x = tolerance(row["tolerance"])
    paper, ours = _number(row["paper_value"]), _number(row["grainpress_value"])
    if kind == "trend" or paper is None or ours is None:
        return None
    bound = x * abs(paper) if kind == "rel" else x
    return abs(ours - paper) <= bound * (1 + 1e-12)


def slug(heading: str) -> str:
    """GitHub's anchor of a markdown heading."""
    s = heading.strip().lower()
    s = re.sub(r"[^\w\- ]", "", s)
    return s.replace(" ", "-")


def anchors(md: Path) -> set[str]:
    found: set[str] = set()
    for line in md.read_text(encoding="utf-8").splitlines():
        m = re.match(r"^#{1,6}\s+(.*)$", line)
        if m:
            base = slug(m.group(1))
            name, n = base, 1
            while name in found:  # GitHub numbers repeated headings
                name, n = f"{base}-{n}", n + 1
            found.add(name)
    return found


def evidence_path(row: dict[str, str]) -> tuple[str, str | None]:
    target = row["evidence"].split(";", 1)[0].strip()
    path, _, anchor = target.partition("#")
    return path, anchor or None


def problems(rows: list[dict[str, str]], root: Path = ROOT) -> list[str]:
    """Every rule a row breaks, as ``id: what``."""
    out = []
    seen: set[str] = set()
    anchor_cache: dict[str, set[str]] = {}
    for r in rows:
        rid = r["id"]
        if rid in seen:
            out.append(f"{rid}: duplicate id")
        seen.add(rid)
        if r["paper"] not in PAPERS:
            out.append(f"{rid}: paper {r['paper']!r} is not one of {sorted(PAPERS)}")
        elif not rid.startswith(PAPERS[r["paper"]][0] + "-"):
            out.append(f"{rid}: id prefix is not {PAPERS[r['paper']][0]}-")
        if r["status"] not in STATUSES:
            out.append(f"{rid}: status {r['status']!r} is not one of {sorted(STATUSES)}")
        if not r["claim"].strip() or not r["paper_value"].strip():
            out.append(f"{rid}: empty claim or paper_value")
        try:
            kind, _ = tolerance(r["tolerance"])
        except ValueError as exc:
            out.append(f"{rid}: {exc}")
            continue
        if r["status"] != "NA" and not r["grainpress_value"].strip():
            out.append(f"{rid}: status {r['status']} without a grainpress_value")
        ok = within(r)
        if r["status"] == "R" and kind != "trend" and ok is not True:
            out.append(f"{rid}: marked R but {r['grainpress_value']!r} is not within {r['tolerance'].split(' -- ')[0]} "
                       f"of {r['paper_value']!r}")
        if r["status"] == "NR" and ok is True:
            out.append(f"{rid}: marked NR but its values are within the tolerance")
        path, anchor = evidence_path(r)
        if not path or not (root / path).exists():
            out.append(f"{rid}: evidence path {path!r} does not exist")
        elif anchor is not None:
            if path not in anchor_cache:
                anchor_cache[path] = anchors(root / path) if path.endswith(".md") else set()
            if anchor not in anchor_cache[path]:
                out.append(f"{rid}: no heading #{anchor} in {path}")
    return out


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def render(rows: list[dict[str, str]]) -> str:
    """validation/README.md: the status rules, the counts per paper, the table."""
    lines = [
        "# Validation: the claims ledger",
        "",
        "<!-- generated by `python validation/claims.py render` from validation/claims.csv; do not edit -->",
        "",
        "Every claim of the five papers in `../shared/papers/` (each number of the text, each trend it states,",
        "each figure and table) is one row of [`claims.csv`](claims.csv), with the paper's value, grainpress's,",
        "the tolerance and its reason, how our value was obtained and the command that regenerates it.  The",
        "pages below give the detail; where a page and the ledger differ, the ledger is the authority.",
        "",
        "## Status rules",
        "",
    ]
    lines += [f"- **{k}**, {v}." for k, v in STATUSES.items()]
    lines += [
        "",
        "Tolerances are `rel:X` (relative), `abs:X` (absolute, the claim's unit) or `trend`; the reason follows",
        "`--`.  `tests/test_claims_ledger.py` checks that every status is one of these, every evidence path",
        "and anchor exists, and every numeric row marked R is within its tolerance.",
        "",
        "## Counts",
        "",
        "| paper | page | R | P | NR | NA | rows |",
        "|---|---|---|---|---|---|---|",
    ]
    total: Counter[str] = Counter()
    for paper, (_, page) in PAPERS.items():
        c = Counter(r["status"] for r in rows if r["paper"] == paper)
        total.update(c)
        lines.append(f"| {paper} | [{page}]({page}) | {c['R']} | {c['P']} | {c['NR']} | {c['NA']} | "
                     f"{sum(c.values())} |")
    lines.append(f"| **all** | | {total['R']} | {total['P']} | {total['NR']} | {total['NA']} | "
                 f"{sum(total.values())} |")
    for paper, (_, page) in PAPERS.items():
        lines += ["", f"## {paper}", "", f"Page: [{page}]({page}).", "",
                  "| id | claim | paper | grainpress | status | tolerance | conditions | evidence |",
                  "|---|---|---|---|---|---|---|---|"]
        for r in rows:
            if r["paper"] == paper:
                path, anchor = evidence_path(r)
                target = os.path.relpath(ROOT / path, HERE) + (f"#{anchor}" if anchor else "")
                link = f"[{path}{'#' + anchor if anchor else ''}]({target})"
                cmd = r["evidence"].split(";", 1)[1].strip() if ";" in r["evidence"] else ""
                lines.append("| " + " | ".join(_cell(x) for x in (
                    r["id"], r["claim"], r["paper_value"], r["grainpress_value"], f"**{r['status']}**",
                    r["tolerance"], r["conditions"])) + f" | {link}" + (f"; `{_cell(cmd)}`" if cmd else "") + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str]) -> int:
    cmd = argv[0] if argv else "check"
    rows = load()
    bad = problems(rows)
    for line in bad:
        print(line, file=sys.stderr)
    if cmd == "render":
        README.write_text(render(rows), encoding="utf-8")
        print(f"wrote {README.relative_to(ROOT)} ({len(rows)} rows)")
    elif cmd != "check":
        print("usage: python validation/claims.py [check|render]", file=sys.stderr)
        return 2
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
