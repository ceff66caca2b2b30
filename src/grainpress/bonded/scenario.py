"""The ``bonded`` scenario: a bonded porous specimen with macro-voids under oedometric
compression (bonded study, sections 2-4) and :class:`BondedEngine`, its Engine.

Set-up: the specimen of :mod:`grainpress.bonded.specimen` (micro-particles with
macro-voids) in a frictionless stiff cylinder with two platens (Table I walls:
``k_n^w = 4e8``, ``k_s^w = 2e8`` N/m, ``mu^w = 0``), particles with Table I stiffness
(``k_n^p = 4e6``, ``k_s^p = 2e6`` N/m, ``mu^p = 0.5``, ``rho = 2650`` kg/m3), every pair
within ``bonds.gap`` bonded, or with ``bonds.coordination = c`` the N c / 2 closest pairs
(parallel bond of radius ``lambda min(r_a, r_b)``, SPB = brittle parallel bond + contact
bond, DPB = damage parallel bond; :mod:`grainpress.dem.bonds`).
Loading: the top platen, first brought to the top of the highest micro-particle (which
defines ``H0``), moves down at ``strain_rate x H0`` (reached along a half-cosine ramp over the nominal
strain ``loading.ramp_strain`` when it is set, :class:`PlatenRamp`), the bottom platen and the
cylinder are fixed; local damping ``delta`` or viscous ``beta_n = beta_s`` as the
scenario says; no gravity.  ``loading.max_overlap`` (default 0.25 of the smaller radius) is
the simulation's blow-up limit; with the linear Table I contacts the overlaps grow with
the stress and reach it physically (porosity 0.5: at ~5 % strain and ~90 MPa, where the
bonds start to fail; DPB07 kappa2_2 at full size: 5.6 % strain, ~7 MPa, an unbonded contact
in a force chain, validation/bonded_oedometer.md section 6.4), so large-strain runs need a
larger one (the benchmark uses 0.5).

Observables (``record``): nominal axial strain ``dz/H0``, top and bottom platen stresses
(``F_z / (pi R^2)``, compression positive), radial stress (sum of the particle-cylinder
normal forces over the lateral area ``2 pi R H``, section 3), kinetic energy, intact /
damaged (D > 0.5) / broken bond counts, and from :meth:`Simulation.energy` the platens' work,
the bond elastic energy (parallel + contact bonds), the energy dissipated by bond breakage and
damage, and the balance kinetic + elastic + dissipated - work (constant when the bookkeeping
closes).  Example::

    kind = "bonded"
    [run]
    name = "DPB07_kappa2_2_small"
    [specimen]
    n_micro = 1500
    porosity = 0.7
    macro_diameter = 2.5e-3
    [bonds]
    model = "dpb"
    omega = 0.6
    [loading]
    strain_rate = 2.75
    final_strain = 0.1
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np
from pydantic import Field, model_validator

from ..dem.bonds import BondParams, bonded_simulation, find_bond_pairs
from ..dem.state import Material, Particles
from ..dem.walls import CylinderWall, PlaneWall
from .. import limits
from ..engine import SimulationClock
from ..errors import ScenarioError
from ..scenario import Model, RunSettings, StepCountedScenario
from ..threads import engine_threads, kernel_threads
from . import specimen as spm


class SpecimenSpec(Model):
    n_micro: int = Field(1500, ge=10, le=10_000_000, description="number of micro-particles (grains) [-]")
    porosity: float = Field(0.7, gt=0.0, lt=0.95, description="final porosity of the micro-particles in the cylinder [-]")
    macro_diameter: float = Field(2.5e-3, gt=0.0, le=1.0, description="macro-void diameter phi_m [m] (2.5e-3: kappa 2; 6.13e-3: kappa 5)")
    n_macro: int | None = Field(None, ge=0, le=1_000_000, description="number of macro-voids; None: the largest with "
                                                                      "residual stress < residual_limit")
    residual_limit: float = Field(1e3, gt=0.0, description="residual boundary stress limit of the macro-void count rule [Pa]")
    pack_porosity_start: float = Field(0.40, gt=0.2, lt=0.9, description="packing porosity (micro + macro) of the first count tried [-]")
    count_step: float = Field(0.1, gt=0.0, lt=1.0, description="decrement of the count per trial, fraction of the first count [-]")
    d_min: float = Field(spm.D_MIN, gt=0.0, le=1.0, description="smallest micro diameter [m]")
    d_max: float = Field(spm.D_MAX, gt=0.0, le=1.0, description="largest micro diameter [m]")
    grow_steps: int = Field(8000, ge=100, le=10_000_000, description="radius-expansion steps [-]")

    @model_validator(mode="after")
    def _sizes(self):
        if self.d_max < self.d_min:
            raise ValueError(f"specimen.d_max: must be >= d_min (got {self.d_max} < {self.d_min}) [m]")
        return self


class MaterialSpec(Model):
    kn: float = Field(4e6, gt=0.0, description="particle normal stiffness k_n^p [N/m] (Table I)")
    ks: float = Field(2e6, gt=0.0, description="particle shear stiffness k_s^p [N/m]")
    friction: float = Field(0.5, ge=0.0, le=2.0, description="inter-particle friction mu^p [-] (Table I: 0.5; at most 2)")
    density: float = Field(2650.0, gt=0.0, description="grain density [kg/m3]")
    wall_kn: float = Field(4e8, gt=0.0, description="wall normal stiffness k_n^w [N/m]")
    wall_ks: float = Field(2e8, gt=0.0, description="wall shear stiffness k_s^w [N/m]")
    wall_friction: float = Field(0.0, ge=0.0, le=2.0, description="wall friction mu^w [-] (Table I: 0; at most 2)")


class BondSpec(Model):
    model: Literal["spb", "dpb"] = Field("dpb", description="spb: brittle parallel bond + contact bond; dpb: damage parallel bond")
    radius_factor: float = Field(0.7, gt=0.0, le=1.0, description="bond radius over the smaller particle radius lambda [-]")
    kn: float = Field(5e12, gt=0.0, description="bond normal stiffness per unit area [Pa/m]")
    ks: float = Field(2.5e12, gt=0.0, description="bond shear stiffness per unit area [Pa/m]")
    sigma_c: float = Field(130e6, gt=0.0, description="SPB normal strength [Pa]")
    tau_c: float = Field(130e6, gt=0.0, description="SPB shear strength [Pa]")
    sigma0: float = Field(250e6, gt=0.0, description="DPB tensile onset stress sigma_0 [Pa]")
    tau0: float = Field(250e6, gt=0.0, description="DPB shear onset stress tau_0 [Pa]")
    omega: float = Field(0.6, ge=0.0, lt=1.0, description="DPB damage rate omega [-]")
    xi1: float = Field(1.001, ge=1.0, description="DPB Neal exponent xi_1 [-]")
    xi2: float = Field(10.0, ge=1.0, description="DPB compressive over tensile strength xi_2 [-]")
    d_break: float = Field(0.99, gt=0.0, lt=1.0, description="DPB damage at which a bond is deleted [-]")
    contact_bond: bool | None = Field(None, description="contact bond (no slip, tension) while intact; None: on for spb, off for dpb")
    gap: float = Field(0.05, ge=0.0, le=1.0, description="bond pairs with a surface gap up to this fraction of the mean diameter [-]")
    coordination: float | None = Field(None, gt=0.0, le=12.0,
                                       description="standard coordination number c_N^pb = 2 B / N of the bond network (Table II); "
                                       "set: bond the N c / 2 pairs of smallest surface gap (the gap that gives it, at most "
                                       "bonds.gap, is reported as bond_gap), instead of every pair within bonds.gap [-]")

    def params(self) -> BondParams:
        cb = (self.model == "spb") if self.contact_bond is None else self.contact_bond
        return BondParams(model="pb" if self.model == "spb" else "dpb", radius_factor=self.radius_factor, kn=self.kn, ks=self.ks,
                          sigma_c=self.sigma_c, tau_c=self.tau_c, contact_bond=cb, sigma0=self.sigma0, tau0=self.tau0,
                          omega=self.omega, xi1=self.xi1, xi2=self.xi2, d_break=self.d_break)


class LoadingSpec(Model):
    strain_rate: float = Field(2.75, gt=0.0, le=1000.0, description="nominal axial strain rate [1/s] (Table II)")
    final_strain: float = Field(0.3, gt=0.0, lt=0.9, description="nominal axial strain at the end [-]")
    local_damping: float = Field(0.0, ge=0.0, lt=1.0, description="Cundall's local damping delta [-]")
    viscous_damping: float = Field(0.0, ge=0.0, lt=1.0, description="beta_n = beta_s, fraction of critical [-]")
    dt_safety: float = Field(0.5, gt=0.0, le=1.0, description="time step over the bonded critical one sqrt(m / sum k) (leapfrog limit ~1.4) [-]")
    density_scaling: float = Field(1.0, ge=1.0, le=1e8, description="mass scaling s (quasi-static acceleration; 1 = none): grain density x s, "
                                   "dt x sqrt(s); without rate-dependent laws the same run as s = 1 at sqrt(s) x strain_rate "
                                   "(validation/bonded_oedometer.md section 6) [-]")
    ramp_strain: float = Field(0.0, ge=0.0, lt=0.9, description="nominal strain over which the platen velocity rises from 0 to "
                               "strain_rate x H0 along a half cosine (0 = the paper's sudden start) [-]; a sudden start sends a "
                               "stress wave of about v sqrt(rho_bulk E_oed), which density scaling makes sqrt(s) times larger "
                               "(validation/bonded_oedometer.md section 6.3)")
    max_overlap: float = Field(0.25, gt=0.0, le=1.0, description="pair/wall overlap over the smaller radius that stops the run as a "
                               "blow-up [-]; with the linear Table I contacts the overlaps grow with the stress (porosity 0.5: "
                               "~0.2 at the ~90 MPa where bonds start to fail), so large-strain runs of dense specimens need more")

    @model_validator(mode="after")
    def _ramp_within_test(self):
        if self.ramp_strain >= self.final_strain:
            raise ValueError(f"ramp_strain: must be below final_strain = {self.final_strain} "
                             f"(got {self.ramp_strain})")
        return self


class PlatenRamp:
    """Velocity of the top platen (a callable of the time): ``-v (1 - cos(pi t / t_r)) / 2``
    along z for ``t < t_r``, then ``-v``.  Its mean over the ramp is ``v / 2``, so with
    ``t_r = 2 ramp_strain / strain_rate`` the ramp ends at the nominal strain
    ``ramp_strain``, and the acceleration is zero at both ends (no velocity or acceleration
    jump to start a wave)."""

    def __init__(self, v: float, t_ramp: float):
        self.v, self.t_ramp = float(v), float(t_ramp)

    def __call__(self, t: float) -> tuple[float, float, float]:
        f = 1.0 if t >= self.t_ramp else 0.5 * (1.0 - math.cos(math.pi * t / self.t_ramp))
        return (0.0, 0.0, -self.v * f)


def gap_for_coordination(position: np.ndarray, radius: np.ndarray, coordination: float, max_gap: float) -> float:
    """The surface gap [m] up to which bonding every pair gives the standard coordination
    number ``2 B / N = coordination``: the (N c / 2)-th smallest gap among the pairs within
    ``max_gap`` (pairs with exactly that gap are all bonded, so B may exceed N c / 2 by ties)."""
    pos = np.ascontiguousarray(position, dtype=float)
    rad = np.ascontiguousarray(radius, dtype=float)
    pairs = find_bond_pairs(pos, rad, float(max_gap))
    want = int(round(0.5 * coordination * rad.shape[0]))
    if want > pairs.shape[0]:
        raise ScenarioError(f"bonds.coordination: {coordination} needs {want} bonds, but only {pairs.shape[0]} pairs are within "
                            f"bonds.gap ({max_gap:.3g} m, c = {2.0 * pairs.shape[0] / rad.shape[0]:.3f}); raise bonds.gap "
                            f"or lower bonds.coordination")
    if want == 0:
        return 0.0
    d = np.linalg.norm(pos[pairs[:, 1]] - pos[pairs[:, 0]], axis=1) - rad[pairs[:, 0]] - rad[pairs[:, 1]]
    return float(np.partition(d, want - 1)[want - 1])


class BondedScenario(StepCountedScenario):
    """Oedometric compression of a bonded porous specimen (module docstring)."""

    kind: Literal["bonded"] = "bonded"
    run: RunSettings = Field(default_factory=RunSettings)
    specimen: SpecimenSpec = Field(default_factory=SpecimenSpec)
    material: MaterialSpec = Field(default_factory=MaterialSpec)
    bonds: BondSpec = Field(default_factory=BondSpec)
    loading: LoadingSpec = Field(default_factory=LoadingSpec)

    def time_step_bound(self) -> float:
        """An upper bound of the time step [s]: dt_safety x sqrt(s) x sqrt(m / k) of the
        heaviest grain on a single particle spring (the bonded critical step counts every
        bond and contact spring, so it is shorter), times 10 for margin."""
        sp, m, ld = self.specimen, self.material, self.loading
        mass = m.density * 4.0 / 3.0 * math.pi * (0.5 * sp.d_max) * (0.5 * sp.d_max) * (0.5 * sp.d_max)
        return 10.0 * ld.dt_safety * math.sqrt(ld.density_scaling) * math.sqrt(mass / min(m.kn, m.ks))

    def _steps_problem(self) -> str | None:
        ld = self.loading
        if ld.dt_safety < limits.MIN_DT_FRACTION:
            return (f"loading.dt_safety: {ld.dt_safety:g} is below {limits.MIN_DT_FRACTION:g} of the critical "
                    f"step; the test could not end (typically 0.5)")
        dt = self.time_step_bound()
        t = (ld.final_strain + ld.ramp_strain) / ld.strain_rate
        m, sp = self.material, self.specimen
        msg = limits.steps_error(
            "loading.strain_rate", t / dt,
            f"loading.final_strain = {ld.final_strain:g} (+ loading.ramp_strain) at loading.strain_rate = "
            f"{ld.strain_rate:g} 1/s takes {t:.3g} s, in steps of at most {dt:.3g} s: loading.dt_safety = "
            f"{ld.dt_safety:g} x sqrt(loading.density_scaling = {ld.density_scaling:g}) x sqrt(m/k) of specimen.d_max = "
            f"{sp.d_max:g} m, material.density = {m.density:g} kg/m3, material.kn = {m.kn:g} N/m, material.ks = "
            f"{m.ks:g} N/m", hint="raise loading.strain_rate or density_scaling")
        if msg:
            return msg
        return None

    def preflight(self) -> None:
        """Before the specimen is generated: the memory of the grains and bonds."""
        sp = self.specimen
        n = sp.n_micro + (sp.n_macro or 0)
        per = limits.BYTES_PER_BONDED_PARTICLE
        limits.check_memory("specimen.n_micro", n * per, f"{sp.n_micro} grains (specimen.n_micro) and "
                            f"{sp.n_macro or 0} macro-voids (specimen.n_macro) x ~{limits.format_bytes(per)}",
                            hint="lower specimen.n_micro or specimen.n_macro")

    def build(self) -> "BondedEngine":
        self.preflight()
        return BondedEngine(self)


def build_specimen(sc: BondedScenario) -> spm.BondedSpecimen:
    s = sc.specimen
    if s.d_max < s.d_min:
        raise ScenarioError(f"specimen.d_max: must be >= d_min (got {s.d_max} < {s.d_min})")
    kw = dict(d_min=s.d_min, d_max=s.d_max, grow_steps=s.grow_steps)
    if s.n_macro is None:
        return spm.generate_largest_stress_free(sc.run.seed, s.n_micro, s.porosity, s.macro_diameter, residual_limit=s.residual_limit,
                                                pack_porosity_start=s.pack_porosity_start, count_step=s.count_step, **kw)
    return spm.generate(np.random.default_rng(sc.run.seed), s.n_micro, s.porosity, s.macro_diameter, s.n_macro, **kw)


class BondedEngine(SimulationClock):
    """The :class:`~grainpress.engine.Engine` of a :class:`BondedScenario`."""

    kind = "dem"

    def __init__(self, scenario: BondedScenario, specimen: spm.BondedSpecimen | None = None):
        self.scenario = sc = scenario
        self.threads = engine_threads(sc.run.threads)
        self.specimen = spec = specimen if specimen is not None else build_specimen(sc)
        m = sc.material
        ld = sc.loading
        c = spec.container
        # top platen brought down to the highest micro-particle (deleting the macro-particles
        # may leave the container's lid untouched); H0 is measured from there
        top_z = float((spec.position[:, 2] + spec.radius).max())
        self.H0 = top_z - float(c.lo[2])
        self.R = float(c.radius)
        self.cx, self.cy = float(0.5 * (c.lo[0] + c.hi[0])), float(0.5 * (c.lo[1] + c.hi[1]))
        self.z0 = float(c.lo[2])
        v = ld.strain_rate * self.H0
        walls = [PlaneWall(point=(self.cx, self.cy, c.lo[2]), normal=(0, 0, 1), name="bottom", kn=m.wall_kn, ks=m.wall_ks, friction=m.wall_friction),
                 PlaneWall(point=(self.cx, self.cy, top_z), normal=(0, 0, -1), name="top", kn=m.wall_kn, ks=m.wall_ks,
                           friction=m.wall_friction,
                           velocity=PlatenRamp(v, 2.0 * ld.ramp_strain / ld.strain_rate) if ld.ramp_strain > 0 else (0.0, 0.0, -v)),
                 CylinderWall(point=(self.cx, self.cy, c.lo[2]), axis=(0, 0, 1), radius=self.R, name="lateral", kn=m.wall_kn, ks=m.wall_ks,
                              friction=m.wall_friction)]
        p = Particles.create(spec.position, spec.radius, density=m.density * ld.density_scaling)
        mat = Material(kn=m.kn, ks=m.ks, friction=m.friction, beta_n=ld.viscous_damping, beta_s=ld.viscous_damping)
        gap = sc.bonds.gap * 0.5 * (sc.specimen.d_min + sc.specimen.d_max)
        if sc.bonds.coordination is not None:
            gap = gap_for_coordination(spec.position, spec.radius, sc.bonds.coordination, gap)
        self.bond_gap = gap
        self.sim, self.bonds = bonded_simulation(p, [mat], sc.bonds.params(), gap=gap, dt_safety=ld.dt_safety, walls=walls,
                                                 local_damping=ld.local_damping, max_overlap=ld.max_overlap)
        self.c_std, self.c_mech = spm.coordination_numbers(self.bonds._idx, p.n)
        # a ramp of mean velocity v/2 over 2 ramp_strain / strain_rate delays the end by ramp_strain / strain_rate
        steps = (ld.final_strain + ld.ramp_strain) / (ld.strain_rate * self.sim.dt)
        limits.check_steps("loading.strain_rate", steps, f"final_strain {ld.final_strain:g} at {ld.strain_rate:g} 1/s "
                           f"and dt = {self.sim.dt:.3g} s", hint="raise loading.strain_rate or density_scaling")
        self._end_steps = int(math.ceil(steps - 1e-9))
        self._rows: list[tuple[float, ...]] = []

    # ----------------------------------------------------------------- contract
    @property
    def finished(self) -> bool:
        return self.sim.step >= self._end_steps

    @property
    def total_steps(self) -> int:
        return self._end_steps

    @property
    def progress(self) -> float:
        return min(1.0, self.sim.step / max(self._end_steps, 1))

    def advance(self, max_steps: int) -> int:
        n = max(0, min(int(max_steps), self._end_steps - self.sim.step))
        if n:
            self.sim.threads = kernel_threads(self.sim.particles.n, self.sim.parallel_threshold, self.threads)
            self.sim.run(n)
        return n

    def observables(self) -> dict[str, float]:
        sim = self.sim
        area = math.pi * self.R**2
        top = sim.walls[1]
        height = float(top.point[2] - sim.walls[0].point[2])
        fr = float(sim.wall_normal_force[2])  # the particles' normal forces on the lateral cylinder
        cnt = self.bonds.counts()
        e = sim.energy()
        return {"axial_strain": (self.H0 - height) / self.H0, "top_stress": float(sim.wall_force[1, 2]) / area,
                "bottom_stress": -float(sim.wall_force[0, 2]) / area, "radial_stress": fr / (2 * math.pi * self.R * height),
                "kinetic_energy": e["kinetic"], "intact_bonds": float(cnt["intact"]), "damaged_bonds": float(cnt["damaged"]),
                "broken_bonds": float(cnt["broken"]), "work": e["work"], "bond_elastic_energy": e["elastic_bond"],
                "bond_dissipated_energy": e["dissipated_bond"], "energy_balance": e["balance"]}

    def record(self) -> dict[str, float]:
        row = self.observables()
        row["time"] = float(self.sim.time)
        self._rows.append(tuple(row[k] for k in _ROW_KEYS))
        return row

    def snapshot(self) -> dict[str, Any]:
        sim = self.sim
        p = sim.particles
        return {
            "kind": "dem", "time": float(sim.time), "step": int(sim.step),
            "particles": {"position": p.position.copy(), "radius": p.radius.copy(), "velocity": p.velocity.copy(),
                          "angular_velocity": p.angular_velocity.copy(), "force": p.force.copy(), "torque": p.torque.copy(),
                          "mass": p.mass.copy(), "material": p.material.astype(np.int64), "id": p.id.astype(np.int64)},
            "contacts": sim.contacts(),
            "walls": {"kind": np.array([w.kind for w in sim.walls], dtype=str), "point": sim._wpoint.copy().reshape(-1, 3),
                      "normal": sim._wnormal.copy().reshape(-1, 3), "radius": sim._wradius.copy(),
                      "force": sim.wall_force.copy().reshape(-1, 3)},
            "bonds": self.bonds.snapshot(sim),
        }

    def get_state(self) -> dict[str, Any]:
        st = self.sim.get_state()
        st.update(self.bonds.get_state())
        st["engine.rows"] = np.array(self._rows, dtype=float).reshape(-1, len(_ROW_KEYS))
        return st

    def set_state(self, state: dict[str, Any]) -> None:
        self.sim.set_state(state)
        self.bonds.set_state(state, self.sim)
        rows = np.asarray(state["engine.rows"], float)
        if rows.size and rows.ndim == 2 and rows.shape[1] == _OLD_ROW_WIDTH:  # saved before the energy columns: NaN there
            rows = np.hstack([rows, np.full((rows.shape[0], len(_ROW_KEYS) - _OLD_ROW_WIDTH), np.nan)])
        self._rows = [tuple(r) for r in rows.reshape(-1, len(_ROW_KEYS))]

    def curve(self) -> dict[str, np.ndarray]:
        rows = np.array(self._rows, dtype=float).reshape(-1, len(_ROW_KEYS))
        return {k: rows[:, i] for i, k in enumerate(_ROW_KEYS)}

    def bands(self, n_layers: int = 26) -> dict[str, Any]:
        """Compaction band from the broken bonds: their histogram along z in ``n_layers``
        bins (:func:`grainpress.analysis.bonds.bond_histogram`) and the runs above
        half-way between median and peak (:func:`grainpress.analysis.band.profile_bands`,
        thickness also in macro-void diameters), and the orientation of the most
        contrasted planar slab of broken bonds among all bonds
        (:func:`grainpress.analysis.band.detect_band`, value 1 broken / 0 not).  Empty
        when fewer than 10 bonds are broken."""
        from ..analysis.band import detect_band, profile_bands
        from ..analysis.bonds import bond_histogram

        snap = self.bonds.snapshot(self.sim)
        broken = snap["state"] == 2
        if broken.sum() < 10:
            return {}
        z0 = float(self.sim.walls[0].point[2])
        z1 = float(self.sim.walls[1].point[2])
        edges = np.linspace(z0, z1, n_layers + 1)
        pos = snap["position"]
        hist = bond_histogram(pos, edges, axis=2, mask=broken)
        pb = profile_bands(edges, hist.astype(float), macro_void_diameter=self.scenario.specimen.macro_diameter)
        out: dict[str, Any] = {"edges": edges, "broken_histogram": hist}
        if pb:
            main = max(pb, key=lambda x: x.peak * x.thickness)
            out.update(band_centre_z=main.centre, band_thickness=main.thickness,
                       band_thickness_macro_voids=main.thickness_in_macro_voids, n_profile_bands=len(pb))
        try:
            band = detect_band(pos, broken.astype(float), width=2.0 * self.scenario.specimen.macro_diameter)
            out.update(band_angle_deg=band.angle_deg, band_score=band.score)
        except Exception:  # too few bonds for the orientation scan
            pass
        return out

    def summary(self) -> dict[str, float | int | str]:
        from ..analysis.bonds import first_peak, oedometric_modulus

        c = self.curve()
        out: dict[str, Any] = {"n_particles": int(self.sim.particles.n), "n_bonds": int(self.bonds.n), "n_macro": int(self.specimen.n_macro),
                               "porosity": float(self.specimen.porosity), "coordination_standard": float(self.c_std),
                               "coordination_mechanical": float(self.c_mech), "dt": float(self.sim.dt), "steps": int(self.sim.step),
                               "density_scaling": float(self.scenario.loading.density_scaling),
                               "residual_stress_pa": float(self.specimen.report.get("residual_stress_pa", 0.0)),
                               "bond_gap": float(self.bond_gap),
                               "broken_bonds": int(self.bonds.counts()["broken"]), "damaged_bonds": int(self.bonds.counts()["damaged"])}
        if c["axial_strain"].size:
            s = 0.5 * (c["top_stress"] + c["bottom_stress"])
            k = int(np.argmax(s))
            j = first_peak(s)  # the largest stress before its first 10 % fall (past the start-up wave)
            out.update(final_axial_strain=float(c["axial_strain"][-1]), peak_axial_stress_pa=float(s[k]),
                       strain_at_peak=float(c["axial_strain"][k]), first_peak_stress_pa=float(s[j]),
                       strain_at_first_peak=float(c["axial_strain"][j]),
                       largest_drop_pa=float((np.maximum.accumulate(s) - s).max()))
            # E_oed over the linear-elastic stage: up to half the strain of the first peak, from the end of
            # the platen ramp (inside it the platens are not yet in balance)
            hi = 0.5 * float(c["axial_strain"][j])
            lo = self.scenario.loading.ramp_strain
            try:
                out["E_oed_pa"] = oedometric_modulus(c["axial_strain"], s, (lo, hi)) if hi > lo else float("nan")
            except Exception:  # fewer than two samples before half the peak strain
                out["E_oed_pa"] = float("nan")
        out.update({k: float(v) for k, v in self.bands().items() if k.startswith("band") or k == "n_profile_bands"})
        return out


_ROW_KEYS = ("time", "axial_strain", "top_stress", "bottom_stress", "radial_stress", "kinetic_energy", "intact_bonds", "damaged_bonds",
             "broken_bonds", "work", "bond_elastic_energy", "bond_dissipated_energy", "energy_balance")
_OLD_ROW_WIDTH = 9  # the rows of states saved before the energy columns
