"""RVE size study of the coke study (section 3.1.2, Figs. 7 and 8, eq. 18) from a campaign.

    grainpress sweep scenarios/coke/rve_campaign.toml --workers 1
    python validation/coke_rve_figure.py [runs/coke-rve] [--json table.json]

Reads every complete run directory of the campaign output, prints the table per size
(markdown) and writes validation/figures/coke_rve.png: (a) the mean axial stress of the
repeats with +- one standard deviation (the analogue of Fig. 7), (b) the eq. 18 error
parameter against D0/dp beside the paper's three values (Fig. 8 and its text).
"""

import argparse
import json
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from grainpress.analysis.rve import read_rve_runs, rve_size_table  # noqa: E402

HERE = Path(__file__).parent
OUT = HERE / "figures" / "coke_rve.png"
# section 3.1.2: N -> (D0/dp, error %)
PAPER = {2000: (12.27, 4.9), 3000: (14.023, 3.9), 4000: (15.41, 3.28)}


def power_law(n, err):
    """Least-squares exponent a of err = c N^-a over the sizes given."""
    m = np.isfinite(err)
    if m.sum() < 2:
        return float("nan")
    return float(-np.polyfit(np.log(n[m]), np.log(err[m]), 1)[0])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("output", nargs="?", default=str(HERE.parent / "runs" / "coke-rve"))
    ap.add_argument("--n-points", type=int, default=200)
    ap.add_argument("--json", help="also write the table (without the curves) here")
    a = ap.parse_args()
    got = read_rve_runs(a.output)
    table = rve_size_table(got["runs"], n_points=a.n_points)
    tq = rve_size_table(read_rve_runs(a.output, stress="q")["runs"], n_points=a.n_points)
    coarse = rve_size_table(got["runs"], n_points=max(2, a.n_points // 4))
    print("| N | D0/dp | seeds | initial porosity | mean peak sigma_3 [kPa] (std) | error eq. 18, sigma_3 [%] "
          "(at eps_3) | error, q [%] | error, 1/4 grid [%] | wall per run [s] | paper D0/dp | paper error [%] |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    rows = []
    for row, rq, rc in zip(table, tq, coarse):
        n = row["n_particles"]
        por = np.mean([r["initial_porosity"] for r in got["runs"] if r["n_particles"] == n])
        pd, pe = PAPER.get(n, (None, None))
        print(f"| {n} | {row['d0_over_dp']:.2f} | {row['repeats']} | {por:.3f} | {row['peak_mean_pa'] / 1e3:.1f} "
              f"({row['peak_std_pa'] / 1e3:.1f}) | {row['error_percent']:.2f} ({row['strain_at_max_std']:.3f}) | "
              f"{rq['error_percent']:.2f} | {rc['error_percent']:.2f} | {row['wall_time_mean_s']:.0f} | "
              f"{'' if pd is None else pd} | {'' if pe is None else pe} |")
        rows.append({k: v for k, v in row.items() if k not in ("grid", "mean", "std")}
                    | {"error_percent_q": rq["error_percent"], "error_percent_quarter_grid": rc["error_percent"],
                       "initial_porosity": float(por)})
    n = np.array([r["n_particles"] for r in table], float)
    err = np.array([r["error_percent"] for r in table])
    big = n >= 1000
    print(f"\nerror ~ N^-a: a = {power_law(n, err):.2f} (all sizes), {power_law(n[big], err[big]):.2f} (N >= 1000); "
          f"paper (2000-4000): {power_law(np.array([2000, 3000, 4000.]), np.array([4.9, 3.9, 3.28])):.2f}")
    if got["incomplete"]:
        print(f"not complete: {got['incomplete']}")
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1) + "\n")

    fig, ax = plt.subplots(1, 2, figsize=(11, 4.3), dpi=100)
    cmap = plt.get_cmap("viridis")
    for k, row in enumerate(table):
        if row["grid"] is None:
            continue
        c = cmap(k / max(1, len(table) - 1))
        ax[0].plot(row["grid"], row["mean"] / 1e3, color=c, lw=1.2,
                   label=f"{row['n_particles']} ({row['repeats']} seeds)")
        ax[0].fill_between(row["grid"], (row["mean"] - row["std"]) / 1e3, (row["mean"] + row["std"]) / 1e3,
                           color=c, alpha=0.15, lw=0)
    ax[0].set_xlabel(r"axial strain $\epsilon_3$ [-]")
    ax[0].set_ylabel(r"mean axial stress $\sigma_3$ [kPa] ($\pm$ 1 std)")
    ax[0].set_title("(a) periodic RVEs, 100 kPa, 0.05 1/s (cf. Fig. 7)")
    ax[0].grid(True, alpha=0.3)
    ax[0].legend(fontsize=7, title="particles", title_fontsize=7)
    d = np.array([r["d0_over_dp"] for r in table])
    ax[1].plot(d, err, "o-", label=r"grainpress, $\sigma_3$ (eq. 18)")
    eq = np.array([r["error_percent"] for r in tq])
    ax[1].plot(d, eq, "s--", ms=4, alpha=0.6, label=r"grainpress, $q=\sigma_3-\sigma_1$")
    for row, x, y in zip(table, d, err):
        if math.isfinite(y):
            ax[1].annotate(str(row["n_particles"]), (x, y), textcoords="offset points", xytext=(4, 4), fontsize=7)
    pd = np.array([v[0] for v in PAPER.values()])
    pe = np.array([v[1] for v in PAPER.values()])
    ax[1].plot(pd, pe, "k^", ms=7, label="paper (text of 3.1.2)")
    ax[1].axvline(7, color="grey", ls=":", lw=1)
    ax[1].text(7.1, ax[1].get_ylim()[1] * 0.95, "7 d (band width)", fontsize=7, va="top", color="grey")
    ax[1].set_xlabel(r"$D_0/d_p$ [-]")
    ax[1].set_ylabel("error parameter [%]")
    ax[1].set_title("(b) eq. 18 vs D0/dp (cf. Fig. 8)")
    ax[1].grid(True, alpha=0.3)
    ax[1].legend(fontsize=7)
    fig.tight_layout()
    OUT.parent.mkdir(exist_ok=True)
    fig.savefig(OUT)
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
