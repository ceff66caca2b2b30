"""Disk meshes and particle assemblies for the 2D deformable-particle FEM engine.

Every particle is a disk meshed with linear (3-node) triangles by Shewchuk's Triangle
(the ``triangle`` package): the boundary circle is split into ``n_boundary`` equal
segments, Steiner points on the boundary are forbidden (switch ``Y``) so that the first
``n_boundary`` mesh nodes are the ordered, counter-clockwise boundary nodes, and a
minimum-angle constraint (switch ``q``) lets the triangles grow from the fine boundary
towards a coarser interior -- the mesh is denser at the periphery than in the centre, as
the meshes of the neo-Hookean compaction study (Vu, Nezamabadi & Mora 2020, Fig. 1, "about
400 3-node triangular elements" per particle).  ``n_boundary`` is chosen so that the
number of triangles is close to the requested one.

An assembly (:class:`FemMesh`) is the union of the particle meshes: structure of arrays,
reference coordinates, element and node particle indices and the ordered boundary of each
particle (CSR: ``boundary_nodes[boundary_ptr[p]:boundary_ptr[p+1]]``).

Assemblies provided:

* :func:`random_box_packing` -- polydisperse disks at random, non-overlapping positions in
  a rectangular box at a prescribed packing fraction; sizes uniform by number or uniform
  by volume (area) fraction (every size class holds the same particle area, the
  distribution of the neo-Hookean study, number density n(D) ~ 1/D^2).
* :func:`square_lattice_cell` (one disk, porosity 1 - pi/4 = 0.2146) and
  :func:`hexagonal_lattice_cell` (two disks in a rectangular d x sqrt(3) d cell, porosity
  1 - pi/(2 sqrt 3) = 0.0931), the periodic unit cells of the viscoelastic-lattice study
  (Shireen & Karanjgaokar, Fig. 2).
* :func:`random_periodic_packing` -- a few polydisperse disks in a periodic cell, loose
  or compacted as rigid disks until jammed (:func:`compact_periodic`, below).

Random non-overlapping positions at packing fractions above random sequential addition
(about 0.55 in 2D) are obtained by growth and overlap removal: disks start at random
positions at half the target packing fraction and grow in 60 increments to full size;
after each increment they are pushed apart by gradient descent on the harmonic overlap
energy (pairs and walls) until no overlap is left, a standard soft-disk generator.  It is a set-up step,
O(N^2) per iteration in a numba kernel, fine for the few hundred disks of the studies.

Jammed periodic packings (:func:`compact_periodic`): the loose periodic packing has no
contacts, so a quasi-static (implicit) solver has nothing to hold the disks when the cell
is first strained.  The packing is compacted beforehand as rigid circles, the standard
soft-disk jamming protocol (O'Hern et al. 2003): the cell shrinks by a relative
packing-fraction increment (1% at first), the centres follow affinely, the overlaps are
removed by the same gradient descent; an increment whose overlaps cannot be removed (the
descent stalls at a positive energy) is rejected and halved, until the increment is below
1e-5 (jammed: the result is the last overlap-free state, overlaps < 1e-6 d_min, within
1e-5 of the jamming packing fraction) or a requested packing fraction is reached.  The
cell shrinks either isotropically or only along y (uniaxial: the kinematics of the
uniaxial-strain loading, L_x fixed).  The disks are frictionless here, so the jammed
packing fraction is an upper bound on that of the paper's mu = 0.1 disks (frictional disks
jam looser); the compaction has no time and no forces, it only decides where the disks
touch when the FEM loading starts.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import triangle
from numba import njit

from ..errors import ScenarioError


@dataclass
class FemMesh:
    """A 2D assembly of meshed particles (reference configuration), SI units.

    points: (P,2) reference coordinates; triangles: (E,3) int64, counter-clockwise;
    element_particle: (E,) int64; node_particle: (P,) int64; boundary_nodes/boundary_ptr:
    the ordered counter-clockwise boundary of every particle (CSR); radius: (Np,) the
    disk radii; center: (Np,2) the disk centres; cell: (2,) periodic cell size or None.
    """

    points: np.ndarray
    triangles: np.ndarray
    element_particle: np.ndarray
    node_particle: np.ndarray
    boundary_nodes: np.ndarray
    boundary_ptr: np.ndarray
    radius: np.ndarray
    center: np.ndarray
    cell: np.ndarray | None = None
    box: np.ndarray | None = field(default=None)  # (xmin, ymin, xmax, ymax) for a box
    preparation: "Preparation | None" = None  # rigid-disk compaction of a random periodic packing

    @property
    def n_particles(self) -> int:
        return int(self.radius.size)

    @property
    def n_elements(self) -> int:
        return int(self.triangles.shape[0])

    @property
    def n_nodes(self) -> int:
        return int(self.points.shape[0])


def _triangulate_unit_disk(n_boundary: int, min_angle: float) -> tuple[np.ndarray, np.ndarray]:
    t = 2.0 * np.pi * np.arange(n_boundary) / n_boundary
    v = np.column_stack([np.cos(t), np.sin(t)])
    seg = np.column_stack([np.arange(n_boundary), (np.arange(n_boundary) + 1) % n_boundary])
    out = triangle.triangulate({"vertices": v, "segments": seg}, f"pq{min_angle:g}Y")
    return _triangle_mesh(out, v, "n_triangles")


_UNIT_CACHE: dict[tuple[int, float], tuple[int, np.ndarray, np.ndarray]] = {}


def unit_disk_mesh(n_triangles: int = 400, min_angle: float = 30.0) -> tuple[np.ndarray, np.ndarray]:
    """Mesh of the unit disk with about ``n_triangles`` triangles, graded from the boundary.

    Returns (points (P,2), triangles (E,3)); the first ``n_boundary`` points are the
    ordered boundary nodes (counter-clockwise, starting at angle 0).
    """
    if n_triangles < 12:
        raise ScenarioError(f"mesh.n_triangles: at least 12 triangles per particle (got {n_triangles})")
    key = (int(n_triangles), float(min_angle))
    if key in _UNIT_CACHE:
        _, p, t = _UNIT_CACHE[key]
        return p.copy(), t.copy()
    # Triangle with only a minimum-angle constraint gives about 3.7 n_b triangles for n_b
    # boundary segments; refine the guess on the actual counts.
    nb = max(8, int(round(n_triangles / 3.7)))
    best = None
    for _ in range(8):
        p, t = _triangulate_unit_disk(nb, min_angle)
        err = abs(t.shape[0] - n_triangles)
        if best is None or err < best[0]:
            best = (err, nb, p, t)
        if err <= 0.05 * n_triangles:
            break
        nb = max(8, int(round(nb * np.sqrt(n_triangles / t.shape[0]))))
    _, nb, p, t = best
    _UNIT_CACHE[key] = (nb, p, t)
    return p.copy(), t.copy()


def refined_unit_disk_mesh(n_boundary: int, spots: np.ndarray, fine_radius: float = 0.1, growth: float = 0.3,
                           min_angle: float = 30.0, n_pass: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Mesh of the unit disk refined near given boundary angles (contact spots).

    ``n_boundary`` equal boundary segments (length h0 = 2 pi / n_boundary, ordered first
    as in :func:`unit_disk_mesh`); inside, the target element side is h0 within
    ``fine_radius`` of the nearest spot (points on the unit circle at the angles
    ``spots`` [rad]) and grows as h0 + growth (d - fine_radius) beyond.  The plain
    :func:`unit_disk_mesh` grades from the whole boundary: its element size grows in
    proportion to the depth, so refining the boundary does not refine the bulk at the
    depth of a contact's stress field (a few contact half-widths).  Triangle's area
    refinement (switch ``r`` with per-triangle maximum areas) is applied ``n_pass`` times.
    """
    if n_boundary < 8:
        raise ScenarioError(f"mesh.n_boundary: at least 8 boundary segments (got {n_boundary})")
    if not (fine_radius >= 0 and growth > 0):
        raise ScenarioError(f"mesh: need fine_radius >= 0 and growth > 0 (got {fine_radius}, {growth})")
    h0 = 2.0 * np.pi / n_boundary
    t = 2.0 * np.pi * np.arange(n_boundary) / n_boundary
    v = np.column_stack([np.cos(t), np.sin(t)])
    seg = np.column_stack([np.arange(n_boundary), (np.arange(n_boundary) + 1) % n_boundary])
    sp = np.atleast_1d(np.asarray(spots, dtype=np.float64))
    sp = np.column_stack([np.cos(sp), np.sin(sp)])
    out = triangle.triangulate({"vertices": v, "segments": seg}, f"pq{min_angle:g}Y")
    for _ in range(n_pass):
        c = np.asarray(out["vertices"])[np.asarray(out["triangles"])].mean(axis=1)
        d = np.min(np.hypot(c[:, None, 0] - sp[None, :, 0], c[:, None, 1] - sp[None, :, 1]), axis=1)
        side = h0 + growth * np.maximum(d - fine_radius, 0.0)
        area = np.sqrt(3.0) / 4.0 * side ** 2
        if np.all(np.abs(_signed_areas(np.asarray(out["vertices"]), np.asarray(out["triangles"]))) <= area):
            break
        out = triangle.triangulate({"vertices": out["vertices"], "segments": out["segments"],
                                    "triangles": out["triangles"], "triangle_max_area": area},
                                   f"rpq{min_angle:g}Ya")
    return _triangle_mesh(out, v, "n_boundary")


