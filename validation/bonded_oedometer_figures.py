"""Figures and numbers of validation/bonded_oedometer.md: the appendix's two-particle
validation of the damage parallel bond (Table III: phi_p = 1 m, rho = 2650 kg/m3,
kbar_n = 1e6 kN/m3 = 1e9 Pa/m, kbar_s/kbar_n = 1, sigma_0 = tau_0 = 1 kPa, xi2 = 10, the
bond radius equal to the particle radius (lambda = 1: N~_0 = xi2 sigma_0 pi R^2 = 7.85 kN
as the appendix states), the bond never deleted).  The left ball is fixed and the right
one is driven towards it at a constant velocity (displacement control, so the softening
branch is followed; the appendix applies a force ramp, which cannot follow softening
statically).  Run: PYTHONPATH=src python validation/bonded_oedometer_figures.py"""

import json
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from grainpress.analysis.bonds import oedometric_modulus
from grainpress.dem import Material, Particles
from grainpress.dem.bonds import BondParams, bonded_simulation, neal_threshold

OUT = Path(__file__).parent / "figures"
R = 0.5
KN = 1e9
S0 = 1e3
XI2 = 10.0


def run(omega, steps=4000, u_end=6e-5):
    p = Particles.create([[0, 0, 0], [2 * R, 0, 0]], R, density=2650.0, flags=[1, 2])
    pr = BondParams(model="dpb", radius_factor=1.0, kn=KN, ks=KN, sigma0=S0, tau0=S0, omega=omega, xi2=XI2, contact_bond=False,
                    breakable=False)
    sim, b = bonded_simulation(p, [Material(kn=1e9, ks=1e9, friction=0.5)], pr, gap=1e-9)
    v = u_end / (steps * sim.dt)
    sim.particles.velocity[1, 0] = -v
    A = math.pi * R**2
    rows = []
    for _ in range(steps):
        sim.run(1)
        D = b.damage[0]
        N = (1 - D) * b.fn[0]
        chi = (1 - D) ** omega
        g = neal_threshold(N, 0.0, 0.0, XI2 * S0 * A * chi, S0 * A * chi, S0 * A * R / 4 * chi, pr.xi1)
        rows.append((sim.step * v * sim.dt, N, D, XI2 * S0 * A * chi, g))
    return np.array(rows)


def main():
    OUT.mkdir(exist_ok=True)
    res = {w: run(w) for w in (0.3, 0.6, 0.8)}
    A = math.pi * R**2
    n0 = XI2 * S0 * A
    u0 = n0 / (KN * A)
    fig, ax = plt.subplots(2, 2, figsize=(10, 7), dpi=100)
    for w, r in res.items():
        ax[0, 0].plot(r[:, 0] * 1e6, r[:, 4], label=f"omega = {w}")
        ax[0, 1].plot(r[:, 0] * 1e6, r[:, 2], label=f"omega = {w}")
        ax[1, 0].plot(r[:, 0] * 1e6, r[:, 3] / 1e3, label=f"omega = {w}")
        ax[1, 1].plot(r[:, 0] * 1e6, r[:, 1] / 1e3, label=f"omega = {w}")
        uu = np.linspace(u0, r[-1, 0], 50)
        ax[1, 1].plot(uu * 1e6, KN * A * uu * (u0 / uu) ** (1 / (1 - w)) / 1e3, "k:", lw=0.8)
    ax[0, 0].set_ylabel("threshold g [-]")
    ax[0, 1].set_ylabel("damage D [-]")
    ax[1, 0].set_ylabel("N~_0 (1-D)^omega [kN]")
    ax[1, 1].set_ylabel("normal force N [kN]  (dotted: closed form)")
    for a in ax.ravel():
        a.set_xlabel("normal displacement U_n [um]")
        a.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(OUT / "bonded_two_particle.png")
    plt.close(fig)
    summary = {"onset_force_expected_kN": n0 / 1e3, "onset_displacement_expected_m": u0}
    for w, r in res.items():
        dam = r[:, 2] > 0
        k = int(np.argmax(dam))
        summary[f"omega_{w}"] = {"onset_displacement_m": float(r[k, 0]), "force_at_onset_kN": float(r[k - 1, 1] / 1e3),
                                 "max_abs_g_during_damage": float(np.abs(r[dam, 4]).max()), "D_end": float(r[-1, 2]),
                                 "N_end_kN": float(r[-1, 1] / 1e3)}
    print(json.dumps(summary, indent=1))


def study():
    """Curves of the down-scaled runs of validation/bonded_study_runs.py (if present):
    Fig. 13 (omega) and Fig. 7 (local against viscous damping), with peaks and drops."""
    runs = {}
    for f in sorted(OUT.glob("bonded_*.json")):
        d = json.loads(f.read_text())
        runs[d["name"]] = d
    if not runs:
        return
    table = {}
    for name, d in runs.items():
        c = d["curve"]
        e = np.array(c["axial_strain"])
        s = 0.5 * (np.array(c["top_stress"]) + np.array(c["bottom_stress"]))
        k = int(np.argmax(s))
        # largest drop: max over i of (running max up to i - s_i), relative to the peak
        run_max = np.maximum.accumulate(s)
        drop = float((run_max - s).max())
        # first peak: the running maximum where the stress first falls 10 % below it
        fall = np.flatnonzero(s < 0.9 * run_max)
        j = int(np.argmax(s[:fall[0]])) if fall.size else k
        table[name] = {"first_peak_mpa": s[j] / 1e6, "strain_at_first_peak": float(e[j]),
                       "max_mpa": s[k] / 1e6, "strain_at_max": float(e[k]), "largest_drop_mpa": drop / 1e6,
                       "E_oed_mpa": oedometric_modulus(e, s, (0.0, 0.5 * float(e[j]))) / 1e6, "broken": d["summary"]["broken_bonds"],
                       "damaged": d["summary"]["damaged_bonds"], "n_bonds": d["summary"]["n_bonds"],
                       "n_macro": d["summary"]["n_macro"], "wall_s": d["wall_s"],
                       "band_angle_deg": d["summary"].get("band_angle_deg"), "band_thickness_macro_voids": d["summary"].get("band_thickness_macro_voids")}
    groups = {"bonded_study_omega.png": [n for n in runs if n.startswith("dpb")],
              "bonded_study_damping.png": [n for n in runs if n.startswith("spb")]}
    for fname, names in groups.items():
        if not names:
            continue
        fig, ax = plt.subplots(figsize=(6.5, 4.5), dpi=100)
        for n in names:
            c = runs[n]["curve"]
            s = 0.5 * (np.array(c["top_stress"]) + np.array(c["bottom_stress"]))
            ax.plot(np.array(c["axial_strain"]) * 100, s / 1e6, label=n)
        ax.set_xlabel("nominal axial strain dz/H0 [%]")
        ax.set_ylabel("axial stress [MPa]")
        ax.legend()
        fig.tight_layout()
        fig.savefig(OUT / fname)
        plt.close(fig)
    print(json.dumps(table, indent=1, default=str))


if __name__ == "__main__":
    main()
    study()
