"""Figures the run machinery draws itself (the engines draw their protocol's figures)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np


def plot_series(series: dict[str, np.ndarray], path: str | Path, max_panels: int = 12) -> Path | None:
    """Small multiples of every time-series column against time; None if nothing to plot."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if "time" not in series or len(series["time"]) < 1:
        return None
    columns = [c for c in series if c not in ("step", "time")][:max_panels]
    if not columns:
        return None
    ncols = min(3, len(columns))
    nrows = math.ceil(len(columns) / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(4 * ncols, 2.6 * nrows), squeeze=False)
    t = series["time"]
    for ax, name in zip(axes.flat, columns):
        ax.plot(t, series[name], lw=1)
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("time [s]", fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in list(axes.flat)[len(columns):]:
        ax.set_visible(False)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
