"""Contact-network statistics: coordination numbers, contact-force statistics, fabric.

Used for the coke study's Table 2 (mean and standard deviation of inter-particle forces)
and the bonded study's Table II (standard and mechanical coordination numbers).
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np
from numba import njit

from grainpress.analysis._checks import AnalysisError, array, field, integer, section


def _pairs(pairs, n_particles):
    p = array("pairs", pairs, (None, 2), dtype=np.int64)
    n = integer("n_particles", n_particles, 1)
    if p.size and (p.min() < 0 or p.max() >= n):
        raise AnalysisError(f"pairs: particle indices must lie in [0, {n - 1}] (n_particles = {n})")
    if p.size and np.any(p[:, 0] == p[:, 1]):
        raise AnalysisError("pairs: a contact joins a particle to itself")
    return p, n


def contacts_per_particle(pairs: np.ndarray, n_particles: int) -> np.ndarray:
    """Number of contacts of every particle, shape (N,) int64."""
    p, n = _pairs(pairs, n_particles)
    return np.bincount(p.ravel(), minlength=n).astype(np.int64)


def coordination_number(pairs: np.ndarray, n_particles: int) -> float:
    """Standard coordination number ``Z = 2 M / N`` (M contacts, N particles).

    Any pair list works: ``contacts['pairs']`` for contacts, ``bonds['pairs']`` (intact
    ones) for the bond coordination number of the bonded study's Table II."""
    p, n = _pairs(pairs, n_particles)
    return 2.0 * p.shape[0] / n


@njit(cache=True)
def _peel(pairs, n, min_contacts):
    """k-core peeling: repeatedly drop particles with fewer than ``min_contacts``
    contacts among the retained ones; returns the retained mask."""
    m = pairs.shape[0]
    deg = np.zeros(n, np.int64)
    for c in range(m):
        deg[pairs[c, 0]] += 1
        deg[pairs[c, 1]] += 1
    start = np.zeros(n + 1, np.int64)
    for i in range(n):
        start[i + 1] = start[i] + deg[i]
    fill = start[:-1].copy()
    nbr = np.empty(2 * m, np.int64)
    for c in range(m):
        a = pairs[c, 0]
        b = pairs[c, 1]
        nbr[fill[a]] = b
        fill[a] += 1
        nbr[fill[b]] = a
        fill[b] += 1
    keep = np.ones(n, np.bool_)
    queue = np.empty(n, np.int64)
    head = 0
    tail = 0
    for i in range(n):
        if deg[i] < min_contacts:
            keep[i] = False
            queue[tail] = i
            tail += 1
    while head < tail:
        i = queue[head]
        head += 1
        for k in range(start[i], start[i + 1]):
            j = nbr[k]
            if keep[j]:
                deg[j] -= 1
                if deg[j] < min_contacts:
                    keep[j] = False
                    queue[tail] = j
                    tail += 1
    return keep


def non_rattlers(pairs: np.ndarray, n_particles: int, min_contacts: int = 2) -> np.ndarray:
    """Mask (N,) bool of the particles that belong to the load-bearing network.

    Definition used here (iterative removal): a particle with fewer than ``min_contacts``
    contacts is a rattler (0 contacts: floating; 1 contact: cannot be in equilibrium
    under a non-zero force); it is removed with its contacts, which may turn neighbours
    into rattlers, and this is repeated until no particle has fewer than ``min_contacts``
    contacts with the retained ones (the k-core of the contact graph with k =
    ``min_contacts``).  Thornton (2000) removes the particles with 0 or 1 contacts in a
    single pass; see :func:`mechanical_coordination_number` (``method="thornton"``).
    """
    p, n = _pairs(pairs, n_particles)
    k = integer("min_contacts", min_contacts, 1)
    return _peel(p, n, k)


