"""Reproduce the loose-layer paper's figures and numbers (the content of validation/loose_layer.md).

    PYTHONPATH=src python -m grainpress.layer.validation [PART ...] [--out validation/figures]

PART is any of ``fig2 fig3d worked modes fig3bc fig4 table1 tauvp transition tauv`` (default:
all of them).  Each part draws its figure into ``--out`` and writes its numbers to
``loose_layer_<part>.json`` there; the numbers of the parts run are also printed as one JSON
document.

* ``fig2``: Fig. 2 a-c from scenarios/layer/*.toml (``loose_layer_fig2.png``)
* ``fig3d``: Fig. 3d, omega_c/omega_l against tau0, the six Table 1 materials (``loose_layer_fig3d.png``)
* ``worked``: V''_cr, V'''_cr and H'''_cr (eqs. 5, 13, 14), the latter two for every Table 1 row
* ``modes``: mode diagram, drop height x tau0 (``loose_layer_modes.png``)
* ``fig3bc``: Figs. 3b/3c, peaks of P, P_g, P_p of the first pulse against tau0 (``loose_layer_fig3bc.png``)
* ``fig4``: Fig. 4, gas pressure against deformation (``loose_layer_fig4.png``)
* ``table1``: Table 1, the computed eps_b against the measured eps_b*
* ``tauvp``: the single/multiple collision boundary tau_vp of eq. (12) against tau_b
* ``transition``: eq. (15) between tau_b and tau_cr against the two-phase closed form (``loose_layer_transition.png``)
* ``tauv``: the Fig. 2 modes and the Fig. 3d plateau against tau_v (``loose_layer_tauv.png``)
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..errors import ScenarioError
from ..scenario import load_scenario
from . import analysis as an
from .figures import (
    plot_fig2,
    plot_fig3d_panels,
    plot_frequency_ratio,
    plot_gas_loops,
    plot_mode_diagram,
    plot_pressure_components,
    plot_relaxation_time,
    plot_transition,
)
from .materials import TABLE1, material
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
#: layer height of each material's runs: the paper's Fig. 2 (cinders 0.051 m, corundum 0.096 m)
#: and its worked numbers (ash 0.1 m)
HEIGHTS = {"cinders": 0.051, "ash": 0.1, "corundum_0_40": 0.096, "corundum_40_50": 0.096,
           "corundum_100_125": 0.096, "corundum_125_160": 0.096}
V0_FIG3 = 0.767  #: collision velocity of Fig. 3 (and Fig. 2b, 2c) [m/s]
V0_TABLE = 0.77  #: Table 1 footnote: eps_b* determined for V0 = 0.77 m/s
TAU_V = 2e-4  #: the relaxation time tuned for Fig. 2b (the paper gives none) [s]
FIG2_MATERIAL = {"a": "corundum_0_40", "b": "corundum_0_40", "c": "cinders"}


def table_params(name: str, porosity: float, height: float, velocity: float, relaxation_time=None, alpha12=None):
    m = material(name)
    return LayerParameters(
        height=height, porosity=porosity, particle_density=m.particle_density, alpha1=m.alpha1, alpha2=m.alpha2,
        tau_b=m.tau_b, tau_cr=m.tau_cr, tau_max=m.tau_max,
        relaxation_time=m.tau_v() if relaxation_time is None else relaxation_time,
        impact_velocity=velocity, alpha12=alpha12,
    )


def _range(values) -> list | None:
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return [round(float(v.min()), 4), round(float(v.max()), 4)] if v.size else None


def _clean(obj):
    """JSON-ready: NaN and inf as null, numpy scalars and arrays as Python numbers and lists."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        x = float(obj)
        return x if math.isfinite(x) else None
    return obj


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


