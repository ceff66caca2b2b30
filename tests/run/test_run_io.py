"""HDF5 trees, checkpoints, the SWMR series, CSV and text formats."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from run_helpers import SRC, subprocess_env
from grainpress.errors import RunDirectoryError
from grainpress.io import checkpoint as ck
from grainpress.io.h5tree import read_tree, write_tree
from grainpress.io.series import (SeriesWriter, read_series, read_series_csv, truncate_series,
                                  write_series_csv)
from grainpress.io.text import PackingFileError, read_lammps_dump, read_xyzr, write_lammps_dump, write_xyzr


def _same(a, b) -> bool:
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, np.ndarray):
        return (isinstance(b, np.ndarray) and a.dtype == b.dtype and a.shape == b.shape
                and a.tobytes() == b.tobytes())
    return type(a) is type(b) and (a == b or (isinstance(a, float) and np.isnan(a) and np.isnan(b)))


def test_tree_round_trip_keeps_types_and_bits(tmp_path):
    rng = np.random.default_rng(1)
    x = rng.standard_normal((5, 3))
    gen_state = json.dumps(rng.bit_generator.state)  # 128-bit ints inside a JSON string
    data = {"x": x, "empty": np.zeros((0, 3)), "ids": np.arange(4, dtype=np.int32),
            "flags": np.array([True, False]), "scalar0d": np.array(2.5), "i": 7, "f": 0.1 + 0.2, "nan": float("nan"),
            "b": True, "s": "stage-2 ü", "big": 2**100, "neg": -(2**70), "none": None, "raw": b"\x00\x01",
            "names": np.array(["plane", "cylinder"]), "lst": [1.0, 2.0], "rng": gen_state,
            "np_i": np.int64(3), "np_f": np.float32(1.5),
            "nested": {"deeper": {"a": np.ones(2)}, "k": 1}}
    with h5py.File(tmp_path / "t.h5", "w", track_order=True) as f:
        write_tree(f, data)
    with h5py.File(tmp_path / "t.h5", "r") as f:
        back = read_tree(f)
    assert _same(data, back)
    assert list(back) == list(data) and list(back["nested"]) == ["deeper", "k"]  # order kept
    restored = np.random.default_rng()
    restored.bit_generator.state = json.loads(back["rng"])
    assert restored.random() == rng.random()


def test_tree_rejects_objects(tmp_path):
    with h5py.File(tmp_path / "t.h5", "w") as f, pytest.raises(TypeError, match="obj"):
        write_tree(f, {"obj": object()})


def test_checkpoints_keep_last_k_and_skip_damaged(tmp_path):
    d = tmp_path / "checkpoints"
    for step in (10, 20, 30, 40):
        ck.write_checkpoint(d, step, {"x": np.full(3, step, float)}, {"step": step}, keep=3)
    assert [s for s, _ in ck.list_checkpoints(d)] == [20, 30, 40]
    # a damaged newest file (not produced by a kill, which the rename rules out) is skipped
    (d / ck.checkpoint_name(40)).write_bytes(b"garbage")
    path, engine_state, runner_state = ck.load_latest_checkpoint(d)
    assert runner_state["step"] == 30 and engine_state["x"][0] == 30.0
    with pytest.raises(RunDirectoryError):
        ck.read_checkpoint(d / ck.checkpoint_name(40))
    assert ck.load_latest_checkpoint(tmp_path / "none") is None


def test_checkpoint_write_failure_leaves_previous(tmp_path):
    d = tmp_path / "c"
    ck.write_checkpoint(d, 1, {"x": 1}, {"step": 1})
    with pytest.raises(TypeError):
        ck.write_checkpoint(d, 2, {"bad": object()}, {"step": 2})
    assert [s for s, _ in ck.list_checkpoints(d)] == [1]
    assert not [p for p in d.iterdir() if "tmp" in p.name]


def test_series_append_new_columns_truncate_and_csv(tmp_path):
    path = tmp_path / "series.h5"
    w = SeriesWriter(path, flush_rows=2)
    for i in range(5):
        row = {"step": i * 10, "time": i * 0.1, "a": float(i)}
        if i >= 3:
            row["b"] = 2.0 * i  # appears late: earlier rows are NaN
        w.append(row)
    w.close()
    s = read_series(path)
    assert list(s) == ["step", "time", "a", "b"]
    assert s["step"].dtype == np.int64 and s["step"].tolist() == [0, 10, 20, 30, 40]
    assert np.isnan(s["b"][:3]).all() and s["b"][3:].tolist() == [6.0, 8.0]
    truncate_series(path, 2)
    assert read_series(path)["a"].tolist() == [0.0, 1.0]
    w = SeriesWriter(path)
    w.append({"step": 20, "time": 0.2, "a": 2.0, "b": 4.0})
    w.close()
    s = read_series(path)
    assert s["a"].tolist() == [0.0, 1.0, 2.0]
    write_series_csv(tmp_path / "s.csv", s)
    back = read_series_csv(tmp_path / "s.csv")
    for k in s:
        assert back[k].tobytes() == s[k].tobytes()
    with pytest.raises(RunDirectoryError):
        read_series(path, n_rows=10)


READER = r"""
import sys, time, h5py
sys.path.insert(0, sys.argv[2])
from grainpress.io.series import read_series
seen = []
deadline = time.time() + 20
while time.time() < deadline:
    s = read_series(sys.argv[1])
    n = len(s.get("step", []))
    assert all(int(s["step"][i]) == i for i in range(n)), "rows out of order"
    assert all(float(s["value"][i]) == i * 0.5 for i in range(n)), "torn row"
    seen.append(n)
    if n >= 400:
        break
    time.sleep(0.01)
