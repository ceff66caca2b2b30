"""Node-to-segment penalty contact with Coulomb friction, rigid walls, periodic images.

Geometry.  Every particle's boundary is a counter-clockwise polygon of boundary nodes.
A slave node s of particle p is tested against the boundary segments of every master
particle q near p (and against its periodic images in a periodic cell) and against every
rigid wall.  The closest segment [a, b] gives the projection parameter xi in [0, 1], the
outward unit normal n = (t_y, -t_x) of the master (t = (b - a)/|b - a|) and the gap::

    g = (x_s - x_a) . n              (g < 0: penetration)

When the closest point is a master vertex v (a slave node inside the master near a
reflex vertex), the averaged normal of the two segments decides inside/outside and the
force acts along -(x_s - v)/|x_s - v| with g = -|x_s - v|: the gradient of the distance,
so that the penalty law stays conservative.

Both bodies of a pair are slave in turn (two-pass), so neither can sink into the other.
A wall is a line (point x_w, unit normal n_w into the domain): g = (x_s - x_w) . n_w.

Normal law (penalty, no tension)::

    f_n = eps_n l_s max(-g, 0),      energy 1/2 eps_n l_s g^2

with l_s the reference tributary length of the slave node (half its two boundary
segments), so that eps_n is a pressure per unit penetration [Pa/m] and the law is
conservative.  Tangential law (Coulomb with an elastic stick spring, the tangential
history kept per (slave node, master) pair)::

    f_t_trial = f_t(old) - eps_t l_s  ds,   ds = (du_s - du_m) . t
    f_t = f_t_trial                 if |f_t_trial| <= mu f_n   (stick)
    f_t = mu f_n sign(f_t_trial)    otherwise, dissipating mu f_n (|f_t_trial| - mu f_n)/(eps_t l_s)

du are the displacements since the last step (the master point interpolated with
1 - xi, xi, plus the change of its image shift when the periodic cell deforms; for a
wall its prescribed displacement).  The force F = f_n n + f_t t acts on
the slave node and -F on the master (shared (1 - xi), xi between a and b) or on the wall;
the wall's resultant is the sum of -F.  Contact energy (penalty + stick springs) is
reported so that the energy balance closes.

Broad phase: particle bounding boxes in a uniform cell grid (cell side = largest box),
candidate pairs from the 3 x 3 neighbouring cells; a periodic cell (a few particles) tests
every pair and every image shift.  The closest master segment of a slave node is found by a
windowed local search that starts at the segment matching the node's polar angle about the
master centre (see :func:`_closest_segment`), not by a scan of the whole master boundary.  The narrow phase is parallel over slave nodes, each
writing only its own contact slots (at most ``MAX_SLOTS``), and the forces are scattered
in a fixed serial order: bitwise identical for any thread count.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

MAX_SLOTS = 4
#: slot record columns (float array (NB, MAX_SLOTS, NCOL))
C_XI, C_GAP, C_FN, C_FT, C_NX, C_NY, C_TX, C_TY, C_DFRIC, C_STICK = range(10)
NCOL = 10
#: code of an empty contact slot (the kernels read it as a compile-time constant)
EMPTY = -(2 ** 62)


@njit(cache=True, parallel=True)
def bounding_boxes(x, boundary_nodes, boundary_ptr, out):
    """out[p] = (xmin, ymin, xmax, ymax, cx, cy, r, th0): bounding box and bounding circle
    (centre = mean boundary node, radius = farthest boundary node) of every particle, and
    the polar angle th0 of its first boundary node about the centre (the start of the
    closest-segment search, see :func:`_closest_segment`)."""
    n = boundary_ptr.size - 1
    for p in prange(n):
        xmin = 1e300
        ymin = 1e300
        xmax = -1e300
        ymax = -1e300
        cx = 0.0
        cy = 0.0
        for i in range(boundary_ptr[p], boundary_ptr[p + 1]):
            v = boundary_nodes[i]
            xmin = min(xmin, x[v, 0])
            xmax = max(xmax, x[v, 0])
            ymin = min(ymin, x[v, 1])
            ymax = max(ymax, x[v, 1])
            cx += x[v, 0]
            cy += x[v, 1]
        m = boundary_ptr[p + 1] - boundary_ptr[p]
        cx /= m
        cy /= m
        r2 = 0.0
        for i in range(boundary_ptr[p], boundary_ptr[p + 1]):
            v = boundary_nodes[i]
            r2 = max(r2, (x[v, 0] - cx) ** 2 + (x[v, 1] - cy) ** 2)
        out[p, 0] = xmin
        out[p, 1] = ymin
        out[p, 2] = xmax
        out[p, 3] = ymax
        out[p, 4] = cx
        out[p, 5] = cy
        out[p, 6] = np.sqrt(r2)
        v = boundary_nodes[boundary_ptr[p]]
        # the same operations as the search with a zero image shift: (x + 0.0) - (c + 0.0)
        out[p, 7] = np.arctan2((x[v, 1] + 0.0) - (cy + 0.0), (x[v, 0] + 0.0) - (cx + 0.0))


@njit(cache=True)
def _overlap(b, c, sx, sy, margin):
    return not (b[2] + margin < c[0] + sx or c[2] + sx + margin < b[0]
                or b[3] + margin < c[1] + sy or c[3] + sy + margin < b[1])


@njit(cache=True)
def _periodic_pairs(bbox, margin, cell_x, cell_y, pi, pj, ps, write):
    """Every (i, j, image shift) whose boxes overlap; stored at pi/pj/ps if ``write``.
    Returns the number of triples."""
    n = bbox.shape[0]
    m = 0
    for i in range(n):
        for j in range(n):
            for s in range(9):
                if i == j and s == 4:
                    continue
                sx = ((s % 3) - 1) * cell_x
                sy = ((s // 3) - 1) * cell_y
                if _overlap(bbox[i], bbox[j], sx, sy, margin):
                    if write:
                        pi[m] = i
                        pj[m] = j
                        ps[m] = s
                    m += 1
    return m


@njit(cache=True)
def _grid_pairs(bbox, margin, head, nxt, cx, cy, nx, ny, pi, pj, ps, write):
    """Pairs (i, j) of overlapping boxes from the 3 x 3 neighbouring grid cells; stored
    at pi/pj/ps if ``write``.  Returns the number of pairs."""
    n = bbox.shape[0]
    m = 0
    for i in range(n):
        for dy in range(-1, 2):
            for dx in range(-1, 2):
                gx = cx[i] + dx
                gy = cy[i] + dy
                if gx < 0 or gy < 0 or gx >= nx or gy >= ny:
                    continue
                j = head[gx + nx * gy]
                while j >= 0:
                    if j != i and not (bbox[i, 2] + margin < bbox[j, 0] or bbox[j, 2] + margin < bbox[i, 0]
                                       or bbox[i, 3] + margin < bbox[j, 1] or bbox[j, 3] + margin < bbox[i, 1]):
                        if write:  # (the test of _overlap, written out on the indices: no row views)
                            pi[m] = i
                            pj[m] = j
                            ps[m] = 4
                        m += 1
                    j = nxt[j]
    return m


@njit(cache=True)
def broad_phase(bbox, margin, periodic, cell_x, cell_y):
    """Candidate (slave particle, master particle, image shift) triples as a CSR list per
    slave particle: returns (ptr (Np+1,), master (M,), shift (M,) in 0..8).

    Shift s means the master is displaced by ((s % 3) - 1) cell_x, ((s // 3) - 1) cell_y.
    The pairs are counted first and then stored in arrays of the exact size (growing the
    arrays inside the search loop made it 20 times slower)."""
    n = bbox.shape[0]
    none = np.empty(0, dtype=np.int64)
    if periodic:
        m = _periodic_pairs(bbox, margin, cell_x, cell_y, none, none, none, False)
        pi = np.empty(m, dtype=np.int64)
        pj = np.empty(m, dtype=np.int64)
        ps = np.empty(m, dtype=np.int64)
        _periodic_pairs(bbox, margin, cell_x, cell_y, pi, pj, ps, True)
    else:
        side = 0.0
        x0 = 1e300
        y0 = 1e300
        x1 = -1e300
        y1 = -1e300
        for i in range(n):
            side = max(side, bbox[i, 2] - bbox[i, 0], bbox[i, 3] - bbox[i, 1])
            x0 = min(x0, bbox[i, 0])
            y0 = min(y0, bbox[i, 1])
            x1 = max(x1, bbox[i, 2])
            y1 = max(y1, bbox[i, 3])
        side += 2.0 * margin
        nx = int((x1 - x0) / side) + 1
        ny = int((y1 - y0) / side) + 1
        head = -np.ones(nx * ny, dtype=np.int64)
        nxt = -np.ones(n, dtype=np.int64)
        cx = np.empty(n, dtype=np.int64)
        cy = np.empty(n, dtype=np.int64)
        for i in range(n - 1, -1, -1):
            cx[i] = min(nx - 1, int((0.5 * (bbox[i, 0] + bbox[i, 2]) - x0) / side))
            cy[i] = min(ny - 1, int((0.5 * (bbox[i, 1] + bbox[i, 3]) - y0) / side))
            c = cx[i] + nx * cy[i]
            nxt[i] = head[c]
            head[c] = i
        m = _grid_pairs(bbox, margin, head, nxt, cx, cy, nx, ny, none, none, none, False)
        pi = np.empty(m, dtype=np.int64)
        pj = np.empty(m, dtype=np.int64)
        ps = np.empty(m, dtype=np.int64)
        _grid_pairs(bbox, margin, head, nxt, cx, cy, nx, ny, pi, pj, ps, True)
    cnt = np.zeros(n, dtype=np.int64)
    for q in range(m):
        cnt[pi[q]] += 1
    ptr = np.zeros(n + 1, dtype=np.int64)
    for i in range(n):
        ptr[i + 1] = ptr[i] + cnt[i]
    fill = ptr[:-1].copy()
    master = np.empty(m, dtype=np.int64)
    shift = np.empty(m, dtype=np.int64)
    # stable ordering: by slave particle, then by order found (deterministic)
    for q in range(m):
        i = pi[q]
        master[fill[i]] = pj[q]
        shift[fill[i]] = ps[q]
        fill[i] += 1
    # sort each slave's list by (master, shift) so the order does not depend on the grid
    for i in range(n):
        a = ptr[i]
        b = ptr[i + 1]
        for u in range(a + 1, b):
            km = master[u]
            ks = shift[u]
            v = u - 1
            while v >= a and (master[v] > km or (master[v] == km and shift[v] > ks)):
                master[v + 1] = master[v]
                shift[v + 1] = shift[v]
                v -= 1
            master[v + 1] = km
            shift[v + 1] = ks
    return ptr, master, shift


@njit(cache=True, inline="always")
def _wrap(j, m):
    """j mod m without an integer division when j is within (-m, 2m), as in the local
    segment search (the divisions were most of the search cost); the general modulo
    otherwise."""
    if j < 0:
        j += m
    elif j >= m:
        j -= m
    if j < 0 or j >= m:
        j = j % m
    return j


@njit(cache=True, inline="always")
def _segment_d2(x, boundary_nodes, b0, m, j, px, py, sx, sy):
    """Squared distance of (px, py) to boundary segment j (mod m) of the master that
    starts at b0 (shifted by sx, sy), and the clamped projection parameter."""
    j = _wrap(j, m)
    jb = j + 1
    if jb == m:
        jb = 0
    ia = boundary_nodes[b0 + j]
    ib = boundary_nodes[b0 + jb]
    ax = x[ia, 0] + sx
    ay = x[ia, 1] + sy
    tx = x[ib, 0] - x[ia, 0]
    ty = x[ib, 1] - x[ia, 1]
    ll = tx * tx + ty * ty
    xi = ((px - ax) * tx + (py - ay) * ty) / ll
    xi = min(1.0, max(0.0, xi))
    dx = px - ax - xi * tx
    dy = py - ay - xi * ty
    return dx * dx + dy * dy, xi


@njit(cache=True)
def _closest_segment(x, boundary_nodes, b0, m, px, py, sx, sy, cx, cy, th0_unshifted):
    """Closest boundary segment of a master polygon to a slave node: (d^2, j, xi).

    Windowed local search instead of a scan of all m segments: the search starts at the
    segment whose index matches the slave's polar angle about the master centre (c)
    relative to the angle of the master's first boundary node (the boundary is ordered
    counter-clockwise and nearly uniform in angle for a deformed disk), scans +-WINDOW
    segments, and extends the scanned interval by WINDOW segments on a side as long as
    the best segment lies within WINDOW of that side (up to the whole polygon).  For the
    star-shaped particles here and slave nodes within the contact margin or penetration
    depth this finds the global minimum of the full scan at a fraction of the cost.  Ties
    (a vertex shared by two segments) go to the lower index in the scanned order.
    th0_unshifted: the angle of the first boundary node about the unshifted centre
    (bounding_boxes column 7), used when the image shift is zero (bitwise the angle
    computed here: x + 0.0 - (c + 0.0) = x - c)."""
    WINDOW = 4
    if m <= 4 * WINDOW + 2:
        best = 1e300
        bj = -1
        bxi = 0.0
        for j in range(m):
            d2, xi = _segment_d2(x, boundary_nodes, b0, m, j, px, py, sx, sy)
            if d2 < best:
                best = d2
                bj = j
                bxi = xi
        return best, bj, bxi
    if sx == 0.0 and sy == 0.0:  # unshifted master: the angle precomputed per step (bbox[:, 7])
        th0 = th0_unshifted
    else:
        i0 = boundary_nodes[b0]
        th0 = np.arctan2(x[i0, 1] + sy - cy, x[i0, 0] + sx - cx)
    th = np.arctan2(py - cy, px - cx)
    fr = (th - th0) / (2.0 * np.pi)
    fr -= np.floor(fr)
    j0 = min(m - 1, int(fr * m))
    lo = j0 - WINDOW
    hi = j0 + WINDOW
    best = 1e300
    bk = lo
    bxi = 0.0
    for k in range(lo, hi + 1):
        d2, xi = _segment_d2(x, boundary_nodes, b0, m, k, px, py, sx, sy)
        if d2 < best:
            best = d2
            bk = k
            bxi = xi
    while hi - lo + 1 < m:
        if bk - lo < WINDOW:
            nlo = max(lo - WINDOW, hi + 1 - m)
            for k in range(lo - 1, nlo - 1, -1):
                d2, xi = _segment_d2(x, boundary_nodes, b0, m, k, px, py, sx, sy)
                if d2 < best:
                    best = d2
                    bk = k
                    bxi = xi
            lo = nlo
        elif hi - bk < WINDOW:
            nhi = min(hi + WINDOW, lo - 1 + m)
            for k in range(hi + 1, nhi + 1):
                d2, xi = _segment_d2(x, boundary_nodes, b0, m, k, px, py, sx, sy)
                if d2 < best:
                    best = d2
                    bk = k
                    bxi = xi
            hi = nhi
        else:
            break
    return best, _wrap(bk, m), bxi


@njit(cache=True, parallel=True)
def narrow_phase(x, x_prev, boundary_nodes, boundary_ptr, bnd_particle, l0, bbox,
                 ptr, master, shift, cell_x, cell_y, dcell_x, dcell_y,
                 wall_point, wall_normal, wall_disp, eps_n, eps_t, mu_pp, mu_wall,
                 margin, max_depth, old_code, old_ft, code, node_a, node_b, rec):
    """Contact slots of every slave boundary node (see the module docstring).

    bbox: the (Np, 8) table of :func:`bounding_boxes` (column 7 starts the search).
    old_code/old_ft: previous slots (tangential history); code (NB,S) int64 master code
    (particle q and image shift s: q*9 + s; wall w: -(w+1); empty slot: EMPTY),
    node_a/node_b (NB,S) master segment nodes, rec (NB,S,NCOL).  On entry the output
    buffers must hold a valid slot table (e.g. from an earlier call, or all slots EMPTY
    with zero records): only the slots that held a contact are zeroed when they fall
    empty, instead of rewriting all NB * S records every step.
    Returns the number of slave nodes whose slots overflowed."""
    NB = boundary_nodes.size
    nw = wall_point.shape[0]
    overflow = np.zeros(NB, dtype=np.int64)
    for s_ in prange(NB):
        used = 0  # bit k: slot k of this buffer held a contact (the others are already zero)
        for k in range(code.shape[1]):
            if code[s_, k] != EMPTY:
                used |= 1 << k
            code[s_, k] = EMPTY
        node = boundary_nodes[s_]
        p = bnd_particle[s_]
        px = x[node, 0]
        py = x[node, 1]
        dux = x[node, 0] - x_prev[node, 0]
        duy = x[node, 1] - x_prev[node, 1]
        nslot = 0
        ncand = ptr[p + 1] - ptr[p] + nw
        for c in range(ncand):
            if c < ptr[p + 1] - ptr[p]:
                q = master[ptr[p] + c]
                sh = shift[ptr[p] + c]
                sx = ((sh % 3) - 1) * cell_x
                sy = ((sh // 3) - 1) * cell_y
                # slave node inside the master's (shifted) box?
                if (px < bbox[q, 0] + sx - margin or px > bbox[q, 2] + sx + margin
                        or py < bbox[q, 1] + sy - margin or py > bbox[q, 3] + sy + margin):
                    continue
                rc = bbox[q, 6] + margin  # ... and inside its bounding circle?
                if (px - bbox[q, 4] - sx) ** 2 + (py - bbox[q, 5] - sy) ** 2 > rc * rc:
                    continue
                b0 = boundary_ptr[q]
                m = boundary_ptr[q + 1] - b0
                best, bj, bxi = _closest_segment(x, boundary_nodes, b0, m, px, py, sx, sy,
                                                 bbox[q, 4] + sx, bbox[q, 5] + sy, bbox[q, 7])
                ia = boundary_nodes[b0 + bj]
                ib = boundary_nodes[b0 + (bj + 1 if bj + 1 < m else 0)]
                tx = x[ib, 0] - x[ia, 0]
                ty = x[ib, 1] - x[ia, 1]
                ll = np.sqrt(tx * tx + ty * ty)
                tx /= ll
                ty /= ll
                nx = ty
                ny = -tx
                if bxi <= 0.0 or bxi >= 1.0:
                    # vertex: averaged normal with the adjacent segment
                    if bxi <= 0.0:
                        ic = boundary_nodes[b0 + (bj - 1 if bj > 0 else m - 1)]
                        ux = x[ia, 0] - x[ic, 0]
                        uy = x[ia, 1] - x[ic, 1]
                    else:
                        ic = boundary_nodes[b0 + (bj + 2 if bj + 2 < m else bj + 2 - m)]
                        ux = x[ic, 0] - x[ib, 0]
                        uy = x[ic, 1] - x[ib, 1]
                    lu = np.sqrt(ux * ux + uy * uy)
                    nx = nx + uy / lu
                    ny = ny - ux / lu
                    ln = np.sqrt(nx * nx + ny * ny)
                    nx /= ln
                    ny /= ln
                    vx = x[ia, 0] + sx + bxi * (x[ib, 0] - x[ia, 0])
                    vy = x[ia, 1] + sy + bxi * (x[ib, 1] - x[ia, 1])
                    gap = (px - vx) * nx + (py - vy) * ny
                    d = np.sqrt(best)
                    if gap >= 0.0 or d == 0.0:
                        continue
                    # inside, closest to the vertex: the force acts along the distance
                    # gradient (x_s - v)/|x_s - v|, which keeps the law conservative
                    nx = -(px - vx) / d
                    ny = -(py - vy) / d
                    tx = -ny
                    ty = nx
                    gap = -d
                else:
                    gap = (px - x[ia, 0] - sx) * nx + (py - x[ia, 1] - sy) * ny
                if gap >= 0.0 or gap < -max_depth[q]:
                    continue
                cd = q * 9 + sh
                # master point displacement, the image shift's change with the cell included
                dmx = (1.0 - bxi) * (x[ia, 0] - x_prev[ia, 0]) + bxi * (x[ib, 0] - x_prev[ib, 0]) \
                    + ((sh % 3) - 1) * dcell_x
                dmy = (1.0 - bxi) * (x[ia, 1] - x_prev[ia, 1]) + bxi * (x[ib, 1] - x_prev[ib, 1]) \
                    + ((sh // 3) - 1) * dcell_y
                mu = mu_pp
            else:
                w = c - (ptr[p + 1] - ptr[p])
                nx = wall_normal[w, 0]
                ny = wall_normal[w, 1]
                gap = (px - wall_point[w, 0]) * nx + (py - wall_point[w, 1]) * ny
                if gap >= 0.0:
                    continue
                tx = -ny
                ty = nx
                cd = -(w + 1)
                ia = -1
                ib = -1
                bxi = 0.0
                dmx = wall_disp[w, 0]
                dmy = wall_disp[w, 1]
                mu = mu_wall
            if nslot == code.shape[1]:
                overflow[s_] = 1
                continue
            fn = eps_n * l0[s_] * (-gap)
            kt = eps_t * l0[s_]
            ft_old = 0.0
            for k in range(old_code.shape[1]):
                if old_code[s_, k] == cd:
                    ft_old = old_ft[s_, k]
            ds = (dux - dmx) * tx + (duy - dmy) * ty
            ft = ft_old - kt * ds
            dfric = 0.0
            stick = 1.0
            lim = mu * fn
            if abs(ft) > lim:
                if kt > 0.0:
                    dfric = lim * (abs(ft) - lim) / kt
                ft = lim if ft > 0.0 else -lim
                stick = 0.0
            code[s_, nslot] = cd
            node_a[s_, nslot] = ia
            node_b[s_, nslot] = ib
            rec[s_, nslot, C_XI] = bxi
            rec[s_, nslot, C_GAP] = gap
            rec[s_, nslot, C_FN] = fn
            rec[s_, nslot, C_FT] = ft
            rec[s_, nslot, C_NX] = nx
            rec[s_, nslot, C_NY] = ny
            rec[s_, nslot, C_TX] = tx
            rec[s_, nslot, C_TY] = ty
            rec[s_, nslot, C_DFRIC] = dfric
            rec[s_, nslot, C_STICK] = stick
            nslot += 1
        for k in range(nslot, code.shape[1]):  # unused slots hold zeros (no stale records)
            if used & (1 << k):  # empty slots of the buffer are zero already: rewrite only used ones
                node_a[s_, k] = 0
                node_b[s_, k] = 0
                for c2 in range(rec.shape[2]):
                    rec[s_, k, c2] = 0.0
    return overflow.sum()


@njit(cache=True)
def scatter_contact_forces(boundary_nodes, code, node_a, node_b, rec, l0, eps_n, eps_t, f, wall_force):
    """Add the contact forces to f (P,2) and the walls' resultants (W,2), in a fixed order.

    Returns (contact energy: penalty + stick springs, frictional dissipation of the step,
    number of active slots)."""
    f[:] = 0.0
    wall_force[:] = 0.0
    energy = 0.0
    dfric = 0.0
    nact = 0
    NB = boundary_nodes.size
    for s_ in range(NB):
        node = boundary_nodes[s_]
        for k in range(code.shape[1]):
            cd = code[s_, k]
            if cd == EMPTY:
                break
            fn = rec[s_, k, C_FN]
            ft = rec[s_, k, C_FT]
            fx = fn * rec[s_, k, C_NX] + ft * rec[s_, k, C_TX]
            fy = fn * rec[s_, k, C_NY] + ft * rec[s_, k, C_TY]
            f[node, 0] += fx
            f[node, 1] += fy
            if cd < 0:
                w = -cd - 1
                wall_force[w, 0] -= fx
                wall_force[w, 1] -= fy
            else:
                xi = rec[s_, k, C_XI]
                f[node_a[s_, k], 0] -= (1.0 - xi) * fx
                f[node_a[s_, k], 1] -= (1.0 - xi) * fy
                f[node_b[s_, k], 0] -= xi * fx
                f[node_b[s_, k], 1] -= xi * fy
            energy += 0.5 * eps_n * l0[s_] * rec[s_, k, C_GAP] ** 2
            if eps_t > 0.0:
                energy += 0.5 * ft ** 2 / (eps_t * l0[s_])
            dfric += rec[s_, k, C_DFRIC]
            nact += 1
    return energy, dfric, nact


@njit(cache=True)
def contact_tangent_coo(x, boundary_nodes, code, node_a, node_b, rec, l0, eps_n, eps_t, mu_pp, mu_wall):
    """Tangent of minus the contact forces (COO) on the nodes (s, a, b) of every contact.

    Normal part: the exact Hessian of the penalty energy 1/2 k g^2, k = eps_n l_s::

        k (N N^T + g H),   H = -(T N0^T + N0 T^T)/l - g/l^2 N0 N0^T

    with N = w n, T = w t, N0 = (0, -n, n), w = (1, -(1 - xi), -xi) and l = |x_b - x_a|
    (the second variation of g = (x_s - x_a) . n through the rotation of n and the
    sliding of xi; Wriggers, Computational Contact Mechanics, 2nd ed., sect. 9.1).  At a
    master vertex (xi clamped to 0 or 1, force along x_s - v) the energy is
    1/2 k |x_s - v|^2 and its Hessian k I.  On a wall, k n n^T.  Tangential part, the
    rotation of t and the sliding of xi neglected: eps_t l_s w w^T t t^T (stick) or
    mu k sign(f_t) w w^T t n^T (slip).  Without the geometric terms Newton converges
    only linearly once the pores close (many deep contacts on curved boundaries)."""
    NB = boundary_nodes.size
    cnt = 0
    for s_ in range(NB):
        for k in range(code.shape[1]):
            if code[s_, k] == EMPTY:
                break
            cnt += 1
    rows = np.empty(cnt * 36, dtype=np.int64)
    cols = np.empty(cnt * 36, dtype=np.int64)
    vals = np.zeros(cnt * 36)
    q = 0
    nodes = np.empty(3, dtype=np.int64)
    wgt = np.empty(3)
    w0 = np.array([0.0, -1.0, 1.0])  # N0 = w0 n
    blk = np.empty((2, 2))
    tn = np.zeros((2, 2))  # t n^T
    nn2 = np.zeros((2, 2))  # n n^T
    c1 = 0.0
    c2 = 0.0
    for s_ in range(NB):
        for k in range(code.shape[1]):
            cd = code[s_, k]
            if cd == EMPTY:
                break
            r = rec[s_, k]
            nx, ny, tx, ty = r[C_NX], r[C_NY], r[C_TX], r[C_TY]
            kn = eps_n * l0[s_]
            blk[0, 0] = kn * nx * nx
            blk[0, 1] = kn * nx * ny
            blk[1, 0] = kn * ny * nx
            blk[1, 1] = kn * ny * ny
            if r[C_STICK] > 0.5:
                kt = eps_t * l0[s_]
                blk[0, 0] += kt * tx * tx
                blk[0, 1] += kt * tx * ty
                blk[1, 0] += kt * ty * tx
                blk[1, 1] += kt * ty * ty
            else:
                mu = mu_wall if cd < 0 else mu_pp
                sg = 1.0 if r[C_FT] > 0.0 else -1.0
                blk[0, 0] += sg * mu * kn * tx * nx
                blk[0, 1] += sg * mu * kn * tx * ny
                blk[1, 0] += sg * mu * kn * ty * nx
                blk[1, 1] += sg * mu * kn * ty * ny
            nodes[0] = boundary_nodes[s_]
            wgt[0] = 1.0
            nn = 1
            geo = False
            if cd >= 0:
                ia = node_a[s_, k]
                ib = node_b[s_, k]
                nodes[1] = ia
                nodes[2] = ib
                xi = r[C_XI]
                wgt[1] = -(1.0 - xi)
                wgt[2] = -xi
                nn = 3
                if xi <= 0.0 or xi >= 1.0:  # vertex: k I = k (n n^T + t t^T)
                    blk[0, 0] += kn * tx * tx
                    blk[0, 1] += kn * tx * ty
                    blk[1, 0] += kn * ty * tx
                    blk[1, 1] += kn * ty * ty
                else:
                    geo = True
                    g = r[C_GAP]
                    ll = np.sqrt((x[ib, 0] - x[ia, 0]) ** 2 + (x[ib, 1] - x[ia, 1]) ** 2)
                    c1 = -kn * g / ll          # times (T N0^T + N0 T^T)
                    c2 = -kn * g * g / (ll * ll)  # times N0 N0^T
                    tn[0, 0] = tx * nx
                    tn[0, 1] = tx * ny
                    tn[1, 0] = ty * nx
                    tn[1, 1] = ty * ny
                    nn2[0, 0] = nx * nx
                    nn2[0, 1] = nx * ny
                    nn2[1, 0] = nx * ny
                    nn2[1, 1] = ny * ny
            for i in range(3):
                for j in range(3):
                    for a in range(2):
                        for b in range(2):
                            if i < nn and j < nn:
                                rows[q] = 2 * nodes[i] + a
                                cols[q] = 2 * nodes[j] + b
                                v = wgt[i] * wgt[j] * blk[a, b]
                                if geo:
                                    v += c1 * (wgt[i] * w0[j] * tn[a, b] + w0[i] * wgt[j] * tn[b, a]) \
                                        + c2 * w0[i] * w0[j] * nn2[a, b]
                                vals[q] = v
                            else:
                                rows[q] = 0
                                cols[q] = 0
                                vals[q] = 0.0
                            q += 1
    return rows, cols, vals


def boundary_tables(points: np.ndarray, boundary_nodes: np.ndarray, boundary_ptr: np.ndarray):
    """Particle of every boundary slot and its reference tributary length l_s."""
    n = boundary_ptr.size - 1
    counts = np.diff(boundary_ptr)
    bnd_particle = np.repeat(np.arange(n, dtype=np.int64), counts)
    local = np.arange(boundary_nodes.size) - np.repeat(boundary_ptr[:-1], counts)
    nxt = boundary_nodes[np.repeat(boundary_ptr[:-1], counts) + (local + 1) % np.repeat(counts, counts)]
    seg = np.linalg.norm(points[nxt] - points[boundary_nodes], axis=1)
    prv = np.repeat(boundary_ptr[:-1], counts) + (local - 1) % np.repeat(counts, counts)
    l0 = 0.5 * (seg + seg[prv])
    return bnd_particle, l0, seg
