"""Closed forms of grainpress.layer.analysis (Figs. 3b-d, 4, Table 1, eqs. 12 and 15) against hand-worked cases."""

import json
import math

import numpy as np
import pytest

from grainpress.layer import analysis as an
from grainpress.layer import validation
from grainpress.layer.materials import TABLE1, material
from grainpress.layer.model import simulate

V0 = 0.767  # Fig. 3 collision velocity [m/s]
TAU_V = 2e-4  # the tuned relaxation time of the Fig. 2 / Fig. 3d runs [s]


def test_elastic_first_maximum_closed_form():
    """Frictionless, undamped limit: X_m = V0/omega0 at t_m = pi/(2 omega0); with friction and damping the
    closed form equals the solve_ivp first maximum.

    Tolerances: 1e-9 relative in the limit (alpha1 = 1e-9 leaves Delta_T/X_m ~ 1e-11); 1e-8 of X_m
    against the integrator (DOP853 at rtol 1e-10, the turning point located by its event).
    """
    ash = material("ash")
    p = an.parameters(ash, 0.63, 0.1, 0.5, 1e-12, alpha1=1e-9)
    t_m, x_m = an.elastic_first_maximum(p)
    assert x_m == pytest.approx(0.5 / p.omega0, rel=1e-9)
    assert t_m == pytest.approx(0.5 * math.pi / p.omega0, rel=1e-9)
    q = an.parameters(ash, 0.63, 0.1, 0.5, 2e-3)  # log decrement 1.4, Delta_T/X_m 1.4 %
    t_m, x_m = an.elastic_first_maximum(q)
    s = simulate(q, 1.0)
    assert s.mode == "elastic"
    assert x_m == pytest.approx(s.max_deformation, rel=1e-8)
    assert t_m == pytest.approx(s.t_pl, rel=1e-8)


def test_rate_at_B_is_the_energy_balance_without_damping():
    """X_b^2 = V0^2 - omega0^2 B^2 - 2 alpha1 g B (undamped elastic phase); tolerance 1e-9 (tau_v 1e-12 s)."""
    m = material("ash")
    p = an.parameters(m, 1 - 0.428, 0.1, V0, 1e-12)
    _, x_b = an.elastic_rate_at(p, p.B)
    exact = math.sqrt(V0**2 - p.omega0**2 * p.B**2 - 2 * p.alpha1 * p.gravity * p.B)
    assert x_b == pytest.approx(exact, rel=1e-9)
    assert math.isnan(an.elastic_rate_at(p, 10 * p.B)[1])  # never reached


def test_structural_eps_b_hand_worked_ash():
    """Table 1 reading: eps_b = 1 - tau*/(1 - X_m/H0), tau* = 1 - eps_b*.

    Hand-worked, frictionless and undamped: a = sqrt(101325/(0.56 x 1950 x 0.44)) = 14.522 m/s,
    b = X_m/H0 = 2 V0/(pi a) = 2 x 0.77/(pi x 14.522) = 0.033756, tau_b = 0.44/0.966244 = 0.455371,
    eps_b = 0.544629; the measured 0.560 exceeds it by 2.82 %.  Tolerance 1e-5 (the hand value's digits).
    """
    m = material("ash", alpha1=1e-9)
    r = an.structural_porosity_b(m, 0.1, 0.77, 1e-12)
    assert r["sound_speed"] == pytest.approx(14.522, abs=1e-3)
    assert r["b"] == pytest.approx(0.033756, abs=1e-5)
    assert r["eps_b_computed"] == pytest.approx(0.544629, abs=1e-5)
    assert r["excess"] == pytest.approx(0.56 / 0.544629 - 1, abs=1e-5)


@pytest.mark.parametrize("name", ["ash", "corundum_125_160"])
def test_structural_eps_b_puts_the_elastic_limit_at_eps_b_star(name):
    """With tau_b from the computed eps_b, the full model's first compression at eps0 = eps_b* and
    V0 = 0.77 m/s ends exactly at X = B.  Tolerance 1e-7 of B: the same ODE, integrated (rtol 1e-10)."""
    m = TABLE1[name]
    h = validation.HEIGHTS[name]
    r = an.structural_porosity_b(m, h, 0.77, TAU_V)
    p = an.parameters(m, m.porosity_b, h, 0.77, TAU_V, tau_b=1 - r["eps_b_computed"])
    s = simulate(p, 20 * p.period_l, stop_after_compressions=1)
    assert s.max_deformation == pytest.approx(p.B, rel=1e-7)


def test_table1_excess_within_the_papers_range():
    """The paper: eps_b* exceeds the computed eps_b by 0.5-6.0 %.  Computed (tuned tau_v): 2.4-4.1 %."""
    t = validation.table1()
    lo, hi = t["excess_computed_range"]
    assert 0.005 <= lo and hi <= 0.060
    assert t["rows"]["ash"]["computed_minus_printed"] == pytest.approx(0.0023, abs=5e-4)


