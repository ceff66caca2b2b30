"""The ``grainpress`` command.

::

    grainpress run [FILE] [-o RUN_DIR] [--force]      run a scenario (default: the embedded one)
    grainpress resume RUN_DIR [--restart]            continue from the newest checkpoint
    grainpress sweep CAMPAIGN.toml [--scheduler ADDRESS] [--workers N] [-o DIR]
        (run, resume, sweep: --write-root DIR puts the files a scenario writes, save stages
        and specimen.export, under DIR instead of the run directory)
    grainpress report RUN_DIR                        (re)write report.md and its figures
    grainpress export RUN_DIR --format vtk|csv|xyzr|lammps [-o DIR]
    grainpress check [CASE ...]                      few-second regression set vs stored values
    grainpress schema [KIND]                         Markdown reference of every scenario field

Exit status: 0 done; 2 a user error (one message on stderr, no traceback); 3 stopped by
``--max-steps`` / ``--max-wall-seconds`` (checkpoint written, ``resume`` continues);
130 / 143 stopped by SIGINT / SIGTERM (checkpoint written); 1 some sweep runs or check
cases failed.

Warnings and notes go through the ``grainpress`` logger (:mod:`grainpress.log`) to
stderr, above the progress bar; ``-q`` keeps the warnings and drops the rest.
"""

from __future__ import annotations

import argparse
import importlib.resources
import json
import sys
from pathlib import Path

from . import __version__
from .errors import GrainpressError, RunDirectoryError, ScenarioError

EXIT_USER_ERROR = 2
EXIT_LIMIT = 3
EXIT_SIGNAL = {"SIGINT": 130, "SIGTERM": 143}


def default_scenario_text() -> tuple[str, str]:
    """``(text, source)`` of the embedded default scenario ``grainpress/data/default.toml``."""
    resource = importlib.resources.files("grainpress").joinpath("data", "default.toml")
    if not resource.is_file():
        raise ScenarioError("no scenario FILE given and the embedded default scenario "
                            "(grainpress/data/default.toml) is not installed; give a FILE")
    return resource.read_text(encoding="utf-8"), "default.toml (embedded)"


def _read_scenario(file: str | None):
    from .scenario import parse_scenario

    if file is None:
        text, source = default_scenario_text()
    else:
        path = Path(file)
        if not path.is_file():
            raise ScenarioError(f"scenario file {file!r} does not exist or is not a file")
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise ScenarioError(f"scenario file {file!r} cannot be read: {exc}") from None
        source = file
    return parse_scenario(text, source=source), text


def _exit_code(result, quiet: bool = False) -> int:
    if result.status == "complete":
        return 0
    if quiet:  # the progress reporter says it otherwise
        print(f"grainpress: interrupted ({result.interrupted_by}) at step {result.step}; checkpoint written; "
              f"continue with: grainpress resume {result.run_dir}", file=sys.stderr)
    return EXIT_SIGNAL.get(result.interrupted_by, EXIT_LIMIT)


def cmd_run(args) -> int:
    from . import runner
    from .paths import write_root
    from .scenario import normalized, preflight

    model, text = _read_scenario(args.file)
    run_dir = Path(args.output) if args.output else Path("runs") / model.run.name
    if args.validate_only:
        with write_root(args.write_root or run_dir):
            preflight(model)
        print(json.dumps(normalized(model), indent=2))
        return 0
    progress = runner.Progress(model.run.name) if not args.quiet else None
    with write_root(args.write_root or run_dir):
        result = runner.run(model, run_dir, force=args.force, source_text=text, progress=progress,
                            keep_checkpoints=args.keep_checkpoints, max_steps=args.max_steps,
                            max_wall_seconds=args.max_wall_seconds)
    return _exit_code(result, args.quiet)


def cmd_resume(args) -> int:
    from . import runner
    from .io.rundir import RunDir
    from .paths import write_root

    rd = RunDir(args.run_dir)
    name = (rd.metadata().get("name") if rd.is_run() else None) or rd.path.name
    progress = runner.Progress(name) if not args.quiet else None
    # the run's files go where its first session put them, unless --write-root says otherwise
    recorded = rd.metadata().get("write_root") if rd.is_run() else None
    with write_root(args.write_root or recorded or args.run_dir):
        result = runner.resume(args.run_dir, progress=progress, keep_checkpoints=args.keep_checkpoints,
                               max_steps=args.max_steps, max_wall_seconds=args.max_wall_seconds, restart=args.restart)
    return _exit_code(result, args.quiet)


