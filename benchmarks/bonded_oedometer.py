"""Benchmark: test DPB07 kappa2_2 of Table II (bonded study) - DPB, omega 0.6, porosity 0.7,
macro-voids 2.5 mm, nominal strain rate 2.75/s to 30 % nominal axial strain, no damping.

Full size: 16,492 micro-particles and the paper's 2,244 macro-voids (Table II; the
count rule of section 2.1 is not re-run at full size), bonded to Table II's standard
coordination number c = 2.35 (``--coordination``; 0 bonds every pair within the 5 % gap
instead).  ``--scale s`` multiplies the grain count by s (quick reduced run; the macro-void
count then follows section 2.1's rule), ``--final-strain`` shortens the test.

The quasi-static acceleration, on by default and checked against the repeat-to-repeat scatter
in validation/bonded_oedometer.md section 6.3b: ``--density-scaling 25`` (masses x s, dt x
sqrt(s): the same run as one at sqrt(s) times the strain rate) with ``--ramp-strain 0.005``
(``loading.ramp_strain``: the platen starts along a half-cosine velocity ramp over the first
0.5 % of strain instead of suddenly; a sudden start sends a stress wave of about
v sqrt(s rho_bulk E_oed) that keeps the platens apart for several per cent of strain).
``--density-scaling 1 --ramp-strain 0`` is the paper's loading as it is (about 1.7 h).

Prints one JSON line: wall_s, n_particles, n_bonds, final_axial_strain,
peak_axial_stress_pa, broken_bonds, ... (``error`` and the strain reached when the engine
stops a run).

``--max-overlap`` (default 0.5, the scenario's default is 0.25) is the engine's blow-up
limit on a pair or wall overlap over the smaller radius.  In this test it is reached
physically, not by a blow-up: an unbonded contact in a force chain carries a few hundred N
at 5-7 MPa, which the linear Table I spring (2e6 N/m in series) takes with an overlap of
0.25 of a 0.5 mm radius, while the bonds are far from their compressive onset
(xi2 sigma0 A ~ 960 N).  ``max_pair_overlap`` reports the largest seen (sampled at the
records).

    PYTHONPATH=src taskset -c 0 python benchmarks/bonded_oedometer.py                          # full size, section 6.3b
    PYTHONPATH=src taskset -c 0 python benchmarks/bonded_oedometer.py --scale 0.05 --final-strain 0.05
"""

from __future__ import annotations

import argparse
import json
import math
import time

