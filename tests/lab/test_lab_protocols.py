import math

import numpy as np
import pytest

from grainpress.errors import ScenarioError
from grainpress.protocols.loading import wall_stress_list
from grainpress.scenario import scenario_from_dict

from lab_helpers import lab, lattice_file, run


def test_servo_reaches_and_holds_the_confining_pressure():
    eng = lab([{"type": "consolidate", "pressure": 5e4}], count=150).build()
    run(eng)
    assert eng.statuses == ["done"]
    # the end condition: every wall within 1% and the unbalanced force ratio below 0.01
    s = np.array([v for _, v in wall_stress_list(eng.sim, eng.loading)])
    assert np.all(np.abs(s / 5e4 - 1) <= 0.01)
    assert eng.unbalanced() < 0.01
    # hold: keep the servo on for 2000 more steps, the stress stays within 2% (the servo
    # is proportional; the packing creeps a little)
    held = []
    for _ in range(20):
        eng.sim.run(100)
        held.append(eng.stresses())
    assert np.all(np.abs(np.array(held) / 5e4 - 1) < 0.02)


def _plateau_friction_angle(eng):
    """Mean mobilised friction angle asin((s_z - s_l)/(s_z + s_l)) over the second half of
    the axial strain (less noisy than the peak of one small specimen)."""
    r = eng.shear_rows()
    e = np.abs(r["eps_z"])
    ratio = r["sigma_z"] / (0.5 * (r["sigma_x"] + r["sigma_y"]))
    phi = np.degrees(np.arcsin((ratio - 1) / (ratio + 1)))
    return float(phi[e >= 0.5 * e.max()].mean())


def test_triaxial_peak_friction_angle_follows_interparticle_friction():
    # 200 spheres at 100 kPa, sheared at 0.05 1/s with masses x 2000: I ~ 1e-3.
    # Frictional spheres (phi_mu = 0.31 rad = 17.8 deg) mobilise a clearly larger friction
    # angle than frictionless ones, whose quasi-static limit is 5.8 deg (Peyneau & Roux
    # 2008).  One 200-sphere specimen is a noisy sample whose trajectory, and so its
    # plateau (strain 4-8 %), changes with the CPU the kernels are compiled for.  Measured
    # frictionless plateaus over seeds 1-8: host AMD EPYC 5.7-9.3 deg (mean 6.8),
    # NUMBA_CPU_NAME=generic 6.0-13.2 deg (mean 9.0); frictional, seeds 1-4: 10.6-13.7
    # (mean 12.0) and 11.4-14.8 (mean 12.6).  Two seeds (the former test) gave the generic
    # build a frictionless mean of 12.1, above the former bound 12 and within 2 deg of the
    # frictional one, so the test averages four seeds: frictionless mean 6.5 host, 10.2
    # generic; the gap to the frictional mean 5.5 and 2.4 deg.  The bounds leave room for
    # that scatter and still fail when friction stops mattering.
    peak, plateau = {}, {}
    for fa in (0.31, 0.0):
        vals = []
        for seed in (1, 2, 3, 4):
            eng = lab([{"type": "consolidate", "pressure": 1e5},
                       {"type": "triaxial", "axial_strain": 0.08, "strain_rate": 0.05}],
                      count=200, friction_angle=fa, seed=seed).build()
            run(eng, 2000)
            vals.append((eng.summary()["friction_angle_at_max_deg"], _plateau_friction_angle(eng),
                         eng.summary()["max_inertial_number"]))
        peak[fa] = np.mean([v[0] for v in vals])
        plateau[fa] = np.mean([v[1] for v in vals])
        if fa > 0:
            assert max(v[2] for v in vals) < 2e-3
    assert 11.0 < peak[0.31] < 30.0
    assert peak[0.0] < peak[0.31]
    assert plateau[0.0] < 12.0
    assert plateau[0.31] > plateau[0.0] + 1.0


