"""Fast mode sweeps of the loose-layer model: a numba-compiled event-locating integrator.

The engine (:func:`grainpress.layer.model.simulate`) solves eqs. (7)-(10) with SciPy's
solve_ivp, one call per phase; that costs milliseconds per drop test.  A mode diagram
(drop height x bulk density, thousands of runs) uses this kernel instead: the same
piecewise right-hand side and the same phase logic, integrated with classical RK4 at a
fixed step h = T_eff / steps_per_period, where T_eff = 2 pi / omega_eff and
omega_eff^2 = omega0^2 + (alpha2 - alpha1) g / (B_cr - B) bounds the stiffness of the
gas spring plus the eq. (3) resistance ramp.  A switch is never skipped: when an event
function (X - level upwards, X' = 0) changes sign inside a step, the step is bisected
(40 halvings, i.e. to 1e-12 h) by re-integrating one RK4 step of the shortened length
from the step start, and the phase is switched at the located point, as in the engine.

A run ends at the turning point of its second compression (or when dry friction stops
the layer, or at ``t_end``): the energy of a turning point 1/2 omega0^2 X_m^2 decreases
from one compression to the next, so a compression that does not reach B is followed by
none that does, and for B <= 0 every compression is plastic; the mode is therefore fixed
by the first two compressions.  The test ``tests/layer/test_sweep.py`` checks the kernel
against solve_ivp.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: mode codes returned by :func:`simulate_modes` (index into MODE_NAMES); -1 = overdamped
MODE_NAMES = ("elastic", "single_collision", "multiple_collisions", "primarily_impact")
OVERDAMPED = -1


@njit(cache=True)
def _accel(x, v, phase, w2, c, g, a1, a2, a12, tb, tcr, t0h, h):
    """X'' of eq. (7) in a phase (1-3 impact zones, 4 release, 5 return)."""
    if phase == 2:
        if a12 > 0.0:
            alpha = a12
        else:
            alpha = a1 + (a2 - a1) * (t0h / (h - x) - tb) / (tcr - tb)
        f = -alpha * g
    elif phase == 3:
        f = -a2 * g
    elif phase == 4:
        f = a1 * g
    else:
        f = -a1 * g
    return -c * v - w2 * x + f


@njit(cache=True)
def _rk4(x, v, dt, phase, w2, c, g, a1, a2, a12, tb, tcr, t0h, h):
    k1x = v
    k1v = _accel(x, v, phase, w2, c, g, a1, a2, a12, tb, tcr, t0h, h)
    k2x = v + 0.5 * dt * k1v
    k2v = _accel(x + 0.5 * dt * k1x, k2x, phase, w2, c, g, a1, a2, a12, tb, tcr, t0h, h)
    k3x = v + 0.5 * dt * k2v
    k3v = _accel(x + 0.5 * dt * k2x, k3x, phase, w2, c, g, a1, a2, a12, tb, tcr, t0h, h)
    k4x = v + dt * k3v
    k4v = _accel(x + dt * k3x, k4x, phase, w2, c, g, a1, a2, a12, tb, tcr, t0h, h)
    xn = x + dt / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x)
    vn = v + dt / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
    return xn, vn


@njit(cache=True)
def _event(x0, v0, x1, v1, phase, zb, zcr):
    """Which switch out of ``phase`` happened between two states: 0 none, 1 level, 2 X' = 0."""
    if phase == 1:
        if x1 >= zb:
            return 1
        if v1 <= 0.0:
            return 2
    elif phase == 2:
        if x1 >= zcr:
            return 1
        if v1 <= 0.0:
            return 2
    elif phase == 3:
        if v1 <= 0.0:
            return 2
    elif phase == 4:
        if v1 >= 0.0:
            return 2
    else:
        if x1 >= 0.0:
            return 1
        if v1 <= 0.0:
            return 2
    return 0


@njit(cache=True)
def _impact_phase(x, zb, zcr):
    if x < zb:
        return 1
    if x < zcr:
        return 2
    return 3


