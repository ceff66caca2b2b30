"""Runs of the viscoelastic-lattice study (Selvaraju, Joshi & Karanjgaokar, JMPS 2024) and the
tables and figures of validation/viscoelastic_lattices.md.

    PYTHONPATH=src .venv/bin/python validation/viscoelastic_lattices_runs.py [--quick] [--only NAME ...]
                                                                              [--volumetric FORM]
    .venv/bin/python validation/viscoelastic_lattices_runs.py --sweep runs/viscoelastic-lattice-grid
    .venv/bin/python validation/viscoelastic_lattices_runs.py --sweep runs/viscoelastic-random-periodic \
        --grid runs/viscoelastic-lattice-grid

Each case is the scenario file scenarios/viscoelastic/{square,hexagonal}_lattice.toml (its
volumetric form, logarithmic, and solver regularization, 1e-3) with the Prony terms, rate
and mesh overridden, built into the ``fem`` engine; this script drives
its FemSystem with the study's protocol itself so as to record, every implicit load step,
the force, porosity, energies and the volume-averaged pressure (which the run series does
not hold), and to end the loading where the pores stop closing:

* loading at the nominal strain rate until the porosity reaches ``target_porosity`` or
  stops falling (the engine's porosity turns back up once the last pores are nearly
  closed, see the document), or ``target_strain``;
* unloading at the same rate back to zero cell strain (``FemSystem.start_unloading``).

Writes validation/figures/viscoelastic_*.png and validation/figures/viscoelastic_runs.json
(the table rows), and prints the table.  ``run_case`` is also used by the down-scaled study
test (tests/studies/test_viscoelastic_lattices.py).
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT / "src") not in sys.path:
    sys.path.insert(0, str(ROOT / "src"))

from grainpress.analysis import viscoelastic as ve  # noqa: E402
from grainpress.campaign.sweep import set_path  # noqa: E402
from grainpress.scenario import scenario_from_dict  # noqa: E402

SCEN = ROOT / "scenarios" / "viscoelastic"
FIG = ROOT / "validation" / "figures"
TAU_G = 0.55
ARRAYS = ("time", "strain", "stress", "porosity", "viscous", "stored", "damping", "external", "p_bar", "stage")


def material_overrides(G_hat: float, tau_hat: float) -> dict:
    """Prony terms of eq. (3) for G0/Ginf = K0/Kinf = G_hat and tau_g/tau_k = tau_hat
    (tau_hat = 0: no bulk relaxation)."""
    g1 = 1.0 - 1.0 / G_hat
    return {"material.shear_prony": [[g1, TAU_G]],
            "material.bulk_prony": [] if tau_hat == 0 else [[g1, TAU_G / tau_hat]]}


def run_case(lattice: str = "square", G_hat: float = 85.5, tau_hat: float = 1.0, rate: float = 0.03,
             n_triangles: int | None = None, strain_step: float = 0.01, target_porosity: float | None = None,
             target_strain: float | None = None, unload: bool = True, keep_fields: bool = False,
             overrides: dict | None = None) -> dict:
    """One load-unload case; returns the recorded histories (1D arrays, one entry per load
    step, the unloaded initial state first) and the case's metadata.  ``overrides``: more
    dotted scenario paths to set (e.g. ``{"material.young": 1e8}``)."""
    data = tomllib.loads((SCEN / f"{lattice}_lattice.toml").read_text())
    data = copy.deepcopy(data)
    over = {"loading.strain_rate": rate, "solver.load_step": strain_step / rate, **material_overrides(G_hat, tau_hat)}
    if n_triangles is not None:
        over["geometry.n_triangles"] = n_triangles
    if target_porosity is not None:
        over["loading.target_porosity"] = target_porosity
    if target_strain is not None:
        over["loading.target_strain"] = target_strain
    over.update(overrides or {})
    for k, v in over.items():
        set_path(data, k, v)
    sc = scenario_from_dict(data, source=f"{lattice} G_hat={G_hat} tau_hat={tau_hat} rate={rate}")
    t0 = time.perf_counter()
    eng = sc.build()
    s = eng.system
    L0x, L0y = float(s.cell0[0]), float(s.cell0[1])
    cols = {k: [] for k in ARRAYS}
    fields = {}

    def record(stage):
        e = s.energies()
        st = s.element_stress()
        area = ve.element_areas(s.x, s.tri)
        cols["time"].append(s.time)
        cols["strain"].append(s.cell_strain())
        cols["stress"].append(-s.cell_force[1] / L0x)   # F / A0 per unit thickness, compression > 0
        cols["porosity"].append(1.0 - s.packing_fraction())
        cols["viscous"].append(e["viscous"])
        cols["stored"].append(e["stored"])
        cols["damping"].append(e["damping"])      # work of the solver's regularization
        cols["external"].append(e["external"])
        cols["p_bar"].append(ve.volume_averaged_pressure(st, area))
        cols["stage"].append(stage)
        return st

    record(0)
    load = sc.loading
    dt = sc.solver.load_step
    status = "ok"
    try:
        while True:
            s.implicit_step(dt)
            st = record(0)
            phi = cols["porosity"]
            if keep_fields:
                fields["loaded"] = (s.x.copy(), st)
            if phi[-1] <= load.target_porosity or s.cell_strain() >= load.target_strain - 1e-12:
                break
            if len(phi) > 2 and phi[-1] > phi[-2]:
                break  # the pores no longer close
        i_load = len(cols["time"]) - 1
        if unload:
            s.start_unloading()
            while s.cell_strain() > 1e-12:
                s.implicit_step(dt)
                st = record(1)
                if keep_fields and cols["stress"][-1] <= 1e-3 * cols["stress"][i_load] and "transition" not in fields:
                    fields["transition"] = (s.x.copy(), st)
    except Exception as exc:  # noqa: BLE001 - reported in the table
        status = f"stopped: {exc}"
        i_load = len(cols["time"]) - 1 if "i_load" not in locals() else i_load
    wall = time.perf_counter() - t0
    out = {k: np.array(v, dtype=np.float64) for k, v in cols.items()}
    m = sc.material
    G0 = m.young / (2 * (1 + m.poisson))
    K0 = m.young / (3 * (1 - 2 * m.poisson))
    out.update(lattice=lattice, G_hat=G_hat, tau_hat=tau_hat, rate=rate, E0=m.young, nu0=m.poisson, G0=G0, K0=K0,
               L0y=L0y, i_load=i_load, wall=wall, status=status, n_elements=int(s.mesh.n_elements),
               n_triangles=int(sc.geometry.n_triangles), fields=fields, tri=s.tri.copy(),
               regularization=float(sc.solver.regularization), volumetric=str(m.volumetric))
    return out


def analyse(c: dict) -> dict:
    """The paper's quantities of one case (loading branch: samples 0..i_load)."""
    i = c["i_load"]
    t, e, st = c["time"][: i + 1], c["strain"][: i + 1], c["stress"][: i + 1]
    nu = ve.poisson_ratio(t, c["G0"], c["K0"], c["G_hat"], c["G_hat"], TAU_G, c["tau_hat"])
    sig = ve.normalized_force(st, c["E0"], nu)
    er = ve.energy_ratio(c["viscous"][: i + 1], c["stored"][: i + 1])
    fit = ve.two_regime_fit(e, sig, er["ratio"])
    phi, phi0 = c["porosity"][: i + 1], float(c["porosity"][0])
    pf = ve.porosity_fit(e, phi, phi0)
    try:
        ecr = ve.critical_strain(phi0, pf["alpha"], pf["n"])
    except Exception:  # noqa: BLE001
        ecr = float("nan")
    ext = c["external"][i] if "external" in c else float("nan")
    row = {"lattice": c["lattice"], "G_hat": c["G_hat"], "tau_hat": c["tau_hat"], "rate": c["rate"],
           "elements": c["n_elements"], "phi0": phi0, "phi_min_over_phi0": float(phi.min() / phi0),
           "strain_at_load_end": float(e[-1]), "sigma_bar_peak": float(sig.max()),
           "E_peak": er["peak"], "E_peak_strain": float(e[er["peak_index"]]), **{f"fit_{k}": v for k, v in fit.items()},
           "alpha": pf["alpha"], "n": pf["n"], "r2_porosity": pf["r2"], "e_cr_model": ecr,
           "t_cr_model": ecr / c["rate"] if np.isfinite(ecr) else float("nan"),
           "t_load_end_sim": float(t[-1]), "wall_s": c["wall"], "status": c["status"],
           "steps": int(c["time"].size - 1), "regularization": c.get("regularization", float("nan")),
           "volumetric": c.get("volumetric", ""),
           "damping_over_external_at_load_end": float(c["damping"][i] / ext) if "damping" in c and ext > 0
           else float("nan")}
    for at in (0.1, 0.2):
        ok = at <= e[-1]
        row[f"sigma_bar_at_{at}"] = float(np.interp(at, e, sig)) if ok else float("nan")
        row[f"phi_over_phi0_at_{at}"] = float(np.interp(at, e, phi / phi0)) if ok else float("nan")
    if c["stage"].max() > 0 and c["stress"][i] > 0:
        rec = ve.porosity_recovery(c["strain"], c["porosity"], c["stress"], i)
        row.update(recovery_elastic=rec["elastic"], recovery_viscoelastic=rec["viscoelastic"],
                   recovery_elastic_fraction=rec["elastic_fraction"], recovery_transition_strain=rec["transition_strain"],
                   phi_end_over_phi0=rec["phi_end"] / phi0)
    g, _ = ve.relaxation_moduli_ratio(c["time"], c["G_hat"], c["G_hat"], TAU_G, c["tau_hat"])
    pg = c["p_bar"] / (c["G0"] * g)
    row.update(p_over_G_min=float(pg.min()), p_over_G_max=float(pg.max()))
    return row


