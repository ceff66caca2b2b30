import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from grainpress.analysis import AnalysisError
from grainpress.analysis.band import detect_band, profile_bands


def _planted(angle_deg, azimuth_deg, thickness=0.12, noise=0.3, n=4000, seed=1, shift=0.05):
    rng = np.random.default_rng(seed)
    x = rng.random((n, 3))
    t, p = np.radians(angle_deg), np.radians(azimuth_deg)
    nrm = np.array([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)])
    d = (x - 0.5) @ nrm - shift
    v = (np.abs(d) < 0.5 * thickness).astype(float) + noise * rng.standard_normal(n)
    return x, v, nrm, 0.5 * nrm.sum() + shift


# Tolerance for the angle: 1.5 degrees.  The orientation comes from a PCA fit of ~500
# band particles; with 30 % noise the fit errs by < 1 degree over seeds 1-3 and widths
# 0.08-0.12 (measured), the scan alone (2-degree grid, plateau) would err by up to 2.4.
@pytest.mark.parametrize("angle,azimuth", [(47.0, 30.0), (0.0, 0.0), (47.0, 200.0), (75.0, 120.0)])
def test_planted_band_is_found_at_its_angle(angle, azimuth):
    x, v, nrm, offset = _planted(angle, azimuth)
    b = detect_band(x, v, width=0.08)
    assert b.angle_deg == pytest.approx(angle, abs=1.5)
    assert abs(b.normal @ nrm) > np.cos(np.radians(1.5))
    if angle > 5:
        assert (b.azimuth_deg - azimuth + 180) % 360 - 180 == pytest.approx(0.0, abs=4.0)
    # position within one scan step (width / 4 = 0.02), thickness within two
    assert b.offset * np.sign(b.normal @ nrm) == pytest.approx(offset, abs=0.03)
    assert b.thickness == pytest.approx(0.12, abs=0.04)


def test_band_about_another_axis():
    # loading along x: a band normal to x is at 0 degrees
    rng = np.random.default_rng(5)
    x = rng.random((3000, 3))
    v = (np.abs(x[:, 0] - 0.3) < 0.07).astype(float) + 0.2 * rng.standard_normal(3000)
    b = detect_band(x, v, axis=(1.0, 0.0, 0.0), width=0.08)
    assert b.angle_deg == pytest.approx(0.0, abs=2.0)
    assert b.centre[0] == pytest.approx(0.3, abs=0.03)


def test_nan_values_are_left_out():
    x, v, nrm, _ = _planted(47.0, 30.0)
    v = v.copy()
    v[::7] = np.nan
    b = detect_band(x, v, width=0.08)
    assert abs(b.normal @ nrm) > np.cos(np.radians(1.5))
    with pytest.raises(AnalysisError, match=r"value: expected shape \(4000,\)"):
        detect_band(x, v[:10])


def test_uniform_field_has_no_band():
    with pytest.raises(AnalysisError, match="uniform"):
        detect_band(np.random.default_rng(0).random((100, 3)), np.ones(100))


def test_profile_bands_planted_step():
    edges = np.linspace(0.0, 0.1, 21)                # 5 mm bins
    v = np.full(20, 0.02)
    v[8:11] = 0.15                                   # band from 40 to 55 mm
    v[16] = 0.12                                     # a second, one-bin band
    bands = profile_bands(edges, v, macro_void_diameter=2.5e-3)
    assert len(bands) == 2
    b = bands[0]
    assert (b.bottom, b.top) == pytest.approx((0.040, 0.055))
    assert b.thickness_in_macro_voids == pytest.approx(6.0)
    assert bands[1].thickness == pytest.approx(0.005)
    assert profile_bands(edges, v, min_bins=2, macro_void_diameter=2.5e-3) == [bands[0]]
    assert profile_bands(edges, np.zeros(20)) == []


@settings(max_examples=6, deadline=None, derandomize=True)
@given(st.floats(0.0, 85.0), st.floats(0.0, 360.0), st.integers(0, 10_000))
def test_any_planted_orientation_is_found(angle, azimuth, seed):
    # Tolerance 2.5 degrees: over 40 random orientations and seeds the worst error
    # measured was 1.8 degrees (oblique bands cut by the box corners bias the fit).
    x, v, nrm, _ = _planted(angle, azimuth, seed=seed)
    b = detect_band(x, v, width=0.08)
    assert abs(b.normal @ nrm) > np.cos(np.radians(2.5))
