"""Contact: Coulomb sliding, energy balance with friction (the Hertz line contact is in
test_hertz.py)."""

import numpy as np
import scipy.sparse as sp

from grainpress.fem import contact as C
from grainpress.fem.materials import Material
from grainpress.fem.mesh import assemble_disks
from grainpress.fem.solvers import ContactSettings, FemSystem, Walls

R = 0.01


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


def test_windowed_closest_segment_matches_full_scan():
    """The windowed closest-segment search (start from the polar angle, index wrap-around
    without integer division, first-node angle precomputed by bounding_boxes for the
    unshifted master) finds the distance of a scan over all segments, for points near a
    noisy, rotated ellipse (as a deformed disk) and for a periodic image shift.  Exact
    equality: both evaluate the same segment distances, only the set scanned differs."""
    from grainpress.fem.contact import _closest_segment, _segment_d2, bounding_boxes
    rng = np.random.default_rng(7)
    m = 60
    t = np.sort(rng.uniform(0.0, 2 * np.pi, m)) + 1.3  # first node at an arbitrary angle
    r = 1.0 + 0.02 * rng.standard_normal(m)
    pts = np.column_stack([1.3 * r * np.cos(t), 0.8 * r * np.sin(t)]) @ np.array([[0.8, 0.6], [-0.6, 0.8]])
    perm = rng.permutation(m + 5)[:m]  # boundary nodes are indices into a larger point array
    x = rng.standard_normal((m + 5, 2))
    x[perm] = pts
    bn = perm.astype(np.int64)
    bptr = np.array([0, m], dtype=np.int64)
    bbox = np.zeros((1, 8))
    bounding_boxes(x, bn, bptr, bbox)
    cx, cy = bbox[0, 4], bbox[0, 5]
    assert bbox[0, 7] == np.arctan2(x[bn[0], 1] - cy, x[bn[0], 0] - cx)
    n_checked = 0
    for sx, sy in ((0.0, 0.0), (2.7, -1.9)):
        for _ in range(400):
            j = rng.integers(m)
            u = rng.uniform()
            a, b = x[bn[j]], x[bn[(j + 1) % m]]
            p = a + u * (b - a) + 0.05 * rng.standard_normal(2)  # near the boundary
            px, py = p[0] + sx, p[1] + sy
            d2, jb, xi = _closest_segment(x, bn, 0, m, px, py, sx, sy, cx + sx, cy + sy, bbox[0, 7])
            full = min(_segment_d2(x, bn, 0, m, k, px, py, sx, sy)[0] for k in range(m))
            assert 0 <= jb < m
            assert d2 == full
            assert _segment_d2(x, bn, 0, m, jb, px, py, sx, sy) == (d2, xi)
            n_checked += 1
    assert n_checked == 800


def _contact_tangent(s, x):
    t = s._evaluate(x, x, 0.0, np.zeros((0, 2)))
    r, c, v = C.contact_tangent_coo(x, s.mesh.boundary_nodes, t["code"], t["na"], t["nb"], t["rec"], s.l0, s.eps_n,
                                    s.eps_t, s.contact.friction, s.contact.wall_friction)
    return sp.coo_matrix((v, (r, c)), shape=(x.size, x.size)).toarray(), t


def test_normal_contact_tangent_matches_finite_differences():
    """Two frictionless disks pressed 10% of R into each other (deep, as when the pores of
    a lattice close): the contact tangent against central differences of minus the contact
    forces, on slave and master nodes in contact.  The penalty energy is smooth while no
    node changes segment, so the exact Hessian matches to the differencing error (step
    1e-9 R: below 1e-6 of the largest entry); the tangent without the rotation of the
    normal and the sliding of xi (the former one) is off by 26% of the largest entry here."""
    m = assemble_disks(np.array([[0.0, 0.0], [1.9 * R, 0.3 * R]]), np.array([R, R]), 100)
    s = FemSystem(m, Material(1e6, 0.4, density=1000.0), ContactSettings(penalty=10, tangential_ratio=0.0))
    x = m.points.copy()
    K, t = _contact_tangent(s, x)
    active = np.flatnonzero(t["code"][:, 0] != C.EMPTY)
    assert active.size >= 6 and t["rec"][active, 0, C.C_GAP].min() < -0.05 * R
    h = 1e-9 * R
    dofs = 2 * m.boundary_nodes[active]
    worst = 0.0
    for dof in np.concatenate([dofs, dofs + 1]):
        xp, xm = x.ravel().copy(), x.ravel().copy()
        xp[dof] += h
        xm[dof] -= h
        col = -(s._evaluate(xp.reshape(-1, 2), x, 0.0, np.zeros((0, 2)))["f_con"].ravel()
                - s._evaluate(xm.reshape(-1, 2), x, 0.0, np.zeros((0, 2)))["f_con"].ravel()) / (2 * h)
        worst = max(worst, np.abs(col - K[:, dof]).max())
    assert worst < 1e-6 * np.abs(K).max()
