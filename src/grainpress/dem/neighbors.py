"""Neighbour search: cell list + Verlet pair list with a skin, contact history merge.

The pair list holds every pair ``(a, b)``, ``a < b``, whose surface gap is below the skin
``s`` at the last rebuild: ``|x_b - x_a| < r_a + r_b + s`` (minimum image in the periodic
directions).  It stays valid while no gap can have closed by more than ``s``, i.e. while

    2 * max_i |u_i| + eps_affine * (2 r_max + s) < s,

where ``u_i`` is particle i's displacement since the rebuild, not counting the affine
motion of a deforming periodic cell, and ``eps_affine`` the largest relative change of a
cell length since the rebuild (without a deforming cell this is the usual "rebuild when
some particle has moved more than half the skin").

Search (O(N)): particles are binned in a uniform grid of cubic-ish cells of side
``h >= 2 r_min + s``; particle ``i`` scans the cells within ``2 r_i + s`` of its centre and
keeps only partners that are not larger (``r_j < r_i``, ties broken by index).  Each pair
is so found exactly once, by its larger particle, and a size ratio of 6 or more costs only
the few large particles a wider scan (a single grid sized for the largest particle would
put hundreds of small ones in every cell).

Layout (all int64): pairs sorted by ``(a, b)``; ``row_start[a] .. row_start[a+1]`` are the
pairs whose first particle is ``a``; ``tr_start[b] .. tr_start[b+1]`` index (through
``tr_index``) the pairs whose second particle is ``b``, in increasing pair order.  The
per-particle gather of contact forces walks these two lists in this fixed order, which
is what makes the parallel force sum independent of the thread count.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange


@njit(cache=True, error_model="numpy")
def _grid_geometry(pos, n, periodic, cell_lo, cell_size, h_min, max_cells):
    """Grid origin, number of cells and cell side per dimension (cells >= h_min, at most
    max_cells of them)."""
    lo = np.empty(3)
    length = np.empty(3)
    for d in range(3):
        if periodic[d]:
            lo[d] = cell_lo[d]
            length[d] = cell_size[d]
        else:
            mn = np.inf
            mx = -np.inf
            for i in range(n):
                v = pos[i, d]
                if v < mn:
                    mn = v
                if v > mx:
                    mx = v
            if n == 0:
                mn = 0.0
                mx = 0.0
            lo[d] = mn
            length[d] = max((mx - mn) * (1.0 + 1e-12), h_min)
    h = h_min
    nc = np.empty(3, dtype=np.int64)
    side = np.empty(3)
    while True:
        total = 1
        for d in range(3):
            k = int(length[d] / h)
            if k < 1:
                k = 1
            nc[d] = k
            side[d] = length[d] / k
            total *= k
        if total <= max_cells:
            break
        h *= 1.25
    return lo, nc, side


@njit(cache=True, error_model="numpy", inline="always")
def _cell_index(x, lo, nc, side, periodic):
    """Cell of coordinate x along one dimension."""
    f = np.floor((x - lo) / side)
    if periodic:
        return int(f) % nc
    return int(min(max(f, 0.0), nc - 1.0))


@njit(cache=True, error_model="numpy")
def bin_particles(pos, periodic, cell_lo, cell_size, h_min, max_cells):
    """Counting sort of the particles into cells.

    Returns ``(lo, nc, side, cell_start, cell_items, cell_of)``: the particles of cell ``c``
    (flat index ``(cx * ny + cy) * nz + cz``) are ``cell_items[cell_start[c]:cell_start[c+1]]``
    in increasing particle index.
    """
    n = pos.shape[0]
    lo, nc, side = _grid_geometry(pos, n, periodic, cell_lo, cell_size, h_min, max_cells)
    ncell = nc[0] * nc[1] * nc[2]
    cell_of = np.empty(n, dtype=np.int64)
    counts = np.zeros(ncell + 1, dtype=np.int64)
    for i in range(n):
        c0 = _cell_index(pos[i, 0], lo[0], nc[0], side[0], periodic[0])
        c1 = _cell_index(pos[i, 1], lo[1], nc[1], side[1], periodic[1])
        c2 = _cell_index(pos[i, 2], lo[2], nc[2], side[2], periodic[2])
        f = (c0 * nc[1] + c1) * nc[2] + c2
        cell_of[i] = f
        counts[f + 1] += 1
    for c in range(ncell):
        counts[c + 1] += counts[c]
    cell_start = counts.copy()
    fill = counts[:-1].copy()
    cell_items = np.empty(n, dtype=np.int64)
    for i in range(n):
        f = cell_of[i]
        cell_items[fill[f]] = i
        fill[f] += 1
    return lo, nc, side, cell_start, cell_items, cell_of


@njit(cache=True, error_model="numpy", inline="always")
def _wrap_index(c, nc):
    """c mod nc for the c of a cell scan (usually one cell outside): no integer division."""
    if c >= nc:
        c -= nc
        if c >= nc:
            c %= nc
    elif c < 0:
        c += nc
        if c < 0:
            c %= nc
    return c


@njit(cache=True, error_model="numpy", inline="always")
def _cell_range(x, reach, lo, side, nc, periodic):
    """First cell and number of cells that a particle at x with reach ``reach`` must scan
    along one dimension."""
    fa = np.floor((x - reach - lo) / side)
    fb = np.floor((x + reach - lo) / side)
    if not periodic:
        fa = min(max(fa, -1.0), nc + 0.0)
        fb = min(max(fb, -1.0), nc + 0.0)
    a = int(fa)
    b = int(fb)
    if periodic:
        if b - a + 1 >= nc:
            return 0, nc
        return a, b - a + 1
    if a < 0:
        a = 0
    if b > nc - 1:
        b = nc - 1
    return a, (b - a + 1 if b >= a else 0)


@njit(cache=True, error_model="numpy")
def _scan(i, pos, radius, cpos, skin, periodic, cell_size, lo, nc, side, cell_start, cell_items, out, write_at, limit):
    """Partners of particle i that are not larger than i; if out is non-empty, writes its
    ``limit`` partners (the count of a first call) at out[write_at:], using out[-1] as a
    spare slot.  Returns the count.  ``cpos``: centres and radii in cell order (the
    candidates of a cell column are then read from consecutive memory)."""
    xi0 = pos[i, 0]
    xi1 = pos[i, 1]
    xi2 = pos[i, 2]
    ri = radius[i]
    reach = 2.0 * ri + skin
    # cell range per dimension (scalars: no allocation in this per-particle routine)
    f0, n0 = _cell_range(xi0, reach, lo[0], side[0], nc[0], periodic[0])
    f1, n1 = _cell_range(xi1, reach, lo[1], side[1], nc[1], periodic[1])
    f2, n2 = _cell_range(xi2, reach, lo[2], side[2], nc[2], periodic[2])
    found = 0
    write = out.shape[0] > 0
    spare = out.shape[0] - 1
    per0 = periodic[0]
    per1 = periodic[1]
    per2 = periodic[2]
    L0 = cell_size[0]
    L1 = cell_size[1]
    L2 = cell_size[2]
    iL0 = 1.0 / L0 if per0 else 0.0
    iL1 = 1.0 / L1 if per1 else 0.0
    iL2 = 1.0 / L2 if per2 else 0.0
    for ix in range(n0):
        cx = f0 + ix
        if per0:
            cx = _wrap_index(cx, nc[0])
        for iy in range(n1):
            cy = f1 + iy
            if per1:
                cy = _wrap_index(cy, nc[1])
            # the z cells of a column are consecutive in cell_items: scan them as one run
            # (two where the range wraps around a periodic boundary)
            base = (cx * nc[1] + cy) * nc[2]
            zs = _wrap_index(f2, nc[2]) if per2 else f2
            ze = zs + n2
            for run in range(2):
                if run == 0:
                    qa = cell_start[base + zs]
                    qb = cell_start[base + min(ze, nc[2])]
                else:
                    if ze <= nc[2]:
                        break
                    qa = cell_start[base]
                    qb = cell_start[base + ze - nc[2]]
                for q in range(qa, qb):
                    # branch-free (the tests below are unpredictable): every candidate is
                    # written at the next free slot, which advances only for a partner;
                    # once the particle's slots are full, writes go to the spare last slot
                    j = cell_items[q]
                    rj = cpos[q, 3]
                    d0 = cpos[q, 0] - xi0
                    d1 = cpos[q, 1] - xi1
                    d2 = cpos[q, 2] - xi2
                    if per0:
                        d0 -= L0 * np.rint(d0 * iL0)
                    if per1:
                        d1 -= L1 * np.rint(d1 * iL1)
                    if per2:
                        d2 -= L2 * np.rint(d2 * iL2)
                    cut = ri + rj + skin
                    take = (d0 * d0 + d1 * d1 + d2 * d2 < cut * cut) & ((rj < ri) | ((rj == ri) & (j > i)))
                    if write:
                        out[write_at + found if found < limit else spare] = j
                    found += 1 if take else 0
    return found


_SCAN_CHUNK = 1024  # particles per chunk of the single-pass search


@njit(cache=True, parallel=True, error_model="numpy")
def _find_pairs(pos, radius, skin, periodic, cell_size, lo, nc, side, cell_start, cell_items, per_particle):
    """Partners of every particle, in scan order.  One scan per particle: each chunk of
    ``_SCAN_CHUNK`` particles writes into its own buffer of ``per_particle`` slots per
    particle, and the buffers are then packed; a chunk whose buffer overflows (e.g. the
    large particles of a wide size distribution) is scanned again straight into place."""
    n = pos.shape[0]
    nch = (n + _SCAN_CHUNK - 1) // _SCAN_CHUNK
    cap = _SCAN_CHUNK * per_particle
    buf = np.empty((nch, cap + 1), dtype=np.int64)  # + the spare slot of _scan
    used = np.zeros(nch, dtype=np.int64)
    counts = np.zeros(n + 1, dtype=np.int64)
    cpos = np.empty((n, 4))
    for q in prange(n):
        j = cell_items[q]
        cpos[q, 0] = pos[j, 0]
        cpos[q, 1] = pos[j, 1]
        cpos[q, 2] = pos[j, 2]
        cpos[q, 3] = radius[j]
    for c in prange(nch):
        row = buf[c]
        w = 0
        for i in range(c * _SCAN_CHUNK, min(n, (c + 1) * _SCAN_CHUNK)):
            room = cap - w if w < cap else 0
            f = _scan(i, pos, radius, cpos, skin, periodic, cell_size, lo, nc, side, cell_start, cell_items, row, w, room)
            counts[i + 1] = f
            w += f
        used[c] = w
    for i in range(n):
        counts[i + 1] += counts[i]
    partner = np.empty(counts[n] + 1, dtype=np.int64)
    for c in prange(nch):
        i0 = c * _SCAN_CHUNK
        i1 = min(n, (c + 1) * _SCAN_CHUNK)
        if used[c] <= cap:
            partner[counts[i0]:counts[i1]] = buf[c, :used[c]]
        else:
            for i in range(i0, i1):
                _scan(i, pos, radius, cpos, skin, periodic, cell_size, lo, nc, side, cell_start, cell_items, partner, counts[i],
                      counts[i + 1] - counts[i])
    return counts, partner[:-1]


@njit(cache=True, error_model="numpy")
def _canonical_csr(n, finder_start, partner):
    """From pairs (finder i, partner j) build the sorted (a<b) list and both CSR indices."""
    m = partner.shape[0]
    row_count = np.zeros(n + 1, dtype=np.int64)
    for i in range(n):
        for q in range(finder_start[i], finder_start[i + 1]):
            j = partner[q]
            a = i if i < j else j
            row_count[a + 1] += 1
    for a in range(n):
        row_count[a + 1] += row_count[a]
    row_start = row_count
    fill = row_start[:-1].copy()
    pairs = np.empty((m, 2), dtype=np.int64)
    for i in range(n):
        for q in range(finder_start[i], finder_start[i + 1]):
            j = partner[q]
            if i < j:
                a = i
                b = j
            else:
                a = j
                b = i
            pairs[fill[a], 0] = a
            pairs[fill[a], 1] = b
            fill[a] += 1
    # insertion sort of each row by b (rows are short)
    for a in range(n):
        s = row_start[a]
        e = row_start[a + 1]
        for k in range(s + 1, e):
            v = pairs[k, 1]
            t = k - 1
            while t >= s and pairs[t, 1] > v:
                pairs[t + 1, 1] = pairs[t, 1]
                t -= 1
            pairs[t + 1, 1] = v
    tr_start, tr_index = transpose_index(n, pairs)
    return pairs, row_start, tr_start, tr_index


@njit(cache=True, error_model="numpy")
def transpose_index(n, pairs):
    """CSR of the pairs by their second particle, pair indices increasing within a row."""
    m = pairs.shape[0]
    tr_start = np.zeros(n + 1, dtype=np.int64)
    for k in range(m):
        tr_start[pairs[k, 1] + 1] += 1
    for b in range(n):
        tr_start[b + 1] += tr_start[b]
    fill = tr_start[:-1].copy()
    tr_index = np.empty(m, dtype=np.int64)
    for k in range(m):
        b = pairs[k, 1]
        tr_index[fill[b]] = k
        fill[b] += 1
    return tr_start, tr_index


@njit(cache=True, error_model="numpy")
def row_starts(n, pairs):
    """CSR row starts of a pair list sorted by its first column."""
    row_start = np.zeros(n + 1, dtype=np.int64)
    for k in range(pairs.shape[0]):
        row_start[pairs[k, 0] + 1] += 1
    for a in range(n):
        row_start[a + 1] += row_start[a]
    return row_start


def build_pair_list(pos, radius, skin, periodic, cell_lo, cell_size, h_min=None, max_cells=None, per_particle=12):
    """Verlet pair list of a configuration.

    Returns ``(pairs, row_start, tr_start, tr_index, cell_items)``; ``cell_items`` is the
    particle order by cell (the permutation used for spatial reordering).
    ``per_particle``: partners per particle the single-pass search buffers (a chunk that
    needs more is scanned twice; the result is the same).
    """
    n = pos.shape[0]
    periodic = np.asarray(periodic, dtype=np.bool_)
    if h_min is None:
        h_min = 2.0 * float(radius.min()) + skin if n else 1.0
    if max_cells is None:
        max_cells = max(8 * n, 1)
    lo, nc, side, cell_start, cell_items, _ = bin_particles(
        pos, periodic, np.asarray(cell_lo, float), np.asarray(cell_size, float), float(h_min), int(max_cells)
    )
    finder_start, partner = _find_pairs(pos, radius, float(skin), periodic, np.asarray(cell_size, float), lo, nc, side, cell_start,
                                        cell_items, int(per_particle))
    pairs, row_start, tr_start, tr_index = _canonical_csr(n, finder_start, partner)
    return pairs, row_start, tr_start, tr_index, cell_items


@njit(cache=True, error_model="numpy")
def merge_history(old_pairs, old_hist, new_pairs, n):
    """Carry the tangential history of pairs present in both sorted lists (keys a*n+b)."""
    m_new = new_pairs.shape[0]
    w = old_hist.shape[1]
    hist = np.zeros((m_new, w))
    p = 0
    m_old = old_pairs.shape[0]
    for k in range(m_new):
        key = new_pairs[k, 0] * n + new_pairs[k, 1]
        while p < m_old and old_pairs[p, 0] * n + old_pairs[p, 1] < key:
            p += 1
        if p < m_old and old_pairs[p, 0] * n + old_pairs[p, 1] == key:
            for c in range(w):
                hist[k, c] = old_hist[p, c]
    return hist


@njit(cache=True, error_model="numpy")
def relabel_pairs(pairs, hist, inverse):
    """Pairs and their history after particle i became inverse[i]; re-canonicalised and
    sorted by key.  History vectors live on the first particle, so a swap negates them."""
    m = pairs.shape[0]
    n = inverse.shape[0]
    out = np.empty_like(pairs)
    h = hist.copy()
    keys = np.empty(m, dtype=np.int64)
    for k in range(m):
        a = inverse[pairs[k, 0]]
        b = inverse[pairs[k, 1]]
        if a > b:
            a, b = b, a
            for c in range(h.shape[1]):
                h[k, c] = -h[k, c]
        out[k, 0] = a
        out[k, 1] = b
        keys[k] = a * n + b
    order = np.argsort(keys, kind="mergesort")
    return out[order], h[order]


def brute_force_pairs(pos, radius, skin, periodic, cell_size):
    """Reference O(N^2) pair list (for tests): sorted (a<b) pairs within r_a + r_b + skin."""
    d = pos[None, :, :] - pos[:, None, :]
    for k in range(3):
        if periodic[k]:
            d[..., k] -= cell_size[k] * np.rint(d[..., k] / cell_size[k])
    dist2 = (d * d).sum(-1)
    cut = radius[:, None] + radius[None, :] + skin
    a, b = np.nonzero(np.triu(dist2 < cut * cut, k=1))
    return np.stack([a, b], axis=1).astype(np.int64)
