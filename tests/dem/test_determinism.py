"""Bitwise reproducibility (threads, runs, restarts), time-step checks, blow-up detection."""

import numpy as np
import pytest

from grainpress.dem import Material, Particles, PlaneWall, Simulation, open_box
from grainpress.dem.packing import place_random
from grainpress.errors import ScenarioError, SimulationError
from grainpress.scenario import scenario_from_dict


def _box_sim(seed=7, n=400, chunk=64, **kw):
    rng = np.random.default_rng(seed)
    r = 1e-3 * rng.uniform(1, 2, n)
    box = np.array([0.02, 0.02, 0.06])
    pos = place_random(rng, r, np.zeros(3), box)
    p = Particles.create(pos, r, density=2650.0)
    p.velocity[:] = rng.normal(0, 0.5, (n, 3))
    walls = open_box(np.zeros(3), box, friction=0.2)
    return Simulation(p, [Material(kn=3e3, friction=0.4, beta_n=0.2, beta_s=0.1)], walls=walls, gravity=(0, 0, -9.81),
                      local_damping=0.05, chunk=chunk, **kw)


def _fingerprint(sim):
    p = sim.particles
    return [p.position.copy(), p.velocity.copy(), p.angular_velocity.copy(), sim.hist.copy(), sim.acc.copy(), sim.wall_force.copy()]


@pytest.mark.parametrize("sums", [True, False])
def test_one_and_two_threads_bitwise_identical(sums):
    """One thread and two threads (small chunks, four contact domains, so that several
    chunks and domains run in parallel) give the same bits, with the per-pair sums and
    with forces only."""
    a = _box_sim(domains=4)
    a.threads = 1
    a.contact_sums = sums
    a.run(3000)
    b = _box_sim(domains=4)
    b.threads = 2
    b.contact_sums = sums
    b.run(3000)
    assert a.rebuilds > 2 and (a.energy()["dissipated_friction"] > 0 or not sums)
    for x, y in zip(_fingerprint(a), _fingerprint(b)):
        assert np.array_equal(x, y)


def test_contact_domains_only_regroup_the_sums():
    """The number of contact domains changes only the grouping of each particle's force
    sum: one step from the same state agrees to round-off (relative 1e-12 of the largest
    force: a few ulps of a sum of ~10 terms), and a bad count is refused by name."""
    sims = [_box_sim(domains=d) for d in (1, 2, 5)]
    sims[0].run(3000)  # a state with contacts, then one step of each from it
    ref = sims[0].get_state()
    assert sims[0].n_contacts > 20
    forces = []
    for s in sims:
        s.set_state(ref)
        s.run(1)
        forces.append(s.particles.force.copy())
    scale = np.abs(forces[0]).max()
    assert scale > 0
    for f in forces[1:]:
        assert np.abs(f - forces[0]).max() <= 1e-12 * scale
    with pytest.raises(ScenarioError, match="domains"):
        _box_sim(domains=0)


def test_run_to_run_identical():
    a = _box_sim()
    a.run(500)
    b = _box_sim()
    b.run(500)
    for x, y in zip(_fingerprint(a), _fingerprint(b)):
        assert np.array_equal(x, y)


def _scenario(**over):
    d = {"kind": "dem", "run": {"seed": 3},
         "particles": {"count": 300, "radius": 1e-3, "radius_max": 1.5e-3, "region_hi": [0.02, 0.02, 0.04]},
         "material": {"kn": 5e3, "friction": 0.5, "beta_n": 0.3},
         "domain": {"hi": [0.02, 0.02, 0.05]},
         "walls": [{"kind": "plane", "point": [0, 0, 0.045], "normal": [0, 0, -1], "velocity": [0, 0, -0.02], "friction": 0.1}],
         "integration": {"local_damping": 0.05},
         "end": {"duration": 0.05}}
    d.update(over)
    return scenario_from_dict(d)