print(len(seen), len(set(seen)), seen[-1])
"""


def test_series_readable_by_another_process_while_writing(tmp_path):
    path = tmp_path / "series.h5"
    w = SeriesWriter(path, flush_rows=10, flush_seconds=0.0)
    w.append({"step": 0, "value": 0.0})
    w.flush()
    reader = subprocess.Popen([sys.executable, "-c", READER, str(path), str(SRC)], env=subprocess_env(),
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        for i in range(1, 400):
            w.append({"step": i, "value": i * 0.5})
            time.sleep(0.002)
        w.close()
        out, err = reader.communicate(timeout=60)
    finally:
        if reader.poll() is None:
            reader.kill()
    assert reader.returncode == 0, err
    polls, distinct, last = map(int, out.split())
    assert last == 400
    assert distinct >= 3, "the reader should have seen the series grow while it was written"
    # and another handle in this process too
    assert len(read_series(path)["step"]) == 400


def test_xyzr_round_trip_and_errors(tmp_path):
    rng = np.random.default_rng(0)
    pos, rad = rng.random((7, 3)), rng.random(7) + 0.1
    write_xyzr(tmp_path / "p.xyzr", pos, rad, comment="test packing")
    p2, r2 = read_xyzr(tmp_path / "p.xyzr")
    assert p2.tobytes() == pos.tobytes() and r2.tobytes() == rad.tobytes()
    (tmp_path / "bad.xyzr").write_text("# c\n0 0 0 1\n1 2 x 1\n")
    with pytest.raises(PackingFileError, match=r"bad.xyzr line 3: expected 4 numbers"):
        read_xyzr(tmp_path / "bad.xyzr")
    (tmp_path / "neg.xyzr").write_text("0 0 0 -1\n")
    with pytest.raises(PackingFileError, match=r"neg.xyzr line 1: .*r finite and > 0"):
        read_xyzr(tmp_path / "neg.xyzr")
    (tmp_path / "few.xyzr").write_text("0 0 0\n")
    with pytest.raises(PackingFileError, match="expected 4"):
        read_xyzr(tmp_path / "few.xyzr")
    # the same reader as a scenario's packing file: non-finite values, no rows, binary refused
    (tmp_path / "inf.xyzr").write_text("0 0 0 1\n0 inf 0 1\n")
    with pytest.raises(PackingFileError, match=r"inf.xyzr line 2: .*finite"):
        read_xyzr(tmp_path / "inf.xyzr")
    (tmp_path / "empty.xyzr").write_text("# only a comment\n\n")
    with pytest.raises(PackingFileError, match="no 'x y z r' rows"):
        read_xyzr(tmp_path / "empty.xyzr")
    (tmp_path / "bin.xyzr").write_bytes(b"0 0 0 1\n\xff\xfe\n")
    with pytest.raises(PackingFileError, match=r"bin.xyzr line 2: not text"):
        read_xyzr(tmp_path / "bin.xyzr")
    with pytest.raises(PackingFileError, match="does not exist"):
        read_xyzr(tmp_path / "missing.xyzr")


def test_lammps_dump_round_trip(tmp_path):
    rng = np.random.default_rng(2)
    n = 6
    snaps = [{"kind": "dem", "time": 0.1 * k, "step": 100 * k,
              "particles": {"position": rng.random((n, 3)), "radius": rng.random(n), "velocity": rng.random((n, 3)),
                            "angular_velocity": rng.random((n, 3)), "force": rng.random((n, 3)),
                            "mass": rng.random(n), "material": np.array([0, 1, 0, 1, 0, 2]), "id": np.arange(n)},
              "cell": {"origin": np.zeros(3), "size": np.array([1.0, 2.0, 3.0])}} for k in range(2)]
    write_lammps_dump(tmp_path / "d.lammpstrj", snaps)
    frames = read_lammps_dump(tmp_path / "d.lammpstrj")
    assert len(frames) == 2
    for f, s in zip(frames, snaps):
        p = s["particles"]
        assert f["timestep"] == s["step"] and f["time"] == s["time"] and f["bounds"] == "pp pp pp"
        assert f["box"].tolist() == [[0.0, 1.0], [0.0, 2.0], [0.0, 3.0]]
        assert f["id"].tolist() == (p["id"] + 1).tolist() and f["type"].tolist() == (p["material"] + 1).tolist()
        assert np.array_equal(np.column_stack([f["x"], f["y"], f["z"]]), p["position"])
        assert np.array_equal(f["radius"], p["radius"]) and np.array_equal(f["omegaz"], p["angular_velocity"][:, 2])
    (tmp_path / "bad.dump").write_text("ITEM: TIMESTEP\nnot-an-int\n")
    with pytest.raises(PackingFileError, match="bad.dump"):
        read_lammps_dump(tmp_path / "bad.dump")


def test_lammps_reads_peer_dump_format(tmp_path):
    """The format LAMMPS' ``write_dump all custom f.dump x y z radius`` writes (peer decks)."""
    text = ("ITEM: TIMESTEP\n60000\nITEM: NUMBER OF ATOMS\n2\nITEM: BOX BOUNDS pp pp pp\n"
            "0.0 1.0\n0.0 1.0\n0.0 1.0\nITEM: ATOMS x y z radius\n0.1 0.2 0.3 0.05\n0.5 0.5 0.5 0.05\n")
    (tmp_path / "packing.dump").write_text(text)
    (frame,) = read_lammps_dump(tmp_path / "packing.dump")
    assert frame["timestep"] == 60000 and frame["radius"].tolist() == [0.05, 0.05] and frame["z"][0] == 0.3
