"""SIGKILL at random moments, mostly in the middle of a checkpoint write.

The toy state carries a 40 MB ballast array, so most of the wall time is spent writing
checkpoints.  After each kill the newest complete checkpoint must load and series.h5
must open; ``grainpress resume`` is then killed again, and finally allowed to finish.
The result must equal, bit for bit, the same dynamics run without interruption.
"""

from __future__ import annotations

import signal
import subprocess
import time

import numpy as np

from run_helpers import subprocess_env, to_toml, toy_cli
from grainpress import runner
from grainpress.io import load_run
from grainpress.io.checkpoint import list_checkpoints, load_latest_checkpoint, read_checkpoint
from grainpress.io.series import read_series


def _scenario(ballast_mb):
    return {"kind": "toy",
            "run": {"name": "kill", "seed": 11, "output": {"record_every": 5, "snapshot_every": 100,
                                                           "checkpoint_every_steps": 20,
                                                           "checkpoint_every_seconds": 0.0, "vtk": False,
                                                           "report": False}},
            "toy": {"steps": 400, "n": 8, "kick_probability": 0.3, "ballast_mb": ballast_mb,
                    "sleep_per_step": 0.002 if ballast_mb else 0.0}}


def test_sigkill_loop_then_resume_is_exact(tmp_path, toy_kind):
    f = tmp_path / "kill.toml"
    f.write_text(to_toml(_scenario(40.0)))
    d = tmp_path / "run"
    rng = np.random.default_rng(7)
    kills = during_write = 0
    cmd = toy_cli() + ["run", str(f), "-o", str(d), "-q"]
    for attempt in range(6):
        proc = subprocess.Popen(cmd, env=subprocess_env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        try:
            deadline = time.time() + 60
            target_tmp = attempt % 2 == 0  # every other kill: right inside a checkpoint write
            delay = rng.uniform(0.0, 0.6)
            started = None
            while time.time() < deadline and proc.poll() is None:
                if started is None and (d / "series.h5").exists():
                    started = time.time()
                if started is not None:
                    writing = list((d / "checkpoints").glob(".ckpt_*.tmp-*"))
                    if (target_tmp and writing and time.time() - started > 0.2) or (
                            not target_tmp and time.time() - started > delay):
                        time.sleep(rng.uniform(0.0, 0.03))
                        if list((d / "checkpoints").glob(".ckpt_*.tmp-*")):
                            during_write += 1
                        proc.send_signal(signal.SIGKILL)
                        kills += 1
                        break
                time.sleep(0.002)
            proc.wait(timeout=60)
        finally:
            if proc.poll() is None:
                proc.kill()
        if proc.returncode == 0:
            break
        assert proc.returncode == -signal.SIGKILL, proc.stderr.read()
        # what a kill leaves: the newest complete checkpoint loads, the series opens
        found = load_latest_checkpoint(d / "checkpoints")
        if found is not None:
            path, engine_state, runner_state = found
            assert engine_state["ballast"].nbytes == 40_000_000
            assert len(read_series(d / "series.h5")["step"]) >= runner_state["n_rows"]
        for _, p in list_checkpoints(d / "checkpoints"):
            read_checkpoint(p)  # every file with a final name is complete
        cmd = toy_cli() + ["resume", str(d), "-q"]
    print(f"SIGKILLs: {kills}, of which during a checkpoint write: {during_write}")
    assert kills >= 3 and during_write >= 2, (kills, during_write)
    if proc.returncode != 0:
        final = subprocess.run(toy_cli() + ["resume", str(d), "-q"], env=subprocess_env(), capture_output=True,
                               text=True, timeout=120)
        assert final.returncode == 0, final.stderr
    r = load_run(d)
    assert r.status == "complete" and len(r.metadata["sessions"]) >= 2
    ref = runner.run(_scenario(0.0), tmp_path / "ref")
    rr = load_run(tmp_path / "ref")
    for k in rr.series:
        assert rr.series[k].tobytes() == r.series[k].tobytes(), k
    assert rr.summary == r.summary and ref.step == 400
    (_, pa), (_, pb) = list_checkpoints(tmp_path / "ref" / "checkpoints")[-1], list_checkpoints(d / "checkpoints")[-1]
    sa, sb = read_checkpoint(pa)[0], read_checkpoint(pb)[0]
    for key in ("x", "v", "kicks", "step", "time", "rng"):
        va, vb = sa[key], sb[key]
        assert (va.tobytes() == vb.tobytes()) if isinstance(va, np.ndarray) else va == vb, key