def _triangle_mesh(out, boundary: np.ndarray, knob: str) -> tuple[np.ndarray, np.ndarray]:
    """Points and counter-clockwise triangles of a Triangle result whose first nodes must
    be the given boundary nodes, in order (``knob``: the setting to change if not)."""
    pts = np.asarray(out["vertices"], dtype=np.float64)
    tri = np.asarray(out["triangles"], dtype=np.int64)
    if not np.allclose(pts[:boundary.shape[0]], boundary):
        raise ScenarioError(f"mesh: Triangle reordered the boundary nodes; try another {knob}")
    flip = _signed_areas(pts, tri) < 0
    tri[flip] = tri[flip][:, [0, 2, 1]]
    return pts, tri


def _signed_areas(points: np.ndarray, tri: np.ndarray) -> np.ndarray:
    p0, p1, p2 = points[tri[:, 0]], points[tri[:, 1]], points[tri[:, 2]]
    return 0.5 * ((p1[:, 0] - p0[:, 0]) * (p2[:, 1] - p0[:, 1]) - (p2[:, 0] - p0[:, 0]) * (p1[:, 1] - p0[:, 1]))


def n_boundary_of_unit_mesh(points: np.ndarray) -> int:
    r = np.hypot(points[:, 0], points[:, 1])
    return int(np.argmax(np.abs(r - 1.0) > 1e-9)) if np.any(np.abs(r - 1.0) > 1e-9) else points.shape[0]


