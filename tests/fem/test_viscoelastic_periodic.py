"""Viscoelastic relaxation, periodic lattice cells and the implicit solver."""

import numpy as np
import pytest

from grainpress.errors import SimulationError
from grainpress.fem.materials import Material, relaxation_moduli
from grainpress.fem.mesh import assemble_disks, hexagonal_lattice_cell, square_lattice_cell
from grainpress.fem.solvers import ContactSettings, FemSystem, Walls

NO_WALL = np.zeros((0, 2))


def _ramp_response(g, tau, t, tr):
    """sigma(t)/sigma0 for a strain ramped linearly over [0, tr] and then held:
    1 - sum g_i [1 - (tau_i/tr)(exp(-(t - tr)/tau_i) - exp(-t/tau_i))] (t >= tr),
    the exact convolution of eq. (3); it tends to g(t) as tr -> 0."""
    out = np.ones_like(t)
    for gi, ti in zip(g, tau):
        out -= gi * (1 - ti / tr * (np.exp(-(t - tr) / ti) - np.exp(-t / ti)))
    return out


def _relax(mat, F, dt, nsteps):
    """Drive a small disk mesh homogeneously: x = F X applied in the first step, held."""
    m = assemble_disks(np.array([[0.0, 0.0]]), np.array([1e-3]), 30)
    s = FemSystem(m, mat)
    x = m.points @ F.T
    out = []
    for _ in range(nsteps):
        s._evaluate(x, s.x, dt, NO_WALL)
        s._commit()
        s.x = x
        out.append(s.element_stress()[0].copy())
    return s, np.array(out)


def test_relaxation_follows_analytic_shear_and_bulk_moduli():
    """Shear: sigma_xy(t) = G(t) gamma; bulk: mean stress(t) = K(t) (J - 1) (eqs. 3-4 of
    the viscoelastic-lattice study, ABAQUS form).  The recursive update is exact for a
    stress varying linearly over a step, so a strain applied over the first step matches
    the ramp convolution to round-off (1e-9); with dt = tau/2000 the ramp response is
    within 0.1% of the step response G(t), K(t) themselves."""
    mat = Material(1e6, 0.4, model="abaqus", g=[0.6, 0.2], tau_g=[0.5, 5.0], k=[0.7], tau_k=[0.2])
    dt = 1e-4
    n = 20000
    t = dt * np.arange(1, n + 1)
    gam = 1e-4
    s, st = _relax(mat, np.array([[1.0, gam], [0.0, 1.0]]), dt, n)
    ref = _ramp_response(mat.g, mat.tau_g, t, dt)
    assert np.allclose(st[:, 2] / (mat.mu * gam), ref, rtol=1e-9, atol=1e-12)
    G, K = relaxation_moduli(mat, t)
    assert np.allclose(st[:, 2] / gam, G, rtol=1e-3)
    e = 1e-4
    s, st = _relax(mat, np.array([[1.0 + e, 0.0], [0.0, 1.0]]), dt, n)
    mean = (st[:, 0] + st[:, 1] + st[:, 3]) / 3
    ref = _ramp_response(mat.k, mat.tau_k, t, dt)
    assert np.allclose(mean / (mat.bulk * e), ref, rtol=1e-9, atol=1e-12)
    # ABAQUS form: mean Cauchy stress K(t) (J - 1), J = 1 + e exactly
    assert np.allclose(mean / e, K, rtol=1e-3)


