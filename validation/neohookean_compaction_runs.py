"""Runs, tables and figures of validation/neohookean_compaction.md.

    python validation/neohookean_compaction_runs.py small
        runs the down-scaled campaigns (scenarios/neohookean/campaign_small.toml and
        campaign_small_cycles.toml, one worker) and then `tables` on both
    python validation/neohookean_compaction_runs.py tables RUNS_DIR [RUNS_DIR ...] [--out DIR] [--name NAME]
        loads every complete FEM box run under the RUNS_DIRs, writes the figures
        (grainpress.report.compaction2d.write_figures) to DIR (default
        validation/figures/neohookean) and the tables to DIR/NAME.json and NAME.md
    python validation/neohookean_compaction_runs.py compare-loading CYCLE_DIR LOADING_DIR
        compares a cycle run's loading phase with a loading run of the same configuration,
        row for row and snapshot for snapshot (exact equality)
    python validation/neohookean_compaction_runs.py compare-curves REF_RUN_DIR RUN_DIR [...] [--out PNG]
        the bottom-wall stress of loading runs of one configuration at another wall speed or
        mesh against the first, by Phi band from its Phi_J (see :func:`compare_curves`)
    python validation/neohookean_compaction_runs.py unload-from CAMPAIGN LOADING_DIR [LOADING_DIR ...] [--max-steps N]
        starts every unfinished cycle run (loading.unload = true) of the campaign file
        CAMPAIGN from the final checkpoint of the complete loading run under the
        LOADING_DIRs that has the same scenario but for loading.unload, run.name and
        run.output.snapshot_every, instead of recomputing the loading phase (see
        :func:`unload_from`), then runs the unloading with grainpress.runner.resume

The 400-disk campaigns (campaign_400_coarse.toml and _seed2.toml, 64 triangles per disk,
and the cycles campaign_400_coarse_cycles.toml) are tabulated with `tables
runs/neohookean-400-coarse runs/neohookean-400-coarse-cycles --name 400`.  The paper's full 400-disk
campaigns (campaign_400_loading.toml, campaign_400_cycles.toml) are run
with `grainpress sweep` and tabulated with `tables runs/neohookean-400-loading
runs/neohookean-400-cycles --name full`.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from grainpress.io.rundir import RunDir  # noqa: E402
from grainpress.io.checkpoint import list_checkpoints, read_checkpoint, write_checkpoint  # noqa: E402
from grainpress.io.series import SeriesWriter, read_series  # noqa: E402
from grainpress.io.snapshots import list_snapshots  # noqa: E402
from grainpress.report.compaction2d import compaction_summary, load_compaction_run, write_figures  # noqa: E402

# per-run values at these packing fractions (nearest loading snapshot): the paper's
# "most probable sigma_yy/<sigma_yy> ~ 0 below 0.94", "N_P7 grows from ~0.93", Figs. 4, 8
PROFILE_PHI = (0.85, 0.90, 0.93, 0.95)
PROFILE_KEYS = ("most_probable", "NP7", "syy_over_sxx", "cv", "Z")

COLUMNS = ("phi_j", "alpha", "phi_j_free", "alpha_free", "fit_from", "power_law_to", "syy_over_sxx", "dx_dy",
           "cv", "Z_J", "B", "beta", "Z_end", "Z_walls_end", "NP7_end", "phi_max", "nonaffine_peaks",
           "event_participation", "wall_time_s")


def run_dirs(roots: list[str]) -> list[Path]:
    out = []
    for r in roots:
        for meta in sorted(Path(r).rglob("metadata.json")):
            rd = RunDir(meta.parent)
            if rd.is_complete():
                out.append(meta.parent)
    return out


def profile(d: dict) -> dict:
    """State quantities of one loaded run at PROFILE_PHI (nearest loading snapshot within
    0.005, else NaN) and the mean and largest normalized non-affine displacement past
    Phi_J."""
    st = d["states"]
    load = np.nonzero(st["stage"] < 0.5)[0]
    out = {}
    for phi in PROFILE_PHI:
        k = int(load[np.argmin(np.abs(st["phi"][load] - phi))])
        ok = abs(st["phi"][k] - phi) <= 0.005
        vals = {"most_probable": st["most_probable"][k], "NP7": st["NP7"][k], "cv": st["cv"][k], "Z": st["Z"][k],
                "syy_over_sxx": st["syy"][k] / st["sxx"][k] if st["sxx"][k] else np.nan}
        out[f"{phi:.2f}"] = {key: (float(vals[key]) if ok else np.nan) for key in PROFILE_KEYS}
    na = d["nonaffine"]
    pj = (d["jamming"] or {}).get("phi_j", -np.inf)
    sel = na["phi"] > pj
    out["nonaffine_mean_past_phi_j"] = float(np.mean(na["normalized"][sel])) if sel.any() else np.nan
    out["nonaffine_max_past_phi_j"] = float(np.max(na["normalized"][sel])) if sel.any() else np.nan
    return out


def cycle_row(d: dict, r: dict) -> dict:
    """One loading-unloading cycle: the relative stress difference (mean and largest over
    the common Phi range where the loading stress exceeds 3 x the jamming threshold, and
    that range); the energy balance (wall work to the turn and over the cycle, damping
    and frictional dissipation to the turn and to the end); the packing fraction at the turn (Phi_max) and where the unloading
    ended (top-wall force <= 0: Phi_end, the residual packing fraction), the recovered
    packing fraction Phi_max - Phi_end, and Phi_J of the cycle's own loading branch."""
    ser = d["series"]
    lu = d["lu"] or {}
    from grainpress.io import load_run

    en = load_run(d["path"]).series
    turn = int(np.argmax(np.asarray(en["packing_fraction"])))
    w_load, w_net = float(en["energy_external"][turn]), float(en["energy_external"][-1])
    phi = np.asarray(ser["phi"])
    j = d["jamming"] or {}
    return {"friction": r["friction"], "seed": r["seed"], "target": round(r["target"], 3),
            "lu_mean": r["lu_mean"], "lu_max": r["lu_max"],
            "lu_from": float(np.min(lu["phi"])) if lu else np.nan, "lu_to": float(np.max(lu["phi"])) if lu else np.nan,
            "phi_max": float(phi.max()), "phi_end": float(phi[-1]), "recovered": float(phi.max() - phi[-1]),
            "phi_j": float(j.get("phi_j", np.nan)), "s_max": float(np.max(ser["s_bottom"])),
            "wall_time_s": r["wall_time_s"], "loading_wall_time_s": r.get("loading_wall_time_s", np.nan),
            # energy [J per m of thickness]: work of the walls up to the turn and over the
            # cycle (= dissipated + still stored/kinetic), and where it went
            "work_loading": w_load, "work_cycle": w_net,
            "damping_cycle": float(en["energy_damping"][-1]), "frictional_cycle": float(en["energy_frictional"][-1]),
            "damping_turn": float(en["energy_damping"][turn]), "frictional_turn": float(en["energy_frictional"][turn])}


