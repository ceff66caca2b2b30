"""FEM engine issue 19, point 1: does the per-body solver change the physics?

Compares the bottom-wall stress against the packing fraction of the 100-disk runs of
``scenarios/neohookean/engine_check/`` (the same packing, mesh, contact and loading):

* ``reference-100``: lumped mass, real masses, alpha = 35 1/s only, the lumped stable step;
* ``sms-100``: selective mass scaling at a fixed 8 us step, alpha only (isolates the added mass);
* ``sms-beta-100``: the same with beta = 1e-4 s (against sms-100: what beta changes).

The criterion of the issue: the same bottom-wall stress within 2 % from Phi_J + 0.02 on.
Phi_J is where the bottom-wall stress first exceeds 1e-3 E (the jamming threshold of
validation/neohookean_compaction.md).  The stress is averaged in bins of 0.005 in Phi
(the loading is dynamic at 0.035 m/s: the wall force rings), and each bin's relative
difference is reported.  Usage::

    python validation/fem_engine_check.py runs/engine-check [--out validation/figures/fem_engine_check]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from grainpress.io import load_series

RUNS = ("reference-100", "sms-100", "sms-beta-100")
PAIRS = (("reference-100", "sms-100", "added mass (SMS at 8 us) against the lumped reference"),
         ("sms-100", "sms-beta-100", "beta = 1e-4 s against alpha only (both SMS)"),
         ("reference-100", "sms-beta-100", "the paper's dynamics against the lumped reference"))
YOUNG = 4.485e5
BIN = 0.005


def loading_curve(run: Path) -> tuple[np.ndarray, np.ndarray]:
    s = load_series(run)
    phi, sig = s["packing_fraction"], s["bottom_stress"]
    keep = s["stage"] < 0.5 if "stage" in s else np.ones(phi.size, bool)
    return phi[keep], sig[keep]


def jamming(phi: np.ndarray, sig: np.ndarray) -> float:
    above = np.nonzero(sig > 1e-3 * YOUNG)[0]
    return float(phi[above[0]]) if above.size else float("nan")


def binned(phi, sig, lo, hi):
    edges = np.arange(lo, hi + 1e-12, BIN)
    idx = np.digitize(phi, edges) - 1
    return edges, np.array([sig[idx == k].mean() if np.any(idx == k) else np.nan for k in range(edges.size - 1)])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", type=Path)
    ap.add_argument("--out", type=Path, default=Path("validation/figures/fem_engine_check"))
    a = ap.parse_args()
    curves, meta = {}, {}
    for name in RUNS:
        d = a.runs / name
        if (d / "summary.json").exists():
            curves[name] = loading_curve(d)
            summ = json.loads((d / "summary.json").read_text())
            md = json.loads((d / "metadata.json").read_text())
            meta[name] = {"phi_j": jamming(*curves[name]), "steps": summ["steps"],
                          "wall_time_s": md.get("wall_time_s"), "final_packing_fraction": summ["final_packing_fraction"],
                          "energy_balance_error_rel": summ["energy_balance_error"] / summ["energy_external"],
                          "energy_damping_j_per_m": summ["energy_damping"],
                          "energy_frictional_j_per_m": summ["energy_frictional"],
                          **{k: summ[k] for k in ("sms_eta_min", "sms_eta_max", "sms_lowest_mode_shift") if k in summ}}
    out = {"runs": meta, "bin": BIN, "criterion": "bottom-wall stress within 2 % from Phi_J + 0.02", "pairs": []}
    for ra, rb, what in PAIRS:
        if ra not in curves or rb not in curves:
            continue
        lo = max(meta[ra]["phi_j"], meta[rb]["phi_j"]) + 0.02
        hi = min(curves[ra][0].max(), curves[rb][0].max())
        edges, sa = binned(*curves[ra], lo, hi)
        _, sb = binned(*curves[rb], lo, hi)
        rel = sb / sa - 1.0
        ok = np.isfinite(rel)
        out["pairs"].append({"a": ra, "b": rb, "what": what, "from_phi": lo, "to_phi": hi,
                             "max_abs_rel_diff": float(np.nanmax(np.abs(rel))),
                             "mean_rel_diff": float(np.nanmean(rel)),
                             "phi_j_a": meta[ra]["phi_j"], "phi_j_b": meta[rb]["phi_j"],
                             "bins": [[float(edges[k]), float(sa[k]), float(sb[k]), float(rel[k])]
                                      for k in np.nonzero(ok)[0]]})
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.with_suffix(".json").write_text(json.dumps(out, indent=1) + "\n")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(10, 4))
    for name, (phi, sig) in curves.items():
        ax.plot(phi, sig / YOUNG, lw=0.8, label=name)
    ax.set_yscale("log")
    ax.set_ylim(1e-4, None)
    ax.set_xlabel("packing fraction")
    ax.set_ylabel("bottom-wall stress / E")
    ax.legend(fontsize=8)
    for p in out["pairs"]:
        b = np.array(p["bins"])
        bx.plot(b[:, 0] + BIN / 2, 100 * b[:, 3], "o-", ms=3, label=f"{p['b']} / {p['a']}")
    bx.axhspan(-2, 2, color="0.9")
    bx.set_xlabel("packing fraction (bins of 0.005, from Phi_J + 0.02)")
    bx.set_ylabel("relative difference [%]")
    bx.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(a.out.with_suffix(".png"), dpi=120)
    for p in out["pairs"]:
        print(f"{p['b']} vs {p['a']}: max |diff| {100 * p['max_abs_rel_diff']:.2f} %, mean {100 * p['mean_rel_diff']:+.2f} %"
              f" over Phi {p['from_phi']:.3f}-{p['to_phi']:.3f}")
    print(json.dumps(meta, indent=1))


if __name__ == "__main__":
    main()
