"""The ``fem`` scenario and :class:`FemEngine`, the Engine of the 2D deformable-particle FEM.

A scenario file::

    kind = "fem"
    [run]
    name = "compaction"
    [geometry]
    type = "box"                  # box | square_lattice | hexagonal_lattice | random_periodic | disk_between_plates
    n_particles = 400
    d_min = 0.01
    d_max = 0.015
    packing_fraction = 0.80
    [material]                    # eq. (1) of the neo-Hookean study by default
    model = "neohookean"
    young = 4.485e5
    poisson = 0.495
    [contact]
    friction = 0.2
    [solver]
    type = "explicit"
    damping = 35.0
    [loading]
    wall_velocity = 0.035
    target_packing_fraction = 0.95

Protocol: a box (or two plates) is compressed by its top wall at ``wall_velocity`` until
the packing fraction reaches ``target_packing_fraction`` (plates: until the nominal strain
reaches ``target_strain``); a periodic cell is compressed along y at ``strain_rate`` with
the lateral size fixed until ``target_strain`` or ``target_porosity``.  With
``unload = true`` the motion is then reversed at the same speed until the top-wall force
vanishes or the initial position is back (box) or the cell strain is back to zero.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Literal

import numba
import numpy as np
from pydantic import Field, model_validator

from .. import limits
from ..scenario import Model, RunSettings, StepCountedScenario
from .materials import Material
from .mesh import (assemble_disks, hexagonal_lattice_cell, mesh_quality, random_box_packing,
                   random_periodic_packing, square_lattice_cell)
from . import outputs
from .explicit import ExplicitSolver
from .implicit import ImplicitSolver
from .solvers import FemSystem
from .system import ContactSettings, FemAssembly, Walls


#: the shortest Prony relaxation time accepted [s]: far below any stable step of these
#: meshes (1e-7..1e-4 s), the term relaxes within one step and only lowers the modulus
PRONY_TAU_MIN = 1e-9


class FemGeometry(Model):
    type: Literal["box", "square_lattice", "hexagonal_lattice", "random_periodic", "disk_between_plates"] = Field(
        "box", description="assembly: random disks in a box, periodic lattice cells, a random periodic cell, or one disk between plates")
    n_particles: int = Field(400, ge=1, le=100000, description="number of disks (box, random_periodic) [-]")
    d_min: float = Field(0.01, gt=0, description="smallest diameter (box, random_periodic) [m]")
    d_max: float = Field(0.015, gt=0, description="largest diameter (box, random_periodic) [m]")
    diameter: float = Field(1e-3, gt=0, description="disk diameter (lattices, disk_between_plates) [m]")
    distribution: Literal["number", "volume", "normal"] = Field(
        "volume", description="size distribution: uniform by number or by volume fraction on [d_min, d_max], or normal "
                              "with d_min, d_max = mean -/+ one standard deviation (truncated at 3 sd)")
    packing_fraction: float = Field(0.80, gt=0, lt=0.85, description="initial packing fraction (box, random_periodic) [-]")
    width: float | None = Field(None, gt=0, description="box width [m]; default: the 0.42 x 0.51 aspect ratio of the neo-Hookean study")
    n_triangles: int = Field(400, ge=12, le=100000, description="triangles per particle [-]")
    preparation: Literal["none", "isotropic", "uniaxial"] = Field(
        "none", description="random_periodic only: rigid-disk compaction of the loose packing before meshing, until it "
                            "jams or reaches preparation_packing_fraction; isotropic (square cell kept) or uniaxial "
                            "(only L_y shrinks, the kinematics of the loading); none = the loose packing, no contacts")
    preparation_packing_fraction: float = Field(
        1.0, gt=0, le=1, description="random_periodic with a preparation: stop the compaction here if it has not jammed before [-]")

    @model_validator(mode="after")
    def _sizes(self):
        if self.d_min > self.d_max:
            raise ValueError(f"d_min ({self.d_min} m) must not exceed d_max ({self.d_max} m)")
        if self.preparation != "none":
            if self.type != "random_periodic":
                raise ValueError(f"preparation = {self.preparation!r} applies only to type = 'random_periodic' "
                                 f"(got type = {self.type!r}); use preparation = 'none'")
            if self.preparation_packing_fraction <= self.packing_fraction:
                raise ValueError(f"preparation_packing_fraction ({self.preparation_packing_fraction}) must exceed "
                                 f"packing_fraction ({self.packing_fraction}), the loose packing it starts from")
        return self


class FemMaterialTable(Model):
    model: Literal["neohookean", "abaqus"] = Field("neohookean", description="eq. (1) of the neo-Hookean study or ABAQUS' form (needed for viscoelasticity)")
    young: float = Field(4.485e5, gt=0, description="instantaneous Young's modulus [Pa] (default: mu = 0.15 MPa at nu = 0.495)")
    poisson: float = Field(0.495, gt=-1, lt=0.5, description="instantaneous Poisson ratio [-]")
    density: float = Field(1180.0, gt=0, description="mass density [kg/m^3]")
    shear_prony: list[tuple[float, float]] = Field(default_factory=list, max_length=50,
                                                   description="shear Prony terms [(g_i [-], tau_i [s]), ...]: g_i >= 0, "
                                                               f"sum g_i < 1, tau_i >= {PRONY_TAU_MIN:g} s")
    bulk_prony: list[tuple[float, float]] = Field(default_factory=list, max_length=50,
                                                  description="bulk Prony terms [(k_i [-], tau_i [s]), ...]: k_i >= 0, "
                                                              f"sum k_i < 1, tau_i >= {PRONY_TAU_MIN:g} s")
    volumetric: Literal["quadratic", "logarithmic", "simo_miehe"] = Field(
        "quadratic", description="volumetric energy of model = 'abaqus': K/2 (J-1)^2 (ABAQUS NEO HOOKE), K/2 (ln J)^2, or "
                                 "K/4 (J^2-1-2 ln J) (ABAQUS ARRUDA-BOYCE); see grainpress.fem.materials")

    @model_validator(mode="after")
    def _prony(self):
        for name, terms, sym in (("shear_prony", self.shear_prony, "g"), ("bulk_prony", self.bulk_prony, "k")):
            if terms and self.model != "abaqus":
                raise ValueError(f"material.{name}: viscoelastic Prony terms need model = 'abaqus' (dev/vol split)")
            for i, (w, tau) in enumerate(terms):
                if w < 0:
                    raise ValueError(f"material.{name}[{i}]: {sym}_i must be >= 0 (got {w!r})")
                if tau < PRONY_TAU_MIN:
                    raise ValueError(f"material.{name}[{i}]: the relaxation time tau_i = {tau!r} s is below "
                                     f"{PRONY_TAU_MIN:g} s, far below the stable step of any of these meshes")
            if sum(w for w, _ in terms) >= 1:
                raise ValueError(f"material.{name}: the weights {sym}_i must sum to less than 1 "
                                 f"(got {sum(w for w, _ in terms)!r})")
        if self.volumetric != "quadratic" and self.model != "abaqus":
            raise ValueError(f"material.volumetric: {self.volumetric!r} needs model = 'abaqus' (the 'neohookean' "
                             f"model has its own volumetric energy lambda/2 (ln J)^2)")
        return self


class FemContactTable(Model):
    penalty: float = Field(10.0, gt=0, description="normal penalty eps_n = penalty E* / h_boundary [-]")
    tangential_ratio: float = Field(1.0, ge=0, description="tangential over normal penalty [-]")
    friction: float = Field(0.2, ge=0, le=2, description="particle-particle Coulomb friction coefficient [-] (the "
                                                        "studies use 0-0.8; at most 2)")
    wall_friction: float = Field(0.0, ge=0, le=2, description="particle-wall Coulomb friction coefficient [-] (at most 2)")
    max_depth: float = Field(0.5, gt=0, le=1, description="deepest accepted penetration, fraction of the master radius [-]")


class FemSolverTable(Model):
    type: Literal["explicit", "implicit"] = Field("explicit", description="explicit dynamics or implicit quasi-static Newton-Raphson")
    damping: float = Field(35.0, ge=0, description="mass-proportional damping alpha (explicit) [1/s]")
    damping_reference: Literal["absolute", "affine"] = Field(
        "absolute", description="velocity the damping acts on: absolute, or relative to the affine flow imposed by the walls/cell (explicit)")
    mass_scaling: float = Field(1.0, ge=1, description="factor on every density (explicit) [-]")
    target_dt: float = Field(0.0, ge=0, description="raise element densities so that the stable step reaches this (explicit; 0 = off) [s]")
    dt_safety: float = Field(0.8, gt=0, le=1, description="fraction of the critical step (explicit) [-]")
    rayleigh_beta: float = Field(0.0, ge=0, le=1.0, description="stiffness-proportional Rayleigh damping beta K (explicit; implicit per body, the co-rotated stiffness at rest; the neo-Hookean study's 1e-4) [s]")
    dt: float = Field(0.0, ge=0, le=1.0, description="fixed explicit step; above the lumped-mass stable step the deformation modes get selective mass scaling, rigid-body modes none (0 = the lumped-mass stable step) [s]")
    load_step: float = Field(0.1, gt=0, description="duration of one implicit load step [s]")
    regularization: float = Field(1e-4, ge=0, description="implicit numerical viscosity over mu0 [-]")

    @model_validator(mode="after")
    def _per_body(self):
        if (self.rayleigh_beta > 0 or self.dt > 0) and self.type != "explicit":
            raise ValueError("rayleigh_beta and dt apply to type = 'explicit' (the implicit solver is quasi-static)")
        if self.dt > 0 and self.target_dt > 0:
            raise ValueError("dt (a fixed step with selective mass scaling) and target_dt (element-wise density "
                             "scaling) exclude each other: set one of them to 0")
        return self


class FemLoadingTable(Model):
    wall_velocity: float = Field(0.035, gt=0, description="speed of the top wall (box, plates) [m/s]")
    strain_rate: float = Field(0.03, gt=0, description="nominal strain rate of a periodic cell [1/s]")
    target_packing_fraction: float = Field(0.95, gt=0, lt=1, description="end of loading (box) [-]")
    target_strain: float = Field(0.4, gt=0, lt=0.9, description="end of loading (plates, periodic cells) [-]")
    target_porosity: float = Field(0.0, ge=0, lt=1, description="end of loading of a periodic cell when reached first (0 = off) [-]")
    unload: bool = Field(False, description="reverse the loading once the target is reached")
    max_time: float = Field(1e9, gt=0, description="simulated time limit [s]")


class FemScenario(StepCountedScenario):
    """Scenario of the 2D finite-strain FEM engine (see the module docstring)."""

    kind: Literal["fem"]
    run: RunSettings = Field(default_factory=RunSettings)
    geometry: FemGeometry = Field(default_factory=FemGeometry)
    material: FemMaterialTable = Field(default_factory=FemMaterialTable)
    contact: FemContactTable = Field(default_factory=FemContactTable)
    solver: FemSolverTable = Field(default_factory=FemSolverTable)
    loading: FemLoadingTable = Field(default_factory=FemLoadingTable)

    def n_elements(self) -> int:
        """Triangles of the mesh: particles x triangles per particle."""
        geo = self.geometry
        n = {"box": geo.n_particles, "random_periodic": geo.n_particles, "square_lattice": 1,
             "hexagonal_lattice": 2, "disk_between_plates": 1}[geo.type]
        return n * geo.n_triangles

    def loading_time_bound(self) -> float:
        """A lower bound of the simulated time the loading takes [s] (capped at
        ``loading.max_time``): the wall travel or cell strain to the target at the given
        speed, the solid area kept (a compressible solid only needs more)."""
        geo, load = self.geometry, self.loading
        if geo.type == "box":
            a, b = geo.d_min, geo.d_max
            ed2 = (a * a + a * b + b * b) / 3.0 if geo.distribution == "number" else a * b
            area = geo.n_particles * math.pi * ed2 / 4.0
            width = geo.width if geo.width is not None else math.sqrt(area / geo.packing_fraction * 0.42 / 0.51)
            height = area / (geo.packing_fraction * width)
            travel = height * max(0.0, 1.0 - geo.packing_fraction / load.target_packing_fraction)
            t = travel / load.wall_velocity
        elif geo.type == "disk_between_plates":
            t = load.target_strain * geo.diameter / load.wall_velocity
        else:
            phi0 = {"square_lattice": math.pi / 4.0, "hexagonal_lattice": math.pi / (2.0 * math.sqrt(3.0))}.get(
                geo.type, geo.packing_fraction)
            strain = load.target_strain
            if load.target_porosity > 0:
                strain = min(strain, max(0.0, 1.0 - phi0 / (1.0 - load.target_porosity)))
            t = strain / load.strain_rate
        return min(t, load.max_time)

    def stable_dt_bound(self) -> float:
        """An upper bound of the explicit time step [s]: dt_safety x (smallest altitude /
        dilatational wave speed), the altitude of the mean triangle of the largest disk
        (no triangle of area A has a smaller altitude than sqrt(sqrt(3) A)) and the wave
        modulus lambda + 2 mu, or target_dt when density scaling reaches it."""
        geo, m, s = self.geometry, self.material, self.solver
        d = geo.d_max if geo.type in ("box", "random_periodic") else geo.diameter
        h = math.sqrt(math.sqrt(3.0) * math.pi * d * d / (4.0 * geo.n_triangles))
        mu = m.young / (2.0 * (1.0 + m.poisson))
        lam = m.young * m.poisson / ((1.0 + m.poisson) * (1.0 - 2.0 * m.poisson))
        c = math.sqrt((lam + 2.0 * mu) / (m.density * s.mass_scaling))
        return max(s.dt_safety * max(h / c, s.target_dt), s.dt)

    def _steps_problem(self) -> str | None:
        s, geo, load, m = self.solver, self.geometry, self.loading, self.material
        if s.type == "explicit" and s.dt_safety < limits.MIN_DT_FRACTION:
            return (f"solver.dt_safety: {s.dt_safety:g} is below {limits.MIN_DT_FRACTION:g} of the critical "
                    f"step; the loading could not end (typically 0.5-0.9)")
        t = self.loading_time_bound()
        speed = "loading.wall_velocity" if geo.type in ("box", "disk_between_plates") else "loading.strain_rate"
        target = {"box": "loading.target_packing_fraction from geometry.packing_fraction and geometry.n_particles, "
                         "geometry.d_min, geometry.d_max, geometry.width",
                  "disk_between_plates": "loading.target_strain of geometry.diameter"}.get(
            geo.type, "loading.target_strain (or loading.target_porosity)")
        if s.type == "implicit":
            field, dt, how = "solver.load_step", s.load_step, f"implicit steps of solver.load_step = {s.load_step:g} s"
        else:
            dt = self.stable_dt_bound()
            field = speed
            how = (f"explicit steps of at most {dt:.3g} s: solver.dt_safety = {s.dt_safety:g} x the critical step of "
                   f"the mesh (geometry.n_triangles = {geo.n_triangles}, the disk size, material.young = "
                   f"{m.young:g} Pa, material.poisson = {m.poisson:g}, material.density = {m.density:g} kg/m3, "
                   f"solver.mass_scaling, solver.target_dt, solver.dt)")
        msg = limits.steps_error(field, t / dt, f"loading to {target} at {speed} = "
                                 f"{load.wall_velocity if speed.endswith('velocity') else load.strain_rate:g} takes at "
                                 f"least {t:.3g} s (capped by loading.max_time) in {how}",
                                 hint=f"raise {speed}" + (" or solver.load_step" if s.type == "implicit" else
                                                          ", coarsen the mesh or use mass scaling"))
        if msg:
            return msg
        return None

    def preflight(self) -> None:
        """Before meshing: the memory of the mesh and its work arrays."""
        n = self.n_elements()
        per = (limits.BYTES_PER_FEM_TRIANGLE_IMPLICIT if self.solver.type == "implicit"
               else limits.BYTES_PER_FEM_TRIANGLE_EXPLICIT)
        limits.check_memory("geometry.n_triangles", n * per,
                            f"{n} triangles (geometry.n_particles x geometry.n_triangles) x ~{limits.format_bytes(per)}",
                            hint="lower geometry.n_particles or geometry.n_triangles")

    def build(self) -> "FemEngine":
        self.preflight()
        return FemEngine(self)


def _material(t: FemMaterialTable) -> Material:
    g = np.array([p[0] for p in t.shear_prony]) if t.shear_prony else np.zeros(0)
    tg = np.array([p[1] for p in t.shear_prony]) if t.shear_prony else np.zeros(0)
    k = np.array([p[0] for p in t.bulk_prony]) if t.bulk_prony else np.zeros(0)
    tk = np.array([p[1] for p in t.bulk_prony]) if t.bulk_prony else np.zeros(0)
    return Material(t.young, t.poisson, t.density, t.model, g, tg, k, tk, t.volumetric)


class FemEngine:
    """Engine protocol (:mod:`grainpress.engine`) over the FEM parts: the assembly
    (:class:`~grainpress.fem.system.FemAssembly`), its state
    (:class:`~grainpress.fem.state.FemState`, which the checkpoints are) and the solver of
    ``solver.type`` (:mod:`~grainpress.fem.explicit`, :mod:`~grainpress.fem.implicit`).
    ``system`` is the same parts as one :class:`~grainpress.fem.solvers.FemSystem`, for
    scripts."""

    kind = "fem"
    _STAGES = ("loading", "unloading", "done")

    def __init__(self, scenario: FemScenario):
        self.scenario = sc = scenario
        threads = sc.run.threads or numba.config.NUMBA_NUM_THREADS
        numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))
        geo, load = sc.geometry, sc.loading
        mat = _material(sc.material)
        contact = ContactSettings(sc.contact.penalty, sc.contact.tangential_ratio, sc.contact.friction,
                                  sc.contact.wall_friction, sc.contact.max_depth)
        walls = None
        if geo.type == "box":
            width = geo.width
            if width is None:
                a, b = geo.d_min, geo.d_max  # E[D^2]: uniform by number, or pdf ~ 1/D^2 (volume)
                ed2 = (a * a + a * b + b * b) / 3.0 if geo.distribution == "number" else a * b
                area = geo.n_particles * np.pi * ed2 / 4.0
                width = float(np.sqrt(area / geo.packing_fraction * 0.42 / 0.51))
            mesh = random_box_packing(geo.n_particles, geo.d_min, geo.d_max, geo.packing_fraction, width,
                                      geo.distribution, sc.run.seed, geo.n_triangles)
            xmin, ymin, xmax, ymax = mesh.box
            walls = Walls.box(xmin, ymin, xmax, ymax, load.wall_velocity)
        elif geo.type == "disk_between_plates":
            r = 0.5 * geo.diameter
            mesh = assemble_disks(np.array([[0.0, 0.0]]), np.array([r]), geo.n_triangles)
            walls = Walls(np.array([[0.0, -r], [0.0, r]]), np.array([[0.0, 1.0], [0.0, -1.0]]),
                          np.array([[0.0, 0.0], [0.0, -load.wall_velocity]]))
        elif geo.type == "square_lattice":
            mesh = square_lattice_cell(geo.diameter, geo.n_triangles)
        elif geo.type == "hexagonal_lattice":
            mesh = hexagonal_lattice_cell(geo.diameter, geo.n_triangles)
        else:
            mesh = random_periodic_packing(geo.n_particles, geo.d_min, geo.d_max, geo.packing_fraction,
                                           geo.distribution, sc.run.seed, geo.n_triangles,
                                           preparation=geo.preparation,
                                           preparation_packing_fraction=geo.preparation_packing_fraction)
        s = sc.solver
        self.explicit = ExplicitSolver(s.damping, s.damping_reference, s.dt_safety, rayleigh_beta=s.rayleigh_beta,
                                       dt=s.dt)
        self.implicit = ImplicitSolver(s.regularization)
        self.assembly = FemAssembly(mesh, mat, contact, walls, mass_scaling=s.mass_scaling, target_dt=s.target_dt,
                                    cell_strain_rate=load.strain_rate if mesh.cell is not None else 0.0)
        self.state = self.assembly.initial_state()
        if s.type == "explicit" and self.explicit.per_body:  # the template check and eta, before any step
            ops = self.explicit.bodies(self.assembly)
            ops.prepare(self.explicit.stable_dt(self.assembly, self.state), self.state)
        #: the same parts as one object (scripts and tests drive it directly)
        self.system = FemSystem.from_parts(self.assembly, self.state, self.explicit, self.implicit)
        self.mesh_report = mesh_quality(mesh.points, mesh.triangles)
        self.stage = 0
        self.top0 = float(self.state.boundary.wall_point[1, 1]) if walls is not None else 0.0
        self.height0 = self._height()
        #: (packing fraction, stress, time, nominal strain) every 50 steps (each implicit step)
        self._curve: list[tuple[float, float, float, float]] = [self._curve_point()]

    # ------------------------------------------------------------------ protocol
    def _packing_fraction(self) -> float:
        return outputs.packing_fraction(self.assembly, self.state)

    def _height(self) -> float:
        bd = self.state.boundary
        if self.assembly.periodic:
            return float(bd.cell[1])
        return float(bd.wall_point[1, 1] - bd.wall_point[0, 1])

    def _stress(self) -> float:
        """Compressive stress on the loading boundary [Pa]: top-wall force over the width
        (box), over the diameter (plates: force per unit thickness / D), or minus the cell
        force over the cell width (periodic)."""
        bd, fo = self.state.boundary, self.state.forces
        if self.assembly.periodic:
            return float(-fo.cell_force[1] / bd.cell[0])
        if self.scenario.geometry.type == "box":
            width = float(bd.wall_point[3, 0] - bd.wall_point[2, 0])
            return float(fo.wall_force[1, 1] / width)
        return float(fo.wall_force[1, 1] / self.scenario.geometry.diameter)

    def _bottom_stress(self) -> float:
        """Compressive stress on the fixed bottom wall (box: force over the width) [Pa]; the
        top-wall stress for other geometries (see :meth:`_stress`)."""
        bd, fo = self.state.boundary, self.state.forces
        if self.assembly.periodic or self.scenario.geometry.type != "box":
            return self._stress()
        width = float(bd.wall_point[3, 0] - bd.wall_point[2, 0])
        return float(-fo.wall_force[0, 1] / width)

    def _curve_point(self):
        return (self._packing_fraction(), self._stress(), self.state.clock.time, self._strain())

    def _strain(self) -> float:
        """Nominal compressive strain of the loading direction: 1 - height / initial height
        (top wall, plate gap or cell size along y)."""
        return 1.0 - self._height() / self.height0

    def _loaded(self) -> bool:
        load, geo = self.scenario.loading, self.scenario.geometry
        if geo.type == "box":
            return self._packing_fraction() >= load.target_packing_fraction
        strain = 1.0 - self._height() / self.height0
        if (self.assembly.periodic and load.target_porosity > 0
                and 1.0 - self._packing_fraction() <= load.target_porosity):
            return True
        # round-off tolerance: n load steps of target/n reach the target to ~1e-16, not exactly
        return strain >= load.target_strain * (1.0 - 1e-9)

    def _unloaded(self) -> bool:
        if self.assembly.periodic:
            return self.assembly.cell_strain(self.state) <= 1e-12
        bd, fo = self.state.boundary, self.state.forces
        return fo.wall_force[1, 1] <= 0.0 or bd.wall_point[1, 1] >= self.top0

    def _update_stage(self):
        if self.state.clock.time >= self.scenario.loading.max_time:
            self.stage = 2
            return
        if self.stage == 0 and self._loaded():
            if self.scenario.loading.unload:
                self.start_unloading()
            else:
                self.stage = 2
        elif self.stage == 1 and self._unloaded():
            self.stage = 2

    def start_unloading(self) -> None:
        """Stage 1 from the next step on: the cell strain rate (periodic) or the loading
        wall's velocity (wall 1) reversed."""
        self.stage = 1
        if self.assembly.periodic:
            self.assembly.start_unloading(self.state)
        else:
            v = self.state.boundary.wall_velocity
            v[1] = -v[1]

    @property
    def step(self) -> int:
        return int(self.state.clock.step)

    @property
    def time(self) -> float:
        return float(self.state.clock.time)

    @property
    def finished(self) -> bool:
        return self.stage == 2

    @property
    def progress(self) -> float:
        """Fraction done, for the progress bar: the loading's way to its target (packing
        fraction of a box, strain of plates and cells, or porosity when that comes first),
        then with ``unload`` the way back (each half of the bar), or the share of
        ``max_time`` if larger; 1 only when finished."""
        if self.stage == 2:
            return 1.0
        load, geo = self.scenario.loading, self.scenario.geometry
        strain = self._strain()
        if geo.type == "box":
            pf0, target = self._curve[0][0], load.target_packing_fraction
            way = (self._packing_fraction() - pf0) / (target - pf0) if target > pf0 else 1.0
            strain_max = 1.0 - pf0 / target
        else:
            way = strain / load.target_strain
            if self.assembly.periodic and load.target_porosity > 0:
                pf0, pf_end = self._curve[0][0], 1.0 - load.target_porosity
                if pf_end > pf0:
                    way = max(way, (self._packing_fraction() - pf0) / (pf_end - pf0))
            strain_max = load.target_strain
        if not load.unload:
            f = way
        elif self.stage == 0:
            f = 0.5 * way
        else:
            f = 0.5 + 0.5 * (1.0 - strain / strain_max if strain_max > 0 else 1.0)
        f = max(f, self.state.clock.time / load.max_time)
        return float(min(max(f, 0.0), 0.999)) if np.isfinite(f) else 0.0

    @property
    def threads_used(self) -> int:
        """numba's threads, or 1 for a mesh below the solver's parallel threshold."""
        a = self.assembly
        return 1 if a.n_elements < a.parallel_min_elements else int(numba.get_num_threads())

    def advance(self, max_steps: int) -> int:
        done = 0
        a, st = self.assembly, self.state
        implicit = self.scenario.solver.type == "implicit"
        while done < max_steps and not self.finished:
            if implicit:
                self.implicit.step(a, st, self.scenario.solver.load_step)
            else:
                self.explicit.step(a, st)
            done += 1
            stage = self.stage
            self._update_stage()
            if implicit or st.clock.step % 50 == 0 or self.stage != stage:
                self._curve.append(self._curve_point())
        return done

    def record(self) -> dict[str, float]:
        a, st = self.assembly, self.state
        e = a.energies(st)
        pairs, length, per = outputs.contacts(a, st)
        pf = self._packing_fraction()
        row = {"time": st.clock.time, "step": float(st.clock.step), "dt": st.clock.dt, "packing_fraction": pf,
               "porosity": 1.0 - pf, "stress": self._stress(), "stage": float(self.stage),
               "mean_coordination": float(per.mean()), "n_contacts": float(pairs.shape[0]),
               "mean_contact_length": float(length.mean()) if length.size else 0.0,
               "kinetic_over_stored": e["kinetic"] / e["stored"] if e["stored"] > 0 else 0.0,
               "fluctuating_kinetic_over_stored": e["kinetic_fluctuation"] / e["stored"] if e["stored"] > 0 else 0.0,
               "bottom_stress": self._bottom_stress(),
               "min_nodal_J": float(outputs.nodal_J(a).min())}
        for k in ("stored", "contact", "kinetic", "viscous", "frictional", "damping", "external", "balance_error"):
            row[f"energy_{k}"] = float(e[k])
        if a.periodic:
            row["cell_strain"] = a.cell_strain(st)
        else:
            wf = st.forces.wall_force
            for w in range(wf.shape[0]):
                row[f"wall{w}_fx"] = float(wf[w, 0])
                row[f"wall{w}_fy"] = float(wf[w, 1])
        return row

    def snapshot(self) -> dict[str, Any]:
        a, st = self.assembly, self.state
        kin, bd = st.kinematics, st.boundary
        sig = outputs.element_stress(a)
        table = outputs.particle_table(a, st)
        pairs, length, per = outputs.contacts(a, st)
        snap: dict[str, Any] = {
            "kind": "fem", "time": st.clock.time, "step": st.clock.step,
            "mesh": {"points": kin.x.copy(), "triangles": a.tri.copy(), "particle": a.mesh.element_particle.copy(),
                     "point_data": {"displacement": kin.x - a.X, "velocity": kin.v.copy(),
                                    "nodal_J": outputs.nodal_J(a)},
                     "cell_data": {"stress": sig[:, :3].copy(), "stress_zz": sig[:, 3].copy(),
                                   "pressure": -(sig[:, 0] + sig[:, 1] + sig[:, 3]) / 3.0,
                                   "J": outputs.element_J(a)}},
            "walls": {"point": bd.wall_point.copy(), "normal": a.walls.normal.copy(),
                      "force": st.forces.wall_force.copy()},
            "particles": {"area": table[:, 0].copy(), "centroid": table[:, 1:3].copy(),
                          "projection": table[:, 3:5].copy(), "contacts": per.astype(np.int64),
                          "wall_contacts": outputs.wall_contacts(a, st).astype(np.int64)},
            "contacts": {"pairs": pairs.astype(np.int64), "length": length.copy()},
        }
        if a.periodic:
            snap["cell"] = {"size": bd.cell.copy(), "origin": np.zeros(2)}
        return snap

    def get_state(self) -> dict[str, np.ndarray | int | float | str]:
        """The FEM state's fields (:meth:`FemState.to_checkpoint`, with its version), the
        stage and the load curve."""
        out: dict[str, Any] = self.state.to_checkpoint()
        out["stage"] = int(self.stage)
        out["curve"] = np.array(self._curve, dtype=np.float64)
        return out

    def set_state(self, state: dict[str, Any]) -> None:
        st = self.state
        st.load_checkpoint(state)
        self.stage = int(state["stage"])
        curve = np.asarray(state["curve"], dtype=np.float64)
        if curve.ndim == 2 and curve.shape[1] == 3:  # checkpoints written before the strain column
            curve = np.column_stack([curve, np.full(curve.shape[0], np.nan)])
        self._curve = [tuple(r) for r in curve.reshape(-1, 4)]
        # refresh the output work arrays (stresses, nodal J) without touching the state
        x = st.kinematics.x
        self.assembly.evaluate(st, x, x, 0.0, np.zeros_like(st.boundary.wall_point))

    def summary(self) -> dict[str, float | int | str]:
        a, st = self.assembly, self.state
        e = a.energies(st)
        curve = np.array(self._curve)
        out = {"n_particles": a.mesh.n_particles, "n_elements": a.mesh.n_elements, "steps": st.clock.step,
               "time": st.clock.time, "final_packing_fraction": self._packing_fraction(),
               "max_stress": float(curve[:, 1].max()), "energy_external": e["external"],
               "energy_stored": e["stored"], "energy_viscous": e["viscous"], "energy_frictional": e["frictional"],
               "energy_damping": e["damping"], "energy_balance_error": e["balance_error"],
               "mesh_min_angle_deg": self.mesh_report["min_angle_deg"],
               "added_mass_fraction": float(a.added_mass_fraction), "rayleigh_alpha": float(self.explicit.damping),
               "rayleigh_beta": float(self.explicit.rayleigh_beta)}
        if self.scenario.solver.type == "explicit" and self.explicit.per_body and st.clock.step > 0:
            out.update(self.explicit.bodies(a).added_mass_report())
        if self.scenario.geometry.type == "disk_between_plates":
            # no container, so no packing fraction: the plates' force and travel instead
            del out["final_packing_fraction"]
            d = self.scenario.geometry.diameter
            out.update(max_force_per_thickness=float(curve[:, 1].max() * d),
                       max_plate_displacement=float(np.nanmax(curve[:, 3]) * d),
                       max_nominal_strain=float(np.nanmax(curve[:, 3])))
        return out

    def figures(self, run_dir: Path) -> list[Path]:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        curve = np.array(self._curve)
        fig, ax = plt.subplots(figsize=(5, 4))
        if self.scenario.geometry.type == "disk_between_plates":
            # force-displacement of the plates (no container: no packing fraction)
            d = self.scenario.geometry.diameter
            u, force = curve[:, 3] * d * 1e3, curve[:, 1] * d
            turn = int(np.nanargmax(curve[:, 3])) if np.isfinite(curve[:, 3]).any() else len(u) - 1
            ax.plot(u[:turn + 1], force[:turn + 1], "-", label="loading")
            if turn + 1 < len(u):
                ax.plot(u[turn:], force[turn:], "-", label="unloading")
            ax.set_xlabel("plate displacement [mm]")
            ax.set_ylabel("force per unit thickness [N/m]")
            ax.set_title(f"disk between plates (D = {d * 1e3:g} mm)")
            ax.legend(fontsize=8)
            name = "fem_force_displacement.png"
        else:
            ax.plot(curve[:, 0], curve[:, 1] / self.assembly.material.young, "-")
            ax.set_xlabel("packing fraction [-]")
            ax.set_ylabel("stress / E [-]")
            ax.set_yscale("symlog", linthresh=1e-5)
            ax.set_title("stress on the loading boundary")
            name = "fem_stress_packing_fraction.png"
        ax.grid(True, alpha=0.3)
        fig.tight_layout()
        path = Path(run_dir) / name
        fig.savefig(path, dpi=120)
        plt.close(fig)
        return [path]
