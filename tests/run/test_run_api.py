"""The public face: ``import grainpress as gp`` (lazy exports), ``gp.simulate`` bitwise equal
to ``gp.run`` and writing no file, and the README's "From Python" block as written."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

import grainpress as gp
from examples_helpers import ROOT, SCENARIOS, reduce
from run_helpers import subprocess_env, to_toml


def reduced(name: str, **output) -> dict:
    d = reduce(tomllib.loads((SCENARIOS / name).read_text(encoding="utf-8")))
    d["run"]["output"].update(report=False, vtk=False, **output)
    return d


def files_under(path: Path) -> list[str]:
    return sorted(str(p.relative_to(path)) for p in path.rglob("*"))


def assert_same_series(a: dict, b: dict) -> None:
    assert list(a) == list(b)
    for k in a:
        assert a[k].dtype == b[k].dtype, k
        assert a[k].tobytes() == b[k].tobytes(), k


# -------------------------------------------------------------- the package's face
def test_import_grainpress_is_light_and_exports_lazily():
    code = ("import sys, grainpress as gp\n"
            "heavy = [m for m in ('grainpress.runner', 'grainpress.scenario', 'grainpress.api', 'grainpress.io',"
            " 'pydantic', 'h5py', 'numba', 'numpy') if m in sys.modules]\n"
            "assert not heavy, heavy\n"
            "assert gp.simulate.__module__ == 'grainpress.api' and 'grainpress.api' in sys.modules\n"
            "print('ok')\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=subprocess_env())
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr


def test_public_names():
    from grainpress import api, errors, runner, scenario
    from grainpress.io import rundir

    assert gp.load_scenario is scenario.load_scenario
    assert gp.run is runner.run and gp.resume is runner.resume
    assert gp.simulate is api.simulate and gp.Result is api.Result
    assert gp.load_run is rundir.load_run
    for name in ("GrainpressError", "ScenarioError", "SimulationError", "RunDirectoryError"):
        assert getattr(gp, name) is getattr(errors, name)
        assert issubclass(getattr(gp, name), gp.GrainpressError)
    assert set(gp.__all__) <= set(dir(gp))
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        gp.nothing  # noqa: B018


# -------------------------------------------------------------- simulate == run
@pytest.mark.parametrize("name", ["dem/deposition.toml", "layer/fig2b_multiple_collisions.toml",
                                  "neohookean/compaction_small.toml", "viscoelastic/square_lattice.toml"],
                         ids=["dem", "layer", "fem-explicit", "fem-implicit"])
def test_simulate_is_bitwise_run_and_writes_nothing(name, tmp_path, monkeypatch):
    d = reduced(name)
    out = d["run"]["output"]  # snapshots and checkpoints in run() must not change what the engine does
    out.update(snapshot_every=2 * out["record_every"], checkpoint_every_steps=3 * out["record_every"] + 1)
    gp.run(d, tmp_path / "run")
    ran = gp.load_run(tmp_path / "run")
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    res = gp.simulate(d)
    assert files_under(cwd) == []  # not a file, not a directory
    assert res.status == "complete" and res.engine.finished and res.step == ran.metadata["steps"]
    assert len(res.series["step"]) > 2
    assert_same_series(ran.series, res.series)
    assert json.dumps(res.summary) == json.dumps(ran.summary)
    assert repr(res).startswith(f"Result({d['run']['name']!r}, status='complete'")


def test_simulate_max_steps_and_progress(tmp_path, monkeypatch):
    import io

    from grainpress.runner import Progress

    monkeypatch.chdir(tmp_path)
    d = reduced("layer/fig2b_multiple_collisions.toml")
    (tmp_path / "layer.toml").write_text(to_toml(d), encoding="utf-8")
    stream = io.StringIO()
    part = gp.simulate(str(tmp_path / "layer.toml"), max_steps=40, progress=Progress("x", stream=stream, interval=0.0, tty=False))
    assert part.status == "interrupted" and part.interrupted_by == "max_steps" and part.summary is None
    assert part.step == 40 and part.series["step"].tolist() == list(range(0, 41, 5))
    assert "x: " in stream.getvalue()
    full = gp.simulate(d)
    n = len(part.series["step"])
    assert_same_series(part.series, {k: v[:n] for k, v in full.series.items()})
    assert files_under(tmp_path) == ["layer.toml"]


@pytest.mark.parametrize("what", ["save", "export"])
def test_simulate_refuses_the_files_a_scenario_writes(what, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    d = reduced("lab/oedometer_small.toml")
    if what == "save":
        d["stages"].append({"type": "save", "file": "state.npz"})
        field = r"stages\[2\]\.file"
    else:
        d["specimen"]["export"] = "packing.xyzr"
        field = r"specimen\.export"
    with pytest.raises(gp.ScenarioError, match=field + r".*simulate\(\) runs in memory and writes no files.*grainpress\.run"):
        gp.simulate(d)
    assert files_under(tmp_path) == []


# -------------------------------------------------------------- the README
def readme_python_block() -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    m = re.search(r"From Python[^\n]*\n+```python\n(.*?)```", text, re.S)
    assert m, "README.md: no ```python block after 'From Python'"
    return m.group(1)


def test_readme_python_block_runs_as_written(tmp_path, monkeypatch, capsys):
    """The block itself, with the scenario it loads reduced to a few seconds (40 spheres)."""
    block = readme_python_block()
    path = re.search(r'load_scenario\("([^"]+)"\)', block).group(1)
    small = reduce(tomllib.loads((ROOT / path).read_text(encoding="utf-8")))
    small["run"]["output"].update(report=False, vtk=False)
    count = small["specimen"]["count"]
    (tmp_path / Path(path).name).write_text(to_toml(small), encoding="utf-8")
    block = block.replace(f'"{path}"', repr(str(tmp_path / Path(path).name)))
    block, n = re.subn(r"(\.specimen\.count = )\d+", rf"\g<1>{count}", block)
    assert n == 1
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(compile(block, "README.md", "exec"), namespace)
    res, run = namespace["res"], namespace["run"]
    assert res.summary["n_particles"] == count and run.status == "complete"
    assert_same_series(run.series, res.series)
    assert res.summary == run.summary
    assert capsys.readouterr().out.strip()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([Path(path).name, "runs"])
