"""Stress probes in the Rendulic plane and the normalised second-order work (coke study,
section 4.1, eqs. 23–25; Hill 1958; Darve et al. 2004).

Reading of eq. (23): the text prints ``dsigma = |dsigma| (cos a e1 + cos a e2 + sin a e3)``,
whose norm is ``|dsigma| sqrt(1 + cos^2 a)``, not ``|dsigma|``.  The same section defines
the probe in the Rendulic plane ``(sqrt(2) dsigma_1, dsigma_3)`` with angle ``alpha`` from
the ``sqrt(2) dsigma_1`` axis and norm ``|dsigma|``, which gives the consistent reading

    sqrt(2) dsigma_lateral = |dsigma| cos(alpha),   dsigma_axial = |dsigma| sin(alpha),

i.e. ``dsigma_1 = dsigma_2 = |dsigma| cos(alpha) / sqrt(2)``.  With it the Rendulic dot
product ``(sqrt2 ds1, ds3) . (sqrt2 de1, de3) = 2 ds1 de1 + ds3 de3`` is the full
contraction ``dsigma : deps`` of the axisymmetric tensors and the Rendulic norm is the
Frobenius norm, so eq. (25) is the cosine of the angle between the tensors and lies in
[-1, 1].  Eq. (24) prints the strain response with norms, ``||de_1|| e_1 + ...``; norms would
make every component positive and eq. (25) could never be negative, contradicting the
study's unstable cones, so the components are read as the signed increments
``de_1 e_1 + de_2 e_2 + de_3 e_3``.  Stress and strain increments must use the same sign convention (both
compression positive here); the product is the same for both conventions.
"""

from __future__ import annotations

import numpy as np

from grainpress.analysis._checks import AnalysisError, array, positive, same_length


def rendulic_probe_directions(norm: float, alpha_deg: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Stress-probe increments of norm ``norm`` [Pa] for the angles ``alpha_deg``
    (default 0, 10, ..., 350 degrees, as in the coke study).

    Returns ``{"alpha_deg": (K,), "lateral": (K,) dsigma_1 = dsigma_2,
    "axial": (K,) dsigma_3, "principal": (K, 3) (dsigma_1, dsigma_2, dsigma_3)}``.
    """
    s = positive("norm", norm)
    a = np.arange(0.0, 360.0, 10.0) if alpha_deg is None else array("alpha_deg", alpha_deg, (None,))
    r = np.radians(a)
    lat = s * np.cos(r) / np.sqrt(2.0)
    axl = s * np.sin(r)
    return {"alpha_deg": a, "lateral": lat, "axial": axl,
            "principal": np.column_stack([lat, lat, axl])}


def _as_tensors(name, x):
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 2 and a.shape[1] == 3:
        a = array(name, a, (None, 3))
        t = np.zeros((a.shape[0], 3, 3))
        t[:, [0, 1, 2], [0, 1, 2]] = a
        return t
    return array(name, a, (None, 3, 3))


def second_order_work(dsigma: np.ndarray, deps: np.ndarray, normalized: bool = True) -> np.ndarray:
    """Second-order work ``d2W = dsigma : deps`` of K stress–strain increment pairs,
    normalised (eq. 25) by ``|dsigma| |deps|`` (Frobenius norms) unless
    ``normalized=False``.

    ``dsigma`` and ``deps``: (K, 3) principal increments (``(d1, d2, d3)``, axis 3 the
    loading axis) or (K, 3, 3) tensors; both in the same sign convention.  A zero strain
    response gives NaN in the normalised form.
    """
    s = _as_tensors("dsigma", dsigma)
    e = _as_tensors("deps", deps)
    same_length(dsigma=s, deps=e)
    w = np.einsum("kij,kij->k", s, e)
    if not normalized:
        return w
    den = np.linalg.norm(s.reshape(-1, 9), axis=1) * np.linalg.norm(e.reshape(-1, 9), axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, w / den, np.nan)


def rendulic_second_order_work(dsigma_lateral, dsigma_axial, deps_lateral, deps_axial) -> np.ndarray:
    """Eq. (25) in the Rendulic plane: ``(ds . de) / (|ds| |de|)`` with
    ``ds = (sqrt2 dsigma_lateral, dsigma_axial)``, ``de = (sqrt2 deps_lateral, deps_axial)``."""
    sl = array("dsigma_lateral", dsigma_lateral, (None,))
    sa = array("dsigma_axial", dsigma_axial, (None,))
    el = array("deps_lateral", deps_lateral, (None,))
    ea = array("deps_axial", deps_axial, (None,))
    same_length(dsigma_lateral=sl, dsigma_axial=sa, deps_lateral=el, deps_axial=ea)
    ds = np.column_stack([np.sqrt(2.0) * sl, sa])
    de = np.column_stack([np.sqrt(2.0) * el, ea])
    den = np.linalg.norm(ds, axis=1) * np.linalg.norm(de, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, np.einsum("ki,ki->k", ds, de) / den, np.nan)


def unstable_cones(alpha_deg: np.ndarray, work: np.ndarray) -> list[dict[str, float]]:
    """Cones of unstable directions: maximal circular runs of probe angles with
    ``work < 0`` (NaN counts as stable).

    ``alpha_deg`` (K,) must be increasing within [0, 360) and is treated as circular.
    For each cone: ``first``/``last`` sampled unstable angles, and ``start``/``end``,
    the zero crossings interpolated linearly between the last stable and the first
    unstable sample (and vice versa), which is how a 10-degree probe set gives a cone
    such as the study's [225, 248] degrees.  ``end`` may exceed 360 for a cone through
    0.  If every direction is unstable a single cone ``[0, 360]`` is returned.
    """
    a = array("alpha_deg", alpha_deg, (None,))
    w = np.asarray(work, dtype=np.float64)
    if w.shape != a.shape:
        raise AnalysisError(f"work: expected shape {a.shape} (one value per angle), got {w.shape}")
    if a.size < 2 or np.any(np.diff(a) <= 0) or a[0] < 0 or a[-1] >= 360:
        raise AnalysisError("alpha_deg: need >= 2 strictly increasing angles in [0, 360)")
    neg = np.nan_to_num(w, nan=1.0) < 0
    if not np.any(neg):
        return []
    if np.all(neg):
        return [{"first": float(a[0]), "last": float(a[-1]), "start": 0.0, "end": 360.0}]
    k = a.size
    # rotate so that the sequence starts on a stable direction
    s0 = int(np.flatnonzero(~neg)[0])
    order = (np.arange(k) + s0) % k
    ang = a[order] + np.where(order < s0, 360.0, 0.0)
    wn = np.nan_to_num(w[order], nan=1.0)
    ng = neg[order]
    run = np.concatenate([[False], ng, [False]])
    starts = np.flatnonzero(~run[:-1] & run[1:])
    ends = np.flatnonzero(run[:-1] & ~run[1:]) - 1
    out = []
    for i, j in zip(starts, ends):  # cones, a handful
        prev, nxt = i - 1, (j + 1) % k
        a_next = ang[nxt] + (360.0 if nxt <= j else 0.0)
        start = ang[prev] + (ang[i] - ang[prev]) * wn[prev] / (wn[prev] - wn[i])
        end = ang[j] + (a_next - ang[j]) * wn[j] / (wn[j] - wn[nxt])
        shift = 360.0 if start >= 360.0 else 0.0
        out.append({"first": float(ang[i] % 360.0), "last": float(ang[j] % 360.0),
                    "start": float(start - shift), "end": float(end - shift)})
    return out
