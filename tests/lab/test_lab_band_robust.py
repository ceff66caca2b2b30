"""Band detection on micro-strain-like fields with extreme outliers (coke study, Figs. 15-17)."""

import numpy as np
import pytest

from grainpress.analysis.band import detect_band


def test_band_is_found_despite_a_few_extreme_particles():
    # a 47-degree band of value 1 (+ 30% noise) and, away from it, 5 particles with a value
    # of 300 (the micro-strain of a flat tetrahedron can be 100x the median): the raw
    # standardisation picks a slab around the outliers, the winsorised one the band.
    # Tolerance 2 degrees: the planted-band tests of tests/analysis measure < 1.8.
    rng = np.random.default_rng(3)
    x = rng.random((3000, 3))
    t = np.radians(47.0)
    n = np.array([np.sin(t), 0.0, np.cos(t)])
    d = (x - 0.5) @ n
    v = (np.abs(d) < 0.06).astype(float) + 0.3 * rng.standard_normal(3000)
    far = np.flatnonzero(np.abs(d) > 0.3)[:5]
    v[far] = 300.0
    b = detect_band(x, v, width=0.08)
    assert b.angle_deg == pytest.approx(47.0, abs=2.0)
    assert b.n_particles > 100
    raw = detect_band(x, v, width=0.08, robust=False)
    assert abs(raw.normal @ n) < np.cos(np.radians(2.0)) or raw.n_particles < 100
