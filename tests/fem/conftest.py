"""FEM tests run the numba kernels on one thread: the meshes are small, and on a shared
2-core machine thread synchronisation of tiny parallel loops costs more than it gains
(the 1-vs-2-thread bitwise identity is tested explicitly).  An engine built from a
scenario sets the thread count from run.threads, so it is reset before every test."""

import numba
import pytest

numba.set_num_threads(1)


@pytest.fixture(autouse=True)
def _one_thread():
    numba.set_num_threads(1)
    yield
    numba.set_num_threads(1)
