"""One self-describing directory per run, and the Python API that loads it back.

Layout: see :mod:`grainpress.io`.  :class:`RunDir` knows the file names and the
metadata; :func:`prepare_run_dir` creates a fresh one (refusing to overwrite a run
unless ``force``, and never touching files that grainpress did not write);
:func:`load_run` gives a :class:`Run` with the scenario object, the series as a dict of
arrays, the snapshots in the layout of :mod:`grainpress.engine`, and the summary.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import math
import os
import platform
import re
import socket
from collections.abc import Iterator
from functools import cached_property
from pathlib import Path
from typing import Any

from .._version import __version__
from ..errors import RunDirectoryError
from .atomic import remove_stale_temporaries, write_text_atomic
from .checkpoint import list_checkpoints
from .series import read_series
from .snapshots import list_snapshots, read_snapshot

STATUSES = ("running", "complete", "failed", "interrupted")
_OUR_FILES = ("scenario.json", "scenario.toml", "metadata.json", "series.h5", "series.csv",
              "summary.json", "report.md", "series.png")
_OUR_PATTERNS = {"snapshots": re.compile(r"^snap_\d{12}\.h5$"),
                 "vtk": re.compile(r"^(particles|contacts|bonds|walls|cell|mesh)(_\d{12}\.vtu|\.pvd)$"),
                 "checkpoints": re.compile(r"^ckpt_\d{12}\.h5$")}


def _finite_or_none(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite_or_none(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite_or_none(v) for v in value]
    return value


def dumps_strict(data: Any, **kwargs: Any) -> str:
    """JSON that every strict parser reads: NaN and infinities become ``null``
    (``json.dumps(..., allow_nan=False)`` after the conversion)."""
    return json.dumps(_finite_or_none(data), allow_nan=False, **kwargs)


def loads_strict(text: str) -> Any:
    """``json.loads`` that refuses ``NaN``, ``Infinity`` and ``-Infinity`` (which Python's
    parser accepts by default and strict JSON readers do not)."""
    def refuse(name: str):
        raise ValueError(f"not strict JSON: {name}")

    return json.loads(text, parse_constant=refuse)


def now_iso() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def environment_metadata() -> dict[str, Any]:
    """Versions and host: what a reader needs to know where a result came from."""
    import h5py
    import numpy

    try:
        import numba

        numba_version, threads = numba.__version__, int(numba.get_num_threads())
    except ImportError:
        numba_version, threads = None, 1
    return {"grainpress": __version__, "python": platform.python_version(), "numpy": numpy.__version__,
            "numba": numba_version, "h5py": h5py.__version__, "hdf5": h5py.version.hdf5_version,
            "host": socket.gethostname(), "platform": platform.platform(), "pid": os.getpid(),
            "threads": threads}


class RunDir:
    """The files of one run directory."""

    def __init__(self, path: str | Path):
        self.path = Path(path)

    scenario_json = property(lambda self: self.path / "scenario.json")
    scenario_toml = property(lambda self: self.path / "scenario.toml")
    metadata_json = property(lambda self: self.path / "metadata.json")
    series_h5 = property(lambda self: self.path / "series.h5")
    series_csv = property(lambda self: self.path / "series.csv")
    summary_json = property(lambda self: self.path / "summary.json")
    report_md = property(lambda self: self.path / "report.md")
    snapshots_dir = property(lambda self: self.path / "snapshots")
    vtk_dir = property(lambda self: self.path / "vtk")
    checkpoints_dir = property(lambda self: self.path / "checkpoints")

    def is_run(self) -> bool:
        return self.metadata_json.is_file()

    def metadata(self) -> dict[str, Any]:
        if not self.metadata_json.is_file():
            raise RunDirectoryError(f"{self.path}: not a grainpress run directory (no metadata.json)")
        try:
            return json.loads(self.metadata_json.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise RunDirectoryError(f"{self.metadata_json}: cannot be read ({exc})") from None

    def write_metadata(self, metadata: dict[str, Any]) -> None:
        write_text_atomic(self.metadata_json, dumps_strict(metadata, indent=2, sort_keys=False) + "\n")

    def update_metadata(self, **changes: Any) -> dict[str, Any]:
        md = self.metadata()
        md.update(changes)
        self.write_metadata(md)
        return md

    @property
    def status(self) -> str | None:
        return self.metadata().get("status") if self.is_run() else None

    def scenario_dict(self) -> dict[str, Any]:
        try:
            return json.loads(self.scenario_json.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise RunDirectoryError(f"{self.scenario_json}: cannot be read ({exc})") from None

    def summary(self) -> dict[str, Any]:
        if not self.summary_json.is_file():
            return {}
        return json.loads(self.summary_json.read_text(encoding="utf-8"))

    def is_complete(self) -> bool:
        """Status complete and summary.json there.  The runner marks a run complete only
        after its summary, figures and report are written, so a run killed in its report
        phase is not complete (and ``resume`` finishes it)."""
        try:
            return self.is_run() and self.metadata().get("status") == "complete" and self.summary_json.is_file()
        except RunDirectoryError:
            return False

    def live_elsewhere(self) -> int | None:
        """The pid of another live process on this host writing this run, if any."""
        try:
            md = self.metadata()
        except RunDirectoryError:
            return None
        pid = md.get("pid")
        if md.get("status") != "running" or md.get("host") != socket.gethostname() or not pid or pid == os.getpid():
            return None
        try:
            import psutil

            return int(pid) if psutil.pid_exists(int(pid)) and psutil.Process(int(pid)).status() != "zombie" else None
        except Exception:
            return None

    def remove_run_files(self) -> None:
        """Delete what grainpress wrote here (known names only); other files stay."""
        figures = []
        with contextlib.suppress(RunDirectoryError):
            figures = [str(f) for f in self.metadata().get("figures", [])]
        for name in list(_OUR_FILES) + figures:
            p = self.path / name
            if p.parent == self.path and p.is_file():
                p.unlink()
        for sub, pattern in _OUR_PATTERNS.items():
            d = self.path / sub
            if not d.is_dir():
                continue
            remove_stale_temporaries(d)
            for p in d.iterdir():
                if p.is_file() and pattern.match(p.name):
                    p.unlink()
            with contextlib.suppress(OSError):
                d.rmdir()
        remove_stale_temporaries(self.path)


def prepare_run_dir(path: str | Path, scenario: dict[str, Any], source_text: str | None = None,
                    force: bool = False) -> RunDir:
    """Create a fresh run directory for ``scenario`` (its normalized dict).

    Refuses (RunDirectoryError) to overwrite a grainpress run unless ``force``; refuses to
    write into a non-empty directory that is not a grainpress run at all.
    """
    rd = RunDir(path)
    if rd.path.exists() and not rd.path.is_dir():
        raise RunDirectoryError(f"{rd.path}: exists and is not a directory")
    if rd.is_run():
        pid = rd.live_elsewhere()
        if pid is not None:
            raise RunDirectoryError(f"{rd.path}: a run is in progress there (pid {pid}); choose another run directory")
        if not force:
            status = rd.metadata().get("status")
            if status == "complete":
                raise RunDirectoryError(f"{rd.path}: holds a complete run; use --force to overwrite it "
                                        f"or -o to choose another run directory")
            raise RunDirectoryError(f"{rd.path}: holds an unfinished run (status {status}); continue it with "
                                    f"`grainpress resume {rd.path}` or overwrite it with --force")
        rd.remove_run_files()
    elif rd.path.is_dir() and any(rd.path.iterdir()):
        raise RunDirectoryError(f"{rd.path}: exists, is not empty and is not a grainpress run directory; "
                                f"choose another run directory")
    try:
        rd.path.mkdir(parents=True, exist_ok=True)
        for d in (rd.snapshots_dir, rd.checkpoints_dir):
            d.mkdir(exist_ok=True)
        write_text_atomic(rd.scenario_json, dumps_strict(scenario, indent=2) + "\n")
        if source_text is not None:
            write_text_atomic(rd.scenario_toml, source_text)
        run = scenario.get("run", {})
        md = {"format": "grainpress-run", "format_version": 1, "name": run.get("name"),
              "kind": scenario.get("kind"), "seed": run.get("seed"), "status": "running",
              "created": now_iso(), "started": now_iso(), "ended": None, "wall_time_s": 0.0,
              "steps": 0, "time": 0.0, "error": None, "figures": [], "sessions": []}
        md.update(environment_metadata())
        rd.write_metadata(md)
    except OSError as exc:
        raise RunDirectoryError(f"{rd.path}: cannot be written ({exc.strerror or exc})") from None
    return rd


class Run:
    """A run directory loaded back: scenario, series, snapshots, summary, metadata."""

    def __init__(self, path: str | Path):
        self.dir = RunDir(path)
        self.path = self.dir.path
        self.metadata = self.dir.metadata()

    @cached_property
    def scenario_dict(self) -> dict[str, Any]:
        """The normalized scenario as plain data."""
        return self.dir.scenario_dict()

    @cached_property
    def scenario(self):
        """The validated scenario object (its kind must be registered)."""
        from ..scenario import scenario_from_dict

        return scenario_from_dict(self.scenario_dict, source=str(self.dir.scenario_json))

    @property
    def status(self) -> str:
        return self.metadata.get("status")

    @cached_property
    def series(self) -> dict:
        """Time series as ``{column: numpy array}`` (``step``, ``time``, engine columns)."""
        return read_series(self.dir.series_h5)

    @property
    def summary(self) -> dict[str, Any]:
        return self.dir.summary()

    @property
    def snapshot_steps(self) -> list[int]:
        return [s for s, _ in list_snapshots(self.dir.snapshots_dir)]

    def snapshot(self, step: int | None = None) -> dict[str, Any]:
        """The snapshot at ``step`` (default: the last one), in the engine.py layout."""
        files = dict(list_snapshots(self.dir.snapshots_dir))
        if not files:
            raise RunDirectoryError(f"{self.path}: no snapshots")
        if step is None:
            step = max(files)
        if step not in files:
            raise RunDirectoryError(f"{self.path}: no snapshot at step {step}; steps: {sorted(files)}")
        return read_snapshot(files[step])

    def snapshots(self) -> Iterator[dict[str, Any]]:
        for _, p in list_snapshots(self.dir.snapshots_dir):
            yield read_snapshot(p)

    @property
    def checkpoints(self) -> list[tuple[int, Path]]:
        return list_checkpoints(self.dir.checkpoints_dir)

    def __repr__(self) -> str:
        return f"Run({str(self.path)!r}, status={self.status!r})"


def load_run(path: str | Path) -> Run:
    """Load a run directory back (raises RunDirectoryError if it is not one)."""
    return Run(path)


