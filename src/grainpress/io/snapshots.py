"""Snapshots in HDF5: one file ``snapshots/snap_<step>.h5`` per snapshot.

Each file holds the snapshot dict of :mod:`grainpress.engine` exactly (nested groups for
``particles``, ``contacts``, ``walls``, ``mesh`` ...), written atomically, so a kill
never leaves a half-written snapshot and a reader can open any file at any time.
"""

from __future__ import annotations

import contextlib
import re
from pathlib import Path
from typing import Any

import h5py

from ..errors import RunDirectoryError
from .atomic import atomic_path
from .h5tree import read_tree, write_tree

_NAME = re.compile(r"^snap_(\d{12})\.h5$")


def snapshot_name(step: int) -> str:
    return f"snap_{step:012d}.h5"


def write_snapshot(directory: str | Path, snapshot: dict[str, Any]) -> Path:
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / snapshot_name(int(snapshot["step"]))
    with atomic_path(path, durable=False) as tmp:
        with h5py.File(tmp, "w", track_order=True) as f:
            f.attrs["time"] = float(snapshot["time"])
            f.attrs["step"] = int(snapshot["step"])
            write_tree(f, snapshot, "snapshot")
    return path


def list_snapshots(directory: str | Path) -> list[tuple[int, Path]]:
    """``(step, path)`` of every snapshot file, in step order."""
    directory = Path(directory)
    if not directory.is_dir():
        return []
    out = []
    for p in directory.iterdir():
        m = _NAME.match(p.name)
        if m:
            out.append((int(m.group(1)), p))
    return sorted(out)


def read_snapshot(path: str | Path) -> dict[str, Any]:
    try:
        with h5py.File(path, "r") as f:
            return read_tree(f)
    except OSError as exc:
        raise RunDirectoryError(f"{path}: snapshot cannot be read ({exc})") from None


def remove_snapshots_after(directory: str | Path, step: int) -> None:
    """Remove snapshot files of steps after ``step`` (a resume rewrites them)."""
    for s, p in list_snapshots(directory):
        if s > step:
            with contextlib.suppress(OSError):
                p.unlink()