def cmd_sweep(args) -> int:
    from .campaign.sweep import load_campaign, sweep

    campaign = load_campaign(args.campaign, write_root=args.write_root)
    if args.output:  # -o: the run directories go there, whatever the campaign file says
        campaign.output = Path(args.output)
    rows = sweep(campaign, scheduler=args.scheduler, workers=args.workers, progress=not args.quiet)
    return 0 if all(r.get("status") == "complete" for r in rows) else 1


def cmd_report(args) -> int:
    from .paths import write_root
    from .runner import rewrite_report

    with write_root(args.run_dir):  # rebuilding the engine writes nothing outside the run directory
        print(rewrite_report(args.run_dir))
    return 0


def cmd_export(args) -> int:
    from .io.rundir import Run
    from .io.series import write_series_csv
    from .io.text import write_lammps_dump, write_table_csv, write_xyzr
    from .io.vtk import snapshot_to_vtk, write_pvd_indexes

    run = Run(args.run_dir)
    steps = run.snapshot_steps
    if args.step is not None:
        if args.step not in steps:
            raise RunDirectoryError(f"{run.path}: no snapshot at step {args.step}; steps: {steps}")
        steps = [args.step]
    fmt = args.format
    out = Path(args.output) if args.output else (run.dir.vtk_dir if fmt == "vtk" else run.path / "export" / fmt)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    if fmt == "vtk":
        for step in steps:
            written += list(snapshot_to_vtk(run.snapshot(step), out).values())
        written += write_pvd_indexes(out)
    elif fmt == "csv":
        write_series_csv(out / "series.csv", run.series)
        written.append(out / "series.csv")
        for step in steps:
            snap = run.snapshot(step)
            if snap.get("kind") == "dem":
                written.append(write_table_csv(out / f"particles_{step:012d}.csv", snap["particles"]))
            elif snap.get("kind") == "fem":
                mesh = snap["mesh"]
                written.append(write_table_csv(out / f"nodes_{step:012d}.csv",
                                               {"position": mesh["points"], **mesh.get("point_data", {})}))
                cells = {"triangle": mesh["triangles"], **mesh.get("cell_data", {})}
                if "particle" in mesh:
                    cells["particle"] = mesh["particle"]
                written.append(write_table_csv(out / f"elements_{step:012d}.csv", cells))
    elif fmt == "xyzr":
        for step in steps:
            snap = run.snapshot(step)
            if snap.get("kind") != "dem":
                raise GrainpressError("xyzr packings hold spheres: only DEM runs can be exported to them")
            p = snap["particles"]
            written.append(write_xyzr(out / f"packing_{step:012d}.xyzr", p["position"], p["radius"],
                                      comment=f"{run.metadata.get('name')} step {step} time {snap['time']!r} s"))
    elif fmt == "lammps":
        written.append(write_lammps_dump(out / "dump.lammpstrj", (run.snapshot(s) for s in steps)))
    print(f"{len(written)} files written to {out}")
    return 0


def cmd_check(args) -> int:
    from .check import run_checks

    results = run_checks(args.cases or None)
    return 0 if all(r.passed for r in results) else 1


def cmd_schema(args) -> int:
    from .scenario import schema_reference

    sys.stdout.write(schema_reference(args.kind))
    return 0


