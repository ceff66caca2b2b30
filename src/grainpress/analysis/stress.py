"""Stresses, strains and densities of a DEM specimen.

Compression positive (see :mod:`grainpress.analysis`).  Equations: the Love–Weber average
stress (Love 1927, Weber 1966; used by both DEM studies), the porosity definition of the
coke study (section 4: phi = (V_T - V_s)/V_T) and its deviatoric stress ratio
eta = 3 (sigma_3 - sigma_1) / (sigma_1 + sigma_2 + sigma_3) (section 4.1).
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from grainpress.analysis._checks import AnalysisError, array, field, positive, same_length, section

_AXIS_TOL = 1e-9


def love_weber_stress(branch: np.ndarray, force: np.ndarray, volume: float) -> np.ndarray:
    """Average stress of a packing from its contacts (Love–Weber), compression positive.

    ``sigma_ij = -(1/V) sum_c f_i^c l_j^c`` with, for contact ``c`` between particles
    ``a = pairs[c,0]`` and ``b = pairs[c,1]``, ``l^c`` the branch vector from the centre of
    ``a`` to the centre of ``b`` and ``f^c`` the force ON ``a`` FROM ``b`` (the snapshot
    layout).  The leading minus turns the tension-positive continuum average into the
    compression-positive convention: a repulsive contact has ``f`` antiparallel to ``l``.

    The tensor is returned as summed, not symmetrised: its antisymmetric part is zero at
    static equilibrium and is a useful imbalance check.

    The sum runs over the contacts given.  In a periodic cell that is the whole average.
    For a specimen bounded by walls the particle–wall contacts also contribute
    (branch = centre to contact point); the snapshot layout does not list them, so
    :func:`average_stress` of a walled specimen is the particle–particle part only and
    falls short of the wall stresses by a boundary-layer fraction of order d / L.

    Parameters
    ----------
    branch : (M, 3) branch vectors [m] (periodic image corrected).
    force : (M, 3) contact forces [N].
    volume : volume V of the averaging domain [m^3].

    Returns
    -------
    (3, 3) stress tensor [Pa].
    """
    l = array("branch", branch, (None, 3))
    f = array("force", force, (None, 3))
    same_length(branch=l, force=f)
    v = positive("volume", volume)
    return -np.einsum("ci,cj->ij", f, l) / v


def average_stress(snapshot: Mapping[str, Any], volume: float | None = None) -> np.ndarray:
    """Love–Weber stress (see :func:`love_weber_stress`) of a DEM snapshot.

    ``volume`` defaults to :func:`domain_volume` of the snapshot (periodic cell, wall box
    or cylinder).
    """
    c = section(snapshot, "contacts")
    v = domain_volume(snapshot) if volume is None else volume
    return love_weber_stress(field(c, "contacts", "branch"), field(c, "contacts", "force"), v)


def _plane_walls(snapshot: Mapping[str, Any]):
    w = section(snapshot, "walls")
    kind = np.asarray(field(w, "walls", "kind")).astype(str)
    point = array("walls['point']", field(w, "walls", "point"), (kind.shape[0], 3))
    normal = array("walls['normal']", field(w, "walls", "normal"), (kind.shape[0], 3))
    radius = array("walls['radius']", field(w, "walls", "radius"), (kind.shape[0],))
    force = array("walls['force']", field(w, "walls", "force"), (kind.shape[0], 3))
    return kind, point, normal, radius, force


def _opposite_pair(kind, point, normal, axis_vec):
    """Indices (lower, upper) of the plane walls with normals +axis and -axis."""
    planes = kind == "plane"
    dots = normal @ axis_vec
    lower = np.flatnonzero(planes & (np.abs(dots - 1.0) < _AXIS_TOL))
    upper = np.flatnonzero(planes & (np.abs(dots + 1.0) < _AXIS_TOL))
    if lower.size != 1 or upper.size != 1:
        return None
    return int(lower[0]), int(upper[0])


def box_dimensions(snapshot: Mapping[str, Any]) -> np.ndarray:
    """Edge lengths (3,) [m] of the specimen: the periodic cell size if there is a cell,
    else the distances between the opposite axis-aligned plane walls."""
    if "cell" in snapshot:
        return array("cell['size']", field(snapshot["cell"], "cell", "size"), (3,)).copy()
    kind, point, normal, _, _ = _plane_walls(snapshot)
    out = np.empty(3)
    for k in range(3):  # three axes, not particles
        e = np.eye(3)[k]
        pair = _opposite_pair(kind, point, normal, e)
        if pair is None:
            raise AnalysisError("snapshot['walls']: box dimensions need exactly one plane wall "
                                f"with normal +e{k} and one with -e{k} (axis {k})")
        out[k] = (point[pair[1]] - point[pair[0]]) @ e
    return out


def _cylinder(snapshot):
    kind, point, normal, radius, _ = _plane_walls(snapshot)
    cyl = np.flatnonzero(kind == "cylinder")
    if cyl.size != 1:
        return None
    i = int(cyl[0])
    axis = normal[i] / np.linalg.norm(normal[i])
    pair = _opposite_pair(kind, point, normal, axis)
    if pair is None:
        raise AnalysisError("snapshot['walls']: a cylinder specimen needs one plane platen with "
                            "normal +axis and one with -axis (axis = the cylinder's direction)")
    height = (point[pair[1]] - point[pair[0]]) @ axis
    return i, axis, float(radius[i]), float(height), pair


def domain_volume(snapshot: Mapping[str, Any]) -> float:
    """Volume [m^3] of the specimen: periodic cell, box of six plane walls, or a
    cylinder closed by two plane platens (pi R^2 H)."""
    if "cell" in snapshot:
        return float(np.prod(box_dimensions(snapshot)))
    cyl = _cylinder(snapshot)
    if cyl is not None:
        _, _, r, h, _ = cyl
        return float(np.pi * r * r * h)
    return float(np.prod(box_dimensions(snapshot)))


def wall_stresses(snapshot: Mapping[str, Any]) -> np.ndarray:
    """Normal stress on every wall [Pa], compression positive, shape (W,).

    Plane wall ``w``: ``sigma_w = -F_w . n_w / A_w`` with ``F_w`` the force exerted by the
    particles on the wall and ``n_w`` its inward normal; ``A_w`` is the product of the two
    box dimensions perpendicular to it (box specimen) or ``pi R^2`` (platen of a cylinder).
    Cylinder walls get NaN: the snapshot carries only the resultant force of a wall, which
    is ~0 for a loaded cylinder by symmetry; use :func:`cylinder_radial_stress` with the
    sum of the wall's normal contact forces instead.
    """
    kind, point, normal, radius, force = _plane_walls(snapshot)
    out = np.full(kind.shape[0], np.nan)
    cyl = _cylinder(snapshot)
    if cyl is not None:
        _, axis, r, _, _ = cyl
        planes = np.flatnonzero(kind == "plane")
        out[planes] = -np.einsum("wi,wi->w", force[planes], normal[planes]) / (np.pi * r * r)
        return out
    dims = box_dimensions(snapshot)
    for k in range(3):  # three axes
        pair = _opposite_pair(kind, point, normal, np.eye(3)[k])
        area = np.prod(np.delete(dims, k))
        for w in pair:
            out[w] = -force[w] @ normal[w] / area
    return out


def box_stress(snapshot: Mapping[str, Any]) -> np.ndarray:
    """Principal stresses (3,) [Pa] of a box specimen from its walls: along each axis the
    mean of :func:`wall_stresses` of the two opposite walls.  Compression positive."""
    kind, point, normal, _, _ = _plane_walls(snapshot)
    s = wall_stresses(snapshot)
    out = np.empty(3)
    for k in range(3):
        pair = _opposite_pair(kind, point, normal, np.eye(3)[k])
        if pair is None:
            raise AnalysisError(f"snapshot['walls']: box stress needs plane walls with normals ±e{k}")
        out[k] = 0.5 * (s[pair[0]] + s[pair[1]])
    return out


def cylinder_radial_stress(normal_force_sum: float, radius: float, height: float) -> float:
    """Radial stress on a cylindrical wall [Pa] (bonded study, section 3.2): the sum of the
    normal contact forces acting on the lateral surface divided by its area 2 pi R H."""
    f = float(normal_force_sum)
    return f / (2.0 * np.pi * positive("radius", radius) * positive("height", height))


def wall_strains(reference: Mapping[str, Any], current: Mapping[str, Any],
                 logarithmic: bool = False) -> np.ndarray:
    """Principal strains (3,) of a box or periodic cell from its dimensions, compression
    positive: ``eps_k = (L0_k - L_k) / L0_k`` (engineering) or ``ln(L0_k / L_k)``."""
    l0 = box_dimensions(reference)
    l1 = box_dimensions(current)
    if logarithmic:
        return np.log(l0 / l1)
    return (l0 - l1) / l0


def volumetric_strain(reference_volume: float, volume: float) -> float:
    """Volumetric strain, compression positive: ``(V0 - V) / V0``."""
    v0 = positive("reference_volume", reference_volume)
    return (v0 - positive("volume", volume)) / v0


def solid_volume(radius: np.ndarray) -> float:
    """Total volume of spheres [m^3]: ``sum 4/3 pi r^3``."""
    r = array("radius", radius, (None,))
    return float(4.0 / 3.0 * np.pi * np.sum(r ** 3))


def porosity(snapshot: Mapping[str, Any], volume: float | None = None) -> float:
    """Porosity ``phi = (V_T - V_s) / V_T`` (coke study, section 4) with ``V_s`` the volume
    of the spheres and ``V_T`` the specimen volume (:func:`domain_volume` by default)."""
    p = section(snapshot, "particles")
    vt = domain_volume(snapshot) if volume is None else positive("volume", volume)
    return 1.0 - solid_volume(field(p, "particles", "radius")) / vt


def void_ratio(porosity_value: float) -> float:
    """Void ratio ``e = phi / (1 - phi)`` from a porosity in [0, 1)."""
    n = float(porosity_value)
    if not 0.0 <= n < 1.0:
        raise AnalysisError(f"porosity_value: must be in [0, 1), got {porosity_value!r}")
    return n / (1.0 - n)


def _tensor(sigma):
    s = array("sigma", sigma, (None, None) if np.ndim(sigma) == 2 else (None, 3, 3))
    if s.shape[-2:] != (3, 3):
        raise AnalysisError(f"sigma: expected shape (3, 3) or (K, 3, 3), got {s.shape}")
    return s


def mean_stress(sigma: np.ndarray) -> np.ndarray | float:
    """Mean stress ``p = tr(sigma) / 3`` of a (3,3) or (K,3,3) tensor."""
    s = _tensor(sigma)
    return np.trace(s, axis1=-2, axis2=-1) / 3.0


def deviator_stress(sigma: np.ndarray) -> np.ndarray | float:
    """Deviator stress ``q = sqrt(3/2 s:s)`` (von Mises), ``s = sigma - p I``; equals
    ``|sigma_3 - sigma_1|`` in axisymmetric (triaxial) conditions."""
    s = _tensor(sigma)
    sym = 0.5 * (s + np.swapaxes(s, -1, -2))
    dev = sym - np.trace(sym, axis1=-2, axis2=-1)[..., None, None] * np.eye(3) / 3.0
    return np.sqrt(1.5 * np.einsum("...ij,...ij->...", dev, dev))


def stress_ratio(sigma: np.ndarray) -> np.ndarray | float:
    """Deviatoric stress ratio ``eta = q / p`` (always >= 0 for p > 0)."""
    p = mean_stress(sigma)
    if np.any(np.asarray(p) == 0):
        raise AnalysisError("sigma: mean stress is zero, eta = q/p is undefined")
    return deviator_stress(sigma) / p


def triaxial_stress_ratio(axial: np.ndarray | float, lateral: np.ndarray | float) -> np.ndarray | float:
    """Signed triaxial stress ratio of the coke study (section 4.1):
    ``eta = 3 (sigma_3 - sigma_1) / (sigma_1 + sigma_2 + sigma_3)`` with
    ``sigma_1 = sigma_2 = lateral``; positive in compression, negative in extension."""
    a = np.asarray(axial, dtype=np.float64)
    r = np.asarray(lateral, dtype=np.float64)
    p = a + 2.0 * r
    if np.any(p == 0):
        raise AnalysisError("axial, lateral: sigma_axial + 2 sigma_lateral is zero, eta is undefined")
    return 3.0 * (a - r) / p


def inertial_number(strain_rate: float, diameter: float, density: float, pressure: float) -> float:
    """Inertial number ``I = |strain_rate| d sqrt(rho_s / p)`` (GDR MiDi 2004; da Cruz et
    al. 2005): the ratio of the time a grain needs to rearrange under the pressure ``p``
    to the time of the imposed deformation.  ``I < 1e-3`` is the usual quasi-static
    limit.  ``d`` is the mean particle diameter [m], ``rho_s`` the grain density [kg/m^3]."""
    return (abs(float(strain_rate)) * positive("diameter", diameter)
            * np.sqrt(positive("density", density) / positive("pressure", pressure)))
