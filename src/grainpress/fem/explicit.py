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

The step is the stable step of :meth:`~grainpress.fem.system.FemAssembly.stable_dt` times
``dt_safety``, recomputed every ``dt_update_every`` steps.  The quasi-static check is the
ratio of kinetic to stored energy, recorded every step.  Raises
:class:`~grainpress.errors.SimulationError` on inverted elements or a non-finite energy.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from ..errors import ScenarioError, SimulationError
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


class ExplicitSolver:
    """Central differences with mass-proportional damping ``damping`` = alpha [1/s] of
    the absolute velocity or of the velocity relative to the affine flow."""

    def __init__(self, damping: float = 0.0, damping_reference: str = "absolute", dt_safety: float = 0.8,
                 dt_update_every: int = 100):
        if damping_reference not in ("absolute", "affine"):
            raise ScenarioError(f"solver.damping_reference: 'absolute' or 'affine' (got {damping_reference!r})")
        self.damping = float(damping)
        self.damping_reference = damping_reference
        self.dt_safety = float(dt_safety)
        self.dt_update_every = int(dt_update_every)

    def stable_dt(self, asm: FemAssembly, state: FemState) -> float:
        """Critical central-difference step of the current configuration times safety."""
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
            clock.dt = self.stable_dt(asm, state)
        dt = clock.dt
        a = self.damping
        # 2. the damping reference field, 3. velocities and positions from the forces at x(n)
        ra, rb = self.reference_velocity(asm, state, dt)
        v_old = kin.v
        x_old = kin.x
        v_new = np.empty_like(v_old)
        x_new = np.empty_like(x_old)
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
                                  "lower solver.dt_safety or raise the damping")
