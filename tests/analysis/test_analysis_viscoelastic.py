"""Analysis of viscoelastic granular lattices (grainpress.analysis.viscoelastic) against
analytic limits and synthetic data with known parameters."""

import numpy as np
import pytest
from scipy.integrate import quad

from grainpress.analysis import AnalysisError
from grainpress.analysis import viscoelastic as ve

# the paper's polyurethane: G0 = 85.5 * 5.607 MPa, nu0 = 0.4 (K0 by Hooke's law)
G0 = 85.5 * 5.607e6
K0 = 2 * G0 * (1 + 0.4) / (3 * (1 - 2 * 0.4))


def _nu(G, K):
    return (3 * K - 2 * G) / (2 * (3 * K + G))


@pytest.mark.parametrize("tau_hat", [0.0, 0.5, 1.0, 2.0, 10.0])
def test_poisson_ratio_limits(tau_hat):
    """nu(0) = nu0 (instantaneous moduli); nu(inf) from the relaxed moduli (K0 itself when
    tau_hat = 0, no bulk relaxation).  Exact up to round-off of the residues (1e-9)."""
    for G_hat in (1.5, 85.5):
        nu = ve.poisson_ratio(np.array([0.0, 1e4]), G0, K0, G_hat, G_hat, 0.55, tau_hat)
        assert nu[0] == pytest.approx(0.4, abs=1e-9)
        K_inf = K0 if tau_hat == 0 else K0 / G_hat
        assert nu[1] == pytest.approx(_nu(G0 / G_hat, K_inf), abs=1e-9)


def test_poisson_ratio_equi_relaxing_is_constant_and_trends_of_fig_a1():
    """tau_hat = 1 with K_hat = G_hat: K(t)/G(t) is constant so nu(t) = nu0 exactly.  Fig.
    A.1(c): for tau_hat -> 0 nu rises toward 0.5; for tau_hat > 1 it first falls below nu0
    and returns to nu0 at long times (deeper for larger G_hat)."""
    t = np.linspace(0, 20, 401)
    assert np.allclose(ve.poisson_ratio(t, G0, K0, 85.5, 85.5, 0.55, 1.0), 0.4, atol=1e-9)
    nu0 = ve.poisson_ratio(t, G0, K0, 85.5, 85.5, 0.55, 0.0)
    assert np.all(np.diff(nu0) >= -1e-12) and nu0[-1] > 0.49
    lo = {}
    for G_hat in (3.5, 85.5):
        nu10 = ve.poisson_ratio(t, G0, K0, G_hat, G_hat, 0.55, 10.0)
        lo[G_hat] = nu10.min()
        late = ve.poisson_ratio(np.array([2000.0]), G0, K0, G_hat, G_hat, 0.55, 10.0)
        assert nu10.min() < 0.4 - 0.01 and late[0] == pytest.approx(0.4, abs=1e-3)
    assert lo[85.5] < lo[3.5]


@pytest.mark.parametrize("tau_hat", [0.0, 2.0, 10.0])
def test_poisson_ratio_is_the_inverse_transform_of_eq_A1(tau_hat):
    """The Laplace transform of nu(t), by adaptive quadrature, equals eq. (A.1) at several s
    (quadrature tolerance 1e-8 relative)."""
    for s in (0.2, 1.0, 7.0):
        num = quad(lambda t: ve.poisson_ratio(np.array([t]), G0, K0, 31.5, 31.5, 0.55, tau_hat)[0] * np.exp(-s * t),
                   0, np.inf, limit=400, epsrel=1e-11)[0]
        assert num == pytest.approx(float(ve.poisson_laplace(s, G0, K0, 31.5, 31.5, 0.55, tau_hat)), rel=1e-8)


