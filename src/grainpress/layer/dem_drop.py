"""DEM cross-check of the loose-layer drop test (tracker issue 6).

The lumped model (:mod:`.model`) treats the fill as one mass on a *gas* spring (sound
speed ``a = sqrt(P_a/(eps0 rho_l))``) with a dry-friction skeleton ``alpha g``.  Here the
same drop test is run with the 3D DEM engine (:mod:`grainpress.dem`): a column of spheres
at the bulk density tau0 of the lumped run in a rigid square vessel, all moving down at
V0 = sqrt(2 g h) at the instant the vessel stops on the slab.

The test as set up (the paper's vessel is dropped with the layer inside):

* frame of the vessel after the stop: the bottom and the side walls are fixed, the
  particles start with velocity ``-V0 e_z``, the lowest sphere touching the bottom;
* before the stop the vessel and the fill fall freely together, i.e. the fill is
  weightless and unstressed: the spheres start without contacts (random, non-overlapping)
  and at rest relative to each other;
* after the stop gravity acts on the fill (``gravity``, default 9.81 m/s2; the lumped model
  leaves it out, interpretation 6 of ``validation/loose_layer.md``);
* side walls frictionless by default (``wall_friction``): the lumped model is 1D and its
  alpha1 is a friction of the whole fill; in a vessel a few grains wide Janssen friction
  on the walls would dominate;  the bottom has the particle friction;
* open top (the fill may lift off and fall back).

Recorded every step: the bottom wall force over the vessel's cross-section (the DEM has no
gas, so this is the skeleton pressure and the whole pressure at once) and the centroid
compression ``X(t) = z_c(0) - z_c(t)`` (``X' (0) = V0``, the lumped model's X: its
``P = -M X''`` is the momentum balance of the centroid).

Scaling.  The Table 1 grains are 10-140 um; a 0.1 m column of them would hold ~1e10
spheres.  The DEM keeps the layer height H0, the particle density rho_p and the bulk
density tau0 (so the mass per area M = rho_p tau0 H0 and the impact momentum M V0 are the
lumped model's) and enlarges the grains to about a millimetre (``n_particles`` ~ 2000 in a
vessel ``width`` grains wide).  The lumped model's inputs that depend on d_p enter only
through the gas (tau_v): its dynamics is fixed by bulk quantities, which is why the scaling
is legitimate for it; for the DEM it removes everything the real powder owes to its size
(cohesion, gas drag), see below.

Contact stiffness.  The lumped frequency is set by the gas spring, which the DEM does
not have.  The DEM stiffness is set through the wave speed of a chain of touching spheres,
``c_chain = d sqrt(k_c/m) = wave_speed``, i.e. contact stiffness
``k_c = wave_speed^2 rho_p pi d / 6`` (body stiffness ``2 k_c``, two bodies in series), in
units of the lumped sound speed a: default ``WAVE_SPEED_FACTOR = 5``.  ``c_chain = a``
(the skeleton as stiff as the gas spring) is not usable at V0 ~ 0.8 m/s: a binary
collision at V0 overlaps by ``sqrt(2) V0 / c_chain`` of a radius (~10 %), and a denser
column reaches the engine's 25 % overlap limit.  Real corundum contacts are much stiffer
still.  The compacted column's own elastic frequency scales with sqrt(k_c)
(:func:`ringing_probe`); the compaction pulse of an unjammed column hardly depends on k_c
(checked with a second stiffness in the validation script).

What has no DEM counterpart: the gas (P_a, a, tau_v, filtration), the phenomenological
skeleton law (alpha1, alpha12, alpha2) and the structural densities tau_b, tau_cr, tau_max
of the powder.  Cohesionless spheres have their own: random loose packing ~0.55 and random
close packing ~0.64; every Table 1 bulk density (0.28-0.52) is below them, so the DEM fill
at the paper's tau0 is an unjammed "granular gas" that has to be compacted to ~0.6 before
it carries load elastically.

Entry points: :func:`run_dem_drop` (one DEM drop), :func:`ringing_probe` (elastic frequency
of the compacted column), :func:`run_lumped_drop` (the lumped
model for the same inputs), :func:`pulse_analysis` (first pulse and pulse spacing of any
pressure signal), :func:`compare` (both, and the table of the validation section);
``validation/loose_layer_dem.py`` regenerates the section.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..dem import Material, Particles, PlaneWall, Simulation
from ..dem.preparation import Container, relax_overlaps
from ..errors import ScenarioError
from .materials import TABLE1, LayerMaterial
from .model import LayerParameters, simulate

#: relaxation time used for the lumped reference (as the Fig. 2 / Fig. 3d runs of the validation)
LUMPED_RELAXATION_TIME = 2e-4
#: default chain wave speed of the DEM skeleton in units of the lumped gas sound speed a
WAVE_SPEED_FACTOR = 5.0


def restitution_to_beta(e: float) -> float:
    """Viscous damping fraction beta_n of the linear law that gives restitution ``e``
    (``e = exp(-pi beta / sqrt(1 - beta^2))``)."""
    if not 0.0 < e <= 1.0:
        raise ScenarioError(f"restitution: must be in (0, 1] (got {e!r})")
    if e == 1.0:
        return 0.0
    le = math.log(e)
    return -le / math.sqrt(math.pi**2 + le * le)


@dataclass
class DemDropResult:
    """Time series and set-up of one DEM drop."""

    time: np.ndarray  #: [s], one sample per step (after the step)
    pressure: np.ndarray  #: bottom wall force / cross-section [Pa], compression positive
    deformation: np.ndarray  #: centroid compression X = z_c(0) - z_c(t) [m]
    deformation_rate: np.ndarray  #: X' = -v_c [m/s]
    top: np.ndarray  #: height of the highest sphere top [m] (sampled every ``top_every`` steps; NaN between)
    setup: dict[str, Any] = field(default_factory=dict)
    final: dict[str, Any] = field(default_factory=dict)  #: positions, radii, velocities at the end

    @property
    def mass_per_area(self) -> float:
        return self.setup["mass_per_area"]


def _lumped_material(material: str | LayerMaterial) -> LayerMaterial:
    if isinstance(material, LayerMaterial):
        return material
    if material not in TABLE1:
        raise ScenarioError(f"material: unknown material {material!r}; Table 1 materials: {', '.join(TABLE1)}")
    return TABLE1[material]


def lumped_parameters(material: str | LayerMaterial, height: float, porosity: float, impact_velocity: float,
                      relaxation_time: float = LUMPED_RELAXATION_TIME, alpha12: float | None = None) -> LayerParameters:
    """LayerParameters of a Table 1 material for the lumped reference run."""
    m = _lumped_material(material)
    return LayerParameters(height=height, porosity=porosity, particle_density=m.particle_density, alpha1=m.alpha1,
                           alpha2=m.alpha2, tau_b=m.tau_b, tau_cr=m.tau_cr, tau_max=m.tau_max,
                           relaxation_time=relaxation_time, impact_velocity=impact_velocity, alpha12=alpha12)


def column_geometry(height: float, porosity: float, n_particles: int, width: float) -> float:
    """Mean grain diameter [m] so that ``n_particles`` spheres fill a square column of
    ``width`` diameters and height ``height`` at solid fraction ``1 - porosity``:
    ``N pi d^3/6 = (1 - eps) (w d)^2 H``."""
    return 6.0 * (1.0 - porosity) * width**2 * height / (math.pi * n_particles)


def _random_column(rng, n, d, width_m, height, polydispersity):
    """Random non-overlapping spheres filling [0, W]^2 x [0, ~H] (cloud + geometric relaxation)."""
    r_mean = 0.5 * d
    if polydispersity > 0:
        radius = rng.uniform(r_mean * (1 - polydispersity), r_mean * (1 + polydispersity), n)
    else:
        radius = np.full(n, r_mean)
    # keep the solid volume of the mean size: scale so that sum(r^3) = n r_mean^3
    radius *= (n * r_mean**3 / float((radius**3).sum())) ** (1.0 / 3.0)
    hi = np.array([width_m, width_m, height])
    c = Container("box", np.zeros(3), hi)
    u = rng.random((n, 3))
    pos = radius[:, None] + u * (hi - 2 * radius[:, None])
    pos, worst, sweeps = relax_overlaps(pos, radius, c, overlap_tol=1e-3, max_sweeps=20000)
    if worst > 1e-3:
        raise ScenarioError(f"porosity: the random column could not be relaxed below an overlap of 1e-3 radii "
                            f"(reached {worst:.3g}); random geometric relaxation needs porosity above about 0.45")
    return pos, radius


def _lattice_column(nx, nz, d, gap):
    """Simple cubic stack nx x nx x nz of touching spheres (diameter d), ``gap`` to the side walls."""
    g = gap + 0.5 * d + np.arange(nx) * d
    z = 0.5 * d + np.arange(nz) * d
    pos = np.array(np.meshgrid(g, g, z, indexing="ij")).reshape(3, -1).T.copy()
    return pos, np.full(pos.shape[0], 0.5 * d)


def run_dem_drop(material: str | LayerMaterial = "corundum_0_40", height: float = 0.096, porosity: float | None = None,
                 impact_velocity: float = 0.767, n_particles: int = 2000, width: float = 6.0, diameter: float | None = None,
                 polydispersity: float = 0.1, wave_speed: float | None = None, restitution: float = 0.5,
                 friction: float = 0.5, wall_friction: float = 0.0, gravity: float = 9.81, duration: float = 0.1,
                 dt_safety: float = 0.2, seed: int = 1, packing: str = "random", lattice: tuple[int, int] | None = None,
                 top_every: int = 20) -> DemDropResult:
    """One DEM drop test (see the module docstring).

    ``packing = "random"``: ``n_particles`` spheres (unless ``diameter`` is given, which then
    fixes the size and N follows from the porosity) of mean diameter from
    :func:`column_geometry`, radii uniform within +-``polydispersity``, random without
    contacts in a square vessel ``width`` mean diameters wide.  ``packing = "lattice"``: a
    simple cubic stack ``lattice = (nx, nz)`` of touching mono spheres of ``diameter``
    (porosity 1 - pi/6 in the stack; used by the elastic-rod test).

    ``wave_speed`` [m/s]: chain wave speed ``d sqrt(k_c/m)`` that sets the contact stiffness
    (default: :data:`WAVE_SPEED_FACTOR` x the lumped model's gas sound speed a at this
    porosity, see the module docstring).  ``restitution`` of a
    binary collision (viscous normal damping, also on the walls), ``friction`` between
    grains and on the bottom, ``wall_friction`` on the side walls.
    """
    mat = _lumped_material(material)
    rho_p = mat.particle_density
    if porosity is None:
        porosity = mat.porosity_loose
    if not 0.0 < porosity < 1.0:
        raise ScenarioError(f"porosity: must lie in (0, 1) (got {porosity!r})")
    for name, value in (("height", height), ("impact_velocity", impact_velocity), ("duration", duration)):
        if not value > 0:
            raise ScenarioError(f"{name}: must be > 0 (got {value!r})")
    if not width >= 2.0:
        raise ScenarioError(f"width: the vessel must be at least 2 grain diameters wide (got {width!r})")
    if not 0.0 <= polydispersity < 0.5:
        raise ScenarioError(f"polydispersity: must be in [0, 0.5) (got {polydispersity!r})")
    rng = np.random.default_rng(seed)
    if packing == "random":
        if diameter is None:
            if n_particles < 10:
                raise ScenarioError(f"n_particles: need at least 10 spheres (got {n_particles})")
            d = column_geometry(height, porosity, n_particles, width)
            n = int(n_particles)
        else:
            d = float(diameter)
            n = int(round((1.0 - porosity) * (width * d) ** 2 * height / (math.pi / 6 * d**3)))
        width_m = width * d
        pos, radius = _random_column(rng, n, d, width_m, height, polydispersity)
    elif packing == "lattice":
        if lattice is None or diameter is None:
            raise ScenarioError("packing 'lattice': give lattice = (nx, nz) and diameter [m]")
        nx, nz = int(lattice[0]), int(lattice[1])
        d = float(diameter)
        if nx < 1 or nz < 2 or not d > 0:
            raise ScenarioError(f"lattice: need nx >= 1, nz >= 2 and diameter > 0 (got {lattice!r}, {diameter!r})")
        gap = 1e-3 * d
        width_m = nx * d + 2 * gap
        pos, radius = _lattice_column(nx, nz, d, gap)
        height = nz * d
    else:
        raise ScenarioError(f"packing: must be 'random' or 'lattice' (got {packing!r})")
    pos[:, 2] -= float((pos[:, 2] - radius).min())  # the lowest sphere touches the bottom
    n = pos.shape[0]
    area = width_m**2
    p = Particles.create(pos, radius, density=rho_p, velocity=np.tile([0.0, 0.0, -impact_velocity], (n, 1)))
    mass = float(p.mass.sum())
    solid_fraction = float((4.0 / 3.0 * np.pi * radius**3).sum()) / (area * height)
    if wave_speed is None:
        wave_speed = WAVE_SPEED_FACTOR * lumped_parameters(mat, height, porosity, impact_velocity).sound_speed
    if not wave_speed > 0:
        raise ScenarioError(f"wave_speed: must be > 0 m/s (got {wave_speed!r})")
    k_contact = wave_speed**2 * rho_p * math.pi * d / 6.0
    beta = restitution_to_beta(restitution)
    sim = _vessel_simulation(p, k_contact, beta, friction, wall_friction, width_m, gravity, dt_safety, d)
    steps = int(math.ceil(duration / sim.dt))
    t, fz, x, vc, top = _record(sim, steps, top_every)
    e = sim.energy()
    setup = {
        "material": mat.name, "packing": packing, "n_particles": n, "diameter": d, "width": width_m, "area": area,
        "height": float(height), "solid_fraction": solid_fraction, "porosity_requested": float(porosity),
        "mass": mass, "mass_per_area": mass / area, "impact_velocity": float(impact_velocity),
        "wave_speed_chain": float(wave_speed), "contact_stiffness": k_contact, "restitution": float(restitution),
        "beta_n": beta, "friction": float(friction), "wall_friction": float(wall_friction), "gravity": float(gravity),
        "dt_safety": float(dt_safety), "dt": float(sim.dt), "steps": steps, "duration": float(steps * sim.dt),
        "binary_contact_time": math.pi * math.sqrt(0.5 * float(p.mass.mean()) / k_contact),
        "energy": {kk: e[kk] for kk in ("kinetic", "elastic", "dissipated", "work_gravity", "balance")},
    }
    final = {"position": p.position.copy(), "radius": p.radius.copy(), "velocity": p.velocity.copy(), "rho_p": rho_p}
    return DemDropResult(time=t, pressure=fz / area, deformation=x, deformation_rate=-vc, top=top, setup=setup,
                         final=final)


def _vessel_simulation(p, k_contact, beta, friction, wall_friction, width_m, gravity, dt_safety, d):
    """The vessel after the stop: fixed bottom (particle friction) and four side walls."""
    dem_mat = Material(kn=2.0 * k_contact, ks=k_contact, friction=friction, beta_n=beta, beta_s=0.0)
    walls = [PlaneWall(point=(0.0, 0.0, 0.0), normal=(0, 0, 1), name="bottom", friction=friction, beta_n=beta)]
    for k, (pt, nrm) in enumerate((((0, 0, 0), (1, 0, 0)), ((width_m, 0, 0), (-1, 0, 0)),
                                    ((0, 0, 0), (0, 1, 0)), ((0, width_m, 0), (0, -1, 0)))):
        walls.append(PlaneWall(point=pt, normal=nrm, name=f"side{k}", friction=wall_friction, beta_n=beta))
    return Simulation(p, [dem_mat], walls=walls, gravity=(0.0, 0.0, -gravity), dt_safety=dt_safety, skin=0.2 * d)


def _record(sim, steps, top_every):
    """Run ``steps`` steps recording time, bottom force, centroid compression and velocity, top."""
    p = sim.particles
    mass = float(p.mass.sum())
    t = np.empty(steps)
    fz = np.empty(steps)
    zc = np.empty(steps)
    vc = np.empty(steps)
    top = np.full(steps, np.nan)
    zc0 = float((p.mass * p.position[:, 2]).sum()) / mass
    k = [0]

    def record(s):
        i = k[0]
        q = s.particles
        t[i] = s.time
        fz[i] = -s.wall_force[0, 2]
        zc[i] = float(q.mass @ q.position[:, 2]) / mass
        vc[i] = float(q.mass @ q.velocity[:, 2]) / mass
        if i % top_every == 0:
            top[i] = float((q.position[:, 2] + q.radius).max())
        k[0] = i + 1

    sim.add_callback(record, every=1, name="record_drop")
    sim.run(steps)
    return t, fz, zc0 - zc, vc, top


def ringing_probe(result: DemDropResult, probe_velocity: float = 0.01, duration: float = 0.1) -> dict:
    """Elastic frequency of the column at the end of a drop (the DEM counterpart of the
    lumped quarter-wave frequency).

    The final state (compacted, resting on the bottom under its weight) is restarted
    without viscous damping (restitution 1; friction and gravity as in the drop), every
    grain is given ``probe_velocity`` [m/s] downwards (a small drop: the dynamic stress
    stays below the weight's prestress, so the contacts stay closed and the response is
    linear), and the bottom pressure is recorded for ``duration``.  Returned: the
    frequency of its largest FFT peak (8x zero padding, parabolic interpolation), the
    column height H_j (highest grain top) and the effective wave speed ``c_eff = 4 H_j f``
    of the fixed-free quarter-wave mode, and ``c_eff / c_chain``.
    """
    s, fin = result.setup, result.final
    p = Particles.create(fin["position"], fin["radius"], density=fin["rho_p"],
                         velocity=np.tile([0.0, 0.0, -probe_velocity], (fin["position"].shape[0], 1)))
    sim = _vessel_simulation(p, s["contact_stiffness"], 0.0, s["friction"], s["wall_friction"], s["width"], s["gravity"],
                             s["dt_safety"], s["diameter"])
    steps = int(math.ceil(duration / sim.dt))
    t, fz, x, vc, top = _record(sim, steps, 10**9)
    pres = fz / s["area"]
    f = _fft_peak(t, pres - pres.mean())
    h_j = float(top[0])
    return {"frequency": f, "column_height": h_j, "wave_speed": 4.0 * h_j * f, "wave_speed_ratio": 4.0 * h_j * f / s["wave_speed_chain"],
            "bulk_density": s["mass"] / (s["area"] * h_j) / fin["rho_p"], "time": t, "pressure": pres,
            "probe_velocity": probe_velocity}


def _fft_peak(t, y, pad: int = 8) -> float:
    n = y.size
    dt = float(np.median(np.diff(t)))
    spec = np.abs(np.fft.rfft(y * np.hanning(n), pad * n))
    freq = np.fft.rfftfreq(pad * n, dt)
    j = 1 + int(np.argmax(spec[1:-1]))
    a, b, c = spec[j - 1], spec[j], spec[j + 1]
    den = a - 2 * b + c
    shift = 0.5 * (a - c) / den if den != 0 else 0.0
    return float(freq[j] + shift * (freq[1] - freq[0]))


def run_lumped_drop(material: str | LayerMaterial, height: float, porosity: float, impact_velocity: float,
                    duration: float = 0.1, samples: int = 20001, relaxation_time: float = LUMPED_RELAXATION_TIME) -> dict:
    """The lumped model for the same inputs: series on a uniform grid and its own period."""
    par = lumped_parameters(material, height, porosity, impact_velocity, relaxation_time)
    sol = simulate(par, duration)
    tt = np.linspace(0.0, sol.end_time, samples)
    ev = sol.evaluate(tt)
    return {"params": par, "solution": sol, "series": ev}


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Contiguous runs [i0, i1) where mask is True."""
    m = np.concatenate([[False], mask, [False]]).astype(np.int8)
    d = np.diff(m)
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def pulse_analysis(t: np.ndarray, pressure: np.ndarray, threshold: float = 0.05, smooth: float = 0.0,
                   min_gap: float = 0.0) -> dict:
    """First pressure pulse and pulse spacing of a signal.

    The signal is smoothed by a centred moving average of ``smooth`` seconds (DEM: to
    merge the rattle of single grain-layer impacts; 0 = none).  A pulse is a contiguous
    run of the smoothed signal above ``threshold`` x its maximum over the record; runs
    separated by less than ``min_gap`` [s] are merged.  Returned: peak [Pa] (of the
    smoothed signal), start and duration [s], impulse (integral of the raw signal over the
    pulse) [Pa s], time of the peak; and the period = step between the peaks of the first
    two pulses (NaN if only one), its frequency, and the number of pulses.
    """
    t = np.asarray(t, float)
    p = np.asarray(pressure, float)
    if t.size < 3 or t.shape != p.shape:
        raise ScenarioError(f"pulse_analysis: time and pressure must be arrays of the same length >= 3 (got {t.shape}, {p.shape})")
    dt = float(np.median(np.diff(t)))
    ps = p
    if smooth > 0:
        w = max(1, int(round(smooth / dt)))
        if w > 1:
            ps = np.convolve(p, np.ones(w) / w, mode="same")
    pmax = float(ps.max())
    if not pmax > 0:
        return {"n_pulses": 0, "peak": 0.0, "duration": math.nan, "impulse": 0.0, "start": math.nan,
                "peak_time": math.nan, "period": math.nan, "frequency": math.nan, "pulses": []}
    runs = _runs(ps > threshold * pmax)
    merged: list[list[int]] = []
    for a, b in runs:
        if merged and (t[a] - t[merged[-1][1] - 1]) < min_gap:
            merged[-1][1] = b
        else:
            merged.append([a, b])
    pulses = []
    for a, b in merged:
        j = a + int(np.argmax(ps[a:b]))
        pulses.append({"start": float(t[a]), "end": float(t[b - 1]), "duration": float(t[b - 1] - t[a]) + dt,
                       "peak": float(ps[j]), "peak_time": float(t[j]), "impulse": float(p[a:b].sum() * dt)})
    first = pulses[0]
    period = pulses[1]["peak_time"] - first["peak_time"] if len(pulses) > 1 else math.nan
    return {"n_pulses": len(pulses), "peak": first["peak"], "duration": first["duration"], "impulse": first["impulse"],
            "start": first["start"], "peak_time": first["peak_time"], "period": period,
            "frequency": 1.0 / period if period > 0 else math.nan, "pulses": pulses}


