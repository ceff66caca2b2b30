"""Bonded porous specimens with macro-voids (bonded study, section 2.1).

Micro-particles (the grains) have diameters uniform in ``[d_min, d_max]`` (0.98-1.47 mm);
macro-particles of diameter ``phi_m`` (2.5 or 6.13 mm, ``kappa = phi_m / d_mean``) are
generated with them by Potyondy & Cundall's radius expansion
(:func:`grainpress.dem.preparation.prepare_expansion`) in a cylinder of slenderness
``H0 / Delta = 2``, and then deleted, leaving macro-voids.  The cylinder is sized for
the final porosity ``n`` of the micro-particles alone, ``V = V_micro / (1 - n)``, so the
expansion packs micro + macro to the lower porosity
``n_pack = 1 - (V_micro + N_m V_macro) / V`` (Table II: N_m = 2244 gives n_pack = 0.366 at
n = 0.7; N_m = 520 gives 0.371 at n = 0.5).

Number of macro-voids (section 2.1): the largest N_m whose expansion ends with a
residual boundary stress below ``residual_limit`` (1 kPa), found here by trying counts
downwards from the one giving ``n_pack = pack_porosity_start`` in steps of
``count_step`` (a fraction of the start count): the paper's trial and error, automated.

Coordination numbers (Table II): standard ``c = 2 B / N`` (B bonds, N micro-particles)
and mechanical ``C = (2 B - N_1) / (N - N_0 - N_1)`` (Thornton 2000: N_0 particles with
no bond, N_1 rattlers with one, and their bonds left out).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..dem.packing import place_random
from ..dem.preparation import (Container, MaterialParams, RadiusGrowth, _set_radii, _settle, make_simulation, unbalanced_force,
                               wall_normal_stresses)
from ..errors import ScenarioError, SimulationError

D_MIN = 0.98e-3
D_MAX = 1.47e-3


def mean_cube_diameter(d_min: float, d_max: float) -> float:
    """E[d^3] for d uniform in [d_min, d_max]: ``(d_max^4 - d_min^4) / (4 (d_max - d_min))``."""
    if d_max == d_min:
        return d_min**3
    return (d_max**4 - d_min**4) / (4.0 * (d_max - d_min))


def macro_count_for_pack_porosity(n_micro: int, porosity: float, macro_diameter: float, pack_porosity: float,
                                  d_min: float = D_MIN, d_max: float = D_MAX) -> int:
    """N_m such that micro + macro fill the cylinder (sized for ``porosity``) to
    ``pack_porosity`` (expected values)."""
    v_micro = n_micro * math.pi / 6.0 * mean_cube_diameter(d_min, d_max)
    v = v_micro / (1.0 - porosity)
    v_macro = math.pi / 6.0 * macro_diameter**3
    return max(0, int(round(((1.0 - pack_porosity) * v - v_micro) / v_macro)))


def coordination_numbers(pairs: np.ndarray, n: int) -> tuple[float, float]:
    """(standard 2B/N, mechanical (2B - N1)/(N - N0 - N1)) of a bond network."""
    z = np.bincount(np.asarray(pairs, np.int64).ravel(), minlength=n) if len(pairs) else np.zeros(n, np.int64)
    b = len(pairs)
    n0 = int((z == 0).sum())
    n1 = int((z == 1).sum())
    std = 2.0 * b / n if n else 0.0
    den = n - n0 - n1
    mech = (2.0 * b - n1) / den if den > 0 else 0.0
    return std, mech


@dataclass
class BondedSpecimen:
    """Micro-particles after the macro-voids were removed, and how they were made."""

    position: np.ndarray
    radius: np.ndarray
    container: Container
    n_macro: int
    report: dict[str, Any] = field(default_factory=dict)

    @property
    def porosity(self) -> float:
        return 1.0 - float((4.0 / 3.0 * np.pi * self.radius**3).sum()) / self.container.volume


def generation_material(density: float = 2650.0, kn: float = 4e6, friction: float = 0.0, d_mean: float = 0.5 * (D_MIN + D_MAX),
                        local_damping: float = 0.7) -> MaterialParams:
    """The lab preparation's material (Young-modulus based, ``k = 2 E r``) matched to the
    Table I particle stiffness at the mean micro radius: ``E = k_n / d_mean``."""
    return MaterialParams(density=density, young=kn / d_mean, stiffness_ratio=0.5, friction_angle=math.atan(friction),
                          local_damping=local_damping)


def generate(rng: np.random.Generator, n_micro: int, porosity: float, macro_diameter: float, n_macro: int,
             d_min: float = D_MIN, d_max: float = D_MAX, aspect: float = 2.0, grow_steps: int = 8000,
             material: MaterialParams | None = None, tol_unbalanced: float = 0.01, max_settle_steps: int = 20000,
             initial_solid_fraction: float = 0.15) -> BondedSpecimen:
    """One specimen with ``n_macro`` macro-particles expanded with the micro-particles and
    then deleted (module docstring)."""
    if not 0.0 < porosity < 1.0:
        raise ScenarioError(f"specimen.porosity: must be in (0, 1) (got {porosity})")
    if n_micro < 10:
        raise ScenarioError(f"specimen.n_micro: must be >= 10 (got {n_micro})")
    r_micro = 0.5 * (d_min + rng.random(n_micro) * (d_max - d_min))
    r_all = np.concatenate([r_micro, np.full(int(n_macro), 0.5 * macro_diameter)])
    v_micro = float((4.0 / 3.0 * np.pi * r_micro**3).sum())
    v_all = float((4.0 / 3.0 * np.pi * r_all**3).sum())
    c = Container.for_porosity("cylinder", v_micro, porosity, aspect)
    pack = 1.0 - v_all / c.volume
    if pack < 0.3:
        raise ScenarioError(f"specimen.n_macro: {n_macro} macro-particles pack the cylinder to porosity {pack:.3f}, below the "
                            f"random close packing (~0.36) by far: use fewer macro-voids")
    mat = material or generation_material()
    sim = expand(rng, r_all, c, mat, grow_steps, initial_solid_fraction)
    settle = _settle(sim, tol_unbalanced, max_settle_steps)
    residual = float(np.nanmean(wall_normal_stresses(sim, c))) if sim.n_contacts else 0.0
    p = sim.particles
    keep = p.id < n_micro
    order = np.argsort(p.id[keep], kind="mergesort")
    pos = p.position[keep][order].copy()
    rad = p.radius[keep][order].copy()
    expansion = {"residual_stress_pa": residual, "coordination_number": sim.coordination(), "settle_steps": settle,
                 "unbalanced_force": unbalanced_force(sim)}
    rep = {"n_micro": int(n_micro), "n_macro": int(n_macro), "pack_porosity": float(pack),
           "residual_stress_pa": float(expansion["residual_stress_pa"]),
           "expansion_coordination": float(expansion["coordination_number"]), "settle_steps": int(expansion["settle_steps"]),
           "unbalanced_force": float(expansion["unbalanced_force"]),
           "height_m": float(c.size[2]), "diameter_m": float(c.size[0])}
    return BondedSpecimen(pos, rad, c, int(n_macro), rep)


def expand(rng, radius: np.ndarray, c: Container, mat: MaterialParams, grow_steps: int, initial_solid_fraction: float):
    """Potyondy & Cundall's radius expansion in the cylinder ``c``: non-overlapping
    random placement at radii reduced to the solid fraction ``initial_solid_fraction``,
    then a geometric growth over ``grow_steps`` steps (the lab's :class:`RadiusGrowth`),
    final radii set by particle id (the particle arrays are reordered during the run).
    The lab's ``prepare_expansion`` is not used because it resets the radii in the
    original order after the particles were reordered."""
    vs = float((4.0 / 3.0 * np.pi * radius**3).sum())
    phi_t = vs / c.volume
    phi0 = min(initial_solid_fraction, phi_t)
    shrink = (phi0 / phi_t) ** (1.0 / 3.0)
    r0 = radius * shrink
    half = c.radius / math.sqrt(2.0)
    mid = 0.5 * (c.lo + c.hi)
    lo = np.array([mid[0] - half, mid[1] - half, c.lo[2]])
    hi = np.array([mid[0] + half, mid[1] + half, c.hi[2]])
    pos = place_random(rng, r0, lo, hi)
    sim = make_simulation(pos, r0, c, mat, 0.3)
    rho = mat.density * mat.density_scaling
    sim.insert(RadiusGrowth((1.0 / shrink) ** (1.0 / grow_steps), grow_steps, rho), before="search")
    sim.run(grow_steps)
    sim.remove("radius_growth")
    _set_radii(sim, np.asarray(radius, float)[sim.particles.id].copy(), rho)
    sim.rebuild()
    return sim


def generate_largest_stress_free(rng_seed: int, n_micro: int, porosity: float, macro_diameter: float,
                                 residual_limit: float = 1e3, pack_porosity_start: float = 0.40, count_step: float = 0.1,
                                 max_trials: int = 8, **kw) -> BondedSpecimen:
    """Section 2.1's rule: the largest macro-void count whose expansion leaves a residual
    boundary stress below ``residual_limit`` [Pa] (counts tried downwards; each trial
    reseeded from ``rng_seed`` so the result is deterministic)."""
    n0 = macro_count_for_pack_porosity(n_micro, porosity, macro_diameter, pack_porosity_start,
                                       kw.get("d_min", D_MIN), kw.get("d_max", D_MAX))
    step = max(1, int(round(count_step * n0)))
    tried = []
    for t in range(max_trials):
        nm = max(0, n0 - t * step)
        try:
            spec = generate(np.random.default_rng(rng_seed), n_micro, porosity, macro_diameter, nm, **kw)
        except SimulationError:  # jammed so hard during growth that the overlap check fired
            tried.append((nm, math.inf))
            continue
        tried.append((nm, spec.report["residual_stress_pa"]))
        if abs(spec.report["residual_stress_pa"]) < residual_limit or nm == 0:
            spec.report["macro_count_trials"] = tried
            return spec
    raise ScenarioError(f"specimen: no macro-void count in {[t[0] for t in tried]} left a residual stress below "
                        f"{residual_limit} Pa (got {[round(t[1]) if math.isfinite(t[1]) else 'jammed' for t in tried]} Pa); "
                        f"lower pack_porosity_start")
