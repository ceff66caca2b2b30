"""Helpers of test_run_examples.py: every example scenario at reduced size, in a worker.

:func:`reduce` turns a scenario of ``scenarios/`` into one of a few seconds (fewer
particles, shorter loading, every stage kept) without changing what it exercises:
the engine, the protocol, the figures and the report.  :func:`run_examples` runs a list
of them in order in one process (the coke probes need the states their triaxial tests
save) and returns, per scenario, the problems found (an empty list when it does what it
says): status, strict-JSON summary, series.h5 opening with a plain h5py.File and holding
more than one row of finite values in every plotted column, every saved figure with data
in every visible axes, a progress fraction reaching 100%, the threads actually used.
"""

from __future__ import annotations

import copy
import io
import json
import math
import os
import re
import sys
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "scenarios"
DEFAULT = ROOT / "src" / "grainpress" / "data" / "default.toml"


def scenario_files() -> list[Path]:
    return sorted(SCENARIOS.rglob("*.toml")) + [DEFAULT]


def label(path: Path) -> str:
    return "default.toml" if path == DEFAULT else str(path.relative_to(SCENARIOS))


def reduce(data: dict) -> dict:
    """A few-second version of a scenario dict (see the module docstring)."""
    d = copy.deepcopy(data)
    kind = d["kind"]
    out = d.setdefault("run", {}).setdefault("output", {})
    out.update(record_every={"lab": 100, "dem": 100, "bonded": 20, "fem": 5, "layer": 5}.get(kind, 10),
               snapshot_every=0, vtk=True, report=True, checkpoint_every_seconds=300.0)
    out.pop("checkpoint_every_steps", None)
    if kind == "lab":
        sp = d.setdefault("specimen", {})
        if sp.get("method", "cloud") in ("cloud", "expansion", "deposition"):
            sp["count"] = 40
            sp["porosity"] = min(float(sp.get("porosity", 0.84)), 0.6)
        stages = []
        for st in d.get("stages", []):
            st = dict(st)
            if st["type"] in ("triaxial", "oedometer") and st.get("axial_strain") is not None:
                st["axial_strain"] = round(st["axial_strain"] * 0.05, 6)
                rate = st.get("strain_rate", 0.05)
                st["strain_rate"] = math.copysign(abs(rate) * 4, rate)
            if st["type"] == "consolidate":
                st.update(stress_tol=0.2, unbalanced_tol=0.5, rate_max=2.0)
            if st["type"] in ("hold", "probe"):
                st["max_time"] = 0.002
                if st.get("duration") is not None:
                    st["duration"] = 0.002
            stages.append(st)
        d["stages"] = stages
        if "probe" in d:
            d["probe"].update(duration=0.002, max_time=0.002)
    elif kind == "dem":
        d["particles"]["count"] = 100
        d["end"] = {"duration": 0.02}
    elif kind == "bonded":
        d["specimen"]["n_micro"] = 150
        d["specimen"].pop("n_macro", None)
        d["specimen"]["grow_steps"] = 300
        d["loading"].update(final_strain=0.004, density_scaling=1e4)
        d["loading"].pop("ramp_strain", None)
        # 150 grains around kappa-5 macro-voids have too few close pairs for Table II's
        # bond coordination at the default gap
        d.setdefault("bonds", {})["gap"] = max(float(d["bonds"].get("gap", 0.05)), 0.3)
    elif kind == "fem":
        g, load = d.setdefault("geometry", {}), d.setdefault("loading", {})
        t = g.get("type", "box")
        g["n_triangles"] = 24
        if t == "box":
            g.update(n_particles=12, packing_fraction=0.6)
            load.update(target_packing_fraction=0.64, wall_velocity=load.get("wall_velocity", 0.035) * 10)
        elif t == "random_periodic":
            g["n_particles"] = 6
            load["target_strain"] = 0.04
        else:
            load["target_strain"] = 0.04
            if t == "disk_between_plates":
                load["wall_velocity"] = load.get("wall_velocity", 0.2) * 5
    elif kind == "layer":
        d.setdefault("simulation", {})["duration"] = 0.01
    return d


def reduced_key(data: dict) -> str:
    """The reduced scenario without its run name: files with the same key (a study's
    full-size and small variant) run identically once reduced, so one run checks both."""
    d = reduce(data)
    d["run"].pop("name", None)
    return json.dumps(d, sort_keys=True)


def _strict_json(text: str):
    def refuse(name):
        raise ValueError(f"not strict JSON: {name}")

    return json.loads(text, parse_constant=refuse)


