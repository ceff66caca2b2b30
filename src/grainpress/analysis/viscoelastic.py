"""Analysis of viscoelastic granular lattices (Selvaraju, Joshi & Karanjgaokar, "Viscoelastic
mechanics of two-dimensional granular lattices", JMPS 2024; the paper in
``shared/papers/fem-viscoelastic-lattices.txt``).

Pure functions: arrays or scalars in, numbers or arrays out; nothing here runs a
simulation or modifies its inputs.  Equation numbers are the paper's.

Sign convention.  As in the rest of :mod:`grainpress.analysis`, **compression is
positive**: the normalized displacement ``Delta_bar = Delta / L_y0 >= 0`` is the nominal
compressive cell strain and the normalized force ``sigma_bar >= 0`` is compressive.  The
paper writes the areal strains of eq. (8) signed (``eps_c, eps_p <= 0``); here their
magnitudes ``e_c = -eps_c`` and ``e_p = -eps_p`` are used.  Reading of eqs. (10)-(11): the
paper's ``eps_p = alpha (eps_c)^n`` with ``eps_c < 0`` and non-integer ``n`` only makes sense
as a sign-preserving power, ``eps_p = -alpha |eps_c|^n``, i.e. ``e_p = alpha e_c^n``; with
it eq. (9) gives eq. (10) as ``phi = 1 - (1 - phi0)(1 - alpha e_c^n) / (1 - e_c)``, and
setting ``phi = 0`` gives eq. (11) as ``e_cr - phi0 - alpha (1 - phi0) e_cr^n = 0`` (the
paper's ``eps + phi0 - alpha (1 - phi0) eps^n = 0`` is the same equation in the signed
strain with that power).  Its incompressible limit ``alpha = 0`` gives ``e_cr = phi0``
(area conservation), which the tests check.

Stress sign in the triaxiality (Fig. 14): tension positive, ``p = tr(sigma) / 3``, so a
compressed particle has negative triaxiality, as in the paper.

Functions
---------
relaxation_moduli_ratio   G(t)/G0, K(t)/K0 of eq. (3) from the modulus ratios
poisson_laplace           eq. (A.1): the Laplace transform of nu(t)
poisson_ratio             nu(t): the exact inverse transform of eq. (A.1)
normalized_force          eq. (5): sigma_bar = (1 - nu(t)^2) / E0 * F / A0
normalized_displacement   eq. (5): Delta_bar = Delta / L_y0
energy_ratio              E = D_visc / W_elastic (section 3.1) and its peak
two_regime_fit            eq. (6) with the threshold at the peak of E, parameters and R^2
porosity                  eq. (7)
porosity_model            eq. (10)
particle_areal_strain     e_p from phi, phi0 and e_c (eq. 9 inverted; Fig. B.4)
porosity_fit              eq. (10) fitted: alpha, n and R^2
critical_strain           eq. (11): e_cr at phi = 0
critical_time             t_cr = e_cr lambda0 / v0 (section 5.3)
porosity_recovery         unloading recovery split into elastic and viscoelastic parts
element_areas             current triangle areas
triaxiality               T = p / sigma_eq per element (section 5.4, Fig. 14)
volume_averaged_pressure  p_bar = sum(p_e a_e) / sum(a_e)
pressure_over_shear_modulus  p_bar(t) / G(t) (Fig. 15)
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import brentq, least_squares

from grainpress.analysis._checks import AnalysisError, array, positive
from grainpress.analysis.compaction2d import element_areas as _signed_areas

__all__ = ["critical_strain", "critical_time", "element_areas", "energy_ratio", "normalized_displacement",
           "normalized_force", "particle_areal_strain", "poisson_laplace", "poisson_ratio", "porosity",
           "porosity_fit", "porosity_model", "porosity_recovery", "pressure_over_shear_modulus",
           "relaxation_moduli_ratio", "triaxiality", "two_regime_fit", "volume_averaged_pressure"]


def _series(name, value, n=None):
    a = array(name, value, (None if n is None else n,))
    return a


def _ratio(name, value):
    v = float(value)
    if not np.isfinite(v) or v < 1.0:
        raise AnalysisError(f"{name}: a relaxation modulus ratio (instantaneous over long-term) must be >= 1, "
                            f"got {value!r}")
    return v


# ----------------------------------------------------------------------- material functions
def relaxation_moduli_ratio(t, G_hat: float, K_hat: float, tau_g: float, tau_hat: float):
    """Normalized relaxation moduli of eq. (3) with one Prony term each:
    ``G(t)/G0 = 1 - g1 (1 - exp(-t/tau_g))``, ``g1 = 1 - 1/G_hat``, and the same for the
    bulk with ``k1 = 1 - 1/K_hat`` and ``tau_k = tau_g / tau_hat`` (``tau_hat = 0``: no bulk
    relaxation, ``tau_k = inf``).  Returns ``(g, k)`` arrays shaped like ``t``."""
    t = np.asarray(t, dtype=np.float64)
    G_hat, K_hat = _ratio("G_hat", G_hat), _ratio("K_hat", K_hat)
    tau_g = positive("tau_g", tau_g)
    tau_hat = positive("tau_hat", tau_hat, allow_zero=True)
    g = 1.0 - (1.0 - 1.0 / G_hat) * (1.0 - np.exp(-t / tau_g))
    k = 1.0 - (1.0 - 1.0 / K_hat) * (1.0 - np.exp(-t * tau_hat / tau_g)) if tau_hat > 0 else np.ones_like(t)
    return g, k


def _poisson_polys(G0, K0, G_hat, K_hat, tau_g, tau_hat):
    """Numerator N(s) and denominator D(s) of s nu(s) = N(s) / (2 D(s)), eq. (A.1)
    multiplied by s (numpy.polynomial coefficient order: s^0, s^1, s^2)."""
    P = np.polynomial.Polynomial
    st = P([0.0, tau_g])                      # s tau_g
    one = P([1.0])
    N = K_hat * st * (3 * G_hat * K0 * (one + st) - 2 * G0 * (one + G_hat * st)) \
        + tau_hat * (3 * G_hat * K0 * (one + st) - 2 * K_hat * (G0 * one + G_hat * G0 * st))
    D = K_hat * st * (G0 + 3 * G_hat * K0 + G_hat * (G0 + 3 * K0) * st) \
        + tau_hat * (3 * G_hat * K0 * (one + st) + K_hat * (G0 * one + G_hat * G0 * st))
    return N, D


def _check_material(G0, K0, G_hat, K_hat, tau_g, tau_hat):
    return (positive("G0", G0), positive("K0", K0), _ratio("G_hat", G_hat), _ratio("K_hat", K_hat),
            positive("tau_g", tau_g), positive("tau_hat", tau_hat, allow_zero=True))


def poisson_laplace(s, G0: float, K0: float, G_hat: float, K_hat: float, tau_g: float, tau_hat: float):
    """Eq. (A.1) literally: the Laplace transform ``nu(s)`` of the time-dependent Poisson's
    ratio of a standard linear solid in shear (``G_hat = G0/Ginf``, ``tau_g``) and in bulk
    (``K_hat = K0/Kinf``, ``tau_k = tau_g/tau_hat``), ``s`` the Laplace variable [1/s].

    Reading: eq. (A.1) is the correspondence-principle relation
    ``s nu(s) = (3 K*(s) - 2 G*(s)) / (2 (3 K*(s) + G*(s)))`` with the Carson transforms
    ``G*(s) = s G(s) = G0 (1 + G_hat s tau_g) / (G_hat (1 + s tau_g))`` (and ``K*`` alike),
    multiplied through by ``G_hat K_hat (1 + s tau_g)(tau_hat + s tau_g)``; the expansion
    matches the paper's formula term by term."""
    s = np.asarray(s, dtype=np.float64)
    if np.any(s <= 0):
        raise AnalysisError("s: the Laplace variable must be > 0")
    N, D = _poisson_polys(*_check_material(G0, K0, G_hat, K_hat, tau_g, tau_hat))
    return N(s) / (2.0 * s * D(s))


