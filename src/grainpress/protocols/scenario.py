"""The ``lab`` scenario: prepare a DEM specimen, then run a list of stages, each ending on
a condition (coke study, sections 3-4).

::

    kind = "lab"
    [run]
    name = "triaxial"
    [specimen]
    count = 3000
    distribution = "mono"         # mono | uniform_number | uniform_volume | list
    radius = 1.87e-3              # [m]
    method = "cloud"              # cloud | expansion | deposition | file | state
    container = "box"             # box | cylinder | periodic
    porosity = 0.84               # cloud/expansion: porosity of the prepared container
    [material]                    # coke, Table 1
    density = 1377.0
    young = 681e6
    stiffness_ratio = 0.385
    friction_angle = 0.31         # [rad]
    local_damping = 0.4
    density_scaling = 100.0       # masses x 100, recorded in the summary
    [[stages]]
    type = "consolidate"
    pressure = 1.0e5
    [[stages]]
    type = "triaxial"
    axial_strain = 0.15
    strain_rate = 0.05

Stages: ``consolidate`` (every axis servo-controlled to ``pressure``; ends when every
wall stress is within ``stress_tol`` of it and the unbalanced force ratio is below
``unbalanced_tol``; the strain reference is reset at its end), ``triaxial`` (axial
strain rate, lateral servo at ``lateral_stress``; ends at the target axial strain: a
lower target than the current strain unloads, a higher one reloads), ``oedometer``
(upper platen at the rate, lower one and lateral walls fixed; ends at ``axial_strain`` or
``axial_stress``), ``probe`` (every wall stress-controlled to the state at the stage
start plus the Rendulic increment of ``norm`` and ``alpha_deg``; ends at equilibrium:
stresses within tolerance, unbalanced force and strain rate (``creep_rate``) low; the
strain response and eq. 25 are in the summary), ``hold`` (every axis servo-controlled at
the lateral pressure and the axial stress found at its start, until the specimen is at
rest: run it before probing a state taken on a loading path, whose creep would otherwise
be counted as the response), ``save`` (writes the engine's exact
state to an ``.npz`` file, from which ``method = "state"`` specimens start).  An optional
top-level ``[probe]`` table appends one probe stage, so that a campaign can vary
``probe.alpha_deg`` (see :mod:`grainpress.protocols.probes`).

Every servo-controlled stage has ``servo_law`` (``"proportional"``, the default, or
``"pi"``: no steady error when the walls must keep moving, e.g. the lateral walls of a
triaxial ramp) and ``integral_periods`` (PI integral time, in servo time constants); see
:mod:`grainpress.protocols.loading` for both laws.

Every stage tracks the inertial number ``I = eps_dot d sqrt(rho / p)`` with the
*scaled* density and warns (summary ``warnings``, a warning on the ``grainpress.lab``
logger) when ``I > 1e-3``.  A consolidation is judged on the part where the specimen
carries load, from the mean stress reaching half the target pressure on: before that a
loose specimen (a cloud) has no contact network to be quasi-static about, and its
collapse is dynamic by design (``I -> inf`` as ``p -> 0``); that part is reported as a
note, ``consolidate:<I under load> (<I before>, loose)`` in the summary's
``stage_max_inertial_number``.  The summary's peak is the largest axial stress of the
shear stages when the test goes on to larger strains at a lower stress; otherwise
``peak_reached`` is false and the ``*_at_peak`` values are null (``max_axial_stress_pa``
is there either way).
"""

from __future__ import annotations

import math
import zipfile
from pathlib import Path
from typing import Annotated, Any, Literal, Union

import numpy as np
from pydantic import Field, model_validator

from ..analysis import inertial_number, peak, rendulic_second_order_work, triaxial_stress_ratio, unstable_cones
from ..dem import preparation as prep
from .. import limits
from ..engine import SimulationClock
from ..errors import ScenarioError
from ..paths import active_write_root, check_state_file, load_npz, output_path, read_xyzr_checked
from ..scenario import InputPath, Model, OutputPath, RunSettings, StepCountedScenario
from ..threads import engine_threads, kernel_threads
from ..log import get_logger
from . import loading as ld

log = get_logger("lab")
QUASI_STATIC_I = 1e-3
#: a consolidation's inertial number counts from the mean stress reaching this fraction of its pressure
LOADED_FRACTION = 0.5
#: the test must go on this far in axial strain past the largest stress for it to be a peak
PEAK_STRAIN_MARGIN = 1e-3
#: the largest interparticle friction angle accepted [rad]: 60 deg (mu = tan 60 = 1.73)
FRICTION_ANGLE_MAX = math.radians(60.0)
#: arrays a state file of a save stage holds (besides the simulation's other arrays)
STATE_KEYS = ("lab.material", "lab.container", "lab.lo", "lab.hi", "lab.ref_lengths", "lab.ref_volume",
              "particles.position", "particles.radius", "dt", "step", "time")


class SpecimenSpec(Model):
    """``[specimen]``: particles, container and preparation method."""

    count: int = Field(300, ge=2, le=2_000_000, description="number of spheres")
    distribution: Literal["mono", "uniform_number", "uniform_volume", "list"] = Field("mono", description="size distribution")
    radius: float = Field(1.87e-3, gt=0, le=1.0, description="radius for mono [m]")
    radius_min: float | None = Field(None, gt=0, le=1.0, description="smallest radius [m] (uniform_*)")
    radius_max: float | None = Field(None, gt=0, le=1.0, description="largest radius [m] (uniform_*)")
    classes: list[tuple[float, float]] | None = Field(None, description="(diameter [m], volume fraction) pairs (list)")
    method: Literal["cloud", "expansion", "deposition", "file", "state"] = Field("cloud", description="preparation method")
    container: Literal["box", "cylinder", "periodic"] = Field("box", description="container")
    porosity: float = Field(0.84, gt=0.3, lt=0.99, description="porosity of the prepared container (cloud, expansion) [-]")
    aspect: float = Field(1.0, gt=0.2, le=5.0, description="height / width of the container [-]")
    file: InputPath | None = Field(None, description="x y z r packing file (method = file; read from anywhere, checked "
                                                     "line by line before the run)")
    state_file: InputPath | None = Field(None, description=".npz written by a save stage (method = state; read from "
                                                           "anywhere, checked before the run)")
    export: OutputPath | None = Field(None, description="write the prepared packing as x y z r to this file (in a "
                                                        "scenario file: relative, under the run directory or --write-root)")
    grow_steps: int = Field(4000, ge=10, le=10_000_000, description="radius-expansion steps [steps]")

    @model_validator(mode="after")
    def _needs(self):
        if self.method == "file" and self.file is None:
            raise ValueError("specimen.file: required for method = 'file'")
        if self.method == "state" and self.state_file is None:
            raise ValueError("specimen.state_file: required for method = 'state'")
        return self


