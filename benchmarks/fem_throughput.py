"""Throughput of the 2D FEM engine; one JSON line per case.

Cases (issue 7):

* ``small_disk_overhead`` -- one disk of 196 triangles, 2000 explicit steps: the per-call
  overhead (thread start-up of parallel regions, Python work per step).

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

* ``box_paper`` (``--case box-paper``) -- the neo-Hookean study's system as the paper ran it,
  ``scenarios/neohookean/compaction_400.toml``: 400 disks of about 400 triangles, real
  masses, Rayleigh alpha = 35 1/s and beta = 1e-4 s (beta implicit per body), a fixed step
  with selective mass scaling, mu_f 0.2, frictionless walls, 0.035 m/s from 0.80 to 0.98
  (target: <= 45 min on two idle cores, issue 19).  Keys: case, n_elements,
  added_mass_fraction (of the translational mass: 0), rayleigh_alpha, rayleigh_beta, dt,
  ns_per_element_step, wall_s, completed, and ``breakdown_ms``: the time of one step's
  parts (internal forces, contact, per-body matvec and solve, the rest), each timed over
  20 calls on the last state; with ``--max-steps N`` also estimated_wall_s (the full
  loading at the mean cost per step so far: contacts multiply as the packing densifies,
  so it is a lower bound).  ``--scenario`` runs another file the same way.

Keys: case, n_elements, steps, element_updates_per_s, ns_per_element_step (wall time per
element per step, contact, output and Python overhead included), wall_s, threads, and
case-specific results.  Usage::

    PYTHONPATH=src python benchmarks/fem_throughput.py [--reduced] [--case small|lattice|box|box-paper|all] [--threads N]
        [--quasistatic] [--max-steps N] [--damping-reference affine|absolute] [--target-dt S]
        [--mass-scaling S] [--n-particles N] [--n-triangles N] [--phi-start PHI] [--phi-target PHI]
        [--damping ALPHA] [--wall-velocity V] [--curves FILE.npz]

The box case damps the velocity relative to the affine wall-driven flow by default and
reads the quasi-static comparison on the bottom (fixed) wall; ``cpu_s`` and
``ns_per_element_step_cpu`` (process CPU time) accompany the wall times because the
machine is shared (validation/fem_engine.md); the box case also reports the 1-minute load
average before and after its timed loop (``loadavg_1min_start``, ``loadavg_1min_end``).

``--max-steps N`` stops the box case after N steps and adds ``estimated_total_steps``
and ``estimated_wall_s`` (extrapolated at the current step size; ``completed`` false).

Options for the quasi-static check (validation/fem_engine.md (a)): ``--damping`` (the
mass-proportional alpha [1/s], default 35), ``--wall-velocity`` (the fast run; the slow
one runs at half of it), ``--phi-target`` (stop earlier, e.g. after the band just above
jamming), ``--mass-scaling`` with ``--target-dt 0`` (uniform added mass).  With
``--quasistatic`` the slow run's line also carries ``quasistatic_bins_bottom``: rows
[bin start, fast, slow bottom-wall stress [Pa], relative difference] from the jamming bin up.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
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
    c0 = time.process_time()
    while not eng.finished:
        eng.advance(1000)
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    curve = np.array(eng._curve)
    ne = eng.system.mesh.n_elements
    steps = eng.step
    return {"case": "square_lattice_viscoelastic", "n_elements": ne, "steps": steps,
            "element_updates_per_s": ne * steps / wall, "ns_per_element_step": wall / (ne * steps) * 1e9,
            "wall_s": wall, "cpu_s": cpu, "threads": numba.get_num_threads(),
            "min_porosity": float(1 - curve[:, 0].max()),
            "max_stress_over_E0": float(curve[:, 1].max() / (2 * G0 * (1 + nu0))),
            "energy_balance_error_rel": eng.summary()["energy_balance_error"] / eng.summary()["energy_external"]}


def small_case(threads: int, steps: int = 2000) -> dict:
    """Per-call overhead: one disk of about 200 triangles between plates, explicit steps
    (the 196-element mesh on which a kernel call used to cost ~1 ms with 2 threads)."""
    from grainpress.fem import ContactSettings, FemSystem, Material, Walls, assemble_disks
    if threads:
        numba.set_num_threads(threads)
    r = 0.005
    mesh = assemble_disks(np.array([[0.0, 0.0]]), np.array([r]), 200)
    walls = Walls(np.array([[0.0, -r], [0.0, r]]), np.array([[0.0, 1.0], [0.0, -1.0]]),
                  np.array([[0.0, 0.0], [0.0, -0.01]]))
    s = FemSystem(mesh, Material(4.485e5, 0.495, 1180.0), ContactSettings(), walls, damping=35.0)
    s.explicit_step()
    t0 = time.perf_counter()
    c0 = time.process_time()
    for _ in range(steps):
        s.explicit_step()
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    ne = mesh.n_elements
    return {"case": "small_disk_overhead", "n_elements": ne, "steps": steps,
            "element_updates_per_s": ne * steps / wall, "ns_per_element_step": wall / (ne * steps) * 1e9,
            "wall_s": wall, "cpu_s": cpu, "us_per_step": wall / steps * 1e6, "threads": numba.get_num_threads()}


def box_scenario(reduced: bool, threads: int, velocity: float, seed: int = 1, damping_reference: str = "affine",
                 target_dt: float = 2e-5, n_particles: int = 0, n_triangles: int = 0,
                 mass_scaling: float = 1.0, phi_start: float = 0.0, damping: float = 35.0,
                 phi_target: float = 0.0) -> dict:
    mu, nu = 0.15e6, 0.495
    n, ntri, phi0, target = (40, 100, 0.75, 0.86) if reduced else (400, 400, 0.80, 0.95)
    if n_particles:
        n = n_particles
    if n_triangles:
        ntri = n_triangles
    phi0 = phi_start or phi0
    target = phi_target or target
    return {"kind": "fem", "run": {"threads": threads, "seed": seed},
            "geometry": {"type": "box", "n_particles": n, "d_min": 0.01, "d_max": 0.015, "distribution": "volume",
                         "packing_fraction": phi0, "n_triangles": ntri},
            "material": {"young": 2 * mu * (1 + nu), "poisson": nu, "density": 1180.0},
            "contact": {"friction": 0.2, "wall_friction": 0.0},
            "solver": {"type": "explicit", "damping": damping, "target_dt": target_dt, "mass_scaling": mass_scaling,
                       "damping_reference": damping_reference},
            "loading": {"wall_velocity": velocity, "target_packing_fraction": target}}


def box_case(reduced: bool, threads: int, velocity: float = 0.035, max_steps: int = 0, **kw) -> tuple[dict, np.ndarray]:
    """Run the box case; returns (result line, curve rows (packing fraction, bottom-wall
    stress, top-wall stress, time) sampled every ``every`` steps)."""
    t0 = time.perf_counter()
    sc = box_scenario(reduced, threads, velocity, **kw)
    eng = scenario_from_dict(sc).build()
    build_s = time.perf_counter() - t0
    eng.advance(1)  # compile outside the timing
    load0 = os.getloadavg()[0]  # the machine is shared: report the load with the timing
    t0 = time.perf_counter()
    c0 = time.process_time()
    qmax = 0.0
    qfmax = 0.0
    curve = []
    every = 50
    s = eng.system
    width = float(s.wall_point[3, 0] - s.wall_point[2, 0])
    while not eng.finished and (max_steps <= 0 or eng.step < max_steps):
        eng.advance(every if max_steps <= 0 else min(every, max_steps - eng.step))
        curve.append((s.packing_fraction(), -s.wall_force[0, 1] / width, s.wall_force[1, 1] / width, s.time))
        if curve[-1][1] > 1e-3 * s.material.young:
            e = s.energies()
            qmax = max(qmax, e["kinetic"] / e["stored"])
            qfmax = max(qfmax, e["kinetic_fluctuation"] / e["stored"])
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    ne = eng.system.mesh.n_elements
    steps = eng.step
    out = {"case": "box_40_disks_reduced" if reduced else "box_400_disks", "n_elements": ne, "steps": steps,
           "element_updates_per_s": ne * steps / wall, "ns_per_element_step": wall / (ne * steps) * 1e9,
           "wall_s": wall, "cpu_s": cpu, "ns_per_element_step_cpu": cpu / (ne * steps) * 1e9,
           "threads": numba.get_num_threads(), "wall_velocity": velocity,
           "final_packing_fraction": eng.system.packing_fraction(),
           "added_mass_fraction": eng.system.added_mass_fraction,
           "max_kinetic_over_stored_above_jamming": qmax,
           "max_fluctuating_kinetic_over_stored_above_jamming": qfmax,
           "damping_reference": s.damping_reference, "mass_scaling": sc["solver"]["mass_scaling"], "dt": s.dt, "target_dt": sc["solver"]["target_dt"],
           "energy_balance_error_rel": eng.summary()["energy_balance_error"] / eng.summary()["energy_external"],
           "build_s": build_s, "completed": bool(eng.finished),
           "loadavg_1min_start": load0, "loadavg_1min_end": os.getloadavg()[0]}
    if not eng.finished:  # stopped by --max-steps: extrapolate at the current step size
        phi0 = sc["geometry"]["packing_fraction"]
        target = eng.scenario.loading.target_packing_fraction
        total = eng.height0 * (1 - phi0 / target) / (velocity * eng.system.dt)
        out["estimated_total_steps"] = float(total)
        out["estimated_wall_s"] = float(wall / steps * total)
        out["estimated_cpu_s"] = float(cpu / steps * total)
    return out, np.array(curve)


def step_breakdown(eng, repeats: int = 20) -> dict:
    """Milliseconds per call of a step's parts on the engine's current state: the internal
    forces, the contact search and forces, the per-body product and solve (if used), the
    whole step, and what is left of it."""
    from grainpress.fem.elements import internal_forces

    a, st, sol = eng.assembly, eng.state, eng.explicit
    x = st.kinematics.x
    w, m, h = a.work, a.material, st.history
    ge, gc, ke, kc = a.prony(st.clock.dt)
    f = np.empty_like(x)

    def timed(fn):
        fn()
        t0 = time.perf_counter()
        for _ in range(repeats):
            fn()
        return (time.perf_counter() - t0) / repeats * 1e3

    out = {}
    with a.threads():
        out["internal_forces"] = timed(lambda: internal_forces(
            x, a._tri_i, a.grad0, a.A0, a.V0, a.node_ptr, a._node_elem_i, a._node_local_i, a.mat, m.g, ge, gc, h.Qd,
            h.S, m.k, ke, kc, h.QH, h.tH, f, w["Qd"], w["S"], w["QH"], w["tH"], w["stress"], w["Je"], w["Jn"], w["pn"],
            w["fe"], w["gx"], w["Ae"], w["we"], 64))
        full = timed(lambda: a.evaluate(st, x, x, st.clock.dt, np.zeros_like(st.boundary.wall_point)))
        out["contact"] = full - out["internal_forces"]
        if sol.per_body:
            T = sol.bodies(a).template
            cs = T.frames(x)
            v = st.kinematics.v.copy()
            out["body_matvec"] = timed(lambda: T.matvec(v, cs))
            out["body_solve"] = timed(lambda: T.solve(sol.bodies(a).factor, v, cs))
    snap = st.to_checkpoint()
    step = timed(lambda: sol.step(a, st))
    st.load_checkpoint(snap)
    out["step"] = step
    out["rest"] = step - sum(v for k, v in out.items() if k != "step")
    return {k: round(v, 3) for k, v in out.items()}


def paper_case(path: str, threads: int, max_steps: int = 0, curves: str = "") -> dict:
    """The paper's system from a scenario file (``box_paper``, module docstring)."""
    from grainpress.scenario import load_scenario

    t0 = time.perf_counter()
    sc = load_scenario(path)
    sc.run.threads = threads
    eng = sc.build()
    build_s = time.perf_counter() - t0
    eng.advance(1)  # compile outside the timing
    load0 = os.getloadavg()[0]
    t0, c0 = time.perf_counter(), time.process_time()
    while not eng.finished and (max_steps <= 0 or eng.step < max_steps):
        eng.advance(200 if max_steps <= 0 else min(200, max_steps - eng.step))
        if eng.step % 10000 < 200:  # progress on stderr (the JSON line comes at the end)
            print(f"step {eng.step} phi {eng._packing_fraction():.4f} wall {time.perf_counter() - t0:.0f} s",
                  file=sys.stderr, flush=True)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    steps = eng.step - 1
    ne = eng.assembly.n_elements
    summ = eng.summary()
    out = {"case": "box_paper", "scenario": path, "n_elements": ne, "n_particles": eng.assembly.mesh.n_particles,
           "added_mass_fraction": float(eng.assembly.added_mass_fraction),
           "rayleigh_alpha": eng.explicit.damping, "rayleigh_beta": eng.explicit.rayleigh_beta,
           "dt": float(eng.state.clock.dt), "steps": steps, "ns_per_element_step": wall / (ne * steps) * 1e9,
           "ns_per_element_step_cpu": cpu / (ne * steps) * 1e9, "wall_s": wall, "cpu_s": cpu,
           "completed": bool(eng.finished), "threads": numba.get_num_threads(),
           "final_packing_fraction": float(eng._packing_fraction()),
           "energy_balance_error_rel": summ["energy_balance_error"] / max(summ["energy_external"], 1e-300),
           "build_s": build_s, "loadavg_1min_start": load0, "loadavg_1min_end": os.getloadavg()[0]}
    for k in ("sms_eta_min", "sms_eta_max", "sms_lowest_mode_shift"):
        if k in summ:
            out[k] = summ[k]
    if not eng.finished:
        load = eng.scenario.loading
        total = eng.height0 * (1 - eng._curve[0][0] / load.target_packing_fraction) / (load.wall_velocity * eng.state.clock.dt)
        out["estimated_total_steps"] = float(total)
        out["estimated_wall_s"] = float(wall / steps * total)
    if curves:  # the engine's load curve: packing fraction, top-wall stress [Pa], time, strain
        np.savez(curves, curve=np.array(eng._curve))
    out["breakdown_ms"] = step_breakdown(eng)
    return out


