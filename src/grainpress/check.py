"""``grainpress check``: a few-second regression set, like YADE's check tests.

Each case is a small scenario shipped in ``grainpress/data/check/`` and a set of summary
values stored in ``grainpress/data/check/reference.json``::

    {"cases": {"CASE": {"scenario": "CASE.toml",
                        "values": {"KEY": {"value": 1.23, "rtol": 1e-6, "spread": 2e-8},
                                   "MODE": {"value": "x"}}}}}

A case is run in memory (no run directory): the engine is built from the scenario and
advanced until it is finished, then each stored value is compared with
``engine.summary()[KEY]``: numbers within ``rtol`` (relative, with ``atol`` as floor),
strings and integers exactly.

The tolerances are measured, not guessed.  The DEM kernels are compiled for the CPU they
run on (FMA contraction, vector width), so a chaotic run follows another trajectory on
another CPU; whatever the source of the first one-ulp difference, the chaos amplifies it
at the same rate, so the spread between *builds* on one machine is the spread to expect
between machines.  ``update_reference()`` runs every case in a subprocess for each build
of :data:`BUILDS` (host CPU, ``NUMBA_CPU_NAME=generic`` without FMA, and both at
``NUMBA_OPT=1``), stores the host value, the measured relative ``spread`` and
``rtol = max(SAFETY x spread, DEFAULT_RTOL)``; an integer that differs between builds is
stored as a number with ``atol = SAFETY x`` its spread.  So the set passes on any CPU,
and a change in the physics (which moves values by far more than round-off grows to in a
few-second case) still fails.  ``tests/test_check.py`` runs the set under the host build,
and CI runs the whole suite a second time under ``NUMBA_CPU_NAME=generic``.  After an
intended change of results (about six minutes, four compilations)::

    python -c "from grainpress.check import update_reference; update_reference()"
"""

from __future__ import annotations

import importlib.resources
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .errors import GrainpressError
from .scenario import parse_scenario

DEFAULT_RTOL = 1e-6
SAFETY = 20.0
#: name -> environment of one build of the numba kernels; each gets its own cache folder
BUILDS: dict[str, dict[str, str]] = {
    "host": {},
    "generic": {"NUMBA_CPU_NAME": "generic"},
    "host-O1": {"NUMBA_OPT": "1"},
    "generic-O1": {"NUMBA_CPU_NAME": "generic", "NUMBA_OPT": "1"},
}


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


def summaries_in_build(env: dict[str, str], cache_dir: str) -> dict[str, dict[str, Any]]:
    """Every case's summary, computed in a fresh interpreter with ``env`` added to the
    environment and numba's cache in ``cache_dir`` (so builds never share compiled code)."""
    code = ("import json, sys; from grainpress.check import load_reference, run_case, _check_dir; "
            "print(json.dumps({n: run_case(_check_dir() / c['scenario']) for n, c in load_reference().items()}, "
            "default=float))")
    full = dict(os.environ, **env, NUMBA_CACHE_DIR=cache_dir)
    out = subprocess.run([sys.executable, "-c", code], env=full, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def stored_values(per_build: dict[str, dict[str, Any]], keys: list[str]) -> dict[str, Any]:
    """The stored values of one case from its summaries in several builds (the first is the
    reference build): measured spread, tolerance ``SAFETY`` x spread."""
    ref, *others = per_build.values()
    values = {}
    for k in keys:
        v = ref[k]
        if isinstance(v, bool) or isinstance(v, str):
            values[k] = {"value": v}
            continue
        dev = max((abs(float(b[k]) - float(v)) for b in others), default=0.0)
        if isinstance(v, int) and dev == 0:
            values[k] = {"value": v}
            continue
        spread = dev / abs(float(v)) if v else dev
        entry = {"value": float(v), "spread": spread, "rtol": max(SAFETY * spread, DEFAULT_RTOL)}
        if isinstance(v, int):  # a count that differs between builds: an absolute band
            entry["atol"] = SAFETY * dev
        values[k] = entry
    return values


def update_reference(keys_per_case: dict[str, list[str]] | None = None,
                     builds: dict[str, dict[str, str]] | None = None) -> Path:
    """Re-run every case in every build and store the reference build's values with the
    measured spread and tolerance (same keys as before, or those given)."""
    path = _check_dir() / "reference.json"
    cases = load_reference(path)
    builds = builds or BUILDS
    with tempfile.TemporaryDirectory() as tmp:
        results = {b: summaries_in_build(env, os.path.join(tmp, b)) for b, env in builds.items()}
    for name, case in cases.items():
        keys = (keys_per_case or {}).get(name, list(case["values"]))
        case["values"] = stored_values({b: r[name] for b, r in results.items()}, keys)
    path.write_text(json.dumps({"builds": builds, "safety": SAFETY, "cases": cases}, indent=2) + "\n",
                    encoding="utf-8")
    return path
