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
point is conserved exactly.

The kernel (:func:`contact_forces`) takes the pair list in chunks (fixed size, the unit of
the energy and stress partial sums) and each chunk in blocks of ``_BLK`` pairs: a
branch-free pass gathers the particle data of the block's pairs into a flat scratch
block (then the touching ones are listed), the law above runs on every column of the
block without indexed access (vectorised; the columns that do not touch are masked to
zero, their history reset), and a scalar pass in pair order adds the touching pairs' forces and torques into
the accumulators of the pair's contact domain (or, for snapshots, stores ``F_a``,
``n x F_t``, ``delta/2`` and the sliding flag per pair in ``out``).  The stiffnesses and
friction of a pair are computed once per pair list (:func:`pair_constants`).  The
tangential carry is computed exactly (``|f_t|`` kept by the rescale
``sqrt(|f|^2/|f_proj|^2)``).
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
_NO_ROWS = np.zeros((0, 2), dtype=np.int32)


def series(k1, k2):
    """Two springs in series: ``1/(1/k1 + 1/k2)`` (an infinite one is rigid)."""
    return 1.0 / (1.0 / np.asarray(k1, float) + 1.0 / np.asarray(k2, float))


# scratch block of the pair kernel: field f of pair q of the block at blk[f * _BLK + q] (a
# flat array with constant offsets, so that the compiler can prove the fields disjoint and
# vectorise)
_BLK = 64  # pairs per block: the block (_NF x _BLK doubles, 24 KiB) stays in L1
_D, _DIST2, _RA, _RB, _DV, _WA, _WB, _TOUCH, _CN, _CS, _DVE, _WEA, _WEB = (
    0, 3, 4, 5, 6, 9, 12, 15, 16, 17, 18, 21, 24)
_F, _HALF, _SLIP, _TA, _TB, _C = 27, 30, 31, 32, 35, 38
_KN, _KT, _MU, _H = 41, 42, 43, 44  # copied from the pair constants and the history
_SUMS = 47  # fields summed over the pairs, in the order of the chunk's partial sums
_DFRIC, _DVISC, _SCELL, _EN, _ET, _STRESS = 47, 48, 49, 50, 51, 52  # _STRESS: xx yy zz yz xz xy
_NF = 58


@njit(cache=True)
def pair_constants(pairs, kn_body, ks_body, material, mu_tab, estar_tab, gstar_tab, hertz):
    """Per-pair law constants (3, M), computed once per pair list: the normal and
    tangential stiffness (linear: the bodies' springs in series; Hertz: ``2 E*`` and
    ``8 G*``, to be scaled by ``sqrt(R* delta)``) and the friction coefficient."""
    m = pairs.shape[0]
    pc = np.empty((3, m))
    for k in range(m):
        a = pairs[k, 0]
        b = pairs[k, 1]
        ia = material[a]
        ib = material[b]
        if hertz:
            pc[0, k] = 2.0 * estar_tab[ia, ib]
            pc[1, k] = 8.0 * gstar_tab[ia, ib]
        else:
            ka = kn_body[a]
            kb = kn_body[b]
            pc[0, k] = ka * kb / (ka + kb)
            ka = ks_body[a]
            kb = ks_body[b]
            pc[1, k] = ka * kb / (ka + kb)
        pc[2, k] = mu_tab[ia, ib]
    return pc


