"""Campaigns: a base scenario, the parameters to vary, repeats with independent seeds.

A campaign file (TOML)::

    [campaign]
    name = "damping-study"
    output = "runs/damping-study"   # relative to the campaign file; one run dir per run
                                    # (default: runs/<name> in the current directory;
                                    # grainpress sweep -o DIR overrides both)
    repeats = 3                     # independent seeds per design point
    seed = 2024                     # root of numpy.random.SeedSequence for the seeds
    samples = 4                     # random draws (only with random parameters)

    base = "scenario.toml"          # a path (relative to the campaign file) ...
    [base]                          # ... or the scenario inline
    kind = "dem"

    [parameters]                    # dotted paths into the scenario
    "dem.friction" = [0.1, 0.3]                  # explicit list: one grid axis
    "dem.young_modulus" = {logspace = [7, 9, 3]} # grid axis: 1e7, 1e8, 1e9
    "dem.restitution" = {uniform = [0.2, 0.6]}   # random, one value per sample

    [[points]]                      # optional explicit parameter sets
    "run.name" = "special"

The runs are the product points x grid x samples x repeats.  Grid axes: a list,
``values``, ``linspace = [start, stop, num]``, ``logspace = [start_exp, stop_exp, num]``.
Random: ``uniform``/``loguniform = [low, high]``, ``integers = [low, high]`` (both
included), ``choice = [...]``; drawn with a generator spawned from ``seed``.  Repeat
``r`` gets ``run.seed`` from the r-th child of ``SeedSequence(seed)`` (unless the
campaign varies ``run.seed`` itself), so repeats are independent and reproducible.

Each run lives in ``output/<hash>``, the hash being that of its full normalized
scenario: a complete run is recognised and skipped, so running the sweep again resumes
it; an unfinished one resumes from its last checkpoint.  Workers write their run
directory and return only a small summary row.  The table of rows is written to
``output/summary.csv`` and ``output/summary.parquet``.

Execution: an embedded ``LocalCluster`` with one single-threaded worker process per
core by default; ``scheduler=ADDRESS`` (or Dask's ``scheduler-address`` config)
connects to an existing cluster, whose workers must see the output directory.  A worker
killed in the middle loses nothing: Dask gives its task to another worker, which resumes
the run from its checkpoint.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import logging
import math
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import Field, ValidationError, field_validator, model_validator

from .. import limits
from ..errors import GrainpressError, ScenarioError
from ..paths import write_root as _write_root
from ..scenario import KINDS, Model, Name, format_validation_error, normalized, preflight, scenario_from_dict, toml_loads
from ..threads import LOCAL_WORKER_ENV, LOCAL_WORKER_THREADS, apply_threads, worker_threads

_GRID = ("values", "linspace", "logspace")
_RANDOM = ("uniform", "loguniform", "integers", "choice")


class CampaignSettings(Model):
    """The ``[campaign]`` table."""

    name: Name = Field("campaign", description="name of the campaign (default output runs/<name>): no path separators, "
                                              "'..' or control characters")
    output: str = Field("", max_length=4096, description="directory of the run directories, relative to the campaign "
                                                         "file; default runs/<name> in the current directory; "
                                                         "`grainpress sweep -o DIR` overrides it; it must lie below "
                                                         "the campaign file's directory, the current directory or "
                                                         "--write-root")
    repeats: int = Field(1, ge=1, le=100_000, description="independent seeds per design point")
    seed: int = Field(0, ge=0, le=2**63 - 1, description="root entropy of numpy.random.SeedSequence")
    samples: int = Field(1, ge=1, le=1_000_000, description="random draws of the random parameters")
    retries: int = Field(2, ge=0, le=100, description="Dask retries of a task that raised")


class ParameterSpec(Model):
    """How one parameter varies: exactly one of the keys."""

    values: list[Any] | None = Field(None, min_length=1, description="explicit values (grid axis)")
    linspace: tuple[float, float, int] | None = Field(None, description="[start, stop, num] (grid axis)")
    logspace: tuple[float, float, int] | None = Field(None, description="[start_exp, stop_exp, num] (grid axis)")
    uniform: tuple[float, float] | None = Field(None, description="[low, high] (random)")
    loguniform: tuple[float, float] | None = Field(None, description="[low, high], low > 0 (random)")
    integers: tuple[int, int] | None = Field(None, description="[low, high], both included (random)")
    choice: list[Any] | None = Field(None, min_length=1, description="values to pick from (random)")

    @model_validator(mode="after")
    def _exactly_one(self):
        given = [k for k in _GRID + _RANDOM if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError(f"give exactly one of {', '.join(_GRID + _RANDOM)} (got {', '.join(given) or 'none'})")
        for key in ("linspace", "logspace"):
            v = getattr(self, key)
            if v is not None and not 1 <= v[2] <= limits.MAX_CAMPAIGN_RUNS:
                raise ValueError(f"{key}: num must be between 1 and {limits.MAX_CAMPAIGN_RUNS} (got {v[2]})")
        if self.logspace is not None and max(abs(self.logspace[0]), abs(self.logspace[1])) > 300:
            raise ValueError("logspace: the exponents must lie within -300..300 (10^x must be a finite float)")
        for key in ("uniform", "loguniform", "integers"):
            v = getattr(self, key)
            if v is not None and v[0] > v[1]:
                raise ValueError(f"{key}: low must not exceed high")
        if self.loguniform is not None and self.loguniform[0] <= 0:
            raise ValueError("loguniform: low must be > 0")
        return self

    @property
    def random(self) -> bool:
        return any(getattr(self, k) is not None for k in _RANDOM)

    def grid_size(self) -> int:
        """Number of grid values, without computing them."""
        if self.values is not None:
            return len(self.values)
        return int((self.linspace or self.logspace)[2])

    def grid_values(self) -> list[Any]:
        if self.values is not None:
            return list(self.values)
        if self.linspace is not None:
            return np.linspace(*self.linspace).tolist()
        return np.logspace(*self.logspace).tolist()

    def draw(self, rng: np.random.Generator) -> Any:
        if self.uniform is not None:
            return float(rng.uniform(*self.uniform))
        if self.loguniform is not None:
            lo, hi = self.loguniform
            return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
        if self.integers is not None:
            return int(rng.integers(self.integers[0], self.integers[1], endpoint=True))
        return self.choice[int(rng.integers(len(self.choice)))]


class CampaignFile(Model):
    campaign: CampaignSettings = Field(default_factory=CampaignSettings)
    base: str | dict[str, Any] = Field(..., description="the base scenario: a TOML path or an inline table")
    parameters: dict[str, list[Any] | ParameterSpec] = Field(default_factory=dict,
                                                             description="dotted scenario path -> variation")
    points: list[dict[str, Any]] = Field(default_factory=list, description="explicit parameter sets")

    @field_validator("parameters")
    @classmethod
    def _paths(cls, value):
        for key in value:
            if not key or any(not part for part in key.split(".")):
                raise ValueError(f"parameter path {key!r} is not a dotted path like 'dem.friction'")
        return value


class Campaign:
    """A parsed campaign: the settings, the base scenario dict, the planned runs."""

    def __init__(self, spec: CampaignFile, base: dict[str, Any], root: Path, source: str, text: str | None = None,
                 write_root: str | Path | None = None):
        root = Path(root)
        self.spec, self.base, self.root, self.source, self.text = spec, base, root, source, text
        self.settings = spec.campaign
        self.write_root = None if write_root is None else Path(write_root)
        out = self.settings.output or f"runs/{self.settings.name}"
        # a given output is relative to the campaign file; the default runs/<name> to the
        # current directory, as `grainpress run`'s runs/<run.name> (not the campaign's folder)
        here = Path(root) if self.settings.output else Path.cwd()
        self.output = Path(os.path.normpath(here / out)) if not Path(out).is_absolute() else Path(out)
        roots = [Path(root), Path.cwd()] + ([self.write_root] if self.write_root is not None else [])
        if not any(_below(self.output, r) for r in roots):
            raise ScenarioError(
                f"{source}: campaign.output: {out!r} resolves to {os.path.realpath(self.output)}, outside the campaign "
                f"file's directory ({os.path.realpath(root)}) and the current directory ({os.getcwd()}); give a path "
                f"below one of them, or name its root with --write-root")


def _below(path: Path, root: Path) -> bool:
    real_root, real = os.path.realpath(root), os.path.realpath(path)
    try:
        return os.path.commonpath([real_root, real]) == real_root
    except ValueError:
        return False


def _read_toml(path: Path, what: str, field: str = "") -> tuple[dict[str, Any], str]:
    """The TOML table and text of ``path``; ScenarioError naming ``field`` (if any) and the
    file when it is not UTF-8 text, cannot be read or is not TOML (with the line)."""
    head = f"{field}: " if field else ""
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{head}{what} {str(path)!r} is not UTF-8 text (byte {exc.start}); a {what} is a TOML "
                            f"file") from None
    except OSError as exc:
        raise ScenarioError(f"{head}{what} {str(path)!r} cannot be read ({exc.strerror or exc})") from None
    return toml_loads(text, f"{head}{path}"), text


def load_campaign(path: str | Path, write_root: str | Path | None = None) -> Campaign:
    """Read and validate a campaign file (ScenarioError naming the field otherwise).

    ``write_root``: a directory named on the command line under which ``campaign.output``
    may also lie (besides the campaign file's directory and the current directory)."""
    path = Path(path)
    if not path.is_file():
        raise ScenarioError(f"campaign file {str(path)!r} does not exist or is not a file")
    data, text = _read_toml(path, "campaign file")
    return campaign_from_dict(data, root=path.parent, source=str(path), text=text, write_root=write_root)


def campaign_from_dict(data: dict[str, Any], root: Path = Path("."), source: str = "campaign",
                       text: str | None = None, write_root: str | Path | None = None) -> Campaign:
    try:
        spec = CampaignFile.model_validate(data)
    except ValidationError as err:
        raise ScenarioError(format_validation_error(err, source, CampaignFile)) from None
    if isinstance(spec.base, str):
        base_path = root / spec.base
        if not base_path.is_file():
            raise ScenarioError(f"{source}: base: scenario file {str(base_path)!r} does not exist or is not a file")
        base, _ = _read_toml(base_path, "base scenario", f"{source}: base")
    else:
        base = copy.deepcopy(spec.base)
    return Campaign(spec, base, root, source, text, write_root=write_root)


def set_path(data: dict[str, Any], dotted: str, value: Any) -> None:
    """``data["a"]["b"]["c"] = value`` for ``"a.b.c"``, creating tables on the way."""
    parts = dotted.split(".")
    node = data
    for part in parts[:-1]:
        nxt = node.get(part)
        if nxt is None:
            nxt = node[part] = {}
        if not isinstance(nxt, dict):
            raise ScenarioError(f"parameter {dotted!r}: {part!r} is a value, not a table")
        node = nxt
    node[parts[-1]] = value


def run_id(scenario: dict[str, Any]) -> str:
    """Hash of the normalized scenario without ``run.name``: the run directory's name."""
    data = copy.deepcopy(scenario)
    data.get("run", {}).pop("name", None)
    canonical = json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=True)
    return hashlib.sha256(canonical.encode()).hexdigest()[:16]


