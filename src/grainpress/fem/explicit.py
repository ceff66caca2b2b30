"""Explicit dynamics of the FEM assembly: lumped mass, central differences.

:meth:`ExplicitSolver.step`::

    v(n+1/2) = [(1 - alpha dt/2) v(n-1/2) + dt M^-1 (f_contact(n) - f_int(n))] / (1 + alpha dt/2)
    x(n+1)   = x(n) + dt v(n+1/2)

with mass-proportional damping C = alpha M (the alpha = 35 1/s of the neo-Hookean study),
acting on the absolute velocity (``damping_reference = "absolute"``) or on the velocity
relative to the affine flow imposed by the walls or the periodic cell (``"affine"``, see
:meth:`ExplicitSolver.reference_velocity`): damping the absolute velocity of a box compressed
at wall speed V adds a drag stress alpha rho phi V H / 2 that is proportional to V, which
is what made the stress-packing curve depend on the wall speed; the affine flow itself has
zero acceleration, so only the non-affine motion needs damping.  The kinetic energy of the
motion relative to the reference field is reported (``kinetic_fluctuation``) for the
quasi-static check.
A stiffness-proportional Rayleigh term C = beta K is not used: for central differences
the stable step with damping ratio xi_max = beta omega_max / 2 at the highest mesh
frequency is dt <= (2/omega_max)(sqrt(1 + xi_max^2) - xi_max) ~ 1/(beta omega_max^2); with
the study's beta = 1e-4 s and omega_max = 2 c_p/h ~ 5e5 1/s (nu = 0.495, h = 0.4 mm) that is
~ 4e-8 s instead of ~ 3e-6 s, a hundred times more steps (LMGC90 could afford beta because
its integrator is implicit).  Mass-proportional damping damps the low, quasi-static
modes that matter for settling, and costs nothing in stability.

**Rayleigh beta and selective mass scaling** (``rayleigh_beta`` > 0 or a fixed step ``dt``
above the lumped-mass stable step; every particle must be meshed from one template disk,
:mod:`~grainpress.fem.bodies`).  With C = alpha M + beta K_b and the mass
M_s = M + eta_b K_b per body b (K_b its co-rotated stiffness at rest)::

    A_b dv = dt [f_con(n) - f_int(n) - alpha M w - beta K_b w],   w = v(n-1/2) - v_ref
    A_b = (1 + alpha dt/2) M + (eta_b + beta dt/2) K_b
    v(n+1/2) = v(n-1/2) + dv,   x(n+1) = x(n) + dt v(n+1/2)

which is M_s (v(n+1/2) - v(n-1/2))/dt + C (vbar - v_ref) = f(n), vbar the mean of the two
half-step velocities: the damping is implicit (trapezoidal), so beta does not limit the
step (for central differences with implicit damping the bound is still Omega = omega dt
<= 2, whatever the damping), and the elastic and contact forces stay explicit.  The
bound is met for a step dt by eta: the smallest body's eta_min is the smallest value with
dt omega_max(eta) <= 2 dt_safety, omega_max the highest frequency of the template disk
(:meth:`~grainpress.fem.bodies.BodyTemplate.max_omega`) with contact springs of 4 eps_n l
normal and 4 eps_t l tangential on every boundary node (a node is slave of one segment
and master of about two, and the relative motion of two bodies doubles a spring's
effect).  The rigid-body modes keep their mass exactly: K_b does not strain them.  The
energies: damping work dt vbar . C (vbar - v_ref); the added kinetic energy
1/2 eta_b v^T K_b v (``kinetic_added``), part of the balance.

The step is the stable step of :meth:`~grainpress.fem.system.FemAssembly.stable_dt` times
``dt_safety``, recomputed every ``dt_update_every`` steps, or the fixed ``dt``.  The quasi-static check is the
ratio of kinetic to stored energy, recorded every step.  Raises
:class:`~grainpress.errors.SimulationError` on inverted elements or a non-finite energy.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sl
from numba import njit, prange

from ..errors import ScenarioError, SimulationError
from .bodies import BodyTemplate
from .state import FemState
from .system import ENERGY_CHUNKS, FemAssembly


@njit(cache=True, parallel=True)
def explicit_update(x, v, f_int, f_con, mass, dt, alpha, ref_a, ref_b, x_new, v_new):
    """Central-difference update with mass-proportional damping of the velocity relative
    to the reference field v_ref[n, k] = ref_a[k] + ref_b[k] x[n, k] (zero for damping of
    the absolute velocity)::

        v_new = [(1 - alpha dt/2) v + alpha dt v_ref + dt (f_con - f_int)/m] / (1 + alpha dt/2)
        x_new = x + dt v_new

    Returns nothing; the damping work is summed by :func:`step_energies`."""
    P = x.shape[0]
    c0 = 1.0 - 0.5 * alpha * dt
    c1 = 1.0 / (1.0 + 0.5 * alpha * dt)
    for n in prange(P):
        im = dt / mass[n]
        for k in range(2):
            vr = ref_a[k] + ref_b[k] * x[n, k]
            vn = (c0 * v[n, k] + alpha * dt * vr + im * (f_con[n, k] - f_int[n, k])) * c1
            v_new[n, k] = vn
            x_new[n, k] = x[n, k] + dt * vn


@njit(cache=True, parallel=True)
def step_energies(x_old, x_new, v_old, v_new, f_int_old, f_int_new, mass, dt, alpha, ref_a, ref_b, n_chunks):
    """(internal work increment (trapezoidal), damping work alpha dt m (vbar - v_ref) . vbar,
    kinetic energy, kinetic energy relative to v_ref at x_new) of one explicit step.

    Parallel over a fixed number ``n_chunks`` of contiguous node ranges (independent of the
    thread count): serial sums in node order within a chunk, then the chunk sums added in
    chunk order, so the result is bitwise the same for any number of threads.  (Each chunk
    works on views of its node range: indexing the whole arrays with a computed range was
    25 % slower.)"""
    P = x_old.shape[0]
    part = np.zeros((n_chunks, 4))
    for c in prange(n_chunks):
        n0 = c * P // n_chunks
        n1 = (c + 1) * P // n_chunks
        xo = x_old[n0:n1]
        xn = x_new[n0:n1]
        vo = v_old[n0:n1]
        vn = v_new[n0:n1]
        fo = f_int_old[n0:n1]
        fn = f_int_new[n0:n1]
        ms = mass[n0:n1]
        wi = 0.0
        wd = 0.0
        ke = 0.0
        kf = 0.0
        for n in range(n1 - n0):
            m = ms[n]
            for k in range(2):
                wi += 0.5 * (fo[n, k] + fn[n, k]) * (xn[n, k] - xo[n, k])
                vb = 0.5 * (vo[n, k] + vn[n, k])
                vr = ref_a[k] + ref_b[k] * xo[n, k]
                wd += alpha * dt * m * (vb - vr) * vb
                ke += 0.5 * m * vn[n, k] * vn[n, k]
                dv = vn[n, k] - (ref_a[k] + ref_b[k] * xn[n, k])
                kf += 0.5 * m * dv * dv
        part[c, 0] = wi
        part[c, 1] = wd
        part[c, 2] = ke
        part[c, 3] = kf
    wi = 0.0
    wd = 0.0
    ke = 0.0
    kf = 0.0
    for c in range(n_chunks):
        wi += part[c, 0]
        wd += part[c, 1]
        ke += part[c, 2]
        kf += part[c, 3]
    return wi, wd, ke, kf


@njit(cache=True, parallel=True)
def body_rhs(x, v, f_int, f_con, mass, dt, alpha, beta, ref_a, ref_b, y, rhs):
    """rhs = dt [f_con - f_int - alpha m w - beta y], w = v - v_ref(x), y = K_b w."""
    for n in prange(x.shape[0]):
        m = mass[n]
        for k in range(2):
            w = v[n, k] - (ref_a[k] + ref_b[k] * x[n, k])
            rhs[n, k] = dt * (f_con[n, k] - f_int[n, k] - alpha * m * w - beta * y[n, k])


@njit(cache=True, parallel=True)
def body_update(x, v, dv, dt, x_new, v_new):
    for n in prange(x.shape[0]):
        for k in range(2):
            vn = v[n, k] + dv[n, k]
            v_new[n, k] = vn
            x_new[n, k] = x[n, k] + dt * vn


@njit(cache=True, parallel=True)
def body_energies(v_old, dv, rhs, y, kref, mass, a, inv_c, eta, beta, dt, n_chunks):
    """(beta damping work dt beta vbar . K (vbar - v_ref), added kinetic energy
    1/2 eta v_new . K v_new) of a step: K dv = (rhs - a m dv) / c_b (from A_b dv = rhs, no
    product with K), K (vbar - v_ref) = y + K dv / 2, K v_new = y + kref + K dv (kref =
    K v_ref).  inv_c, eta per node.  Fixed chunks as :func:`step_energies`."""
    P = v_old.shape[0]
    part = np.zeros((n_chunks, 2))
    for c in prange(n_chunks):
        n0 = c * P // n_chunks
        n1 = (c + 1) * P // n_chunks
        wd = 0.0
        ka = 0.0
        for n in range(n0, n1):
            for k in range(2):
                z = (rhs[n, k] - a * mass[n] * dv[n, k]) * inv_c[n]
                vb = v_old[n, k] + 0.5 * dv[n, k]
                wd += dt * beta * vb * (y[n, k] + 0.5 * z)
                vn = v_old[n, k] + dv[n, k]
                ka += 0.5 * eta[n] * vn * (y[n, k] + kref[n, k] + z)
        part[c, 0] = wd
        part[c, 1] = ka
    wd = 0.0
    ka = 0.0
    for c in range(n_chunks):
        wd += part[c, 0]
        ka += part[c, 1]
    return wd, ka


class ExplicitSolver:
    """Central differences with mass-proportional damping ``damping`` = alpha [1/s] of
    the absolute velocity or of the velocity relative to the affine flow; with
    ``rayleigh_beta`` [s] the stiffness-proportional term too, and with ``dt`` [s] > 0 a
    fixed step, made stable by selective mass scaling where it exceeds the lumped-mass
    stable step (module docstring)."""

    def __init__(self, damping: float = 0.0, damping_reference: str = "absolute", dt_safety: float = 0.8,
                 dt_update_every: int = 100, rayleigh_beta: float = 0.0, dt: float = 0.0):
        if damping_reference not in ("absolute", "affine"):
            raise ScenarioError(f"solver.damping_reference: 'absolute' or 'affine' (got {damping_reference!r})")
        if not (rayleigh_beta >= 0.0 and dt >= 0.0):
            raise ScenarioError(f"solver.rayleigh_beta and solver.dt: >= 0 (got {rayleigh_beta}, {dt})")
        self.damping = float(damping)
        self.damping_reference = damping_reference
        self.dt_safety = float(dt_safety)
        self.dt_update_every = int(dt_update_every)
        self.rayleigh_beta = float(rayleigh_beta)
        self.fixed_dt = float(dt)
        #: per-body operators (built on the first step of an assembly, :meth:`bodies`)
        self._bodies: dict[int, "_BodyOps"] = {}

    @property
    def per_body(self) -> bool:
        """True when the step needs the per-body operators (beta or a fixed step)."""
        return self.rayleigh_beta > 0.0 or self.fixed_dt > 0.0

    def bodies(self, asm: FemAssembly) -> "_BodyOps":
        """The per-body operators of ``asm`` (template, factor, eta), built once."""
        ops = self._bodies.get(id(asm))
        if ops is None or ops.asm is not asm:
            ops = self._bodies[id(asm)] = _BodyOps(asm, self)
        return ops

    def stable_dt(self, asm: FemAssembly, state: FemState) -> float:
        """Critical central-difference step of the current configuration times safety
        (the lumped-mass step), or the fixed step."""
        if self.fixed_dt > 0.0:
            return self.fixed_dt
        return asm.stable_dt(state.kinematics.x, self.dt_safety)

    def reference_velocity(self, asm: FemAssembly, state: FemState, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """(a, b) of the damping reference field v_ref[n, k] = a[k] + b[k] x[n, k].

        ``absolute``: zero (damping of the absolute velocity, C = alpha M).  ``affine``: the
        homogeneous deformation imposed by the boundaries -- along each axis with two
        opposite walls the velocity interpolated linearly between them, in a periodic cell
        x_k (dL_k/dt)/L_k.  Damping the absolute velocity resists the imposed affine flow
        itself: a drag body force alpha rho v whose resultant on a box compressed at wall
        speed V is alpha rho phi V H / 2 per unit width, proportional to V (at the neo-Hookean
        study's alpha = 35 1/s with mass scaling it exceeds the stress at jamming, so the
        stress-packing curve depends on the wall speed).  The affine flow of a box
        compressed at constant wall speed has zero acceleration, so damping only the
        departure from it removes the kinetic energy of the non-affine motion
        (rearrangements, vibrations) without a rate-dependent stress."""
        a = np.zeros(2)
        b = np.zeros(2)
        if self.damping_reference != "affine" or dt <= 0.0:
            return a, b
        bd = state.boundary
        if asm.periodic:
            r = asm.cell_strain_rate
            if r > 0.0:
                L1 = asm.cell_at(state, state.clock.time + dt)
                b[:] = (L1 - bd.cell) / (dt * bd.cell)
            return a, b
        n = asm.walls.normal
        for k in range(2):
            sel = np.nonzero(np.abs(n[:, k]) > 0.5)[0]
            if sel.size < 2:
                continue
            lo = sel[np.argmin(bd.wall_point[sel, k])]
            hi = sel[np.argmax(bd.wall_point[sel, k])]
            x0, x1 = bd.wall_point[lo, k], bd.wall_point[hi, k]
            if x1 <= x0:
                continue
            v0, v1 = bd.wall_velocity[lo, k], bd.wall_velocity[hi, k]
            b[k] = (v1 - v0) / (x1 - x0)
            a[k] = v0 - b[k] * x0
        return a, b

    def step(self, asm: FemAssembly, state: FemState) -> None:
        """One central-difference step (see the module docstring)."""
        with asm.threads():
            self._step(asm, state)

    def _step(self, asm: FemAssembly, state: FemState) -> None:
        kin, bd, fo, en, clock = state.kinematics, state.boundary, state.forces, state.energy, state.clock
        # 1. the stable step (every dt_update_every steps)
        if clock.dt == 0.0 or (self.dt_update_every > 0 and clock.step % self.dt_update_every == 0):
            dt = self.stable_dt(asm, state)
            # the per-body factor depends on dt: keep the step until the stable step falls
            # below it (then 0.95 of it), instead of refactoring every dt_update_every steps
            if not self.per_body or clock.dt == 0.0 or dt < clock.dt:
                clock.dt = dt if not self.per_body or self.fixed_dt > 0.0 else 0.95 * dt
        dt = clock.dt
        a = self.damping
        # 2. the damping reference field, 3. velocities and positions from the forces at x(n)
        ra, rb = self.reference_velocity(asm, state, dt)
        v_old = kin.v
        x_old = kin.x
        v_new = np.empty_like(v_old)
        x_new = np.empty_like(x_old)
        if self.per_body:
            ops = self.bodies(asm)
            ops.prepare(dt, state)
            cs = ops.template.frames(x_old)
            w = v_old - (ra + rb * x_old) if (ra.any() or rb.any()) else v_old
            y = ops.template.matvec(w, cs)
            rhs = np.empty_like(v_old)
            body_rhs(x_old, v_old, fo.f_int, fo.f_con, asm.mass, dt, a, self.rayleigh_beta, ra, rb, y, rhs)
            dv = ops.template.solve(ops.factor, rhs, cs)
            body_update(x_old, v_old, dv, dt, x_new, v_new)
        else:
            explicit_update(x_old, v_old, fo.f_int, fo.f_con, asm.mass, dt, a, ra, rb, x_new, v_new)
        kin.x = x_new
        # 4. the walls and the cell to t(n+1)
        wall_disp = asm.move_walls(state, dt)
        cell_old = bd.cell
        bd.cell = asm.cell_at(state, clock.time + dt)
        # 5. forces at x(n+1), committed
        fi, fw, fc = fo.f_int, fo.wall_force, fo.cell_force
        asm.evaluate(state, kin.x, x_old, dt, wall_disp, bd.cell - cell_old)
        kin.v = v_new
        asm.commit(state)
        # 6. energies
        t = asm.trial
        wi, wd, ke, kf = step_energies(x_old, x_new, v_old, v_new, fi, t["f_int"], asm.mass, dt, a, ra, rb,
                                       ENERGY_CHUNKS)
        if self.per_body:
            kref = ops.template.matvec(ra + rb * x_old, cs) if (ra.any() or rb.any()) else np.zeros_like(y)
            wb, ka = body_energies(v_old, dv, rhs, y, kref, asm.mass, ops.factor.a, ops.inv_c, ops.eta, self.rayleigh_beta,
                                   dt, ENERGY_CHUNKS)
            wd += wb
            en.kinetic_added = ka
        en.energy_damping += wd
        en.energy_internal_work += wi
        dcell = bd.cell - cell_old
        en.energy_external += -0.5 * float(np.sum((fw + t["wall_force"]) * wall_disp))
        en.energy_external += 0.5 * float(np.sum((fc + t["cell_force"]) * dcell))
        en.kinetic_fluctuation = kf
        clock.time += dt
        clock.step += 1
        if not np.isfinite(ke) or not np.isfinite(en.stored):
            raise SimulationError(f"step {clock.step}: the explicit solution diverged (non-finite energy); "
                                  + ("lower solver.dt or solver.dt_safety" if self.fixed_dt > 0 else
                                     "lower solver.dt_safety or raise the damping"))


class _BodyOps:
    """The per-body operators of one assembly for an :class:`ExplicitSolver`: the
    template (:class:`~grainpress.fem.bodies.BodyTemplate`), eta_min (the smallest body's
    selective mass scaling), c, the factor of A0 for the current step, and per node
    eta_b and 1/(c r_b^2)."""

    def __init__(self, asm: FemAssembly, solver: ExplicitSolver):
        self.asm = asm
        self.solver = solver
        self.template = BodyTemplate(asm.mesh, asm.mass, asm.material)
        self.dt = -1.0
        self.factor = None
        self.eta_min = 0.0

    def boundary_springs(self) -> tuple[np.ndarray, np.ndarray, float]:
        """(kn, kt, r) of the smallest body: 4 eps l normal and tangential on each of its
        boundary nodes (see the module docstring), and its radius."""
        asm, T = self.asm, self.template
        b = int(np.argmin(T.radius))
        nbn = T.boundary.size
        l0 = asm.l0[b * nbn:(b + 1) * nbn]
        return 4.0 * asm.eps_n * l0, 4.0 * asm.eps_t * l0, float(T.radius[b])

    def required_eta(self, dt: float) -> float:
        """The smallest eta with dt omega_max(eta) <= 2 dt_safety for the smallest body
        (0 when the lumped mass already meets it); raises
        :class:`~grainpress.errors.ScenarioError` when no eta can (a contact spring on a
        soft surface mode: lower solver.dt, contact.penalty or contact.tangential_ratio)."""
        kn, kt, r = self.boundary_springs()
        T = self.template
        target = 2.0 * self.solver.dt_safety / dt
        if T.max_omega(r, 0.0, kn, kt) <= target:
            return 0.0
        lo, hi = 1e-3 * dt * dt, 1e4 * dt * dt
        if T.max_omega(r, hi, kn, kt) > target:
            best = 2.0 * self.solver.dt_safety / T.max_omega(r, hi, kn, kt)
            raise ScenarioError(
                f"solver.dt = {dt:.3g} s cannot be made stable by selective mass scaling with contact.penalty = "
                f"{self.asm.contact.penalty:g} and contact.tangential_ratio = {self.asm.contact.tangential_ratio:g}: "
                f"at most about {best:.3g} s; lower solver.dt, contact.penalty or contact.tangential_ratio")
        for _ in range(40):  # bisection in log eta, to 1 %
            mid = np.sqrt(lo * hi)
            if T.max_omega(r, mid, kn, kt) <= target:
                hi = mid
            else:
                lo = mid
            if hi / lo < 1.01:
                break
        return float(hi)

    def prepare(self, dt: float, state: FemState) -> None:
        """The factor of A0 for the step dt (rebuilt when dt changes)."""
        if dt == self.dt:
            return
        s, T = self.solver, self.template
        if s.fixed_dt > 0.0 and self.dt < 0.0:
            self.eta_min = self.required_eta(dt)
        half_beta = 0.5 * s.rayleigh_beta * dt
        r_min = float(T.radius.min())
        c = (self.eta_min + half_beta) / (r_min * r_min)
        self.factor = T.factor(1.0 + 0.5 * s.damping * dt, c)
        r2 = np.repeat(T.radius * T.radius, T.npn)
        # c = 0 (no beta, no added mass needed): A_b = a M_b, and K dv is not needed
        self.inv_c = 1.0 / (c * r2) if c > 0.0 else np.zeros_like(r2)
        self.eta = c * r2 - half_beta
        self.dt = dt

    def added_mass_report(self) -> dict[str, float]:
        """eta of the smallest and largest body [s^2], and the relative frequency shift
        of the template's lowest deformation mode at the largest eta_b r_min^2/r_b^2
        (the same for every body: their modes scale as 1/r)."""
        if self.factor is None:
            return {}
        T = self.template
        r = T.radius
        eta_b = self.factor.c * r * r - 0.5 * self.solver.rayleigh_beta * self.dt
        rel = float(np.max(eta_b / (r * r)))  # eta per unit r^2: what the lowest mode sees
        K = T.K0.toarray()
        M = np.diag(np.repeat(T.m0, 2))
        w0 = np.sqrt(np.sort(np.abs(sl.eigh(K, M, eigvals_only=True)))[3])
        w1 = np.sqrt(np.sort(np.abs(sl.eigh(K, M + rel * K, eigvals_only=True)))[3])
        return {"sms_eta_min": float(eta_b.min()), "sms_eta_max": float(eta_b.max()),
                "sms_lowest_mode_shift": float(w1 / w0 - 1.0)}
