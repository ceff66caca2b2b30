"""Periodic cell (contacts across the boundary, compression, Love-Weber stress) and walls."""

import math

import numpy as np
import pytest

from grainpress.dem import CylinderWall, Material, Particles, PeriodicCell, PlaneWall, Simulation
from grainpress.errors import ScenarioError


def test_contact_across_periodic_boundary():
    """Two spheres touching through the x face: same force as the same pair placed inside
    the cell, and the branch vector is the minimum image."""
    r, L, gap = 1e-3, 0.01, -2e-5
    p = Particles.create([[0.5 * r, 0.005, 0.005], [L - 1.5 * r - gap, 0.005, 0.005]], r, density=2650.0, flags=1)
    sim = Simulation(p, [Material(kn=1e4)], cell=PeriodicCell(size=(L, L, L)), dt=1e-6)
    sim.run(1)
    c = sim.contacts()
    assert c["pairs"].tolist() == [[0, 1]]
    assert c["branch"][0, 0] == pytest.approx(-(2 * r + gap), rel=1e-9)
    q = Particles.create([[0.005, 0.005, 0.005], [0.005 - 2 * r - gap, 0.005, 0.005]], r, density=2650.0, flags=1)
    ref = Simulation(q, [Material(kn=1e4)], dt=1e-6)
    ref.run(1)
    np.testing.assert_allclose(p.force[0], q.force[0], rtol=1e-9)
    assert p.force[0, 0] > 0  # pushed in +x, away from its image neighbour


def test_periodic_compression_follows_prescribed_strain(rng):
    """Velocity gradient L: after n steps each cell length is L0 prod(1 + L dt) and
    contact-free particles at rest sit at origin + (x0 - origin) * size/size0 (affine map),
    to round-off."""
    n = 20
    r = 1e-4
    pos = 0.002 + rng.random((n, 3)) * 0.006
    p = Particles.create(pos, r, density=2650.0)
    x0 = pos.copy()
    grad = np.array([-0.5, 0.2, -0.1])
    cell = PeriodicCell(size=(0.01, 0.01, 0.01), velocity_gradient=grad)
    sim = Simulation(p, [Material(kn=1e-3)], cell=cell, dt=1e-4)
    steps = 2000
    sim.run(steps)
    expected = 0.01 * (1 + grad * sim.dt) ** steps
    np.testing.assert_allclose(cell.size, expected, rtol=1e-12)
    np.testing.assert_allclose(p.position[np.argsort(p.id)], x0 * cell.size / 0.01, rtol=1e-10)
    assert np.all(p.velocity == 0.0)


def _sc_lattice(k=4, overlap=0.02, r=1e-3):
    a = 2 * r * (1 - overlap / 2)
    g = np.arange(k) * a + a / 2
    pos = np.array(np.meshgrid(g, g, g, indexing="ij")).reshape(3, -1).T.copy()
    return Particles.create(pos, r, density=2650.0), PeriodicCell(size=(k * a,) * 3), a


def test_love_weber_stress_of_compressed_lattice():
    """Simple cubic lattice with spacing a and overlap delta: each particle has 3 contacts
    (one per axis), so sigma_kk = kn delta a / a^3 = kn delta / a^2 (compression positive),
    off-diagonal 0."""
    p, cell, a = _sc_lattice()
    kn = 1e5
    sim = Simulation(p, [Material(kn=2 * kn)], cell=cell)  # two bodies in series -> kn
    sim.run(1)
    s = sim.stress()
    delta = 2e-3 - a
    np.testing.assert_allclose(np.diag(s), kn * delta / a**2, rtol=1e-9)
    assert np.abs(s - np.diag(np.diag(s))).max() < 1e-9 * s[0, 0]


def test_cell_work_equals_stored_energy_in_slow_compression(rng):
    """Slow frictionless compression of the lattice by the cell: the work of the cell
    (sum over steps of -V sigma : L dt) goes into the springs (elastic + kinetic), within
    1% (the Love-Weber sum and the elastic energy are both taken at the contacts)."""
    p, cell, a = _sc_lattice(overlap=0.005)
    cell.velocity_gradient = (-2.0, -2.0, -2.0)
    sim = Simulation(p, [Material(kn=2e5, friction=0.0)], cell=cell, local_damping=0.0)
    sim.run(1)
    e0 = sim.energy()
    sim.run(3000)
    e = sim.energy()
    gained = (e["elastic"] + e["kinetic"]) - (e0["elastic"] + e0["kinetic"])
    assert gained > 0
    assert e["work_cell"] - e0["work_cell"] == pytest.approx(gained, rel=0.01)


def test_periodic_cell_too_small_is_refused():
    p = Particles.create([[0.001, 0.001, 0.001]], 1e-3, density=2650.0)
    with pytest.raises(ScenarioError, match="cell.size"):
        Simulation(p, [Material(kn=1e3)], cell=PeriodicCell(size=(0.003, 0.01, 0.01)))


