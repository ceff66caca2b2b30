"""The grainpress command: verbs, exit codes, one-line errors, real signals."""

from __future__ import annotations

import json
import signal
import subprocess
import time
from pathlib import Path

import meshio
import pytest

from run_helpers import subprocess_env, to_toml, toy_cli
from grainpress import cli
from grainpress.io import load_run
from grainpress.io.text import read_lammps_dump, read_xyzr
from test_run_runner import toy


def write(tmp_path, data, name="s.toml") -> Path:
    p = tmp_path / name
    p.write_text(to_toml(data))
    return p


def test_run_report_export(tmp_path, toy_kind, capsys):
    f = write(tmp_path, toy(steps=300))
    d = tmp_path / "r"
    assert cli.main(["run", str(f), "-o", str(d), "-q"]) == 0
    assert (d / "scenario.toml").read_text() == f.read_text()
    assert cli.main(["run", str(f), "-o", str(d), "-q"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("grainpress: error:") and "--force" in err and "Traceback" not in err
    assert cli.main(["run", str(f), "-o", str(d), "-q", "--force"]) == 0
    (d / "report.md").unlink()
    assert cli.main(["report", str(d)]) == 0 and (d / "report.md").is_file()
    for fmt in ("vtk", "csv", "xyzr", "lammps"):
        assert cli.main(["export", str(d), "--format", fmt, "-o", str(tmp_path / fmt)]) == 0, fmt
    assert len(list((tmp_path / "vtk").glob("particles_*.vtu"))) == 3
    assert meshio.read(next((tmp_path / "vtk").glob("contacts_*.vtu"))).cells[0].type == "line"
    snap = load_run(d).snapshot(300)
    pos, rad = read_xyzr(tmp_path / "xyzr" / "packing_000000000300.xyzr")
    assert pos.tobytes() == snap["particles"]["position"].tobytes()
    frames = read_lammps_dump(tmp_path / "lammps" / "dump.lammpstrj")
    assert [fr["timestep"] for fr in frames] == [0, 250, 300]
    header = (tmp_path / "csv" / "particles_000000000300.csv").read_text().splitlines()[0]
    assert header.startswith("position_x,position_y,position_z,radius")
    assert (tmp_path / "csv" / "series.csv").read_bytes() == (d / "series.csv").read_bytes()
    assert cli.main(["export", str(d), "--format", "csv", "--step", "7"]) == 2


def test_validate_only_and_default_run_dir(tmp_path, toy_kind, monkeypatch, capsys):
    f = write(tmp_path, {"kind": "toy", "run": {"name": "named"}})
    assert cli.main(["run", str(f), "--validate-only"]) == 0
    assert json.loads(capsys.readouterr().out)["toy"]["steps"] == 1000
    monkeypatch.chdir(tmp_path)
    g = write(tmp_path, {"kind": "toy", "run": {"name": "named"}, "toy": {"steps": 20}}, "g.toml")
    assert cli.main(["run", str(g), "-q"]) == 0
    assert load_run(tmp_path / "runs" / "named").status == "complete"


def test_default_scenario(tmp_path, monkeypatch, capsys):
    """``grainpress run`` without FILE uses the embedded default (the short triaxial test)."""
    text, source = cli.default_scenario_text()
    assert 'kind = "lab"' in text and "embedded" in source
    assert cli.main(["run", "--validate-only"]) == 0


@pytest.mark.parametrize("args, needle", [
    (["run", "missing.toml"], "does not exist"),
    (["resume", "nowhere"], "no such run directory"),
    (["report", "nowhere"], "not a grainpress run directory"),
    (["export", "nowhere", "--format", "vtk"], "not a grainpress run directory"),
    (["sweep", "missing-campaign.toml"], "does not exist"),
])
def test_user_errors_are_one_line(tmp_path, monkeypatch, capsys, args, needle):
    monkeypatch.chdir(tmp_path)
    assert cli.main(args) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err and err.count("\n") == 1


def test_bad_scenario_in_subprocess_no_traceback(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text('kind = "toy"\n[run]\nseed = -4\n[toy]\nsteps = "many"\nbogus = 1\n')
    p = subprocess.run(toy_cli() + ["run", str(f), "-o", str(tmp_path / "r")], env=subprocess_env(),
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2
    assert "run.seed" in p.stderr and "toy.steps" in p.stderr and "toy.bogus" in p.stderr
    assert "Traceback" not in p.stderr and not (tmp_path / "r").exists()
    f.write_text('kind = "toy"\n[run\nseed = 1\n')
    p = subprocess.run(toy_cli() + ["run", str(f)], env=subprocess_env(), capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "line 2" in p.stderr and "Traceback" not in p.stderr


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_writes_checkpoint_and_resume_completes(tmp_path, toy_kind, sig, code):
    scenario = toy(steps=600, record_every=5)
    scenario["toy"]["sleep_per_step"] = 0.004
    f = write(tmp_path, scenario)
    d = tmp_path / "r"
    proc = subprocess.Popen(toy_cli() + ["run", str(f), "-o", str(d)], env=subprocess_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 60
        while time.time() < deadline:  # wait until the run is well under way
            if (d / "series.h5").exists() and len(list((d / "snapshots").glob("snap_*.h5"))) >= 1:
                time.sleep(0.4)
                break
            time.sleep(0.05)
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == code, err
    assert "interrupted" in err and "grainpress resume" in err and "Traceback" not in err
    r = load_run(d)
    assert r.status == "interrupted" and r.metadata["interrupted_by"] == signal.Signals(sig).name
    stopped = r.metadata["steps"]
    assert 0 < stopped < 600 and r.checkpoints[-1][0] == stopped
    assert cli.main(["resume", str(d), "-q"]) == 0
    runner_ref = tmp_path / "ref"
    scenario["toy"]["sleep_per_step"] = 0.004
    from grainpress import runner

    ref_scenario = json.loads((d / "scenario.json").read_text())
    ref_scenario["toy"]["sleep_per_step"] = 0.0  # same dynamics, faster
    runner.run(ref_scenario, runner_ref)
    ra, rb = load_run(runner_ref), load_run(d)
    for k in ra.series:
        assert ra.series[k].tobytes() == rb.series[k].tobytes(), k


def test_max_steps_exit_code_and_resume(tmp_path, toy_kind, capsys):
    f = write(tmp_path, toy(steps=200))
    d = tmp_path / "r"
    assert cli.main(["run", str(f), "-o", str(d), "-q", "--max-steps", "80", "--keep-checkpoints", "1"]) == 3
    assert "grainpress resume" in capsys.readouterr().err
    assert load_run(d).status == "interrupted" and [s for s, _ in load_run(d).checkpoints] == [80]
    assert cli.main(["resume", str(d), "-q"]) == 0
    assert load_run(d).status == "complete"
    assert cli.main(["resume", str(d), "-q"]) == 2
    assert "already complete" in capsys.readouterr().err


def test_resume_writes_where_the_first_session_wrote(tmp_path, monkeypatch):
    """A run started with --write-root and stopped (--max-steps) records the root; resume
    without the flag writes the save stage's file there too, not under the run directory."""
    scenario = {"kind": "lab", "run": {"name": "wr", "seed": 1},
                "specimen": {"count": 60, "porosity": 0.7},
                "material": {"density_scaling": 2000.0},
                "stages": [{"type": "consolidate", "pressure": 5e4},
                           {"type": "save", "file": "states/end.npz"}]}
    path = tmp_path / "wr.toml"
    path.write_text(to_toml(scenario))
    root = tmp_path / "root"
    root.mkdir()
    monkeypatch.chdir(tmp_path)
    assert cli.main(["run", str(path), "-q", "--write-root", str(root), "--max-steps", "50"]) != 0
    md = json.loads((tmp_path / "runs" / "wr" / "metadata.json").read_text())
    assert md["status"] == "interrupted" and md["write_root"] == str(root.resolve())
    assert cli.main(["resume", str(tmp_path / "runs" / "wr"), "-q"]) == 0
    assert (root / "states" / "end.npz").is_file()
    assert not (tmp_path / "runs" / "wr" / "states").exists()