def dominant_frequency(t: np.ndarray, signal: np.ndarray, t_from: float = 0.0) -> float:
    """Frequency [Hz] of the largest non-zero FFT peak of ``signal`` (mean removed, Hann
    window, 8x zero padding, parabolic interpolation) after ``t_from``."""
    sel = np.asarray(t) >= t_from
    s = np.asarray(signal, float)[sel]
    if s.size < 16:
        return math.nan
    return _fft_peak(np.asarray(t)[sel], s - s.mean())


def compaction_front_estimate(porosity: float, impact_velocity: float, rho_p: float, height: float,
                              jammed_solid_fraction: float) -> dict:
    """Rigid-grain estimate of the pulse of an unjammed column: a compaction front from
    tau0 to the jammed solid fraction tau_j moves up at ``u = V0 tau0/(tau_j - tau0)``
    (mass balance), the grains crossing it stop, so the bottom pressure is the momentum
    flux ``rho_p tau0 V0 (u + V0)`` until the front reaches the falling top at
    ``t = H0/(u + V0)``; impulse M V0 (a perfectly plastic stop, no rebound)."""
    tau0 = 1.0 - porosity
    if not jammed_solid_fraction > tau0:
        return {"front_speed": math.nan, "pressure": math.nan, "duration": math.nan}
    u = impact_velocity * tau0 / (jammed_solid_fraction - tau0)
    return {"front_speed": u, "pressure": rho_p * tau0 * impact_velocity * (u + impact_velocity),
            "duration": height / (u + impact_velocity)}