def fig3d(out: Path, name: str, height: float, velocity=V0_FIG3, relaxation_time=TAU_V, n=40, plot=True) -> dict:
    """Fig. 3d for one material: omega_c/omega_l against tau0 (signal and first vibration) and eq. (15).

    Eq. (15) is read two ways: the printed one (the line from tau_b) and the text's form before
    tau_vp is replaced by tau_b (the line from the model's tau_vp, the single/multiple boundary).
    """
    m = material(name)
    tau = np.linspace(m.tau_min + 0.002, m.tau_max - 0.002, n)
    maxima, first, initial_law, modes, structural, dt_pl_share = [], [], [], [], [], []
    for t in tau:
        s = simulate(table_params(name, 1 - t, height, velocity, relaxation_time), 1.0)
        maxima.append(s.measured_frequency_ratio)
        first.append(s.params.period_l / s.first_compression_period)
        modes.append(s.mode)
        if s.mode in ("multiple_collisions", "primarily_impact"):  # T_c of the text against the first vibration
            structural.append((s.mode, s.structural_period / s.first_compression_period - 1.0))
        if s.mode == "primarily_impact":  # what neglecting dt_pl in T_c = dt_pl + (3/4) T_l costs
            dt_pl_share.append(s.t_pl / (0.75 * s.params.period_l))
        if m.tau_b < t < m.tau_cr:
            a12 = float(alpha12_eq3(t, m.alpha1, m.alpha2, m.tau_b, m.tau_cr))
            si = simulate(table_params(name, 1 - t, height, velocity, relaxation_time, alpha12=a12), 1.0)
            initial_law.append(si.measured_frequency_ratio)
        else:
            initial_law.append(maxima[-1])
    maxima, first, initial_law = map(np.array, (maxima, first, initial_law))
    eq15 = frequency_ratio_eq15(tau, m.tau_b, m.tau_cr)
    tau_vp = an.tau_vp_model(m, height, velocity, relaxation_time)
    eq15_vp = frequency_ratio_eq15(tau, tau_vp, m.tau_cr) if math.isfinite(tau_vp) else np.full_like(tau, np.nan)
    if plot:
        plot_frequency_ratio(tau, maxima, m.tau_b, m.tau_cr, out / f"loose_layer_fig3d_{name}.png",
                             title=f"{name}, H0 = {height} m, V0 = {velocity} m/s, tau_v = {relaxation_time} s",
                             ratio_first=first)

    def dev(r, sel, ref=eq15):
        d = r[sel] / ref[sel] - 1.0
        return _range(d)

    below, mid, above = tau < m.tau_b, (tau > m.tau_b) & (tau < m.tau_cr), tau > m.tau_cr
    from_vp = (tau > tau_vp) & (tau < m.tau_cr) if math.isfinite(tau_vp) else np.zeros_like(tau, bool)
    elastic = below & (np.array(modes) == "elastic")
    return {
        "material": name, "height": height, "velocity": velocity, "relaxation_time": relaxation_time,
        "tau_b": m.tau_b, "tau_cr": m.tau_cr, "tau_vp_model": tau_vp,
        "deviation_from_eq15_signal": {"below_tau_b_elastic_runs": dev(maxima, elastic), "below_tau_b": dev(maxima, below), "transition": dev(maxima, mid), "above_tau_cr": dev(maxima, above)},
        "deviation_from_eq15_first_vibration": {"below_tau_b": dev(first, below), "transition": dev(first, mid), "above_tau_cr": dev(first, above)},
        "deviation_from_eq15_signal_alpha12_initial": {"transition": dev(initial_law, mid)},
        "deviation_from_eq15_line_from_tau_vp": {
            "first_vibration": {"tau_vp_to_tau_cr": dev(first, from_vp, eq15_vp), "above_tau_cr": dev(first, above, eq15_vp)},
            "signal": {"tau_vp_to_tau_cr": dev(maxima, from_vp, eq15_vp), "above_tau_cr": dev(maxima, above, eq15_vp)},
        },
        "plateau_above_tau_cr": {"signal": float(np.nanmean(maxima[above])), "first_vibration": float(np.nanmean(first[above]))},
        "structural_formula_over_first_vibration": {
            md: _range([d for k, d in structural if k == md]) for md in ("multiple_collisions", "primarily_impact")},
        "dt_pl_over_three_quarter_T_l": _range(dt_pl_share),
        "elastic_runs_below_tau_b": int(np.sum(elastic)),
        "mode_counts": {k: int(sum(md == k for md in modes)) for k in ("elastic", "single_collision", "multiple_collisions", "primarily_impact")},
        "modes": dict(zip([round(float(t), 4) for t in tau], modes)),
        "runs_below_tau_b": int(np.sum(below)),
        "curves": {"tau0": tau, "signal": maxima, "first_vibration": first},
    }


def fig3d_all(out: Path, n=40, relaxation_time=TAU_V, velocity=V0_FIG3) -> dict:
    """Fig. 3d for the six Table 1 materials (heights :data:`HEIGHTS`), one figure of six panels."""
    cases = [fig3d(out, name, HEIGHTS[name], velocity, relaxation_time, n, plot=False) for name in TABLE1]
    plot_fig3d_panels(
        [dict(name=f"{c['material']}, H0 = {c['height']} m", tau0=c["curves"]["tau0"], signal=c["curves"]["signal"],
              first=c["curves"]["first_vibration"], tau_b=c["tau_b"], tau_cr=c["tau_cr"], tau_vp=c["tau_vp_model"])
         for c in cases],
        out / "loose_layer_fig3d.png", title=f"Fig. 3d: V0 = {velocity} m/s, tau_v = {relaxation_time} s, eq. (3) ramp")
    return {"velocity": velocity, "relaxation_time": relaxation_time, "measured_values_in_text": None,
            "materials": {c["material"]: c for c in cases}}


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
    out["by_row"] = worked_numbers_by_row()
    return out


