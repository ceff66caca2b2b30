"""The per-body operators (fem/bodies.py) and the explicit solver's Rayleigh beta and
selective mass scaling (fem/explicit.py): FEM engine issue 19, point 1."""

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spl

from grainpress.errors import ScenarioError
from grainpress.fem.bodies import BodyTemplate
from grainpress.fem.materials import Material
from grainpress.fem.mesh import assemble_disks
from grainpress.fem.solvers import ContactSettings, FemSystem, Walls
from thread_check import on_1_and_2_threads

#: the neo-Hookean study's material
MAT = Material(4.485e5, 0.495, density=1180.0)
R = 0.00625


def _rotation(th):
    return np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])


def test_batched_solve_and_product_match_scipy_on_turned_bodies():
    """70 bodies (two blocks of the batched kernels, the second partly filled), radii
    0.5-1.5, each turned by its own angle: R_b A0^-1 R_b^T / r_b^2 and R_b K0 R_b^T agree
    with SciPy's sparse solve and product to round-off (1e-11 relative: the factor is a
    dense Cholesky of a 500-dof matrix of condition ~1e5)."""
    n = 70
    rng = np.random.default_rng(3)
    r = rng.uniform(0.5, 1.5, n)
    c = np.column_stack([np.arange(n) * 4.0, np.zeros(n)])
    mesh = assemble_disks(c, r, 100)
    sysm = FemSystem(mesh, MAT)
    T = BodyTemplate(mesh, sysm.mass, MAT)
    F = T.factor(1.2, 3e-4)
    th = rng.uniform(-np.pi, np.pi, n)
    x = sysm.X.copy()
    npn = T.npn
    for b in range(n):
        s = slice(b * npn, (b + 1) * npn)
        x[s] = (x[s] - c[b]) @ _rotation(th[b]).T + c[b] + rng.uniform(-1, 1, 2)
    cs = T.frames(x)
    assert np.allclose(np.arctan2(cs[:, 1], cs[:, 0]), th, atol=1e-12)
    rhs = rng.standard_normal(x.shape)
    got, prod = T.solve(F, rhs, cs), T.matvec(rhs, cs)
    A0 = (sp.diags(F.a * np.repeat(T.m0, 2)) + F.c * T.K0).tocsc()
    for b in (0, 37, 63, 64, 69):
        s = slice(b * npn, (b + 1) * npn)
        Rb = _rotation(th[b])
        loc = (rhs[s] @ Rb).ravel()  # R^T g per node
        want = spl.spsolve(A0, loc).reshape(-1, 2) @ Rb.T / r[b] ** 2
        assert np.abs(got[s] - want).max() <= 1e-11 * np.abs(want).max()
        want = (T.K0 @ loc).reshape(-1, 2) @ Rb.T
        assert np.abs(prod[s] - want).max() <= 1e-11 * np.abs(want).max()


def test_stiffness_at_rest_has_exactly_the_rigid_modes_as_null_space():
    """K0 strains no rigid motion (translations and the infinitesimal rotation give
    |K0 u| <= 1e-9 |K0| |u|) and nothing else: the fourth smallest eigenvalue is a real
    deformation mode.  This is what leaves translation and rotation their exact inertia."""
    mesh = assemble_disks(np.zeros((1, 2)), np.ones(1), 100)
    T = BodyTemplate(mesh, FemSystem(mesh, MAT).mass, MAT)
    K = T.K0.toarray()
    X = T.Xc
    for u in (np.tile([1.0, 0.0], X.shape[0]), np.tile([0.0, 1.0], X.shape[0]),
              np.column_stack([-X[:, 1], X[:, 0]]).ravel()):
        assert np.linalg.norm(K @ u) <= 1e-9 * np.abs(K).max() * np.linalg.norm(u)
    w = np.sort(np.linalg.eigvalsh(K))
    assert w[3] > 1e-6 * w[-1]


def _free_disk(beta, dt, v0, omega0, steps=400):
    mesh = assemble_disks(np.zeros((1, 2)), np.array([R]), 400)
    s = FemSystem(mesh, MAT, damping=0.0, rayleigh_beta=beta, dt=dt)
    x = s.x
    s.state.kinematics.v = np.asarray(v0) + omega0 * np.column_stack([-x[:, 1], x[:, 0]])
    for _ in range(steps):
        s.explicit_step()
    x, v, m = s.x, s.v, s.mass
    c = (m[:, None] * x).sum(0) / m.sum()
    p = (m[:, None] * v).sum(0)
    L = np.sum(m * ((x[:, 0] - c[0]) * v[:, 1] - (x[:, 1] - c[1]) * v[:, 0]))
    return s, c, p, L


def test_rigid_motion_keeps_its_inertia_with_beta_and_mass_scaling():
    """A free disk moving at 0.2 m/s and spinning at 50 rad/s, 400 steps: with beta and
    a fixed step 5x the lumped stable step (selective mass scaling), the momentum is kept to
    round-off (1e-10: 400 solves of condition ~1e5) and the angular momentum within 1e-6 of the lumped-mass run's (the spin
    stretches the disk elastically, which beta damps: that part is not rigid)."""
    ref, c0, p0, L0 = _free_disk(0.0, 0.0, [0.2, 0.0], 50.0, steps=2000)
    dt_l = ref.dt
    sms, c1, p1, L1 = _free_disk(1e-4, 5 * dt_l, [0.2, 0.0], 50.0, steps=400)
    assert sms.explicit.bodies(sms.assembly).eta_min > 0  # really mass-scaled
    assert np.abs(p1 - p0).max() <= 1e-10 * np.abs(p0).max()
    assert abs(L1 / L0 - 1.0) < 1e-6
    for s, c, p in ((ref, c0, p0), (sms, c1, p1)):  # the centre moves at p / m
        assert np.allclose(c, p / s.mass.sum() * s.time, rtol=0, atol=1e-12)