from grainpress.errors import SimulationError
from grainpress.scenario import scenario_from_dict


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scale", type=float, default=1.0)
    ap.add_argument("--final-strain", type=float, default=0.3)
    ap.add_argument("--strain-rate", type=float, default=2.75)
    ap.add_argument("--density-scaling", type=float, default=25.0)
    ap.add_argument("--omega", type=float, default=0.6)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=0)
    ap.add_argument("--max-overlap", type=float, default=0.5)
    ap.add_argument("--coordination", type=float, default=2.35,
                    help="standard bond coordination number c_N^pb (Table II: 2.35); 0: every pair within bonds.gap")
    ap.add_argument("--ramp-strain", type=float, default=0.005, help="platen velocity ramp over this nominal strain (0: sudden start) [-]")
    ap.add_argument("--record-strain", type=float, default=4e-4, help="nominal strain between two records [-]")
    ap.add_argument("--curve-out", default="", help="write the recorded curve and the JSON line to this .json file")
    a = ap.parse_args(argv)
    n_micro = max(50, int(round(16492 * a.scale)))
    spec = {"n_micro": n_micro, "porosity": 0.7, "macro_diameter": 2.5e-3}
    if a.scale >= 1.0:
        spec["n_macro"] = 2244  # Table II
    # reduced runs: Table II's macro-void ratio jams a small cylinder (wall effect), so the
    # count comes from section 2.1's rule (largest count with residual stress < 1 kPa)
    sc = scenario_from_dict({"kind": "bonded", "run": {"name": "DPB07_kappa2_2", "seed": a.seed, "threads": a.threads},
                             "specimen": spec,
                             "bonds": {"model": "dpb", "omega": a.omega, "sigma0": 250e6, "tau0": 250e6,
                                       "coordination": a.coordination or None},
                             "loading": {"strain_rate": a.strain_rate, "final_strain": a.final_strain,
                                         "density_scaling": a.density_scaling, "max_overlap": a.max_overlap,
                                         "ramp_strain": a.ramp_strain}})
    t0 = time.perf_counter()
    eng = sc.build()
    t1 = time.perf_counter()
    every = max(1, int(round(a.record_strain / (a.strain_rate * eng.sim.dt))))
    eng.record()
    max_overlap = 0.0
    over_default = None
    error = None
    try:
        while not eng.finished:
            eng.advance(every)
            eng.record()
            w = float(eng.sim._worst[0])
            if w > 0.25 and max_overlap <= 0.25:  # where the scenario's default limit would have stopped it
                over_default = eng.observables()["axial_strain"]
            max_overlap = max(max_overlap, w)
    except SimulationError as exc:
        error = str(exc)
    t2 = time.perf_counter()
    s = eng.summary()
    c = eng.curve()
    sig = 0.5 * (c["top_stress"] + c["bottom_stress"])
    k = int(sig.argmax())
    d_mean = 0.5 * (eng.scenario.specimen.d_min + eng.scenario.specimen.d_max)
    rho = eng.scenario.material.density * a.density_scaling
    # work of the top platen A H0 int sigma_top d eps, and the kinetic energy over it after 1 %
    eps = c["axial_strain"]
    work = math.pi * eng.R**2 * eng.H0 * (0.5 * (c["top_stress"][1:] + c["top_stress"][:-1]) * (eps[1:] - eps[:-1])).cumsum()
    sel = (eps[1:] >= 0.01) & (work > 0)
    out = {"wall_s": round(t2 - t0, 2), "build_s": round(t1 - t0, 2), "run_s": round(t2 - t1, 2), "n_particles": s["n_particles"],
           "n_macro": s["n_macro"], "n_bonds": s["n_bonds"], "steps": s["steps"], "dt": s["dt"],
           "final_axial_strain": s.get("final_axial_strain"), "peak_axial_stress_pa": s.get("peak_axial_stress_pa"),
           "strain_at_peak": s.get("strain_at_peak"), "broken_bonds": s["broken_bonds"], "damaged_bonds": s["damaged_bonds"],
           "E_oed_pa": s.get("E_oed_pa"), "residual_stress_pa": s["residual_stress_pa"], "bond_gap": s["bond_gap"], "coordination_standard": s["coordination_standard"],
           "coordination_mechanical": s["coordination_mechanical"], "scale": a.scale, "density_scaling": a.density_scaling,
           "strain_rate": a.strain_rate, "ramp_strain": a.ramp_strain, "max_pair_overlap": max_overlap, "max_overlap_limit": a.max_overlap,
           "strain_where_overlap_passed_0.25": over_default,
           "inertial_number_at_peak": a.strain_rate * d_mean * math.sqrt(rho / sig[k]) if sig[k] > 0 else None,
           "max_ke_over_work": float((c["kinetic_energy"][1:][sel] / work[sel]).max()) if sel.any() else None,
           "us_per_particle_step": 1e6 * (t2 - t1) / max(1, s["steps"]) / s["n_particles"], "error": error}
    top, bot = c["top_stress"], c["bottom_stress"]
    late = eps > 0.005
    out["mean_platen_imbalance"] = float(abs(top - bot)[late].mean() / sig[late].mean()) if late.any() and sig[late].mean() > 0 else None
    if a.curve_out:
        with open(a.curve_out, "w") as f:
            json.dump({"result": out, "H0": eng.H0, "R": eng.R, "curve": {k: v.tolist() for k, v in c.items()}}, f)
    print(json.dumps(out))
    return eng


if __name__ == "__main__":
    main()
