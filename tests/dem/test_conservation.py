"""Energy bookkeeping and momentum conservation."""

import numpy as np
import pytest

from grainpress.dem import Material, Particles, PeriodicCell, PlaneWall, Simulation, open_box
from grainpress.dem.packing import place_random


def _compressed_lattice(rng, k=2, overlap=0.05, r=1e-3, vstd=2e-3):
    """Face-centred cubic crystal (stable under compression), every neighbour pair
    overlapping by ``overlap`` r, small random velocities: contacts never open, the
    dynamics is smooth."""
    a = np.sqrt(2.0) * 2 * r * (1 - overlap / 2)  # cube edge; neighbour distance a/sqrt(2)
    basis = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]]) * a
    g = np.arange(k) * a
    corners = np.array(np.meshgrid(g, g, g, indexing="ij")).reshape(3, -1).T
    pos = (corners[:, None, :] + basis[None, :, :]).reshape(-1, 3) + a / 4
    p = Particles.create(pos, r, density=2650.0)
    p.velocity[:] = rng.normal(0, vstd, p.velocity.shape)
    p.velocity -= p.velocity.mean(axis=0)
    return p, PeriodicCell(size=(k * a,) * 3)


def test_energy_conserved_without_damping_or_friction(rng):
    """No damping, no friction, contacts that stay closed: leapfrog conserves energy up to
    a bounded O((omega dt)^2) oscillation without drift.  Over 1e5 steps: the oscillation
    stays below 2e-3 of the energy and the drift (difference of the means of the first and
    last 10% of the samples) below 2e-6 of it."""
    p, cell = _compressed_lattice(rng)
    sim = Simulation(p, [Material(kn=1e5, friction=0.0)], cell=cell, dt_safety=0.1)
    n_samples, every = 1000, 100
    e = np.empty(n_samples)
    for k in range(n_samples):
        sim.run(every)
        e[k] = sim.energy()["balance"]
    assert sim.step == 100000
    assert sim.energy()["dissipated"] == 0.0
    assert sim.n_contacts == 6 * p.n
    e0 = e.mean()
    assert np.abs(e - e0).max() < 2e-3 * e0
    drift = abs(e[-100:].mean() - e[:100].mean())
    assert drift < 2e-6 * e0


def test_linear_and_angular_momentum_conserved(rng):
    """A free cluster with friction and viscous damping (no walls, gravity, local damping):
    pair forces are equal and opposite and the tangential force acts at one contact point,
    so P = sum m v and L = sum (m x x v + I w) are conserved to round-off (1e-12 of the
    momentum scale)."""
    n = 60
    r = 1e-3 * rng.uniform(1, 2, n)
    pos = place_random(rng, r, np.zeros(3), np.full(3, 0.02))
    p = Particles.create(pos, r, density=2650.0)
    center = pos.mean(axis=0)
    p.velocity[:] = -5.0 * (pos - center) + rng.normal(0, 0.02, (n, 3))  # implode, then rebound
    p.angular_velocity[:] = rng.normal(0, 5.0, (n, 3))
    sim = Simulation(p, [Material(kn=1e4, ks=5e3, friction=0.4, beta_n=0.2, beta_s=0.2)], dt_safety=0.2)

    def momenta():
        P = (p.mass[:, None] * p.velocity).sum(axis=0)
        L = (np.cross(p.position, p.mass[:, None] * p.velocity) + p.inertia[:, None] * p.angular_velocity).sum(axis=0)
        return P, L

    sim.run(1)
    P0, L0 = momenta()
    sim.run(3000)
    P1, L1 = momenta()
    e = sim.energy()
    assert e["dissipated_friction"] > 0 and e["dissipated_viscous"] > 0  # contacts did slide and damp
    scale_p = (p.mass * np.linalg.norm(p.velocity, axis=1)).sum()
    scale_l = scale_p * 0.02
    assert np.abs(P1 - P0).max() < 1e-12 * scale_p
    assert np.abs(L1 - L0).max() < 1e-12 * scale_l


@pytest.mark.parametrize("dt_safety", [0.1, 0.05])
def test_energy_balance_closes(rng, dt_safety):
    """Deposition into a box with moving lid: kinetic + elastic + dissipated (friction,
    viscous, local) - work (gravity, walls) stays constant.  The terms are estimated at the
    integrator's stages, so the balance closes to O(omega dt): below 1.5% of the energy
    turned over at dt = 0.1 sqrt(m/k), and the error falls when dt is halved (checked in
    the second case: below 0.8%)."""
    n = 150
    r = 1e-3 * rng.uniform(1, 1.5, n)
    box = np.array([0.012, 0.012, 0.03])
    pos = place_random(rng, r, np.zeros(3), box)
    p = Particles.create(pos, r, density=2650.0)
    walls = open_box(np.zeros(3), box)
    walls[5].velocity = lambda t: (0.0, 0.0, -0.15 if t < 0.09 else 0.0)  # the lid comes down onto the bed
    walls[4].friction = 0.3
    sim = Simulation(p, [Material(kn=2e3, friction=0.4, beta_n=0.2, beta_s=0.1)], walls=walls, gravity=(0, 0, -9.81),
                     local_damping=0.05, dt_safety=dt_safety)
    sim.run(1)
    b0 = sim.energy()["balance"]
    sim.run(int(0.12 / sim.dt))
    e = sim.energy()
    turnover = e["work_gravity"] + abs(e["work_walls"]) + e["kinetic"]
    for key in ("dissipated_friction", "dissipated_viscous", "dissipated_local", "work_walls"):
        assert abs(e[key]) > 1e-3 * turnover, key
    tol = 0.015 if dt_safety == 0.1 else 0.008
    assert abs(e["balance"] - b0) < tol * turnover
