"""Disperse materials of the loose-layer impact model (Table 1 of the loose-layer paper).

Source: "Influence of porosity on the dynamic properties of a loose granular layer"
(``papers/loose-layer-impact-porosity.txt``), Table 1 "Properties of disperse materials".
The table is a scan; its columns are read as

    rho_p [kg/m^3], d_p [um], eps0, eps1, eps2, eps3, eps4, eps_b*, eps_b(calc), eps_cr,
    b_cr, alpha1, alpha2

where eps0 is the porosity of the fill after rapid charging and light tapping (random
loose packing), eps1..eps4 the limiting porosities reached by impact, vibration, pouring
water and waves, eps_b* the measured porosity of the unstable/intermediate boundary
(footnote: determined at V0 = 0.77 m/s), eps_cr the critical porosity (zero dilatancy),
b_cr = 1 - tau0/tau_cr the relative available deformation to the critical density
(eq. 4 with tau_b -> tau_cr), alpha1 the reduced dry-friction coefficient (eq. 1) and
alpha2 the resistance to plastic compression above tau_cr (eq. 2).

Interpretations (see ``validation/loose_layer.md``):

* The model uses the *measured* eps_b* (the worked number V''_cr = 3.7 m/s of the text is
  reproduced with it, not with eps_b(calc)).
* The table gives no maximal bulk density tau_max; the text says that eps1..eps4 are
  "quite remote from the maximal".  ``porosity_dense`` is the smallest of eps1..eps4, so
  tau_max is taken as the densest packing the paper reports (a lower bound of the true
  tau_max); it is only used to validate inputs and to flag runs compacted beyond it.
* The table gives no loosest bulk density tau_min either; the text says that eps0 fell by
  1-3 % as H0/D grew before it stabilised, so the loosest porosity is taken 3 % (relative)
  above eps0: ``porosity_loosest = 1.03 * eps0``.
* A particle size range is given; the representative diameter is the one the paper's
  figures quote for that fraction (Fig. 2: cinders 10 um, corundum 20 um; Fig. 3: corundum
  20, 45, 110, 140 um); ash 0-40 um is taken as 20 um like corundum 0-40 um.
* The particle velocity relaxation time tau_v is not tabulated; by default it is Stokes'
  tau_v = rho_p d^2 / (18 mu_g) (the standard definition of the velocity relaxation time of
  a particle in a gas).
* The b_cr column agrees with 1 - tau0/tau_cr for cinders and the two coarse corundum rows
  (to 0.002) but not for ash and the two fine corundum rows (0.279, 0.266, 0.211 printed
  against 0.236, 0.156, 0.156 computed); the model always computes b_cr from eq. (4).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from ..errors import ScenarioError

#: dynamic viscosity of air at normal conditions [Pa s]
AIR_VISCOSITY = 1.81e-5


@dataclass(frozen=True)
class LayerMaterial:
    """A disperse material: particle properties, structural porosities, friction.

    Structural bulk densities are tau = 1 - eps: tau_min (loosest) < tau_b (unstable ->
    intermediate structure) < tau_cr (critical, zero dilatancy) < tau_max (compact).
    """

    name: str
    particle_density: float  #: rho_p [kg/m^3]
    particle_diameter: float  #: representative d_p [m]
    porosity_loose: float  #: eps0 of Table 1, the default initial porosity [-]
    porosity_loosest: float  #: eps at tau_min [-]
    porosity_b: float  #: eps_b [-]
    porosity_cr: float  #: eps_cr [-]
    porosity_dense: float  #: eps at tau_max [-]
    alpha1: float  #: reduced dry-friction coefficient, eq. (1) [-]
    alpha2: float  #: resistance to plastic compression above tau_cr, eq. (2) [-]
    relaxation_time: float | None = None  #: tau_v [s]; None = Stokes from d_p
    table_b_cr: float | None = None  #: b_cr as printed in Table 1 (information only)
    table_porosity_b_calc: float | None = None  #: eps_b(calc) of Table 1 (information only)

    @property
    def tau_min(self) -> float:
        return 1.0 - self.porosity_loosest

    @property
    def tau_b(self) -> float:
        return 1.0 - self.porosity_b

    @property
    def tau_cr(self) -> float:
        return 1.0 - self.porosity_cr

    @property
    def tau_max(self) -> float:
        return 1.0 - self.porosity_dense

    def stokes_relaxation_time(self, gas_viscosity: float = AIR_VISCOSITY) -> float:
        """Stokes' particle velocity relaxation time tau_v = rho_p d^2 / (18 mu_g) [s]."""
        return self.particle_density * self.particle_diameter**2 / (18.0 * gas_viscosity)

    def tau_v(self, gas_viscosity: float = AIR_VISCOSITY) -> float:
        """tau_v used by the model: the given one, else Stokes' value."""
        if self.relaxation_time is not None:
            return self.relaxation_time
        return self.stokes_relaxation_time(gas_viscosity)

    def check(self, where: str = "material") -> None:
        """Refuse impossible values with a message naming the field (ScenarioError)."""
        problems = []
        for field in ("particle_density", "particle_diameter", "alpha1", "alpha2"):
            if not getattr(self, field) > 0.0:
                problems.append(f"{where}.{field}: must be > 0 (got {getattr(self, field)!r})")
        for field in ("porosity_loose", "porosity_loosest", "porosity_b", "porosity_cr", "porosity_dense"):
            value = getattr(self, field)
            if not 0.0 < value < 1.0:
                problems.append(f"{where}.{field}: a porosity must lie in (0, 1) (got {value!r})")
        if self.relaxation_time is not None and not self.relaxation_time > 0.0:
            problems.append(f"{where}.relaxation_time: must be > 0 s (got {self.relaxation_time!r})")
        if not problems:
            if not (self.tau_min < self.tau_b < self.tau_cr < self.tau_max):
                problems.append(
                    f"{where}: structural bulk densities must be ordered tau_min < tau_b < tau_cr < tau_max "
                    f"(tau = 1 - porosity), i.e. porosity_loosest > porosity_b > porosity_cr > porosity_dense; "
                    f"got tau_min={self.tau_min:.4g}, tau_b={self.tau_b:.4g}, tau_cr={self.tau_cr:.4g}, "
                    f"tau_max={self.tau_max:.4g}"
                )
            if not self.alpha2 > self.alpha1:
                problems.append(
                    f"{where}.alpha2: the compact-layer resistance must exceed alpha1={self.alpha1:g} "
                    f"(the paper has alpha2 ~ 1e3 alpha1; got {self.alpha2!r})"
                )
            if not self.porosity_dense <= self.porosity_loose <= self.porosity_loosest:
                problems.append(
                    f"{where}.porosity_loose: must lie between porosity_dense={self.porosity_dense:g} and "
                    f"porosity_loosest={self.porosity_loosest:g} (got {self.porosity_loose!r})"
                )
        if problems:
            raise ScenarioError("\n".join(problems))


