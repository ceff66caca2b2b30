"""``grainpress check``: a few-second regression set, like YADE's check tests.

Each case is a small scenario shipped in ``grainpress/data/check/`` and a set of summary
values stored in ``grainpress/data/check/reference.json``::

    {"cases": {"CASE": {"scenario": "CASE.toml",
                        "values": {"KEY": {"value": 1.23, "rtol": 1e-6}, "MODE": {"value": "x"}}}}}

A case is run in memory (no run directory): the engine is built from the scenario and
advanced until it is finished, then each stored value is compared with
``engine.summary()[KEY]``: numbers within ``rtol`` (relative, with ``atol`` as floor),
strings and integers exactly.  The stored tolerances are regression tolerances, not
physics tolerances: they absorb round-off differences between NumPy/SciPy/LLVM builds
(1e-6 relative by default), so a change in the physics shows as a failure.

``update_reference()`` re-runs every case and rewrites the stored values (a developer's
step after an intended change of results, reviewed in the diff).
"""

from __future__ import annotations

import importlib.resources
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .errors import GrainpressError
from .scenario import parse_scenario

DEFAULT_RTOL = 1e-6


@dataclass
class CaseResult:
    name: str
    passed: bool
    wall_s: float
    mismatches: list[str]


def _check_dir() -> Path:
    return Path(str(importlib.resources.files("grainpress").joinpath("data", "check")))


def load_reference(path: Path | None = None) -> dict[str, Any]:
    path = path or _check_dir() / "reference.json"
    if not path.is_file():
        raise GrainpressError(f"check: reference file {str(path)!r} is missing")
    return json.loads(path.read_text(encoding="utf-8"))["cases"]


def run_case(scenario_file: Path, max_steps: int = 10_000_000) -> dict[str, Any]:
    """Build the case's engine, run it to the end in memory, return its summary."""
    scenario = parse_scenario(scenario_file.read_text(encoding="utf-8"), source=scenario_file.name)
    engine = scenario.build()
    done = 0
    while not engine.finished:
        n = engine.advance(100_000)
        done += n
        if n == 0 or done > max_steps:
            raise GrainpressError(f"check: case {scenario_file.name} did not finish within {max_steps} steps")
    return engine.summary()


def compare(summary: dict[str, Any], values: dict[str, dict[str, Any]]) -> list[str]:
    """Mismatches between ``summary`` and the stored ``values`` (empty when all agree)."""
    bad = []
    for key, spec in values.items():
        want = spec["value"]
        if key not in summary:
            bad.append(f"{key}: missing from the summary")
            continue
        got = summary[key]
        if isinstance(want, float):
            rtol = float(spec.get("rtol", DEFAULT_RTOL))
            atol = float(spec.get("atol", 0.0))
            if not (isinstance(got, (int, float)) and math.isclose(float(got), want, rel_tol=rtol, abs_tol=atol)):
                bad.append(f"{key}: got {got!r}, stored {want!r} (rtol {rtol:g})")
        elif got != want:
            bad.append(f"{key}: got {got!r}, stored {want!r}")
    return bad


def run_checks(names: list[str] | None = None, out=print) -> list[CaseResult]:
    """Run the stored cases (all, or those named) and print one line per case."""
    cases = load_reference()
    if names:
        unknown = sorted(set(names) - set(cases))
        if unknown:
            raise GrainpressError(f"check: unknown case(s) {', '.join(unknown)}; allowed: {', '.join(sorted(cases))}")
        cases = {k: cases[k] for k in names}
    results = []
    for name, case in cases.items():
        t0 = time.perf_counter()
        summary = run_case(_check_dir() / case["scenario"])
        bad = compare(summary, case["values"])
        res = CaseResult(name, not bad, time.perf_counter() - t0, bad)
        results.append(res)
        out(f"{'ok  ' if res.passed else 'FAIL'} {name} ({res.wall_s:.2f} s)")
        for line in bad:
            out(f"       {line}")
    n_fail = sum(not r.passed for r in results)
    out(f"{len(results) - n_fail} passed, {n_fail} failed")
    return results


def update_reference(keys_per_case: dict[str, list[str]] | None = None) -> Path:
    """Re-run every case and store its current values (same keys as before, or those given)."""
    path = _check_dir() / "reference.json"
    cases = load_reference(path)
    for name, case in cases.items():
        summary = run_case(_check_dir() / case["scenario"])
        keys = (keys_per_case or {}).get(name, list(case["values"]))
        case["values"] = {k: ({"value": float(summary[k]), "rtol": case["values"].get(k, {}).get("rtol", DEFAULT_RTOL)}
                              if isinstance(summary[k], float) else {"value": summary[k]}) for k in keys}
    path.write_text(json.dumps({"cases": cases}, indent=2) + "\n", encoding="utf-8")
    return path
