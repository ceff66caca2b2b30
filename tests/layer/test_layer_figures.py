"""The figure functions write PNG files (content is checked by eye in validation/loose_layer.md)."""

import numpy as np

from grainpress.layer.figures import plot_fig2, plot_frequency_ratio, plot_mode_diagram
from grainpress.layer.materials import material
from grainpress.layer.sweep import simulate_modes
from grainpress.scenario import load_scenario

from layer_helpers import SCENARIOS


def test_figures_are_written(tmp_path):
    e = load_scenario(SCENARIOS / "fig2b_multiple_collisions.toml").build()
    p1 = plot_fig2([("b", e.params, e.series, e.solution.mode)], tmp_path / "fig2.png")
    m = material("ash")
    tau = np.linspace(m.tau_min, m.tau_max, 5)
    p2 = plot_frequency_ratio(tau, np.ones(5), m.tau_b, m.tau_cr, tmp_path / "f3d.png", ratio_first=np.ones(5))
    h = np.geomspace(0.002, 0.32, 4)
    modes = simulate_modes(m, 0.1, 1 - tau[None, :], np.sqrt(2 * 9.81 * h)[:, None], relaxation_time=2e-4)["mode"]
    assert modes.shape == (4, 5) and set(np.unique(modes)) <= {0, 1, 2, 3}
    p3 = plot_mode_diagram(h, tau, modes, m.tau_b, m.tau_cr, tmp_path / "modes.png")
    for p in (p1, p2, p3):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 5000


def test_new_figures_are_written(tmp_path):
    """Figs. 3b/c, 3d panels, 4, the transition and the tau_v figure from small synthetic inputs."""
    from grainpress.layer.figures import (plot_fig3d_panels, plot_gas_loops, plot_pressure_components,
                                          plot_relaxation_time, plot_transition)

    tau = np.linspace(0.36, 0.5, 6)
    one = np.ones(6)
    case = dict(name="x", tau0=tau, signal=one, first=one, tau_b=0.4, tau_cr=0.45, tau_vp=0.39)
    paths = [plot_fig3d_panels([case, dict(case, tau_vp=float("nan"))], tmp_path / "a.png", title="t")]
    z = np.linspace(0, 1, 6)
    paths.append(plot_transition([dict(name="x", zeta=z, signal=1 + z / 3, closed_form=1 + z / 4)], tmp_path / "b.png"))
    paths.append(plot_pressure_components(
        [dict(name="x", tau0=tau, P=1e4 * one, P_g=1e3 * one, P_p=9e3 * one, zeta=z, Pp_dimensionless=50 * z,
              tau_b=0.4, tau_cr=0.45, alpha1=0.1, alpha2=100)], tmp_path / "c.png", title="t"))
    x = np.linspace(0, 1e-3, 5)
    paths.append(plot_gas_loops([("a", [dict(label="x", X=x, P_g=4e6 * x, stiffness=4e6)])], tmp_path / "d.png"))
    tv = np.geomspace(1e-4, 1e-2, 4)
    marks = {"tuned": 2e-4, "Carman-Kozeny": 8e-4, "Stokes": 5e-3}
    paths.append(plot_relaxation_time([dict(label="a", tau_v=tv, mode_code=[2, 2, 1, 0], marks=marks)],
                                      [dict(name="x", tau_v=tv, plateau=np.array([1.3, 1.28, 1.2, np.nan]), marks=marks)],
                                      tmp_path / "e.png"))
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 5000
