"""Closed forms and per-run measurements behind the loose-layer paper's Figs. 3b-d, 4, Table 1 and eq. (12).

Source: "Influence of porosity on the dynamic properties of a loose granular layer"
(``papers/loose-layer-impact-porosity.txt``).  Every function here is pure (inputs in,
numbers out); ``validation.py`` calls them and ``validation/loose_layer.md`` reports them.

Readings of the paper used here (each one is tested, and written down with its reason on
the page):

* **eps_b of Table 1.**  The measured eps_b* (footnote: "determined for V0 = 0.77 m/s")
  is where the pressures change abruptly in a drop at V0 = 0.77 m/s, i.e. (in the model)
  the initial density whose first, elastic compression X_m just reaches the available
  deformation B.  The computed eps_b is then the *structural* boundary: tau_b =
  tau* / (1 - X_m(tau*)/H0) with tau* = 1 - eps_b* (:func:`structural_porosity_b`).  The
  measured value is looser than the structural one by the elastic deformation X_m/H0 ~
  2 V0/(pi a), which is the paper's "excess of the experimental eps_b over the computed".
* **eq. (12).**  Delta X_pl = X_b^2/(2 alpha g) with X_b the compression rate at X = B
  (as in model.py, interpretation 4) and Delta X_vp = Delta_l Phi (1 - exp(-delta)) with
  Phi = (1 - Delta_T/Delta_l)/beta (the release branch of eq. 11, X >= 0).  The equality
  is the condition that the second compression maximum Delta_l - Delta X_vp just reaches
  B again, i.e. the single/multiple collision boundary tau_vp (:func:`tau_vp_eq12`).
* **The transition zone of eq. (15).**  For tau_b <= tau0 < tau_cr (B = 0), the step
  between the first two compression maxima is, without viscous damping,
  [3 pi/2 + asin(Delta_T/A2) + atan(omega0 V1/(alpha_c g))] / omega0, with A2 = Delta_l - 3
  Delta_T the amplitude of the return swing, V1 = omega0 sqrt(A2^2 - Delta_T^2) the rate at
  which the second compression starts and alpha_c the skeleton resistance it meets
  (:func:`frequency_ratio_two_phase`).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from scipy.optimize import brentq

from .materials import LayerMaterial
from .model import (
    IMPACT_LOOSE,
    IMPACT_STABLE,
    IMPACT_TRANSITION,
    LayerParameters,
    alpha12_eq3,
    simulate,
)

PI = math.pi


def parameters(mat: LayerMaterial, porosity: float, height: float, velocity: float, relaxation_time: float | None,
               alpha12: float | None = None, **overrides) -> LayerParameters:
    """LayerParameters of a material at (eps0, H0, V0); tau_v None = the material's (Stokes) value."""
    kw = dict(
        height=height, porosity=porosity, particle_density=mat.particle_density, alpha1=mat.alpha1,
        alpha2=mat.alpha2, tau_b=mat.tau_b, tau_cr=mat.tau_cr, tau_max=mat.tau_max,
        relaxation_time=mat.tau_v() if relaxation_time is None else relaxation_time,
        impact_velocity=velocity, alpha12=alpha12,
    )
    kw.update(overrides)
    return LayerParameters(**kw)


# --- the damped Coulomb oscillator in closed form -------------------------------------------
def _free(t, x0, v0, w0, c, f):
    """X(t), X'(t) of X'' + c X' + w0^2 X = f from (x0, v0) (underdamped)."""
    xe = f / w0**2
    s = 0.5 * c
    wd = math.sqrt(w0**2 - s * s)
    a = x0 - xe
    b = (v0 + s * a) / wd
    e = np.exp(-s * t)
    co, si = np.cos(wd * t), np.sin(wd * t)
    x = xe + e * (a * co + b * si)
    v = e * ((-s * a + wd * b) * co + (-s * b - wd * a) * si)
    return x, v


