"""Figures of the loose-layer model, drawn like the paper's Fig. 2 and Fig. 3d (matplotlib, Agg)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .model import LayerParameters, frequency_ratio_eq15  # noqa: E402
from .sweep import MODE_NAMES  # noqa: E402


def _draw_drop_test(ax_phase, ax_p, p: LayerParameters, series: dict, title: str = "", mode: str = ""):
    x = series["deformation"] * 1e3
    v = series["deformation_rate"]
    ax_phase.plot(x, v, lw=1.0, color="C0")
    ax_phase.axhline(0.0, color="0.6", lw=0.6)
    ax_phase.axvline(0.0, color="0.6", lw=0.6)
    for level, name in ((p.B, "B"), (p.B_cr, "B_cr")):
        if 0.0 < level <= 1.5 * max(np.max(series["deformation"]), 1e-12):
            ax_phase.axvline(level * 1e3, color="C3", ls="--", lw=0.8)
            ax_phase.text(level * 1e3, ax_phase.get_ylim()[1] * 0.9, f" {name}", color="C3", fontsize=8)
    ax_phase.set_xlabel("deformation X [mm]")
    ax_phase.set_ylabel("dX/dt [m/s]")
    ax_phase.set_title(f"phase diagram {title}".strip(), fontsize=9)
    t = series["time"] * 1e3
    ax_p.plot(t, series["total_pressure"] / 1e3, color="k", lw=1.2, label="total P")
    ax_p.plot(t, series["gas_pressure"] / 1e3, color="C0", lw=0.9, label="gas P_g")
    ax_p.plot(t, series["skeleton_pressure"] / 1e3, color="C1", lw=0.9, label="skeleton P_p")
    ax_p.axhline(0.0, color="0.6", lw=0.6)
    ax_p.set_xlabel("t [ms]")
    ax_p.set_ylabel("P [kPa]")
    ax_p.set_title(f"pressure on the bottom{' (' + mode + ')' if mode else ''}", fontsize=9)
    ax_p.legend(fontsize=7, loc="upper right")


def plot_drop_test(p: LayerParameters, series: dict, path: Path, title: str = "", mode: str = "") -> Path:
    """Fig. 2 panel: phase diagram (X, dX/dt) and total/gas/skeleton pressure versus time."""
    fig, (a, b) = plt.subplots(1, 2, figsize=(9.0, 3.4))
    _draw_drop_test(a, b, p, series, title, mode)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_fig2(cases: list[tuple[str, LayerParameters, dict, str]], path: Path) -> Path:
    """Fig. 2 a-c: one row (phase diagram, pressure) per (label, params, series, mode)."""
    fig, axes = plt.subplots(len(cases), 2, figsize=(9.0, 3.0 * len(cases)), squeeze=False)
    for row, (label, p, series, mode) in zip(axes, cases):
        _draw_drop_test(row[0], row[1], p, series, label, mode)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_frequency_ratio(tau0, ratio_measured, tau_b: float, tau_cr: float, path: Path, title: str = "",
                         ratio_first=None) -> Path:
    """Fig. 3d: omega_c/omega_l versus the initial bulk density, simulated and eq. (15)."""
    tau0 = np.asarray(tau0)
    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    grid = np.linspace(tau0.min(), tau0.max(), 400)
    ax.plot(grid, frequency_ratio_eq15(grid, tau_b, tau_cr), "k-", label="eq. (15)")
    ax.fill_between(grid, 0.95 * frequency_ratio_eq15(grid, tau_b, tau_cr), 1.05 * frequency_ratio_eq15(grid, tau_b, tau_cr),
                    color="0.85", label="eq. (15) +-5 %")
    ax.plot(tau0, ratio_measured, "o", ms=3.5, color="C0", label="simulated (maxima spacing)")
    if ratio_first is not None:
        ax.plot(tau0, ratio_first, "s", ms=2.5, mfc="none", color="C1", label="simulated (first compression period)")
    for tau, name in ((tau_b, "tau_b"), (tau_cr, "tau_cr")):
        ax.axvline(tau, color="C3", ls="--", lw=0.8)
        ax.text(tau, 0.98, name, color="C3", fontsize=8, ha="center", va="top", transform=ax.get_xaxis_transform())
    ax.set_xlabel("initial bulk density tau0 [-]")
    ax.set_ylabel("omega_c / omega_l")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_mode_diagram(drop_height, tau0, mode, tau_b: float, tau_cr: float, path: Path, title: str = "",
                      h_elastic=None, h_critical=None) -> Path:
    """Mode diagram: the mode of every run on the (tau0, drop height) grid."""
    from matplotlib.colors import ListedColormap

    drop_height = np.asarray(drop_height)
    tau0 = np.asarray(tau0)
    mode = np.asarray(mode)
    cmap = ListedColormap(["0.8", "C0", "C1", "C2", "C3"])
    fig, ax = plt.subplots(figsize=(6.0, 4.0))
    mesh = ax.pcolormesh(tau0, drop_height, mode + 1, cmap=cmap, vmin=-0.5, vmax=4.5, shading="nearest")
    cb = fig.colorbar(mesh, ax=ax, ticks=range(5))
    cb.ax.set_yticklabels(["overdamped", *MODE_NAMES], fontsize=7)
    if h_elastic is not None:
        ax.plot(tau0, h_elastic, "k--", lw=1.0, label="h from V''_cr, eq. (5)")
    if h_critical is not None:
        ax.plot(tau0, h_critical, "k:", lw=1.2, label="h from V'''_cr, eq. (13)")
    for tau in (tau_b, tau_cr):
        ax.axvline(tau, color="w", lw=0.8)
    ax.set_yscale("log")
    ax.set_ylim(drop_height.min(), drop_height.max())
    ax.set_xlabel("initial bulk density tau0 [-]")
    ax.set_ylabel("drop height h [m]")
    ax.set_title(title, fontsize=9)
    if h_elastic is not None or h_critical is not None:
        ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
