"""Exact restart through the runner for every registered engine kind (slow: real engines).

For each kind in ``scenario.KINDS`` with an example under ``scenarios/<kind>/``, the first
example runs once uninterrupted and once stopped half-way (``max_steps``) and resumed; the
series, the snapshots and the summary must agree bit for bit.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from grainpress import runner
from grainpress import scenario as sc
from grainpress.io import load_run

ROOT = Path(__file__).resolve().parents[2]


def _example(kind):
    # down-scaled examples first: a full-size study scenario can take hours
    paths = sorted((ROOT / "scenarios" / kind).glob("*.toml"), key=lambda p: ("small" not in p.stem, p.name))
    for path in paths:
        data = tomllib.loads(path.read_text())
        if data.get("kind") == kind:
            return data
    return None


@pytest.mark.slow
@pytest.mark.parametrize("kind", sorted(sc.KINDS))
def test_engine_resume_is_bitwise_identical(tmp_path, kind):
    data = _example(kind)
    if data is None:
        pytest.skip(f"no example scenario under scenarios/{kind}/")
    data.setdefault("run", {}).setdefault("output", {}).update(vtk=False, report=False)
    full = runner.run(data, tmp_path / "full")
    half = max(1, full.step // 2)
    part = runner.run(data, tmp_path / "part", max_steps=half)
    assert part.status == "interrupted" and part.step == half
    runner.resume(tmp_path / "part")
    a, b = load_run(tmp_path / "full"), load_run(tmp_path / "part")
    assert list(a.series) == list(b.series)
    for k in a.series:
        assert a.series[k].tobytes() == b.series[k].tobytes(), k
    assert a.snapshot_steps == b.snapshot_steps
    assert a.summary == b.summary
