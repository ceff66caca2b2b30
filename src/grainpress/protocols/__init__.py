"""Lab tests as stage lists driving a DEM specimen (coke study, sections 3-4).

:mod:`.loading` holds the boundary controllers (servo walls, stress-controlled periodic
cell, prescribed platens) and the stage logic; :mod:`.scenario` the ``lab`` scenario kind
and its :class:`~grainpress.protocols.scenario.LabEngine`; :mod:`.probes` builds the
independent stress-probe runs of one saved equilibrium state.
"""