def test_eq12_terms_printed_formula():
    """Delta X_pl = X_b^2/(2 alpha g), Delta_l = B + Delta X_pl, Phi = (1 - Delta_T/Delta_l)/beta,
    Delta X_vp = Delta_l Phi (1 - e^-delta): evaluated by hand from the returned X_b (rel 1e-12)."""
    m = material("ash")
    p = an.parameters(m, 1 - 0.43, 0.1, V0, TAU_V)
    t = an.eq12_terms(p, 25.0)
    dx_pl = t["X_b"] ** 2 / (2 * 25.0 * 9.81)
    dl = p.B + dx_pl
    dx_vp = dl * (1 - p.friction_offset() / dl) / p.beta * (1 - math.exp(-p.delta))
    assert t["dX_pl"] == pytest.approx(dx_pl, rel=1e-12)
    assert t["dX_vp"] == pytest.approx(dx_vp, rel=1e-12)
    assert math.isnan(an.eq12_terms(an.parameters(m, 1 - 0.45, 0.1, V0, TAU_V), 25.0)["dX_pl"])  # B < 0


def test_tau_vp_of_eq12_is_the_models_single_multiple_boundary():
    """Eq. (12) (alpha12 = 25 of the Fig. 2b caption) and the full model's boundary (second maximum = B)
    give the same tau_vp for ash within 0.002 (measured 3e-6; the gap is the ramp against a constant
    alpha12 and the friction loss 4 Delta_T per period that Delta X_vp leaves out); tau_vp lies
    between the elastic limit and tau_b, 2.6 % below tau_b."""
    m = material("ash")
    te = an.elastic_limit_density(m, 0.1, V0, TAU_V)
    vp12 = an.tau_vp_eq12(m, 0.1, V0, TAU_V, 25.0)
    vpm = an.tau_vp_model(m, 0.1, V0, TAU_V)
    assert te < vpm < m.tau_b
    assert vp12 == pytest.approx(vpm, abs=0.002)
    assert (m.tau_b - vpm) / m.tau_b == pytest.approx(0.026, abs=0.002)
    below = simulate(an.parameters(m, 1 - (vpm - 1e-4), 0.1, V0, TAU_V), 1.0)
    above = simulate(an.parameters(m, 1 - (vpm + 1e-4), 0.1, V0, TAU_V), 1.0)
    assert (below.mode, above.mode) == ("single_collision", "multiple_collisions")


def test_two_phase_closed_form_hand_values():
    """2 pi / (3 pi/2 + asin(Delta_T/A2) + (w0/we) atan(we V1/(alpha g))), hand-worked:
    no friction, kappa = alpha g/(w0 V1) = 1: 2 pi/(7 pi/4) = 8/7; alpha -> 0 with we = 2 w0:
    2 pi/(3 pi/2 + pi/4) = 8/7; alpha -> infinity: 4/3; Delta_T/A2 = 1/2, alpha -> infinity:
    2 pi/(3 pi/2 + pi/6) = 6/5; A2 <= Delta_T: the layer sticks (NaN)."""
    w0, g, dl = 200.0, 9.81, 1e-3
    v1 = w0 * dl
    assert an.frequency_ratio_two_phase(dl, w0, 0.0, w0 * v1 / g, g) == pytest.approx(8 / 7, rel=1e-12)
    assert an.frequency_ratio_two_phase(dl, w0, 0.0, 1e-12, g, ramp_stiffness=3 * w0**2 / g) == pytest.approx(8 / 7, rel=1e-9)
    assert an.frequency_ratio_two_phase(dl, w0, 0.0, 1e12, g) == pytest.approx(4 / 3, rel=1e-9)
    dt = dl / 5  # A2 = dl - 3 dt = 2 dt
    assert an.frequency_ratio_two_phase(dl, w0, dt, 1e12, g) == pytest.approx(6 / 5, rel=1e-9)
    assert math.isnan(an.frequency_ratio_two_phase(dl, w0, dl / 4, 10.0, g))


@pytest.mark.parametrize("alpha12,zeta,tol", [(40.0, 0.3, 1e-6), (None, 0.3, 1e-5), (None, 0.6, 1e-5)])
def test_two_phase_closed_form_is_the_model_without_damping(alpha12, zeta, tol):
    """tau_b < tau0 < tau_cr, tau_v = 1e-9 s: the closed form with the computed Delta_l equals the computed
    pulse spacing.  Tolerance 1e-6 for a constant alpha12 (exact solution; event location error), 1e-5
    for the eq. (3) ramp (tau(X) is not exactly linear in X over the second compression; measured 5e-8)."""
    m = material("ash")
    tau0 = m.tau_b + zeta * (m.tau_cr - m.tau_b)
    p = an.parameters(m, 1 - tau0, 0.1, V0, 1e-9, alpha12=alpha12)
    s = simulate(p, 1.0)
    c = an.transition_closed_form(p, s.max_deformation)
    assert c["ratio"] == pytest.approx(s.measured_frequency_ratio, rel=tol)


