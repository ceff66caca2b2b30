"""Down-scaled neo-Hookean compaction study (Vu, Nezamabadi & Mora 2020): 30 disks, two
frictions, run through the runner into run directories, analysed and drawn by
grainpress.report.compaction2d, and checked against the paper's qualitative findings.

The scenario is scenarios/neohookean/compaction_small.toml with the wall speed doubled
(0.1 m/s), records every 100 and snapshots every 500 steps, to fit the default suite (~20 s on one core);
validation/neohookean_compaction.md has the same system at 0.05 m/s with all four
frictions (the numbers there agree with those here within the noise of one seed).
"""

import tomllib
from pathlib import Path

import numpy as np
import pytest

from grainpress.report.compaction2d import compaction_summary, load_compaction_run, write_figures
from grainpress.runner import run
from grainpress.scenario import scenario_from_dict

ROOT = Path(__file__).resolve().parents[2]


def _scenario(friction):
    data = tomllib.loads((ROOT / "scenarios" / "neohookean" / "compaction_small.toml").read_text())
    data["contact"]["friction"] = friction
    data["loading"]["wall_velocity"] = 0.1
    data["run"]["output"].update(snapshot_every=500, record_every=100, report=False)
    data["run"]["name"] = f"np-small-mu{friction}"
    return scenario_from_dict(data)


@pytest.fixture(scope="module")
def np_small_runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("np_small")
    out = {}
    for mu in (0.0, 0.4):
        d = root / f"mu{mu}"
        run(_scenario(mu), d, progress=False)
        out[mu] = load_compaction_run(d)
    return out


def test_stress_rises_as_a_power_law_above_phi_j(np_small_runs):
    """alpha in [0.9, 2.0]: the paper's 1.32 (mu_f = 0) .. 1.45 (mu_f > 0.6) with its
    +-0.4 error bars, widened upwards for a 30-disk box (the down-scaled runs give
    1.3-1.7); the law holds (rms <= 0.08 decades) over at least 0.08 in Phi and one
    decade of stress."""
    for mu, d in np_small_runs.items():
        j = d["jamming"]
        assert j is not None, d["jamming_error"]
        assert 0.9 <= j["alpha"] <= 2.0, (mu, j["alpha"])
        assert j["phi_hi"] - j["phi_lo"] >= 0.08 and j["rms"] <= 0.08
        assert j["fit"](j["phi_hi"]) / j["fit"](j["phi_lo"]) >= 10.0
        # below Phi_J the wall stress is near zero (smoothed below the threshold)
        ser = d["series"]
        below = (ser["phi"] < j["phi_j"] - 0.01) & (ser["stage"] < 0.5)
        assert np.median(ser["s_bottom"][below]) < 2e-3


def test_friction_lowers_phi_j_and_makes_the_stress_anisotropic(np_small_runs):
    """Same initial packing (seed) for both frictions, so the comparison is paired.
    Phi_J lower with friction (paper Fig. 3 inset; measured 0.759 -> 0.738 here: a
    margin of 0.005 leaves room for the noise of the onset).  <sigma_yy> ~ <sigma_xx>
    without friction (Fig. 4: liquid-like): over the loading snapshots past Phi = 0.85
    the mean ratio within 10% of 1 and every one within 18% (measured mean 1.07, up to
    1.14 at Phi > 0.93 where the 30-disk box flattens the particles, D_x/D_y 1.04, the
    paper's 400 disks less so); with friction the ratio is larger by at least 0.05
    (measured 1.15-1.35); D_x/D_y larger with friction (Fig. 5)."""
    j0, j4 = np_small_runs[0.0]["jamming"], np_small_runs[0.4]["jamming"]
    assert j4["phi_j"] < j0["phi_j"] - 0.005

    def ratio(d, key="syy"):
        st = d["states"]
        m = (st["stage"] < 0.5) & (st["phi"] >= 0.85)
        assert m.sum() >= 5
        return st[key][m] / (st["sxx"][m] if key == "syy" else 1.0)

    r0, r4 = ratio(np_small_runs[0.0]), ratio(np_small_runs[0.4])
    assert abs(np.mean(r0) - 1.0) < 0.10 and np.all(np.abs(r0 - 1.0) < 0.18), r0
    assert np.mean(r4) > np.mean(r0) + 0.05
    assert np.mean(ratio(np_small_runs[0.4], "dx_dy")) > np.mean(ratio(np_small_runs[0.0], "dx_dy"))