def test_state_restored_into_fresh_engine_continues_bitwise():
    """get_state -> set_state on a freshly built engine: the continuation is identical
    bit for bit (positions, velocities, spins, contact history, energies, walls, rows)."""
    sc = _scenario()
    a = sc.build()
    a.advance(700)
    state = a.get_state()
    b = sc.build()
    b.set_state(state)
    a.advance(900)
    b.advance(900)
    assert a.sim.rebuilds > 3
    for x, y in zip(_fingerprint(a.sim), _fingerprint(b.sim)):
        assert np.array_equal(x, y)
    assert a.record() == b.record()
    sa, sb = a.get_state(), b.get_state()
    assert sa.keys() == sb.keys()
    for k in sa:
        assert np.array_equal(np.asarray(sa[k]), np.asarray(sb[k])), k


def test_time_step_reported_and_too_large_refused():
    sim = _box_sim()
    assert 0 < sim.dt < sim.critical_dt
    assert sim.dt == pytest.approx(0.2 * sim.critical_dt)
    with pytest.raises(ScenarioError, match="critical time step"):
        _box_sim(dt=2 * sim.critical_dt)
    with pytest.raises(ScenarioError, match="integration.dt"):
        scenario_from_dict({"kind": "dem", "integration": {"dt": -1.0}})


def test_blow_up_names_step_particle_and_cause():
    """Far too soft for an impact at 50 m/s: the overlap exceeds the limit and the run
    stops with a message naming the step, the particles and the time step/stiffness."""
    p = Particles.create([[0, 0, 0], [2.1e-3, 0, 0]], 1e-3, density=2650.0, velocity=[[25, 0, 0], [-25, 0, 0]])
    sim = Simulation(p, [Material(kn=1e3)])
    with pytest.raises(SimulationError, match=r"step \d+: particles 0 and 1 overlap by .*time step.*stiffness"):
        sim.run(10000)


def test_non_finite_position_is_reported():
    p = Particles.create([[0, 0, 0], [0.01, 0, 0]], 1e-3, density=2650.0)
    sim = Simulation(p, [Material(kn=1e3)])
    sim.run(1)
    p.velocity[1, 0] = np.nan
    with pytest.raises(SimulationError, match="step 2: particle 1 has a non-finite position"):
        sim.run(1)


def test_external_forces_read_only_when_set_and_dashpot_estimates_only_when_needed():
    """The integrator skips ``force_ext`` when nothing can have set it and the predicted
    velocities when no dashpot reads them; neither may change what a user sees.  A force
    written into ``force_ext`` before ``run`` acts for exactly one step (then it is
    cleared); an operation that adds a force every step is applied every step; a
    dashpot that appears later starts from the half-step velocities."""
    def free_sphere():
        p = Particles.create([[0.0, 0.0, 0.0]], 1e-3, density=1000.0)
        return Simulation(p, [Material(kn=1e2, friction=0.0)], dt=1e-4)
    s = free_sphere()
    m = s.particles.mass[0]
    s.particles.force_ext[0, 0] = 2.0
    s.run(5)
    # one kick of F/m dt (1e-12: the round-off of a few multiply-adds)
    assert s.particles.velocity[0, 0] == pytest.approx(2.0 / m * 1e-4, rel=1e-12)
    assert not s.particles.force_ext.any()
    s = free_sphere()

    class Push:
        name = "push"

        def __call__(self, sim):
            sim.particles.force_ext[0, 1] += 1.0

    s.insert(Push(), before="contacts")
    s.run(4)
    assert s.particles.velocity[0, 1] == pytest.approx(4 * 1.0 / m * 1e-4, rel=1e-12)
    # no dashpot anywhere: the estimates are not kept; a damped wall added later gets fresh ones
    s = free_sphere()
    assert not s._viscous
    s.particles.velocity[0] = (0.0, 0.0, -0.3)
    s.walls = [PlaneWall(point=(0, 0, -5e-3), normal=(0, 0, 1), beta_n=0.3)]
    s._pack_walls()
    assert s._viscous and np.array_equal(s.vest, s.particles.velocity)