CASES = {  # name: (lattice, G_hat, tau_hat, rate)
    **{f"{lat}-G85.5-t1-r{r}": (lat, 85.5, 1.0, r) for lat in ("square", "hexagonal") for r in (0.03, 0.3, 1.0)},
    **{f"square-G85.5-t{th}-r0.03": ("square", 85.5, th, 0.03) for th in (0.0, 0.5, 2.0, 10.0)},
    **{f"square-G1.5-t{th}-r0.03": ("square", 1.5, th, 0.03) for th in (0.0, 1.0, 10.0)},
}


def _figures(cases: dict, rows: dict):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    FIG.mkdir(parents=True, exist_ok=True)
    ls = {0.03: "-", 0.3: "--", 1.0: ":"}

    def loading(c):
        i = c["i_load"]
        nu = ve.poisson_ratio(c["time"][: i + 1], c["G0"], c["K0"], c["G_hat"], c["G_hat"], TAU_G, c["tau_hat"])
        return c["strain"][: i + 1], ve.normalized_force(c["stress"][: i + 1], c["E0"], nu)

    # Fig. 3 / 10(a): normalized force, both lattices, three rates; with the eq. (6) fits
    fig, axs = plt.subplots(1, 3, figsize=(13, 4))
    for name, c in cases.items():
        if c["G_hat"] != 85.5 or c["tau_hat"] != 1.0:
            continue
        x, y = loading(c)
        col = "C0" if c["lattice"] == "square" else "C3"
        axs[0].plot(x, y, ls[c["rate"]], color=col, label=f"{c['lattice']} {c['rate']} 1/s")
        r = rows[name]
        xf = np.linspace(max(x[1], 1e-3), x[-1], 100)
        model = np.where(xf <= r["fit_threshold"], r["fit_S0"] * xf ** r["fit_beta0"],
                         r["fit_S1"] * xf ** r["fit_beta1"]) if np.isfinite(r["fit_threshold"]) \
            else r["fit_S1"] * xf ** r["fit_beta1"]
        axs[0].plot(xf, model, color="k", lw=0.6)
        er = ve.energy_ratio(c["viscous"][: c["i_load"] + 1], c["stored"][: c["i_load"] + 1])
        axs[1].plot(x, er["ratio"], ls[c["rate"]], color=col)
        axs[2].plot(x, c["porosity"][: c["i_load"] + 1] / c["porosity"][0], ls[c["rate"]], color=col)
        xp = np.linspace(0, x[-1], 100)
        axs[2].plot(xp, ve.porosity_model(xp, r["phi0"], r["alpha"], r["n"]) / r["phi0"], color="k", lw=0.6)
    axs[0].set(xlabel="normalized displacement", ylabel="normalized force (eq. 5)", yscale="log", xscale="log",
               title="G0/Ginf = 85.5, tau_g/tau_k = 1 (black: eq. 6 fit)")
    axs[0].legend(fontsize=7)
    axs[1].set(xlabel="normalized displacement", ylabel="D_visc / W_elastic", yscale="log", title="energy ratio (Fig. 4)")
    axs[2].set(xlabel="normalized displacement", ylabel="phi / phi0", title="porosity (Fig. 7/10b; black: eq. 10)")
    fig.tight_layout()
    fig.savefig(FIG / "viscoelastic_lattices_rates.png", dpi=110)
    plt.close(fig)

    # tau_hat sweep at 0.03 1/s, square, G_hat = 85.5 (Figs. 3, 4, 7 solid lines)
    fig, axs = plt.subplots(1, 3, figsize=(13, 4))
    sweep = sorted((c for c in cases.values() if c["lattice"] == "square" and c["G_hat"] == 85.5 and c["rate"] == 0.03),
                   key=lambda c: c["tau_hat"])
    for k, c in enumerate(sweep):
        x, y = loading(c)
        er = ve.energy_ratio(c["viscous"][: c["i_load"] + 1], c["stored"][: c["i_load"] + 1])
        lab = f"tau_g/tau_k = {c['tau_hat']:g}"
        axs[0].plot(x, y, color=f"C{k}", label=lab)
        axs[1].plot(x, er["ratio"], color=f"C{k}")
        axs[2].plot(x, c["porosity"][: c["i_load"] + 1] / c["porosity"][0], color=f"C{k}")
    axs[0].set(xlabel="normalized displacement", ylabel="normalized force (eq. 5)", title="square, 85.5, 0.03 1/s")
    axs[0].legend(fontsize=7)
    axs[1].set(xlabel="normalized displacement", ylabel="D_visc / W_elastic")
    axs[2].set(xlabel="normalized displacement", ylabel="phi / phi0")
    fig.tight_layout()
    fig.savefig(FIG / "viscoelastic_lattices_tau_sweep.png", dpi=110)
    plt.close(fig)

    # Fig. 13: porosity on loading and unloading, elastic / viscoelastic parts
    rec = [c for c in cases.values() if c["lattice"] == "square" and c["rate"] == 0.03 and c["tau_hat"] in (0.0, 1.0, 10.0)
           and c["stage"].max() > 0]
    rec.sort(key=lambda c: (c["G_hat"], c["tau_hat"]))
    if rec:
        fig, axs = plt.subplots(2, 3, figsize=(12, 7), squeeze=False)
        for c in rec:
            r = 0 if c["G_hat"] == 1.5 else 1
            k = {0.0: 0, 1.0: 1, 10.0: 2}[c["tau_hat"]]
            ax = axs[r, k]
            i = c["i_load"]
            p = c["porosity"] / c["porosity"][0]
            ax.plot(c["strain"][: i + 1], p[: i + 1], "b-")
            if c["stress"][i] > 0:
                rr = ve.porosity_recovery(c["strain"], c["porosity"], c["stress"], i)
                j = rr["transition_index"]
                ax.plot(c["strain"][i: j + 1], p[i: j + 1], "r-")
                ax.plot(c["strain"][j:], p[j:], "g-")
                ax.plot(c["strain"][j], p[j], "kx")
            ax.set(title=f"G_hat={c['G_hat']:g}, tau_hat={c['tau_hat']:g}", xlabel="normalized displacement",
                   ylabel="phi / phi0")
        fig.tight_layout()
        fig.savefig(FIG / "viscoelastic_lattices_recovery.png", dpi=110)
        plt.close(fig)

    # Fig. 14-15: triaxiality at the loaded state and p_bar/G histories
    fig, axs = plt.subplots(1, 3, figsize=(13, 4))
    fc = cases.get("square-G85.5-t10.0-r0.03") or next(iter(cases.values()))
    for ax, key in zip(axs[:2], ("loaded", "transition")):
        if key in fc["fields"]:
            x, st = fc["fields"][key]
            T = ve.triaxiality(st)
            tpc = ax.tripcolor(x[:, 0] * 1e3, x[:, 1] * 1e3, fc["tri"], facecolors=np.nan_to_num(T),
                               cmap="coolwarm", vmin=-3, vmax=3)
            ax.set_aspect("equal")
            ax.set_title(f"T = p/sigma_eq, {key}\n({fc['lattice']}, G_hat={fc['G_hat']:g}, tau_hat={fc['tau_hat']:g})",
                         fontsize=9)
            ax.set(xlabel="x [mm]", ylabel="y [mm]")
            fig.colorbar(tpc, ax=ax)
    for c in cases.values():
        if c["lattice"] == "square" and c["rate"] == 0.03 and c["G_hat"] == 85.5 and c["tau_hat"] in (0.0, 1.0, 10.0):
            g, _ = ve.relaxation_moduli_ratio(c["time"], c["G_hat"], c["G_hat"], TAU_G, c["tau_hat"])
            axs[2].plot(c["time"], c["p_bar"] / (c["G0"] * g), label=f"tau_hat={c['tau_hat']:g}")
            axs[2].axvline(c["time"][c["i_load"]], color="0.8", lw=0.5)
    axs[2].set(xlabel="time [s]", ylabel="p_bar / G(t)  (tension > 0)", title="Fig. 15: volume-averaged pressure")
    axs[2].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(FIG / "viscoelastic_lattices_triaxiality.png", dpi=110)
    plt.close(fig)

    # Fig. A.1(c): nu(t)
    fig, ax = plt.subplots(figsize=(5, 4))
    c0 = next(iter(cases.values()))
    t = np.logspace(-3, 3, 400)
    for G_hat, lsty in ((3.5, "--"), (85.5, "-")):
        for k, th in enumerate((0.0, 0.5, 1.0, 2.0, 10.0)):
            ax.semilogx(t / TAU_G, ve.poisson_ratio(t, c0["G0"], c0["K0"], G_hat, G_hat, TAU_G, th), lsty,
                        color=f"C{k}", label=f"tau_hat={th:g}" if G_hat == 85.5 else None)
    ax.set(xlabel="t / tau_g", ylabel="nu(t) (eq. A.1 inverted)", title="dashed 3.5, solid 85.5")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(FIG / "viscoelastic_lattices_poisson.png", dpi=110)
    plt.close(fig)