def test_relaxation_moduli_and_bad_ratio():
    g, k = ve.relaxation_moduli_ratio(np.array([0.0, 1e5]), 85.5, 85.5, 0.55, 2.0)
    assert g == pytest.approx([1.0, 1 / 85.5]) and k == pytest.approx([1.0, 1 / 85.5])
    _, k0 = ve.relaxation_moduli_ratio(np.array([1e5]), 85.5, 85.5, 0.55, 0.0)
    assert k0 == pytest.approx([1.0])
    with pytest.raises(AnalysisError, match="G_hat"):
        ve.poisson_ratio([0.0], G0, K0, 0.5, 1.5, 0.55, 1.0)
    with pytest.raises(AnalysisError, match="tau_hat"):
        ve.relaxation_moduli_ratio([0.0], 2.0, 2.0, 0.55, -1.0)


def test_normalized_force_and_displacement_by_hand():
    # (1 - 0.4^2) / 1e9 * 2e6 = 1.68e-3
    assert ve.normalized_force([2e6], 1e9, 0.4) == pytest.approx([1.68e-3], rel=1e-14)
    assert ve.normalized_force([2e6, 2e6], 1e9, [0.0, 0.4]) == pytest.approx([2e-3, 1.68e-3], rel=1e-14)
    assert ve.normalized_displacement([0.1e-3], 1e-3) == pytest.approx([0.1])
    with pytest.raises(AnalysisError, match="nu"):
        ve.normalized_force([1.0], 1.0, 0.7)


def test_energy_ratio_skips_unloaded_start():
    r = ve.energy_ratio([0.0, 1.0, 6.0, 6.0], [0.0, 1.0, 2.0, 4.0])
    assert np.isnan(r["ratio"][0]) and r["ratio"][1:] == pytest.approx([1.0, 3.0, 1.5])
    assert r["peak"] == 3.0 and r["peak_index"] == 2


def _two_regime_data(S0=0.05, b0=0.8, b1=2.5, th=0.2, n=60):
    x = np.linspace(0.005, 0.5, n)
    S1 = S0 * th ** (b0 - b1)  # continuous at the threshold
    y = np.where(x <= th, S0 * x ** b0, S1 * x ** b1)
    ratio = 3.0 - 10 * (x - x[np.argmin(np.abs(x - th))]) ** 2  # peak (3 > 1) at the sample nearest th
    return x, y, ratio, S1


def test_two_regime_fit_recovers_known_parameters():
    """Exact piecewise power law with the energy-ratio peak at the threshold: the fit
    returns S0, beta0, S1, beta1 to 1e-6 and R^2 = 1; with 2% multiplicative noise the
    exponents are within 5% and R^2 > 0.99 (the paper's fits reach ~0.97)."""
    x, y, ratio, S1 = _two_regime_data()
    th = x[np.argmax(ratio)]
    f = ve.two_regime_fit(x, y, ratio)
    assert f["threshold"] == th
    assert f["S0"] == pytest.approx(0.05, rel=1e-6) and f["beta0"] == pytest.approx(0.8, rel=1e-6)
    assert f["S1"] == pytest.approx(S1, rel=1e-6) and f["beta1"] == pytest.approx(2.5, rel=1e-6)
    assert f["r2"] == pytest.approx(1.0, abs=1e-10)
    rng = np.random.default_rng(3)
    fn = ve.two_regime_fit(x, y * (1 + 0.02 * rng.standard_normal(x.size)), ratio)
    assert fn["beta0"] == pytest.approx(0.8, rel=0.05) and fn["beta1"] == pytest.approx(2.5, rel=0.05)
    assert fn["r2"] > 0.99


def test_two_regime_fit_without_a_peak_is_one_power_law():
    """A monotonic ratio (the 1/s case of the paper: no threshold) or a peak below 1 gives
    one elasticity-governed law S1 Delta^beta1 over the whole curve."""
    x = np.linspace(0.01, 0.4, 40)
    y = 0.3 * x ** 1.8
    for ratio in (0.1 + x, 0.5 - (x - 0.2) ** 2, None):
        f = ve.two_regime_fit(x, y, ratio)
        assert np.isnan(f["threshold"]) and np.isnan(f["beta0"]) and f["n1"] == 40
        assert f["S1"] == pytest.approx(0.3, rel=1e-8) and f["beta1"] == pytest.approx(1.8, rel=1e-8)


