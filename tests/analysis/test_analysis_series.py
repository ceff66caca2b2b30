import numpy as np
import pytest

from grainpress.analysis import AnalysisError
from grainpress.analysis.series import peak, stress_drops, zero_slope_points


def test_peak_of_a_hardening_softening_curve():
    e = np.linspace(0, 0.15, 301)
    s = 100e3 + 103e3 * np.sin(np.pi * e / 0.164)      # max at e = 0.082
    p = peak(e, s)
    assert p["x"] == pytest.approx(0.082, abs=0.0005)  # grid spacing 0.0005
    assert p["y"] == pytest.approx(203e3, rel=1e-4)


def test_zero_slope_of_volumetric_strain_is_located_by_interpolation():
    # contractant then dilatant: eps_v = a e (e0 - e) ... minimum of -eps_v at e0/2.
    # Linear interpolation of the mid-point slopes of a parabola is exact.
    e = np.linspace(0, 0.15, 61)
    ev = 0.5 * e * (e - 0.0833 * 2)                     # minimum at 0.0833
    z = zero_slope_points(e, ev)
    np.testing.assert_allclose(z["x"], [0.0833], atol=1e-12)
    assert list(z["kind"]) == [-1]
    # with noise, smoothing over 9 samples keeps a single zero near the true one
    rng = np.random.default_rng(0)
    e2 = np.linspace(0, 0.15, 601)
    ev2 = 0.5 * e2 * (e2 - 0.1666) + 2e-7 * rng.standard_normal(601)
    z2 = zero_slope_points(e2, ev2, window=25)
    assert z2["x"].size == 1 and z2["x"][0] == pytest.approx(0.0833, abs=0.002)


def test_planted_stress_drops_are_found_and_noise_is_ignored():
    rng = np.random.default_rng(1)
    e = np.linspace(0, 0.1, 2001)
    s = 1e8 * e
    # two planted drops: -1 MPa at e = 0.03, -0.4 MPa at e = 0.07 (sudden), then reloading
    s = s - 1e6 * (e >= 0.03) - 4e5 * (e >= 0.07)
    s = s + 2e3 * rng.standard_normal(e.size)          # noise far below min_drop
    drops = stress_drops(e, s, min_drop=1e5)
    assert len(drops) == 2
    assert drops[0]["x_start"] == pytest.approx(0.03, abs=1e-4)
    # sizes within the noise (4 sigma of the difference of two samples ~ 1.2e4 Pa) plus
    # one sample of reloading (5 kPa)
    assert drops[0]["drop"] == pytest.approx(1e6, abs=2e4)
    assert drops[1]["drop"] == pytest.approx(4e5, abs=2e4)
    with pytest.raises(AnalysisError, match="min_drop"):
        stress_drops(e, s, 0.0)
