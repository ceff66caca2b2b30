"""Contact laws between spheres: one kernel computes every pair of the Verlet list.

Geometry of pair ``(a, b)``, ``a < b``: branch ``d = x_b - x_a`` (minimum image in the
periodic directions), normal ``n = d/|d|`` from a to b, overlap ``delta = r_a + r_b - |d|``,
contact point in the middle of the overlap, lever arms ``l_a = r_a - delta/2`` and
``l_b = r_b - delta/2``.  Relative velocity of b's material point with respect to a's at the
contact point (the half-step velocities ``v_{n-1/2}`` for the tangential increment, so
that it is the true relative displacement since the last step; the predicted on-step
velocities of :mod:`grainpress.dem.integrator` for the dashpots) (periodic cells: velocities are fluctuations about the affine field
``L x`` of the cell's diagonal velocity gradient ``L``, so the affine part ``L d`` is added)::

    v_rel = v_b - v_a - w_b x (l_b n) - w_a x (l_a n) + L d,   v_n = v_rel . n,
    v_t = v_rel - v_n n

Normal force (magnitude, repulsive positive), with ``m* = m_a m_b/(m_a + m_b)``:

* linear (Cundall & Strack 1979; YADE Law2_ScGeom_FrictPhys_CundallStrack):
  ``f_n = k_n delta - c_n v_n``, ``c_n = 2 beta_n sqrt(m* k_n)``;
* Hertz (no-slip Mindlin tangential): ``f_n = 4/3 E* sqrt(R*) delta^(3/2) - c_n v_n`` with
  the tangent stiffness ``k_n = 2 E* sqrt(R* delta)`` in ``c_n``, ``1/E* = (1-nu_a^2)/E_a +
  (1-nu_b^2)/E_b``, ``R* = r_a r_b/(r_a + r_b)``.

The viscous term is not clipped, so the linear law gives the analytic restitution
``e = exp(-pi beta/sqrt(1 - beta^2))`` of a free spring-dashpot.

Tangential force ``f_t`` (on a, stored on the contact as its history): each step it is first
carried along with the contact (projected on the new tangent plane keeping its length, as
LAMMPS' gran/hooke/history does, then turned by the mean spin about the normal,
``f_t += dt (w_a + w_b).n/2 (n x f_t)``, as YADE's twist rotation), then incremented
``f_t += k_t v_t dt`` (``k_t = k_s`` linear, ``k_t = 8 G* sqrt(R* delta)`` Mindlin with
``1/G* = 2(2-nu_a)(1+nu_a)/E_a + 2(2-nu_b)(1+nu_b)/E_b``) and limited by Coulomb,
``|f_t| <= mu f_n,el``.  While sticking a tangential dashpot ``c_s v_t``,
``c_s = 2 beta_s sqrt(m* k_t)``, is added; a sliding contact carries the Coulomb force
only.  Friction dissipation per slip is YADE's ``(|f_trial| - |f_t|) |f_t| / k_t``.

Linear stiffness of a contact: the two bodies' stiffnesses in series,
``k_n = k_a k_b/(k_a + k_b)`` (same for ``k_s``).  A body's stiffness is either given
(PFC3D's particle stiffnesses, the bonded study's Table I) or ``2 E r`` with
``k_s/k_n = ratio`` per body, which reproduces YADE FrictMat exactly:
``k_n = 2 E_a r_a E_b r_b/(E_a r_a + E_b r_b)``, ``k_s = ratio k_n`` (the coke study,
Table 1).  Friction ``mu`` of a pair is the smaller of the two (YADE, PFC).

Force ON a FROM b: ``F_a = -f_n n + f_t (+ c_s v_t)``; on b: ``-F_a``.
Torques: ``T_a = l_a n x F_t``, ``T_b = l_b n x F_t``, so the angular momentum about any
point is conserved exactly.  The kernel stores, per pair, ``F_a`` (3), ``n x F_t`` (3) and
``delta/2`` and a sliding flag in ``out`` (M, 8) and the particle gather applies them.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

LINEAR = 0
HERTZ = 1

# acc slots written by the contact kernel
ACC_FRICTION = 0  # accumulated [J]
ACC_VISCOUS = 1  # accumulated [J]
ACC_CELL_WORK = 2  # accumulated work of the deforming periodic cell [J]
ACC_ELASTIC_N = 3  # current [J]
ACC_ELASTIC_T = 4  # current [J]
ACC_CONTACTS = 5  # current number of touching pairs
ACC_STRESS = 6  # 6 slots: Love-Weber sum f (x) d: xx yy zz yz xz xy [N m]
N_CONTACT_ACC = 12
_NO_SKIP = np.zeros(0, dtype=np.uint8)


def series(k1, k2):
    """Two springs in series: ``1/(1/k1 + 1/k2)`` (an infinite one is rigid)."""
    return 1.0 / (1.0 / np.asarray(k1, float) + 1.0 / np.asarray(k2, float))


@njit(cache=True, error_model="numpy")
def _chunk(c, lo, hi, pairs, pos, vel, angvel, vest, west, radius, mass, kn_body, ks_body, material, mu_tab, betan_tab, betas_tab,
           estar_tab, gstar_tab, law, per0, per1, per2, L0, L1, L2, hL0, hL1, hL2, g0, g1, g2, dt, hist, out, partial,
           scatter, facc, tacc, skip):
    """Pairs lo..hi-1: forces stored in ``out`` or (``scatter``) added into facc/tacc.
    Pairs with ``skip[k]`` set (bonded pairs whose contact bond replaces the law, see
    :mod:`grainpress.dem.bonds`) are treated as not touching; an empty ``skip`` skips none."""
    s_fric = 0.0
    s_visc = 0.0
    s_cell = 0.0
    s_en = 0.0
    s_et = 0.0
    s_cnt = 0.0
    sxx = 0.0
    syy = 0.0
    szz = 0.0
    syz = 0.0
    sxz = 0.0
    sxy = 0.0
    w_ratio = -1.0
    w_idx = -1
    store = not scatter
    nskip = skip.shape[0]
    for k in range(lo, hi):
        a = pairs[k, 0]
        b = pairs[k, 1]
        d0 = pos[b, 0] - pos[a, 0]
        d1 = pos[b, 1] - pos[a, 1]
        d2 = pos[b, 2] - pos[a, 2]
        if per0:
            if d0 > hL0:
                d0 -= L0
            elif d0 < -hL0:
                d0 += L0
        if per1:
            if d1 > hL1:
                d1 -= L1
            elif d1 < -hL1:
                d1 += L1
        if per2:
            if d2 > hL2:
                d2 -= L2
            elif d2 < -hL2:
                d2 += L2
        ra = radius[a]
        rb = radius[b]
        rsum = ra + rb
        dist2 = d0 * d0 + d1 * d1 + d2 * d2
        if dist2 >= rsum * rsum or (nskip > 0 and skip[k] != 0):
            hist[k, 0] = 0.0
            hist[k, 1] = 0.0
            hist[k, 2] = 0.0
            if store:
                for q in range(8):
                    out[k, q] = 0.0
            continue
        dist = np.sqrt(dist2)
        inv = 1.0 / dist
        n0 = d0 * inv
        n1 = d1 * inv
        n2 = d2 * inv
        delta = rsum - dist
        la = ra - 0.5 * delta
        lb = rb - 0.5 * delta
        # relative velocity of b w.r.t. a at the contact point
        wa0 = angvel[a, 0]
        wa1 = angvel[a, 1]
        wa2 = angvel[a, 2]
        wb0 = angvel[b, 0]
        wb1 = angvel[b, 1]
        wb2 = angvel[b, 2]
        # w x n
        s0 = la * wa0 + lb * wb0
        s1 = la * wa1 + lb * wb1
        s2 = la * wa2 + lb * wb2
        v0 = vel[b, 0] - vel[a, 0] - (s1 * n2 - s2 * n1) + g0 * d0
        v1 = vel[b, 1] - vel[a, 1] - (s2 * n0 - s0 * n2) + g1 * d1
        v2 = vel[b, 2] - vel[a, 2] - (s0 * n1 - s1 * n0) + g2 * d2
        vn = v0 * n0 + v1 * n1 + v2 * n2
        vt0 = v0 - vn * n0
        vt1 = v1 - vn * n1
        vt2 = v2 - vn * n2
        ia = material[a]
        ib = material[b]
        mu = mu_tab[ia, ib]
        if law == LINEAR:
            ka = kn_body[a]
            kb = kn_body[b]
            kn = ka * kb / (ka + kb)
            ka = ks_body[a]
            kb = ks_body[b]
            kt = ka * kb / (ka + kb)
            fn_el = kn * delta
            e_n = 0.5 * fn_el * delta
        else:
            rstar = ra * rb / rsum
            root = np.sqrt(rstar * delta)
            kn = 2.0 * estar_tab[ia, ib] * root
            kt = 8.0 * gstar_tab[ia, ib] * root
            fn_el = (2.0 / 3.0) * kn * delta
            e_n = 0.4 * fn_el * delta
        bn = betan_tab[ia, ib]
        bs = betas_tab[ia, ib]
        mstar = 0.0
        if bn > 0.0 or bs > 0.0:
            ma = mass[a]
            mb = mass[b]
            mstar = ma * mb / (ma + mb)
        # damping acts on the predicted on-step relative velocity (vest, west)
        vne = vn
        vte0 = vt0
        vte1 = vt1
        vte2 = vt2
        if mstar > 0.0:
            s0 = la * west[a, 0] + lb * west[b, 0]
            s1 = la * west[a, 1] + lb * west[b, 1]
            s2 = la * west[a, 2] + lb * west[b, 2]
            e0 = vest[b, 0] - vest[a, 0] - (s1 * n2 - s2 * n1) + g0 * d0
            e1 = vest[b, 1] - vest[a, 1] - (s2 * n0 - s0 * n2) + g1 * d1
            e2 = vest[b, 2] - vest[a, 2] - (s0 * n1 - s1 * n0) + g2 * d2
            vne = e0 * n0 + e1 * n1 + e2 * n2
            vte0 = e0 - vne * n0
            vte1 = e1 - vne * n1
            vte2 = e2 - vne * n2
        cn = 2.0 * bn * np.sqrt(mstar * kn) if bn > 0.0 else 0.0
        fn = fn_el - cn * vne
        # carry the tangential history along with the contact
        d_fric = 0.0
        f0 = hist[k, 0]
        f1 = hist[k, 1]
        f2 = hist[k, 2]
        old2 = f0 * f0 + f1 * f1 + f2 * f2
        if old2 > 0.0:
            fdn = f0 * n0 + f1 * n1 + f2 * n2
            f0 -= fdn * n0
            f1 -= fdn * n1
            f2 -= fdn * n2
            # keep the length: sc = sqrt(old2/new2) = (1 - x)^(-1/2), x = (f.n)^2/|f|^2
            # (f was tangent to the old normal); the series is exact to round-off for
            # the tiny x of one step and saves a square root on the critical path
            x = fdn * fdn / old2
            if x < 1e-4:
                sc = 1.0 + x * (0.5 + x * (0.375 + x * 0.3125))
            else:
                new2 = f0 * f0 + f1 * f1 + f2 * f2
                sc = np.sqrt(old2 / new2) if new2 > 0.0 else 1.0
            f0 *= sc
            f1 *= sc
            f2 *= sc
            tw = 0.5 * dt * ((wa0 + wb0) * n0 + (wa1 + wb1) * n1 + (wa2 + wb2) * n2)
            c0 = n1 * f2 - n2 * f1
            c1 = n2 * f0 - n0 * f2
            c2 = n0 * f1 - n1 * f0
            f0 += tw * c0
            f1 += tw * c1
            f2 += tw * c2
        f0 += kt * vt0 * dt
        f1 += kt * vt1 * dt
        f2 += kt * vt2 * dt
        ft2 = f0 * f0 + f1 * f1 + f2 * f2
        limit = mu * fn_el
        # Coulomb slider, written with selects rather than branches (slip or stick
        # varies from pair to pair: a branch would be mispredicted often)
        ftrial = np.sqrt(ft2)
        sliding = ftrial > limit
        sc = limit / ftrial if sliding else 1.0
        f0 *= sc
        f1 *= sc
        f2 *= sc
        d_fric = (ftrial - limit) * limit / kt if sliding else 0.0
        e_t = 0.5 * (limit * limit if sliding else ft2) / kt
        slip = 1.0 if sliding else 0.0
        cs = 0.0
        if bs > 0.0:
            cs = 2.0 * bs * np.sqrt(mstar * kt) if not sliding else 0.0
        t0 = f0 + cs * vte0
        t1 = f1 + cs * vte1
        t2 = f2 + cs * vte2
        d_visc = (cn * vne * vne + cs * (vte0 * vte0 + vte1 * vte1 + vte2 * vte2)) * dt
        hist[k, 0] = f0
        hist[k, 1] = f1
        hist[k, 2] = f2
        F0 = -fn * n0 + t0
        F1 = -fn * n1 + t1
        F2 = -fn * n2 + t2
        c0 = n1 * t2 - n2 * t1
        c1 = n2 * t0 - n0 * t2
        c2 = n0 * t1 - n1 * t0
        h = 0.5 * delta
        if store:
            out[k, 0] = F0
            out[k, 1] = F1
            out[k, 2] = F2
            out[k, 3] = c0
            out[k, 4] = c1
            out[k, 5] = c2
            out[k, 6] = h
            out[k, 7] = slip
        if scatter:
            facc[a, 0] += F0
            facc[a, 1] += F1
            facc[a, 2] += F2
            facc[b, 0] -= F0
            facc[b, 1] -= F1
            facc[b, 2] -= F2
            la = radius[a] - h
            lb = radius[b] - h
            tacc[a, 0] += la * c0
            tacc[a, 1] += la * c1
            tacc[a, 2] += la * c2
            tacc[b, 0] += lb * c0
            tacc[b, 1] += lb * c1
            tacc[b, 2] += lb * c2
        s_fric += d_fric
        s_visc += d_visc
        s_en += e_n
        s_et += e_t
        s_cnt += 1.0
        sxx -= F0 * d0
        syy -= F1 * d1
        szz -= F2 * d2
        syz -= 0.5 * (F1 * d2 + F2 * d1)
        sxz -= 0.5 * (F0 * d2 + F2 * d0)
        sxy -= 0.5 * (F0 * d1 + F1 * d0)
        s_cell += (F0 * g0 * d0 + F1 * g1 * d1 + F2 * g2 * d2) * dt
        rmin = min(radius[a], radius[b])
        if 2.0 * h > w_ratio * rmin:
            w_ratio = 2.0 * h / rmin
            w_idx = k
    partial[c, 0] = s_fric
    partial[c, 1] = s_visc
    partial[c, 2] = s_cell
    partial[c, 3] = s_en
    partial[c, 4] = s_et
    partial[c, 5] = s_cnt
    partial[c, 6] = sxx
    partial[c, 7] = syy
    partial[c, 8] = szz
    partial[c, 9] = syz
    partial[c, 10] = sxz
    partial[c, 11] = sxy
    partial[c, 12] = w_ratio
    partial[c, 13] = w_idx


@njit(cache=True, error_model="numpy")
def _reduce(nch, partial, acc, worst):
    for q in range(3, N_CONTACT_ACC):
        acc[q] = 0.0
    worst[0] = -1.0
    worst[1] = -1.0
    for c in range(nch):
        for q in range(N_CONTACT_ACC):
            acc[q] += partial[c, q]
        if partial[c, 12] > worst[0]:
            worst[0] = partial[c, 12]
            worst[1] = partial[c, 13]


@njit(cache=True, parallel=True, error_model="numpy")
def _contacts_parallel(pairs, pos, vel, angvel, vest, west, radius, mass, kn_body, ks_body, material, mu_tab, betan_tab, betas_tab,
                       estar_tab, gstar_tab, law, periodic, cell_size, vel_grad, dt, hist, out, chunk, partial, facc, tacc, skip):
    m = pairs.shape[0]
    nch = (m + chunk - 1) // chunk
    for c in prange(nch):
        lo = c * chunk
        hi = min(m, lo + chunk)
        _chunk(c, lo, hi, pairs, pos, vel, angvel, vest, west, radius, mass, kn_body, ks_body, material, mu_tab, betan_tab, betas_tab,
               estar_tab, gstar_tab, law, periodic[0], periodic[1], periodic[2], cell_size[0], cell_size[1], cell_size[2],
               0.5 * cell_size[0], 0.5 * cell_size[1], 0.5 * cell_size[2], vel_grad[0], vel_grad[1], vel_grad[2], dt,
               hist, out, partial, False, facc, tacc, skip)
    return nch


@njit(cache=True, error_model="numpy")
def _contacts_scatter(pairs, pos, vel, angvel, vest, west, radius, mass, kn_body, ks_body, material, mu_tab, betan_tab, betas_tab,
                      estar_tab, gstar_tab, law, periodic, cell_size, vel_grad, dt, hist, out, chunk, partial, facc, tacc,
                      force_ext, torque_ext, skip):
    n = pos.shape[0]
    for i in range(n):
        for q in range(3):
            facc[i, q] = force_ext[i, q]
            tacc[i, q] = torque_ext[i, q]
    m = pairs.shape[0]
    nch = (m + chunk - 1) // chunk
    for c in range(nch):
        lo = c * chunk
        hi = min(m, lo + chunk)
        _chunk(c, lo, hi, pairs, pos, vel, angvel, vest, west, radius, mass, kn_body, ks_body, material, mu_tab, betan_tab, betas_tab,
               estar_tab, gstar_tab, law, periodic[0], periodic[1], periodic[2], cell_size[0], cell_size[1], cell_size[2],
               0.5 * cell_size[0], 0.5 * cell_size[1], 0.5 * cell_size[2], vel_grad[0], vel_grad[1], vel_grad[2], dt,
               hist, out, partial, True, facc, tacc, skip)
    return nch


def contact_forces(
    pairs, pos, vel, angvel, vest, west, radius, mass, kn_body, ks_body, material,
    mu_tab, betan_tab, betas_tab, estar_tab, gstar_tab, law,
    periodic, cell_size, vel_grad, dt,
    hist, out, chunk, partial, acc, worst, scatter, facc, tacc, force_ext, torque_ext, skip=None,
):
    """Forces of every pair; see the module docstring.

    Two paths with the same arithmetic and the same per-particle summation order (pairs
    where the particle is second, in pair order, then those where it is first), hence
    bitwise identical results:

    * ``scatter`` (one thread): pairs in order, forces added straight into ``facc``,
      ``tacc`` (initialised from ``force_ext``/``torque_ext``) - no buffer round trip;
      ``out`` is not written;
    * otherwise: pairs in parallel chunks into ``out``; the particle kernel gathers.

    ``partial`` (>= nchunks rows) is scratch; per-chunk sums are added to ``acc`` in chunk
    order (deterministic for any number of threads).  ``worst`` receives (largest
    delta/min(r_a, r_b), pair index).  ``skip`` (M,) uint8 or None: pairs left out."""
    if skip is None or skip.shape[0] != pairs.shape[0]:
        skip = _NO_SKIP
    if scatter:
        nch = _contacts_scatter(pairs, pos, vel, angvel, vest, west, radius, mass, kn_body, ks_body, material, mu_tab, betan_tab, betas_tab,
                                estar_tab, gstar_tab, law, periodic, cell_size, vel_grad, dt, hist, out, chunk, partial, facc, tacc,
                                force_ext, torque_ext, skip)
    else:
        nch = _contacts_parallel(pairs, pos, vel, angvel, vest, west, radius, mass, kn_body, ks_body, material, mu_tab, betan_tab, betas_tab,
                                 estar_tab, gstar_tab, law, periodic, cell_size, vel_grad, dt, hist, out, chunk, partial, facc, tacc, skip)
    _reduce(nch, partial, acc, worst)


@njit(cache=True)
def contact_table(pairs, pos, out, periodic, cell_size):
    """Per-pair geometry and forces of the touching pairs for a snapshot.

    Returns ``(index, branch, force, normal_force, overlap, sliding)`` over the pairs that
    touch (``index`` into the pair list)."""
    m = pairs.shape[0]
    cnt = 0
    for k in range(m):
        if out[k, 6] > 0.0:
            cnt += 1
    index = np.empty(cnt, dtype=np.int64)
    branch = np.empty((cnt, 3))
    force = np.empty((cnt, 3))
    normal_force = np.empty(cnt)
    overlap = np.empty(cnt)
    sliding = np.empty(cnt, dtype=np.bool_)
    q = 0
    for k in range(m):
        if out[k, 6] <= 0.0:
            continue
        a = pairs[k, 0]
        b = pairs[k, 1]
        d = pos[b] - pos[a]
        for x in range(3):
            if periodic[x]:
                d[x] -= cell_size[x] * np.rint(d[x] / cell_size[x])
        dist = np.sqrt((d * d).sum())
        nrm = d / dist
        f = out[k, :3]
        fn = -(f * nrm).sum()
        index[q] = k
        branch[q] = d
        force[q] = f
        normal_force[q] = fn
        overlap[q] = 2.0 * out[k, 6]
        sliding[q] = out[k, 7] > 0.0
        q += 1
    return index, branch, force, normal_force, overlap, sliding
