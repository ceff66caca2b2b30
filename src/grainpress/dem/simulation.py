"""The DEM simulation: a state and an explicit, ordered list of operations.

A step is ``for op in sim.operations: op(sim)``.  The default list, in order:

``search``
    rebuild the Verlet list if the previous step said so (and, every
    ``reorder_every`` rebuilds, sort the particles by cell for memory locality);
*extra force operations*
    (bonds, body forces ...) add to ``particles.force_ext``/``torque_ext`` (read and
    cleared by ``integrate``): insert them with ``sim.insert(op, before="contacts")``;
``contacts``
    the contact law on every pair of the list (positions ``x_n``, velocities
    ``v_{n-1/2}``): forces, torques, history, dissipation, Love-Weber sum;
``walls``
    controllers and prescribed motions set each wall's velocity (and the cell's
    velocity gradient) for this step; they may read the wall forces of the last step;
``integrate``
    the fused particle kernel: gather, wall contacts, gravity, local damping, leapfrog
    to ``v_{n+1/2}``, ``x_{n+1}``; then walls and cell move by their velocity times dt,
    time and step advance, and the rebuild criterion is evaluated;
``check``
    blow-up detection (non-finite positions, overlap beyond ``max_overlap`` of a radius):
    raises :class:`~grainpress.errors.SimulationError` naming step, particle and cause.

Operations are any callables ``op(sim)`` with a ``name`` attribute; protocols add and
remove them (``insert``, ``remove``) without touching the loop.  ``add_callback(fn,
every)`` runs ``fn(sim)`` every ``every`` steps after ``check``.

Determinism: every kernel reduces in fixed chunks, and the contact forces of a particle
are summed per contact domain (runs of the pair list, ``domains`` of them) in pair order
and then in domain order, so any number of threads gives bitwise identical trajectories
(they depend on ``domains``, not on the threads); nothing random happens inside a step.
"""

from __future__ import annotations

import math
from typing import Any, Callable

import numba
import numpy as np

from ..errors import ScenarioError, SimulationError
from ..threads import cap, kernel_threads
from . import integrator as _it
from . import laws as _laws
from . import neighbors as _nb
from .state import Material, MaterialTable, Particles
from .walls import PeriodicCell

ENERGY_KEYS = (
    "kinetic_translational", "kinetic_rotational", "elastic_normal", "elastic_tangential",
    "elastic_wall", "dissipated_friction", "dissipated_viscous", "dissipated_local",
    "work_gravity", "work_walls", "work_cell",
)

#: the bond terms of ``energy()`` (0 without bonds), from
#: :meth:`grainpress.dem.bonds.BondOperation.energies`
BOND_ENERGY_KEYS = ("elastic_bond", "elastic_bond_parallel", "elastic_bond_contact", "dissipated_bond",
                    "dissipated_bond_breakage", "dissipated_bond_damage")

_NO_OUT = np.zeros((0, 8))  # the per-pair table is only filled for snapshots (contacts())


class _Op:
    def __init__(self, name: str, fn: Callable[[Any], None]):
        self.name = name
        self._fn = fn

    def __call__(self, sim):
        self._fn(sim)

    def __repr__(self):
        return f"<operation {self.name}>"


class Callback:
    """Runs ``fn(sim)`` every ``every`` steps (an operation like any other)."""

    def __init__(self, fn, every: int, name: str = "callback"):
        self.fn = fn
        self.every = int(every)
        self.name = name

    def __call__(self, sim):
        if sim.step % self.every == 0:
            self.fn(sim)


