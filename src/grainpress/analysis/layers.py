"""Layer analysis of a specimen along its axis (bonded study, section 2.4 eq. 17 and
section 4.2).

The specimen between its bottom and top platens is cut into ``n_layers`` layers of equal
thickness, recomputed at every state ("at each step, the subdivision is repeated").
The solid volume of a layer is the exact volume of the spheres inside it (sphere slices
cut by the layer planes), so it does not depend on where the centres fall.

Eq. (17): ``eps_zL = eps_volL = dV_vL / V_0L = de_L V_s0L / V_0L``.  Compression
positive here: ``eps_zL = -(e_L - e_0L) V_s0L / V_0L`` (a compacting layer loses void
ratio).  In oedometric conditions the volumetric strain of a layer is its vertical
strain.  Note that ``de_L V_s0L`` is the change of void volume only if the layer keeps
its solids; with layers fixed in space (as in the study) particles cross layer
boundaries, and eq. (17) then measures the change of void ratio, which is what the
study plots.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from grainpress.analysis._checks import AnalysisError, array, field, integer, positive, same_length, section


def _volume_below(c, r, z):
    """Volume (N, L) of sphere (centre height c, radius r) below the heights z (L,)."""
    h = np.clip(z[None, :] - c[:, None], -r[:, None], r[:, None])
    rr = r[:, None]
    return np.pi * (rr * rr * h - h ** 3 / 3.0 + 2.0 * rr ** 3 / 3.0)


def layer_edges(bottom: float, top: float, n_layers: int) -> np.ndarray:
    """``n_layers + 1`` equally spaced layer boundaries between ``bottom`` and ``top``."""
    n = integer("n_layers", n_layers, 1)
    b, t = float(bottom), float(top)
    if not t > b:
        raise AnalysisError(f"top: must be above bottom ({bottom!r}), got {top!r}")
    return np.linspace(b, t, n + 1)


def layer_solid_volumes(position: np.ndarray, radius: np.ndarray, edges: np.ndarray,
                        axis: int = 2) -> np.ndarray:
    """Exact volume of spheres in every layer ``[edges[i], edges[i+1]]`` (L,) [m^3]."""
    x = array("position", position, (None, 3))
    r = array("radius", radius, (None,))
    same_length(position=x, radius=r)
    e = array("edges", edges, (None,))
    if e.size < 2 or np.any(np.diff(e) <= 0):
        raise AnalysisError("edges: need at least 2 strictly increasing layer boundaries")
    if axis not in (0, 1, 2):
        raise AnalysisError(f"axis: must be 0, 1 or 2, got {axis!r}")
    return np.diff(_volume_below(x[:, axis], r, e).sum(axis=0))


def layer_void_ratios(position: np.ndarray, radius: np.ndarray, bottom: float, top: float,
                      area: float, n_layers: int, axis: int = 2) -> dict[str, np.ndarray]:
    """Void ratio ``e_L = (V_L - V_sL) / V_sL`` of equal layers between ``bottom`` and
    ``top`` of a specimen of cross-section ``area`` [m^2] (pi R^2 for a cylinder).

    Returns ``{"edges" (L+1,), "volume" V_L (L,), "solid_volume" V_sL (L,),
    "void_ratio" e_L (L,)}`` (``inf`` for a layer without solids).
    """
    e = layer_edges(bottom, top, n_layers)
    a = positive("area", area)
    vs = layer_solid_volumes(position, radius, e, axis)
    vl = a * np.diff(e)
    with np.errstate(divide="ignore"):
        er = np.where(vs > 0, (vl - vs) / np.where(vs > 0, vs, 1.0), np.inf)
    return {"edges": e, "volume": vl, "solid_volume": vs, "void_ratio": er}


def layer_strains(reference: Mapping[str, np.ndarray], current: Mapping[str, np.ndarray]) -> np.ndarray:
    """Vertical strain of every layer, eq. (17), compression positive:
    ``eps_zL = -(e_L - e_0L) V_s0L / V_0L``.

    ``reference`` and ``current`` are results of :func:`layer_void_ratios` with the same
    number of layers (the reference gives ``e_0L``, ``V_s0L`` and ``V_0L``).
    """
    for name, d in (("reference", reference), ("current", current)):
        for k in ("void_ratio", "solid_volume", "volume"):
            if k not in d:
                raise AnalysisError(f"{name}: missing {k!r}; pass the result of layer_void_ratios")
    e0 = np.asarray(reference["void_ratio"], float)
    e1 = np.asarray(current["void_ratio"], float)
    if e0.shape != e1.shape:
        raise AnalysisError(f"current: has {e1.size} layers, reference has {e0.size}; use the same n_layers")
    return -(e1 - e0) * np.asarray(reference["solid_volume"], float) / np.asarray(reference["volume"], float)


def specimen_extent(snapshot: Mapping[str, Any], axis: int = 2) -> dict[str, float]:
    """Bottom and top platen positions along ``axis`` and the cross-section area of a
    cylinder (pi R^2) or box specimen, from the snapshot's walls."""
    if axis not in (0, 1, 2):
        raise AnalysisError(f"axis: must be 0, 1 or 2, got {axis!r}")
    w = section(snapshot, "walls")
    kind = np.asarray(field(w, "walls", "kind")).astype(str)
    point = array("walls['point']", field(w, "walls", "point"), (kind.size, 3))
    normal = array("walls['normal']", field(w, "walls", "normal"), (kind.size, 3))
    radius = array("walls['radius']", field(w, "walls", "radius"), (kind.size,))
    e = np.eye(3)[axis]
    planes = kind == "plane"
    lo = np.flatnonzero(planes & (np.abs(normal @ e - 1) < 1e-9))
    hi = np.flatnonzero(planes & (np.abs(normal @ e + 1) < 1e-9))
    if lo.size != 1 or hi.size != 1:
        raise AnalysisError(f"snapshot['walls']: need one bottom platen (normal +e{axis}) and one top "
                            f"platen (normal -e{axis})")
    cyl = np.flatnonzero(kind == "cylinder")
    if cyl.size == 1:
        area = float(np.pi * radius[cyl[0]] ** 2)
    else:
        others = [k for k in range(3) if k != axis]
        lengths = []
        for k in others:  # two lateral axes
            ek = np.eye(3)[k]
            a = np.flatnonzero(planes & (np.abs(normal @ ek - 1) < 1e-9))
            b = np.flatnonzero(planes & (np.abs(normal @ ek + 1) < 1e-9))
            if a.size != 1 or b.size != 1:
                raise AnalysisError("snapshot['walls']: need a cylinder or lateral plane walls on both "
                                    f"sides along axis {k} to know the cross-section")
            lengths.append((point[b[0]] - point[a[0]]) @ ek)
        area = float(lengths[0] * lengths[1])
    return {"bottom": float(point[lo[0]] @ e), "top": float(point[hi[0]] @ e), "area": area,
            "bottom_wall": int(lo[0]), "top_wall": int(hi[0])}


