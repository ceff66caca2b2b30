"""Exact checkpoints: everything the next step reads, written atomically.

A checkpoint is one HDF5 file ``checkpoints/ckpt_<step>.h5`` with two groups:
``engine`` (``engine.get_state()``, stored losslessly by :mod:`grainpress.io.h5tree`)
and ``runner`` (the run machinery's own counters: rows written, last record and snapshot
steps, wall time so far).  It is written under a temporary name, fsynced, and renamed
(OpenMM's safesave idea), so a kill at any moment leaves the previous checkpoints intact;
a ``complete`` attribute written last guards against anything else.  Only the last
``keep`` checkpoints are kept.  A checkpoint that cannot be read is skipped with a
warning naming it (:func:`find_latest_checkpoint`).
"""

from __future__ import annotations

import contextlib
import re
import time
from pathlib import Path
from typing import Any

import h5py

from ..errors import RunDirectoryError
from ..log import get_logger
from .atomic import atomic_path, remove_stale_temporaries
from .h5tree import read_tree, write_tree

log = get_logger("checkpoint")

FORMAT = "grainpress-checkpoint"
FORMAT_VERSION = 1
_NAME = re.compile(r"^ckpt_(\d{12})\.h5$")


def checkpoint_name(step: int) -> str:
    return f"ckpt_{step:012d}.h5"


def list_checkpoints(directory: str | Path) -> list[tuple[int, Path]]:
    """``(step, path)`` of the complete-named checkpoints, oldest first."""
    directory = Path(directory)
    if not directory.is_dir():
        return []
    found = []
    for p in directory.iterdir():
        m = _NAME.match(p.name)
        if m:
            found.append((int(m.group(1)), p))
    return sorted(found)


def write_checkpoint(directory: str | Path, step: int, engine_state: dict[str, Any],
                     runner_state: dict[str, Any], keep: int = 3) -> Path:
    """Write one checkpoint atomically and keep only the newest ``keep``."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / checkpoint_name(step)
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w", track_order=True) as f:
            f.attrs["format"] = FORMAT
            f.attrs["format_version"] = FORMAT_VERSION
            f.attrs["step"] = int(step)
            f.attrs["written_at"] = time.time()
            write_tree(f.create_group("engine", track_order=True), engine_state, "engine")
            write_tree(f.create_group("runner", track_order=True), runner_state, "runner")
            f.attrs["complete"] = True
    prune_checkpoints(directory, keep)
    return path


def prune_checkpoints(directory: Path, keep: int) -> None:
    """Remove all but the newest ``keep`` checkpoints and stale temporary files."""
    remove_stale_temporaries(directory)
    if keep <= 0:
        return
    for _, p in list_checkpoints(directory)[:-keep]:
        with contextlib.suppress(OSError):
            p.unlink()


def read_checkpoint(path: str | Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """``(engine_state, runner_state)`` of one checkpoint file."""
    path = Path(path)
    try:
        with h5py.File(path, "r") as f:
            if f.attrs.get("format") != FORMAT or not f.attrs.get("complete", False):
                raise RunDirectoryError(f"{path}: not a complete grainpress checkpoint")
            return read_tree(f["engine"]), read_tree(f["runner"])
    except RunDirectoryError:
        raise
    except (OSError, KeyError, ValueError) as exc:
        raise RunDirectoryError(f"{path}: checkpoint cannot be read ({exc})") from None


def find_latest_checkpoint(directory: str | Path) -> tuple[tuple[Path, dict[str, Any], dict[str, Any]] | None,
                                                         list[Path]]:
    """``(found, skipped)``: the newest checkpoint that reads back completely as
    ``(path, engine_state, runner_state)`` (None when none does), and the newer files that
    could not be read, newest first.

    A damaged file (a disk fault or a copy cut short; a kill cannot do it) is skipped in
    favour of the one before it, with a warning on the ``grainpress`` logger naming it and
    why.  ``found is None and skipped`` means that every checkpoint is unreadable.
    """
    skipped: list[Path] = []
    for _, path in reversed(list_checkpoints(directory)):
        try:
            engine_state, runner_state = read_checkpoint(path)
        except RunDirectoryError as exc:
            log.warning("skipping checkpoint %s: %s", path, str(exc).removeprefix(f"{path}: "))
            skipped.append(path)
            continue
        return (path, engine_state, runner_state), skipped
    return None, skipped


def load_latest_checkpoint(directory: str | Path) -> tuple[Path, dict[str, Any], dict[str, Any]] | None:
    """The newest checkpoint that reads back completely, or None when none does
    (:func:`find_latest_checkpoint` without the list of skipped files)."""
    return find_latest_checkpoint(directory)[0]
