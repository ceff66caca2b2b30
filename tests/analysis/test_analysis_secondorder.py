import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from grainpress.analysis import AnalysisError
from grainpress.analysis.secondorder import (rendulic_probe_directions, rendulic_second_order_work,
                                             second_order_work, unstable_cones)


def test_probe_directions_follow_the_rendulic_definition():
    p = rendulic_probe_directions(10e3)
    assert p["alpha_deg"].size == 36 and p["alpha_deg"][-1] == 350.0
    # sqrt(2) dsigma_lat = |ds| cos(alpha), dsigma_ax = |ds| sin(alpha)
    np.testing.assert_allclose(np.hypot(np.sqrt(2) * p["lateral"], p["axial"]), 10e3, rtol=1e-14)
    np.testing.assert_allclose(p["principal"][0], [10e3 / np.sqrt(2), 10e3 / np.sqrt(2), 0.0], atol=1e-9)
    np.testing.assert_allclose(p["principal"][9], [0.0, 0.0, 10e3], atol=1e-9)
    # the Frobenius norm of the axisymmetric increment is the Rendulic norm
    np.testing.assert_allclose(np.linalg.norm(p["principal"], axis=1), 10e3, rtol=1e-14)


def _elastic_response(ds, young, nu):
    """Isotropic linear elasticity: deps = ((1 + nu) ds - nu tr(ds) I) / E, principal axes."""
    return ((1 + nu) * ds - nu * ds.sum(axis=1, keepdims=True)) / young


@settings(max_examples=30, deadline=None)
@given(st.floats(1e6, 1e10), st.floats(0.0, 0.49))
def test_isotropic_elastic_response_is_stable_in_every_direction(young, nu):
    # The compliance is positive definite for -1 < nu < 1/2, so ds:de > 0 for every probe.
    p = rendulic_probe_directions(10e3)
    de = _elastic_response(p["principal"], young, nu)
    w = second_order_work(p["principal"], de)
    assert np.all(w > 0)
    assert np.all(w <= 1 + 1e-12)
    assert unstable_cones(p["alpha_deg"], w) == []
    # eq. (25) in Rendulic coordinates gives the same numbers
    w2 = rendulic_second_order_work(p["lateral"], p["axial"], de[:, 0], de[:, 2])
    np.testing.assert_allclose(w2, w, rtol=1e-12, atol=1e-15)
    # hydrostatic probes of an elastic solid: stress and strain are parallel, d2W = 1
    # (Rendulic angle tan(alpha) = 1/sqrt(2): equal principal increments)
    ds = rendulic_probe_directions(1.0, np.degrees([np.arctan(1 / np.sqrt(2))]))["principal"]
    np.testing.assert_allclose(ds[0], ds[0, 0], rtol=1e-14)
    assert second_order_work(ds, _elastic_response(ds, young, nu))[0] == pytest.approx(1.0, rel=1e-12)


def test_tensor_form_equals_principal_form():
    rng = np.random.default_rng(0)
    ds, de = rng.normal(size=(5, 3)), rng.normal(size=(5, 3))
    t1, t2 = np.zeros((5, 3, 3)), np.zeros((5, 3, 3))
    t1[:, range(3), range(3)] = ds
    t2[:, range(3), range(3)] = de
    np.testing.assert_allclose(second_order_work(ds, de), second_order_work(t1, t2), rtol=1e-14)
    np.testing.assert_allclose(second_order_work(ds, de, normalized=False), (ds * de).sum(axis=1), rtol=1e-14)


def test_planted_negative_cone_is_reported_at_the_right_angles():
    # Response planted in the Rendulic plane: the strain vector is the stress direction
    # turned by 120 degrees (d2W = cos 120 = -0.5) for 225 < alpha < 255, by 30 degrees
    # (d2W = cos 30) elsewhere.  Sampled every 10 degrees the unstable probes are 230, 240,
    # 250, and the interpolated zero crossings are 220 + 10 c/(c + 0.5) and
    # 250 + 10 * 0.5/(c + 0.5) with c = cos 30.
    p = rendulic_probe_directions(10e3)
    a = np.radians(p["alpha_deg"])
    turn = np.where((p["alpha_deg"] > 225) & (p["alpha_deg"] < 255), np.radians(120), np.radians(30))
    de_rend = np.column_stack([np.cos(a + turn), np.sin(a + turn)]) * 1e-4   # (sqrt2 de_lat, de_ax)
    w = rendulic_second_order_work(p["lateral"], p["axial"], de_rend[:, 0] / np.sqrt(2), de_rend[:, 1])
    np.testing.assert_allclose(w[p["alpha_deg"] == 240], -0.5, rtol=1e-12)
    cones = unstable_cones(p["alpha_deg"], w)
    c = np.cos(np.radians(30))
    assert len(cones) == 1
    assert (cones[0]["first"], cones[0]["last"]) == (230.0, 250.0)
    assert cones[0]["start"] == pytest.approx(220 + 10 * c / (c + 0.5), rel=1e-12)
    assert cones[0]["end"] == pytest.approx(250 + 10 * 0.5 / (c + 0.5), rel=1e-12)


