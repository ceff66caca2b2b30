"""Reproduce the loose-layer paper's figures and numbers (the content of validation/loose_layer.md).

    PYTHONPATH=src python -m grainpress.layer.validation [--out validation/figures]

writes ``loose_layer_fig2.png`` (Fig. 2 a-c from scenarios/layer/*.toml),
``loose_layer_fig3d_<material>.png`` (Fig. 3d, frequency versus initial bulk density),
``loose_layer_modes.png`` (mode diagram) and prints the numbers as one JSON document.
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..scenario import load_scenario
from .figures import plot_fig2, plot_frequency_ratio, plot_mode_diagram
from .materials import material
from .model import (
    LayerParameters,
    alpha12_eq3,
    critical_layer_height,
    critical_velocity_critical_density,
    critical_velocity_elastic,
    frequency_ratio_eq15,
    simulate,
    velocity_reaching,
)
from .sweep import simulate_modes

REPO = Path(__file__).resolve().parents[3]
FIG2 = (("a", "fig2a_single_collision"), ("b", "fig2b_multiple_collisions"), ("c", "fig2c_primarily_impact"))


def table_params(name: str, porosity: float, height: float, velocity: float, relaxation_time=None, alpha12=None):
    m = material(name)
    return LayerParameters(
        height=height, porosity=porosity, particle_density=m.particle_density, alpha1=m.alpha1, alpha2=m.alpha2,
        tau_b=m.tau_b, tau_cr=m.tau_cr, tau_max=m.tau_max,
        relaxation_time=m.tau_v() if relaxation_time is None else relaxation_time,
        impact_velocity=velocity, alpha12=alpha12,
    )


def fig2(out: Path) -> dict:
    cases, numbers = [], {}
    for label, name in FIG2:
        engine = load_scenario(REPO / "scenarios" / "layer" / f"{name}.toml").build()
        s = engine.summary()
        cases.append((f"Fig. 2{label}", engine.params, engine.series, engine.solution.mode))
        numbers[label] = {k: s[k] for k in ("mode", "n_collisions", "impact_velocity", "bulk_density", "omega0",
                                             "available_deformation_B", "max_deformation", "max_total_pressure",
                                             "max_gas_pressure", "max_skeleton_pressure", "measured_frequency_ratio",
                                             "frequency_ratio_eq15", "time_plastic_end")}
        numbers[label]["relaxation_time"] = engine.params.relaxation_time
    plot_fig2(cases, out / "loose_layer_fig2.png")
    return numbers


def fig3d(out: Path, name: str, height: float, velocity=0.767, relaxation_time=2e-4, n=40) -> dict:
    m = material(name)
    tau = np.linspace(m.tau_min + 0.002, m.tau_max - 0.002, n)
    maxima, first, initial_law, modes = [], [], [], []
    for t in tau:
        s = simulate(table_params(name, 1 - t, height, velocity, relaxation_time), 1.0)
        maxima.append(s.measured_frequency_ratio)
        first.append(s.params.period_l / s.first_compression_period)
        modes.append(s.mode)
        if m.tau_b < t < m.tau_cr:
            a12 = float(alpha12_eq3(t, m.alpha1, m.alpha2, m.tau_b, m.tau_cr))
            si = simulate(table_params(name, 1 - t, height, velocity, relaxation_time, alpha12=a12), 1.0)
            initial_law.append(si.measured_frequency_ratio)
        else:
            initial_law.append(maxima[-1])
    maxima, first, initial_law = map(np.array, (maxima, first, initial_law))
    eq15 = frequency_ratio_eq15(tau, m.tau_b, m.tau_cr)
    plot_frequency_ratio(tau, maxima, m.tau_b, m.tau_cr, out / f"loose_layer_fig3d_{name}.png",
                         title=f"{name}, H0 = {height} m, V0 = {velocity} m/s, tau_v = {relaxation_time} s",
                         ratio_first=first)

    def dev(r, sel):
        d = r[sel] / eq15[sel] - 1.0
        d = d[np.isfinite(d)]
        return [round(float(d.min()), 4), round(float(d.max()), 4)] if d.size else None

    below, mid, above = tau < m.tau_b, (tau > m.tau_b) & (tau < m.tau_cr), tau > m.tau_cr
    elastic = below & (np.array(modes) == "elastic")
    return {
        "material": name, "height": height, "velocity": velocity, "relaxation_time": relaxation_time,
        "deviation_from_eq15_signal": {"below_tau_b_elastic_runs": dev(maxima, elastic), "below_tau_b": dev(maxima, below), "transition": dev(maxima, mid), "above_tau_cr": dev(maxima, above)},
        "deviation_from_eq15_first_vibration": {"below_tau_b": dev(first, below), "transition": dev(first, mid), "above_tau_cr": dev(first, above)},
        "deviation_from_eq15_signal_alpha12_initial": {"transition": dev(initial_law, mid)},
        "elastic_runs_below_tau_b": int(np.sum(elastic)),
        "modes": dict(zip([round(float(t), 4) for t in tau], modes)),
        "runs_below_tau_b": int(np.sum(below)),
    }


def worked_numbers() -> dict:
    out = {}
    for label, tau_v in (("tau_v_1e-4", 1e-4), ("tau_v_stokes", None)):
        p = table_params("ash", material("ash").porosity_loose, 0.1, 1.0, tau_v)
        out[label] = {
            "relaxation_time": p.relaxation_time, "omega0": p.omega0, "beta": p.beta, "B": p.B, "B_cr": p.B_cr,
            "V2_cr_eq5": critical_velocity_elastic(p), "V2_cr_model": velocity_reaching(p, p.B),
            "V3_cr_eq13": critical_velocity_critical_density(p), "V3_cr_model_ramp": velocity_reaching(p, p.B_cr),
            "V3_cr_model_alpha2": velocity_reaching(replace(p, alpha12=p.alpha2), p.B_cr),
            "H3_cr_eq14_V0_1": critical_layer_height(p),
            "gas_spring_velocity_omega0_B_cr": p.omega0 * p.B_cr,
        }
    c = material("corundum_40_50")
    out["paper_pair_from_table_b_cr"] = {
        "material": "corundum_40_50", "alpha2_times_table_b_cr": c.alpha2 * c.table_b_cr,
        "V3": math.sqrt(2 * c.alpha2 * 9.81 * c.table_b_cr * 0.1), "H3_V0_1": 1.0 / (2 * c.alpha2 * 9.81 * c.table_b_cr),
        "paper_alpha2_db_from_V3": 6.5**2 / (2 * 9.81 * 0.1), "paper_alpha2_db_from_H3": 1.0 / (2 * 9.81 * 2.35e-3),
    }
    return out


def modes(out: Path, name="ash", height=0.1, relaxation_time=2e-4, n=100) -> dict:
    m = material(name)
    drop = np.geomspace(0.002, 0.32, n)
    tau = np.linspace(m.tau_min, m.tau_max, n)
    hh, tt = np.meshgrid(drop, tau, indexing="ij")
    res = simulate_modes(m, height, 1.0 - tt, np.sqrt(2 * 9.81 * hh), relaxation_time=relaxation_time)

    def boundary(fn):
        vals = []
        for t in tau:
            v = fn(table_params(name, 1 - t, height, 1.0, relaxation_time))
            vals.append(v * v / (2 * 9.81) if math.isfinite(v) and v > 0 else math.nan)
        return np.array(vals)

    plot_mode_diagram(drop, tau, res["mode"], m.tau_b, m.tau_cr, out / "loose_layer_modes.png",
                      title=f"{name}, H0 = {height} m, tau_v = {relaxation_time} s (drop height 0.002-0.32 m as in the tests)",
                      h_elastic=boundary(critical_velocity_elastic), h_critical=boundary(critical_velocity_critical_density))
    # agreement of the elastic / plastic boundary with eq. (5): fraction of grid runs on the
    # correct side of h''_cr = V''_cr^2 / (2 g)
    h5 = boundary(critical_velocity_elastic)[None, :]
    below_tau_b = (tt < m.tau_b) & np.isfinite(h5)
    predicted_elastic = hh < h5
    agree = np.mean((res["mode"] == 0)[below_tau_b] == predicted_elastic[below_tau_b])
    return {"runs": int(res["mode"].size), "eq5_boundary_agreement": float(agree),
            "counts": {k: int(np.sum(res["mode"] == i)) for i, k in enumerate(("elastic", "single_collision", "multiple_collisions", "primarily_impact"))}}


def main(argv=None):
    ap = argparse.ArgumentParser(description="loose-layer validation figures and numbers")
    ap.add_argument("--out", default=str(REPO / "validation" / "figures"))
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    result = {
        "fig2": fig2(out),
        "fig3d": [fig3d(out, "ash", 0.1), fig3d(out, "cinders", 0.051)],
        "worked_numbers": worked_numbers(),
        "modes": modes(out),
    }
    print(json.dumps(result, indent=1, default=float))


if __name__ == "__main__":
    main()