def test_wall_stress_equals_the_box_average_of_the_element_stresses(np_small_runs):
    """With frictionless walls, static equilibrium makes the bottom-wall stress equal to
    the box average sum(A_e sigma_yy,e) / A_box (voids included), which is what the
    paper means by <sigma_yy>_{Y=0} = <sigma_yy> (section IV.A).  Within 10% over the
    loading snapshots past Phi = 0.85 (the explicit run carries some inertia; measured
    within 1-7%); independent quantities: wall contact forces vs element stresses."""
    for mu, d in np_small_runs.items():
        st = d["states"]
        m = (st["stage"] < 0.5) & (st["phi"] >= 0.85)
        r = st["wall_bottom"][m] / st["syy_box"][m]
        assert np.all(np.abs(r - 1.0) < 0.10), (mu, r)


def test_heterogeneity_falls_and_coordination_grows(np_small_runs):
    """C_v (eq. 3) decreases with Phi past Phi_J (Fig. 8: a factor >= 2 from Phi_J +
    0.03 to the end, measured ~4); Z grows with Phi (Fig. 9) and the square-root law fits
    the first 0.1 of Phi - Phi_J with rms below 0.3 contacts."""
    for mu, d in np_small_runs.items():
        st, j = d["states"], d["jamming"]
        m = (st["stage"] < 0.5) & (st["phi"] >= j["phi_j"] + 0.03)
        assert st["cv"][m][0] > 2.0 * st["cv"][m][-1]
        assert st["Z"][m][-1] > st["Z"][m][0]
        assert d["zfit"] is not None and d["zfit"]["rms"] < 0.3


def test_report_writes_the_figures(np_small_runs, tmp_path):
    data = list(np_small_runs.values())
    paths = write_figures([d["path"] for d in data], tmp_path, data=data)
    names = {p.name for p in paths}
    for fig in ("fig2", "fig3", "fig4", "fig5", "fig6", "fig7", "fig8", "fig9", "fig11", "fig12"):
        assert any(n.startswith(f"np_{fig}_") for n in names), fig
    assert all(p.stat().st_size > 5000 for p in paths)
    row = compaction_summary(data[1])
    assert row["friction"] == 0.4 and np.isfinite(row["alpha"]) and row["n_particles"] == 30


@pytest.mark.slow
def test_friction_series_and_loading_unloading(tmp_path):
    """All four frictions on one initial packing (paired), the validation page's speed
    (0.05 m/s), and cycles to Phi = 0.90 for mu_f = 0 and 0.8 (~3 min on one core).
    Phi_J falls with mu_f and saturates at large friction (paper Fig. 3 inset): by more
    than 0.01 from mu_f = 0 to 0.8 (measured 0.014-0.029 on four seeds), never rising by
    more than 0.002 from one friction to the next (the onset noise; between 0.4 and 0.8
    the measured change is -0.006..+0.001); the
    loading-unloading difference is larger without friction (Fig. 11a; measured mean
    0.51 at mu_f = 0 vs 0.05 at 0.8 from 0.90)."""
    phi_j = []
    for mu in (0.0, 0.2, 0.4, 0.8):
        sc = _scenario(mu)
        sc.loading.wall_velocity = 0.05
        d = tmp_path / f"load{mu}"
        run(sc, d, progress=False)
        phi_j.append(load_compaction_run(d)["jamming"]["phi_j"])
    assert phi_j[0] - phi_j[-1] > 0.01 and all(b < a + 0.002 for a, b in zip(phi_j, phi_j[1:])), phi_j
    lu = {}
    for mu in (0.0, 0.8):
        sc = _scenario(mu)
        sc.loading.wall_velocity = 0.05
        sc.loading.target_packing_fraction = 0.90
        sc.loading.unload = True
        d = tmp_path / f"cycle{mu}"
        run(sc, d, progress=False)
        lu[mu] = load_compaction_run(d)["lu"]["mean"]
    assert lu[0.0] > lu[0.8] + 0.05, lu
