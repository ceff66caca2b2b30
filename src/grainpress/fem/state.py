"""The state of the FEM assembly: everything a step reads and writes, as data.

The assembly (:class:`~grainpress.fem.system.FemAssembly`: mesh, material, contact
parameters, masses) is fixed once built; what changes from step to step lives here, in
:class:`FemState`, grouped by role.  Shapes: P nodes, E elements, NB boundary (slave)
nodes, S = :data:`~grainpress.fem.contact.MAX_SLOTS` contact slots per slave node, W walls,
ng / nk shear / bulk Prony terms of the material (0 for the hyperelastic models).

The checkpoint is derived from the dataclass fields (:meth:`FemState.to_checkpoint`):
one flat entry per field, named by the field (the names are unique over the groups), and
:data:`VERSION_KEY` = :data:`STATE_VERSION`.  Change :data:`STATE_VERSION` whenever a field
is added, removed or changes meaning; :meth:`FemState.load_checkpoint` refuses a
checkpoint of another version (or one written before the version number, version 0).
"""

from __future__ import annotations

import dataclasses
import typing
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import ScenarioError
from . import contact as C

#: version of the checkpoint layout below (1: the first with a version; the checkpoints
#: before it, without one, are version 0; 2: Energies.kinetic_added)
STATE_VERSION = 2
VERSION_KEY = "fem_state_version"


@dataclass
class Kinematics:
    """Nodes.  x (P,2): current positions [m]; v (P,2): velocities [m/s] (explicit: the
    mid-step velocity v(n-1/2) of the last step; implicit: unused, zero)."""

    x: np.ndarray
    v: np.ndarray


@dataclass
class ElementHistory:
    """Internal variables of the finite linear viscoelastic material (``abaqus`` with
    Prony terms; zero-sized or unused for the hyperelastic models), at the last committed
    step.  Qd (E,ng,4): shear Prony internal stresses (xx, yy, xy, zz, pulled back to the
    isochoric reference); S (E,4): the pulled-back instantaneous deviatoric stress their
    recursion starts from; QH (P,nk): bulk Prony internal hydrostatic Kirchhoff stresses
    at the nodes (average nodal pressure); tH (P,): the instantaneous hydrostatic Kirchhoff
    stress tau0^H at the nodes."""

    Qd: np.ndarray
    S: np.ndarray
    QH: np.ndarray
    tH: np.ndarray


@dataclass
class ContactHistory:
    """Contact slots of the slave boundary nodes (see :mod:`~grainpress.fem.contact`),
    the tangential (stick) history of friction.  slot_code (NB,S) int64: master code
    (particle q and image shift s: q*9 + s; wall w: -(w+1); empty: :data:`contact.EMPTY`);
    slot_a, slot_b (NB,S) int64: nodes of the master segment; slot_rec (NB,S,NCOL):
    the slot records (contact.C_* columns: xi, gap, forces, normal, tangent...)."""

    slot_code: np.ndarray
    slot_a: np.ndarray
    slot_b: np.ndarray
    slot_rec: np.ndarray


@dataclass
class Boundary:
    """Walls and periodic cell.  wall_point (W,2): a point of each wall [m] (moves with
    it); wall_velocity (W,2) [m/s] (the loading wall's is reversed for unloading); cell
    (2,): periodic cell size L_x, L_y [m] (zeros without a cell); cell_program (2,): (cell
    strain at which the cell unloads, unloading flag 0/1)."""

    wall_point: np.ndarray
    wall_velocity: np.ndarray
    cell: np.ndarray
    cell_program: np.ndarray


@dataclass
class Forces:
    """Forces of the last committed configuration [N/m]: f_int (P,2) internal nodal
    forces, f_con (P,2) contact nodal forces, wall_force (W,2) the contact force on each
    wall, cell_force (2,) the force on the periodic cell's boundaries along x and y."""

    f_int: np.ndarray
    f_con: np.ndarray
    wall_force: np.ndarray
    cell_force: np.ndarray


@dataclass
class Clock:
    """time [s], step (steps done; implicit: load steps), dt (explicit: the current
    stable step, 0 before the first; implicit: unused) [s]."""

    time: float = 0.0
    step: int = 0
    dt: float = 0.0


@dataclass
class Energies:
    """Energies per unit thickness [J/m]: the accumulated works energy_<k>, k in
    :data:`ENERGY_KEYS` (external: of the walls and the cell; internal_work: trapezoidal
    work of the internal forces; frictional; damping: of the mass-proportional damping, or
    of the implicit regularization), the current
    stored (elastic) and contact (penalty and stick springs) energies, the initial stored +
    contact energy, kinetic_fluctuation, the kinetic energy relative to the explicit
    damping reference field after the last explicit step, and kinetic_added, the part
    1/2 sum_b eta_b v^T K_b v of the kinetic energy that selective mass scaling adds
    (zero without it)."""

    energy_external: float = 0.0
    energy_internal_work: float = 0.0
    energy_frictional: float = 0.0
    energy_damping: float = 0.0
    stored: float = 0.0
    contact_energy: float = 0.0
    initial_energy: float = 0.0
    kinetic_fluctuation: float = 0.0
    kinetic_added: float = 0.0


