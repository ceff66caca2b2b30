"""The ``dem`` scenario (validated TOML/dict) and :class:`DemEngine`, its Engine.

A scenario file (every key optional except ``kind``; the defaults are a small gravity
deposition)::

    kind = "dem"
    [run]
    name = "deposition"
    [particles]
    count = 2000
    distribution = "uniform"      # mono | uniform | lognormal
    radius = 1.0e-3               # [m] (uniform: smallest; lognormal: median)
    radius_max = 1.5e-3           # [m] (uniform only)
    density = 2650.0              # [kg/m3]
    # file = "packing.xyzr"       # x y z r rows instead of generated particles
    [material]
    law = "linear"                # linear (Cundall-Strack) | hertz (Hertz-Mindlin)
    kn = 1.0e4                    # body stiffnesses [N/m] (series per contact, PFC) ...
    ks = 5.0e3
    # young = 681e6               # ... or E [Pa] + stiffness_ratio (YADE FrictMat)
    friction = 0.5
    beta_n = 0.1                  # viscous damping, fraction of critical
    [domain]
    lo = [0, 0, 0]
    hi = [0.04, 0.04, 0.12]       # box [m]; closed by frictionless planes on non-periodic faces
    periodic = [false, false, false]
    [[walls]]                     # extra walls (planes or an inner cylinder)
    kind = "plane"
    point = [0, 0, 0.02]
    normal = [0, 0, 1]
    [integration]
    gravity = [0, 0, -9.81]
    dt_safety = 0.2               # dt = dt_safety * min sqrt(m/k), or give dt [s]
    local_damping = 0.0
    [end]
    duration = 0.3                # [s], and/or
    kinetic_energy = 1e-7         # stop when the kinetic energy falls below [J] (after min_time)
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np
from pydantic import Field, model_validator

from .. import limits
from ..engine import SimulationClock
from ..errors import ScenarioError
from ..paths import read_xyzr_checked
from ..scenario import InputPath, Model, RunSettings, StepCountedScenario
from ..threads import engine_threads, kernel_threads
from .packing import place_random, random_radii
from .simulation import ENERGY_KEYS, Simulation
from .state import Material, Particles
from .walls import CylinderWall, PeriodicCell, PlaneWall

Vec3 = tuple[float, float, float]


class ParticlesSpec(Model):
    """``[particles]``: how many, which sizes, where."""

    count: int = Field(2000, ge=1, le=50_000_000, description="number of particles (generated; ignored with file)")
    distribution: Literal["mono", "uniform", "lognormal"] = Field("uniform", description="radius distribution")
    radius: float = Field(1.0e-3, gt=0, le=10.0, description="radius [m]: mono value, uniform minimum, lognormal median")
    radius_max: float | None = Field(1.5e-3, gt=0, le=10.0, description="uniform maximum radius [m]")
    sigma: float = Field(0.2, ge=0, le=2.0, description="lognormal standard deviation of ln r [-]")
    density: float = Field(2650.0, gt=0, le=1e6, description="solid density [kg/m3]")
    file: InputPath | None = Field(None, description="text file of 'x y z r' rows [m] to load instead of generating "
                                                     "(read from anywhere; checked line by line before the run)")
    region_lo: Vec3 | None = Field(None, description="corner of the region to fill [m] (default: domain.lo)")
    region_hi: Vec3 | None = Field(None, description="opposite corner of the region to fill [m] (default: domain.hi)")
    velocity_std: float = Field(0.0, ge=0, le=1e3, description="standard deviation of random initial velocities [m/s]")


class MaterialSpec(Model):
    """``[material]``: contact law and parameters (one material for all particles)."""

    law: Literal["linear", "hertz"] = Field("linear", description="contact law")
    kn: float | None = Field(1.0e4, gt=0, description="normal body stiffness [N/m] (linear law; two bodies in series per contact)")
    ks: float | None = Field(None, gt=0, description="shear body stiffness [N/m] (default stiffness_ratio * kn)")
    young: float | None = Field(None, gt=0, description="Young's modulus [Pa]: linear law body stiffness 2 E r (YADE), or Hertz")
    stiffness_ratio: float = Field(0.5, gt=0, le=10, description="ks/kn [-]")
    poisson: float = Field(0.3, gt=-1, lt=0.5, description="Poisson ratio [-] (Hertz-Mindlin)")
    friction: float = Field(0.5, ge=0, le=2, description="friction coefficient mu = tan(phi) [-] (the studies use "
                                                        "0.1-1.0; above 2, phi > 63 deg, is not a granular material)")
    beta_n: float = Field(0.0, ge=0, lt=1, description="normal viscous damping, fraction of critical [-]")
    beta_s: float = Field(0.0, ge=0, lt=1, description="tangential viscous damping, fraction of critical [-]")

    @model_validator(mode="after")
    def _stiffness_given(self):
        if self.law == "hertz" and self.young is None:
            raise ValueError("the Hertz-Mindlin law needs young [Pa]")
        return self

    def material(self) -> Material:
        kn = None if self.young is not None else self.kn
        return Material(kn=kn, ks=self.ks if kn is not None else None, young=self.young, stiffness_ratio=self.stiffness_ratio,
                        poisson=self.poisson, friction=self.friction, beta_n=self.beta_n, beta_s=self.beta_s)


class WallSpec(Model):
    """One ``[[walls]]`` entry: a rigid plane or the inner surface of a cylinder."""

    kind: Literal["plane", "cylinder"] = Field("plane", description="plane | cylinder")
    name: str = Field("", max_length=100, description="label used in the time series")
    point: Vec3 = Field((0.0, 0.0, 0.0), description="a point of the plane / of the cylinder axis [m]")
    normal: Vec3 = Field((0.0, 0.0, 1.0), description="plane: unit normal into the domain; cylinder: axis direction")
    velocity: Vec3 = Field((0.0, 0.0, 0.0), description="prescribed velocity of a plane [m/s]")
    radius: float = Field(0.0, ge=0, description="cylinder radius [m]")
    radial_velocity: float = Field(0.0, description="cylinder dR/dt [m/s]")
    kn: float | None = Field(None, gt=0, description="wall body stiffness [N/m] (default: rigid, the particle's own)")
    ks: float | None = Field(None, gt=0, description="wall shear body stiffness [N/m]")
    young: float | None = Field(None, gt=0, description="wall Young's modulus [Pa] (Hertz law; default 1000 x the particles')")
    friction: float = Field(0.0, ge=0, le=2, description="wall friction coefficient [-] (frictionless by default; at most 2)")
    beta_n: float = Field(0.0, ge=0, lt=1, description="normal viscous damping, fraction of critical [-]")
    beta_s: float = Field(0.0, ge=0, lt=1, description="tangential viscous damping [-]")

    @model_validator(mode="after")
    def _cylinder_radius(self):
        if self.kind == "cylinder" and self.radius <= 0:
            raise ValueError("a cylinder needs radius > 0 m")
        if any(not math.isfinite(x) for x in self.normal) or sum(x * x for x in self.normal) == 0:
            raise ValueError("normal must be a non-zero vector")
        return self


class DomainSpec(Model):
    """``[domain]``: the box, which directions are periodic, the cell's strain rate."""

    lo: Vec3 = Field((0.0, 0.0, 0.0), description="lower corner [m]")
    hi: Vec3 = Field((0.04, 0.04, 0.12), description="upper corner [m]")
    periodic: tuple[bool, bool, bool] = Field((False, False, False), description="periodic directions")
    closed: bool = Field(True, description="close the non-periodic faces with frictionless rigid planes")
    velocity_gradient: Vec3 = Field((0.0, 0.0, 0.0), description="diagonal velocity gradient of the periodic cell [1/s]")

    @model_validator(mode="after")
    def _box(self):
        if any(h <= l for l, h in zip(self.lo, self.hi)):
            raise ValueError(f"hi must exceed lo in every direction (lo={list(self.lo)}, hi={list(self.hi)})")
        if any(g != 0 and not p for g, p in zip(self.velocity_gradient, self.periodic)):
            raise ValueError("velocity_gradient may only be non-zero in periodic directions")
        return self


