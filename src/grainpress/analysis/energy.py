"""Kinetic energy (coke study, eq. 22) and the detection of its bursts in a time series."""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np
from scipy.ndimage import median_filter
from scipy.signal import find_peaks

from grainpress.analysis._checks import AnalysisError, array, field, integer, positive, same_length, section


def kinetic_energy(mass: np.ndarray, velocity: np.ndarray, angular_velocity: np.ndarray,
                   radius: np.ndarray | None = None,
                   inertia: np.ndarray | None = None) -> dict[str, float]:
    """Kinetic energy of the particles, eq. (22) of the coke study:
    ``K = sum_p [ 1/2 m_p |v_p|^2 + 1/2 omega_p . (I_p omega_p) ]``.

    For spheres ``I_p = 2/5 m_p r_p^2 (identity)`` from ``radius``; for other bodies pass
    ``inertia`` as (N,) scalar moments or (N, 3, 3) tensors in the global frame.

    Returns ``{"translational", "rotational", "total"}`` in joules.
    """
    m = array("mass", mass, (None,))
    v = array("velocity", velocity, (None, 3))
    w = array("angular_velocity", angular_velocity, (None, 3))
    same_length(mass=m, velocity=v, angular_velocity=w)
    kt = 0.5 * float(np.einsum("p,pi,pi->", m, v, v))
    if inertia is not None:
        ia = np.asarray(inertia, dtype=np.float64)
        if ia.ndim == 1:
            ia = array("inertia", ia, (m.shape[0],))
            kr = 0.5 * float(np.einsum("p,pi,pi->", ia, w, w))
        else:
            ia = array("inertia", ia, (m.shape[0], 3, 3))
            kr = 0.5 * float(np.einsum("pi,pij,pj->", w, ia, w))
    elif radius is not None:
        r = array("radius", radius, (m.shape[0],))
        kr = 0.5 * float(np.einsum("p,pi,pi->", 0.4 * m * r * r, w, w))
    else:
        raise AnalysisError("radius, inertia: give the radii (spheres) or the moments of inertia")
    return {"translational": kt, "rotational": kr, "total": kt + kr}


def snapshot_kinetic_energy(snapshot: Mapping[str, Any]) -> dict[str, float]:
    """:func:`kinetic_energy` of the spheres of a DEM snapshot."""
    p = section(snapshot, "particles")
    return kinetic_energy(field(p, "particles", "mass"), field(p, "particles", "velocity"),
                          field(p, "particles", "angular_velocity"), radius=field(p, "particles", "radius"))


def detect_bursts(values: np.ndarray, window: int = 51, k: float = 6.0, min_separation: int = 10,
                  log: bool = False, floor: float = 0.0) -> dict[str, np.ndarray]:
    """Bursts (isolated jumps) in a sampled series such as the kinetic energy.

    Criterion: the baseline ``b_i`` is the running median of the series over ``window``
    samples (centred, edges mirrored) and the spread ``s_i`` its running median absolute
    deviation, scaled by 1.4826 (equal to the standard deviation for Gaussian noise).  A
    burst is a local maximum ``i`` with ``x_i > b_i + max(k s_i, floor)``; of two bursts
    closer than ``min_separation`` samples only the higher is kept
    (:func:`scipy.signal.find_peaks` with ``height`` and ``distance``).  With
    ``log=True`` the test is done on ``log10(x)`` (for energies that span decades; all
    values must then be > 0), and ``floor`` is in decades.

    The window is in samples, so for an unevenly sampled series it is a number of
    records, not a duration.  Bursts narrower than ``window / 2`` are what this finds.

    Returns ``{"index", "height", "baseline", "threshold"}``: burst indices (int64), their
    values, and the baseline and threshold at every sample (same space as the input:
    for ``log=True`` they are converted back with ``10**``).
    """
    x = array("values", values, (None,))
    win = integer("window", window, 3)
    sep = integer("min_separation", min_separation, 1)
    kk = positive("k", k)
    fl = positive("floor", floor, allow_zero=True)
    if x.size < 3:
        raise AnalysisError(f"values: need at least 3 samples, got {x.size}")
    if log:
        if np.any(x <= 0):
            raise AnalysisError("values: log=True needs all values > 0")
        y = np.log10(x)
    else:
        y = x
    base = median_filter(y, size=win, mode="mirror")
    mad = 1.4826 * median_filter(np.abs(y - base), size=win, mode="mirror")
    thr = base + np.maximum(kk * mad, fl)
    # pad with a value below everything so that a burst in the first or last sample
    # is a local maximum too (find_peaks never reports end points)
    low = float(y.min() - 1.0)
    ypad = np.concatenate([[low], y, [low]])
    tpad = np.concatenate([[np.inf], thr, [np.inf]])
    idx, _ = find_peaks(ypad, height=tpad, distance=sep)
    idx = idx - 1
    if log:
        base, thr = 10.0 ** base, 10.0 ** thr
    return {"index": idx.astype(np.int64), "height": x[idx], "baseline": base, "threshold": thr}


def kinetic_energy_bursts(series: Mapping[str, np.ndarray], key: str = "kinetic_energy",
                          time_key: str = "time", **kwargs) -> dict[str, np.ndarray]:
    """:func:`detect_bursts` on ``series[key]``; adds ``"time"`` (the burst times from
    ``series[time_key]``).  ``kwargs`` go to :func:`detect_bursts`."""
    if key not in series or time_key not in series:
        raise AnalysisError(f"series: needs the keys {key!r} and {time_key!r}; has {sorted(series)}")
    x = array(f"series[{key!r}]", series[key], (None,))
    t = array(f"series[{time_key!r}]", series[time_key], (None,))
    same_length(**{key: x, time_key: t})
    out = detect_bursts(x, **kwargs)
    out["time"] = t[out["index"]]
    return out
