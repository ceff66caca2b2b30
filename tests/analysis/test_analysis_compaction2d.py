"""Analysis of 2D compaction (neo-Hookean compaction study) on synthetic data with known answers."""

import numpy as np
import pytest

from grainpress.analysis import compaction2d as c
from grainpress.analysis._checks import AnalysisError


def _curve(phi_j=0.84, K=2.0, alpha=1.4, stiff_from=None, noise=0.0, seed=0, n=800):
    """Zero below phi_j, K (phi - phi_j)^alpha above; optional exp(60 (phi - stiff_from))
    stiffening beyond stiff_from; optional additive noise (|noise| below phi_j, relative
    above)."""
    rng = np.random.default_rng(seed)
    p = np.linspace(0.75, 0.98, n)
    d = np.clip(p - phi_j, 0, None)
    s = K * d ** alpha
    if stiff_from is not None:
        s = s * np.exp(60 * np.clip(p - stiff_from, 0, None))
    if noise:
        s = s * (1 + noise * rng.standard_normal(n)) + np.where(d == 0, noise * 1e-2 * np.abs(rng.standard_normal(n)), 0)
    return p, s


def test_bottom_wall_stress_is_force_over_length_and_E():
    f = np.array([0.0, -10.0, -42.0])
    s = c.bottom_wall_stress(f, width=0.2, young=1e3)
    assert np.allclose(s, [0.0, 10.0 / 0.2 / 1e3, 42.0 / 0.2 / 1e3], rtol=1e-14)
    with pytest.raises(AnalysisError, match="width"):
        c.bottom_wall_stress(f, width=0.0)


def test_power_law_fit_recovers_K_alpha_and_phi_j():
    p, s = _curve()
    # phi_j given: exact linear fit in log-log (round-off only)
    f = c.fit_power_law(p, s, phi_j=0.84, s_min=1e-8)
    assert f.K == pytest.approx(2.0, rel=1e-9) and f.alpha == pytest.approx(1.4, rel=1e-9) and f.rms < 1e-10
    # phi_j free: the 1D minimisation recovers it; 1e-5 is the bounded-Brent tolerance scale
    g = c.fit_power_law(p, s, s_min=1e-8)
    assert g.phi_j_fitted and abs(g.phi_j - 0.84) < 1e-5
    assert g.alpha == pytest.approx(1.4, abs=2e-3) and g.K == pytest.approx(2.0, rel=1e-2)
    assert np.allclose(g(p[p > 0.85]), s[p > 0.85], rtol=1e-2)
    with pytest.raises(AnalysisError, match="fewer than 3 points"):
        c.fit_power_law(p, s, phi_lo=0.99)


def test_jamming_onset_criterion_and_its_bias():
    p, s = _curve()
    thr = 2e-3
    on = c.jamming_onset(p, s, thr, window=1)
    # a sharp power law crosses the threshold at phi_j + (thr/K)^(1/alpha); the sample
    # spacing (2.9e-4) bounds the interpolation error
    assert on == pytest.approx(0.84 + (thr / 2.0) ** (1 / 1.4), abs=3e-4)
    # isolated spikes below phi_j (impacts on the wall) are removed by the running median
    s2 = s.copy()
    s2[[50, 51, 200]] = 0.05
    assert c.jamming_onset(p, s2, thr, window=11) == pytest.approx(on, abs=2e-3)
    with pytest.raises(AnalysisError, match="no jamming onset"):
        c.jamming_onset(p, np.where(p < 0.97, s, 0.0), thr)


def test_power_law_validity_finds_the_stiffening():
    """A power law up to 0.93, then exp(60 (phi - 0.93)) stiffer: the range of validity
    must end near 0.93 (within 0.015: the tail test needs a 7% mean excess over the last
    20% of the window, reached 0.01-0.015 beyond the break) and never beyond 0.95; a pure
    power law is valid to the end."""
    p, s = _curve(stiff_from=0.93)
    f = c.power_law_validity(p, s, phi_lo=0.85, phi_j=0.84, s_min=1e-6)
    assert 0.925 <= f.phi_hi <= 0.945
    assert f.alpha == pytest.approx(1.4, abs=0.05)
    p2, s2 = _curve()
    assert c.power_law_validity(p2, s2, phi_lo=0.85, phi_j=0.84, s_min=1e-6).phi_hi == pytest.approx(0.98)