class IntegrationSpec(Model):
    """``[integration]``: time step, gravity, damping, neighbour search."""

    gravity: Vec3 = Field((0.0, 0.0, -9.81), description="gravity [m/s2]")
    dt: float | None = Field(None, gt=0, description="time step [s] (default dt_safety x critical; above critical is refused)")
    dt_safety: float = Field(0.2, gt=0, le=1, description="fraction of the critical step min sqrt(m/k) [-]")
    local_damping: float = Field(0.0, ge=0, lt=1, description="Cundall's local damping coefficient [-]")
    skin: float | None = Field(None, gt=0, description="Verlet skin [m] (default 0.2 x mean radius)")
    max_overlap: float = Field(0.25, gt=0, le=1, description="overlap / radius that stops the run as a blow-up [-]")
    contact_sums: bool = Field(True, description="sum contact energies, dissipation and the Love-Weber stress every step "
                               "(false: forces only, about 8% faster; the contact energy terms are then NaN)")


class EndSpec(Model):
    """``[end]``: when the run is finished (the first condition met)."""

    duration: float | None = Field(0.3, gt=0, description="simulated time [s]")
    kinetic_energy: float | None = Field(None, gt=0, description="stop once the kinetic energy is below this [J] ...")
    min_time: float = Field(0.0, ge=0, description="... but not before this time [s]")
    check_every: int = Field(100, ge=1, description="steps between kinetic-energy checks")

    @model_validator(mode="after")
    def _some_end(self):
        if self.duration is None and self.kinetic_energy is None:
            raise ValueError("give duration [s] and/or kinetic_energy [J]")
        return self


