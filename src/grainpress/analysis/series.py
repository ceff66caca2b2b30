"""Characteristic points of recorded curves (stress–strain, volumetric strain–strain).

Pure functions of 1D arrays ``x`` (e.g. axial strain) and ``y`` (e.g. axial stress),
used to compare runs with the studies: the peak axial stress of the coke specimens
(section 4: 203 kPa for S1, 511 kPa for S2), the points where the tangent of the
volumetric strain curve vanishes (the C points of Table 3), and the stress drops of
the bonded oedometer tests (Figures 13 and 17).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from grainpress.analysis._checks import AnalysisError, array, integer, positive


def _xy(x, y):
    xa = array("x", x, (None,))
    ya = array("y", y, (xa.size,))
    if xa.size < 2:
        raise AnalysisError(f"x: need at least 2 samples, got {xa.size}")
    return xa, ya


def _smooth(y, window):
    if window == 1:
        return y
    k = np.ones(window) / window
    pad = window // 2
    yp = np.concatenate([np.full(pad, y[0]), y, np.full(window - 1 - pad, y[-1])])
    return np.convolve(yp, k, mode="valid")


def peak(x: np.ndarray, y: np.ndarray) -> dict[str, float | int]:
    """The global maximum of ``y``: ``{"x", "y", "index"}`` (first one if repeated)."""
    xa, ya = _xy(x, y)
    i = int(np.argmax(ya))
    return {"x": float(xa[i]), "y": float(ya[i]), "index": i}


def zero_slope_points(x: np.ndarray, y: np.ndarray, window: int = 1) -> dict[str, np.ndarray]:
    """Points where the tangent ``dy/dx`` of the curve vanishes.

    ``y`` is first smoothed by a centred moving average of ``window`` samples (edges
    padded with the end values); the slope is the finite difference between
    consecutive samples, placed at the mid-points, and a sign change of the slope
    between two mid-points gives a zero, located by linear interpolation.  Returns
    ``{"x" (K,), "kind" (K,) +1 for a maximum of y, -1 for a minimum}``.
    """
    xa, ya = _xy(x, y)
    if np.any(np.diff(xa) <= 0):
        raise AnalysisError("x: must be strictly increasing")
    w = integer("window", window, 1)
    ys = _smooth(ya, w)
    slope = np.diff(ys) / np.diff(xa)
    xm = 0.5 * (xa[1:] + xa[:-1])
    s0, s1 = slope[:-1], slope[1:]
    # a slope exactly 0 ends the run it closes and starts none: a flat stretch counts once
    cross = (s0 > 0) & (s1 <= 0) | (s0 < 0) & (s1 >= 0)
    i = np.flatnonzero(cross)
    xz = xm[i] + (xm[i + 1] - xm[i]) * s0[i] / (s0[i] - s1[i])
    return {"x": xz, "kind": np.where(s0[i] > 0, 1, -1).astype(np.int64)}


def stress_drops(x: np.ndarray, y: np.ndarray, min_drop: float) -> list[dict[str, float]]:
    """Drops of a loading curve: runs where ``y`` falls by at least ``min_drop`` below its
    last local maximum before rising again.

    Each drop: ``{"x_start", "y_start"}`` at the local maximum, ``{"x_end", "y_end"}``
    at the following local minimum, and ``"drop" = y_start - y_end`` (> 0).  A fall
    smaller than ``min_drop`` (noise) does not end a rise.
    """
    xa, ya = _xy(x, y)
    md = positive("min_drop", min_drop)
    # local extrema after removing flat steps
    keep = np.concatenate([[True], np.diff(ya) != 0])
    xs, ys = xa[keep], ya[keep]
    if ys.size < 3:
        return []
    d = np.sign(np.diff(ys))
    turn = np.flatnonzero(d[1:] != d[:-1]) + 1
    idx = np.concatenate([[0], turn, [ys.size - 1]])
    ex_x, ex_y = xs[idx], ys[idx]
    start, end = _falls(ex_y, md)
    return [{"x_start": float(ex_x[i]), "y_start": float(ex_y[i]), "x_end": float(ex_x[j]),
             "y_end": float(ex_y[j]), "drop": float(ex_y[i] - ex_y[j])} for i, j in zip(start, end)]


@njit(cache=True)
def _falls(ey, min_drop):
    """Indices (start, end) into the alternating extrema ``ey`` of the falls of at least
    ``min_drop``; a fall continues through partial recoveries that stay below its start
    while the next minimum is lower."""
    n = ey.size
    start = np.empty(n, np.int64)
    end = np.empty(n, np.int64)
    k = 0
    i = 0
    while i < n - 1:
        if ey[i + 1] < ey[i]:
            j = i + 1
            while j + 2 < n and ey[j + 1] < ey[i] and ey[j + 2] < ey[j]:
                j += 2
            if ey[i] - ey[j] >= min_drop:
                start[k] = i
                end[k] = j
                k += 1
            i = j
        else:
            i += 1
    return start[:k], end[:k]
