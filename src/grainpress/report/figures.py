"""``series.png``, the panel plot of every run's time series (the protocol figures of
each kind are in :mod:`.protocol_figures`)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

#: panels of series.png: every column up to this many (the rest is named in report.md)
MAX_PANELS = 24


def series_panels(series: dict[str, np.ndarray], max_panels: int = MAX_PANELS) -> dict[str, list[str]]:
    """Which columns of a series :func:`plot_series` draws: ``{"plotted", "empty",
    "left_out"}`` (``empty``: no finite value, so nothing to draw; ``left_out``: past the
    panel limit).  ``step`` and ``time`` are the axes, not panels."""
    columns = [c for c in series if c not in ("step", "time")]
    empty = [c for c in columns if not np.isfinite(np.asarray(series[c], dtype=float)).any()]
    drawable = [c for c in columns if c not in empty]
    return {"plotted": drawable[:max_panels], "empty": empty, "left_out": drawable[max_panels:]}


def plot_series(series: dict[str, np.ndarray], path: str | Path, max_panels: int = MAX_PANELS) -> Path | None:
    """Small multiples of the time-series columns against time (see :func:`series_panels`
    for which); None if nothing to plot.  The columns not drawn are named under the panels."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if "time" not in series or len(series["time"]) < 1:
        return None
    panels = series_panels(series, max_panels)
    columns = panels["plotted"]
    if not columns:
        return None
    ncols = min(3, len(columns))
    nrows = math.ceil(len(columns) / ncols)
    notes = []
    if panels["empty"]:
        notes.append("no finite value: " + ", ".join(panels["empty"]))
    if panels["left_out"]:
        notes.append(f"not drawn (more than {max_panels} panels): " + ", ".join(panels["left_out"]))
    # a fixed layout (tight_layout measures every tick label, most of the drawing time)
    w, h, foot = 4.0 * ncols, 2.4 * nrows + 0.3, 0.25 * len(notes)
    fig, axes = plt.subplots(nrows, ncols, figsize=(w, h + foot), squeeze=False)
    fig.subplots_adjust(left=0.75 / w, right=1 - 0.15 / w, bottom=(0.45 + foot) / (h + foot),
                        top=1 - 0.3 / (h + foot), wspace=0.35, hspace=0.75)
    t = series["time"]
    for ax, name in zip(axes.flat, columns):
        ax.plot(t, series[name], lw=1)
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("time [s]", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.yaxis.get_offset_text().set_fontsize(7)
        ax.xaxis.get_offset_text().set_fontsize(7)
    for ax in list(axes.flat)[len(columns):]:
        ax.set_visible(False)
    for i, note in enumerate(notes):
        fig.text(0.01, 0.08 / (h + foot) + 0.25 * (len(notes) - 1 - i) / (h + foot), note, fontsize=7, va="bottom")
    path = Path(path)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
