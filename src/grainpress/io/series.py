"""The time series of a run in HDF5, appendable and readable while the run goes on.

``series.h5`` holds one group ``series`` with one 1-D chunked, unlimited dataset per
column (``step`` int64, everything else float64) and the column order in the group's
``columns`` attribute.  The writer uses HDF5's single-writer/multiple-reader mode
(SWMR): rows are appended in batches and flushed (at most ``flush_rows`` rows or
``flush_seconds`` seconds late, and always before a checkpoint), and any other process
or handle may open the file with :func:`read_series` at any time and see a consistent
prefix of the rows.  SWMR also keeps the file openable after a SIGKILL.

A column that first appears after the first row is added by leaving SWMR mode briefly
(SWMR forbids new datasets); its earlier rows are NaN, as are the rows where an engine
does not report a column.

On resume the series is cut back to the rows of the checkpoint by
:func:`truncate_series` (read, rewrite under a temporary name, rename), so that the
resumed run appends exactly the rows the uninterrupted run would have.
"""

from __future__ import annotations

import contextlib
import csv
import math
import time
from collections.abc import Mapping
from pathlib import Path

import h5py
import numpy as np

from ..errors import RunDirectoryError, SimulationError
from .atomic import atomic_path

GROUP = "series"
CHUNK = 1024


def _dtype(name: str):
    return np.int64 if name == "step" else np.float64


class SeriesWriter:
    """Append rows (dicts of scalars) to ``series.h5``."""

    def __init__(self, path: str | Path, flush_rows: int = 256, flush_seconds: float = 1.0):
        self.path = Path(path)
        self.flush_rows = flush_rows
        self.flush_seconds = flush_seconds
        self._buffer: list[dict[str, float]] = []
        self._last_flush = time.monotonic()
        if self.path.exists():
            self._file = h5py.File(self.path, "a", libver="latest")
            group = self._file[GROUP]
            self.columns = [str(c) for c in group.attrs["columns"]]
            self.n_rows = int(group["step"].shape[0]) if "step" in group else 0
        else:
            self._file = h5py.File(self.path, "w", libver="latest")
            group = self._file.create_group(GROUP)
            self.columns = []
            group.attrs["columns"] = np.array([], dtype=h5py.string_dtype())
            self.n_rows = 0
        self._file.swmr_mode = True

    # rows -------------------------------------------------------------------------
    def append(self, row: Mapping[str, float]) -> None:
        """Queue one row; written at the next flush."""
        clean: dict[str, float] = {}
        for key, value in row.items():
            try:
                clean[str(key)] = int(value) if key == "step" else float(value)
            except (TypeError, ValueError):
                raise SimulationError(f"time-series column {key!r}: value {value!r} is not a number") from None
        self._buffer.append(clean)
        if len(self._buffer) >= self.flush_rows or time.monotonic() - self._last_flush >= self.flush_seconds:
            self.flush()

    @property
    def rows_written(self) -> int:
        """Rows in the file plus rows still in the buffer."""
        return self.n_rows + len(self._buffer)

    def flush(self) -> None:
        """Write the queued rows and make them visible to readers."""
        self._last_flush = time.monotonic()
        if not self._buffer:
            return
        rows, self._buffer = self._buffer, []
        new = [k for r in rows for k in r if k not in self.columns]
        if new:
            self._add_columns(list(dict.fromkeys(new)))
        group = self._file[GROUP]
        k = len(rows)
        for name in self.columns:
            ds = group[name]
            fill = 0 if name == "step" else math.nan
            values = np.array([r.get(name, fill) for r in rows], dtype=_dtype(name))
            ds.resize((self.n_rows + k,))
            ds[self.n_rows:] = values
            ds.flush()
        self.n_rows += k
        self._file.flush()

    def _add_columns(self, names: list[str]) -> None:
        self._file.close()
        with h5py.File(self.path, "a", libver="latest") as f:
            group = f[GROUP]
            for name in names:
                data = np.full(self.n_rows, math.nan) if name != "step" else np.zeros(self.n_rows, np.int64)
                group.create_dataset(name, data=data.astype(_dtype(name)), maxshape=(None,),
                                     chunks=(CHUNK,), dtype=_dtype(name))
            self.columns = self.columns + names
            group.attrs["columns"] = np.array(self.columns, dtype=h5py.string_dtype())
        self._file = h5py.File(self.path, "a", libver="latest")
        self._file.swmr_mode = True

    def close(self) -> None:
        if self._file:
            with contextlib.suppress(Exception):
                self.flush()
            self._file.close()
            self._file = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _open_for_reading(path: Path) -> h5py.File:
    try:
        return h5py.File(path, "r", swmr=True, libver="latest")
    except OSError:
        pass
    try:
        return h5py.File(path, "r", locking=False)
    except OSError as exc:
        raise RunDirectoryError(f"{path}: time series cannot be opened ({exc})") from None


