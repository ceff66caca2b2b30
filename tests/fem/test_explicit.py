"""Explicit solver with rigid walls: a disk compressed between plates."""

import numpy as np
import pytest

from grainpress.errors import SimulationError
from grainpress.fem.materials import Material
from grainpress.fem.mesh import assemble_disks
from grainpress.fem.solvers import ContactSettings, FemSystem, Walls
from thread_check import on_1_and_2_threads

R = 0.01


def compress(nu, ntri, strain_max=0.4, locking=False, vw=0.2, damping=200.0, target_dt=2e-6, nsample=9):
    """Disk of radius R between a fixed bottom and a top plate moving down at vw.

    Returns the sampled nominal strains, the plate force per unit thickness [N/m], the
    system and the largest kinetic/stored energy ratio after 10% strain."""
    m = assemble_disks(np.array([[0.0, 0.0]]), np.array([R]), ntri)
    mat = Material(1e6, nu, density=1000.0)
    walls = Walls(np.array([[0, -R], [0, R]]), np.array([[0, 1.0], [0, -1.0]]), np.array([[0, 0.0], [0, -vw]]))
    s = FemSystem(m, mat, ContactSettings(penalty=10.0), walls, damping=damping, target_dt=target_dt,
                  locking_reference=locking)
    eps, F, q = [0.0], [0.0], 0.0
    while eps[-1] < strain_max:
        s.explicit_step()
        eps.append((2 * R - (s.wall_point[1, 1] - s.wall_point[0, 1])) / (2 * R))
        F.append(0.5 * (s.wall_force[1, 1] - s.wall_force[0, 1]))
        if eps[-1] > 0.1:
            q = max(q, s.kinetic_energy() / s.stored)
    es = np.linspace(0, strain_max, nsample)[1:]
    return es, np.interp(es, eps, F), s, q


def pressure_jump(s):
    """Mean |p_e1 - p_e2| over element pairs sharing an edge, over the mean |p|."""
    st = s.element_stress()
    p = -(st[:, 0] + st[:, 1] + st[:, 3]) / 3
    tri = s.tri
    e = np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), axis=1)
    el = np.tile(np.arange(len(tri)), 3)
    key = e[:, 0] * 10 ** 7 + e[:, 1]
    o = np.argsort(key, kind="stable")
    same = np.where(key[o][1:] == key[o][:-1])[0]
    a, b = el[o][same], el[o][same + 1]
    return np.mean(np.abs(p[a] - p[b])) / np.mean(np.abs(p))


@pytest.mark.parametrize("nu", [0.3, 0.45, 0.495])
def test_plate_compression_converges_under_mesh_refinement(nu):
    """Force-displacement to 40% nominal strain on 50/100/200-triangle meshes.

    Tolerance: the two finest meshes agree within 3% beyond 10% strain (below, the
    force is small and the dynamic noise of the explicit run, KE/E ~ 1e-2, dominates);
    the response is quasi-static (KE/E < 5% after 10% strain)."""
    res = {n: compress(nu, n) for n in (50, 100, 200)}
    es = res[200][0]
    big = es >= 0.1
    f100, f200 = res[100][1][big], res[200][1][big]
    assert np.all(f200 > 0) and np.all(np.diff(res[200][1]) > 0)
    assert np.max(np.abs(f100 - f200) / f200) < 0.03
    assert res[200][3] < 0.05
    e = res[200][2].energies()
    # energy balance of the elastic, frictionless run: trapezoidal work sums, 1e-3
    assert abs(e["balance_error"]) < 1e-3 * e["external"]


