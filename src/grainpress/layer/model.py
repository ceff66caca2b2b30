"""Lumped dynamic model of a loose granular layer after a sudden stop (reversed impact).

Source: "Influence of porosity on the dynamic properties of a loose granular layer"
(``papers/loose-layer-impact-porosity.txt``).  A vessel holding a loose fill of height
H0 and initial porosity eps0 (bulk density tau0 = 1 - eps0) is dropped from height h and
stops on a rigid slab at V0 = sqrt(2 g h); the fill goes on moving and is compressed.
X is the compression of the layer (X > 0: shorter than H0), X' = dX/dt.

Equation of motion (7)::

    X'' + omega0^2 tau_v X' + omega0^2 X = -alpha g sign(X'),   X(0) = 0, X'(0) = V0  (8)

with the gas-spring frequency of the layer fixed at the bottom and free at the top
(quarter wave, eq. 11)::

    omega0 = (pi / 2) a / H0,   a = sqrt(P_a / (eps0 rho_l)),   rho_l = rho_p tau0,

and the skeleton resistance alpha of eqs. (1)-(3), (9), (10)::

    impact phase (X > 0, X' > 0):  alpha1            for X < B      (unstable structure)
                                   alpha12(tau(X))    for B <= X < B_cr (intermediate)
                                   alpha2            for X >= B_cr   (stable structure)
    post-impact phase (X' < 0, or X < 0 with X' > 0): alpha1

    B = H0 (1 - tau0/tau_b) (4),  B_cr = H0 (1 - tau0/tau_cr),  tau(X) = tau0 H0 / (H0 - X)
    alpha12(tau) = alpha1 + (alpha2 - alpha1) (tau - tau_b) / (tau_cr - tau_b)   (3)

Pressures on the bottom (additivity rule P = P_g + P_p, Fig. 1b), with M = rho_l H0::

    P_g = M omega0^2 (X + tau_v X')        gas: compression and filtration drag
    P_p = M alpha g sign(X')               skeleton (dry friction, eqs. 1-3)
    P   = P_g + P_p = -M X''

so that P_g at the first maximum equals P_l = (pi/2) P_pl = (pi/2)^2 P_a Delta_l /
(eps0 H0) of eq. (11).

Interpretations of garbled or ambiguous formulas (each one is tested; see
``validation/loose_layer.md``):

1. ``a = sqrt(P_a/(eps_l eps_l))`` is read as a = sqrt(P_a / (eps0 rho_l)): the only
   dimensionally consistent reading; it is the isothermal sound speed of a gas-filled
   fill (gas compressibility eps0/P_a, mixture inertia rho_l), and it makes
   M omega0^2 Delta_l equal to the P_l of eq. (11) identically.
2. Eq. (10) prints alpha = -alpha1 for both post-impact sub-phases; a force +alpha1 g
   while X < 0 and X' > 0 would push the layer along its motion and feed energy in.  The
   friction is read as opposing the motion, -alpha1 g sign(X'), as eq. (1) writes it with
   sign(X') and as the +-Delta_T centre lines of eq. (11) require.
3. Eq. (3) prints alpha12 = alpha1 + alpha2 (tau - tau_b)/(tau_cr - tau_b); with tau the
   current bulk density tau(X) of the compressed layer it is a straight line "from P' to
   P''" only if the slope is (alpha2 - alpha1); we use that (continuous at B and B_cr; the
   difference is alpha1/alpha2 ~ 0.1 %).  Fig. 2 quotes one alpha12 per run (5.5, 25):
   a constant ``alpha12`` may be given instead of the ramp, as the caption does; the
   scenario option ``alpha12 = "initial"`` takes eq. (3) at the initial density tau0
   (one constant per run, "depending on the initial conditions (tau0, V0)").
4. Eq. (12) prints Delta X_pl = X_b^2/(2 alpha g): X_b is read as the velocity X'(t_b)
   at the entry into the plastic zone (the stopping distance under deceleration
   alpha g; "kinetic energy of the fill ~ X_b^2").
5. Eq. (15) is read with the plateau 4/3 (not the "(3/4) omega_l" of the text): the
   structural period T_c = dt_pl + (3/4) T_l gives omega_c -> (4/3) omega_l.
6. Gravity does not appear in eq. (7) (the fill falls freely with the vessel before the
   stop); it is left out as in the paper.
7. Below the sticking limit |omega0^2 X| <= alpha1 g at a turning point (X' = 0) the dry
   friction holds the layer and the motion ends (Coulomb sticking; the paper's damped
   solution (11) is silent on the end of motion).

The ODE is solved piecewise with :func:`scipy.integrate.solve_ivp` (DOP853): every phase
or zone switch (X = 0 upwards, X = B, X = B_cr, X' = 0) is a terminal event, so no switch
is skipped and each segment has a smooth right-hand side.  A boundary that X passes and
falls back below within one solver step (apex just above B) is invisible to the sign test
at step ends; it is caught at the apex (X' = 0 above the boundary) and located on the
dense output.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from ..errors import ScenarioError, SimulationError

#: phase codes of a segment / sample
REST = 0  #: layer at rest (stuck by dry friction)
IMPACT_LOOSE = 1  #: impact phase, X < B: alpha1
IMPACT_TRANSITION = 2  #: impact phase, B <= X < B_cr: alpha12
IMPACT_STABLE = 3  #: impact phase, X >= B_cr: alpha2
RELEASE = 4  #: post-impact, X' < 0: alpha1
RETURN = 5  #: post-impact, X < 0 and X' > 0: alpha1

PHASE_NAMES = {
    REST: "rest",
    IMPACT_LOOSE: "impact (loose, alpha1)",
    IMPACT_TRANSITION: "impact (transition, alpha12)",
    IMPACT_STABLE: "impact (stable, alpha2)",
    RELEASE: "post-impact (release)",
    RETURN: "post-impact (return)",
}

MODES = ("elastic", "single_collision", "multiple_collisions", "primarily_impact")


@dataclass(frozen=True)
class LayerParameters:
    """Inputs of the lumped model (SI units)."""

    height: float  #: H0 [m]
    porosity: float  #: initial porosity eps0 [-]
    particle_density: float  #: rho_p [kg/m^3]
    alpha1: float  #: loose-layer friction coefficient [-]
    alpha2: float  #: compact-layer resistance [-]
    tau_b: float  #: bulk density of the unstable/intermediate boundary [-]
    tau_cr: float  #: critical bulk density [-]
    tau_max: float  #: maximal bulk density [-]
    relaxation_time: float  #: tau_v [s]
    impact_velocity: float  #: V0 [m/s]
    gas_pressure: float = 101325.0  #: ambient P_a [Pa]
    alpha12: float | None = None  #: constant alpha12; None = eq. (3) ramp in tau(X)
    gravity: float = 9.81  #: g [m/s^2]

    def __post_init__(self):
        problems = []
        for name in ("height", "particle_density", "alpha1", "alpha2", "relaxation_time", "gas_pressure", "gravity"):
            if not getattr(self, name) > 0.0:
                problems.append(f"{name}: must be > 0 (got {getattr(self, name)!r})")
        if not 0.0 < self.porosity < 1.0:
            problems.append(f"porosity: must lie in (0, 1) (got {self.porosity!r})")
        if not self.impact_velocity > 0.0:
            problems.append(f"impact_velocity: must be > 0 m/s (got {self.impact_velocity!r})")
        if not 0.0 < self.tau_b < self.tau_cr < self.tau_max < 1.0:
            problems.append(
                f"tau_b, tau_cr, tau_max: must satisfy 0 < tau_b < tau_cr < tau_max < 1 "
                f"(got {self.tau_b!r}, {self.tau_cr!r}, {self.tau_max!r})"
            )
        if self.alpha12 is not None and not self.alpha12 > 0.0:
            problems.append(f"alpha12: must be > 0 (got {self.alpha12!r})")
        if not problems and self.bulk_density > self.tau_max:
            problems.append(
                f"porosity: the initial bulk density 1 - porosity = {self.bulk_density:.4g} exceeds "
                f"tau_max = {self.tau_max:.4g}; a loose layer cannot start denser than its maximal packing"
            )
        if not problems and self.omega0 * self.relaxation_time >= 2.0:
            problems.append(
                f"relaxation_time: omega0 tau_v = {self.omega0 * self.relaxation_time:.3g} >= 2, the layer is "
                f"overdamped and the model's vibrations (eqs. 11, 15) do not exist; tau_v must be below "
                f"{2.0 / self.omega0:.3g} s for this layer (give material.relaxation_time or a finer powder)"
            )
        if problems:
            raise ScenarioError("\n".join(problems))

    # --- derived quantities -------------------------------------------------------
    @property
    def bulk_density(self) -> float:
        """tau0 = 1 - eps0 [-]."""
        return 1.0 - self.porosity

    @property
    def layer_density(self) -> float:
        """rho_l = rho_p tau0 [kg/m^3]."""
        return self.particle_density * self.bulk_density

    @property
    def mass_per_area(self) -> float:
        """M = rho_l H0 [kg/m^2]."""
        return self.layer_density * self.height

    @property
    def sound_speed(self) -> float:
        """a = sqrt(P_a / (eps0 rho_l)) [m/s] (interpretation 1)."""
        return math.sqrt(self.gas_pressure / (self.porosity * self.layer_density))

    @property
    def omega0(self) -> float:
        """omega0 = (pi/2) a / H0 [rad/s]."""
        return 0.5 * math.pi * self.sound_speed / self.height

    @property
    def beta(self) -> float:
        """beta = sqrt(1 - omega0^2 tau_v^2 / 4)."""
        return math.sqrt(1.0 - 0.25 * (self.omega0 * self.relaxation_time) ** 2)

    @property
    def omega_l(self) -> float:
        """Damped natural frequency omega_l = beta omega0 [rad/s]."""
        return self.beta * self.omega0

    @property
    def period_l(self) -> float:
        """T_l = 2 pi / omega_l [s]."""
        return 2.0 * math.pi / self.omega_l

    @property
    def delta0(self) -> float:
        """delta0 = pi omega0 tau_v (eq. 11)."""
        return math.pi * self.omega0 * self.relaxation_time

    @property
    def delta(self) -> float:
        """Logarithmic decrement per period delta = delta0 / beta."""
        return self.delta0 / self.beta

    @property
    def b(self) -> float:
        """Relative available deformation b = 1 - tau0/tau_b (eq. 4)."""
        return 1.0 - self.bulk_density / self.tau_b

    @property
    def b_cr(self) -> float:
        """b_cr = 1 - tau0/tau_cr (eq. 4 with tau_b -> tau_cr)."""
        return 1.0 - self.bulk_density / self.tau_cr

    @property
    def b_max(self) -> float:
        """1 - tau0/tau_max: relative deformation to the maximal density."""
        return 1.0 - self.bulk_density / self.tau_max

    @property
    def B(self) -> float:
        """Available deformation of the unstable structure B = H0 b [m] (eq. 4)."""
        return self.height * self.b

    @property
    def B_cr(self) -> float:
        """Available deformation to the critical density B_cr = H0 b_cr [m]."""
        return self.height * self.b_cr

    def friction_offset(self, alpha: float | None = None) -> float:
        """Delta_T = alpha g / omega0^2 [m] (eq. 11); alpha1 by default."""
        return (self.alpha1 if alpha is None else alpha) * self.gravity / self.omega0**2

    def bulk_density_at(self, x):
        """tau(X) = tau0 H0 / (H0 - X): bulk density of the layer compressed by X."""
        return self.bulk_density * self.height / (self.height - np.asarray(x, dtype=float))

    def alpha_transition(self, x):
        """alpha12 in the intermediate zone: the constant given, else the eq. (3) ramp."""
        if self.alpha12 is not None:
            return np.full_like(np.asarray(x, dtype=float), self.alpha12)
        return alpha12_eq3(self.bulk_density_at(x), self.alpha1, self.alpha2, self.tau_b, self.tau_cr)


def alpha12_eq3(tau, alpha1: float, alpha2: float, tau_b: float, tau_cr: float):
    """Eq. (3) as read here: alpha12 = alpha1 + (alpha2 - alpha1) (tau - tau_b) / (tau_cr - tau_b)."""
    return alpha1 + (alpha2 - alpha1) * (np.asarray(tau, dtype=float) - tau_b) / (tau_cr - tau_b)


# --- closed-form results of the paper --------------------------------------------------
def critical_velocity_elastic(p: LayerParameters) -> float:
    """Upper velocity of the elastic mode, eq. (5) [m/s]::

        V''_cr = omega_l B sqrt(1 + 2 Delta_T / B) - alpha1 g tau_v / 2

    (X_m = B in the solution of X'' + omega^2 tau_v X' + omega^2 X = -alpha1 g, keeping
    the phase term alpha1 g tau_v / 2 and neglecting the decay over the quarter period).
    NaN when B <= 0 (tau0 >= tau_b: there is no elastic mode).
    """
    if p.B <= 0.0:
        return math.nan
    dt = p.friction_offset()
    return p.omega_l * p.B * math.sqrt(1.0 + 2.0 * dt / p.B) - 0.5 * p.alpha1 * p.gravity * p.relaxation_time


def critical_velocity_critical_density(p: LayerParameters) -> float:
    """Velocity that compacts the layer to tau_cr, eq. (13): sqrt(2 alpha2 g (B_cr - B)) [m/s].

    B and B_cr are clipped at 0 (a layer already beyond tau_b starts in the transition zone).
    """
    return math.sqrt(2.0 * p.alpha2 * p.gravity * max(p.B_cr - max(p.B, 0.0), 0.0))


def critical_layer_height(p: LayerParameters) -> float:
    """Layer height compacted to tau_cr at the given V0, eq. (14)::

        H'''_cr = V0^2 / (2 alpha2 g (b_cr - b))   [m]
    """
    db = p.b_cr - max(p.b, 0.0)
    if db <= 0.0:
        return math.nan
    return p.impact_velocity**2 / (2.0 * p.alpha2 * p.gravity * db)


def frequency_ratio_eq15(tau0, tau_b: float, tau_cr: float):
    """omega_c / omega_l of eq. (15)::

        1                                        tau0 < tau_b
        1 + (tau0 - tau_b) / (tau_cr - tau_b) / 3   tau_b <= tau0 < tau_cr
        4/3                                      tau0 >= tau_cr
    """
    t = np.clip((np.asarray(tau0, dtype=float) - tau_b) / (tau_cr - tau_b), 0.0, 1.0)
    return 1.0 + t / 3.0


def structural_period(mode: str, t_b: float, dt_pl: float, period_l: float) -> float:
    """Structural formula of the first period T_c (text before eq. 15)::

        elastic, single collision: T_c = T_l
        multiple collisions:       T_c = t_b + dt_pl + (3/4) T_l
        primarily impact:          T_c = dt_pl + (3/4) T_l
    """
    if mode in ("elastic", "single_collision"):
        return period_l
    if mode == "multiple_collisions":
        return t_b + dt_pl + 0.75 * period_l
    if mode == "primarily_impact":
        return dt_pl + 0.75 * period_l
    raise ValueError(f"unknown mode {mode!r}; allowed: {', '.join(MODES)}")


def classify_mode(tau0: float, tau_cr: float, n_collisions: int) -> str:
    """Mode of Fig. 2 from the number of compressions that reached the plastic zone X > B."""
    if tau0 >= tau_cr:
        return "primarily_impact"
    if n_collisions == 0:
        return "elastic"
    if n_collisions == 1:
        return "single_collision"
    return "multiple_collisions"


# --- the piecewise ODE -------------------------------------------------------------
def _friction_acceleration(p: LayerParameters, phase: int, x):
    """Acceleration -alpha g sign(X') of the skeleton in a phase [m/s^2]."""
    g = p.gravity
    if phase == IMPACT_TRANSITION:
        return -p.alpha_transition(x) * g
    if phase == IMPACT_STABLE:
        return -p.alpha2 * g * np.ones_like(np.asarray(x, dtype=float))
    if phase == RELEASE:
        return p.alpha1 * g * np.ones_like(np.asarray(x, dtype=float))
    if phase in (IMPACT_LOOSE, RETURN):
        return -p.alpha1 * g * np.ones_like(np.asarray(x, dtype=float))
    return np.zeros_like(np.asarray(x, dtype=float))


def _impact_phase_at(x: float, z_b: float, z_cr: float) -> int:
    """Phase entered when the layer moves up (X' > 0) from X >= 0."""
    if x < z_b:
        return IMPACT_LOOSE
    if x < z_cr:
        return IMPACT_TRANSITION
    return IMPACT_STABLE


@dataclass
class Segment:
    """One smooth piece of the trajectory: [t0, t1] in one phase, with dense output."""

    t0: float
    t1: float
    phase: int
    sol: object  # scipy OdeSolution, or None for a rest segment
    y_end: tuple[float, float]


@dataclass
class LayerSolution:
    """The solved drop test: segments, events and the paper's derived quantities."""

    params: LayerParameters
    segments: list[Segment]
    event_time: np.ndarray  #: times of phase switches [s]
    event_phase: np.ndarray  #: phase entered at each switch (int64)
    event_x: np.ndarray  #: X at each switch [m]
    compression_starts: np.ndarray  #: times where X crosses 0 upwards (X' > 0) [s]
    turning_time: np.ndarray  #: times of the turning points X' = 0 [s]
    turning_x: np.ndarray  #: X at the turning points X' = 0 [m]
    turning_phase: np.ndarray  #: phase that each turning point ends (int64)
    n_collisions: int  #: compressions that entered the plastic zone X > max(B, 0)
    mode: str
    t_b: float  #: time of X = B in the first compression (0 if B <= 0, nan if never) [s]
    t_pl: float  #: end of the first compression (first turning point) [s]
    max_deformation: float  #: Delta_l = X(t_pl) [m]
    stopped: bool  #: True if dry friction stopped the layer before the end
    end_time: float  #: time at which the computed motion ends [s]
    info: dict = field(default_factory=dict)

    @property
    def maxima_times(self) -> np.ndarray:
        """Times of the compression maxima (turning points that end an impact phase) [s]."""
        impact = np.isin(self.turning_phase, (IMPACT_LOOSE, IMPACT_TRANSITION, IMPACT_STABLE))
        return self.turning_time[impact]

    @property
    def measured_period(self) -> float:
        """Period of the computed signal: the step between its first two compression maxima [s].

        The maxima are the turning points that end an impact phase; in the pressure signal
        they are the peaks of the pressure pulses.  Elastic and single-collision modes: the
        period of the post-impact vibration.  Multiple collisions: t_b + dt_pl + (3/4) T_l
        of the second compression; primarily impact: dt_pl + (3/4) T_l of the second,
        shorter pulse (the "unchanged step" between pulses of Fig. 2c).  NaN if the layer
        stops before a second compression.
        """
        tm = self.maxima_times
        if tm.size < 2:
            return math.nan
        return float(tm[1] - tm[0])

    @property
    def first_compression_period(self) -> float:
        """Period of the first vibration: from the impact to the next compression start (X = 0 upwards) [s].

        This is what the structural formula t_b + dt_pl + (3/4) T_l (dt_pl + (3/4) T_l) of
        the text estimates, with the first, prolonged plastic pulse in it.
        """
        if self.compression_starts.size < 2:
            return math.nan
        return float(self.compression_starts[1] - self.compression_starts[0])

    @property
    def measured_frequency_ratio(self) -> float:
        """omega_c / omega_l with omega_c = 2 pi / measured_period."""
        return self.params.period_l / self.measured_period

    @property
    def structural_period(self) -> float:
        """T_c from the paper's structural formula with the computed t_b and dt_pl."""
        t_b = self.t_b if math.isfinite(self.t_b) else 0.0
        return structural_period(self.mode, t_b, self.t_pl - t_b, self.params.period_l)

    def evaluate(self, t) -> dict[str, np.ndarray]:
        """X, X', phase and the pressures at times t (array) inside [0, end_time]."""
        p = self.params
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if t.size and (t.min() < 0.0 or t.max() > self.end_time * (1 + 1e-12) + 1e-300):
            raise ValueError(f"times must lie in [0, {self.end_time}]")
        ends = np.array([s.t1 for s in self.segments])
        idx = np.minimum(np.searchsorted(ends, t, side="left"), len(self.segments) - 1)
        x = np.empty_like(t)
        v = np.empty_like(t)
        a_fric = np.empty_like(t)
        phase = np.empty(t.shape, dtype=np.int64)
        for k in np.unique(idx):
            seg = self.segments[k]
            sel = idx == k
            if seg.sol is None:
                x[sel] = seg.y_end[0]
                v[sel] = 0.0
                a_fric[sel] = p.omega0**2 * seg.y_end[0]  # static friction balances the gas
            else:
                y = seg.sol(t[sel])
                x[sel], v[sel] = y[0], y[1]
                a_fric[sel] = _friction_acceleration(p, seg.phase, y[0])
            phase[sel] = seg.phase
        m = p.mass_per_area
        w2 = p.omega0**2
        p_gas = m * w2 * (x + p.relaxation_time * v)
        p_skel = -m * a_fric
        return {
            "time": t,
            "deformation": x,
            "deformation_rate": v,
            "phase": phase,
            "gas_pressure": p_gas,
            "skeleton_pressure": p_skel,
            "total_pressure": p_gas + p_skel,
            "bulk_density": p.bulk_density_at(x),
        }


def simulate(
    p: LayerParameters,
    duration: float,
    rtol: float = 1e-10,
    atol: float | None = None,
    max_segments: int = 100000,
    stop_after_compressions: int | None = None,
) -> LayerSolution:
    """Solve eq. (7)-(10) from X = 0, X' = V0 until ``duration`` or until friction stops the layer.

    Each phase/zone is a solve_ivp call whose terminal events are the switches out of it.
    ``stop_after_compressions`` ends the run at the turning point of that compression
    (used by the mode sweep: later compressions are lower, see :func:`simulate_modes`).
    """
    if not duration > 0.0:
        raise ScenarioError(f"duration: must be > 0 s (got {duration!r})")
    w2 = p.omega0**2
    c = w2 * p.relaxation_time
    g = p.gravity
    z_b = max(p.B, 0.0)
    z_cr = max(p.B_cr, 0.0)
    scale_x = p.impact_velocity / p.omega0
    if atol is None:
        atol_vec = np.array([1e-12 * scale_x, 1e-12 * p.impact_velocity])
    else:
        atol_vec = np.array([atol, atol * p.omega0])
    stick = p.alpha1 * g  # |omega0^2 X| at or below this: dry friction holds the layer

    def make_rhs(phase):
        if phase == IMPACT_TRANSITION and p.alpha12 is None:
            a1, a2, tb, tcr, t0h, h = p.alpha1, p.alpha2, p.tau_b, p.tau_cr, p.bulk_density * p.height, p.height

            def rhs(t, y):
                alpha = a1 + (a2 - a1) * (t0h / (h - y[0]) - tb) / (tcr - tb)
                return [y[1], -c * y[1] - w2 * y[0] - alpha * g]
        else:
            f = float(_friction_acceleration(p, phase, 0.0))

            def rhs(t, y):
                return [y[1], -c * y[1] - w2 * y[0] + f]
        return rhs

    def ev_x(level):
        def e(t, y):
            return y[0] - level
        e.terminal = True
        e.direction = 1.0
        return e

    def ev_v(direction):
        def e(t, y):
            return y[1]
        e.terminal = True
        e.direction = direction
        return e

    segments: list[Segment] = []
    ev_t, ev_ph, ev_x_list = [0.0], [], [0.0]
    starts = [0.0]
    turning = []
    turning_t = []
    turning_ph = []
    t, x, v = 0.0, 0.0, p.impact_velocity
    phase = _impact_phase_at(0.0, z_b, z_cr)
    ev_ph.append(phase)
    n_coll = 1 if phase in (IMPACT_TRANSITION, IMPACT_STABLE) else 0
    plastic_this_compression = n_coll == 1
    t_b = 0.0 if z_b == 0.0 else math.nan
    t_pl = math.nan
    max_def = math.nan
    stopped = False
    n_compressions = 1
    while t < duration:
        if len(segments) >= max_segments:
            raise SimulationError(
                f"layer model: more than {max_segments} phase switches before t = {duration} s "
                f"(at t = {t:.6g} s); shorten simulation.duration"
            )
        if phase == IMPACT_LOOSE:
            events = [ev_x(z_b), ev_v(-1.0)]
            nxt = [IMPACT_TRANSITION if z_b < z_cr else IMPACT_STABLE, None]
            levels = [z_b, None]
        elif phase == IMPACT_TRANSITION:
            events = [ev_x(z_cr), ev_v(-1.0)]
            nxt = [IMPACT_STABLE, None]
            levels = [z_cr, None]
        elif phase == IMPACT_STABLE:
            events, nxt, levels = [ev_v(-1.0)], [None], [None]
        elif phase == RELEASE:
            events, nxt, levels = [ev_v(1.0)], [None], [None]
        else:  # RETURN
            events = [ev_x(0.0), ev_v(-1.0)]
            nxt = [_impact_phase_at(0.0, z_b, z_cr), None]
            levels = [0.0, None]
        res = solve_ivp(
            make_rhs(phase), (t, duration), [x, v], method="DOP853", rtol=rtol, atol=atol_vec,
            events=events, dense_output=True,
        )
        if res.status == -1:
            raise SimulationError(f"layer model: integration failed at t = {t:.6g} s: {res.message}")
        fired = [k for k, te in enumerate(res.t_events) if te.size]
        if not fired:  # reached the end of the run
            segments.append(Segment(t, res.t[-1], phase, res.sol, (res.y[0, -1], res.y[1, -1])))
            t = res.t[-1]
            break
        k = min(fired, key=lambda j: res.t_events[j][0])
        t_new = float(res.t_events[k][0])
        y_new = res.y_events[k][0]
        if levels[k] is None and levels[0] is not None and y_new[0] > levels[0]:
            # the apex passed the zone boundary and X fell back below it within one solver
            # step (a tangential crossing the sign test at step ends cannot see): X rises
            # monotonically until the apex, so locate the crossing on the dense output
            level0 = levels[0]
            t_new = brentq(lambda tt: res.sol(tt)[0] - level0, t, t_new, xtol=1e-15, rtol=4 * np.finfo(float).eps)
            y_new = res.sol(t_new)
            k = 0
        segments.append(Segment(t, t_new, phase, res.sol, (float(y_new[0]), float(y_new[1]))))
        t = t_new
        if levels[k] is not None:  # zone switch upwards: snap X onto the boundary
            x, v = float(levels[k]), float(y_new[1])
            phase = nxt[k]
            if levels[k] == 0.0:
                starts.append(t)
                n_compressions += 1
                plastic_this_compression = False
            if phase in (IMPACT_TRANSITION, IMPACT_STABLE) and not plastic_this_compression:
                plastic_this_compression = True
                n_coll += 1
                if n_compressions == 1 and levels[k] == z_b:
                    t_b = t
        else:  # turning point X' = 0
            x, v = float(y_new[0]), 0.0
            turning.append(x)
            turning_t.append(t)
            turning_ph.append(phase)
            if math.isnan(t_pl):
                t_pl, max_def = t, x
            ended_impact = phase in (IMPACT_LOOSE, IMPACT_TRANSITION, IMPACT_STABLE)
            if stop_after_compressions is not None and n_compressions >= stop_after_compressions and ended_impact:
                break
            if abs(w2 * x) <= stick:
                stopped = True
                segments.append(Segment(t, t, REST, None, (x, 0.0)))
                phase = REST
                break
            phase = RELEASE if x > 0.0 else RETURN
        ev_t.append(t)
        ev_ph.append(phase)
        ev_x_list.append(x)
    mode = classify_mode(p.bulk_density, p.tau_cr, n_coll)
    return LayerSolution(
        params=p,
        segments=segments,
        event_time=np.array(ev_t),
        event_phase=np.array(ev_ph, dtype=np.int64),
        event_x=np.array(ev_x_list),
        compression_starts=np.array(starts),
        turning_time=np.array(turning_t),
        turning_x=np.array(turning),
        turning_phase=np.array(turning_ph, dtype=np.int64),
        n_collisions=n_coll,
        mode=mode,
        t_b=t_b,
        t_pl=t_pl,
        max_deformation=max_def,
        stopped=stopped,
        end_time=float(t),
    )


def velocity_reaching(p: LayerParameters, deformation: float, v_low: float = 1e-4, v_high: float = 100.0,
                      rtol: float = 1e-7) -> float:
    """The collision velocity V0 whose first compression reaches ``deformation`` exactly [m/s].

    Bisection on V0 with the full model (the first maximum grows with V0).  With
    ``deformation = B`` this is the model's own V''_cr (compare eq. 5); with
    ``deformation = B_cr`` the velocity that compacts the layer to tau_cr (compare eq. 13).
    """
    from dataclasses import replace

    if not deformation > 0.0:
        raise ValueError(f"deformation must be > 0 m (got {deformation!r})")

    def first_max(v0):
        q = replace(p, impact_velocity=v0)
        return simulate(q, 10.0 * q.period_l, stop_after_compressions=1).max_deformation

    lo, hi = v_low, v_high
    if first_max(hi) < deformation:
        raise ValueError(f"no velocity below {v_high} m/s reaches X = {deformation} m")
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        if first_max(mid) < deformation:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)