HIST = FIG / "viscoelastic_histories.npz"


def sweep_case(run_dir: Path) -> dict:
    """The case dict of :func:`run_case` rebuilt from one ``grainpress sweep`` run directory
    (its series.csv, scenario.json, metadata.json; p_bar from the snapshots, every
    ``run.output.snapshot_every`` load steps, interpolated in time).  The loading ends at the
    largest cell strain (the engine turns at the step that reaches the target); the rows
    after it are the unloading (stage 1; the engine's last row is stage 2, done)."""
    import h5py

    sc = json.loads((run_dir / "scenario.json").read_text())
    md = json.loads((run_dir / "metadata.json").read_text())
    s = np.genfromtxt(run_dir / "series.csv", delimiter=",", names=True)
    m = sc["material"]
    g1, tau_g = m["shear_prony"][0]
    bulk = m["bulk_prony"]
    E0, nu0 = float(m["young"]), float(m["poisson"])
    ts, ps = [], []
    for f in sorted((run_dir / "snapshots").glob("snap_*.h5")):
        with h5py.File(f, "r") as h:
            st = np.column_stack([h["mesh/cell_data/stress"][()], h["mesh/cell_data/stress_zz"][()]])
            area = ve.element_areas(h["mesh/points"][()], h["mesh/triangles"][()])
            ts.append(float(h["time"][()]))
            ps.append(ve.volume_averaged_pressure(st, area))
    t = np.atleast_1d(s["time"])
    err = md.get("error")
    return {"time": t, "strain": np.atleast_1d(s["cell_strain"]), "stress": np.atleast_1d(s["stress"]),
            "porosity": np.atleast_1d(s["porosity"]), "viscous": np.atleast_1d(s["energy_viscous"]),
            "stored": np.atleast_1d(s["energy_stored"]), "damping": np.atleast_1d(s["energy_damping"]),
            "external": np.atleast_1d(s["energy_external"]),
            "stage": (np.arange(t.size) > np.argmax(s["cell_strain"])).astype(np.float64),  # 1: unloading
            "p_bar": np.interp(t, ts, ps) if ts else np.full(t.size, np.nan),
            "lattice": sc["geometry"]["type"].removesuffix("_lattice"), "G_hat": round(1.0 / (1.0 - g1), 6),
            "tau_hat": 0.0 if not bulk else round(tau_g / bulk[0][1], 6), "rate": sc["loading"]["strain_rate"],
            "seed": sc["run"]["seed"], "E0": E0, "nu0": nu0, "G0": E0 / (2 * (1 + nu0)), "K0": E0 / (3 * (1 - 2 * nu0)),
            "i_load": int(np.argmax(s["cell_strain"])), "wall": float(md.get("wall_time_s") or float("nan")),
            "status": "ok" if md.get("status") == "complete" else f"stopped: {err}",
            "n_elements": int(json.loads((run_dir / "summary.json").read_text())["n_elements"])
            if (run_dir / "summary.json").exists() else -1,
            "regularization": sc["solver"]["regularization"], "volumetric": m["volumetric"]}


