"""Full-size Table II runs of the bonded study with the broken-bond positions saved, and the
compaction-band analysis of them (validation/bonded_oedometer.md section 6.5).

Run (one thread, core 0; s = 25 by default, the platen ramp and max_overlap 0.5 as in section 6.3b-6.4)::

    PYTHONPATH=src taskset -c 0 .venv/bin/python validation/bonded_fullsize_bands.py run \
        scenarios/bonded/DPB05_kappa2_2.toml --final-strain 0.2 --out /tmp/bonded_bands/DPB05_kappa2_2
    PYTHONPATH=src taskset -c 0 .venv/bin/python validation/bonded_fullsize_bands.py analyse \
        /tmp/bonded_bands/DPB05_kappa2_2.npz

``run`` drives the scenario's engine as benchmarks/bonded_oedometer.py does and, at the
nominal strains of ``--snap-strains`` and at the end, stores the bond snapshot
(``BondedEngine.bonds.snapshot``: bond position - current mid-point of an intact bond, the
point of breakage of a broken one -, state, damage, step and mode of breakage) and the
platen positions in one .npz; it prints one progress line per 0.5 % of strain (wall time)
and a JSON summary.  The engine is not changed.  ``coordination SCENARIO`` prints the bond network's c and C
against the bonding gap for the specimen the scenario generates (section 4).

With ``--pos-strains E1 E2 ...`` it also stores the particle centres (float64, in
particle-id order: the engine reorders its rows spatially) at those nominal strains and at
the end as ``<tag>_particle_position`` together with that tag's bond snapshot, plus
``particle_id``, ``particle_radius``, ``initial_position`` and ``initial_walls_z`` once
and the list ``pos_tags``; ``tags`` (what ``analyse`` reads) stays the ``--snap-strains``
list plus ``final``. These feed the MLS strain field of validation/bonded_mls_slice.py::

    PYTHONPATH=src taskset -c 1 .venv/bin/python validation/bonded_fullsize_bands.py run \
        scenarios/bonded/DPB07_kappa5_1.toml --final-strain 0.2 --grow-steps 24000 \
        --pos-strains $(seq 0.01 0.005 0.20) --out /tmp/mlsh/DPB07_kappa5_1

``--grow-steps`` overrides ``specimen.grow_steps``: with the default 8000 the kappa 5
Table II count (181 macro-voids of 6.13 mm, packing porosity 0.30) stops in the radius
expansion at the 25 % overlap check; 24000 builds it (210 s), and
scenarios/bonded/DPB07_kappa5_1.toml now sets it (the option is then redundant there).

``analyse`` applies the existing band analysis to every stored snapshot:
``analysis.bonds.bond_histogram`` of the broken bonds along z in 26 layers,
``analysis.band.profile_bands`` (threshold half-way between median and peak, thickness in
macro-void diameters), and ``analysis.band.detect_band`` on all bonds with value 1 broken /
0 not broken, slab width 2 macro-void diameters (the settings of ``BondedEngine.bands``).
It adds the slab score of the best horizontal slab (same scan, theta = 0 only) to judge
how much better the inclined orientation is, and the histogram of the bonds broken since
the previous snapshot (the active band).  It writes a JSON of the numbers and the figure
``validation/figures/bonded_full_<name>_bands.png`` (broken-bond positions projected on
the vertical plane that contains the band normal, and the histograms).
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

from grainpress.errors import SimulationError
from grainpress.scenario import scenario_from_dict

FIG = Path(__file__).resolve().parent / "figures"


def run(a) -> None:
    data = tomllib.loads(Path(a.scenario).read_text())
    data["run"]["threads"] = 1
    s = a.density_scaling
    if a.effective_rate:  # s such that sqrt(s) x strain_rate = effective_rate (the same inertia for every test)
        s = (a.effective_rate / data["loading"].get("strain_rate", 2.75)) ** 2
    data["loading"].update(final_strain=a.final_strain, density_scaling=s, max_overlap=a.max_overlap, ramp_strain=a.ramp_strain)
    for item in a.set or []:  # --set section.key=value (TOML value), e.g. bonds.gap=4e-5
        key, _, value = item.partition("=")
        sec, _, k = key.partition(".")
        if not k or not value:
            raise SystemExit(f"--set: expected section.key=value, got {item!r}")
        data.setdefault(sec, {})[k] = tomllib.loads(f"v = {value}")["v"]
    if a.grow_steps is not None:  # radius-expansion steps of the specimen generation (scenario specimen.grow_steps)
        data["specimen"]["grow_steps"] = a.grow_steps
    sc = scenario_from_dict(data, source=a.scenario)
    t0 = time.perf_counter()
    eng = sc.build()
    t1 = time.perf_counter()
    spec = sc.specimen
    print(f"built in {t1 - t0:.1f} s: {eng.sim.particles.n} particles, {eng.specimen.n_macro} macro-voids "
          f"(d = {spec.macro_diameter * 1e3:.2f} mm), {eng.bonds.n} bonds, dt {eng.sim.dt:.3e} s", flush=True)
    every = max(1, int(round(4e-4 / (sc.loading.strain_rate * eng.sim.dt))))
    eng.record()
    snap_set = {round(e * 1000) for e in a.snap_strains}
    pos_set = {round(e * 1000) for e in (a.pos_strains or [])}
    snaps = sorted(snap_set | pos_set)
    store: dict[str, np.ndarray] = {}
    tags: list[str] = []
    pos_tags: list[str] = []
    if pos_set:
        pid = eng.sim.particles.id
        order = np.argsort(pid, kind="mergesort")
        store["particle_id"] = pid[order].astype(np.int64)
        store["particle_radius"] = eng.sim.particles.radius[order].astype(np.float64)
        store["initial_position"] = eng.sim.particles.position[order].astype(np.float64)
        store["initial_walls_z"] = np.array([eng.sim.walls[0].point[2], eng.sim.walls[1].point[2]])

    def save(tag: str, bonds_tag: bool = True, positions: bool = False) -> None:
        if positions:  # particle centres in id order (the engine reorders rows spatially)
            pp = eng.sim.particles
            o = np.argsort(pp.id, kind="mergesort")
            if not np.array_equal(pp.id[o], store["particle_id"]):
                raise SimulationError("particle ids changed during the run; positions cannot be matched")
            store[f"{tag}_particle_position"] = pp.position[o].astype(np.float64)
            pos_tags.append(tag)
        s = eng.bonds.snapshot(eng.sim)
        store[f"{tag}_position"] = s["position"].astype(np.float32)
        store[f"{tag}_state"] = s["state"].astype(np.int8)
        store[f"{tag}_damage"] = s["damage"].astype(np.float32)
        store[f"{tag}_break_step"] = s["break_step"]
        store[f"{tag}_break_mode"] = s["break_mode"]
        store[f"{tag}_walls_z"] = np.array([eng.sim.walls[0].point[2], eng.sim.walls[1].point[2]])
        store[f"{tag}_strain"] = np.array(eng.observables()["axial_strain"])
        store[f"{tag}_step"] = np.array(eng.summary()["steps"])
        if bonds_tag:
            tags.append(tag)

    next_print = 0.005
    error = None

    def _term(signum, frame):  # `timeout` sends SIGTERM: stop and keep what was stored so far
        raise SimulationError(f"terminated by signal {signum} (time limit)")

    old_handler = signal.signal(signal.SIGTERM, _term)
    try:
        while not eng.finished:
            eng.advance(every)
            eng.record()
            eps = eng.observables()["axial_strain"]
            while snaps and eps >= snaps[0] / 1000:
                k = snaps.pop(0)
                save(f"e{k:03d}", bonds_tag=k in snap_set, positions=k in pos_set)
            if eps >= next_print:
                o = eng.observables()
                print(f"strain {eps:.4f} wall {time.perf_counter() - t0:.1f} s broken {int(o['broken_bonds'])}", flush=True)
                next_print += 0.005
    except SimulationError as exc:
        error = str(exc)
        print("stopped:", error, flush=True)
    finally:
        signal.signal(signal.SIGTERM, old_handler)
    save("final", positions=bool(pos_set))
    t2 = time.perf_counter()
    c = eng.curve()
    out = {"name": sc.run.name, "wall_s": round(t2 - t0, 1), "build_s": round(t1 - t0, 1), "summary": eng.summary(),
           "error": error, "macro_diameter": spec.macro_diameter, "porosity": spec.porosity, "H0": eng.H0, "R": eng.R}
    store["tags"] = np.array(tags)
    if pos_set:
        store["pos_tags"] = np.array(pos_tags)
    store["meta"] = np.array(json.dumps(out))
    for k, v in c.items():
        store[f"curve_{k}"] = v
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(a.out + ".npz", **store)
    print(json.dumps(out, default=float), flush=True)


def _horizontal_score(pos, value, width):
    """Best slab score of the horizontal orientation with detect_band's own scan."""
    from grainpress.analysis.band import _scan, robust_standardised

    z = robust_standardised(value)
    sc, off = _scan(pos.astype(float), z, np.array([[0.0, 0.0, 1.0]]), width, 4, max(3, int(0.02 * pos.shape[0])))
    return float(sc[0]), float(off[0])


