"""2D finite-strain FEM of deformable particles (plane strain) with frictional contact.

Modules, in the order a step uses them:

* :mod:`~grainpress.fem.mesh` -- disk meshes (Triangle), assemblies, mesh quality;
* :mod:`~grainpress.fem.materials` -- neo-Hookean eq. (1), ABAQUS form, finite linear
  viscoelasticity with shear and bulk Prony terms;
* :mod:`~grainpress.fem.elements` -- linear triangles with average nodal pressure
  (locking-free at nu = 0.495), forces, stresses, tangent;
* :mod:`~grainpress.fem.contact` -- node-to-segment penalty contact, Coulomb friction,
  walls, periodic images, cell-grid broad phase;
* :mod:`~grainpress.fem.state` -- :class:`FemState`: the state as dataclasses (nodes,
  viscoelastic history, contact history, walls and cell, forces, clock, energies) and
  its versioned checkpoint;
* :mod:`~grainpress.fem.system` -- :class:`FemAssembly`: forces, tangent, masses, stable
  step, boundary motion, energies (no time stepping);
* :mod:`~grainpress.fem.explicit` -- :class:`ExplicitSolver`, central differences;
* :mod:`~grainpress.fem.implicit` -- :class:`ImplicitSolver`, Newton-Raphson load steps;
* :mod:`~grainpress.fem.outputs` -- particle table, contacts, packing fraction;
* :mod:`~grainpress.fem.solvers` -- :class:`FemSystem`, one facade over the parts above;
* :mod:`~grainpress.fem.scenario` -- the ``fem`` scenario and :class:`FemEngine`;
"""

from .explicit import ExplicitSolver
from .implicit import ImplicitSolver
from .materials import Material
from .mesh import (FemMesh, assemble_disks, hexagonal_lattice_cell, mesh_quality, random_box_packing,
                   random_periodic_packing, square_lattice_cell)
from .solvers import FemSystem
from .state import FemState
from .system import ContactSettings, FemAssembly, Walls

__all__ = ["ContactSettings", "ExplicitSolver", "FemAssembly", "FemMesh", "FemState", "FemSystem", "ImplicitSolver",
           "Material", "Walls", "assemble_disks", "hexagonal_lattice_cell", "mesh_quality", "random_box_packing",
           "random_periodic_packing", "square_lattice_cell"]
