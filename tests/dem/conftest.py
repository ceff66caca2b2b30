"""Shared helpers of the DEM tests."""

import numpy as np
import pytest

from grainpress.dem import Material, Particles, Simulation


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def _pair_sim(v=0.1, beta=0.0, kn=2e6, gap=1e-7, r=1e-3, dt_safety=0.02, **kw):
    """Two equal spheres approaching head-on along x with relative speed v."""
    p = Particles.create([[0.0, 0.0, 0.0], [2 * r + gap, 0.0, 0.0]], r, density=2650.0,
                         velocity=[[v / 2, 0, 0], [-v / 2, 0, 0]])
    return Simulation(p, [Material(kn=kn, ks=kn / 2, friction=0.5, beta_n=beta)], dt_safety=dt_safety, **kw)


@pytest.fixture
def pair_sim():
    """Factory of two-sphere head-on collisions (see :func:`_pair_sim`)."""
    return _pair_sim