def _table_row(name, rho_p, d_um, eps0, eps1, eps2, eps3, eps4, eps_b, eps_b_calc, eps_cr, b_cr, alpha1, alpha2):
    dense = min(e for e in (eps1, eps2, eps3, eps4) if e is not None)
    return LayerMaterial(
        name=name,
        particle_density=rho_p,
        particle_diameter=d_um * 1e-6,
        porosity_loose=eps0,
        porosity_loosest=round(1.03 * eps0, 6),
        porosity_b=eps_b,
        porosity_cr=eps_cr,
        porosity_dense=dense,
        alpha1=alpha1,
        alpha2=alpha2,
        relaxation_time=None,
        table_b_cr=b_cr,
        table_porosity_b_calc=eps_b_calc,
    )


#: Table 1 of the loose-layer paper, by name.
TABLE1: dict[str, LayerMaterial] = {
    m.name: m
    for m in (
        _table_row("cinders", 2820, 10, 0.720, 0.506, None, None, 0.543, 0.620, 0.586, 0.560, 0.363, 0.126, 112),
        _table_row("ash", 1950, 20, 0.630, 0.506, 0.507, 0.576, 0.477, 0.560, 0.543, 0.516, 0.279, 0.162, 106),
        _table_row("corundum_0_40", 3900, 20, 0.620, 0.528, 0.514, 0.577, 0.537, 0.613, 0.580, 0.550, 0.266, 0.124, 98),
        _table_row("corundum_40_50", 3900, 45, 0.620, 0.515, 0.534, 0.518, 0.433, 0.600, 0.580, 0.550, 0.211, 0.163, 102),
        _table_row("corundum_100_125", 3900, 110, 0.588, 0.494, 0.510, 0.490, 0.474, 0.560, 0.558, 0.525, 0.134, 0.126, 91),
        _table_row("corundum_125_160", 3900, 140, 0.561, 0.471, 0.506, 0.490, 0.490, 0.550, 0.540, 0.505, 0.114, 0.179, 106),
    )
}


def material(name: str, **overrides) -> LayerMaterial:
    """A Table 1 material by name, with optional field overrides (validated)."""
    if name not in TABLE1:
        raise ScenarioError(f"material.name: unknown material {name!r}; Table 1 materials: {', '.join(TABLE1)}")
    mat = replace(TABLE1[name], **overrides) if overrides else TABLE1[name]
    mat.check()
    return mat
