"""The lumped loose-layer impact model (``kind = "layer"``).

Source: "Influence of porosity on the dynamic properties of a loose granular layer"
(``papers/loose-layer-impact-porosity.txt``).  A loose fill in a vessel dropped on a
rigid slab: deformation X(t), total/gas/skeleton pressure, vibration mode, frequency
versus bulk density, critical velocities.

* :mod:`.model` - eqs. (4)-(15), the event-aware solve_ivp integrator (:func:`simulate`)
* :mod:`.materials` - Table 1 materials by name (:data:`TABLE1`, :func:`material`)
* :mod:`.scenario` - the ``layer`` scenario and :class:`LayerEngine`
* :mod:`.sweep` - numba kernel for mode diagrams (:func:`simulate_modes`)
* :mod:`.figures` - Fig. 2 / Fig. 3d style plots; :mod:`.validation` - the paper's cases
"""

from .materials import TABLE1, LayerMaterial, material
from .model import (
    MODES,
    LayerParameters,
    LayerSolution,
    critical_layer_height,
    critical_velocity_critical_density,
    critical_velocity_elastic,
    frequency_ratio_eq15,
    simulate,
    velocity_reaching,
)
from .sweep import simulate_modes

__all__ = [
    "TABLE1", "LayerMaterial", "material", "MODES", "LayerParameters", "LayerSolution",
    "critical_layer_height", "critical_velocity_critical_density", "critical_velocity_elastic",
    "frequency_ratio_eq15", "simulate", "velocity_reaching", "simulate_modes",
]
