"""The FEM system (state as data) and its two solvers.

:class:`FemSystem` owns the assembly (mesh, material, contact parameters, walls,
periodic cell) and its state (positions, velocities, viscous and friction history,
energies).  Two ways to advance it:

Explicit dynamics, :meth:`FemSystem.explicit_step` (lumped mass, central differences)::

    v(n+1/2) = [(1 - alpha dt/2) v(n-1/2) + dt M^-1 (f_contact(n) - f_int(n))] / (1 + alpha dt/2)
    x(n+1)   = x(n) + dt v(n+1/2)

with mass-proportional damping C = alpha M (the alpha = 35 1/s of the neo-Hookean study),
acting on the absolute velocity (``damping_reference = "absolute"``) or on the velocity
relative to the affine flow imposed by the walls or the periodic cell (``"affine"``, see
:meth:`FemSystem.reference_velocity`): damping the absolute velocity of a box compressed
at wall speed V adds a drag stress alpha rho phi V H / 2 that is proportional to V, which
is what made the stress-packing curve depend on the wall speed; the affine flow itself has
zero acceleration, so only the non-affine motion needs damping.  The kinetic energy of the
motion relative to the reference field is reported (``kinetic_fluctuation``) for the
quasi-static check.
A stiffness-proportional Rayleigh term C = beta K is not used: for central differences
the stable step with damping ratio xi_max = beta omega_max / 2 at the highest mesh
frequency is dt <= (2/omega_max)(sqrt(1 + xi_max^2) - xi_max) ~ 1/(beta omega_max^2); with
the study's beta = 1e-4 s and omega_max = 2 c_p/h ~ 5e5 1/s (nu = 0.495, h = 0.4 mm) that is
~ 4e-8 s instead of ~ 3e-6 s, a hundred times more steps (LMGC90 could afford beta because
its integrator is implicit).  Mass-proportional damping damps the low, quasi-static
modes that matter for settling, and costs nothing in stability.

Stable step: dt = safety * 2 / sqrt(max_e (2 c_e / h_e)^2 + max_s 8 k_s / m_s), c_e the
dilatational wave speed (lambda + 2 mu)/rho_e, h_e the smallest altitude of element e
(current configuration, recomputed every ``dt_update_every`` steps), and the contact term
8 eps_n l_s / m_s of a boundary node (slave of one segment and master of about two slave
nodes of the other body, both passes acting; with 2 eps_n l_s / m_s two frictionless
disks in contact gained energy, a contact instability found by the energy-balance test).
Optional mass scaling: a factor on every density and/or a target step below which
element densities are raised to reach it (the added mass is reported).  The quasi-static check is the ratio of kinetic to stored
energy, recorded every step.

Implicit quasi-static, :meth:`FemSystem.implicit_step`: Newton-Raphson on the residual
R(x) = f_int(x) - f_contact(x) + c_reg (x - x_pred) at the prescribed wall/cell position
of the load step, consistent tangent (elements: see elements.tangent_coo; contact:
contact.contact_tangent_coo), line search on d . R(x + alpha d) (Crisfield),
scipy.sparse direct solve (SuperLU), step cutting on non-convergence.  x_pred is the affine predictor (the
positions mapped with the cell, or between opposite walls that moved).  The small
numerical viscosity c_reg = regularization * mu0 removes the rigid-body modes of free
particles (no particle is fixed in a box or a periodic cell); as it acts on the
departure from the affine predictor it does not resist the imposed deformation; its
work is reported as damping energy.  Limitation: with many sliding frictional contacts
(stick/slip switching between iterations) Newton may cycle and the step is cut until it
fails; frictional packings that rearrange are the explicit solver's job.  (Holding the
stick/slip state through a Newton solve and updating it between solves was tried: with a
1% Coulomb tolerance it converged on the square-lattice cell but needed more iterations,
392 against 337 over the first 15 load steps, and on a disk between mu = 0.5 plates the
slip directions of contacts with almost no tangential motion reversed from solve to solve;
see validation/fem_engine.md.)

Threads: below ``parallel_min_elements`` elements the kernels run on one thread (a
parallel region on the shared 2-core machine waits for the second core, ~0.6-1.4 ms per
call, far more than the work of a small mesh); results are bitwise the same either way.

Both raise :class:`~grainpress.errors.SimulationError` on inverted elements, NaN or
divergence, naming the step, the element and its particle.

Energies (per unit thickness, J/m): stored (elastic, ALLSE), contact (penalty + stick
springs), kinetic, viscous (internal work minus stored, ALLCD), frictional, damping,
external work (walls: -F_wall . dx_wall; cell: sum over contacts with periodic images of
F . dS, S the image shift).  Balance: external + initial (stored + contact energy of the
initial configuration, e.g. a wall placed inside a particle) = stored + contact + kinetic
+ viscous + frictional + damping.
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass, field

import numba
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numba import njit, prange

from ..errors import ScenarioError, SimulationError
from . import contact as C
from .elements import internal_forces, particle_areas, particle_geometry, reference_geometry, tangent_coo
from .materials import Material, prony_coefficients
from .mesh import FemMesh

ENERGY_KEYS = ("external", "internal_work", "frictional", "damping")

#: below this many elements the kernels run on one thread: a parallel region on the shared
#: 2-core machine waits for the second core (measured ~0.6 ms per call for 196 elements with
#: 2 threads against 15 us with 1), far more than the work.
PARALLEL_MIN_ELEMENTS = 20000

#: number of node/element chunks of the parallel energy sums (step_energies, internal_forces):
#: fixed, so that the order of the floating-point additions, and hence the result, does not
#: depend on the thread count
ENERGY_CHUNKS = 64


@njit(cache=True, parallel=True)
def explicit_update(x, v, f_int, f_con, mass, dt, alpha, ref_a, ref_b, x_new, v_new):
    """Central-difference update with mass-proportional damping of the velocity relative
    to the reference field v_ref[n, k] = ref_a[k] + ref_b[k] x[n, k] (zero for damping of
    the absolute velocity)::

        v_new = [(1 - alpha dt/2) v + alpha dt v_ref + dt (f_con - f_int)/m] / (1 + alpha dt/2)
        x_new = x + dt v_new

    Returns nothing; the damping work is summed by :func:`step_energies`."""
    P = x.shape[0]
    c0 = 1.0 - 0.5 * alpha * dt
    c1 = 1.0 / (1.0 + 0.5 * alpha * dt)
    for n in prange(P):
        im = dt / mass[n]
        for k in range(2):
            vr = ref_a[k] + ref_b[k] * x[n, k]
            vn = (c0 * v[n, k] + alpha * dt * vr + im * (f_con[n, k] - f_int[n, k])) * c1
            v_new[n, k] = vn
            x_new[n, k] = x[n, k] + dt * vn


@njit(cache=True, parallel=True)
def step_energies(x_old, x_new, v_old, v_new, f_int_old, f_int_new, mass, dt, alpha, ref_a, ref_b, n_chunks):
    """(internal work increment (trapezoidal), damping work alpha dt m (vbar - v_ref) . vbar,
    kinetic energy, kinetic energy relative to v_ref at x_new) of one explicit step.

    Parallel over a fixed number ``n_chunks`` of contiguous node ranges (independent of the
    thread count): serial sums in node order within a chunk, then the chunk sums added in
    chunk order, so the result is bitwise the same for any number of threads.  (Each chunk
    works on views of its node range: indexing the whole arrays with a computed range was
    25 % slower.)"""
    P = x_old.shape[0]
    part = np.zeros((n_chunks, 4))
    for c in prange(n_chunks):
        n0 = c * P // n_chunks
        n1 = (c + 1) * P // n_chunks
        xo = x_old[n0:n1]
        xn = x_new[n0:n1]
        vo = v_old[n0:n1]
        vn = v_new[n0:n1]
        fo = f_int_old[n0:n1]
        fn = f_int_new[n0:n1]
        ms = mass[n0:n1]
        wi = 0.0
        wd = 0.0
        ke = 0.0
        kf = 0.0
        for n in range(n1 - n0):
            m = ms[n]
            for k in range(2):
                wi += 0.5 * (fo[n, k] + fn[n, k]) * (xn[n, k] - xo[n, k])
                vb = 0.5 * (vo[n, k] + vn[n, k])
                vr = ref_a[k] + ref_b[k] * xo[n, k]
                wd += alpha * dt * m * (vb - vr) * vb
                ke += 0.5 * m * vn[n, k] * vn[n, k]
                dv = vn[n, k] - (ref_a[k] + ref_b[k] * xn[n, k])
                kf += 0.5 * m * dv * dv
        part[c, 0] = wi
        part[c, 1] = wd
        part[c, 2] = ke
        part[c, 3] = kf
    wi = 0.0
    wd = 0.0
    ke = 0.0
    kf = 0.0
    for c in range(n_chunks):
        wi += part[c, 0]
        wd += part[c, 1]
        ke += part[c, 2]
        kf += part[c, 3]
    return wi, wd, ke, kf


@njit(cache=True, parallel=True)
def element_dt(x, tri, rho, modulus, out):
    """out[e] = h_e / c_e, the critical step of element e: h_e its smallest altitude
    (2 area / longest edge, current configuration), c_e = sqrt(modulus / rho_e) its
    dilatational wave speed (the same operations as the numpy form it replaced)."""
    for e in prange(tri.shape[0]):
        i0 = tri[e, 0]
        i1 = tri[e, 1]
        i2 = tri[e, 2]
        e0x = x[i1, 0] - x[i0, 0]
        e0y = x[i1, 1] - x[i0, 1]
        e1x = x[i2, 0] - x[i1, 0]
        e1y = x[i2, 1] - x[i1, 1]
        e2x = x[i0, 0] - x[i2, 0]
        e2y = x[i0, 1] - x[i2, 1]
        lmax = max(np.sqrt(e0x * e0x + e0y * e0y), np.sqrt(e1x * e1x + e1y * e1y), np.sqrt(e2x * e2x + e2y * e2y))
        area = 0.5 * abs(e0x * e1y - e0y * e1x)
        h = 2.0 * area / lmax
        out[e] = h / np.sqrt(modulus / rho[e])


@contextmanager
def _threads_for(n_elements: int, threshold: int):
    """Run the kernels on one thread for small meshes (see PARALLEL_MIN_ELEMENTS)."""
    nt = numba.get_num_threads()
    if nt > 1 and n_elements < threshold:
        numba.set_num_threads(1)
        try:
            yield
        finally:
            numba.set_num_threads(nt)
    else:
        yield


@dataclass
class ContactSettings:
    """penalty: eps_n = penalty * E / ((1 - nu^2) h_b) [Pa/m], h_b the mean boundary
    segment length; tangential stiffness eps_t = tangential_ratio * eps_n; friction
    particle-particle and particle-wall; max_depth: deepest accepted penetration as a
    fraction of the master radius."""

    penalty: float = 10.0
    tangential_ratio: float = 1.0
    friction: float = 0.0
    wall_friction: float = 0.0
    max_depth: float = 0.5


@dataclass
class Walls:
    """Rigid lines: point (W,2), unit normal into the domain (W,2), velocity (W,2) [m/s]."""

    point: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    normal: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    velocity: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))

    @staticmethod
    def box(xmin: float, ymin: float, xmax: float, ymax: float, top_velocity: float = 0.0) -> "Walls":
        """bottom, top, left, right; the top wall moves at -top_velocity along y."""
        p = np.array([[0.0, ymin], [0.0, ymax], [xmin, 0.0], [xmax, 0.0]])
        n = np.array([[0.0, 1.0], [0.0, -1.0], [1.0, 0.0], [-1.0, 0.0]])
        v = np.zeros((4, 2))
        v[1, 1] = -top_velocity
        return Walls(p, n, v)


class FemSystem:
    """An assembly of meshed particles with contact, walls or a periodic cell."""

    def __init__(self, mesh: FemMesh, material: Material, contact: ContactSettings | None = None,
                 walls: Walls | None = None, damping: float = 0.0, mass_scaling: float = 1.0,
                 target_dt: float = 0.0, dt_safety: float = 0.8, dt_update_every: int = 100,
                 cell_strain_rate: float = 0.0, regularization: float = 1e-4,
                 locking_reference: bool = False, damping_reference: str = "absolute",
                 parallel_min_elements: int = PARALLEL_MIN_ELEMENTS):
        self.mesh = mesh
        self.material = material
        self.contact = contact or ContactSettings()
        self.walls = walls or Walls()
        self.damping = float(damping)
        if damping_reference not in ("absolute", "affine"):
            raise ScenarioError(f"solver.damping_reference: 'absolute' or 'affine' (got {damping_reference!r})")
        self.damping_reference = damping_reference
        self.parallel_min_elements = int(parallel_min_elements)
        self.dt_safety = float(dt_safety)
        self.dt_update_every = int(dt_update_every)
        self.periodic = mesh.cell is not None
        self.cell0 = np.array(mesh.cell if self.periodic else [0.0, 0.0], dtype=np.float64)
        self.cell_strain_rate = float(cell_strain_rate)
        self.regularization = float(regularization)
        X = mesh.points
        self.X = X.copy()
        (self.grad0, self.A0, self.V0, self.node_ptr, self.node_elem,
         self.node_local) = reference_geometry(X, mesh.triangles)
        self.tri = mesh.triangles
        # int32 copies of the connectivity for the per-step element kernel: index arrays are
        # a large part of its memory traffic (11 % faster on the 400-disk box, same results)
        itype = np.int32 if max(X.shape[0], 3 * self.tri.shape[0]) < 2 ** 31 - 1 else np.int64
        self._tri_i = np.ascontiguousarray(self.tri, dtype=itype)
        self._node_elem_i = self.node_elem.astype(itype)
        self._node_local_i = self.node_local.astype(itype)
        self.mat = material.params(locking_reference)
        self.bnd_particle, self.l0, seg = C.boundary_tables(X, mesh.boundary_nodes, mesh.boundary_ptr)
        E = material.young / (1.0 - material.poisson ** 2)
        self.eps_n = self.contact.penalty * E / float(seg.mean())
        self.eps_t = self.contact.tangential_ratio * self.eps_n
        self.max_depth = self.contact.max_depth * mesh.radius
        self.margin = 0.5 * float(seg.mean())
        # masses (lumped), with optional mass scaling
        rho = np.full(self.tri.shape[0], material.density * float(mass_scaling))
        self.added_mass_fraction = 0.0
        if target_dt > 0.0:
            dte = self._element_dt(X, rho)
            fac = np.maximum(1.0, (target_dt / dte) ** 2)
            m0 = np.sum(rho * self.A0)
            rho = rho * fac
            self.added_mass_fraction = float(np.sum(rho * self.A0) / m0 - 1.0)
        self.rho = rho
        self.mass = np.bincount(self.tri.ravel(), weights=np.repeat(rho * self.A0 / 3.0, 3), minlength=X.shape[0])
        P, Ne = X.shape[0], self.tri.shape[0]
        ng, nk = material.g.size, material.k.size
        NB = mesh.boundary_nodes.size
        W = self.walls.point.shape[0]
        # state
        self.x = X.copy()
        self.v = np.zeros((P, 2))
        self.time = 0.0
        self.step = 0
        self.dt = 0.0
        self.wall_point = self.walls.point.astype(np.float64).copy()
        self.cell = self.cell0.copy()
        self.cell_program = np.array([0.0, 0.0])  # (strain at which the cell unloads, unloading flag)
        self.Qd = np.zeros((Ne, ng, 4))
        self.S = np.zeros((Ne, 4))
        self.QH = np.zeros((P, nk))
        self.tH = np.zeros(P)
        self.slot_code = np.full((NB, C.MAX_SLOTS), -(2 ** 62), dtype=np.int64)
        self.slot_a = np.zeros((NB, C.MAX_SLOTS), dtype=np.int64)
        self.slot_b = np.zeros((NB, C.MAX_SLOTS), dtype=np.int64)
        self.slot_rec = np.zeros((NB, C.MAX_SLOTS, C.NCOL))
        # spare slot buffers written by _evaluate and swapped in by _commit (no per-step
        # allocation of the (NB, MAX_SLOTS, NCOL) records): copy slot_* to keep them
        # (a valid empty table: narrow_phase zeroes only the slots that held a contact)
        self._spare = (np.full((NB, C.MAX_SLOTS), C.EMPTY, dtype=np.int64), np.zeros((NB, C.MAX_SLOTS), dtype=np.int64),
                       np.zeros((NB, C.MAX_SLOTS), dtype=np.int64), np.zeros((NB, C.MAX_SLOTS, C.NCOL)))
        self.kinetic_fluctuation = 0.0
        self.f_int = np.zeros((P, 2))
        self.f_con = np.zeros((P, 2))
        self.wall_force = np.zeros((W, 2))
        self.cell_force = np.zeros(2)
        self.energy = {k: 0.0 for k in ENERGY_KEYS}
        self.stored = 0.0
        self.contact_energy = 0.0
        # work arrays
        self._w = dict(Qd=np.zeros((Ne, ng, 4)), S=np.zeros((Ne, 4)), QH=np.zeros((P, nk)), tH=np.zeros(P),
                       stress=np.zeros((Ne, 4)), Je=np.zeros(Ne), Jn=np.zeros(P), pn=np.zeros(P),
                       fe=np.zeros((Ne, 3, 2)), gx=np.zeros((Ne, 3, 2)), Ae=np.zeros(Ne), we=np.zeros(Ne),
                       bbox=np.zeros((mesh.n_particles, 8)))
        self._prony_dt = -1.0
        with _threads_for(Ne, self.parallel_min_elements):
            self._evaluate(self.x, self.x, 0.0, np.zeros((W, 2)))
        self._commit()
        self.initial_energy = self.stored + self.contact_energy  # e.g. walls placed inside a particle

    # ------------------------------------------------------------------ helpers
    def _wave_modulus(self) -> float:
        m = self.material
        return m.lam + 2.0 * m.mu if m.model == "neohookean" else m.bulk + 4.0 * m.mu / 3.0

    def _element_dt(self, x: np.ndarray, rho: np.ndarray) -> np.ndarray:
        out = np.empty(self.tri.shape[0])
        element_dt(x, self.tri, rho, float(self._wave_modulus()), out)
        return out

    def stable_dt(self) -> float:
        """Critical central-difference step of the current configuration times safety."""
        dte = self._element_dt(self.x, self.rho)
        w2 = (2.0 / dte.min()) ** 2
        mb = self.mass[self.mesh.boundary_nodes]
        # a boundary node is slave of one segment and master of about two slave nodes of
        # the other body, both passes acting: about 8 penalty springs on its mass
        w2c = 8.0 * self.eps_n * self.l0 / mb
        return float(self.dt_safety * 2.0 / np.sqrt(w2 + w2c.max()))

    def _prony(self, dt: float):
        if dt != self._prony_dt:
            m = self.material
            self._ge, self._gc = prony_coefficients(max(dt, 1e-300), m.tau_g) if m.g.size else (np.zeros(0), np.zeros(0))
            self._ke, self._kc = prony_coefficients(max(dt, 1e-300), m.tau_k) if m.k.size else (np.zeros(0), np.zeros(0))
            self._prony_dt = dt
        return self._ge, self._gc, self._ke, self._kc

    def _evaluate(self, x: np.ndarray, x_prev: np.ndarray, dt: float, wall_disp: np.ndarray,
                  dcell: np.ndarray | None = None):
        """Internal and contact forces at x (trial: histories go to the work arrays)."""
        with _threads_for(self.tri.shape[0], self.parallel_min_elements):
            return self._evaluate_kernels(x, x_prev, dt, wall_disp, dcell)

    def _evaluate_kernels(self, x, x_prev, dt, wall_disp, dcell):
        w = self._w
        m = self.material
        ge, gc, ke, kc = self._prony(dt)
        f_int = np.empty_like(x)
        stored, bad = internal_forces(x, self._tri_i, self.grad0, self.A0, self.V0, self.node_ptr, self._node_elem_i,
                                      self._node_local_i, self.mat, m.g, ge, gc, self.Qd, self.S, m.k, ke, kc,
                                      self.QH, self.tH, f_int, w["Qd"], w["S"], w["QH"], w["tH"], w["stress"],
                                      w["Je"], w["Jn"], w["pn"], w["fe"], w["gx"], w["Ae"], w["we"], ENERGY_CHUNKS)
        if bad >= 0:
            raise SimulationError(
                f"step {self.step}: element {bad} of particle {int(self.mesh.element_particle[bad])} is inverted "
                f"(J <= 0): the time/load step is too large, the contact penalty too soft or the mesh too coarse")
        mesh = self.mesh
        C.bounding_boxes(x, mesh.boundary_nodes, mesh.boundary_ptr, w["bbox"])
        ptr, master, shift = C.broad_phase(w["bbox"], self.margin, self.periodic, self.cell[0], self.cell[1])
        code, na, nb, rec = self._spare
        old_ft = self.slot_rec[:, :, C.C_FT]
        over = C.narrow_phase(x, x_prev, mesh.boundary_nodes, mesh.boundary_ptr, self.bnd_particle, self.l0,
                              w["bbox"], ptr, master, shift, self.cell[0], self.cell[1],
                              0.0 if dcell is None else float(dcell[0]), 0.0 if dcell is None else float(dcell[1]),
                              self.wall_point,
                              self.walls.normal, wall_disp, self.eps_n, self.eps_t, self.contact.friction,
                              self.contact.wall_friction, self.margin, self.max_depth, self.slot_code,
                              old_ft, code, na, nb, rec)
        if over > 0:
            raise SimulationError(f"step {self.step}: {over} boundary nodes touch more than {C.MAX_SLOTS} "
                                  "bodies at once: refine the mesh (mesh.n_triangles)")
        f_con = np.empty_like(x)
        wall_force = np.zeros((self.wall_point.shape[0], 2))
        e_con, dfric, nact = C.scatter_contact_forces(mesh.boundary_nodes, code, na, nb, rec, self.l0,
                                                      self.eps_n, self.eps_t, f_con, wall_force)
        cell_force = np.zeros(2)
        if self.periodic:
            used = code != -(2 ** 62)
            sh = np.where(used, code % 9, 4)
            fx = rec[:, :, C.C_FN] * rec[:, :, C.C_NX] + rec[:, :, C.C_FT] * rec[:, :, C.C_TX]
            fy = rec[:, :, C.C_FN] * rec[:, :, C.C_NY] + rec[:, :, C.C_FT] * rec[:, :, C.C_TY]
            cell_force = np.array([np.sum(fx * ((sh % 3) - 1)), np.sum(fy * ((sh // 3) - 1))])
        self._trial = dict(f_int=f_int, f_con=f_con, wall_force=wall_force, cell_force=cell_force,
                           stored=stored, e_con=e_con, dfric=dfric, code=code, na=na, nb=nb, rec=rec)
        return self._trial

    def _commit(self):
        t = self._trial
        w = self._w
        # swap the history buffers instead of copying them (the next evaluation overwrites
        # every entry of the work arrays it reads back; copy them to keep them)
        self.Qd, w["Qd"] = w["Qd"], self.Qd
        self.S, w["S"] = w["S"], self.S
        self.QH, w["QH"] = w["QH"], self.QH
        self.tH, w["tH"] = w["tH"], self.tH
        self.f_int, self.f_con = t["f_int"], t["f_con"]
        self.wall_force, self.cell_force = t["wall_force"], t["cell_force"]
        self.stored, self.contact_energy = t["stored"], t["e_con"]
        if t["code"] is not self.slot_code:  # swap the spare buffers in
            self._spare = (self.slot_code, self.slot_a, self.slot_b, self.slot_rec)
            self.slot_code, self.slot_a, self.slot_b, self.slot_rec = t["code"], t["na"], t["nb"], t["rec"]
        self.energy["frictional"] += t["dfric"]

    def _work_increment(self, x_old, f_int_old, wall_force_old, wall_disp, cell_force_old, dcell):
        t = self._trial
        dx = self.x - x_old
        self.energy["internal_work"] += 0.5 * float(np.sum((f_int_old + t["f_int"]) * dx))
        self.energy["external"] += -0.5 * float(np.sum((wall_force_old + t["wall_force"]) * wall_disp))
        self.energy["external"] += 0.5 * float(np.sum((cell_force_old + t["cell_force"]) * dcell))

    def cell_at(self, time: float) -> np.ndarray:
        """Cell size under the prescribed uniaxial strain: L_y = L_y0 (1 - eps(t)),
        eps rising at cell_strain_rate, and falling back at the same rate after
        :meth:`start_unloading`; L_x fixed (lateral strain zero)."""
        if not self.periodic:
            return self.cell
        r = self.cell_strain_rate
        if self.cell_program[1] > 0.5:
            t_turn = self.cell_program[0] / r if r > 0 else 0.0
            eps = max(0.0, self.cell_program[0] - r * (time - t_turn))
        else:
            eps = r * time
        return np.array([self.cell0[0], self.cell0[1] * (1.0 - eps)])

    def start_unloading(self):
        """Reverse the cell strain rate from now on."""
        self.cell_program[:] = (self.cell_strain(), 1.0)

    def cell_strain(self) -> float:
        return float(1.0 - self.cell[1] / self.cell0[1]) if self.periodic else 0.0

    def _move_walls(self, dt):
        d = self.walls.velocity * dt
        self.wall_point = self.wall_point + d
        return d

    # ------------------------------------------------------------------ explicit
    def reference_velocity(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """(a, b) of the damping reference field v_ref[n, k] = a[k] + b[k] x[n, k].

        ``absolute``: zero (damping of the absolute velocity, C = alpha M).  ``affine``: the
        homogeneous deformation imposed by the boundaries -- along each axis with two
        opposite walls the velocity interpolated linearly between them, in a periodic cell
        x_k (dL_k/dt)/L_k.  Damping the absolute velocity resists the imposed affine flow
        itself: a drag body force alpha rho v whose resultant on a box compressed at wall
        speed V is alpha rho phi V H / 2 per unit width, proportional to V (at the neo-Hookean
        study's alpha = 35 1/s with mass scaling it exceeds the stress at jamming, so the
        stress-packing curve depends on the wall speed).  The affine flow of a box
        compressed at constant wall speed has zero acceleration, so damping only the
        departure from it removes the kinetic energy of the non-affine motion
        (rearrangements, vibrations) without a rate-dependent stress."""
        a = np.zeros(2)
        b = np.zeros(2)
        if self.damping_reference != "affine" or dt <= 0.0:
            return a, b
        if self.periodic:
            r = self.cell_strain_rate
            if r > 0.0:
                L1 = self.cell_at(self.time + dt)
                b[:] = (L1 - self.cell) / (dt * self.cell)
            return a, b
        n = self.walls.normal
        for k in range(2):
            sel = np.nonzero(np.abs(n[:, k]) > 0.5)[0]
            if sel.size < 2:
                continue
            lo = sel[np.argmin(self.wall_point[sel, k])]
            hi = sel[np.argmax(self.wall_point[sel, k])]
            x0, x1 = self.wall_point[lo, k], self.wall_point[hi, k]
            if x1 <= x0:
                continue
            v0, v1 = self.walls.velocity[lo, k], self.walls.velocity[hi, k]
            b[k] = (v1 - v0) / (x1 - x0)
            a[k] = v0 - b[k] * x0
        return a, b

    def explicit_step(self):
        """One central-difference step (see the module docstring)."""
        with _threads_for(self.tri.shape[0], self.parallel_min_elements):
            self._explicit_step()

    def _explicit_step(self):
        if self.dt == 0.0 or (self.dt_update_every > 0 and self.step % self.dt_update_every == 0):
            self.dt = self.stable_dt()
        dt = self.dt
        a = self.damping
        ra, rb = self.reference_velocity(dt)
        v_old = self.v
        x_old = self.x
        v_new = np.empty_like(v_old)
        x_new = np.empty_like(x_old)
        explicit_update(x_old, v_old, self.f_int, self.f_con, self.mass, dt, a, ra, rb, x_new, v_new)
        self.x = x_new
        wall_disp = self._move_walls(dt)
        cell_old = self.cell
        self.cell = self.cell_at(self.time + dt)
        fi, fw, fc = self.f_int, self.wall_force, self.cell_force
        self._evaluate(self.x, x_old, dt, wall_disp, self.cell - cell_old)
        self.v = v_new
        self._commit()
        t = self._trial
        wi, wd, ke, kf = step_energies(x_old, x_new, v_old, v_new, fi, t["f_int"], self.mass, dt, a, ra, rb,
                                       ENERGY_CHUNKS)
        self.energy["damping"] += wd
        self.energy["internal_work"] += wi
        dcell = self.cell - cell_old
        self.energy["external"] += -0.5 * float(np.sum((fw + t["wall_force"]) * wall_disp))
        self.energy["external"] += 0.5 * float(np.sum((fc + t["cell_force"]) * dcell))
        self.kinetic_fluctuation = kf
        self.time += dt
        self.step += 1
        if not np.isfinite(ke) or not np.isfinite(self.stored):
            raise SimulationError(f"step {self.step}: the explicit solution diverged (non-finite energy); "
                                  "lower solver.dt_safety or raise the damping")

    def kinetic_energy(self) -> float:
        return 0.5 * float(np.sum(self.mass[:, None] * self.v * self.v))

    # ------------------------------------------------------------------ implicit
    def implicit_step(self, dt: float, max_iter: int = 40, tol: float = 1e-7, max_cuts: int = 8):
        """One quasi-static load step of duration dt (cut in halves on non-convergence)."""
        with _threads_for(self.tri.shape[0], self.parallel_min_elements):
            self._implicit_step(dt, max_iter, tol, max_cuts)

    def _implicit_step(self, dt: float, max_iter: int, tol: float, max_cuts: int):
        remaining = dt
        cuts = 0
        h = dt
        while remaining > 1e-14 * dt:
            h = min(h, remaining)
            try:
                self._newton(h, max_iter, tol)
                remaining -= h
            except SimulationError:
                cuts += 1
                if cuts > max_cuts:
                    raise SimulationError(
                        f"step {self.step}: Newton-Raphson did not converge after {max_cuts} step cuts "
                        f"(load step {dt:.3g} s cut to {h:.3g} s); lower solver.load_step or raise "
                        "contact.penalty") from None
                h *= 0.5
        self.step += 1

    def _newton(self, dt: float, max_iter: int, tol: float):
        x_n = self.x.copy()
        slots = (self.slot_code.copy(), self.slot_a.copy(), self.slot_b.copy(), self.slot_rec.copy())
        wall_old = self.wall_point.copy()
        cell_old = self.cell.copy()
        wall_disp = self._move_walls(dt)
        self.cell = self.cell_at(self.time + dt)
        x = x_n.copy()
        if self.periodic:  # affine predictor of the cell deformation
            sc = self.cell / cell_old
            x = x * sc[None, :]
        else:  # affine predictor between opposite walls that moved
            n = self.walls.normal
            for k in range(2):
                sel = np.abs(n[:, k]) > 0.5
                if sel.sum() < 2:
                    continue
                lo0, hi0 = wall_old[sel, k].min(), wall_old[sel, k].max()
                lo1, hi1 = self.wall_point[sel, k].min(), self.wall_point[sel, k].max()
                if (lo1, hi1) != (lo0, hi0) and hi0 > lo0:
                    x[:, k] = lo1 + (x[:, k] - lo0) * (hi1 - lo1) / (hi0 - lo0)
        creg = self.regularization * self.material.mu
        ndof = x.size
        x_pred = x.copy()

        def residual(xx):
            try:
                t = self._evaluate(xx, x_n, dt, wall_disp, self.cell - cell_old)
            except SimulationError:
                return None, None
            r = (t["f_int"] - t["f_con"] + creg * (xx - x_pred)).ravel()
            return r, t

        def fail(msg):
            self.x = x_n
            self.wall_point = wall_old
            self.cell = cell_old
            self.slot_code, self.slot_a, self.slot_b, self.slot_rec = slots
            raise SimulationError(msg)

        r, t = residual(x)
        if r is None:
            fail(f"step {self.step}: inverted element in the predictor")
        scale = max(float(np.abs(t["f_int"]).max()), float(np.abs(t["f_con"]).max()), 1e-12 * self.material.mu)
        for it in range(max_iter):
            rn = float(np.linalg.norm(r))
            if rn <= tol * max(scale, 1e-30) * np.sqrt(ndof) and it > 0:
                break
            m = self.material
            ge, gc, ke, kc = self._prony(dt)
            w = self._w
            rows, cols, vals = tangent_coo(x, self.tri, self.grad0, self.A0, self.V0, self.node_ptr,
                                           self.node_elem, self.node_local, self.mat, m.g, ge, gc, self.Qd,
                                           self.S, m.k, ke, kc, self.QH, self.tH, w["Ae"], w["gx"], w["pn"],
                                           w["Jn"])
            cr, cc, cv = C.contact_tangent_coo(x, self.mesh.boundary_nodes, t["code"], t["na"], t["nb"], t["rec"],
                                               self.l0, self.eps_n, self.eps_t, self.contact.friction,
                                               self.contact.wall_friction)
            K = sp.coo_matrix((np.concatenate([vals, cv]), (np.concatenate([rows, cr]), np.concatenate([cols, cc]))),
                              shape=(ndof, ndof)).tocsc()
            K = K + sp.identity(ndof, format="csc") * creg
            try:
                d = spla.spsolve(K, -r, permc_spec="MMD_AT_PLUS_A")
            except RuntimeError:
                fail(f"step {self.step}: singular tangent")
            if not np.all(np.isfinite(d)):
                fail(f"step {self.step}: singular tangent (non-finite Newton update)")
            d = d.reshape(-1, 2)
            xt, rt, tt = self._line_search(residual, x, r, d)
            if rt is None:
                fail(f"step {self.step}: inverted element in every line-search trial")
            x, r, t = xt, rt, tt
            scale = max(scale, float(np.abs(t["f_int"]).max()))
        else:
            fail(f"step {self.step}: no convergence in {max_iter} Newton iterations")
        # converged: commit
        fi, fw, fc = self.f_int, self.wall_force, self.cell_force
        self.x = x
        self._commit()
        self._work_increment(x_n, fi, fw, wall_disp, fc, self.cell - cell_old)
        self.energy["damping"] += creg * float(np.sum((x - x_pred) * (x - x_n)))
        self.time += dt

    @staticmethod
    def _line_search(residual, x, r, d, max_trials: int = 8):
        """Line search on g(alpha) = d . R(x + alpha d) (Crisfield): accept the full
        Newton step unless it overshoots (g(1) > 0.5 |g(0)|) or more than doubles |R| (a
        jump in the contact set); then find the root of g by Illinois regula falsi in
        [0, alpha]; inverted trials halve alpha."""
        dv = d.ravel()
        g0 = float(dv @ r)
        r0 = np.linalg.norm(r)
        a_lo, g_lo = 0.0, g0
        a_hi, g_hi = 1.0, None
        alpha = 1.0
        best = (None, None, None)
        side = 0
        for _ in range(max_trials):
            xt = x + alpha * d
            rt, tt = residual(xt)
            if rt is None:
                a_hi, g_hi = alpha, None
                alpha = 0.5 * (a_lo + alpha)
                continue
            best = (xt, rt, tt)
            g = float(dv @ rt)
            grow = np.linalg.norm(rt) > 2.0 * r0
            if not grow and (g0 >= 0.0 or abs(g) <= 0.5 * abs(g0) or (g < 0.0 and alpha == 1.0)):
                return xt, rt, tt
            if g > 0.0 or grow:
                a_hi, g_hi = alpha, g
                if side == 1:
                    g_lo *= 0.5
                side = 1
            else:
                a_lo, g_lo = alpha, g
                if side == -1 and g_hi is not None:
                    g_hi *= 0.5
                side = -1
            if g_hi is None:
                alpha = 0.5 * (a_lo + a_hi)
            else:
                alpha = a_lo - g_lo * (a_hi - a_lo) / (g_hi - g_lo)
        if best[0] is not None:  # re-evaluate so that the work arrays match the point
            rt, tt = residual(best[0])
            return best[0], rt, tt
        return best

    # ------------------------------------------------------------------ outputs
    def energies(self) -> dict[str, float]:
        e = dict(self.energy)
        e["stored"] = self.stored
        e["contact"] = self.contact_energy
        e["kinetic"] = self.kinetic_energy()
        e["kinetic_fluctuation"] = self.kinetic_fluctuation  # relative to the damping reference field
        e["viscous"] = e["internal_work"] - self.stored
        e["balance_error"] = e["external"] + self.initial_energy - (e["internal_work"] + e["contact"] + e["kinetic"]
                                                                    + e["frictional"] + e["damping"])
        return e

    def particle_table(self) -> np.ndarray:
        """(Np,5): area, centroid x, y, x- and y-projection lengths."""
        out = np.zeros((self.mesh.n_particles, 5))
        particle_geometry(self.x, self.mesh.boundary_nodes, self.mesh.boundary_ptr, out)
        return out

    def element_stress(self) -> np.ndarray:
        """(E,4) Cauchy stress sigma_xx, sigma_yy, sigma_xy, sigma_zz of the last evaluation."""
        return self._w["stress"].copy()

    def contacts(self):
        """Particle-particle contacts: (pairs (M,2), length (M,), contacts per particle (Np,)).

        A pair is in contact when a boundary node of either touches the other (in a
        periodic cell, each image is a distinct neighbour: the pair key holds the image
        shift, mirrored when the roles swap); its length is the mean over the two passes
        of the tributary lengths of the touching nodes.  A particle touching its own
        image counts that contact at both ends (a square-lattice disk has 4)."""
        code = self.slot_code
        used = (code != -(2 ** 62)) & (code >= 0)
        slave = np.broadcast_to(self.bnd_particle[:, None], code.shape)[used]
        mast = code[used] // 9
        sh = code[used] % 9
        l = np.broadcast_to(self.l0[:, None], code.shape)[used]
        swap = (slave > mast) | ((slave == mast) & (sh > 8 - sh))
        lo, hi = np.where(swap, mast, slave), np.where(swap, slave, mast)
        sh = np.where(swap, 8 - sh, sh)
        npart = self.mesh.n_particles
        key = (lo * npart + hi) * 9 + sh
        uk, inv = np.unique(key, return_inverse=True)
        length = np.bincount(inv, weights=l) * 0.5
        pairs = np.column_stack([(uk // 9) // npart, (uk // 9) % npart])
        per = np.bincount(pairs.ravel(), minlength=npart)
        return pairs, length, per

    def wall_contacts(self) -> np.ndarray:
        """Wall contacts per particle (nodes of particle p touching wall w count once)."""
        code = self.slot_code
        used = (code != -(2 ** 62)) & (code < 0)
        slave = np.broadcast_to(self.bnd_particle[:, None], code.shape)[used]
        k = np.unique(np.column_stack([slave, -code[used] - 1]), axis=0)
        return np.bincount(k[:, 0], minlength=self.mesh.n_particles) if k.size else np.zeros(self.mesh.n_particles, int)

    def container_area(self) -> float:
        if self.periodic:
            return float(self.cell[0] * self.cell[1])
        wp = self.wall_point
        n = self.walls.normal
        ys = wp[np.abs(n[:, 1]) > 0.5, 1]
        xs = wp[np.abs(n[:, 0]) > 0.5, 0]
        if ys.size < 2 or xs.size < 2:
            return float("nan")
        return float((ys.max() - ys.min()) * (xs.max() - xs.min()))

    def packing_fraction(self) -> float:
        area = np.empty(self.mesh.n_particles)
        particle_areas(self.x, self.mesh.boundary_nodes, self.mesh.boundary_ptr, area)
        return float(area.sum() / self.container_area())
