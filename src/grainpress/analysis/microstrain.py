"""Per-particle micro-strain from the tessellation of particle centres (coke study,
section 3.1.3, eqs. 19–21, after Bagi 1996 and Kuhn 1999).

Space cells are the tetrahedra of a triangulation of the centres.  The displacement
field interpolated linearly over every tetrahedron is continuous, so the divergence
theorem turns eq. (19), the average displacement gradient over the particle's domain
``V_mu`` (the union of the tetrahedra that have the particle as a vertex),

    <grad u>_mu = 1/V_mu  int_{V_mu} du/dx dV = 1/V_mu  oint_{S_mu} u (x) n dS,

into the volume-weighted mean of the constant gradients of those tetrahedra,

    <grad u>_mu = sum_t V_t G_t / sum_t V_t,   G_t = [u1-u0, u2-u0, u3-u0] [x1-x0, x2-x0, x3-x0]^-1,

which equals Bagi's sum over edges of eq. (20) (``1/V sum_c du^c d^c`` with complementary
area vectors ``d^c``) term by term.  Reading of the garbled text: eq. (19) prints the
surface integrand as ``u . n`` (a scalar); for a tensor gradient it must be the dyadic
``u (x) n``, and ``du`` in the text is the displacement ``u``.  Eq. (21) is the symmetric
part.

Here the strain is returned **compression positive**, ``eps = -(G + G^T)/2``, the
package convention; the plain gradient ``G`` is returned as well.

Polydisperse packings: the study uses the *regular* (weighted, Laguerre-dual)
triangulation.  ``radius=None`` gives the plain Delaunay triangulation of the centres
(:class:`scipy.spatial.Delaunay`), exact for mono-size packings; with ``radius`` the
regular triangulation is built exactly, as the lower convex hull of the centres lifted to
4D with ``w = |x|^2 - r^2`` (:class:`scipy.spatial.ConvexHull`).  A particle hidden by its
neighbours' weights has no tetrahedron and gets NaN.

Periodic cells: not handled; pass unwrapped displacements of a box-like cloud.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np
from scipy.spatial import ConvexHull, Delaunay

from grainpress.analysis._checks import AnalysisError, array, field, same_length, section


def tessellation(position: np.ndarray, radius: np.ndarray | None = None) -> np.ndarray:
    """Tetrahedra (T, 4) int64 of the Delaunay (``radius=None``) or regular (weighted by
    ``r^2``) triangulation of the centres ``position`` (N, 3)."""
    x = array("position", position, (None, 3))
    if x.shape[0] < 5:
        raise AnalysisError(f"position: a 3D tessellation needs at least 5 centres, got {x.shape[0]}")
    if radius is None:
        return Delaunay(x).simplices.astype(np.int64)
    r = array("radius", radius, (x.shape[0],))
    c = x.mean(axis=0)
    xc = x - c  # centring improves the conditioning of the lift
    lifted = np.column_stack([xc, np.einsum("ij,ij->i", xc, xc) - r * r])
    hull = ConvexHull(lifted)
    lower = hull.equations[:, 3] < 0.0
    return hull.simplices[lower].astype(np.int64)


def tetrahedron_gradients(reference_position: np.ndarray, displacement: np.ndarray,
                          simplices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Constant displacement gradient ``G_t`` (T, 3, 3) and volume ``V_t`` (T,) of every
    tetrahedron (linear interpolation of the vertex displacements)."""
    x = array("reference_position", reference_position, (None, 3))
    u = array("displacement", displacement, (None, 3))
    same_length(reference_position=x, displacement=u)
    s = array("simplices", simplices, (None, 4), dtype=np.int64)
    d = np.transpose(x[s[:, 1:]] - x[s[:, :1]], (0, 2, 1))   # columns x_k - x_0
    du = np.transpose(u[s[:, 1:]] - u[s[:, :1]], (0, 2, 1))  # columns u_k - u_0
    det = np.linalg.det(d)
    vol = np.abs(det) / 6.0
    # G D = dU  <=>  D^T G^T = dU^T
    scale = np.max(np.linalg.norm(d, axis=1), axis=1) ** 3
    ok = np.abs(det) > 1e-12 * scale
    g = np.zeros_like(d)
    if np.any(ok):
        g[ok] = np.transpose(np.linalg.solve(np.transpose(d[ok], (0, 2, 1)),
                                             np.transpose(du[ok], (0, 2, 1))), (0, 2, 1))
    vol[~ok] = 0.0
    return g, vol


