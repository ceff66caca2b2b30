import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from analysis_builders import freeze
from grainpress.analysis import AnalysisError
from grainpress.analysis.mls import mls_strain, slice_grid


def _cloud(n=3000, seed=0):
    return np.random.default_rng(seed).random((n, 3))


@settings(max_examples=15, deadline=None)
@given(st.lists(st.floats(-0.05, 0.05), min_size=12, max_size=12))
def test_affine_field_is_reproduced_exactly(vals):
    # linear consistency of the reproducing kernel: exact to round-off (1e-12 of a unit
    # gradient; the moment matrices are well conditioned with ~40 particles per window)
    x = _cloud()
    grad = np.array(vals[:9]).reshape(3, 3)
    u = x @ grad.T + np.array(vals[9:])
    pts, shape = slice_grid([0.2, 0.2, 0.2], [0.8, 0.8, 0.8], 1, 0.5, 0.1)
    assert shape == (7, 7) and np.allclose(pts[:, 1], 0.5)
    out = mls_strain(freeze(x), freeze(u), pts, dilation=3.0, length_scale=0.05)
    assert out["valid"].all()
    np.testing.assert_allclose(out["gradient"], np.broadcast_to(grad, out["gradient"].shape), atol=1e-12)
    np.testing.assert_allclose(out["strain"], np.broadcast_to(-0.5 * (grad + grad.T), (49, 3, 3)), atol=1e-12)


def test_compaction_band_strain_inside_and_outside():
    # u_z shortens the band 0.3 < z < 0.7 by 10 % and moves the material above rigidly.
    # Where the window (radius 0.1) lies wholly inside or outside the band the field is
    # linear there, so the MLS strain is exact: 0.1 (compression positive) or 0.
    x = _cloud(6000, seed=1)
    z = x[:, 2]
    u = np.zeros_like(x)
    u[:, 2] = -0.1 * (np.clip(z, 0.3, 0.7) - 0.3)
    pts = np.array([[0.5, 0.5, zz] for zz in (0.15, 0.5, 0.85, 0.3)])
    out = mls_strain(x, u, pts, dilation=2.0, length_scale=0.05)
    np.testing.assert_allclose(out["strain"][:3, 2, 2], [0.0, 0.1, 0.0], atol=1e-12)
    # at the band edge the window straddles it: strictly between the two values
    assert 0.0 < out["strain"][3, 2, 2] < 0.1


def test_points_without_enough_particles_are_invalid():
    x = _cloud(500)
    out = mls_strain(x, np.zeros_like(x), np.array([[5.0, 5.0, 5.0], [0.5, 0.5, 0.5]]), 2.0, 0.1)
    assert list(out["valid"]) == [False, True]
    assert np.isnan(out["strain"][0]).all() and out["n_neighbours"][0] == 0
    with pytest.raises(AnalysisError, match="dilation"):
        mls_strain(x, x, x[:2], 0.0, 1.0)
