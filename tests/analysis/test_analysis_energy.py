import numpy as np
import pytest

from grainpress.analysis import AnalysisError
from grainpress.analysis.energy import detect_bursts, kinetic_energy, kinetic_energy_bursts


def test_kinetic_energy_of_spheres_by_hand():
    # m = 2, |v|^2 = 9 -> 9 J; I = 2/5 m r^2 = 0.2, |w|^2 = 9 -> 0.9 J
    k = kinetic_energy([2.0], [[1.0, 2.0, 2.0]], [[0.0, 0.0, 3.0]], radius=[0.5])
    assert k["translational"] == pytest.approx(9.0, rel=1e-15)
    assert k["rotational"] == pytest.approx(0.9, rel=1e-15)
    assert k["total"] == pytest.approx(9.9, rel=1e-15)
    # the tensor form of eq. (22) agrees with the scalar one for I = 0.2 * identity
    kt = kinetic_energy([2.0], [[1.0, 2.0, 2.0]], [[0.0, 0.0, 3.0]], inertia=[0.2 * np.eye(3)])
    assert kt["rotational"] == pytest.approx(0.9, rel=1e-15)
    with pytest.raises(AnalysisError, match="radius, inertia"):
        kinetic_energy([2.0], [[1.0, 2.0, 2.0]], [[0.0, 0.0, 3.0]])


def _noisy_series(seed=3, n=2000):
    rng = np.random.default_rng(seed)
    # quasi-static baseline ~1e-8 J with multiplicative noise, slow drift
    return 1e-8 * np.exp(0.2 * rng.standard_normal(n)) * (1 + np.linspace(0, 1, n))


def test_bursts_planted_in_noise_are_found_exactly():
    x = _noisy_series()
    planted = [300, 1100, 1999]      # one at the very end of the series
    x[planted] *= 50.0
    x[1101] *= 20.0                  # shoulder of the second burst: merged by min_separation
    out = detect_bursts(x, window=101, k=6.0, min_separation=10, log=True)
    np.testing.assert_array_equal(out["index"], planted)
    series = {"time": np.arange(x.size) * 1e-3, "kinetic_energy": x}
    out2 = kinetic_energy_bursts(series, window=101, log=True)
    np.testing.assert_allclose(out2["time"], np.array(planted) * 1e-3)


def test_no_burst_in_pure_noise():
    # 6 MADs above the median: for log-normal noise the chance of a false alarm per
    # sample is ~1e-9, so none in 2000 samples (fixed seed)
    out = detect_bursts(_noisy_series(seed=11), window=101, k=6.0, log=True)
    assert out["index"].size == 0


def test_burst_input_errors():
    with pytest.raises(AnalysisError, match="log=True"):
        detect_bursts(np.array([1.0, 0.0, 2.0, 3.0]), log=True)
    with pytest.raises(AnalysisError, match="series"):
        kinetic_energy_bursts({"time": np.arange(3.0)})
