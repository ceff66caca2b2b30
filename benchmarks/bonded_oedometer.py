"""Benchmark: test DPB07 kappa2_2 of Table II (bonded study) - DPB, omega 0.6, porosity 0.7,
macro-voids 2.5 mm, nominal strain rate 2.75/s to 30 % nominal axial strain, no damping.

Full size: 16,492 micro-particles and the paper's 2,244 macro-voids (Table II; the
count rule of section 2.1 is not re-run at full size).  ``--scale s`` multiplies the
grain count by s (quick reduced run; the macro-void count then follows section 2.1's rule), ``--final-strain`` shortens the test, ``--density-scaling``
is the only quasi-static acceleration offered (off by default).  Prints one JSON line:
wall_s, n_particles, n_bonds, final_axial_strain, peak_axial_stress_pa, broken_bonds, ...

    PYTHONPATH=src python benchmarks/bonded_oedometer.py --scale 0.05 --final-strain 0.05
"""

from __future__ import annotations

import argparse
import json
import time

from grainpress.scenario import scenario_from_dict


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scale", type=float, default=1.0)
    ap.add_argument("--final-strain", type=float, default=0.3)
    ap.add_argument("--strain-rate", type=float, default=2.75)
    ap.add_argument("--density-scaling", type=float, default=1.0)
    ap.add_argument("--omega", type=float, default=0.6)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=0)
    ap.add_argument("--record-every", type=int, default=2000)
    a = ap.parse_args(argv)
    n_micro = max(50, int(round(16492 * a.scale)))
    spec = {"n_micro": n_micro, "porosity": 0.7, "macro_diameter": 2.5e-3}
    if a.scale >= 1.0:
        spec["n_macro"] = 2244  # Table II
    # reduced runs: Table II's macro-void ratio jams a small cylinder (wall effect), so the
    # count comes from section 2.1's rule (largest count with residual stress < 1 kPa)
    sc = scenario_from_dict({"kind": "bonded", "run": {"name": "DPB07_kappa2_2", "seed": a.seed, "threads": a.threads},
                             "specimen": spec,
                             "bonds": {"model": "dpb", "omega": a.omega, "sigma0": 250e6, "tau0": 250e6},
                             "loading": {"strain_rate": a.strain_rate, "final_strain": a.final_strain,
                                         "density_scaling": a.density_scaling}})
    t0 = time.perf_counter()
    eng = sc.build()
    t1 = time.perf_counter()
    eng.record()
    while not eng.finished:
        eng.advance(a.record_every)
        eng.record()
    t2 = time.perf_counter()
    s = eng.summary()
    out = {"wall_s": round(t2 - t0, 2), "build_s": round(t1 - t0, 2), "run_s": round(t2 - t1, 2), "n_particles": s["n_particles"],
           "n_macro": s["n_macro"], "n_bonds": s["n_bonds"], "steps": s["steps"], "dt": s["dt"],
           "final_axial_strain": s.get("final_axial_strain"), "peak_axial_stress_pa": s.get("peak_axial_stress_pa"),
           "strain_at_peak": s.get("strain_at_peak"), "broken_bonds": s["broken_bonds"], "damaged_bonds": s["damaged_bonds"],
           "E_oed_pa": s.get("E_oed_pa"), "residual_stress_pa": s["residual_stress_pa"], "coordination_standard": s["coordination_standard"],
           "coordination_mechanical": s["coordination_mechanical"], "scale": a.scale, "density_scaling": a.density_scaling}
    print(json.dumps(out))
    return eng


if __name__ == "__main__":
    main()
