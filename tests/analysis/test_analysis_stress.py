import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.spatial.transform import Rotation

from analysis_builders import box_walls, cylinder_walls, freeze, lattice_snapshot
from grainpress.analysis import AnalysisError
from grainpress.analysis import stress as S

# Round-off tolerance: the sums below add O(100) terms of similar size, relative error ~1e-15.
RTOL = 1e-12


def test_love_weber_on_cubic_lattice_equals_force_per_face_area():
    # Analytic: each lattice face of area d^2 carries one contact of normal force F_k,
    # so sigma_kk = F_k / d^2 (compression positive); no shear.
    d = 2e-3
    snap = freeze(lattice_snapshot(n=4, spacing=d, normal_forces=(3.0, 5.0, 7.0)))
    sig = S.average_stress(snap)
    np.testing.assert_allclose(sig, np.diag([3.0, 5.0, 7.0]) / d**2, rtol=RTOL, atol=1e-9)
    assert S.domain_volume(snap) == pytest.approx((4 * d) ** 3, rel=RTOL)


def test_love_weber_tangential_force_gives_shear_component():
    # A tangential force T (along y) on every x-contact adds sigma_yx = T / d^2: force ON
    # pairs[:,0] is -T e_y, branch +d e_x, sigma = -(1/V) sum f l.
    d = 1e-3
    snap = lattice_snapshot(n=3, spacing=d, normal_forces=(2.0, 2.0, 2.0))
    n = snap["particles"]["position"].shape[0]
    f = snap["contacts"]["force"].copy()
    f[:n, 1] -= 0.5
    sig = S.love_weber_stress(snap["contacts"]["branch"], f, (3 * d) ** 3)
    assert sig[1, 0] == pytest.approx(0.5 / d**2, rel=RTOL)
    assert sig[0, 1] == pytest.approx(0.0, abs=1e-9)


@settings(max_examples=25, deadline=None)
@given(st.floats(0, 2 * np.pi), st.floats(0, np.pi), st.floats(0, 2 * np.pi))
def test_love_weber_is_objective(a, b, c):
    # Rotating all branch and force vectors by R rotates the stress: R sigma R^T.
    snap = lattice_snapshot(n=2, spacing=1.0, normal_forces=(1.0, 2.0, 3.0))
    rot = Rotation.from_euler("zyz", [a, b, c]).as_matrix()
    l, f = snap["contacts"]["branch"], snap["contacts"]["force"]
    s0 = S.love_weber_stress(l, f, 8.0)
    s1 = S.love_weber_stress(l @ rot.T, f @ rot.T, 8.0)
    np.testing.assert_allclose(s1, rot @ s0 @ rot.T, atol=1e-12)


def test_wall_stresses_strains_and_porosity_of_a_box():
    lower, upper = np.zeros(3), np.array([0.1, 0.2, 0.4])
    # the particles push each wall outward (against its inward normal) with 10, 20, 30 N
    forces = np.zeros((6, 3))
    for ax, f in enumerate((10.0, 20.0, 30.0)):
        forces[2 * ax, ax] = -f
        forces[2 * ax + 1, ax] = f
    snap = {"kind": "dem", "walls": box_walls(lower, upper, forces),
            "particles": {"radius": np.full(10, 0.01)}}
    freeze(snap)
    areas = np.array([0.2 * 0.4, 0.1 * 0.4, 0.1 * 0.2])
    np.testing.assert_allclose(S.box_stress(snap), np.array([10.0, 20.0, 30.0]) / areas, rtol=RTOL)
    np.testing.assert_allclose(S.box_dimensions(snap), upper, rtol=RTOL)
    vs = 10 * 4 / 3 * np.pi * 0.01**3
    assert S.porosity(snap) == pytest.approx(1 - vs / 0.008, rel=RTOL)
    n = S.porosity(snap)
    assert S.void_ratio(n) == pytest.approx((0.008 - vs) / vs, rel=1e-10)
    # axial shortening by 5 % and lateral expansion by 1 %
    snap2 = {"kind": "dem", "walls": box_walls(lower, upper * np.array([1.01, 1.01, 0.95]))}
    np.testing.assert_allclose(S.wall_strains(snap, snap2), [-0.01, -0.01, 0.05], rtol=1e-10)
    v0, v1 = S.domain_volume(snap), S.domain_volume(snap2)
    assert S.volumetric_strain(v0, v1) == pytest.approx(1 - 1.01**2 * 0.95, rel=1e-10)