def quasistatic_bins(c1: np.ndarray, c2: np.ndarray, threshold: float, width: float = 0.005) -> list:
    """Rows [bin start, mean stress run 1, mean stress run 2, relative difference] of the
    packing-fraction bins from the jamming point (first bin whose mean stress of run 2
    exceeds ``threshold``) up."""
    lo = min(c1[:, 0].min(), c2[:, 0].min())
    hi = max(c1[:, 0].max(), c2[:, 0].max())
    edges = np.arange(lo, hi + width, width)
    rows = []
    for a in edges:
        s1 = c1[(c1[:, 0] >= a) & (c1[:, 0] < a + width), 1]
        s2 = c2[(c2[:, 0] >= a) & (c2[:, 0] < a + width), 1]
        if s1.size and s2.size and (rows or s2.mean() > threshold):
            rows.append([round(float(a), 4), round(float(s1.mean()), 1), round(float(s2.mean()), 1),
                         round(float(abs(s1.mean() - s2.mean()) / s2.mean()), 4)])
    return rows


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
    ap.add_argument("--case", choices=["lattice", "box", "small", "box-paper", "all"], default="all")
    ap.add_argument("--scenario", default="scenarios/neohookean/compaction_400.toml",
                    help="box-paper case: the scenario file")
    ap.add_argument("--threads", type=int, default=0, help="numba threads (0 = all)")
    ap.add_argument("--quasistatic", action="store_true", help="repeat the box at half speed, compare the curves")
    ap.add_argument("--max-steps", type=int, default=0, help="stop the box case after N steps and extrapolate")
    ap.add_argument("--damping-reference", choices=["affine", "absolute"], default="affine",
                    help="box case: damp the velocity relative to the affine wall-driven flow, or the absolute one")
    ap.add_argument("--target-dt", type=float, default=2e-5, help="box case: mass-scaling target step [s]")
    ap.add_argument("--n-particles", type=int, default=0, help="box case: override the number of disks")
    ap.add_argument("--n-triangles", type=int, default=0, help="box case: override the triangles per disk")
    ap.add_argument("--mass-scaling", type=float, default=1.0, help="box case: uniform density factor [-]")
    ap.add_argument("--phi-start", type=float, default=0.0, help="box case: override the initial packing fraction")
    ap.add_argument("--damping", type=float, default=35.0,
                    help="box case: mass-proportional damping coefficient alpha [1/s] (solver.damping)")
    ap.add_argument("--wall-velocity", type=float, default=0.035,
                    help="box case: top-wall speed [m/s]; --quasistatic repeats at half of it")
    ap.add_argument("--phi-target", type=float, default=0.0,
                    help="box case: override the final packing fraction (e.g. stop after the band above jamming)")
    ap.add_argument("--curves", default="", help="box case: save the curves (phi, bottom, top stress, t) to this .npz")
    a = ap.parse_args()
    if a.case in ("small", "all"):
        print(json.dumps(small_case(a.threads)), flush=True)
    if a.case in ("lattice", "all"):
        print(json.dumps(lattice_case(a.threads)), flush=True)
    if a.case == "box-paper":
        print(json.dumps(paper_case(a.scenario, a.threads, a.max_steps, a.curves)), flush=True)
    if a.case in ("box", "all"):
        kw = dict(damping_reference=a.damping_reference, target_dt=a.target_dt, n_particles=a.n_particles,
                  n_triangles=a.n_triangles, mass_scaling=a.mass_scaling, phi_start=a.phi_start, damping=a.damping,
                  phi_target=a.phi_target)
        res, curve = box_case(a.reduced, a.threads, velocity=a.wall_velocity, max_steps=a.max_steps, **kw)
        print(json.dumps(res), flush=True)
        if a.quasistatic:
            res2, curve2 = box_case(a.reduced, a.threads, velocity=0.5 * a.wall_velocity, max_steps=2 * a.max_steps, **kw)
            E = 2 * 0.15e6 * 1.495
            res2["quasistatic_max_rel_diff_half_speed_bottom"] = quasistatic_difference(curve, curve2, 1e-3 * E)
            res2["quasistatic_max_rel_diff_half_speed_top"] = quasistatic_difference(curve[:, [0, 2]], curve2[:, [0, 2]],
                                                                                    1e-3 * E)
            res2["jamming_threshold_stress_Pa"] = 1e-3 * E
            res2["quasistatic_bins_bottom"] = quasistatic_bins(curve, curve2, 1e-3 * E)
            print(json.dumps(res2), flush=True)
        if a.curves:
            np.savez(a.curves, fast=curve, slow=curve2 if a.quasistatic else np.zeros((0, 4)))


if __name__ == "__main__":
    main()
