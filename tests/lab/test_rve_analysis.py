"""Reading an RVE campaign (one run directory per run) and eq. (18) per size.

The run directories here are written with grainpress' own writers (no simulation), with
planted curves whose statistics are known exactly.
"""

import json

import numpy as np
import pytest

from grainpress.analysis import AnalysisError
from grainpress.analysis.rve import read_rve_runs, rve_size_ratio, rve_size_table
from grainpress.io.series import write_series_file
from grainpress.io.snapshots import write_snapshot

R = 1.87e-3
# unit sample std (ddof=1) and zero mean over three repeats
Z = np.array([-1.0, 0.0, 1.0])


def mean_curve(e):
    return 1.0e5 + 1.0e6 * e


def std_curve(e):
    return 2.0e3 + 1.0e5 * e


def write_run(root, name, n, seed, z, porosity, strains, status="complete"):
    d = root / name
    d.mkdir()
    (d / "metadata.json").write_text(json.dumps({"status": status, "seed": seed, "wall_time_s": 10.0 + n,
                                                 "steps": 1000}))
    (d / "scenario.json").write_text(json.dumps({"run": {"seed": seed}, "stages": [
        {"type": "consolidate", "pressure": 1e5}, {"type": "triaxial", "axial_strain": 0.15}]}))
    if status == "complete":
        (d / "summary.json").write_text(json.dumps({"initial_porosity": porosity, "peak_axial_stress_pa": 2e5 + z * 1e4,
                                                    "axial_strain_at_peak": 0.1}))
    # 3 consolidation rows with absurd values (must be left out), then the triaxial rows
    e = np.concatenate([[0.3, 0.2, 0.1], strains])
    stage = np.concatenate([np.zeros(3), np.ones(strains.size)])
    sz = np.concatenate([[-9e9] * 3, mean_curve(strains) + z * std_curve(strains)])
    write_series_file(d / "series.h5", {"step": np.arange(e.size) * 100, "stage": stage, "eps_z": e,
                                        "sigma_z": sz, "q": sz - 1e5})
    write_snapshot(d / "snapshots", {"step": 0, "time": 0.0, "particles": {"radius": np.full(n, R)}})


@pytest.fixture
def campaign(tmp_path):
    # two sizes x three repeats; each repeat samples the (linear) curves at other strains,
    # all covering [0.01, 0.14]; plus one run still going
    for n, porosity in ((27, 0.43), (64, 0.42)):
        for r, z in enumerate(Z):
            strains = np.linspace(0.01 - 0.002 * r, 0.14 + 0.003 * r, 40 + 7 * r)
            write_run(tmp_path, f"run{n}_{r}", n, 100 + r, z, porosity, strains)
    write_run(tmp_path, "busy", 64, 999, 5.0, 0.42, np.linspace(0, 0.05, 5), status="running")
    (tmp_path / "campaign.json").write_text("{}")  # not a run directory
    return tmp_path


def test_campaign_table_recovers_planted_statistics(campaign):
    got = read_rve_runs(campaign)
    assert got["incomplete"] == [("busy", "running")]
    assert [r["n_particles"] for r in got["runs"]] == [27] * 3 + [64] * 3
    assert got["runs"][0]["stress"].min() > 0  # the consolidation rows were dropped
    table = rve_size_table(got["runs"], n_points=131)
    assert [row["n_particles"] for row in table] == [27, 64]
    for row, porosity in zip(table, (0.43, 0.42)):
        n = row["n_particles"]
        assert row["repeats"] == 3
        # D0 / dp = (N pi dp^3 / 6 / (1 - n0))^(1/3) / dp exactly (mono spheres)
        assert row["d0_over_dp"] == pytest.approx((n * np.pi / 6 / (1 - porosity)) ** (1 / 3), rel=1e-12)
        assert row["peak_mean_pa"] == pytest.approx(2e5, rel=1e-12)
        assert row["peak_std_pa"] == pytest.approx(1e4, rel=1e-12)
        assert row["wall_time_mean_s"] == pytest.approx(10.0 + n)
        # the planted std grows with strain: its maximum is at the end of the common
        # range, 0.14; linear interpolation of linear curves is exact up to rounding
        assert row["strain_at_max_std"] == pytest.approx(0.14, rel=1e-12)
        expected = std_curve(0.14) / mean_curve(0.14) * 100
        assert row["error_percent"] == pytest.approx(expected, rel=1e-9)
    # the same reading on q = sigma_z - 100 kPa: same std, smaller mean, larger error
    tq = rve_size_table(read_rve_runs(campaign, stress="q")["runs"], n_points=131)
    assert tq[0]["error_percent"] == pytest.approx(std_curve(0.14) / (mean_curve(0.14) - 1e5) * 100, rel=1e-9)


def test_single_repeat_gives_nan_error_and_bad_input_names_the_argument(campaign, tmp_path_factory):
    runs = read_rve_runs(campaign)["runs"]
    (row,) = rve_size_table(runs[:1])
    assert row["repeats"] == 1 and np.isnan(row["error_percent"])
    assert row["d0_over_dp"] == pytest.approx(rve_size_ratio(runs[0]["volume0"], 2 * R), rel=1e-12)
    with pytest.raises(AnalysisError, match="stress"):
        read_rve_runs(campaign, stress="sigma_w")
    with pytest.raises(AnalysisError, match="output"):
        read_rve_runs(tmp_path_factory.mktemp("empty") / "nowhere")
    with pytest.raises(AnalysisError, match="runs"):
        rve_size_table([])


@pytest.mark.slow
def test_campaign_smallest_size_against_the_paper(tmp_path):
    """The five 150-sphere runs of scenarios/coke/rve_campaign.toml (same seeds), run
    in-process here (~1 min on one core), read back and reduced."""
    from grainpress import runner
    from grainpress.campaign.sweep import load_campaign, plan_runs

    plans = [p for p in plan_runs(load_campaign("scenarios/coke/rve_campaign.toml"))
             if p["parameters"]["specimen.count"] == 150]
    assert len(plans) == 5
    for p in plans:
        p["scenario"]["run"]["threads"] = 1  # as the campaign's single-threaded workers
        runner.run(p["scenario"], tmp_path / p["run_id"], handle_signals=False)
    (row,) = rve_size_table(read_rve_runs(tmp_path)["runs"])
    assert row["repeats"] == 5
    # paper: D0/dp < 7 for 150 (and 300) spheres.  Its values for 2000-4000 spheres imply
    # a porosity of 0.433 at the start of shear (spread 0.006), i.e. D0/dp = 5.17 for 150
    # spheres; our preparation (fast servo consolidation of a periodic cloud) is allowed
    # +-0.03 in porosity, i.e. +-2% in D0/dp = (N pi/6 / (1 - n0))^(1/3)
    assert row["d0_over_dp"] == pytest.approx(5.17, rel=0.02)
    # paper: the error falls with the size, 4.9% already at 2000 spheres; 150 spheres
    # must scatter more than that (measured: 17.4%)
    assert row["error_percent"] > 4.9
    # the plateau of the paper's 3000-sphere S1 specimen (walls) is 203 kPa; the
    # 150-sphere mean peak is within its own scatter (std ~23 kPa over 5 seeds): 20%
    assert row["peak_mean_pa"] == pytest.approx(203e3, rel=0.2)