def _lattice_engine(tmp_path, stages, state_file=None, probe=None):
    d = {"kind": "lab", "specimen": {"method": "file", "file": str(lattice_file(tmp_path / "lat.xyzr"))},
         "material": {"density_scaling": 1000.0, "friction_angle": 0.31}, "integration": {"dt_safety": 0.5},
         "stages": stages}
    if state_file is not None:
        d["specimen"] = {"method": "state", "state_file": str(state_file)}
    if probe is not None:
        d["probe"] = probe
    return scenario_from_dict(d).build()


def test_stress_probe_on_elastic_lattice_gives_positive_second_order_work(tmp_path):
    # Simple cubic lattice of 5^3 touching spheres between frictionless walls: axial loads
    # only compress the chains, each axis is an independent elastic spring.  A chain of n
    # spheres carries f = sigma d^2 through n-1 contacts of stiffness E r and 2 wall
    # contacts of 2 E r: compliance n / (E r), length n d, so d eps_k = 2 d sigma_k / E,
    # the strain increment is parallel to the stress increment and eq. (25) gives +1.
    state = tmp_path / "iso.npz"
    # the lattice is ~7x stiffer than the random-packing estimate of the servo
    # (loading.py): a slower servo (3 transit times) keeps it stable
    eng = _lattice_engine(tmp_path, [{"type": "consolidate", "pressure": 1e5, "servo_periods": 3.0},
                                     {"type": "save", "file": str(state)}])
    run(eng, record=False)
    assert eng.statuses == ["done"]
    E = 681e6
    works = []
    for alpha in (0, 60, 135, 225, 250, 315):
        pe = _lattice_engine(tmp_path, [], state_file=state, probe={"alpha_deg": alpha, "norm": 1e4, "stress_tol": 0.02})
        run(pe, record=False)
        s = pe.summary()
        works.append(s["second_order_work"])
        a = math.radians(alpha)
        # strain response = 2 dsigma / E per axis, within 5% of the norm's strain
        # (the servo stops within 2% of |dsigma| on each wall)
        scale = 2 * 1e4 / E
        assert s["probe_deps_axial"] == pytest.approx(2 * 1e4 * math.sin(a) / E, abs=0.05 * scale)
        assert s["probe_deps_lateral"] == pytest.approx(2 * 1e4 * math.cos(a) / math.sqrt(2) / E, abs=0.05 * scale)
    assert min(works) > 0.99


def test_exact_continuation_and_chunking(tmp_path):
    sc = lab([{"type": "consolidate", "pressure": 5e4}, {"type": "triaxial", "axial_strain": 0.01, "strain_rate": 0.05}],
             count=100)
    a = sc.build()
    a.advance(1500)
    a.record()
    st = a.get_state()
    b = sc.build()
    b.set_state(st)
    for eng in (a, b):
        for _ in range(6):
            eng.advance(333)
        eng.record()
    assert a.step == b.step
    assert np.array_equal(a.sim.particles.position, b.sim.particles.position)
    assert np.array_equal(a.sim.particles.velocity, b.sim.particles.velocity)
    assert a.rows()["sigma_z"][-1] == b.rows()["sigma_z"][-1]
    # chunking: one advance of 1998 steps from the same state gives the same bits
    c = sc.build()
    c.set_state(st)
    c.advance(1998)
    assert np.array_equal(a.sim.particles.position, c.sim.particles.position)
    assert a.stage_index == c.stage_index


