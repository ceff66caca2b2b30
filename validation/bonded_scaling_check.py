"""Quasi-static acceleration check of the bonded oedometer (validation/bonded_oedometer.md, section 6).

Test DPB07 kappa2_2 of Table II (DPB, omega 0.6, n = 0.7, kappa 2, 2.75/s, no damping) down-scaled
to 0.03 x Table II's grains (495; macro-void count by section 2.1's 1 kPa rule), to 12 % nominal
strain, for seeds 0, 1, 2 (three different specimens: the repeats), each without mass scaling and
with density scaling s (masses x s, dt x sqrt(s)).  The curves (recorded every 4e-4 of nominal
strain whatever dt is) go to validation/figures/bonded_scaling_s<s>_seed<k>.json; ``table`` reads
them back and prints the comparison of section 6:

- repeat-to-repeat scatter (unscaled runs): at each strain of a common grid, the spread
  (max - min over the seeds) of the axial stress (mean of the two platens); its maximum and its mean
  over the grid; the spread of the peak stress and of the strain at peak;
- deviation of scaling s: at each strain, the largest over the seeds of |sigma_s - sigma_1| for the
  same specimen (paired); its maximum and mean over the grid, the mean signed difference (bias);
  the largest change of the peak stress, of the strain at peak and of the stress at 1 % (elastic
  stage).  s passes when the mean deviation, the peak, strain-at-peak and 1 % changes are within
  the corresponding scatter.  The pointwise maximum is printed but not used: s = 1.0001 (a control,
  physically nothing) fails it, because the post-peak stress drops are chaotic and move in strain
  under any perturbation;
- inertia: the inertial number I = eps_dot d_mean sqrt(s rho / sigma) at the peak, and the largest
  kinetic energy over the work done by the platens (A H0 integral of sigma_top d eps) after 1 % strain,
  and the platen imbalance mean |sigma_top - sigma_bottom| / mean sigma after 0.5 %.

    PYTHONPATH=src taskset -c 0 python validation/bonded_scaling_check.py run 1 1.0001 10 100 1000   # (~12 min, one thread)
    PYTHONPATH=src python validation/bonded_scaling_check.py table
    PYTHONPATH=src python validation/bonded_scaling_check.py figure   # validation/figures/bonded_scaling.png
    PYTHONPATH=src python validation/bonded_scaling_check.py fullsize REF.json RUN.json ...   # full-size curves, section 6.3
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from grainpress.errors import SimulationError
from grainpress.scenario import scenario_from_dict

OUT = Path(__file__).parent / "figures"
SCALE = 0.03
FINAL = 0.12
SEEDS = (0, 1, 2)
RATE = 2.75
D_MEAN = 0.5 * (0.98e-3 + 1.47e-3)
RHO = 2650.0
RECORD_STRAIN = 4e-4
#: the engine's overlap limit (a blow-up check).  The 0.25 default is reached physically here:
#: an unbonded contact in a force chain carries a few hundred N at 5-7 MPa, which the linear
#: Table I spring (series 2e6 N/m) takes with an overlap of 25 % of a 0.5 mm radius, while the
#: bonds (compressive onset xi2 sigma0 A ~ 960 N) are far from failing in compression (section 6)
MAX_OVERLAP = 0.5


def scenario(seed: int, s: float, final_strain: float = FINAL, scale: float = SCALE, max_overlap: float = MAX_OVERLAP):
    return scenario_from_dict({"kind": "bonded", "run": {"name": f"DPB07_kappa2_2_s{s:g}_seed{seed}", "seed": seed, "threads": 1},
                               "specimen": {"n_micro": max(50, int(round(16492 * scale))), "porosity": 0.7, "macro_diameter": 2.5e-3},
                               "bonds": {"model": "dpb", "omega": 0.6, "sigma0": 250e6, "tau0": 250e6},
                               "loading": {"strain_rate": RATE, "final_strain": final_strain, "density_scaling": s,
                                           "max_overlap": max_overlap}})


def path(s: float, seed: int) -> Path:
    return OUT / f"bonded_scaling_s{s:g}_seed{seed}.json"


def run(s: float, seed: int) -> dict:
    t0 = time.perf_counter()
    e = scenario(seed, s).build()
    every = max(1, int(round(RECORD_STRAIN / (RATE * e.sim.dt))))
    e.record()
    overlap = [0.0]
    error = None
    try:
        while not e.finished:
            e.advance(every)
            e.record()
            overlap.append(float(e.sim._worst[0]))  # largest pair overlap / smaller radius, last step of the interval
    except SimulationError as exc:  # kept with the curve up to there
        error = str(exc)
    out = {"s": s, "seed": seed, "wall_s": time.perf_counter() - t0, "H0": e.H0, "R": e.R, "summary": e.summary(), "error": error,
           "curve": {k: v.tolist() for k, v in e.curve().items()}, "pair_overlap": overlap}
    OUT.mkdir(exist_ok=True)
    path(s, seed).write_text(json.dumps(out, default=float))
    print(f"s={s:g} seed={seed} wall {out['wall_s']:.1f} s", json.dumps(out["summary"], default=float), flush=True)
    return out


def _load(s: float) -> list[dict]:
    return [json.loads(path(s, k).read_text()) for k in SEEDS if path(s, k).exists()]


def _axial(r: dict) -> tuple[np.ndarray, np.ndarray]:
    c = r["curve"]
    return np.asarray(c["axial_strain"]), 0.5 * (np.asarray(c["top_stress"]) + np.asarray(c["bottom_stress"]))


def inertia(r: dict) -> dict[str, float]:
    c = {k: np.asarray(v) for k, v in r["curve"].items()}
    eps, sig = _axial(r)
    k = int(np.argmax(sig))
    late = eps > 0.005
    imbalance = float(np.abs(c["top_stress"] - c["bottom_stress"])[late].mean() / sig[late].mean())
    inertial = RATE * D_MEAN * math.sqrt(r["s"] * RHO / sig[k]) if sig[k] > 0 else float("nan")
    work = math.pi * r["R"] ** 2 * r["H0"] * np.concatenate([[0.0], np.cumsum(0.5 * (c["top_stress"][1:] + c["top_stress"][:-1]) * np.diff(eps))])
    sel = (eps >= 0.01) & (work > 0)
    ratio = float((c["kinetic_energy"][sel] / work[sel]).max()) if sel.any() else float("nan")
    return {"inertial_number_at_peak": inertial, "max_ke_over_work": ratio, "platen_imbalance": imbalance}


def table(scalings=None) -> str:
    grid = np.linspace(0.0, FINAL, 301)[1:]
    base = {r["seed"]: r for r in _load(1.0)}
    if len(base) < 2:
        raise SystemExit("table: needs the unscaled runs (s = 1) of at least two seeds; run `... run 1` first")
    seeds = sorted(base)
    curves1 = {k: np.interp(grid, *_axial(base[k])) for k in seeds}
    st = np.array([curves1[k] for k in seeds])
    spread = st.max(axis=0) - st.min(axis=0)
    pk = np.array([_axial(base[k])[1].max() for k in seeds])
    pe = np.array([_axial(base[k])[0][np.argmax(_axial(base[k])[1])] for k in seeds])
    s1 = np.array([np.interp(0.01, *_axial(base[k])) for k in seeds])
    lines = [f"seeds {seeds}; scatter (s = 1): stress at 1 % {s1.min() / 1e6:.3f}-{s1.max() / 1e6:.3f} MPa (spread "
             f"{100 * np.ptp(s1) / s1.mean():.1f} % of the mean); max spread {spread.max() / 1e6:.3f} MPa, mean spread {spread.mean() / 1e6:.3f} MPa, "
             f"peak {pk.min() / 1e6:.3f}-{pk.max() / 1e6:.3f} MPa (spread {np.ptp(pk) / 1e6:.3f}), strain at peak "
             f"{100 * pe.min():.2f}-{100 * pe.max():.2f} % (spread {100 * np.ptp(pe):.2f} %)",
             "", "| s | dt [s] | wall [s] (3 seeds) | max dev. [MPa] | mean dev. [MPa] | bias [MPa] | peak change [MPa] | "
             "strain-at-peak change [%] | change at 1 % [%] | I at peak | max KE/W | platen imbalance | within scatter |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    all_s = sorted({float(p.name[len("bonded_scaling_s"):].split("_seed")[0]) for p in OUT.glob("bonded_scaling_s*_seed*.json")})
    for s in (scalings or all_s):
        rs = {r["seed"]: r for r in _load(s)}
        common = [k for k in seeds if k in rs]
        if not common:
            continue
        diff = np.array([np.interp(grid, *_axial(rs[k])) - curves1[k] for k in common])
        dev = np.abs(diff).max(axis=0)
        dpk = max(abs(_axial(rs[k])[1].max() - _axial(base[k])[1].max()) for k in common)
        dpe = max(abs(_axial(rs[k])[0][np.argmax(_axial(rs[k])[1])] - _axial(base[k])[0][np.argmax(_axial(base[k])[1])]) for k in common)
        ine = [inertia(rs[k]) for k in common]
        d1 = max(abs(np.interp(0.01, *_axial(rs[k])) / np.interp(0.01, *_axial(base[k])) - 1.0) for k in common)
        # the pointwise maximum (dev.max()) is shown but not used: the control s = 1.0001 fails it
        # (post-peak stress drops are chaotic and shift in strain under any perturbation)
        ok = s == 1.0 or (dev.mean() <= spread.mean() and dpk <= np.ptp(pk) and dpe <= np.ptp(pe) and d1 <= np.ptp(s1) / s1.mean())
        lines.append(f"| {s:g} | {rs[common[0]]['summary']['dt']:.3g} | {sum(rs[k]['wall_s'] for k in common):.0f} | {dev.max() / 1e6:.3f} | "
                     f"{dev.mean() / 1e6:.3f} | {diff.mean() / 1e6:+.3f} | {dpk / 1e6:.3f} | {100 * dpe:.2f} | {100 * d1:.2f} | "
                     f"{max(x['inertial_number_at_peak'] for x in ine):.2g} | {max(x['max_ke_over_work'] for x in ine):.2g} | "
                     f"{np.mean([x['platen_imbalance'] for x in ine]):.3f} | {'yes' if ok else 'no'}"
                     f"{'' if len(common) == len(seeds) else f' ({len(common)} seeds)'} |")
    return "\n".join(lines)


def figure(scalings=(1.0, 100.0, 1000.0)) -> Path:
    """bonded_scaling.png: axial stress against nominal strain, one panel per seed, one line per s;
    and, when the full-size benchmark curves are there (bonded_full_DPB07_kappa2_2_*.json), a
    panel with them."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    full = sorted(OUT.glob("bonded_full_DPB07_kappa2_2_*.json"))
    fig, axs = plt.subplots(1, len(SEEDS) + (1 if full else 0), figsize=(4 * (len(SEEDS) + (1 if full else 0)), 3.6), dpi=100)
    for ax, k in zip(axs, SEEDS):
        for s in scalings:
            if path(s, k).exists():
                e, sg = _axial(json.loads(path(s, k).read_text()))
                ax.plot(100 * e, sg / 1e6, lw=0.8, label=f"s = {s:g}")
        ax.set_title(f"0.03 x Table II, seed {k}")
        ax.set_xlabel("nominal axial strain [%]")
        ax.set_ylabel("axial stress [MPa]")
        ax.legend(fontsize=7)
    if full:
        ax = axs[-1]
        for f in full:
            r = json.loads(f.read_text())
            c = {q: np.asarray(v) for q, v in r["curve"].items()}
            ax.plot(100 * c["axial_strain"], 0.5 * (c["top_stress"] + c["bottom_stress"]) / 1e6, lw=0.8,
                    label=f"s = {r['result']['density_scaling']:g}")
        ax.set_title("full size (16,492 grains), seed 0")
        ax.set_xlabel("nominal axial strain [%]")
        ax.set_ylabel("axial stress [MPa]")
        ax.legend(fontsize=7)
    fig.tight_layout()
    out = OUT / "bonded_scaling.png"
    fig.savefig(out)
    plt.close(fig)
    return out


