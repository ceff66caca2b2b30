"""Campaigns: planning, validation, and a sweep on a LocalCluster that loses a worker."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from run_helpers import subprocess_env, to_toml, toy_cli
from grainpress import runner
from grainpress.campaign.sweep import campaign_from_dict, load_campaign, plan_runs, sweep
from grainpress.errors import ScenarioError
from grainpress.io import load_run

BASE = {"kind": "toy", "run": {"name": "base", "output": {"record_every": 10, "snapshot_every": 0,
                                                        "checkpoint_every_seconds": 0.2, "vtk": False,
                                                        "report": False}},
        "toy": {"steps": 200, "n": 4}}


def test_plan_grid_random_points_repeats(tmp_path, toy_kind):
    spec = {"campaign": {"name": "c", "repeats": 3, "seed": 5, "samples": 2, "output": "out"}, "base": BASE,
            "parameters": {"toy.damping": [0.1, 0.5], "toy.stiffness": {"linspace": [50.0, 150.0, 3]},
                           "toy.kick": {"uniform": [0.5, 2.0]}, "toy.n": {"integers": [2, 6]}},
            "points": [{"toy.kick_probability": 0.1}, {"toy.kick_probability": 0.3}]}
    plans = plan_runs(campaign_from_dict(spec, root=tmp_path))
    assert len(plans) == 2 * 2 * 3 * 2 * 3  # points x damping x stiffness x samples x repeats
    assert len({p["run_id"] for p in plans}) == len(plans)
    assert {p["seed"] for p in plans} == {p["seed"] for p in plans if p["repeat"] < 3} and \
        len({p["seed"] for p in plans}) == 3  # three independent seeds, shared by the design points
    seeds = [p["seed"] for p in plans[:3]]
    expected = [int(c.generate_state(1, np.uint64)[0] >> np.uint64(1))
                for c in np.random.SeedSequence(5).spawn(2)[1].spawn(3)]
    assert seeds == expected
    assert {p["parameters"]["toy.stiffness"] for p in plans} == {50.0, 100.0, 150.0}
    kicks = {p["parameters"]["toy.kick"] for p in plans}
    assert len(kicks) == 2 and all(0.5 <= k <= 2.0 for k in kicks)
    assert all(2 <= p["parameters"]["toy.n"] <= 6 for p in plans)
    assert all(Path(p["run_dir"]).parent == tmp_path / "out" for p in plans)
    assert all(p["scenario"]["toy"]["damping"] == p["parameters"]["toy.damping"] for p in plans)
    again = plan_runs(campaign_from_dict(spec, root=tmp_path))
    assert [p["run_id"] for p in again] == [p["run_id"] for p in plans]  # stable names: a sweep resumes
    spec["parameters"]["run.seed"] = [1, 2]
    spec["campaign"]["repeats"] = 1
    assert {p["seed"] for p in plan_runs(campaign_from_dict(spec, root=tmp_path))} == {1, 2}


@pytest.mark.parametrize("change, needle", [
    ({"campaign": {"repeats": 0}}, "campaign.repeats"),
    ({"campaign": {"nmae": "x"}}, "campaign.nmae"),
    ({"parameters": {"toy.damping": {"uniform": [1.0, 2.0], "values": [1]}}}, "exactly one"),
    ({"parameters": {"toy.damping": {"loguniform": [0.0, 2.0]}}}, "low must be > 0"),
    ({"parameters": {"toy..damping": [1]}}, "dotted path"),
    ({"parameters": {"toy.damping": [-1.0]}}, "toy.damping"),
    ({"parameters": {"toy.bogus": [1.0]}}, "toy.bogus"),
    ({"base": "missing.toml"}, "does not exist"),
])
def test_campaign_errors_name_the_field(tmp_path, toy_kind, change, needle):
    spec = {"campaign": {"name": "c"}, "base": BASE, "parameters": {}}
    for k, v in change.items():
        spec[k] = {**spec[k], **v} if isinstance(v, dict) and isinstance(spec.get(k), dict) and k != "parameters" else v
    with pytest.raises(ScenarioError) as err:
        plan_runs(campaign_from_dict(spec, root=tmp_path))
    assert needle in str(err.value)


def test_campaign_file_with_base_path(tmp_path, toy_kind):
    (tmp_path / "base.toml").write_text(to_toml(BASE))
    (tmp_path / "c.toml").write_text('[campaign]\nname = "p"\nbase = "base.toml"\n')
    with pytest.raises(ScenarioError, match="base"):  # base must be top level, not in [campaign]
        load_campaign(tmp_path / "c.toml")
    (tmp_path / "c.toml").write_text('base = "base.toml"\n[campaign]\nname = "p"\n[parameters]\n"toy.n" = [2, 3]\n')
    c = load_campaign(tmp_path / "c.toml")  # default output: runs/<name> in the current directory
    assert c.output == Path.cwd() / "runs" / "p" and len(plan_runs(c)) == 2
    (tmp_path / "c.toml").write_text('base = "base.toml"\n[campaign]\nname = "p"\noutput = "out"\n'
                                     '[parameters]\n"toy.n" = [2, 3]\n')
    assert load_campaign(tmp_path / "c.toml").output == tmp_path / "out"  # given: relative to the file
    (tmp_path / "c.toml").write_text('base = "base.toml"\n[campaign\n')
    with pytest.raises(ScenarioError, match="line 2"):
        load_campaign(tmp_path / "c.toml")


def test_sweep_survives_a_killed_worker(tmp_path, toy_kind):
    """Kill a worker process mid-run: the task is retried from its checkpoint; nothing is lost."""
    base = json.loads(json.dumps(BASE))
    base["toy"].update(steps=250, sleep_per_step=0.008, kick_probability=0.2)
    campaign = {"campaign": {"name": "killed", "repeats": 2, "seed": 1, "output": "out"}, "base": base,
                "parameters": {"toy.damping": [0.2, 0.8]}}
    (tmp_path / "c.toml").write_text(to_toml(campaign))
    out = tmp_path / "out"
    proc = subprocess.Popen(toy_cli() + ["sweep", str(tmp_path / "c.toml"), "--workers", "2"],
                            env=subprocess_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    killed = None
    try:
        deadline = time.time() + 90
        while killed is None and time.time() < deadline and proc.poll() is None:
            for md_path in out.glob("*/metadata.json"):
                try:
                    md = json.loads(md_path.read_text())
                except ValueError:
                    continue
                if md["status"] == "running" and md.get("steps", 0) >= 40:
                    os.kill(md["pid"], signal.SIGKILL)
                    killed = md_path.parent, md["steps"]
                    break
            time.sleep(0.05)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert killed is not None, "no run was caught in the middle"
    assert proc.returncode == 0, stderr
    assert "4/4 runs complete" in stderr and "ETA" in stderr
    rows = list(csv.DictReader(open(out / "summary.csv")))
    assert len(rows) == 4 and all(r["status"] == "complete" for r in rows)
    table = pq.read_table(out / "summary.parquet").to_pylist()
    assert [r["run_id"] for r in table] == [r["run_id"] for r in rows]
    assert all(isinstance(r["summary.kicks"], int) for r in table)
    run_dir, steps_at_kill = killed
    md = load_run(run_dir).metadata
    assert len(md["sessions"]) >= 2 and md["sessions"][1]["from_step"] > 0  # resumed from a checkpoint
    # the killed-and-retried run is bitwise the run that was never killed
    scenario = json.loads((run_dir / "scenario.json").read_text())
    scenario["toy"]["sleep_per_step"] = 0.0
    runner.run(scenario, tmp_path / "ref")
    ref, got = load_run(tmp_path / "ref"), load_run(run_dir)
    for k in ref.series:
        assert ref.series[k].tobytes() == got.series[k].tobytes(), k
    assert ref.summary == got.summary

    # running the sweep again skips every complete run (no cluster is even started)
    t0 = time.time()
    rows2 = sweep(load_campaign(tmp_path / "c.toml"))
    assert time.time() - t0 < 5 and all(r["skipped"] and r["status"] == "complete" for r in rows2)


def test_demonstration_campaign_plans():
    """The campaign of docs/running.md validates and plans 6 runs."""
    path = Path(__file__).resolve().parents[2] / "scenarios" / "campaigns" / "demo_layer_drop.toml"
    plans = plan_runs(load_campaign(path))
    assert len(plans) == 6
    assert {(p["parameters"]["drop.velocity"], p["parameters"]["layer.height"]) for p in plans} == {
        (v, h) for v in (0.2, 0.4, 0.767) for h in (0.05, 0.096)}
    # written under the current directory, not into the checkout's scenarios/ or runs/
    assert all(Path(p["run_dir"]).parent == Path.cwd() / "runs" / "demo-layer-drop" for p in plans)


def test_sweep_on_an_existing_scheduler(tmp_path, toy_kind):
    """``--scheduler ADDRESS``: the sweep connects to a running cluster instead of starting one."""
    from distributed import LocalCluster

    spec = {"campaign": {"name": "ext", "output": "out"}, "base": BASE, "parameters": {"toy.n": [2, 3]}}
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None,
                      scheduler_kwargs={"dashboard": False}) as cluster:
        rows = sweep(campaign_from_dict(spec, root=tmp_path), scheduler=cluster.scheduler_address)
    assert [r["status"] for r in rows] == ["complete", "complete"]
    assert {r["param.toy.n"] for r in rows} == {2, 3} and all(not r["skipped"] for r in rows)
    assert all(r["summary.steps"] == 200 for r in rows)
