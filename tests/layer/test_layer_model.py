"""The lumped model against closed-form solutions and the worked numbers of the paper."""

import math
from dataclasses import replace

import numpy as np
import pytest

from grainpress.errors import ScenarioError
from grainpress.layer.model import (
    RELEASE,
    critical_layer_height,
    critical_velocity_critical_density,
    critical_velocity_elastic,
    simulate,
    velocity_reaching,
)

from layer_helpers import layer_params


def _damped_with_force(t, x0, v0, w0, c, f):
    """Closed form of X'' + c X' + w0^2 X = f from (x0, v0)."""
    xe = f / w0**2
    zw = 0.5 * c
    wd = math.sqrt(w0**2 - zw**2)
    a = x0 - xe
    b = (v0 + zw * a) / wd
    return xe + np.exp(-zw * t) * (a * np.cos(wd * t) + b * np.sin(wd * t))


def test_sound_speed_and_omega0_interpretation():
    """a = sqrt(P_a/(eps0 rho_l)), omega0 = (pi/2) a / H0 (interpretation 1 of model.py)."""
    p = layer_params("ash", 0.63, 0.1, 1.0)
    rho_l = 1950 * 0.37
    assert p.sound_speed == pytest.approx(math.sqrt(101325 / (0.63 * rho_l)), rel=1e-14)
    assert p.omega0 == pytest.approx(0.5 * math.pi * p.sound_speed / 0.1, rel=1e-14)
    assert p.B == pytest.approx(0.1 * (1 - 0.37 / 0.44), rel=1e-14)


def test_first_compression_and_release_match_closed_form():
    """Elastic first compression (X < B) and the release half-cycle against the closed form.

    Tolerance 1e-8 of the amplitude V0/omega0: DOP853 at rtol 1e-10 with absolute
    tolerance 1e-12 of the amplitude.
    """
    p = layer_params("ash", 0.63, 0.1, 0.5, relaxation_time=1e-3)
    s = simulate(p, 0.2)
    assert s.mode == "elastic"
    w0, c, g = p.omega0, p.omega0**2 * p.relaxation_time, p.gravity
    amp = p.impact_velocity / w0
    t = np.linspace(0.0, s.t_pl, 200)
    exact = _damped_with_force(t, 0.0, p.impact_velocity, w0, c, -p.alpha1 * g)
    assert np.max(np.abs(s.evaluate(t)["deformation"] - exact)) < 1e-8 * amp
    # release from the first maximum: centre line +Delta_T (friction opposes X' < 0)
    seg = next(sg for sg in s.segments if sg.phase == RELEASE)
    t2 = np.linspace(seg.t0, seg.t1, 200)
    exact2 = _damped_with_force(t2 - seg.t0, s.max_deformation, 0.0, w0, c, +p.alpha1 * g)
    assert np.max(np.abs(s.evaluate(t2)["deformation"] - exact2)) < 1e-8 * amp
    # the release ends half a damped period after the maximum (Coulomb friction keeps the period)
    assert seg.t1 - seg.t0 == pytest.approx(0.5 * p.period_l, rel=1e-8)


def test_elastic_mode_period_is_omega_l_and_motion_sticks():
    """Maxima of a damped oscillator with Coulomb friction are exactly T_l apart; it stops by sticking."""
    p = layer_params("ash", 0.63, 0.1, 0.5, relaxation_time=1e-3)
    s = simulate(p, 5.0)
    assert s.measured_frequency_ratio == pytest.approx(1.0, abs=1e-7)
    assert np.allclose(np.diff(s.maxima_times), p.period_l, rtol=1e-7)
    assert s.stopped and s.end_time < 5.0
    x_end = s.segments[-1].y_end[0]
    assert abs(p.omega0**2 * x_end) <= p.alpha1 * p.gravity  # held by static friction


def test_pressures_add_up_and_gas_peak_is_eq11():
    """P = P_g + P_p = -M X'' and P_g at the first maximum is P_l = (pi/2)^2 P_a Delta_l/(eps0 H0).

    Tolerances: 1e-12 for the identity of eq. (11) (rounding); 2e-5 for -M X'' by a
    central difference of the dense output with step 1e-7 s (truncation ~ (w h)^2).
    """
    p = layer_params("corundum_0_40", 0.621, 0.097, 0.767, relaxation_time=2e-4, alpha12=25.0)
    s = simulate(p, 0.1)
    at_max = s.evaluate([s.t_pl])
    p_l = (math.pi / 2) ** 2 * p.gas_pressure * s.max_deformation / (p.porosity * p.height)
    assert at_max["gas_pressure"][0] == pytest.approx(p_l, rel=1e-12)
    t = np.linspace(0.001, 0.09, 37)
    t = t[np.min(np.abs(t[:, None] - s.event_time[None, :]), axis=1) > 1e-5]  # away from switches
    h = 1e-7
    acc = (s.evaluate(t + h)["deformation_rate"] - s.evaluate(t - h)["deformation_rate"]) / (2 * h)
    ev = s.evaluate(t)
    assert np.allclose(ev["total_pressure"], ev["gas_pressure"] + ev["skeleton_pressure"], rtol=1e-14)
    scale = np.max(np.abs(ev["total_pressure"]))
    assert np.max(np.abs(ev["total_pressure"] + p.mass_per_area * acc)) < 2e-5 * scale