def worked_numbers_by_row(height=0.1, velocity=1.0) -> dict:
    """Eqs. (13)-(14) for every Table 1 row at the text's H0 = 0.1 m and V0 = 1 m/s, three readings of b, b_cr.

    ``eq4``: b and b_cr from eq. (4) with the row's eps0, eps_b*, eps_cr (the text's
    instruction); ``printed_b_cr_b0``: b = 0 and the printed b_cr column; ``eq4_b_cr_b0``: b = 0
    and b_cr from eq. (4).  V''' = sqrt(2 alpha2 g H0 (b_cr - b)), H''' = V0^2/(2 alpha2 g (b_cr - b)).
    """
    g = 9.81
    rows = {}
    for name, m in TABLE1.items():
        p = table_params(name, m.porosity_loose, height, velocity, 1e-4)
        readings = {"eq4": p.b_cr - max(p.b, 0.0), "printed_b_cr_b0": m.table_b_cr, "eq4_b_cr_b0": p.b_cr}
        rows[name] = {"alpha2": m.alpha2, "b_eq4": p.b, "b_cr_eq4": p.b_cr, "b_cr_printed": m.table_b_cr}
        for key, db in readings.items():
            rows[name][f"alpha2_db_{key}"] = m.alpha2 * db
            rows[name][f"V3_{key}"] = math.sqrt(2 * m.alpha2 * g * db * height) if db > 0 else math.nan
            rows[name][f"H3_{key}"] = velocity**2 / (2 * m.alpha2 * g * db) if db > 0 else math.nan
    return rows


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


# --- Figs. 3b and 3c: the pressure components against the bulk density ------------------------
def _pulse_curves(m, height, tau, velocity, relaxation_time, samples=800, **overrides) -> dict:
    rows = [an.first_pulse(an.parameters(m, 1.0 - t, height, velocity, relaxation_time, **overrides), samples)
            for t in tau]
    return {
        "tau0": np.asarray(tau),
        "P": np.array([r["peak_total_pressure"] for r in rows]),
        "P_g": np.array([r["peak_gas_pressure"] for r in rows]),
        "P_p": np.array([r["peak_skeleton_pressure"] for r in rows]),
        "P_dimensionless": np.array([r["peak_total_dimensionless"] for r in rows]),
        "Pg_dimensionless": np.array([r["peak_gas_dimensionless"] for r in rows]),
        "Pp_dimensionless": np.array([r["peak_skeleton_dimensionless"] for r in rows]),
        "tau_reached": np.array([r["bulk_density_reached"] for r in rows]),
        "mode": [r["mode"] for r in rows],
    }


def _spread(curves: list[np.ndarray]) -> float:
    """Largest (max - min)/max over the abscissa of several curves on the same abscissa."""
    a = np.vstack(curves)
    return float(np.max((a.max(axis=0) - a.min(axis=0)) / np.abs(a).max(axis=0)))