def snapshot_layer_void_ratios(snapshot: Mapping[str, Any], n_layers: int, axis: int = 2) -> dict[str, np.ndarray]:
    """:func:`layer_void_ratios` of a snapshot, with bottom, top and area from its walls."""
    ext = specimen_extent(snapshot, axis)
    p = section(snapshot, "particles")
    return layer_void_ratios(field(p, "particles", "position"), field(p, "particles", "radius"),
                             ext["bottom"], ext["top"], ext["area"], n_layers, axis)


def layer_axial_stresses(position: np.ndarray, inertial_force: np.ndarray, top_stress: float,
                         bottom: float, top: float, area: float, n_layers: int,
                         axis: int = 2) -> dict[str, np.ndarray]:
    """Axial stress of every layer with the inertial correction (bonded study, section 4.2).

    The inertial force of a layer is the sum of ``m_p a_p`` (``inertial_force``, (N, 3):
    the resultant force on each particle) over the particles whose centre lies in it.
    Dynamic equilibrium along the axis ``e`` (pointing from bottom to top) is imposed
    layer by layer from the top: with compressive interface stresses ``s_top`` and
    ``s_bot`` acting on the layer's upper and lower faces,
    ``sum m a_z = (s_bot - s_top) A``, so ``s_bot = s_top + sum m a_z / A``, starting
    from ``s_top`` of the uppermost layer = ``top_stress`` (the top-platen reaction over
    the platen area, compression positive).  The layer stress is the mean of its two
    interface stresses.  Lateral walls are frictionless and carry no axial force.
    Particles are assigned to layers by their centre (a centre beyond the platens,
    possible with overlaps, counts in the nearest layer).

    Returns ``{"edges" (L+1,), "interface_stress" (L+1,) from bottom to top,
    "stress" (L,), "inertial_force" (L,)}``; ``interface_stress[0]`` should match the
    bottom-platen stress (a check of the balance).
    """
    x = array("position", position, (None, 3))
    f = array("inertial_force", inertial_force, (None, 3))
    same_length(position=x, inertial_force=f)
    e = layer_edges(bottom, top, n_layers)
    a = positive("area", area)
    if axis not in (0, 1, 2):
        raise AnalysisError(f"axis: must be 0, 1 or 2, got {axis!r}")
    n = e.size - 1
    lay = np.clip(np.searchsorted(e, x[:, axis], side="right") - 1, 0, n - 1)
    fl = np.bincount(lay, weights=f[:, axis], minlength=n)
    # interfaces from the top: s[n] = top_stress, s[i] = s[i+1] + F_i / A
    s = np.empty(n + 1)
    s[n] = float(top_stress)
    s[:n] = float(top_stress) + np.cumsum(fl[::-1])[::-1] / a
    return {"edges": e, "interface_stress": s, "stress": 0.5 * (s[:-1] + s[1:]), "inertial_force": fl}