class LabMaterial(Model):
    """``[material]``: linear Cundall-Strack spheres (YADE FrictMat), frictionless walls."""

    density: float = Field(1377.0, gt=0, le=1e5, description="grain density [kg/m3]")
    young: float = Field(681e6, gt=0, le=1e13, description="Young's modulus E: contact stiffness kn = E R [Pa]")
    stiffness_ratio: float = Field(0.385, gt=0, le=1.0, description="kt / kn [-]")
    friction_angle: float = Field(0.31, ge=0, le=FRICTION_ANGLE_MAX, description="interparticle friction angle [rad] "
                                  "(at most 60 deg = 1.047 rad, mu = 1.73; the coke study uses 0.31 rad)")
    local_damping: float = Field(0.4, ge=0, lt=1, description="Cundall's local damping (YADE NewtonIntegrator damping) [-]")
    density_scaling: float = Field(1.0, ge=1.0, le=1e8, description="factor on every mass (explicit, recorded) [-]")

    def params(self) -> prep.MaterialParams:
        return prep.MaterialParams(density=self.density, young=self.young, stiffness_ratio=self.stiffness_ratio,
                                   friction_angle=self.friction_angle, local_damping=self.local_damping,
                                   density_scaling=self.density_scaling)


class LabIntegration(Model):
    """``[integration]``: time step and how often end conditions are tested."""

    dt_safety: float = Field(0.3, gt=0, le=1.0, description="dt = dt_safety x min sqrt(m/k) [-]")
    dt: float | None = Field(None, gt=0, description="time step [s] (overrides dt_safety)")
    check_every: int = Field(100, ge=1, le=1_000_000, description="steps between end-condition tests [steps]")


_LAW_DOC = ("servo law of the stress-controlled walls: 'proportional' (steady error when a wall must keep moving) "
            "or 'pi' (proportional-integral, holds the target under a steady ramp; see protocols.loading)")
_NI_DOC = "PI law: integral time in servo time constants n_i [-] (>= 1; no overshoot for g n_i >= 4, see protocols.loading)"


class _Servo(Model):
    rate_max: float = Field(0.5, gt=0, le=100.0, description="largest servo strain rate [1/s]")
    servo_periods: float = Field(1.0, gt=0.2, le=1000.0, description="servo time constant in wave transit times [-]")
    servo_law: Literal["proportional", "pi"] = Field("proportional", description=_LAW_DOC)
    integral_periods: float = Field(4.0, ge=1.0, le=1e4, description=_NI_DOC)
    max_time: float = Field(20.0, gt=0, description="simulated-time limit of the stage; reaching it is a warning [s]")


class ConsolidateStage(_Servo):
    type: Literal["consolidate"]
    pressure: float = Field(..., gt=0, le=1e9, description="isotropic target stress [Pa]")
    stress_tol: float = Field(0.01, gt=0, le=0.5, description="relative tolerance on every wall stress [-]")
    unbalanced_tol: float = Field(0.01, gt=0, le=1.0, description="unbalanced force ratio to reach [-]")


class TriaxialStage(_Servo):
    type: Literal["triaxial"]
    axial_strain: float = Field(..., ge=-0.5, le=0.6, description="target axial strain, compression positive [-]")
    strain_rate: float = Field(0.05, gt=0, le=100.0, description="axial strain rate magnitude [1/s]")
    lateral_stress: float | None = Field(None, gt=0, le=1e9, description="lateral stress [Pa] (default: last consolidation)")


class OedometerStage(_Servo):
    type: Literal["oedometer"]
    axial_strain: float | None = Field(None, gt=-0.5, le=0.9, description="target axial strain [-]")
    axial_stress: float | None = Field(None, gt=0, le=1e10, description="target axial (platen) stress [Pa]")
    strain_rate: float = Field(0.05, gt=-100.0, le=100.0, description="platen strain rate, compression positive [1/s]")

    @model_validator(mode="after")
    def _target(self):
        if self.axial_strain is None and self.axial_stress is None:
            raise ValueError("stages.oedometer: give axial_strain and/or axial_stress")
        if self.strain_rate == 0:
            raise ValueError("stages.oedometer.strain_rate: must be non-zero [1/s]")
        return self


class ProbeStage(_Servo):
    type: Literal["probe"] = "probe"
    alpha_deg: float = Field(..., ge=0, lt=360, description="Rendulic angle alpha [deg]")
    norm: float = Field(1.0e4, ge=0, le=1e9, description="norm of the stress increment |dsigma| [Pa] (0: creep reference)")
    duration: float | None = Field(None, gt=0, description="fixed probe duration [s] instead of the equilibrium end")
    stress_tol: float = Field(0.02, gt=0, le=0.5, description="tolerance on every stress, fraction of norm [-]")
    unbalanced_tol: float = Field(0.01, gt=0, le=1.0, description="unbalanced force ratio to reach [-]")
    rate_max: float = Field(0.05, gt=0, le=100.0, description="largest servo strain rate [1/s] (study: 0.05)")
    servo_periods: float = Field(3.0, gt=0.2, le=1000.0, description="servo time constant in wave transit times [-]")
    creep_rate: float = Field(2e-3, gt=0, le=10.0, description="largest strain rate over the last check interval [1/s]")
    max_time: float = Field(0.2, gt=0, description="simulated-time limit [s]; an unstable direction never equilibrates")


