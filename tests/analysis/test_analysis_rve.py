import numpy as np
import pytest

from grainpress.analysis import AnalysisError
from grainpress.analysis.rve import common_strain_grid, rve_error_parameter, rve_size_ratio


def test_error_parameter_on_planted_repeats():
    # 5 repeats = mean curve + s_k z_r with z of zero mean and unit sample std, so the
    # sample std at point k is s_k exactly; the maximum scatter is planted at k = 30.
    strain = np.linspace(0, 0.15, 100)
    mean = 100e3 + 1e6 * strain
    s = 1e3 + 500 * np.sin(strain * 20) ** 2
    s[30] = 9e3
    z = np.array([-1.5, -0.5, 0.0, 0.5, 1.5])
    z = (z - z.mean()) / z.std(ddof=1)
    curves = mean[None, :] + z[:, None] * s[None, :]
    out = rve_error_parameter(curves)
    assert out["index"] == 30
    assert out["error_percent"] == pytest.approx(9e3 / mean[30] * 100, rel=1e-12)
    # population std (ddof=0) scales by sqrt(4/5)
    out0 = rve_error_parameter(curves, ddof=0)
    assert out0["error_percent"] == pytest.approx(out["error_percent"] * np.sqrt(4 / 5), rel=1e-12)


def test_common_grid_resamples_curves_exactly_for_linear_curves():
    e1, e2 = np.linspace(0, 0.1, 11), np.linspace(0.005, 0.12, 37)
    grid, st = common_strain_grid([e1, e2], [2 * e1 + 1, 3 * e2 + 1], n_points=21)
    assert grid[0] == pytest.approx(0.005) and grid[-1] == pytest.approx(0.1)
    np.testing.assert_allclose(st[0], 2 * grid + 1, rtol=1e-14)
    np.testing.assert_allclose(st[1], 3 * grid + 1, rtol=1e-14)
    with pytest.raises(AnalysisError, match="in common"):
        common_strain_grid([e1, e1 + 1.0], [e1, e1])


def test_d0_over_dp_reading_agrees_with_the_paper_values():
    # D0 = V0^(1/3): the paper's D0/dp for 2000, 3000, 4000 spheres (12.27, 14.023, 15.41)
    # must then imply one and the same porosity, n = 1 - N pi/6 / (D0/dp)^3.  They agree
    # to 0.006 (the paper's specimens differ slightly); a D0 growing otherwise with N
    # (e.g. N^(1/2)) would give porosities 0.2 apart.
    dp = 3.74e-3
    ns = np.array([2000, 3000, 4000])
    ratios = np.array([12.27, 14.023, 15.41])
    implied = 1 - ns * np.pi / 6 / ratios**3
    assert np.ptp(implied) < 0.006
    v0 = ns * np.pi / 6 * dp**3 / (1 - implied.mean())
    got = np.array([rve_size_ratio(v, dp) for v in v0])
    np.testing.assert_allclose(got, ratios, rtol=0.005)
