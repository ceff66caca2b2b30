"""The files of a run (issue 25): series.h5 readable plainly during a run and after a kill,
the report phase atomic with the completion status, a missing report written again,
unreadable checkpoints named and refused, strict-JSON summaries, the threads actually
used, and series.png naming the columns it leaves out."""

from __future__ import annotations

import json
import logging
import math
import os
import signal
import subprocess
import sys
import textwrap

import h5py
import numpy as np
import pytest

from run_helpers import SRC, HERE, subprocess_env, to_toml
from grainpress import cli, runner
from grainpress.errors import RunDirectoryError
from grainpress.io import load_run, load_series
from grainpress.io.checkpoint import list_checkpoints
from grainpress.io.rundir import RunDir, loads_strict
from grainpress.io.series import SeriesWriter, read_series, truncate_series, write_series_file


def toy(steps=200, **out):
    output = {"record_every": 10, "snapshot_every": 50, "checkpoint_every_steps": 50,
              "checkpoint_every_seconds": 0.0, "vtk": False}
    output.update(out)
    return {"kind": "toy", "run": {"name": "files", "seed": 3, "output": output},
            "toy": {"steps": steps, "n": 3, "kick_probability": 0.2}}


def _plain_open_rows(path) -> int:
    """Rows of series.h5 as another process sees them with a plain h5py.File(path, "r")."""
    code = "import h5py, sys\nwith h5py.File(sys.argv[1], 'r') as f:\n    print(f['series/step'].shape[0])"
    out = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    return int(out.stdout)


def test_series_opens_plainly_while_it_is_written(tmp_path):
    path = tmp_path / "series.h5"
    w = SeriesWriter(path, flush_seconds=1e9)
    for i in range(30):
        w.append({"step": i, "time": 0.1 * i, "a": float(i)})
        if i % 10 == 9:
            w.flush()  # between flushes the file is closed: a plain open works in any process
            assert _plain_open_rows(path) == i + 1
            with h5py.File(path, "r") as f:
                assert f["series/a"][-1] == i
    w.append({"step": 30, "time": 3.0, "a": 30.0, "b": 1.0})  # a new column, appended and closed again
    w.close()
    assert _plain_open_rows(path) == 31
    assert np.isnan(read_series(path)["b"][:30]).all()


def test_series_after_a_kill(tmp_path):
    """A kill between appends leaves a closed file; one inside an append leaves the SWMR
    flag, which load_series (swmr=True) reads through and resume's rewrite clears."""
    path = tmp_path / "series.h5"
    code = textwrap.dedent(f"""
        import os, sys
        sys.path.insert(0, {str(SRC)!r})
        from grainpress.io.series import SeriesWriter, _open_for_append
        w = SeriesWriter(sys.argv[1], flush_seconds=1e9)
        for i in range(20):
            w.append({{"step": i, "value": 0.5 * i}})
        w.flush()
        if sys.argv[2] == "inside":  # as the writer does in a flush, killed before it closes
            f = _open_for_append(w.path)
            f.swmr_mode = True
            ds = f["series/step"]
            ds.resize((25,))
            ds[20:] = range(20, 25)
            ds.flush()
        os.kill(os.getpid(), 9)
    """)
    for where in ("between", "inside"):
        path.unlink(missing_ok=True)
        proc = subprocess.run([sys.executable, "-c", code, str(path), where], capture_output=True, text=True,
                              timeout=60)
        assert proc.returncode == -signal.SIGKILL, proc.stderr
        s = load_series(path)
        assert s["step"].tolist() == list(range(20)) and s["value"][-1] == 9.5  # columns cut to the common prefix
        if where == "between":
            assert _plain_open_rows(path) == 20
        else:
            with pytest.raises(OSError, match="already open for write"):
                h5py.File(path, "r")
            truncate_series(path, 20)  # what resume does
            assert _plain_open_rows(path) == 20
    assert load_series(tmp_path)["step"].size == 20  # a run directory works too


def test_a_clean_run_leaves_series_h5_plainly_readable(tmp_path, toy_kind):
    runner.run(toy(), tmp_path / "r")
    with h5py.File(tmp_path / "r" / "series.h5", "r") as f:
        assert f["series/step"].shape[0] == 21


KILL_IN_REPORT = textwrap.dedent("""
    import os, signal, sys
    sys.path[:0] = [sys.argv[1], sys.argv[2]]
    import json
    from grainpress.scenario import KINDS
    KINDS["toy"] = "toy_engine:ToyScenario"
    import grainpress.report.markdown as md
    from grainpress import runner

    def killed(*args, **kwargs):  # a kill -9 in the middle of the report phase
        os.kill(os.getpid(), signal.SIGKILL)

    md.write_report = killed
    runner.run(json.loads(sys.argv[3]), sys.argv[4], handle_signals=False)
""")


def test_a_kill_in_the_report_phase_leaves_a_resumable_run(tmp_path, toy_kind):
    d = tmp_path / "r"
    proc = subprocess.run([sys.executable, "-c", KILL_IN_REPORT, str(SRC), str(HERE), json.dumps(toy()), str(d)],
                          env=subprocess_env(), capture_output=True, text=True, timeout=120)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    rd = RunDir(d)
    assert rd.metadata()["status"] == "running" and not rd.is_complete()  # not complete without its report
    assert rd.summary_json.is_file() and not rd.report_md.is_file()
    result = runner.resume(d)
    assert result.status == "complete" and rd.report_md.is_file() and (d / "series.png").is_file()
    assert rd.is_complete() and "status | complete" in rd.report_md.read_text()
    runner.run(toy(), tmp_path / "whole")
    a, b = load_run(d), load_run(tmp_path / "whole")
    assert all(a.series[k].tobytes() == b.series[k].tobytes() for k in b.series)
    assert a.summary == b.summary


