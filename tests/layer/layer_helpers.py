"""Shared helpers of the loose-layer tests (imported by the test modules)."""

from pathlib import Path


from grainpress.layer.materials import material
from grainpress.layer.model import LayerParameters

REPO = Path(__file__).resolve().parents[2]
SCENARIOS = REPO / "scenarios" / "layer"


def layer_params(name, porosity, height, velocity, relaxation_time=None, alpha12=None, **material_overrides):
    """LayerParameters of a Table 1 material (optionally overridden)."""
    m = material(name, **material_overrides)
    return LayerParameters(
        height=height, porosity=porosity, particle_density=m.particle_density, alpha1=m.alpha1,
        alpha2=m.alpha2, tau_b=m.tau_b, tau_cr=m.tau_cr, tau_max=m.tau_max,
        relaxation_time=m.tau_v() if relaxation_time is None else relaxation_time,
        impact_velocity=velocity, alpha12=alpha12,
    )


