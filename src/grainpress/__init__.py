"""grainpress: a numerical laboratory for the compaction of granular materials.

Engines: :mod:`grainpress.dem` (3D soft-sphere DEM), :mod:`grainpress.fem`
(2D finite-strain FEM of deformable particles), :mod:`grainpress.layer` (lumped
loose-layer impact model). All of them are driven by validated scenario objects
(:mod:`grainpress.scenario`) and write through the same run machinery
(:mod:`grainpress.runner`, :mod:`grainpress.io`).

The public face, for ``import grainpress as gp``::

    gp.load_scenario(path)            a TOML scenario, validated      (grainpress.scenario)
    gp.simulate(scenario)             run in memory, no files: Result (grainpress.api)
    gp.run(scenario, run_dir)         run into a run directory        (grainpress.runner)
    gp.resume(run_dir)                continue from its checkpoint    (grainpress.runner)
    gp.load_run(run_dir)              a run directory loaded back     (grainpress.io)
    gp.GrainpressError, ScenarioError, SimulationError, RunDirectoryError

The functions are imported on first use (``import grainpress`` and ``grainpress
--version`` stay fast: pydantic, h5py and the engines are not loaded until needed).
"""

from ._version import __version__
from .errors import GrainpressError, RunDirectoryError, ScenarioError, SimulationError

#: name -> the module that defines it, imported on first access
_LAZY = {
    "load_scenario": "grainpress.scenario",
    "simulate": "grainpress.api",
    "Result": "grainpress.api",
    "run": "grainpress.runner",
    "resume": "grainpress.runner",
    "load_run": "grainpress.io.rundir",
}

__all__ = ["GrainpressError", "RunDirectoryError", "ScenarioError", "SimulationError", "__version__", *_LAZY]

TYPE_CHECKING = False  # typing itself costs ~10 ms of import time; type checkers read this as True
if TYPE_CHECKING:  # pragma: no cover
    from .api import Result, simulate
    from .io.rundir import load_run
    from .runner import resume, run
    from .scenario import load_scenario


def __getattr__(name):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'grainpress' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