def plan_runs(campaign: Campaign) -> list[dict[str, Any]]:
    """Every run of the campaign: ``{"run_id", "run_dir", "repeat", "seed", "parameters", "scenario"}``.

    Every scenario is validated here, before anything is submitted.
    """
    s = campaign.settings
    params = {k: (ParameterSpec(values=v) if isinstance(v, list) else v) for k, v in campaign.spec.parameters.items()}
    _check_plan_size(campaign, params)
    grid = {k: p.grid_values() for k, p in params.items() if not p.random}
    rand = {k: p for k, p in params.items() if p.random}
    design_ss, repeat_ss = np.random.SeedSequence(s.seed).spawn(2)
    rng = np.random.default_rng(design_ss)
    draws = [{k: p.draw(rng) for k, p in rand.items()} for _ in range(s.samples if rand else 1)]
    seeds = [int(c.generate_state(1, np.uint64)[0] >> np.uint64(1)) for c in repeat_ss.spawn(s.repeats)]
    points = campaign.spec.points or [{}]
    planned, seen = [], {}
    for point, combo, draw in itertools.product(points, itertools.product(*grid.values()), draws):
        values = {**point, **dict(zip(grid, combo)), **draw}
        for repeat, seed in enumerate(seeds):
            data = copy.deepcopy(campaign.base)
            for key, value in values.items():
                set_path(data, key, value)
            if "run.seed" not in values:
                set_path(data, "run.seed", seed)
            label = ", ".join(f"{k}={v!r}" for k, v in values.items()) or "base"
            model = scenario_from_dict(data, source=f"{campaign.source}: run ({label}, repeat {repeat})",
                                       confine_paths=True)
            scenario = normalized(model)
            rid = run_id(scenario)
            if "run.name" not in values:
                scenario["run"]["name"] = f"{s.name}-{rid[:8]}"
            if rid in seen:
                continue
            seen[rid] = True
            planned.append({"run_id": rid, "run_dir": str(campaign.output / rid), "repeat": repeat,
                            "seed": scenario["run"]["seed"], "parameters": values, "scenario": scenario})
    return planned


