"""DEM cross-check of the loose-layer drop test: the numbers and figure of the
"DEM cross-check" section of validation/loose_layer.md (tracker issue 6).

    PYTHONPATH=src python validation/loose_layer_dem.py            # ~3-5 min on 2 cores
    PYTHONPATH=src python validation/loose_layer_dem.py --quick    # the two main runs only

Writes validation/figures/loose_layer_dem.json (every number of the section) and
validation/figures/loose_layer_dem.png, and prints the comparison table (markdown).

Cases: corundum 0-40 um (Table 1; the Fig. 2a/b material), H0 = 0.096 m, V0 = 0.767 m/s
(Fig. 2b, Fig. 3d), two initial porosities: 0.62 (Table 1 eps0, tau0 = 0.38 < tau_b =
0.387) and 0.54 (tau0 = 0.46 > tau_cr = 0.45).  DEM: 2000 spheres in the loose column,
the same grain size (N = 2421) in the denser one; chain wave speed 5 a (main) and 10 a
(stiffness sensitivity), seeds 1 (main) and 2 (packing sensitivity).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "src"))

from grainpress.layer.dem_drop import compare, lumped_parameters  # noqa: E402

MATERIAL = "corundum_0_40"
HEIGHT = 0.096
VELOCITY = 0.767
DURATION = 0.12
POROSITIES = (0.62, 0.54)
PROBE_DURATION = 0.1


def run_case(porosity: float, factor: float, diameter: float | None = None, seed: int = 1, n_particles: int = 2000,
             keep_series: bool = False) -> dict:
    """compare() for one case; ``factor`` x the lumped sound speed is the DEM chain wave speed."""
    a = lumped_parameters(MATERIAL, HEIGHT, porosity, VELOCITY).sound_speed
    kw = {"diameter": diameter} if diameter is not None else {"n_particles": n_particles}
    t0 = time.perf_counter()
    out = compare(MATERIAL, HEIGHT, porosity, VELOCITY, duration=DURATION, wave_speed=factor * a, seed=seed,
                  probe_duration=PROBE_DURATION, **kw)
    out["wall_s"] = round(time.perf_counter() - t0, 1)
    out["wave_speed_factor"] = factor
    out["seed"] = seed
    d = out["dem"]
    d["mean_pulse_pressure"] = d["pulse_impulse"] / d["pulse_duration"]
    d["effective_alpha"] = d["mean_pulse_pressure"] / d["weight_pressure"]
    series = out.pop("series")
    if keep_series:
        out["_series"] = series
    return out


def figure(cases: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 7), sharex=True)
    for col, por in enumerate(POROSITIES):
        ax_p, ax_x = axes[0, col], axes[1, col]
        lum_done = False
        for c in cases:
            if c["porosity"] != por or "_series" not in c:
                continue
            s = c["_series"]
            dem = s["dem"]
            w = max(1, int(round(c["dem"]["smooth"] / c["dem"]["setup"]["dt"])))
            p = np.convolve(s["dem_dynamic_pressure"], np.ones(w) / w, mode="same")
            lab = f"DEM, c = {c['wave_speed_factor']:g} a, seed {c['seed']}"
            ax_p.plot(dem.time * 1e3, p / 1e3, lw=0.9, label=lab)
            ax_x.plot(dem.time * 1e3, dem.deformation * 1e3, lw=0.9, label=lab)
            if not lum_done:
                ev = s["lumped"]
                ax_p.plot(ev["time"] * 1e3, ev["total_pressure"] / 1e3, "k-", lw=0.9, label="lumped P = P_g + P_p")
                ax_p.plot(ev["time"] * 1e3, ev["skeleton_pressure"] / 1e3, "k:", lw=0.9, label="lumped skeleton P_p")
                ax_x.plot(ev["time"] * 1e3, ev["deformation"] * 1e3, "k-", lw=0.9, label="lumped X")
                lum_done = True
        tau0 = 1 - por
        ax_p.set_title(f"corundum 0-40, H0 {HEIGHT} m, V0 {VELOCITY} m/s, tau0 = {tau0:.2f}")
        ax_p.set_ylabel("bottom pressure (DEM: less weight M g) [kPa]")
        ax_x.set_ylabel("centroid compression X [mm]")
        ax_x.set_xlabel("time after the stop [ms]")
        if col == 1:
            ax_p.set_ylim(-5, 40)
        ax_p.grid(alpha=0.3)
        ax_x.grid(alpha=0.3)
        ax_p.legend(fontsize=7)
        ax_x.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def table(cases: list[dict]) -> str:
    rows = ["| tau0 | run | peak P [kPa] | first pulse [ms] | impulse / (M V0) | rebound e | X_max [mm] | max tau | frequency [Hz] | pulse spacing [ms] |",
            "|---|---|---|---|---|---|---|---|---|---|"]
    for por in POROSITIES:
        first = True
        for c in cases:
            if c["porosity"] != por:
                continue
            d, lum = c["dem"], c["lumped"]
            if first:
                rows.append(
                    f"| {1 - por:.2f} | lumped ({lum['mode']}) | {lum['peak_pressure'] / 1e3:.1f} (gas {lum['peak_gas_pressure'] / 1e3:.1f}, skeleton {lum['peak_skeleton_pressure'] / 1e3:.1f}) "
                    f"| {lum['pulse_duration'] * 1e3:.2f} | {lum['pulse_impulse'] / lum['momentum_per_area']:.2f} | - | {lum['max_deformation'] * 1e3:.2f} "
                    f"| {lum['max_bulk_density']:.3f} | signal {1 / lum['measured_period']:.1f}; f_l {lum['frequency_l']:.1f} | {lum['measured_period'] * 1e3:.1f} |")
                first = False
            spacing = d["pulse_period"] * 1e3 if math.isfinite(d["pulse_period"]) else float("nan")
            rows.append(
                f"| {1 - por:.2f} | DEM c = {c['wave_speed_factor']:g} a, seed {c['seed']} | {d['peak_pressure'] / 1e3:.1f} | {d['pulse_duration'] * 1e3:.1f} "
                f"| {d['pulse_impulse'] / d['momentum_per_area']:.2f} | {d['restitution_column']:.2f} | {d['max_deformation'] * 1e3:.1f} "
                f"| {d['max_bulk_density']:.3f} | probe {d['probe']['frequency']:.0f} (c_eff {d['probe']['wave_speed']:.1f} m/s = {d['probe']['wave_speed_ratio']:.2f} c_chain); after pulse {d['after_pulse_frequency']:.0f} "
                f"| {spacing:.1f} ({d['n_pulses']} pulses) |")
    return "\n".join(rows)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=str(HERE / "figures"))
    ap.add_argument("--quick", action="store_true", help="only the two main runs (c = 5 a, seed 1)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    plan = [(0.62, 5.0, 1), (0.54, 5.0, 1)]
    if not args.quick:
        plan += [(0.62, 10.0, 1), (0.54, 10.0, 1), (0.62, 5.0, 2), (0.54, 5.0, 2)]
    cases = []
    diameter = None
    for por, factor, seed in plan:
        c = run_case(por, factor, diameter=diameter, seed=seed, keep_series=True)
        diameter = c["dem"]["setup"]["diameter"]  # same grain size for every run
        cases.append(c)
        print(f"tau0 {1 - por:.2f} c {factor:g} a seed {seed}: {c['wall_s']} s, N {c['dem']['setup']['n_particles']}", file=sys.stderr)
    m = cases[0]
    loose, dense = cases[0]["dem"], cases[1]["dem"]
    est = {f"tau0_{1 - c['porosity']:.2f}": {"front": c["dem"]["compaction_front"], "dem_duration": c["dem"]["pulse_duration"],
                                            "dem_mean_pressure": c["dem"]["mean_pulse_pressure"]} for c in cases[:2]}
    doc = {
        "material": MATERIAL, "height": HEIGHT, "impact_velocity": VELOCITY, "duration": DURATION,
        "diameter": m["dem"]["setup"]["diameter"], "load_avg_1min": os.getloadavg()[0],
        "compaction_front_check": est,
        "dense_vs_loose_dem": {"peak_ratio": dense["peak_pressure"] / loose["peak_pressure"],
                               "duration_ratio": dense["pulse_duration"] / loose["pulse_duration"]},
        "cases": [{k: v for k, v in c.items() if k != "_series"} for c in cases],
    }
    (out / "loose_layer_dem.json").write_text(json.dumps(doc, indent=1, default=float))
    figure(cases, out / "loose_layer_dem.png")
    print(table(cases))
    print(json.dumps({"compaction_front_check": est, "dense_vs_loose_dem": doc["dense_vs_loose_dem"]}, indent=1, default=float))


if __name__ == "__main__":
    main()
