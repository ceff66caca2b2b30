"""Rigid boundaries: planes, an inner cylinder, and the periodic cell.

A wall's motion over a step is set by, in order of precedence: a ``controller`` (a
callable ``controller(sim, wall) -> velocity`` or an object with ``update(sim, wall) ->
velocity``; it may read ``wall.force``, the resultant force the particles exerted on the
wall in the previous step, and ``wall.normal_force``, the sum of their normal forces), a prescribed ``velocity`` (constant, or a callable of the
time), or nothing (fixed).  For a plane the velocity is a 3-vector (a scalar means along
the normal); for a cylinder it is the rate of change of the radius [m/s].
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from ..errors import ScenarioError


def _unit(v, what):
    v = np.asarray(v, dtype=float).reshape(3)
    norm = float(np.linalg.norm(v))
    if not np.isfinite(norm) or norm == 0.0:
        raise ScenarioError(f"{what}: must be a non-zero finite 3-vector (got {v.tolist()})")
    return v / norm


@dataclass
class _WallBase:
    #: body normal/shear stiffness [N/m] (or Young's modulus [Pa] if ``young`` is set)
    kn: float = np.inf
    ks: float = np.inf
    young: float | None = None
    stiffness_ratio: float = 0.5
    poisson: float = 0.3
    friction: float = 0.0
    beta_n: float = 0.0
    beta_s: float = 0.0
    controller: Any = None
    name: str = ""
    force: np.ndarray = field(default_factory=lambda: np.zeros(3))
    #: sum of the particles' normal contact forces on the wall in the previous step [N]
    #: (for a cylinder, whose resultant ``force`` is about zero, the radial load)
    normal_force: float = 0.0

    def _stiffness(self):
        if self.young is not None:
            return float(self.young), float(self.young * self.stiffness_ratio), 1
        return float(self.kn), float(self.ks), 0


@dataclass
class PlaneWall(_WallBase):
    """Rigid plane through ``point`` with unit ``normal`` pointing into the domain."""

    point: Any = (0.0, 0.0, 0.0)
    normal: Any = (0.0, 0.0, 1.0)
    velocity: Any = (0.0, 0.0, 0.0)
    kind: str = "plane"

    def __post_init__(self):
        self.point = np.asarray(self.point, dtype=float).reshape(3).copy()
        self.normal = _unit(self.normal, f"wall {self.name or ''} normal")
        self._vel = np.zeros(3)

    def current_velocity(self, sim) -> np.ndarray:
        if self.controller is not None:
            fn = getattr(self.controller, "update", self.controller)
            v = fn(sim, self)
        elif callable(self.velocity):
            v = self.velocity(sim.time)
        else:
            v = self.velocity
        v = np.asarray(v, dtype=float)
        return v * self.normal if v.ndim == 0 else v.reshape(3)


@dataclass
class CylinderWall(_WallBase):
    """Inner surface of a rigid cylinder (axis through ``point`` along ``axis``)."""

    point: Any = (0.0, 0.0, 0.0)
    axis: Any = (0.0, 0.0, 1.0)
    radius: float = 1.0
    radial_velocity: Any = 0.0
    kind: str = "cylinder"

    def __post_init__(self):
        self.point = np.asarray(self.point, dtype=float).reshape(3).copy()
        self.axis = _unit(self.axis, f"cylinder {self.name or ''} axis")
        if not self.radius > 0:
            raise ScenarioError(f"cylinder radius: must be > 0 m (got {self.radius})")
        self.radius = float(self.radius)

    @property
    def normal(self):
        return self.axis

    def current_velocity(self, sim) -> float:
        if self.controller is not None:
            fn = getattr(self.controller, "update", self.controller)
            return float(fn(sim, self))
        if callable(self.radial_velocity):
            return float(self.radial_velocity(sim.time))
        return float(self.radial_velocity)


@dataclass
class PeriodicCell:
    """An axis-aligned periodic cell ``[origin, origin + size)`` (periodic in the
    directions flagged) whose size changes with the diagonal velocity gradient
    ``L = velocity_gradient`` [1/s]: ``size_k(t + dt) = size_k(t) (1 + L_k dt)``, particles
    follow the affine field ``L (x - origin)`` plus their own (fluctuation) velocity, so
    the strain after a constant rate is ``prod (1 + L dt)`` per step.
    ``velocity_gradient`` may be a 3-vector or a callable ``f(sim) -> 3-vector``."""

    size: Any
    origin: Any = (0.0, 0.0, 0.0)
    periodic: Any = (True, True, True)
    velocity_gradient: Any = (0.0, 0.0, 0.0)

    def __post_init__(self):
        self.size = np.asarray(self.size, dtype=float).reshape(3).copy()
        self.origin = np.asarray(self.origin, dtype=float).reshape(3).copy()
        self.periodic = np.asarray(self.periodic, dtype=np.bool_).reshape(3).copy()
        if np.any(self.size[self.periodic] <= 0):
            raise ScenarioError(f"cell.size: periodic lengths must be > 0 m (got {self.size.tolist()})")

    def current_gradient(self, sim) -> np.ndarray:
        g = self.velocity_gradient(sim) if callable(self.velocity_gradient) else self.velocity_gradient
        g = np.asarray(g, dtype=float).reshape(3).copy()
        g[~self.periodic] = 0.0
        return g

    @property
    def volume(self) -> float:
        return float(np.prod(self.size))


def open_box(lo, hi, **kw) -> list[PlaneWall]:
    """Six planes bounding the box ``[lo, hi]`` (normals inwards); ``kw`` go to each."""
    lo = np.asarray(lo, float)
    hi = np.asarray(hi, float)
    names = ["x-", "x+", "y-", "y+", "z-", "z+"]
    walls = []
    for k in range(3):
        e = np.zeros(3)
        e[k] = 1.0
        walls.append(PlaneWall(point=lo.copy(), normal=e, name=names[2 * k], **kw))
        walls.append(PlaneWall(point=hi.copy(), normal=-e, name=names[2 * k + 1], **kw))
    return walls


WallController = Callable[[Any, Any], Any]
