"""Figures and tables of 2D compaction runs like those of the neo-Hookean compaction study
(Vu, Nezamabadi & Mora 2020, Figs. 2-12), from saved FEM box run directories.

    from grainpress.report.compaction2d import load_compaction_run, write_figures
    data = load_compaction_run("runs/np-small")         # one run: series + every snapshot
    paths = write_figures(["runs/a", "runs/b"], "figs")  # several runs, grouped by friction

What a run needs: an FEM ``box`` run (``kind = "fem"``, ``geometry.type = "box"``) with
snapshots (``run.output.snapshot_every``; the non-affine analysis pairs consecutive
snapshots, so their spacing sets the wall-displacement interval: ``snapshot_every x dt x
wall_velocity``, 1.14e-4 m in the paper).  Loading-unloading figures need runs with
``loading.unload = true``.

All stresses compression positive and divided by E (see :mod:`grainpress.analysis.compaction2d`).
Every analysis choice is in :mod:`grainpress.analysis.compaction2d`; this module only
collects the data of a run directory and draws.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterable

import numpy as np

from ..analysis import compaction2d as c2
from ..errors import GrainpressError
from ..io import load_run


def node_particle(triangles: np.ndarray, element_particle: np.ndarray, n_nodes: int) -> np.ndarray:
    """Particle of every node from the element particles (every node is in one particle)."""
    out = np.zeros(n_nodes, dtype=np.int64)
    out[np.asarray(triangles).ravel()] = np.repeat(np.asarray(element_particle, dtype=np.int64), 3)
    return out


def _stage_at(times: np.ndarray, series_time: np.ndarray, series_stage: np.ndarray) -> np.ndarray:
    k = np.clip(np.searchsorted(series_time, times, side="right") - 1, 0, series_time.size - 1)
    return series_stage[k]


def load_compaction_run(run_dir: str | Path, threshold: float = 2e-3, tol: float = 0.08,
                        dphi_max_z: float = 0.1) -> dict[str, Any]:
    """Everything the figures need from one FEM box run directory.

    Returns a dict: ``friction``, ``velocity``, ``young``, ``seed``, ``unload``, ``path``;
    ``series`` (phi, stage, s_bottom, s_top: wall stresses over E; time); ``states``
    (columns of :func:`~grainpress.analysis.compaction2d.snapshot_state` over the
    snapshots, stresses over E, plus ``stage``); ``jamming`` (jamming_analysis of the
    loading branch of the bottom-wall stress, or None with ``jamming_error``); ``zfit``
    (:func:`fit_coordination` on the loading snapshots, or None); ``lu``
    (loading-unloading difference of the bottom-wall stress, or None); ``nonaffine``
    (phi, normalized mean, interval over consecutive loading snapshot pairs) and
    ``peaks``; ``event`` (the snapshot pair past Phi_J with the largest peak of the
    normalized mean: its steps, phi and :func:`localised_event`).
    """
    run = load_run(run_dir)
    sc = run.scenario_dict
    if sc.get("kind") != "fem" or sc.get("geometry", {}).get("type") != "box":
        raise GrainpressError(f"{run_dir}: not an FEM box run (kind {sc.get('kind')!r}, "
                              f"geometry.type {sc.get('geometry', {}).get('type')!r})")
    E = float(sc["material"]["young"])
    ser = run.series
    steps = run.snapshot_steps
    if len(steps) < 2:
        raise GrainpressError(f"{run_dir}: needs snapshots (run.output.snapshot_every)")
    snaps = [run.snapshot(s) for s in steps]
    box0 = c2._box(snaps[0])
    width = float(box0[2] - box0[0])
    t, stage = np.asarray(ser["time"]), np.asarray(ser["stage"])
    s_bot = c2.bottom_wall_stress(ser["wall0_fy"], width, E)
    s_top = np.asarray(ser["wall1_fy"]) / width / E
    out: dict[str, Any] = {"path": str(run_dir), "friction": float(sc["contact"]["friction"]),
                           "velocity": float(sc["loading"]["wall_velocity"]), "young": E,
                           "seed": int(sc["run"]["seed"]), "unload": bool(sc["loading"]["unload"]),
                           "n_particles": int(sc["geometry"]["n_particles"]),
                           "wall_time_s": float(run.metadata.get("wall_time_s") or 0.0),
                           "series": {"time": t, "phi": np.asarray(ser["packing_fraction"]), "stage": stage,
                                      "s_bottom": s_bot, "s_top": s_top}}
    rows = [c2.snapshot_state(s) for s in snaps]
    keys = [k for k in rows[0] if k != "box"]
    states = {k: np.array([r[k] for r in rows], dtype=np.float64) for k in keys}
    for k in ("sxx", "syy", "sxy", "sxx_box", "syy_box", "wall_bottom", "wall_top"):
        states[k] = states[k] / E
    states["stage"] = _stage_at(states["time"], t, stage)
    out["states"] = states
    (pl, sl), (pu, su) = c2.split_loading_unloading(stage, out["series"]["phi"], s_bot)
    out["jamming"], out["jamming_error"] = None, None
    try:
        out["jamming"] = c2.jamming_analysis(pl, sl, threshold, tol)
    except c2.AnalysisError as exc:
        out["jamming_error"] = str(exc)
    load_sel = states["stage"] < 0.5
    out["zfit"] = None
    if out["jamming"] is not None:
        try:
            out["zfit"] = c2.fit_coordination(states["phi"][load_sel], states["Z"][load_sel],
                                              out["jamming"]["phi_j"], dphi_max_z)
        except c2.AnalysisError:
            pass
    out["lu"] = None
    if pu.size >= 3:
        try:
            out["lu"] = c2.loading_unloading_difference(pl, sl, pu, su, s_min=3 * threshold)
        except c2.AnalysisError:
            pass
    # non-affine field over consecutive loading snapshots
    idx = np.nonzero(load_sel)[0]
    na_phi, na_mean, na_int, pairs = [], [], [], []
    for a, b in zip(idx[:-1], idx[1:]):
        if b != a + 1:
            continue
        r = c2.snapshot_nonaffine(snaps[a], snaps[b])
        if r["interval"] <= 0:
            continue
        na_phi.append(0.5 * (states["phi"][a] + states["phi"][b]))
        na_mean.append(r["normalized"])
        na_int.append(r["interval"])
        pairs.append((a, b))
    out["nonaffine"] = {"phi": np.array(na_phi), "normalized": np.array(na_mean), "interval": np.array(na_int)}
    out["peaks"], out["event"] = None, None
    if len(na_mean) >= 3:
        out["peaks"] = c2.nonaffine_peaks(out["nonaffine"]["phi"], out["nonaffine"]["normalized"])
        # the event figure: the largest peak past Phi_J (below it the packing is loose and
        # its motion is not an elementary event), else the largest value past Phi_J
        na_arr = np.array(na_mean)
        jammed = np.array(na_phi) > (out["jamming"]["phi_j"] if out["jamming"] else -np.inf)
        if not jammed.any():
            jammed[:] = True
        cand = out["peaks"]["index"][jammed[out["peaks"]["index"]]]
        k = (int(cand[np.argmax(na_arr[cand])]) if cand.size
             else int(np.nonzero(jammed)[0][np.argmax(na_arr[jammed])]))
        a, b = pairs[k]
        r = c2.snapshot_nonaffine(snaps[a], snaps[b])
        m = snaps[a]["mesh"]
        npn = node_particle(m["triangles"], m["particle"], np.asarray(m["points"]).shape[0])
        ev = c2.localised_event(r["u_na"], m["points"], r["weights"], npn)
        out["event"] = {"steps": (steps[a], steps[b]), "phi": na_phi[k], "normalized": na_mean[k],
                        "interval": na_int[k], **ev}
    out["snapshot_steps"] = steps
    return out


def compaction_summary(data: dict[str, Any], phi_compare: float = 0.90) -> dict[str, Any]:
    """Scalars of one loaded run for tables: Phi_J, K, alpha, upper limit of the power
    law, sigma_yy/sigma_xx and D_x/D_y at the loading snapshot nearest ``phi_compare``,
    C_v there, Z_J and B of eq. (4) with the free exponent, the mean and largest
    loading-unloading difference, the number of non-affine peaks, the event's
    participation ratio and size, the wall time."""
    st = data["states"]
    load = np.nonzero(st["stage"] < 0.5)[0]
    k = int(load[np.argmin(np.abs(st["phi"][load] - phi_compare))])
    j = data["jamming"] or {}
    z = data["zfit"] or {}
    lu = data["lu"] or {}
    ev = data["event"] or {}
    return {"friction": data["friction"], "velocity": data["velocity"], "seed": data["seed"],
            "n_particles": data["n_particles"],
            "phi_max": float(np.max(data["series"]["phi"])),
            "phi_j": j.get("phi_j", np.nan), "K": j.get("K", np.nan), "alpha": j.get("alpha", np.nan),
            "fit_from": j.get("phi_lo", np.nan), "power_law_to": j.get("phi_hi", np.nan),
            "phi_at": float(st["phi"][k]), "syy_over_sxx": float(st["syy"][k] / st["sxx"][k]) if st["sxx"][k] else np.nan,
            "dx_dy": float(st["dx_dy"][k]), "cv": float(st["cv"][k]), "Z_end": float(st["Z"][load[-1]]),
            "Z_walls_end": float(st["Z_walls"][load[-1]]), "NP7_end": float(st["NP7"][load[-1]]),
            "Z_J": z.get("Z_J", np.nan), "B": z.get("B", np.nan), "beta": z.get("beta", np.nan),
            "lu_mean": lu.get("mean", np.nan), "lu_max": lu.get("max", np.nan),
            "nonaffine_peaks": int(data["peaks"]["index"].size) if data["peaks"] is not None else 0,
            "event_participation": ev.get("participation", np.nan),
            "event_particles": int(np.size(ev.get("event_particles", []))),
            "wall_time_s": data["wall_time_s"]}


# ----------------------------------------------------------------------------- figures
def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _colours(frictions: Iterable[float]) -> dict[float, Any]:
    plt = _plt()
    fs = sorted(set(frictions))
    cmap = plt.get_cmap("viridis")
    return {f: cmap(i / max(1, len(fs) - 1) * 0.9) for i, f in enumerate(fs)}


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    _plt().close(fig)
    return path


def _field_figure(run_dir: str | Path, steps: list[int], out: Path, title: str) -> Path:
    """Elements coloured by sigma_yy / E (compression positive) at the given steps."""
    plt = _plt()
    run = load_run(run_dir)
    E = float(run.scenario_dict["material"]["young"])
    fig, axes = plt.subplots(1, len(steps), figsize=(3.6 * len(steps), 4.0), squeeze=False)
    snaps = [run.snapshot(s) for s in steps]
    vmax = max(float(np.percentile(-np.asarray(s["mesh"]["cell_data"]["stress"])[:, 1], 99)) / E for s in snaps)
    for ax, s in zip(axes[0], snaps):
        m = s["mesh"]
        x = np.asarray(m["points"])
        val = -np.asarray(m["cell_data"]["stress"])[:, 1] / E
        tp = ax.tripcolor(x[:, 0], x[:, 1], np.asarray(m["triangles"]), facecolors=val, cmap="Greys",
                          vmin=min(0.0, float(val.min())), vmax=max(vmax, 1e-12))
        st = c2.snapshot_state(s)
        ax.set_title(f"phi = {st['phi']:.3f}", fontsize=9)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        fig.colorbar(tp, ax=ax, shrink=0.7, label="-sigma_yy / E")
    fig.suptitle(title, fontsize=9)
    return _save(fig, out)


def _nonaffine_figure(data: dict[str, Any], out: Path) -> Path:
    plt = _plt()
    run = load_run(data["path"])
    a, b = data["event"]["steps"]
    s0, s1 = run.snapshot(a), run.snapshot(b)
    r = c2.snapshot_nonaffine(s0, s1)
    x = np.asarray(s0["mesh"]["points"])
    mag = np.hypot(r["u_na"][:, 0], r["u_na"][:, 1]) / r["interval"]
    fig, ax = plt.subplots(figsize=(4.6, 4.6))
    tp = ax.tripcolor(x[:, 0], x[:, 1], np.asarray(s0["mesh"]["triangles"]), mag, cmap="Greys", shading="gouraud")
    ctr = data["event"]["centre"]
    if np.all(np.isfinite(ctr)):
        ax.plot([ctr[0]], [ctr[1]], "r+", ms=12)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    fig.colorbar(tp, ax=ax, shrink=0.75, label="|u_na| / (v dt)")
    ax.set_title(f"non-affine field, mu_f = {data['friction']:g}, phi = {data['event']['phi']:.3f}\n"
                 f"v dt = {r['interval']:.3g} m, participation {data['event']['participation']:.2f}", fontsize=8)
    return _save(fig, out)


def write_figures(run_dirs: Iterable[str | Path] | str | Path, out_dir: str | Path,
                  data: list[dict[str, Any]] | None = None, prefix: str = "np") -> list[Path]:
    """Figures like the paper's Figs. 2-12 from FEM box runs (grouped by friction).

    Files (``<prefix>_figN_*.png`` in ``out_dir``): fig2 wall stress/E vs Phi; fig3 the
    same vs Phi - Phi_J in log-log with the fits, and Phi_J, alpha vs mu_f; fig4
    <sigma_yy> vs <sigma_xx>; fig5 D_x/D_y vs Phi; fig6 stress-field snapshots (first
    run of the middle friction); fig7 pdf of sigma_yy/<sigma_yy> and its most probable
    value vs Phi; fig8 C_v vs Phi; fig9 Z vs Phi - Phi_J with eq. (4) and the fractions
    N_P2..N_P7; fig10 loading-unloading curves; fig11 (a) relative difference and (b)
    mean non-affine displacement; fig12 the non-affine field of the largest event.
    Figures whose data are missing (e.g. no unloading run) are skipped.  ``data``: the
    :func:`load_compaction_run` results, when already loaded (same order as run_dirs).
    """
    plt = _plt()
    if isinstance(run_dirs, (str, Path)):
        run_dirs = [run_dirs]
    run_dirs = [Path(p) for p in run_dirs]
    if data is None:
        data = [load_compaction_run(p) for p in run_dirs]
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    col = _colours(d["friction"] for d in data)
    loading_runs = [d for d in data if not d["unload"]] or data
    paths: list[Path] = []

    def label_once(ax, f, used):
        if f in used:
            return None
        used.add(f)
        return f"mu_f = {f:g}"

    # fig 2
    fig, ax = plt.subplots(figsize=(5, 4))
    used: set = set()
    for d in loading_runs:
        (pl, sl), _ = c2.split_loading_unloading(d["series"]["stage"], d["series"]["phi"], d["series"]["s_bottom"])
        ax.plot(pl, sl, "-", lw=0.8, color=col[d["friction"]], label=label_once(ax, d["friction"], used))
        if d["jamming"]:
            ax.axvline(d["jamming"]["phi_j"], color=col[d["friction"]], ls=":", lw=0.6)
    ax.set_xlabel("packing fraction Phi")
    ax.set_ylabel("<sigma_yy>_{Y=0} / E")
    ax.set_title("Fig. 2: bottom-wall stress (dotted: Phi_J)", fontsize=9)
    ax.legend(fontsize=7)
    paths.append(_save(fig, out / f"{prefix}_fig2_wall_stress.png"))

    # fig 3
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(9, 4))
    used = set()
    for d in loading_runs:
        j = d["jamming"]
        if not j:
            continue
        (pl, sl), _ = c2.split_loading_unloading(d["series"]["stage"], d["series"]["phi"], d["series"]["s_bottom"])
        m = (pl > j["phi_j"]) & (sl > 0)
        ax.loglog(pl[m] - j["phi_j"], sl[m], ".", ms=1.5, color=col[d["friction"]],
                  label=label_once(ax, d["friction"], used))
        g = np.linspace(j["phi_lo"], j["phi_hi"], 50)
        ax.loglog(g - j["phi_j"], j["fit"](g), "--", color="k", lw=0.8)
    ax.set_xlabel("Phi - Phi_J")
    ax.set_ylabel("<sigma_yy>_{Y=0} / E")
    ax.set_title("Fig. 3: power law K (Phi - Phi_J)^alpha (dashed: fit over its range)", fontsize=8)
    ax.legend(fontsize=7)
    fr = sorted({d["friction"] for d in loading_runs if d["jamming"]})
    if fr:
        pj = [[d["jamming"]["phi_j"] for d in loading_runs if d["jamming"] and d["friction"] == f] for f in fr]
        al = [[d["jamming"]["alpha"] for d in loading_runs if d["jamming"] and d["friction"] == f] for f in fr]
        ax2.errorbar(fr, [np.mean(v) for v in pj], [np.std(v) for v in pj], fmt="o-", color="C0", label="Phi_J")
        ax2.set_xlabel("mu_f")
        ax2.set_ylabel("Phi_J", color="C0")
        ax3 = ax2.twinx()
        ax3.errorbar(fr, [np.mean(v) for v in al], [np.std(v) for v in al], fmt="s--", color="C3", label="alpha")
        ax3.axhline(1.32, color="C3", lw=0.5, ls=":")
        ax3.axhline(1.45, color="C3", lw=0.5, ls=":")
        ax3.set_ylabel("alpha (dotted: paper 1.32, 1.45)", color="C3")
        ax2.set_title("Phi_J and alpha vs friction (mean, std over seeds)", fontsize=8)
    paths.append(_save(fig, out / f"{prefix}_fig3_power_law.png"))

    # figs 4, 5, 8: state quantities
    for name, fn, ylabel, xkey in (
            ("fig4_syy_sxx", lambda s: s["syy_box"], "<sigma_yy> / E (box average)", "sxx_box"),
            ("fig5_dx_dy", lambda s: s["dx_dy"], "mean D_x / D_y", "phi"),
            ("fig8_cv", lambda s: s["cv"], "C_v(sigma_yy), eq. (3)", "phi")):
        fig, ax = plt.subplots(figsize=(5, 4))
        used = set()
        for d in loading_runs:
            st = d["states"]
            m = st["stage"] < 0.5
            if name == "fig8_cv" and d["jamming"]:
                m &= st["phi"] >= d["jamming"]["phi_j"]
            ax.plot(st[xkey][m], fn(st)[m], ".-", ms=2, lw=0.6, color=col[d["friction"]],
                    label=label_once(ax, d["friction"], used))
        if name == "fig4_syy_sxx":
            lim = ax.get_xlim()
            ax.plot(lim, lim, "k:", lw=0.6, label="sigma_yy = sigma_xx")
            ax.set_xlabel("<sigma_xx> / E (box average)")
        else:
            ax.set_xlabel("packing fraction Phi")
        if name == "fig8_cv":
            ax.set_yscale("log")
        ax.set_ylabel(ylabel)
        ax.legend(fontsize=7)
        ax.set_title(f"Fig. {name[3]}", fontsize=9)
        paths.append(_save(fig, out / f"{prefix}_{name}.png"))

    # fig 6: stress-field snapshots
    mid = sorted({d["friction"] for d in loading_runs})
    pick = [d for d in loading_runs if d["friction"] == mid[len(mid) // 2]][0]
    st = pick["states"]
    ld = np.nonzero(st["stage"] < 0.5)[0]
    first = pick["jamming"]["phi_j"] + 0.01 if pick["jamming"] else st["phi"][ld[0]] + 0.005
    targets = [first, 0.86, st["phi"][ld].max()]
    chosen = sorted({int(ld[np.argmin(np.abs(st["phi"][ld] - tg))]) for tg in targets})
    paths.append(_field_figure(pick["path"], [pick["snapshot_steps"][i] for i in chosen],
                               out / f"{prefix}_fig6_stress_field.png",
                               f"Fig. 6: sigma_yy / E (compression positive), mu_f = {pick['friction']:g}"))

    # fig 7: pdf at three packing fractions of that run, most probable value vs phi
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(9, 4))
    run = load_run(pick["path"])
    for i in chosen:
        s = run.snapshot(pick["snapshot_steps"][i])
        a = np.abs(c2.element_areas(s["mesh"]["points"], s["mesh"]["triangles"]))
        syy = np.asarray(s["mesh"]["cell_data"]["stress"])[:, 1]
        if np.sum(a * syy) == 0:
            continue
        pdf = c2.stress_ratio_pdf(syy, a)
        ax.plot(pdf["centers"], pdf["pdf"], "-", label=f"phi = {st['phi'][i]:.3f}")
    ax.set_xlabel("sigma_yy / <sigma_yy>")
    ax.set_ylabel("pdf (area weighted)")
    ax.legend(fontsize=7)
    ax.set_title(f"Fig. 7: mu_f = {pick['friction']:g}", fontsize=9)
    used = set()
    for d in loading_runs:
        s2 = d["states"]
        m = (s2["stage"] < 0.5) & np.isfinite(s2["most_probable"])
        if d["jamming"]:
            m &= s2["phi"] >= d["jamming"]["phi_j"]
        ax2.plot(s2["phi"][m], s2["most_probable"][m], ".-", ms=2, lw=0.5, color=col[d["friction"]],
                 label=label_once(ax2, d["friction"], used))
    ax2.set_xlabel("packing fraction Phi")
    ax2.set_ylabel("most probable sigma_yy / <sigma_yy>")
    ax2.legend(fontsize=7)
    paths.append(_save(fig, out / f"{prefix}_fig7_pdf.png"))

    # fig 9: coordination
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(9, 4))
    used = set()
    for d in loading_runs:
        if not d["jamming"]:
            continue
        s2 = d["states"]
        m = (s2["stage"] < 0.5) & (s2["phi"] > d["jamming"]["phi_j"])
        dp = s2["phi"][m] - d["jamming"]["phi_j"]
        ax.plot(dp, s2["Z"][m], ".", ms=3, color=col[d["friction"]], label=label_once(ax, d["friction"], used))
        if d["zfit"]:
            g = np.linspace(0, d["zfit"]["dphi_max"], 40)
            ax.plot(g, d["zfit"]["Z_J"] + d["zfit"]["B"] * np.sqrt(g), "--", color=col[d["friction"]], lw=0.8)
    ax.set_xlabel("Phi - Phi_J")
    ax.set_ylabel("Z (non-rattlers)")
    ax.set_title("Fig. 9: Z; dashed: Z_J + B sqrt(Phi - Phi_J), eq. (4)", fontsize=8)
    ax.legend(fontsize=7)
    s2 = pick["states"]
    m = s2["stage"] < 0.5
    for n in range(2, 8):
        ax2.plot(s2["phi"][m], s2[f"NP{n}"][m], "-", lw=0.8, label=f"N_P{n}")
    ax2.set_xlabel("packing fraction Phi")
    ax2.set_ylabel("fraction of particles")
    ax2.set_title(f"contact numbers, mu_f = {pick['friction']:g}", fontsize=8)
    ax2.legend(fontsize=7)
    paths.append(_save(fig, out / f"{prefix}_fig9_coordination.png"))

    # figs 10, 11a: loading-unloading
    cyc = [d for d in data if d["unload"] and d["lu"]]
    if cyc:
        fig, ax = plt.subplots(figsize=(5, 4))
        mid_f = sorted({d["friction"] for d in cyc})
        show = [d for d in cyc if d["friction"] == mid_f[len(mid_f) // 2]]
        for d in show:
            (pl, sl), (pu, su) = c2.split_loading_unloading(d["series"]["stage"], d["series"]["phi"],
                                                            d["series"]["s_bottom"])
            ax.plot(pl, sl, "-", lw=0.8, color="C0")
            ax.plot(pu, su, "-", lw=0.8, color="C3")
        ax.set_xlabel("packing fraction Phi")
        ax.set_ylabel("<sigma_yy>_{Y=0} / E")
        ax.set_title(f"Fig. 10: loading (blue), unloading (red), mu_f = {show[0]['friction']:g}", fontsize=8)
        paths.append(_save(fig, out / f"{prefix}_fig10_loading_unloading.png"))
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(9, 4))
    used = set()
    for d in cyc:
        ax.plot(d["lu"]["phi"], d["lu"]["relative"], "-", lw=0.8, color=col[d["friction"]],
                label=label_once(ax, d["friction"], used))
    ax.set_xlabel("packing fraction Phi")
    ax.set_ylabel("(s_L - s_UL) / s_L")
    ax.set_title("Fig. 11a: loading-unloading difference", fontsize=9)
    if cyc:
        ax.legend(fontsize=7)
    used = set()
    for d in loading_runs:
        na = d["nonaffine"]
        if na["phi"].size:
            ax2.plot(na["phi"], na["normalized"], "-", lw=0.7, color=col[d["friction"]],
                     label=label_once(ax2, d["friction"], used))
    ax2.set_xlabel("packing fraction Phi")
    ax2.set_ylabel("<u_na> / (v dt)")
    ax2.set_title("Fig. 11b: mean non-affine displacement", fontsize=9)
    ax2.legend(fontsize=7)
    paths.append(_save(fig, out / f"{prefix}_fig11_irreversibility.png"))

    # fig 12: non-affine field of the largest event of the picked run
    if pick["event"] is not None:
        paths.append(_nonaffine_figure(pick, out / f"{prefix}_fig12_nonaffine_field.png"))
    return paths
