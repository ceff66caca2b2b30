"""A loading-unloading cycle started from a loading run's final checkpoint
(validation/neohookean_compaction_runs.py ``graft_cycle`` / ``unload-from``) is the full
cycle run, bit for bit: same series rows (every column, stage labels included), same
snapshot steps and snapshot contents, same summary.

System: scenarios/neohookean/compaction_small.toml (30 disks) at 0.1 m/s, loaded to
Phi = 0.82 (past its jamming, ~0.74) so that both branches carry stress, with the
cycle run's snapshot interval twice the loading run's (as in
campaign_400_coarse_cycles.toml, ten times).  Exact equality is the right tolerance: the
engine is deterministic for a given scenario and one thread, and the graft claims to
reproduce the state, not to approximate it.  ~15 s on one core.
"""

import copy
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from grainpress.io import load_run
from grainpress.io.rundir import RunDir
from grainpress.runner import resume, run
from grainpress.scenario import normalized, scenario_from_dict

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "validation"))
import neohookean_compaction_runs as ncr  # noqa: E402


def _scenario(unload: bool, snapshot_every: int) -> dict:
    data = tomllib.loads((ROOT / "scenarios" / "neohookean" / "compaction_small.toml").read_text())
    data["contact"]["friction"] = 0.4
    data["loading"].update(wall_velocity=0.1, target_packing_fraction=0.82, unload=unload)
    data["run"]["output"].update(snapshot_every=snapshot_every, record_every=50, report=False)
    data["run"]["name"] = f"graft-{unload}"
    return normalized(scenario_from_dict(data))


def _same(a, b):
    return np.array_equal(np.asarray(a), np.asarray(b), equal_nan=np.asarray(a).dtype.kind == "f")


@pytest.fixture(scope="module")
def loading_run(tmp_path_factory):
    load = tmp_path_factory.mktemp("graft") / "load"
    run(scenario_from_dict(_scenario(False, 100)), load, progress=False)
    return load


def test_cycle_from_loading_checkpoint_equals_full_cycle(tmp_path, loading_run):
    full, load, graft = tmp_path / "full", loading_run, tmp_path / "graft"
    cycle = _scenario(True, 200)
    run(scenario_from_dict(copy.deepcopy(cycle)), full, progress=False)
    # the full cycle's loading phase is the loading run (what the graft relies on)
    cmp = ncr.compare_loading(full, load)
    assert cmp["rows"] == cmp["rows_matched"] > 10 and cmp["snapshots"] > 2
    assert cmp["columns_differing"] == [] and cmp["snapshots_differing"] == []
    ncr.graft_cycle(load, graft, copy.deepcopy(cycle))
    assert RunDir(graft).metadata()["status"] == "interrupted"
    resume(graft, progress=False)

    a, b = load_run(full), load_run(graft)
    assert a.status == b.status == "complete"
    sa, sb = a.series, b.series
    assert list(sa) == list(sb)
    for col in sa:
        assert _same(sa[col], sb[col]), col
    st = np.asarray(sa["stage"])
    assert (st == 0).sum() > 10 and (st == 1).sum() > 10  # both branches present
    assert a.snapshot_steps == b.snapshot_steps
    n = int(np.asarray(sa["step"])[np.nonzero(st == 1)[0][0]])
    assert any(s < n for s in a.snapshot_steps) and any(s > n for s in a.snapshot_steps)
    for s in a.snapshot_steps:
        pa, pb = a.snapshot(s), b.snapshot(s)
        assert _same(pa["mesh"]["points"], pb["mesh"]["points"]), s
        assert _same(pa["walls"]["force"], pb["walls"]["force"]), s
    sum_a, sum_b = a.summary, b.summary
    assert sum_a == sum_b
    # the analysis reads it as a cycle: loading-unloading difference defined
    assert ncr.load_compaction_run(graft)["lu"] is not None


def test_graft_refuses_a_different_scenario(tmp_path, loading_run):
    other = _scenario(True, 200)
    other["contact"]["friction"] = 0.2
    with pytest.raises(SystemExit, match="differs"):
        ncr.graft_cycle(loading_run, tmp_path / "g", other)
    odd = _scenario(True, 150)  # not a multiple of the loading run's 100
    with pytest.raises(SystemExit, match="snapshot_every"):
        ncr.graft_cycle(loading_run, tmp_path / "g2", odd)