def check_campaign(campaign: Campaign) -> list[dict[str, Any]]:
    """The validation entry point of a campaign: every planned run validated
    (:func:`plan_runs`) and preflighted (read files, memory, step counts, written paths
    under its run directory or the write root), as :func:`sweep` does before it submits
    anything; returns the plans.  Nothing is written or run."""
    plans = plan_runs(campaign)
    root = None if campaign.write_root is None else str(campaign.write_root)
    for plan in plans:
        with _write_root(root or plan["run_dir"]):
            try:
                preflight(scenario_from_dict(plan["scenario"]))
            except ScenarioError as exc:
                label = ", ".join(f"{k}={v!r}" for k, v in plan["parameters"].items()) or "base"
                raise ScenarioError(f"{campaign.source}: run {plan['run_id']} ({label}, repeat {plan['repeat']}): "
                                    f"{exc}") from None
    return plans


def _check_plan_size(campaign: Campaign, params: dict[str, ParameterSpec]) -> None:
    """Refuse, before any value is computed, a plan with more than MAX_CAMPAIGN_RUNS runs or
    more memory than available (the message names the largest factor: a grid axis, the
    points, samples or repeats)."""
    s = campaign.settings
    sizes = {k: p.grid_size() for k, p in params.items() if not p.random}
    random = any(p.random for p in params.values())
    factors = {f"parameters.{k}": v for k, v in sizes.items()}
    factors.update({"points": len(campaign.spec.points or [{}]), "campaign.samples": s.samples if random else 1,
                    "campaign.repeats": s.repeats})
    n = math.prod(factors.values())
    if n <= 1:
        return
    field = max(factors, key=factors.get)  # the largest factor of the product
    how = " x ".join(f"{v} ({k})" for k, v in factors.items() if v > 1)
    if n > limits.MAX_CAMPAIGN_RUNS:
        raise ScenarioError(f"{campaign.source}: {field}: the campaign plans {n:.4g} runs ({how}); at most "
                            f"{limits.MAX_CAMPAIGN_RUNS} runs are allowed")
    try:
        limits.check_memory(field, n * limits.BYTES_PER_PLANNED_RUN,
                            f"the plan of {n} runs ({how}) x ~{limits.format_bytes(limits.BYTES_PER_PLANNED_RUN)}")
    except ScenarioError as exc:
        raise ScenarioError(f"{campaign.source}: {exc}") from None


