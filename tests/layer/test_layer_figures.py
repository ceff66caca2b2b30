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