def sweep_tables(out: Path, name: str, fig_dir: Path = FIG):
    """The cases (:func:`sweep_case`) and analysed rows (:func:`analyse`) of every run of a
    sweep output directory; the rows are written to ``fig_dir/viscoelastic_NAME.json``."""
    cases = {d.name: sweep_case(d) for d in sorted(out.iterdir())
             if (d / "scenario.json").exists() and (d / "series.csv").exists()}
    rows = {}
    for k, c in cases.items():
        try:
            rows[k] = {"run": k, "seed": c["seed"], **analyse(c)}
        except Exception as exc:  # noqa: BLE001 - a run too short to fit is reported, not fatal
            rows[k] = {"run": k, "seed": c["seed"], "lattice": c["lattice"], "G_hat": c["G_hat"],
                       "tau_hat": c["tau_hat"], "rate": c["rate"], "status": f"{c['status']}; analysis: {exc}",
                       "wall_s": c["wall"]}
    fig_dir.mkdir(parents=True, exist_ok=True)
    (fig_dir / f"viscoelastic_{name}.json").write_text(json.dumps(rows, indent=1, default=float))
    return cases, rows


G_HATS, TAU_HATS, RATES, LATTICES = (1.5, 3.5, 11.5, 31.5, 85.5), (0.0, 0.5, 1.0, 2.0, 10.0), (0.03, 0.3, 1.0), \
    ("square", "hexagonal")