def test_first_pulse_peaks_and_gas_stiffness():
    """Elastic run: peak P_p = alpha1 M g, peak P_g = M omega0^2 Delta_l (+ the filtration term, < 0.2 %
    at tau_v 2e-4 s); the gas stiffness M omega0^2 = (pi/2)^2 P_a/(eps0 H0), hand-worked for eps0 0.62,
    H0 0.096 m: 2.46740 x 101325/0.05952 = 2.46740 x 1.70237e6 = 4.2004e6 Pa/m; above tau_cr P_p = alpha2 M g exactly and the
    peak P grows in proportion to tau0 (P/(M g) constant to 1e-3)."""
    c40 = material("corundum_40_50")
    p = an.parameters(c40, 0.62, 0.096, V0, TAU_V)
    r = an.first_pulse(p)
    assert r["mode"] == "elastic"
    assert r["peak_skeleton_dimensionless"] == pytest.approx(c40.alpha1, rel=1e-12)
    assert r["peak_gas_pressure"] == pytest.approx(r["gas_stiffness"] * r["max_deformation"], rel=2e-3)
    assert r["gas_stiffness"] == pytest.approx(an.gas_stiffness_closed_form(0.62, 0.096), rel=1e-12)
    assert an.gas_stiffness_closed_form(0.62, 0.096) == pytest.approx(4.2004e6, rel=1e-4)
    dense = [an.first_pulse(an.parameters(c40, 1 - t, 0.096, V0, TAU_V)) for t in (0.47, 0.52)]
    assert all(d["peak_skeleton_dimensionless"] == pytest.approx(c40.alpha2, rel=1e-12) for d in dense)
    assert dense[1]["peak_total_dimensionless"] == pytest.approx(dense[0]["peak_total_dimensionless"], rel=1e-3)


def test_relaxation_time_range_hand_worked():
    """Stokes rho_p d^2/(18 mu) = 3900 x (20e-6)^2/(18 x 1.81e-5) = 4.7882e-3 s; Carman-Kozeny
    Stokes x eps/(10 (1 - eps)) = 4.7882e-3 x 0.62/3.8 = 7.812e-4 s (corundum 20 um, eps 0.62)."""
    r = an.relaxation_time_range(material("corundum_0_40"), 0.62)
    assert r["stokes"] == pytest.approx(4.7882e-3, rel=1e-4)
    assert r["carman_kozeny"] == pytest.approx(7.812e-4, rel=1e-3)


def test_worked_numbers_by_row_named_material_and_reassigned_row():
    """Eqs. (13)-(14), H0 0.1 m, V0 1 m/s.  Ash (the row the text names), hand-worked: b = 1 - 0.37/0.44
    = 0.159091, b_cr = 1 - 0.37/0.484 = 0.235537, V''' = sqrt(2 x 106 x 9.81 x 0.1 x 0.076446) = 3.987
    m/s, H''' = 1/(2 x 106 x 9.81 x 0.076446) = 6.290e-3 m; with b = 0 and the printed b_cr 0.279:
    7.617 m/s, 1.723e-3 m.  Corundum 40-50 with b = 0 and printed b_cr 0.211: 6.498 m/s, 2.370e-3 m
    (the text's 6.5 m/s and 2.35e-3 m).  Tolerance 1e-3 relative (hand arithmetic to 4 digits)."""
    rows = validation.worked_numbers_by_row()
    ash, c40 = rows["ash"], rows["corundum_40_50"]
    assert ash["V3_eq4"] == pytest.approx(3.987, rel=1e-3) and ash["H3_eq4"] == pytest.approx(6.290e-3, rel=1e-3)
    assert ash["V3_printed_b_cr_b0"] == pytest.approx(7.617, rel=1e-3)
    assert ash["H3_printed_b_cr_b0"] == pytest.approx(1.723e-3, rel=1e-3)
    assert c40["V3_printed_b_cr_b0"] == pytest.approx(6.498, rel=1e-3)
    assert c40["H3_printed_b_cr_b0"] == pytest.approx(2.370e-3, rel=1e-3)


def test_spread_hand_worked():
    """(max - min)/max per abscissa, largest over the abscissa: [1, 2] and [2, 2] -> 0.5."""
    assert validation._spread([np.array([1.0, 2.0]), np.array([2.0, 2.0])]) == pytest.approx(0.5)


def test_cli_part_writes_its_json(tmp_path, capsys):
    """`python -m grainpress.layer.validation table1 tauvp --out DIR` writes loose_layer_table1.json and
    loose_layer_tauvp.json (NaN as null) and prints both."""
    validation.main(["table1", "tauvp", "--out", str(tmp_path)])
    printed = json.loads(capsys.readouterr().out)
    assert set(printed) == {"table1", "tauvp"}
    for part in ("table1", "tauvp"):
        on_disk = json.loads((tmp_path / f"loose_layer_{part}.json").read_text())
        assert on_disk == printed[part]
    with pytest.raises(SystemExit):
        validation.main(["fig9", "--out", str(tmp_path)])
