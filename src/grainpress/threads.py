"""The numba thread policy, in one place: how many threads the kernels run on.

* The ceiling is numba's ``NUMBA_NUM_THREADS`` (the environment variable of that name,
  else the number of cores); nothing asks for more (:func:`cap`).
* ``run.threads`` (0 = all the ceiling allows) sets numba's process-wide threads before a
  run, a resume or ``simulate`` builds its engine (:func:`apply_threads`), and is the
  count a DEM engine gives its simulation (:func:`engine_threads`).
* A DEM system below the simulation's ``parallel_threshold`` particles takes the
  one-thread path, whatever the count (:func:`kernel_threads`): the same bits, without a
  thread pool that costs more than it gives.
* A local sweep cluster starts its workers with ``NUMBA_NUM_THREADS=1``
  (:data:`LOCAL_WORKER_ENV`: the workers share the cores) and each run on such a worker
  whose ``run.threads`` is 0 runs on :data:`LOCAL_WORKER_THREADS` thread
  (:func:`worker_threads`); a run that sets ``run.threads`` keeps it.

The thread count never changes a result: the kernels' sums have a fixed order.
numba is imported inside the functions (``import grainpress`` stays light).
"""

from __future__ import annotations

import contextlib

#: threads of each run on a worker of a local sweep cluster (one worker per core)
LOCAL_WORKER_THREADS = 1
#: environment of a local sweep cluster's workers: one thread each for numba and BLAS
LOCAL_WORKER_ENV = {"NUMBA_NUM_THREADS": str(LOCAL_WORKER_THREADS), "OMP_NUM_THREADS": "1",
                    "OPENBLAS_NUM_THREADS": "1"}


def ceiling() -> int:
    """numba's largest thread count: ``NUMBA_NUM_THREADS`` (environment, else the cores)."""
    import numba

    return int(numba.config.NUMBA_NUM_THREADS)


def current() -> int:
    """numba's current process-wide thread count."""
    import numba

    return int(numba.get_num_threads())


def cap(want: int) -> int:
    """``want`` threads, at least 1 and at most :func:`ceiling`."""
    return max(1, min(int(want), ceiling()))


def engine_threads(run_threads: int) -> int:
    """The threads a DEM engine gives its simulation: ``run.threads``, 0 = the ceiling."""
    return run_threads or ceiling()


def kernel_threads(n_particles: int, parallel_threshold: int, threads: int) -> int:
    """The threads of one advance: 1 below ``parallel_threshold`` particles (the one-thread
    path, the same bits), else ``threads``."""
    return 1 if n_particles < parallel_threshold else threads


def apply_threads(run_threads: int) -> None:
    """Set numba's process-wide threads to ``run.threads`` (capped by the ceiling); 0 (or
    less) leaves them as they are, as does a machine without numba threading."""
    if run_threads <= 0:
        return
    with contextlib.suppress(ImportError, ValueError):
        import numba

        numba.set_num_threads(min(run_threads, numba.config.NUMBA_NUM_THREADS))


def worker_threads(run_threads: int, default: int | None) -> int:
    """The process-wide threads to set on a sweep worker before its run: the worker's
    ``default`` (:data:`LOCAL_WORKER_THREADS` on a local cluster, None on a scheduler
    given by address) when the scenario's ``run.threads`` is 0, else 0 (nothing to set
    here: the run applies its own ``run.threads``)."""
    return default if default and run_threads == 0 else 0