def test_jamming_analysis_on_a_noisy_curve():
    """5% multiplicative noise.  Phi_J from the onset lies between the true value and
    the sharp-curve bias (thr/K)^(1/alpha) = 7.2e-3 plus 3e-3 of smoothing slack; with
    Phi_J fixed there, alpha is biased low (the fit starts at 6e-3 E, only ~2x the Phi_J
    offset away): 1.05-1.30 for the true 1.4 (measured 1.14-1.16 over seeds); the free
    fit on the same window recovers Phi_J within 5e-3 and alpha within 0.15 (measured
    +0.07..0.09, the window is short); the validity ends at the stiffening (0.93) within
    0.02."""
    for seed in (3, 4):
        p, s = _curve(stiff_from=0.93, noise=0.05, seed=seed)
        r = c.jamming_analysis(p, s, threshold=2e-3)
        assert 0.84 <= r["phi_j"] <= 0.84 + 7.2e-3 + 3e-3
        assert 1.05 <= r["alpha"] <= 1.30
        assert abs(r["phi_j_free"] - 0.84) < 5e-3 and abs(r["alpha_free"] - 1.4) < 0.15
        assert 0.91 <= r["phi_hi"] <= 0.95


def test_volume_averaged_stress_weights_by_area_and_flips_sign():
    pts = np.array([[0, 0], [1, 0], [0, 1], [3, 0], [3, 3]], float)
    tri = np.array([[0, 1, 2], [1, 3, 4]])
    a = c.element_areas(pts, tri)
    assert np.allclose(a, [0.5, 3.0])
    st = np.array([[-1.0, -2.0, 0.0], [-3.0, -4.0, 1.0]])
    m = c.volume_averaged_stress(st, a)
    assert m["xx"] == pytest.approx((0.5 * 1 + 3 * 3) / 3.5)
    assert m["yy"] == pytest.approx((0.5 * 2 + 3 * 4) / 3.5)
    assert m["xy"] == pytest.approx(-3.0 / 3.5)
    assert c.volume_averaged_stress(st, a, container_area=7.0)["yy"] == pytest.approx(m["yy"] * 3.5 / 7.0)


def test_projection_ratio_of_ellipses():
    d = np.array([[2.0, 1.0], [1.0, 1.0], [3.0, 2.0]])
    assert c.projection_ratio(d) == pytest.approx((2 + 1 + 1.5) / 3)
    with pytest.raises(AnalysisError, match="D_y"):
        c.projection_ratio(np.array([[1.0, 0.0]]))


def test_pdf_is_normalised_area_weighted_and_finds_the_mode():
    rng = np.random.default_rng(1)
    syy = -np.concatenate([rng.normal(1.0, 0.05, 3000), rng.uniform(0.0, 3.0, 1000)])  # compressive
    a = np.concatenate([np.full(3000, 2.0), np.full(1000, 1.0)])
    r = c.stress_ratio_pdf(syy, a, bins=80, value_range=(-1, 4))
    assert np.sum(r["pdf"] * np.diff(r["edges"])) == pytest.approx(1.0, abs=1e-12)  # all ratios in range
    mean = (2 * 3000 * 1.0 + 1000 * 1.5) / 7000
    assert r["mean"] == pytest.approx(-mean, rel=0.01)
    assert r["most_probable"] == pytest.approx(1.0 / mean, abs=0.07)  # bin width 0.0625


def test_coefficient_of_variation_eq3():
    # two equal areas at 1 and 3: <s> = 2, <s^2> = 5, C_v = (5 - 4) / 4
    assert c.coefficient_of_variation(np.array([-1.0, -3.0]), np.ones(2)) == pytest.approx(0.25)
    # uniform stress: zero; area weights matter
    assert c.coefficient_of_variation(np.full(5, 2.0), np.arange(1, 6.0)) == pytest.approx(0.0, abs=1e-15)
    assert c.coefficient_of_variation(np.array([1.0, 3.0]), np.array([3.0, 1.0])) == pytest.approx(
        (0.75 * 1 + 0.25 * 9 - 1.5 ** 2) / 1.5 ** 2)