# the worker side ---------------------------------------------------------------------------
def execute_run(scenario: dict[str, Any], run_dir: str, kinds: dict[str, str],
                default_threads: int | None = None, write_root: str | None = None) -> dict[str, Any]:
    """Run (or resume, or skip) one run on a worker; return its small summary row.

    The files the scenario writes (save stages, exports) go under ``write_root`` when
    given (--write-root), else under the run directory."""
    with _write_root(write_root or run_dir):
        return _execute_run(scenario, run_dir, kinds, default_threads)


def _execute_run(scenario: dict[str, Any], run_dir: str, kinds: dict[str, str],
                 default_threads: int | None = None) -> dict[str, Any]:
    from ..io.rundir import RunDir
    from .. import runner

    KINDS.update(kinds)
    apply_threads(worker_threads(scenario.get("run", {}).get("threads", 0), default_threads))
    rd = RunDir(run_dir)
    t0 = time.monotonic()
    try:
        if rd.is_complete():
            pass
        elif rd.is_run() and rd.metadata().get("status") != "complete":
            runner.resume(rd.path, handle_signals=False)
        else:
            runner.run(scenario, rd.path, force=rd.is_run(), handle_signals=False)
        md = rd.metadata()
        row = {"status": md.get("status"), "error": md.get("error"), "steps": md.get("steps"),
               "wall_time_s": md.get("wall_time_s"), "sessions": len(md.get("sessions", []))}
        row.update({f"summary.{k}": v for k, v in rd.summary().items()})
    except Exception as exc:  # a failed run is a row of the table, not the end of the sweep
        message = str(exc) if isinstance(exc, GrainpressError) else f"{type(exc).__name__}: {exc}"
        row = {"status": "failed", "error": message}
    row["worker_seconds"] = time.monotonic() - t0
    return row


