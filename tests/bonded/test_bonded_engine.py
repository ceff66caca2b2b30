"""The ``bonded`` scenario kind: validation, specimen, exact restart with bonds."""

import copy

import numpy as np
import pytest

from grainpress.bonded import specimen as spm
from grainpress.errors import ScenarioError
from grainpress.scenario import scenario_from_dict


def small(model, **bonds):
    b = {"model": model, "sigma0": 2e3, "tau0": 2e3, "sigma_c": 2e5, "tau_c": 2e5, "omega": 0.6}
    b.update(bonds)
    return {"kind": "bonded", "run": {"seed": 3},
            "specimen": {"n_micro": 80, "n_macro": 4, "porosity": 0.7, "grow_steps": 2000},
            "bonds": b, "loading": {"strain_rate": 10.0, "final_strain": 0.3, "local_damping": 0.3}}


def test_scenario_validation():
    with pytest.raises(ScenarioError, match="bonds.omega"):
        scenario_from_dict({"kind": "bonded", "bonds": {"omega": 1.0}})
    with pytest.raises(ScenarioError, match="unknown key"):
        scenario_from_dict({"kind": "bonded", "loading": {"rate": 1.0}})


def test_coordination_numbers_hand():
    # chain 0-1-2 plus a rattler 3-4 pair... : particles 0..5, bonds (0,1),(1,2),(2,0),(3,4)
    pairs = np.array([[0, 1], [1, 2], [0, 2], [3, 4]])
    std, mech = spm.coordination_numbers(pairs, 6)
    assert std == pytest.approx(2 * 4 / 6)
    # N0 = 1 (particle 5), N1 = 2 (3 and 4): (2*4 - 2) / (6 - 1 - 2) = 2
    assert mech == pytest.approx(2.0)


def test_macro_count_for_pack_porosity_matches_table_ii():
    """Table II: N_p = 16492, n = 0.7, 2244 macro-voids of 2.5 mm -> packing porosity 0.366."""
    nm = spm.macro_count_for_pack_porosity(16492, 0.7, 2.5e-3, 0.366)
    assert abs(nm - 2244) / 2244 < 0.01


@pytest.mark.parametrize("model", ["spb", "dpb"])
def test_exact_restart_with_bonds(model):
    sc = scenario_from_dict(small(model))
    a = sc.build()
    assert a.bonds.n > 50
    assert a.specimen.porosity == pytest.approx(0.7, abs=1e-9)
    a.advance(2500)
    st = a.get_state()
    a.advance(1500)
    a.advance(1500)
    ref = a.snapshot()
    b = scenario_from_dict(small(model)).build()
    b.set_state(st)
    b.advance(3000)
    snap = b.snapshot()
    assert np.array_equal(ref["particles"]["position"], snap["particles"]["position"])
    assert np.array_equal(ref["bonds"]["damage"], snap["bonds"]["damage"])
    assert np.array_equal(ref["bonds"]["state"], snap["bonds"]["state"])
    assert np.array_equal(ref["bonds"]["force"], snap["bonds"]["force"])
    row = b.record()
    assert set(row) >= {"top_stress", "bottom_stress", "radial_stress", "kinetic_energy", "intact_bonds", "damaged_bonds", "broken_bonds"}
    # the weak bonds break within the compared window, so the restart covers breakage
    assert row["broken_bonds"] > 0 and ref["bonds"]["state"].max() == 2
    assert set(b.summary()) >= {"n_bonds", "peak_axial_stress_pa", "broken_bonds", "E_oed_pa", "coordination_mechanical"}
    bd = b.bands(n_layers=5)
    if row["broken_bonds"] >= 10:
        assert bd["broken_histogram"].sum() == row["broken_bonds"]  # breakage points lie inside the specimen