def mechanical_coordination_number(pairs: np.ndarray, n_particles: int, min_contacts: int = 2,
                                   method: str = "iterative") -> float:
    """Mechanical coordination number (without rattlers and floating particles).

    ``method="iterative"``: ``Z_m = 2 M_r / N_r`` over the network left by
    :func:`non_rattlers` (``M_r`` contacts between retained particles, ``N_r`` retained
    particles).  ``method="thornton"``: Thornton's (2000) single-pass formula
    ``Z_m = (2 M - N_1) / (N - N_0 - N_1)`` with ``N_0``, ``N_1`` the numbers of particles
    with zero and one contact (``min_contacts`` is then ignored).  Returns 0 when no
    particle is retained.
    """
    p, n = _pairs(pairs, n_particles)
    if method == "thornton":
        deg = np.bincount(p.ravel(), minlength=n)
        n0 = int(np.sum(deg == 0))
        n1 = int(np.sum(deg == 1))
        denom = n - n0 - n1
        return 0.0 if denom == 0 else (2.0 * p.shape[0] - n1) / denom
    if method != "iterative":
        raise AnalysisError(f"method: must be 'iterative' or 'thornton', got {method!r}")
    keep = non_rattlers(p, n, min_contacts)
    nr = int(keep.sum())
    if nr == 0:
        return 0.0
    mr = int(np.sum(keep[p[:, 0]] & keep[p[:, 1]]))
    return 2.0 * mr / nr


def force_bearing(snapshot: Mapping[str, Any], min_normal_force: float = 0.0) -> np.ndarray:
    """Mask (M,) of the snapshot's contacts whose normal force exceeds ``min_normal_force``."""
    c = section(snapshot, "contacts")
    fn = array("contacts['normal_force']", field(c, "contacts", "normal_force"), (None,))
    return fn > float(min_normal_force)


def snapshot_coordination(snapshot: Mapping[str, Any], mechanical: bool = False,
                          min_normal_force: float | None = None) -> float:
    """Standard (or, with ``mechanical=True``, iterative mechanical) coordination number of
    a snapshot; with ``min_normal_force`` only contacts carrying more than it count."""
    c = section(snapshot, "contacts")
    pairs = array("contacts['pairs']", field(c, "contacts", "pairs"), (None, 2), dtype=np.int64)
    if min_normal_force is not None:
        pairs = pairs[force_bearing(snapshot, min_normal_force)]
    n = array("particles['radius']", field(section(snapshot, "particles"), "particles", "radius"),
              (None,)).shape[0]
    if mechanical:
        return mechanical_coordination_number(pairs, n)
    return coordination_number(pairs, n)


def contact_force_statistics(force: np.ndarray) -> dict[str, float]:
    """Number, mean and (population) standard deviation of contact-force magnitudes
    ``|f^c|`` [N] (coke study, Table 2).  Pass the normal forces (M,) or the force vectors
    (M, 3).  An empty contact set gives count 0 and NaN statistics."""
    f = np.asarray(force, dtype=np.float64)
    if f.ndim == 2:
        f = np.linalg.norm(array("force", f, (None, 3)), axis=1)
    else:
        f = np.abs(array("force", f, (None,)))
    if f.size == 0:
        return {"count": 0, "mean": float("nan"), "std": float("nan")}
    return {"count": int(f.size), "mean": float(f.mean()), "std": float(f.std())}


def fabric_tensor(branch: np.ndarray, n_particles: int | None = None) -> np.ndarray:
    """Contact fabric tensor (Satake 1982; Oda 1982), shape (3, 3).

    With ``n_particles`` N: ``F_ij = (2 / N) sum_c n_i n_j`` with ``n = l / |l|``, so that
    ``tr F = 2 M / N = Z`` (the coordination number).  Without it: the normalised
    ``phi_ij = (1 / M) sum_c n_i n_j`` with ``tr phi = 1``.
    """
    l = array("branch", branch, (None, 3))
    norm = np.linalg.norm(l, axis=1)
    if np.any(norm == 0):
        raise AnalysisError("branch: zero-length branch vector (coincident centres)")
    nn = l / norm[:, None]
    s = np.einsum("ci,cj->ij", nn, nn)
    if n_particles is None:
        if l.shape[0] == 0:
            raise AnalysisError("branch: no contacts, the normalised fabric is undefined")
        return s / l.shape[0]
    return 2.0 * s / integer("n_particles", n_particles, 1)