def assemble_disks(centers: np.ndarray, radii: np.ndarray, n_triangles: int = 400,
                   min_angle: float = 30.0, cell: np.ndarray | None = None,
                   box: np.ndarray | None = None,
                   unit_mesh: tuple[np.ndarray, np.ndarray] | None = None) -> FemMesh:
    """Mesh every disk (same unit mesh scaled by its radius) and join them into a FemMesh.

    ``unit_mesh`` (points, triangles) replaces :func:`unit_disk_mesh` (``n_triangles`` and
    ``min_angle`` are then unused), e.g. a :func:`refined_unit_disk_mesh`."""
    centers = np.asarray(centers, dtype=np.float64).reshape(-1, 2)
    radii = np.asarray(radii, dtype=np.float64).ravel()
    if centers.shape[0] != radii.size or radii.size == 0:
        raise ScenarioError("geometry: need one radius per disk centre and at least one disk")
    if np.any(radii <= 0):
        raise ScenarioError("geometry: disk radii must be > 0 m")
    up, ut = unit_disk_mesh(n_triangles, min_angle) if unit_mesh is None else unit_mesh
    nb = n_boundary_of_unit_mesh(up)
    n = radii.size
    npn, nel = up.shape[0], ut.shape[0]
    points = (up[None, :, :] * radii[:, None, None] + centers[:, None, :]).reshape(-1, 2)
    tris = (ut[None, :, :] + (np.arange(n) * npn)[:, None, None]).reshape(-1, 3).astype(np.int64)
    element_particle = np.repeat(np.arange(n, dtype=np.int64), nel)
    node_particle = np.repeat(np.arange(n, dtype=np.int64), npn)
    boundary_nodes = (np.arange(nb)[None, :] + (np.arange(n) * npn)[:, None]).ravel().astype(np.int64)
    boundary_ptr = (np.arange(n + 1) * nb).astype(np.int64)
    return FemMesh(points, tris, element_particle, node_particle, boundary_nodes, boundary_ptr,
                   radii.copy(), centers.copy(),
                   None if cell is None else np.asarray(cell, dtype=np.float64),
                   None if box is None else np.asarray(box, dtype=np.float64))