def fig3bc(out: Path, velocity=V0_FIG3, relaxation_time=TAU_V, n=30) -> dict:
    """Figs. 3b/3c: peaks of P, P_g, P_p of the first pulse against tau0 for the six materials, and
    whether P_p depends on d_p and rho_p.

    The paper's P~ = P/(rho_l g H) is used for the dimensionless values (M g = rho_l g H0).
    Independence: the corundum 0-40 row (its structural densities and alpha's) with rho_p =
    1950, 2820, 3900 kg/m3 and tau_v = tuned, Carman-Kozeny and Stokes for 20 um (d_p enters the
    model only through tau_v), at the same tau0; and the six rows at the same zone coordinate
    zeta = (tau0 - tau_b)/(tau_cr - tau_b).
    """
    cases, numbers = [], {}
    for name, m in TABLE1.items():
        h = HEIGHTS[name]
        tau = np.linspace(m.tau_min + 0.002, m.tau_max - 0.002, n)
        c = _pulse_curves(m, h, tau, velocity, relaxation_time)
        tau_e = an.elastic_limit_density(m, h, velocity, relaxation_time)
        zeta = (tau - m.tau_b) / (m.tau_cr - m.tau_b)
        el, tr, st = tau < tau_e, (tau >= tau_e) & (tau < m.tau_cr), tau >= m.tau_cr
        eq3 = alpha12_eq3(tau, m.alpha1, m.alpha2, m.tau_b, m.tau_cr)
        in_zone = (tau > m.tau_b) & (tau < m.tau_cr)
        numbers[name] = {
            "height": h, "tau_b": m.tau_b, "tau_cr": m.tau_cr, "tau_elastic_limit": tau_e,
            "eps_elastic_limit": 1.0 - tau_e, "elastic_limit_over_tau_b": tau_e / m.tau_b - 1.0,
            "elastic": {"P_kPa": _range(c["P"][el] / 1e3), "gas_share": _range(c["P_g"][el] / c["P"][el]),
                        "Pp_dimensionless": _range(c["Pp_dimensionless"][el])},
            "transition": {"P_kPa": _range(c["P"][tr] / 1e3), "skeleton_share": _range(c["P_p"][tr] / c["P"][tr]),
                           "Pg_kPa": _range(c["P_g"][tr] / 1e3)},
            "stable": {"P_kPa": _range(c["P"][st] / 1e3), "Pp_dimensionless": _range(c["Pp_dimensionless"][st]),
                       "P_over_tau0_spread": float(np.ptp(c["P"][st] / tau[st]) / np.max(c["P"][st] / tau[st])) if st.sum() > 1 else None,
                       "Pg_kPa": _range(c["P_g"][st] / 1e3)},
            "Pp_dimensionless_minus_eq3_at_tau0_over_alpha2_in_zone": _range((c["Pp_dimensionless"][in_zone] - eq3[in_zone]) / m.alpha2),
            "curves": {k: (v if k == "mode" else np.round(v, 6)) for k, v in c.items()},
        }
        cases.append(dict(name=name, tau0=tau, P=c["P"], P_g=c["P_g"], P_p=c["P_p"], zeta=zeta,
                          Pp_dimensionless=c["Pp_dimensionless"], tau_b=m.tau_b, tau_cr=m.tau_cr,
                          alpha1=m.alpha1, alpha2=m.alpha2))
    plot_pressure_components(cases, out / "loose_layer_fig3bc.png",
                             title=f"Figs. 3b/3c: first pulse, V0 = {velocity} m/s, tau_v = {relaxation_time} s")

    # P_p against rho_p and d_p (through tau_v), one structure (corundum 0-40), same tau0
    base = material("corundum_0_40")
    h = HEIGHTS["corundum_0_40"]
    zeta = np.linspace(0.05, 1.3, 12)
    tau = base.tau_b + zeta * (base.tau_cr - base.tau_b)
    tv_range = an.relaxation_time_range(base, base.porosity_loose)
    variants = {}
    for rho in (1950.0, 2820.0, 3900.0):
        for tv_name, tv in (("tuned", relaxation_time), ("carman_kozeny", tv_range["carman_kozeny"]), ("stokes", tv_range["stokes"])):
            variants[f"rho_p {rho:g}, tau_v {tv_name}"] = _pulse_curves(base, h, tau, velocity, tv, particle_density=rho)
    vs = list(variants.values())
    independence = {
        "structure": "corundum_0_40", "height": h, "zeta": zeta, "tau0": tau,
        "tau_v": {"tuned": relaxation_time, **tv_range},
        "spread_Pp_dimensionless": _spread([v["Pp_dimensionless"] for v in vs]),
        "spread_Pg_dimensionless": _spread([v["Pg_dimensionless"] for v in vs]),
        "spread_P_dimensionless": _spread([v["P_dimensionless"] for v in vs]),
        "spread_Pp_kPa": _spread([v["P_p"] for v in vs]),
        "spread_Pp_dimensionless_rho_only": _spread([variants[f"rho_p {r:g}, tau_v tuned"]["Pp_dimensionless"] for r in (1950.0, 2820.0, 3900.0)]),
        "spread_Pp_dimensionless_tau_v_only": _spread([variants[f"rho_p 3900, tau_v {k}"]["Pp_dimensionless"] for k in ("tuned", "carman_kozeny", "stokes")]),
        "spread_Pp_dimensionless_zeta_from_0.25": _spread([v["Pp_dimensionless"][zeta >= 0.25] for v in vs]),
        "spread_Pg_dimensionless_zeta_from_0.25": _spread([v["Pg_dimensionless"][zeta >= 0.25] for v in vs]),
        "spread_Pg_dimensionless_tau_v_only": _spread([variants[f"rho_p 3900, tau_v {k}"]["Pg_dimensionless"] for k in ("tuned", "carman_kozeny", "stokes")]),
    }
    # the six rows at the same zone coordinate, and the four corundum sizes at the same tau0
    zeta_rows = np.array([0.25, 0.5, 0.75, 1.1])
    rows_z = {name: _pulse_curves(m, HEIGHTS[name], m.tau_b + zeta_rows * (m.tau_cr - m.tau_b), velocity, relaxation_time)
              for name, m in TABLE1.items()}
    tau_same = np.array([0.44, 0.45, 0.47])
    corundum = [k for k in TABLE1 if k.startswith("corundum")]
    rows_t = {name: _pulse_curves(TABLE1[name], HEIGHTS[name], tau_same, velocity, relaxation_time) for name in corundum}
    across = {
        "zeta": zeta_rows,
        "Pp_dimensionless_by_row": {k: v["Pp_dimensionless"] for k, v in rows_z.items()},
        "spread_Pp_dimensionless_six_rows": _spread([v["Pp_dimensionless"] for v in rows_z.values()]),
        "spread_Pp_over_alpha2_six_rows": _spread([v["Pp_dimensionless"] / TABLE1[k].alpha2 for k, v in rows_z.items()]),
        "spread_Pp_kPa_six_rows": _spread([v["P_p"] for v in rows_z.values()]),
        "tau0_same": tau_same,
        "Pp_kPa_corundum_same_tau0": {k: v["P_p"] / 1e3 for k, v in rows_t.items()},
        "spread_Pp_kPa_corundum_same_tau0": _spread([v["P_p"] for v in rows_t.values()]),
    }
    return {"velocity": velocity, "relaxation_time": relaxation_time, "materials": numbers,
            "independence_one_structure": independence, "across_rows": across}


