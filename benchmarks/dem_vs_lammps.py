"""grainpress beside LAMMPS on the very same packing and protocol, run alternately.

For each packing (a LAMMPS dump of ../shared/peers/lammps/in.dense_random_dump, or one that
benchmarks/dem_throughput.py prepares with ``--sizes``), ``--repeats`` rounds of: LAMMPS
(benchmarks/peers/in.dense_from_data: the packing without contact history, 300 untimed
steps, then ``--steps`` timed steps of slow compression along z) on 1 and, with
``--lammps-ranks 2``, 2 MPI ranks; grainpress (dem_throughput.py, forces only, 1 and all
threads) with the same steps.  Alternating them puts both codes in the same speed window of
a machine whose speed drifts by 10-20 % from minute to minute.  One JSON line per run:
``code``, ``n_particles``, ``threads`` (MPI ranks for LAMMPS), ``particle_steps_per_s``,
``contacts_per_particle`` (grainpress; LAMMPS prints c_zc in its log), ``round``.

    lmp -var N 9261 -in ../shared/peers/lammps/in.dense_random_dump -log none -screen none
    python benchmarks/dem_vs_lammps.py --packing packing_N9261.dump --repeats 2
    python benchmarks/dem_vs_lammps.py --sizes 10000 100000 --steps 2000
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))


def lammps(data, steps, ranks, workdir):
    log = os.path.join(workdir, "log.lammps")
    cmd = ["lmp", "-var", "data", data, "-var", "steps", str(steps), "-in", os.path.join(HERE, "peers", "in.dense_from_data"),
           "-log", log, "-screen", "none"]
    if ranks > 1:
        cmd = ["mpirun", "--allow-run-as-root", "-np", str(ranks)] + cmd
    subprocess.run(cmd, check=True, cwd=workdir)
    text = open(log).read()
    loops = re.findall(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms", text)
    sec, _, nsteps, n = loops[-1]
    zc = re.findall(r"^\s*\d+\s+\d+\s+\S+\s+\S+\s+(\S+)\s*$", text, re.M)
    return {"code": "lammps", "n_particles": int(n), "threads": ranks, "steps": int(nsteps), "seconds": float(sec),
            "particle_steps_per_s": round(int(n) * int(nsteps) / float(sec)),
            "contacts_per_particle": float(zc[-1]) if zc else None}


def grainpress(source, steps, threads):
    cmd = [sys.executable, os.path.join(HERE, "dem_throughput.py"), "--steps", str(steps), "--threads", *map(str, threads)] + source
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    return [json.loads(ln) | {"code": "grainpress"} for ln in out.splitlines() if ln.startswith("{")]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--packing", nargs="*", default=[], help="LAMMPS dumps (x y z radius) to time")
    ap.add_argument("--sizes", type=int, nargs="*", default=[], help="grainpress-prepared packings of these sizes")
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--threads", type=int, nargs="*", default=[1, 2], help="grainpress threads")
    ap.add_argument("--lammps-ranks", type=int, nargs="*", default=[1])
    args = ap.parse_args(argv)
    if shutil.which("lmp") is None:
        raise SystemExit("lmp: LAMMPS is not installed (apt-get install lammps)")
    with tempfile.TemporaryDirectory() as work:
        cases = []  # one data file per packing, written by a short grainpress run; both codes then read it
        for i, src in enumerate([["--packing", d] for d in args.packing] + [["--sizes", str(n)] for n in args.sizes]):
            grainpress(src + ["--lammps-data", os.path.join(work, f"c{i}.data")], 10, [1])
            cases.append(os.path.join(work, next(f for f in os.listdir(work) if f.startswith(f"c{i}_N"))))
        for r in range(args.repeats):
            for data in cases:
                for ranks in args.lammps_ranks:
                    print(json.dumps(lammps(data, args.steps, ranks, work) | {"round": r}), flush=True)
                for line in grainpress(["--packing", data], args.steps, args.threads):
                    print(json.dumps(line | {"round": r}), flush=True)

if __name__ == "__main__":
    main()
