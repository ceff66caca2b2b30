"""Seeded specimen preparation for lab tests (coke study section 3; Potyondy & Cundall 2004).

Containers (:class:`Container`): an axis-aligned ``box`` closed by six frictionless
planes, a ``cylinder`` (lateral wall along z plus two platens), or a ``periodic`` cell.

Methods, all driven by ``numpy.random.default_rng(seed)`` only:

``cloud``
    the coke study's "randomly inserting grains within a cubic domain with the
    possibility of overlap until a target void ratio": centres uniform in the container
    (overlaps allowed), the container sized so that ``1 - V_s / V = porosity``; then a
    *geometric relaxation* (:func:`relax_overlaps`): every overlapping pair is pushed
    apart along its normal by half its overlap, repeated until the largest overlap is
    below ``overlap_tol`` of the smaller radius (Jodrey-Tory style, no dynamics, so no
    energy is injected); the DEM consolidation then starts from rest.
``expansion``
    Potyondy & Cundall's radius expansion: non-overlapping random placement at radii
    reduced by ``(phi_0 / phi_target)^(1/3)`` (``phi`` the solid fraction), then the radii
    are multiplied each step over ``grow_steps`` steps (geometric schedule) to reach the
    target porosity inside the fixed container, with DEM cycling (with the material's
    friction: the core offers no public way to change friction mid-run, so Potyondy &
    Cundall's frictionless growth is not reproduced), then cycled to equilibrium;
    the residual (locked-in) isotropic stress is reported, not servo-adjusted.
``deposition``
    gravity deposition: non-overlapping random placement in a tall box, then cycling
    under gravity until the kinetic energy falls below a threshold; the top wall is then
    brought to the top of the bed.

Size distributions (:func:`size_distribution`): ``mono``; ``uniform_number`` (radii
uniform in [r_min, r_max]); ``uniform_volume`` (each size class carries the same solid
volume: number density ``f(r) ~ r^-3``, drawn by the inverse CDF
``r = (r_min^-2 - u (r_min^-2 - r_max^-2))^-1/2``); ``list`` of ``(diameter, fraction)``
pairs, fractions by solid volume (mass, as a sieve curve), particle counts per class by
largest remainder of ``n f_k / d_k^3 / sum(f/d^3)``.

Packings are written and read as ``x y z r`` text (:mod:`grainpress.io.text`), the format
YADE's ``ymport.text``/``export.text`` and PFC use.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import njit
from scipy.spatial import cKDTree

from ..errors import ScenarioError
from ..io.text import read_xyzr, write_xyzr
from .packing import place_random
from .simulation import Simulation
from .state import Material, Particles
from .walls import CylinderWall, PeriodicCell, PlaneWall, open_box



# ---------------------------------------------------------------- size distributions
def size_distribution(rng: np.random.Generator, n: int, kind: str, radius: float = 1e-3, radius_min: float | None = None,
                      radius_max: float | None = None, classes: list[tuple[float, float]] | None = None) -> np.ndarray:
    """``n`` radii [m] from the distribution ``kind`` (see the module docstring)."""
    if n < 1:
        raise ScenarioError(f"specimen.count: must be >= 1 (got {n})")
    if kind == "mono":
        return np.full(n, float(radius))
    if kind in ("uniform_number", "uniform_volume"):
        if radius_min is None or radius_max is None or not 0 < radius_min <= radius_max:
            raise ScenarioError(f"specimen.radius_min/radius_max: need 0 < radius_min <= radius_max [m] for {kind} (got {radius_min}, {radius_max})")
        u = rng.random(n)
        if kind == "uniform_number":
            return radius_min + u * (radius_max - radius_min)
        a, b = radius_min**-2, radius_max**-2
        return (a - u * (a - b)) ** -0.5
    if kind == "list":
        if not classes:
            raise ScenarioError("specimen.classes: give a list of [diameter_m, volume_fraction] pairs for distribution 'list'")
        d = np.array([c[0] for c in classes], float)
        f = np.array([c[1] for c in classes], float)
        if np.any(d <= 0) or np.any(f < 0) or f.sum() <= 0:
            raise ScenarioError("specimen.classes: diameters must be > 0 m and fractions >= 0 with a positive sum")
        w = (f / f.sum()) / d**3
        share = n * w / w.sum()
        counts = np.floor(share).astype(np.int64)
        rest = n - counts.sum()
        counts[np.argsort(-(share - counts), kind="stable")[:rest]] += 1
        r = np.repeat(d / 2.0, counts)
        return r[rng.permutation(n)]
    raise ScenarioError(f"specimen.distribution: must be mono, uniform_number, uniform_volume or list (got {kind!r})")


# ---------------------------------------------------------------- container
@dataclass
class Container:
    """``box``: ``[lo, hi]``; ``cylinder``: axis z through ``(cx, cy)``, radius ``R``,
    ``z in [lo_z, hi_z]`` (``lo``/``hi`` are its bounding box); ``periodic``: the cell ``[lo, hi)``."""

    kind: str
    lo: np.ndarray
    hi: np.ndarray

    @property
    def size(self) -> np.ndarray:
        return self.hi - self.lo

    @property
    def radius(self) -> float:
        return 0.5 * float(self.size[0])

    @property
    def volume(self) -> float:
        if self.kind == "cylinder":
            return math.pi * self.radius**2 * float(self.size[2])
        return float(np.prod(self.size))

    @classmethod
    def for_porosity(cls, kind: str, solid_volume: float, porosity: float, aspect: float = 1.0) -> "Container":
        """A container (cube or cylinder of height ``aspect`` x diameter, or cube-ish box
        with z ``aspect`` times x) of volume ``V_s / (1 - porosity)``, lower corner at 0."""
        if not 0.0 < porosity < 1.0:
            raise ScenarioError(f"specimen.porosity: must be in (0, 1) (got {porosity})")
        v = solid_volume / (1.0 - porosity)
        if kind == "cylinder":
            dia = (4.0 * v / (math.pi * aspect)) ** (1 / 3)
            size = np.array([dia, dia, aspect * dia])
        else:
            a = (v / aspect) ** (1 / 3)
            size = np.array([a, a, aspect * a])
        return cls(kind, np.zeros(3), size)


# ---------------------------------------------------------------- geometric relaxation
@njit(cache=True)
def _push_apart(pos, rad, pairs, length, periodic, lo, hi, cyl, cx, cy, cr, factor):
    """One Jacobi sweep: each overlapping pair moves apart by ``factor`` x its overlap
    (half to each sphere), then spheres are put back inside the container.  Returns the
    largest overlap relative to the smaller radius before the sweep."""
    n = pos.shape[0]
    disp = np.zeros((n, 3))
    worst = 0.0
    for k in range(pairs.shape[0]):
        a = pairs[k, 0]
        b = pairs[k, 1]
        d = np.empty(3)
        dd = 0.0
        for x in range(3):
            u = pos[b, x] - pos[a, x]
            if periodic[x]:
                u -= length[x] * np.rint(u / length[x])
            d[x] = u
            dd += u * u
        s = rad[a] + rad[b]
        if dd >= s * s:
            continue
        dist = np.sqrt(dd)
        ov = s - dist
        rel = ov / min(rad[a], rad[b])
        if rel > worst:
            worst = rel
        if dist > 1e-12 * s:
            for x in range(3):
                nx = d[x] / dist
                disp[a, x] -= 0.5 * factor * ov * nx
                disp[b, x] += 0.5 * factor * ov * nx
        else:  # coincident centres: separate along a pair-dependent axis
            ax = (a + b) % 3
            disp[a, ax] -= 0.5 * factor * s
            disp[b, ax] += 0.5 * factor * s
    for i in range(n):
        r = rad[i]
        for x in range(3):
            v = pos[i, x] + disp[i, x]
            if periodic[x]:
                v = lo[x] + (v - lo[x]) - length[x] * np.floor((v - lo[x]) / length[x])
            elif not (cyl and x < 2):
                v = min(max(v, lo[x] + r), hi[x] - r)
            pos[i, x] = v
        if cyl:
            dx = pos[i, 0] - cx
            dy = pos[i, 1] - cy
            rr = np.sqrt(dx * dx + dy * dy)
            lim = cr - r
            if rr > lim:
                pos[i, 0] = cx + dx * lim / rr
                pos[i, 1] = cy + dy * lim / rr
    return worst


def relax_overlaps(pos: np.ndarray, radius: np.ndarray, container: Container, overlap_tol: float = 0.01,
                   max_sweeps: int = 5000, factor: float = 1.0) -> tuple[np.ndarray, float, int]:
    """Remove overlaps geometrically (see the module docstring); returns
    ``(positions, largest relative overlap, sweeps)``.  Deterministic."""
    pos = np.ascontiguousarray(pos, float).copy()
    radius = np.ascontiguousarray(radius, float)
    lo, hi = container.lo.astype(float), container.hi.astype(float)
    length = hi - lo
    per = np.array([container.kind == "periodic"] * 3)
    big = length * 10.0 + 1.0
    box = np.where(per, length, big)
    cyl = container.kind == "cylinder"
    cx, cy = 0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])
    worst = np.inf
    sweeps = 0
    while sweeps < max_sweeps:
        shifted = pos - lo
        if per.any():
            shifted = np.where(per, np.mod(shifted, box), shifted)
        tree = cKDTree(shifted, boxsize=box)
        pairs = tree.query_pairs(2.0 * float(radius.max()), output_type="ndarray").astype(np.int64)
        pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))] if pairs.shape[0] else pairs.reshape(0, 2)
        worst = _push_apart(pos, radius, pairs, length, per, lo, hi, cyl, cx, cy, container.radius, factor)
        sweeps += 1
        if worst <= overlap_tol:
            break
    return pos, float(worst), sweeps


# ---------------------------------------------------------------- simulation factory
@dataclass
class MaterialParams:
    """Linear Cundall-Strack material of a lab specimen (coke study, Table 1 defaults)."""

    density: float = 1377.0
    young: float = 681e6
    stiffness_ratio: float = 0.385
    friction_angle: float = 0.31
    local_damping: float = 0.4
    beta_n: float = 0.0
    density_scaling: float = 1.0

    def material(self, friction: float | None = None) -> Material:
        mu = math.tan(self.friction_angle) if friction is None else friction
        return Material(young=self.young, stiffness_ratio=self.stiffness_ratio, friction=mu, beta_n=self.beta_n)


def make_walls(container: Container) -> list:
    """Frictionless rigid walls of a box (six planes) or cylinder (lateral + platens)."""
    if container.kind == "box":
        return open_box(container.lo, container.hi, friction=0.0)
    if container.kind == "cylinder":
        lo, hi = container.lo, container.hi
        c = 0.5 * (lo + hi)
        return [PlaneWall(point=(c[0], c[1], lo[2]), normal=(0, 0, 1), name="z-", friction=0.0),
                PlaneWall(point=(c[0], c[1], hi[2]), normal=(0, 0, -1), name="z+", friction=0.0),
                CylinderWall(point=(c[0], c[1], lo[2]), axis=(0, 0, 1), radius=container.radius, name="lateral", friction=0.0)]
    return []


def make_simulation(pos, radius, container: Container, mat: MaterialParams, dt_safety: float = 0.3,
                    gravity=(0.0, 0.0, 0.0), friction: float | None = None, dt: float | None = None) -> Simulation:
    """A :class:`Simulation` of the spheres in the container; mass from
    ``density * density_scaling`` (density scaling is explicit: it multiplies every mass
    and moment of inertia, lengthening the critical time step by ``sqrt(scaling)``)."""
    p = Particles.create(pos, radius, density=mat.density * mat.density_scaling)
    cell = None
    if container.kind == "periodic":
        cell = PeriodicCell(size=container.size, origin=container.lo, periodic=(True, True, True))
    return Simulation(p, [mat.material(friction)], law="linear", walls=make_walls(container), cell=cell,
                      gravity=gravity, local_damping=mat.local_damping, dt=dt, dt_safety=dt_safety)


# ---------------------------------------------------------------- equilibrium measures
@njit(cache=True)
def _force_sums(force, flags, cforce):
    fsum = 0.0
    nfree = 0
    for i in range(force.shape[0]):
        if flags[i] == 0:
            fsum += np.sqrt(force[i, 0] ** 2 + force[i, 1] ** 2 + force[i, 2] ** 2)
            nfree += 1
    csum = 0.0
    for k in range(cforce.shape[0]):
        csum += np.sqrt(cforce[k, 0] ** 2 + cforce[k, 1] ** 2 + cforce[k, 2] ** 2)
    return fsum, nfree, csum


def unbalanced_force(sim: Simulation) -> float:
    """YADE's unbalanced force ratio: mean resultant force on the free particles over the
    mean contact force (``inf`` without contacts).  ``particles.force`` holds contact and
    wall resultants (gravity excluded), so this is the static imbalance under walls.  The
    contact forces come from ``sim.contacts()`` (a force evaluation on a copy: call it at
    test intervals, not every step)."""
    p = sim.particles
    if sim.n_contacts == 0:
        return math.inf
    cf = sim.contacts()["force"]
    fsum, nfree, csum = _force_sums(p.force, p.flags, np.ascontiguousarray(cf))
    if cf.shape[0] == 0 or csum == 0.0 or nfree == 0:
        return math.inf
    return (fsum / nfree) / (csum / cf.shape[0])


def container_now(sim: Simulation, container: Container) -> Container:
    """The container at the walls' (or cell's) current positions."""
    if container.kind == "periodic":
        return Container("periodic", sim.cell.origin.copy(), sim.cell.origin + sim.cell.size)
    lo, hi = container.lo.copy(), container.hi.copy()
    for w in sim.walls:
        if w.kind == "plane":
            k = int(np.argmax(np.abs(w.normal)))
            if w.normal[k] > 0:
                lo[k] = w.point[k]
            else:
                hi[k] = w.point[k]
        else:
            c = 0.5 * (lo[:2] + hi[:2])
            lo[:2] = c - w.radius
            hi[:2] = c + w.radius
    return Container(container.kind, lo, hi)


def wall_normal_stresses(sim: Simulation, container: Container) -> np.ndarray:
    """Principal stresses (3,) [Pa], compression positive, of a box (mean of opposite
    walls, ``-F.n / A``), cylinder (platens axially; lateral from the particles' wall
    forces is not separated by the core, NaN), or the Love-Weber stress of the cell."""
    if container.kind == "periodic":
        return np.diag(sim.stress()).copy()
    c = container_now(sim, container)
    size = c.size
    out = np.zeros(3)
    cnt = np.zeros(3)
    for w in sim.walls:
        if w.kind != "plane":
            continue
        k = int(np.argmax(np.abs(w.normal)))
        area = math.pi * c.radius**2 if c.kind == "cylinder" else float(np.prod(np.delete(size, k)))
        out[k] += -float(w.force @ w.normal) / area
        cnt[k] += 1
    with np.errstate(invalid="ignore"):
        return np.where(cnt > 0, out / np.maximum(cnt, 1), np.nan)


@dataclass
class Specimen:
    """A prepared specimen: its simulation, container and the preparation report."""

    sim: Simulation
    container: Container
    material: MaterialParams
    report: dict[str, Any] = field(default_factory=dict)

    def porosity(self) -> float:
        c = container_now(self.sim, self.container)
        vs = float((4.0 / 3.0 * np.pi * self.sim.particles.radius**3).sum())
        return 1.0 - vs / c.volume


def _report(spec: Specimen, method: str, **extra) -> dict[str, Any]:
    sim = spec.sim
    s = wall_normal_stresses(sim, spec.container) if sim.n_contacts else np.zeros(3)
    rep = {"method": method, "n_particles": int(sim.particles.n), "porosity": spec.porosity(),
           "coordination_number": sim.coordination(), "residual_stress_pa": float(np.nanmean(s)) if np.any(np.isfinite(s)) else 0.0,
           "dt": float(sim.dt), "density_scaling": float(spec.material.density_scaling)}
    rep.update(extra)
    return rep


def _settle(sim: Simulation, tol_unbalanced: float, max_steps: int, check_every: int = 200) -> int:
    steps = 0
    while steps < max_steps:
        sim.run(check_every)
        steps += check_every
        if sim.n_contacts == 0 and sim.energy()["kinetic"] < 1e-14:
            break
        if unbalanced_force(sim) < tol_unbalanced:
            break
    return steps


# ---------------------------------------------------------------- methods
def prepare_cloud(rng, radius: np.ndarray, container_kind: str, porosity: float, mat: MaterialParams,
                  aspect: float = 1.0, overlap_tol: float = 0.01, dt_safety: float = 0.3) -> Specimen:
    """Random cloud with overlaps at ``porosity`` (container sized for it), then geometric
    relaxation; the particles start at rest (see the module docstring)."""
    vs = float((4.0 / 3.0 * np.pi * radius**3).sum())
    c = Container.for_porosity(container_kind, vs, porosity, aspect)
    u = rng.random((radius.shape[0], 3))
    if c.kind == "cylinder":
        rho = np.sqrt(u[:, 0]) * (c.radius - radius)
        th = 2 * np.pi * u[:, 1]
        pos = np.column_stack([c.radius + rho * np.cos(th), c.radius + rho * np.sin(th),
                               radius + u[:, 2] * (c.size[2] - 2 * radius)])
    elif c.kind == "periodic":
        pos = c.lo + u * c.size
    else:
        pos = c.lo + radius[:, None] + u * (c.size - 2 * radius[:, None])
    pos, worst, sweeps = relax_overlaps(pos, radius, c, overlap_tol)
    if worst > overlap_tol:
        raise ScenarioError(f"specimen.porosity: the cloud at porosity {porosity} could not be relaxed below an overlap of "
                            f"{overlap_tol} radii (reached {worst:.3g}); use a porosity above about 0.45")
    spec = Specimen(make_simulation(pos, radius, c, mat, dt_safety), c, mat)
    spec.report = _report(spec, "cloud", relaxation_sweeps=sweeps, relaxation_max_overlap=worst)
    return spec


def _set_radii(sim: Simulation, radius: np.ndarray, density: float) -> None:
    p = sim.particles
    p.radius[:] = radius
    p.mass[:] = density * 4.0 / 3.0 * np.pi * radius**3
    p.inertia[:] = 0.4 * p.mass * radius**2
    sim.update_stiffness()


class RadiusGrowth:
    """Operation (insert before ``search``): multiplies every radius by ``factor`` each
    step for ``steps`` steps, rebuilding the Verlet list when the growth since the last
    rebuild reaches a quarter of the skin (the core's displacement criterion cannot see
    growing radii)."""

    name = "radius_growth"

    def __init__(self, factor: float, steps: int, density: float):
        self.factor, self.steps, self.density = float(factor), int(steps), float(density)
        self.done = 0
        self._grown = 0.0

    def __call__(self, sim):
        if self.done >= self.steps:
            return
        r = sim.particles.radius * self.factor
        self._grown += float(r.max()) * (self.factor - 1.0)
        _set_radii(sim, r, self.density)
        self.done += 1
        if 2.0 * self._grown >= 0.25 * sim.skin:
            sim.rebuild()
            self._grown = 0.0


def prepare_expansion(rng, radius: np.ndarray, container_kind: str, porosity: float, mat: MaterialParams,
                      aspect: float = 1.0, grow_steps: int = 4000, tol_unbalanced: float = 0.01,
                      initial_solid_fraction: float = 0.3, max_settle_steps: int = 100000, dt_safety: float = 0.3,
                      locked_in_stress: float | None = None, stress_tol: float = 0.1, max_adjust: int = 60) -> Specimen:
    """Radius expansion to ``porosity`` in a fixed container (Potyondy & Cundall 2004).

    With ``locked_in_stress`` [Pa] the second step of their method follows: all radii are
    scaled by a common factor ``m = 1 + (sigma_t - p) / (2 * 3 K)`` (``3 dr/r`` is the
    volumetric strain, ``K = Z phi E / (12 pi)`` the bulk modulus of the linear-spring
    packing) and the packing cycled, until the mean stress is within ``stress_tol`` of the
    target; the porosity then moves slightly off the target and the achieved one is
    reported."""
    vs = float((4.0 / 3.0 * np.pi * radius**3).sum())
    c = Container.for_porosity(container_kind, vs, porosity, aspect)
    phi_t = 1.0 - porosity
    phi0 = min(initial_solid_fraction, phi_t)
    shrink = (phi0 / phi_t) ** (1.0 / 3.0)
    r0 = radius * shrink
    if c.kind == "cylinder":
        # place in the inscribed square prism, then let the radius grow
        half = c.radius / math.sqrt(2.0)
        mid = 0.5 * (c.lo + c.hi)
        lo = np.array([mid[0] - half, mid[1] - half, c.lo[2]])
        hi = np.array([mid[0] + half, mid[1] + half, c.hi[2]])
        pos = place_random(rng, r0, lo, hi)
    else:
        pos = place_random(rng, r0, c.lo, c.hi, periodic=(c.kind == "periodic",) * 3)
    sim = make_simulation(pos, r0, c, mat, dt_safety)
    rho = mat.density * mat.density_scaling
    growth = RadiusGrowth((1.0 / shrink) ** (1.0 / grow_steps), grow_steps, rho)
    sim.insert(growth, before="search")
    sim.run(grow_steps)
    sim.remove("radius_growth")
    # the particles may have been reordered for locality during growth: their ids are the
    # indices into the requested radii
    _set_radii(sim, radius.astype(float)[sim.particles.id], rho)
    sim.rebuild()
    steps = _settle(sim, tol_unbalanced, max_settle_steps)
    spec = Specimen(sim, c, mat)
    adjust = 0
    if locked_in_stress is not None:
        r = sim.particles.radius.copy()
        for adjust in range(1, max_adjust + 1):  # a few dozen radius updates, not particles
            p = float(np.nanmean(wall_normal_stresses(sim, c))) if sim.n_contacts else 0.0
            if abs(p - locked_in_stress) <= stress_tol * locked_in_stress and unbalanced_force(sim) < tol_unbalanced:
                break
            z = max(sim.coordination(), 1.0)
            k_bulk = z * (1.0 - spec.porosity()) * mat.young / (12.0 * math.pi)
            m = 1.0 + 0.5 * (locked_in_stress - p) / (3.0 * k_bulk)
            r = r * m
            _set_radii(sim, r, rho)
            sim.rebuild()
            steps += _settle(sim, tol_unbalanced, 2000)
    spec.report = _report(spec, "expansion", settle_steps=steps, unbalanced_force=unbalanced_force(sim),
                          target_porosity=porosity, radius_adjustments=adjust)
    return spec


def prepare_deposition(rng, radius: np.ndarray, container_kind: str, mat: MaterialParams, width: float | None = None,
                       initial_solid_fraction: float = 0.2, kinetic_threshold: float | None = None, max_steps: int = 200000,
                       dt_safety: float = 0.3) -> Specimen:
    """Gravity deposition (g = 9.81 m/s2 along -z) in a box or cylinder; the top wall is
    then placed at the top of the bed and the container's height shrunk to it.  The bed is
    settled when the kinetic energy is below ``kinetic_threshold`` [J] (default 1e-5 of
    ``N m g d``, the energy of lifting every grain by one diameter)."""
    if container_kind == "periodic":
        raise ScenarioError("specimen.container: gravity deposition needs walls (box or cylinder), not a periodic cell")
    vs = float((4.0 / 3.0 * np.pi * radius**3).sum())
    if width is None:
        width = (vs / 0.6) ** (1 / 3)
    area = width**2 if container_kind == "box" else math.pi * width**2 / 4
    height = vs / initial_solid_fraction / area
    c = Container(container_kind, np.zeros(3), np.array([width, width, height]))
    if container_kind == "cylinder":
        half = 0.5 * width / math.sqrt(2.0)
        pos = place_random(rng, radius, [0.5 * width - half] * 2 + [0.0], [0.5 * width + half] * 2 + [height])
    else:
        pos = place_random(rng, radius, c.lo, c.hi)
    sim = make_simulation(pos, radius, c, mat, dt_safety, gravity=(0.0, 0.0, -9.81))
    if kinetic_threshold is None:
        kinetic_threshold = 1e-5 * float(sim.particles.mass.sum()) * 9.81 * 2.0 * float(radius.mean())
    steps = 0
    while steps < max_steps:
        sim.run(500)
        steps += 500
        if sim.time > 0.1 and sim.energy()["kinetic"] < kinetic_threshold:
            break
    top = float((sim.particles.position[:, 2] + sim.particles.radius).max())
    hi = c.hi.copy()
    hi[2] = top
    c2 = Container(container_kind, c.lo.copy(), hi)
    p = sim.particles
    spec = Specimen(make_simulation(p.position, p.radius, c2, mat, dt_safety, gravity=(0.0, 0.0, -9.81)), c2, mat)
    spec.sim.particles.velocity[:] = p.velocity
    spec.report = _report(spec, "deposition", deposition_steps=steps, kinetic_energy=sim.energy()["kinetic"],
                          kinetic_threshold=kinetic_threshold)
    return spec


def prepare_from_file(path: str, container_kind: str, mat: MaterialParams, margin: float = 0.0, dt_safety: float = 0.3) -> Specimen:
    """Load an ``x y z r`` packing (e.g. from YADE's ``export.text``); the container is
    its bounding box (cylinder: the bounding circle's square) grown by ``margin`` [m]."""
    pos, radius = read_xyzr(path)
    lo = (pos - radius[:, None]).min(axis=0) - margin
    hi = (pos + radius[:, None]).max(axis=0) + margin
    if container_kind == "cylinder":
        mid = 0.5 * (lo + hi)
        rr = float(np.sqrt(((pos[:, :2] - mid[:2]) ** 2).sum(axis=1)).max() + radius.max()) + margin
        lo[:2], hi[:2] = mid[:2] - rr, mid[:2] + rr
    c = Container(container_kind, lo, hi)
    spec = Specimen(make_simulation(pos, radius, c, mat, dt_safety), c, mat)
    spec.report = _report(spec, "file", file=str(path))
    return spec


def export_packing(spec_or_sim, path: str, comment: str = "") -> None:
    """Write the particles as ``x y z r`` rows (:func:`grainpress.io.text.write_xyzr`)."""
    sim = spec_or_sim.sim if isinstance(spec_or_sim, Specimen) else spec_or_sim
    write_xyzr(path, sim.particles.position, sim.particles.radius, comment=comment)