def test_near_incompressibility_without_locking():
    """nu = 0.495 with average nodal pressure: nodal J within 2.5% of 1, a smooth pressure
    (mean jump across element edges below 0.6 of the mean pressure, while the plain
    locking triangle shows jumps larger than the pressure itself), and a response that
    does not stiffen when nu goes to 0.4999 (within 3%), whereas the plain triangle is
    more than 8% stiffer than the nodal-pressure element at 10-20% strain."""
    es, f495, s495, _ = compress(0.495, 100, 0.3)
    _, f4999, s4999, _ = compress(0.4999, 100, 0.3, target_dt=5e-7)
    _, flock, slock, _ = compress(0.495, 100, 0.3, locking=True)
    jn = s495._w["Jn"]
    assert np.all(np.abs(jn - 1) < 0.025)
    assert np.all(np.abs(s4999._w["Jn"] - 1) < 0.002)
    assert pressure_jump(s495) < 0.6
    assert pressure_jump(slock) > 1.0
    big = es >= 0.1
    assert np.max(np.abs(f4999[big] - f495[big]) / f495[big]) < 0.03
    mid = (es >= 0.1) & (es <= 0.2)
    assert np.all(flock[mid] > 1.08 * f495[mid])


def test_threads_give_bitwise_identical_results():
    """parallel_min_elements=0: the small mesh really runs on 2 threads (by default
    FemSystem runs meshes below PARALLEL_MIN_ELEMENTS on one thread).  The energies are
    parallel sums over a fixed number of chunks (step_energies, internal_forces): they
    must be bitwise the same too."""
    def run():
        m = assemble_disks(np.array([[0.0, 0.0]]), np.array([R]), 100)
        walls = Walls(np.array([[0, -R], [0, R]]), np.array([[0, 1.0], [0, -1.0]]), np.array([[0, 0.0], [0, -0.5]]))
        s = FemSystem(m, Material(1e6, 0.45, model="abaqus", g=[0.3], tau_g=[1e-3]), ContactSettings(friction=0.3,
                      wall_friction=0.3), walls, damping=50.0, parallel_min_elements=0,
                      damping_reference="affine")
        for _ in range(400):
            s.explicit_step()
        return s.x.copy(), s.wall_force.copy(), s.energies()
    a, b = on_1_and_2_threads(run)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert a[2]["stored"] > 0 and a[2]["damping"] != 0 and a[2]["kinetic_fluctuation"] > 0  # sums exercised
    assert a[2] == b[2]  # every energy bitwise equal


def test_threads_bitwise_identical_with_particle_contacts():
    """Two disks pressed together between plates, slightly offset sideways so that the
    frictional particle-particle contact slides: the parallel narrow phase (closest master
    segment, stick/slip history) and the reuse of the slot buffers (only slots that held a
    contact are zeroed) give bitwise the same state on 1 and 2 threads.  The assertion on
    particle-particle slots makes sure the path under test is really exercised."""
    def run():
        m = assemble_disks(np.array([[0.0, -R], [0.3 * R, R * 0.999]]), np.array([R, R]), 100)
        walls = Walls(np.array([[0, -2 * R], [0, 2 * R]]), np.array([[0, 1.0], [0, -1.0]]),
                      np.array([[0, 0.0], [0, -0.5]]))
        s = FemSystem(m, Material(1e6, 0.45), ContactSettings(friction=0.3, wall_friction=0.3), walls,
                      damping=50.0, parallel_min_elements=0)
        npp = 0
        for _ in range(300):
            s.explicit_step()
            npp = max(npp, int(np.sum(s.slot_code >= 0)))
        return s.x.copy(), s.wall_force.copy(), s.slot_rec.copy(), s.slot_code.copy(), npp, s.energies()
    a, b = on_1_and_2_threads(run)
    assert a[4] > 0  # particle-particle contact slots were active
    for u, w in zip(a[:4], b[:4]):
        assert np.array_equal(u, w)
    assert a[5] == b[5]  # energies (parallel chunked sums) bitwise equal


def test_blow_up_is_reported():
    m = assemble_disks(np.array([[0.0, 0.0]]), np.array([R]), 50)
    walls = Walls(np.array([[0, -R], [0, R]]), np.array([[0, 1.0], [0, -1.0]]), np.array([[0, 0.0], [0, -0.2]]))
    s = FemSystem(m, Material(1e6, 0.3), ContactSettings(), walls, dt_safety=3.0)
    with pytest.raises(SimulationError, match="step"):
        for _ in range(20000):
            s.explicit_step()