class Simulation:
    """Soft-sphere DEM of ``particles`` (see the module docstring for a step).

    Parameters: ``materials`` (list of :class:`Material`, indexed by
    ``particles.material``), ``law`` "linear" (Cundall-Strack) or "hertz"
    (Hertz-Mindlin no-slip), ``walls`` (planes and cylinders), ``cell`` (a
    :class:`PeriodicCell`), ``gravity`` [m/s2], ``local_damping`` (Cundall's delta),
    ``dt`` [s] (default ``dt_safety * critical_dt``; larger than ``critical_dt`` is
    refused), ``skin`` [m] of the Verlet list (default 0.2 x the mean radius),
    ``max_overlap`` (fraction of the smaller radius that stops the run),
    ``reorder_every`` (rebuilds between spatial sorts; 0 = never), ``chunk`` (pairs per
    reduction chunk), ``domains`` (contact domains, see the module docstring).
    """

    def __init__(self, particles: Particles, materials: list[Material], law: str = "linear", walls=(), cell: PeriodicCell | None = None,
                 gravity=(0.0, 0.0, 0.0), local_damping: float = 0.0, dt: float | None = None, dt_safety: float = 0.2,
                 skin: float | None = None, max_overlap: float = 0.25, reorder_every: int = 20, chunk: int = 2048,
                 domains: int = 8,
                 hertz_reference_overlap: float = 0.01):
        self.particles = particles
        self.materials = list(materials)
        if law not in ("linear", "hertz"):
            raise ScenarioError(f"law: must be 'linear' or 'hertz' (got {law!r})")
        self.law = law
        self._law_id = _laws.LINEAR if law == "linear" else _laws.HERTZ
        self.walls = list(walls)
        self.cell = cell
        self.gravity = np.asarray(gravity, dtype=float).reshape(3).copy()
        if not 0.0 <= local_damping < 1.0:
            raise ScenarioError(f"local_damping: must be in [0, 1) (got {local_damping})")
        self.local_damping = float(local_damping)
        self.max_overlap = float(max_overlap)
        self.reorder_every = int(reorder_every)
        self.chunk = int(chunk)
        if int(domains) < 1:
            raise ScenarioError(f"domains: must be an integer >= 1 (got {domains})")
        #: contact domains: runs of the pair list whose forces are summed separately and
        #: in parallel (see :func:`grainpress.dem.laws.contact_forces`).  The trajectory
        #: depends on this number, never on the number of threads or the machine; the
        #: fixed default lets up to 8 threads share the contact kernel
        self.domains = int(domains)
        self.threads: int | None = None
        #: callables ``hook(order, inverse)`` run after a spatial reordering (new row k is
        #: old row ``order[k]``; old index i is now ``inverse[i]``): extensions that keep
        #: particle indices (bonds, tracked sets) remap them here; ``particles.id`` keeps
        #: the identity of each particle across reorderings
        self.reorder_hooks: list[Callable[[np.ndarray, np.ndarray], None]] = []
        self.parallel_threshold = 20000
        self.hertz_reference_overlap = float(hertz_reference_overlap)
        #: sum the contact energies, the friction and viscous dissipation, the cell's work
        #: and the Love-Weber stress over the pairs every step (what the energy balance
        #: and a stress-controlled cell need).  False: forces only, as LAMMPS and YADE do by
        #: default (about 8% less per step); ``stress()`` is then evaluated on demand from
        #: the contacts, and ``energy()`` gives NaN for the contact terms it did not sum (and
        #: for the bond terms: the bond kernel follows this switch, see dem/bonds.py "Energy")
        self.contact_sums = True
        self._sums_now = True  # the last force evaluation summed
        self._sums_gap = False  # some force evaluation since the start did not
        n = particles.n
        nm = len(self.materials)
        if n and (particles.material.min() < 0 or particles.material.max() >= nm):
            raise ScenarioError(f"particles.material: ids must be in [0, {nm - 1}] (one per material given)")
        if law == "hertz":
            for k, m in enumerate(self.materials):
                if m.young is None:
                    raise ScenarioError(f"materials[{k}].young: the Hertz-Mindlin law needs a Young's modulus [Pa]")
        self._mu, self._bn, self._bs, self._es, self._gs = MaterialTable(self.materials).tables()
        self.update_stiffness()
        self._pack_walls()
        if skin is None:
            skin = 0.2 * float(particles.radius.mean()) if n else 0.0
        if not skin > 0 and n:
            raise ScenarioError(f"skin: must be > 0 m (got {skin})")
        self.skin = float(skin)
        if cell is not None:
            per = cell.periodic
            reach = 2.0 * float(particles.radius.max()) + self.skin if n else 0.0
            if np.any(cell.size[per] <= 2.0 * reach):
                raise ScenarioError(
                    f"cell.size: every periodic length must exceed twice the largest interaction distance "
                    f"2 (2 r_max + skin) = {2 * reach:.6g} m (got {cell.size.tolist()})")
        self.critical_dt = self.compute_critical_dt()
        if dt is None:
            if not 0.0 < dt_safety <= 1.0:
                raise ScenarioError(f"dt_safety: must be in (0, 1] (got {dt_safety})")
            dt = dt_safety * self.critical_dt
        if not (dt > 0 and math.isfinite(dt)):
            raise ScenarioError(f"dt: must be a finite time step > 0 s (got {dt})")
        if dt > self.critical_dt * (1 + 1e-12):
            raise ScenarioError(
                f"dt: {dt:.4g} s is above the critical time step min sqrt(m/k) = {self.critical_dt:.4g} s "
                f"(particles and walls); use at most {self.critical_dt:.4g} s, typically 0.1-0.3 of it")
        self.dt = float(dt)
        self.time = 0.0
        self.step = 0
        self.acc = np.zeros(_it.N_ACC)
        self.rebuilds = 0
        self._needs_rebuild = True
        self._worst = np.zeros(2)
        self._info = np.zeros(5)
        self._grad = np.zeros(3)
        self.pairs = np.zeros((0, 2), dtype=np.int64)
        self.hist = np.zeros((0, 3))
        self._row_start = np.zeros(n + 1, dtype=np.int64)
        self._ref_pos = particles.position.copy()
        self._ref_size = self._cell_size().copy()
        #: predicted on-step velocities and spins, read by the next force evaluation
        self.vest = particles.velocity.copy()
        self.west = particles.angular_velocity.copy()
        self._set_viscous()
        #: external forces left by user code between runs (see ``run``)
        self._ext_pending = False
        self._set_domains()
        self._ppartial = np.zeros(((n + self.chunk - 1) // self.chunk + 1, _it._NP + 4 * len(self.walls)))
        self.operations: list[Any] = [
            _Op("search", Simulation._op_search),
            _Op("contacts", Simulation._op_contacts),
            _Op("walls", Simulation._op_walls),
            _Op("integrate", Simulation._op_integrate),
            _Op("check", Simulation._op_check),
        ]

    # ----------------------------------------------------------------- set-up helpers
    def update_stiffness(self):
        """Recompute the per-particle body stiffnesses (after radii or materials change)."""
        p = self.particles
        kn = np.empty(p.n)
        ks = np.empty(p.n)
        for k, m in enumerate(self.materials):
            sel = p.material == k
            if self.law == "linear":
                a, b = m.body_stiffness(p.radius[sel])
            else:
                a = b = np.ones(int(sel.sum()))
            kn[sel] = a
            ks[sel] = b
        self._kn = kn
        self._ks = ks
        if hasattr(self, "pairs"):
            self._set_pair_constants()

    def _pack_walls(self):
        w = self.walls
        nw = len(w)
        nm = len(self.materials)
        self._wtype = np.array([0 if x.kind == "plane" else 1 for x in w], dtype=np.int64)
        self._wpoint = np.array([x.point for x in w], dtype=float).reshape(nw, 3)
        self._wnormal = np.array([x.normal for x in w], dtype=float).reshape(nw, 3)
        self._wradius = np.array([getattr(x, "radius", 0.0) for x in w], dtype=float)
        self._wvel = np.zeros((nw, 3))
        self._wrvel = np.zeros(nw)
        st = [x._stiffness() for x in w]
        self._wkn = np.array([s[0] for s in st], dtype=float)
        self._wks = np.array([s[1] for s in st], dtype=float)
        self._wkmode = np.array([s[2] for s in st], dtype=np.int64)
        self._wmu = np.array([x.friction for x in w], dtype=float)
        self._wbn = np.array([x.beta_n for x in w], dtype=float)
        self._wbs = np.array([x.beta_s for x in w], dtype=float)
        es = np.zeros((nw, nm))
        gs = np.zeros((nw, nm))
        for i, x in enumerate(w):
            for j, m in enumerate(self.materials):
                if self.law == "hertz":
                    if x.young is None:
                        raise ScenarioError(f"walls[{i}].young: the Hertz-Mindlin law needs the wall's Young's modulus [Pa] (use a large one for a rigid wall)")
                    es[i, j] = 1.0 / ((1 - m.poisson**2) / m.young + (1 - x.poisson**2) / x.young)
                    gs[i, j] = 1.0 / (2 * (2 - m.poisson) * (1 + m.poisson) / m.young + 2 * (2 - x.poisson) * (1 + x.poisson) / x.young)
        self._westar = es
        self._wgstar = gs
        if hasattr(self, "vest"):
            self._set_viscous()
        self.whist = np.zeros((self.particles.n, nw, 3))
        self.wall_force = np.zeros((nw, 3))
        #: per wall, the sum of the particles' normal contact forces on it [N]
        self.wall_normal_force = np.zeros(nw)

    def _set_viscous(self):
        """Whether any dashpot (pair or wall) needs the predicted on-step velocities
        ``vest``/``west``; the integrator stores them only then.  When dashpots appear
        later (walls re-packed), the estimates restart from the half-step velocities, as
        at the start."""
        viscous = bool(self._bn.any() or self._bs.any() or self._wbn.any() or self._wbs.any())
        if viscous and not getattr(self, "_viscous", True):
            self.vest = self.particles.velocity.copy()
            self.west = self.particles.angular_velocity.copy()
        self._viscous = viscous

    def _cell_size(self):
        return self.cell.size if self.cell is not None else np.ones(3)

    def _periodic(self):
        return self.cell.periodic if self.cell is not None else np.zeros(3, dtype=np.bool_)

    def _origin(self):
        return self.cell.origin if self.cell is not None else np.zeros(3)

    def compute_critical_dt(self) -> float:
        """``min sqrt(m_i / k_i)`` over particles, ``k_i`` the stiffest contact particle i can
        have (with the stiffest particle of the system, or with a wall).  Hertz: the
        tangent stiffness at an overlap of ``hertz_reference_overlap`` radii."""
        p = self.particles
        if p.n == 0:
            return math.inf
        free = p.flags != 1
        if not np.any(free):
            return math.inf
        r = p.radius
        if self.law == "linear":
            kmax = float(self._kn.max())
            k = _laws.series(self._kn, kmax)
            for i in range(len(self.walls)):
                kw = self._wkn[i] * (2 * r if self._wkmode[i] == 1 else 1.0)
                k = np.maximum(k, _laws.series(self._kn, kw))
        else:
            delta = self.hertz_reference_overlap * r
            es = self._es.max(axis=1)[p.material]
            k = 2.0 * es * np.sqrt(0.5 * r * delta)
            for i in range(len(self.walls)):
                k = np.maximum(k, 2.0 * self._westar[i].max() * np.sqrt(r * delta))
        return float(np.sqrt(p.mass[free] / k[free]).min())

    # ----------------------------------------------------------------- operations
    def insert(self, op, before: str | None = None, after: str | None = None):
        """Insert an operation before/after the named one (default: before ``walls``)."""
        names = [getattr(o, "name", None) for o in self.operations]
        if before is None and after is None:
            before = "walls"
        target = before if before is not None else after
        if target not in names:
            raise ValueError(f"no operation named {target!r}; have {names}")
        k = names.index(target) + (0 if before is not None else 1)
        self.operations.insert(k, op)
        return op

    def _custom_ops(self) -> bool:
        """Whether any operation besides the built-in ones runs (it may add to
        ``force_ext``/``torque_ext``, which the integrator then reads and clears)."""
        for o in self.operations:
            if not (type(o) is _Op and o._fn in _BUILTIN):
                return True
        return False

    def remove(self, name: str):
        self.operations = [o for o in self.operations if getattr(o, "name", None) != name]

    def add_callback(self, fn, every: int = 1, name: str = "callback"):
        return self.insert(Callback(fn, every, name), after="check")

    def run(self, steps: int) -> None:
        """Advance ``steps`` steps; each step runs ``self.operations`` in order:
        search -> contacts -> (extra forces) -> walls -> integrate -> check -> (callbacks).

        Threads: ``self.threads`` (None: numba's current setting, but one thread below
        ``parallel_threshold`` particles, where a thread pool costs more than it gives,
        and on a loaded machine much more).  Any count gives the same bits."""
        ops = self.operations
        old = numba.get_num_threads()
        want = self.threads if self.threads is not None else kernel_threads(self.particles.n, self.parallel_threshold, old)
        numba.set_num_threads(cap(want))
        p = self.particles
        # external forces set by user code before this call act on the first step
        self._ext_pending = bool(p.force_ext.any() or p.torque_ext.any())
        try:
            for _ in range(int(steps)):
                for op in ops:
                    op(self)
        finally:
            numba.set_num_threads(old)

    # ----------------------------------------------------------------- default ops
    @staticmethod
    def _op_search(sim):
        if sim._needs_rebuild:
            sim.rebuild()

    def rebuild(self):
        """Wrap into the periodic cell, optionally reorder, rebuild the pair list and carry
        the tangential history over."""
        p = self.particles
        per = self._periodic()
        size = self._cell_size()
        origin = self._origin()
        if per.any():
            wrapped = p.position - origin
            for k in range(3):
                if per[k]:
                    wrapped[:, k] -= size[k] * np.floor(wrapped[:, k] / size[k])
            p.position[:, per] = (wrapped + origin)[:, per]
        old_pairs, old_hist = self.pairs, self.hist
        if self.reorder_every > 0 and self.rebuilds % self.reorder_every == 0 and p.n > 1:
            h = 2.0 * float(p.radius.min()) + self.skin
            order = _nb.bin_particles(p.position, per, origin, size, h, max(8 * p.n, 1))[4]
            if np.any(order != np.arange(p.n)):
                inverse = np.empty_like(order)
                inverse[order] = np.arange(p.n)
                p.permute(order)
                self.whist = np.ascontiguousarray(self.whist[order])
                self._kn = self._kn[order]
                self._ks = self._ks[order]
                self.vest = np.ascontiguousarray(self.vest[order])
                self.west = np.ascontiguousarray(self.west[order])
                if old_pairs.shape[0]:
                    old_pairs, old_hist = _nb.relabel_pairs(old_pairs, old_hist, inverse)
                for hook in self.reorder_hooks:
                    hook(order, inverse)
        # search buffer: the last list's pairs per particle with a margin (more only costs a rescan)
        per_particle = 12 if old_pairs.shape[0] == 0 else int(1.5 * old_pairs.shape[0] / p.n) + 4
        pairs, row_start, _, _, _ = _nb.build_pair_list(p.position, p.radius, self.skin, per, origin, size, per_particle=per_particle)
        self.hist = _nb.merge_history(old_pairs, old_hist, pairs, p.n) if old_pairs.shape[0] else np.zeros((pairs.shape[0], 3))
        self.pairs = pairs
        self._row_start = row_start
        self._set_domains()
        self._ref_pos = p.position.copy()
        self._ref_size = size.copy()
        self.rebuilds += 1
        self._needs_rebuild = False

    def _set_domains(self):
        """Contact domains of the current pair list, their force accumulators, the
        contact kernel's per-chunk partial sums and the pairs' law constants."""
        self._cpartial = np.zeros(((self.pairs.shape[0] + self.chunk - 1) // self.chunk + 1, 14))
        self._dom = _laws.domain_split(self.pairs, self.chunk, self.domains, self.particles.n)
        rows = int(self._dom[1][-1])
        self._facc = np.zeros((rows, 3))
        self._tacc = np.zeros((rows, 3))
        self._set_pair_constants()

    def _set_pair_constants(self):
        self._pc = _laws.pair_constants(self.pairs, self._kn, self._ks, self.particles.material, self._mu, self._es, self._gs,
                                        self._law_id == _laws.HERTZ)

    @staticmethod
    def _op_contacts(sim):
        p = sim.particles
        _laws.contact_forces(
            sim.pairs, p.position, p.velocity, p.angular_velocity, sim.vest, sim.west, p.radius, p.mass, sim._kn, sim._ks, p.material,
            sim._mu, sim._bn, sim._bs, sim._es, sim._gs, sim._law_id,
            sim._periodic(), sim._cell_size(), sim._grad, sim.dt,
            sim.hist, _NO_OUT, sim.chunk, sim._cpartial, sim.acc, sim._worst,
            sim._facc, sim._tacc, getattr(sim, "pair_skip", None), sim._dom, sim._pc, sim.contact_sums,
        )
        sim._sums_now = sim.contact_sums
        sim._sums_gap = sim._sums_gap or not sim.contact_sums

    @staticmethod
    def _op_walls(sim):
        for i, w in enumerate(sim.walls):
            w.force = sim.wall_force[i].copy()
            w.normal_force = float(sim.wall_normal_force[i])
            if w.kind == "plane":
                sim._wvel[i] = w.current_velocity(sim)
            else:
                sim._wrvel[i] = w.current_velocity(sim)
        if sim.cell is not None:
            sim._grad = sim.cell.current_gradient(sim)

    @staticmethod
    def _op_integrate(sim):
        p = sim.particles
        size = sim._cell_size()
        ref_scale = size / sim._ref_size
        _it.advance_particles(
            p.position, p.velocity, p.angular_velocity, sim.vest, sim.west, p.radius, p.mass, p.inertia, p.flags, p.material, sim._kn, sim._ks,
            p.force, p.torque, p.force_ext, p.torque_ext,
            sim._facc, sim._tacc, sim._dom[3], sim._dom[4],
            sim._wtype, sim._wpoint, sim._wnormal, sim._wradius, sim._wvel, sim._wrvel, sim._wkn, sim._wks, sim._wkmode,
            sim._wmu, sim._wbn, sim._wbs, sim._westar, sim._wgstar, sim.whist,
            sim._law_id, sim.gravity, sim.local_damping, sim.dt, sim._grad, sim._origin(), sim._ref_pos, ref_scale,
            sim.chunk, sim._ppartial, sim.acc, sim.wall_force, sim.wall_normal_force, sim._info,
            sim._ext_pending or sim._custom_ops(), sim._viscous,
        )
        sim._ext_pending = False
        dt = sim.dt
        if len(sim.walls):
            sim._wpoint += sim._wvel * dt
            sim._wradius += sim._wrvel * dt
            for i, w in enumerate(sim.walls):
                w.point = sim._wpoint[i].copy()
                if w.kind == "cylinder":
                    w.radius = float(sim._wradius[i])
        info = sim._info
        eps = 0.0
        if sim.cell is not None and sim._grad.any():
            sim.cell.size = sim.cell.size * (1.0 + sim._grad * dt)
            size = sim.cell.size.tolist()
            ref = sim._ref_size.tolist()
            eps = max(abs(size[0] / ref[0] - 1.0), abs(size[1] / ref[1] - 1.0), abs(size[2] / ref[2] - 1.0))
        sim.step += 1
        sim.time += dt
        if p.n:
            moved = 2.0 * math.sqrt(info[0])
            if eps > 0.0:  # (the largest radius only matters for a deforming cell)
                moved += eps * (2.0 * info[4] + sim.skin)
            if moved >= sim.skin:
                sim._needs_rebuild = True

    @staticmethod
    def _op_check(sim):
        p = sim.particles
        if sim._info[1] >= 0:
            i = int(sim._info[1])
            raise SimulationError(
                f"step {sim.step}: particle {int(p.id[i])} has a non-finite position (blow-up); the time step "
                f"dt = {sim.dt:.4g} s is likely too large for the stiffness (critical sqrt(m/k) = {sim.critical_dt:.4g} s) "
                f"or a force is not finite")
        if sim._worst[0] > sim.max_overlap:
            k = int(sim._worst[1])
            a, b = int(sim.pairs[k, 0]), int(sim.pairs[k, 1])
            raise SimulationError(
                f"step {sim.step}: particles {int(p.id[a])} and {int(p.id[b])} overlap by {100 * sim._worst[0]:.1f}% of the "
                f"smaller radius (limit {100 * sim.max_overlap:.0f}%): the time step dt = {sim.dt:.4g} s is likely too large "
                f"(critical sqrt(m/k) = {sim.critical_dt:.4g} s) or the stiffness too low for the load")
        if sim._info[2] > sim.max_overlap:
            i = int(sim._info[3])
            raise SimulationError(
                f"step {sim.step}: particle {int(p.id[i])} overlaps a wall by {100 * sim._info[2]:.1f}% of its radius "
                f"(limit {100 * sim.max_overlap:.0f}%): the time step dt = {sim.dt:.4g} s is likely too large "
                f"(critical {sim.critical_dt:.4g} s), the wall too soft or moving too fast")

    # ----------------------------------------------------------------- observables
    def energy(self) -> dict[str, float]:
        """Energy terms [J] (state terms at the last force evaluation; dissipation and work
        accumulated since the start) and ``balance`` = kinetic + elastic + dissipated -
        work, constant when the bookkeeping closes.  With ``contact_sums`` off, the contact
        elastic energies (last evaluation not summed) and the contact dissipation and cell
        work (some evaluation not summed) are NaN, and so are the totals they enter.

        Bonds (``sim.bonds``, :mod:`grainpress.dem.bonds`): ``elastic_bond`` (parallel +
        contact bonds, state at the last step) enters ``elastic`` and ``dissipated_bond``
        (energy released by breakage + dissipated by damage, accumulated) enters
        ``dissipated``; the split is in :data:`BOND_ENERGY_KEYS` (all 0 without bonds).
        The bond forces are internal, so they add no work term.  ``contact_sums`` also
        switches the bond sums (NaN as the contact terms when off)."""
        a = self.acc
        e = {
            "kinetic_translational": a[_it.ACC_KIN_T],
            "kinetic_rotational": a[_it.ACC_KIN_R],
            "elastic_normal": a[_laws.ACC_ELASTIC_N],
            "elastic_tangential": a[_laws.ACC_ELASTIC_T],
            "elastic_wall": a[_it.ACC_WALL_ELASTIC],
            "dissipated_friction": a[_laws.ACC_FRICTION] + a[_it.ACC_WALL_FRICTION],
            "dissipated_viscous": a[_laws.ACC_VISCOUS] + a[_it.ACC_WALL_VISCOUS],
            "dissipated_local": a[_it.ACC_LOCAL],
            "work_gravity": a[_it.ACC_GRAVITY],
            "work_walls": a[_it.ACC_WALL_WORK],
            "work_cell": a[_laws.ACC_CELL_WORK],
        }
        e = {k: float(v) for k, v in e.items()}
        bonds = getattr(self, "bonds", None)
        if bonds is not None:
            e.update(bonds.energies())
        else:
            e.update({k: 0.0 for k in BOND_ENERGY_KEYS})
        nan = float("nan")
        if not self._sums_now:
            e["elastic_normal"] = e["elastic_tangential"] = nan
        if self._sums_gap:
            e["dissipated_friction"] = e["dissipated_viscous"] = e["work_cell"] = nan
        e["kinetic"] = e["kinetic_translational"] + e["kinetic_rotational"]
        e["elastic"] = e["elastic_normal"] + e["elastic_tangential"] + e["elastic_wall"] + e["elastic_bond"]
        e["dissipated"] = e["dissipated_friction"] + e["dissipated_viscous"] + e["dissipated_local"] + e["dissipated_bond"]
        e["work"] = e["work_gravity"] + e["work_walls"] + e["work_cell"]
        e["balance"] = e["kinetic"] + e["elastic"] + e["dissipated"] - e["work"]
        return e

    @property
    def n_contacts(self) -> int:
        return int(self.acc[_laws.ACC_CONTACTS])

    def stress(self) -> np.ndarray:
        """Love-Weber stress of the periodic cell, compressive positive [Pa]:
        ``sigma = 1/V sum_c f_c (x) l_c`` (f_c on b from a, l_c = x_b - x_a), contacts only:
        the sum of the last force evaluation, or, when that one did not sum
        (``contact_sums`` off), the contacts at the current positions (:meth:`contacts`)."""
        if self.cell is None:
            raise ScenarioError("stress: the Love-Weber stress needs a periodic cell (volume)")
        s = self.acc if self._sums_now or self.step == 0 else self._evaluate()[2]
        s = s[_laws.ACC_STRESS:_laws.ACC_STRESS + 6]
        v = self.cell.volume
        return np.array([[s[0], s[5], s[4]], [s[5], s[1], s[3]], [s[4], s[3], s[2]]]) / v

    def contacts(self) -> dict[str, np.ndarray]:
        """The touching pairs at the current positions, in the snapshot layout of
        :mod:`grainpress.engine` (the contact law evaluated on a copy of the history, so
        nothing changes; forces include the damping of the current velocities)."""
        p = self.particles
        pairs, out, _ = self._evaluate()
        idx, branch, force, fn, overlap, sliding = _laws.contact_table(pairs, p.position, out, self._periodic(), self._cell_size())
        return {"pairs": pairs[idx].copy(), "branch": branch, "force": force, "normal_force": fn, "overlap": overlap, "sliding": sliding}

    def _evaluate(self):
        """The contact law at the current positions on a copy of the history: the pair
        list, the per-pair table and the sums (acc layout); nothing of the run changes."""
        p = self.particles
        pairs, hist = self.pairs, self.hist
        if self._needs_rebuild and p.n:
            pairs = _nb.build_pair_list(p.position, p.radius, self.skin, self._periodic(), self._origin(), self._cell_size())[0]
            hist = _nb.merge_history(self.pairs, self.hist, pairs, p.n)
        m = pairs.shape[0]
        out = np.zeros((m, 8))
        acc = np.zeros_like(self.acc)
        _laws.contact_forces(
            pairs, p.position, p.velocity, p.angular_velocity, self.vest, self.west, p.radius, p.mass, self._kn, self._ks, p.material,
            self._mu, self._bn, self._bs, self._es, self._gs, self._law_id,
            self._periodic(), self._cell_size(), self._grad, self.dt,
            hist.copy(), out, self.chunk, np.zeros(((m + self.chunk - 1) // self.chunk + 1, 14)), acc, np.zeros(2),
            self._facc, self._tacc,
        )
        return pairs, out, acc

    def coordination(self) -> float:
        """Mean number of contacts per particle, 2 C / N."""
        n = self.particles.n
        return 2.0 * self.n_contacts / n if n else 0.0

    # ----------------------------------------------------------------- exact state
    def get_state(self) -> dict[str, Any]:
        p = self.particles
        st: dict[str, Any] = {f"particles.{k}": getattr(p, k).copy() for k in ("position", "velocity", "angular_velocity", "radius", "mass", "inertia", "material", "flags", "id", "force", "torque", "force_ext", "torque_ext")}
        st.update({
            "kn_body": self._kn.copy(), "ks_body": self._ks.copy(), "vest": self.vest.copy(), "west": self.west.copy(),
            "pairs": self.pairs.copy(), "hist": self.hist.copy(),
            "row_start": self._row_start.copy(),
            "ref_pos": self._ref_pos.copy(), "ref_size": self._ref_size.copy(), "acc": self.acc.copy(),
            "whist": self.whist.copy(), "wall_force": self.wall_force.copy(), "wall_normal_force": self.wall_normal_force.copy(), "wall_point": self._wpoint.copy(),
            "wall_radius": self._wradius.copy(), "wall_vel": self._wvel.copy(), "wall_rvel": self._wrvel.copy(),
            "grad": self._grad.copy(), "worst": self._worst.copy(), "info": self._info.copy(),
            "step": int(self.step), "time": float(self.time), "dt": float(self.dt), "rebuilds": int(self.rebuilds),
            "needs_rebuild": int(self._needs_rebuild), "sums": int(self._sums_now) + 2 * int(self._sums_gap),
        })
        if self.cell is not None:
            st["cell.size"] = self.cell.size.copy()
        for i, w in enumerate(self.walls):
            ctrl = w.controller
            if ctrl is not None and hasattr(ctrl, "get_state"):
                for k, v in ctrl.get_state().items():
                    st[f"wall{i}.controller.{k}"] = v
        return st

    def set_state(self, st: dict[str, Any]) -> None:
        p = self.particles
        n = np.asarray(st["particles.position"]).shape[0]
        for k in ("position", "velocity", "angular_velocity", "radius", "mass", "inertia", "material", "flags", "id", "force", "torque", "force_ext", "torque_ext"):
            ref = getattr(p, k)
            setattr(p, k, np.ascontiguousarray(np.asarray(st[f"particles.{k}"], dtype=ref.dtype)).copy())
        self._kn = np.array(st["kn_body"], float)
        self._ks = np.array(st["ks_body"], float)
        self.vest = np.array(st["vest"], float).reshape(n, 3)
        self.west = np.array(st["west"], float).reshape(n, 3)
        self.pairs = np.array(st["pairs"], np.int64).reshape(-1, 2)
        self.hist = np.array(st["hist"], float).reshape(-1, 3)
        self._row_start = np.array(st["row_start"], np.int64)
        self._ref_pos = np.array(st["ref_pos"], float).reshape(n, 3)
        self._ref_size = np.array(st["ref_size"], float)
        self.acc = np.array(st["acc"], float)
        nw = len(self.walls)
        self.whist = np.array(st["whist"], float).reshape(n, nw, 3)
        self.wall_force = np.array(st["wall_force"], float).reshape(nw, 3)
        self.wall_normal_force = np.array(st.get("wall_normal_force", np.zeros(nw)), float).reshape(nw)
        self._wpoint = np.array(st["wall_point"], float).reshape(nw, 3)
        self._wradius = np.array(st["wall_radius"], float).reshape(nw)
        self._wvel = np.array(st["wall_vel"], float).reshape(nw, 3)
        self._wrvel = np.array(st["wall_rvel"], float).reshape(nw)
        for i, w in enumerate(self.walls):
            w.point = self._wpoint[i].copy()
            w.force = self.wall_force[i].copy()
            w.normal_force = float(self.wall_normal_force[i])
            if w.kind == "cylinder":
                w.radius = float(self._wradius[i])
            ctrl = w.controller
            if ctrl is not None and hasattr(ctrl, "set_state"):
                prefix = f"wall{i}.controller."
                ctrl.set_state({k[len(prefix):]: v for k, v in st.items() if k.startswith(prefix)})
        self._grad = np.array(st["grad"], float)
        self._worst = np.array(st["worst"], float)
        self._info = np.zeros(5)
        self._info[:len(st["info"])] = st["info"]  # (states saved before the fifth slot was added have four)
        self.step = int(st["step"])
        self.time = float(st["time"])
        self.dt = float(st["dt"])
        self.rebuilds = int(st["rebuilds"])
        self._needs_rebuild = bool(int(st["needs_rebuild"]))
        sums = int(st.get("sums", 1))
        self._sums_now, self._sums_gap = bool(sums & 1), bool(sums & 2)
        if self.cell is not None:
            self.cell.size = np.array(st["cell.size"], float)
        self._set_domains()
        self._ppartial = np.zeros(((n + self.chunk - 1) // self.chunk + 1, _it._NP + 4 * nw))


_BUILTIN = (Simulation._op_search, Simulation._op_contacts, Simulation._op_walls, Simulation._op_integrate,
            Simulation._op_check)