def read_series(path: str | Path, n_rows: int | None = None) -> dict[str, np.ndarray]:
    """All columns of ``series.h5`` (or its first ``n_rows``), as ``{name: array}``.

    Safe while a run is writing the file.  Columns are cut to the shortest length seen,
    so a reader that catches a batch half-written gets a consistent prefix.
    """
    path = Path(path)
    if not path.is_file():
        raise RunDirectoryError(f"{path}: no time series (series.h5 missing)")
    with _open_for_reading(path) as f:
        if GROUP not in f:
            return {}
        group = f[GROUP]
        columns = [c.decode() if isinstance(c, bytes) else str(c) for c in group.attrs.get("columns", [])]
        data = {}
        for name in columns:
            ds = group[name]
            with contextlib.suppress(AttributeError):
                ds.refresh()
            data[name] = ds[...]
    if data:
        n = min(len(v) for v in data.values())
        if n_rows is not None:
            if n_rows > n:
                raise RunDirectoryError(f"{path}: has {n} rows, the checkpoint expects {n_rows}")
            n = n_rows
        data = {k: v[:n] for k, v in data.items()}
    return data


def write_series_file(path: str | Path, data: Mapping[str, np.ndarray]) -> None:
    """Write a whole series to a fresh ``series.h5`` atomically (same layout as the writer)."""
    path = Path(path)
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w", libver="latest") as f:
            group = f.create_group(GROUP)
            for name, values in data.items():
                group.create_dataset(name, data=np.asarray(values, dtype=_dtype(name)), maxshape=(None,),
                                     chunks=(CHUNK,))
            group.attrs["columns"] = np.array(list(data), dtype=h5py.string_dtype())


def truncate_series(path: str | Path, n_rows: int) -> None:
    """Cut ``series.h5`` back to its first ``n_rows`` rows (used by resume)."""
    path = Path(path)
    if not path.exists():
        if n_rows:
            raise RunDirectoryError(f"{path}: missing, but the checkpoint expects {n_rows} rows")
        return
    write_series_file(path, read_series(path, n_rows))


def write_series_csv(path: str | Path, data: Mapping[str, np.ndarray]) -> None:
    """The series as CSV (header row of column names; floats in round-trip repr)."""
    path = Path(path)
    names = list(data)
    n = min((len(v) for v in data.values()), default=0)
    with atomic_path(path, durable=False) as tmp:
        with open(tmp, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(names)
            cols = [np.asarray(data[k]).tolist() for k in names]
            for i in range(n):
                w.writerow([repr(c[i]) if isinstance(c[i], float) else c[i] for c in cols])


def read_series_csv(path: str | Path) -> dict[str, np.ndarray]:
    """Read back :func:`write_series_csv` output."""
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        return {}
    names, body = rows[0], rows[1:]
    return {n: np.array([r[i] for r in body], dtype=_dtype(n)) for i, n in enumerate(names)}