def test_viscous_dissipation_of_a_relaxation():
    """After a sudden (one-step) shear held for many relaxation times, the stored energy
    falls from the instantaneous mu gamma^2/2 to the relaxed g_inf mu gamma^2/2 and the
    difference is viscous dissipation (ALLCD); small strain, 1% tolerance (the one-step
    ramp dissipates a fraction dt/tau of the energy less, and the 1e-2 shear adds
    O(gamma^2) finite-strain terms)."""
    mat = Material(1e6, 0.3, model="abaqus", g=[0.5], tau_g=[0.01])
    m = assemble_disks(np.array([[0.0, 0.0]]), np.array([1e-3]), 30)
    s = FemSystem(m, mat)
    gam = 1e-2
    x = m.points @ np.array([[1.0, gam], [0.0, 1.0]]).T
    area = s.A0.sum()
    s._evaluate(x, s.x, 1e-5, NO_WALL)
    s._commit()
    s.x = x  # trapezoidal internal work of the jump from the unstressed state: 1/2 f . dx
    s._work_increment(m.points, np.zeros_like(x), np.zeros((0, 2)), NO_WALL, np.zeros(2), np.zeros(2))
    w0 = s.stored
    assert abs(w0 / (0.5 * mat.mu * gam ** 2 * area) - 1) < 0.01
    for _ in range(100):
        s._evaluate(x, x, 1e-3, NO_WALL)
        s._commit()
    assert abs(s.stored / (0.5 * 0.5 * mat.mu * gam ** 2 * area) - 1) < 0.01
    e = s.energies()
    assert abs(e["viscous"] / (0.5 * w0) - 1) < 0.01


def _lattice(kind, ntri, visco, friction=0.1, rate=0.03):
    """Unit cell of the viscoelastic-lattice study (d = 1 mm, G0 = 477.6 MPa, nu0 = 0.4,
    G0/Ginf = K0/Kinf = 85.5, tau = 0.55 s, friction 0.1 as in the study; a frictionless
    disk has a free rotation mode that the implicit solver's small regularisation does
    not control well)."""
    m = square_lattice_cell(1e-3, ntri) if kind == "square" else hexagonal_lattice_cell(1e-3, ntri)
    G0, nu0 = 477.6e6, 0.4
    E0 = 2 * G0 * (1 + nu0)
    g1 = 1 - 1 / 85.5
    kw = dict(g=[g1], tau_g=[0.55], k=[g1], tau_k=[0.55]) if visco else {}
    mat = Material(E0, nu0, density=1200.0, model="abaqus", **kw)
    return FemSystem(m, mat, ContactSettings(penalty=10, friction=friction), cell_strain_rate=rate)


def test_square_lattice_cell_equals_disk_between_four_walls():
    """By symmetry a square lattice under uniaxial strain is one disk between four
    walls (the lateral ones fixed; by symmetry nothing slides, so the friction 0.1 used
    to fix the disk's rotation mode exerts no force).  Cell stress and wall stress agree
    within 3% at 15% strain (both implicit; the image contact is penalty on both
    surfaces, the wall contact on one, which changes the contact compliance slightly)."""
    s = _lattice("square", 300, visco=False)
    d = 1e-3
    m = square_lattice_cell(d, 300)
    m.cell = None
    walls = Walls(np.array([[0, 0.0], [0, d], [0.0, 0], [d, 0]]), np.array([[0, 1.0], [0, -1.0], [1.0, 0], [-1.0, 0]]),
                  np.array([[0, 0.0], [0, -0.03 * d], [0, 0], [0, 0]]))
    w = FemSystem(m, s.material, ContactSettings(penalty=10, wall_friction=0.1), walls)
    for _ in range(10):
        s.implicit_step(0.5)
        w.implicit_step(0.5)
    assert abs(s.cell_strain() - 0.15) < 1e-12
    sig_cell = -s.cell_force[1] / s.cell[0]
    sig_wall = w.wall_force[1, 1] / d
    assert sig_cell > 0 and abs(sig_cell / sig_wall - 1) < 0.03
    assert abs(s.packing_fraction() - w.packing_fraction()) < 2e-3
    pairs, length, per = s.contacts()
    # the lattice disk touches its four neighbours (two image pairs, each at both ends)
    assert np.array_equal(per, [4]) and pairs.shape[0] == 2 and np.all(length > 0)
    assert np.array_equal(w.wall_contacts(), [4])