# --- Fig. 4: gas pressure against deformation --------------------------------------------------
def fig4(out: Path, relaxation_time=TAU_V) -> dict:
    """Fig. 4: P_g against X over the first compression and release; a) the four corundum rows at
    their eps0 and V0 = 0.767 m/s, b) ash at V0 = 0.2, 0.5, 0.767, 1.5, 2.5 m/s (the drop range)."""
    def case(m, name, h, v0, label, tau_v=relaxation_time):
        p = an.parameters(m, m.porosity_loose, h, v0, tau_v)
        r = an.first_pulse(p, 1500)
        num = {
            "porosity": p.porosity, "height": h, "velocity": v0, "mode": r["mode"], "B_mm": p.B * 1e3,
            "stiffness_closed_form_kPa_per_mm": an.gas_stiffness_closed_form(p.porosity, h) / 1e6,
            "stiffness_model_kPa_per_mm": r["gas_stiffness"] / 1e6,
            "max_deformation_mm": r["max_deformation"] * 1e3,
            "peak_gas_kPa": r["peak_gas_pressure"] / 1e3,
            "deformation_at_peak_gas_mm": r["deformation_at_peak_gas"] * 1e3,
            "gas_at_max_deformation_kPa": r["gas_stiffness"] * r["max_deformation"] / 1e3,
            "peak_over_eq11": r["peak_gas_pressure"] / (r["gas_stiffness"] * r["max_deformation"]),
            "loop_opening_kPa": r["loop_opening"] / 1e3,
        }
        curve = dict(label=label, X=r["loop_deformation"], P_g=r["loop_gas_pressure"], stiffness=r["gas_stiffness"])
        return num, curve

    a_num, a_cur = {}, []
    for name in ("corundum_0_40", "corundum_40_50", "corundum_100_125", "corundum_125_160"):
        m = material(name)
        a_num[name], cur = case(m, name, HEIGHTS[name], V0_FIG3, f"{name}, eps0 {m.porosity_loose}")
        a_cur.append(cur)
    b_num, b_cur = {}, []
    ash = material("ash")
    for v0 in (0.2, 0.5, 0.767, 1.5, 2.5):
        b_num[f"{v0:g}"], cur = case(ash, "ash", HEIGHTS["ash"], v0, f"ash, V0 {v0:g} m/s")
        b_cur.append(cur)
    c_num, c_cur = {}, []
    for label, tv in {"tuned": relaxation_time, **an.relaxation_time_range(ash, ash.porosity_loose)}.items():
        num, cur = case(ash, "ash", HEIGHTS["ash"], V0_FIG3, f"ash, tau_v {label} {tv:.2g} s", tv)
        c_num[label] = {"tau_v": tv, **num}
        c_cur.append(cur)
    plot_gas_loops([(f"Fig. 4a: corundum, H0 {HEIGHTS['corundum_0_40']} m, V0 {V0_FIG3} m/s, tau_v {relaxation_time} s", a_cur),
                    (f"Fig. 4b: ash, H0 {HEIGHTS['ash']} m, eps0 {ash.porosity_loose}, tau_v {relaxation_time} s", b_cur),
                    (f"ash, V0 {V0_FIG3} m/s: tau_v tuned, Carman-Kozeny, Stokes", c_cur)],
                   out / "loose_layer_fig4.png")
    return {"relaxation_time": relaxation_time, "corundum": a_num, "ash": b_num, "ash_tau_v": c_num,
            "measured_values_in_text": None}


