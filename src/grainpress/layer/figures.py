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


def _save(fig, path, dpi=110) -> Path:
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def plot_fig3d_panels(cases: list[dict], path: Path, title: str = "") -> Path:
    """Fig. 3d for several materials: omega_c/omega_l against tau0, signal and first vibration, eq. (15).

    Each case: name, tau0, signal, first, tau_b, tau_cr, tau_vp (NaN: not drawn).
    """
    n = len(cases)
    cols = 3 if n > 2 else n
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows), squeeze=False)
    for ax, c in zip(axes.ravel(), cases):
        tau0 = np.asarray(c["tau0"])
        grid = np.linspace(tau0.min(), tau0.max(), 400)
        ax.plot(grid, frequency_ratio_eq15(grid, c["tau_b"], c["tau_cr"]), "k-", lw=1.0, label="eq. (15)")
        if np.isfinite(c.get("tau_vp", np.nan)):
            ax.plot(grid, frequency_ratio_eq15(grid, c["tau_vp"], c["tau_cr"]), "k:", lw=1.0,
                    label="eq. (15) from tau_vp")
        ax.plot(tau0, c["signal"], "o", ms=3, color="C0", label="pulse spacing")
        ax.plot(tau0, c["first"], "s", ms=2.5, mfc="none", color="C1", label="first vibration")
        for tau, name in ((c["tau_b"], "tau_b"), (c["tau_cr"], "tau_cr")):
            ax.axvline(tau, color="C3", ls="--", lw=0.7)
        ax.set_ylim(0.95, 1.38)
        ax.set_title(c["name"], fontsize=9)
        ax.set_xlabel("tau0 [-]", fontsize=8)
        ax.set_ylabel("omega_c / omega_l", fontsize=8)
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    axes[0, 0].legend(fontsize=6, loc="lower right")
    if title:
        fig.suptitle(title, fontsize=9)
    return _save(fig, path)


def plot_transition(cases: list[dict], path: Path, title: str = "") -> Path:
    """omega_c/omega_l against (tau0 - tau_b)/(tau_cr - tau_b): computed, the two-phase closed form, eq. (15).

    Each case: name, zeta (zone coordinate), signal, closed_form.
    """
    fig, ax = plt.subplots(figsize=(6.0, 3.8))
    z = np.linspace(0.0, 1.0, 200)
    ax.plot(z, 1.0 + z / 3.0, "k-", lw=1.2, label="eq. (15)")
    for k, c in enumerate(cases):
        ax.plot(c["zeta"], c["signal"], "o", ms=3, color=f"C{k}", label=c["name"])
        ax.plot(c["zeta"], c["closed_form"], "-", lw=0.8, color=f"C{k}")
    ax.set_xlabel("(tau0 - tau_b) / (tau_cr - tau_b)")
    ax.set_ylabel("omega_c / omega_l (pulse spacing)")
    ax.set_xlim(0.0, 1.0)
    ax.set_title(title or "points: model; lines: two-phase closed form", fontsize=9)
    ax.legend(fontsize=6, loc="lower right", ncol=2)
    return _save(fig, path)


def plot_pressure_components(cases: list[dict], path: Path, title: str = "") -> Path:
    """Figs. 3b/3c: peaks of P, P_g, P_p of the first pulse against tau0; P_p/(M g) against the zone coordinate.

    Each case: name, tau0, P, P_g, P_p [Pa], Pp_dimensionless, zeta, tau_b, tau_cr, alpha1, alpha2.
    """
    fig, axes = plt.subplots(1, 4, figsize=(15.0, 3.6))
    for k, c in enumerate(cases):
        col = f"C{k}"
        for ax, key in zip(axes[:3], ("P", "P_g", "P_p")):
            ax.plot(c["tau0"], np.asarray(c[key]) / 1e3, "-o", ms=2, lw=0.8, color=col, label=c["name"])
        axes[3].plot(c["zeta"], c["Pp_dimensionless"], "o", ms=2.5, color=col, label=c["name"])
        z = np.linspace(-0.6, 1.3, 200)
        axes[3].plot(z, c["alpha1"] + (c["alpha2"] - c["alpha1"]) * np.clip(z, 0.0, 1.0), "-", lw=0.6, color=col)
    for ax, lab in zip(axes[:3], ("total P", "gas P_g", "skeleton P_p")):
        ax.set_xlabel("tau0 [-]")
        ax.set_ylabel(f"peak {lab} [kPa]")
        ax.set_yscale("log")
    axes[3].set_xlim(-0.6, 1.3)
    axes[3].set_xlabel("(tau0 - tau_b) / (tau_cr - tau_b)")
    axes[3].set_ylabel("peak P_p / (M g); lines: eq. (3) at tau0")
    axes[0].legend(fontsize=6, loc="lower right")
    if title:
        fig.suptitle(title, fontsize=9)
    return _save(fig, path)