def test_porosity_model_fit_and_critical_strain():
    """Eq. (10) with known alpha, n is refitted exactly; eq. (11)'s root is where eq. (10)
    vanishes; incompressible particles (alpha = 0) close the pores at e_c = phi0 (area
    conservation); t_cr = e_cr d0 / v0."""
    phi0 = 0.2146
    e = np.linspace(0.0, 0.3, 50)
    phi = ve.porosity_model(e, phi0, 0.35, 1.6)
    f = ve.porosity_fit(e, phi)
    assert f["alpha"] == pytest.approx(0.35, rel=1e-7) and f["n"] == pytest.approx(1.6, rel=1e-7)
    assert f["r2"] == pytest.approx(1.0, abs=1e-12) and f["phi0"] == phi0
    ecr = ve.critical_strain(phi0, 0.35, 1.6)
    assert ve.porosity_model(ecr, phi0, 0.35, 1.6) == pytest.approx(0.0, abs=1e-12)
    assert ve.critical_strain(phi0, 0.0, 1.6) == pytest.approx(phi0, rel=1e-12)
    assert ve.critical_strain(0.0931, 0.0, 1.0) == pytest.approx(0.0931, rel=1e-12)
    assert ve.critical_time(ecr, 1e-3, 0.03e-3) == pytest.approx(ecr / 0.03)
    # e_p recovered from the porosity (eq. 9 inverted) is alpha e_c^n
    assert ve.particle_areal_strain(phi, phi0, e) == pytest.approx(0.35 * e ** 1.6, abs=1e-14)
    # particles that shrink as fast as the cell: the pores never close
    with pytest.raises(AnalysisError, match="never reaches zero"):
        ve.critical_strain(phi0, 1.0, 1.0)
    assert ve.porosity(np.pi / 4, 1.0) == pytest.approx(1 - np.pi / 4)


def test_porosity_recovery_split():
    """Loading to phi = 0.01, unloading: force positive for 3 samples (elastic rebound
    0.01 -> 0.05), then zero while the porosity recovers to 0.15 (viscoelastic)."""
    e = np.array([0.0, 0.2, 0.4, 0.38, 0.36, 0.34, 0.2, 0.0])
    phi = np.array([0.21, 0.1, 0.01, 0.03, 0.04, 0.05, 0.1, 0.15])
    force = np.array([0.0, 1.0, 5.0, 2.0, 0.5, 0.0, 0.0, 0.0])
    r = ve.porosity_recovery(e, phi, force, start=2)
    assert r["transition_index"] == 5 and r["transition_strain"] == 0.34
    assert r["elastic"] == pytest.approx(0.04) and r["viscoelastic"] == pytest.approx(0.10)
    assert r["elastic_fraction"] == pytest.approx(0.04 / 0.14)
    with pytest.raises(AnalysisError, match="compressive"):
        ve.porosity_recovery(e, phi, force, start=0)


def test_triaxiality_and_pressure_by_hand():
    """Uniaxial stress: T = 1/3; pure shear: T = 0; equibiaxial compression in plane strain
    with sigma_zz = 0: p = -2/3, sigma_eq = 1, T = -2/3; hydrostatic: undefined (NaN)."""
    st = np.array([[3.0, 0, 0, 0], [0, 0, 2.0, 0], [-1.0, -1.0, 0, 0], [1.0, 1.0, 0, 1.0]])
    T = ve.triaxiality(st)
    assert T[:3] == pytest.approx([1 / 3, 0.0, -2 / 3], abs=1e-15) and np.isnan(T[3])
    pts = np.array([[0.0, 0], [1, 0], [0, 1], [1, 1]])
    tri = np.array([[0, 1, 2], [1, 3, 2]])
    a = ve.element_areas(pts, tri)
    assert a == pytest.approx([0.5, 0.5])
    assert ve.volume_averaged_pressure(st[[0, 2]], [1.0, 3.0]) == pytest.approx((1.0 - 3 * 2 / 3) / 4)
    # long after loading G(t) = G0 / G_hat
    assert ve.pressure_over_shear_modulus([-2.0], [1e5], 100.0, 4.0, 0.55) == pytest.approx([-0.08])
    with pytest.raises(AnalysisError, match="stress"):
        ve.triaxiality(np.zeros((3, 3)))
