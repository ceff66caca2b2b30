"""Representative volume element statistics over repeated simulations (coke study,
section 3.1.2, eq. 18 and D0/dp).

Eq. (18): ``error = Max(delta sigma_i) / sigma_i x 100`` where, over the repeats of one
RVE size, ``delta sigma_i`` is the standard deviation of the stress at strain point
``i`` and ``sigma_i`` the mean stress at the *same* point ``i`` (the point of maximum
standard deviation), as the text below the equation says.  The paper does not say
which standard deviation; the sample standard deviation (``ddof=1``, five repeats)
is the default here.

``D0 / dp``: ``D0`` is the size of the RVE at the beginning of the loading.  The
paper's values (12.27, 14.023, 15.41 for 2000, 3000 and 4000 spheres) grow as
``N^(1/3)`` (ratios 1.143 and 1.099 against 1.145 and 1.101), so ``D0`` is the edge of
the cube of equal volume, ``V0^(1/3)`` (with a porosity of about 0.43).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from grainpress.analysis._checks import AnalysisError, array, integer, positive


def rve_error_parameter(stress: np.ndarray, ddof: int = 1) -> dict[str, float | np.ndarray]:
    """Eq. (18) for curves sampled at common strain points.

    ``stress`` (R, K): R repeats, K strain points.  Returns ``{"error_percent",
    "index" (the point of maximum standard deviation), "mean" (K,), "std" (K,)}``.
    """
    s = array("stress", stress, (None, None))
    r = s.shape[0]
    d = integer("ddof", ddof, 0)
    if r <= d:
        raise AnalysisError(f"stress: need more than ddof = {d} repeats (rows), got {r}")
    if s.shape[1] == 0:
        raise AnalysisError("stress: no strain points (columns)")
    mean = s.mean(axis=0)
    std = s.std(axis=0, ddof=d)
    i = int(np.argmax(std))
    if mean[i] == 0:
        raise AnalysisError(f"stress: mean stress is zero at the point of maximum scatter (index {i})")
    return {"error_percent": float(std[i] / abs(mean[i]) * 100.0), "index": i, "mean": mean, "std": std}


def common_strain_grid(strains: Sequence[np.ndarray], stresses: Sequence[np.ndarray],
                       n_points: int = 200) -> tuple[np.ndarray, np.ndarray]:
    """Resample repeated stress–strain curves on a common strain grid.

    Each curve ``(strains[r], stresses[r])`` (increasing strain) is interpolated
    linearly on ``n_points`` strains spanning the range covered by *all* curves.
    Returns ``(grid (K,), stress (R, K))`` for :func:`rve_error_parameter`.
    """
    if len(strains) != len(stresses) or len(strains) == 0:
        raise AnalysisError("strains, stresses: need the same, non-zero number of curves")
    k = integer("n_points", n_points, 2)
    curves = []
    for r, (e, s) in enumerate(zip(strains, stresses)):  # repeats, a handful
        e = array(f"strains[{r}]", e, (None,))
        s = array(f"stresses[{r}]", s, (e.size,))
        if e.size < 2 or np.any(np.diff(e) <= 0):
            raise AnalysisError(f"strains[{r}]: need >= 2 strictly increasing strains")
        curves.append((e, s))
    lo = max(c[0][0] for c in curves)
    hi = min(c[0][-1] for c in curves)
    if hi <= lo:
        raise AnalysisError("strains: the curves have no strain range in common")
    grid = np.linspace(lo, hi, k)
    return grid, np.vstack([np.interp(grid, e, s) for e, s in curves])


def rve_size_ratio(volume: float, particle_diameter: float) -> float:
    """``D0 / dp = V0^(1/3) / dp`` (see the module docstring)."""
    return positive("volume", volume) ** (1.0 / 3.0) / positive("particle_diameter", particle_diameter)
