"""Helper of the FEM tests: run a function on one numba thread, then on two."""

import numba


def on_1_and_2_threads(run):
    """``run()`` on one thread, then on two; numba is left on one thread."""
    numba.set_num_threads(1)
    a = run()
    numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
    try:
        b = run()
    finally:
        numba.set_num_threads(1)
    return a, b