def test_cylinder_volume_platen_stress_and_radial_stress():
    w = cylinder_walls(0.02, 0.0, 0.08)
    w["force"][2] = [0.0, 0.0, 50.0]   # pushed up by the particles
    snap = {"kind": "dem", "walls": w}
    assert S.domain_volume(snap) == pytest.approx(np.pi * 0.02**2 * 0.08, rel=RTOL)
    s = S.wall_stresses(snap)
    assert np.isnan(s[0])
    assert s[2] == pytest.approx(50.0 / (np.pi * 0.02**2), rel=RTOL)
    assert S.cylinder_radial_stress(100.0, 0.02, 0.08) == pytest.approx(100 / (2 * np.pi * 0.02 * 0.08))


def test_invariants_and_triaxial_ratio():
    sig = np.diag([100e3, 100e3, 203e3])
    assert S.mean_stress(sig) == pytest.approx(134333.333333, rel=1e-9)
    assert S.deviator_stress(sig) == pytest.approx(103e3, rel=1e-12)
    assert S.stress_ratio(sig) == pytest.approx(103e3 / 134333.3333333, rel=1e-9)
    # the coke study's definition, eta = 3 (s3 - s1) / (s1 + s2 + s3)
    assert S.triaxial_stress_ratio(203e3, 100e3) == pytest.approx(3 * 103e3 / 403e3, rel=1e-12)
    assert S.triaxial_stress_ratio(50e3, 100e3) < 0


@settings(max_examples=25, deadline=None)
@given(st.lists(st.floats(-1e6, 1e6), min_size=6, max_size=6), st.floats(0, 2 * np.pi))
def test_q_is_rotation_invariant(vals, ang):
    a = np.array([[vals[0], vals[3], vals[4]], [vals[3], vals[1], vals[5]], [vals[4], vals[5], vals[2]]])
    rot = Rotation.from_rotvec([ang, 0.3 * ang, 0.1]).as_matrix()
    assert S.deviator_stress(rot @ a @ rot.T) == pytest.approx(S.deviator_stress(a), rel=1e-9, abs=1e-6)


def test_shape_errors_name_argument_and_shape():
    with pytest.raises(AnalysisError, match=r"branch: expected shape \(any, 3\)"):
        S.love_weber_stress(np.zeros((4, 2)), np.zeros((4, 3)), 1.0)
    with pytest.raises(AnalysisError, match="volume"):
        S.love_weber_stress(np.zeros((4, 3)), np.zeros((4, 3)), -1.0)
    with pytest.raises(AnalysisError, match="same number of rows"):
        S.love_weber_stress(np.zeros((4, 3)), np.zeros((5, 3)), 1.0)
    with pytest.raises(AnalysisError, match="missing the 'walls'"):
        S.box_stress({"kind": "dem"})


def test_inertial_number_of_the_coke_triaxial():
    # S1: 0.05 /s, d = 3.74 mm, coke ~1400 kg/m^3 (illustrative), p = 100 kPa
    # I = 0.05 * 3.74e-3 * sqrt(1400 / 1e5) = 2.213e-5 (hand calculation)
    assert S.inertial_number(0.05, 3.74e-3, 1400.0, 1e5) == pytest.approx(2.2127e-5, rel=1e-4)
    assert S.inertial_number(-0.05, 3.74e-3, 1400.0, 1e5) == S.inertial_number(0.05, 3.74e-3, 1400.0, 1e5)