@pytest.mark.slow
@pytest.mark.parametrize("nu", [0.3, 0.45, 0.495])
def test_plate_compression_converged_fine_meshes(nu):
    """The issue's refinement study on the default-size meshes: 100/200/400 triangles,
    compressed to 40% nominal strain; the 200- and 400-triangle curves agree within 2.5%
    beyond 10% strain (measured at nu = 0.495: 1.6% at 35%, 2.1% at 40% strain, where the
    nearly incompressible disk is flattened most; 100 vs 400: 3.0%)."""
    res = {n: compress(nu, n, target_dt=1e-6) for n in (100, 200, 400)}
    es = res[400][0]
    big = es >= 0.1
    assert np.max(np.abs(res[200][1][big] - res[400][1][big]) / res[400][1][big]) < 0.025
    assert np.max(np.abs(res[100][1][big] - res[400][1][big]) / res[400][1][big]) < 0.04


def test_affine_damping_leaves_the_imposed_flow_undamped():
    """A disk moving with two walls that translate together (imposed flow: uniform
    velocity V, no strain) and touching neither: with damping of the absolute velocity its
    velocity decays by the exact discrete factor ((1 - a dt/2)/(1 + a dt/2)) per step; with
    damping relative to the affine wall-driven flow it keeps V (no force acts).  Tolerance
    1e-9 relative: round-off of the central-difference update only."""
    R = 0.01
    V = 0.1
    out = {}
    for ref in ("absolute", "affine"):
        m = assemble_disks(np.array([[0.0, 0.0]]), np.array([R]), 100)
        walls = Walls(np.array([[0.0, -2 * R], [0.0, 2 * R]]), np.array([[0.0, 1.0], [0.0, -1.0]]),
                      np.array([[0.0, V], [0.0, V]]))
        s = FemSystem(m, Material(1e6, 0.3, density=1000.0), ContactSettings(), walls, damping=50.0,
                      damping_reference=ref)
        s.v[:, 1] = V
        for _ in range(200):
            s.explicit_step()
        out[ref] = (s.v[:, 1].copy(), s.dt, s.step)
    v, dt, n = out["absolute"]
    c = (1 - 0.5 * 50.0 * dt) / (1 + 0.5 * 50.0 * dt)
    assert np.allclose(v, V * c ** n, rtol=1e-9, atol=0)
    v, dt, n = out["affine"]
    assert np.allclose(v, V, rtol=1e-9, atol=0)


def test_affine_reference_field_and_energy_balance_in_a_compressed_box():
    """The affine reference field interpolates the wall velocities (bottom 0, top -V) and
    the energy balance closes within 1% of the external work with affine damping (the
    damping work is that of the force -alpha m (v - v_ref))."""
    R = 0.01
    m = assemble_disks(np.array([[0.0, 0.0], [0.017, 0.012]]), np.array([R, R]), 100)
    walls = Walls.box(-R, -R, 0.017 + R, 0.012 + R, top_velocity=0.2)
    s = FemSystem(m, Material(1e6, 0.4, density=1000.0), ContactSettings(penalty=10, friction=0.3,
                  wall_friction=0.2), walls, damping=100.0, damping_reference="affine")
    a, b = s.reference_velocity(1e-6)
    for y, vy in ((-R, 0.0), (0.012 + R, -0.2)):
        assert abs(a[1] + b[1] * y - vy) < 1e-12
    assert a[0] == 0.0 and b[0] == 0.0  # fixed side walls
    while s.time < 0.035:
        s.explicit_step()
    e = s.energies()
    assert e["damping"] > 0 and e["frictional"] > 1e-3 * e["external"]
    assert abs(e["balance_error"]) < 0.01 * e["external"]
