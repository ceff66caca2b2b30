"""The time series of a run in HDF5, appendable and readable while the run goes on.

``series.h5`` holds one group ``series`` with one 1-D chunked, unlimited dataset per
column (``step`` int64, everything else float64) and the column order in the group's
``columns`` attribute.

The writer keeps the file *closed* between flushes: rows are buffered and appended in
batches (at most ``flush_seconds`` late, and always before a checkpoint), each batch by
open, append, close.  So at almost any moment, during a run and after a ``kill -9``,
``series.h5`` is an ordinary closed HDF5 file that ``h5py.File(path, "r")`` opens.  The
append itself (milliseconds per flush) runs in HDF5's single-writer/multiple-reader mode
(SWMR), so that a reader opening the file in the middle of it with ``swmr=True`` sees a
consistent prefix of the rows, and a kill that lands inside it leaves a file that opens
with ``swmr=True`` (a plain open then says "file is already open for write ... h5clear";
``h5clear -s series.h5`` clears that, and ``grainpress resume`` rewrites the file).
:func:`read_series` (also :func:`grainpress.io.load_series`) handles every case: it opens
with ``swmr=True``, retries briefly while a batch is being appended, and cuts the columns
to a common length.  The writer opens the file without HDF5 file locking, so a reader
that keeps the file open (a notebook) never stops the run.

A column that first appears after the first row is created in the same append (outside
SWMR mode, which forbids new datasets); its earlier rows are NaN, as are the rows where an
engine does not report a column.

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
from typing import Any

import h5py
import numpy as np

from ..errors import RunDirectoryError, SimulationError
from .atomic import atomic_path

GROUP = "series"
CHUNK = 1024


def _dtype(name: str):
    return np.int64 if name == "step" else np.float64


def series_row(row: Mapping[str, Any]) -> dict[str, float]:
    """One time-series row as stored: ``step`` an int, every other column a float
    (a value that is not a number is a SimulationError naming the column)."""
    clean: dict[str, float] = {}
    for key, value in row.items():
        try:
            clean[str(key)] = int(value) if key == "step" else float(value)
        except (TypeError, ValueError):
            raise SimulationError(f"time-series column {key!r}: value {value!r} is not a number") from None
    return clean


class SeriesWriter:
    """Append rows (dicts of scalars) to ``series.h5``, closing the file between flushes."""

    def __init__(self, path: str | Path, flush_rows: int = 4096, flush_seconds: float = 1.0):
        self.path = Path(path)
        self.flush_rows = flush_rows
        self.flush_seconds = flush_seconds
        self._buffer: list[dict[str, float]] = []
        self._last_flush = time.monotonic()
        self._closed = False
        if self.path.exists():
            with _open_for_append(self.path) as f:
                group = f[GROUP]
                self.columns = [_name(c) for c in group.attrs["columns"]]
                self.n_rows = int(group["step"].shape[0]) if "step" in group else 0
        else:
            with h5py.File(self.path, "w", libver="latest", locking=False) as f:
                group = f.create_group(GROUP)
                group.attrs["columns"] = np.array([], dtype=h5py.string_dtype())
            self.columns = []
            self.n_rows = 0

    # rows -------------------------------------------------------------------------
    def append(self, row: Mapping[str, float]) -> None:
        """Queue one row; written at the next flush."""
        self._buffer.append(series_row(row))
        if len(self._buffer) >= self.flush_rows or time.monotonic() - self._last_flush >= self.flush_seconds:
            self.flush()

    @property
    def rows_written(self) -> int:
        """Rows in the file plus rows still in the buffer."""
        return self.n_rows + len(self._buffer)

    def flush(self) -> None:
        """Append the queued rows (open, append, close) and so make them visible to readers."""
        self._last_flush = time.monotonic()
        if not self._buffer:
            return
        if self._closed:
            raise SimulationError(f"{self.path}: the series writer is closed")
        rows = self._buffer
        new = list(dict.fromkeys(k for r in rows for k in r if k not in self.columns))
        k = len(rows)
        with _open_for_append(self.path) as f:
            group = f[GROUP]
            if new:  # new datasets: before SWMR mode, which forbids them
                for name in new:
                    data = np.full(self.n_rows, math.nan) if name != "step" else np.zeros(self.n_rows, np.int64)
                    group.create_dataset(name, data=data.astype(_dtype(name)), maxshape=(None,),
                                         chunks=(CHUNK,), dtype=_dtype(name))
                group.attrs["columns"] = np.array(self.columns + new, dtype=h5py.string_dtype())
                f.flush()
            f.swmr_mode = True
            for name in self.columns + new:
                ds = group[name]
                fill = 0 if name == "step" else math.nan
                values = np.array([r.get(name, fill) for r in rows], dtype=_dtype(name))
                ds.resize((self.n_rows + k,))
                ds[self.n_rows:] = values
                ds.flush()
        self.columns = self.columns + new
        self.n_rows += k
        self._buffer = []

    def close(self) -> None:
        """Write what is queued; the file is closed already (it is only open inside a flush)."""
        if not self._closed:
            try:
                self.flush()
            finally:
                self._closed = True

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _name(c) -> str:
    return c.decode() if isinstance(c, bytes) else str(c)


def _open_for_append(path: Path) -> h5py.File:
    """The writer's handle: no HDF5 file locking, so that a reader holding the file open
    (plainly or with ``swmr=True``) does not stop the run; one writer per run directory is
    guaranteed by the run machinery."""
    try:
        return h5py.File(path, "a", libver="latest", locking=False)
    except OSError as exc:
        raise SimulationError(f"{path}: time series cannot be opened for writing ({exc}); if a kill left it "
                              f"flagged as open, `h5clear -s {path}` clears it") from None


def _open_for_reading(path: Path) -> h5py.File:
    """Open for reading whatever the file's state: closed (the usual case), in the middle of
    an append (SWMR), or left flagged as open by a kill inside an append (SWMR again)."""
    last = None
    for attempt in range(40):  # an append takes milliseconds; new columns are created outside SWMR
        for kwargs in ({"swmr": True, "libver": "latest"}, {}, {"locking": False}):
            try:
                return h5py.File(path, "r", **kwargs)
            except OSError as exc:
                last = exc
        time.sleep(0.05)
    raise RunDirectoryError(f"{path}: time series cannot be opened ({last})") from None


def read_series(path: str | Path, n_rows: int | None = None) -> dict[str, np.ndarray]:
    """All columns of ``series.h5`` (or its first ``n_rows``), as ``{name: array}``.

    Safe while a run is writing the file and after the run was killed (see the module
    docstring).  Columns are cut to the shortest length seen, so a reader that catches a
    batch half-written gets a consistent prefix.
    """
    path = Path(path)
    if not path.is_file():
        raise RunDirectoryError(f"{path}: no time series (series.h5 missing)")
    for attempt in range(20):
        try:
            data = _read_columns(path)
            break
        except (KeyError, RuntimeError, OSError, ValueError):  # caught in the middle of an append
            if attempt == 19:
                raise RunDirectoryError(f"{path}: time series cannot be read") from None
            time.sleep(0.05)
    if data:
        n = min(len(v) for v in data.values())
        if n_rows is not None:
            if n_rows > n:
                raise RunDirectoryError(f"{path}: has {n} rows, the checkpoint expects {n_rows}")
            n = n_rows
        data = {k: v[:n] for k, v in data.items()}
    return data


def _read_columns(path: Path) -> dict[str, np.ndarray]:
    with _open_for_reading(path) as f:
        if GROUP not in f:
            return {}
        group = f[GROUP]
        columns = [_name(c) for c in group.attrs.get("columns", [])]
        data = {}
        for name in columns:
            ds = group[name]
            with contextlib.suppress(AttributeError):
                ds.refresh()
            data[name] = ds[...]
    return data


def load_series(path: str | Path) -> dict[str, np.ndarray]:
    """The time series of a run directory (or of a ``series.h5`` file) as ``{column: array}``:
    :func:`read_series`, which opens the file during a run, after a clean end and after a
    ``kill -9`` alike.  Exported as ``grainpress.io.load_series``."""
    path = Path(path)
    return read_series(path / "series.h5" if path.is_dir() else path)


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