# --- Table 1: eps_b computed against eps_b* measured ------------------------------------------
def table1(relaxation_time=TAU_V, velocity=V0_TABLE) -> dict:
    """The structural eps_b that puts the elastic limit of a V0 = 0.77 m/s drop at the measured eps_b*
    (:func:`analysis.structural_porosity_b`), every row, against the printed eps_b(calc)."""
    rows = {}
    for name, m in TABLE1.items():
        h = HEIGHTS[name]
        r = an.structural_porosity_b(m, h, velocity, relaxation_time)
        other = {}
        for label, tv in an.relaxation_time_range(m, m.porosity_b).items():
            try:
                other[label] = {"tau_v": tv, "eps_b_computed": an.structural_porosity_b(m, h, velocity, tv)["eps_b_computed"]}
            except ScenarioError:
                other[label] = {"tau_v": tv, "eps_b_computed": None, "note": "overdamped (omega0 tau_v >= 2)"}
        rows[name] = {
            "height": h, "eps_b_measured": m.porosity_b, "eps_b_printed_calc": m.table_porosity_b_calc,
            "eps_b_computed": r["eps_b_computed"], "elastic_b": r["b"],
            "excess_computed": r["excess"], "excess_printed": m.porosity_b / m.table_porosity_b_calc - 1.0,
            "computed_minus_printed": r["eps_b_computed"] - m.table_porosity_b_calc,
            "other_tau_v": other,
        }
    exc = [r["excess_computed"] for r in rows.values()]
    return {"velocity": velocity, "relaxation_time": relaxation_time, "rows": rows,
            "excess_computed_range": _range(exc),
            "excess_printed_range": _range([r["excess_printed"] for r in rows.values()]),
            "rows_within_0.005_of_printed": sum(abs(r["computed_minus_printed"]) <= 0.005 for r in rows.values()),
            "largest_abs_difference_to_printed": max(abs(r["computed_minus_printed"]) for r in rows.values())}


# --- eq. (12): tau_vp against tau_b -------------------------------------------------------------
def tau_vp_boundary(velocity=V0_FIG3, relaxation_time=TAU_V, alpha12_caption=25.0) -> dict:
    """tau_vp from eq. (12) (printed, constant alpha12 of the Fig. 2b caption; and with the model's
    Delta_l) and the model's own single/multiple boundary (eq. 3 ramp; constant alpha12), six rows."""
    rows = {}
    for name, m in TABLE1.items():
        h = HEIGHTS[name]
        vp = an.tau_vp_model(m, h, velocity, relaxation_time)
        rows[name] = {
            "height": h, "tau_b": m.tau_b, "tau_cr": m.tau_cr,
            "tau_elastic_limit": an.elastic_limit_density(m, h, velocity, relaxation_time),
            "tau_vp_eq12_alpha12_caption": an.tau_vp_eq12(m, h, velocity, relaxation_time, alpha12_caption),
            "tau_vp_eq12_model_delta_l": an.tau_vp_eq12(m, h, velocity, relaxation_time, None),
            "tau_vp_model": vp,
            "tau_vp_model_alpha12_caption": an.tau_vp_model(m, h, velocity, relaxation_time, alpha12=alpha12_caption),
            "difference_over_tau_b": (m.tau_b - vp) / m.tau_b,
            "difference_over_zone": (m.tau_b - vp) / (m.tau_cr - m.tau_b),
            "difference_over_interpolation_interval": (m.tau_b - vp) / (m.tau_cr - vp),
        }
    return {"velocity": velocity, "relaxation_time": relaxation_time, "alpha12_caption": alpha12_caption, "rows": rows,
            "difference_over_tau_b_range": _range([r["difference_over_tau_b"] for r in rows.values()]),
            "difference_over_interpolation_interval_range": _range([r["difference_over_interpolation_interval"] for r in rows.values()]),
            "eq12_caption_minus_model_range": _range([r["tau_vp_eq12_alpha12_caption"] - r["tau_vp_model"] for r in rows.values()])}