@njit(cache=True)
def simulate_modes_kernel(height, porosity, velocity, rho_p, a1, a2, a12, tau_b, tau_cr, tau_v,
                          p_gas, g, t_end, steps_per_period):
    """Mode, collisions, first maximum and first period of many drop tests.

    Arrays in (height, porosity, velocity of equal length n), scalars for the material;
    ``a12 <= 0`` selects the eq. (3) ramp.  Returns (mode code, n_collisions,
    max_deformation [m], measured_period [s] between the first two compression maxima,
    first_compression_period [s] between the first two X = 0 upward crossings).
    """
    n = height.shape[0]
    mode = np.empty(n, dtype=np.int64)
    ncoll = np.zeros(n, dtype=np.int64)
    xmax = np.full(n, np.nan)
    period = np.full(n, np.nan)
    period_c = np.full(n, np.nan)
    for i in range(n):
        h = height[i]
        eps = porosity[i]
        tau0 = 1.0 - eps
        rho_l = rho_p * tau0
        a = math.sqrt(p_gas / (eps * rho_l))
        w0 = 0.5 * math.pi * a / h
        if w0 * tau_v >= 2.0:
            mode[i] = -1
            continue
        w2 = w0 * w0
        c = w2 * tau_v
        zb = max(h * (1.0 - tau0 / tau_b), 0.0)
        zcr = max(h * (1.0 - tau0 / tau_cr), 0.0)
        t0h = tau0 * h
        ramp = (a2 - a1) * g / max(h * tau0 * (1.0 / tau_b - 1.0 / tau_cr), 1e-300)
        weff = math.sqrt(w2 + ramp)
        dt = 2.0 * math.pi / weff / steps_per_period
        stick = a1 * g
        t = 0.0
        x = 0.0
        v = velocity[i]
        phase = _impact_phase(0.0, zb, zcr)
        ncomp = 1
        plastic = phase >= 2
        nc = 1 if plastic else 0
        tmax1 = np.nan
        while t < t_end:
            step = min(dt, t_end - t)
            x1, v1 = _rk4(x, v, step, phase, w2, c, g, a1, a2, a12, tau_b, tau_cr, t0h, h)
            ev = _event(x, v, x1, v1, phase, zb, zcr)
            if ev == 0:
                x, v, t = x1, v1, t + step
                continue
            lo = 0.0
            hi = 1.0
            xh, vh = x1, v1
            for _ in range(40):
                mid = 0.5 * (lo + hi)
                xm, vm = _rk4(x, v, mid * step, phase, w2, c, g, a1, a2, a12, tau_b, tau_cr, t0h, h)
                if _event(x, v, xm, vm, phase, zb, zcr) == 0:
                    lo = mid
                else:
                    hi = mid
                    xh, vh = xm, vm
            ev = _event(x, v, xh, vh, phase, zb, zcr)
            t = t + hi * step
            if ev == 1:
                if phase == 1:
                    x = zb
                    phase = 2 if zb < zcr else 3
                elif phase == 2:
                    x = zcr
                    phase = 3
                else:
                    x = 0.0
                    phase = _impact_phase(0.0, zb, zcr)
                    ncomp += 1
                    plastic = False
                    if ncomp == 2:
                        period_c[i] = t
                v = vh
                if phase >= 2 and phase <= 3 and not plastic:
                    plastic = True
                    nc += 1
            else:
                x = xh
                v = 0.0
                if phase <= 3:
                    if ncomp == 1:
                        xmax[i] = x
                        tmax1 = t
                    else:
                        period[i] = t - tmax1
                        break
                if abs(w2 * x) <= stick:
                    break
                phase = 4 if x > 0.0 else 5
        ncoll[i] = nc
        if tau0 >= tau_cr:
            mode[i] = 3
        elif nc == 0:
            mode[i] = 0
        elif nc == 1:
            mode[i] = 1
        else:
            mode[i] = 2
    return mode, ncoll, xmax, period, period_c


def simulate_modes(material, height, porosity, velocity, *, relaxation_time=None, alpha12=None,
                   gas_pressure=101325.0, gravity=9.81, t_end=1.0, steps_per_period=1000):
    """Vectorised drop tests of one material: arrays (broadcast) of H0 [m], eps0 [-], V0 [m/s].

    Returns a dict of arrays: ``mode`` (codes into MODE_NAMES, -1 overdamped),
    ``n_collisions`` (capped at 2: the sweep stops after two compressions),
    ``max_deformation``, ``measured_period`` (first two compression maxima), ``first_compression_period``
    (:attr:`LayerSolution.measured_period` and :attr:`LayerSolution.first_compression_period`).
    """
    h, eps, v0 = np.broadcast_arrays(np.asarray(height, float), np.asarray(porosity, float), np.asarray(velocity, float))
    shape = h.shape
    tau_v = material.tau_v() if relaxation_time is None else float(relaxation_time)
    mode, nc, xm, per, perc = simulate_modes_kernel(
        np.ascontiguousarray(h.ravel()), np.ascontiguousarray(eps.ravel()), np.ascontiguousarray(v0.ravel()),
        float(material.particle_density), float(material.alpha1), float(material.alpha2),
        -1.0 if alpha12 is None else float(alpha12), float(material.tau_b), float(material.tau_cr),
        tau_v, float(gas_pressure), float(gravity), float(t_end), float(steps_per_period),
    )
    return {
        "mode": mode.reshape(shape),
        "n_collisions": nc.reshape(shape),
        "max_deformation": xm.reshape(shape),
        "measured_period": per.reshape(shape),
        "first_compression_period": perc.reshape(shape),
    }
