"""Figures of validation/coke_triaxial.md from the recorded rows and probe results.

    python benchmarks/coke_s1_triaxial.py --keep-saves --rows s1_rows.npz
    python benchmarks/coke_s1_triaxial.py --scenario scenarios/coke/s2_triaxial.toml --rows s2_rows.npz
    python validation/coke_triaxial_figures.py --s1 s1_rows.npz --s2 s2_rows.npz --probes probes_A.json probes_B.json ...
"""

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

OUT = Path(__file__).parent / "figures"


def shear(rows):
    r = dict(np.load(rows))
    sel = r["stage"] >= 1
    return {k: v[sel] for k, v in r.items()}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--s1")
    ap.add_argument("--s2")
    ap.add_argument("--probes", nargs="*", default=[])
    ap.add_argument("--labels", nargs="*", default=[])
    a = ap.parse_args()
    OUT.mkdir(exist_ok=True)
    fig, ax = plt.subplots(1, 2, figsize=(10, 4), dpi=100)
    for f, name, pk in ((a.s1, "S1 (100 kPa)", 203), (a.s2, "S2 (250 kPa)", 511)):
        if not f:
            continue
        r = shear(f)
        line, = ax[0].plot(r["eps_z"], r["sigma_z"] / 1e3, label=f"grainpress {name}")
        ax[0].axhline(pk, color=line.get_color(), ls="--", lw=0.8, label=f"paper peak {pk} kPa")
        ax[1].plot(r["eps_z"], r["eps_v"], label=f"grainpress {name}")
    ax[0].set_xlabel("axial strain [-]")
    ax[0].set_ylabel("axial stress [kPa]")
    ax[1].set_xlabel("axial strain [-]")
    ax[1].set_ylabel("volumetric strain (compression +) [-]")
    for x in ax:
        x.grid(alpha=0.3)
        x.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(OUT / "coke_stress_strain.png")
    plt.close(fig)
    if a.s1:
        r = shear(a.s1)
        fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
        m = r["kinetic_energy"] > 0
        ax.semilogy(r["eps_z"][m], r["kinetic_energy"][m])
        ax.set_xlabel("axial strain [-]")
        ax.set_ylabel("kinetic energy [J] (masses x100)")
        ax.set_title("S1: kinetic energy during shear")
        ax.grid(alpha=0.3)
        fig.tight_layout()
        fig.savefig(OUT / "coke_kinetic_energy.png")
        plt.close(fig)
    if a.probes:
        fig, axs = plt.subplots(1, len(a.probes), subplot_kw={"projection": "polar"}, figsize=(4 * len(a.probes), 4.3), dpi=100)
        axs = np.atleast_1d(axs)
        for x, f, lab in zip(axs, a.probes, a.labels or a.probes):
            p = json.load(open(f))
            al = np.radians(np.array(p["alpha_deg"] + p["alpha_deg"][:1]))
            for key, name in (("raw_second_order_work", "response incl. creep"), ("second_order_work", "creep subtracted")):
                if key in p:
                    w = np.array(p[key] + p[key][:1])
                    x.plot(al, w + 1.0, "o-", ms=3, label=name)
            x.plot(np.linspace(0, 2 * np.pi, 100), np.ones(100), "k--", lw=0.8)
            x.set_rlim(0, 2)
            x.set_yticklabels([])
            x.set_title(f"{lab}\n(radius = d2W + 1; dashed: d2W = 0)", fontsize=9)
            x.legend(fontsize=7, loc="lower left", bbox_to_anchor=(-0.15, -0.2))
        fig.tight_layout()
        fig.savefig(OUT / "coke_second_order_work.png")
        plt.close(fig)

if __name__ == "__main__":
    main()