def poisson_ratio(t, G0: float, K0: float, G_hat: float, K_hat: float, tau_g: float, tau_hat: float):
    """Time-dependent Poisson's ratio ``nu(t)``: the exact inverse Laplace transform of eq. (A.1)
    (Fig. A.1(c)).  ``nu(s) = N(s) / (2 s D(s))`` is rational with simple poles at 0 and at
    the (real, negative) roots ``r_i`` of ``D``, so by residues::

        nu(t) = N(0) / (2 D(0)) + sum_i N(r_i) / (2 r_i D'(r_i)) exp(r_i t)

    Limits: ``nu(0) = (3K0 - 2G0)/(2(3K0 + G0)) = nu0``; ``nu(inf)`` the same with the relaxed
    moduli (``K0`` itself when ``tau_hat = 0``); ``nu`` constant when ``tau_hat = 1`` and
    ``K_hat = G_hat`` (shear and bulk relax alike)."""
    t = np.asarray(t, dtype=np.float64)
    G0, K0, G_hat, K_hat, tau_g, tau_hat = _check_material(G0, K0, G_hat, K_hat, tau_g, tau_hat)
    if np.any(t < 0):
        raise AnalysisError("t: times must be >= 0")
    if G_hat == 1.0 and (K_hat == 1.0 or tau_hat == 0.0):  # elastic: nu = nu0
        return np.full(t.shape, (3 * K0 - 2 * G0) / (2 * (3 * K0 + G0)))
    N, D = _poisson_polys(G0, K0, G_hat, K_hat, tau_g, tau_hat)
    if tau_hat == 0.0:  # tau_k = inf: N and D share the factor s; cancel it
        N, D = np.polynomial.Polynomial(N.coef[1:]), np.polynomial.Polynomial(D.coef[1:])
    out = np.full(t.shape, N(0.0) / (2.0 * D(0.0)))
    roots = D.roots()
    scale = np.abs(roots).max()
    if np.any(np.abs(roots.imag) > 1e-9 * scale) or (
            roots.size > 1 and abs(roots[0].real - roots[1].real) <= 1e-9 * scale):
        raise AnalysisError(f"poisson_ratio: eq. (A.1) has repeated or complex poles {roots} for these parameters")
    dD = D.deriv()
    for r in roots.real:
        out = out + N(r) / (2.0 * r * dD(r)) * np.exp(r * t)
    return out


