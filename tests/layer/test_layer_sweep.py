"""The numba sweep integrator against the solve_ivp engine."""

import numpy as np

from grainpress.layer.materials import material
from grainpress.layer.model import MODES, simulate
from grainpress.layer.sweep import simulate_modes

from layer_helpers import layer_params


def test_sweep_kernel_matches_solve_ivp():
    """Same modes, first maximum and periods on random drop tests (ash, ramp alpha12, and
    corundum with a constant alpha12).

    Tolerance 1e-6 relative: RK4 at 1000 steps per period has a global error ~(2 pi/1000)^4
    ~ 2e-9 per period and the events are bisected to 1e-12 of a step; solve_ivp runs at
    rtol 1e-10.  (Measured agreement ~1e-8.)
    """
    rng = np.random.default_rng(7)
    for name, height, alpha12 in (("ash", 0.1, None), ("corundum_0_40", 0.097, 25.0)):
        m = material(name)
        n = 12
        eps = 1.0 - rng.uniform(m.tau_min, m.tau_max, n)
        v0 = rng.uniform(0.2, 3.0, n)
        fast = simulate_modes(m, height, eps, v0, relaxation_time=3e-4, alpha12=alpha12)
        for i in range(n):
            s = simulate(layer_params(name, eps[i], height, v0[i], relaxation_time=3e-4, alpha12=alpha12), 1.0,
                         stop_after_compressions=2)
            assert MODES[fast["mode"][i]] == s.mode
            assert min(fast["n_collisions"][i], 2) == min(s.n_collisions, 2)
            assert np.isclose(fast["max_deformation"][i], s.max_deformation, rtol=1e-6, atol=0)
            for key, ref in (("measured_period", s.measured_period), ("first_compression_period", s.first_compression_period)):
                if np.isnan(ref):
                    assert np.isnan(fast[key][i])
                else:
                    assert np.isclose(fast[key][i], ref, rtol=1e-6, atol=0)


def test_sweep_marks_overdamped_runs():
    m = material("corundum_125_160")  # Stokes tau_v = 0.24 s: omega0 tau_v >> 2
    out = simulate_modes(m, 0.1, [0.56, 0.55], 1.0)
    assert list(out["mode"]) == [-1, -1]
