"""The FEM assembly: what is fixed once built, and the forces, tangent and energies of a
state.  No time stepping here (:mod:`~grainpress.fem.explicit`, :mod:`~grainpress.fem.implicit`).

:class:`FemAssembly` owns the mesh, the material, the contact parameters, the walls'
geometry and the periodic cell's program, the reference geometry tables, the lumped
masses (with optional mass scaling) and the work arrays of the kernels.  Its state, what
changes from step to step, is a :class:`~grainpress.fem.state.FemState` passed in.

* :meth:`FemAssembly.evaluate`: internal forces (elements.internal_forces) and contact
  forces (contact broad/narrow phase, scatter) at a trial configuration; the trial
  histories go to the work arrays; :meth:`FemAssembly.commit` makes the last evaluation
  the state (swapping buffers, no copies);
* :meth:`FemAssembly.tangent`: the consistent tangent (elements.tangent_coo +
  contact.contact_tangent_coo) as a CSC matrix;
* :meth:`FemAssembly.stable_dt`: the critical central-difference step;
* the prescribed boundary motion (:meth:`~FemAssembly.move_walls`, :meth:`~FemAssembly.cell_at`);
* :meth:`FemAssembly.energies`.

Stable step: dt = safety * 2 / sqrt(max_e (2 c_e / h_e)^2 + max_s 8 k_s / m_s), c_e the
dilatational wave speed (lambda + 2 mu)/rho_e, h_e the smallest altitude of element e
(current configuration, recomputed every ``dt_update_every`` steps), and the contact term
8 eps_n l_s / m_s of a boundary node (slave of one segment and master of about two slave
nodes of the other body, both passes acting; with 2 eps_n l_s / m_s two frictionless
disks in contact gained energy, a contact instability found by the energy-balance test).
Optional mass scaling: a factor on every density and/or a target step below which
element densities are raised to reach it (the added mass is reported).

Threads: below ``parallel_min_elements`` elements the kernels run on one thread (a
parallel region on the shared 2-core machine waits for the second core, ~0.6-1.4 ms per
call, far more than the work of a small mesh); results are bitwise the same either way.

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
from numba import njit, prange

from ..errors import SimulationError
from . import contact as C
from .elements import internal_forces, reference_geometry, tangent_coo
from .materials import Material, prony_coefficients
from .mesh import FemMesh
from .state import FemState

#: below this many elements the kernels run on one thread: a parallel region on the shared
#: 2-core machine waits for the second core (measured ~0.6 ms per call for 196 elements with
#: 2 threads against 15 us with 1), far more than the work.
PARALLEL_MIN_ELEMENTS = 20000

#: number of node/element chunks of the parallel energy sums (step_energies, internal_forces):
#: fixed, so that the order of the floating-point additions, and hence the result, does not
#: depend on the thread count
ENERGY_CHUNKS = 64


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
def threads_for(n_elements: int, threshold: int):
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


class FemAssembly:
    """An assembly of meshed particles with contact, walls or a periodic cell.

    ``walls`` gives the walls' initial points, normals and initial velocities (the state
    holds the current points and velocities); ``cell_strain_rate`` the periodic cell's
    compression rate along y."""

    def __init__(self, mesh: FemMesh, material: Material, contact: ContactSettings | None = None,
                 walls: Walls | None = None, mass_scaling: float = 1.0, target_dt: float = 0.0,
                 cell_strain_rate: float = 0.0, locking_reference: bool = False,
                 parallel_min_elements: int = PARALLEL_MIN_ELEMENTS):
        self.mesh = mesh
        self.material = material
        self.contact = contact or ContactSettings()
        self.walls = walls or Walls()
        self.parallel_min_elements = int(parallel_min_elements)
        self.periodic = mesh.cell is not None
        self.cell0 = np.array(mesh.cell if self.periodic else [0.0, 0.0], dtype=np.float64)
        self.cell_strain_rate = float(cell_strain_rate)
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
            dte = self.element_dt(X, rho)
            fac = np.maximum(1.0, (target_dt / dte) ** 2)
            m0 = np.sum(rho * self.A0)
            rho = rho * fac
            self.added_mass_fraction = float(np.sum(rho * self.A0) / m0 - 1.0)
        self.rho = rho
        self.mass = np.bincount(self.tri.ravel(), weights=np.repeat(rho * self.A0 / 3.0, 3), minlength=X.shape[0])
        P, Ne = X.shape[0], self.tri.shape[0]
        ng, nk = material.g.size, material.k.size
        NB = mesh.boundary_nodes.size
        # spare slot buffers written by evaluate and swapped in by commit (no per-step
        # allocation of the (NB, MAX_SLOTS, NCOL) records): copy the state's slots to keep
        # them (a valid empty table: narrow_phase zeroes only the slots that held a contact)
        self._spare = (np.full((NB, C.MAX_SLOTS), C.EMPTY, dtype=np.int64), np.zeros((NB, C.MAX_SLOTS), dtype=np.int64),
                       np.zeros((NB, C.MAX_SLOTS), dtype=np.int64), np.zeros((NB, C.MAX_SLOTS, C.NCOL)))
        #: work arrays of the kernels: the trial histories (Qd, S, QH, tH, swapped with the
        #: state's by commit) and the outputs of the last evaluation (stress (E,4) Cauchy
        #: xx yy xy zz, Je (E,) element and Jn (P,) nodal volume ratios, pn (P,) nodal
        #: pressures, Ae (E,) current areas, ...)
        self.work = dict(Qd=np.zeros((Ne, ng, 4)), S=np.zeros((Ne, 4)), QH=np.zeros((P, nk)), tH=np.zeros(P),
                         stress=np.zeros((Ne, 4)), Je=np.zeros(Ne), Jn=np.zeros(P), pn=np.zeros(P),
                         fe=np.zeros((Ne, 3, 2)), gx=np.zeros((Ne, 3, 2)), Ae=np.zeros(Ne), we=np.zeros(Ne),
                         bbox=np.zeros((mesh.n_particles, 8)))
        #: the last evaluation (see :meth:`evaluate`)
        self.trial: dict | None = None
        self._prony_dt = -1.0

    @property
    def n_elements(self) -> int:
        return int(self.tri.shape[0])

    def threads(self):
        """Context: the kernels on one thread below ``parallel_min_elements`` elements."""
        return threads_for(self.tri.shape[0], self.parallel_min_elements)

    def initial_state(self) -> FemState:
        """The state at rest in the reference configuration, its forces evaluated and
        committed; its stored + contact energy is the initial energy of the balance."""
        m = self.material
        state = FemState.allocate(self.X, self.tri.shape[0], m.g.size, m.k.size, self.mesh.boundary_nodes.size,
                                  self.walls.point, self.walls.velocity, self.cell0)
        W = self.walls.point.shape[0]
        with self.threads():
            self.evaluate(state, state.kinematics.x, state.kinematics.x, 0.0, np.zeros((W, 2)))
        self.commit(state)
        e = state.energy
        e.initial_energy = e.stored + e.contact_energy  # e.g. walls placed inside a particle
        return state

    # ------------------------------------------------------------------ stable step
    def wave_modulus(self) -> float:
        m = self.material
        return m.lam + 2.0 * m.mu if m.model == "neohookean" else m.bulk + 4.0 * m.mu / 3.0

    def element_dt(self, x: np.ndarray, rho: np.ndarray) -> np.ndarray:
        out = np.empty(self.tri.shape[0])
        element_dt(x, self.tri, rho, float(self.wave_modulus()), out)
        return out

    def stable_dt(self, x: np.ndarray, safety: float) -> float:
        """Critical central-difference step of configuration x times safety."""
        dte = self.element_dt(x, self.rho)
        w2 = (2.0 / dte.min()) ** 2
        mb = self.mass[self.mesh.boundary_nodes]
        # a boundary node is slave of one segment and master of about two slave nodes of
        # the other body, both passes acting: about 8 penalty springs on its mass
        w2c = 8.0 * self.eps_n * self.l0 / mb
        return float(safety * 2.0 / np.sqrt(w2 + w2c.max()))

    # ------------------------------------------------------------------ forces
    def prony(self, dt: float):
        """(ge, gc, ke, kc): the Prony recursion coefficients of a step dt (cached)."""
        if dt != self._prony_dt:
            m = self.material
            self._ge, self._gc = prony_coefficients(max(dt, 1e-300), m.tau_g) if m.g.size else (np.zeros(0), np.zeros(0))
            self._ke, self._kc = prony_coefficients(max(dt, 1e-300), m.tau_k) if m.k.size else (np.zeros(0), np.zeros(0))
            self._prony_dt = dt
        return self._ge, self._gc, self._ke, self._kc

    def evaluate(self, state: FemState, x: np.ndarray, x_prev: np.ndarray, dt: float, wall_disp: np.ndarray,
                 dcell: np.ndarray | None = None) -> dict:
        """Internal and contact forces at x, x_prev the committed configuration, over a
        step dt in which the walls moved by wall_disp and the cell by dcell (trial:
        histories go to the work arrays, the state is not changed).  Returns (and keeps as
        :attr:`trial`) a dict: f_int, f_con (P,2), wall_force (W,2), cell_force (2,),
        stored, e_con (contact energy), dfric (frictional work), and the trial contact
        slots code, na, nb, rec."""
        with self.threads():
            return self._evaluate_kernels(state, x, x_prev, dt, wall_disp, dcell)

    def _evaluate_kernels(self, state, x, x_prev, dt, wall_disp, dcell):
        w = self.work
        m = self.material
        h, cs, bd = state.history, state.contact, state.boundary
        ge, gc, ke, kc = self.prony(dt)
        f_int = np.empty_like(x)
        stored, bad = internal_forces(x, self._tri_i, self.grad0, self.A0, self.V0, self.node_ptr, self._node_elem_i,
                                      self._node_local_i, self.mat, m.g, ge, gc, h.Qd, h.S, m.k, ke, kc,
                                      h.QH, h.tH, f_int, w["Qd"], w["S"], w["QH"], w["tH"], w["stress"],
                                      w["Je"], w["Jn"], w["pn"], w["fe"], w["gx"], w["Ae"], w["we"], ENERGY_CHUNKS)
        if bad >= 0:
            raise SimulationError(
                f"step {state.clock.step}: element {bad} of particle {int(self.mesh.element_particle[bad])} is "
                f"inverted (J <= 0): the time/load step is too large, the contact penalty too soft or the mesh too "
                f"coarse")
        mesh = self.mesh
        C.bounding_boxes(x, mesh.boundary_nodes, mesh.boundary_ptr, w["bbox"])
        ptr, master, shift = C.broad_phase(w["bbox"], self.margin, self.periodic, bd.cell[0], bd.cell[1])
        code, na, nb, rec = self._spare
        old_ft = cs.slot_rec[:, :, C.C_FT]
        over = C.narrow_phase(x, x_prev, mesh.boundary_nodes, mesh.boundary_ptr, self.bnd_particle, self.l0,
                              w["bbox"], ptr, master, shift, bd.cell[0], bd.cell[1],
                              0.0 if dcell is None else float(dcell[0]), 0.0 if dcell is None else float(dcell[1]),
                              bd.wall_point,
                              self.walls.normal, wall_disp, self.eps_n, self.eps_t, self.contact.friction,
                              self.contact.wall_friction, self.margin, self.max_depth, cs.slot_code,
                              old_ft, code, na, nb, rec)
        if over > 0:
            raise SimulationError(f"step {state.clock.step}: {over} boundary nodes touch more than {C.MAX_SLOTS} "
                                  "bodies at once: refine the mesh (mesh.n_triangles)")
        f_con = np.empty_like(x)
        wall_force = np.zeros((bd.wall_point.shape[0], 2))
        e_con, dfric, nact = C.scatter_contact_forces(mesh.boundary_nodes, code, na, nb, rec, self.l0,
                                                      self.eps_n, self.eps_t, f_con, wall_force)
        cell_force = np.zeros(2)
        if self.periodic:
            used = code != C.EMPTY
            sh = np.where(used, code % 9, 4)
            fx = rec[:, :, C.C_FN] * rec[:, :, C.C_NX] + rec[:, :, C.C_FT] * rec[:, :, C.C_TX]
            fy = rec[:, :, C.C_FN] * rec[:, :, C.C_NY] + rec[:, :, C.C_FT] * rec[:, :, C.C_TY]
            cell_force = np.array([np.sum(fx * ((sh % 3) - 1)), np.sum(fy * ((sh // 3) - 1))])
        self.trial = dict(f_int=f_int, f_con=f_con, wall_force=wall_force, cell_force=cell_force,
                          stored=stored, e_con=e_con, dfric=dfric, code=code, na=na, nb=nb, rec=rec)
        return self.trial

    def commit(self, state: FemState) -> None:
        """Make the last evaluation the state: histories, forces, stored and contact
        energies, contact slots; its frictional work is added."""
        t = self.trial
        w = self.work
        h, cs, fo, en = state.history, state.contact, state.forces, state.energy
        # swap the history buffers instead of copying them (the next evaluation overwrites
        # every entry of the work arrays it reads back; copy them to keep them)
        h.Qd, w["Qd"] = w["Qd"], h.Qd
        h.S, w["S"] = w["S"], h.S
        h.QH, w["QH"] = w["QH"], h.QH
        h.tH, w["tH"] = w["tH"], h.tH
        fo.f_int, fo.f_con = t["f_int"], t["f_con"]
        fo.wall_force, fo.cell_force = t["wall_force"], t["cell_force"]
        en.stored, en.contact_energy = t["stored"], t["e_con"]
        if t["code"] is not cs.slot_code:  # swap the spare buffers in
            self._spare = (cs.slot_code, cs.slot_a, cs.slot_b, cs.slot_rec)
            cs.slot_code, cs.slot_a, cs.slot_b, cs.slot_rec = t["code"], t["na"], t["nb"], t["rec"]
        en.energy_frictional += t["dfric"]

    def work_increment(self, state: FemState, x_old, f_int_old, wall_force_old, wall_disp, cell_force_old,
                       dcell) -> None:
        """Trapezoidal internal and external work from (x_old, the old forces) to the
        state's x and the last evaluation's forces."""
        t = self.trial
        en = state.energy
        dx = state.kinematics.x - x_old
        en.energy_internal_work += 0.5 * float(np.sum((f_int_old + t["f_int"]) * dx))
        en.energy_external += -0.5 * float(np.sum((wall_force_old + t["wall_force"]) * wall_disp))
        en.energy_external += 0.5 * float(np.sum((cell_force_old + t["cell_force"]) * dcell))

    def tangent(self, state: FemState, x: np.ndarray, trial: dict, dt: float) -> sp.csc_matrix:
        """Consistent tangent dR/dx (elements + contact) at x, the configuration of the
        last evaluation ``trial`` (whose work arrays the element tangent reads)."""
        m = self.material
        h = state.history
        ge, gc, ke, kc = self.prony(dt)
        w = self.work
        ndof = x.size
        rows, cols, vals = tangent_coo(x, self.tri, self.grad0, self.A0, self.V0, self.node_ptr,
                                       self.node_elem, self.node_local, self.mat, m.g, ge, gc, h.Qd,
                                       h.S, m.k, ke, kc, h.QH, h.tH, w["Ae"], w["gx"], w["pn"],
                                       w["Jn"])
        cr, cc, cv = C.contact_tangent_coo(x, self.mesh.boundary_nodes, trial["code"], trial["na"], trial["nb"],
                                           trial["rec"], self.l0, self.eps_n, self.eps_t, self.contact.friction,
                                           self.contact.wall_friction)
        return sp.coo_matrix((np.concatenate([vals, cv]), (np.concatenate([rows, cr]), np.concatenate([cols, cc]))),
                             shape=(ndof, ndof)).tocsc()

    # ------------------------------------------------------------------ prescribed boundary motion
    def move_walls(self, state: FemState, dt: float) -> np.ndarray:
        """Move the walls over dt at their velocities; returns the displacement (W,2)."""
        bd = state.boundary
        d = bd.wall_velocity * dt
        bd.wall_point = bd.wall_point + d
        return d

    def cell_at(self, state: FemState, time: float) -> np.ndarray:
        """Cell size under the prescribed uniaxial strain: L_y = L_y0 (1 - eps(t)),
        eps rising at cell_strain_rate, and falling back at the same rate after
        :meth:`start_unloading`; L_x fixed (lateral strain zero)."""
        bd = state.boundary
        if not self.periodic:
            return bd.cell
        r = self.cell_strain_rate
        if bd.cell_program[1] > 0.5:
            t_turn = bd.cell_program[0] / r if r > 0 else 0.0
            eps = max(0.0, bd.cell_program[0] - r * (time - t_turn))
        else:
            eps = r * time
        return np.array([self.cell0[0], self.cell0[1] * (1.0 - eps)])

    def start_unloading(self, state: FemState) -> None:
        """Reverse the cell strain rate from now on."""
        state.boundary.cell_program[:] = (self.cell_strain(state), 1.0)

    def cell_strain(self, state: FemState) -> float:
        return float(1.0 - state.boundary.cell[1] / self.cell0[1]) if self.periodic else 0.0

    # ------------------------------------------------------------------ energies
    def kinetic_energy(self, state: FemState) -> float:
        v = state.kinematics.v
        return 0.5 * float(np.sum(self.mass[:, None] * v * v))

    def energies(self, state: FemState) -> dict[str, float]:
        en = state.energy
        e = {"external": en.energy_external, "internal_work": en.energy_internal_work,
             "frictional": en.energy_frictional, "damping": en.energy_damping}
        e["stored"] = en.stored
        e["contact"] = en.contact_energy
        e["kinetic"] = self.kinetic_energy(state) + en.kinetic_added
        e["kinetic_fluctuation"] = en.kinetic_fluctuation  # relative to the damping reference field
        e["viscous"] = e["internal_work"] - en.stored
        e["balance_error"] = e["external"] + en.initial_energy - (e["internal_work"] + e["contact"] + e["kinetic"]
                                                                  + e["frictional"] + e["damping"])
        return e
