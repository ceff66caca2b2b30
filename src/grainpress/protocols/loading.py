"""Boundary control of a lab specimen: one mode per axis (x, y lateral; z axial).

Modes: ``FIXED`` (walls at rest), ``STRESS`` (servo to a target normal stress [Pa]),
``RATE`` (prescribed engineering strain rate [1/s], compression positive, relative to the
reference lengths ``L_ref`` of the test), ``PLATEN`` (oedometer: the upper wall alone
moves at the rate, the lower one is fixed).

Servo law (YADE's TriaxialStressController idea, written as a strain rate): each wall
``w`` of axis ``k`` measures its own stress ``sigma_w = -F_w . n_w / A_k`` (force of the
particles on the wall, inward normal, area of the current cross-section) and moves
inwards at half the axis strain rate

    eps_dot_w = clip((sigma_t - sigma_w) / (K_est * tau), -rate_max, rate_max),
    v_w = 0.5 eps_dot_w L_k,

where ``K_est = Z phi k_n / (12 pi R)`` is the bulk modulus of an isotropic packing of
linear springs (Z coordination, phi solid fraction, k_n = E R the contact stiffness, R the
mean radius; e.g. Agnolin & Roux 2007 at zero tangential stiffness), floored at 1% of
``E``, and ``tau = servo_periods * L_k / sqrt(K_est / rho_bulk)`` a number of wave transit
times: the loop relaxes the stress error exponentially with time constant ``tau``, slow
enough for the stress to be felt across the specimen (stable) and independent of the
stiffness, pressure and density scaling.  The periodic cell follows the same law with
the Love-Weber stress ``sigma_kk`` and velocity gradient ``L_k = -eps_dot_k``.  The
lateral cylinder of a cylindrical specimen follows the lateral axes' mode (x and y are
always given the same one): its radial stress ``sigma_r = N / (2 pi R H)`` (``N`` the sum
of the particles' normal forces on it, ``H`` the platen distance) is servoed the same way,
the radius moving at ``dR/dt = -eps_dot R``.

Every quantity is recomputed each step from the simulation (walls, forces, coordination),
so the controllers hold no state of their own: a checkpoint of the simulation and of the
loading (modes, values, reference lengths) continues exactly.
"""

from __future__ import annotations

import math

import numpy as np

FIXED, STRESS, RATE, PLATEN = 0, 1, 2, 3


class Loading:
    """Per-axis modes and values of the current stage, plus the servo settings, and the
    geometry bookkeeping shared by the wall controllers."""

    def __init__(self, container_kind: str, young: float, mean_radius: float, solid_volume: float, mass: float):
        self.kind = container_kind
        self.modes = np.zeros(3, dtype=np.int64)
        self.values = np.zeros(3)
        self.ref_lengths = np.ones(3)
        self.rate_max = 0.5
        self.servo_periods = 1.0
        self.young = float(young)
        self.radius = float(mean_radius)
        self.solid_volume = float(solid_volume)
        self.mass = float(mass)
        self.last_rate = np.zeros(3)
        self._cache_step = -1
        self._lengths = np.ones(3)
        self._areas = np.ones(3)

    # ---------------------------------------------------------------- geometry
    def geometry(self, sim) -> tuple[np.ndarray, np.ndarray]:
        """Current edge lengths (3,) and cross-section areas (3,) [m, m2]."""
        if self._cache_step == sim.step:
            return self._lengths, self._areas
        if sim.cell is not None:
            L = sim.cell.size.copy()
        else:
            lo = np.zeros(3)
            hi = np.zeros(3)
            rad = None
            for w in sim.walls:
                if w.kind == "plane":
                    k = int(np.argmax(np.abs(w.normal)))
                    if w.normal[k] > 0:
                        lo[k] = w.point[k]
                    else:
                        hi[k] = w.point[k]
                else:
                    rad = float(w.radius)
            L = hi - lo
            if rad is not None:
                L[0] = L[1] = 2.0 * rad
        if self.kind == "cylinder":
            A = np.array([L[1] * L[2], L[0] * L[2], math.pi * 0.25 * L[0] * L[1]])
        else:
            A = np.array([L[1] * L[2], L[0] * L[2], L[0] * L[1]])
        self._lengths, self._areas, self._cache_step = L, A, sim.step
        return L, A

    def volume(self, sim) -> float:
        L, A = self.geometry(sim)
        return float(A[2] * L[2])

    def servo_rate(self, sim, k: int, sigma: float) -> float:
        """Strain rate [1/s] (compression positive) that drives ``sigma`` to the target."""
        L, _ = self.geometry(sim)
        vol = self.volume(sim)
        phi = min(self.solid_volume / vol, 0.74)
        z = sim.coordination()
        kn = self.young * self.radius
        k_est = max(z * phi * kn / (12.0 * math.pi * self.radius), 0.01 * self.young)
        rho_bulk = self.mass / vol
        tau = self.servo_periods * L[k] / math.sqrt(k_est / rho_bulk)
        rate = (self.values[k] - sigma) / (k_est * tau)
        return float(min(max(rate, -self.rate_max), self.rate_max))

    def wall_stress(self, sim, wall, k: int, force=None) -> float:
        _, A = self.geometry(sim)
        f = wall.force if force is None else force
        return -float(f @ wall.normal) / A[k]

    def cylinder_stress(self, sim, wall, normal_force=None) -> float:
        """Radial stress on the lateral cylinder [Pa]: the sum of the normal forces over
        its wetted area ``2 pi R H``."""
        L, _ = self.geometry(sim)
        n = wall.normal_force if normal_force is None else normal_force
        return float(n) / (2.0 * math.pi * float(wall.radius) * L[2])