def _theta_profile(pos, value, width, azimuth_deg, theta=np.arange(0.0, 62.0, 2.0)):
    """Best slab score against the band angle theta, at the azimuth found (detect_band's scan,
    without its final PCA refinement): how sharp the preferred inclination is."""
    from grainpress.analysis.band import _normals, _scan, robust_standardised

    z = robust_standardised(value)
    a, b1, b2 = np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    nrm, th, _ = _normals(theta, np.array([azimuth_deg]), a, b1, b2)
    sc, _ = _scan(pos.astype(float), z, nrm, width, 4, max(3, int(0.02 * pos.shape[0])))
    return th.tolist(), sc.tolist()


def analyse(a) -> None:
    from grainpress.analysis.band import detect_band, profile_bands
    from grainpress.analysis.bonds import bond_histogram

    f = np.load(a.npz)
    meta = json.loads(str(f["meta"]))
    dm = meta["macro_diameter"]
    if a.name:  # the outputs are named after it (keeps the figures of earlier runs of the same test)
        meta["name"] = a.name
    res = {"name": meta["name"], "macro_diameter": dm, "porosity": meta["porosity"], "snapshots": []}
    prev_broken = None
    for tag in [str(t) for t in f["tags"]]:
        pos = f[f"{tag}_position"].astype(float)
        br = f[f"{tag}_state"] == 2
        z0, z1 = f[f"{tag}_walls_z"]
        edges = np.linspace(z0, z1, 27)
        hist = bond_histogram(pos, edges, axis=2, mask=br)
        r = {"tag": tag, "strain": float(f[f"{tag}_strain"]), "broken": int(br.sum()), "n_bonds": int(br.size),
             "height": float(z1 - z0), "histogram": hist.tolist()}
        pb = profile_bands(edges, hist.astype(float), macro_void_diameter=dm)
        r["profile_bands"] = [{"bottom_rel": (b.bottom - z0) / (z1 - z0), "top_rel": (b.top - z0) / (z1 - z0),
                               "thickness_mm": b.thickness * 1e3, "thickness_dm": b.thickness_in_macro_voids,
                               "peak": b.peak} for b in pb]
        r["histogram_median"] = float(np.median(hist))
        r["histogram_max"] = int(hist.max())
        if prev_broken is not None:
            new = br & ~prev_broken
            hn = bond_histogram(pos, edges, axis=2, mask=new)
            r["new_broken"] = int(new.sum())
            r["new_histogram"] = hn.tolist()
            pbn = profile_bands(edges, hn.astype(float), macro_void_diameter=dm)
            r["new_profile_bands"] = [{"bottom_rel": (b.bottom - z0) / (z1 - z0), "top_rel": (b.top - z0) / (z1 - z0),
                                       "thickness_dm": b.thickness_in_macro_voids} for b in pbn]
        prev_broken = br
        if br.sum() >= 20:
            band = detect_band(pos, br.astype(float), width=2.0 * dm)
            hs, hoff = _horizontal_score(pos, br, 2.0 * dm)
            r["theta_scan"], r["theta_scan_score"] = _theta_profile(pos, br, 2.0 * dm, band.azimuth_deg)
            k = int(np.argmax(r["theta_scan_score"]))
            r["theta_scan_best"] = r["theta_scan"][k]
            r.update(angle_deg=band.angle_deg, azimuth_deg=band.azimuth_deg, score=band.score, thickness_mm=band.thickness * 1e3,
                     thickness_dm=band.thickness / dm, centre_rel_z=(band.centre[2] - z0) / (z1 - z0), centre=band.centre.tolist(),
                     normal=band.normal.tolist(), n_in_band=band.n_particles,
                     horizontal_score=hs, horizontal_offset_rel=(hoff - z0) / (z1 - z0),
                     broken_fraction=float(br.mean()))
        res["snapshots"].append(r)
        print(json.dumps({k: v for k, v in r.items() if "histogram" not in k and k != "theta_scan"}, default=float), flush=True)
    name = meta["name"]
    (FIG / f"bonded_full_{name}_bands.json").write_text(json.dumps({"meta": meta, "bands": res}, indent=1, default=float))
    _figure(f, res, name, dm)