# ----------------------------------------------------------------------- eq. (5)
def normalized_force(stress, E0: float, nu):
    """Eq. (5): ``sigma_bar = (1 - nu(t)^2) / E0 * F / A0``, ``stress = F / A0`` the
    macroscopic force in the loading direction over the initial cell area (per unit
    thickness in 2D: force per thickness over L_x0) [Pa], ``E0`` the instantaneous Young's
    modulus, ``nu`` the time-dependent Poisson's ratio (a scalar or one value per sample,
    e.g. :func:`poisson_ratio` at the sample times)."""
    st = _series("stress", stress)
    E0 = positive("E0", E0)
    nu = np.broadcast_to(np.asarray(nu, dtype=np.float64), st.shape) if np.ndim(nu) == 0 else _series("nu", nu, st.size)
    if np.any(nu <= -1) or np.any(nu >= 0.5):
        raise AnalysisError("nu: Poisson's ratios must lie in (-1, 0.5)")
    return (1.0 - nu ** 2) / E0 * st


def normalized_displacement(displacement, L0: float):
    """Eq. (5): ``Delta_bar = Delta / L_y0`` (compressive displacement positive)."""
    return _series("displacement", displacement) / positive("L0", L0)


# ----------------------------------------------------------------------- energy ratio, eq. (6)
def energy_ratio(viscous, stored, min_stored: float = 0.0):
    """The ratio ``E = D_visc / W_elastic`` of viscous dissipation to stored elastic energy
    (ABAQUS ALLCD / ALLSE, section 3.1, Fig. 4) and its peak.

    Samples with ``stored <= min_stored`` (the unloaded start, where both vanish) get NaN.
    Returns ``{"ratio", "peak", "peak_index"}``; the peak is the largest finite ratio."""
    d = _series("viscous", viscous)
    w = _series("stored", stored, d.size)
    ok = w > float(min_stored)
    ratio = np.full(d.shape, np.nan)
    ratio[ok] = d[ok] / w[ok]
    if not np.any(ok):
        raise AnalysisError("stored: no sample with positive stored energy")
    i = int(np.nanargmax(ratio))
    return {"ratio": ratio, "peak": float(ratio[i]), "peak_index": i}


