import warnings

import pytest


@pytest.fixture(autouse=True)
def _quiet_quasi_static_warnings():
    # the loose-cloud consolidation is not quasi-static by design; the warnings are
    # checked explicitly where they matter
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        yield