def test_table_ii_scenario_files_validate():
    from pathlib import Path

    from grainpress.scenario import load_scenario

    files = sorted((Path(__file__).parents[2] / "scenarios" / "bonded").glob("*.toml"))
    assert len(files) == 30  # 15 tests of Table II, full size and down-scaled
    for f in files:
        sc = load_scenario(str(f))
        assert sc.kind == "bonded"


def test_runner_writes_bonds_for_paraview(tmp_path):
    from grainpress.runner import run

    d = small("dpb")
    d["loading"]["final_strain"] = 0.001
    d["run"]["output"] = {"record_every": 500, "snapshot_every": 500}
    res = run(d, tmp_path / "r", force=True, progress=False)
    assert res.status == "complete"
    assert any(p.name.startswith("bonds_") and p.suffix == ".vtu" for p in (tmp_path / "r" / "vtk").iterdir())
    assert (tmp_path / "r" / "stress_strain.png").exists() and (tmp_path / "r" / "bonds.png").exists()


def _push_bonded_pair(engine, overlap):
    """Move the second particle of bond 0 along the branch so that the pair overlaps by
    ``overlap`` of the smaller radius."""
    p = engine.sim.particles
    a, b = engine.bonds._idx[0]
    d = p.position[b] - p.position[a]
    target = p.radius[a] + p.radius[b] - overlap * min(p.radius[a], p.radius[b])
    p.position[b] = p.position[a] + d / np.linalg.norm(d) * target


def test_max_overlap_reaches_the_blow_up_check():
    """``loading.max_overlap`` is the engine's overlap limit: the DPB05 examples showed that the
    linear Table I contacts reach the 25 % default physically (~90 MPa at porosity 0.5), so a
    scenario must be able to set it.  A bonded pair pushed to an overlap of 10 % of the smaller
    radius must pass the default limit and stop a run whose limit is 5 %, with the message."""
    from grainpress.errors import SimulationError

    with pytest.raises(ScenarioError, match="loading.max_overlap"):
        scenario_from_dict({"kind": "bonded", "loading": {"max_overlap": 0.0}})
    d = small("dpb")
    a = scenario_from_dict(d).build()
    assert a.sim.max_overlap == 0.25
    _push_bonded_pair(a, 0.10)
    assert a.advance(1) == 1
    d["loading"]["max_overlap"] = 0.05
    b = scenario_from_dict(d).build()
    assert b.sim.max_overlap == 0.05
    _push_bonded_pair(b, 0.10)
    with pytest.raises(SimulationError, match=r"overlap by \d+\.\d% of the smaller radius \(limit 5%\)"):
        b.advance(1)


