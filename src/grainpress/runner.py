"""Drive any :class:`~grainpress.engine.Engine` and write its run directory.

Order of work (the engine contract is in :mod:`grainpress.engine`)::

    engine = scenario.build()
    snapshot(0); record(0)
    while not engine.finished:
        stop here on SIGINT / SIGTERM / max_steps / max_wall_seconds:
            flush series, write checkpoint, status "interrupted"
        engine.advance(n)       n = steps to the next record / snapshot / checkpoint
                                step, capped so that one chunk takes ~0.05-0.5 s
        step % record_every == 0        -> row {"step", "time", **engine.record()}
        step % snapshot_every == 0      -> snapshots/snap_<step>.h5 (+ vtk/)
        step % checkpoint_every_steps == 0 or checkpoint_every_seconds elapsed
                                        -> checkpoints/ckpt_<step>.h5 (atomic, last K kept)
    final row, final snapshot, final checkpoint; summary.json, figures, series.csv,
    report.md; and only then status "complete" (a kill before that leaves a run that
    ``resume`` finishes; a complete run whose report is missing gets it back from
    ``resume`` or ``grainpress report``)

Exactness: a checkpoint stores ``engine.get_state()`` and the rows already written;
:func:`resume` builds the engine from ``scenario.json``, restores the newest complete
checkpoint, cuts ``series.h5`` back to that checkpoint's rows, drops snapshots taken
after it, and goes on.  Since the schedule of records and snapshots depends only on the
step number, the resumed run writes the same rows and snapshots bit for bit as a run
that was never stopped (given an engine whose ``advance`` does not depend on how the
steps are chunked, which the contract requires).

Ctrl-C or SIGTERM (in the main thread) sets a flag; the run stops at the end of the
current chunk with a checkpoint.  A second Ctrl-C aborts at once (the previous
checkpoint stays valid).  For a progress fraction and ETA the runner reads
``engine.progress`` (0..1) or else ``engine.total_steps``; the threads recorded in
``metadata.json`` are ``engine.threads_used`` (what the engine's kernels run on).

``summary.json`` is strict JSON: a value that is not finite (NaN, inf) is written as
``null``.  Unreadable checkpoints are skipped with a warning naming each; when every
checkpoint is unreadable :func:`resume` refuses unless ``restart=True``.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from .errors import GrainpressError, RunDirectoryError, SimulationError
from .io.atomic import write_text_atomic
from .io.checkpoint import find_latest_checkpoint, write_checkpoint
from .io.rundir import RunDir, dumps_strict, environment_metadata, now_iso, prepare_run_dir
from .log import get_logger
from .paths import active_write_root
from .io.series import SeriesWriter, read_series, truncate_series, write_series_csv
from .io.snapshots import remove_snapshots_after, write_snapshot
from .io.vtk import remove_vtk_after, snapshot_to_vtk, write_pvd_indexes
from .scenario import Model, load_scenario, normalized, scenario_from_dict
from .threads import apply_threads, current as current_threads

log = get_logger("runner")


@dataclass
class RunResult:
    """How a call to :func:`run` or :func:`resume` ended."""

    run_dir: Path
    status: str  # "complete" or "interrupted"
    step: int
    time: float
    summary: dict[str, Any] | None = None
    interrupted_by: str | None = None
    checkpoint: Path | None = None
    extra: dict[str, Any] = field(default_factory=dict)


# progress -----------------------------------------------------------------------------
def format_duration(seconds: float) -> str:
    if not math.isfinite(seconds) or seconds < 0:
        return "?"
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}"


class Progress:
    """Progress of a run (or a sweep): a bar on a terminal, periodic log lines otherwise.

    On a terminal (the stream, stderr by default, and stdout are both ttys) a ``tqdm`` bar
    with the percentage, the step count and rate, the simulated time and ETA, redrawn at
    most every ``interval`` seconds (0.25 s); log records and messages are written above
    it (a terminal that reports no size gets 100 x 24).  Otherwise (a batch job, a pipe, a file) one plain line every
    ``interval`` seconds (10 s): ``[HH:MM:SS] label: 12,000 steps, t = ..., 3.1e+03
    steps/s,  40.0% ETA 0:00:06, elapsed 0:00:04``.  The fraction comes from the engine
    (``engine.progress`` or ``step / engine.total_steps``); without one, the count and
    rate only.
    """

    def __init__(self, label: str, unit: str = "steps", stream: TextIO | None = None,
                 interval: float | None = None, tty: bool | None = None, total: int | None = None):
        self.label, self.unit, self.total = label, unit, total
        self.stream = stream if stream is not None else sys.stderr
        if tty is None:
            tty = _isatty(self.stream) and (stream is not None or _isatty(sys.stdout))
        self.tty = tty
        self.interval = interval if interval is not None else (0.25 if tty else 10.0)
        self._t0 = self._last = None
        self._count0 = 0
        self._frac0 = None
        self._bar = None

    def start(self, count: int = 0, fraction: float | None = None) -> None:
        self._t0 = self._last = time.monotonic()
        self._count0, self._frac0 = count, fraction
        if self.tty:
            self._open_bar(fraction)

    def _open_bar(self, fraction: float | None) -> None:
        from tqdm import tqdm

        if self._bar is not None:
            self._bar.close()
        if fraction is not None:
            total, initial = _BAR_TICKS, int(round(fraction * _BAR_TICKS))
        else:
            total, initial = None, 0
        # the terminal's size as it changes; a fixed 100 x 24 where it reads as 0 (some
        # pseudo-terminals: tqdm would hide the bar) or cannot be read (no terminal at all)
        try:
            size = os.get_terminal_size(self.stream.fileno())
            dynamic = size.columns > 0 and size.lines > 0
        except (AttributeError, OSError, ValueError):
            dynamic = False
        self._bar = tqdm(total=total, initial=initial, file=self.stream, desc=self.label,
                         bar_format=self._bar_format(total is not None, ""), dynamic_ncols=dynamic,
                         ncols=None if dynamic else 100, nrows=None if dynamic else 24, mininterval=0.0,
                         leave=True, disable=False)

    @staticmethod
    def _bar_format(fraction: bool, text: str) -> str:
        text = text.replace("{", "{{").replace("}", "}}")
        return ("{desc}: {percentage:5.1f}%|{bar}| " if fraction else "{desc}: ") + text

    def text(self, count: int, fraction: float | None = None, extra: str = "", bar: bool = False) -> str:
        """The line (``bar``: its part after the bar, without the label and percentage)."""
        now = time.monotonic()
        if self._t0 is None:
            self.start(count, fraction)
        elapsed = now - self._t0
        rate = (count - self._count0) / elapsed if elapsed > 0 else 0.0
        of = f"/{self.total:,}" if self.total is not None else ""
        parts = [f"{count:,}{of} {self.unit}"] if bar else [f"{self.label}: {count:,}{of} {self.unit}"]
        if extra:
            parts.append(extra)
        parts.append(f"{rate:,.3g} {self.unit}/s")
        if fraction is not None:
            f0 = self._frac0 or 0.0
            eta = elapsed * (1.0 - fraction) / (fraction - f0) if fraction > f0 else math.inf
            parts.append(f"ETA {format_duration(eta)}" if bar else f"{100 * fraction:5.1f}% ETA {format_duration(eta)}")
        if not bar:  # the bar is short of room; the log line has it
            parts.append(f"elapsed {format_duration(elapsed)}")
        return ", ".join(parts)

    def update(self, count: int, fraction: float | None = None, extra: str = "", force: bool = False) -> None:
        now = time.monotonic()
        if self._t0 is None:
            self.start(count, fraction)
        if not force and now - self._last < self.interval:
            return
        self._last = now
        if self.tty:
            if self._bar is None or (fraction is not None) != (self._bar.total is not None):
                self._open_bar(fraction)
            if fraction is not None:
                self._bar.n = int(round(min(max(fraction, 0.0), 1.0) * _BAR_TICKS))
            self._bar.bar_format = self._bar_format(fraction is not None, self.text(count, fraction, extra, bar=True))
            self._bar.refresh()
        else:
            self.stream.write(f"[{time.strftime('%H:%M:%S')}] {self.text(count, fraction, extra)}\n")
            self.stream.flush()

    def message(self, line: str) -> None:
        """A line of its own (above the bar on a terminal)."""
        if self.tty:
            from tqdm import tqdm

            tqdm.write(line, file=self.stream)
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def close(self) -> None:
        """End the bar (it stays on the screen at its last state)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None