def micro_strain(reference_position: np.ndarray, displacement: np.ndarray,
                 radius: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Micro-strain of every particle, eqs. (19)–(21) of the coke study (see the module
    docstring for the reading of the equations and the polydisperse case).

    Parameters
    ----------
    reference_position : (N, 3) centres in the reference configuration [m]; the
        tessellation is built on them.
    displacement : (N, 3) displacements from the reference to the current state [m].
    radius : (N,) radii; give them for a polydisperse packing (regular triangulation).

    Returns
    -------
    ``{"strain": (N,3,3) compression-positive micro-strain, "gradient": (N,3,3) average
    displacement gradient <grad u>_mu, "volume": (N,) V_mu, "boundary": (N,) bool, True
    for particles on the convex hull of the centres (their domain is one-sided and their
    value is less reliable)}``.  Particles with no tetrahedron get NaN.
    """
    x = array("reference_position", reference_position, (None, 3))
    u = array("displacement", displacement, (None, 3))
    n = same_length(reference_position=x, displacement=u)
    simp = tessellation(x, radius)
    g, vol = tetrahedron_gradients(x, u, simp)
    vp = np.bincount(simp.ravel(), weights=np.repeat(vol, 4), minlength=n)
    wg = (g * vol[:, None, None]).reshape(-1, 9)
    acc = np.empty((n, 9))
    idx = simp.ravel()
    for k in range(9):  # nine tensor components, not particles
        acc[:, k] = np.bincount(idx, weights=np.repeat(wg[:, k], 4), minlength=n)
    with np.errstate(invalid="ignore", divide="ignore"):
        grad = (acc / vp[:, None]).reshape(n, 3, 3)
    grad[vp == 0] = np.nan
    strain = -0.5 * (grad + np.transpose(grad, (0, 2, 1)))
    boundary = np.zeros(n, bool)
    hull = ConvexHull(x)
    boundary[np.unique(hull.simplices)] = True
    return {"strain": strain, "gradient": grad, "volume": vp, "boundary": boundary}


def snapshot_micro_strain(reference: Mapping[str, Any], current: Mapping[str, Any],
                          polydisperse: bool = False) -> dict[str, np.ndarray]:
    """:func:`micro_strain` between two DEM snapshots of the same particles.

    Particles are matched by ``particles['id']``; the result is in the order of the
    reference snapshot (only particles present in both are used; ``"id"`` is added to
    the result).  Periodic snapshots are refused (wrapped positions give wrong
    displacements).
    """
    if "cell" in reference or "cell" in current:
        raise AnalysisError("snapshot: micro-strain between periodic snapshots needs unwrapped "
                            "displacements; call micro_strain with them")
    p0, p1 = section(reference, "particles"), section(current, "particles")
    id0 = array("reference['particles']['id']", field(p0, "particles", "id"), (None,), dtype=np.int64)
    id1 = array("current['particles']['id']", field(p1, "particles", "id"), (None,), dtype=np.int64)
    x0 = array("reference['particles']['position']", field(p0, "particles", "position"), (id0.size, 3))
    x1 = array("current['particles']['position']", field(p1, "particles", "position"), (id1.size, 3))
    common, i0, i1 = np.intersect1d(id0, id1, assume_unique=True, return_indices=True)
    order = np.argsort(i0)
    i0, i1 = i0[order], i1[order]
    r = None
    if polydisperse:
        r = array("reference['particles']['radius']", field(p0, "particles", "radius"), (id0.size,))[i0]
    out = micro_strain(x0[i0], x1[i1] - x0[i0], r)
    out["id"] = id0[i0]
    return out


def strain_invariants(strain: np.ndarray) -> dict[str, np.ndarray]:
    """Volumetric strain ``tr eps`` and equivalent deviatoric strain
    ``sqrt(2/3 e:e)`` (``e`` the deviator) of (..., 3, 3) strain tensors; NaN passes."""
    e = np.asarray(strain, dtype=np.float64)
    if e.shape[-2:] != (3, 3):
        raise AnalysisError(f"strain: expected shape (..., 3, 3), got {e.shape}")
    sym = 0.5 * (e + np.swapaxes(e, -1, -2))
    vol = np.trace(sym, axis1=-2, axis2=-1)
    dev = sym - vol[..., None, None] * np.eye(3) / 3.0
    return {"volumetric": vol, "deviatoric": np.sqrt(2.0 / 3.0 * np.einsum("...ij,...ij->...", dev, dev))}
