"""3D soft-sphere discrete element method.

State as structure of arrays (:mod:`.state`), Verlet-list neighbour search
(:mod:`.neighbors`), contact laws (:mod:`.laws`: Cundall-Strack linear with Coulomb,
Hertz-Mindlin), fused particle update with walls and local damping (:mod:`.integrator`),
walls and the periodic cell (:mod:`.walls`), the operation loop with energy bookkeeping
(:mod:`.simulation`), initial packings (:mod:`.packing`) and the ``dem`` scenario with
its engine (:mod:`.scenario`).
"""

from .simulation import Callback, Simulation
from .state import DRIVEN, FIXED, FREE, Material, Particles
from .walls import CylinderWall, PeriodicCell, PlaneWall, open_box

__all__ = ["Simulation", "Callback", "Particles", "Material", "PlaneWall", "CylinderWall", "PeriodicCell", "open_box",
           "FREE", "FIXED", "DRIVEN"]