def elastic_first_maximum(p: LayerParameters) -> tuple[float, float]:
    """(t_m, X_m): first maximum of X'' + omega0^2 tau_v X' + omega0^2 X = -alpha1 g, X(0) = 0, X'(0) = V0.

    This is the first compression of the model while it stays below B (elastic mode).
    X' = 0 where tan(omega_d t) = V0 / (s C + omega_d A), A = Delta_T, C = (V0 + s A)/omega_d,
    s = omega0^2 tau_v / 2 (closed form, no root finding).
    """
    w0, c, g = p.omega0, p.omega0**2 * p.relaxation_time, p.gravity
    s = 0.5 * c
    wd = math.sqrt(w0**2 - s * s)
    a = p.friction_offset()  # x0 - xe with xe = -Delta_T
    cc = (p.impact_velocity + s * a) / wd
    t_m = math.atan2(p.impact_velocity, s * cc + wd * a) / wd
    x_m = float(_free(t_m, 0.0, p.impact_velocity, w0, c, -p.alpha1 * g)[0])
    return t_m, x_m


def elastic_rate_at(p: LayerParameters, level: float) -> tuple[float, float]:
    """(t_b, X_b): time and compression rate at which the elastic first compression reaches X = level.

    NaN if the elastic first maximum stays below ``level``.
    """
    t_m, x_m = elastic_first_maximum(p)
    if not 0.0 < level <= x_m:
        return math.nan, math.nan
    w0, c, g = p.omega0, p.omega0**2 * p.relaxation_time, p.gravity
    f = -p.alpha1 * g
    t_b = brentq(lambda t: _free(t, 0.0, p.impact_velocity, w0, c, f)[0] - level, 0.0, t_m, xtol=1e-16, rtol=1e-15)
    return t_b, float(_free(t_b, 0.0, p.impact_velocity, w0, c, f)[1])


# --- Table 1: eps_b* (measured at V0 = 0.77 m/s) against the computed eps_b ------------------
def structural_porosity_b(mat: LayerMaterial, height: float, velocity: float = 0.77,
                          relaxation_time: float | None = 2e-4) -> dict:
    """The structural eps_b whose elastic limit, for a drop at ``velocity``, lies at the measured eps_b*.

    A layer at tau* = 1 - eps_b* dropped at V0 is compressed elastically by X_m (closed form,
    :func:`elastic_first_maximum`); it just reaches the unstable-structure limit if
    B = H0 (1 - tau*/tau_b) = X_m, i.e. tau_b = tau* / (1 - X_m/H0).  Returns eps_b (that
    structural value), X_m, b = X_m/H0 and the excess eps_b*/eps_b - 1.
    """
    eps_star = mat.porosity_b
    p = parameters(mat, eps_star, height, velocity, relaxation_time)  # X_m does not depend on tau_b
    _, x_m = elastic_first_maximum(p)
    b = x_m / height
    tau_b = (1.0 - eps_star) / (1.0 - b)
    eps_b = 1.0 - tau_b
    return {"eps_b_measured": eps_star, "eps_b_computed": eps_b, "elastic_deformation": x_m, "b": b,
            "excess": eps_star / eps_b - 1.0, "sound_speed": p.sound_speed, "omega0": p.omega0}


