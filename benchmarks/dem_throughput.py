"""DEM throughput on a dense random periodic packing (the LAMMPS peer case).

Material and step as ../shared/peers/lammps/in.dense_random: mono spheres d = 3.74 mm,
density 1377 kg/m3, Cundall-Strack with history, kn = E R = 681e6 * 1.87e-3 N/m (YADE
FrictMat with E = 681 MPa), kt = 0.385 kn, friction 0.325, no damping, dt = 1e-6 s, skin
0.4 mm.  Preparation (untimed): random gas at solid fraction 0.25 in a periodic cube,
compressed isotropically by the cell to 0.62 with local damping; for N >= 1e5 the
prepared packing of a smaller cell is tiled periodically (2x2x2, or 4x4x4 for 1e6),
which leaves contacts and coordination as they are.  After ``--warmup`` untimed steps
(the packing is reloaded without its contact history and relaxes), timed: ``--steps`` steps of slow
compression along z (velocity gradient -0.05 1/s), forces only (``contact_sums`` off: no
energy or stress sums per pair, which LAMMPS' peer input does not compute either;
``--contact-sums`` times them too), one JSON line per (N, threads) with
n_particles, threads, particle_steps_per_s, ns_per_particle_step, contacts_per_particle,
rebuilds, peak_rss_mb, plus solid_fraction, seconds and the machine load.

    python benchmarks/dem_throughput.py                 # N = 1e3, 1e4, 1e5
    python benchmarks/dem_throughput.py --sizes 1000000 # add 1e6 (needs minutes)
    python benchmarks/dem_throughput.py --packing packing_N9261.dump   # LAMMPS' own packing

``--packing``: the packing LAMMPS prepares with ../shared/peers/lammps/in.dense_random_dump
(a dump with the box bounds and ``x y z radius`` columns), timed with the same protocol
(``--tile k`` repeats it k x k x k times), so that both codes run the very same case;
``--lammps-data FILE`` writes each timed packing for benchmarks/peers/in.dense_from_data, the
same protocol in LAMMPS (so LAMMPS can also run grainpress's packings).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import time

import numba
import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "src"))

from grainpress.dem.packing import place_random  # noqa: E402
from grainpress.dem.simulation import Simulation  # noqa: E402
from grainpress.dem.state import Material, Particles  # noqa: E402
from grainpress.dem.walls import PeriodicCell  # noqa: E402

D = 3.74e-3
R = D / 2
RHO = 1377.0
MATERIAL = dict(young=681e6, stiffness_ratio=0.385, friction=0.325)
SKIN = 0.4e-3
DT = 1e-6


def prepare(n: int, seed: int, phi0=0.25, phi1=0.62, steps=20000):
    """Dense periodic packing of n spheres: (positions, cell length)."""
    rng = np.random.default_rng(seed)
    vol = n * 4 / 3 * np.pi * R**3
    L0 = (vol / phi0) ** (1 / 3)
    pos = place_random(rng, np.full(n, R), np.zeros(3), np.full(3, L0), periodic=(True, True, True))
    p = Particles.create(pos, R, density=RHO)
    p.velocity[:] = rng.normal(0.0, 0.05, (n, 3))
    T = steps * 2 * DT
    rate = np.log(phi0 / phi1) / (3 * T)
    cell = PeriodicCell(size=np.full(3, L0), velocity_gradient=np.full(3, rate))
    sim = Simulation(p, [Material(**MATERIAL)], cell=cell, dt=2 * DT, skin=SKIN, local_damping=0.3)
    sim.run(steps)
    cell.velocity_gradient = np.zeros(3)
    sim.run(steps // 10)
    return p.position.copy(), float(cell.size[0])


def read_packing(path):
    """Positions and cubic cell length of a LAMMPS dump (``ITEM: BOX BOUNDS``, then ``ITEM:
    ATOMS x y z radius``) or of a data file written by :func:`write_lammps_data`; every
    radius must be the benchmark's."""
    with open(path) as f:
        lines = f.read().splitlines()
    if lines and lines[0].startswith("ITEM:"):
        b = lines.index(next(ln for ln in lines if ln.startswith("ITEM: BOX BOUNDS")))
        bounds = np.array([[float(v) for v in lines[b + 1 + k].split()[:2]] for k in range(3)])
        a = lines.index(next(ln for ln in lines if ln.startswith("ITEM: ATOMS")))
        cols = lines[a].split()[2:]
        data = np.loadtxt(lines[a + 1:], ndmin=2)
        xyz, radius = data[:, [cols.index(c) for c in ("x", "y", "z")]], data[:, cols.index("radius")]
    else:
        bounds = np.array([[float(v) for v in next(ln for ln in lines if ln.endswith(f"{ax}lo {ax}hi")).split()[:2]] for ax in "xyz"])
        a = lines.index(next(ln for ln in lines if ln.startswith("Atoms")))
        data = np.loadtxt(lines[a + 2:], ndmin=2)
        xyz, radius = data[:, 4:7], 0.5 * data[:, 2]
    size = bounds[:, 1] - bounds[:, 0]
    if not np.allclose(size, size[0], rtol=1e-9) or not np.allclose(radius, R, rtol=1e-6):
        raise SystemExit(f"{path}: expected a cubic box of spheres of radius {R} m")
    pos = xyz - bounds[:, 0]
    return pos - size * np.floor(pos / size), float(size[0])


