"""Run a scenario in memory: :func:`simulate`, the run of :func:`grainpress.runner.run`
without its run directory.

::

    import grainpress as gp

    res = gp.simulate(gp.load_scenario("scenarios/layer/fig2b_multiple_collisions.toml"))
    res.series["time"], res.summary["..."], res.engine.snapshot()

:func:`simulate` drives the engine with the runner's schedule (a row at step 0, one
every ``run.output.record_every`` steps, one at the last step; the same numba threads,
``run.threads``) and keeps what the run directory would hold in memory: ``series`` has
the columns of ``series.h5`` in the same order and dtypes (``step`` int64, the rest
float64, NaN where a row lacks a column) and ``summary`` is what ``summary.json`` reads
back as (strict JSON: a value that is not finite is None).  Both are bitwise those of
``run()`` of the same scenario.

It writes no file at all: no run directory, no snapshots, checkpoints, figures or
report (``run.output`` only sets ``record_every`` here), and the files a scenario
itself writes (a lab scenario's ``type = "save"`` stages and ``specimen.export``) are
**refused** when the scenario is built, before any step, with a ScenarioError naming the
field (:func:`grainpress.paths.no_writes`): run such a scenario with
:func:`grainpress.run`, or leave those stages out.  (numba may still write its compile
cache, as on any import of the kernels.)

No checkpoint means no resume: ``max_steps`` stops the call early (status
"interrupted", ``summary`` None; ``res.engine`` can be advanced further by hand), and
Ctrl-C raises KeyboardInterrupt as usual.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .io.rundir import dumps_strict
from .io.series import series_row
from .paths import no_writes
from .runner import Progress, advance_chunk, _coerce, _fraction, _jsonable, _progress, finite_or_none
from .scenario import Model
from .threads import apply_threads

_REFUSED = ("simulate() runs in memory and writes no files; run this scenario with grainpress.run(scenario, "
            "run_dir) (or `grainpress run FILE`), or leave this out of it")


@dataclass
class Result:
    """What :func:`simulate` returns: the run's series and summary, and the engine."""

    scenario: Model
    engine: Any
    status: str  # "complete" or "interrupted" (max_steps)
    series: dict[str, np.ndarray]
    summary: dict[str, Any] | None
    wall_time_s: float
    interrupted_by: str | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def step(self) -> int:
        return int(self.engine.step)

    @property
    def time(self) -> float:
        return float(self.engine.time)

    def __repr__(self) -> str:
        rows = len(self.series.get("step", ()))
        return (f"Result({self.scenario.run.name!r}, status={self.status!r}, step={self.step}, "
                f"{rows} rows x {len(self.series)} columns)")


class _Series:
    """The rows of a run, kept as series.h5 keeps them (:class:`grainpress.io.series.SeriesWriter`):
    columns in order of first appearance, ``step`` int64 and the rest float64, NaN (0 for
    ``step``) where a row lacks a column."""

    def __init__(self) -> None:
        self.rows: list[dict[str, float]] = []

    def append(self, row: Mapping[str, Any]) -> None:
        self.rows.append(series_row(row))

    def columns(self) -> dict[str, np.ndarray]:
        names = list(dict.fromkeys(k for r in self.rows for k in r))
        out = {}
        for name in names:
            fill = 0 if name == "step" else math.nan
            out[name] = np.array([r.get(name, fill) for r in self.rows], dtype=np.int64 if name == "step" else np.float64)
        return out


def summary_of(engine: Any) -> dict[str, Any]:
    """``engine.summary()`` as ``summary.json`` reads back: plain JSON types, not-finite
    values as None."""
    return json.loads(dumps_strict(finite_or_none(_jsonable(dict(engine.summary())))))


def simulate(scenario: Model | dict | str | Path, *, max_steps: int | None = None,
             progress: Progress | bool | None = None) -> Result:
    """Run ``scenario`` (a scenario object, a dict or the path of a TOML file) in memory,
    writing no files (see the module docstring), and return its :class:`Result`.

    ``max_steps`` stops after that many steps (status "interrupted", no summary);
    ``progress`` is a :class:`grainpress.runner.Progress`, or True for the default bar /
    log lines on stderr.
    """
    model, _ = _coerce(scenario)
    apply_threads(model.run.threads)
    t0 = time.monotonic()
    with no_writes(_REFUSED):
        engine = model.build()
        series = _Series()
        bar = _progress(progress, model.run.name)
        try:
            status, reason = _drive(engine, model.run.output.record_every, series, max_steps, bar)
        finally:
            if bar:
                bar.close()
        summary = summary_of(engine) if status == "complete" else None
    return Result(model, engine, status, series.columns(), summary, time.monotonic() - t0, interrupted_by=reason)


def _drive(engine: Any, record_every: int, series: _Series, max_steps: int | None,
           bar: Progress | None) -> tuple[str, str | None]:
    """The runner's loop (:class:`grainpress.runner._Driver`) with rows kept in memory."""
    def record() -> int:
        series.append({"step": int(engine.step), "time": float(engine.time), **engine.record()})
        return engine.step

    last = record()
    stop_step = None if max_steps is None else engine.step + max_steps
    cap = 1
    if bar:
        bar.start(engine.step, _fraction(engine))
    while not engine.finished:
        step = engine.step
        if stop_step is not None and step >= stop_step:
            return "interrupted", "max_steps"
        target = (step // record_every + 1) * record_every
        if stop_step is not None:
            target = min(target, stop_step)
        cap = advance_chunk(engine, target - step, cap)
        if engine.step % record_every == 0 and engine.step != last:
            last = record()
        if bar and not engine.finished:
            bar.update(engine.step, _fraction(engine), extra=f"t = {engine.time:.4g} s")
    if last != engine.step:
        record()
    if bar:
        bar.update(engine.step, _fraction(engine), extra=f"t = {engine.time:.4g} s", force=True)
    return "complete", None