_BAR_TICKS = 1000


def _isatty(stream) -> bool:
    isatty = getattr(stream, "isatty", None)
    try:
        return bool(isatty and isatty())
    except (ValueError, OSError):  # a closed stream
        return False


def _fraction(engine: Any) -> float | None:
    value = getattr(engine, "progress", None)
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return min(max(float(value), 0.0), 1.0)
    total = getattr(engine, "total_steps", None)
    if isinstance(total, int) and total > 0:
        return min(engine.step / total, 1.0)
    return None


# signals ------------------------------------------------------------------------------
class _SignalGuard:
    """Turn SIGINT/SIGTERM into a flag while a run goes on (main thread only)."""

    def __init__(self, enabled: bool):
        self.enabled = enabled and threading.current_thread() is threading.main_thread()
        self.received: int | None = None
        self._old: dict[int, Any] = {}

    def _handler(self, signum, frame):
        if self.received is not None and signum == signal.SIGINT:
            raise KeyboardInterrupt
        self.received = signum

    def __enter__(self):
        if self.enabled:
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, self._handler)
        return self

    def __exit__(self, *exc):
        for sig, old in self._old.items():
            signal.signal(sig, old)
        return False

    @property
    def name(self) -> str | None:
        return None if self.received is None else signal.Signals(self.received).name