@njit(cache=True, error_model="numpy")
def _wrap(periodic, cell_size):
    """Periodic lengths and their inverses, 0 along a non-periodic axis (the minimum image
    is then ``d - w rint(d i)``, no shift there)."""
    w = np.zeros(3)
    i = np.zeros(3)
    for x in range(3):
        if periodic[x]:
            w[x] = cell_size[x]
            i[x] = 1.0 / cell_size[x]
    return w[0], w[1], w[2], i[0], i[1], i[2]


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def _block_gather(lo, hi, pairs, pos, vel, angvel, vest, west, radius, mass, material, betan_tab, betas_tab, damped,
                  w0, w1, w2, i0, i1, i2, g0, g1, g2, skip, blk, idx, pc, hist):
    """Phase 1 (indexed loads): the particle data, pair constants and history of pairs
    lo..hi-1 into the columns of ``blk``, then the touching ones' columns into ``idx``;
    returns their number.  ``w``, ``i``: the periodic lengths and their inverses (0 along
    a non-periodic axis, see :func:`_wrap`).  The first loop has no branch and no
    loop-carried state (the periodic wrap is ``L rint(d/L)``, 0 or +-L exactly), so the compiler schedules it
    freely (its arithmetic is vectorised; the indexed loads stay scalar, no hardware
    gathers): 8% less per step than the same loop with branches and the compaction inside.  The compaction runs after it, over the touch flags."""
    nskip = skip.shape[0]
    nb = hi - lo
    for q in range(nb):
        k = lo + q
        a = pairs[k, 0]
        b = pairs[k, 1]
        d0 = pos[b, 0] - pos[a, 0]
        d1 = pos[b, 1] - pos[a, 1]
        d2 = pos[b, 2] - pos[a, 2]
        d0 -= w0 * np.rint(d0 * i0)
        d1 -= w1 * np.rint(d1 * i1)
        d2 -= w2 * np.rint(d2 * i2)
        ra = radius[a]
        rb = radius[b]
        rsum = ra + rb
        dist2 = d0 * d0 + d1 * d1 + d2 * d2
        blk[_TOUCH * _BLK + q] = 1.0 if dist2 < rsum * rsum else 0.0
        blk[_D * _BLK + q] = d0
        blk[(_D + 1) * _BLK + q] = d1
        blk[(_D + 2) * _BLK + q] = d2
        blk[_DIST2 * _BLK + q] = dist2
        blk[_RA * _BLK + q] = ra
        blk[_RB * _BLK + q] = rb
        blk[_DV * _BLK + q] = vel[b, 0] - vel[a, 0] + g0 * d0
        blk[(_DV + 1) * _BLK + q] = vel[b, 1] - vel[a, 1] + g1 * d1
        blk[(_DV + 2) * _BLK + q] = vel[b, 2] - vel[a, 2] + g2 * d2
        blk[_WA * _BLK + q] = angvel[a, 0]
        blk[(_WA + 1) * _BLK + q] = angvel[a, 1]
        blk[(_WA + 2) * _BLK + q] = angvel[a, 2]
        blk[_WB * _BLK + q] = angvel[b, 0]
        blk[(_WB + 1) * _BLK + q] = angvel[b, 1]
        blk[(_WB + 2) * _BLK + q] = angvel[b, 2]
        blk[_KN * _BLK + q] = pc[0, k]
        blk[_KT * _BLK + q] = pc[1, k]
        blk[_MU * _BLK + q] = pc[2, k]
        blk[_H * _BLK + q] = hist[k, 0]
        blk[(_H + 1) * _BLK + q] = hist[k, 1]
        blk[(_H + 2) * _BLK + q] = hist[k, 2]
    if damped:
        for q in range(nb):
            k = lo + q
            a = pairs[k, 0]
            b = pairs[k, 1]
            d0 = blk[_D * _BLK + q]
            d1 = blk[(_D + 1) * _BLK + q]
            d2 = blk[(_D + 2) * _BLK + q]
            ia = material[a]
            ib = material[b]
            bn = betan_tab[ia, ib]
            bs = betas_tab[ia, ib]
            ma = mass[a]
            mb = mass[b]
            sm = np.sqrt(ma * mb / (ma + mb))
            blk[_CN * _BLK + q] = 2.0 * bn * sm
            blk[_CS * _BLK + q] = 2.0 * bs * sm
            blk[_DVE * _BLK + q] = vest[b, 0] - vest[a, 0] + g0 * d0
            blk[(_DVE + 1) * _BLK + q] = vest[b, 1] - vest[a, 1] + g1 * d1
            blk[(_DVE + 2) * _BLK + q] = vest[b, 2] - vest[a, 2] + g2 * d2
            for x in range(3):
                blk[(_WEA + x) * _BLK + q] = west[a, x]
                blk[(_WEB + x) * _BLK + q] = west[b, x]
    cnt = 0
    for q in range(nb):
        touch = blk[_TOUCH * _BLK + q] > 0.0 and not (nskip > 0 and skip[lo + q] != 0)
        blk[_TOUCH * _BLK + q] = 1.0 if touch else 0.0
        idx[cnt] = q
        cnt += 1 if touch else 0
    return cnt