def _summary_row(plan: dict[str, Any], row: dict[str, Any], root: Path) -> dict[str, Any]:
    out = {"run_id": plan["run_id"], "run_dir": os.path.relpath(plan["run_dir"], root), "repeat": plan["repeat"],
           "seed": plan["seed"]}
    out.update({f"param.{k}": v for k, v in plan["parameters"].items()})
    out.update(row)
    return out


def _completed_row(plan: dict[str, Any]) -> dict[str, Any] | None:
    from ..io.rundir import RunDir

    rd = RunDir(plan["run_dir"])
    if not rd.is_complete():
        return None
    md = rd.metadata()
    row = {"status": "complete", "error": None, "steps": md.get("steps"), "wall_time_s": md.get("wall_time_s"),
           "sessions": len(md.get("sessions", []))}
    row.update({f"summary.{k}": v for k, v in rd.summary().items()})
    return row


def write_summary_tables(rows: list[dict[str, Any]], output: Path) -> tuple[Path, Path]:
    """``summary.csv`` and ``summary.parquet`` of the rows (columns: union of the keys)."""
    import csv

    import pyarrow as pa
    import pyarrow.parquet as pq

    from ..io.atomic import atomic_path

    columns = list(dict.fromkeys(k for r in rows for k in r))
    csv_path, pq_path = output / "summary.csv", output / "summary.parquet"
    with atomic_path(csv_path, durable=False) as tmp:
        with open(tmp, "w", newline="", encoding="utf-8") as fh:
            w = csv.DictWriter(fh, fieldnames=columns)
            w.writeheader()
            for r in rows:
                w.writerow({k: (repr(v) if isinstance(v, float) else ("" if v is None else v)) for k, v in r.items()})
    arrays = {}
    for c in columns:
        values = [r.get(c) for r in rows]
        try:
            arrays[c] = pa.array(values)
        except (pa.ArrowInvalid, pa.ArrowTypeError, TypeError):
            arrays[c] = pa.array([None if v is None else str(v) for v in values], type=pa.string())
    with atomic_path(pq_path, durable=False) as tmp:
        pq.write_table(pa.table(arrays), tmp)
    return csv_path, pq_path