def mesh_quality(points: np.ndarray, triangles: np.ndarray) -> dict[str, float]:
    """Quality report: element count, angles [deg], aspect ratio (longest edge over the
    altitude on it, 2/sqrt(3) = 1.155 for an equilateral triangle), area range [m^2]."""
    p = points[triangles]
    e = np.stack([p[:, 1] - p[:, 0], p[:, 2] - p[:, 1], p[:, 0] - p[:, 2]], axis=1)
    le = np.linalg.norm(e, axis=2)
    area = np.abs(_signed_areas(points, triangles))
    ang = []
    for i in range(3):
        a, b = -e[:, (i + 2) % 3], e[:, i]
        c = np.sum(a * b, axis=1) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))
        ang.append(np.degrees(np.arccos(np.clip(c, -1, 1))))
    ang = np.stack(ang, axis=1)
    lmax = le.max(axis=1)
    aspect = lmax / (2.0 * area / lmax)
    return {"n_elements": float(triangles.shape[0]), "n_nodes": float(points.shape[0]),
            "min_angle_deg": float(ang.min()), "max_angle_deg": float(ang.max()),
            "mean_aspect_ratio": float(aspect.mean()), "max_aspect_ratio": float(aspect.max()),
            "min_area": float(area.min()), "max_area": float(area.max())}


# ---------------------------------------------------------------- random packings


@njit(cache=True)
def _descend(pos, rad, width, height, periodic, n_iter, tol, stall_every):
    """Gradient descent on E = 1/2 sum (overlap)^2 over pairs (and walls for a box):
    each overlapping pair is pushed apart by 0.9 x half its overlap per iteration.

    Stops when every overlap is below ``tol`` [m] (status 1), when the energy fell by
    less than 1e-3 of itself over ``stall_every`` iterations (status 0: a jammed,
    over-compressed configuration whose energy minimum is > 0; ``stall_every`` 0 never
    stalls) or when the iteration budget is spent (status 0).  Returns (largest overlap
    left [m], status)."""
    n = pos.shape[0]
    disp = np.zeros_like(pos)
    rmin = rad.min()
    worst = 0.0
    e_ref = -1.0
    for it in range(n_iter):
        disp[:] = 0.0
        worst = 0.0
        energy = 0.0
        for i in range(n):
            for j in range(i + 1, n):
                dx = pos[j, 0] - pos[i, 0]
                dy = pos[j, 1] - pos[i, 1]
                if periodic:
                    dx -= width * np.round(dx / width)
                    dy -= height * np.round(dy / height)
                d = np.sqrt(dx * dx + dy * dy)
                ov = rad[i] + rad[j] - d
                if ov > 0.0:
                    energy += 0.5 * ov * ov
                    if ov > worst:
                        worst = ov
                    if d < 1e-12 * rmin:
                        dx, dy, d = 1.0, 0.0, 1.0
                    ux, uy = dx / d, dy / d
                    disp[i, 0] -= 0.5 * ov * ux
                    disp[i, 1] -= 0.5 * ov * uy
                    disp[j, 0] += 0.5 * ov * ux
                    disp[j, 1] += 0.5 * ov * uy
            if not periodic:
                for k in range(2):
                    lim = width if k == 0 else height
                    lo = rad[i] - pos[i, k]
                    hi = pos[i, k] + rad[i] - lim
                    if lo > 0.0:
                        disp[i, k] += lo
                        worst = max(worst, lo)
                    if hi > 0.0:
                        disp[i, k] -= hi
                        worst = max(worst, hi)
        if worst < tol:
            return worst, 1
        if stall_every > 0 and it % stall_every == 0:
            if e_ref > 0.0 and energy > (1.0 - 1e-3) * e_ref:
                return worst, 0
            e_ref = energy
        for i in range(n):
            pos[i, 0] += 0.9 * disp[i, 0]
            pos[i, 1] += 0.9 * disp[i, 1]
            if periodic:
                pos[i, 0] %= width
                pos[i, 1] %= height
    return worst, 0


