import numpy as np
import pytest

from analysis_builders import cylinder_walls, freeze
from grainpress.analysis import AnalysisError
from grainpress.analysis.layers import (layer_axial_stresses, layer_radial_stresses, layer_solid_volumes,
                                        layer_strains, layer_void_ratios, snapshot_layer_axial_stresses,
                                        snapshot_layer_void_ratios,
                                        specimen_extent)


def test_sphere_slices_are_exact():
    r = 0.3
    v = layer_solid_volumes([[0.0, 0.0, 0.0]], [r], np.array([-1.0, 0.0, 0.15, 1.0]))
    full = 4 / 3 * np.pi * r**3
    assert v.sum() == pytest.approx(full, rel=1e-14)
    assert v[0] == pytest.approx(full / 2, rel=1e-14)
    # cap of height h = r - 0.15: pi h^2 (3r - h) / 3
    h = r - 0.15
    assert v[2] == pytest.approx(np.pi * h**2 * (3 * r - h) / 3, rel=1e-13)


def _column(h=0.01, r=0.004):
    """A 2 x 2 x 100 lattice of spheres (spacing h, radius r < h/2) filling a column of
    cross-section (2h)^2 and height 1: the lattice planes are separated by gaps."""
    g = np.arange(h / 2, 1, h)
    xy = np.array([[h / 2, h / 2], [h / 2, 3 * h / 2], [3 * h / 2, h / 2], [3 * h / 2, 3 * h / 2]])
    x = np.column_stack([np.repeat(xy, g.size, axis=0), np.tile(g, 4)])
    return x, np.full(x.shape[0], r), (2 * h) ** 2


def test_uniform_compaction_gives_the_nominal_strain_in_every_layer():
    x, r, area = _column()
    x1 = x * np.array([1.0, 1.0, 0.9])
    ref = layer_void_ratios(x, r, 0.0, 1.0, area, 5)
    cur = layer_void_ratios(x1, r, 0.0, 0.9, area, 5)
    # spheres stay inside their layer (boundaries fall in the gaps), so eq. 17 is exact
    np.testing.assert_allclose(layer_strains(ref, cur), 0.1, rtol=1e-10)


def test_planted_compaction_band_is_reproduced():
    # Material between z = 0.2 and 0.4 is compacted by 25 % in z, material above moves
    # down rigidly (H1 = 0.95).  The 5 equal layers of the current height have
    # boundaries at multiples of 0.19, which fall in gaps between lattice planes; the
    # compacted band [0.2, 0.35] lies inside layer 1 [0.19, 0.38].  Continuum
    # expectation for that layer: solid fraction phi0 outside the band and phi0/0.75
    # inside, e = (V - Vs)/Vs, eps = -(e - e0) phi0 (V_s0L / V_0L = phi0); 0 elsewhere.
    x, r, area = _column()
    z = x[:, 2]
    a, b, eb = 0.2, 0.4, 0.25
    x1 = x.copy()
    x1[:, 2] = np.where(z < a, z, np.where(z < b, a + (z - a) * (1 - eb), z - eb * (b - a)))
    ref = layer_void_ratios(x, r, 0.0, 1.0, area, 5)
    cur = layer_void_ratios(x1, r, 0.0, 0.95, area, 5)
    eps = layer_strains(ref, cur)
    phi0 = ref["solid_volume"].sum() / area
    hl = 0.19
    vs = phi0 * (hl - 0.15) + phi0 / (1 - eb) * 0.15
    expected_band = -((hl - vs) / vs - (1 - phi0) / phi0) * phi0
    np.testing.assert_allclose(eps, [0.0, expected_band, 0.0, 0.0, 0.0], atol=1e-10)
    assert int(np.argmax(eps)) == 1 and eps[1] > 0.2


def test_layer_stresses_with_inertial_correction():
    rng = np.random.default_rng(0)
    x = rng.random((500, 3)) * [0.02, 0.02, 0.1]
    f = rng.normal(size=(500, 3)) * 1e-3          # m a of every particle
    area, top = 4e-4, 2.0e5
    out = layer_axial_stresses(x, f, top, 0.0, 0.1, area, 8)
    e = out["edges"]
    # brute force: the interface stress is the top stress plus the inertial force of
    # everything above the interface over the area (dynamic equilibrium of that part)
    for i, zi in enumerate(e[:-1]):
        above = x[:, 2] >= zi
        assert out["interface_stress"][i] == pytest.approx(top + f[above, 2].sum() / area, rel=1e-12)
    assert out["interface_stress"][-1] == top
    np.testing.assert_allclose(out["stress"], 0.5 * (out["interface_stress"][1:] + out["interface_stress"][:-1]))
    # quasi-static: no inertial force, every layer carries the top stress
    static = layer_axial_stresses(x, np.zeros_like(f), top, 0.0, 0.1, area, 8)
    np.testing.assert_allclose(static["stress"], top)


def test_layer_radial_stress_and_snapshot_helpers():
    x = np.array([[0.01, 0.0, 0.01], [0.0, 0.01, 0.03], [-0.01, 0.0, 0.031]])
    sr = layer_radial_stresses(x, [1.0, 2.0, 3.0], 0.0, 0.04, 0.01, 2)
    np.testing.assert_allclose(sr, np.array([1.0, 5.0]) / (2 * np.pi * 0.01 * 0.02))
    snap = freeze({"kind": "dem", "walls": cylinder_walls(0.01, 0.0, 0.04),
                   "particles": {"position": x, "radius": np.full(3, 1e-3)}})
    ext = specimen_extent(snap)
    assert (ext["bottom"], ext["top"]) == (0.0, 0.04)
    assert ext["area"] == pytest.approx(np.pi * 1e-4)
    lv = snapshot_layer_void_ratios(snap, 2)
    np.testing.assert_allclose(lv["solid_volume"], np.array([1, 2]) * 4 / 3 * np.pi * 1e-9, rtol=1e-12)
    with pytest.raises(AnalysisError, match="same n_layers"):
        layer_strains(lv, snapshot_layer_void_ratios(snap, 3))


def test_snapshot_layer_stresses_balance_with_the_platens():
    # a column accelerating upward as a rigid body with a: the bottom platen carries the
    # top reaction plus M a / A (Newton's second law for the whole specimen)
    rng = np.random.default_rng(3)
    n, a_z, area = 400, 2.0, np.pi * 0.01**2
    x = np.column_stack([rng.uniform(-0.005, 0.005, (n, 2)), rng.uniform(0.0, 0.04, n)])
    m = np.full(n, 1e-5)
    w = cylinder_walls(0.01, 0.0, 0.04)
    top_f = 5.0
    w["force"][2] = [0.0, 0.0, top_f]                          # on the top platen, upward
    w["force"][1] = [0.0, 0.0, -(top_f + m.sum() * a_z)]       # on the bottom platen
    f = np.zeros((n, 3))
    f[:, 2] = m * a_z
    snap = freeze({"kind": "dem", "walls": w, "particles": {"position": x, "force": f}})
    out = snapshot_layer_axial_stresses(snap, 6)
    assert out["interface_stress"][0] == pytest.approx(out["bottom_platen_stress"], rel=1e-12)
    assert out["interface_stress"][-1] == pytest.approx(top_f / area, rel=1e-12)