class ProbeTable(Model):
    """``[probe]``: one probe stage appended after ``stages`` (campaign-friendly)."""

    alpha_deg: float = Field(..., ge=0, lt=360, description="Rendulic angle alpha [deg]")
    norm: float = Field(1.0e4, ge=0, le=1e9, description="|dsigma| [Pa] (0: creep reference run)")
    duration: float | None = Field(None, gt=0, description="fixed probe duration [s] instead of the equilibrium end")
    rate_max: float = Field(0.05, gt=0, le=100.0, description="largest servo strain rate [1/s]")
    servo_periods: float = Field(3.0, gt=0.2, le=1000.0, description="servo time constant in wave transit times [-]")
    stress_tol: float = Field(0.02, gt=0, le=0.5, description="tolerance, fraction of norm [-]")
    unbalanced_tol: float = Field(0.01, gt=0, le=1.0, description="unbalanced force ratio [-]")
    creep_rate: float = Field(2e-3, gt=0, le=10.0, description="largest strain rate over the last check interval [1/s]")
    max_time: float = Field(0.2, gt=0, description="simulated-time limit [s]; an unstable direction never equilibrates")
    servo_law: Literal["proportional", "pi"] = Field("proportional", description=_LAW_DOC)
    integral_periods: float = Field(4.0, ge=1.0, le=1e4, description=_NI_DOC)


class HoldStage(_Servo):
    type: Literal["hold"]
    lateral_stress: float | None = Field(None, gt=0, le=1e9, description="lateral target [Pa] (default: last consolidation)")
    axial_stress: float | None = Field(None, gt=0, le=1e10, description="axial target [Pa] (default: measured at the stage start)")
    stress_tol: float = Field(0.005, gt=0, le=0.5, description="relative tolerance on every wall stress [-]")
    unbalanced_tol: float = Field(0.002, gt=0, le=1.0, description="unbalanced force ratio to reach [-]")
    creep_rate: float = Field(2e-3, gt=0, le=10.0, description="largest strain rate over the last check interval [1/s]")
    servo_periods: float = Field(3.0, gt=0.2, le=1000.0, description="servo time constant in wave transit times [-]")
    max_time: float = Field(0.5, gt=0, description="simulated-time limit [s]")


class SaveStage(Model):
    type: Literal["save"]
    file: OutputPath = Field(..., description="path of the .npz state to write (in a scenario file: relative, under the "
                                              "run directory or --write-root)")


Stage = Annotated[Union[ConsolidateStage, TriaxialStage, OedometerStage, ProbeStage, HoldStage, SaveStage],
                  Field(discriminator="type")]


class LabScenario(StepCountedScenario):
    """A lab test: specimen preparation then stages (see the module docstring)."""

    kind: Literal["lab"]
    run: RunSettings = Field(default_factory=RunSettings)
    specimen: SpecimenSpec = Field(default_factory=SpecimenSpec)
    material: LabMaterial = Field(default_factory=LabMaterial)
    integration: LabIntegration = Field(default_factory=LabIntegration)
    stages: list[Stage] = Field(default_factory=list)
    probe: ProbeTable | None = None

    @model_validator(mode="after")
    def _stages(self):
        if not self.stages and self.probe is None:
            raise ValueError("stages: give at least one stage (or a [probe] table)")
        return self

    def all_stages(self) -> list:
        out = list(self.stages)
        if self.probe is not None:
            out.append(ProbeStage(type="probe", **self.probe.model_dump()))
        return out

    def critical_dt_bounds(self) -> tuple[float, float] | None:
        """``(low, high)`` bounds of the critical step min sqrt(m/k) [s] of a generated
        specimen (None for method = file or state): the smallest sphere with scaled mass,
        body stiffness 2 E r in series with at most as stiff a partner."""
        sp, mat = self.specimen, self.material
        if sp.method in ("file", "state"):
            return None
        if sp.distribution == "mono":
            r = sp.radius
        elif sp.distribution == "list":
            r = 0.5 * min(d for d, _ in sp.classes) if sp.classes else None
        else:
            r = sp.radius_min
        if r is None:
            return None
        m = mat.density * mat.density_scaling * 4.0 / 3.0 * math.pi * r**3
        return math.sqrt(m / (2.0 * mat.young * r)), math.sqrt(m / (mat.young * r))

    def _steps_problem(self) -> str | None:
        integ = self.integration
        if integ.dt_safety < limits.MIN_DT_FRACTION:
            return (f"integration.dt_safety: {integ.dt_safety:g} is below {limits.MIN_DT_FRACTION:g} of the "
                    f"critical step; the stages could not end (typically 0.3-0.5)")
        bounds = self.critical_dt_bounds()
        if bounds is None:
            return None
        if integ.dt is not None and integ.dt < limits.MIN_DT_FRACTION * bounds[0]:
            span = sum(float(st.duration if getattr(st, "duration", None) else getattr(st, "max_time", 0.0))
                       for st in self.all_stages())
            return (
                f"integration.dt: {integ.dt:g} s is below {limits.MIN_DT_FRACTION:g} x the critical step (at least "
                f"{bounds[0]:.3g} s for these spheres): the stages (up to {span:g} s of simulated time) could need "
                f"{span / integ.dt:.3g} steps; give dt_safety (0.3-0.5) instead")
        dt = integ.dt if integ.dt is not None else integ.dt_safety * bounds[1]
        mat = self.material
        how = (f"integration.dt = {dt:g} s" if integ.dt is not None else
               f"dt <= {dt:.3g} s: integration.dt_safety = {integ.dt_safety:g} x the critical step of "
               f"specimen.radius (radius_min, classes), material.density = {mat.density:g} kg/m3 x "
               f"material.density_scaling = {mat.density_scaling:g} and material.young = {mat.young:g} Pa")
        for i, st in enumerate(self.all_stages()):
            if st.type == "probe" and st.duration is not None:
                where = f"stages[{i}].duration" if i < len(self.stages) else "probe.duration"
                msg = limits.steps_error(where, st.duration / dt, f"{where} = {st.duration:g} s at {how}")
                if msg:
                    return msg
        return None

    def preflight(self) -> None:
        """Before anything is allocated: the packing or state file (existence, format),
        the memory the spheres need, the written paths under the write root."""
        sp = self.specimen
        per = limits.BYTES_PER_DEM_PARTICLE
        if sp.method == "file":
            cap = max(1, limits.available_memory() // per)
            _, radius = read_xyzr_checked("specimen.file", sp.file, max_rows=cap)
            limits.check_memory("specimen.file", radius.size * per,
                                f"the {radius.size} spheres of {sp.file} x ~{limits.format_bytes(per)}")
        elif sp.method == "state":
            _checked_state(sp.state_file)
        else:
            limits.check_memory("specimen.count", sp.count * per, f"{sp.count} spheres x ~{limits.format_bytes(per)}",
                                hint="lower specimen.count")
        if sp.export:
            output_path("specimen.export", sp.export, check_only=True)
        for i, st in enumerate(self.stages):
            if st.type == "save":
                output_path(f"stages[{i}].file", st.file, check_only=True)

    def build(self) -> "LabEngine":
        self.preflight()
        return LabEngine(self)


# ------------------------------------------------------------------------ engine
_ROW_KEYS = ("time", "stage", "sigma_x", "sigma_y", "sigma_z", "p", "q", "eta", "eps_x", "eps_y", "eps_z", "eps_v",
             "porosity", "coordination_number", "n_contacts", "kinetic_energy", "unbalanced_force", "inertial_number")


def _checked_state(path: str) -> dict[str, Any]:
    """The arrays of a save stage's state file, checked: an .npz of plain arrays with the
    lab keys, positions (N, 3) and radii (N,) finite; ScenarioError naming the field."""
    field = "specimen.state_file"
    if not Path(path).exists():
        raise ScenarioError(f"{field}: {path!r} does not exist (write it with a stage type = 'save')")
    p = check_state_file(field, path, STATE_KEYS)
    with zipfile.ZipFile(p) as z:
        size = sum(i.file_size for i in z.infolist())
    limits.check_memory(field, 3 * size, f"the arrays of {path} ({limits.format_bytes(size)}) and the simulation")
    state = load_npz(field, p)
    pos = np.asarray(state["particles.position"])
    rad = np.asarray(state["particles.radius"])
    if pos.ndim != 2 or pos.shape[1] != 3 or rad.shape != (pos.shape[0],) or pos.shape[0] < 1 \
            or not (np.issubdtype(pos.dtype, np.number) and np.issubdtype(rad.dtype, np.number)):
        raise ScenarioError(f"{field}: {path!r}: particles.position must be (N, 3) and particles.radius (N,) numbers "
                            f"(got {pos.shape} and {rad.shape}); it was not written by a stage type = 'save'")
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(rad)) and np.all(rad > 0)):
        raise ScenarioError(f"{field}: {path!r}: positions and radii must be finite and radii > 0")
    if not (isinstance(state["dt"], float) and math.isfinite(state["dt"]) and state["dt"] > 0):
        raise ScenarioError(f"{field}: {path!r}: dt must be a finite time step > 0 s (got {state['dt']!r})")
    return state