def test_cone_through_zero_and_analytic_boundaries_of_a_nonsymmetric_operator():
    # deps = A dsigma in Rendulic coordinates with a non-symmetric A; d2W < 0 where the
    # quadratic form a c^2 + (b + c') c s + d s^2 < 0 — boundaries from its roots.
    A = np.array([[1.0, -3.0], [0.2, 0.5]])
    alpha = np.arange(0.0, 360.0, 1.0)
    r = np.radians(alpha)
    ds = np.column_stack([np.cos(r), np.sin(r)])
    de = ds @ A.T
    w = rendulic_second_order_work(ds[:, 0] / np.sqrt(2), ds[:, 1], de[:, 0] / np.sqrt(2), de[:, 1])
    cones = unstable_cones(alpha, w)
    # roots of 1 - 2.8 t + 0.5 t^2 = 0 (t = tan alpha): the form is negative between them
    t = np.sort(np.roots([0.5, -2.8, 1.0]))
    lo, hi = np.degrees(np.arctan(t))
    got = sorted((cc["start"] % 180, cc["end"] % 180) for cc in cones)
    assert len(cones) == 2                                  # alpha and alpha + 180
    # tolerance 0.05 degree: linear interpolation of a smooth function sampled every degree
    for start, end in got:
        assert start == pytest.approx(lo, abs=0.05) and end == pytest.approx(hi, abs=0.05)
    # a cone across 0 degrees is reported once, with end > 360
    w2 = np.ones(36)
    w2[[0, 1, 35]] = -1.0
    cones2 = unstable_cones(np.arange(0.0, 360.0, 10.0), w2)
    assert len(cones2) == 1
    assert (cones2[0]["first"], cones2[0]["last"]) == (350.0, 10.0)
    assert cones2[0]["start"] == pytest.approx(345.0) and cones2[0]["end"] == pytest.approx(375.0)


def test_input_errors():
    with pytest.raises(AnalysisError, match="dsigma"):
        second_order_work(np.zeros((3, 2)), np.zeros((3, 3)))
    with pytest.raises(AnalysisError, match="alpha_deg"):
        unstable_cones(np.array([10.0, 5.0]), np.array([1.0, -1.0]))


def test_stress_probes_on_an_elastic_fcc_lattice_are_stable():
    # Periodic FCC lattice with linear normal springs k.  Under an affine principal strain
    # increment de (compression positive) a contact of branch l, normal n, gains the
    # overlap |l| n.de.n and pushes pairs[:,0] with f = -k |l| (n.de.n) n; the Love–Weber
    # average of these forces gives the stress increment, hence the 3x3 principal
    # stiffness C.  Nearest-neighbour central forces obey the Cauchy relation
    # C11 = 2 C12; C is positive definite, so every Rendulic probe ds with de = C^-1 ds
    # must give d2W > 0.
    from scipy.spatial import cKDTree
    from grainpress.analysis.stress import love_weber_stress

    a, ncell, k = 1.0, 3, 1e5
    basis = np.array([[0, 0, 0], [0, 0.5, 0.5], [0.5, 0, 0.5], [0.5, 0.5, 0]]) * a
    cells = np.stack(np.meshgrid(*[np.arange(ncell)] * 3, indexing="ij"), axis=-1).reshape(-1, 3) * a
    x = (cells[:, None, :] + basis[None]).reshape(-1, 3) + 0.25 * a
    box = ncell * a
    pairs = np.array(sorted(cKDTree(x, boxsize=box).query_pairs(a / np.sqrt(2) * 1.01)))
    assert pairs.shape[0] == 6 * x.shape[0]                  # 12 neighbours each
    l = x[pairs[:, 1]] - x[pairs[:, 0]]
    l -= box * np.round(l / box)
    n = l / np.linalg.norm(l, axis=1)[:, None]
    stiff = np.empty((3, 3))
    for j in range(3):
        de = np.zeros(3)
        de[j] = 1e-6
        f = -k * np.linalg.norm(l, axis=1)[:, None] * (n**2 @ de)[:, None] * n
        stiff[:, j] = np.diag(love_weber_stress(l, f, box**3)) / 1e-6
    assert stiff[0, 0] == pytest.approx(2 * stiff[0, 1], rel=1e-12)
    p = rendulic_probe_directions(10e3)
    de = np.linalg.solve(stiff, p["principal"].T).T
    w = second_order_work(p["principal"], de)
    assert np.all(w > 0)
    assert unstable_cones(p["alpha_deg"], w) == []