#: the accumulated works, fields energy_<key> of Energies (the others are values of the
#: current state)
ENERGY_KEYS = ("external", "internal_work", "frictional", "damping")


@dataclass
class FemState:
    """The whole state of an FEM assembly (the groups above)."""

    kinematics: Kinematics
    history: ElementHistory
    contact: ContactHistory
    boundary: Boundary
    forces: Forces
    clock: Clock = field(default_factory=Clock)
    energy: Energies = field(default_factory=Energies)

    @staticmethod
    def allocate(x: np.ndarray, n_elements: int, n_shear: int, n_bulk: int, n_boundary: int,
                 wall_point: np.ndarray, wall_velocity: np.ndarray, cell: np.ndarray) -> "FemState":
        """The state at rest in configuration x: zero velocities, histories and forces,
        empty contact slots."""
        P, NB, W = x.shape[0], n_boundary, wall_point.shape[0]
        return FemState(
            Kinematics(x.copy(), np.zeros((P, 2))),
            ElementHistory(np.zeros((n_elements, n_shear, 4)), np.zeros((n_elements, 4)), np.zeros((P, n_bulk)),
                           np.zeros(P)),
            ContactHistory(np.full((NB, C.MAX_SLOTS), C.EMPTY, dtype=np.int64),
                           np.zeros((NB, C.MAX_SLOTS), dtype=np.int64), np.zeros((NB, C.MAX_SLOTS), dtype=np.int64),
                           np.zeros((NB, C.MAX_SLOTS, C.NCOL))),
            Boundary(wall_point.astype(np.float64).copy(), np.asarray(wall_velocity, dtype=np.float64).copy(),
                     cell.astype(np.float64).copy(), np.array([0.0, 0.0])),
            Forces(np.zeros((P, 2)), np.zeros((P, 2)), np.zeros((W, 2)), np.zeros(2)))

    def groups(self):
        """(group name, group) in field order."""
        return [(f.name, getattr(self, f.name)) for f in dataclasses.fields(self)]

    def to_checkpoint(self) -> dict[str, Any]:
        """Flat copy: one entry per field of every group (arrays copied, scalars as Python
        int/float), and the version."""
        out: dict[str, Any] = {VERSION_KEY: STATE_VERSION}
        for _, g in self.groups():
            for f in dataclasses.fields(g):
                v = getattr(g, f.name)
                if isinstance(v, np.ndarray):
                    out[f.name] = np.array(v, copy=True)
                else:
                    out[f.name] = type(f.default)(v) if f.default is not dataclasses.MISSING else v
        return out

    def load_checkpoint(self, data: dict[str, Any]) -> None:
        """Replace the state by the checkpoint ``data`` (from :meth:`to_checkpoint`), in
        place (the groups are kept, their fields replaced), checking first its version,
        that every field is there and the array shapes of this assembly
        (:class:`~grainpress.errors.ScenarioError`, nothing replaced)."""
        version = data.get(VERSION_KEY, 0)
        try:
            version = int(version)
        except (TypeError, ValueError):
            raise ScenarioError(f"checkpoint: {VERSION_KEY} is {version!r}, not a version number") from None
        if version != STATE_VERSION:
            raise ScenarioError(
                f"checkpoint: FEM state version {version}"
                f"{' (written before the FEM state had a version)' if version == 0 else ''}, this grainpress "
                f"reads version {STATE_VERSION}: resume it with the grainpress that wrote it, or start the run again")
        missing = [f.name for _, g in self.groups() for f in dataclasses.fields(g) if f.name not in data]
        if missing:
            raise ScenarioError(f"checkpoint: missing FEM state fields {missing}")
        new = []  # everything checked before anything is replaced
        for _, g in self.groups():
            for f in dataclasses.fields(g):
                cur = getattr(g, f.name)
                if isinstance(cur, np.ndarray):
                    arr = np.asarray(data[f.name], dtype=cur.dtype)
                    if arr.shape != cur.shape:
                        raise ScenarioError(f"checkpoint: {f.name} has shape {arr.shape}, "
                                            f"the scenario builds {cur.shape}")
                    new.append((g, f.name, arr.copy()))
                else:
                    new.append((g, f.name, type(f.default)(data[f.name])))
        for g, name, value in new:
            setattr(g, name, value)


def _field_groups() -> dict[str, str]:
    hints = typing.get_type_hints(FemState)
    out: dict[str, str] = {}
    for g in dataclasses.fields(FemState):
        for f in dataclasses.fields(hints[g.name]):
            if f.name in out or f.name == VERSION_KEY:
                raise AssertionError(f"FemState: field name {f.name} used twice (the checkpoint is flat)")
            out[f.name] = g.name
    return out


#: field name -> the name of its group in :class:`FemState` (the names are unique: they
#: name the checkpoint's entries)
FIELD_GROUP: dict[str, str] = _field_groups()
