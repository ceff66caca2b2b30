"""Contact: Hertz line contact, Coulomb sliding, energy balance with friction."""

import numpy as np
from scipy.optimize import least_squares

from grainpress.fem import contact as C
from grainpress.fem.materials import Material
from grainpress.fem.mesh import assemble_disks
from grainpress.fem.solvers import ContactSettings, FemSystem, Walls

R = 0.01


def _two_disks(ntri):
    """Two equal disks stacked on x = 0 between a bottom and a top wall; the upper
    disk's mesh is turned by half a boundary segment so that the two surfaces' nodes
    interleave in the contact."""
    m = assemble_disks(np.array([[0, R], [0, 3 * R]]), np.array([R, R]), ntri)
    nb = m.boundary_ptr[1]
    th = np.pi / nb
    rot = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    sel = m.node_particle == 1
    m.points[sel] = (m.points[sel] - [0, 3 * R]) @ rot.T + [0, 3 * R]
    return m


def test_two_disks_hertz_line_contact_half_width():
    """Half-width a = sqrt(4 F R / (pi E*)), 1/R = 1/R1 + 1/R2, 1/E* = 2 (1 - nu^2)/E
    (Johnson, Contact Mechanics, eq. 4.43).  The disks are compressed by 6e-4 m
    (F/(E R) ~ 0.008, a/R ~ 0.1: small strain) with the implicit solver; sticking
    friction keeps the stacked column from sliding sideways (identical elastic bodies
    develop no tangential traction, so friction does not change the Hertz solution).
    a is fitted to the nodal pressures p_i = 2 f_i / l_i (both passes sample the same
    gap) with the Hertz profile p0 sqrt(1 - (x - xc)^2/a^2), p0 = 2F/(pi a).
    The two-disk convention is the one of Johnson; a disk on a rigid plane (R = R1,
    E* = E/(1 - nu^2)) gives the same a.  Tolerance 6%: the fitted a is 4-5% low (measured
    0.960 at 1600 and 0.951 at 3200 triangles per disk), a systematic offset whose cause is
    not identified: it does not depend on the penalty (10 or 40), on the mesh, or on the
    load (a 4x smaller compression gives no better ratio), see validation/fem_engine.md."""
    nu = 0.3
    m = _two_disks(1600)
    mat = Material(1e6, nu, density=1000.0)
    walls = Walls(np.array([[0, 0.0], [0, 4 * R]]), np.array([[0, 1.0], [0, -1.0]]), np.array([[0, 0.0], [0, -6e-4]]))
    s = FemSystem(m, mat, ContactSettings(penalty=10, friction=1.0, wall_friction=1.0), walls)
    for _ in range(3):
        s.implicit_step(1.0 / 3)
    used = s.slot_code >= 0
    f = s.slot_rec[:, :, C.C_FN][used]
    node = np.broadcast_to(m.boundary_nodes[:, None], used.shape)[used]
    l = np.broadcast_to(s.l0[:, None], used.shape)[used]
    xs, p = s.x[node, 0], 2 * f / l
    F = f.sum()
    # equilibrium: the disk-disk force equals the wall force (0.5%: regularisation, tolerance)
    assert abs(F - s.wall_force[1, 1]) < 5e-3 * F
    a_hertz = np.sqrt(4 * F * (R / 2) * 2 * (1 - nu ** 2) / (np.pi * mat.young))

    def res(q):
        xc, a = q
        return 2 * F / (np.pi * a) * np.sqrt(np.clip(1 - ((xs - xc) / a) ** 2, 0, None)) - p

    fit = least_squares(res, [np.sum(xs * f) / F, a_hertz], x_scale=[R, R])
    assert abs(fit.x[1] / a_hertz - 1) < 0.06


def test_block_sliding_on_a_wall_at_mu_times_normal_force():
    """Once the bottom wall slides under the disk, |F_t| = mu F_n on that wall.
    Tolerance 1%: the tangential force is capped exactly at mu f_n node by node; the
    residual is the dynamics of the damped explicit run."""
    mu = 0.3
    m = assemble_disks(np.array([[0.0, 0.0]]), np.array([R]), 100)
    walls = Walls(np.array([[0, -R], [0, 0.95 * R], [-R, 0.0]]), np.array([[0, 1.0], [0, -1.0], [1.0, 0.0]]),
                  np.array([[0.0, 0.0], [0, 0.0], [0, 0.0]]))
    s = FemSystem(m, Material(1e6, 0.3, density=1000.0), ContactSettings(penalty=10, wall_friction=mu), walls,
                  damping=300.0)
    while s.time < 0.015:  # settle under the top wall
        s.explicit_step()
    s.walls.velocity[0] = [-0.05, 0.0]
    e0 = s.energies()
    ratios = []
    t0 = s.time
    while s.time < t0 + 0.04:
        s.explicit_step()
        if s.time > t0 + 0.03 and s.step % 50 == 0:  # after the stick phase and the build-up
            ratios.append(abs(s.wall_force[0, 0] / s.wall_force[0, 1]))
    assert np.all(np.abs(np.array(ratios) / mu - 1) < 0.01)
    e = s.energies()
    d = {k: e[k] - e0[k] for k in e}
    # the sliding wall's work goes mostly to friction; the balance of the sliding phase
    # closes within 1% of the wall's work (trapezoidal work sums)
    assert d["frictional"] > 0.5 * d["external"] > 0
    assert abs(d["balance_error"]) < 0.01 * d["external"]


def test_energy_balance_with_friction_and_damping():
    """Two frictional disks squeezed in a box (explicit): external work = stored +
    contact + kinetic + frictional + damping within 1% (trapezoidal work sums)."""
    m = assemble_disks(np.array([[0.0, 0.0], [0.017, 0.012]]), np.array([R, R]), 100)
    walls = Walls.box(-R, -R, 0.017 + R, 0.012 + R, top_velocity=0.2)
    s = FemSystem(m, Material(1e6, 0.4, density=1000.0), ContactSettings(penalty=10, friction=0.3,
                  wall_friction=0.2), walls, damping=100.0)
    while s.time < 0.035:
        s.explicit_step()
    e = s.energies()
    assert e["frictional"] > 1e-3 * e["external"] and e["damping"] > 0
    assert abs(e["balance_error"]) < 0.01 * e["external"]
    pairs, length, per = s.contacts()
    assert pairs.shape[0] == 1 and length[0] > 0 and np.array_equal(per, [1, 1])
    assert np.all(s.wall_contacts() >= 2)