def plot_gas_loops(panels: list[tuple[str, list[dict]]], path: Path) -> Path:
    """Fig. 4: gas pressure P_g against deformation X over the first compression and release.

    panels: (title, cases); each case: label, X [m], P_g [Pa], stiffness [Pa/m] (eq. 11 line).
    """
    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 3.8), squeeze=False)
    for ax, (title, cases) in zip(axes[0], panels):
        for k, c in enumerate(cases):
            x = np.asarray(c["X"])
            ax.plot(x * 1e3, np.asarray(c["P_g"]) / 1e3, "-", lw=1.0, color=f"C{k}", label=c["label"])
            xl = np.array([0.0, x.max()])
            ax.plot(xl * 1e3, c["stiffness"] * xl / 1e3, ":", lw=0.8, color=f"C{k}")
        ax.axhline(0.0, color="0.6", lw=0.5)
        ax.set_xlabel("deformation X [mm]")
        ax.set_ylabel("gas pressure P_g [kPa]")
        ax.set_title(title, fontsize=9)
        ax.legend(fontsize=6, loc="upper left")
    return _save(fig, path)


def plot_relaxation_time(fig2_cases: list[dict], plateau_cases: list[dict], path: Path) -> Path:
    """tau_v sensitivity: Fig. 2 modes (left) and the Fig. 3d plateau above tau_cr (right) against tau_v.

    fig2_cases: label, tau_v, mode_code, marks {name: tau_v}; plateau_cases: name, tau_v, plateau, marks.
    """
    fig, (a, b) = plt.subplots(1, 2, figsize=(11.0, 3.8))
    for k, c in enumerate(fig2_cases):
        a.semilogx(c["tau_v"], np.asarray(c["mode_code"]) + 0.08 * (k - 1), "o-", ms=3, lw=0.8, color=f"C{k}",
                   label=c["label"])
        for name, tv in c["marks"].items():
            a.axvline(tv, color=f"C{k}", lw=0.6, ls={"tuned": "-", "Carman-Kozeny": "--", "Stokes": ":"}[name])
    a.set_yticks(range(4))
    a.set_yticklabels(["elastic", "single", "multiple", "prim. impact"], fontsize=7)
    a.set_xlabel("tau_v [s]  (lines: tuned -, Carman-Kozeny --, Stokes :)")
    a.set_title("Fig. 2 cases: mode against tau_v", fontsize=9)
    a.legend(fontsize=6)
    for k, c in enumerate(plateau_cases):
        b.semilogx(c["tau_v"], c["plateau"], "-", lw=1.0, color=f"C{k}", label=c["name"])
        for name, tv in c["marks"].items():
            if np.isfinite(tv):
                y = np.interp(np.log(tv), np.log(c["tau_v"]), c["plateau"])
                b.plot([tv], [y], {"tuned": "o", "Carman-Kozeny": "s", "Stokes": "^"}[name], color=f"C{k}", ms=4)
    b.axhline(4.0 / 3.0, color="k", lw=0.8)
    b.axhspan(0.95 * 4 / 3, 4 / 3, color="0.9")
    b.set_xlabel("tau_v [s]  (o tuned, s Carman-Kozeny, ^ Stokes)")
    b.set_ylabel("omega_c/omega_l above tau_cr")
    b.set_title("Fig. 3d plateau against tau_v (to the overdamped limit)", fontsize=9)
    b.legend(fontsize=6, loc="lower left")
    return _save(fig, path)
