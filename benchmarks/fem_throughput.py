"""Throughput of the 2D FEM engine; one JSON line per case.

Cases (issue 7):

* ``square_lattice_viscoelastic`` -- the square-lattice unit cell of the viscoelastic
  study (d = 1 mm, G0 = 477.6 MPa, nu0 = 0.4, G0/Ginf = K0/Kinf = 85.5, tau = 0.55 s,
  friction 0.1), about 2000 elements, implicit, strain rate 0.03 1/s, loaded until the
  porosity is nearly zero and unloaded (target < 2 min on the 2-core machine).
* ``box_400_disks`` -- 400 neo-Hookean disks (nu = 0.495, mu = 0.15 MPa, about 400
  triangles each, friction 0.2, frictionless walls), explicit, top wall at 0.035 m/s from
  packing fraction 0.80 to 0.95 (target < 30 min).  ``--reduced`` runs 40 disks of 100
  triangles from 0.75 (40 disks do not fit at 0.80 by the random generator) to 0.86; ``--quasistatic`` repeats the box case
  at half the wall speed and reports the largest relative difference of the stress
  above the jamming point (stress > 1e-3 E) at equal packing fraction.

Keys: case, n_elements, steps, element_updates_per_s, ns_per_element_step (wall time per
element per step, contact, output and Python overhead included), wall_s, threads, and
case-specific results.  Usage::

    PYTHONPATH=src python benchmarks/fem_throughput.py [--reduced] [--case lattice|box|all] [--threads N]
        [--quasistatic] [--max-steps N]

``--max-steps N`` stops the box case after N steps and adds ``estimated_total_steps``
and ``estimated_wall_s`` (extrapolated at the current step size; ``completed`` false).
"""

from __future__ import annotations

import argparse
import json
import time

import numba
import numpy as np

from grainpress.scenario import scenario_from_dict


def lattice_case(threads: int) -> dict:
    g1 = 1.0 - 1.0 / 85.5
    G0, nu0 = 477.6e6, 0.4
    sc = scenario_from_dict({
        "kind": "fem", "run": {"threads": threads},
        "geometry": {"type": "square_lattice", "diameter": 1e-3, "n_triangles": 2000},
        "material": {"model": "abaqus", "young": 2 * G0 * (1 + nu0), "poisson": nu0, "density": 1200.0,
                     "shear_prony": [[g1, 0.55]], "bulk_prony": [[g1, 0.55]]},
        "contact": {"friction": 0.1},
        "solver": {"type": "implicit", "load_step": 0.3},
        "loading": {"strain_rate": 0.03, "target_strain": 0.6, "target_porosity": 0.01, "unload": True},
    })
    eng = sc.build()
    t0 = time.perf_counter()
    while not eng.finished:
        eng.advance(1000)
    wall = time.perf_counter() - t0
    curve = np.array(eng._curve)
    ne = eng.system.mesh.n_elements
    steps = eng.step
    return {"case": "square_lattice_viscoelastic", "n_elements": ne, "steps": steps,
            "element_updates_per_s": ne * steps / wall, "ns_per_element_step": wall / (ne * steps) * 1e9,
            "wall_s": wall, "threads": numba.get_num_threads(), "min_porosity": float(1 - curve[:, 0].max()),
            "max_stress_over_E0": float(curve[:, 1].max() / (2 * G0 * (1 + nu0))),
            "energy_balance_error_rel": eng.summary()["energy_balance_error"] / eng.summary()["energy_external"]}


def box_scenario(reduced: bool, threads: int, velocity: float, seed: int = 1) -> dict:
    mu, nu = 0.15e6, 0.495
    n, ntri, phi0, target = (40, 100, 0.75, 0.86) if reduced else (400, 400, 0.80, 0.95)
    return {"kind": "fem", "run": {"threads": threads, "seed": seed},
            "geometry": {"type": "box", "n_particles": n, "d_min": 0.01, "d_max": 0.015, "distribution": "volume",
                         "packing_fraction": phi0, "n_triangles": ntri},
            "material": {"young": 2 * mu * (1 + nu), "poisson": nu, "density": 1180.0},
            "contact": {"friction": 0.2, "wall_friction": 0.0},
            "solver": {"type": "explicit", "damping": 35.0, "target_dt": 2e-5},
            "loading": {"wall_velocity": velocity, "target_packing_fraction": target}}


