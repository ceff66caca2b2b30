"""Particle update: gather forces, walls, local damping and the leapfrog step, fused.

One pass over the particles, in fixed chunks (the chunk sums are reduced in chunk order,
so the result does not depend on the number of threads).  For particle i at step n:

1. ``F = F_ext + contact forces + wall forces``: the contact sums come from the domains
   of :func:`grainpress.dem.laws.contact_forces` (the particle's rows of ``facc``/``tacc``,
   ``rows[row_ptr[i]:row_ptr[i+1]]``), added in domain order; ``T`` likewise;
2. ``F += m g``;
3. Cundall's local non-viscous damping (Cundall 1987; PFC3D, YADE NewtonIntegrator),
   per component of force and torque: ``F_k -= delta_loc |F_k| sign(v_k)`` with ``v`` the
   estimate ``v_{n-1/2} + F/m dt/2`` of the on-step velocity;
4. leapfrog (velocity Verlet in kick-drift form): ``v_{n+1/2} = v_{n-1/2} + F/m dt``,
   ``w_{n+1/2} = w_{n-1/2} + T/I dt`` (spheres), ``x_{n+1} = x_n + (v_{n+1/2} + L (x_n -
   o)) dt``, where ``L`` is the periodic cell's diagonal velocity gradient and ``o`` its
   origin (velocities are fluctuations about the affine field);
5. the predicted on-step velocities ``v_{n+1/2} + a_n dt/2`` (and spins) are stored in
   ``vest``/``west``: the next force evaluation (step n+1, at ``x_{n+1}``) uses them for
   viscous damping and tangential slip, so that the dissipation ``c v^2 dt`` is
   evaluated at (a second-order estimate of) the on-step velocity (using the half-step
   velocity instead biases it by O(beta omega dt));
6. energy: the on-step velocity ``v_n = (v_{n-1/2} + v_{n+1/2})/2`` gives the kinetic
   energy at step n, and the work of each force over the step is ``F . v_n dt`` (exact
   for the leapfrog: ``KE(v_{n+1/2}) - KE(v_{n-1/2}) = F . v_n dt``).

Flags: 0 free, 1 fixed (never moves), 2 driven (keeps its velocity and spin, moves).

Walls (rigid, W of them): ``wtype`` 0 plane (point ``p``, unit normal ``n`` into the
domain, gap ``(x - p).n - r``), 1 cylinder (inner surface; axis point ``p``, unit axis
``n``, radius ``R``).  Linear or Hertz law as for pairs, with the wall as a body of its
own stiffness (``k_w`` or ``2 E_w r`` per wall, in series with the particle's), its own
friction (0 by default), history per (particle, wall).  The force each wall receives
from the particles is summed per wall, and so are the normal forces (signed, repulsive
positive): for a cylinder, whose resultant is about zero, that sum is its radial load.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

# acc slots written by the particle kernel (after the contact kernel's)
ACC_LOCAL = 12  # accumulated local-damping dissipation [J]
ACC_GRAVITY = 13  # accumulated work of gravity [J]
ACC_WALL_WORK = 14  # accumulated work of the walls on the particles [J]
ACC_KIN_T = 15  # current translational kinetic energy [J]
ACC_KIN_R = 16  # current rotational kinetic energy [J]
ACC_WALL_ELASTIC = 17  # current elastic energy of particle-wall contacts [J]
ACC_WALL_FRICTION = 18  # accumulated [J] (particle-wall friction)
ACC_WALL_VISCOUS = 19  # accumulated [J]
N_ACC = 20

_NP = 13  # fixed columns of the particle kernel's partial sums


@njit(cache=True, inline="always", error_model="numpy")
def _kick(v_old, f, inv_m, dt, dl):
    """Damped leapfrog kick of one component: new velocity ``v_{n+1/2}``, its on-step
    prediction ``v_{n+1/2} + a dt/2`` (what the next force evaluation uses for damping and
    slip), the on-step velocity ``v_n`` and the local-damping force ``damp`` (its
    dissipation is ``damp v_n dt``).  The sign of the velocity is taken without a branch
    (it is random from particle to particle, and the mispredictions cost half of the
    particle kernel with local damping on); without damping it is not computed at all
    (the test of ``dl`` goes the same way for every particle: 5 ns per particle less)."""
    damp = 0.0
    if dl > 0.0:
        v_est = v_old + 0.5 * dt * f * inv_m
        damp = dl * abs(f) * ((1.0 if v_est > 0.0 else 0.0) - (1.0 if v_est < 0.0 else 0.0))
    acc = (f - damp) * inv_m
    v_new = v_old + acc * dt
    return v_new, v_new + 0.5 * dt * acc, 0.5 * (v_old + v_new), damp


@njit(cache=True, parallel=True, error_model="numpy")
def advance_particles(
    pos, vel, angvel, vest, west, radius, mass, inertia, flags, material, kn_body, ks_body,
    force, torque, force_ext, torque_ext,
    facc, tacc, row_ptr, rows,
    wtype, wpoint, wnormal, wradius, wvel, wrvel, wkn, wks, wkmode, wmu, wbn, wbs, westar, wgstar, whist,
    law, gravity, local_damping, dt, vel_grad, origin, ref_pos, ref_scale,
    chunk, partial, acc, wall_force, wall_normal, info, use_ext=True, store_est=True,
):
    """One leapfrog step of every particle (see the module docstring).

    ``info`` receives: [0] largest squared displacement since the last rebuild (affine
    part excluded), [1] first particle with a non-finite position (-1 if none), [2]
    largest particle-wall overlap / radius, [3] its particle, [4] the largest radius.  ``wall_force`` (W, 3)
    receives the force of the particles on each wall, ``wall_normal`` (W,) the sum of
    their normal force magnitudes (for a cylinder, the radial load of its pressure).

    ``use_ext`` False: ``force_ext``/``torque_ext`` are known to be zero and are neither
    read nor cleared.  ``store_est`` False: no dashpot needs the predicted velocities
    (no viscous damping anywhere), ``vest``/``west`` are left as they are.  Both only
    save memory traffic; the trajectory is the same."""
    n = pos.shape[0]
    nw = wtype.shape[0]
    nch = (n + chunk - 1) // chunk
    gx = gravity[0]
    gy = gravity[1]
    gz = gravity[2]
    dl = local_damping
    for c in prange(nch):
        lo = c * chunk
        hi = min(n, lo + chunk)
        s_loc = 0.0
        s_grav = 0.0
        s_wall = 0.0
        s_kt = 0.0
        s_kr = 0.0
        s_wel = 0.0
        s_wfr = 0.0
        s_wvi = 0.0
        s_disp = 0.0
        bad = -1
        w_ratio = -1.0
        w_idx = -1
        r_max = 0.0
        for w in range(nw):
            for q in range(4):
                partial[c, _NP + 4 * w + q] = 0.0
        for i in range(lo, hi):
            ri = radius[i]
            r_max = max(r_max, ri)
            # external forces, then the contact domains' sums in domain order (see
            # grainpress.dem.laws.contact_forces)
            F0 = 0.0
            F1 = 0.0
            F2 = 0.0
            T0 = 0.0
            T1 = 0.0
            T2 = 0.0
            if use_ext:
                F0 = force_ext[i, 0]
                F1 = force_ext[i, 1]
                F2 = force_ext[i, 2]
                T0 = torque_ext[i, 0]
                T1 = torque_ext[i, 1]
                T2 = torque_ext[i, 2]
            for q in range(row_ptr[i], row_ptr[i + 1]):
                r = rows[q]
                F0 += facc[r, 0]
                F1 += facc[r, 1]
                F2 += facc[r, 2]
                T0 += tacc[r, 0]
                T1 += tacc[r, 1]
                T2 += tacc[r, 2]
            mi = mass[i]
            # walls
            for w in range(nw):
                px = pos[i, 0] - wpoint[w, 0]
                py = pos[i, 1] - wpoint[w, 1]
                pz = pos[i, 2] - wpoint[w, 2]
                ax = wnormal[w, 0]
                ay = wnormal[w, 1]
                az = wnormal[w, 2]
                if wtype[w] == 0:
                    s = px * ax + py * ay + pz * az
                    delta = ri - s
                    nx = ax
                    ny = ay
                    nz = az
                    uwx = wvel[w, 0]
                    uwy = wvel[w, 1]
                    uwz = wvel[w, 2]
                else:
                    t = px * ax + py * ay + pz * az
                    ex = px - t * ax
                    ey = py - t * ay
                    ez = pz - t * az
                    rho = np.sqrt(ex * ex + ey * ey + ez * ez)
                    delta = rho + ri - wradius[w]
                    if delta > 0.0 and rho > 0.0:
                        nx = -ex / rho
                        ny = -ey / rho
                        nz = -ez / rho
                    else:
                        nx = 0.0
                        ny = 0.0
                        nz = 0.0
                    uwx = wvel[w, 0] - wrvel[w] * nx
                    uwy = wvel[w, 1] - wrvel[w] * ny
                    uwz = wvel[w, 2] - wrvel[w] * nz
                if delta <= 0.0:
                    whist[i, w, 0] = 0.0
                    whist[i, w, 1] = 0.0
                    whist[i, w, 2] = 0.0
                    continue
                lever = ri - 0.5 * delta
                # velocity of the particle's contact point (at -lever n) relative to the wall
                rx = -lever * nx
                ry = -lever * ny
                rz = -lever * nz
                vx = vel[i, 0] + angvel[i, 1] * rz - angvel[i, 2] * ry - uwx
                vy = vel[i, 1] + angvel[i, 2] * rx - angvel[i, 0] * rz - uwy
                vz = vel[i, 2] + angvel[i, 0] * ry - angvel[i, 1] * rx - uwz
                vn = vx * nx + vy * ny + vz * nz
                vtx = vx - vn * nx
                vty = vy - vn * ny
                vtz = vz - vn * nz
                qx = vest[i, 0] + west[i, 1] * rz - west[i, 2] * ry - uwx
                qy = vest[i, 1] + west[i, 2] * rx - west[i, 0] * rz - uwy
                qz = vest[i, 2] + west[i, 0] * ry - west[i, 1] * rx - uwz
                vne = qx * nx + qy * ny + qz * nz
                vtex = qx - vne * nx
                vtey = qy - vne * ny
                vtez = qz - vne * nz
                if law == 0:
                    kw = wkn[w] * (2.0 * ri if wkmode[w] == 1 else 1.0)
                    ksw = wks[w] * (2.0 * ri if wkmode[w] == 1 else 1.0)
                    kn = 1.0 / (1.0 / kn_body[i] + 1.0 / kw)
                    kt = 1.0 / (1.0 / ks_body[i] + 1.0 / ksw)
                    fn_el = kn * delta
                    e_n = 0.5 * fn_el * delta
                else:
                    root = np.sqrt(ri * delta)
                    kn = 2.0 * westar[w, material[i]] * root
                    kt = 8.0 * wgstar[w, material[i]] * root
                    fn_el = (2.0 / 3.0) * kn * delta
                    e_n = 0.4 * fn_el * delta
                cn = 2.0 * wbn[w] * np.sqrt(mi * kn) if wbn[w] > 0.0 else 0.0
                fn = fn_el - cn * vne
                tx = 0.0
                ty = 0.0
                tz = 0.0
                mu = wmu[w]
                if mu > 0.0:
                    f0 = whist[i, w, 0]
                    f1 = whist[i, w, 1]
                    f2 = whist[i, w, 2]
                    old2 = f0 * f0 + f1 * f1 + f2 * f2
                    if old2 > 0.0:
                        fdn = f0 * nx + f1 * ny + f2 * nz
                        f0 -= fdn * nx
                        f1 -= fdn * ny
                        f2 -= fdn * nz
                        new2 = f0 * f0 + f1 * f1 + f2 * f2
                        if new2 > 0.0:
                            sc = np.sqrt(old2 / new2)
                            f0 *= sc
                            f1 *= sc
                            f2 *= sc
                    f0 -= kt * vtx * dt
                    f1 -= kt * vty * dt
                    f2 -= kt * vtz * dt
                    ft2 = f0 * f0 + f1 * f1 + f2 * f2
                    limit = mu * fn_el
                    if ft2 > limit * limit:
                        ftrial = np.sqrt(ft2)
                        sc = limit / ftrial
                        f0 *= sc
                        f1 *= sc
                        f2 *= sc
                        s_wfr += (ftrial - limit) * limit / kt
                        s_wel += 0.5 * limit * limit / kt
                        tx = f0
                        ty = f1
                        tz = f2
                        s_wvi += cn * vne * vne * dt
                    else:
                        s_wel += 0.5 * ft2 / kt
                        tx = f0
                        ty = f1
                        tz = f2
                        if wbs[w] > 0.0:
                            cs = 2.0 * wbs[w] * np.sqrt(mi * kt)
                            tx -= cs * vtex
                            ty -= cs * vtey
                            tz -= cs * vtez
                            s_wvi += (cn * vne * vne + cs * (vtex * vtex + vtey * vtey + vtez * vtez)) * dt
                        else:
                            s_wvi += cn * vne * vne * dt
                    whist[i, w, 0] = f0
                    whist[i, w, 1] = f1
                    whist[i, w, 2] = f2
                else:
                    s_wvi += cn * vne * vne * dt
                s_wel += e_n
                fx = fn * nx + tx
                fy = fn * ny + ty
                fz = fn * nz + tz
                F0 += fx
                F1 += fy
                F2 += fz
                # torque of the tangential force at the contact point: r x F_t
                T0 += ry * tz - rz * ty
                T1 += rz * tx - rx * tz
                T2 += rx * ty - ry * tx
                partial[c, _NP + 4 * w + 0] -= fx
                partial[c, _NP + 4 * w + 1] -= fy
                partial[c, _NP + 4 * w + 2] -= fz
                partial[c, _NP + 4 * w + 3] += fn
                s_wall += (fx * uwx + fy * uwy + fz * uwz) * dt
                ratio = delta / ri
                if ratio > w_ratio:
                    w_ratio = ratio
                    w_idx = i
            force[i, 0] = F0
            force[i, 1] = F1
            force[i, 2] = F2
            torque[i, 0] = T0
            torque[i, 1] = T1
            torque[i, 2] = T2
            if use_ext:
                force_ext[i, 0] = 0.0
                force_ext[i, 1] = 0.0
                force_ext[i, 2] = 0.0
                torque_ext[i, 0] = 0.0
                torque_ext[i, 1] = 0.0
                torque_ext[i, 2] = 0.0
            fl = flags[i]
            if fl == 0:
                F0 += mi * gx
                F1 += mi * gy
                F2 += mi * gz
                inv_m = 1.0 / mi
                inv_i = 1.0 / inertia[i]
                ii = inertia[i]
                v0, e0, b0, h0 = _kick(vel[i, 0], F0, inv_m, dt, dl)
                v1, e1, b1, h1 = _kick(vel[i, 1], F1, inv_m, dt, dl)
                v2, e2, b2, h2 = _kick(vel[i, 2], F2, inv_m, dt, dl)
                vel[i, 0] = v0
                vel[i, 1] = v1
                vel[i, 2] = v2
                w0, u0, c0, k0 = _kick(angvel[i, 0], T0, inv_i, dt, dl)
                w1, u1, c1, k1 = _kick(angvel[i, 1], T1, inv_i, dt, dl)
                w2, u2, c2, k2 = _kick(angvel[i, 2], T2, inv_i, dt, dl)
                angvel[i, 0] = w0
                angvel[i, 1] = w1
                angvel[i, 2] = w2
                if store_est:
                    vest[i, 0] = e0
                    vest[i, 1] = e1
                    vest[i, 2] = e2
                    west[i, 0] = u0
                    west[i, 1] = u1
                    west[i, 2] = u2
                s_grav += mi * (gx * b0 + gy * b1 + gz * b2) * dt
                s_kt += 0.5 * mi * (b0 * b0 + b1 * b1 + b2 * b2)
                s_kr += 0.5 * ii * (c0 * c0 + c1 * c1 + c2 * c2)
                if dl > 0.0:
                    s_loc += (h0 * b0 + h1 * b1 + h2 * b2 + k0 * c0 + k1 * c1 + k2 * c2) * dt
            elif fl == 2:
                for q in range(3):
                    vest[i, q] = vel[i, q]
                    west[i, q] = angvel[i, q]
                    s_kt += 0.5 * mi * vel[i, q] * vel[i, q]
                    s_kr += 0.5 * inertia[i] * angvel[i, q] * angvel[i, q]
            disp2 = 0.0
            for q in range(3):
                x = pos[i, q]
                if fl != 1:
                    x = x + (vel[i, q] + vel_grad[q] * (x - origin[q])) * dt
                    pos[i, q] = x
                u = x - (origin[q] + (ref_pos[i, q] - origin[q]) * ref_scale[q])
                disp2 += u * u
            if disp2 > s_disp:
                s_disp = disp2
            if not np.isfinite(disp2) and bad < 0:  # a non-finite position makes disp2 so
                bad = i
        partial[c, 0] = s_loc
        partial[c, 1] = s_grav
        partial[c, 2] = s_wall
        partial[c, 3] = s_kt
        partial[c, 4] = s_kr
        partial[c, 5] = s_wel
        partial[c, 6] = s_wfr
        partial[c, 7] = s_wvi
        partial[c, 8] = s_disp
        partial[c, 9] = bad
        partial[c, 10] = w_ratio
        partial[c, 11] = w_idx
        partial[c, 12] = r_max
    acc[ACC_KIN_T] = 0.0
    acc[ACC_KIN_R] = 0.0
    acc[ACC_WALL_ELASTIC] = 0.0
    for w in range(nw):
        wall_force[w, 0] = 0.0
        wall_force[w, 1] = 0.0
        wall_force[w, 2] = 0.0
        wall_normal[w] = 0.0
    info[0] = 0.0
    info[1] = -1.0
    info[2] = -1.0
    info[3] = -1.0
    info[4] = 0.0
    for c in range(nch):
        acc[ACC_LOCAL] += partial[c, 0]
        acc[ACC_GRAVITY] += partial[c, 1]
        acc[ACC_WALL_WORK] += partial[c, 2]
        acc[ACC_KIN_T] += partial[c, 3]
        acc[ACC_KIN_R] += partial[c, 4]
        acc[ACC_WALL_ELASTIC] += partial[c, 5]
        acc[ACC_WALL_FRICTION] += partial[c, 6]
        acc[ACC_WALL_VISCOUS] += partial[c, 7]
        if partial[c, 8] > info[0]:
            info[0] = partial[c, 8]
        if partial[c, 9] >= 0.0 and info[1] < 0.0:
            info[1] = partial[c, 9]
        if partial[c, 10] > info[2]:
            info[2] = partial[c, 10]
            info[3] = partial[c, 11]
        info[4] = max(info[4], partial[c, 12])
        for w in range(nw):
            wall_force[w, 0] += partial[c, _NP + 4 * w + 0]
            wall_force[w, 1] += partial[c, _NP + 4 * w + 1]
            wall_force[w, 2] += partial[c, _NP + 4 * w + 2]
            wall_normal[w] += partial[c, _NP + 4 * w + 3]