def test_resume_writes_a_missing_report_again(tmp_path, toy_kind):
    d = tmp_path / "r"
    runner.run(toy(), d)
    (d / "report.md").unlink()
    (d / "series.png").unlink()
    (d / "toy_positions.png").unlink()
    assert cli.main(["resume", str(d), "-q"]) == 0
    assert (d / "report.md").is_file() and (d / "series.png").is_file() and (d / "toy_positions.png").is_file()
    with pytest.raises(RunDirectoryError, match="already complete"):
        runner.resume(d)


def _corrupt(path):
    path.write_bytes(path.read_bytes()[:200])


def test_unreadable_checkpoints_are_named_and_all_unreadable_is_refused(tmp_path, toy_kind, caplog):
    d = tmp_path / "r"
    runner.run(toy(), tmp_path / "whole")
    part = runner.run(toy(), d, max_steps=160)
    assert part.status == "interrupted"
    ckpts = [p for _, p in list_checkpoints(d / "checkpoints")]
    assert [p.name for p in ckpts] == ["ckpt_000000000100.h5", "ckpt_000000000150.h5", "ckpt_000000000160.h5"]
    _corrupt(ckpts[-1])
    with caplog.at_level(logging.WARNING, logger="grainpress"):
        result = runner.resume(d, max_steps=10)  # from step 150, the one before
    assert result.step == 160
    assert any("skipping checkpoint" in r.getMessage() and ckpts[-1].name in r.getMessage() for r in caplog.records)
    # every checkpoint unreadable: refused, naming them, instead of a silent restart from 0
    for _, p in list_checkpoints(d / "checkpoints"):
        _corrupt(p)
    with pytest.raises(RunDirectoryError, match="none of its 3 checkpoints can be read") as err:
        runner.resume(d)
    assert "ckpt_000000000160.h5" in str(err.value) and "--restart" in str(err.value)
    assert cli.main(["resume", str(d), "-q"]) == 2
    assert cli.main(["resume", str(d), "-q", "--restart"]) == 0  # asked for: from step 0
    a, b = load_run(d), load_run(tmp_path / "whole")
    assert a.status == "complete" and all(a.series[k].tobytes() == b.series[k].tobytes() for k in b.series)


def test_summary_json_is_strict_json(tmp_path, toy_kind, monkeypatch):
    from toy_engine import ToyEngine

    def summary(self):
        return {"steps": self._step, "nan": math.nan, "inf": math.inf, "nested": [1.0, -math.inf, {"x": math.nan}],
                "array": np.array([1.0, np.nan])}

    monkeypatch.setattr(ToyEngine, "summary", summary)
    result = runner.run(toy(), tmp_path / "r")
    text = (tmp_path / "r" / "summary.json").read_text()
    data = loads_strict(text)  # json.loads with parse_constant raising on NaN / Infinity
    assert data == {"steps": 200, "nan": None, "inf": None, "nested": [1.0, None, {"x": None}], "array": [1.0, None]}
    assert result.summary == data
    assert "| nan | null |" in (tmp_path / "r" / "report.md").read_text()
    with pytest.raises(ValueError):
        loads_strict('{"a": NaN}')


def test_metadata_records_the_threads_actually_used(tmp_path, toy_kind, monkeypatch):
    import numba
    from toy_engine import ToyEngine

    runner.run(toy(), tmp_path / "a")
    md = load_run(tmp_path / "a").metadata
    assert md["threads"] == numba.get_num_threads() == md["sessions"][0]["threads"]  # no engine value: numba's
    monkeypatch.setattr(ToyEngine, "threads_used", 1, raising=False)
    runner.run(toy(), tmp_path / "b")
    md = load_run(tmp_path / "b").metadata
    assert md["threads"] == 1 and md["sessions"][0]["threads"] == 1


def test_a_small_dem_system_records_one_thread():
    from grainpress.scenario import scenario_from_dict

    eng = scenario_from_dict({"kind": "dem", "particles": {"count": 50}, "end": {"duration": 0.001}}).build()
    assert eng.sim.particles.n < eng.sim.parallel_threshold and eng.threads_used == 1
    assert runner.threads_used(eng) == 1


def test_series_png_names_the_columns_it_leaves_out(tmp_path, toy_kind):
    from grainpress.report.figures import MAX_PANELS
    from grainpress.report.markdown import write_report

    d = tmp_path / "r"
    runner.run(toy(), d)
    n = 5
    data = {"step": np.arange(n), "time": np.linspace(0, 1, n), "empty": np.full(n, np.nan)}
    data.update({f"c{i:02d}": np.arange(n) * float(i) for i in range(MAX_PANELS + 3)})
    write_series_file(d / "series.h5", data)
    text = write_report(d).read_text()
    assert "not drawn, no finite value: `empty`" in text
    assert f"not drawn (more than {MAX_PANELS} panels): `c{MAX_PANELS:02d}`, `c{MAX_PANELS + 1:02d}`, " \
           f"`c{MAX_PANELS + 2:02d}`" in text
    assert f"`series.png`: {MAX_PANELS} columns against time" in text