def compare(material: str = "corundum_0_40", height: float = 0.096, porosity: float | None = None,
            impact_velocity: float = 0.767, duration: float = 0.1, smooth: float | None = None,
            threshold: float = 0.05, probe_duration: float = 0.0, probe_velocity: float = 0.01, **dem_kw) -> dict:
    """DEM drop and lumped model for the same material, H0, V0 and porosity.

    Both pressure signals go through :func:`pulse_analysis` with the same ``threshold``.
    The lumped signal is its total pressure P = P_g + P_p = -M X'' (the DEM has no gas, so
    its wall pressure is all skeleton; the lumped skeleton and gas peaks are reported
    beside it).  The DEM signal is the bottom pressure less the weight M g of the fill,
    ``P - M g = -M X_c''`` (the lumped model has no gravity), smoothed over ``smooth`` [s],
    default ``2 d / V0``: grain layers arrive at the bottom every ``d / V0``, so the raw
    force is a rattle of single-layer impacts at that period.  Frequencies: the step
    between the peaks of the first two pulses (the lumped validation's "signal" period),
    the largest FFT peak of the pressure after the first pulse (for the lumped model its
    damped vibration; for the DEM whatever follows: a bounce, the weak ringing of the
    compacted column), and, with ``probe_duration > 0`` [s], the elastic quarter-wave
    frequency of the compacted DEM column from :func:`ringing_probe`.
    """
    mat = _lumped_material(material)
    if porosity is None:
        porosity = mat.porosity_loose
    dem = run_dem_drop(mat, height, porosity, impact_velocity, duration=duration, **dem_kw)
    lum = run_lumped_drop(mat, height, porosity, impact_velocity, duration=duration)
    s = dem.setup
    m_area = s["mass_per_area"]
    w = 2.0 * s["diameter"] / impact_velocity if smooth is None else smooth
    p_dyn = dem.pressure - m_area * s["gravity"]
    pd = pulse_analysis(dem.time, p_dyn, threshold=threshold, smooth=w, min_gap=w)
    ev = lum["series"]
    pl = pulse_analysis(ev["time"], ev["total_pressure"], threshold=threshold)
    sol, par = lum["solution"], lum["params"]
    end1 = pd["start"] + pd["duration"]
    i_end = min(int(np.searchsorted(dem.time, end1)), dem.time.size - 1)
    v_after = -float(dem.deformation_rate[i_end])
    ok = np.isfinite(dem.top)
    top_min = float(np.nanmin(dem.top)) if ok.any() else math.nan
    top_end = float(dem.top[ok][-1]) if ok.any() else math.nan
    rho_p = mat.particle_density
    tau_max_dem = s["mass"] / (s["area"] * top_min) / rho_p
    tau_end_dem = s["mass"] / (s["area"] * top_end) / rho_p
    front = compaction_front_estimate(porosity, impact_velocity, rho_p, s["height"], tau_end_dem)
    lum_end1 = pl["start"] + pl["duration"]
    probe = None
    if probe_duration > 0:
        pr = ringing_probe(dem, probe_velocity=probe_velocity, duration=probe_duration)
        probe = {k: pr[k] for k in ("frequency", "column_height", "wave_speed", "wave_speed_ratio", "bulk_density",
                                    "probe_velocity")}
        probe["duration"] = probe_duration
        probe["min_pressure"] = float(pr["pressure"].min())
    return {
        "material": mat.name, "height": height, "porosity": porosity, "bulk_density": 1.0 - porosity,
        "impact_velocity": impact_velocity, "tau_b": mat.tau_b, "tau_cr": mat.tau_cr, "threshold": threshold,
        "dem": {
            "setup": {k: v for k, v in s.items() if k != "energy"}, "energy": s["energy"], "smooth": w,
            "weight_pressure": m_area * s["gravity"],
            "peak_pressure": pd["peak"], "pulse_duration": pd["duration"], "pulse_impulse": pd["impulse"],
            "n_pulses": pd["n_pulses"], "pulse_period": pd["period"], "pulse_frequency": pd["frequency"],
            "after_pulse_frequency": dominant_frequency(dem.time, p_dyn, end1),
            "momentum_per_area": m_area * impact_velocity, "rebound_velocity": v_after,
            "restitution_column": v_after / impact_velocity, "max_deformation": float(dem.deformation.max()),
            "max_bulk_density": tau_max_dem, "final_bulk_density": tau_end_dem, "compaction_front": front,
            "pulses": pd["pulses"][:6], "probe": probe,
        },
        "lumped": {
            "mode": sol.mode, "omega0": par.omega0, "sound_speed": par.sound_speed,
            "frequency_l": par.omega_l / (2 * math.pi), "quarter_wave_frequency": par.sound_speed / (4 * height),
            "measured_period": sol.measured_period,
            "peak_pressure": pl["peak"], "pulse_duration": pl["duration"], "pulse_impulse": pl["impulse"],
            "n_pulses": pl["n_pulses"], "pulse_period": pl["period"], "pulse_frequency": pl["frequency"],
            "after_pulse_frequency": dominant_frequency(ev["time"], ev["total_pressure"], lum_end1),
            "peak_skeleton_pressure": float(ev["skeleton_pressure"].max()),
            "peak_gas_pressure": float(ev["gas_pressure"].max()),
            "max_deformation": sol.max_deformation, "momentum_per_area": par.mass_per_area * impact_velocity,
            "max_bulk_density": float(par.bulk_density_at(sol.max_deformation)),
        },
        "series": {"dem": dem, "dem_dynamic_pressure": p_dyn, "lumped": ev},
    }
