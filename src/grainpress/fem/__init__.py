"""2D finite-strain FEM of deformable particles (plane strain) with frictional contact.

Modules, in the order a step uses them:

* :mod:`~grainpress.fem.mesh` -- disk meshes (Triangle), assemblies, mesh quality;
* :mod:`~grainpress.fem.materials` -- neo-Hookean eq. (1), ABAQUS form, finite linear
  viscoelasticity with shear and bulk Prony terms;
* :mod:`~grainpress.fem.elements` -- linear triangles with average nodal pressure
  (locking-free at nu = 0.495), forces, stresses, tangent;
* :mod:`~grainpress.fem.contact` -- node-to-segment penalty contact, Coulomb friction,
  walls, periodic images, cell-grid broad phase;
* :mod:`~grainpress.fem.solvers` -- :class:`FemSystem`: explicit central differences and
  implicit Newton-Raphson, energies and outputs;
* :mod:`~grainpress.fem.scenario` -- the ``fem`` scenario and :class:`FemEngine`;
"""

from .materials import Material
from .mesh import (FemMesh, assemble_disks, hexagonal_lattice_cell, mesh_quality, random_box_packing,
                   random_periodic_packing, square_lattice_cell)
from .solvers import ContactSettings, FemSystem, Walls

__all__ = ["ContactSettings", "FemMesh", "FemSystem", "Material", "Walls", "assemble_disks",
           "hexagonal_lattice_cell", "mesh_quality", "random_box_packing", "random_periodic_packing",
           "square_lattice_cell"]