class _FigureLog:
    """Wraps Figure.savefig: for every figure saved, the visible axes without data."""

    def __init__(self):
        import matplotlib

        matplotlib.use("Agg")
        from matplotlib.figure import Figure

        self.saved: dict[str, list[str]] = {}
        self._orig = Figure.savefig
        log = self

        def savefig(fig, fname, *args, **kwargs):
            log.saved[Path(str(fname)).name] = log.empty_axes(fig)
            return log._orig(fig, fname, *args, **kwargs)

        Figure.savefig = savefig

    @staticmethod
    def empty_axes(fig) -> list[str]:
        import numpy as np

        empty = []
        for ax in fig.axes:
            if not ax.get_visible():
                continue
            points = 0
            for line in ax.get_lines():
                x, y = (np.asarray(v, dtype=float) for v in line.get_data())
                n = min(x.size, y.size)
                points = max(points, int((np.isfinite(x[:n]) & np.isfinite(y[:n])).sum()))
            for coll in ax.collections:
                off = np.asarray(coll.get_offsets(), dtype=float).reshape(-1, 2)
                points = max(points, int(np.isfinite(off).all(axis=1).sum()))
            points = max(points, len(ax.images) * 2, len(ax.patches))
            if points < 2:
                empty.append(ax.get_title() or f"axes {fig.axes.index(ax)}")
        return empty


def check_run(run_dir: Path, saved: dict[str, list[str]], progress_text: str) -> list[str]:
    """The problems of one finished reduced run (empty: it does what it says)."""
    import h5py
    import numpy as np

    from grainpress.report.figures import series_panels

    problems = []
    md = json.loads((run_dir / "metadata.json").read_text())
    if md.get("status") != "complete":
        return [f"status {md.get('status')}: {md.get('error')}"]
    try:
        _strict_json((run_dir / "summary.json").read_text())
    except ValueError as exc:
        problems.append(f"summary.json: {exc}")
    _strict_json((run_dir / "metadata.json").read_text())
    if md.get("threads") != 1 or any(s.get("threads") != 1 for s in md.get("sessions", [])):
        problems.append(f"threads recorded {md.get('threads')} for a small system on the one-thread path")
    with h5py.File(run_dir / "series.h5", "r") as f:  # plainly, after a clean run
        group = f["series"]
        columns = [c.decode() if isinstance(c, bytes) else str(c) for c in group.attrs["columns"]]
        series = {c: group[c][...] for c in columns}
    n = len(series.get("step", []))
    if n < 2:
        problems.append(f"series.h5 has {n} rows")
    panels = series_panels(series)
    if not panels["plotted"]:
        problems.append("series.png: no column to plot")
    for c in panels["plotted"] + ["time"]:
        if np.isfinite(series[c]).sum() < min(2, n):
            problems.append(f"series column {c}: fewer than 2 finite values")
    figures = list(md.get("figures", [])) + ["series.png"]
    if md.get("figure_error"):
        problems.append(f"figure error: {md['figure_error']}")
    for name in figures:
        if not (run_dir / name).is_file():
            problems.append(f"{name}: not written")
        elif name not in saved:
            problems.append(f"{name}: not drawn by this run")
        elif saved[name]:
            problems.append(f"{name}: axes without data: {saved[name]}")
    report = (run_dir / "report.md").read_text() if (run_dir / "report.md").is_file() else ""
    if "series.png" not in report or any(f"({name})" not in report for name in md.get("figures", [])):
        problems.append("report.md does not show every figure")
    fractions = [float(x) for x in re.findall(r"(\d+\.\d)% ETA", progress_text)]
    if not fractions or fractions[-1] != 100.0 or min(fractions) < 0 or max(fractions) > 100:
        problems.append(f"progress: no fraction reaching 100% (saw {fractions[:3]}...{fractions[-3:]})")
    return problems


def run_examples(paths: list[str], workdir: str) -> dict[str, dict]:
    """Run the scenario files ``paths`` (in this order) reduced, in ``workdir`` (the
    current directory and write root, where the coke probes find the saved states)."""
    os.environ.setdefault("NUMBA_NUM_THREADS", "2")
    os.chdir(workdir)
    from grainpress import runner
    from grainpress.paths import write_root

    figures = _FigureLog()
    results = {}
    for p in map(Path, paths):
        name = label(p)
        t0 = time.monotonic()
        out = Path(workdir) / "out" / name.replace("/", "__").removesuffix(".toml")
        figures.saved.clear()
        stream = io.StringIO()
        progress = runner.Progress(name, stream=stream, tty=False, interval=0.0)
        try:
            data = reduce(tomllib.loads(p.read_text(encoding="utf-8")))
            with write_root(workdir):
                runner.run(data, out, progress=progress, handle_signals=False)
            problems = check_run(out, dict(figures.saved), stream.getvalue())
        except Exception as exc:  # reported per scenario, not as the end of the test
            problems = [f"{type(exc).__name__}: {exc}"]
        results[name] = {"problems": problems, "seconds": time.monotonic() - t0}
        print(f"{time.monotonic() - t0:6.2f} s {name} {problems or 'ok'}", file=sys.stderr, flush=True)
    return results