def test_coordination_rattlers_and_fractions():
    cont = np.array([0, 1, 2, 3, 4, 4, 5, 6, 7, 1])
    wall = np.array([0, 0, 0, 0, 0, 0, 0, 0, 0, 2])
    r = c.coordination(cont, wall, rattler_below=2)
    # rattlers: particle 0 (0 contacts) and 1 (1 contact); particle 9 has 1 + 2 walls
    assert r["rattler_fraction"] == pytest.approx(0.2)
    assert r["Z"] == pytest.approx((2 + 3 + 4 + 4 + 5 + 6 + 7 + 1) / 8)
    assert r["Z_all"] == pytest.approx(cont.mean())
    assert r["Z_walls"] == pytest.approx((2 + 3 + 4 + 4 + 5 + 6 + 7 + 3) / 8)
    assert r["fractions"] == {2: 0.1, 3: 0.1, 4: 0.2, 5: 0.1, 6: 0.1, 7: 0.1}
    assert c.coordination(cont, rattler_below=0)["Z"] == pytest.approx(cont.mean())


def test_fit_coordination_square_root_law():
    p = np.linspace(0.80, 0.95, 40)
    z = 3.6 + 5.0 * np.sqrt(np.clip(p - 0.82, 0, None))
    r = c.fit_coordination(p, z, phi_j=0.82, dphi_max=0.1)
    assert r["Z_J"] == pytest.approx(3.6, abs=1e-10) and r["B"] == pytest.approx(5.0, abs=1e-10)
    assert r["beta"] == pytest.approx(0.5, abs=1e-3) and r["dphi_max"] <= 0.1
    lin = c.fit_coordination(p, 3.6 + 5.0 * np.clip(p - 0.82, 0, None), phi_j=0.82)
    assert lin["beta"] == pytest.approx(1.0, abs=1e-3) and lin["rms"] > 1e-3  # not a square root


def test_loading_unloading_relative_difference():
    pl = np.linspace(0.8, 0.95, 300)
    sl = 2.0 * np.clip(pl - 0.82, 0, None) ** 1.4
    pu = pl[::-1]
    su = 0.8 * sl[::-1]
    stage = np.r_[np.zeros(300), np.ones(300)]
    (a, b), (u, w) = c.split_loading_unloading(stage, np.r_[pl, pu], np.r_[sl, su])
    assert np.array_equal(a, pl) and np.array_equal(w, su)
    r = c.loading_unloading_difference(a, b, u, w, s_min=1e-3, window=1)
    assert np.allclose(r["relative"], 0.2, atol=1e-3) and r["mean"] == pytest.approx(0.2, abs=1e-3)
    assert r["phi"].min() > 0.82


def _grid(n=21):
    g = np.linspace(0.0, 1.0, n)
    X, Y = np.meshgrid(g, g)
    pts = np.column_stack([X.ravel(), Y.ravel()])
    i = np.arange(n - 1)
    I, J = np.meshgrid(i, i)
    a = (J * n + I).ravel()
    tri = np.vstack([np.column_stack([a, a + 1, a + n + 1]), np.column_stack([a, a + n + 1, a + n])])
    return pts, tri


def test_affine_compression_has_no_nonaffine_field_and_a_bump_is_localised():
    pts, tri = _grid()
    box0 = np.array([0.0, 0.0, 1.0, 1.0])
    box1 = np.array([0.0, 0.0, 1.0, 0.99])
    x1 = pts * np.array([1.0, 0.99])
    u = c.nonaffine_displacement(pts, x1, box0, box1)
    assert np.abs(u).max() < 1e-15
    w = c.nodal_weights(pts, tri)
    assert w.sum() == pytest.approx(1.0)
    assert c.mean_nonaffine(u, w) < 1e-15
    # add a localised quadrupolar bump of amplitude 1e-3 around (0.3, 0.6)
    r2 = np.sum((pts - [0.3, 0.6]) ** 2, axis=1)
    bump = 1e-3 * np.exp(-r2 / 0.003)[:, None] * np.column_stack([pts[:, 0] - 0.3, -(pts[:, 1] - 0.6)]) / 0.05
    u2 = c.nonaffine_displacement(pts, x1 + bump, box0, box1)
    assert np.allclose(u2, bump, atol=1e-15)
    assert c.mean_nonaffine(u2, w) == pytest.approx(np.sum(w * np.hypot(*bump.T)) / w.sum())
    part = (np.floor(pts[:, 0] * 4.999) + 5 * np.floor(pts[:, 1] * 4.999)).astype(int)  # 25 "particles"
    ev = c.localised_event(u2, pts, w, part)
    assert ev["localised"] and ev["participation"] < 0.1
    assert np.hypot(*(ev["centre"] - [0.3, 0.6])) < 0.06
    # a uniform random field is not localised
    rng = np.random.default_rng(0)
    ev2 = c.localised_event(rng.normal(size=pts.shape), pts, w, part)
    assert not ev2["localised"] and ev2["participation"] > 0.3