def box_case(reduced: bool, threads: int, velocity: float = 0.035, max_steps: int = 0) -> tuple[dict, np.ndarray]:
    t0 = time.perf_counter()
    eng = scenario_from_dict(box_scenario(reduced, threads, velocity)).build()
    build_s = time.perf_counter() - t0
    eng.advance(1)  # compile outside the timing
    t0 = time.perf_counter()
    qmax = 0.0
    while not eng.finished and (max_steps <= 0 or eng.step < max_steps):
        eng.advance(500 if max_steps <= 0 else min(500, max_steps - eng.step))
        r = eng.record()
        if r["stress"] > 1e-3 * eng.system.material.young:
            qmax = max(qmax, r["kinetic_over_stored"])
    wall = time.perf_counter() - t0
    ne = eng.system.mesh.n_elements
    steps = eng.step
    out = {"case": "box_40_disks_reduced" if reduced else "box_400_disks", "n_elements": ne, "steps": steps,
           "element_updates_per_s": ne * steps / wall, "ns_per_element_step": wall / (ne * steps) * 1e9,
           "wall_s": wall, "threads": numba.get_num_threads(), "wall_velocity": velocity,
           "final_packing_fraction": eng.system.packing_fraction(),
           "added_mass_fraction": eng.system.added_mass_fraction,
           "max_kinetic_over_stored_above_jamming": qmax,
           "energy_balance_error_rel": eng.summary()["energy_balance_error"] / eng.summary()["energy_external"],
           "build_s": build_s, "completed": bool(eng.finished)}
    if not eng.finished:  # stopped by --max-steps: extrapolate at the current step size
        phi0 = box_scenario(reduced, threads, velocity)["geometry"]["packing_fraction"]
        target = eng.scenario.loading.target_packing_fraction
        total = eng.height0 * (1 - phi0 / target) / (velocity * eng.system.dt)
        out["estimated_total_steps"] = float(total)
        out["estimated_wall_s"] = float(wall / steps * total)
    return out, np.array(eng._curve)


def quasistatic_difference(c1: np.ndarray, c2: np.ndarray, threshold: float, width: float = 0.005) -> float:
    """Largest relative difference of the stress averaged in packing-fraction bins of
    ``width`` above the jamming point (first bin whose mean stress of the slower run
    exceeds ``threshold``); rows of c are (packing fraction, stress, time)."""
    lo = min(c1[:, 0].min(), c2[:, 0].min())
    hi = max(c1[:, 0].max(), c2[:, 0].max())
    edges = np.arange(lo, hi + width, width)
    m1 = np.array([c1[(c1[:, 0] >= a) & (c1[:, 0] < a + width), 1].mean() if np.any((c1[:, 0] >= a) & (c1[:, 0] < a + width)) else np.nan for a in edges])
    m2 = np.array([c2[(c2[:, 0] >= a) & (c2[:, 0] < a + width), 1].mean() if np.any((c2[:, 0] >= a) & (c2[:, 0] < a + width)) else np.nan for a in edges])
    jam = np.nonzero(m2 > threshold)[0]
    if jam.size == 0:
        return float("nan")
    sel = np.arange(jam[0], edges.size)
    sel = sel[np.isfinite(m1[sel]) & np.isfinite(m2[sel])]
    return float(np.max(np.abs(m1[sel] - m2[sel]) / m2[sel]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reduced", action="store_true", help="small box case (40 disks, 100 triangles each)")
    ap.add_argument("--case", choices=["lattice", "box", "all"], default="all")
    ap.add_argument("--threads", type=int, default=0, help="numba threads (0 = all)")
    ap.add_argument("--quasistatic", action="store_true", help="repeat the box at half speed, compare the curves")
    ap.add_argument("--max-steps", type=int, default=0, help="stop the box case after N steps and extrapolate")
    a = ap.parse_args()
    if a.case in ("lattice", "all"):
        print(json.dumps(lattice_case(a.threads)), flush=True)
    if a.case in ("box", "all"):
        res, curve = box_case(a.reduced, a.threads, max_steps=a.max_steps)
        if a.quasistatic:
            res2, curve2 = box_case(a.reduced, a.threads, velocity=0.0175)
            E = 2 * 0.15e6 * 1.495
            res["quasistatic_max_rel_diff_half_speed"] = quasistatic_difference(curve, curve2, 1e-3 * E)
            res["wall_s_half_speed"] = res2["wall_s"]
        print(json.dumps(res), flush=True)


if __name__ == "__main__":
    main()
