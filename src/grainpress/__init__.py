"""grainpress: a numerical laboratory for the compaction of granular materials.

Engines: :mod:`grainpress.dem` (3D soft-sphere DEM), :mod:`grainpress.fem`
(2D finite-strain FEM of deformable particles), :mod:`grainpress.layer` (lumped
loose-layer impact model). All of them are driven by validated scenario objects
(:mod:`grainpress.scenario`) and write through the same run machinery
(:mod:`grainpress.runner`, :mod:`grainpress.io`).
"""

__version__ = "0.1.0"