def test_triaxial_unload_reload_and_oedometer_in_cylinder():
    eng = lab([{"type": "consolidate", "pressure": 5e4},
               {"type": "triaxial", "axial_strain": 0.01, "strain_rate": 0.1},
               {"type": "triaxial", "axial_strain": 0.005, "strain_rate": 0.1},
               {"type": "triaxial", "axial_strain": 0.015, "strain_rate": 0.1}], count=120).build()
    run(eng, 100)
    r = eng.rows()
    late = r["stage"] >= 2
    # unloading reaches 0.005 (tested every 100 steps: overshoot < 100 dt 0.1 = 4e-4)
    assert r["eps_z"][late].min() <= 0.005 and r["eps_z"][late].min() > 0.004
    assert eng.strains()[2] >= 0.015
    # unloading lowers the axial stress below its value at the end of loading
    s_end_load = r["sigma_z"][r["stage"] == 1][-1]
    assert r["sigma_z"][r["stage"] == 2][-1] < s_end_load
    d = {"kind": "lab", "run": {"seed": 2}, "specimen": {"count": 150, "container": "cylinder", "porosity": 0.7},
         "material": {"density_scaling": 2000.0}, "integration": {"dt_safety": 0.5},
         "stages": [{"type": "oedometer", "axial_stress": 5e4, "strain_rate": 0.5}]}
    oed = scenario_from_dict(d).build()
    r0 = [w.radius for w in oed.sim.walls if w.kind == "cylinder"][0]
    z0 = [w.point[2] for w in oed.sim.walls if w.kind == "plane" and w.normal[2] > 0][0]
    run(oed, 1000)
    assert oed.stresses()[2] >= 5e4
    # lateral wall and bottom platen never moved
    assert [w.radius for w in oed.sim.walls if w.kind == "cylinder"][0] == r0
    assert [w.point[2] for w in oed.sim.walls if w.kind == "plane" and w.normal[2] > 0][0] == z0


def test_cylinder_radial_servo_consolidates_and_holds_the_lateral_stress_in_triaxial():
    """A cylindrical specimen: the lateral cylinder's radius is servoed on its radial
    stress N / (2 pi R H) (N: the sum of the normal forces on it, from the integrator)."""
    d = {"kind": "lab", "run": {"seed": 3}, "specimen": {"count": 150, "container": "cylinder", "porosity": 0.7},
         "material": {"density_scaling": 2000.0}, "integration": {"dt_safety": 0.5},
         "stages": [{"type": "consolidate", "pressure": 5e4},
                    {"type": "triaxial", "axial_strain": 0.02, "strain_rate": 0.02}]}
    eng = scenario_from_dict(d).build()
    cyl = [w for w in eng.sim.walls if w.kind == "cylinder"][0]
    r_start = cyl.radius
    while eng.stage_index == 0 and not eng.finished:
        eng.advance(500)
    assert eng.statuses[0] == "done"
    assert cyl.radius < r_start  # the cylinder closed in on the loose cloud
    # the normal-force sum against the linear law evaluated here from the geometry
    # (contact springs in series; at equilibrium the dashpots carry almost nothing)
    sim, p = eng.sim, eng.sim.particles
    k = [i for i, w in enumerate(sim.walls) if w.kind == "cylinder"][0]
    rho = np.hypot(p.position[:, 0] - cyl.point[0], p.position[:, 1] - cyl.point[1])
    delta = rho + p.radius - cyl.radius
    kw = cyl.kn * (2 * p.radius if cyl.young is not None else 1.0)
    kc = 1.0 / (1.0 / sim._kn + 1.0 / kw)
    n_geom = float((kc * delta)[delta > 0].sum())
    assert abs(sim.wall_normal_force[k] / n_geom - 1) < 0.02
    lateral = [v for ax, v in wall_stress_list(sim, eng.loading) if ax < 2]
    assert len(lateral) == 2 and all(abs(v / 5e4 - 1) <= 0.01 for v in lateral)
    run(eng, 200)
    r = eng.rows()
    shear = r["stage"] == 1
    # the servo holds the radial stress during shearing.  It is proportional, so it lags
    # the dilation by an error that scales with the strain rate: measured 1.8 % mean and
    # 3.9 % max at 0.02 1/s (11 % mean at 0.1 1/s); a box specimen under the same
    # conditions: 2.0 % and 4.4 %.  The largest error is one row of a 150-grain specimen
    # and follows the chaotic trajectory, so it differs between CPUs (host AMD EPYC: mean
    # 2.1 %, 90th percentile 2.7 %, max 3.9 %; NUMBA_CPU_NAME=generic: 1.6 %, 2.4 %,
    # 7.4 %): the mean and the 90th percentile are held tightly, the single largest row
    # only against a servo that does not follow (tens of percent).
    err = np.abs(r["sigma_x"][shear] / 5e4 - 1)
    assert err.mean() < 0.03 and np.percentile(err, 90) < 0.04 and err.max() < 0.15
    assert r["sigma_z"][shear][-1] > 5e4 and eng.strains()[2] >= 0.02