@njit(cache=True, inline="always", error_model="numpy")
def _contact_velocity(u0, u1, u2, la, lb, wa0, wa1, wa2, wb0, wb1, wb2, n0, n1, n2):
    """Relative velocity of the contact points, ``u - (l_a w_a + l_b w_b) x n`` (``u``:
    the centres' relative velocity plus the affine part), as its normal component and its
    tangential part ``(v_n, v_t)``."""
    s0 = la * wa0 + lb * wb0
    s1 = la * wa1 + lb * wb1
    s2 = la * wa2 + lb * wb2
    v0 = u0 - (s1 * n2 - s2 * n1)
    v1 = u1 - (s2 * n0 - s0 * n2)
    v2 = u2 - (s0 * n1 - s1 * n0)
    vn = v0 * n0 + v1 * n1 + v2 * n2
    return vn, v0 - vn * n0, v1 - vn * n1, v2 - vn * n2


def _make_block_law(sums):
    """Phase 2 of the pair kernel, compiled once with and once without the per-pair
    fields that are summed (energies, friction and viscous dissipation, the cell's work,
    the Love-Weber stress): ``sums`` is a constant of the closure, so each version is
    branch-free.  A run-time flag tested in the loop stops the vectorisation; the two
    versions cost about 12 ns per particle-step apart at 4 pairs per particle."""

    @njit(cache=True, error_model="numpy", fastmath={"contract"})
    def block_law(nb, blk, hertz, damped, dt, g0, g1, g2):
        """Phase 2 (no indexed access, branch-free: the compiler vectorises it): the contact
        law of the module docstring on the ``nb`` columns of the block (pair constants and
        history copied in by the caller; the new history is left in the ``_H`` fields).  Every
        column is computed; those that do not touch are masked to zero (the history of a pair
        that does not touch is reset).  Reading ``pc`` and ``hist`` here directly stops the
        vectorisation (the compiler cannot rule out aliasing): 50 instead of 30 ns per pair."""
        cf = 2.0 / 3.0 if hertz else 1.0
        ce = 0.4 if hertz else 0.5
        for q in range(nb):
            touch = blk[_TOUCH * _BLK + q] > 0.0
            d0 = blk[_D * _BLK + q]
            d1 = blk[(_D + 1) * _BLK + q]
            d2 = blk[(_D + 2) * _BLK + q]
            dist = np.sqrt(blk[_DIST2 * _BLK + q])
            inv = 1.0 / dist
            n0 = d0 * inv
            n1 = d1 * inv
            n2 = d2 * inv
            ra = blk[_RA * _BLK + q]
            rb = blk[_RB * _BLK + q]
            delta = ra + rb - dist
            la = ra - 0.5 * delta
            lb = rb - 0.5 * delta
            wa0 = blk[_WA * _BLK + q]
            wa1 = blk[(_WA + 1) * _BLK + q]
            wa2 = blk[(_WA + 2) * _BLK + q]
            wb0 = blk[_WB * _BLK + q]
            wb1 = blk[(_WB + 1) * _BLK + q]
            wb2 = blk[(_WB + 2) * _BLK + q]
            vn, vt0, vt1, vt2 = _contact_velocity(blk[_DV * _BLK + q], blk[(_DV + 1) * _BLK + q], blk[(_DV + 2) * _BLK + q],
                                                  la, lb, wa0, wa1, wa2, wb0, wb1, wb2, n0, n1, n2)
            root = np.sqrt(ra * rb / (ra + rb) * delta) if hertz else 1.0
            kn = blk[_KN * _BLK + q] * root
            kt = blk[_KT * _BLK + q] * root
            fn_el = cf * kn * delta
            e_n = ce * fn_el * delta
            vne = vn
            vte0 = vt0
            vte1 = vt1
            vte2 = vt2
            cn = 0.0
            if damped:
                vne, vte0, vte1, vte2 = _contact_velocity(
                    blk[_DVE * _BLK + q], blk[(_DVE + 1) * _BLK + q], blk[(_DVE + 2) * _BLK + q], la, lb,
                    blk[_WEA * _BLK + q], blk[(_WEA + 1) * _BLK + q], blk[(_WEA + 2) * _BLK + q],
                    blk[_WEB * _BLK + q], blk[(_WEB + 1) * _BLK + q], blk[(_WEB + 2) * _BLK + q], n0, n1, n2)
                cn = blk[_CN * _BLK + q] * np.sqrt(kn)
            fn = fn_el - cn * vne
            # carry the history along: project on the new tangent plane keeping its length,
            # then turn it by the mean spin about the normal
            f0 = blk[_H * _BLK + q]
            f1 = blk[(_H + 1) * _BLK + q]
            f2 = blk[(_H + 2) * _BLK + q]
            old2 = f0 * f0 + f1 * f1 + f2 * f2
            fdn = f0 * n0 + f1 * n1 + f2 * n2
            f0 -= fdn * n0
            f1 -= fdn * n1
            f2 -= fdn * n2
            new2 = f0 * f0 + f1 * f1 + f2 * f2
            sc = np.sqrt(old2 / new2) if new2 > 0.0 else 1.0
            tw = 0.5 * dt * ((wa0 + wb0) * n0 + (wa1 + wb1) * n1 + (wa2 + wb2) * n2)
            c0 = n1 * f2 - n2 * f1
            c1 = n2 * f0 - n0 * f2
            c2 = n0 * f1 - n1 * f0
            f0 = sc * f0 + tw * c0 + kt * vt0 * dt
            f1 = sc * f1 + tw * c1 + kt * vt1 * dt
            f2 = sc * f2 + tw * c2 + kt * vt2 * dt
            ft2 = f0 * f0 + f1 * f1 + f2 * f2
            limit = blk[_MU * _BLK + q] * fn_el
            ftrial = np.sqrt(ft2)
            sliding = ftrial > limit
            scl = limit / ftrial if sliding else 1.0
            f0 *= scl
            f1 *= scl
            f2 *= scl
            ikt = 1.0 / kt
            d_fric = (ftrial - limit) * limit * ikt if sliding else 0.0
            e_t = 0.5 * (limit * limit if sliding else ft2) * ikt
            cs = 0.0
            if damped:
                cs = blk[_CS * _BLK + q] * np.sqrt(kt) if not sliding else 0.0
            t0 = f0 + cs * vte0
            t1 = f1 + cs * vte1
            t2 = f2 + cs * vte2
            blk[_H * _BLK + q] = f0 if touch else 0.0
            blk[(_H + 1) * _BLK + q] = f1 if touch else 0.0
            blk[(_H + 2) * _BLK + q] = f2 if touch else 0.0
            F0 = -fn * n0 + t0 if touch else 0.0
            F1 = -fn * n1 + t1 if touch else 0.0
            F2 = -fn * n2 + t2 if touch else 0.0
            blk[_F * _BLK + q] = F0
            blk[(_F + 1) * _BLK + q] = F1
            blk[(_F + 2) * _BLK + q] = F2
            c0 = n1 * t2 - n2 * t1
            c1 = n2 * t0 - n0 * t2
            c2 = n0 * t1 - n1 * t0
            blk[_C * _BLK + q] = c0
            blk[(_C + 1) * _BLK + q] = c1
            blk[(_C + 2) * _BLK + q] = c2
            blk[_HALF * _BLK + q] = 0.5 * delta
            # torque contributions as plain products (the particle gather of the parallel
            # path forms the same products, so both paths round alike)
            blk[_TA * _BLK + q] = la * c0
            blk[(_TA + 1) * _BLK + q] = la * c1
            blk[(_TA + 2) * _BLK + q] = la * c2
            blk[_TB * _BLK + q] = lb * c0
            blk[(_TB + 1) * _BLK + q] = lb * c1
            blk[(_TB + 2) * _BLK + q] = lb * c2
            blk[_SLIP * _BLK + q] = 1.0 if sliding else 0.0
            if sums:
                blk[_EN * _BLK + q] = e_n if touch else 0.0
                blk[_ET * _BLK + q] = e_t if touch else 0.0
                blk[_DFRIC * _BLK + q] = d_fric if touch else 0.0
                blk[_DVISC * _BLK + q] = (cn * vne * vne + cs * (vte0 * vte0 + vte1 * vte1 + vte2 * vte2)) * dt if touch else 0.0
                blk[_SCELL * _BLK + q] = (F0 * g0 * d0 + F1 * g1 * d1 + F2 * g2 * d2) * dt
                blk[_STRESS * _BLK + q] = -F0 * d0
                blk[(_STRESS + 1) * _BLK + q] = -F1 * d1
                blk[(_STRESS + 2) * _BLK + q] = -F2 * d2
                blk[(_STRESS + 3) * _BLK + q] = -0.5 * (F1 * d2 + F2 * d1)
                blk[(_STRESS + 4) * _BLK + q] = -0.5 * (F0 * d2 + F2 * d0)
                blk[(_STRESS + 5) * _BLK + q] = -0.5 * (F0 * d1 + F1 * d0)

    return block_law


