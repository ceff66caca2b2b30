"""Contact laws against analytic solutions."""

import math

import numpy as np
import pytest

from grainpress.dem import DRIVEN, Material, Particles, PlaneWall, Simulation
from grainpress.dem.laws import series


def _collide(sim, max_steps=200000):
    t_in = t_out = None
    for _ in range(max_steps):
        sim.run(1)
        c = sim.n_contacts
        if c and t_in is None:
            t_in = sim.time - sim.dt
        if t_in is not None and not c:
            t_out = sim.time - sim.dt
            break
    assert t_in is not None and t_out is not None, "no complete collision"
    return t_out - t_in


def test_normal_impact_duration_undamped(pair_sim):
    """Linear spring, two equal spheres: contact lasts pi sqrt(m*/kn) (half a period of
    the reduced-mass oscillator).  Contact kn = series(2e6, 2e6) = 1e6 N/m.  Tolerance
    1%: the duration is measured in whole steps (dt = 0.02 sqrt(m/k) -> 0.9% of it at most)."""
    sim = pair_sim(v=0.1, beta=0.0)
    m = sim.particles.mass[0]
    kn = float(series(2e6, 2e6))
    expected = math.pi * math.sqrt((m / 2) / kn)
    assert _collide(sim) == pytest.approx(expected, rel=0.01)


@pytest.mark.parametrize("beta", [0.1, 0.3, 0.6])
def test_normal_restitution_viscous(beta, pair_sim):
    """Linear spring-dashpot with c = 2 beta sqrt(m* kn): e = exp(-pi beta / sqrt(1 - beta^2))
    and contact time pi sqrt(m*/kn)/sqrt(1-beta^2); the dashpot is not clipped, as in the
    analytic solution.  Tolerances: contact time 1% (whole steps); e within
    2 beta omega dt (the tensile dashpot force at separation acts for up to one step too
    long or short: dv/v <= c dt/m* = 2 beta omega dt) plus 0.5%."""
    v = 0.1
    sim = pair_sim(v=v, beta=beta)
    m = sim.particles.mass[0]
    duration = _collide(sim)
    vrel = sim.particles.velocity[1, 0] - sim.particles.velocity[0, 0]
    e = vrel / v
    omega_dt = math.sqrt(1e6 / (m / 2)) * sim.dt
    e_th = math.exp(-math.pi * beta / math.sqrt(1 - beta**2))
    assert abs(e - e_th) <= 2 * beta * omega_dt + 0.005 * e_th
    assert duration == pytest.approx(math.pi * math.sqrt(m / 2 / 1e6) / math.sqrt(1 - beta**2), rel=0.01)


def test_yade_frictmat_stiffness():
    """kn = 2 E1 R1 E2 R2 / (E1 R1 + E2 R2), ks = ratio kn (YADE FrictMat), read back from
    the static force of a driven pair at a known overlap (exact to round-off)."""
    E, ratio, r1, r2 = 681e6, 0.385, 1.87e-3, 0.9e-3
    delta = 1e-6
    p = Particles.create([[0, 0, 0], [r1 + r2 - delta, 0, 0]], [r1, r2], density=1377.0, flags=DRIVEN)
    sim = Simulation(p, [Material(young=E, stiffness_ratio=ratio, friction=0.3)], dt_safety=0.1)
    sim.run(1)
    c = sim.contacts()
    kn = 2 * E * r1 * E * r2 / (E * r1 + E * r2)
    assert c["normal_force"][0] == pytest.approx(kn * delta, rel=1e-6)
    assert sim._ks[0] / sim._kn[0] == pytest.approx(ratio)


def test_hertz_force_overlap():
    """Hertz: F = 4/3 E* sqrt(R*) delta^(3/2), 1/E* = sum (1-nu^2)/E, R* = r1 r2/(r1 + r2),
    checked along a slow driven approach (no damping: the elastic force exactly; rtol 1e-6
    because the overlap itself is recomputed from positions)."""
    E, nu, r1, r2 = 1e8, 0.25, 1e-3, 2e-3
    v = 1e-3
    p = Particles.create([[0, 0, 0], [r1 + r2 + 1e-7, 0, 0]], [r1, r2], density=2000.0, flags=DRIVEN,
                         velocity=[[0, 0, 0], [-v, 0, 0]])
    sim = Simulation(p, [Material(young=E, poisson=nu, friction=0.5)], law="hertz", dt_safety=0.1)
    estar = 1.0 / (2 * (1 - nu**2) / E)
    rstar = r1 * r2 / (r1 + r2)
    seen = 0
    while seen < 5:
        sim.run(2000)
        c = sim.contacts()
        if len(c["overlap"]):
            d = c["overlap"][0]
            assert c["normal_force"][0] == pytest.approx(4 / 3 * estar * math.sqrt(rstar) * d**1.5, rel=1e-6)
            seen += 1