def _number_type(kind: type, low: float, low_ok: bool = True, what: str = ""):
    """An argparse type: ``kind`` (int or float) >= low (or > low), finite; the message
    says what is allowed."""
    bound = f">= {low}" if low_ok else f"> {low}"
    noun = "an integer" if kind is int else "a number"

    def convert(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {noun}; give {noun} {bound}{what}") from None
        if value != value or value in (float("inf"), float("-inf")) or (value < low if low_ok else value <= low):
            raise argparse.ArgumentTypeError(f"{text} is not allowed; give {noun} {bound}{what}")
        return value

    convert.__name__ = f"{kind.__name__} {bound}"
    return convert


def _directory_text(text: str) -> str:
    from .paths import control_character

    if not text or control_character(text) is not None:
        raise argparse.ArgumentTypeError(f"{text!r} is not a directory name (empty or with control characters)")
    return text


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="grainpress", description="A numerical laboratory for granular compaction.")
    parser.add_argument("--version", action="version", version=f"grainpress {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def limits(p):
        p.add_argument("--max-steps", type=_number_type(int, 1, what=" (steps)"), default=None, metavar="N",
                       help="stop (with a checkpoint) after this many steps (>= 1)")
        p.add_argument("--max-wall-seconds", type=_number_type(float, 0, low_ok=False, what=" (seconds)"), default=None,
                       metavar="S", help="stop (with a checkpoint) after this much wall time, e.g. before a batch "
                                         "job's limit (> 0)")
        p.add_argument("--keep-checkpoints", type=_number_type(int, 1, what=" (checkpoints)"), default=3, metavar="K",
                       help="keep the newest K checkpoints (default 3, at least 1)")
        p.add_argument("--write-root", type=_directory_text, default=None, metavar="DIR",
                       help="directory under which the files a scenario writes (save stages, specimen.export) go "
                            "(default: the run directory)")
        p.add_argument("-q", "--quiet", action="store_true", help="no progress output")

    p = sub.add_parser("run", help="run a scenario file (default: the embedded default scenario)")
    p.add_argument("file", nargs="?", metavar="FILE", help="scenario TOML file")
    p.add_argument("-o", "--output", metavar="RUN_DIR", help="run directory (default: runs/<run.name>)")
    p.add_argument("--force", action="store_true", help="overwrite an existing run in RUN_DIR (only its own files)")
    p.add_argument("--validate-only", action="store_true", help="validate the scenario, print it normalized, exit")
    limits(p)
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("resume", help="continue a run from its newest checkpoint")
    p.add_argument("run_dir", metavar="RUN_DIR")
    p.add_argument("--restart", action="store_true",
                   help="when no checkpoint can be read, start the run again from step 0 (refused otherwise)")
    limits(p)
    p.set_defaults(func=cmd_resume)

    p = sub.add_parser("sweep", help="run a campaign of runs on Dask")
    p.add_argument("campaign", metavar="CAMPAIGN.toml")
    p.add_argument("--scheduler", metavar="ADDRESS", help="address of a running Dask scheduler, e.g. tcp://host:8786")
    p.add_argument("-o", "--output", metavar="DIR", help="directory of the run directories (default: the campaign's "
                                                       "output, else runs/<name> in the current directory)")
    p.add_argument("--workers", type=_number_type(int, 1, what=" (workers)"), metavar="N",
                   help="workers of the local cluster (default: one per core)")
    p.add_argument("--write-root", type=_directory_text, default=None, metavar="DIR",
                   help="directory under which the runs' written files (save stages, exports) go, instead of each "
                        "run directory; campaign.output may also lie below it")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("report", help="(re)write report.md of a run directory")
    p.add_argument("run_dir", metavar="RUN_DIR")
    p.set_defaults(func=cmd_report)

    p = sub.add_parser("export", help="export a run's snapshots and series")
    p.add_argument("run_dir", metavar="RUN_DIR")
    p.add_argument("--format", required=True, choices=["vtk", "csv", "xyzr", "lammps"])
    p.add_argument("-o", "--output", metavar="DIR", help="output directory (default: RUN_DIR/export/FORMAT, "
                                                         "RUN_DIR/vtk for vtk)")
    p.add_argument("--step", type=_number_type(int, 0, what=" (a step number)"), default=None,
                   help="only the snapshot of this step")
    p.set_defaults(func=cmd_export)

    p = sub.add_parser("check", help="run the few-second regression set against stored reference values")
    p.add_argument("cases", nargs="*", metavar="CASE", help="only these cases (default: all)")
    p.set_defaults(func=cmd_check)

    p = sub.add_parser("schema", help="print the Markdown reference of every scenario field (docs/scenarios.md)")
    p.add_argument("kind", nargs="?", metavar="KIND", help="only this scenario kind (default: all)")
    p.set_defaults(func=cmd_schema)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status (see the module docstring)."""
    from .log import configure_logging

    parser = build_parser()
    args = parser.parse_args(argv)
    configure_logging(quiet=bool(getattr(args, "quiet", False)))
    try:
        return args.func(args)
    except GrainpressError as exc:
        print(f"grainpress: error: {exc}", file=sys.stderr)
        return EXIT_USER_ERROR
    except KeyboardInterrupt:
        print("grainpress: interrupted", file=sys.stderr)
        return EXIT_SIGNAL["SIGINT"]


if __name__ == "__main__":
    sys.exit(main())
