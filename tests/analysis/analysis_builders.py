"""Hand-built DEM snapshots for the analysis tests (no engine involved)."""

from __future__ import annotations

import numpy as np


def cubic_lattice(n: int, spacing: float):
    """Simple cubic lattice of n^3 centres in a periodic cell of edge n*spacing.

    Returns positions (N,3) and the contact pairs (3N, 2) with their branch vectors
    (each particle touches its +x, +y and +z neighbour; periodic images corrected).
    """
    idx = np.arange(n)
    i, j, k = np.meshgrid(idx, idx, idx, indexing="ij")
    ijk = np.column_stack([i.ravel(), j.ravel(), k.ravel()])
    pos = (ijk + 0.5) * spacing

    def flat(a):
        return (a[:, 0] * n + a[:, 1]) * n + a[:, 2]

    pairs, branch = [], []
    for ax in range(3):
        nb = ijk.copy()
        nb[:, ax] = (nb[:, ax] + 1) % n
        pairs.append(np.column_stack([flat(ijk), flat(nb)]))
        b = np.zeros((ijk.shape[0], 3))
        b[:, ax] = spacing
        branch.append(b)
    return pos, np.vstack(pairs).astype(np.int64), np.vstack(branch)


def lattice_snapshot(n=4, spacing=2e-3, normal_forces=(3.0, 5.0, 7.0)):
    """Periodic simple cubic snapshot; x-, y-, z-contacts carry the given normal forces."""
    pos, pairs, branch = cubic_lattice(n, spacing)
    nn = pos.shape[0]
    fn = np.repeat(np.asarray(normal_forces, float), nn)
    force = -branch / spacing * fn[:, None]       # on pairs[:,0] from pairs[:,1]: repulsive
    r = np.full(nn, 0.5 * spacing)
    return {
        "kind": "dem", "time": 0.0, "step": 0,
        "particles": {"position": pos, "radius": r, "velocity": np.zeros((nn, 3)),
                      "angular_velocity": np.zeros((nn, 3)), "force": np.zeros((nn, 3)),
                      "torque": np.zeros((nn, 3)), "mass": np.full(nn, 1e-5),
                      "material": np.zeros(nn, np.int64), "id": np.arange(nn, dtype=np.int64)},
        "contacts": {"pairs": pairs, "branch": branch, "force": force, "normal_force": fn,
                     "overlap": np.full(pairs.shape[0], 1e-6), "sliding": np.zeros(pairs.shape[0], bool)},
        "cell": {"size": np.full(3, n * spacing), "origin": np.zeros(3)},
    }


def box_walls(lower, upper, forces=None):
    """Six axis-aligned plane walls of the box [lower, upper] (order -x,+x,-y,+y,-z,+z
    faces: inward normals +x,-x,+y,-y,+z,-z)."""
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    point, normal = [], []
    for ax in range(3):
        e = np.eye(3)[ax]
        point += [lower.copy(), upper.copy()]
        normal += [e, -e]
    w = {"kind": np.array(["plane"] * 6), "point": np.array(point), "normal": np.array(normal),
         "radius": np.zeros(6), "force": np.zeros((6, 3)) if forces is None else np.asarray(forces, float)}
    return w


def cylinder_walls(radius, bottom, top):
    return {"kind": np.array(["cylinder", "plane", "plane"]),
            "point": np.array([[0.0, 0.0, bottom], [0.0, 0.0, bottom], [0.0, 0.0, top]]),
            "normal": np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]),
            "radius": np.array([radius, 0.0, 0.0]), "force": np.zeros((3, 3))}


def freeze(obj):
    """Make every array of a (nested) snapshot read-only, so that a write raises."""
    if isinstance(obj, dict):
        for v in obj.values():
            freeze(v)
    elif isinstance(obj, np.ndarray):
        obj.setflags(write=False)
    return obj