# --- eq. (12): the single / multiple collision boundary tau_vp ---------------------------------
def eq12_terms(p: LayerParameters, alpha: float | None = None) -> dict:
    """Delta X_pl and Delta X_vp of eq. (12) for a layer below tau_b whose first compression passes B.

    X_b = compression rate at X = B (closed form of the elastic phase).  ``alpha`` a number:
    the printed Delta X_pl = X_b^2/(2 alpha g) with that constant alpha12 and Delta_l =
    B + Delta X_pl; ``alpha`` None: Delta_l from the full model (eq. 3 ramp, gas spring
    included) and Delta X_pl = Delta_l - B.  Then Phi = (1 - Delta_T/Delta_l)/beta and
    Delta X_vp = Delta_l Phi (1 - exp(-delta)).  NaN entries when X_m < B or B <= 0.
    """
    nan = dict(X_b=math.nan, dX_pl=math.nan, dX_vp=math.nan, delta_l=math.nan)
    if p.B <= 0.0:
        return nan
    _, x_b = elastic_rate_at(p, p.B)
    if not math.isfinite(x_b):
        return nan
    if alpha is None:
        delta_l = simulate(p, 10.0 * p.period_l, stop_after_compressions=1).max_deformation
        dx_pl = delta_l - p.B
    else:
        dx_pl = x_b**2 / (2.0 * alpha * p.gravity)
        delta_l = p.B + dx_pl
    phi = (1.0 - p.friction_offset() / delta_l) / p.beta
    dx_vp = delta_l * phi * (1.0 - math.exp(-p.delta))
    return dict(X_b=x_b, dX_pl=dx_pl, dX_vp=dx_vp, delta_l=delta_l)


def elastic_limit_density(mat: LayerMaterial, height: float, velocity: float, relaxation_time: float) -> float:
    """tau0 at which the elastic first maximum X_m equals B (the eq. 5 boundary at this V0)."""
    def f(tau0):
        p = parameters(mat, 1.0 - tau0, height, velocity, relaxation_time)
        return elastic_first_maximum(p)[1] - p.B
    return brentq(f, 0.5 * mat.tau_b, mat.tau_b * (1 - 1e-12), xtol=1e-14)


def tau_vp_eq12(mat: LayerMaterial, height: float, velocity: float, relaxation_time: float,
                alpha: float | None = None) -> float:
    """tau_vp: the initial density below tau_b at which eq. (12) holds, Delta X_pl = Delta X_vp.

    Searched between the elastic limit (X_m = B, Delta X_pl = 0 < Delta X_vp) and tau_b
    (B -> 0, Delta X_vp -> (1 - e^-delta) Delta X_pl / beta < Delta X_pl).  NaN if no sign change.
    """
    lo = elastic_limit_density(mat, height, velocity, relaxation_time) * (1 + 1e-9)
    hi = mat.tau_b * (1 - 1e-9)

    def f(tau0):
        t = eq12_terms(parameters(mat, 1.0 - tau0, height, velocity, relaxation_time), alpha)
        return t["dX_pl"] - t["dX_vp"]

    flo, fhi = f(lo), f(hi)
    if not (math.isfinite(flo) and math.isfinite(fhi)) or flo * fhi > 0.0:
        return math.nan
    return brentq(f, lo, hi, xtol=1e-12)


def tau_vp_model(mat: LayerMaterial, height: float, velocity: float, relaxation_time: float,
                 alpha12: float | None = None, xtol: float = 1e-6) -> float:
    """The model's own single/multiple boundary: the tau0 at which the second compression maximum reaches B.

    Bisection on tau0 with the full solve_ivp model (two compressions), between the elastic
    limit and tau_b.
    """
    lo = elastic_limit_density(mat, height, velocity, relaxation_time) * (1 + 1e-9)
    hi = mat.tau_b * (1 - 1e-9)

    def multiple(tau0):
        p = parameters(mat, 1.0 - tau0, height, velocity, relaxation_time, alpha12)
        return simulate(p, 20.0 * p.period_l, stop_after_compressions=2).n_collisions >= 2

    if multiple(lo) or not multiple(hi):
        return math.nan
    while hi - lo > xtol:
        mid = 0.5 * (lo + hi)
        if multiple(mid):
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi)