@njit(cache=True)
def _relax_overlaps(pos, rad, width, height, periodic, n_iter, tol):
    """:func:`_descend` to overlaps below ``tol`` x the smallest radius; returns the
    largest overlap left, relative to the smallest radius."""
    rmin = rad.min()
    return _descend(pos, rad, width, height, periodic, n_iter, tol * rmin, 0)[0] / rmin


def sample_diameters(n: int, d_min: float, d_max: float, distribution: str,
                     rng: np.random.Generator) -> np.ndarray:
    """Diameters uniform by number (pdf const) or by volume fraction (pdf ~ 1/D^2) on
    [d_min, d_max], or ``normal``: mean (d_min + d_max)/2 and standard deviation
    (d_max - d_min)/2, i.e. d_min, d_max = mean -/+ one standard deviation (the
    viscoelastic study's "1.00 +/- 0.07 mm following a normal distribution"), truncated at
    three standard deviations (redrawn)."""
    if not (0 < d_min <= d_max):
        raise ScenarioError(f"geometry: need 0 < d_min <= d_max (got {d_min}, {d_max})")
    if distribution == "normal":
        mean, sd = 0.5 * (d_min + d_max), 0.5 * (d_max - d_min)
        if mean - 3.0 * sd <= 0.0:
            raise ScenarioError(f"geometry: a normal distribution needs d_min > d_max/2 so that mean - 3 sd > 0 "
                                f"(got d_min {d_min}, d_max {d_max})")
        d = rng.normal(mean, sd, n)
        bad = np.abs(d - mean) > 3.0 * sd
        while bad.any():
            d[bad] = rng.normal(mean, sd, int(bad.sum()))
            bad = np.abs(d - mean) > 3.0 * sd
        return d
    u = rng.random(n)
    if distribution == "number":
        return d_min + u * (d_max - d_min)
    if distribution == "volume":
        return 1.0 / (1.0 / d_min - u * (1.0 / d_min - 1.0 / d_max))
    raise ScenarioError(f"geometry.distribution: 'number', 'volume' or 'normal' (got {distribution!r})")


def _random_positions(diam, width, height, periodic, rng, gap):
    rad = 0.5 * diam * (1.0 + gap)
    pos = np.column_stack([rng.random(diam.size) * width, rng.random(diam.size) * height])
    if not periodic:
        pos[:, 0] = np.clip(pos[:, 0], rad, width - rad)
        pos[:, 1] = np.clip(pos[:, 1], rad, height - rad)
    # grow the disks from half the target packing fraction to full size, removing the
    # overlaps after every growth increment (Lubachevsky-Stillinger-like compression)
    phi = np.sum(np.pi * rad ** 2) / (width * height)
    s0 = min(1.0, np.sqrt(0.5 / phi))
    left = 0.0
    for s in np.linspace(s0, 1.0, 60):
        left = _relax_overlaps(pos, rad * s, width, height, periodic, 2000, 1e-9)
    left = _relax_overlaps(pos, rad, width, height, periodic, 200000, 1e-9)
    if left > 1e-6:
        raise ScenarioError(
            f"geometry.packing_fraction: could not place the disks without overlap (largest overlap "
            f"left {left:.2e} of the smallest radius); use a lower packing fraction (a few hundred disks reach 0.80, a few tens about 0.75)")
    return pos