def test_nonaffine_peaks_in_a_series():
    rng = np.random.default_rng(2)
    p = np.linspace(0.8, 0.98, 200)
    m = 0.3 + 0.02 * rng.standard_normal(200)
    m[[40, 120, 170]] += [1.0, 2.0, 0.8]
    r = c.nonaffine_peaks(p, m)
    assert set(r["index"].tolist()) == {40, 120, 170}
    assert np.allclose(r["phi"], p[[40, 120, 170]])


def _fem_snapshot(scale_y=1.0, stress=(-1.0, -2.0, 0.0)):
    """Four meshed disks in a box; every element at the same stress; y scaled by scale_y."""
    from grainpress.fem.mesh import assemble_disks

    m = assemble_disks(np.array([[0.01, 0.01], [0.03, 0.01], [0.01, 0.03], [0.03, 0.03]]), np.full(4, 0.009), 40)
    pts = m.points * np.array([1.0, scale_y])
    ne = m.triangles.shape[0]
    area = np.bincount(m.element_particle, weights=np.abs(c.element_areas(pts, m.triangles)), minlength=4)
    return {"kind": "fem", "time": 0.0, "step": 0,
            "mesh": {"points": pts, "triangles": m.triangles, "particle": m.element_particle,
                     "cell_data": {"stress": np.tile(stress, (ne, 1))}},
            "walls": {"point": np.array([[0, 0], [0, 0.04 * scale_y], [0, 0], [0.04, 0]], float),
                      "normal": np.array([[0, 1], [0, -1], [1, 0], [-1, 0]], float),
                      "force": np.array([[0, -2.0], [0, 2.0], [1.0, 0], [-1.0, 0]])},
            "particles": {"area": area, "projection": np.tile([0.018, 0.018 * scale_y], (4, 1)),
                          "contacts": np.array([2, 2, 2, 2]), "wall_contacts": np.array([2, 2, 2, 2])}}


def test_snapshot_wrappers():
    s0, s1 = _fem_snapshot(), _fem_snapshot(scale_y=0.98)
    st = c.snapshot_state(s1)
    assert st["phi"] == pytest.approx(np.sum(s1["particles"]["area"]) / (0.04 * 0.04 * 0.98))
    assert st["sxx"] == pytest.approx(1.0) and st["syy"] == pytest.approx(2.0) and st["cv"] == pytest.approx(0, abs=1e-12)
    assert st["syy_box"] == pytest.approx(2.0 * st["phi"])  # voids carry no stress
    assert st["dx_dy"] == pytest.approx(1 / 0.98) and st["Z"] == 2.0 and st["NP2"] == 1.0
    assert st["wall_bottom"] == pytest.approx(2.0 / 0.04) and st["most_probable"] == pytest.approx(1.0, abs=0.05)
    na = c.snapshot_nonaffine(s0, s1)  # an affine compression of the whole assembly
    assert na["interval"] == pytest.approx(0.04 * 0.02) and na["mean"] < 1e-15
    with pytest.raises(AnalysisError, match="FEM snapshot"):
        c.snapshot_state({"kind": "dem"})


def test_inputs_are_not_modified():
    p, s = _curve(noise=0.05, stiff_from=0.93)
    p.flags.writeable = False
    s.flags.writeable = False
    c.jamming_analysis(p, s)
    c.stress_ratio_pdf(-s[s > 0], np.ones(np.sum(s > 0)))
