"""Initial particle sets: random radii, non-overlapping random placement, text files.

:func:`random_radii` draws radii from a named distribution with the run's generator;
:func:`place_random` puts spheres without overlap in an axis-aligned box (random
sequential addition, largest first, on a cell grid; periodic directions wrap).
``x y z r`` packing files are read by :func:`grainpress.paths.read_xyzr_checked`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..errors import ScenarioError


def random_radii(rng: np.random.Generator, n: int, distribution: str, radius: float, radius_max: float | None = None,
                 sigma: float = 0.0) -> np.ndarray:
    """``mono``: all ``radius``; ``uniform``: U(radius, radius_max); ``lognormal``: median
    ``radius``, log-standard deviation ``sigma``, clipped to [radius/3, 3 radius]."""
    if distribution == "mono":
        return np.full(n, float(radius))
    if distribution == "uniform":
        if radius_max is None or radius_max < radius:
            raise ScenarioError(f"particles.radius_max: must be >= radius = {radius} m for a uniform distribution (got {radius_max})")
        return rng.uniform(radius, radius_max, n)
    if distribution == "lognormal":
        return np.clip(radius * np.exp(sigma * rng.standard_normal(n)), radius / 3, 3 * radius)
    raise ScenarioError(f"particles.distribution: must be 'mono', 'uniform' or 'lognormal' (got {distribution!r})")


@njit(cache=True)
def _rsa(radius, lo, hi, periodic, draws, max_tries, pos, head, nxt, nc, side, start, tried):
    """Place spheres start.. (the first has already had ``tried`` attempts); returns
    (next sphere, status 0 done / 1 draws used up / 2 stuck, attempts on that sphere)."""
    n = radius.shape[0]
    length = hi - lo
    rmax = radius.max()
    t = 0
    for i in range(start, n):
        r = radius[i]
        placed = False
        first = tried if i == start else 0
        for attempt in range(first, max_tries):
            if t + 3 > draws.shape[0]:
                return i, 1, attempt
            x = np.empty(3)
            for d in range(3):
                if periodic[d]:
                    x[d] = lo[d] + draws[t + d] * length[d]
                else:
                    x[d] = lo[d] + r + draws[t + d] * (length[d] - 2 * r)
            t += 3
            reach = r + rmax
            ok = True
            lo_cell = np.empty(3, dtype=np.int64)
            cnt = np.empty(3, dtype=np.int64)
            for d in range(3):
                a = int(np.floor((x[d] - reach - lo[d]) / side[d]))
                b = int(np.floor((x[d] + reach - lo[d]) / side[d]))
                if periodic[d]:
                    if b - a + 1 >= nc[d]:
                        a = 0
                        b = nc[d] - 1
                else:
                    a = max(a, 0)
                    b = min(b, nc[d] - 1)
                lo_cell[d] = a
                cnt[d] = b - a + 1
            for ix in range(cnt[0]):
                if not ok:
                    break
                cx = (lo_cell[0] + ix) % nc[0]
                for iy in range(cnt[1]):
                    if not ok:
                        break
                    cy = (lo_cell[1] + iy) % nc[1]
                    for iz in range(cnt[2]):
                        cz = (lo_cell[2] + iz) % nc[2]
                        j = head[(cx * nc[1] + cy) * nc[2] + cz]
                        while j >= 0:
                            dd = 0.0
                            for d in range(3):
                                u = pos[j, d] - x[d]
                                if periodic[d]:
                                    u -= length[d] * np.rint(u / length[d])
                                dd += u * u
                            s = r + radius[j]
                            if dd < s * s:
                                ok = False
                                break
                            j = nxt[j]
                        if not ok:
                            break
            if ok:
                for d in range(3):
                    pos[i, d] = x[d]
                c = 0
                for d in range(3):
                    k = int(np.floor((x[d] - lo[d]) / side[d]))
                    k = min(max(k, 0), nc[d] - 1)
                    c = c * nc[d] + k
                nxt[i] = head[c]
                head[c] = i
                placed = True
                break
        if not placed:
            return i, 2, max_tries
    return n, 0, 0


def place_random(rng: np.random.Generator, radius: np.ndarray, lo, hi, periodic=(False, False, False), max_tries: int = 10000) -> np.ndarray:
    """Positions of non-overlapping spheres of ``radius`` in the box ``[lo, hi]``.

    Random sequential addition, largest spheres first (the returned rows follow the
    order of ``radius``).  Raises :class:`ScenarioError` when a sphere finds no room in
    ``max_tries`` attempts (the box is too small for that packing fraction: random
    addition stalls near a solid fraction of 0.38)."""
    radius = np.asarray(radius, dtype=float)
    lo = np.asarray(lo, float)
    hi = np.asarray(hi, float)
    periodic = np.asarray(periodic, dtype=np.bool_)
    n = radius.shape[0]
    if n == 0:
        return np.zeros((0, 3))
    for d in range(3):
        if not periodic[d] and hi[d] - lo[d] < 2 * radius.max():
            raise ScenarioError(f"box: the box is narrower ({hi[d] - lo[d]:.4g} m along axis {d}) than the largest particle ({2 * radius.max():.4g} m)")
    order = np.argsort(-radius, kind="stable")
    rs = radius[order]
    length = hi - lo
    h = 2.0 * float(np.median(radius))
    nc = np.maximum(1, (length / h).astype(np.int64))
    nc = np.maximum(1, (nc * min(1.0, (4.0 * n / np.prod(nc)) ** (1 / 3))).astype(np.int64))
    side = length / nc
    head = -np.ones(int(np.prod(nc)), dtype=np.int64)
    nxt = -np.ones(n, dtype=np.int64)
    pos_sorted = np.zeros((n, 3))
    done, status, tried = 0, 1, 0
    while status == 1:
        draws = rng.random(3 * 4 * max(n - done, 1000))
        done, status, tried = _rsa(rs, lo, hi, periodic, draws, max_tries, pos_sorted, head, nxt, nc, side, done, tried)
    if status == 2:
        vol = np.prod(hi - lo)
        phi = (4.0 / 3.0 * np.pi * radius**3).sum() / vol
        raise ScenarioError(
            f"particles: only {done} of {n} spheres could be placed without overlap in the box (requested solid "
            f"fraction {phi:.3f}); enlarge the box or use fewer particles (random placement reaches about 0.35)")
    pos = np.empty_like(pos_sorted)
    pos[order] = pos_sorted
    return pos
