"""The protocol figures of a finished run, drawn from its run directory.

One function per scenario kind reads what the run saved (``series.h5``, the last
snapshot, ``scenario.json``) and writes the kind's PNG figures beside them:

* ``dem``: ``packing_fraction.png``, ``kinetic_energy.png`` against time;
* ``lab``: ``stress_strain.png``, ``volumetric_strain.png``, ``kinetic_energy.png``, ``q_p.png``;
* ``bonded``: ``stress_strain.png``, ``bonds.png`` and, with at least 10 broken bonds,
  ``broken_bonds.png``.

:func:`draw_protocol_figures` picks the function by the run's kind and returns None for
a kind drawn elsewhere (``fem`` and ``layer`` still draw theirs in ``engine.figures``: the
loose layer's figure needs every output sample, which the series holds only with
``record_every = 1``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

import numpy as np

from ..io.rundir import RunDir
from ..io.series import read_series
from ..io.snapshots import list_snapshots, read_snapshot

#: the bonded specimen's broken-bond profile: this many layers between the platens
BOND_LAYERS = 26
#: fewer broken bonds than this: no ``broken_bonds.png``
MIN_BROKEN_BONDS = 10


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _run_name(rd: RunDir) -> str:
    return str(rd.scenario_dict().get("run", {}).get("name", ""))


def _column(series: dict[str, np.ndarray], name: str) -> np.ndarray:
    if name in series:
        return np.asarray(series[name], dtype=float)
    n = len(series.get("step", []))
    return np.full(n, np.nan)


def dem_figures(run_dir: str | Path) -> list[Path]:
    """``packing_fraction.png`` and ``kinetic_energy.png`` against time, from ``series.h5``."""
    plt = _pyplot()
    rd = RunDir(run_dir)
    series = read_series(rd.series_h5)
    name = _run_name(rd)
    t = _column(series, "time")
    paths = []
    for col, label, log in (("packing_fraction", "packing fraction [-]", False),
                            ("kinetic_energy", "kinetic energy [J]", True)):
        fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
        y = _column(series, col)
        if log and np.any(y > 0):
            ax.semilogy(t[y > 0], y[y > 0], "-")
        else:
            ax.plot(t, y, "-")
        ax.set_xlabel("time [s]")
        ax.set_ylabel(label)
        ax.set_title(f"{name}: {label.split(' [')[0]}")
        ax.grid(True, alpha=0.3)
        fig.tight_layout()
        path = rd.path / f"{col}.png"
        fig.savefig(path)
        plt.close(fig)
        paths.append(path)
    return paths


def _lab_stage_types(scenario: dict[str, Any]) -> list[str]:
    """The types of the lab engine's stages: the scenario's stages, then ``probe`` for a
    ``[probe]`` table (``LabScenario.all_stages``)."""
    types = [str(s.get("type", "")) for s in scenario.get("stages") or []]
    if scenario.get("probe") is not None:
        types.append("probe")
    return types


def lab_figures(run_dir: str | Path) -> list[Path]:
    """stress_strain.png, volumetric_strain.png, kinetic_energy.png, q_p.png from
    ``series.h5``.  The first two show the shear stages (triaxial, oedometer); a test
    without one (a hold and a probe from a saved state) shows its own stages there
    instead, and says so in the title."""
    plt = _pyplot()
    rd = RunDir(run_dir)
    scenario = rd.scenario_dict()
    stages = _lab_stage_types(scenario)
    series = read_series(rd.series_h5)
    r = {k: _column(series, k) for k in ("time", "stage", "sigma_z", "p", "q", "eps_z", "eps_v", "kinetic_energy")}
    kinds = np.array([stages[int(i)] if int(i) < len(stages) else "" for i in r["stage"]])
    sr = {k: v[np.isin(kinds, ("triaxial", "oedometer"))] for k, v in r.items()}
    name = _run_name(rd)
    shear_title = ""
    if not sr["time"].size:  # no shear stage: the stress-strain response of the stages there are
        sr = {k: v[kinds != "consolidate"] for k, v in r.items()} if np.any(kinds != "consolidate") else r
        shear_title = " (" + ", ".join(dict.fromkeys(s for s in stages if s != "save")) + ")"
    specs = [
        ("stress_strain", sr["eps_z"], [(sr["sigma_z"] / 1e3, "axial stress"), (sr["q"] / 1e3, "q = s_a - s_l")],
         "axial strain [-]", "stress [kPa]", False),
        ("volumetric_strain", sr["eps_z"], [(sr["eps_v"], "volumetric strain (compression +)")], "axial strain [-]",
         "volumetric strain [-]", False),
        ("kinetic_energy", r["time"], [(r["kinetic_energy"], "kinetic energy")], "time [s]", "kinetic energy [J]", True),
        ("q_p", r["p"] / 1e3, [(r["q"] / 1e3, "stress path")], "p [kPa]", "q [kPa]", False),
    ]
    paths = []
    for fname, x, ys, xl, yl, log in specs:
        fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
        for y, lab in ys:
            if log:
                m = y > 0
                ax.semilogy(x[m], y[m], "-", label=lab)
            else:
                ax.plot(x, y, "-", label=lab)
        ax.set_xlabel(xl)
        ax.set_ylabel(yl)
        ax.set_title(f"{name}: {fname.replace('_', ' ')}"
                     + (shear_title if fname in ("stress_strain", "volumetric_strain") else ""))
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        path = rd.path / f"{fname}.png"
        fig.savefig(path)
        plt.close(fig)
        paths.append(path)
    return paths


def bonded_figures(run_dir: str | Path) -> list[Path]:
    """``stress_strain.png`` (axial top/bottom and radial stress against dz/H0) and
    ``bonds.png`` (intact/damaged/broken counts against dz/H0) from ``series.h5``; with at
    least 10 broken bonds in the last snapshot also ``broken_bonds.png``: where they broke
    (x, z) and their histogram over 26 layers between the platens."""
    from ..analysis.bonds import bond_histogram

    plt = _pyplot()
    rd = RunDir(run_dir)
    series = read_series(rd.series_h5)
    c = {k: _column(series, k) for k in ("axial_strain", "top_stress", "bottom_stress", "radial_stress",
                                         "intact_bonds", "damaged_bonds", "broken_bonds")}
    paths = []
    fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
    ax.plot(c["axial_strain"], c["top_stress"] / 1e6, label="top platen")
    ax.plot(c["axial_strain"], c["bottom_stress"] / 1e6, "--", label="bottom platen")
    ax.plot(c["axial_strain"], c["radial_stress"] / 1e6, label="radial")
    ax.set_xlabel("nominal axial strain dz/H0 [-]")
    ax.set_ylabel("stress [MPa]")
    ax.legend()
    fig.tight_layout()
    paths.append(rd.path / "stress_strain.png")
    fig.savefig(paths[-1])
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
    for k in ("intact_bonds", "damaged_bonds", "broken_bonds"):
        ax.plot(c["axial_strain"], c[k], label=k.replace("_", " "))
    ax.set_xlabel("nominal axial strain dz/H0 [-]")
    ax.set_ylabel("bonds [-]")
    ax.legend()
    fig.tight_layout()
    paths.append(rd.path / "bonds.png")
    fig.savefig(paths[-1])
    plt.close(fig)
    snaps = list_snapshots(rd.snapshots_dir)
    snap = read_snapshot(snaps[-1][1]) if snaps else {}
    bonds = snap.get("bonds")
    if bonds is not None and "position" in bonds:
        broken = np.asarray(bonds["state"]) == 2
        if broken.sum() >= MIN_BROKEN_BONDS:
            pos = np.asarray(bonds["position"], dtype=float).reshape(-1, 3)
            wall_z = np.asarray(snap["walls"]["point"], dtype=float).reshape(-1, 3)[:, 2]
            edges = np.linspace(float(wall_z[0]), float(wall_z[1]), BOND_LAYERS + 1)
            hist = bond_histogram(pos, edges, axis=2, mask=broken)
            fig, ax = plt.subplots(1, 2, figsize=(9, 5), dpi=100, gridspec_kw={"width_ratios": [1.3, 1]})
            ax[0].plot(pos[broken, 0] * 1e3, pos[broken, 2] * 1e3, ".", ms=3)
            ax[0].set_xlabel("x [mm]")
            ax[0].set_ylabel("z [mm]")
            ax[0].set_aspect("equal")
            ax[1].barh(0.5 * (edges[1:] + edges[:-1]) * 1e3, hist, height=np.diff(edges) * 1e3)
            ax[1].set_xlabel("broken bonds per layer [-]")
            fig.tight_layout()
            paths.append(rd.path / "broken_bonds.png")
            fig.savefig(paths[-1])
            plt.close(fig)
    return paths


#: the kinds whose figures report/ draws, and the function that draws them
PROTOCOL_FIGURES: dict[str, Callable[[str | Path], list[Path]]] = {
    "dem": dem_figures, "lab": lab_figures, "bonded": bonded_figures,
}


def draw_protocol_figures(run_dir: str | Path) -> list[Path] | None:
    """The protocol figures of the run in ``run_dir`` by its kind (``scenario.json``);
    None for a kind not drawn here (the engine's ``figures`` draws it, where it has one)."""
    rd = RunDir(run_dir)
    draw = PROTOCOL_FIGURES.get(str(rd.scenario_dict().get("kind", "")))
    return None if draw is None else draw(rd.path)
