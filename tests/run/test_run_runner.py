"""runner.run / resume on the toy engine: exact restart, run directories, errors, reports."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest

from grainpress import runner
from grainpress.errors import RunDirectoryError, ScenarioError, SimulationError
from grainpress.io import load_run
from grainpress.io.checkpoint import list_checkpoints, read_checkpoint


def toy(steps=1000, seed=3, n=5, **output):
    out = {"record_every": 10, "snapshot_every": 250, "checkpoint_every_steps": 0,
           "checkpoint_every_seconds": 0.0}
    out.update(output)
    return {"kind": "toy", "run": {"name": "toy", "seed": seed, "output": out},
            "toy": {"steps": steps, "n": n, "kick_probability": 0.2}}


def final_state(run_dir):
    (step, path), *_ = reversed(list_checkpoints(run_dir / "checkpoints"))
    return read_checkpoint(path)[0]


def assert_bitwise_equal_runs(a, b):
    ra, rb = load_run(a), load_run(b)
    assert list(ra.series) == list(rb.series)
    for k in ra.series:
        assert ra.series[k].dtype == rb.series[k].dtype
        assert ra.series[k].tobytes() == rb.series[k].tobytes(), k
    assert (a / "series.csv").read_bytes() == (b / "series.csv").read_bytes()
    sa, sb = final_state(a), final_state(b)
    assert sa.keys() == sb.keys()
    for k in sa:
        va, vb = sa[k], sb[k]
        assert (va.tobytes() == vb.tobytes()) if isinstance(va, np.ndarray) else va == vb, k
    assert ra.snapshot_steps == rb.snapshot_steps
    for step in ra.snapshot_steps:
        pa, pb = ra.snapshot(step)["particles"], rb.snapshot(step)["particles"]
        assert all(pa[k].tobytes() == pb[k].tobytes() for k in pa)
    assert ra.summary == rb.summary


def test_resume_is_bitwise_identical(tmp_path, toy_kind):
    full = runner.run(toy(), tmp_path / "full")
    assert full.status == "complete" and full.step == 1000
    part = runner.run(toy(), tmp_path / "part", max_steps=400)
    assert part.status == "interrupted" and part.step == 400 and part.interrupted_by == "max_steps"
    md = load_run(tmp_path / "part").metadata
    assert md["status"] == "interrupted" and md["steps"] == 400
    assert len(load_run(tmp_path / "part").series["step"]) == 41
    done = runner.resume(tmp_path / "part")
    assert done.status == "complete"
    assert_bitwise_equal_runs(tmp_path / "full", tmp_path / "part")
    md = load_run(tmp_path / "part").metadata
    assert [s["from_step"] for s in md["sessions"]] == [0, 400]
    assert md["status"] == "complete"


def test_resume_from_an_older_checkpoint_rewrites_later_rows(tmp_path, toy_kind):
    """As after a kill: rows and snapshots written after the newest checkpoint are redone."""
    runner.run(toy(checkpoint_every_steps=170), tmp_path / "ref")
    run_dir = tmp_path / "crash"
    runner.run(toy(checkpoint_every_steps=170), run_dir, max_steps=700)
    # simulate a kill after step 680's checkpoint... by deleting checkpoints after 510
    for step, path in list_checkpoints(run_dir / "checkpoints"):
        if step > 510:
            path.unlink()
    md = json.loads((run_dir / "metadata.json").read_text())
    md["status"] = "running"
    md["pid"] = 999999999
    (run_dir / "metadata.json").write_text(json.dumps(md))
    runner.resume(run_dir)
    assert_bitwise_equal_runs(tmp_path / "ref", run_dir)


def test_time_based_checkpoints_at_arbitrary_steps(tmp_path, toy_kind):
    scenario = toy(steps=600, checkpoint_every_seconds=1e-9)
    scenario["toy"]["sleep_per_step"] = 0.0
    runner.run(scenario, tmp_path / "a", keep_checkpoints=50)
    steps = [s for s, _ in list_checkpoints(tmp_path / "a" / "checkpoints")]
    assert len(steps) > 5 and steps[-1] == 600


def test_run_dir_contents_and_load_api(tmp_path, toy_kind):
    from toy_engine import ToyScenario

    res = runner.run(toy(steps=300), tmp_path / "r", source_text="# the input\n")
    r = load_run(tmp_path / "r")
    assert isinstance(r.scenario, ToyScenario) and r.scenario.toy.steps == 300
    assert r.scenario_dict["run"]["output"]["vtk"] is True  # defaults filled in
    assert (tmp_path / "r" / "scenario.toml").read_text() == "# the input\n"
    md = r.metadata
    for key in ("grainpress", "seed", "started", "ended", "wall_time_s", "host", "threads", "numba", "status"):
        assert key in md, key
    assert md["seed"] == 3 and md["status"] == "complete" and md["numba"]
    assert r.series["step"].tolist() == list(range(0, 301, 10))
    assert r.series["time"][0] == 0.0 and set(r.series) >= {"kinetic_energy", "kicks"}
    assert r.snapshot_steps == [0, 250, 300]
    snap = r.snapshot()
    assert snap["kind"] == "dem" and snap["step"] == 300 and snap["particles"]["position"].shape == (5, 3)
    assert snap["walls"]["kind"].tolist() == ["plane"]
    assert r.summary == res.summary and r.summary["steps"] == 300
    assert (tmp_path / "r" / "vtk" / "particles.pvd").is_file()
    assert (tmp_path / "r" / "series.csv").is_file()
    report = (tmp_path / "r" / "report.md").read_text()
    assert "| status | complete |" in report and "![toy_positions](toy_positions.png)" in report
    assert "![time series](series.png)" in report and "| kicks |" in report
    assert (tmp_path / "r" / "toy_positions.png").stat().st_size > 1000
    assert (tmp_path / "r" / "series.png").stat().st_size > 1000


def test_refuses_to_overwrite_and_keeps_user_files(tmp_path, toy_kind):
    d = tmp_path / "r"
    runner.run(toy(steps=50), d)
    (d / "my_notes.txt").write_text("mine")
    (d / "vtk" / "my_view.pvsm").write_text("mine too")
    (d / "vtk" / "my_index.pvd").write_text("mine three")
    before = (d / "series.h5").read_bytes()
    with pytest.raises(RunDirectoryError, match="complete run.*--force"):
        runner.run(toy(steps=50), d)
    assert (d / "series.h5").read_bytes() == before  # nothing written
    runner.run(toy(steps=60), d, force=True)
    assert (d / "my_notes.txt").read_text() == "mine" and (d / "vtk" / "my_view.pvsm").read_text() == "mine too"
    assert (d / "vtk" / "my_index.pvd").read_text() == "mine three"
    assert load_run(d).series["step"][-1] == 60
    # an unfinished run: resume it or --force
    runner.run(toy(steps=100), tmp_path / "u", max_steps=20)
    with pytest.raises(RunDirectoryError, match="resume"):
        runner.run(toy(steps=100), tmp_path / "u")
    # a directory of someone else's files
    other = tmp_path / "other"
    other.mkdir()
    (other / "data.txt").write_text("x")
    with pytest.raises(RunDirectoryError, match="not a grainpress run"):
        runner.run(toy(steps=10), other, force=True)
    assert [p.name for p in other.iterdir()] == ["data.txt"]
    with pytest.raises(RunDirectoryError, match="already complete"):
        runner.resume(d)
    with pytest.raises(RunDirectoryError, match="not a grainpress run"):
        runner.resume(other)


def test_engine_failure_marks_run_failed_and_keeps_output(tmp_path, toy_kind):
    s = toy(steps=500, checkpoint_every_steps=100)
    s["toy"]["fail_at_step"] = 333
    with pytest.raises(SimulationError, match="step 333"):
        runner.run(s, tmp_path / "f")
    r = load_run(tmp_path / "f")
    assert r.status == "failed" and "step 333" in r.metadata["error"]
    assert r.series["step"][-1] == 330  # every row up to the failure is kept
    assert [st for st, _ in r.checkpoints][-1] == 300
    assert "**Error:** toy: blew up at step 333" in (tmp_path / "f" / "report.md").read_text()


def test_invalid_scenarios_raise_before_anything_is_written(tmp_path, toy_kind):
    s = toy()
    s["toy"]["dt"] = 0.5  # above the critical step 2/sqrt(100) = 0.2 s
    with pytest.raises(ScenarioError, match="critical"):
        runner.run(s, tmp_path / "x")
    s = toy()
    s["run"]["output"]["record_every"] = 0
    with pytest.raises(ScenarioError, match="run.output.record_every"):
        runner.run(s, tmp_path / "x")
    assert not (tmp_path / "x").exists()


def test_progress_lines():
    out = io.StringIO()
    p = runner.Progress("demo", stream=out, tty=False, interval=0.0)
    p.start(0, 0.0)
    p.update(50, 0.5, extra="t = 1 s")
    line = out.getvalue()
    assert line.startswith("[") and "demo: 50 steps" in line and "steps/s" in line and "ETA" in line
    assert line.endswith("\n")
    out = io.StringIO()
    p = runner.Progress("demo", stream=out, tty=True, interval=0.0)
    p.start(0, 0.0)
    p.update(10, 0.1)
    p.update(20, 0.2, extra="t = 2 s")
    bar = out.getvalue()  # a tqdm bar redrawn in place: percentage, bar, count, rate, ETA
    assert "\n" not in bar and bar.count("\r") >= 2
    last = bar.split("\r")[-1]
    assert last.startswith("demo:  20.0%|") and "| 20 steps, t = 2 s" in last and "ETA" in last
    p.message("a line above the bar")
    assert "a line above the bar\n" in out.getvalue()
    p.close()
    p.message("done")
    assert out.getvalue().endswith("done\n")
    # a log record goes above the bar too, never into it
    import logging

    from grainpress.log import configure_logging
    out = io.StringIO()
    logger = configure_logging(stream=out)
    try:
        p = runner.Progress("demo", stream=out, tty=True, interval=0.0)
        p.start(0, 0.0)
        p.update(10, 0.1)
        logging.getLogger("grainpress.lab").warning("stage 0: a warning")
        logging.getLogger("py.warnings").warning("numpy.py:1: RuntimeWarning: a library's warning")
        p.update(20, 0.2)
        p.close()
    finally:
        logging.captureWarnings(False)
        for name in ("grainpress", "py.warnings"):
            for h in list(logging.getLogger(name).handlers):
                logging.getLogger(name).removeHandler(h)
            logging.getLogger(name).propagate = True
    lines = out.getvalue().split("\n")
    assert "grainpress: warning: stage 0: a warning" in [ln.split("\r")[-1] for ln in lines]
    assert "grainpress: warning: numpy.py:1: RuntimeWarning: a library's warning" in [ln.split("\r")[-1] for ln in lines]
    assert not any("warning" in ln and "%|" in ln.split("\r")[-1] for ln in lines)
    assert runner.format_duration(3725) == "1:02:05" and runner.format_duration(float("inf")) == "?"


def test_progress_through_run(tmp_path, toy_kind):
    out = io.StringIO()
    runner.run(toy(steps=200), tmp_path / "p", progress=runner.Progress("toy", stream=out, tty=False, interval=0.0))
    text = out.getvalue()
    assert "100.0% ETA 0:00:00" in text and "complete, 200 steps" in text


def test_resume_refuses_a_changed_scenario(tmp_path, toy_kind):
    d = tmp_path / "r"
    runner.run(toy(steps=100), d, max_steps=50)
    data = json.loads((d / "scenario.json").read_text())
    data["toy"]["damping"] = 0.9
    (d / "scenario.json").write_text(json.dumps(data))
    with pytest.raises(RunDirectoryError, match="scenario changed"):
        runner.resume(d)


def test_figure_failure_does_not_fail_the_run(tmp_path, toy_kind, monkeypatch):
    import toy_engine

    def broken(self, run_dir):
        raise ValueError("no display")

    monkeypatch.setattr(toy_engine.ToyEngine, "figures", broken)
    res = runner.run(toy(steps=50), tmp_path / "r")
    r = load_run(tmp_path / "r")
    assert res.status == "complete" and r.status == "complete" and "no display" in r.metadata["figure_error"]
    assert "could not be drawn" in (tmp_path / "r" / "report.md").read_text()