def grid_report(rows: dict, at: float = 0.2) -> str:
    """Markdown tables of the grid (sigma_bar at ``at``, fit quality, wall time per run) and the
    counts behind the paper's trends: stiffer with rate, more compliant with tau_hat,
    hexagonal stiffer than square."""
    key = {(r["lattice"], r["G_hat"], r["tau_hat"], r["rate"]): r for r in rows.values()}

    def val(lat, g, th, rate, k):
        r = key.get((lat, g, th, rate))
        return float("nan") if r is None or k not in r else float(r[k])

    sk = f"sigma_bar_at_{at}"

    def table(title, cell):
        """One row per material, one column per lattice x rate; cell(row) -> text."""
        out = ["", title, "", "| G_hat | tau_hat | " + " | ".join(f"{lat[:3]} {rt:g}" for lat in LATTICES
                                                               for rt in RATES) + " |", "|---|---|" + "---|" * 6]
        for g in G_HATS:
            for th in TAU_HATS:
                cells = []
                for lat in LATTICES:
                    for rt in RATES:
                        r = key.get((lat, g, th, rt))
                        cells.append("–" if r is None else cell(r))
                out.append(f"| {g:g} | {th:g} | " + " | ".join(cells) + " |")
        return out

    def sigma(r):
        v = r.get(sk, float("nan"))
        txt = f"{v:.4f}" if np.isfinite(v) else f"– ({r.get('strain_at_load_end', float('nan')):.2f})"
        return txt + ("" if r["status"] == "ok" else "*")

    lines = table(f"sigma_bar (eq. 5) at Delta_bar = {at} (–: loading ended first, at the Delta_bar given); "
                  "status other than ok marked *:", sigma)
    lines += table("Fits (eq. 6 force, eq. 10 porosity) and E_peak, loading branch: R^2 force / R^2 porosity / "
                   "E_peak; wall time [s]:",
                   lambda r: "–" if "fit_r2" not in r else
                   f"{r['fit_r2']:.3f} / {r['r2_porosity']:.3f} / {r['E_peak']:.2f}; {r['wall_s']:.0f}")
    lines += table("Porosity recovery on unloading (Fig. 13): elastic fraction; phi at zero cell strain / phi0:",
                   lambda r: "–" if "recovery_elastic_fraction" not in r else
                   f"{r['recovery_elastic_fraction']:.2f}; {r['phi_end_over_phi0']:.2f}")
    # trends
    rate_up = [(val(lat, g, th, RATES[i], sk), val(lat, g, th, RATES[i + 1], sk))
               for lat in LATTICES for g in G_HATS for th in TAU_HATS for i in range(2)]
    tau_up = [(val(lat, g, TAU_HATS[i], rt, sk), val(lat, g, TAU_HATS[i + 1], rt, sk))
              for lat in LATTICES for g in G_HATS for rt in RATES for i in range(4)]
    hex_sq = [(val("square", g, th, rt, "sigma_bar_at_0.1"), val("hexagonal", g, th, rt, "sigma_bar_at_0.1"))
              for g in G_HATS for th in TAU_HATS for rt in RATES]

    def count(pairs, up):
        ok = [(a, b) for a, b in pairs if np.isfinite(a) and np.isfinite(b)]
        n = sum((b > a) if up else (b < a) for a, b in ok)
        return f"{n} of {len(ok)}"

    r2 = np.array([r["fit_r2"] for r in rows.values() if "fit_r2" in r and np.isfinite(r["fit_r2"])])
    r2p = np.array([r["r2_porosity"] for r in rows.values() if "r2_porosity" in r and np.isfinite(r["r2_porosity"])])
    walls = np.array([r["wall_s"] for r in rows.values() if np.isfinite(r.get("wall_s", np.nan))])
    bad = [f"{r['lattice']} {r['G_hat']:g}/{r['tau_hat']:g}/{r['rate']:g}: {r['status']}" for r in rows.values()
           if r["status"] != "ok"]
    lines += ["", f"runs: {len(rows)}, not ok: {len(bad)}" + (" (" + "; ".join(bad) + ")" if bad else ""),
              f"stiffer at the next higher rate (sigma_bar at {at}): {count(rate_up, True)} neighbour pairs",
              f"more compliant at the next larger tau_hat (sigma_bar at {at}): {count(tau_up, False)} neighbour pairs",
              f"hexagonal stiffer than square (sigma_bar at 0.1): {count(hex_sq, True)} materials x rates",
              f"R^2 force fit: mean {r2.mean():.4f}, min {r2.min():.4f}; porosity fit: mean {r2p.mean():.4f}, "
              f"min {r2p.min():.4f}" if r2.size and r2p.size else "no fits",
              f"wall time: {walls.sum():.0f} s in all, {walls.min():.0f}-{walls.max():.0f} s per run"
              if walls.size else ""]
    lines += ["", "Statements of the paper (section 3.1, 4, Fig. 8), square cell unless said:"] + paper_checks(key)
    return "\n".join(lines)


