import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.spatial import ConvexHull, cKDTree

from analysis_builders import freeze
from grainpress.analysis import AnalysisError
from grainpress.analysis.band import detect_band
from grainpress.analysis.microstrain import micro_strain, snapshot_micro_strain, strain_invariants, tessellation


def _random_packing(n=600, seed=0):
    """A random, non-overlapping polydisperse packing: centres of a 0.1-spaced cubic
    lattice jittered by up to +-0.02, radii uniform in [0.02, 0.03] (so centres are at
    least 0.06 apart), the first ``n`` of them in random order."""
    rng = np.random.default_rng(seed)
    g = np.arange(0.05, 1.0, 0.1)
    lat = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    x = (lat + rng.uniform(-0.02, 0.02, lat.shape))[rng.permutation(lat.shape[0])[:n]]
    r = rng.uniform(0.02, 0.03, x.shape[0])
    d, _ = cKDTree(x).query(x, k=2)
    assert np.all(d[:, 1] >= 0.06 - 1e-12)
    return x, r


# Round-off: the per-tetrahedron gradient solves a 3x3 system with condition number up to
# ~1e6 for the slivers of a random Delaunay mesh; volume weighting damps them.  1e-10 of
# the imposed strain leaves room for that and fails for any real error.
TOL = 1e-10


@settings(max_examples=10, deadline=None)
@given(st.lists(st.floats(-0.05, 0.05), min_size=9, max_size=9), st.booleans())
def test_affine_deformation_gives_imposed_strain(vals, weighted):
    x, r = _random_packing()
    grad = np.array(vals).reshape(3, 3)
    u = x @ grad.T + np.array([1e-3, -2e-3, 5e-4])       # plus a rigid translation
    out = micro_strain(freeze(x), freeze(u), r if weighted else None)
    imposed = -0.5 * (grad + grad.T)                        # compression positive
    interior = ~out["boundary"]
    assert interior.sum() > 0.6 * x.shape[0]
    np.testing.assert_allclose(out["strain"][interior], np.broadcast_to(imposed, (interior.sum(), 3, 3)),
                               atol=TOL)
    # the hull particles too, since every tetrahedron sees the same linear field
    np.testing.assert_allclose(out["gradient"], np.broadcast_to(grad, out["gradient"].shape), atol=TOL)


def test_tessellation_fills_the_hull():
    # every tetrahedron is counted by its 4 vertices: sum V_mu = 4 x hull volume
    x, r = _random_packing(300, seed=4)
    out = micro_strain(x, np.zeros_like(x))
    assert out["volume"].sum() == pytest.approx(4 * ConvexHull(x).volume, rel=1e-12)
    # the regular triangulation with small weights covers the hull as well
    simp = tessellation(x, r)
    d = x[simp[:, 1:]] - x[simp[:, :1]]
    assert np.abs(np.linalg.det(d)).sum() / 6 == pytest.approx(ConvexHull(x).volume, rel=1e-12)


def test_snapshot_version_matches_particles_by_id():
    x, r = _random_packing(200, seed=2)
    grad = np.diag([0.0, 0.0, 0.02])
    ids = np.arange(200, dtype=np.int64)
    perm = np.random.default_rng(1).permutation(200)
    s0 = {"kind": "dem", "particles": {"id": ids, "position": x, "radius": r}}
    s1 = {"kind": "dem", "particles": {"id": ids[perm], "position": (x + x @ grad.T)[perm], "radius": r[perm]}}
    out = snapshot_micro_strain(freeze(s0), freeze(s1))
    np.testing.assert_array_equal(out["id"], ids)
    np.testing.assert_allclose(out["strain"][:, 2, 2], -0.02, atol=TOL)
    with pytest.raises(AnalysisError, match="periodic"):
        snapshot_micro_strain({**s0, "cell": {}}, s1)


def test_shear_band_in_micro_strain_is_found_at_47_degrees():
    # Simple shear of gamma = 0.02 concentrated in a band of thickness 0.15 whose plane
    # makes 47 degrees with the plane normal to z: the displacement jumps across it.
    rng = np.random.default_rng(7)
    x = rng.random((3000, 3))
    t = np.radians(47.0)
    n = np.array([np.sin(t), 0.0, np.cos(t)])
    tang = np.array([np.cos(t), 0.0, -np.sin(t)])
    d = (x - 0.5) @ n
    u = 0.02 * np.clip(d, -0.075, 0.075)[:, None] * tang
    out = micro_strain(x, u)
    dev = strain_invariants(out["strain"])["deviatoric"]
    band = detect_band(x, dev, width=0.1)
    # tolerance: the tessellation smears the band edges over ~1 particle spacing (0.07)
    assert band.angle_deg == pytest.approx(47.0, abs=3.0)
    assert abs(band.normal @ n) > np.cos(np.radians(3.0))
    assert band.thickness == pytest.approx(0.15, abs=0.06)


def test_strain_invariants():
    e = np.diag([0.01, 0.01, 0.04])
    inv = strain_invariants(e)
    assert inv["volumetric"] == pytest.approx(0.06)
    # e_dev = diag(-0.01, -0.01, 0.02): sqrt(2/3 * 6e-4) = 0.02
    assert inv["deviatoric"] == pytest.approx(0.02, rel=1e-12)


def test_weighted_tessellation_is_the_regular_triangulation():
    # Defining property: the orthosphere of every tetrahedron (the sphere orthogonal to its
    # 4 weighted vertices) has no weighted point with smaller power distance.  Checked
    # with large, unequal radii, so that it differs from the plain Delaunay mesh.
    rng = np.random.default_rng(3)
    x = rng.random((150, 3))
    r = rng.uniform(0.02, 0.15, 150)
    simp = tessellation(x, r)
    p, w = x[simp], (r ** 2)[simp]
    lhs = 2 * (p[:, 1:] - p[:, :1])
    rhs = (np.sum(p[:, 1:] ** 2, axis=2) - w[:, 1:]) - (np.sum(p[:, 0] ** 2, axis=1) - w[:, 0])[:, None]
    c = np.linalg.solve(lhs, rhs[..., None])[..., 0]
    power_vertex = np.sum((p[:, 0] - c) ** 2, axis=1) - w[:, 0]
    power_all = np.sum((x[None, :, :] - c[:, None, :]) ** 2, axis=2) - r[None, :] ** 2
    # tolerance: round-off of the orthocentre solve, relative to unit-box distances
    assert np.all(power_all >= power_vertex[:, None] - 1e-9)
    assert not np.array_equal(np.sort(np.sort(simp, axis=1), axis=0),
                              np.sort(np.sort(tessellation(x), axis=1), axis=0))