_block_law_sums = _make_block_law(True)
_block_law = _make_block_law(False)


@njit(cache=True, error_model="numpy", fastmath={"reassoc", "contract"})
def _block_sums(nb, blk, sums):
    """Add the per-pair fields ``_SUMS..`` of the ``nb`` pairs of ``blk`` into ``sums``
    (reassociation lets the compiler vectorise the sums; the order is fixed by the
    block, so the result does not depend on the number of threads)."""
    for f in range(_NF - _SUMS):
        s = 0.0
        base = (_SUMS + f) * _BLK
        for q in range(nb):
            s += blk[base + q]
        sums[f] += s


@njit(cache=True, error_model="numpy", fastmath={"contract"})
def _chunk(c, lo, hi, pairs, pos, vel, angvel, vest, west, radius, mass, material, pc, betan_tab, betas_tab,
           law, w0, w1, w2, i0, i1, i2, g0, g1, g2, dt, hist, out, partial,
           scatter, facc, tacc, pair_rows, skip, with_sums):
    """Pairs lo..hi-1 in blocks of ``_BLK``: gather the particle data (phase 1), apply
    the law (phase 2, vectorised), then in pair order add the touching pairs' forces into
    facc/tacc (``scatter``) or store them in ``out``, and sum energies, the Love-Weber
    stress and the worst overlap (phase 3).  Pairs with ``skip[k]`` set (bonded pairs
    whose contact bond replaces the law, see :mod:`grainpress.dem.bonds`) are treated as
    not touching; an empty ``skip`` skips none.  ``with_sums`` False: forces only (the
    energies and the stress of ``partial`` are left at zero; the touching count and the
    worst overlap are kept)."""
    hertz = law == HERTZ
    damped = False
    for i in range(betan_tab.shape[0]):
        for j in range(betan_tab.shape[1]):
            if betan_tab[i, j] > 0.0 or betas_tab[i, j] > 0.0:
                damped = True
    store = not scatter
    blk = np.zeros(_NF * _BLK)
    idx = np.empty(_BLK, dtype=np.int64)
    sums = np.zeros(_NF - _SUMS)
    n_touch = 0
    w_ratio = -1.0
    w_idx = -1
    if store:
        out[lo:hi] = 0.0
    for blo in range(lo, hi, _BLK):
        nb = min(hi, blo + _BLK) - blo
        cnt = _block_gather(blo, blo + nb, pairs, pos, vel, angvel, vest, west, radius, mass, material, betan_tab, betas_tab,
                            damped, w0, w1, w2, i0, i1, i2, g0, g1, g2, skip, blk, idx, pc, hist)
        if with_sums:
            _block_law_sums(nb, blk, hertz, damped, dt, g0, g1, g2)
        else:
            _block_law(nb, blk, hertz, damped, dt, g0, g1, g2)
        for q in range(nb):
            hist[blo + q, 0] = blk[_H * _BLK + q]
            hist[blo + q, 1] = blk[(_H + 1) * _BLK + q]
            hist[blo + q, 2] = blk[(_H + 2) * _BLK + q]
        if with_sums:
            _block_sums(nb, blk, sums)
        n_touch += cnt
        for t in range(cnt):
            q = idx[t]
            k = blo + q
            F0 = blk[_F * _BLK + q]
            F1 = blk[(_F + 1) * _BLK + q]
            F2 = blk[(_F + 2) * _BLK + q]
            h = blk[_HALF * _BLK + q]
            if store:
                out[k, 0] = F0
                out[k, 1] = F1
                out[k, 2] = F2
                out[k, 3] = blk[_C * _BLK + q]
                out[k, 4] = blk[(_C + 1) * _BLK + q]
                out[k, 5] = blk[(_C + 2) * _BLK + q]
                out[k, 6] = h
                out[k, 7] = blk[_SLIP * _BLK + q]
            else:
                a = pair_rows[k, 0]
                b = pair_rows[k, 1]
                facc[a, 0] += F0
                facc[a, 1] += F1
                facc[a, 2] += F2
                facc[b, 0] -= F0
                facc[b, 1] -= F1
                facc[b, 2] -= F2
                tacc[a, 0] += blk[_TA * _BLK + q]
                tacc[a, 1] += blk[(_TA + 1) * _BLK + q]
                tacc[a, 2] += blk[(_TA + 2) * _BLK + q]
                tacc[b, 0] += blk[_TB * _BLK + q]
                tacc[b, 1] += blk[(_TB + 1) * _BLK + q]
                tacc[b, 2] += blk[(_TB + 2) * _BLK + q]
            rmin = min(blk[_RA * _BLK + q], blk[_RB * _BLK + q])
            if 2.0 * h > w_ratio * rmin:
                w_ratio = 2.0 * h / rmin
                w_idx = k
    for f in range(5):  # friction, viscous, cell work, elastic normal, elastic tangential
        partial[c, f] = sums[f]
    partial[c, 5] = n_touch
    for f in range(6):  # Love-Weber sum
        partial[c, 6 + f] = sums[5 + f]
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
def _contacts_parallel(pairs, pos, vel, angvel, vest, west, radius, mass, material, pc, betan_tab, betas_tab,
                       law, periodic, cell_size, vel_grad, dt, hist, out, chunk, partial, facc, tacc, skip, with_sums,
                       acc, worst):
    m = pairs.shape[0]
    nch = (m + chunk - 1) // chunk
    w0, w1, w2, i0, i1, i2 = _wrap(periodic, cell_size)
    for c in prange(nch):
        lo = c * chunk
        hi = min(m, lo + chunk)
        _chunk(c, lo, hi, pairs, pos, vel, angvel, vest, west, radius, mass, material, pc, betan_tab, betas_tab,
               law, w0, w1, w2, i0, i1, i2, vel_grad[0], vel_grad[1], vel_grad[2], dt,
               hist, out, partial, False, facc, tacc, _NO_ROWS, skip, with_sums)
    _reduce(nch, partial, acc, worst)


