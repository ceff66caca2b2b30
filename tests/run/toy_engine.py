"""A toy engine for testing the run machinery: damped oscillators with random kicks.

``n`` unit masses in 3D, each on a spring ``x'' = -k x - c x'`` (semi-implicit Euler),
kicked at random: each step each oscillator gets, with probability ``p``, a velocity
jump ``kick * N(0, 1)^3`` drawn from a ``numpy.random.Generator`` that lives in the state.
An exact restart therefore has to restore the generator as well.  ``ballast_mb`` adds an
inert array to the state (big checkpoints for the SIGKILL test); ``sleep_per_step`` slows
the run down for the signal tests.  Its snapshot is DEM-shaped (particles, contacts
between neighbours, one wall) so that the HDF5 and VTK writers see a real layout.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import Field, model_validator

from grainpress.errors import ScenarioError, SimulationError
from grainpress.scenario import Model, RunSettings


class ToyParams(Model):
    n: int = Field(4, ge=1, le=100_000, description="number of oscillators [-]")
    steps: int = Field(1000, ge=1, le=10**9, description="steps to run [steps]")
    dt: float = Field(1e-3, gt=0.0, le=1.0, description="time step [s]")
    stiffness: float = Field(100.0, gt=0.0, le=1e12, description="spring stiffness per unit mass [1/s^2]")
    damping: float = Field(0.5, ge=0.0, le=1e6, description="damping per unit mass [1/s]")
    kick_probability: float = Field(0.05, ge=0.0, le=1.0, description="chance of a kick per oscillator and step [-]")
    kick: float = Field(1.0, ge=0.0, le=1e6, description="kick velocity scale [m/s]")
    ballast_mb: float = Field(0.0, ge=0.0, le=4000.0, description="inert state for checkpoint tests [MB]")
    sleep_per_step: float = Field(0.0, ge=0.0, le=1.0, description="wall-clock pause per step [s]")
    fail_at_step: int = Field(0, ge=0, description="raise a SimulationError at this step; 0 = never [steps]")


class ToyScenario(Model):
    kind: Literal["toy"] = "toy"
    run: RunSettings = Field(default_factory=RunSettings)
    toy: ToyParams = Field(default_factory=ToyParams)

    @model_validator(mode="after")
    def _stable(self):
        # symplectic Euler is stable for dt * sqrt(k) < 2
        if self.toy.dt * np.sqrt(self.toy.stiffness) >= 2.0:
            raise ValueError(f"toy.dt: {self.toy.dt} s is above the critical time step "
                             f"2/sqrt(k) = {2 / np.sqrt(self.toy.stiffness):.3g} s")
        return self

    def build(self) -> "ToyEngine":
        return ToyEngine(self)


class ToyEngine:
    kind = "dem"

    def __init__(self, scenario: ToyScenario):
        p = scenario.toy
        self.p = p
        self.total_steps = p.steps
        rng = np.random.default_rng(scenario.run.seed)
        self.rng = rng
        self.x = rng.standard_normal((p.n, 3)) * 0.1
        self.v = np.zeros((p.n, 3))
        self.kicks = 0
        self._step = 0
        self._time = 0.0
        self.ballast = np.zeros(int(p.ballast_mb * 1e6 / 8))

    @property
    def step(self) -> int:
        return self._step

    @property
    def time(self) -> float:
        return self._time

    @property
    def finished(self) -> bool:
        return self._step >= self.p.steps

    def advance(self, max_steps: int) -> int:
        p = self.p
        todo = min(max_steps, p.steps - self._step)
        for _ in range(todo):
            if p.fail_at_step and self._step + 1 == p.fail_at_step:
                raise SimulationError(f"toy: blew up at step {self._step + 1} (fail_at_step)")
            a = -p.stiffness * self.x - p.damping * self.v
            self.v += a * p.dt
            self.x += self.v * p.dt
            hit = self.rng.random(p.n) < p.kick_probability
            k = int(hit.sum())
            if k:
                self.v[hit] += p.kick * self.rng.standard_normal((k, 3))
                self.kicks += k
            self._time += p.dt
            self._step += 1
            if p.sleep_per_step:
                time.sleep(p.sleep_per_step)
        return todo

    def record(self) -> dict[str, float]:
        return {"kinetic_energy": 0.5 * float((self.v**2).sum()),
                "potential_energy": 0.5 * self.p.stiffness * float((self.x**2).sum()),
                "mean_x": float(self.x[:, 0].mean()), "kicks": float(self.kicks)}

    def snapshot(self) -> dict:
        n = self.p.n
        pos = self.x + np.arange(n)[:, None] * np.array([1.0, 0.0, 0.0])
        pairs = np.stack([np.arange(n - 1), np.arange(1, n)], axis=1).astype(np.int64)
        branch = pos[pairs[:, 1]] - pos[pairs[:, 0]]
        force = -self.p.stiffness * self.x
        return {"kind": "dem", "time": self._time, "step": self._step,
                "particles": {"position": pos, "radius": np.full(n, 0.4), "velocity": self.v.copy(),
                              "angular_velocity": np.zeros((n, 3)), "force": force, "torque": np.zeros((n, 3)),
                              "mass": np.ones(n), "material": np.zeros(n, np.int64), "id": np.arange(n, dtype=np.int64)},
                "contacts": {"pairs": pairs, "branch": branch, "force": branch * 0.01,
                             "normal_force": np.linalg.norm(branch, axis=1) * 0.01,
                             "overlap": np.zeros(n - 1), "sliding": np.zeros(n - 1, bool)},
                "walls": {"kind": np.array(["plane"]), "point": np.array([[0.0, 0.0, -1.0]]),
                          "normal": np.array([[0.0, 0.0, 1.0]]), "radius": np.zeros(1),
                          "force": np.zeros((1, 3))}}

    def get_state(self) -> dict:
        return {"x": self.x.copy(), "v": self.v.copy(), "kicks": self.kicks, "step": self._step,
                "time": self._time, "rng": json.dumps(self.rng.bit_generator.state), "ballast": self.ballast}

    def set_state(self, state: dict) -> None:
        self.x = np.array(state["x"], dtype=np.float64)
        self.v = np.array(state["v"], dtype=np.float64)
        self.kicks = int(state["kicks"])
        self._step = int(state["step"])
        self._time = float(state["time"])
        self.rng.bit_generator.state = json.loads(state["rng"])
        self.ballast = np.asarray(state["ballast"])

    def summary(self) -> dict:
        r = self.record()
        return {"steps": self._step, "final_kinetic_energy": r["kinetic_energy"],
                "final_potential_energy": r["potential_energy"], "kicks": self.kicks}

    def figures(self, run_dir: Path) -> list[Path]:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(4, 3))
        ax.plot(self.x[:, 0], "o")
        ax.set_xlabel("oscillator")
        ax.set_ylabel("x [m]")
        path = Path(run_dir) / "toy_positions.png"
        fig.savefig(path, dpi=80)
        plt.close(fig)
        return [path]


def register(kinds: dict) -> None:
    kinds["toy"] = "toy_engine:ToyScenario"


__all__ = ["ToyScenario", "ToyEngine", "ScenarioError", "register"]
