"""``report.md``: what ran, where, how long, the key results and the figures.

Markdown (renders on GitHub, in JupyterLab and in VS Code) with PNG figures beside it:
the protocol's figures (listed in metadata.json: drawn from the run directory by
:mod:`.protocol_figures`, or by ``engine.figures`` for fem and layer) and a panel plot
of the time series.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from ..io.atomic import write_text_atomic
from ..io.rundir import RunDir
from ..io.series import read_series
from ..io.snapshots import list_snapshots
from ..io.vtk import vtu_files
from .figures import MAX_PANELS, plot_series, series_panels

_METADATA_ROWS = [("name", "name"), ("kind", "kind"), ("status", "status"), ("seed", "seed"),
                  ("steps", "steps"), ("simulated time [s]", "time"), ("wall time [s]", "wall_time_s"),
                  ("started", "started"), ("ended", "ended"), ("host", "host"), ("threads", "threads"),
                  ("grainpress", "grainpress"), ("numba", "numba"), ("numpy", "numpy"), ("python", "python"),
                  ("HDF5", "hdf5")]


def _cell(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, float):
        text = f"{value:.6g}"
    else:
        text = str(value)
    return text.replace("|", "\\|").replace("\n", " ")


def _table(rows: list[tuple[str, Any]], header: tuple[str, str]) -> list[str]:
    out = [f"| {header[0]} | {header[1]} |", "|---|---|"]
    out += [f"| {_cell(k)} | {_cell(v)} |" for k, v in rows]
    return out


def write_report(run_dir: str | Path, figures: list[str] | None = None,
                 metadata: dict[str, Any] | None = None) -> Path:
    """Write ``report.md`` (and ``series.png``) into a run directory; return its path.

    ``metadata``: what to report instead of metadata.json (the runner passes the final
    metadata, written only after the report, so that a run is complete only with its report).
    """
    rd = RunDir(run_dir)
    md = metadata if metadata is not None else rd.metadata()
    scenario = rd.scenario_dict() if rd.scenario_json.is_file() else {}
    lines = [f"# {md.get('name', 'run')} ({md.get('kind', '?')})", ""]
    lines += ["## Run", ""] + _table([(label, md.get(key)) for label, key in _METADATA_ROWS if key in md],
                                     ("field", "value")) + [""]
    if md.get("error"):
        lines += [f"**Error:** {md['error']}", ""]
    if md.get("figure_error"):
        lines += [f"**The protocol's figures could not be drawn:** {md['figure_error']}", ""]
    summary = rd.summary()
    if summary:
        lines += ["## Summary", ""] + _table(sorted(summary.items()), ("quantity", "value")) + [""]
    figure_names = list(figures if figures is not None else md.get("figures", []))
    if rd.series_h5.is_file():
        series = read_series(rd.series_h5)
        path = plot_series(series, rd.path / "series.png")
        if path is not None:
            panels = series_panels(series)
            lines += ["## Time series", "", f"{len(series.get('step', []))} rows; columns: "
                      + ", ".join(f"`{c}`" for c in series), "", "![time series](series.png)", ""]
            caption = [f"`series.png`: {len(panels['plotted'])} columns against time"]
            if panels["empty"]:
                caption.append("not drawn, no finite value: " + ", ".join(f"`{c}`" for c in panels["empty"]))
            if panels["left_out"]:
                caption.append(f"not drawn (more than {MAX_PANELS} panels): "
                               + ", ".join(f"`{c}`" for c in panels["left_out"]))
            lines += ["; ".join(caption) + " (all columns are in `series.h5` and `series.csv`).", ""]
    if figure_names:
        lines += ["## Figures", ""]
        for name in figure_names:
            if (rd.path / name).is_file():
                lines += [f"![{Path(name).stem}]({name})", ""]
    files = ["- `series.h5` / `series.csv`: the time series",
             f"- `snapshots/`: {len(list_snapshots(rd.snapshots_dir))} snapshots (HDF5)"]
    families = vtu_files(rd.vtk_dir)
    if families:
        files.append("- `vtk/`: " + ", ".join(f"`{f}.pvd` ({len(v)} files)" for f, v in families.items())
                     + " (open the .pvd files in ParaView)")
    files.append("- `checkpoints/`: exact checkpoints (`grainpress resume` continues from the newest)")
    lines += ["## Files", ""] + files + [""]
    lines += ["## Scenario (normalized)", "", "```json", json.dumps(scenario, indent=2), "```", ""]
    write_text_atomic(rd.report_md, "\n".join(lines), durable=False)
    return rd.report_md