def test_lab_scenario_errors_name_the_field():
    with pytest.raises(ScenarioError, match="pressure"):
        scenario_from_dict({"kind": "lab", "stages": [{"type": "consolidate", "pressure": -1}]})
    with pytest.raises(ScenarioError, match="state_file"):
        scenario_from_dict({"kind": "lab", "specimen": {"method": "state", "state_file": "/nonexistent.npz"},
                            "stages": [{"type": "consolidate", "pressure": 1e5}]}).build()


def test_probe_results_are_recorded_per_direction(tmp_path):
    # guard against a probe that ends without moving: the strain response is non-zero
    state = tmp_path / "iso.npz"
    eng = _lattice_engine(tmp_path, [{"type": "consolidate", "pressure": 1e5, "servo_periods": 3.0},
                                     {"type": "save", "file": str(state)}])
    run(eng, record=False)
    pe = _lattice_engine(tmp_path, [], state_file=state, probe={"alpha_deg": 90, "norm": 1e4})
    s0 = pe.stresses().copy()
    run(pe, record=False)
    s = pe.summary()
    assert s["probe_dsigma_axial"] == pytest.approx(1e4, rel=0.02)
    assert abs(s["probe_dsigma_lateral"]) < 200.0
    assert pe.stresses()[2] - s0[2] == pytest.approx(1e4, rel=0.02)
    assert s["probe_deps_axial"] > 0


def test_periodic_cell_servo_and_quasi_static_warning():
    # stress-controlled periodic cell: consolidation ends within 1%, lateral Love-Weber
    # stresses held during a short triaxial within 10% (proportional servo, 150 spheres)
    eng = lab([{"type": "consolidate", "pressure": 1e5},
               {"type": "triaxial", "axial_strain": 0.02, "strain_rate": 0.05}], count=150,
              specimen={"container": "periodic"}).build()
    run(eng, 1000)
    assert eng.statuses == ["done", "done"]
    r = eng.shear_rows()
    assert np.all(np.abs(r["sigma_x"][1:] / 1e5 - 1) < 0.1)
    assert np.all(np.isfinite(r["sigma_z"])) and r["sigma_z"].max() > 1.1e5
    # shearing 100x faster: I = 5 * 3.74e-3 * sqrt(2.75e6 / 1e5) ~ 0.1 > 1e-3 must warn
    fast = lab([{"type": "consolidate", "pressure": 1e5},
                {"type": "triaxial", "axial_strain": 0.02, "strain_rate": 5.0}], count=150,
               specimen={"container": "periodic"}).build()
    run(fast, 1000)
    assert any("stage 1 (triaxial)" in w and "not quasi-static" in w for w in fast.warnings)
    assert not any("stage 1" in w for w in eng.warnings)


@pytest.mark.parametrize("law", ["proportional", "pi"])
def test_runner_resume_of_a_lab_run_is_bitwise_identical(tmp_path, law):
    # "pi": the checkpoint must carry the servo's integral and filtered target
    # (Loading.integral / .reference), else the resumed run diverges
    from grainpress import runner
    from grainpress.io import load_run

    data = {"kind": "lab", "run": {"seed": 3, "output": {"record_every": 200, "vtk": False, "report": False}},
            "specimen": {"count": 80, "porosity": 0.7}, "material": {"density_scaling": 2000.0},
            "integration": {"dt_safety": 0.5},
            "stages": [{"type": "consolidate", "pressure": 5e4},
                       {"type": "triaxial", "axial_strain": 0.01, "strain_rate": 0.1, "servo_law": law}]}
    full = runner.run(data, tmp_path / "full")
    # (pi: stop inside the triaxial stage, ~600 steps long here, where the integral is live)
    half = max(1, full.step // 2) if law == "proportional" else full.step - 150
    part = runner.run(data, tmp_path / "part", max_steps=half)
    assert part.status == "interrupted"
    runner.resume(tmp_path / "part")
    a, b = load_run(tmp_path / "full"), load_run(tmp_path / "part")
    for k in a.series:
        assert a.series[k].tobytes() == b.series[k].tobytes(), k
    assert a.summary == b.summary
