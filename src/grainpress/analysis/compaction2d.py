"""Analysis of 2D deformable-particle compaction: the quantities of the neo-Hookean
compaction study (Vu, Nezamabadi & Mora, Soft Matter 16, 679 (2020); "the paper" below).

Pure functions of NumPy arrays (and thin wrappers over an FEM snapshot dict, the layout
of :meth:`grainpress.fem.scenario.FemEngine.snapshot`).  Nothing here runs a simulation
or modifies its inputs.  SI units.

Sign convention: as in the rest of :mod:`grainpress.analysis`, **compression is
positive**: the functions return ``s = -sigma`` for the Cauchy stresses of the FEM
(tension positive there), so a compacted packing has ``s_yy > 0``.  The paper plots the
same compressive magnitudes (its Figs. 2-4, 10, 11).  Ratios such as
``sigma_yy / <sigma_yy>`` (Fig. 7) and the coefficient of variation (eq. 3) do not
depend on the sign.

Contents (paper section in brackets)

* wall stress over E versus packing fraction [III, Fig. 2]: :func:`bottom_wall_stress`
* jamming packing fraction Phi_J and the power law ``K (Phi - Phi_J)^alpha`` with its
  range of validity [III, Fig. 3]: :func:`jamming_onset`, :func:`fit_power_law`,
  :func:`power_law_validity`, :func:`jamming_analysis`
* volume (area) averaged stresses [IV.A, Fig. 4]: :func:`element_areas`,
  :func:`volume_averaged_stress`
* mean D_x / D_y [IV.A, Fig. 5]: :func:`projection_ratio`
* pdf of sigma_yy / <sigma_yy> over element areas, its most probable value [IV.B, Fig. 7]:
  :func:`stress_ratio_pdf`
* coefficient of variation, eq. (3) [IV.B, Fig. 8]: :func:`coefficient_of_variation`
* coordination number and the fractions of particles with 2..7 contacts, the fit
  ``Z - Z_J = B (Phi - Phi_J)^(1/2)``, eq. (4) [IV.B, Fig. 9]: :func:`coordination`,
  :func:`fit_coordination`
* relative stress difference between loading and unloading [V.A, Figs. 10, 11a]:
  :func:`split_loading_unloading`, :func:`loading_unloading_difference`
* non-affine displacement field over a wall-displacement interval, its mean and the
  localised events [V.A, Figs. 11b, 12]: :func:`nonaffine_displacement`,
  :func:`mean_nonaffine`, :func:`localised_event`, :func:`nonaffine_peaks`
* snapshot wrappers: :func:`snapshot_state`, :func:`snapshot_nonaffine`
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Mapping

import numpy as np
from scipy.ndimage import median_filter
from scipy.optimize import minimize_scalar

from grainpress.analysis._checks import AnalysisError, array, integer, positive, same_length
from grainpress.analysis.energy import detect_bursts

#: the wall-displacement interval of the paper's non-affine analysis (Figs. 11b, 12) [m]
PAPER_INTERVAL = 1.14e-4


# ----------------------------------------------------------------------------- wall stress
def bottom_wall_stress(wall_force_y: np.ndarray, width: float, young: float = 1.0) -> np.ndarray:
    """``<sigma_yy>_{Y=0} / E``: the contact force on the bottom wall divided by the wall
    length (paper section III, Fig. 2), compression positive, over ``young``.

    ``wall_force_y`` is the y force the particles exert on the bottom wall per unit
    thickness [N/m] (the ``wall0_fy`` column of an FEM box run: negative when the packing
    pushes down); ``width`` the wall length [m]; ``young`` E [Pa] (1 for the stress in Pa).
    """
    f = array("wall_force_y", wall_force_y, (None,))
    return -f / positive("width", width) / positive("young", young)


# ----------------------------------------------------------------------------- jamming
@dataclass
class PowerLawFit:
    """``s = K (Phi - Phi_J)^alpha`` fitted on ``phi_lo <= Phi <= phi_hi`` (n points);
    ``rms``: root-mean-square residual of log10(s) [decades]; ``phi_j_fitted``: whether
    Phi_J was a fit parameter (else it was given)."""

    K: float
    alpha: float
    phi_j: float
    phi_lo: float
    phi_hi: float
    rms: float
    n: int
    phi_j_fitted: bool

    def __call__(self, phi) -> np.ndarray:
        d = np.clip(np.asarray(phi, dtype=np.float64) - self.phi_j, 0.0, None)
        return self.K * d ** self.alpha

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def _curve(phi, s, name_phi="phi", name_s="stress"):
    p = array(name_phi, phi, (None,))
    y = array(name_s, s, (None,))
    same_length(**{name_phi: p, name_s: y})
    if p.size < 3:
        raise AnalysisError(f"{name_phi}: need at least 3 samples, got {p.size}")
    o = np.argsort(p, kind="stable")
    return p[o], y[o]


def smooth(values: np.ndarray, window: int = 5) -> np.ndarray:
    """Running median over ``window`` samples (centred, edges mirrored)."""
    x = array("values", values, (None,))
    w = integer("window", window, 1)
    return median_filter(x, size=w, mode="mirror") if w > 1 and x.size else x.copy()


def jamming_onset(phi: np.ndarray, stress: np.ndarray, threshold: float, window: int = 5) -> float:
    """Jamming (rigidity) packing fraction by the onset criterion of the paper's section
    III: below Phi_J the wall stress "fluctuates close to zero", beyond it it rises.

    Criterion: the loading curve is sorted by Phi and smoothed by a running median over
    ``window`` samples (removing the isolated impact spikes the paper describes); Phi_J
    is the first Phi from which the smoothed stress stays above ``threshold`` for the
    rest of the curve, refined by linear interpolation of the crossing.  ``threshold``
    is in the units of ``stress`` (e.g. 1e-3 for sigma/E).  Raises AnalysisError when
    the curve never rises above the threshold to its end.
    """
    p, y = _curve(phi, stress)
    thr = positive("threshold", threshold)
    ys = smooth(y, window)
    below = np.nonzero(ys <= thr)[0]
    if below.size == 0:
        return float(p[0])
    last = int(below[-1])
    if last == p.size - 1:
        raise AnalysisError(f"stress: the smoothed curve does not stay above threshold={thr:g} at the end of "
                            "the loading; no jamming onset")
    y0, y1 = ys[last], ys[last + 1]
    f = (thr - y0) / (y1 - y0) if y1 != y0 else 0.0
    return float(p[last] + f * (p[last + 1] - p[last]))


def _loglin(lp, ly):
    """Least squares ly = a + b lp; returns a, b, rms."""
    A = np.column_stack([np.ones_like(lp), lp])
    coef, *_ = np.linalg.lstsq(A, ly, rcond=None)
    r = ly - A @ coef
    return float(coef[0]), float(coef[1]), float(np.sqrt(np.mean(r * r)))


def fit_power_law(phi: np.ndarray, stress: np.ndarray, phi_j: float | None = None,
                  phi_lo: float | None = None, phi_hi: float | None = None,
                  s_min: float = 0.0, phi_j_bounds: tuple[float, float] | None = None) -> PowerLawFit:
    """Fit ``s = K (Phi - Phi_J)^alpha`` (paper section III, Fig. 3: "power-law fits of
    K (Phi - Phi_J)^alpha with K and alpha as the fitting parameters").

    Least squares on ``log10 s`` over the points with ``phi_lo <= Phi <= phi_hi`` and
    ``s > s_min`` (defaults: all points with positive stress).  With ``phi_j`` given,
    K and alpha come from a linear fit in log-log; with ``phi_j=None``, Phi_J is a third
    parameter, found by a bounded scalar minimisation of the log residual (the linear
    fit being exact for each trial Phi_J) within ``phi_j_bounds`` (default: from
    ``phi_lo - 0.3`` to just below the first fitted point).
    """
    p, y = _curve(phi, stress)
    s_min = positive("s_min", s_min, allow_zero=True)
    lo = -np.inf if phi_lo is None else float(phi_lo)
    hi = np.inf if phi_hi is None else float(phi_hi)
    sel = (p >= lo) & (p <= hi) & (y > s_min) & (y > 0)
    if phi_j is not None:
        sel &= p > float(phi_j)
    if sel.sum() < 3:
        raise AnalysisError(f"phi, stress: fewer than 3 points with stress > {s_min:g} in "
                            f"[{lo:g}, {hi:g}]" + (f" above phi_j={phi_j:g}" if phi_j is not None else ""))
    pp, ly = p[sel], np.log10(y[sel])
    if phi_j is not None:
        a, b, rms = _loglin(np.log10(pp - float(phi_j)), ly)
        return PowerLawFit(10.0 ** a, b, float(phi_j), float(pp[0]), float(pp[-1]), rms, int(pp.size), False)
    span = float(pp[-1] - pp[0])
    if phi_j_bounds is None:
        phi_j_bounds = (float(pp[0]) - 0.3, float(pp[0]) - 1e-6 * max(span, 1e-3))
    b_lo, b_hi = float(phi_j_bounds[0]), min(float(phi_j_bounds[1]), float(pp[0]) - 1e-9)
    if not b_lo < b_hi:
        raise AnalysisError(f"phi_j_bounds: need low < high < the first fitted phi ({pp[0]:g}); got {phi_j_bounds}")

    def cost(pj):
        return _loglin(np.log10(pp - pj), ly)[2]

    # coarse scan first (the residual can have several minima), then Brent in the best cell
    grid = np.linspace(b_lo, b_hi, 41)
    costs = np.array([cost(g) for g in grid])
    k = int(np.argmin(costs))
    a_, b_ = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
    res = minimize_scalar(cost, bounds=(a_, b_), method="bounded", options={"xatol": 1e-7 * max(span, 1e-3)})
    pj = float(res.x) if res.fun <= costs[k] else float(grid[k])
    a, b, rms = _loglin(np.log10(pp - pj), ly)
    return PowerLawFit(10.0 ** a, b, pj, float(pp[0]), float(pp[-1]), rms, int(pp.size), True)


def power_law_validity(phi: np.ndarray, stress: np.ndarray, phi_lo: float, tol: float = 0.08,
                       phi_j: float | None = None, s_min: float = 0.0, min_points: int = 8,
                       n_windows: int = 40, phi_j_bounds: tuple[float, float] | None = None,
                       tail_tol: float = 0.03) -> PowerLawFit:
    """Range of validity of the power law (paper: "the power laws found here are good up
    to 93% packing fractions"; beyond, a stiffer increase).

    Criterion: the fit of :func:`fit_power_law` on ``[phi_lo, phi_hi]`` (Phi_J given, or
    free within ``phi_j_bounds``) is repeated for ``n_windows`` upper limits ``phi_hi``
    from the ``min_points``-th point above ``phi_lo`` to the end of the curve; the range
    of validity ends at the largest ``phi_hi`` whose fit has an rms log10 residual at most
    ``tol`` [decades] (0.08: 20%, the scatter of the noisy FEM curves near Phi_J) *and*
    whose last 20% of points (at least 3) have a mean signed log10 residual of at most
    ``tail_tol`` in magnitude (0.03: 7%): a stiffening (or softening) tail is a
    systematic deviation that cannot hide in a long, well-fitted window, while noise
    averages out of the signed mean.  Returns that fit (its ``phi_hi`` is the upper limit of
    validity).  Raises AnalysisError when even the shortest window misses the tolerance.
    """
    p, y = _curve(phi, stress)
    tol = positive("tol", tol)
    mp = integer("min_points", min_points, 3)
    nw = integer("n_windows", n_windows, 1)
    smin = positive("s_min", s_min, allow_zero=True)
    idx = np.nonzero((p >= float(phi_lo)) & (y > smin) & (y > 0))[0]
    if idx.size < mp:
        raise AnalysisError(f"phi, stress: fewer than min_points={mp} points above phi_lo={phi_lo:g} "
                            f"with stress > {smin:g}")
    ends = np.unique(np.linspace(mp - 1, idx.size - 1, nw).round().astype(int))
    best = None
    for e in ends:
        f = fit_power_law(p, y, phi_j=phi_j, phi_lo=phi_lo, phi_hi=float(p[idx[e]]), s_min=smin,
                          phi_j_bounds=phi_j_bounds)
        sel = idx[: e + 1]
        sel = sel[p[sel] > f.phi_j]
        tail = sel[-max(3, int(np.ceil(0.2 * sel.size))):]
        dev = float(np.mean(np.log10(y[tail]) - np.log10(np.maximum(f(p[tail]), 1e-300))))
        if f.rms <= tol and abs(dev) <= tail_tol:
            best = f
    if best is None:
        raise AnalysisError(f"tol: no window starting at phi_lo={phi_lo:g} fits a power law within "
                            f"{tol:g} decades")
    return best


def jamming_analysis(phi: np.ndarray, stress: np.ndarray, threshold: float = 2e-3, tol: float = 0.08,
                     window: int = 11, fit_above: float = 3.0) -> dict[str, Any]:
    """The paper's Figs. 2-3 analysis in one call, on a loading curve (stress over E).

    1. ``phi_j_onset``: :func:`jamming_onset` with ``threshold`` and ``window`` (the
       paper's criterion, section III: below Phi_J the stress "fluctuates close to
       zero", beyond it it rises; Fig. 2 marks Phi_J where the rise starts);
    2. the fit ``K (Phi - Phi_J)^alpha`` ("K and alpha as the fitting parameters"),
       with Phi_J at the onset, starts where the smoothed stress rises for good above
       ``fit_above * threshold`` (the same onset criterion at a higher level: points
       closer to the onset carry the error of Phi_J, not the law) and uses the points
       above that level; :func:`power_law_validity` with ``tol`` finds the upper end of
       validity.  ``phi_j``, ``K``, ``alpha``, ``phi_lo``, ``phi_hi``, ``rms``, ``n``,
       ``fit`` describe that fit;
    3. the same window is fitted once more with Phi_J free in ``[onset - 0.1, onset]``:
       ``phi_j_free``, ``K_free``, ``alpha_free``, ``rms_free``.  The onset lies above the
       true Phi_J of a sharp rise by about ``(threshold/K)^(1/alpha)`` and the fixed fit
       then underestimates alpha (by ~0.25 for K = 2, alpha = 1.4, threshold 2e-3 E, see
       the tests); the free fit removes that bias on clean curves but trades Phi_J
       against alpha on noisy ones -- report both.

    Defaults (threshold 2e-3 E, window 11 samples, fit above 6e-3 E) are those used on
    the FEM runs of ``validation/neohookean_compaction.md``.
    """
    on = jamming_onset(phi, stress, threshold, window)
    p, y = _curve(phi, stress)
    smin = positive("fit_above", fit_above) * float(threshold)
    p_lo = jamming_onset(p, y, smin, window)
    if np.sum((p >= p_lo) & (y > smin)) < 8:
        raise AnalysisError("stress: fewer than 8 points above the jamming onset; load further")
    best = power_law_validity(p, y, p_lo, tol, phi_j=on, s_min=smin)
    free = fit_power_law(p, y, phi_lo=best.phi_lo, phi_hi=best.phi_hi, s_min=smin,
                         phi_j_bounds=(on - 0.1, min(on, best.phi_lo - 1e-9)))
    return {"phi_j_onset": on, "phi_j": best.phi_j, "K": best.K, "alpha": best.alpha, "phi_lo": best.phi_lo,
            "phi_hi": best.phi_hi, "rms": best.rms, "n": best.n, "fit": best,
            "phi_j_free": free.phi_j, "K_free": free.K, "alpha_free": free.alpha, "rms_free": free.rms}


# ----------------------------------------------------------------------------- stresses
def element_areas(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Signed areas of the triangles (positive for counter-clockwise) [m^2]."""
    x = array("points", points, (None, 2))
    t = array("triangles", triangles, (None, 3), dtype=np.int64)
    if t.size and (t.min() < 0 or t.max() >= x.shape[0]):
        raise AnalysisError(f"triangles: node indices must lie in [0, {x.shape[0] - 1}]")
    a, b, c = x[t[:, 0]], x[t[:, 1]], x[t[:, 2]]
    return 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


def volume_averaged_stress(stress: np.ndarray, areas: np.ndarray, container_area: float | None = None) -> dict[str, float]:
    """Area-weighted mean of the element Cauchy stresses (paper section IV.A, Fig. 4):
    ``<sigma_ij> = sum_e A_e sigma_ij,e / sum_e A_e`` over the current element areas (the
    mean over the matter), or over ``container_area`` when given (the mean over the whole
    box, voids included: ``Phi`` times the former; it equals the wall stress of a box
    with frictionless walls in equilibrium, which is how the paper can say that
    <sigma_yy> and <sigma_yy>_{Y=0} are equal).

    ``stress``: (E, 3) sigma_xx, sigma_yy, sigma_xy (FEM convention, tension positive).
    Returns ``{"xx", "yy", "xy"}`` compression positive (``-<sigma_ij>``) [Pa].
    """
    s = array("stress", stress, (None, 3))
    a = array("areas", areas, (None,))
    same_length(stress=s, areas=a)
    if a.sum() <= 0:
        raise AnalysisError("areas: the total area must be > 0")
    total = a.sum() if container_area is None else positive("container_area", container_area)
    m = -(a @ s) / total
    return {"xx": float(m[0]), "yy": float(m[1]), "xy": float(m[2])}


def projection_ratio(projection: np.ndarray) -> float:
    """Mean over the particles of D_x / D_y (paper section IV.A, Fig. 5), D_x and D_y the
    x- and y-projection lengths of each deformed particle ((Np, 2) array, the
    ``particles/projection`` of an FEM snapshot).  1 for undeformed disks, > 1 when the
    particles are flattened along the loading direction y."""
    d = array("projection", projection, (None, 2))
    if d.shape[0] == 0 or np.any(d[:, 1] <= 0):
        raise AnalysisError("projection: need at least one particle, every D_y > 0")
    return float(np.mean(d[:, 0] / d[:, 1]))


def stress_ratio_pdf(sigma_yy: np.ndarray, areas: np.ndarray, bins: int | np.ndarray = 60,
                     value_range: tuple[float, float] = (-1.0, 4.0), smooth_bins: int = 3) -> dict[str, Any]:
    """Probability density of ``sigma_yy / <sigma_yy>`` over the element areas (paper
    section IV.B, Fig. 7): every element contributes its area, ``<.>`` is the area
    average, so the pdf is that of a material point picked at random.

    The ratio does not depend on the sign convention.  ``most_probable`` is the centre of
    the highest bin of the histogram after a running mean over ``smooth_bins`` bins (the
    middle of the highest bins if several tie; the paper's inset of Fig. 7).  Returns ``{"centers", "pdf", "edges", "most_probable",
    "mean"}`` (``mean`` = <sigma_yy>, same sign as the input).
    """
    s = array("sigma_yy", sigma_yy, (None,))
    a = array("areas", areas, (None,))
    same_length(sigma_yy=s, areas=a)
    if a.sum() <= 0:
        raise AnalysisError("areas: the total area must be > 0")
    mean = float(a @ s / a.sum())
    if mean == 0.0:
        raise AnalysisError("sigma_yy: the area average is zero; the ratio is undefined")
    r = s / mean
    h, edges = np.histogram(r, bins=bins, range=value_range, weights=a)
    width = np.diff(edges)
    pdf = h / (a.sum() * width)
    k = integer("smooth_bins", smooth_bins, 1)
    ps = np.convolve(pdf, np.ones(k) / k, mode="same") if k > 1 else pdf
    centers = 0.5 * (edges[1:] + edges[:-1])
    top = np.nonzero(ps >= ps.max() * (1.0 - 1e-12))[0]  # a plateau of the smoothing: its middle
    return {"centers": centers, "pdf": pdf, "edges": edges, "most_probable": float(centers[top].mean()),
            "mean": mean}


def coefficient_of_variation(sigma_yy: np.ndarray, areas: np.ndarray) -> float:
    """Eq. (3) of the paper, ``C_v = (<sigma_yy^2> - <sigma_yy>^2) / <sigma_yy>^2``, with
    area-weighted averages over the elements.

    Note: as printed, eq. (3) is the *square* of the usual coefficient of variation
    (std / mean); it is implemented as printed, take the square root for std/mean.
    """
    s = array("sigma_yy", sigma_yy, (None,))
    a = array("areas", areas, (None,))
    same_length(sigma_yy=s, areas=a)
    w = a / a.sum()
    m = float(w @ s)
    if m == 0.0:
        raise AnalysisError("sigma_yy: the area average is zero; C_v is undefined")
    return float((w @ (s * s) - m * m) / (m * m))


# ----------------------------------------------------------------------------- contacts
def coordination(contacts: np.ndarray, wall_contacts: np.ndarray | None = None, rattler_below: int = 2,
                 counts: tuple[int, ...] = (2, 3, 4, 5, 6, 7)) -> dict[str, Any]:
    """Mean coordination number and contact-number fractions (paper Fig. 9).

    ``contacts``: (Np,) particle-particle contacts per particle; ``wall_contacts``:
    (Np,) wall contacts per particle (optional).

    * ``Z``: mean number of particle-particle contacts over the non-rattlers, a rattler
      being a particle with fewer than ``rattler_below`` contacts in all (particles and
      walls; default 2: a disk with 0 or 1 contact carries no load);
      ``rattler_below=0`` keeps every particle.
    * ``Z_all``: the mean over every particle (no rattler removed).
    * ``Z_walls``: the mean over the non-rattlers of particle *and* wall contacts (in a
      small box many particles touch a wall; the paper's 400-disk Z hardly depends on it).
    * ``fractions``: {n: fraction of *all* particles with exactly n particle-particle
      contacts} for n in ``counts`` (the paper's N_P2 ... N_P7, "proportion of particles
      with n contacts with other particles").
    * ``rattler_fraction``.
    """
    c = array("contacts", contacts, (None,), dtype=np.int64)
    if c.size == 0:
        raise AnalysisError("contacts: need at least one particle")
    w = np.zeros_like(c) if wall_contacts is None else array("wall_contacts", wall_contacts, (c.size,), dtype=np.int64)
    rb = integer("rattler_below", rattler_below, 0)
    keep = (c + w) >= rb
    z = float(c[keep].mean()) if keep.any() else 0.0
    fr = {int(n): float(np.mean(c == n)) for n in counts}
    zw = float((c + w)[keep].mean()) if keep.any() else 0.0
    return {"Z": z, "Z_all": float(c.mean()), "Z_walls": zw, "fractions": fr,
            "rattler_fraction": float(1.0 - keep.mean())}


def fit_coordination(phi: np.ndarray, z: np.ndarray, phi_j: float, dphi_max: float | None = None,
                     free_exponent: bool = True) -> dict[str, float]:
    """Eq. (4) of the paper, ``Z - Z_J = B (Phi - Phi_J)^(1/2)``, fitted for
    ``0 < Phi - Phi_J <= dphi_max`` ("low to moderate values of Phi - Phi_J").

    Linear least squares in ``sqrt(Phi - Phi_J)`` gives Z_J and B, and ``rms`` the rms
    residual of Z.  With ``free_exponent`` also ``Z = Z_J' + B' (Phi - Phi_J)^beta``
    (``beta`` scanned on 0.1..2 with linear least squares at each), so that the
    square-root law can be tested (``beta`` near 0.5).
    """
    p = array("phi", phi, (None,))
    zz = array("z", z, (None,))
    same_length(phi=p, z=zz)
    d = p - float(phi_j)
    sel = d > 0
    if dphi_max is not None:
        sel &= d <= positive("dphi_max", dphi_max)
    if sel.sum() < 3:
        raise AnalysisError("phi: fewer than 3 points with 0 < phi - phi_j <= dphi_max")
    dd, zs = d[sel], zz[sel]

    def lin(beta):
        A = np.column_stack([np.ones_like(dd), dd ** beta])
        coef, *_ = np.linalg.lstsq(A, zs, rcond=None)
        r = zs - A @ coef
        return float(coef[0]), float(coef[1]), float(np.sqrt(np.mean(r * r)))

    zj, b, rms = lin(0.5)
    out = {"Z_J": zj, "B": b, "rms": rms, "n": int(dd.size), "dphi_max": float(dd.max())}
    if free_exponent:
        betas = np.linspace(0.1, 2.0, 96)
        costs = [lin(bt)[2] for bt in betas]
        k = int(np.argmin(costs))
        res = minimize_scalar(lambda bt: lin(bt)[2], bounds=(betas[max(k - 1, 0)], betas[min(k + 1, 95)]),
                              method="bounded")
        zj2, b2, rms2 = lin(float(res.x))
        out.update(beta=float(res.x), Z_J_free=zj2, B_free=b2, rms_free=rms2)
    return out


# ----------------------------------------------------------------------------- loading/unloading
def split_loading_unloading(stage: np.ndarray, *columns: np.ndarray) -> tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
    """Split series columns by the ``stage`` column of an FEM run (0 loading, 1
    unloading, 2 done: the final row belongs to the last stage that ran).  Returns
    ``(loading columns, unloading columns)``."""
    st = array("stage", stage, (None,))
    cols = [array(f"columns[{i}]", c, (st.size,)) for i, c in enumerate(columns)]
    load = st < 0.5
    unload = (st > 0.5) & (st < 1.5)
    if st.size and st[-1] > 1.5:  # the final row: unloading if any unloading ran
        (unload if unload.any() else load)[-1] = True
    return tuple(c[load] for c in cols), tuple(c[unload] for c in cols)


def loading_unloading_difference(phi_load: np.ndarray, s_load: np.ndarray, phi_unload: np.ndarray,
                                 s_unload: np.ndarray, s_min: float, n: int = 50,
                                 window: int = 5) -> dict[str, Any]:
    """Relative stress difference between loading and unloading (paper section V.A,
    Figs. 10 and 11a): ``(s_L(Phi) - s_UL(Phi)) / s_L(Phi)``.

    Both branches are smoothed (running median over ``window`` samples), sorted by Phi
    and interpolated on ``n`` packing fractions spanning the Phi range that both branches
    cover where the loading stress exceeds ``s_min`` (the difference of two near-zero
    stresses is noise).  Returns ``{"phi", "relative", "mean", "max"}``.
    """
    pl, sl = _curve(phi_load, s_load, "phi_load", "s_load")
    pu, su = _curve(phi_unload, s_unload, "phi_unload", "s_unload")
    sl, su = smooth(sl, window), smooth(su, window)
    smin = positive("s_min", s_min)
    above = pl[sl > smin]
    if above.size == 0:
        raise AnalysisError(f"s_load: never above s_min={smin:g}")
    lo, hi = max(float(above[0]), float(pu[0])), min(float(pl[-1]), float(pu[-1]))
    if not lo < hi:
        raise AnalysisError("phi_load, phi_unload: the branches share no range of packing fraction above s_min")
    g = np.linspace(lo, hi, integer("n", n, 2))
    a, b = np.interp(g, pl, sl), np.interp(g, pu, su)
    ok = a > smin
    rel = np.where(ok, (a - b) / np.where(ok, a, 1.0), np.nan)
    return {"phi": g[ok], "relative": rel[ok], "mean": float(np.nanmean(rel)), "max": float(np.nanmax(rel))}


# ----------------------------------------------------------------------------- non-affine field
def nonaffine_displacement(x0: np.ndarray, x1: np.ndarray, box0: np.ndarray, box1: np.ndarray) -> np.ndarray:
    """Non-affine part of the nodal displacement between two states (paper section V.A,
    after Maloney & Lemaitre): ``u_na = x1 - x_aff``, ``x_aff`` the image of ``x0`` under
    the homogeneous deformation of the container::

        x_aff = xmin1 + (x0 - xmin0) * (xmax1 - xmin1) / (xmax0 - xmin0)   (same for y)

    ``box0``, ``box1``: (xmin, ymin, xmax, ymax) of the container (the box walls) in the
    two states; for the uniaxial compression only the y scale changes.  An affine
    motion of the material gives zero.  Returns (P, 2) [m].
    """
    a = array("x0", x0, (None, 2))
    b = array("x1", x1, (a.shape[0], 2))
    b0 = array("box0", box0, (4,))
    b1 = array("box1", box1, (4,))
    if b0[2] <= b0[0] or b0[3] <= b0[1] or b1[2] <= b1[0] or b1[3] <= b1[1]:
        raise AnalysisError("box0, box1: need xmin < xmax and ymin < ymax")
    scale = np.array([(b1[2] - b1[0]) / (b0[2] - b0[0]), (b1[3] - b1[1]) / (b0[3] - b0[1])])
    aff = b1[:2] + (a - b0[:2]) * scale
    return b - aff


def nodal_weights(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Lumped nodal areas (a third of every adjacent triangle's area) [m^2]."""
    t = array("triangles", triangles, (None, 3), dtype=np.int64)
    a = np.abs(element_areas(points, t))
    return np.bincount(t.ravel(), weights=np.repeat(a / 3.0, 3), minlength=np.asarray(points).shape[0])


def mean_nonaffine(u_na: np.ndarray, weights: np.ndarray | None = None) -> float:
    """``<u_na>``: the (area-weighted) mean magnitude of the non-affine displacement over
    the material points (paper Fig. 11b, there divided by the interval ``v Delta t``)."""
    u = array("u_na", u_na, (None, 2))
    m = np.hypot(u[:, 0], u[:, 1])
    if weights is None:
        return float(m.mean())
    w = array("weights", weights, (u.shape[0],))
    return float(w @ m / w.sum())


def localised_event(u_na: np.ndarray, points: np.ndarray, weights: np.ndarray, node_particle: np.ndarray,
                    k: float = 3.0) -> dict[str, Any]:
    """Where the non-affine field concentrates (paper Fig. 12: "spatially localized ...
    a local reorganization involving few particles, centred on an inter-particle contact").

    * ``participation``: ``(sum w u^2)^2 / (sum w * sum w u^4)`` in (0, 1], the fraction
      of the material that carries the field (1: uniform; small: localised).
    * ``event_particles``: the particles whose area-mean |u_na| exceeds both ``k`` times
      the median over the particles and a quarter of the largest particle mean (empty
      if none, e.g. a uniform field).
    * ``centre``: the |u_na|^2-weighted centroid of the event particles' nodes (NaN if no
      event), ``peak_node``: the node of the largest |u_na|.
    * ``localised``: participation below 0.5 with at most a quarter of the particles in
      the event.
    """
    u = array("u_na", u_na, (None, 2))
    x = array("points", points, (u.shape[0], 2))
    w = array("weights", weights, (u.shape[0],))
    npart = array("node_particle", node_particle, (u.shape[0],), dtype=np.int64)
    kk = positive("k", k)
    m2 = u[:, 0] ** 2 + u[:, 1] ** 2
    s2 = float(w @ m2)
    if s2 == 0.0:
        return {"participation": 1.0, "event_particles": np.zeros(0, np.int64), "centre": np.full(2, np.nan),
                "peak_node": -1, "localised": False}
    pr = s2 * s2 / (float(w.sum()) * float(w @ (m2 * m2)))
    npn = int(npart.max()) + 1
    wp = np.bincount(npart, weights=w, minlength=npn)
    mp = np.bincount(npart, weights=w * np.sqrt(m2), minlength=npn) / np.where(wp > 0, wp, 1.0)
    med = float(np.median(mp[wp > 0]))
    ev = np.nonzero(mp > max(kk * med, 0.25 * float(mp.max())))[0]
    if ev.size:
        on = np.isin(npart, ev)
        ww = w[on] * m2[on]
        centre = (ww @ x[on]) / ww.sum()
    else:
        centre = np.full(2, np.nan)
    return {"participation": float(pr), "event_particles": ev.astype(np.int64), "centre": centre,
            "peak_node": int(np.argmax(m2)), "localised": bool(pr < 0.5 and 0 < ev.size <= max(1, npn // 4))}


def nonaffine_peaks(phi: np.ndarray, mean_na: np.ndarray, window: int = 15, k: float = 4.0,
                    min_separation: int = 3) -> dict[str, np.ndarray]:
    """The "major peaks" of ``<u_na> / (v Delta t)`` versus Phi (paper Fig. 11b), by
    :func:`grainpress.analysis.energy.detect_bursts`: a peak is a local maximum above the
    running median over ``window`` samples by more than ``k`` running MADs (x1.4826).
    Returns ``{"index", "phi", "height"}``."""
    p = array("phi", phi, (None,))
    m = array("mean_na", mean_na, (p.size,))
    out = detect_bursts(m, window=min(window, max(3, p.size)), k=k, min_separation=min_separation)
    return {"index": out["index"], "phi": p[out["index"]], "height": out["height"]}


# ----------------------------------------------------------------------------- snapshots
def _box(snapshot: Mapping[str, Any]) -> np.ndarray:
    """(xmin, ymin, xmax, ymax) of an FEM box snapshot (walls: bottom, top, left, right)."""
    try:
        wp = np.asarray(snapshot["walls"]["point"], dtype=np.float64)
        n = np.asarray(snapshot["walls"]["normal"], dtype=np.float64)
    except (KeyError, TypeError):
        raise AnalysisError("snapshot: needs the 'walls' section (point, normal) of an FEM box run") from None
    ys = wp[np.abs(n[:, 1]) > 0.5, 1]
    xs = wp[np.abs(n[:, 0]) > 0.5, 0]
    if ys.size < 2 or xs.size < 2:
        raise AnalysisError("snapshot['walls']: not a box (needs two walls along x and two along y)")
    return np.array([xs.min(), ys.min(), xs.max(), ys.max()])


def _fem(snapshot: Mapping[str, Any]) -> Mapping[str, Any]:
    if not isinstance(snapshot, Mapping) or snapshot.get("kind") != "fem":
        raise AnalysisError("snapshot: expected an FEM snapshot dict (kind 'fem')")
    for key in ("mesh", "particles", "walls"):
        if key not in snapshot:
            raise AnalysisError(f"snapshot: missing the {key!r} section")
    return snapshot


def snapshot_state(snapshot: Mapping[str, Any], rattler_below: int = 2) -> dict[str, Any]:
    """Every per-state quantity of the paper from one FEM box snapshot: packing fraction
    (particle areas over the box area), area-averaged stresses over the matter
    (``sxx``, ``syy``, ``sxy``) and over the box (``sxx_box``, ``syy_box``), compression positive,
    mean D_x/D_y, C_v (eq. 3), the most probable sigma_yy/<sigma_yy>, Z and the contact
    fractions (:func:`coordination`), the wall stresses (bottom and top, compression
    positive) [Pa]."""
    s = _fem(snapshot)
    mesh, part = s["mesh"], s["particles"]
    box = _box(s)
    area_box = (box[2] - box[0]) * (box[3] - box[1])
    a = np.abs(element_areas(mesh["points"], mesh["triangles"]))
    st = np.asarray(mesh["cell_data"]["stress"], dtype=np.float64)
    avg = volume_averaged_stress(st, a)
    syy = st[:, 1]
    out: dict[str, Any] = {"time": float(s.get("time", 0.0)), "step": int(s.get("step", 0)),
                           "phi": float(np.sum(part["area"]) / area_box), "box": box,
                           "sxx": avg["xx"], "syy": avg["yy"], "sxy": avg["xy"],
                           "dx_dy": projection_ratio(part["projection"])}
    boxavg = volume_averaged_stress(st, a, area_box)
    out["sxx_box"], out["syy_box"] = boxavg["xx"], boxavg["yy"]
    if avg["yy"] != 0.0:
        out["cv"] = coefficient_of_variation(syy, a)
        out["most_probable"] = stress_ratio_pdf(syy, a)["most_probable"]
    else:
        out["cv"], out["most_probable"] = float("nan"), float("nan")
    co = coordination(part["contacts"], part.get("wall_contacts"), rattler_below)
    out.update(Z=co["Z"], Z_all=co["Z_all"], Z_walls=co["Z_walls"], rattler_fraction=co["rattler_fraction"],
               **{f"NP{n}": v for n, v in co["fractions"].items()})
    wf = np.asarray(s["walls"]["force"], dtype=np.float64)
    width = box[2] - box[0]
    out["wall_bottom"] = float(-wf[0, 1] / width)
    out["wall_top"] = float(wf[1, 1] / width)
    return out


def snapshot_nonaffine(snap0: Mapping[str, Any], snap1: Mapping[str, Any]) -> dict[str, Any]:
    """Non-affine field between two FEM box snapshots of the same run: ``u_na``
    (:func:`nonaffine_displacement` of the nodes), ``interval`` (the top-wall
    displacement ``v Delta t`` [m]), ``mean`` (:func:`mean_nonaffine`, area-weighted)
    and ``normalized`` (= mean / interval), ``weights`` (nodal areas of snap0)."""
    s0, s1 = _fem(snap0), _fem(snap1)
    x0 = np.asarray(s0["mesh"]["points"], dtype=np.float64)
    x1 = np.asarray(s1["mesh"]["points"], dtype=np.float64)
    if x0.shape != x1.shape:
        raise AnalysisError("snap0, snap1: different meshes (not the same run?)")
    b0, b1 = _box(s0), _box(s1)
    u = nonaffine_displacement(x0, x1, b0, b1)
    w = nodal_weights(x0, s0["mesh"]["triangles"])
    interval = float(abs(b0[3] - b1[3]))
    mean = mean_nonaffine(u, w)
    return {"u_na": u, "weights": w, "interval": interval, "mean": mean,
            "normalized": mean / interval if interval > 0 else float("nan")}
