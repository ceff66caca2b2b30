"""Frequency versus initial bulk density (Fig. 3d, eq. 15) and the structural period formula."""

import numpy as np
import pytest

from grainpress.layer.materials import material
from grainpress.layer.model import frequency_ratio_eq15, simulate

from layer_helpers import layer_params

# Fig. 3d is drawn for V0 = 0.767 m/s.  tau_v = 2e-4 s is the relaxation time chosen for the
# Fig. 2 runs (the paper gives none; see validation/loose_layer.md).
V0 = 0.767
TAU_V = 2e-4
CASES = [("ash", 0.1), ("cinders", 0.051)]  # the worked-number layer and the Fig. 2c layer


def test_eq15_values():
    r = frequency_ratio_eq15(np.array([0.30, 0.44, 0.462, 0.484, 0.60]), 0.44, 0.484)
    assert np.allclose(r, [1.0, 1.0, 1.0 + 0.5 / 3.0, 4.0 / 3.0, 4.0 / 3.0], rtol=1e-12)


@pytest.mark.parametrize("name,height", CASES)
def test_plateau_one_below_tau_b(name, height):
    """Below tau_b (elastic mode) the simulated frequency is omega_l: eq. (15) = 1.

    Tolerance 1e-6: maxima of a viscously damped oscillator with Coulomb friction are
    exactly T_l apart; what remains is the event location and integrator error.
    """
    m = material(name)
    for tau0 in np.linspace(m.tau_min + 0.005, m.tau_b - 0.03, 3):
        s = simulate(layer_params(name, 1 - tau0, height, V0, relaxation_time=TAU_V), 1.0)
        assert s.mode == "elastic"
        assert s.measured_frequency_ratio == pytest.approx(float(frequency_ratio_eq15(tau0, m.tau_b, m.tau_cr)), abs=1e-6)


@pytest.mark.parametrize("name,height", CASES)
def test_plateau_four_thirds_above_tau_cr_within_5_percent(name, height):
    """Above tau_cr: the computed signal's frequency is (4/3) omega_l within the paper's 5 %.

    The signal's period is the step between its pressure pulses (the first two compression
    maxima); measured 4.5 % below 4/3 for ash and 2.2 % below for cinders.  (The period
    of the first vibration, with the prolonged first pulse dt_pl in it, is 7 % below:
    see validation/loose_layer.md.)
    """
    m = material(name)
    for tau0 in (m.tau_cr + 0.005, m.tau_cr + 0.03):
        s = simulate(layer_params(name, 1 - tau0, height, V0, relaxation_time=TAU_V), 1.0)
        assert s.mode == "primarily_impact"
        assert s.measured_frequency_ratio == pytest.approx(4.0 / 3.0, rel=0.05)


def test_four_thirds_is_the_limit_of_an_instant_stop():
    """alpha2 -> infinity, no damping, no dry friction: T_c -> (3/4) T_l exactly.

    Tolerance 2e-3: dt_pl = V0/(alpha2 g) ~ 1e-6 s and Delta_T/Delta_l ~ 2e-4 are the
    residual terms; both are below 1e-3 of T_l here.
    """
    p = layer_params("cinders", 0.55, 0.051, V0, relaxation_time=1e-12, alpha1=1e-7, alpha2=1e5)
    s = simulate(p, 1.0)
    assert s.measured_frequency_ratio == pytest.approx(4.0 / 3.0, rel=2e-3)
    assert p.period_l / s.first_compression_period == pytest.approx(4.0 / 3.0, rel=2e-3)


@pytest.mark.parametrize("name,height", CASES)
def test_structural_formula_and_bounds_across_densities(name, height):
    """From below tau_b to above tau_cr the computed ratio rises from 1 and stays below 4/3;
    the structural formula t_b + dt_pl + (3/4) T_l (with the computed t_b, dt_pl) matches
    the computed period of the first vibration within 5 % (it neglects the phase shift of
    the damped return; measured at most 4.4 %)."""
    m = material(name)
    ratios = []
    for tau0 in np.linspace(m.tau_b - 0.02, m.tau_max - 0.005, 8):
        s = simulate(layer_params(name, 1 - tau0, height, V0, relaxation_time=TAU_V), 1.0)
        r = s.measured_frequency_ratio
        ratios.append(r)
        assert 1.0 - 1e-6 <= r <= 4.0 / 3.0
        if s.mode in ("multiple_collisions", "primarily_impact"):
            assert s.first_compression_period == pytest.approx(s.structural_period, rel=0.05)
    assert ratios[0] == pytest.approx(1.0, abs=1e-6) and ratios[-1] > 1.25