def layer_radial_stresses(position: np.ndarray, wall_normal_force: np.ndarray, bottom: float,
                          top: float, cylinder_radius: float, n_layers: int,
                          axis: int = 2) -> np.ndarray:
    """Radial stress of every layer (bonded study, section 4.2): the sum of the normal
    contact forces of the cylinder on the particles of the layer (``wall_normal_force``,
    (N,) magnitudes, 0 for particles off the wall) over the layer's lateral area
    ``2 pi R h_L``."""
    x = array("position", position, (None, 3))
    fw = array("wall_normal_force", wall_normal_force, (None,))
    same_length(position=x, wall_normal_force=fw)
    e = layer_edges(bottom, top, n_layers)
    r = positive("cylinder_radius", cylinder_radius)
    n = e.size - 1
    lay = np.clip(np.searchsorted(e, x[:, axis], side="right") - 1, 0, n - 1)
    return np.bincount(lay, weights=fw, minlength=n) / (2.0 * np.pi * r * np.diff(e))


def snapshot_layer_axial_stresses(snapshot: Mapping[str, Any], n_layers: int, axis: int = 2) -> dict[str, np.ndarray]:
    """:func:`layer_axial_stresses` of a snapshot: layers between the platens, the top
    stress from the top platen's reaction (``-F . n / A``), and ``particles['force']``
    as the inertial force ``m a`` of each particle.

    That is right when the recorded force is the resultant that accelerates the
    particle; with local (Cundall) damping the damping force must be included in it,
    otherwise pass ``mass * acceleration`` to :func:`layer_axial_stresses` yourself.
    Adds ``"bottom_platen_stress"`` for the balance check.
    """
    ext = specimen_extent(snapshot, axis)
    w = section(snapshot, "walls")
    normal = array("walls['normal']", field(w, "walls", "normal"), (None, 3))
    force = array("walls['force']", field(w, "walls", "force"), (normal.shape[0], 3))
    top = -float(force[ext["top_wall"]] @ normal[ext["top_wall"]]) / ext["area"]
    bot = -float(force[ext["bottom_wall"]] @ normal[ext["bottom_wall"]]) / ext["area"]
    p = section(snapshot, "particles")
    out = layer_axial_stresses(field(p, "particles", "position"), field(p, "particles", "force"), top,
                               ext["bottom"], ext["top"], ext["area"], n_layers, axis)
    out["bottom_platen_stress"] = np.float64(bot)
    return out
