"""Implicit quasi-static load steps of the FEM assembly: Newton-Raphson.

:meth:`ImplicitSolver.step`: Newton-Raphson on the residual
R(x) = f_int(x) - f_contact(x) + c_reg (x - x_pred) at the prescribed wall/cell position
of the load step, consistent tangent (elements: see elements.tangent_coo; contact:
contact.contact_tangent_coo), line search on d . R(x + alpha d) (Crisfield),
scipy.sparse direct solve (SuperLU), step cutting on non-convergence.  x_pred is the affine predictor (the
positions mapped with the cell, or between opposite walls that moved).  The small
numerical viscosity c_reg = regularization * mu0 removes the rigid-body modes of free
particles (no particle is fixed in a box or a periodic cell); as it acts on the
departure from the affine predictor it does not resist the imposed deformation; its
work is reported as damping energy.  Limitation: with many sliding frictional contacts
(stick/slip switching between iterations) Newton may cycle and the step is cut until it
fails; frictional packings that rearrange are the explicit solver's job.  (Holding the
stick/slip state through a Newton solve and updating it between solves was tried: with a
1% Coulomb tolerance it converged on the square-lattice cell but needed more iterations,
392 against 337 over the first 15 load steps, and on a disk between mu = 0.5 plates the
slip directions of contacts with almost no tangential motion reversed from solve to solve;
see validation/fem_engine.md.)

Raises :class:`~grainpress.errors.SimulationError` when the step cannot be done (the state
is then that before the failed attempt).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..errors import SimulationError
from .state import FemState
from .system import FemAssembly


class ImplicitSolver:
    """Newton-Raphson load steps with the numerical viscosity ``regularization`` * mu0."""

    def __init__(self, regularization: float = 1e-4):
        self.regularization = float(regularization)

    def step(self, asm: FemAssembly, state: FemState, dt: float, max_iter: int = 40, tol: float = 1e-7,
             max_cuts: int = 8) -> None:
        """One quasi-static load step of duration dt (cut in halves on non-convergence)."""
        with asm.threads():
            self._step(asm, state, dt, max_iter, tol, max_cuts)

    def _step(self, asm, state, dt, max_iter, tol, max_cuts):
        remaining = dt
        cuts = 0
        h = dt
        while remaining > 1e-14 * dt:
            h = min(h, remaining)
            try:
                self._newton(asm, state, h, max_iter, tol)
                remaining -= h
            except SimulationError:
                cuts += 1
                if cuts > max_cuts:
                    raise SimulationError(
                        f"step {state.clock.step}: Newton-Raphson did not converge after {max_cuts} step cuts "
                        f"(load step {dt:.3g} s cut to {h:.3g} s); lower solver.load_step or raise "
                        "contact.penalty") from None
                h *= 0.5
        state.clock.step += 1

    def _newton(self, asm: FemAssembly, state: FemState, dt: float, max_iter: int, tol: float):
        kin, bd, cs, en = state.kinematics, state.boundary, state.contact, state.energy
        step = state.clock.step
        # 1. the walls and the cell to the end of the load step; the affine predictor
        x_n = kin.x.copy()
        slots = (cs.slot_code.copy(), cs.slot_a.copy(), cs.slot_b.copy(), cs.slot_rec.copy())
        wall_old = bd.wall_point.copy()
        cell_old = bd.cell.copy()
        wall_disp = asm.move_walls(state, dt)
        bd.cell = asm.cell_at(state, state.clock.time + dt)
        x = x_n.copy()
        if asm.periodic:  # affine predictor of the cell deformation
            sc = bd.cell / cell_old
            x = x * sc[None, :]
        else:  # affine predictor between opposite walls that moved
            n = asm.walls.normal
            for k in range(2):
                sel = np.abs(n[:, k]) > 0.5
                if sel.sum() < 2:
                    continue
                lo0, hi0 = wall_old[sel, k].min(), wall_old[sel, k].max()
                lo1, hi1 = bd.wall_point[sel, k].min(), bd.wall_point[sel, k].max()
                if (lo1, hi1) != (lo0, hi0) and hi0 > lo0:
                    x[:, k] = lo1 + (x[:, k] - lo0) * (hi1 - lo1) / (hi0 - lo0)
        creg = self.regularization * asm.material.mu
        ndof = x.size
        x_pred = x.copy()

        def residual(xx):
            try:
                t = asm.evaluate(state, xx, x_n, dt, wall_disp, bd.cell - cell_old)
            except SimulationError:
                return None, None
            r = (t["f_int"] - t["f_con"] + creg * (xx - x_pred)).ravel()
            return r, t

        def fail(msg):
            kin.x = x_n
            bd.wall_point = wall_old
            bd.cell = cell_old
            cs.slot_code, cs.slot_a, cs.slot_b, cs.slot_rec = slots
            raise SimulationError(msg)

        # 2. Newton iterations: tangent, direct solve, line search
        r, t = residual(x)
        if r is None:
            fail(f"step {step}: inverted element in the predictor")
        scale = max(float(np.abs(t["f_int"]).max()), float(np.abs(t["f_con"]).max()), 1e-12 * asm.material.mu)
        for it in range(max_iter):
            rn = float(np.linalg.norm(r))
            if rn <= tol * max(scale, 1e-30) * np.sqrt(ndof) and it > 0:
                break
            K = asm.tangent(state, x, t, dt)
            K = K + sp.identity(ndof, format="csc") * creg
            try:
                d = spla.spsolve(K, -r, permc_spec="MMD_AT_PLUS_A")
            except RuntimeError:
                fail(f"step {step}: singular tangent")
            if not np.all(np.isfinite(d)):
                fail(f"step {step}: singular tangent (non-finite Newton update)")
            d = d.reshape(-1, 2)
            xt, rt, tt = line_search(residual, x, r, d)
            if rt is None:
                fail(f"step {step}: inverted element in every line-search trial")
            x, r, t = xt, rt, tt
            scale = max(scale, float(np.abs(t["f_int"]).max()))
        else:
            fail(f"step {step}: no convergence in {max_iter} Newton iterations")
        # 3. converged: commit, works
        fo = state.forces
        fi, fw, fc = fo.f_int, fo.wall_force, fo.cell_force
        kin.x = x
        asm.commit(state)
        asm.work_increment(state, x_n, fi, fw, wall_disp, fc, bd.cell - cell_old)
        en.energy_damping += creg * float(np.sum((x - x_pred) * (x - x_n)))
        state.clock.time += dt


def line_search(residual, x, r, d, max_trials: int = 8):
    """Line search on g(alpha) = d . R(x + alpha d) (Crisfield): accept the full
    Newton step unless it overshoots (g(1) > 0.5 |g(0)|) or more than doubles |R| (a
    jump in the contact set); then find the root of g by Illinois regula falsi in
    [0, alpha]; inverted trials halve alpha.  ``residual(x)`` returns (R, trial) or
    (None, None) for an inverted configuration."""
    dv = d.ravel()
    g0 = float(dv @ r)
    r0 = np.linalg.norm(r)
    a_lo, g_lo = 0.0, g0
    a_hi, g_hi = 1.0, None
    alpha = 1.0
    best = (None, None, None)
    side = 0
    for _ in range(max_trials):
        xt = x + alpha * d
        rt, tt = residual(xt)
        if rt is None:
            a_hi, g_hi = alpha, None
            alpha = 0.5 * (a_lo + alpha)
            continue
        best = (xt, rt, tt)
        g = float(dv @ rt)
        grow = np.linalg.norm(rt) > 2.0 * r0
        if not grow and (g0 >= 0.0 or abs(g) <= 0.5 * abs(g0) or (g < 0.0 and alpha == 1.0)):
            return xt, rt, tt
        if g > 0.0 or grow:
            a_hi, g_hi = alpha, g
            if side == 1:
                g_lo *= 0.5
            side = 1
        else:
            a_lo, g_lo = alpha, g
            if side == -1 and g_hi is not None:
                g_hi *= 0.5
            side = -1
        if g_hi is None:
            alpha = 0.5 * (a_lo + a_hi)
        else:
            alpha = a_lo - g_lo * (a_hi - a_lo) / (g_hi - g_lo)
    if best[0] is not None:  # re-evaluate so that the work arrays match the point
        rt, tt = residual(best[0])
        return best[0], rt, tt
    return best