def cycles_figure(cyc: list[dict], path: Path) -> Path:
    """Every cycle: (a) bottom-wall stress / E vs Phi, loading solid, unloading dashed
    (Fig. 10 of the paper shows mu_f = 0.2 only); (b) the relative difference vs Phi
    (Fig. 11a), one colour per friction, line style per unloading point."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from grainpress.analysis import compaction2d as c2

    fr = sorted({d["friction"] for d in cyc})
    col = {f: plt.cm.viridis(i / max(1, len(fr) - 1)) for i, f in enumerate(fr)}
    targets = sorted({round(float(np.max(d["series"]["phi"])), 2) for d in cyc})
    ls = {t: s for t, s in zip(targets, ("-", "--", ":", "-."))}
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    for d in sorted(cyc, key=lambda x: (x["friction"], -np.max(x["series"]["phi"]))):
        t = round(float(np.max(d["series"]["phi"])), 2)
        (pl, sl), (pu, su) = c2.split_loading_unloading(d["series"]["stage"], d["series"]["phi"],
                                                        d["series"]["s_bottom"])
        lab = f"mu_f = {d['friction']:g}, to {t:.2f}"
        ax.plot(pl, sl, "-", lw=0.7, color=col[d["friction"]], label=lab)
        ax.plot(pu, su, "--", lw=0.7, color=col[d["friction"]])
        ax2.plot(d["lu"]["phi"], d["lu"]["relative"], ls.get(t, "-"), lw=0.9, color=col[d["friction"]], label=lab)
    ax.set_xlabel("packing fraction Phi")
    ax.set_ylabel("<sigma_yy>_{Y=0} / E")
    ax.set_title("loading (solid), unloading (dashed)", fontsize=9)
    ax.legend(fontsize=6)
    ax2.set_xlabel("packing fraction Phi")
    ax2.set_ylabel("(s_L - s_UL) / s_L")
    ax2.set_title("relative loading-unloading difference", fontsize=9)
    ax2.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def tables(roots: list[str], out: Path, name: str) -> dict:
    dirs = run_dirs(roots)
    if not dirs:
        raise SystemExit(f"no complete runs under {roots}")
    t0 = time.time()
    data = [load_compaction_run(d) for d in dirs]
    rows = []
    for d in data:
        row = compaction_summary(d)
        j = d["jamming"] or {}
        row.update(phi_j_free=j.get("phi_j_free", np.nan), alpha_free=j.get("alpha_free", np.nan),
                   unload=d["unload"], target=float(np.max(d["series"]["phi"])), path=str(d["path"]),
                   profile=profile(d) if not d["unload"] else None,
                   loading_wall_time_s=float(RunDir(d["path"]).metadata().get("loading_wall_time_s") or np.nan))
        rows.append(row)
    figs = write_figures(dirs, out, data=data, prefix=f"np_{name}")
    cyc = [d for d in data if d["unload"] and d["lu"]]
    if cyc:
        out.mkdir(parents=True, exist_ok=True)
        figs.append(cycles_figure(cyc, out / f"np_{name}_cycles.png"))
    # per friction (loading runs): mean and std over the seeds
    groups = {}
    for r in rows:
        if not r["unload"]:
            groups.setdefault((r["friction"], r["velocity"]), []).append(r)
    table = []
    for (mu, v), rs in sorted(groups.items()):
        entry = {"friction": mu, "velocity": v, "runs": len(rs), "n_particles": rs[0]["n_particles"]}
        for c in COLUMNS:
            vals = np.array([x[c] for x in rs], dtype=float)
            entry[c] = [float(np.nanmean(vals)), float(np.nanstd(vals))]
        table.append(entry)
    cycles = sorted((cycle_row(d, r) for d, r in zip(data, rows) if r["unload"]),
                    key=lambda x: (x["friction"], x["target"]))
    result = {"runs": rows, "loading": table, "cycles": cycles, "figures": [str(f) for f in figs],
              "analysis_wall_s": time.time() - t0}
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{name}.json").write_text(json.dumps(result, indent=1, default=float) + "\n")
    (out / f"{name}.md").write_text(markdown(result) + "\n")
    print(markdown(result))
    return result


def _pm(x, nd=3):
    m, s = x
    return f"{m:.{nd}f} ± {s:.{nd}f}" if np.isfinite(m) else "–"


def markdown(result: dict) -> str:
    lines = ["| mu_f | v [m/s] | runs | Phi_J (onset) | alpha | Phi_J (free) | alpha (free) | power law from–to |"
             " s_yy/s_xx @0.90 | D_x/D_y @0.90 | C_v @0.90 | Z_J | B | beta | Z (Z with walls) at Phi_max |"
             " N_P7 at Phi_max | non-affine peaks | wall time [s] |",
             "|" + "---|" * 18]
    for e in result["loading"]:
        lines.append(f"| {e['friction']:g} | {e['velocity']:g} | {e['runs']} | {_pm(e['phi_j'])} | {_pm(e['alpha'], 2)} | "
                     f"{_pm(e['phi_j_free'])} | {_pm(e['alpha_free'], 2)} | {e['fit_from'][0]:.3f}–{e['power_law_to'][0]:.3f} | "
                     f"{_pm(e['syy_over_sxx'])} | {_pm(e['dx_dy'])} | {_pm(e['cv'], 2)} | {_pm(e['Z_J'], 2)} | "
                     f"{_pm(e['B'], 1)} | {_pm(e['beta'], 2)} | {e['Z_end'][0]:.2f} ({e['Z_walls_end'][0]:.2f}) at "
                     f"{e['phi_max'][0]:.3f} | {e['NP7_end'][0]:.3f} | {e['nonaffine_peaks'][0]:.1f} | "
                     f"{e['wall_time_s'][0]:.0f} |")
    runs = [r for r in result["runs"] if r.get("profile")]
    if runs:
        head = " | ".join(f"{k} @{p:.2f}" for k in ("most probable", "N_P7") for p in PROFILE_PHI)
        lines += ["", f"| mu_f | seed (last 3 digits) | Phi_J | alpha | alpha (free) | power law to | {head} |"
                      " <u_na>/(v dt) past Phi_J: mean, max | wall time [s] |",
                  "|" + "---|" * (8 + 2 * len(PROFILE_PHI))]
        for r in sorted(runs, key=lambda x: (x["friction"], x["seed"])):
            pr = r["profile"]
            vals = " | ".join(f"{pr[f'{p:.2f}'][k]:.2f}" if k == "most_probable" else f"{pr[f'{p:.2f}'][k]:.3f}"
                              for k in ("most_probable", "NP7") for p in PROFILE_PHI)
            lines.append(f"| {r['friction']:g} | {r['seed'] % 1000:03d} | {r['phi_j']:.3f} | {r['alpha']:.2f} | "
                         f"{r['alpha_free']:.2f} | {r['power_law_to']:.3f} | {vals} | "
                         f"{pr['nonaffine_mean_past_phi_j']:.2f}, {pr['nonaffine_max_past_phi_j']:.2f} | "
                         f"{r['wall_time_s']:.0f} |")
    if result["cycles"]:
        lines += ["", "| mu_f | unloaded from Phi | mean (s_L - s_UL)/s_L | max | over Phi | Phi_J (loading) |"
                      " Phi_end (unloaded) | recovered Phi_max - Phi_end | max s_bottom/E | wall time [s] |",
                  "|" + "---|" * 10]
        for c in result["cycles"]:
            wt = f"{c['wall_time_s']:.0f}"
            if np.isfinite(c.get("loading_wall_time_s", np.nan)):
                wt += f" ({c['wall_time_s'] - c['loading_wall_time_s']:.0f} unloading from a loading run)"
            lines.append(f"| {c['friction']:g} | {c['target']:.3f} | {c['lu_mean']:.3f} | {c['lu_max']:.3f} | "
                         f"{c['lu_from']:.3f}–{c['lu_to']:.3f} | {c['phi_j']:.3f} | {c['phi_end']:.3f} | "
                         f"{c['recovered']:.3f} | {c['s_max']:.4f} | {wt} |")
        lines += ["", "| mu_f | unloaded from Phi | wall work to the turn W_L [J/m] | over the cycle W_c [J/m] |"
                      " W_c / W_L | damping to the turn / W_L | damping in unloading / W_L |"
                      " friction to the turn / W_L | friction in unloading / W_L |",
                  "|" + "---|" * 9]
        for c in result["cycles"]:
            wl = c["work_loading"]
            lines.append(f"| {c['friction']:g} | {c['target']:.3f} | {wl:.3f} | {c['work_cycle']:.3f} | "
                         f"{c['work_cycle'] / wl:.3f} | {c['damping_turn'] / wl:.3f} | "
                         f"{(c['damping_cycle'] - c['damping_turn']) / wl:.3f} | {c['frictional_turn'] / wl:.3f} | "
                         f"{(c['frictional_cycle'] - c['frictional_turn']) / wl:.3f} |")
    return "\n".join(lines)


# ----------------------------------------------------------------------------- cycles from loading runs
_IGNORED = (("run", "name"), ("loading", "unload"), ("run", "output", "snapshot_every"))


def _strip(scenario: dict) -> dict:
    data = json.loads(json.dumps(scenario))
    for path in _IGNORED:
        node = data
        for part in path[:-1]:
            node = node.get(part, {})
        node.pop(path[-1], None)
    return data


def graft_cycle(loading_dir: Path, run_dir: Path, scenario: dict) -> Path:
    """Write into ``run_dir`` the state a cycle run of ``scenario`` (its normalized dict,
    ``loading.unload`` true) has at the step where its loading reaches the target, taken
    from the complete loading run ``loading_dir`` of the same scenario (but
    ``loading.unload`` false, its own ``run.name`` and ``run.output.snapshot_every``),
    and return the checkpoint written; ``grainpress.runner.resume(run_dir)`` then runs
    the unloading.

    Why it is the cycle run, step for step: both runs are the same scenario up to the
    step N at which the packing fraction first reaches the target, where
    ``FemEngine._update_stage`` sets stage 2 (loading run) or calls
    ``FemEngine.start_unloading`` (cycle run) -- nothing else differs, and the loading
    run's final checkpoint holds the state after step N.  So the graft loads that
    checkpoint into the cycle scenario's engine and calls ``start_unloading``; keeps the
    loading series rows before N (and the row of N, relabelled stage 1, if N is a record
    step, as the cycle run labels it); links the loading snapshots of the steps <= N that
    the cycle run's snapshot interval takes (it must be a multiple of the loading run's);
    and writes the runner's counters as a cycle run has them after step N.  The wall
    time carried over is the loading run's (its snapshot interval may differ).
    Checked bit for bit against full cycle runs: tests/studies/test_neohookean_cycles_graft.py.
    """
    from grainpress.io.rundir import prepare_run_dir
    from grainpress.runner import scenario_hash
    from grainpress.scenario import scenario_from_dict

    loading_dir, run_dir = Path(loading_dir), Path(run_dir)
    lrd = RunDir(loading_dir)
    lsc = lrd.scenario_dict()
    if not lrd.is_complete():
        raise SystemExit(f"{loading_dir}: not a complete run")
    if lsc["loading"]["unload"] or not scenario["loading"]["unload"]:
        raise SystemExit(f"{loading_dir}: needs a loading run (unload false) and a cycle scenario (unload true)")
    if _strip(lsc) != _strip(scenario):
        raise SystemExit(f"{loading_dir}: its scenario differs from the cycle run's beyond {_IGNORED}")
    se_old, se_new = int(lsc["run"]["output"]["snapshot_every"]), int(scenario["run"]["output"]["snapshot_every"])
    re_ = int(scenario["run"]["output"]["record_every"])
    if se_new and (not se_old or se_new % se_old):
        raise SystemExit(f"run.output.snapshot_every: {se_new} is not a multiple of the loading run's {se_old}")
    md = lrd.metadata()
    ckpts = list_checkpoints(lrd.checkpoints_dir)
    if not ckpts or ckpts[-1][0] != int(md["steps"]):
        raise SystemExit(f"{loading_dir}: no checkpoint of its final step {md.get('steps')}")
    engine, runner_state = read_checkpoint(ckpts[-1][1])
    n = int(engine["step"])
    ser = read_series(lrd.series_h5)
    target = float(scenario["loading"]["target_packing_fraction"])
    if int(engine["stage"]) != 2 or float(ser["packing_fraction"][-1]) < target or int(ser["step"][-1]) != n:
        raise SystemExit(f"{loading_dir}: did not end by reaching packing fraction {target} at its last step")
    if float(engine["time"]) >= float(scenario["loading"]["max_time"]):
        raise SystemExit(f"{loading_dir}: ended at loading.max_time")
    if np.any(ser["packing_fraction"][:-1] >= target):
        raise SystemExit(f"{loading_dir}: reached {target} before its last step")
    cycle = scenario_from_dict(scenario).build()  # the engine's own turn, on the loaded state
    cycle.set_state(engine)
    cycle.start_unloading()
    engine = cycle.get_state()
    keep = ser["step"] < n
    if n % re_ == 0:
        keep = keep | (ser["step"] == n)
    rd = prepare_run_dir(run_dir, scenario, None)
    with SeriesWriter(rd.series_h5) as w:
        for k in np.nonzero(keep)[0]:
            row = {c: ser[c][k] for c in ser}
            if int(ser["step"][k]) == n:
                row["stage"] = 1.0
            w.append(row)
        n_rows = w.rows_written
    last_snap = -1
    for step, p in list_snapshots(lrd.snapshots_dir):
        if step <= n and se_new and step % se_new == 0:
            os.link(p, rd.snapshots_dir / p.name)
            last_snap = step
    rs = {"scenario_hash": scenario_hash(scenario_from_dict(scenario)), "step": n, "time": float(engine["time"]),
          "n_rows": int(n_rows), "last_record_step": int(ser["step"][keep][-1]), "last_snapshot_step": last_snap,
          "wall_time_s": float(runner_state["wall_time_s"])}
    path = write_checkpoint(rd.checkpoints_dir, n, engine, rs)
    rd.update_metadata(status="interrupted", steps=n, time=float(engine["time"]),
                       wall_time_s=float(runner_state["wall_time_s"]), checkpoint=path.name,
                       loading_from=str(loading_dir.resolve()),
                       loading_wall_time_s=float(runner_state["wall_time_s"]))
    return path


def unload_from(campaign: str, loading_roots: list[str], max_steps: int | None = None) -> list[dict]:
    """Every unfinished cycle run of ``campaign`` that has a matching complete loading
    run under ``loading_roots``: graft it (:func:`graft_cycle`) and run the unloading
    (``grainpress.runner.resume``); the others are left to ``grainpress sweep``."""
    from grainpress import runner
    from grainpress.campaign.sweep import load_campaign, plan_runs

    plans = [p for p in plan_runs(load_campaign(campaign)) if p["scenario"]["loading"]["unload"]]
    loads = []
    for d in run_dirs(loading_roots):
        sc = RunDir(d).scenario_dict()
        if not sc.get("loading", {}).get("unload", True):
            loads.append((d, _strip(sc)))
    done = []
    for p in plans:
        rd = RunDir(p["run_dir"])
        if rd.is_complete():
            continue
        match = [d for d, s in loads if s == _strip(p["scenario"])]
        if not match:
            continue
        t0 = time.time()
        if not (rd.is_run() and list_checkpoints(rd.checkpoints_dir)):
            graft_cycle(match[0], Path(p["run_dir"]), p["scenario"])
        res = runner.resume(p["run_dir"], max_steps=max_steps)
        done.append({"run_dir": p["run_dir"], "loading_from": str(match[0]), "status": res.status,
                     "steps": res.step, "unloading_wall_s": time.time() - t0})
        print(json.dumps(done[-1]), flush=True)
    return done


def compare_loading(cycle_dir: str, loading_dir: str) -> dict:
    """Bit-for-bit comparison of a cycle run's loading phase (the series rows before its
    first unloading row, the snapshots before that step) with a loading run of the same
    configuration (its rows and snapshots of the same steps)."""
    from grainpress.io import load_run

    cyc, lo = load_run(cycle_dir), load_run(loading_dir)
    fs, ls = cyc.series, lo.series
    first = int(np.asarray(fs["step"])[np.nonzero(np.asarray(fs["stage"]) > 0.5)[0][0]])
    kf = np.asarray(fs["step"]) < first
    kl = np.isin(np.asarray(ls["step"]), np.asarray(fs["step"])[kf])
    same = lambda a, b: a.shape == b.shape and np.array_equal(a, b, equal_nan=True)  # noqa: E731
    cols = [c for c in fs if c not in ls or not same(np.asarray(fs[c])[kf], np.asarray(ls[c])[kl])]
    snaps = [s for s in cyc.snapshot_steps if s < first]
    bad = [s for s in snaps if s not in lo.snapshot_steps
           or not same(cyc.snapshot(s)["mesh"]["points"], lo.snapshot(s)["mesh"]["points"])]
    out = {"rows": int(kf.sum()), "rows_matched": int(kl.sum()), "to_step": int(np.asarray(fs["step"])[kf][-1]),
           "phi": float(np.asarray(fs["packing_fraction"])[kf][-1]), "columns_differing": cols,
           "snapshots": len(snaps), "snapshots_differing": bad}
    print(json.dumps(out))
    return out


def compare_curves(dirs: list[str], out: Path) -> dict:
    """Loading runs of the same configuration that differ in one setting, e.g. the top-wall
    speed or the mesh (the first is the reference): the bottom-wall stress of each against
    the reference's, interpolated on Phi and smoothed (moving median over 101 records: the
    curves fluctuate from particle impacts below Phi_J), as the mean relative difference
    over Phi bands from the reference's Phi_J, and the figure ``out``."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from scipy.ndimage import median_filter

    data = [load_compaction_run(Path(d)) for d in dirs]
    ref = data[0]
    pj = float((ref["jamming"] or {})["phi_j"])

    def smooth(d):
        ser = d["series"]
        load = np.asarray(ser["stage"]) < 0.5
        phi, sb = np.asarray(ser["phi"])[load], np.asarray(ser["s_bottom"])[load]
        o = np.argsort(phi, kind="stable")
        return phi[o], median_filter(sb[o], size=101, mode="nearest")

    p0, s0 = smooth(ref)
    bands = [(pj, pj + 0.01), (pj + 0.01, pj + 0.03), (pj + 0.03, 0.90), (0.90, 0.95)]
    res = {"reference": dirs[0], "phi_j_reference": pj, "runs": []}
    fig, axs = plt.subplots(1, 2, figsize=(11, 4))
    for d, path in zip(data, dirs):
        sc = json.loads((Path(path) / "scenario.json").read_text())
        v, ntri = float(sc["loading"]["wall_velocity"]), int(sc["geometry"]["n_triangles"])
        p, sm = smooth(d)
        axs[0].plot(p, sm, label=f"{path.rstrip('/').split('/')[-1][:8]} v = {v:g} m/s, {ntri} triangles")
        rel = (np.interp(p0, p, sm) - s0) / np.where(s0 > 0, s0, np.nan)
        axs[1].plot(p0, rel)
        row = {"run": path, "velocity": v, "n_triangles": ntri, "phi_j": float((d["jamming"] or {}).get("phi_j", np.nan)),
               "alpha": float((d["jamming"] or {}).get("alpha", np.nan)),
               "wall_time_s": float(RunDir(Path(path)).metadata().get("wall_time_s") or np.nan)}
        for lo, hi in bands:
            sel = (p0 >= lo) & (p0 < hi) & np.isfinite(rel) & (p0 <= p.max())
            row[f"{lo:.3f}-{hi:.3f}"] = float(np.mean(rel[sel])) if sel.any() else float("nan")
        res["runs"].append(row)
    axs[0].set(xlabel="Phi", ylabel="<sigma_yy>_{Y=0} / E (moving median)", yscale="log",
               xlim=(pj - 0.02, 0.95), ylim=(1e-5, None), title=f"Phi_J of the first run {pj:.3f}")
    axs[0].legend(fontsize=7)
    axs[1].set(xlabel="Phi", ylabel="relative difference to the first run", xlim=(pj, 0.95), ylim=(-0.5, 0.5))
    axs[1].axhline(0, color="0.6", lw=0.5)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    print(json.dumps(res, indent=1))
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    sub.add_parser("small", help="run the down-scaled campaigns, then tables")
    t = sub.add_parser("tables", help="figures and tables of existing runs")
    t.add_argument("roots", nargs="+")
    t.add_argument("--out", default=str(ROOT / "validation" / "figures" / "neohookean"))
    t.add_argument("--name", default="small")
    u = sub.add_parser("unload-from", help="cycle runs of a campaign from the final checkpoints of loading runs")
    u.add_argument("campaign")
    u.add_argument("loading_roots", nargs="+")
    u.add_argument("--max-steps", type=int, default=None)
    c = sub.add_parser("compare-loading", help="a cycle run's loading phase vs a loading run, bit for bit")
    c.add_argument("cycle_dir")
    c.add_argument("loading_dir")
    sp_ = sub.add_parser("compare-curves", help="loading runs of one configuration (other speed, mesh, ...)")
    sp_.add_argument("run_dirs", nargs="+", help="the reference run first")
    sp_.add_argument("--out", default=str(ROOT / "validation" / "figures" / "neohookean" / "np_400_speeds.png"))
    a = ap.parse_args(argv)
    if a.cmd == "small":
        env = {"PYTHONPATH": str(ROOT / "src")}
        import os

        env = {**os.environ, **env}
        for camp in ("campaign_small.toml", "campaign_small_cycles.toml"):
            subprocess.run([sys.executable, "-m", "grainpress.cli", "sweep", str(ROOT / "scenarios" / "neohookean" / camp),
                            "--workers", "1", "-q"], check=True, env=env, cwd=ROOT)
        tables([str(ROOT / "runs" / "neohookean-small"), str(ROOT / "runs" / "neohookean-small-cycles")],
               ROOT / "validation" / "figures" / "neohookean", "small")
    elif a.cmd == "compare-curves":
        compare_curves(a.run_dirs, Path(a.out))
    elif a.cmd == "compare-loading":
        compare_loading(a.cycle_dir, a.loading_dir)
    elif a.cmd == "unload-from":
        unload_from(a.campaign, a.loading_roots, a.max_steps)
    else:
        tables(a.roots, Path(a.out), a.name)


if __name__ == "__main__":
    main()