def random_box_packing(n_particles: int, d_min: float, d_max: float, packing_fraction: float,
                       width: float, distribution: str = "volume", seed: int = 0,
                       n_triangles: int = 400, gap: float = 1e-3) -> FemMesh:
    """Polydisperse disks at random non-overlapping positions in a box [0,W] x [0,H].

    The box height H follows from the packing fraction: H = sum(pi D^2/4) / (phi W)
    (area of the polygonal meshes, slightly below the disk area, is what the engine
    reports as packing fraction).  ``gap`` is a relative clearance kept between disks.
    """
    if not (0.0 < packing_fraction < 0.85):
        raise ScenarioError(f"geometry.packing_fraction: 0 < phi < 0.85 (got {packing_fraction})")
    rng = np.random.default_rng(seed)
    diam = sample_diameters(n_particles, d_min, d_max, distribution, rng)
    height = float(np.sum(np.pi * diam ** 2 / 4) / (packing_fraction * width))
    if diam.max() > min(width, height):
        raise ScenarioError(f"geometry: the box ({width} x {height:.4g} m) is smaller than the largest disk "
                            f"({diam.max():.4g} m; d_max = {d_max} m)")
    pos = _random_positions(diam, width, height, False, rng, gap)
    return assemble_disks(pos, 0.5 * diam, n_triangles, box=np.array([0.0, 0.0, width, height]))


def random_periodic_packing(n_particles: int, d_min: float, d_max: float, packing_fraction: float,
                            distribution: str = "number", seed: int = 0, n_triangles: int = 400,
                            gap: float = 1e-3, preparation: str = "none",
                            preparation_packing_fraction: float = 1.0) -> FemMesh:
    """A few polydisperse disks at random positions in a square periodic cell.

    ``preparation``: ``"none"`` (the loose packing at ``packing_fraction``, no contacts),
    or a rigid-disk compaction of that loose packing (:func:`compact_periodic`) until it
    jams or reaches ``preparation_packing_fraction``: ``"isotropic"`` (square cell kept)
    or ``"uniaxial"`` (only L_y shrinks, the kinematics of the later loading).  The
    outcome (packing fraction, contacts, rattlers) is ``mesh.preparation``."""
    if not (0.0 < packing_fraction < 0.85):
        raise ScenarioError(f"geometry.packing_fraction: 0 < phi < 0.85 (got {packing_fraction})")
    if preparation not in ("none", "isotropic", "uniaxial"):
        raise ScenarioError(f"geometry.preparation: 'none', 'isotropic' or 'uniaxial' (got {preparation!r})")
    if preparation != "none" and not (packing_fraction < preparation_packing_fraction <= 1.0):
        raise ScenarioError(f"geometry.preparation_packing_fraction: must lie in (packing_fraction = {packing_fraction}, 1] "
                            f"(got {preparation_packing_fraction})")
    rng = np.random.default_rng(seed)
    diam = sample_diameters(n_particles, d_min, d_max, distribution, rng)
    side = float(np.sqrt(np.sum(np.pi * diam ** 2 / 4) / packing_fraction))
    pos = _random_positions(diam, side, side, True, rng, gap)
    cell = np.array([side, side])
    prep = None
    if preparation != "none":
        pos, prep = compact_periodic(pos, diam, cell, preparation, preparation_packing_fraction)
        cell = prep.cell.copy()
    mesh = assemble_disks(pos, 0.5 * diam, n_triangles, cell=cell)
    mesh.preparation = prep
    return mesh


# ---------------------------------------------------------------- jammed periodic preparation


@njit(cache=True, inline="always")
def _branch(pos, i, j, lx, ly):
    """Minimum-image branch from disk i to disk j in an lx x ly periodic cell."""
    dx = pos[j, 0] - pos[i, 0]
    dy = pos[j, 1] - pos[i, 1]
    return dx - lx * np.round(dx / lx), dy - ly * np.round(dy / ly)


