""":class:`FemSystem`: one object over the parts of the FEM engine, for scripts and tests.

The parts (see validation/fem_engine.md, "Layout"):

* :mod:`~grainpress.fem.state` -- :class:`~grainpress.fem.state.FemState`, the state as data;
* :mod:`~grainpress.fem.system` -- :class:`~grainpress.fem.system.FemAssembly`: forces,
  tangent, masses, stable step, energies;
* :mod:`~grainpress.fem.explicit` -- :class:`~grainpress.fem.explicit.ExplicitSolver`,
  central differences;
* :mod:`~grainpress.fem.implicit` -- :class:`~grainpress.fem.implicit.ImplicitSolver`,
  Newton-Raphson load steps;
* :mod:`~grainpress.fem.outputs` -- measurements (particles, contacts, packing fraction).

:class:`FemSystem` builds them from the former constructor's arguments (or takes them,
:meth:`FemSystem.from_parts`) and forwards to them: the state's fields read and write as
attributes (``s.x``, ``s.time``, ``s.slot_code``...), the assembly's, the explicit and the
implicit solver's settings read as attributes (``s.mesh``, ``s.mass``, ``s.damping``...).
It holds no data of its own.
"""

from __future__ import annotations

import numpy as np

from . import outputs
from .explicit import ExplicitSolver
from .implicit import ImplicitSolver, line_search
from .materials import Material
from .mesh import FemMesh
from .state import ENERGY_KEYS, FIELD_GROUP, FemState
from .system import ENERGY_CHUNKS, PARALLEL_MIN_ELEMENTS, ContactSettings, FemAssembly, Walls

__all__ = ["ENERGY_CHUNKS", "ENERGY_KEYS", "PARALLEL_MIN_ELEMENTS", "ContactSettings", "FemSystem", "Walls"]

_STATE_FIELDS = FIELD_GROUP
_PARTS = ("assembly", "state", "explicit", "implicit")


class FemSystem:
    """An assembly of meshed particles with contact, walls or a periodic cell, its state
    and its two solvers (a facade: see the module docstring)."""

    def __init__(self, mesh: FemMesh, material: Material, contact: ContactSettings | None = None,
                 walls: Walls | None = None, damping: float = 0.0, mass_scaling: float = 1.0,
                 target_dt: float = 0.0, dt_safety: float = 0.8, dt_update_every: int = 100,
                 cell_strain_rate: float = 0.0, regularization: float = 1e-4,
                 locking_reference: bool = False, damping_reference: str = "absolute",
                 parallel_min_elements: int = PARALLEL_MIN_ELEMENTS, rayleigh_beta: float = 0.0, dt: float = 0.0):
        explicit = ExplicitSolver(damping, damping_reference, dt_safety, dt_update_every, rayleigh_beta, dt)
        implicit = ImplicitSolver(regularization)
        asm = FemAssembly(mesh, material, contact, walls, mass_scaling=mass_scaling, target_dt=target_dt,
                          cell_strain_rate=cell_strain_rate, locking_reference=locking_reference,
                          parallel_min_elements=parallel_min_elements)
        self._set_parts(asm, asm.initial_state(), explicit, implicit)

    @classmethod
    def from_parts(cls, assembly: FemAssembly, state: FemState, explicit: ExplicitSolver,
                   implicit: ImplicitSolver) -> "FemSystem":
        """A facade over existing parts (shared, not copied)."""
        self = cls.__new__(cls)
        self._set_parts(assembly, state, explicit, implicit)
        return self

    def _set_parts(self, assembly, state, explicit, implicit):
        for k, v in zip(_PARTS, (assembly, state, explicit, implicit)):
            object.__setattr__(self, k, v)

    # ------------------------------------------------------------------ attributes
    def __getattr__(self, name):  # only for names not found on the facade itself
        if name in _PARTS or name.startswith("__"):
            raise AttributeError(name)
        group = _STATE_FIELDS.get(name)
        if group is not None:
            return getattr(getattr(self.state, group), name)
        for part in (self.assembly, self.explicit, self.implicit):
            try:
                return getattr(part, name)
            except AttributeError:
                pass
        raise AttributeError(f"FemSystem has no attribute {name!r}")

    def __setattr__(self, name, value):
        group = _STATE_FIELDS.get(name)
        if group is None:
            raise AttributeError(f"FemSystem: {name!r} is not a state field (set it on its part)")
        setattr(getattr(self.state, group), name, value)

    @property
    def walls(self) -> Walls:
        """The walls: initial points, normals, and the state's current velocities (the
        same array: writing into it changes them)."""
        w = self.assembly.walls
        return Walls(w.point, w.normal, self.state.boundary.wall_velocity)

    @property
    def energy(self) -> dict[str, float]:
        """The accumulated works (a copy)."""
        return {k: getattr(self.state.energy, f"energy_{k}") for k in ENERGY_KEYS}

    @property
    def _w(self) -> dict:
        return self.assembly.work

    # ------------------------------------------------------------------ stepping
    def explicit_step(self):
        """One central-difference step (:meth:`ExplicitSolver.step`)."""
        self.explicit.step(self.assembly, self.state)

    def implicit_step(self, dt: float, max_iter: int = 40, tol: float = 1e-7, max_cuts: int = 8):
        """One quasi-static load step of duration dt (:meth:`ImplicitSolver.step`)."""
        self.implicit.step(self.assembly, self.state, dt, max_iter, tol, max_cuts)

    def stable_dt(self) -> float:
        return self.explicit.stable_dt(self.assembly, self.state)

    def reference_velocity(self, dt: float):
        return self.explicit.reference_velocity(self.assembly, self.state, dt)

    _line_search = staticmethod(line_search)

    # ------------------------------------------------------------------ assembly
    def _evaluate(self, x, x_prev, dt, wall_disp, dcell=None):
        return self.assembly.evaluate(self.state, x, x_prev, dt, wall_disp, dcell)

    def _commit(self):
        self.assembly.commit(self.state)

    def _work_increment(self, x_old, f_int_old, wall_force_old, wall_disp, cell_force_old, dcell):
        self.assembly.work_increment(self.state, x_old, f_int_old, wall_force_old, wall_disp, cell_force_old, dcell)

    def _prony(self, dt: float):
        return self.assembly.prony(dt)

    def cell_at(self, time: float) -> np.ndarray:
        return self.assembly.cell_at(self.state, time)

    def start_unloading(self):
        """Reverse the cell strain rate from now on."""
        self.assembly.start_unloading(self.state)

    def cell_strain(self) -> float:
        return self.assembly.cell_strain(self.state)

    def kinetic_energy(self) -> float:
        return self.assembly.kinetic_energy(self.state)

    def energies(self) -> dict[str, float]:
        return self.assembly.energies(self.state)

    # ------------------------------------------------------------------ outputs
    def particle_table(self) -> np.ndarray:
        return outputs.particle_table(self.assembly, self.state)

    def element_stress(self) -> np.ndarray:
        return outputs.element_stress(self.assembly)

    def contacts(self):
        return outputs.contacts(self.assembly, self.state)

    def wall_contacts(self) -> np.ndarray:
        return outputs.wall_contacts(self.assembly, self.state)

    def container_area(self) -> float:
        return outputs.container_area(self.assembly, self.state)

    def packing_fraction(self) -> float:
        return outputs.packing_fraction(self.assembly, self.state)