def _figure(f, res, name, dm):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    last = res["snapshots"][-1]
    pos = f["final_position"].astype(float)
    br = f["final_state"] == 2
    n = np.array(last.get("normal", [0.0, 0.0, 1.0]))
    h = np.array([n[0], n[1], 0.0])
    h = h / np.linalg.norm(h) if np.linalg.norm(h) > 1e-9 else np.array([1.0, 0.0, 0.0])
    z0 = f["final_walls_z"][0]
    fig, ax = plt.subplots(1, 4, figsize=(17, 5.5), gridspec_kw={"width_ratios": [1.2, 1.2, 1, 1]})
    # panel 1: all broken bonds projected on the vertical plane that contains the band normal
    step = f["final_break_step"][br]
    u = pos[br] @ h * 1e3
    sca = ax[0].scatter(u, (pos[br, 2] - z0) * 1e3, c=step, s=1.5, cmap="viridis")
    fig.colorbar(sca, ax=ax[0], label="step of breakage")
    ax[0].set_xlabel("horizontal coordinate along band-normal azimuth [mm]")
    ax[0].set_ylabel("z above bottom platen [mm]")
    ax[0].set_title(f"{name}: broken bonds at {100 * last['strain']:.0f} % ({last['broken']})\n"
                    f"detect_band: {last.get('angle_deg', float('nan')):.1f} deg", fontsize=9)
    ax[0].set_aspect("equal")
    if "normal" in last:  # trace of the band mid-plane (through the band centre) and its half-thickness
        xs = np.array([u.min(), u.max()]) / 1e3
        nz, nh = n[2], n @ h
        zc = last["centre_rel_z"] * last["height"] + z0
        uc = float(np.dot(last["centre"], h))
        for sgn, ls in ((-0.5, ":"), (0.0, "-"), (0.5, ":")):
            zz = zc + (-nh * (xs - uc) + sgn * last["thickness_mm"] / 1e3) / nz
            ax[0].plot(xs * 1e3, (zz - z0) * 1e3, "r" + ls, lw=1)
    ax[0].set_ylim(-1.0, last["height"] * 1e3 + 1.0)
    # panel 2: the bonds broken in the last interval (the active band)
    tags = [s["tag"] for s in res["snapshots"]]
    if len(tags) >= 2:
        prev = f[f"{tags[-2]}_state"] == 2
        new = br & ~prev
        ax[1].scatter(pos[new] @ h * 1e3, (pos[new, 2] - z0) * 1e3, s=1.5, c="C3")
        ax[1].set_title(f"broken between {100 * res['snapshots'][-2]['strain']:.0f} and {100 * last['strain']:.0f} % ({int(new.sum())})", fontsize=9)
        ax[1].set_xlabel("horizontal coordinate along band-normal azimuth [mm]")
        ax[1].set_aspect("equal")
    # panel 3: histograms along z (relative height) at each snapshot
    for s in res["snapshots"]:
        e = np.linspace(0, 1, len(s["histogram"]) + 1)
        ax[2].step(s["histogram"], 0.5 * (e[1:] + e[:-1]), where="mid", label=f"{100 * s['strain']:.0f} %")
    ax[2].set_xlabel("broken bonds per layer (26 layers)")
    ax[2].set_ylabel("z / current height")
    ax[2].legend(fontsize=8)
    for s in res["snapshots"]:  # panel 4: slab score against band angle at the azimuth found
        if "theta_scan" in s:
            ax[3].plot(s["theta_scan"], s["theta_scan_score"], label=f"{100 * s['strain']:.0f} %")
    ax[3].set_xlabel("band angle to the horizontal, theta [deg]")
    ax[3].set_ylabel("best slab score (detect_band scan)")
    ax[3].legend(fontsize=8)
    fig.tight_layout()
    p = FIG / f"bonded_full_{name}_bands.png"
    fig.savefig(p, dpi=110)
    print("figure", p)


