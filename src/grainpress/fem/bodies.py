"""Per-body operators of an assembly whose particles share one template mesh: the
co-rotated stiffness at rest, and batched solves with it.

Used by the explicit solver for two things that need a non-diagonal operator per body
(:mod:`~grainpress.fem.explicit`, "Rayleigh beta and selective mass scaling"):

* the stiffness-proportional Rayleigh damping C = alpha M + beta K of the neo-Hookean
  study, beta treated implicitly (explicit beta K v is stable only for steps about a
  hundred times below the lumped-mass step);
* selective mass scaling M_s = M + eta_b K_b: mass added in proportion to the stiffness,
  so a deformation mode of frequency omega gets the relative added mass eta_b omega^2 (at
  most 1/omega_max^2 of the mesh's highest modes, negligible for the disk's lowest modes),
  and the rigid-body modes, which K_b does not strain, get none: translation and rotation
  keep their exact inertia.

K_b = R_b K0 R_b^T: K0 (2n x 2n, n nodes per body) is the consistent tangent of the unit
template disk at rest (its average-nodal-pressure formulation, instantaneous moduli) and
R_b the body's rotation, the polar part of sum_i m_i (x_i - c)(X_i - C)^T (so a body
that has turned keeps a rotation-free damping and added mass).  In 2D plane strain the
stiffness of a mesh scaled by r does not depend on r, and the lumped mass scales as r^2:
M_b = r_b^2 M0.  The per-body operator of a step,

    A_b = (1 + alpha dt/2) M_b + (eta_b + beta dt/2) K_b,

is therefore r_b^2 R_b A0 R_b^T with ONE template matrix A0 = (1 + alpha dt/2) M0 + c K0
when eta_b = c r_b^2 - beta dt/2: c is chosen so that the smallest body gets the eta its
stability needs, and larger bodies get more (the same relative added mass per mode,
since their modes are slower by r).  One sparse Cholesky factor of A0 (SuperLU's minimum
degree ordering, factor computed dense and kept sparse: the fill pattern is exact) then
serves every body, and the solves run over blocks of :data:`W` bodies at once so that
the factor is read once per block and the arithmetic vectorises across bodies.

Everything is in fixed blocks of bodies, so results are bitwise the same for any number of
threads.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sl
import scipy.sparse as sp
from numba import njit, prange

from ..errors import ScenarioError
from .mesh import assemble_disks
from .system import FemAssembly

#: bodies per block of the batched kernels (the inner loops vectorise over them; 64 was the
#: fastest of 8-200 for 400 disks of 404 triangles, 3.3 ms per solve on one thread)
W = 64


@njit(cache=True, parallel=True)
def body_frames(x, Xc, m0, npn, cs):
    """cs[b] = (cos, sin) of the rotation of body b (nodes b*npn ... (b+1)*npn - 1): the
    polar part of sum_i m0_i (x_i - c_b)(Xc_i)^T, Xc the template's nodes about their
    mass centre, c_b the body's mass centre."""
    nb = cs.shape[0]
    mt = 0.0
    for i in range(npn):
        mt += m0[i]
    for b in prange(nb):
        base = b * npn
        cx = 0.0
        cy = 0.0
        for i in range(npn):
            cx += m0[i] * x[base + i, 0]
            cy += m0[i] * x[base + i, 1]
        cx /= mt
        cy /= mt
        a00 = 0.0
        a01 = 0.0
        a10 = 0.0
        a11 = 0.0
        for i in range(npn):
            dx = x[base + i, 0] - cx
            dy = x[base + i, 1] - cy
            a00 += m0[i] * dx * Xc[i, 0]
            a01 += m0[i] * dx * Xc[i, 1]
            a10 += m0[i] * dy * Xc[i, 0]
            a11 += m0[i] * dy * Xc[i, 1]
        th = np.arctan2(a10 - a01, a00 + a11)
        cs[b, 0] = np.cos(th)
        cs[b, 1] = np.sin(th)