def _jsonable(value: Any) -> Any:
    import numpy as np

    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    return value


# the driver ---------------------------------------------------------------------------
def advance_chunk(engine: Any, wanted: int, cap: int) -> int:
    """Advance ``engine`` by at most ``wanted`` steps in one call of at most ``cap`` steps,
    and return the next cap: doubled while a call takes under 0.05 s, halved above 0.5 s,
    so that signals, limits and progress are looked at a few times a second whatever the
    engine's speed (chunking does not change results).  An engine that does not move is a
    SimulationError."""
    step = engine.step
    n = max(1, min(wanted, cap))
    t0 = time.monotonic()
    done = engine.advance(n)
    spent = time.monotonic() - t0
    if spent < 0.05:
        cap = min(cap * 2, 1 << 30)
    elif spent > 0.5:
        cap = max(1, cap // 2)
    if engine.step == step and not engine.finished:
        raise SimulationError(f"the {engine.kind} engine made no progress at step {step} "
                              f"(advance({n}) returned {done})")
    return cap


class _Driver:
    def __init__(self, engine: Any, scenario: Model, rd: RunDir, *, keep: int, progress: Progress | None,
                 max_steps: int | None, max_wall_seconds: float | None, handle_signals: bool):
        self.engine, self.scenario, self.rd = engine, scenario, rd
        self.out = scenario.run.output
        self.keep = keep
        self.progress = progress
        self.max_steps, self.max_wall_seconds = max_steps, max_wall_seconds
        self.handle_signals = handle_signals
        self.last_record_step = -1
        self.last_snapshot_step = -1
        self.wall_before = 0.0
        self.series: SeriesWriter | None = None
        self.t_start = time.monotonic()
        self.last_checkpoint_time = self.t_start
        self.last_checkpoint: Path | None = None
        self.session_start_step = 0

    # the four outputs
    def record(self) -> None:
        e = self.engine
        row = {"step": int(e.step), "time": float(e.time)}
        row.update(e.record())
        self.series.append(row)
        self.last_record_step = e.step

    def snapshot(self) -> None:
        snap = self.engine.snapshot()
        write_snapshot(self.rd.snapshots_dir, snap)
        if self.out.vtk:
            snapshot_to_vtk(snap, self.rd.vtk_dir)
            write_pvd_indexes(self.rd.vtk_dir)
        self.last_snapshot_step = self.engine.step

    def wall_time(self) -> float:
        return self.wall_before + (time.monotonic() - self.t_start)

    def checkpoint(self) -> Path:
        self.series.flush()
        e = self.engine
        runner_state = {"scenario_hash": scenario_hash(self.scenario), "step": int(e.step), "time": float(e.time),
                        "n_rows": self.series.rows_written,
                        "last_record_step": self.last_record_step, "last_snapshot_step": self.last_snapshot_step,
                        "wall_time_s": self.wall_time()}
        path = write_checkpoint(self.rd.checkpoints_dir, e.step, e.get_state(), runner_state, keep=self.keep)
        self.last_checkpoint, self.last_checkpoint_time = path, time.monotonic()
        self.rd.update_metadata(steps=int(e.step), time=float(e.time), wall_time_s=self.wall_time(),
                                checkpoint=path.name)
        return path

    def restore(self, runner_state: dict[str, Any]) -> None:
        self.last_record_step = int(runner_state["last_record_step"])
        self.last_snapshot_step = int(runner_state["last_snapshot_step"])
        self.wall_before = float(runner_state["wall_time_s"])

    # the loop
    def execute(self, fresh: bool) -> RunResult:
        self.series = SeriesWriter(self.rd.series_h5)
        try:
            with _SignalGuard(self.handle_signals) as guard:
                if fresh:
                    self.snapshot()
                    self.record()
                result = self._loop(guard)
        except BaseException as exc:
            if self.progress:
                self.progress.close()
            with contextlib.suppress(Exception):
                self.series.close()
            status = "interrupted" if isinstance(exc, KeyboardInterrupt) else "failed"
            message = str(exc) if isinstance(exc, GrainpressError) else f"{type(exc).__name__}: {exc}"
            with contextlib.suppress(Exception):
                self._end_session(status, error=None if status == "interrupted" else message)
            if status == "failed" and self.out.report:
                with contextlib.suppress(Exception):
                    from .report.markdown import write_report

                    write_report(self.rd.path)
            raise
        return result

    def _loop(self, guard: _SignalGuard) -> RunResult:
        e, out = self.engine, self.out
        re_, se, ce, cs = out.record_every, out.snapshot_every, out.checkpoint_every_steps, out.checkpoint_every_seconds
        stop_step = None if self.max_steps is None else self.session_start_step + self.max_steps
        cap = 1
        if self.progress:
            self.progress.start(e.step, _fraction(e))
        while not e.finished:
            reason = guard.name
            if reason is None and stop_step is not None and e.step >= stop_step:
                reason = "max_steps"
            if reason is None and self.max_wall_seconds is not None and time.monotonic() - self.t_start >= self.max_wall_seconds:
                reason = "max_wall_seconds"
            if reason is not None:
                return self._interrupt(reason)
            step = e.step
            target = (step // re_ + 1) * re_
            if se:
                target = min(target, (step // se + 1) * se)
            if ce:
                target = min(target, (step // ce + 1) * ce)
            if stop_step is not None:
                target = min(target, stop_step)
            cap = advance_chunk(e, target - step, cap)
            step = e.step
            if step % re_ == 0 and step != self.last_record_step:
                self.record()
            if se and step % se == 0 and step != self.last_snapshot_step:
                self.snapshot()
            if e.finished:
                break
            if (ce and step % ce == 0) or (cs and time.monotonic() - self.last_checkpoint_time >= cs):
                self.checkpoint()
            if self.progress:
                self.progress.update(step, _fraction(e), extra=f"t = {e.time:.4g} s")
        return self._finish()

    def _interrupt(self, reason: str) -> RunResult:
        path = self.checkpoint()
        self.series.close()
        self._end_session("interrupted", interrupted_by=reason)
        e = self.engine
        if self.progress:
            self.progress.close()
            self.progress.message(f"{self.scenario.run.name}: interrupted ({reason}) at step {e.step:,}; "
                                  f"checkpoint written. Continue with: grainpress resume {self.rd.path}")
        return RunResult(self.rd.path, "interrupted", e.step, e.time, interrupted_by=reason, checkpoint=path)

    def _finish(self) -> RunResult:
        e = self.engine
        if self.last_record_step != e.step:
            self.record()
        if self.last_snapshot_step != e.step:
            self.snapshot()
        path = self.checkpoint()
        self.series.close()
        if self.progress:
            self.progress.update(e.step, _fraction(e), extra=f"t = {e.time:.4g} s", force=True)
            self.progress.close()
        summary = write_outputs(e, self.rd, self.out.report)
        md = self._session_metadata("complete")
        if self.out.report:
            from .report.markdown import write_report

            write_report(self.rd.path, metadata=md)
        self.rd.write_metadata(md)  # complete only once everything above is on disk
        figure_error = md.get("figure_error")
        if figure_error and self.progress:
            self.progress.message(f"{self.scenario.run.name}: the figures could not be drawn: {figure_error}")
        if self.progress:
            self.progress.message(f"{self.scenario.run.name}: complete, {e.step:,} steps, "
                                  f"{self.wall_time():.3g} s wall time -> {self.rd.path}")
        return RunResult(self.rd.path, "complete", e.step, e.time, summary=summary, checkpoint=path)

    def _session_metadata(self, status: str, error: str | None = None,
                          interrupted_by: str | None = None) -> dict[str, Any]:
        md = self.rd.metadata()
        e = self.engine
        sessions = md.get("sessions", [])
        threads = threads_used(e)
        if sessions:
            sessions[-1].update(ended=now_iso(), to_step=int(e.step), status=status, threads=threads)
        md.update(status=status, ended=now_iso(), wall_time_s=self.wall_time(), steps=int(e.step),
                  time=float(e.time), error=error, interrupted_by=interrupted_by, sessions=sessions, threads=threads)
        return md

    def _end_session(self, status: str, error: str | None = None, interrupted_by: str | None = None) -> None:
        self.rd.write_metadata(self._session_metadata(status, error, interrupted_by))


def threads_used(engine: Any) -> int:
    """The threads the engine's kernels run on: ``engine.threads_used`` where the engine
    says (a small DEM system takes the one-thread path whatever numba allows), else
    numba's current setting."""
    value = getattr(engine, "threads_used", None)
    if isinstance(value, int) and not isinstance(value, bool) and value > 0:
        return value
    try:
        return current_threads()
    except ImportError:  # pragma: no cover
        return 1


def finite_or_none(value: Any) -> Any:
    """``value`` with every float that is not finite (NaN, inf) replaced by None."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: finite_or_none(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite_or_none(v) for v in value]
    return value


def write_outputs(engine: Any, rd: RunDir, report: bool) -> dict[str, Any]:
    """summary.json (strict JSON), the protocol's figures and series.csv of a finished
    engine; the figure names (or the error that stopped them) go into metadata.json.
    The figures of a kind that report/ draws come from the run directory (series.h5,
    snapshots: :mod:`grainpress.report.protocol_figures`); another kind's from the
    engine's optional ``figures(run_dir)`` (fem, layer), none without one."""
    summary = finite_or_none(_jsonable(dict(engine.summary())))
    write_text_atomic(rd.summary_json, dumps_strict(summary, indent=2) + "\n", durable=False)
    figures: list[str] = []
    figure_error = None
    if report:
        try:  # a plotting problem must not fail a finished simulation
            from .report.protocol_figures import draw_protocol_figures

            paths = draw_protocol_figures(rd.path)
            if paths is None:
                draw = getattr(engine, "figures", None)
                paths = draw(rd.path) if draw is not None else []
            figures = [Path(p).name for p in (paths or [])]
        except Exception as exc:
            figure_error = f"{type(exc).__name__}: {exc}"
            log.warning("%s: the figures could not be drawn: %s", rd.path, figure_error)
    rd.update_metadata(figures=figures, figure_error=figure_error)
    write_series_csv(rd.series_csv, read_series(rd.series_h5))
    return summary


def rewrite_report(run_dir: str | Path) -> Path:
    """Write report.md again, and for a complete run also its figures and summary.json
    (the summary from the newest checkpoint; what ``grainpress report`` does)."""
    from .report.markdown import write_report

    rd = RunDir(run_dir)
    md = rd.metadata()
    if md.get("status") == "complete":
        found, _ = find_latest_checkpoint(rd.checkpoints_dir)
        if found is not None:
            model = scenario_from_dict(rd.scenario_dict(), source=str(rd.scenario_json))
            engine = model.build()
            engine.set_state(found[1])
            write_outputs(engine, rd, report=True)
    return write_report(rd.path)


def scenario_hash(scenario: Model) -> str:
    """SHA-256 of the normalized scenario: a checkpoint only resumes the scenario it came from."""
    text = json.dumps(normalized(scenario), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def _start_session(rd: RunDir, from_step: int, engine: Any = None) -> None:
    md = rd.metadata()
    env = environment_metadata()
    if engine is not None:
        env["threads"] = threads_used(engine)
    md.update(env)
    md.update(status="running", ended=None, error=None, interrupted_by=None)
    md.setdefault("sessions", []).append({"started": now_iso(), "host": env["host"], "pid": env["pid"],
                                          "threads": env["threads"], "from_step": int(from_step)})
    rd.write_metadata(md)


def _coerce(scenario: Model | dict | str | Path) -> tuple[Model, str | None]:
    if isinstance(scenario, (str, Path)):
        path = Path(scenario)
        model = load_scenario(path)
        return model, path.read_text(encoding="utf-8")
    if isinstance(scenario, dict):
        return scenario_from_dict(scenario), None
    if isinstance(scenario, Model):
        return scenario, None
    raise TypeError(f"scenario must be a scenario object, a dict or a TOML path, not {type(scenario).__name__}")


def _progress(progress: Progress | bool | None, label: str) -> Progress | None:
    if progress is True:
        return Progress(label)
    return progress or None


def run(scenario: Model | dict | str | Path, run_dir: str | Path, *, force: bool = False,
        source_text: str | None = None, progress: Progress | bool | None = None, keep_checkpoints: int = 3,
        max_steps: int | None = None, max_wall_seconds: float | None = None,
        handle_signals: bool = True) -> RunResult:
    """Run a scenario from the start into ``run_dir``.

    ``scenario`` is a validated scenario object, a dict or the path of a TOML file.
    ``max_steps`` / ``max_wall_seconds`` stop this call early (checkpoint written,
    status "interrupted", continue with :func:`resume`), as SIGINT and SIGTERM do.
    Refuses to overwrite an existing run unless ``force``.
    """
    model, text = _coerce(scenario)
    if source_text is None:
        source_text = text
    apply_threads(model.run.threads)
    engine = model.build()
    rd = prepare_run_dir(run_dir, normalized(model), source_text, force=force)
    root = active_write_root()
    if root is not None and root.resolve() != rd.path.resolve():
        rd.update_metadata(write_root=str(root.resolve()))  # resume writes there again (cli.cmd_resume)
    _start_session(rd, 0, engine)
    driver = _Driver(engine, model, rd, keep=keep_checkpoints, progress=_progress(progress, model.run.name),
                     max_steps=max_steps, max_wall_seconds=max_wall_seconds, handle_signals=handle_signals)
    return driver.execute(fresh=True)


def resume(run_dir: str | Path, *, progress: Progress | bool | None = None, keep_checkpoints: int = 3,
           max_steps: int | None = None, max_wall_seconds: float | None = None,
           handle_signals: bool = True, restart: bool = False) -> RunResult:
    """Continue an interrupted, failed or killed run from its newest complete checkpoint.

    Without any checkpoint the run starts again from step 0 in the same directory.  When
    there are checkpoints but none can be read (each is named in a warning), it refuses
    (RunDirectoryError) unless ``restart``, which starts again from step 0.  A complete
    run whose report.md (or summary.json) is missing gets them written again; any other
    complete run is refused.
    """
    rd = RunDir(run_dir)
    if not rd.path.is_dir():
        raise RunDirectoryError(f"{rd.path}: no such run directory")
    md = rd.metadata()
    pid = rd.live_elsewhere()
    if pid is not None:
        raise RunDirectoryError(f"{rd.path}: a run is in progress there (pid {pid})")
    model = scenario_from_dict(rd.scenario_dict(), source=str(rd.scenario_json))
    if md.get("status") == "complete":
        missing = [p.name for p in (rd.summary_json, rd.report_md if model.run.output.report else None)
                   if p is not None and not p.is_file()]
        if not missing:
            raise RunDirectoryError(f"{rd.path}: the run is already complete; nothing to resume")
        log.warning("%s: the run is complete but %s missing; writing the report again", rd.path,
                    " and ".join(missing) + (" is" if len(missing) == 1 else " are"))
        rewrite_report(rd.path)
        return RunResult(rd.path, "complete", int(md.get("steps", 0)), float(md.get("time", 0.0)),
                         summary=rd.summary())
    apply_threads(model.run.threads)
    engine = model.build()
    found, skipped = find_latest_checkpoint(rd.checkpoints_dir)
    driver = _Driver(engine, model, rd, keep=keep_checkpoints, progress=_progress(progress, model.run.name),
                     max_steps=max_steps, max_wall_seconds=max_wall_seconds, handle_signals=handle_signals)
    if found is None:
        if skipped and not restart:
            raise RunDirectoryError(
                f"{rd.path}: none of its {len(skipped)} checkpoints can be read ("
                + ", ".join(p.name for p in skipped) + "); resuming would start again from step 0. "
                f"Start it again with `grainpress resume --restart {rd.path}` (Python: resume(..., restart=True))")
        if skipped:
            log.warning("%s: no readable checkpoint; starting again from step 0 (restart requested)", rd.path)
        rd.series_h5.unlink(missing_ok=True)
        remove_snapshots_after(rd.snapshots_dir, -1)
        remove_vtk_after(rd.vtk_dir, -1)
        _start_session(rd, 0, engine)
        return driver.execute(fresh=True)
    path, engine_state, runner_state = found
    if runner_state.get("scenario_hash", scenario_hash(model)) != scenario_hash(model):
        raise RunDirectoryError(f"{rd.scenario_json}: the scenario changed since checkpoint {path.name} was written; "
                                f"restore it, or start a new run with `grainpress run`")
    engine.set_state(engine_state)
    if int(engine.step) != int(runner_state["step"]):
        raise RunDirectoryError(f"{path}: the engine reports step {engine.step} after restoring a checkpoint "
                                f"of step {runner_state['step']}")
    step = int(runner_state["step"])
    truncate_series(rd.series_h5, int(runner_state["n_rows"]))
    remove_snapshots_after(rd.snapshots_dir, step)
    if rd.vtk_dir.is_dir():
        remove_vtk_after(rd.vtk_dir, step)
    rd.summary_json.unlink(missing_ok=True)
    driver.restore(runner_state)
    driver.session_start_step = step
    driver.last_checkpoint = path
    _start_session(rd, step, engine)
    return driver.execute(fresh=False)