@njit(cache=True)
def _max_overlap_energy(pos, rad, lx, ly):
    """Largest pair overlap [m] and the harmonic overlap energy 1/2 sum ov^2 [m^2] (periodic)."""
    n = pos.shape[0]
    worst = 0.0
    energy = 0.0
    for i in range(n):
        for j in range(i + 1, n):
            dx, dy = _branch(pos, i, j, lx, ly)
            ov = rad[i] + rad[j] - np.sqrt(dx * dx + dy * dy)
            if ov > 0.0:
                energy += 0.5 * ov * ov
                if ov > worst:
                    worst = ov
    return worst, energy


@njit(cache=True)
def _relax_periodic(pos, rad, lx, ly, tol, n_iter, stall_every):
    """Remove the pair overlaps of rigid disks in an lx x ly periodic cell
    (:func:`_descend`).  Returns 1 when every overlap is below ``tol`` [m], 0 when the
    descent stalls (jammed) or the iteration budget is spent."""
    return _descend(pos, rad, lx, ly, True, n_iter, tol, stall_every)[1]


@njit(cache=True)
def _compact_periodic(pos, rad, lx, ly, uniaxial, phi_stop, dphi, phi_tol, tol, n_iter, stall_every):
    """Rigid-disk compaction of a periodic cell (a Lubachevsky-Stillinger / O'Hern-type
    protocol): shrink the cell by a relative packing-fraction increment ``dphi`` (both
    sides by the same factor, or only L_y when ``uniaxial``), map the centres affinely,
    remove the overlaps (:func:`_relax_periodic`); when they cannot be removed the
    increment is rejected (state restored) and halved, until it is below ``phi_tol``
    (jammed) or the packing fraction reaches ``phi_stop``.

    ``pos`` is updated in place.  Returns (lx, ly, status): status 1 = phi_stop reached
    without jamming, 0 = jammed (the next increment of phi_tol x phi could not be
    relaxed), -1 = the start itself could not be relaxed."""
    area = 0.0
    for i in range(rad.size):
        area += np.pi * rad[i] * rad[i]
    if _relax_periodic(pos, rad, lx, ly, tol, n_iter, stall_every) == 0:
        return lx, ly, -1
    saved = pos.copy()
    step = dphi
    while True:
        phi = area / (lx * ly)
        if phi >= phi_stop * (1.0 - 1e-12):
            return lx, ly, 1
        phi_new = min(phi * (1.0 + step), phi_stop)
        if uniaxial:
            sx, sy = 1.0, phi / phi_new
        else:
            sx = np.sqrt(phi / phi_new)
            sy = sx
        saved[:, :] = pos
        for i in range(pos.shape[0]):
            pos[i, 0] *= sx
            pos[i, 1] *= sy
        if _relax_periodic(pos, rad, lx * sx, ly * sy, tol, n_iter, stall_every) == 1:
            lx *= sx
            ly *= sy
        else:
            pos[:, :] = saved
            step *= 0.5
            if step < phi_tol:
                return lx, ly, 0


@njit(cache=True)
def _pair_gaps(pos, rad, lx, ly, cutoff):
    """Pairs (i, j) whose surface gap d - r_i - r_j is below ``cutoff`` [m], and the gaps."""
    n = pos.shape[0]
    cnt = 0
    for i in range(n):
        for j in range(i + 1, n):
            dx, dy = _branch(pos, i, j, lx, ly)
            if np.sqrt(dx * dx + dy * dy) - rad[i] - rad[j] < cutoff:
                cnt += 1
    pairs = np.empty((cnt, 2), dtype=np.int64)
    gaps = np.empty(cnt)
    k = 0
    for i in range(n):
        for j in range(i + 1, n):
            dx, dy = _branch(pos, i, j, lx, ly)
            g = np.sqrt(dx * dx + dy * dy) - rad[i] - rad[j]
            if g < cutoff:
                pairs[k, 0] = i
                pairs[k, 1] = j
                gaps[k] = g
                k += 1
    return pairs, gaps