def test_viscoelastic_square_lattice_load_unload_implicit():
    """Rate-dependent loading of the square cell to 25% strain at 0.03 1/s and unloading
    (implicit).  Checks: stress rises monotonically on loading, unloading stress is lower
    at equal strain (viscous hysteresis), the porosity falls from 0.2146, viscous
    dissipation is positive and the energy balance closes within 1%."""
    s = _lattice("square", 300, visco=True)
    load, unload = [], []
    for _ in range(10):
        s.implicit_step(0.25 / 0.03 / 10)
        load.append((s.cell_strain(), -s.cell_force[1]))
    phi_min = 1 - s.packing_fraction()
    s.start_unloading()
    for _ in range(5):
        s.implicit_step(0.25 / 0.03 / 10)
        unload.append((s.cell_strain(), -s.cell_force[1]))
    load, unload = np.array(load), np.array(unload)
    assert np.all(np.diff(load[:, 1]) > 0)
    assert phi_min < 0.2146 - 0.05
    f_load_at = np.interp(unload[:, 0], load[:, 0], load[:, 1])
    assert np.all(unload[:, 1] < f_load_at)
    e = s.energies()
    assert e["viscous"] > 0
    assert abs(e["balance_error"]) < 0.01 * e["external"]


def test_hexagonal_cell_friction_matters():
    """Unlike the square cell, the hexagonal cell under uniaxial strain slides at its
    inclined contacts, so friction changes its stress (the design note's warning):
    friction 0.5 is more than 5% stiffer than frictionless at 8% strain (measured 13%).
    Explicit, elastic, mass-scaled and damped (kinetic/stored < 1e-3), with the energy
    balance closing within 1% in both runs, friction work included."""
    out = {}
    for mu in (0.0, 0.5):
        m = hexagonal_lattice_cell(1e-3, 100)
        s = FemSystem(m, Material(1e6, 0.4, density=1000.0), ContactSettings(penalty=10, friction=mu),
                      cell_strain_rate=3.2, damping=2000.0, target_dt=1e-5)
        while s.cell_strain() < 0.08:
            s.explicit_step()
        e = s.energies()
        assert e["kinetic"] < 1e-3 * e["stored"]
        assert abs(e["balance_error"]) < 0.01 * e["external"]
        out[mu] = -s.cell_force[1]
    assert out[0.5] > 1.05 * out[0.0] > 0


def test_implicit_and_explicit_agree_on_plate_compression():
    """Disk between plates, 20% strain: quasi-static explicit (damped) and implicit
    give the same plate force within 2% (explicit dynamic noise KE/E ~ 1e-3)."""
    R = 0.01
    res = {}
    for solver in ("explicit", "implicit"):
        m = assemble_disks(np.array([[0.0, 0.0]]), np.array([R]), 100)
        walls = Walls(np.array([[0, -R], [0, R]]), np.array([[0, 1.0], [0, -1.0]]), np.array([[0, 0.0], [0, -0.2]]))
        s = FemSystem(m, Material(1e6, 0.45, density=1000.0), ContactSettings(penalty=10, wall_friction=0.5), walls,
                      damping=200.0)
        if solver == "explicit":
            t_prev, f_prev = 0.0, 0.0
            while s.time < 0.02:
                t_prev, f_prev = s.time, s.wall_force[1, 1]
                s.explicit_step()
            # linear interpolation to t = 0.02 s between the last two steps
            w = (0.02 - t_prev) / (s.time - t_prev)
            res[solver] = (0.02, (1 - w) * f_prev + w * s.wall_force[1, 1])
            continue
        for _ in range(10):
            s.implicit_step(0.002)
        res[solver] = (s.time, s.wall_force[1, 1])
    assert abs(res["explicit"][0] - res["implicit"][0]) < 1e-9
    assert abs(res["explicit"][1] / res["implicit"][1] - 1) < 0.02


def test_implicit_divergence_is_reported():
    s = _lattice("square", 100, visco=False)
    with pytest.raises(SimulationError, match="Newton|inverted"):
        s.implicit_step(20.0, max_cuts=1)
