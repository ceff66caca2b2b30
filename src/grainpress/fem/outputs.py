"""Measurements of an FEM assembly in a state: particle geometry, stresses, contacts,
container area and packing fraction.  Read only: nothing here changes the state."""

from __future__ import annotations

import numpy as np

from . import contact as C
from .elements import particle_areas, particle_geometry
from .state import FemState
from .system import FemAssembly


def particle_table(asm: FemAssembly, state: FemState) -> np.ndarray:
    """(Np,5): area, centroid x, y, x- and y-projection lengths."""
    out = np.zeros((asm.mesh.n_particles, 5))
    particle_geometry(state.kinematics.x, asm.mesh.boundary_nodes, asm.mesh.boundary_ptr, out)
    return out


def element_stress(asm: FemAssembly) -> np.ndarray:
    """(E,4) Cauchy stress sigma_xx, sigma_yy, sigma_xy, sigma_zz of the last evaluation."""
    return asm.work["stress"].copy()


def element_J(asm: FemAssembly) -> np.ndarray:
    """(E,) element volume ratios J of the last evaluation."""
    return asm.work["Je"].copy()


def nodal_J(asm: FemAssembly) -> np.ndarray:
    """(P,) nodal volume ratios (average nodal pressure) of the last evaluation."""
    return asm.work["Jn"].copy()


def contacts(asm: FemAssembly, state: FemState):
    """Particle-particle contacts: (pairs (M,2), length (M,), contacts per particle (Np,)).

    A pair is in contact when a boundary node of either touches the other (in a
    periodic cell, each image is a distinct neighbour: the pair key holds the image
    shift, mirrored when the roles swap); its length is the mean over the two passes
    of the tributary lengths of the touching nodes.  A particle touching its own
    image counts that contact at both ends (a square-lattice disk has 4)."""
    code = state.contact.slot_code
    used = (code != C.EMPTY) & (code >= 0)
    slave = np.broadcast_to(asm.bnd_particle[:, None], code.shape)[used]
    mast = code[used] // 9
    sh = code[used] % 9
    l = np.broadcast_to(asm.l0[:, None], code.shape)[used]
    swap = (slave > mast) | ((slave == mast) & (sh > 8 - sh))
    lo, hi = np.where(swap, mast, slave), np.where(swap, slave, mast)
    sh = np.where(swap, 8 - sh, sh)
    npart = asm.mesh.n_particles
    key = (lo * npart + hi) * 9 + sh
    uk, inv = np.unique(key, return_inverse=True)
    length = np.bincount(inv, weights=l) * 0.5
    pairs = np.column_stack([(uk // 9) // npart, (uk // 9) % npart])
    per = np.bincount(pairs.ravel(), minlength=npart)
    return pairs, length, per


def wall_contacts(asm: FemAssembly, state: FemState) -> np.ndarray:
    """Wall contacts per particle (nodes of particle p touching wall w count once)."""
    code = state.contact.slot_code
    used = (code != C.EMPTY) & (code < 0)
    slave = np.broadcast_to(asm.bnd_particle[:, None], code.shape)[used]
    k = np.unique(np.column_stack([slave, -code[used] - 1]), axis=0)
    return np.bincount(k[:, 0], minlength=asm.mesh.n_particles) if k.size else np.zeros(asm.mesh.n_particles, int)


def container_area(asm: FemAssembly, state: FemState) -> float:
    """Area of the periodic cell, or of the box between its walls (NaN without four)."""
    bd = state.boundary
    if asm.periodic:
        return float(bd.cell[0] * bd.cell[1])
    wp = bd.wall_point
    n = asm.walls.normal
    ys = wp[np.abs(n[:, 1]) > 0.5, 1]
    xs = wp[np.abs(n[:, 0]) > 0.5, 0]
    if ys.size < 2 or xs.size < 2:
        return float("nan")
    return float((ys.max() - ys.min()) * (xs.max() - xs.min()))


def packing_fraction(asm: FemAssembly, state: FemState) -> float:
    area = np.empty(asm.mesh.n_particles)
    particle_areas(state.kinematics.x, asm.mesh.boundary_nodes, asm.mesh.boundary_ptr, area)
    return float(area.sum() / container_area(asm, state))