@dataclass
class Preparation:
    """Outcome of :func:`compact_periodic`: the cell, the packing fraction of the disks
    (circles, not the inscribed polygons), whether it jammed, the contact pairs (surface
    gap below ``contact_tol`` x d_min) and the rattlers (disks with fewer than 3 contacts,
    which cannot be held by a frictionless network in 2D)."""

    cell: np.ndarray
    packing_fraction: float
    jammed: bool
    pairs: np.ndarray
    gaps: np.ndarray
    max_overlap: float  # largest overlap left, fraction of d_min
    rattlers: np.ndarray
    n_particles: int

    @property
    def mean_coordination(self) -> float:
        """Mean number of contacts of the non-rattler disks (isostatic frictionless: 4)."""
        n = self.n_particles - self.rattlers.size
        if n <= 0:
            return 0.0
        keep = ~np.isin(self.pairs, self.rattlers).any(axis=1)
        return 2.0 * float(keep.sum()) / n


def compact_periodic(pos: np.ndarray, diam: np.ndarray, cell: np.ndarray, mode: str, phi_stop: float = 1.0,
                     overlap_tol: float = 1e-6, phi_tol: float = 1e-5, contact_tol: float = 1e-4,
                     dphi: float = 0.01) -> tuple[np.ndarray, Preparation]:
    """Rigid-disk compaction of a periodic packing (see :func:`_compact_periodic`).

    ``mode``: ``"isotropic"`` (both cell sides shrink) or ``"uniaxial"`` (only L_y, the
    kinematics of the later uniaxial-strain loading); stops when jammed or at packing
    fraction ``phi_stop``.  Tolerances are relative: overlaps left below ``overlap_tol`` x
    d_min, jamming packing fraction to ``phi_tol`` (relative), contacts = surface gaps
    below ``contact_tol`` x d_min.  Returns the new centres and a :class:`Preparation`."""
    if mode not in ("isotropic", "uniaxial"):
        raise ScenarioError(f"geometry.preparation: 'none', 'isotropic' or 'uniaxial' (got {mode!r})")
    rad = 0.5 * np.asarray(diam, dtype=np.float64)
    p = np.array(pos, dtype=np.float64, copy=True)
    dmin = 2.0 * rad.min()
    lx, ly, status = _compact_periodic(p, rad, float(cell[0]), float(cell[1]), mode == "uniaxial", float(phi_stop),
                                       float(dphi), float(phi_tol), overlap_tol * dmin, 200000, 2000)
    if status < 0:
        raise ScenarioError("geometry.packing_fraction: the initial random packing could not be made overlap-free; "
                            "use a lower packing fraction")
    pairs, gaps = _pair_gaps(p, rad, lx, ly, contact_tol * dmin)
    z = np.bincount(pairs.ravel(), minlength=rad.size)
    rattlers = np.flatnonzero(z < 3)
    worst, _ = _max_overlap_energy(p, rad, lx, ly)
    prep = Preparation(np.array([lx, ly]), float(np.sum(np.pi * rad ** 2) / (lx * ly)), status == 0, pairs, gaps,
                       float(worst / dmin), rattlers, rad.size)
    return p, prep


def square_lattice_cell(diameter: float = 1e-3, n_triangles: int = 2000) -> FemMesh:
    """One disk in a d x d periodic cell: the square lattice, porosity 1 - pi/4."""
    return assemble_disks(np.array([[0.5 * diameter, 0.5 * diameter]]), np.array([0.5 * diameter]),
                          n_triangles, cell=np.array([diameter, diameter]))


def hexagonal_lattice_cell(diameter: float = 1e-3, n_triangles: int = 1000) -> FemMesh:
    """Two disks in a d x sqrt(3) d periodic cell: the hexagonal lattice, porosity
    1 - pi/(2 sqrt 3)."""
    h = np.sqrt(3.0) * diameter
    c = np.array([[0.25 * diameter, 0.25 * h], [0.75 * diameter, 0.75 * h]])
    return assemble_disks(c, np.full(2, 0.5 * diameter), n_triangles, cell=np.array([diameter, h]))