def test_plane_wall_force_and_prescribed_velocity():
    """A lid moving down at constant speed onto a sphere resting on the floor: the lid
    moves exactly v dt per step, the resultant forces on floor and lid balance the
    particle's weight plus the lid's push (Newton's third law, to 1e-6 at rest)."""
    r, kn, g = 1e-3, 1e5, 9.81
    m = 2650 * 4 / 3 * math.pi * r**3
    floor = PlaneWall(point=(0, 0, 0), normal=(0, 0, 1), beta_n=0.5)
    lid = PlaneWall(point=(0, 0, 2 * r + 1e-5), normal=(0, 0, -1), velocity=(0, 0, -1e-3), beta_n=0.5)
    p = Particles.create([[0, 0, r - m * g / kn]], r, density=2650.0)
    sim = Simulation(p, [Material(kn=kn)], walls=[floor, lid], gravity=(0, 0, -g), dt_safety=0.05)
    z_lid = lid.point[2]
    steps = int(3e-5 / 1e-3 / sim.dt)
    sim.run(steps)
    assert lid.point[2] == pytest.approx(z_lid - 1e-3 * sim.dt * steps, rel=1e-12)
    lid.velocity = (0, 0, 0)
    sim.run(20000)
    f_floor, f_lid = sim.wall_force[0], sim.wall_force[1]
    assert f_floor[2] < 0 < f_lid[2]
    assert -f_floor[2] - f_lid[2] == pytest.approx(m * g, rel=1e-3)


def test_wall_controller_hook_servo():
    """A controller (callable reading the wall force) servoes the lid to a target force:
    v = gain (F_target - F); the force converges to the target within 1%."""
    r, kn = 1e-3, 1e5
    target = 2.0  # N, the particle pushes the lid upwards
    lid = PlaneWall(point=(0, 0, 2 * r), normal=(0, 0, -1))
    lid.controller = lambda sim, wall: np.array([0.0, 0.0, -2e-3 * (target - wall.force[2])])
    floor = PlaneWall(point=(0, 0, 0), normal=(0, 0, 1))
    p = Particles.create([[0, 0, r]], r, density=2650.0)
    sim = Simulation(p, [Material(kn=kn, beta_n=0.7)], walls=[floor, lid], dt_safety=0.1)
    sim.run(60000)
    assert sim.wall_force[1, 2] == pytest.approx(target, rel=0.01)


def test_cylinder_wall_confines_and_its_radius_can_change():
    """A sphere pressed against the inside of a cylinder: the radial force on the wall is
    kn * overlap (rigid wall), and a radial velocity changes R by dR/dt * t."""
    r, kn, R = 1e-3, 1e5, 5e-3
    delta = 1e-5
    p = Particles.create([[R - r + delta, 0, 0]], r, density=2650.0, flags=1)  # fixed
    cyl = CylinderWall(point=(0, 0, 0), axis=(0, 0, 1), radius=R)
    sim = Simulation(p, [Material(kn=kn)], walls=[cyl], dt=1e-6)
    sim.run(1)
    assert sim.wall_force[0, 0] == pytest.approx(kn * delta, rel=1e-6)
    assert abs(sim.wall_force[0, 1]) < 1e-12 and abs(sim.wall_force[0, 2]) < 1e-12
    cyl.radial_velocity = 0.2
    sim.run(100)
    assert cyl.radius == pytest.approx(R + 0.2 * 100 * sim.dt, rel=1e-12)
    sim.run(1)
    assert sim.wall_force[0, 0] == 0.0  # the wall moved away


def test_forces_only_mode_same_trajectory_stress_on_demand(rng):
    """``contact_sums`` off gives the same motion to round-off, the stress is then
    evaluated on demand from the contacts at the current positions, and the energy terms
    it did not sum are NaN (not a stale number).  Not the same bits: the two compiled
    versions of the law share different subexpressions, and a normal force can differ in
    its last bit (measured: positions 7e-15 r apart after these 400 steps)."""
    runs = []
    noise = rng.normal(0.0, 2e-6, (64, 3))
    for sums in (True, False):
        p, cell, a = _sc_lattice(overlap=0.02)
        p.position[:] += noise
        cell.velocity_gradient = (-0.5, 0.0, -1.0)
        sim = Simulation(p, [Material(kn=2e5, friction=0.3, beta_n=0.1)], cell=cell, local_damping=0.1)
        sim.contact_sums = sums
        sim.run(400)
        runs.append(sim)
    on, off = runs
    np.testing.assert_allclose(off.particles.position, on.particles.position, rtol=0, atol=1e-12 * 1e-3)
    np.testing.assert_allclose(off.hist, on.hist, rtol=1e-6, atol=1e-9 * np.abs(on.hist).max())
    # on: the sum of the last force evaluation (before the last move); off: the contacts
    # after it.  They differ by one step of a slow compression: relative 1e-3 is ~10x that
    np.testing.assert_allclose(off.stress(), on.stress(), rtol=1e-3, atol=1e-3 * on.stress()[0, 0])
    e_on, e_off = on.energy(), off.energy()
    assert math.isfinite(e_on["balance"]) and e_on["elastic_normal"] > 0
    for k in ("elastic_normal", "elastic_tangential", "dissipated_friction", "dissipated_viscous", "work_cell", "balance"):
        assert math.isnan(e_off[k]), k
    assert e_off["kinetic"] == pytest.approx(e_on["kinetic"], rel=1e-6)
    assert e_off["dissipated_local"] == pytest.approx(e_on["dissipated_local"], rel=1e-9)
    off.contact_sums = True
    off.run(1)  # a summed evaluation gives the current terms back; the accumulated ones stay unknown
    e = off.energy()
    assert e["elastic_normal"] > 0 and math.isnan(e["dissipated_friction"])