class DemScenario(StepCountedScenario):
    """A DEM run: particles, material, domain and walls, integration, end condition."""

    kind: Literal["dem"] = "dem"
    run: RunSettings = Field(default_factory=RunSettings)
    particles: ParticlesSpec = Field(default_factory=ParticlesSpec)
    material: MaterialSpec = Field(default_factory=MaterialSpec)
    domain: DomainSpec = Field(default_factory=DomainSpec)
    walls: list[WallSpec] = Field(default_factory=list)
    integration: IntegrationSpec = Field(default_factory=IntegrationSpec)
    end: EndSpec = Field(default_factory=EndSpec)

    def critical_dt_bounds(self) -> tuple[float, float] | None:
        """``(low, high)`` bounds of the critical step min sqrt(m/k) [s] from the scenario
        alone (None with a packing file): the smallest particle with the stiffest and the
        softest contact it can have (walls are at most as stiff as the particle in series)."""
        ps, mat = self.particles, self.material
        if ps.file is not None:
            return None
        r = {"mono": ps.radius, "uniform": ps.radius, "lognormal": ps.radius / 3.0}[ps.distribution]
        m = ps.density * 4.0 / 3.0 * math.pi * r**3
        if mat.law == "hertz":
            if mat.young is None:
                return None
            k_max = 2.0 * mat.young * r / (1.0 - mat.poisson**2)
            k_min = 0.07 * mat.young * r / (1.0 - mat.poisson**2) / 2.0
        else:
            kn = 2.0 * mat.young * r if mat.young is not None else mat.kn
            if kn is None:
                return None
            k_max, k_min = kn, 0.5 * kn
        return math.sqrt(m / k_max), math.sqrt(m / k_min)

    def _steps_problem(self) -> str | None:
        """A time step so small that the run cannot end is refused with the step count
        (see :mod:`grainpress.limits`); the engine checks the exact count again."""
        integ, end = self.integration, self.end
        if integ.dt_safety < limits.MIN_DT_FRACTION:
            return (f"integration.dt_safety: {integ.dt_safety:g} is below {limits.MIN_DT_FRACTION:g} of the "
                    f"critical step; the run could not end (typically 0.1-0.3)")
        bounds = self.critical_dt_bounds()
        if integ.dt is not None and bounds is not None and integ.dt < limits.MIN_DT_FRACTION * bounds[0]:
            return (
                f"integration.dt: {integ.dt:g} s is below {limits.MIN_DT_FRACTION:g} x the critical step "
                f"(at least {bounds[0]:.3g} s for these particles)"
                + (f", about {end.duration / integ.dt:.3g} steps for end.duration = {end.duration:g} s"
                   if end.duration is not None else "") + "; give dt_safety (0.1-0.3) instead")
        ps, mat = self.particles, self.material
        if integ.dt is not None:
            dt, field, how = integ.dt, "integration.dt", f"integration.dt = {integ.dt:g} s"
        elif bounds is not None:
            dt, field = integ.dt_safety * bounds[1], None
            stiff = (f"material.young = {mat.young:g} Pa" if mat.young is not None else f"material.kn = {mat.kn:g} N/m")
            how = (f"dt <= {dt:.3g} s: integration.dt_safety = {integ.dt_safety:g} x the critical step sqrt(m/k) of "
                   f"particles.radius = {ps.radius:g} m, particles.density = {ps.density:g} kg/m3 and {stiff}")
        else:
            return None
        for span, name in ((end.duration, "end.duration"), (end.min_time if end.kinetic_energy is not None else None,
                                                              "end.min_time")):
            if span:
                msg = limits.steps_error(field or name, span / dt, f"{name} = {span:g} s at {how}",
                                         hint=f"use a larger time step or shorten {name}")
                if msg:
                    return msg
        if integ.skin is not None and self.particles.file is None:
            rmax = {"mono": self.particles.radius, "uniform": self.particles.radius_max or self.particles.radius,
                    "lognormal": 3.0 * self.particles.radius}[self.particles.distribution]
            if integ.skin > 10.0 * rmax:
                return (f"integration.skin: {integ.skin:g} m is more than 10 particle radii ({rmax:g} m): the "
                        f"neighbour list would hold nearly every pair (default 0.2 x the mean radius)")
        return None

    def preflight(self) -> None:
        """Before anything is allocated: the packing file (existence, format, line by
        line) and the memory the particles need."""
        ps = self.particles
        per = limits.BYTES_PER_DEM_PARTICLE
        if ps.file is not None:
            cap = max(1, limits.available_memory() // per)
            _, radius = read_xyzr_checked("particles.file", ps.file, max_rows=cap)
            limits.check_memory("particles.file", radius.size * per, f"the {radius.size} particles of {ps.file} "
                                f"x ~{limits.format_bytes(per)}")
        else:
            limits.check_memory("particles.count", ps.count * per, f"{ps.count} particles x ~{limits.format_bytes(per)}",
                                hint="lower particles.count")

    def build(self) -> "DemEngine":
        self.preflight()
        return DemEngine(self)


def _make_walls(sc: DemScenario) -> list:
    walls = []
    mat = sc.material
    hertz = mat.law == "hertz"
    wall_young = 1000.0 * mat.young if hertz else None
    dom = sc.domain
    if dom.closed:
        names = ["x-", "x+", "y-", "y+", "z-", "z+"]
        for k in range(3):
            if dom.periodic[k]:
                continue
            e = np.zeros(3)
            e[k] = 1.0
            walls.append(PlaneWall(point=np.array(dom.lo, float), normal=e, name=names[2 * k], young=wall_young))
            walls.append(PlaneWall(point=np.array(dom.hi, float), normal=-e, name=names[2 * k + 1], young=wall_young))
    for i, w in enumerate(sc.walls):
        kw = dict(name=w.name or f"wall{i}", friction=w.friction, beta_n=w.beta_n, beta_s=w.beta_s)
        if hertz:
            kw["young"] = w.young if w.young is not None else wall_young
        else:
            if w.kn is not None:
                kw["kn"] = w.kn
                kw["ks"] = w.ks if w.ks is not None else mat.stiffness_ratio * w.kn
        if w.kind == "plane":
            walls.append(PlaneWall(point=w.point, normal=w.normal, velocity=np.array(w.velocity, float), **kw))
        else:
            walls.append(CylinderWall(point=w.point, axis=w.normal, radius=w.radius, radial_velocity=w.radial_velocity, **kw))
    return walls


class DemEngine(SimulationClock):
    """The :class:`~grainpress.engine.Engine` of a :class:`DemScenario`."""

    kind = "dem"

    def __init__(self, scenario: DemScenario):
        self.scenario = sc = scenario
        rng = np.random.default_rng(sc.run.seed)
        self.threads = engine_threads(sc.run.threads)
        ps = sc.particles
        dom = sc.domain
        lo = np.array(dom.lo, float)
        hi = np.array(dom.hi, float)
        periodic = np.array(dom.periodic, bool)
        if ps.file is not None:
            pos, radius = read_xyzr_checked("particles.file", ps.file)
        else:
            radius = random_radii(rng, ps.count, ps.distribution, ps.radius, ps.radius_max, ps.sigma)
            rlo = np.array(ps.region_lo, float) if ps.region_lo is not None else lo
            rhi = np.array(ps.region_hi, float) if ps.region_hi is not None else hi
            if np.any(rlo < lo) or np.any(rhi > hi) or np.any(rhi <= rlo):
                raise ScenarioError("particles.region_lo/region_hi: the region must lie inside the domain box with hi > lo")
            reg_periodic = periodic & (rlo == lo) & (rhi == hi)
            pos = place_random(rng, radius, rlo, rhi, periodic=reg_periodic)
        p = Particles.create(pos, radius, density=ps.density)
        if ps.velocity_std > 0:
            p.velocity[:] = rng.normal(0.0, ps.velocity_std, (p.n, 3))
        cell = PeriodicCell(size=hi - lo, origin=lo, periodic=periodic, velocity_gradient=np.array(dom.velocity_gradient)) if periodic.any() else None
        integ = sc.integration
        self.sim = Simulation(
            p, [sc.material.material()], law=sc.material.law, walls=_make_walls(sc), cell=cell, gravity=integ.gravity,
            local_damping=integ.local_damping, dt=integ.dt, dt_safety=integ.dt_safety, skin=integ.skin,
            max_overlap=integ.max_overlap,
        )
        sim = self.sim
        sim.contact_sums = integ.contact_sums
        for i, w in enumerate(sim.walls):
            if w.kind == "plane":
                gap = (p.position - w.point) @ w.normal - p.radius
            else:
                rel = p.position - w.point
                rho = np.linalg.norm(rel - np.outer(rel @ w.axis, w.axis), axis=1)
                gap = w.radius - rho - p.radius
            if p.n and gap.min() < 0:
                raise ScenarioError(
                    f"walls: {int((gap < 0).sum())} particles start across wall {w.name or i} ({w.kind}); "
                    f"keep particles.region_lo/region_hi on the domain side of every wall")
        self._box_lo = lo
        self._box_hi = hi
        self._finished = False
        end = sc.end
        if end.duration is not None:
            limits.check_steps("integration.dt" if integ.dt is not None else "integration.dt_safety",
                               end.duration / self.sim.dt, f"end.duration = {end.duration:g} s at dt = {self.sim.dt:.3g} s",
                               hint="use a larger time step or shorten end.duration")
        self._end_steps = int(math.ceil(end.duration / self.sim.dt - 1e-9)) if end.duration is not None else None

    # ----------------------------------------------------------------- contract
    @property
    def finished(self) -> bool:
        return self._finished

    @property
    def total_steps(self) -> int | None:
        return self._end_steps

    @property
    def progress(self) -> float | None:
        return None if self._end_steps is None else min(1.0, self.sim.step / max(self._end_steps, 1))

    def _run_threads(self, steps: int) -> None:
        # small systems take the one-thread path (same bits, no pool overhead)
        self.sim.threads = kernel_threads(self.sim.particles.n, self.sim.parallel_threshold, self.threads)
        self.sim.run(steps)

    def advance(self, max_steps: int) -> int:
        """Up to ``max_steps`` steps; the kinetic-energy end test runs at multiples of
        ``end.check_every`` steps, so the result does not depend on the chunking."""
        if self._finished:
            return 0
        end = self.scenario.end
        done = 0
        while done < max_steps and not self._finished:
            n = max_steps - done
            if self._end_steps is not None:
                n = min(n, self._end_steps - self.sim.step)
            if end.kinetic_energy is not None:
                n = min(n, end.check_every - self.sim.step % end.check_every)
            if n <= 0:
                self._finished = True
                break
            self._run_threads(n)
            done += n
            if self._end_steps is not None and self.sim.step >= self._end_steps:
                self._finished = True
            if (end.kinetic_energy is not None and self.sim.step % end.check_every == 0 and self.sim.time >= end.min_time
                    and self.sim.energy()["kinetic"] < end.kinetic_energy):
                self._finished = True
        return done

    def packing_fraction(self) -> float:
        """Solid volume over the volume it occupies: the periodic cell, or the box cut at
        the particles' extent (``min(x - r)``..``max(x + r)``) in non-periodic directions."""
        p = self.sim.particles
        if p.n == 0:
            return 0.0
        vs = float((4.0 / 3.0 * np.pi * p.radius**3).sum())
        if self.sim.cell is not None:
            size = self.sim.cell.size.copy()
        else:
            size = np.ones(3)
        per = self.sim._periodic()
        for k in range(3):
            if not per[k]:
                lo = max(self._box_lo[k], float((p.position[:, k] - p.radius).min()))
                hi = min(self._box_hi[k], float((p.position[:, k] + p.radius).max()))
                size[k] = max(hi - lo, 1e-300)
        return vs / float(np.prod(size))

    def record(self) -> dict[str, float]:
        sim = self.sim
        e = sim.energy()
        row = {k: e[k] for k in ENERGY_KEYS}
        row.update(kinetic_energy=e["kinetic"], elastic_energy=e["elastic"], dissipated_energy=e["dissipated"],
                   work=e["work"], energy_balance=e["balance"])
        row["packing_fraction"] = self.packing_fraction()
        row["coordination_number"] = sim.coordination()
        row["n_contacts"] = float(sim.n_contacts)
        row["dt"] = sim.dt
        row["rebuilds"] = float(sim.rebuilds)
        for i, w in enumerate(sim.walls):
            name = w.name or f"wall{i}"
            for k, c in enumerate("xyz"):
                row[f"wall_{name}_f{c}"] = float(sim.wall_force[i, k])
        if sim.cell is not None and sim.cell.periodic.all():
            s = sim.stress()
            for k, c in enumerate(("xx", "yy", "zz")):
                row[f"stress_{c}"] = float(s[k, k])
                row[f"cell_size_{'xyz'[k]}"] = float(sim.cell.size[k])
        return row

    def snapshot(self) -> dict[str, Any]:
        sim = self.sim
        p = sim.particles
        contacts = sim.contacts()
        snap: dict[str, Any] = {
            "kind": "dem", "time": float(sim.time), "step": int(sim.step),
            "particles": {"position": p.position.copy(), "radius": p.radius.copy(), "velocity": p.velocity.copy(),
                          "angular_velocity": p.angular_velocity.copy(), "force": p.force.copy(), "torque": p.torque.copy(),
                          "mass": p.mass.copy(), "material": p.material.astype(np.int64), "id": p.id.astype(np.int64)},
            "contacts": contacts,
            "walls": {"kind": np.array([w.kind for w in sim.walls], dtype=str),
                      "point": sim._wpoint.copy().reshape(-1, 3), "normal": sim._wnormal.copy().reshape(-1, 3),
                      "radius": sim._wradius.copy(), "force": sim.wall_force.copy().reshape(-1, 3)},
        }
        if sim.cell is not None:
            snap["cell"] = {"size": sim.cell.size.copy(), "origin": sim.cell.origin.copy()}
        return snap

    def get_state(self) -> dict[str, Any]:
        st = self.sim.get_state()
        st["engine.finished"] = int(self._finished)
        return st

    def set_state(self, state: dict[str, Any]) -> None:
        self.sim.set_state(state)
        self._finished = bool(int(state["engine.finished"]))  # (an older state's engine.rows: not read)

    def summary(self) -> dict[str, float | int | str]:
        sim = self.sim
        e = sim.energy()
        return {
            "n_particles": int(sim.particles.n), "steps": int(sim.step), "time": float(sim.time), "dt": float(sim.dt),
            "critical_dt": float(sim.critical_dt), "packing_fraction": self.packing_fraction(),
            "coordination_number": sim.coordination(), "kinetic_energy": e["kinetic"], "rebuilds": int(sim.rebuilds),
            "energy_balance": e["balance"], "law": sim.law,
        }