@njit(cache=True, inline="always")
def _gather(v, cs, b, npn, rows, Z, w):
    """Column w of Z: body b's vector v in its own frame (R_b^T v), dof d at row rows[d]."""
    c = cs[b, 0]
    s = cs[b, 1]
    base = b * npn
    for i in range(npn):
        gx = v[base + i, 0]
        gy = v[base + i, 1]
        Z[rows[2 * i], w] = c * gx + s * gy
        Z[rows[2 * i + 1], w] = -s * gx + c * gy


@njit(cache=True, inline="always")
def _scatter(Z, cs, scale, b, npn, rows, out, w):
    """Body b's rows of out: scale[b] R_b times column w of Z (dof d at row rows[d])."""
    c = cs[b, 0]
    s = cs[b, 1]
    f = scale[b]
    base = b * npn
    for i in range(npn):
        lx = Z[rows[2 * i], w]
        ly = Z[rows[2 * i + 1], w]
        out[base + i, 0] = f * (c * lx - s * ly)
        out[base + i, 1] = f * (s * lx + c * ly)


@njit(cache=True, parallel=True)
def body_matvec(v, cs, scale, indptr, indices, data, npn, out):
    """out_b = scale[b] R_b K0 R_b^T v_b for every body b (K0 in CSR, dof 2 i + k)."""
    nb = cs.shape[0]
    nd = 2 * npn
    rows = np.arange(nd)
    nblk = (nb + W - 1) // W
    for blk in prange(nblk):
        b0 = blk * W
        nw = min(W, nb - b0)
        Z = np.zeros((nd, W))
        Y = np.zeros((nd, W))
        for w in range(nw):
            _gather(v, cs, b0 + w, npn, rows, Z, w)
        for r in range(nd):
            yr = Y[r]
            for p in range(indptr[r], indptr[r + 1]):
                zj = Z[indices[p]]
                a = data[p]
                for w in range(nw):
                    yr[w] += a * zj[w]
        for w in range(nw):
            _scatter(Y, cs, scale, b0 + w, npn, rows, out, w)


@njit(cache=True, parallel=True)
def body_solve(rhs, cs, scale, iperm, colptr, rowidx, lval, inv_diag, npn, out):
    """out_b = scale[b] R_b A0^-1 R_b^T rhs_b for every body b, with A0 = L L^T in a
    fill-reducing ordering (dof d of the template at position iperm[d]; L's strictly
    lower part in CSC: colptr, rowidx, lval; inv_diag = 1 / diag(L))."""
    nb = cs.shape[0]
    nd = 2 * npn
    nblk = (nb + W - 1) // W
    for blk in prange(nblk):
        b0 = blk * W
        nw = min(W, nb - b0)
        Z = np.zeros((nd, W))
        for w in range(nw):
            _gather(rhs, cs, b0 + w, npn, iperm, Z, w)
        for j in range(nd):  # L y = z
            zj = Z[j]
            dj = inv_diag[j]
            for w in range(nw):
                zj[w] *= dj
            for p in range(colptr[j], colptr[j + 1]):
                zi = Z[rowidx[p]]
                a = lval[p]
                for w in range(nw):
                    zi[w] -= a * zj[w]
        for j in range(nd - 1, -1, -1):  # L^T x = y
            zj = Z[j]
            acc = np.zeros(W)
            for p in range(colptr[j], colptr[j + 1]):
                zi = Z[rowidx[p]]
                a = lval[p]
                for w in range(nw):
                    acc[w] += a * zi[w]
            dj = inv_diag[j]
            for w in range(nw):
                zj[w] = (zj[w] - acc[w]) * dj
        for w in range(nw):
            _scatter(Z, cs, scale, b0 + w, npn, iperm, out, w)