def _ball_on_floor(v0, mu, beta_w=0.5, r=1e-3, kn=1e5):
    g = 9.81
    m = 2650.0 * 4 / 3 * math.pi * r**3
    wall = PlaneWall(point=(0, 0, 0), normal=(0, 0, 1), kn=kn, ks=kn, friction=mu, beta_n=beta_w)
    kw = float(series(kn, kn))
    z0 = r - m * g / kw  # at rest on the floor: no bounce
    p = Particles.create([[0, 0, z0]], r, density=2650.0, velocity=[[v0, 0, 0]])
    return Simulation(p, [Material(kn=kn, ks=kn, friction=mu)], walls=[wall], gravity=(0, 0, -g), dt_safety=0.05)


def test_sliding_then_rolling_on_frictional_wall():
    """Solid sphere launched without spin on a frictional plane: it slides with deceleration
    mu g (Coulomb limit) until v = 5/7 v0 at t* = 2 v0 / (7 mu g), then rolls (v = w r).
    Tolerances: deceleration 1% (elastic tangential spring and normal oscillation),
    final speed and roll condition 1%."""
    v0, mu, g = 0.05, 0.3, 9.81
    sim = _ball_on_floor(v0, mu)
    p = sim.particles
    t_star = 2 * v0 / (7 * mu * g)
    # half-way through the slip: v = v0 - mu g t
    sim.run(int(0.5 * t_star / sim.dt))
    assert p.velocity[0, 0] == pytest.approx(v0 - mu * g * sim.time, rel=0.01)
    sim.run(int(1.5 * t_star / sim.dt))
    vx = p.velocity[0, 0]
    assert vx == pytest.approx(5 / 7 * v0, rel=0.01)
    # rolling without slip: v = w_y r (w_y > 0 for +x motion on a floor below)
    assert p.angular_velocity[0, 1] * p.radius[0] == pytest.approx(vx, rel=0.01)


def test_frictionless_wall_by_default():
    """Walls are frictionless unless given a friction: no spin-up, no deceleration."""
    g, r, kn = 9.81, 1e-3, 1e5
    m = 2650.0 * 4 / 3 * math.pi * r**3
    p = Particles.create([[0, 0, r - m * g / float(series(kn, np.inf))]], r, density=2650.0, velocity=[[0.05, 0, 0]])
    sim = Simulation(p, [Material(kn=kn, friction=0.5)], walls=[PlaneWall(point=(0, 0, 0), normal=(0, 0, 1))],
                     gravity=(0, 0, -g), dt_safety=0.05)
    sim.run(3000)
    assert p.velocity[0, 0] == 0.05
    assert np.all(p.angular_velocity == 0.0)


def test_local_damping_energy_loss_per_cycle():
    """Cundall's local damping on a linear oscillator (sphere resting on a wall under
    gravity, oscillating about equilibrium): the restoring force is scaled by (1 - delta)
    moving towards equilibrium and (1 + delta) moving away, so the amplitude shrinks by
    sqrt((1 - delta)/(1 + delta)) per half cycle and the energy by ((1-delta)/(1+delta))^2
    per cycle.  Tolerance 2% on the ratio over two cycles (peaks sampled at steps)."""
    delta, g, r, kn = 0.1, 9.81, 1e-3, 1e5
    m = 2650.0 * 4 / 3 * math.pi * r**3
    z_eq = r - m * g / kn  # rigid wall: contact stiffness = particle body stiffness
    amp = 0.5 * (r - z_eq)
    p = Particles.create([[0, 0, z_eq - amp]], r, density=2650.0)
    sim = Simulation(p, [Material(kn=kn)], walls=[PlaneWall(point=(0, 0, 0), normal=(0, 0, 1))],
                     gravity=(0, 0, -g), local_damping=delta, dt_safety=0.005)
    period = 2 * math.pi * math.sqrt(m / kn)
    n = int(2.2 * period / sim.dt)
    z = np.empty(n)
    for k in range(n):
        sim.run(1)
        z[k] = p.position[0, 2]
    u = z - z_eq
    lows = [k for k in range(1, n - 1) if u[k] < u[k - 1] and u[k] <= u[k + 1] and u[k] < 0]
    a0 = amp
    a2 = -u[lows[1]]  # after two full cycles
    ratio = (1 - delta) / (1 + delta)
    assert (a2 / a0) ** 2 == pytest.approx(ratio**4, rel=0.02)