def test_plastic_deformation_energy_balance():
    """With negligible damping the first maximum obeys the energy balance through B exactly::

        V0^2/2 = w^2 Dl^2/2 + alpha1 g B + alpha12 g (Dl - B)

    (the switch at X = B located as an event).  Tolerance 1e-8: integrator tolerance;
    the viscous loss with tau_v = 1e-12 s is ~1e-10 of the energy.
    """
    p = layer_params("corundum_0_40", 0.621, 0.097, 0.767, relaxation_time=1e-12, alpha12=25.0)
    s = simulate(p, 0.05, stop_after_compressions=1)
    w2, g, b = p.omega0**2, p.gravity, p.B
    # solve w2/2 D^2 + a12 g D + (a1 - a12) g B - V0^2/2 = 0 for D
    qa, qb, qc = 0.5 * w2, p.alpha12 * g, (p.alpha1 - p.alpha12) * g * b - 0.5 * p.impact_velocity**2
    d = (-qb + math.sqrt(qb * qb - 4 * qa * qc)) / (2 * qa)
    assert s.max_deformation == pytest.approx(d, rel=1e-8)
    # eq. (12): dX_pl ~ X'_b^2 / (2 alpha g) is the alpha-dominated limit of that balance
    big = replace(p, alpha12=5000.0)
    sb = simulate(big, 0.05, stop_after_compressions=1)
    vb2 = p.impact_velocity**2 - w2 * b * b - 2 * p.alpha1 * g * b
    assert sb.max_deformation - b == pytest.approx(vb2 / (2 * 5000.0 * g), rel=0.01)  # spring share ~ w2 B / (alpha g) < 1 %


def test_eq5_critical_velocity_against_model():
    """V''_cr of eq. (5) is the model's X_m = B threshold up to the neglected decay.

    Tolerance 5e-4: eq. (5) drops exp(-zeta w t) over the quarter period, a relative
    error ~ (pi/4) w0 tau_v = 1.8e-4 for tau_v = 1e-6 s.
    """
    p = layer_params("ash", 0.63, 0.1, 1.0, relaxation_time=1e-6)
    assert velocity_reaching(p, p.B, rtol=1e-8) == pytest.approx(critical_velocity_elastic(p), rel=5e-4)


def test_worked_number_v2_ash():
    """Text after eq. (5): V''_cr = 3.7 m/s for ash, H = 0.1 m (eps0, eps_b of Table 1).

    The paper prints two digits (+-0.05 m/s).  With a small tau_v (beta ~ 1) eq. (5)
    gives 3.74 m/s; Stokes' tau_v = 2.4e-3 s for 20 um ash lowers it to 3.59 m/s through
    beta = 0.96 (see validation/loose_layer.md).
    """
    p = layer_params("ash", 0.63, 0.1, 1.0, relaxation_time=1e-4)
    assert critical_velocity_elastic(p) == pytest.approx(3.7, abs=0.05)
    stokes = layer_params("ash", 0.63, 0.1, 1.0)
    # by hand: omega0 = 234.53 rad/s, omega0 tau_v = 0.561, beta = 0.9598, B = 0.015909 m,
    # Delta_T = 2.89e-5 m: 0.9598 * 234.53 * 0.015909 * 1.00182 - 0.162 * 9.81 * 2.39e-3 / 2
    assert critical_velocity_elastic(stokes) == pytest.approx(3.5856, abs=1e-3)


def test_eq13_eq14_and_the_energy_balance_to_tau_cr():
    """Eq. (13) is the leading term of the model's energy balance to X = B_cr; (14) inverts (13).

    With alpha12 = alpha2 and no damping, the model's velocity that reaches B_cr is exactly
    sqrt(w^2 B_cr^2 + 2 g (alpha1 B + alpha2 (B_cr - B))) (tolerance 1e-6: bisection
    1e-8 plus integrator); eq. (13) keeps only 2 alpha2 g (B_cr - B).
    """
    p = layer_params("ash", 0.63, 0.1, 1.0, relaxation_time=1e-9)
    q = replace(p, alpha12=p.alpha2)
    exact = math.sqrt(p.omega0**2 * p.B_cr**2 + 2 * p.gravity * (p.alpha1 * p.B + p.alpha2 * (p.B_cr - p.B)))
    assert velocity_reaching(q, q.B_cr, rtol=1e-9) == pytest.approx(exact, rel=1e-6)
    v3 = critical_velocity_critical_density(p)
    assert v3 == pytest.approx(math.sqrt(2 * 106 * 9.81 * 0.1 * (0.37 / 0.44 - 0.37 / 0.484)), rel=1e-12)
    h3 = critical_layer_height(replace(p, impact_velocity=v3))
    assert h3 == pytest.approx(p.height, rel=1e-12)


def test_impossible_parameters_are_refused():
    with pytest.raises(ScenarioError, match=r"porosity: must lie in \(0, 1\)"):
        layer_params("ash", 1.3, 0.1, 1.0)
    with pytest.raises(ScenarioError, match="exceeds tau_max"):
        layer_params("ash", 0.40, 0.1, 1.0)
    with pytest.raises(ScenarioError, match="overdamped"):
        layer_params("corundum_125_160", 0.561, 0.1, 1.0)  # Stokes tau_v = 0.24 s for 140 um
    with pytest.raises(ScenarioError, match="duration"):
        simulate(layer_params("ash", 0.63, 0.1, 1.0), -1.0)