def nested_dissection(X: np.ndarray, indptr: np.ndarray, indices: np.ndarray, leaf: int = 12) -> np.ndarray:
    """A fill-reducing elimination order of the nodes X (n,2) of a mesh graph (CSR
    adjacency): geometric nested dissection, the nodes split at the median of their wider
    extent, the left nodes with a neighbour on the right as the separator, eliminated last
    (parts of at most ``leaf`` nodes kept in place).  On the 400-triangle disk: 20,800
    entries in L against 31,600 for reverse Cuthill-McKee and 56,000-70,000 for
    SuperLU's orderings (2 x 2 node blocks).  SciPy has no sparse Cholesky with a nested
    dissection or AMD ordering, hence this."""
    n = X.shape[0]
    out: list[int] = []

    def split(idx: np.ndarray) -> None:
        if idx.size <= leaf:
            out.extend(idx.tolist())
            return
        p = X[idx]
        ax = int(np.argmax(p.max(axis=0) - p.min(axis=0)))
        left = p[:, ax] < np.median(p[:, ax])
        if left.all() or not left.any():
            out.extend(idx.tolist())
            return
        side = np.full(n, -1)
        side[idx] = left.astype(int)
        sep = np.zeros(idx.size, dtype=bool)
        for q in np.nonzero(left)[0]:
            nb = indices[indptr[idx[q]]:indptr[idx[q] + 1]]
            sep[q] = bool(np.any(side[nb] == 0))
        split(idx[left & ~sep])
        split(idx[~left])
        out.extend(idx[sep].tolist())

    split(np.arange(n))
    order = np.asarray(out, dtype=np.int64)
    assert np.array_equal(np.sort(order), np.arange(n))
    return order


@dataclass
class Factor:
    """A0 = a M0 + c K0 = L L^T in a fill-reducing ordering (see :func:`body_solve`)."""

    a: float
    c: float
    iperm: np.ndarray
    colptr: np.ndarray
    rowidx: np.ndarray
    lval: np.ndarray
    inv_diag: np.ndarray

    @property
    def nnz(self) -> int:
        return int(self.lval.size + self.inv_diag.size)