# --- eq. (15) between tau_b and tau_cr: the two-phase closed form ------------------------------
def frequency_ratio_two_phase(delta_l: float, omega0: float, friction_offset: float, alpha_c: float,
                              gravity: float = 9.81, ramp_stiffness: float = 0.0) -> float:
    """omega_c/omega_l from the step between the first two compression maxima, no viscous damping, B = 0.

    From the first maximum Delta_l: release about +Delta_T for half a period (to 2 Delta_T -
    Delta_l), return about -Delta_T with amplitude A2 = Delta_l - 3 Delta_T, reaching X = 0
    after a phase pi/2 + asin(Delta_T/A2) at the rate V1 = omega0 sqrt(A2^2 - Delta_T^2); the
    second compression meets the skeleton resistance (alpha_c + k X) g, k = ``ramp_stiffness``
    = d alpha12/dX, i.e. a spring omega_e^2 = omega0^2 + k g about -alpha_c g/omega_e^2, and
    stops after the time atan(omega_e V1 / (alpha_c g)) / omega_e.  Hence::

        omega_c/omega_l = 2 pi / (3 pi/2 + asin(Delta_T/A2) + (omega0/omega_e) atan(omega_e V1 / (alpha_c g)))

    1 for alpha_c, k -> 0 and Delta_T -> 0; 4/3 for alpha_c -> infinity and Delta_T -> 0.  NaN
    if the layer sticks before the second compression (A2 <= Delta_T).
    """
    a2 = delta_l - 3.0 * friction_offset
    if not a2 > friction_offset:
        return math.nan
    v1 = omega0 * math.sqrt(a2 * a2 - friction_offset**2)
    we = math.sqrt(omega0**2 + ramp_stiffness * gravity)
    phase = 1.5 * PI + math.asin(friction_offset / a2) + omega0 / we * math.atan(we * v1 / (alpha_c * gravity))
    return 2.0 * PI / phase


def transition_closed_form(p: LayerParameters, delta_l: float) -> dict:
    """The terms of :func:`frequency_ratio_two_phase` for a layer at tau0 >= tau_b (B = 0).

    alpha_c = eq. (3) at tau0 (the constant alpha12 if one is given; alpha2 at or above
    tau_cr); k = d alpha12/dX at X = 0 = (alpha2 - alpha1)/(tau_cr - tau_b) tau0/H0 for the
    ramp (0 for a constant alpha12 or above tau_cr).  ``delta_l`` is the first maximum.
    """
    dt = p.friction_offset()
    if p.bulk_density >= p.tau_cr:
        a, k = p.alpha2, 0.0
    elif p.alpha12 is not None:
        a, k = p.alpha12, 0.0
    else:
        a = float(alpha12_eq3(p.bulk_density, p.alpha1, p.alpha2, p.tau_b, p.tau_cr))
        k = (p.alpha2 - p.alpha1) / (p.tau_cr - p.tau_b) * p.bulk_density / p.height
    a2 = delta_l - 3.0 * dt
    v1 = p.omega0 * math.sqrt(a2 * a2 - dt * dt) if a2 > dt else math.nan
    return {
        "alpha_c": a, "ramp_stiffness": k, "A2": a2, "V1": v1, "friction_ratio": dt / a2 if a2 > 0 else math.nan,
        "kappa": a * p.gravity / (p.omega0 * v1) if v1 > 0 else math.nan,
        "ratio": frequency_ratio_two_phase(delta_l, p.omega0, dt, a, p.gravity, k),
    }


