"""The coke study with real masses beside the x100 stand-in, over several specimens (issue 21).

Reads the run directories of the ``scenarios/coke/real_mass_s{1,2,3}.toml`` campaigns
(``grainpress sweep``; every complete run of the folders given is used) and writes

* ``validation/figures/coke_real_mass.json``: ``runs`` (one row per run: ``specimen``,
  ``seed``, ``density_scaling``, ``n_particles``, ``initial_porosity``,
  ``peak_sigma3_kpa``, ``peak_strain``, ``plateau_sigma3_kpa``, ``dilatancy_onset_strain``,
  ``max_compaction_strain``, ``wall_s``) and ``groups`` (per specimen and scaling: the mean, standard deviation and
  number of runs of each number);
* ``validation/figures/coke_real_mass.png``: axial stress and volumetric strain against
  axial strain, the mean of each group with its min-max band.

``sigma3`` is the axial stress (the study's notation: the loading direction is 3), the
plateau is the mean axial stress over eps3 > 0.08 (``PLATEAU_FROM``), and the dilatancy onset
is the first zero slope of the volumetric strain (compaction positive) in the shear,
``analysis.series.zero_slope_points`` with a 5-sample moving average, as the page's
single-specimen table has it.  A wiggle of the recorded curve can make that zero early, so
``max_compaction_strain``, the strain at the largest volumetric compaction, is given
beside it::

    python validation/coke_real_mass.py runs/coke-real-mass
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from grainpress.analysis.series import zero_slope_points  # noqa: E402
from grainpress.errors import GrainpressError  # noqa: E402
from grainpress.io import load_run  # noqa: E402

OUT = Path(__file__).parent / "figures"
PLATEAU_FROM = 0.08
SLOPE_WINDOW = 5
PAPER = {"S1": {"plateau_sigma3_kpa": 203.0, "dilatancy_onset_strain": 0.0825},
         "S2": {"peak_sigma3_kpa": 511.0, "dilatancy_onset_strain": 0.067},
         "S3": {"peak_strain": 0.0365}}
NUMBERS = ("initial_porosity", "peak_sigma3_kpa", "peak_strain", "plateau_sigma3_kpa", "dilatancy_onset_strain",
           "max_compaction_strain", "wall_s")


def specimen_of(scenario: dict) -> str:
    """S1 / S2 / S3 from the consolidation pressure and the shear rate (the three tests of
    the study: 100 kPa at 0.05 1/s, 250 kPa at 0.05 1/s, 100 kPa at 0.15 1/s)."""
    stages = scenario["stages"]
    p = next(s["pressure"] for s in stages if s["type"] == "consolidate")
    rate = next(s["strain_rate"] for s in stages if s["type"] == "triaxial")
    if math.isclose(p, 2.5e5, rel_tol=1e-6):
        return "S2"
    return "S3" if rate > 0.1 else "S1"


def shear_rows(series: dict) -> dict[str, np.ndarray]:
    """The rows of the triaxial stages (after the consolidation and the first save)."""
    sel = series["stage"] >= 1
    return {k: np.asarray(v)[sel] for k, v in series.items()}


def run_row(path: Path) -> dict | None:
    run = load_run(path)
    if run.status != "complete":
        return None
    sc = run.scenario_dict
    r = shear_rows(run.series)
    eps, sz, ev = r["eps_z"], r["sigma_z"], r["eps_v"]
    keep = np.concatenate([[True], np.diff(eps) > 0])  # strictly increasing strain for the slope
    i = int(np.argmax(sz))
    zs = zero_slope_points(eps[keep], ev[keep], window=SLOPE_WINDOW)
    onset = float(zs["x"][zs["kind"] == 1][0]) if np.any(zs["kind"] == 1) else None
    plateau = sz[eps > PLATEAU_FROM]
    s = run.summary
    return {"specimen": specimen_of(sc), "seed": int(sc["run"]["seed"]),
            "density_scaling": float(sc["material"]["density_scaling"]), "n_particles": int(s["n_particles"]),
            "initial_porosity": float(s["initial_porosity"]), "peak_sigma3_kpa": float(sz[i]) / 1e3,
            "peak_strain": float(eps[i]),
            "plateau_sigma3_kpa": float(plateau.mean()) / 1e3 if plateau.size else None,
            "dilatancy_onset_strain": onset, "max_compaction_strain": float(eps[int(np.argmax(ev))]),
            "wall_s": run.metadata.get("wall_time_s"),
            "run_dir": str(path), "_curve": (eps, sz, ev)}


def groups(rows: list[dict]) -> list[dict]:
    out = []
    for key in sorted({(r["specimen"], r["density_scaling"]) for r in rows}):
        mine = [r for r in rows if (r["specimen"], r["density_scaling"]) == key]
        g = {"specimen": key[0], "density_scaling": key[1], "n_runs": len(mine), "paper": PAPER.get(key[0], {})}
        for k in NUMBERS:
            v = np.array([r[k] for r in mine if r[k] is not None], float)
            g[k] = {"mean": float(v.mean()) if v.size else None, "sd": float(v.std(ddof=1)) if v.size > 1 else None,
                    "n": int(v.size)}
        out.append(g)
    return out


def figure(rows: list[dict], path: Path) -> None:
    fig, ax = plt.subplots(1, 2, figsize=(11, 4), dpi=100)
    grid = np.linspace(0.0, 0.15, 151)
    for (spec, scale), color in zip(sorted({(r["specimen"], r["density_scaling"]) for r in rows}),
                                    plt.rcParams["axes.prop_cycle"].by_key()["color"] * 4):
        mine = [r["_curve"] for r in rows if (r["specimen"], r["density_scaling"]) == (spec, scale)]
        for j, (ylab, scale_y) in enumerate((("axial stress $\\sigma_3$ [kPa]", 1e-3), ("volumetric strain [-]", 1.0))):
            ys = np.array([np.interp(grid, c[0], c[1 + j] * scale_y, right=np.nan) for c in mine])
            ls = "-" if scale == 1.0 else "--"
            ax[j].plot(grid, np.nanmean(ys, axis=0), ls, color=color,
                       label=f"{spec}, density x{scale:g} ({len(mine)} specimens)")
            ax[j].fill_between(grid, np.nanmin(ys, axis=0), np.nanmax(ys, axis=0), color=color, alpha=0.2, lw=0)
            ax[j].set_ylabel(ylab)
    for a in ax:
        a.set_xlabel("axial strain $\\varepsilon_3$ [-]")
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
    ax[0].axhline(203, color="k", lw=0.6, ls=":")
    ax[0].axhline(511, color="k", lw=0.6, ls=":")
    fig.suptitle("coke triaxial: mean and min-max band over specimens; dotted: the paper's 203 and 511 kPa")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("sweeps", nargs="+", help="campaign output folders (runs/coke-real-mass)")
    ap.add_argument("--name", default="coke_real_mass", help="stem of the JSON and PNG in validation/figures/")
    a = ap.parse_args(argv)
    rows = []
    for folder in a.sweeps:
        for d in sorted(p for p in Path(folder).iterdir() if (p / "metadata.json").is_file()):
            try:
                row = run_row(d)
            except GrainpressError as exc:
                print(f"skipped {d}: {exc}")
                continue
            if row is not None:
                rows.append(row)
    if not rows:
        print("no complete runs")
        return 1
    rows.sort(key=lambda r: (r["specimen"], -r["density_scaling"], r["seed"]))
    OUT.mkdir(exist_ok=True)
    figure(rows, OUT / f"{a.name}.png")
    public = [{k: v for k, v in r.items() if not k.startswith("_") and k != "run_dir"} for r in rows]
    doc = {"runs": public, "groups": groups(rows)}
    (OUT / f"{a.name}.json").write_text(json.dumps(doc, indent=1, allow_nan=False) + "\n", encoding="utf-8")
    for g in doc["groups"]:
        print(json.dumps({k: g[k] for k in ("specimen", "density_scaling", "n_runs", "peak_sigma3_kpa",
                                            "plateau_sigma3_kpa", "dilatancy_onset_strain", "initial_porosity")}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