def paper_checks(key: dict) -> list[str]:
    """The grid's evidence for the paper's per-material statements: where eq. (6) finds a
    threshold at 0.3 1/s, E at 1 1/s, alpha and n of eq. (10) across G_hat (tau_hat = 1:
    independent; < 1: growing; > 1: falling), beta1 at G_hat = 1.5, Delta_th against tau_hat."""
    def get(lat, g, th, rt, k):
        r = key.get((lat, g, th, rt))
        return float("nan") if r is None or k not in r else float(r[k])

    out = []
    th03 = [f"{lat[:3]} {g:g}/{th:g}" for lat in LATTICES for g in G_HATS for th in TAU_HATS
            if np.isfinite(get(lat, g, th, 0.3, "fit_threshold"))]
    out.append(f"- eq. (6) threshold at 0.3 1/s (paper: only tau_hat = 10, G_hat >= 31.5): {', '.join(th03) or 'none'}")
    e1 = {th: [get(lat, g, th, 1.0, "E_peak") for lat in LATTICES for g in G_HATS] for th in TAU_HATS}
    out.append("- E_peak at 1 1/s (paper: << 1 except tau_hat = 10), largest per tau_hat: "
               + ", ".join(f"{th:g}: {np.nanmax(v):.2f}" for th, v in e1.items() if np.isfinite(v).any()))
    for th in TAU_HATS:
        a = [get("square", g, th, rt, "alpha") for g in G_HATS for rt in RATES]
        n = [get("square", g, th, rt, "n") for g in G_HATS for rt in RATES]
        a03 = [get("square", g, th, 0.03, "alpha") for g in G_HATS]
        if np.isfinite(a).any():
            out.append(f"- tau_hat = {th:g}: alpha {np.nanmin(a):.3f}-{np.nanmax(a):.3f}, n {np.nanmin(n):.2f}-"
                       f"{np.nanmax(n):.2f} over G_hat and rates; alpha at 0.03 1/s for G_hat = "
                       + ", ".join(f"{g:g}" for g in G_HATS) + ": " + ", ".join(f"{x:.3f}" for x in a03))
    b1 = [get(lat, 1.5, th, rt, "fit_beta1") for lat in ("square",) for th in TAU_HATS for rt in RATES]
    if np.isfinite(b1).any():
        out.append(f"- beta1 at G_hat = 1.5 (paper: 1.75-2.4 for G_hat <~ 3): {np.nanmin(b1):.2f}-{np.nanmax(b1):.2f}")
    for g in G_HATS:
        d = [get("square", g, th, 0.03, "fit_threshold") for th in TAU_HATS]
        if np.isfinite(d).any():
            out.append(f"- Delta_th at 0.03 1/s, G_hat = {g:g}, tau_hat = 0 ... 10 (paper: falls with tau_hat > 0): "
                       + ", ".join("–" if not np.isfinite(x) else f"{x:.2f}" for x in d))
    return out