def _client(scheduler: str | None, workers: int | None):
    import dask
    from distributed import Client, LocalCluster

    address = scheduler or dask.config.get("scheduler-address", None)
    if address:
        try:
            return Client(address, timeout="30s"), None, None
        except (OSError, TimeoutError) as exc:
            raise GrainpressError(f"cannot connect to the Dask scheduler at {address!r}: {exc}") from None
    n = workers or os.cpu_count() or 1
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                           scheduler_kwargs={"dashboard": False}, silence_logs=logging.ERROR,
                           env=dict(LOCAL_WORKER_ENV))
    return Client(cluster), cluster, LOCAL_WORKER_THREADS


def sweep(campaign: Campaign | str | Path, *, scheduler: str | None = None, workers: int | None = None,
          progress: Any = None) -> list[dict[str, Any]]:
    """Run every run of a campaign that is not complete yet; return the summary rows."""
    from distributed import as_completed

    from ..io.atomic import write_text_atomic
    from ..runner import Progress

    if not isinstance(campaign, Campaign):
        campaign = load_campaign(campaign)
    plans = check_campaign(campaign)
    root = None if campaign.write_root is None else str(campaign.write_root)
    out = campaign.output
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise GrainpressError(f"{out}: campaign output directory cannot be created ({exc.strerror})") from None
    write_text_atomic(out / "campaign.json", json.dumps(
        {"name": campaign.settings.name, "source": campaign.source, "settings": campaign.settings.model_dump(),
         "runs": [{k: p[k] for k in ("run_id", "repeat", "seed", "parameters")} for p in plans]},
        indent=2, default=str) + "\n")
    if campaign.text is not None:
        write_text_atomic(out / "campaign.toml", campaign.text)
    rows: dict[str, dict[str, Any]] = {}
    todo = []
    for plan in plans:
        done = _completed_row(plan)
        if done is not None:
            rows[plan["run_id"]] = _summary_row(plan, {**done, "skipped": True}, out)
        else:
            todo.append(plan)
    total = len(plans)
    prog = Progress(campaign.settings.name, unit="runs", total=total) if progress is True else (progress or None)
    if prog:
        prog.message(f"{campaign.settings.name}: {total} runs, {total - len(todo)} already complete, "
                     f"{len(todo)} to run -> {out}")
    if todo:
        client, cluster, default_threads = _client(scheduler, workers)
        try:
            kinds = dict(KINDS)
            futures = {}
            for plan in todo:
                fut = client.submit(execute_run, plan["scenario"], plan["run_dir"], kinds, default_threads, root,
                                    key=f"grainpress-run-{plan['run_id']}", pure=False,
                                    retries=campaign.settings.retries)
                futures[fut] = plan
            if prog:
                prog.start(len(rows), len(rows) / total)
            for fut in as_completed(futures):
                plan = futures[fut]
                try:
                    row = fut.result()
                except Exception as exc:  # e.g. KilledWorker after repeated worker deaths
                    row = {"status": "failed", "error": f"{type(exc).__name__}: {exc}"}
                rows[plan["run_id"]] = _summary_row(plan, {**row, "skipped": False}, out)
                if prog:
                    failed = sum(r.get("status") != "complete" for r in rows.values())
                    prog.update(len(rows), len(rows) / total, extra=f"{failed} failed", force=True)
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    ordered = [rows[p["run_id"]] for p in plans]
    if ordered:
        write_summary_tables(ordered, out)
    if prog:
        failed = sum(r.get("status") != "complete" for r in ordered)
        prog.message(f"{campaign.settings.name}: {total - failed}/{total} runs complete"
                     + (f", {failed} failed (see summary.csv)" if failed else "") + f"; summary: {out / 'summary.csv'}")
    return ordered
