"""The contract between an engine (DEM, FEM, loose layer) and the run machinery.

The run machinery (:mod:`grainpress.runner`) knows nothing of particles or elements: it
drives any object that satisfies :class:`Engine`, in chunks of steps, and writes what the
engine reports into the run directory.  The order of work is::

    engine = scenario.build()                     # validated scenario -> engine
    write snapshot(0); record row(0)
    while not engine.finished:
        engine.advance(n)                         # at most n steps; may stop early
        every record_every steps:   row = engine.record()      -> HDF5 series + CSV
        every snapshot_every steps: snap = engine.snapshot()   -> HDF5 + VTK
        every checkpoint interval:  state = engine.get_state() -> atomic checkpoint
    summary = engine.summary()
    figures: report/ draws them from the run directory by the run's kind
             (grainpress.report.protocol_figures), else engine.figures(run_dir) if any

Exactness: ``engine.set_state(engine.get_state())`` on a freshly built engine of the same
scenario must make it continue bitwise identically to the engine the state was taken
from.  ``get_state`` therefore returns *everything* the next step reads (positions,
velocities at the integrator's stage, contact history, bonds, walls and controllers,
protocol stage, random state), as a flat ``dict[str, numpy.ndarray | int | float | str]``.

Snapshot layout (what ``snapshot()`` returns; the HDF5 and VTK writers and the analysis
functions all read this one layout; every array float64 unless said otherwise):

DEM::

    {"kind": "dem", "time": float, "step": int,
     "particles": {"position": (N,3), "radius": (N,), "velocity": (N,3),
                   "angular_velocity": (N,3), "force": (N,3), "torque": (N,3),
                   "mass": (N,), "material": (N,) int64, "id": (N,) int64},
     "contacts": {"pairs": (M,2) int64 row indices into the particle arrays,
                  "branch": (M,3) centre of pairs[:,0] -> centre of pairs[:,1]
                            (periodic image corrected),
                  "force": (M,3) force ON pairs[:,0] FROM pairs[:,1] (normal + tangential),
                  "normal_force": (M,) magnitude of the normal part (>= 0 compressive),
                  "overlap": (M,), "sliding": (M,) bool},
     "walls": {"kind": (W,) str "plane"|"cylinder", "point": (W,3), "normal": (W,3)
               (plane: unit normal pointing into the domain; cylinder: axis direction),
               "radius": (W,) (cylinder radius, 0 for planes),
               "force": (W,3) resultant force exerted BY the particles ON the wall},
     "cell": {"size": (3,), "origin": (3,)}           # only for a periodic cell
     "bonds": {"pairs": (B,2) int64, "force": (B,3), "moment": (B,3),
               "state": (B,) int64 (0 intact, 1 damaged, 2 broken), "damage": (B,)}
                                                        # only when bonds exist
    }

FEM (2D, plane strain)::

    {"kind": "fem", "time": float, "step": int,
     "mesh": {"points": (P,2) current coordinates, "triangles": (E,3) int64,
              "particle": (E,) int64 particle index of each element,
              "point_data": {"displacement": (P,2), "velocity": (P,2), ...},
              "cell_data": {"stress": (E,3) Cauchy sigma_xx, sigma_yy, sigma_xy, ...}},
     "walls": {"point": (W,2), "normal": (W,2), "force": (W,2)},
     "cell": {"size": (2,), "origin": (2,)}           # only for a periodic cell
    }

Loose layer: ``{"kind": "layer", "time": float, "step": int}`` plus its own arrays
(the model is lumped: the time series carries the physics).
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Engine(Protocol):
    """What every engine offers the run machinery."""

    #: "dem", "fem" or "layer"
    kind: str

    @property
    def step(self) -> int:
        """Steps done so far."""

    @property
    def time(self) -> float:
        """Simulated time [s]."""

    @property
    def finished(self) -> bool:
        """True once the scenario's end condition is met."""

    def advance(self, max_steps: int) -> int:
        """Advance at most ``max_steps`` steps (fewer if finished); return steps done."""

    def record(self) -> dict[str, float]:
        """One row of the time series: scalar observables by name (SI units)."""

    def snapshot(self) -> dict[str, Any]:
        """A portable snapshot for HDF5/VTK: see :mod:`grainpress.io.vtk` for the keys."""

    def get_state(self) -> dict[str, np.ndarray | int | float | str]:
        """Everything the next step reads (exact checkpoint)."""

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a state from :meth:`get_state`."""

    def summary(self) -> dict[str, float | int | str]:
        """Key results of the run (small: goes into sweep summary tables)."""

    # optional, read by the runner:
    #   progress: float      fraction done, 0..1 (progress bar, ETA); else total_steps: int
    #   threads_used: int    threads the kernels run on (metadata.json)
    #   figures(run_dir: Path) -> list[Path]
    #                        write the protocol's PNG figures into run_dir, return their
    #                        paths; only for a kind report/ does not draw (fem, layer)


class SimulationClock:
    """``step``, ``time`` and ``threads_used`` of an engine that drives one DEM simulation
    ``self.sim`` (shared by the dem, lab and bonded engines)."""

    @property
    def threads_used(self) -> int:
        """Threads of the contact kernels: 1 below the simulation's parallel threshold (the
        one-thread path, whatever numba allows), else the engine's ``threads`` capped by
        ``NUMBA_NUM_THREADS``."""
        from .threads import cap, current, kernel_threads

        sim = self.sim
        want = getattr(self, "threads", None) or sim.threads or current()
        return kernel_threads(sim.particles.n, sim.parallel_threshold, cap(want))

    @property
    def step(self) -> int:
        return self.sim.step

    @property
    def time(self) -> float:
        return self.sim.time