def _r2(y, f):
    ss = float(np.sum((y - y.mean()) ** 2))
    return 1.0 - float(np.sum((y - f) ** 2)) / ss if ss > 0 else float("nan")


def _power_fit(x, y):
    """Least squares of ``y = S x^beta``: log-linear start, refined on the linear residual."""
    if x.size < 2:
        raise AnalysisError(f"two_regime_fit: a regime needs at least 2 samples with x, y > 0, got {x.size}")
    beta, logS = np.polyfit(np.log(x), np.log(y), 1)
    scale = float(np.max(np.abs(y)))
    res = least_squares(lambda p: (p[0] * x ** p[1] - y) / scale, [np.exp(logS), beta], method="lm")
    S, b = float(res.x[0]), float(res.x[1])
    return S, b, _r2(y, S * x ** b)


def two_regime_fit(displacement, force, ratio=None, min_points: int = 3, min_peak: float = 1.0):
    """Eq. (6): ``sigma_bar = S0 Delta_bar^beta0`` for ``Delta_bar <= Delta_th`` and
    ``S1 Delta_bar^beta1`` above, the threshold ``Delta_th`` at the peak of the energy
    ratio ``E`` (``ratio``, e.g. ``energy_ratio(...)["ratio"]``).

    The paper finds a threshold only where ``E`` has an interior peak above 1 (viscous
    dissipation first dominating, then elasticity, Fig. 4); otherwise (e.g. at 1/s) the
    curve is one elasticity-governed power law.  Here: a threshold exists when ``ratio`` is
    given, its maximum exceeds ``min_peak`` and lies with at least ``min_points`` fitted
    samples on each side; then both regimes are fitted, else only ``S1, beta1``.  Only
    samples with ``Delta_bar > 0`` and ``sigma_bar > 0`` are fitted (least squares on the
    linear residual, as FMINCON on the curve).

    Returns ``{"threshold", "S0", "beta0", "S1", "beta1", "r2", "r2_0", "r2_1", "n0", "n1"}``
    (``threshold`` and the regime-0 values NaN without a threshold; ``r2`` of the whole
    piecewise model)."""
    x = _series("displacement", displacement)
    y = _series("force", force, x.size)
    use = (x > 0) & (y > 0)
    r = None
    if ratio is not None:
        r = np.asarray(ratio, dtype=np.float64)
        if r.shape != x.shape:
            raise AnalysisError(f"ratio: expected shape {x.shape}, got {r.shape}")
    th = float("nan")
    if r is not None and np.any(np.isfinite(r[use])):
        rr = np.where(use & np.isfinite(r), r, -np.inf)
        i = int(np.argmax(rr))
        n_lo = int(np.sum(use & (x <= x[i])))
        n_hi = int(np.sum(use & (x > x[i])))
        if rr[i] > min_peak and n_lo >= min_points and n_hi >= min_points:
            th = float(x[i])
    out = {"threshold": th, "S0": float("nan"), "beta0": float("nan"), "r2_0": float("nan"), "n0": 0}
    xf, yf = x[use], y[use]
    if np.isfinite(th):
        lo = xf <= th
        out["S0"], out["beta0"], out["r2_0"] = _power_fit(xf[lo], yf[lo])
        out["n0"] = int(lo.sum())
        hi = ~lo
    else:
        hi = np.ones(xf.size, bool)
    out["S1"], out["beta1"], out["r2_1"] = _power_fit(xf[hi], yf[hi])
    out["n1"] = int(hi.sum())
    model = np.where(xf <= th, out["S0"] * xf ** out["beta0"], out["S1"] * xf ** out["beta1"]) \
        if np.isfinite(th) else out["S1"] * xf ** out["beta1"]
    out["r2"] = _r2(yf, model)
    return out


# ----------------------------------------------------------------------- porosity, eqs. (7)-(11)
def porosity(particle_area, cell_area):
    """Eq. (7): ``phi = 1 - A_p / A_c`` (``A_p`` the current total particle area, ``A_c``
    the current cell area; scalars or series)."""
    ap = np.asarray(particle_area, dtype=np.float64)
    ac = np.asarray(cell_area, dtype=np.float64)
    if np.any(ac <= 0) or np.any(ap < 0):
        raise AnalysisError("cell_area must be > 0 and particle_area >= 0")
    return 1.0 - ap / ac