class BodyTemplate:
    """The template disk of an assembly (every particle meshed as the same unit mesh
    scaled by its radius, nodes contiguous per particle, as :func:`~grainpress.fem.mesh.assemble_disks`
    builds them): its lumped mass per unit r^2 ``m0`` (n,), its stiffness at rest ``K0``
    (CSR, dof 2 i + k) and the radii.  Raises :class:`~grainpress.errors.ScenarioError`
    when the mesh is not of that form or the masses are not r^2 m0 (element-wise mass
    scaling, ``solver.target_dt``)."""

    def __init__(self, mesh, mass: np.ndarray, material):
        n = int(mesh.n_particles)
        P = int(mesh.points.shape[0])
        what = "solver.rayleigh_beta and solver.dt need every particle meshed from one template disk"
        if P % n or mesh.triangles.shape[0] % n:
            raise ScenarioError(f"{what} (the mesh has {P} nodes for {n} particles)")
        npn, ne = P // n, mesh.triangles.shape[0] // n
        r = np.asarray(mesh.radius, dtype=np.float64)
        c = np.asarray(mesh.center, dtype=np.float64)
        X = mesh.points.reshape(n, npn, 2)
        U = (X - c[:, None, :]) / r[:, None, None]
        tri = mesh.triangles.reshape(n, ne, 3) - (np.arange(n) * npn)[:, None, None]
        if (not np.array_equal(mesh.node_particle, np.repeat(np.arange(n), npn))
                or not np.allclose(U, U[0], rtol=0.0, atol=1e-9) or not np.all(tri == tri[0])):
            raise ScenarioError(f"{what} (particles differ in their meshes)")
        m0 = mass.reshape(n, npn) / (r * r)[:, None]
        if not np.allclose(m0, m0[0], rtol=1e-9, atol=0.0):
            raise ScenarioError(f"{what} and masses proportional to r^2: not with solver.target_dt "
                                "(element-wise mass scaling)")
        self.n_bodies, self.npn = n, npn
        self.radius = r
        self.m0 = np.ascontiguousarray(m0[0])
        Xu = np.ascontiguousarray(U[0])
        self.Xc = Xu - (self.m0[:, None] * Xu).sum(axis=0) / self.m0.sum()
        # the stiffness at rest of the unit template (instantaneous moduli, no contact)
        one = FemAssembly(assemble_disks(np.zeros((1, 2)), np.ones(1), unit_mesh=(Xu, tri[0])), material)
        st = one.initial_state()
        x = st.kinematics.x
        trial = one.evaluate(st, x, x, 0.0, np.zeros((0, 2)))
        K = one.tangent(st, x, trial, 0.0)
        K = (0.5 * (K + K.T)).tocsr()
        K.sum_duplicates()
        K.sort_indices()
        self.K0 = K
        self.boundary = np.arange(int(mesh.boundary_ptr[1] - mesh.boundary_ptr[0]))
        G = (abs(K[0::2, 0::2]) + abs(K[1::2, 1::2])).tocsr()
        nodes = nested_dissection(self.Xc, G.indptr, G.indices)
        self._ordering = np.column_stack([2 * nodes, 2 * nodes + 1]).ravel()
        self._cs = np.zeros((n, 2))
        self._ones = np.ones(n)

    # ------------------------------------------------------------------ per step
    def frames(self, x: np.ndarray) -> np.ndarray:
        """(B,2) cos, sin of every body's rotation in configuration x."""
        body_frames(x, self.Xc, self.m0, self.npn, self._cs)
        return self._cs

    def matvec(self, v: np.ndarray, cs: np.ndarray, scale: np.ndarray | None = None,
               out: np.ndarray | None = None) -> np.ndarray:
        """scale_b K_b v_b for every body (scale 1 by default)."""
        out = np.empty_like(v) if out is None else out
        K = self.K0
        body_matvec(v, cs, self._ones if scale is None else scale, K.indptr, K.indices, K.data, self.npn, out)
        return out

    def solve(self, f: Factor, rhs: np.ndarray, cs: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """A_b^-1 rhs_b = r_b^-2 R_b A0^-1 R_b^T rhs_b for every body."""
        out = np.empty_like(rhs) if out is None else out
        body_solve(rhs, cs, 1.0 / (self.radius * self.radius), f.iperm, f.colptr, f.rowidx, f.lval, f.inv_diag,
                   self.npn, out)
        return out

    # ------------------------------------------------------------------ set-up
    def factor(self, a: float, c: float) -> Factor:
        """The sparse Cholesky factor of A0 = a M0 + c K0 (unit radius)."""
        nd = 2 * self.npn
        A = (sp.diags(a * np.repeat(self.m0, 2)) + c * self.K0).tocsc()
        perm = self._ordering
        Ad = A[perm][:, perm].toarray()
        L = sl.cholesky(Ad, lower=True, check_finite=False)
        Lc = sp.csc_matrix(np.tril(L, -1))
        Lc.eliminate_zeros()
        Lc.sort_indices()
        assert Lc.shape == (nd, nd)
        iperm = np.empty_like(perm)
        iperm[perm] = np.arange(nd)
        return Factor(float(a), float(c), iperm, Lc.indptr.astype(np.int64), Lc.indices.astype(np.int64),
                      Lc.data.copy(), 1.0 / np.diag(L).copy())

    def max_omega(self, r: float, eta: float, kn: np.ndarray, kt: np.ndarray) -> float:
        """Highest circular frequency [1/s] of the template at radius r with mass
        r^2 M0 + eta K0 and the stiffness K0 plus springs on its boundary nodes (normal
        stiffness kn, tangential kt per node [N/m per m]): the stability bound of a
        step with selective mass scaling eta."""
        nd = 2 * self.npn
        K = self.K0.toarray()
        Kc = np.zeros_like(K)
        b = self.boundary
        nrm = self.Xc[b] / np.linalg.norm(self.Xc[b], axis=1)[:, None]
        tng = np.column_stack([-nrm[:, 1], nrm[:, 0]])
        for q, n in enumerate(b):
            Kc[2 * n:2 * n + 2, 2 * n:2 * n + 2] = (kn[q] * np.outer(nrm[q], nrm[q])
                                                    + kt[q] * np.outer(tng[q], tng[q]))
        M = np.diag(r * r * np.repeat(self.m0, 2)) + eta * K
        lam = sl.eigh(K + Kc, M, eigvals_only=True, subset_by_index=[nd - 1, nd - 1])[0]
        return float(np.sqrt(max(lam, 0.0)))