def _load_state_file(path: str) -> dict[str, Any]:
    return _checked_state(path)


class LabEngine(SimulationClock):
    """:class:`~grainpress.engine.Engine` of a :class:`LabScenario`."""

    kind = "dem"

    def __init__(self, scenario: LabScenario):
        self.scenario = sc = scenario
        self.threads = engine_threads(sc.run.threads)
        rng = np.random.default_rng(sc.run.seed)
        sp = sc.specimen
        mat = sc.material.params()
        dts = sc.integration.dt_safety
        loaded = None
        if sp.method == "state":
            loaded = _load_state_file(sp.state_file)
            if str(loaded.get("lab.material", "")) != sc.material.model_dump_json():
                raise ScenarioError(f"material: must equal the [material] of the run that wrote {sp.state_file!r} "
                                    f"(friction is not part of the saved state); it was {loaded.get('lab.material')}")
            try:
                c = prep.Container(str(loaded["lab.container"]), np.asarray(loaded["lab.lo"], float),
                                   np.asarray(loaded["lab.hi"], float))
            except (KeyError, ValueError, TypeError) as exc:
                raise ScenarioError(f"specimen.state_file: {sp.state_file!r}: the container cannot be read ({exc})") from None
            sim = prep.make_simulation(np.asarray(loaded["particles.position"]), np.asarray(loaded["particles.radius"]), c, mat,
                                       dt=float(loaded["dt"]))
            spec = prep.Specimen(sim, c, mat, {"method": "state", "file": sp.state_file})
        elif sp.method == "file":
            spec = prep.prepare_from_file(sp.file, sp.container, mat, dt_safety=dts)
        else:
            radius = prep.size_distribution(rng, sp.count, sp.distribution, sp.radius, sp.radius_min, sp.radius_max, sp.classes)
            if sp.method == "cloud":
                spec = prep.prepare_cloud(rng, radius, sp.container, sp.porosity, mat, sp.aspect, dt_safety=dts)
            elif sp.method == "expansion":
                spec = prep.prepare_expansion(rng, radius, sp.container, sp.porosity, mat, sp.aspect, grow_steps=sp.grow_steps,
                                              dt_safety=dts)
            else:
                spec = prep.prepare_deposition(rng, radius, sp.container, mat, dt_safety=dts)
        if sc.integration.dt is not None:
            if sc.integration.dt > spec.sim.critical_dt:
                raise ScenarioError(f"integration.dt: {sc.integration.dt:.4g} s is above the critical time step "
                                    f"{spec.sim.critical_dt:.4g} s")
            spec.sim.dt = float(sc.integration.dt)
        self._pending_export = None
        if sp.export:
            # under a write root (a run of the command line or a sweep) the run directory
            # is created after the engine: the packing is written at the first advance
            export = (spec.sim.particles.position.copy(), spec.sim.particles.radius.copy())
            if active_write_root() is None:
                self._write_export(export)
            else:
                self._pending_export = export
        self.spec = spec
        self.sim = sim = spec.sim
        p = sim.particles
        self.loading = ld.Loading(spec.container.kind, mat.young, float(p.radius.mean()),
                                  float((4 / 3 * np.pi * p.radius**3).sum()), float(p.mass.sum()))
        ld.attach(sim, self.loading)
        self.stages = sc.all_stages()
        self.stage_index = 0
        self.stage_start_step = sim.step
        self.stage_start_time = sim.time
        self.stage_sigma0 = np.zeros(3)
        self.stage_len0 = np.ones(3)
        self.prev_lengths = np.ones(3)
        self.last_pressure = 0.0
        self.statuses: list[str] = []
        self.stage_inertials: list[str] = []
        self.warnings: list[str] = []
        self.stage_max_inertial = 0.0
        self.stage_max_loose_inertial = 0.0  # consolidation: before the specimen carries load
        self.probe_results: list[list[float]] = []
        self._rows: list[list[float]] = []
        self._entered = False
        L, _ = self.loading.geometry(sim)
        self.loading.ref_lengths = L.copy()
        self.ref_volume = self.loading.volume(sim)
        self.initial_porosity = float("nan")
        if loaded is not None:
            sim_keys = {k: v for k, v in loaded.items() if not k.startswith(("lab.", "engine."))}
            try:
                sim.set_state(sim_keys)
            except (KeyError, ValueError, TypeError, IndexError) as exc:
                raise ScenarioError(f"specimen.state_file: {sp.state_file!r} is not a complete state of a save stage "
                                    f"({type(exc).__name__}: {exc})") from None
            self.loading._cache_step = -1
            self.loading.ref_lengths = np.asarray(loaded["lab.ref_lengths"], float).copy()
            self.ref_volume = float(loaded["lab.ref_volume"])
            self.last_pressure = float(loaded["lab.last_pressure"])
            self.initial_porosity = float(loaded["lab.initial_porosity"])
            self.stage_start_step = sim.step
            self.stage_start_time = sim.time

    # ---------------------------------------------------------------- contract
    @property
    def finished(self) -> bool:
        return self.stage_index >= len(self.stages)

    def _stage_weight(self, k: int) -> float:
        """Expected simulated duration of stage ``k`` [s], rough: a strain stage's strain
        way over its rate; a consolidation 20% strain at its servo's top rate (the first,
        from a loose specimen) or 2% (a later one); a probe its duration; a hold 1% strain."""
        st = self.stages[k]
        if st.type == "save":
            return 0.0
        if st.type in ("triaxial", "oedometer") and getattr(st, "axial_strain", None) is not None:
            start = 0.0
            for prev in reversed(self.stages[:k]):
                if prev.type == "consolidate":
                    break
                if prev.type in ("triaxial", "oedometer") and getattr(prev, "axial_strain", None) is not None:
                    start = prev.axial_strain
                    break
            return max(abs(st.axial_strain - start), 1e-4) / abs(st.strain_rate)
        if st.type == "probe":
            return st.duration if st.duration is not None else min(st.max_time, 0.01 / st.rate_max)
        if st.type == "consolidate":
            first = not any(s.type == "consolidate" for s in self.stages[:k])
            return min(st.max_time, (0.2 if first else 0.02) / st.rate_max)
        return min(st.max_time, 0.01 / st.rate_max)

    @property
    def progress(self) -> float:
        """Fraction done for the progress bar and ETA: stages weighted by their expected
        simulated durations (:meth:`_stage_weight`); within a strain stage its strain way,
        within the others the simulated time over the expected duration (at most 95%)."""
        if self.finished:
            return 1.0
        w = [self._stage_weight(k) for k in range(len(self.stages))]
        total = sum(w)
        if total <= 0:
            return self.stage_index / len(self.stages)
        k = self.stage_index
        st = self.stages[k]
        f = 0.0
        if self._entered and w[k] > 0:
            if st.type in ("triaxial", "oedometer") and getattr(st, "axial_strain", None) is not None:
                ref = self.loading.ref_lengths
                e0 = float((ref[2] - self.stage_len0[2]) / ref[2])
                way = st.axial_strain - e0
                f = (self.strains()[2] - e0) / way if abs(way) > 1e-12 else 1.0
            else:
                f = (self.sim.time - self.stage_start_time) / w[k]
            f = min(max(f, 0.0), 0.95 if st.type not in ("triaxial", "oedometer") else 1.0)
        return float(min((sum(w[:k]) + f * w[k]) / total, 0.999))

    # ---------------------------------------------------------------- observables
    def stresses(self) -> np.ndarray:
        return ld.axis_stresses(self.sim, self.loading)

    def strains(self) -> np.ndarray:
        """Engineering strains (3,), compression positive, from the reference lengths."""
        L, _ = self.loading.geometry(self.sim)
        return (self.loading.ref_lengths - L) / self.loading.ref_lengths

    def porosity(self) -> float:
        return 1.0 - self.loading.solid_volume / self.loading.volume(self.sim)

    def unbalanced(self) -> float:
        return prep.unbalanced_force(self.sim)

    def inertial(self) -> float:
        """Inertial number of the current loading (``analysis.inertial_number``): the
        imposed axial strain rate (or, under pure servo control, the largest servo rate),
        mean diameter, the scaled grain density, mean stress (floor 1 Pa)."""
        s = self.stresses()
        pm = float(np.nanmean(s)) if np.any(np.isfinite(s)) else 0.0
        rho = self.loading.mass / self.loading.solid_volume
        imposed = np.isin(self.loading.modes, (ld.RATE, ld.PLATEN))
        # the imposed rate where there is one (servo corrections are transients), else the servo's
        rates = np.abs(self.loading.last_rate[imposed] if imposed.any() else self.loading.last_rate)
        rate = float(rates.max())
        return float(inertial_number(rate, 2 * self.loading.radius, rho, max(pm, 1.0)))

    def record(self) -> dict[str, float]:
        sim = self.sim
        s = self.stresses()
        e = self.strains()
        sl = 0.5 * (s[0] + s[1]) if np.all(np.isfinite(s[:2])) else float("nan")
        pm = (s[0] + s[1] + s[2]) / 3.0
        eta = float(triaxial_stress_ratio(s[2], sl)) if np.isfinite(sl) and (s[2] + 2 * sl) != 0 else float("nan")
        row = {
            "time": sim.time, "stage": float(min(self.stage_index, len(self.stages) - 1)), "sigma_x": s[0], "sigma_y": s[1], "sigma_z": s[2], "p": pm,
            "q": s[2] - sl, "eta": eta, "eps_x": e[0], "eps_y": e[1], "eps_z": e[2],
            "eps_v": float((self.ref_volume - self.loading.volume(sim)) / self.ref_volume), "porosity": self.porosity(),
            "coordination_number": sim.coordination(), "n_contacts": float(sim.n_contacts),
            "kinetic_energy": sim.energy()["kinetic"], "unbalanced_force": self.unbalanced(), "inertial_number": self.inertial(),
        }
        row = {k: float(v) for k, v in row.items()}
        self._rows.append([row[k] for k in _ROW_KEYS])
        return row

    def snapshot(self) -> dict[str, Any]:
        sim = self.sim
        p = sim.particles
        snap: dict[str, Any] = {
            "kind": "dem", "time": float(sim.time), "step": int(sim.step),
            "particles": {"position": p.position.copy(), "radius": p.radius.copy(), "velocity": p.velocity.copy(),
                          "angular_velocity": p.angular_velocity.copy(), "force": p.force.copy(), "torque": p.torque.copy(),
                          "mass": p.mass.copy(), "material": p.material.astype(np.int64), "id": p.id.astype(np.int64)},
            "contacts": sim.contacts(),
            "walls": {"kind": np.array([w.kind for w in sim.walls], dtype=str),
                      "point": np.array([w.point for w in sim.walls], float).reshape(-1, 3),
                      "normal": np.array([w.normal for w in sim.walls], float).reshape(-1, 3),
                      "radius": np.array([getattr(w, "radius", 0.0) for w in sim.walls], float),
                      "force": sim.wall_force.copy().reshape(-1, 3)},
        }
        if sim.cell is not None:
            snap["cell"] = {"size": sim.cell.size.copy(), "origin": sim.cell.origin.copy()}
        return snap

    # ---------------------------------------------------------------- stages
    def _enter(self, st) -> None:
        """Set the loading modes of stage ``st`` (called at its first step)."""
        lo = self.loading
        sim = self.sim
        self.stage_start_step = sim.step
        self.stage_start_time = sim.time
        self.stage_sigma0 = self.stresses()
        self.stage_len0 = lo.geometry(sim)[0].copy()
        self.stage_max_inertial = 0.0
        self.stage_max_loose_inertial = 0.0
        self.prev_lengths = self.stage_len0.copy()
        if st.type == "save":
            return
        before = (lo.modes.copy(), lo.values.copy(), lo.law, lo.servo_periods, lo.integral_periods)
        lo.rate_max = st.rate_max
        lo.servo_periods = st.servo_periods
        lo.law = ld.SERVO_LAWS[st.servo_law]
        lo.integral_periods = st.integral_periods
        if st.type == "consolidate":
            lo.modes[:] = ld.STRESS
            lo.values[:] = st.pressure
        elif st.type == "triaxial":
            lat = st.lateral_stress if st.lateral_stress is not None else self.last_pressure
            if not lat > 0:
                raise ScenarioError("stages.triaxial.lateral_stress: no consolidation before it; give lateral_stress [Pa]")
            sign = 1.0 if st.axial_strain >= self.strains()[2] else -1.0
            lo.modes[:] = [ld.STRESS, ld.STRESS, ld.RATE]
            lo.values[:] = [lat, lat, sign * st.strain_rate]
        elif st.type == "oedometer":
            lo.modes[:] = [ld.FIXED, ld.FIXED, ld.PLATEN]
            lo.values[:] = [0.0, 0.0, st.strain_rate]
        elif st.type == "hold":
            lat = st.lateral_stress if st.lateral_stress is not None else self.last_pressure
            if not lat > 0:
                lat = 0.5 * (self.stage_sigma0[0] + self.stage_sigma0[1])
            ax = st.axial_stress if st.axial_stress is not None else self.stage_sigma0[2]
            lo.modes[:] = ld.STRESS
            lo.values[:] = [lat, lat, ax]
        elif st.type == "probe":
            if np.any(~np.isfinite(self.stage_sigma0)):
                raise ScenarioError("stages.probe: needs a box or periodic specimen with measured stresses")
            a = math.radians(st.alpha_deg)
            dl = st.norm * math.cos(a) / math.sqrt(2.0)
            da = st.norm * math.sin(a)
            lo.modes[:] = ld.STRESS
            s0 = self.stage_sigma0
            sl0 = 0.5 * (s0[0] + s0[1])
            lo.values[:] = [sl0 + dl, sl0 + dl, s0[2] + da]
        # PI law (see protocols.loading): the controller state carries over only into a
        # stage that loads the same way (a stage split by save stages); any change of
        # the loading restarts it (integral 0, filtered target at the wall stress)
        same = (np.array_equal(before[0], lo.modes) and np.array_equal(before[1], lo.values)
                and before[2:] == (lo.law, lo.servo_periods, lo.integral_periods))
        if lo.law != ld.PI or not same:
            lo.integral[:] = 0.0
            lo.reference[:] = np.nan

    def _done(self, st) -> bool:
        sim = self.sim
        t = sim.time - self.stage_start_time
        if st.type == "save":
            return True
        inertial = self.inertial()
        if st.type == "consolidate" and not self._carries_load(st):
            self.stage_max_loose_inertial = max(self.stage_max_loose_inertial, inertial)
        else:
            self.stage_max_inertial = max(self.stage_max_inertial, inertial)
        L = self.loading.geometry(sim)[0].copy()
        creep = float(np.abs(L / self.prev_lengths - 1.0).max()) / (self.scenario.integration.check_every * sim.dt)
        self.prev_lengths = L
        if st.type == "probe" and st.duration is not None:
            if t >= st.duration - 0.5 * sim.dt:
                self.statuses.append("done")
                return True
            return False
        if st.type in ("consolidate", "probe", "hold"):
            targets = self.loading.values
            if st.type == "consolidate":
                tol = np.full(3, st.stress_tol * st.pressure)
            elif st.type == "probe":
                tol = np.full(3, st.stress_tol * max(st.norm, 1e-3 * float(np.abs(targets).max())))
            else:
                tol = st.stress_tol * np.abs(targets)
            ok = all(abs(s - targets[k]) <= tol[k] for k, s in ld.wall_stress_list(sim, self.loading))
            if st.type != "consolidate":
                ok = ok and creep <= st.creep_rate
            done = ok and self.unbalanced() < st.unbalanced_tol
        elif st.type == "triaxial":
            e = self.strains()[2]
            done = e >= st.axial_strain if self.loading.values[2] > 0 else e <= st.axial_strain
        else:
            done = False
            if st.axial_strain is not None:
                e = self.strains()[2]
                done = e >= st.axial_strain if st.strain_rate > 0 else e <= st.axial_strain
            if st.axial_stress is not None:
                sz = self.stresses()[2]
                done = done or (sz >= st.axial_stress if st.strain_rate > 0 else sz <= st.axial_stress)
        if not done and t >= st.max_time:
            self._warn(f"stage {self.stage_index} ({st.type}) reached max_time = {st.max_time} s before its end condition")
            self.statuses.append("timeout")
            return True
        if done:
            self.statuses.append("done")
        return done

    def _carries_load(self, st) -> bool:
        """A consolidation's specimen carries load once its mean stress is at least
        ``LOADED_FRACTION`` of the target pressure."""
        s = self.stresses()
        pm = float(np.nanmean(s)) if np.any(np.isfinite(s)) else 0.0
        return pm >= LOADED_FRACTION * st.pressure

    def _warn(self, msg: str) -> None:
        self.warnings.append(msg)
        log.warning("%s: %s", self.scenario.run.name, msg)

    def _leave(self, st) -> None:
        sim = self.sim
        entry = f"{st.type}:{self.stage_max_inertial:.3g}"
        if st.type == "consolidate" and self.stage_max_loose_inertial > 0:
            entry += f" ({self.stage_max_loose_inertial:.3g}, loose)"
            if self.stage_max_loose_inertial > QUASI_STATIC_I:
                log.info("%s: stage %d (consolidate): the loose specimen compacts dynamically (inertial number up to "
                         "%.2g while the mean stress is below %g%% of %g Pa, by design); under load I <= %.2g",
                         self.scenario.run.name, self.stage_index, self.stage_max_loose_inertial,
                         100 * LOADED_FRACTION, st.pressure, self.stage_max_inertial)
        self.stage_inertials.append(entry)
        if self.stage_max_inertial > QUASI_STATIC_I:
            self._warn(f"stage {self.stage_index} ({st.type}): inertial number up to {self.stage_max_inertial:.2g} > "
                       f"{QUASI_STATIC_I:g}" + (" under load" if st.type == "consolidate" else "")
                       + f", not quasi-static (density scaling {self.sim_density_scaling():g})")
        if st.type == "consolidate":
            self.last_pressure = st.pressure
            L, _ = self.loading.geometry(sim)
            self.loading.ref_lengths = L.copy()
            self.ref_volume = self.loading.volume(sim)
            if not np.isfinite(self.initial_porosity):
                self.initial_porosity = self.porosity()
        elif st.type == "probe":
            s1 = self.stresses()
            L1, _ = self.loading.geometry(sim)
            de = (self.stage_len0 - L1) / self.stage_len0
            ds = s1 - self.stage_sigma0
            a = math.radians(st.alpha_deg)
            dsl, dsa = st.norm * math.cos(a) / math.sqrt(2.0), st.norm * math.sin(a)
            w = float(rendulic_second_order_work([dsl], [dsa], [0.5 * (de[0] + de[1])], [de[2]])[0]) if st.norm > 0 else float("nan")
            self.probe_results.append([st.alpha_deg, w, 0.5 * (de[0] + de[1]), de[2], 0.5 * (ds[0] + ds[1]), ds[2]])
        elif st.type == "save":
            self.save(st.file, f"stages[{self.stage_index}].file")

    def sim_density_scaling(self) -> float:
        return self.scenario.material.density_scaling

    def _write_export(self, export) -> None:
        path = output_path("specimen.export", self.scenario.specimen.export)
        prep.write_xyzr(path, export[0], export[1], comment=f"grainpress lab specimen {self.scenario.run.name}")

    def save(self, path: str, field: str = "stages.file") -> Path:
        """Write the exact state plus the container to ``path`` (.npz; under the active
        write root, :func:`grainpress.paths.output_path`)."""
        st = self.get_state()
        st["lab.container"] = np.array(self.spec.container.kind)
        st["lab.lo"] = self.spec.container.lo
        st["lab.hi"] = self.spec.container.hi
        st["lab.material"] = np.array(self.scenario.material.model_dump_json())
        p = output_path(field, path)
        np.savez(p, **{k: np.asarray(v) for k, v in st.items()})
        return p

    def advance(self, max_steps: int) -> int:
        """Up to ``max_steps`` steps; end conditions are tested when the step count is a
        multiple of ``integration.check_every``, so chunking does not change results."""
        ce = self.scenario.integration.check_every
        if self._pending_export is not None:
            self._write_export(self._pending_export)
            self._pending_export = None
        done = 0
        while not self.finished:
            st = self.stages[self.stage_index]
            if not self._entered:
                self._enter(st)
                self._entered = True
            if st.type == "save":
                self._done(st)
                self._leave(st)
                self.stage_index += 1
                self._entered = False
                continue
            n = min(max_steps - done, ce - self.sim.step % ce)
            if n <= 0:
                break
            self.sim.threads = kernel_threads(self.sim.particles.n, self.sim.parallel_threshold, self.threads)
            self.sim.run(n)
            done += n
            if self.sim.step % ce == 0 and self._done(st):
                self._leave(st)
                self.stage_index += 1
                self._entered = False
        return done

    # ---------------------------------------------------------------- exact state
    def get_state(self) -> dict[str, Any]:
        st = self.sim.get_state()
        lo = self.loading
        st.update({
            "lab.stage_index": int(self.stage_index), "lab.entered": int(self._entered),
            "lab.stage_start_step": int(self.stage_start_step), "lab.stage_start_time": float(self.stage_start_time),
            "lab.stage_sigma0": self.stage_sigma0.copy(), "lab.stage_len0": self.stage_len0.copy(),
            "lab.prev_lengths": self.prev_lengths.copy(),
            "lab.last_pressure": float(self.last_pressure), "lab.modes": lo.modes.copy(), "lab.values": lo.values.copy(),
            "lab.ref_lengths": lo.ref_lengths.copy(), "lab.rate_max": float(lo.rate_max),
            "lab.servo_periods": float(lo.servo_periods), "lab.last_rate": lo.last_rate.copy(),
            "lab.servo_law": int(lo.law), "lab.integral_periods": float(lo.integral_periods),
            "lab.servo_integral": lo.integral.copy(), "lab.servo_reference": lo.reference.copy(),
            "lab.ref_volume": float(self.ref_volume), "lab.initial_porosity": float(self.initial_porosity),
            "lab.stage_max_inertial": float(self.stage_max_inertial),
            "lab.stage_max_loose_inertial": float(self.stage_max_loose_inertial),
            "lab.statuses": "\n".join(self.statuses), "lab.stage_inertials": "\n".join(self.stage_inertials),
            "lab.warnings": "\n".join(self.warnings),
            "lab.probe_results": np.array(self.probe_results, float).reshape(-1, 6),
            "engine.rows": np.array(self._rows, float).reshape(-1, len(_ROW_KEYS)),
        })
        return st

    def set_state(self, state: dict[str, Any]) -> None:
        self.sim.set_state(state)
        lo = self.loading
        lo._cache_step = -1
        self.stage_index = int(state["lab.stage_index"])
        self._entered = bool(int(state["lab.entered"]))
        self.stage_start_step = int(state["lab.stage_start_step"])
        self.stage_start_time = float(state["lab.stage_start_time"])
        self.stage_sigma0 = np.array(state["lab.stage_sigma0"], float)
        self.stage_len0 = np.array(state["lab.stage_len0"], float)
        self.prev_lengths = np.array(state["lab.prev_lengths"], float)
        self.last_pressure = float(state["lab.last_pressure"])
        lo.modes = np.array(state["lab.modes"], np.int64)
        lo.values = np.array(state["lab.values"], float)
        lo.ref_lengths = np.array(state["lab.ref_lengths"], float)
        lo.rate_max = float(state["lab.rate_max"])
        lo.servo_periods = float(state["lab.servo_periods"])
        lo.last_rate = np.array(state["lab.last_rate"], float)
        # (states written before the PI law existed: proportional, no integral)
        lo.law = int(state.get("lab.servo_law", ld.PROPORTIONAL))
        lo.integral_periods = float(state.get("lab.integral_periods", 4.0))
        lo.integral = np.array(state.get("lab.servo_integral", np.zeros((3, 2))), float).reshape(3, 2)
        lo.reference = np.array(state.get("lab.servo_reference", np.full((3, 2), np.nan)), float).reshape(3, 2)
        self.ref_volume = float(state["lab.ref_volume"])
        self.initial_porosity = float(state["lab.initial_porosity"])
        self.stage_max_inertial = float(state["lab.stage_max_inertial"])
        self.stage_max_loose_inertial = float(state.get("lab.stage_max_loose_inertial", 0.0))
        self.statuses = [s for s in str(state["lab.statuses"]).split("\n") if s]
        self.stage_inertials = [s for s in str(state["lab.stage_inertials"]).split("\n") if s]
        self.warnings = [s for s in str(state["lab.warnings"]).split("\n") if s]
        self.probe_results = [list(r) for r in np.asarray(state["lab.probe_results"], float).reshape(-1, 6)]
        self._rows = [list(r) for r in np.asarray(state["engine.rows"], float).reshape(-1, len(_ROW_KEYS))]

    # ---------------------------------------------------------------- results
    def rows(self) -> dict[str, np.ndarray]:
        a = np.array(self._rows, float).reshape(-1, len(_ROW_KEYS))
        return {k: a[:, i] for i, k in enumerate(_ROW_KEYS)}

    def shear_rows(self) -> dict[str, np.ndarray]:
        """Rows of the triaxial/oedometer stages (the shear part of the test)."""
        r = self.rows()
        kinds = np.array([self.stages[int(i)].type if int(i) < len(self.stages) else "" for i in r["stage"]])
        sel = np.isin(kinds, ("triaxial", "oedometer"))
        return {k: v[sel] for k, v in r.items()}

    def summary(self) -> dict[str, float | int | str]:
        sim = self.sim
        out: dict[str, Any] = {
            "n_particles": int(sim.particles.n), "steps": int(sim.step), "time": float(sim.time), "dt": float(sim.dt),
            "critical_dt": float(sim.critical_dt), "density_scaling": float(self.scenario.material.density_scaling),
            "preparation": str(self.spec.report.get("method", "")),
            "prepared_porosity": float(self.spec.report.get("porosity", float("nan"))),
            "initial_porosity": float(self.initial_porosity), "final_porosity": self.porosity(),
            "coordination_number": sim.coordination(), "unbalanced_force": self.unbalanced(),
            "prepared_coordination": float(self.spec.report.get("coordination_number", float("nan"))),
            "prepared_residual_stress_pa": float(self.spec.report.get("residual_stress_pa", float("nan"))),
            "stage_status": ",".join(self.statuses), "stage_max_inertial_number": ",".join(self.stage_inertials),
            "n_warnings": len(self.warnings), "warnings": " | ".join(self.warnings),
        }
        r = self.shear_rows()
        if r["time"].size:
            pk = peak(np.arange(r["sigma_z"].size, dtype=float), r["sigma_z"])
            i = pk["index"]
            # a peak only if the test went on to larger strains (at a lower stress); the
            # largest stress at the end of loading (or where unloading began) is not one
            reached = bool(np.any(r["eps_z"][i + 1:] > r["eps_z"][i] + PEAK_STRAIN_MARGIN))
            sl = 0.5 * (r["sigma_x"][i] + r["sigma_y"][i])
            phi = None
            if np.isfinite(sl) and sl > 0:
                ratio = r["sigma_z"][i] / sl
                phi = float(np.degrees(np.arcsin((ratio - 1) / (ratio + 1))))
            out.update(max_axial_stress_pa=float(r["sigma_z"][i]), axial_strain_at_max=float(r["eps_z"][i]),
                       eta_at_max=float(r["eta"][i]), friction_angle_at_max_deg=phi,
                       peak_reached=reached, max_inertial_number=float(np.nanmax(r["inertial_number"])))
            out.update(peak_axial_stress_pa=None, axial_strain_at_peak=None, eta_at_peak=None,
                       peak_friction_angle_deg=None)
            if reached:
                out.update(peak_axial_stress_pa=float(r["sigma_z"][i]), axial_strain_at_peak=float(r["eps_z"][i]),
                           eta_at_peak=float(r["eta"][i]), peak_friction_angle_deg=phi)
        if self.probe_results:
            pr = np.array(self.probe_results)
            out.update(probe_alpha_deg=float(pr[-1, 0]), second_order_work=float(pr[-1, 1]),
                       probe_deps_lateral=float(pr[-1, 2]), probe_deps_axial=float(pr[-1, 3]),
                       probe_dsigma_lateral=float(pr[-1, 4]), probe_dsigma_axial=float(pr[-1, 5]))
            if pr.shape[0] > 1:
                order = np.argsort(pr[:, 0])
                cones = unstable_cones(pr[order, 0], pr[order, 1])
                out["unstable_cones"] = ";".join(f"[{c['start']:.0f},{c['end']:.0f}]" for c in cones) or "none"
        return out