def table(a) -> None:
    """One markdown row per run (.npz of ``run``) and the stress-strain curves in one figure:
    first peak (``analysis.bonds.first_peak``), E_oed (the run's summary: from the end of the
    platen ramp to half the first-peak strain; in brackets over 0.5-2 %, the same range for
    every run), largest drop, the stress at 5 % and at the end,
    broken / damaged bonds at the end."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from grainpress.analysis.bonds import oedometric_modulus

    print("| run | s | first peak [MPa] at strain | largest drop [MPa] | E_oed [MPa] (0.5-2 %) | stress at 5 % / end [MPa] | "
          "broken / damaged at end | wall [s] |")
    print("|---|---|---|---|---|---|---|---|")
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for path in a.npz:
        d = np.load(path)
        meta = json.loads(str(d["meta"]))
        eps = d["curve_axial_strain"]
        sig = 0.5 * (d["curve_top_stress"] + d["curve_bottom_stress"])
        sm = meta["summary"]  # the engine's summary of this curve: first peak, largest drop, E_oed
        e_oed = sm.get("E_oed_pa", float("nan"))
        print(f"| {meta['name']} | {sm['density_scaling']:.0f} | {sm['first_peak_stress_pa'] / 1e6:.2f} at "
              f"{100 * sm['strain_at_first_peak']:.2f} % | {sm['largest_drop_pa'] / 1e6:.2f} | "
              f"{e_oed / 1e6:.1f} ({oedometric_modulus(eps, sig, (0.005, 0.02)) / 1e6:.1f}) | {np.interp(0.05, eps, sig) / 1e6:.2f} / {sig[-1] / 1e6:.2f} at {100 * eps[-1]:.1f} % | "
              f"{sm['broken_bonds']} / {sm['damaged_bonds']} | {meta['wall_s']:.0f} |")
        ax.plot(100 * eps, sig / 1e6, lw=1, label=meta["name"])
    ax.set_xlabel("nominal axial strain dz/H0 [%]")
    ax.set_ylabel("axial stress (mean of the platens) [MPa]")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(a.figure, dpi=110)
    print("figure", a.figure)


def coordination(a) -> None:
    """Standard and mechanical coordination numbers of the bond network against the bonding
    gap (in mean diameters), for the specimen a scenario generates (section 4)."""
    from grainpress.bonded.scenario import build_specimen
    from grainpress.bonded.specimen import coordination_numbers
    from grainpress.dem.bonds import find_bond_pairs

    sc = scenario_from_dict(tomllib.loads(Path(a.scenario).read_text()), source=a.scenario)
    spec = build_specimen(sc)
    pos, rad = np.ascontiguousarray(spec.position), np.ascontiguousarray(spec.radius)
    dm = 0.5 * (sc.specimen.d_min + sc.specimen.d_max)
    print("| gap / d_mean | bonds | c | C |\n|---|---|---|---|")
    for x in a.gaps:
        pairs = find_bond_pairs(pos, rad, x * dm)
        c, cm = coordination_numbers(pairs, rad.shape[0])
        print(f"| {x:g} | {pairs.shape[0]} | {c:.3f} | {cm:.3f} |")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("scenario")
    r.add_argument("--final-strain", type=float, default=0.2)
    r.add_argument("--density-scaling", type=float, default=25.0)
    r.add_argument("--max-overlap", type=float, default=0.5)
    r.add_argument("--ramp-strain", type=float, default=0.005, help="platen velocity ramp (loading.ramp_strain) [-]")
    r.add_argument("--effective-rate", type=float, default=0.0,
                   help="choose the density scaling s so that sqrt(s) x the scenario's strain rate is this [1/s] "
                        "(13.75: the inertia of s = 25 at 2.75/s, the checked acceleration of section 6.3b; the "
                        "section 6.6 runs used 27.5, s = 100); overrides --density-scaling")
    r.add_argument("--snap-strains", type=float, nargs="*", default=[0.05, 0.10, 0.15])
    r.add_argument("--grow-steps", type=int, default=None,
                   help="override specimen.grow_steps (slower radius expansion; the kappa 5 Table II count jams at 8000)")
    r.add_argument("--pos-strains", type=float, nargs="*", default=None,
                   help="nominal strains at which the particle centres (id order, float64) are stored too, as "
                        "<tag>_particle_position with the bond snapshot; particle_id, particle_radius, "
                        "initial_position once; pos_tags lists them (final included)")
    r.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE",
                   help="override one scenario value (TOML syntax), e.g. --set bonds.gap=4e-5; repeatable")
    r.add_argument("--out", required=True, help="output path without .npz")
    an = sub.add_parser("analyse")
    an.add_argument("npz")
    an.add_argument("--name", default="", help="name of the outputs (default: the run's name), "
                    "validation/figures/bonded_full_<name>_bands.json|png")
    t = sub.add_parser("table")
    t.add_argument("npz", nargs="+")
    t.add_argument("--figure", required=True, help="path of the stress-strain figure (.png)")
    co = sub.add_parser("coordination")
    co.add_argument("scenario")
    co.add_argument("--gaps", type=float, nargs="+", default=[0.0, 1e-6, 1e-5, 3e-5, 1e-4, 5e-4, 1e-3, 5e-3, 5e-2])
    a = ap.parse_args(argv)
    {"run": run, "analyse": analyse, "table": table, "coordination": coordination}[a.cmd](a)


if __name__ == "__main__":
    sys.exit(main())