def _run_steps(d, steps):
    e = scenario_from_dict(d).build()
    e.record()
    for _ in range(steps // 500):
        e.advance(500)
        e.record()
    return e


def test_density_scaling_is_a_strain_rate_increase():
    """``loading.density_scaling`` s multiplies the masses by s and the time step by sqrt(s)
    and is recorded in the summary.  With rate-independent laws (linear springs, DPB, local
    damping) the scaled run at strain rate r is the unscaled run at sqrt(s) r with time
    stretched by sqrt(s): same steps, same platen displacement per step, velocities x
    1/sqrt(s), so the same stresses, bond forces, positions and kinetic energies.  The two
    runs differ only by the rounding of dt x sqrt(s) and r x sqrt(s) (1e-16), which the
    loose 80-grain packing amplifies chaotically, at a rate that depends on the trajectory
    and so on the CPU the kernels are compiled for.  Measured at 2000 steps (1.9 % strain),
    host AMD EPYC / NUMBA_CPU_NAME=generic: 1e-11 / 3e-10 on the platen stress, 9e-12 /
    3e-9 on the kinetic energy, 2e-9 / 1.7e-6 on the bond forces, 1e-11 / 2e-9 radii on the
    positions; at 3000 steps generic has already grown to 2.5e-4 on the stress and 1.5e-2 on
    the bond forces (host 2.6e-7, 3.5e-7), so the comparison is made at 2000 steps.
    Tolerances: 1e-6 (stress, energy), 1e-4 (bond forces), 1e-7 radii: 50 x and more
    above the generic build's values."""
    base = small("dpb", sigma0=250e6, tau0=250e6)
    a = copy.deepcopy(base)
    a["loading"].update(density_scaling=100.0, strain_rate=10.0)
    b = copy.deepcopy(base)
    b["loading"].update(density_scaling=1.0, strain_rate=100.0)
    ea = _run_steps(a, 2000)
    eb = _run_steps(b, 2000)
    assert ea.specimen.position.tobytes() == eb.specimen.position.tobytes()  # the same specimen
    assert ea.sim.dt == pytest.approx(10.0 * eb.sim.dt, rel=1e-12)
    assert np.allclose(ea.sim.particles.mass, 100.0 * eb.sim.particles.mass, rtol=1e-12, atol=0.0)
    sa, sb = ea.summary(), eb.summary()
    assert sa["density_scaling"] == 100.0 and sb["density_scaling"] == 1.0
    assert sa["steps"] == sb["steps"] == 2000
    ca, cb = ea.curve(), eb.curve()
    assert ca["axial_strain"][-1] > 0.015  # a real compression (the platen load has not reached the bottom yet)
    assert np.allclose(ca["time"], 10.0 * cb["time"], rtol=1e-12)
    assert np.allclose(ca["axial_strain"], cb["axial_strain"], rtol=1e-12, atol=1e-15)
    for k in ("top_stress", "kinetic_energy"):
        scale = np.abs(cb[k]).max()
        assert scale > 0.0, k
        assert np.abs(ca[k] - cb[k]).max() <= 1e-6 * scale, k
    fb = np.abs(eb.bonds.fn).max()
    assert fb > 0.0
    assert np.abs(ea.bonds.fn - eb.bonds.fn).max() <= 1e-4 * fb
    pa, pb = ea.sim.particles, eb.sim.particles
    assert np.abs(pa.position - pb.position).max() <= 1e-7 * pb.radius.min()
    with pytest.raises(ScenarioError, match="loading.density_scaling"):
        scenario_from_dict({"kind": "bonded", "loading": {"density_scaling": 0.5}})


def test_bonded_run_is_identical_for_one_and_two_threads():
    """The bond kernel runs over the bonds in order in one thread and the engine's kernels
    reduce in fixed chunks and domains, so a bonded run (here with damage: the weak bonds of
    ``small``) gives the same bits with 1 and 2 threads (the parallel path forced below the
    engine's 20000-particle threshold)."""
    out = []
    for threads in (1, 2):
        d = small("dpb")
        d["run"]["threads"] = threads
        e = scenario_from_dict(d).build()
        e.sim.parallel_threshold = 0
        e.advance(1500)
        assert e.sim.threads == threads
        out.append((e.sim.particles.position.copy(), e.bonds.damage.copy(), e.sim.wall_force.copy()))
    assert out[0][1].max() > 0.0  # the damage path ran
    for x, y in zip(*out):
        assert x.tobytes() == y.tobytes()


def test_platen_ramp_reaches_its_strain_and_ends_on_time():
    """``loading.ramp_strain``: the top platen's velocity rises along a half cosine from 0 to
    v = strain_rate x H0 over t_r = 2 ramp_strain / strain_rate.  The half cosine's mean is
    v / 2 (integral of (1 - cos(pi x)) / 2 over [0, 1]), so the ramp ends at the nominal
    strain ramp_strain, and the run ends ramp_strain / strain_rate later than a sudden start.
    Checked against these hand values: the quadrature of the ramp to 1e-9 (Simpson, 2001
    points), the recorded strain at t_r and at the end to the strain of one step (the
    platen moves at most v dt per step)."""
    from grainpress.bonded.scenario import PlatenRamp

    ramp = PlatenRamp(2.0, 0.5)
    t = np.linspace(0.0, 0.5, 2001)
    vz = np.array([ramp(x)[2] for x in t])
    assert vz[0] == 0.0 and vz[-1] == -2.0 and ramp(0.7)[2] == -2.0
    h = t[1] - t[0]
    simpson = h / 3 * (vz[0] + vz[-1] + 4 * vz[1:-1:2].sum() + 2 * vz[2:-1:2].sum())
    assert simpson == pytest.approx(-2.0 * 0.5 / 2, abs=1e-9)
    d = small("dpb", sigma0=250e6, tau0=250e6)
    d["loading"].update(final_strain=0.02, ramp_strain=0.008)
    e = scenario_from_dict(d).build()
    rate, dt = 10.0, e.sim.dt
    step_strain = rate * dt
    n_ramp = int(round(2 * 0.008 / rate / dt))
    e.record()
    e.advance(n_ramp)
    assert e.observables()["axial_strain"] == pytest.approx(0.008, abs=2 * step_strain)
    while not e.finished:
        e.advance(1000)
    assert e.sim.step == int(np.ceil((0.02 + 0.008) / step_strain - 1e-9))
    assert e.observables()["axial_strain"] == pytest.approx(0.02, abs=2 * step_strain)
    with pytest.raises(ScenarioError, match="ramp_strain: must be below final_strain"):
        scenario_from_dict({"kind": "bonded", "loading": {"final_strain": 0.01, "ramp_strain": 0.01}})
    with pytest.raises(ScenarioError, match="loading.ramp_strain"):
        scenario_from_dict({"kind": "bonded", "loading": {"ramp_strain": -0.1}})


def test_bond_coordination_target_selects_the_closest_pairs():
    """``bonds.coordination`` c bonds the N c / 2 pairs of smallest surface gap: the standard
    coordination number is c up to the rounding of N c / 2 (one bond: 2 / N) and ties (none
    in a random packing), the reported gap is the largest bonded gap, and every pair closer
    than it is bonded (compared with bonding all pairs within that gap directly).  A target
    above what bonds.gap allows is refused, naming the field."""
    from grainpress.bonded.scenario import gap_for_coordination
    from grainpress.dem.bonds import find_bond_pairs

    d = small("dpb")
    d["bonds"]["coordination"] = 1.5
    e = scenario_from_dict(d).build()
    n = e.sim.particles.n
    assert e.c_std == pytest.approx(1.5, abs=2.0 / n + 1e-12)
    assert 0.0 < e.summary()["bond_gap"] <= 0.05 * 0.5 * (spm.D_MIN + spm.D_MAX)
    pos, rad = e.specimen.position, e.specimen.radius
    direct = find_bond_pairs(np.ascontiguousarray(pos), np.ascontiguousarray(rad), e.bond_gap)
    assert direct.shape[0] == e.bonds.n
    base = scenario_from_dict(small("dpb")).build()  # every pair within 5 % of the mean diameter
    assert base.c_std > 1.5 + 4.0 / n
    assert gap_for_coordination(pos, rad, base.c_std, base.bond_gap) <= base.bond_gap
    d["bonds"]["coordination"] = base.c_std + 1.0
    with pytest.raises(ScenarioError, match="bonds.coordination"):
        scenario_from_dict(d).build()


def test_no_stress_free_count_names_the_jammed_trials(monkeypatch):
    """When every macro-void count jams (the overlap check fires during growth) or leaves
    too much stress, the error lists the trials, 'jammed' for the former (it once failed
    to format the message: round(inf))."""
    from grainpress.bonded import specimen as bs
    from grainpress.errors import SimulationError

    def jam(*a, **k):
        raise SimulationError("overlap")

    monkeypatch.setattr(bs, "generate", jam)
    with pytest.raises(ScenarioError, match="jammed"):
        bs.generate_largest_stress_free(0, 80, 0.7, 4e-3, max_trials=2)