# --- eq. (15) between tau_b and tau_cr: the model's own terms -----------------------------------
def transition(out: Path, relaxation_time=TAU_V, velocity=V0_FIG3, n=34) -> dict:
    """The computed ratio across tau_b..tau_cr against the two-phase closed form
    (:func:`analysis.transition_closed_form`) and eq. (15)'s line, six materials."""
    cases, rows = [], {}
    zeta = np.linspace(0.005, 0.995, n)
    for name, m in TABLE1.items():
        h = HEIGHTS[name]
        tau = m.tau_b + zeta * (m.tau_cr - m.tau_b)
        p_first = an.parameters(m, 1.0 - tau[0], h, velocity, relaxation_time)
        k_first = an.transition_closed_form(p_first, 1e-3)["ramp_stiffness"]
        cf_terms0 = {"omega_ratio": p_first.omega0 / math.sqrt(p_first.omega0**2 + k_first * p_first.gravity)}
        sig, cf, kap, fric, err0 = [], [], [], [], []
        for t in tau:
            p = an.parameters(m, 1.0 - t, h, velocity, relaxation_time)
            s = simulate(p, 1.0)
            c = an.transition_closed_form(p, s.max_deformation)
            sig.append(s.measured_frequency_ratio)
            cf.append(c["ratio"])
            kap.append(c["kappa"])
            fric.append(c["friction_ratio"])
            p0 = replace(p, relaxation_time=1e-7)  # the closed form's own limit: no viscous damping
            s0 = simulate(p0, 1.0)
            err0.append(an.transition_closed_form(p0, s0.max_deformation)["ratio"] / s0.measured_frequency_ratio - 1.0)
        sig, cf, kap, fric = map(np.array, (sig, cf, kap, fric))
        line = 1.0 + zeta / 3.0

        def first_reaching(level):
            above = np.nonzero(sig >= level)[0]
            return float(zeta[above[0]]) if above.size else math.nan

        k_max = int(np.nanargmax(sig))
        k_max_dev = int(np.nanargmax(sig / line))
        rows[name] = {
            "height": h, "ratio_at_first_point": float(sig[0]), "zeta_first_point": float(zeta[0]),
            "ramp_term_at_first_point": float(cf_terms0["omega_ratio"]),
            "zeta_reaching_1.25": first_reaching(1.25), "zeta_reaching_1.28": first_reaching(1.28),
            "peak_ratio": float(sig[k_max]), "zeta_at_peak": float(zeta[k_max]),
            "kappa_at_zeta_0.1": float(np.interp(0.1, zeta, kap)),
            "ratio_at_last_point": float(sig[-1]), "friction_ratio_at_last_point": float(fric[-1]),
            "deviation_from_line": _range(sig / line - 1.0), "zeta_of_largest_deviation": float(zeta[k_max_dev]),
            "closed_form_over_model": _range(cf / sig - 1.0),
            "closed_form_over_model_no_damping": _range(err0),
            "curves": {"zeta": zeta, "signal": sig, "closed_form": cf, "kappa": kap, "friction_ratio": fric},
        }
        cases.append(dict(name=name, zeta=zeta, signal=sig, closed_form=cf))
    plot_transition(cases, out / "loose_layer_transition.png",
                    title=f"tau_b..tau_cr, V0 = {velocity} m/s, tau_v = {relaxation_time} s; lines: two-phase closed form")
    return {"velocity": velocity, "relaxation_time": relaxation_time, "materials": rows}


# --- tau_v: the Fig. 2 modes and Fig. 3d against the relaxation time ----------------------------
def _fig2_state(p: LayerParameters) -> tuple[int, int]:
    s = simulate(p, 40.0 * p.period_l)
    code = {"elastic": 0, "single_collision": 1, "multiple_collisions": 2, "primarily_impact": 3}[s.mode]
    return code, int(s.n_collisions)


def _boundary_tau_v(p: LayerParameters, lo: float, hi: float, key, rtol=1e-3) -> float:
    """tau_v in [lo, hi] at which key(state) changes (bisection on log tau_v); NaN if it does not."""
    k_lo, k_hi = key(_fig2_state(replace(p, relaxation_time=lo))), key(_fig2_state(replace(p, relaxation_time=hi)))
    if k_lo == k_hi:
        return math.nan
    while hi / lo - 1.0 > rtol:
        mid = math.sqrt(lo * hi)
        if key(_fig2_state(replace(p, relaxation_time=mid))) == k_lo:
            lo = mid
        else:
            hi = mid
    return math.sqrt(lo * hi)