def porosity_model(cell_strain, phi0: float, alpha: float, n: float):
    """Eq. (10): ``phi = 1 - (1 - phi0)(1 - alpha e_c^n) / (1 - e_c)``, ``e_c`` the
    compressive nominal cell areal strain (``= Delta_bar`` with L_x fixed); see the module
    docstring for the sign reading."""
    e = np.asarray(cell_strain, dtype=np.float64)
    if np.any(e < 0) or np.any(e >= 1):
        raise AnalysisError("cell_strain: compressive areal strains must lie in [0, 1)")
    return 1.0 - (1.0 - phi0) * (1.0 - alpha * e ** n) / (1.0 - e)


def particle_areal_strain(phi, phi0: float, cell_strain):
    """The compressive particle areal strain ``e_p = -eps_p`` of eq. (8) from the porosity,
    by eq. (9): ``1 - e_p = (1 - phi)(1 - e_c) / (1 - phi0)`` (Fig. B.4)."""
    p = _series("phi", phi)
    e = _series("cell_strain", cell_strain, p.size)
    return 1.0 - (1.0 - p) * (1.0 - e) / (1.0 - float(phi0))


def porosity_fit(cell_strain, phi, phi0: float | None = None):
    """Fit the two parameters ``alpha, n`` of eq. (10) to a loading branch (least squares on
    ``phi``); ``phi0`` defaults to the porosity of the first sample.  Only samples with
    ``e_c > 0`` are fitted.  Returns ``{"alpha", "n", "r2", "phi0"}``."""
    e = _series("cell_strain", cell_strain)
    p = _series("phi", phi, e.size)
    phi0 = float(p[0]) if phi0 is None else float(phi0)
    if not 0 < phi0 < 1:
        raise AnalysisError(f"phi0: must lie in (0, 1), got {phi0}")
    use = e > 0
    if use.sum() < 3:
        raise AnalysisError("cell_strain: need at least 3 samples with e_c > 0")
    e, p = e[use], p[use]
    ep = particle_areal_strain(p, phi0, e)
    good = ep > 0
    if good.sum() >= 2:  # start: log-linear fit of e_p = alpha e_c^n (Fig. B.4)
        n0, la = np.polyfit(np.log(e[good]), np.log(ep[good]), 1)
        start = [float(np.exp(la)), float(n0)]
    else:
        start = [0.1, 1.0]
    res = least_squares(lambda q: porosity_model(e, phi0, q[0], q[1]) - p, start, method="lm")
    a, n = float(res.x[0]), float(res.x[1])
    return {"alpha": a, "n": n, "r2": _r2(p, porosity_model(e, phi0, a, n)), "phi0": phi0}


def critical_strain(phi0: float, alpha: float, n: float):
    """Eq. (11): the compressive cell strain ``e_cr`` at ``phi = 0``, the smallest root in
    ``(0, 1)`` of ``e - phi0 - alpha (1 - phi0) e^n = 0`` (the paper solves it numerically
    in MATLAB; here a scan for the first sign change and Brent's method).  ``alpha = 0``
    (incompressible particles) gives ``e_cr = phi0``."""
    phi0 = float(phi0)
    if not 0 < phi0 < 1:
        raise AnalysisError(f"phi0: must lie in (0, 1), got {phi0}")

    def f(e):
        return e - phi0 - alpha * (1.0 - phi0) * e ** n

    grid = np.linspace(phi0, 1.0, 2001)
    v = f(grid)
    if v[0] >= 0:
        return phi0 if v[0] == 0 else float(brentq(f, 1e-12, phi0))
    k = np.nonzero(v > 0)[0]
    if k.size == 0:
        raise AnalysisError(f"critical_strain: the porosity of eq. (10) never reaches zero for e_c < 1 "
                            f"(alpha={alpha}, n={n})")
    return float(brentq(f, grid[k[0] - 1], grid[k[0]]))


def critical_time(e_cr: float, lambda0: float, v0: float):
    """Section 5.3: ``t_cr = e_cr lambda0 / v0`` (``lambda0`` the mean centre distance,
    ``d0`` for the lattices, ``v0`` the loading speed; with L_y0 = lambda0 this is
    ``e_cr / strain rate``)."""
    return positive("e_cr", e_cr) * positive("lambda0", lambda0) / positive("v0", v0)