class WallServo:
    """Controller of one plane wall of axis ``axis`` (``upper``: the wall with normal
    ``-e_axis``); returns its velocity along its inward normal [m/s]."""

    def __init__(self, loading: Loading, axis: int, upper: bool):
        self.loading, self.axis, self.upper = loading, int(axis), bool(upper)

    def __call__(self, sim, wall):
        ld = self.loading
        k = self.axis
        mode = ld.modes[k]
        L, _ = ld.geometry(sim)
        if mode == FIXED:
            rate = 0.0
            v = 0.0
        elif mode == STRESS:
            rate = ld.servo_rate(sim, k, ld.wall_stress(sim, wall, k))
            v = 0.5 * rate * L[k]
        elif mode == RATE:
            rate = ld.values[k]
            v = 0.5 * rate * ld.ref_lengths[k]
        else:  # PLATEN: the upper wall carries the whole rate
            rate = ld.values[k]
            v = rate * ld.ref_lengths[k] if self.upper else 0.0
        if self.upper or mode != PLATEN:
            ld.last_rate[k] = rate
        return v


class CylinderServo:
    """Controller of the lateral cylinder (the mode of the x axis, which y shares):
    ``FIXED`` (oedometric), ``STRESS`` (servo on the radial stress) or ``RATE``; returns
    the rate of change of the radius [m/s]."""

    def __init__(self, loading: Loading):
        self.loading = loading

    def __call__(self, sim, wall):
        ld = self.loading
        mode = ld.modes[0]
        L, _ = ld.geometry(sim)
        if mode == STRESS:
            rate = ld.servo_rate(sim, 0, ld.cylinder_stress(sim, wall))
            v = -0.5 * rate * L[0]
        elif mode in (RATE, PLATEN):
            rate = ld.values[0]
            v = -0.5 * rate * ld.ref_lengths[0]
        else:
            rate = 0.0
            v = 0.0
        ld.last_rate[0] = ld.last_rate[1] = rate
        return v


class CellServo:
    """Velocity gradient of the periodic cell: ``L_k = -eps_dot_k`` per axis mode."""

    def __init__(self, loading: Loading):
        self.loading = loading

    def __call__(self, sim):
        ld = self.loading
        L, _ = ld.geometry(sim)
        s = sim.stress() if sim.n_contacts else np.zeros((3, 3))
        g = np.zeros(3)
        for k in range(3):  # three axes
            m = ld.modes[k]
            if m == STRESS:
                r = ld.servo_rate(sim, k, float(s[k, k]))
            elif m in (RATE, PLATEN):
                r = ld.values[k] * ld.ref_lengths[k] / L[k]
            else:
                r = 0.0
            ld.last_rate[k] = r if m != RATE else ld.values[k]
            g[k] = -r
        return g


def attach(sim, loading: Loading) -> None:
    """Give every wall (or the cell) its controller."""
    for w in sim.walls:
        if w.kind == "plane":
            k = int(np.argmax(np.abs(w.normal)))
            w.controller = WallServo(loading, k, upper=bool(w.normal[k] < 0))
        else:
            w.controller = CylinderServo(loading)
    if sim.cell is not None:
        sim.cell.velocity_gradient = CellServo(loading)


def axis_stresses(sim, loading: Loading) -> np.ndarray:
    """Principal stresses (3,) [Pa], compression positive: the mean of the two walls of
    each axis (box; x and y of a cylinder: its radial stress), or the Love-Weber stress of
    the cell."""
    if sim.cell is not None:
        return np.diag(sim.stress()).copy() if sim.n_contacts else np.zeros(3)
    out = np.zeros(3)
    cnt = np.zeros(3)
    for i, w in enumerate(sim.walls):
        if w.kind == "plane":
            k = int(np.argmax(np.abs(w.normal)))
            out[k] += loading.wall_stress(sim, w, k, sim.wall_force[i])
            cnt[k] += 1
        else:
            sr = loading.cylinder_stress(sim, w, sim.wall_normal_force[i])
            out[:2] += sr
            cnt[:2] += 1
    return np.where(cnt > 0, out / np.maximum(cnt, 1), np.nan)


def wall_stress_list(sim, loading: Loading) -> list[tuple[int, float]]:
    """(axis, stress) of every plane wall, the lateral cylinder (as x and y) or each cell
    axis."""
    if sim.cell is not None:
        s = axis_stresses(sim, loading)
        return [(k, float(s[k])) for k in range(3)]
    out = []
    for i, w in enumerate(sim.walls):
        if w.kind == "plane":
            k = int(np.argmax(np.abs(w.normal)))
            out.append((k, loading.wall_stress(sim, w, k, sim.wall_force[i])))
        else:
            sr = loading.cylinder_stress(sim, w, sim.wall_normal_force[i])
            out += [(0, sr), (1, sr)]
    return out