def write_lammps_data(path, pos, L):
    """The packing as a LAMMPS data file (atom_style sphere: id type diameter density x y z)
    for benchmarks/peers/in.dense_from_data."""
    n = pos.shape[0]
    rows = np.column_stack([np.arange(1, n + 1), np.ones(n), np.full(n, D), np.full(n, RHO), pos])
    with open(path, "w") as f:
        f.write(f"grainpress dem_throughput packing\n\n{n} atoms\n1 atom types\n\n")
        for ax in "xyz":
            f.write(f"0.0 {L!r} {ax}lo {ax}hi\n")
        f.write("\nAtoms # sphere\n\n")
        np.savetxt(f, rows, fmt=["%d", "%d", "%.17g", "%.17g", "%.17g", "%.17g", "%.17g"])


def tile(pos, L, k):
    shifts = np.array([(i, j, l) for i in range(k) for j in range(k) for l in range(k)], float) * L
    return (pos[None, :, :] + shifts[:, None, :]).reshape(-1, 3), L * k


def timed(pos, L, steps, threads, warmup, sums=False):
    numba.set_num_threads(threads)
    n = pos.shape[0]
    p = Particles.create(pos, R, density=RHO)
    cell = PeriodicCell(size=np.full(3, L), velocity_gradient=(0.0, 0.0, -0.05))
    sim = Simulation(p, [Material(**MATERIAL)], cell=cell, dt=DT, skin=SKIN)
    sim.threads = threads  # also below the automatic one-thread threshold
    sim.contact_sums = sums
    sim.run(warmup)  # compile, first rebuild, and the release of the loaded packing (untimed)
    r0 = sim.rebuilds
    t0 = time.perf_counter()
    sim.run(steps)
    sec = time.perf_counter() - t0
    phi = n * 4 / 3 * np.pi * R**3 / cell.volume
    return {
        "n_particles": n, "threads": threads, "steps": steps, "seconds": round(sec, 3),
        "particle_steps_per_s": round(n * steps / sec),
        "ns_per_particle_step": round(1e9 * sec / (n * steps), 2),
        "contacts_per_particle": round(sim.coordination(), 3),
        "rebuilds": sim.rebuilds - r0, "solid_fraction": round(phi, 4), "contact_sums": sums,
        "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),  # process peak so far
        "load_avg_1min": os.getloadavg()[0],
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="*", default=[1000, 10000, 100000])
    ap.add_argument("--steps", type=int, default=0, help="timed steps (default: about 2e8 particle-steps / N, 200..4000)")
    ap.add_argument("--threads", type=int, nargs="*", default=None, help="default: 1 and all cores")
    ap.add_argument("--prep-steps", type=int, default=20000)
    ap.add_argument("--warmup", type=int, default=300, help="untimed steps before timing: the packing is loaded without its contact history, "
                    "so the first steps relax it (more rebuilds); timing starts in the steady slow compression")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--contact-sums", action="store_true", help="also sum energies and stress per pair every step")
    ap.add_argument("--packing", help="time this packing (LAMMPS dump, or a --lammps-data file) instead of --sizes")
    ap.add_argument("--tile", type=int, default=1, help="with --packing: repeat it k x k x k times")
    ap.add_argument("--lammps-data", help="also write each timed packing as a LAMMPS data file (FILE, with _N<n> "
                    "before its extension) for benchmarks/peers/in.dense_from_data")
    args = ap.parse_args(argv)
    threads = args.threads or sorted({1, numba.config.NUMBA_NUM_THREADS})
    def data_out(pos, L):
        if args.lammps_data:
            root, ext = os.path.splitext(args.lammps_data)
            write_lammps_data(f"{root}_N{pos.shape[0]}{ext}", pos, L)

    if args.packing:
        pos, L = tile(*read_packing(args.packing), args.tile)
        data_out(pos, L)
        steps = args.steps or int(min(4000, max(200, 2e8 / pos.shape[0])))
        for t in threads:
            print(json.dumps(timed(pos, L, steps, t, args.warmup, args.contact_sums) | {"packing": args.packing}), flush=True)
        return
    base_cache: dict[int, tuple[np.ndarray, float]] = {}
    for n in args.sizes:
        k = 1 if n <= 20000 else (2 if n <= 200000 else 4)
        nb = int(round(n / k**3))
        if nb not in base_cache:
            numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
            base_cache[nb] = prepare(nb, args.seed, steps=args.prep_steps)
        pos, L = tile(*base_cache[nb], k) if k > 1 else base_cache[nb]
        data_out(pos, L)
        steps = args.steps or int(min(4000, max(200, 2e8 / n)))
        for t in threads:
            print(json.dumps(timed(pos, L, steps, t, args.warmup, args.contact_sums)), flush=True)


if __name__ == "__main__":
    main()