@njit(cache=True, parallel=True, error_model="numpy")
def _contacts_domains(pairs, pos, vel, angvel, vest, west, radius, mass, material, pc, betan_tab, betas_tab,
                      law, periodic, cell_size, vel_grad, dt, hist, out, chunk, partial, facc, tacc,
                      skip, dom_chunk, dom_off, pair_rows, with_sums, acc, worst):
    """Domain d (chunks dom_chunk[d]..dom_chunk[d+1]-1) adds its pairs' forces, in pair
    order, into its own accumulator rows dom_off[d]..dom_off[d+1]-1 of facc/tacc (zeroed
    first; pair k's two particles at rows pair_rows[k]).  Domains run in parallel."""
    m = pairs.shape[0]
    nd = dom_chunk.shape[0] - 1
    w0, w1, w2, i0, i1, i2 = _wrap(periodic, cell_size)
    for d in prange(nd):
        facc[dom_off[d]:dom_off[d + 1]] = 0.0
        tacc[dom_off[d]:dom_off[d + 1]] = 0.0
        for c in range(dom_chunk[d], dom_chunk[d + 1]):
            lo = c * chunk
            hi = min(m, lo + chunk)
            _chunk(c, lo, hi, pairs, pos, vel, angvel, vest, west, radius, mass, material, pc, betan_tab,
                   betas_tab, law, w0, w1, w2, i0, i1, i2, vel_grad[0], vel_grad[1],
                   vel_grad[2], dt, hist, out, partial, True, facc, tacc, pair_rows, skip, with_sums)
    _reduce((m + chunk - 1) // chunk, partial, acc, worst)


@njit(cache=True)
def _domain_rows(pairs, dom_chunk, chunk, n):
    """Accumulator rows of the contact domains: each domain gives every particle its
    pairs touch one row (in the order of first touch in the pair list, which, the list
    being sorted by its first particle, is close to particle order; the domains' rows one
    after the other);
    returns the domains' first rows (D+1,), each pair's two rows (M, 2), and per particle
    its rows in domain order (CSR: ``ptr`` (n+1,), ``rows``)."""
    m = pairs.shape[0]
    nd = dom_chunk.shape[0] - 1
    mark = np.full(n, -1, dtype=np.int64)
    row_of = np.empty(n, dtype=np.int64)
    count = np.zeros(n + 1, dtype=np.int64)
    touched = np.empty(n, dtype=np.int64)
    dom_off = np.zeros(nd + 1, dtype=np.int64)
    pair_rows = np.empty((m, 2), dtype=np.int32)  # (int32: less to stream per pair)
    # pass 1: rows of each domain, pair rows, and how many domains touch each particle
    for d in range(nd):
        lo = dom_chunk[d] * chunk
        hi = min(m, dom_chunk[d + 1] * chunk)
        t = 0
        for k in range(lo, hi):
            for s in range(2):
                p = pairs[k, s]
                if mark[p] != d:
                    mark[p] = d
                    touched[t] = p
                    t += 1
        for q in range(t):
            row_of[touched[q]] = dom_off[d] + q
            count[touched[q] + 1] += 1
        dom_off[d + 1] = dom_off[d] + t
        for k in range(lo, hi):
            pair_rows[k, 0] = row_of[pairs[k, 0]]
            pair_rows[k, 1] = row_of[pairs[k, 1]]
    # pass 2: each particle's rows, in domain order (one sweep over the domains in order;
    # a particle has at most one row per domain)
    ptr = np.cumsum(count)
    fill = ptr[:n].copy()
    rows = np.empty(dom_off[nd], dtype=np.int32)
    mark[:] = -1
    for d in range(nd):
        lo = dom_chunk[d] * chunk
        hi = min(m, dom_chunk[d + 1] * chunk)
        for k in range(lo, hi):
            for s in range(2):
                p = pairs[k, s]
                if mark[p] != d:
                    mark[p] = d
                    rows[fill[p]] = pair_rows[k, s]
                    fill[p] += 1
    return dom_off, pair_rows, ptr, rows


def domain_split(pairs, chunk, n_domains, n):
    """Split the pair list into ``n_domains`` runs of whole chunks for
    :func:`contact_forces`: returns ``(dom_chunk, dom_off, pair_rows, ptr, rows)``: the
    chunk bounds of each domain (D+1,) and the accumulator rows of :func:`_domain_rows`
    (the accumulators need ``dom_off[-1]`` rows).  Depends only on the pair list, the
    chunk and the number of domains, never on the number of threads."""
    m = pairs.shape[0]
    nch = (m + chunk - 1) // chunk
    dom_chunk = np.array([(d * nch) // n_domains for d in range(n_domains + 1)], dtype=np.int64)
    return (dom_chunk,) + _domain_rows(pairs, dom_chunk, chunk, n)


def contact_forces(
    pairs, pos, vel, angvel, vest, west, radius, mass, kn_body, ks_body, material,
    mu_tab, betan_tab, betas_tab, estar_tab, gstar_tab, law,
    periodic, cell_size, vel_grad, dt,
    hist, out, chunk, partial, acc, worst, facc, tacc, skip=None, domains=None, pc=None, with_sums=True,
):
    """Forces of every pair; see the module docstring.

    With ``domains = (dom_chunk, dom_off, pair_rows, ...)`` (from :func:`domain_split`):
    each domain adds its pairs' forces and torques, in pair order, into its own
    accumulator rows of ``facc``/``tacc`` (R, 3); the particle kernel adds ``F_ext`` and
    then a particle's rows in domain order.  Domains run in parallel, so the result depends on the number of
    domains, never on the number of threads.  ``out`` is not written.

    Without ``domains`` (snapshots): per-pair results go to ``out`` (M, 8) (``F_a``, ``n x
    F_t``, ``delta/2``, sliding flag), in parallel chunks; ``facc``/``tacc`` are unused.

    ``partial`` (>= nchunks rows) is scratch; per-chunk sums are added to ``acc`` in chunk
    order.  ``worst`` receives (largest delta/min(r_a, r_b), pair index).  ``skip`` (M,)
    uint8 or None: pairs left out.  ``pc``: the pairs' :func:`pair_constants` (computed
    here if None).  ``with_sums`` False: forces only; the energy and stress slots of ``acc``
    are not meaningful after such a call (the accumulated ones do not grow, the current
    ones read zero)."""
    if skip is None or skip.shape[0] != pairs.shape[0]:
        skip = _NO_SKIP
    if pc is None:
        pc = pair_constants(pairs, kn_body, ks_body, material, mu_tab, estar_tab, gstar_tab, law == HERTZ)
    if domains is not None:
        _contacts_domains(pairs, pos, vel, angvel, vest, west, radius, mass, material, pc, betan_tab,
                          betas_tab, law, periodic, cell_size, vel_grad, dt, hist, out, chunk, partial,
                          facc, tacc, skip, domains[0], domains[1], domains[2], with_sums, acc, worst)
    else:
        _contacts_parallel(pairs, pos, vel, angvel, vest, west, radius, mass, material, pc, betan_tab,
                           betas_tab, law, periodic, cell_size, vel_grad, dt, hist, out, chunk, partial,
                           facc, tacc, skip, with_sums, acc, worst)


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
