import numpy as np
import pytest

from grainpress.dem import preparation as prep
from grainpress.errors import ScenarioError
from grainpress.io.text import read_xyzr


def test_uniform_volume_gives_equal_volume_per_size_bin():
    # number density ~ r^-3: the solid volume in [a, b] is ~ int r^-3 r^3 dr = b - a, the
    # same in bins of equal width in r; with 200000 draws each of 4 bins holds 25% +- 1%
    # (sampling error ~0.3%)
    rng = np.random.default_rng(3)
    r = prep.size_distribution(rng, 200000, "uniform_volume", radius_min=1e-3, radius_max=3e-3)
    assert r.min() >= 1e-3 and r.max() <= 3e-3
    vol = np.histogram(r, bins=np.linspace(1e-3, 3e-3, 5), weights=r**3)[0]
    assert np.allclose(vol / vol.sum(), 0.25, atol=0.01)
    # by number, the smallest bin dominates: it is not the uniform-by-number law
    cnt = np.histogram(r, bins=np.linspace(1e-3, 3e-3, 5))[0]
    assert cnt[0] > 3 * cnt[-1]


def test_list_distribution_counts_follow_volume_fractions():
    rng = np.random.default_rng(0)
    r = prep.size_distribution(rng, 900, "list", classes=[(2e-3, 0.5), (4e-3, 0.5)])
    n_small = int(np.sum(np.isclose(r, 1e-3)))
    # equal volume fractions: counts in ratio (d2/d1)^3 = 8, 800 and 100 exactly (largest remainder)
    assert n_small == 800 and r.size == 900


def test_cloud_hits_target_porosity_without_overlaps():
    rng = np.random.default_rng(5)
    r = prep.size_distribution(rng, 400, "uniform_number", radius_min=1.5e-3, radius_max=2.2e-3)
    spec = prep.prepare_cloud(rng, r, "box", 0.8, prep.MaterialParams())
    # the container is sized for the porosity: exact to round-off
    assert spec.report["porosity"] == pytest.approx(0.8, abs=1e-12)
    assert spec.report["relaxation_max_overlap"] <= 0.01
    # every centre inside the box, at least a radius from every wall
    p = spec.sim.particles
    assert np.all(p.position - p.radius[:, None] >= -1e-12)
    assert np.all(p.position + p.radius[:, None] <= spec.container.hi + 1e-12)


def test_cloud_in_cylinder_stays_inside():
    rng = np.random.default_rng(2)
    r = prep.size_distribution(rng, 200, "mono", 2e-3)
    spec = prep.prepare_cloud(rng, r, "cylinder", 0.75, prep.MaterialParams())
    c = spec.container
    p = spec.sim.particles
    rho = np.hypot(p.position[:, 0] - c.radius, p.position[:, 1] - c.radius)
    assert np.all(rho + p.radius <= c.radius * (1 + 1e-9))
    assert spec.porosity() == pytest.approx(0.75, abs=1e-12)


def test_radius_expansion_reaches_target_with_low_locked_in_stress():
    rng = np.random.default_rng(7)
    r = prep.size_distribution(rng, 200, "mono", 1.87e-3)
    mat = prep.MaterialParams(density_scaling=1000.0)
    spec = prep.prepare_expansion(rng, r, "periodic", 0.38, mat, grow_steps=3000, tol_unbalanced=0.02)
    rep = spec.report
    # the locked-in stress of a fast growth is large; the second step removes it
    low = prep.prepare_expansion(np.random.default_rng(7), r, "periodic", 0.38, mat, grow_steps=3000, tol_unbalanced=0.02,
                                 locked_in_stress=10e3)
    # within the 10% tolerance of the radius servo
    assert low.report["residual_stress_pa"] == pytest.approx(10e3, rel=0.1)
    # unloading to 10 kPa lets the packing relax to the frictional jamming density
    # (porosity ~0.41-0.43 for mu = 0.32, Silbert 2010): above the target, below 0.45
    assert 0.38 < low.report["porosity"] < 0.45
    # fixed cell and exact final radii: the porosity is the target to round-off
    assert rep["porosity"] == pytest.approx(0.38, abs=1e-9)
    # a solid fraction of 0.62, above frictional jamming (~0.58-0.60), is a solid: it
    # carries contacts and a residual stress
    assert rep["coordination_number"] > 3.0
    assert rep["residual_stress_pa"] > 0.0


def test_deposition_settles_under_gravity():
    rng = np.random.default_rng(1)
    r = prep.size_distribution(rng, 120, "mono", 2e-3)
    # density scaling does not change free fall; it lengthens dt tenfold
    mat = prep.MaterialParams(density_scaling=100.0, local_damping=0.7)
    spec = prep.prepare_deposition(rng, r, "box", mat, max_steps=100000, dt_safety=0.5)
    # a poured bed of frictional spheres: porosity between dense random (0.36) and the
    # loosest stable (~0.5); walls make it looser, so allow up to 0.55
    assert 0.36 < spec.porosity() < 0.55
    assert spec.report["kinetic_energy"] < spec.report["kinetic_threshold"]
    assert spec.report["deposition_steps"] < 100000


def test_packing_text_round_trip(tmp_path):
    rng = np.random.default_rng(4)
    r = prep.size_distribution(rng, 50, "mono", 2e-3)
    spec = prep.prepare_cloud(rng, r, "box", 0.8, prep.MaterialParams())
    f = tmp_path / "pack.xyzr"
    prep.export_packing(spec, str(f))
    pos, rad = read_xyzr(f)
    assert np.array_equal(pos, spec.sim.particles.position) and np.array_equal(rad, spec.sim.particles.radius)
    again = prep.prepare_from_file(str(f), "box", prep.MaterialParams())
    assert np.array_equal(again.sim.particles.position, pos)


def test_bad_distribution_is_a_scenario_error():
    with pytest.raises(ScenarioError, match="radius_min"):
        prep.size_distribution(np.random.default_rng(0), 10, "uniform_number", radius_min=2e-3, radius_max=1e-3)
    with pytest.raises(ScenarioError, match="porosity"):
        prep.Container.for_porosity("box", 1.0, 1.2)