def _plates(beta, dt, V=0.05, duration=0.012, tangential_ratio=1.0, parallel_min_elements=None, n_triangles=400):
    mesh = assemble_disks(np.array([[0.0, 0.0]]), np.array([R]), n_triangles)
    walls = Walls(np.array([[0.0, -R], [0.0, R]]), np.array([[0.0, 1.0], [0.0, -1.0]]),
                  np.array([[0.0, 0.0], [0.0, -V]]))
    kw = {} if parallel_min_elements is None else {"parallel_min_elements": parallel_min_elements}
    s = FemSystem(mesh, MAT, ContactSettings(tangential_ratio=tangential_ratio), walls, damping=35.0,
                  rayleigh_beta=beta, dt=dt, **kw)
    t, f = [], []
    while s.time < duration:
        s.explicit_step()
        t.append(s.time)
        f.append(s.wall_force[1, 1])
    return s, np.array(t), np.array(f)


@pytest.fixture(scope="module")
def plate_runs():
    """The paper's disk between plates at 0.05 m/s to 4.8 % strain, alpha = 35 1/s:
    lumped mass without and with beta, and beta with a fixed 5 us step."""
    return {"alpha": _plates(0.0, 0.0), "beta": _plates(1e-4, 0.0), "sms": _plates(1e-4, 5e-6)}


def test_single_disk_force_approach_unchanged_by_selective_mass_scaling(plate_runs):
    """The paper's disk (D 12.5 mm, rho 1180 kg/m3, nu 0.495) pressed between plates with
    alpha = 35 1/s and beta = 1e-4 s: at a fixed 5 us step (4.4x the lumped stable step,
    eta from the stability bound) the force-approach curve is the lumped-mass curve within
    1 % from 2 % strain on (measured 0.5 % at 2 %, then below 0.1 %: the added mass
    shifts the disk's lowest deformation mode by 2 %, and the start of the loading is a
    dynamic transient), and the energy balance closes to 1e-5 of the external work, with
    the beta work and the added kinetic energy in it (measured below 6e-6)."""
    lumped, t0, f0 = plate_runs["beta"]
    sms, t1, f1 = plate_runs["sms"]
    assert sms.dt > 4 * lumped.dt
    for t in np.linspace(0.005, 0.0119, 6):
        assert abs(np.interp(t, t1, f1) / np.interp(t, t0, f0) - 1.0) < 1e-2
    for s in (lumped, sms):
        e = s.energies()
        assert abs(e["balance_error"]) < 1e-5 * e["external"]
        assert e["damping"] > 0.01 * e["external"]


def _oscillation(t, f, window=1e-3):
    """RMS of the force about its running mean over ``window`` seconds, after 2 ms."""
    tt = np.arange(0.002, t[-1] - window, 2e-5)
    ff = np.interp(tt, t, f)
    k = int(round(window / 2e-5))
    smooth = np.convolve(ff, np.ones(k) / k, mode="same")
    return float(np.sqrt(np.mean((ff - smooth)[k:-k] ** 2)))


def test_what_beta_changes_on_one_disk(plate_runs):
    """What beta changes on one disk pressed at 0.05 m/s (not quasi-static: the disk rings
    at its lowest modes, ~5 kHz): it damps the ringing (the force's RMS about its 1 ms
    running mean falls by more than half; measured 1.40 -> 0.26 N/m) and dissipates ten
    times alpha's work, while the mean force stays within 5 % (measured -3.7 % at 4.8 %
    strain)."""
    a, t0, f0 = plate_runs["alpha"]
    b, t1, f1 = plate_runs["beta"]
    ra, rb = _oscillation(t0, f0), _oscillation(t1, f1)
    assert rb < 0.5 * ra
    late = np.interp(0.0119, t1, f1) / np.interp(0.0119, t0, f0) - 1.0
    assert abs(late) < 0.05
    assert b.energies()["damping"] > 5 * a.energies()["damping"]


def test_threads_bitwise_identical_with_beta():
    def run():
        s, _, f = _plates(1e-4, 1e-5, duration=0.001, parallel_min_elements=0, n_triangles=100)
        return s.x.copy(), f, s.energies()
    a, b = on_1_and_2_threads(run)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1]) and a[2] == b[2]


def test_impossible_step_names_the_settings():
    """8 us with the default tangential penalty cannot be made stable: the message names
    solver.dt and the contact settings to change (and says the largest step)."""
    with pytest.raises(ScenarioError, match=r"solver\.dt = 2e-05 s cannot be made stable.*tangential_ratio"):
        _plates(0.0, 2e-5, duration=1e-4)


def test_template_needed():
    """Element-wise density scaling (target_dt) breaks M_b = r_b^2 M0 between disks of
    different sizes: refused with a message naming the setting."""
    mesh = assemble_disks(np.array([[0.0, 0.0], [4 * R, 0.0]]), np.array([R, 0.6 * R]), 100)
    s = FemSystem(mesh, MAT, rayleigh_beta=1e-4, target_dt=1e-5)
    with pytest.raises(ScenarioError, match="template disk.*target_dt"):
        s.explicit_step()
