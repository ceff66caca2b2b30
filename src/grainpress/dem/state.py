"""DEM state as structure-of-arrays (float64, SI) and materials.

:class:`Particles` holds one array per quantity (positions, velocities, angular
velocities, radii, masses, moments of inertia, material ids, fixed/driven flags, ids);
:class:`Material` the contact parameters of one material; :class:`MaterialTable` turns a
list of materials into the per-particle and per-pair arrays the kernels read.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import ScenarioError

FREE = 0
FIXED = 1
DRIVEN = 2

#: per-particle arrays (name -> trailing shape, dtype) permuted together on reordering
PARTICLE_FIELDS: dict[str, tuple[tuple[int, ...], type]] = {
    "position": ((3,), np.float64),
    "velocity": ((3,), np.float64),
    "angular_velocity": ((3,), np.float64),
    "radius": ((), np.float64),
    "mass": ((), np.float64),
    "inertia": ((), np.float64),
    "material": ((), np.int64),
    "flags": ((), np.int64),
    "id": ((), np.int64),
    "force": ((3,), np.float64),
    "torque": ((3,), np.float64),
    "force_ext": ((3,), np.float64),
    "torque_ext": ((3,), np.float64),
}


@dataclass
class Particles:
    """Spheres as structure of arrays.

    ``force``/``torque`` hold the contact and wall resultants of the last step (gravity
    and damping excluded); ``force_ext``/``torque_ext`` are added by extra force
    operations during a step and cleared by the integrator once used.  ``flags``: 0 free,
    1 fixed, 2 driven (moves at its own constant velocity, ignores forces).
    """

    position: np.ndarray
    velocity: np.ndarray
    angular_velocity: np.ndarray
    radius: np.ndarray
    mass: np.ndarray
    inertia: np.ndarray
    material: np.ndarray
    flags: np.ndarray
    id: np.ndarray
    force: np.ndarray
    torque: np.ndarray
    force_ext: np.ndarray
    torque_ext: np.ndarray

    @classmethod
    def create(cls, position, radius, density=None, mass=None, material=0, velocity=None, angular_velocity=None, flags=0):
        """Solid spheres: ``m = rho 4/3 pi r^3``, ``I = 2/5 m r^2``."""
        position = np.ascontiguousarray(position, dtype=np.float64).reshape(-1, 3)
        n = position.shape[0]
        radius = np.ascontiguousarray(np.broadcast_to(np.asarray(radius, float), (n,)), dtype=np.float64).copy()
        if n and (not np.all(np.isfinite(radius)) or radius.min() <= 0.0):
            raise ScenarioError("particles.radius: every radius must be finite and > 0 m")
        if mass is None:
            if density is None:
                raise ScenarioError("particles: give a density [kg/m3] or the masses [kg]")
            rho = np.broadcast_to(np.asarray(density, float), (n,))
            if n and rho.min() <= 0.0:
                raise ScenarioError("particles.density: must be > 0 kg/m3")
            mass = rho * (4.0 / 3.0) * np.pi * radius**3
        mass = np.ascontiguousarray(np.broadcast_to(np.asarray(mass, float), (n,)), dtype=np.float64).copy()
        zeros3 = np.zeros((n, 3))
        return cls(
            position=position.copy(),
            velocity=zeros3.copy() if velocity is None else np.ascontiguousarray(velocity, float).reshape(n, 3).copy(),
            angular_velocity=zeros3.copy() if angular_velocity is None else np.ascontiguousarray(angular_velocity, float).reshape(n, 3).copy(),
            radius=radius,
            mass=mass,
            inertia=0.4 * mass * radius**2,
            material=np.ascontiguousarray(np.broadcast_to(np.asarray(material, np.int64), (n,))).copy(),
            flags=np.ascontiguousarray(np.broadcast_to(np.asarray(flags, np.int64), (n,))).copy(),
            id=np.arange(n, dtype=np.int64),
            force=zeros3.copy(),
            torque=zeros3.copy(),
            force_ext=zeros3.copy(),
            torque_ext=zeros3.copy(),
        )

    @property
    def n(self) -> int:
        return self.position.shape[0]

    def permute(self, order: np.ndarray) -> None:
        """Reorder every per-particle array: new row k is old row ``order[k]``."""
        for name in PARTICLE_FIELDS:
            setattr(self, name, np.ascontiguousarray(getattr(self, name)[order]))


@dataclass
class Material:
    """Contact parameters of one material (see :mod:`grainpress.dem.laws`).

    Linear law: either ``kn``/``ks`` [N/m], the body stiffnesses combined in series
    (PFC3D), or ``young`` [Pa] and ``stiffness_ratio`` (ks/kn), giving body stiffness
    ``2 E r`` (YADE FrictMat).  Hertz-Mindlin: ``young`` and ``poisson``.
    ``friction`` is the coefficient mu (tan of the friction angle); ``beta_n``,
    ``beta_s`` the viscous damping as fractions of critical.
    """

    kn: float | None = None
    ks: float | None = None
    young: float | None = None
    stiffness_ratio: float = 0.5
    poisson: float = 0.3
    friction: float = 0.5
    beta_n: float = 0.0
    beta_s: float = 0.0

    def body_stiffness(self, radius: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Normal and shear stiffness of a body of this material for the linear law."""
        if self.kn is not None:
            ks = self.ks if self.ks is not None else self.stiffness_ratio * self.kn
            return np.full(radius.shape, float(self.kn)), np.full(radius.shape, float(ks))
        if self.young is None:
            raise ScenarioError("material: give kn (and ks) [N/m] or young [Pa] (with stiffness_ratio)")
        kn = 2.0 * self.young * radius
        return kn, self.stiffness_ratio * kn


@dataclass
class MaterialTable:
    """Per-pair tables of a list of materials: friction (min), damping (mean), E*, G*."""

    materials: list[Material] = field(default_factory=list)

    def tables(self):
        nm = len(self.materials)
        mu = np.empty((nm, nm))
        bn = np.empty((nm, nm))
        bs = np.empty((nm, nm))
        es = np.zeros((nm, nm))
        gs = np.zeros((nm, nm))
        for i, a in enumerate(self.materials):
            for j, b in enumerate(self.materials):
                mu[i, j] = min(a.friction, b.friction)
                bn[i, j] = 0.5 * (a.beta_n + b.beta_n)
                bs[i, j] = 0.5 * (a.beta_s + b.beta_s)
                if a.young is not None and b.young is not None:
                    es[i, j] = 1.0 / ((1 - a.poisson**2) / a.young + (1 - b.poisson**2) / b.young)
                    gs[i, j] = 1.0 / (2 * (2 - a.poisson) * (1 + a.poisson) / a.young + 2 * (2 - b.poisson) * (1 + b.poisson) / b.young)
        return mu, bn, bs, es, gs