def porosity_recovery(cell_strain, phi, force, start: int, force_tol: float = 1e-3):
    """Porosity recovery on unloading split into its elastic and viscoelastic parts
    (section 5.4, Fig. 13).

    ``start`` is the index of the first unloading sample (the end of loading).  Reading of
    the paper's e-ve transition (the x in Fig. 13): while the receding loading still
    presses on the particles (compressive force > ``force_tol`` times its value at
    ``start``) the porosity change is the instantaneous elastic rebound; the first sample
    where the force has fallen below that is the transition, after which the unloaded
    particles recover by viscoelastic creep alone.  Returns ``{"transition_index",
    "transition_strain", "phi_start", "phi_transition", "phi_end", "elastic",
    "viscoelastic", "elastic_fraction"}``, the recoveries being porosity increases."""
    e = _series("cell_strain", cell_strain)
    p = _series("phi", phi, e.size)
    f = _series("force", force, e.size)
    start = int(start)
    if not 0 <= start < e.size - 1:
        raise AnalysisError(f"start: must index a sample before the last one (0..{e.size - 2}), got {start}")
    f0 = f[start]
    if not f0 > 0:
        raise AnalysisError(f"force: the force at the start of unloading must be compressive (> 0), got {f0}")
    below = np.nonzero(f[start:] <= force_tol * f0)[0]
    j = start + int(below[0]) if below.size else e.size - 1
    el, ve = float(p[j] - p[start]), float(p[-1] - p[j])
    total = el + ve
    return {"transition_index": j, "transition_strain": float(e[j]), "phi_start": float(p[start]),
            "phi_transition": float(p[j]), "phi_end": float(p[-1]), "elastic": el, "viscoelastic": ve,
            "elastic_fraction": el / total if total != 0 else float("nan")}


# ----------------------------------------------------------------------- stress fields, Figs. 14-15
def element_areas(points, triangles):
    """Current areas of linear triangles (points (P,2), triangles (E,3)), unsigned."""
    return np.abs(_signed_areas(points, triangles))


def _pressure_eq(stress):
    s = array("stress", stress, (None, 4))  # sxx, syy, sxy, szz (the FEM snapshot layout)
    p = (s[:, 0] + s[:, 1] + s[:, 3]) / 3.0
    dx, dy, dz = s[:, 0] - p, s[:, 1] - p, s[:, 3] - p
    eq = np.sqrt(1.5 * (dx * dx + dy * dy + dz * dz + 2.0 * s[:, 2] ** 2))
    return p, eq


def triaxiality(stress, min_eq: float = 0.0):
    """Stress triaxiality ``T = p / sigma_eq`` per element (section 5.4): ``p = tr(sigma)/3``
    (tension positive), ``sigma_eq`` the von Mises stress; ``stress`` (E,4) the plane-strain
    Cauchy components ``sxx, syy, sxy, szz``.  Elements with ``sigma_eq <= min_eq`` (a
    stress-free or purely hydrostatic state) get NaN."""
    p, eq = _pressure_eq(stress)
    out = np.full(p.shape, np.nan)
    ok = eq > float(min_eq)
    out[ok] = p[ok] / eq[ok]
    return out


def volume_averaged_pressure(stress, area):
    """``p_bar = sum_e p_e a_e / sum_e a_e`` over the elements (current areas), tension
    positive (Fig. 15)."""
    p, _ = _pressure_eq(stress)
    a = _series("area", area, p.size)
    if not a.sum() > 0:
        raise AnalysisError("area: total area must be > 0")
    return float(np.sum(p * a) / a.sum())


def pressure_over_shear_modulus(p_bar, t, G0: float, G_hat: float, tau_g: float):
    """Fig. 15: ``p_bar(t) / G(t)``, ``G(t) = G0 g(t)`` the current shear relaxation
    modulus of eq. (3)."""
    pb = _series("p_bar", p_bar)
    tt = _series("t", t, pb.size)
    g, _ = relaxation_moduli_ratio(tt, G_hat, 1.0, tau_g, 0.0)
    return pb / (positive("G0", G0) * g)