def relaxation_time_study(out: Path, n_grid=24) -> dict:
    """The Fig. 2 modes and the Fig. 3d ratio against tau_v, from 5e-5 s to the overdamped limit
    omega0 tau_v = 2, with the tuned, Carman-Kozeny and Stokes values of each material marked."""
    fig2_cases, fig2_num = [], {}
    for label, scen in FIG2:
        p = load_scenario(REPO / "scenarios" / "layer" / f"{scen}.toml").build().params
        m = material(FIG2_MATERIAL[label])
        marks = {"tuned": TAU_V, **{"Carman-Kozeny" if k == "carman_kozeny" else "Stokes": v
                                    for k, v in an.relaxation_time_range(m, p.porosity).items()}}
        top = 0.99 * 2.0 / p.omega0
        grid = np.geomspace(5e-5, top, n_grid)
        states = [_fig2_state(replace(p, relaxation_time=tv)) for tv in grid]
        at_marks = {k: (dict(zip(("mode_code", "n_collisions"), _fig2_state(replace(p, relaxation_time=v))))
                        if v < top else "overdamped") for k, v in marks.items()}
        fig2_num[label] = {
            "material": FIG2_MATERIAL[label], "porosity": p.porosity, "overdamped_limit": 2.0 / p.omega0,
            "marks": marks, "at_marks": at_marks,
            "mode_changes_at": _boundary_tau_v(p, 5e-5, top, lambda st: st[0]),
            "collisions_change_at": _boundary_tau_v(p, 5e-5, top, lambda st: min(st[1], 2)),
            "grid": {"tau_v": grid, "mode_code": [st[0] for st in states], "n_collisions": [st[1] for st in states]},
        }
        fig2_cases.append(dict(label=f"Fig. 2{label}", tau_v=grid, mode_code=[st[0] for st in states], marks=marks))

    plateau_cases, fig3d_num = [], {}
    for name, m in TABLE1.items():
        h = HEIGHTS[name]
        marks = {"tuned": TAU_V, **{"Carman-Kozeny" if k == "carman_kozeny" else "Stokes": v
                                    for k, v in an.relaxation_time_range(m, m.porosity_loose).items()}}
        t_pl = m.tau_cr + 0.01
        w0 = an.parameters(m, 1.0 - t_pl, h, V0_FIG3, TAU_V).omega0
        grid = np.geomspace(5e-5, 0.99 * 2.0 / w0, n_grid)
        plateau, first = [], []
        for tv in grid:
            q = an.parameters(m, 1.0 - t_pl, h, V0_FIG3, tv)
            rr = simulate_modes(m, h, 1.0 - t_pl, V0_FIG3, relaxation_time=tv)
            plateau.append(q.period_l / float(rr["measured_period"]))
            first.append(q.period_l / float(rr["first_compression_period"]))
        tau = np.linspace(m.tau_min + 0.002, m.tau_max - 0.002, 120)
        by_mark = {}
        for k, tv in marks.items():
            res = simulate_modes(m, h, 1.0 - tau, V0_FIG3, relaxation_time=tv)
            ok = res["mode"] >= 0
            if not np.any(ok):
                by_mark[k] = {"tau_v": tv, "overdamped": "all densities"}
                continue
            tl = np.array([an.parameters(m, 1.0 - t, h, V0_FIG3, tv).period_l if o else np.nan for t, o in zip(tau, ok)])
            sig = tl / res["measured_period"]
            fv = tl / res["first_compression_period"]
            eq = frequency_ratio_eq15(tau, m.tau_b, m.tau_cr)
            below, mid, above = tau < m.tau_b, (tau > m.tau_b) & (tau < m.tau_cr), tau > m.tau_cr
            multi = tau[(res["mode"] == 2)]
            by_mark[k] = {
                "tau_v": tv, "overdamped_fraction": float(np.mean(~ok)),
                "elastic_below_tau_b_deviation": _range((sig / eq - 1.0)[below & (res["mode"] == 0)]),
                "transition_deviation_signal": _range((sig / eq - 1.0)[mid & ok]),
                "plateau_signal": float(np.mean(sig[above & np.isfinite(sig)])) if np.any(above & np.isfinite(sig)) else None,
                "plateau_first_vibration": float(np.mean(fv[above & np.isfinite(fv)])) if np.any(above & np.isfinite(fv)) else None,
                "above_tau_cr_with_second_pulse": float(np.mean(np.isfinite(sig[above]))),
                "first_multiple_collision_tau0": float(multi.min()) if multi.size else None,
                "mode_counts": {mn: int(np.sum(res["mode"] == i)) for i, mn in enumerate(("elastic", "single_collision", "multiple_collisions", "primarily_impact"))},
            }
        finite = np.isfinite(np.array(plateau))
        fig3d_num[name] = {"height": h, "plateau_tau0": t_pl, "overdamped_limit": 2.0 / w0,
                           "second_pulse_up_to_tau_v": float(grid[finite].max()) if finite.any() else None,
                           "plateau_range_over_grid": _range(plateau),
                           "grid": {"tau_v": grid, "plateau_signal": plateau, "plateau_first_vibration": first},
                           "by_mark": by_mark}
        plateau_cases.append(dict(name=name, tau_v=grid, plateau=np.array(plateau),
                                  marks={k: (v if v < grid[-1] else math.nan) for k, v in marks.items()}))
    plot_relaxation_time(fig2_cases, plateau_cases, out / "loose_layer_tauv.png")
    return {"fig2": fig2_num, "fig3d": fig3d_num}


PARTS = {
    "fig2": fig2,
    "fig3d": fig3d_all,
    "worked": lambda out: worked_numbers(),
    "modes": modes,
    "fig3bc": fig3bc,
    "fig4": fig4,
    "table1": lambda out: table1(),
    "tauvp": lambda out: tau_vp_boundary(),
    "transition": transition,
    "tauv": relaxation_time_study,
}


def main(argv=None):
    ap = argparse.ArgumentParser(description="loose-layer validation figures and numbers")
    ap.add_argument("parts", nargs="*", metavar="PART", help=f"any of {', '.join(PARTS)} (default: all)")
    ap.add_argument("--out", default=str(REPO / "validation" / "figures"))
    args = ap.parse_args(argv)
    unknown = [p for p in args.parts if p not in PARTS]
    if unknown:
        ap.error(f"unknown part(s) {', '.join(unknown)}; choose from {', '.join(PARTS)}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    result = {}
    for part in args.parts or PARTS:
        result[part] = _clean(PARTS[part](out))
        (out / f"loose_layer_{part}.json").write_text(json.dumps(result[part], indent=1) + "\n", encoding="utf-8")
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