def fullsize(ref: str, others: list[str], strains=(0.0025, 0.005, 0.0075, 0.01, 0.015, 0.02)) -> str:
    """Markdown comparison of full-size curves written by ``benchmarks/bonded_oedometer.py
    --curve-out`` (section 6.3): the reference's mean platen stress at ``strains``, every other
    run's relative difference from it there and its mean absolute value over 0.5-2 %, the platen imbalance mean |top - bottom| / mean
    over 0.5-1 % and 1-2 %, and E_oed fitted over 0.5-2 %."""
    from grainpress.analysis.bonds import oedometric_modulus

    def load(f):
        r = json.loads(Path(f).read_text())
        eps, sig = _axial(r)
        return eps, sig, np.abs(np.asarray(r["curve"]["top_stress"]) - np.asarray(r["curve"]["bottom_stress"]))

    def row(name, e, sig, diff, cells):
        imb = [diff[(e > lo) & (e <= hi)].mean() / sig[(e > lo) & (e <= hi)].mean() for lo, hi in ((0.005, 0.01), (0.01, 0.02))]
        return (f"| {name} | " + " | ".join(cells) + f" | {100 * imb[0]:.2f} % / {100 * imb[1]:.2f} % | "
                f"{oedometric_modulus(e, sig, (0.005, 0.02)) / 1e6:.1f} |")

    e0, s0, d0 = load(ref)
    at0 = np.interp(strains, e0, s0)
    grid = np.linspace(0.005, 0.02, 151)
    g0 = np.interp(grid, e0, s0)
    lines = ["| run | " + " | ".join(f"{100 * x:g} %" for x in strains) + " | mean abs. difference 0.5-2 % "
             "| imbalance 0.5-1 % / 1-2 % | E_oed 0.5-2 % [MPa] |",
             "|---" * (len(strains) + 4) + "|",
             row(Path(ref).stem + " [MPa]", e0, s0, d0, [f"{v / 1e6:.3f}" for v in at0] + ["–"])]
    for f in others:
        e, sig, d = load(f)
        mean_abs = float(np.mean(np.abs(np.interp(grid, e, sig) / g0 - 1.0)))
        lines.append(row(Path(f).stem, e, sig, d, [f"{100 * (v / v0 - 1):+.2f} %" for v, v0 in zip(np.interp(strains, e, sig), at0)]
                         + [f"{100 * mean_abs:.2f} %"]))
    return "\n".join(lines)


if __name__ == "__main__":
    args = sys.argv[1:]
    if not args or args[0] not in ("run", "table", "figure", "fullsize"):
        raise SystemExit(__doc__)
    if args[0] == "fullsize":
        print(fullsize(args[1], args[2:]))
        raise SystemExit(0)
    if args[0] == "figure":
        print(figure())
        raise SystemExit(0)
    if args[0] == "run":
        for s in [float(x) for x in args[1:]] or [1.0, 10.0, 100.0]:
            for k in SEEDS:
                run(s, k)
    print(table())
