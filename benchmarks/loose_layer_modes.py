"""Mode diagram of the loose-layer model: drop height x initial bulk density.

Runs a grid of drop tests with the numba sweep kernel (grainpress.layer.sweep, checked
against solve_ivp in tests/layer/test_layer_sweep.py) and prints one JSON line:
what, material, runs, wall_s (kernel time, compiled), compile_s (first call, includes
numba compilation or cache load), runs_per_s and the count of each mode.

    PYTHONPATH=src python benchmarks/loose_layer_modes.py [--n 100] [--material ash]
        [--layer-height 0.1] [--relaxation-time 2e-4] [--figure PATH]
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

from grainpress.layer.materials import material
from grainpress.layer.sweep import MODE_NAMES, simulate_modes


def mode_grid(mat, layer_height, relaxation_time, n_h, n_tau, h_min=0.002, h_max=0.32, gravity=9.81):
    """(drop heights, bulk densities, result dict) on an n_h x n_tau grid (the paper's h range)."""
    drop = np.geomspace(h_min, h_max, n_h)
    tau = np.linspace(mat.tau_min, mat.tau_max, n_tau)
    hh, tt = np.meshgrid(drop, tau, indexing="ij")
    out = simulate_modes(mat, layer_height, 1.0 - tt, np.sqrt(2.0 * gravity * hh), relaxation_time=relaxation_time)
    return drop, tau, out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100, help="grid points per axis (runs = n^2)")
    ap.add_argument("--material", default="ash")
    ap.add_argument("--layer-height", type=float, default=0.1)
    ap.add_argument("--relaxation-time", type=float, default=2e-4)
    ap.add_argument("--figure", default=None, help="write the mode diagram PNG here")
    args = ap.parse_args(argv)
    mat = material(args.material)
    t0 = time.perf_counter()
    mode_grid(mat, args.layer_height, args.relaxation_time, 2, 2)  # compile or load the numba cache
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    drop, tau, out = mode_grid(mat, args.layer_height, args.relaxation_time, args.n, args.n)
    wall = time.perf_counter() - t0
    runs = int(out["mode"].size)
    counts = {name: int(np.sum(out["mode"] == k)) for k, name in enumerate(MODE_NAMES)}
    counts["overdamped"] = int(np.sum(out["mode"] == -1))
    print(json.dumps({
        "what": "loose_layer_modes", "material": args.material, "layer_height_m": args.layer_height,
        "relaxation_time_s": args.relaxation_time, "runs": runs, "wall_s": round(wall, 4),
        "compile_s": round(compile_s, 3), "runs_per_s": round(runs / wall, 1), "modes": counts,
    }))
    if args.figure:
        from grainpress.layer.figures import plot_mode_diagram
        from grainpress.layer.model import LayerParameters, critical_velocity_critical_density, critical_velocity_elastic

        def drop_for(fn):
            h = []
            for t in tau:
                p = LayerParameters(height=args.layer_height, porosity=1 - t, particle_density=mat.particle_density,
                                    alpha1=mat.alpha1, alpha2=mat.alpha2, tau_b=mat.tau_b, tau_cr=mat.tau_cr,
                                    tau_max=mat.tau_max, relaxation_time=args.relaxation_time, impact_velocity=1.0)
                v = fn(p)
                h.append(v * v / (2 * 9.81) if math.isfinite(v) and v > 0 else math.nan)
            return np.array(h)

        plot_mode_diagram(drop, tau, out["mode"], mat.tau_b, mat.tau_cr, args.figure,
                          title=f"{args.material}, H0 = {args.layer_height} m, tau_v = {args.relaxation_time} s",
                          h_elastic=drop_for(critical_velocity_elastic), h_critical=drop_for(critical_velocity_critical_density))


if __name__ == "__main__":
    main()
