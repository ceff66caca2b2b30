"""The ``layer`` scenario (drop test of a loose layer) and its engine.

A scenario file::

    kind = "layer"
    [run]
    name = "fig2a"
    [run.output]
    record_every = 1            # one time-series row per output sample
    [material]
    name = "corundum_0_40"      # a Table 1 material (materials.TABLE1) ...
    relaxation_time = 2e-4      # ... with any field overridden, or a full user material
    [layer]
    height = 0.096              # H0 [m]
    porosity = 0.616            # eps0 [-]
    [drop]
    velocity = 0.2              # V0 [m/s]   (or height = h [m]: V0 = sqrt(2 g h))
    [model]
    alpha12 = 5.5               # constant alpha12 of Fig. 2 (default: eq. 3 ramp)
    [simulation]
    duration = 0.15             # [s]

The engine solves the whole drop test once, at build time, with the event-aware
solve_ivp integrator of :mod:`grainpress.layer.model`; one engine *step* is one output
sample of the dense solution (``simulation.sample_interval`` apart), so ``advance`` walks
through the samples and each ``record()`` is one row of X(t), dX/dt and the total, gas
and skeleton pressures.  The state is the sample index (plus a fingerprint of the
physics), which gives exact continuation: the solution is a deterministic function of
the scenario.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import replace
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field, model_validator

from .. import limits
from ..errors import ScenarioError, SimulationError
from ..scenario import Model, RunSettings
from . import materials as _materials
from .model import (
    PHASE_NAMES,
    LayerParameters,
    alpha12_eq3,
    critical_layer_height,
    critical_velocity_critical_density,
    critical_velocity_elastic,
    frequency_ratio_eq15,
    simulate,
)


#: the shortest particle velocity relaxation time accepted [s]: Stokes' value for 0.1 um
#: particles (Table 1: 9e-4 to 0.23 s); below it the gas drag term of the model is void
RELAXATION_TIME_MIN = 1e-8
#: the shortest output sample interval accepted [s] (the drop tests last milliseconds)
SAMPLE_INTERVAL_MIN = 1e-9


class MaterialTable(Model):
    """``[material]``: a Table 1 material by name, with overrides, or a full user material."""

    name: str | None = Field(None, description=f"Table 1 material: {', '.join(_materials.TABLE1)}; omit for a user material")
    particle_density: float | None = Field(None, ge=10.0, le=30000.0, description="particle density rho_p [kg/m^3]")
    particle_diameter: float | None = Field(None, ge=1e-7, le=0.1, description="representative particle diameter d_p [m] "
                                                                                "(Table 1: 10-140 um)")
    porosity_loose: float | None = Field(None, gt=0.0, lt=1.0, description="porosity of the loose fill eps0, default initial porosity [-]")
    porosity_loosest: float | None = Field(None, gt=0.0, lt=1.0, description="porosity at tau_min, the loosest packing [-]")
    porosity_b: float | None = Field(None, gt=0.0, lt=1.0, description="porosity at tau_b (unstable -> intermediate structure) [-]")
    porosity_cr: float | None = Field(None, gt=0.0, lt=1.0, description="critical porosity at tau_cr (zero dilatancy) [-]")
    porosity_dense: float | None = Field(None, gt=0.0, lt=1.0, description="porosity at tau_max (compact layer) [-]")
    alpha1: float | None = Field(None, gt=0.0, le=10.0, description="reduced dry-friction coefficient of the loose layer, eq. (1) [-]")
    alpha2: float | None = Field(None, gt=0.0, le=1e6, description="resistance to plastic compression above tau_cr, eq. (2) [-]")
    relaxation_time: float | None = Field(None, ge=RELAXATION_TIME_MIN, le=100.0,
                                          description="particle velocity relaxation time tau_v [s]; default Stokes "
                                                      "rho_p d^2/(18 mu_g) (Table 1: 9e-4 to 0.23 s; at least 1e-8 s)")

    def resolve(self) -> _materials.LayerMaterial:
        """The material as a validated :class:`LayerMaterial` (ScenarioError naming the field)."""
        given = {k: v for k, v in self.model_dump().items() if k != "name" and v is not None}
        if self.name is not None:
            if self.name not in _materials.TABLE1:
                raise ScenarioError(
                    f"material.name: unknown material {self.name!r}; Table 1 materials: {', '.join(_materials.TABLE1)}"
                )
            mat = replace(_materials.TABLE1[self.name], **given)
        else:
            required = ("particle_density", "particle_diameter", "porosity_loose", "porosity_b", "porosity_cr",
                        "porosity_dense", "alpha1", "alpha2")
            missing = [k for k in required if k not in given]
            if missing:
                raise ScenarioError(
                    "material: a user material (no name) needs " + ", ".join(f"material.{k}" for k in missing)
                    + f"; or give material.name, one of {', '.join(_materials.TABLE1)}"
                )
            given.setdefault("porosity_loosest", min(1.03 * given["porosity_loose"], 0.999))
            mat = _materials.LayerMaterial(name="user", **given)
        mat.check("material")
        return mat


class LayerTable(Model):
    """``[layer]``: the fill in the vessel."""

    height: float = Field(..., gt=0.0, le=100.0, description="layer height H0 [m]")
    porosity: float | None = Field(None, gt=0.0, lt=1.0, description="initial porosity eps0 [-]; default material.porosity_loose")


class DropTable(Model):
    """``[drop]``: the collision, given by the drop height or the velocity."""

    height: float | None = Field(None, gt=0.0, le=1000.0, description="drop height h [m]; V0 = sqrt(2 g h)")
    velocity: float | None = Field(None, gt=0.0, le=1000.0, description="collision velocity V0 [m/s]")

    @model_validator(mode="after")
    def _one_of(self):
        if (self.height is None) == (self.velocity is None):
            raise ValueError("give exactly one of drop.height [m] or drop.velocity [m/s]")
        return self


class GasTable(Model):
    """``[gas]``: the gas in the pores."""

    pressure: float = Field(101325.0, gt=0.0, le=1e9, description="ambient gas pressure P_a [Pa]")
    viscosity: float = Field(_materials.AIR_VISCOSITY, gt=0.0, le=1.0, description="gas dynamic viscosity mu_g (Stokes tau_v) [Pa s]")


class ModelTable(Model):
    """``[model]``: options of the lumped model."""

    alpha12: Annotated[float, Field(gt=0.0, le=1e6)] | Literal["ramp", "initial"] = Field(
        "ramp",
        description="resistance in the transition zone B < X < B_cr: a constant [-] (Fig. 2 caption), "
        "'ramp' = eq. (3) at the current bulk density tau(X), 'initial' = eq. (3) at tau0 (needs tau_b < tau0 < tau_cr)",
    )
    gravity: float = Field(9.81, gt=0.0, le=1000.0, description="free-fall acceleration g [m/s^2]")


class SimulationTable(Model):
    """``[simulation]``: time span, output sampling and tolerance."""

    duration: float = Field(0.2, gt=0.0, le=1e4, description="simulated time after the stop (the run ends earlier if friction stops the layer) [s]")
    sample_interval: float = Field(0.0, ge=0.0, le=1e3, description="time between output samples (engine steps); "
                                                                  "0 = T_l/400 [s]; else at least 1e-9 s")

    @model_validator(mode="after")
    def _interval(self):
        if 0.0 < self.sample_interval < SAMPLE_INTERVAL_MIN:
            raise ValueError(f"simulation.sample_interval: {self.sample_interval!r} s is below {SAMPLE_INTERVAL_MIN:g} s "
                             f"(0 = T_l/400): up to {self.duration / self.sample_interval:.3g} samples over "
                             f"simulation.duration = {self.duration:g} s, and at most 1e7 are allowed")
        return self
    rtol: float = Field(1e-10, ge=1e-13, le=1e-3, description="relative tolerance of solve_ivp (DOP853) [-]")


class LayerScenario(Model):
    """Drop test of a loose granular layer (the lumped model of the loose-layer paper)."""

    kind: Literal["layer"]
    run: RunSettings = Field(default_factory=RunSettings)
    material: MaterialTable
    layer: LayerTable
    drop: DropTable
    gas: GasTable = Field(default_factory=GasTable)
    model: ModelTable = Field(default_factory=ModelTable)
    simulation: SimulationTable = Field(default_factory=SimulationTable)

    def parameters(self) -> LayerParameters:
        """The validated model inputs (ScenarioError naming the field when impossible)."""
        mat = self.material.resolve()
        porosity = mat.porosity_loose if self.layer.porosity is None else self.layer.porosity
        if not (mat.porosity_dense <= porosity <= mat.porosity_loosest):
            raise ScenarioError(
                f"layer.porosity: {porosity!r} is outside the packings of the material: the bulk density "
                f"1 - porosity = {1 - porosity:.4g} must lie in [tau_min, tau_max] = [{mat.tau_min:.4g}, {mat.tau_max:.4g}] "
                f"(porosity in [{mat.porosity_dense:g}, {mat.porosity_loosest:g}])"
            )
        g = self.model.gravity
        alpha12 = self.model.alpha12
        if alpha12 == "ramp":
            alpha12 = None
        elif alpha12 == "initial":
            tau0 = 1.0 - porosity
            if not mat.tau_b < tau0 < mat.tau_cr:
                raise ScenarioError(
                    f"model.alpha12: 'initial' evaluates eq. (3) at the initial bulk density, which needs "
                    f"tau_b < 1 - layer.porosity < tau_cr = ({mat.tau_b:.4g}, {mat.tau_cr:.4g}); got {tau0:.4g}. "
                    f"Give a number (as the Fig. 2 caption does) or 'ramp'"
                )
            alpha12 = float(alpha12_eq3(tau0, mat.alpha1, mat.alpha2, mat.tau_b, mat.tau_cr))
        v0 = self.drop.velocity if self.drop.velocity is not None else math.sqrt(2.0 * g * self.drop.height)
        try:
            return LayerParameters(
                height=self.layer.height, porosity=porosity, particle_density=mat.particle_density,
                alpha1=mat.alpha1, alpha2=mat.alpha2, tau_b=mat.tau_b, tau_cr=mat.tau_cr, tau_max=mat.tau_max,
                relaxation_time=mat.tau_v(self.gas.viscosity), impact_velocity=v0,
                gas_pressure=self.gas.pressure, alpha12=alpha12, gravity=g,
            )
        except ScenarioError as exc:
            where = {"relaxation_time": "material.relaxation_time", "porosity": "layer.porosity",
                     "height": "layer.height", "impact_velocity": "drop.velocity (or drop.height)",
                     "gas_pressure": "gas.pressure", "alpha12": "model.alpha12", "gravity": "model.gravity"}
            lines = []
            for line in str(exc).splitlines():
                head, sep, rest = line.partition(":")
                lines.append(f"{where.get(head, head)}{sep}{rest}")
            raise ScenarioError("\n".join(lines)) from None

    @model_validator(mode="after")
    def _stokes_relaxation(self):
        """Stokes' tau_v of a user or Table 1 material (no relaxation_time given) must not
        fall below RELAXATION_TIME_MIN either."""
        m = self.material
        if m.relaxation_time is not None:
            return self
        base = _materials.TABLE1.get(m.name) if m.name is not None else None
        rho = m.particle_density if m.particle_density is not None else getattr(base, "particle_density", None)
        d = m.particle_diameter if m.particle_diameter is not None else getattr(base, "particle_diameter", None)
        if rho is None or d is None:
            return self
        tau = rho * d * d / (18.0 * self.gas.viscosity)
        if tau < RELAXATION_TIME_MIN:
            raise ValueError(f"material.relaxation_time: Stokes' tau_v = rho_p d_p^2 / (18 mu_g) = {tau:.3g} s (from "
                             f"material.particle_density, material.particle_diameter and gas.viscosity) is below "
                             f"{RELAXATION_TIME_MIN:g} s; give material.relaxation_time [s] or a coarser powder")
        return self

    def build(self) -> "LayerEngine":
        return LayerEngine(self)


def _fingerprint(scenario: LayerScenario) -> str:
    data = json.loads(scenario.model_dump_json(exclude={"run"}))
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()


class LayerEngine:
    """Engine of the ``layer`` kind: the solved drop test, walked through sample by sample."""

    kind = "layer"
    #: the drop test is solved once, in Python and scipy, on one thread (metadata.json)
    threads_used = 1
    #: names of the time-series columns written by :meth:`record`
    RECORD_KEYS = ("time", "deformation", "deformation_rate", "total_pressure", "gas_pressure",
                   "skeleton_pressure", "bulk_density", "phase")

    def __init__(self, scenario: LayerScenario):
        self.scenario = scenario
        self.params = scenario.parameters()
        self.solution = simulate(self.params, scenario.simulation.duration, rtol=scenario.simulation.rtol)
        dt = scenario.simulation.sample_interval or self.params.period_l / 400.0
        end = self.solution.end_time
        n = end / dt * (1.0 + 1e-12)
        if not n <= 10_000_000:
            raise ScenarioError(
                f"simulation.sample_interval: {dt:g} s gives {n:.4g} samples over {end:g} s; at most 1e7 are allowed"
            )
        n = int(math.floor(n))
        per = 8 * (len(self.RECORD_KEYS) + 4)
        limits.check_memory("simulation.sample_interval", (n + 1) * per,
                            f"{n + 1} output samples x {len(self.RECORD_KEYS)} columns (~{per} B per sample)")
        times = np.arange(n + 1) * dt
        if end - times[-1] > 1e-12 * max(end, dt):
            times = np.append(times, end)
        times[-1] = min(times[-1], end)
        self.series = self.solution.evaluate(times)
        self._n = times.size - 1
        self._step = 0
        self._fingerprint = _fingerprint(scenario)

    # --- Engine protocol ----------------------------------------------------------
    @property
    def step(self) -> int:
        return self._step

    @property
    def time(self) -> float:
        return float(self.series["time"][self._step])

    @property
    def total_steps(self) -> int:
        """Number of output samples after the first (the run's length in steps)."""
        return self._n

    @property
    def finished(self) -> bool:
        return self._step >= self._n

    def advance(self, max_steps: int) -> int:
        done = max(0, min(int(max_steps), self._n - self._step))
        self._step += done
        return done

    def record(self) -> dict[str, float]:
        k = self._step
        return {key: float(self.series[key][k]) for key in self.RECORD_KEYS}

    def snapshot(self) -> dict[str, Any]:
        k = self._step
        return {
            "kind": "layer",
            "time": self.time,
            "step": k,
            "layer": {key: np.array([float(self.series[key][k])]) for key in self.RECORD_KEYS if key != "time"},
        }

    def get_state(self) -> dict[str, np.ndarray | int | float | str]:
        return {"kind": "layer", "step": int(self._step), "time": self.time, "fingerprint": self._fingerprint}

    def set_state(self, state: dict[str, Any]) -> None:
        if str(state.get("kind")) != "layer":
            raise SimulationError(f"layer engine: the state is of kind {state.get('kind')!r}, not 'layer'")
        if str(state.get("fingerprint")) != self._fingerprint:
            raise SimulationError(
                "layer engine: the state was taken from a different scenario (material, layer, drop, gas, "
                "model or simulation tables differ); restart from the scenario the checkpoint belongs to"
            )
        step = int(state["step"])
        if not 0 <= step <= self._n:
            raise SimulationError(f"layer engine: state step {step} outside 0..{self._n}")
        self._step = step

    def summary(self) -> dict[str, float | int | str]:
        p, s = self.params, self.solution
        t_b = s.t_b if math.isfinite(s.t_b) else math.nan
        ratio_eq15 = float(frequency_ratio_eq15(p.bulk_density, p.tau_b, p.tau_cr))
        measured = s.measured_period
        return {
            "mode": s.mode,
            "n_collisions": int(s.n_collisions),
            "impact_velocity": p.impact_velocity,
            "bulk_density": p.bulk_density,
            "omega0": p.omega0,
            "omega_l": p.omega_l,
            "beta": p.beta,
            "log_decrement": p.delta,
            "available_deformation_B": p.B,
            "available_deformation_B_cr": p.B_cr,
            "critical_velocity_elastic_eq5": critical_velocity_elastic(p),
            "critical_velocity_critical_density_eq13": critical_velocity_critical_density(p),
            "critical_layer_height_eq14": critical_layer_height(p),
            "max_deformation": s.max_deformation,
            "max_bulk_density": float(np.max(self.series["bulk_density"])),
            "exceeds_tau_max": int(float(np.max(self.series["bulk_density"])) > p.tau_max),
            "max_total_pressure": float(np.max(self.series["total_pressure"])),
            "max_gas_pressure": float(np.max(self.series["gas_pressure"])),
            "max_skeleton_pressure": float(np.max(self.series["skeleton_pressure"])),
            "time_to_B": t_b,
            "time_plastic_end": s.t_pl,
            "measured_period": measured,
            "measured_frequency_ratio": s.measured_frequency_ratio if math.isfinite(measured) else math.nan,
            "first_vibration_period": s.first_compression_period,
            "structural_frequency_ratio": p.period_l / s.structural_period,
            "frequency_ratio_eq15": ratio_eq15,
            "phase_sequence": ">".join(str(int(k)) for k in s.event_phase[:40]) + (">..." if s.event_phase.size > 40 else ""),
            "phase_codes": "; ".join(f"{k} {v}" for k, v in PHASE_NAMES.items()),
            "stopped_by_friction": int(s.stopped),
            "end_time": s.end_time,
        }

    def figures(self, run_dir: Path) -> list[Path]:
        from .figures import plot_drop_test

        path = Path(run_dir) / "loose_layer_drop_test.png"
        plot_drop_test(self.params, self.series, path, title=self.scenario.run.name, mode=self.solution.mode)
        return [path]


__all__ = ["LayerScenario", "LayerEngine", "PHASE_NAMES"]