def _loading_curve(c):
    i = c["i_load"]
    nu = ve.poisson_ratio(c["time"][: i + 1], c["G0"], c["K0"], c["G_hat"], c["G_hat"], TAU_G, c["tau_hat"])
    return c["strain"][: i + 1], ve.normalized_force(c["stress"][: i + 1], c["E0"], nu), \
        c["porosity"][: i + 1] / c["porosity"][0]


def grid_figure(rows: dict, path: Path, at: float = 0.2):
    """sigma_bar at ``at`` and E_peak against G_hat: one panel per rate, one colour per
    tau_hat, square solid, hexagonal dashed."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(2, 3, figsize=(13, 7), sharex=True)
    for j, rt in enumerate(RATES):
        for k, th in enumerate(TAU_HATS):
            for lat, sty in (("square", "o-"), ("hexagonal", "s--")):
                rs = sorted((r for r in rows.values() if r["lattice"] == lat and r["tau_hat"] == th
                             and r["rate"] == rt and f"sigma_bar_at_{at}" in r), key=lambda r: r["G_hat"])
                g = [r["G_hat"] for r in rs]
                axs[0, j].plot(g, [r[f"sigma_bar_at_{at}"] for r in rs], sty, color=f"C{k}", ms=4,
                               label=f"tau_hat={th:g}" if lat == "square" else None)
                axs[1, j].plot(g, [r["E_peak"] for r in rs], sty, color=f"C{k}", ms=4)
        axs[0, j].set(xscale="log", yscale="log", title=f"{rt:g} 1/s (square o-, hexagonal s--)",
                      ylabel=f"sigma_bar at Delta = {at}")
        axs[1, j].set(xscale="log", yscale="log", xlabel="G0/Ginf = K0/Kinf", ylabel="E_peak (max D_visc/W_el)")
    axs[0, 0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def random_figure(rand: dict, grid: dict, path: Path) -> str:
    """The paper's Fig. 1: mean +/- one sd over the realizations of the normalized force and
    phi/phi0 per tau_hat, the square cells of the grid (same material, 0.03 1/s) as symbols;
    returns a markdown table of the same at a few displacements."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(1, 2, figsize=(11, 4.2))
    lines = ["| tau_hat | realizations | phi0 (mean, range) | Delta_bar | sigma_bar random: mean ± sd | "
             "sigma_bar square | phi/phi0 random: mean ± sd | phi/phi0 square |", "|---|---|---|---|---|---|---|---|"]
    for k, th in enumerate(sorted({c["tau_hat"] for c in rand.values()})):
        cs = [c for c in rand.values() if c["tau_hat"] == th and c["G_hat"] == 85.5]
        curves = [_loading_curve(c) for c in cs]
        top = min(x[-1] for x, _, _ in curves)
        xg = np.linspace(0.0, top, 200)
        F = np.array([np.interp(xg, x, y) for x, y, _ in curves])
        P = np.array([np.interp(xg, x, p) for x, _, p in curves])
        for ax, A in ((axs[0], F), (axs[1], P)):
            m, sd = A.mean(0), A.std(0, ddof=1) if len(cs) > 1 else np.zeros(xg.size)
            ax.plot(xg, m, color=f"C{k}", label=f"random, tau_hat={th:g} ({len(cs)})")
            ax.fill_between(xg, m - sd, m + sd, color=f"C{k}", alpha=0.25, lw=0)
        sq = [c for c in grid.values() if c["lattice"] == "square" and c["G_hat"] == 85.5 and c["tau_hat"] == th
              and c["rate"] == 0.03]
        phi0 = np.array([c["porosity"][0] for c in cs])
        for c in sq:
            x, y, p = _loading_curve(c)
            axs[0].plot(x[::4], y[::4], "o", color=f"C{k}", mfc="none", ms=4)
            axs[1].plot(x[::4], p[::4], "o", color=f"C{k}", mfc="none", ms=4)
        for d in (0.05, 0.1, 0.2, 0.3):
            if d > top:
                continue
            fm, fs = np.interp(d, xg, F.mean(0)), np.interp(d, xg, F.std(0, ddof=1)) if len(cs) > 1 else 0.0
            pm, ps = np.interp(d, xg, P.mean(0)), np.interp(d, xg, P.std(0, ddof=1)) if len(cs) > 1 else 0.0
            if sq:
                x, y, p = _loading_curve(sq[0])
                fq = f"{np.interp(d, x, y):.4f}" if d <= x[-1] else "–"
                pq = f"{np.interp(d, x, p):.3f}" if d <= x[-1] else "–"
            else:
                fq = pq = "–"
            lines.append(f"| {th:g} | {len(cs)} | {phi0.mean():.3f} ({phi0.min():.3f}–{phi0.max():.3f}) | {d:g} | "
                         f"{fm:.4f} ± {fs:.4f} | {fq} | {pm:.3f} ± {ps:.3f} | {pq} |")
    axs[0].set(xlabel="normalized displacement", ylabel="normalized force (eq. 5)",
               title="Fig. 1(a): random (mean ± sd) and square (o)")
    axs[1].set(xlabel="normalized displacement", ylabel="phi / phi0", title="Fig. 1(b)")
    axs[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return "\n".join(lines)


def _save(cases: dict, path: Path):
    out = {}
    for name, c in cases.items():
        for k in ARRAYS:
            out[f"{name}|{k}"] = c[k]
        meta = {k: c[k] for k in c if k not in ARRAYS and k not in ("fields", "tri")}
        out[f"{name}|meta"] = np.array(json.dumps(meta, default=float))
        out[f"{name}|tri"] = c["tri"]
        for key, (x, st) in c["fields"].items():
            out[f"{name}|field_{key}_x"], out[f"{name}|field_{key}_stress"] = x, st
    np.savez_compressed(path, **out)


def _load(path: Path) -> dict:
    z = np.load(path)
    cases: dict = {}
    for key in z.files:
        name, k = key.split("|")
        c = cases.setdefault(name, {"fields": {}})
        if k == "meta":
            c.update(json.loads(str(z[key])))
        elif k.startswith("field_"):
            _, fk, part = k.split("_")
            x, st = c["fields"].get(fk, (None, None))
            c["fields"][fk] = (z[key], st) if part == "x" else (x, z[key])
        else:
            c[k] = z[key]
    return cases


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="coarse meshes (a few seconds per case)")
    ap.add_argument("--only", nargs="*", help="case names to run (default: all)")
    ap.add_argument("--volumetric", choices=("quadratic", "logarithmic", "simo_miehe"),
                    help="override the scenario files' material.volumetric (writes viscoelastic_runs_FORM.json only)")
    ap.add_argument("--figures-only", action="store_true",
                    help="redraw the figures and the table from validation/figures/viscoelastic_histories.npz")
    ap.add_argument("--sweep", type=Path, metavar="DIR",
                    help="tables and figures of a `grainpress sweep` output: lattice_grid.toml's "
                         "(runs/viscoelastic-lattice-grid) or random_periodic_campaign.toml's (then --grid too)")
    ap.add_argument("--grid", type=Path, metavar="DIR", help="the grid's output, for the square cells beside "
                    "the random packings")
    args = ap.parse_args(argv)
    if args.sweep is not None:
        if not args.sweep.is_dir():
            ap.error(f"--sweep: {str(args.sweep)!r} is not a directory")
        if args.grid is None:
            _, rows = sweep_tables(args.sweep, "grid")
            grid_figure(rows, FIG / "viscoelastic_grid.png")
            print(grid_report(rows))
        else:
            if not args.grid.is_dir():
                ap.error(f"--grid: {str(args.grid)!r} is not a directory")
            rand, rows = sweep_tables(args.sweep, "random")
            grid = {k: sweep_case(args.grid / k) for k in
                    (p.name for p in args.grid.iterdir() if (p / "series.csv").exists())}
            for r in rows.values():
                print(f"seed {r['seed']} tau_hat {r['tau_hat']:g}: phi0 {r.get('phi0', float('nan')):.3f} "
                      f"end {r.get('strain_at_load_end', float('nan')):.3f} {r['status']} {r['wall_s']:.0f} s")
            print(random_figure(rand, grid, FIG / "viscoelastic_random.png"))
        return
    if args.figures_only:
        cases = _load(HIST)
        rows = {name: analyse(c) for name, c in cases.items()}
        (FIG / "viscoelastic_runs.json").write_text(json.dumps(rows, indent=1, default=float))
        _figures(cases, rows)
        return
    names = args.only or list(CASES)
    cases, rows = {}, {}
    for name in names:
        lat, G_hat, th, rate = CASES[name]
        ntri = (200 if lat == "square" else 400) if args.quick else None
        c = run_case(lat, G_hat, th, rate, n_triangles=ntri, keep_fields=(name == "square-G85.5-t10.0-r0.03"),
                     overrides={"material.volumetric": args.volumetric} if args.volumetric else None)
        cases[name] = c
        rows[name] = analyse(c)
        r = rows[name]
        print(f"{name:28s} phi0={r['phi0']:.4f} phi_min/phi0={r['phi_min_over_phi0']:.3f} e_end={r['strain_at_load_end']:.2f} "
              f"sig_peak={r['sigma_bar_peak']:.3e} E_peak={r['E_peak']:.2f}@{r['E_peak_strain']:.2f} "
              f"th={r['fit_threshold']:.2f} b0={r['fit_beta0']:.2f} b1={r['fit_beta1']:.2f} R2={r['fit_r2']:.3f} "
              f"alpha={r['alpha']:.3f} n={r['n']:.2f} R2phi={r['r2_porosity']:.4f} "
              f"elastic_rec={r.get('recovery_elastic_fraction', float('nan')):.2f} "
              f"damp/ext={r['damping_over_external_at_load_end']:.1e} wall={r['wall_s']:.1f}s {r['status']}",
              flush=True)
    FIG.mkdir(parents=True, exist_ok=True)
    suffix = ("_quick" if args.quick else "") + (f"_{args.volumetric}" if args.volumetric else "")
    (FIG / f"viscoelastic_runs{suffix}.json").write_text(json.dumps(rows, indent=1, default=float))
    if not args.quick and not args.only and not args.volumetric:
        _save(cases, HIST)
        _figures(cases, rows)


if __name__ == "__main__":
    main()