# --- Figs. 3b, 3c and 4: pressures of the first pulse ------------------------------------------
def first_pulse(p: LayerParameters, samples: int = 4000) -> dict:
    """Peaks of P, P_g, P_p over the first compression (impact to its maximum) and the P_g(X) loop.

    The first compression and the release that follows are sampled on the dense output
    (``samples`` points each); the peaks are the largest sampled values (the skeleton's
    largest value, M alpha g at the deepest point, is exact).  Returns the peaks [Pa], their
    dimensionless values P/(M g) (the paper's tilde P), Delta_l, the bulk density reached and
    the gas-pressure loop (X, P_g) of compression and release.
    """
    s = simulate(p, 40.0 * p.period_l, stop_after_compressions=2)
    t_pl = s.t_pl
    t1 = np.linspace(0.0, t_pl, samples)
    ev = s.evaluate(t1)
    # release: from the maximum to the next turning point (or the end of the run)
    after = s.turning_time[s.turning_time > t_pl * (1 + 1e-12)]
    t_end = float(after[0]) if after.size else s.end_time
    t2 = np.linspace(t_pl, min(t_end, s.end_time), samples)
    ev2 = s.evaluate(t2)
    m, g = p.mass_per_area, p.gravity
    x_m = s.max_deformation
    phase_at_max = int(ev["phase"][-1])
    if phase_at_max == IMPACT_TRANSITION:
        alpha_max = float(p.alpha_transition(x_m))
    elif phase_at_max == IMPACT_STABLE:
        alpha_max = p.alpha2
    else:
        alpha_max = p.alpha1
    k_peak = int(np.argmax(ev["gas_pressure"]))
    out = {
        "mode": s.mode,
        "max_deformation": x_m,
        "deformation_at_peak_gas": float(ev["deformation"][k_peak]),
        "bulk_density_reached": float(p.bulk_density_at(x_m)),
        "peak_total_pressure": float(np.max(ev["total_pressure"])),
        "peak_gas_pressure": float(np.max(ev["gas_pressure"])),
        "peak_skeleton_pressure": m * alpha_max * g,
        "alpha_at_maximum": alpha_max,
        "plastic": phase_at_max != IMPACT_LOOSE,
        "gas_stiffness": m * p.omega0**2,  # dP_g/dX = (pi/2)^2 P_a / (eps0 H0)
        "loop_opening": _loop_opening(ev["deformation"], ev["gas_pressure"], ev2["deformation"], ev2["gas_pressure"]),
        "loop_deformation": np.concatenate([ev["deformation"], ev2["deformation"]]),
        "loop_gas_pressure": np.concatenate([ev["gas_pressure"], ev2["gas_pressure"]]),
    }
    for k in ("total", "gas", "skeleton"):
        out[f"peak_{k}_dimensionless"] = out[f"peak_{k}_pressure"] / (m * g)
    return out


def _loop_opening(x_up, p_up, x_down, p_down) -> float:
    """Largest P_g(compression) - P_g(release) at the same X over 0 <= X <= Delta_l (filtration hysteresis)."""
    x_down, p_down = x_down[::-1], p_down[::-1]  # release runs from Delta_l downwards
    sel = (x_up >= max(0.0, x_down.min())) & (x_up <= x_down.max())
    if not np.any(sel):
        return 0.0
    return float(np.max(p_up[sel] - np.interp(x_up[sel], x_down, p_down)))


def gas_stiffness_closed_form(porosity: float, height: float, gas_pressure: float = 101325.0) -> float:
    """dP_g/dX = (pi/2)^2 P_a / (eps0 H0) [Pa/m]: the gas spring per unit compression (eq. 11's P_pl/Delta_l x pi/2)."""
    return (0.5 * PI) ** 2 * gas_pressure / (porosity * height)


# --- tau_v: the range the paper's materials allow ----------------------------------------------
def relaxation_time_range(mat: LayerMaterial, porosity: float, gas_viscosity: float = 1.81e-5) -> dict:
    """Stokes' tau_v = rho_p d^2/(18 mu) and the hindered (Carman-Kozeny) value in a packed fill.

    In a fill of porosity eps the drag on a particle is the Carman-Kozeny one, beta =
    180 mu (1 - eps)^2 / (eps d^2) per unit volume, so the particle velocity relaxes in
    rho_p (1 - eps) / beta = rho_p eps d^2 / (180 mu (1 - eps)) = Stokes x eps / (10 (1 - eps)).
    """
    stokes = mat.stokes_relaxation_time(gas_viscosity)
    return {"stokes": stokes, "carman_kozeny": stokes * porosity / (10.0 * (1.0 - porosity))}


def with_relaxation_time(p: LayerParameters, tau_v: float) -> LayerParameters:
    return replace(p, relaxation_time=tau_v)
