"""DEM cross-check of the loose-layer drop test (grainpress.layer.dem_drop)."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from grainpress.errors import ScenarioError
from grainpress.layer.dem_drop import (
    compare,
    dominant_frequency,
    pulse_analysis,
    restitution_to_beta,
    ringing_probe,
    run_dem_drop,
    run_lumped_drop,
)

REPO = Path(__file__).resolve().parents[2]


def test_restitution_to_beta_inverts_the_linear_law():
    """e = exp(-pi beta / sqrt(1 - beta^2)) of the linear spring-dashpot (dem.laws)."""
    for e in (0.1, 0.5, 0.9):
        b = restitution_to_beta(e)
        assert math.exp(-math.pi * b / math.sqrt(1 - b * b)) == pytest.approx(e, rel=1e-12)
    assert restitution_to_beta(1.0) == 0.0
    with pytest.raises(ScenarioError, match="restitution"):
        restitution_to_beta(0.0)


def test_lattice_column_is_an_elastic_rod():
    """A simple cubic stack (3 x 3 x 30) of touching spheres without damping, friction or
    gravity hits the wall at V0: each vertical chain is a 1D rod of wave speed
    c = d sqrt(k_c/m) (k_c the contact stiffness, the two body stiffnesses in series).
    Rod theory: the wall pressure is rho_b c V0 (rho_b = m/d^3) for the contact time
    2H/c (the release wave from the free top returns to the wall), after which the rod
    leaves at V0; 2H/c is half the period of the fixed-free quarter-wave mode f = c/(4H).
    Tolerances: contact time 3 % (30 layers: the discrete chain and the wall contact,
    which is twice as stiff as a grain contact, shift it by O(1/N); measured 1.3 % at 20
    layers, 0.9 % at 40), mean pressure 5 % (the ringing of the discrete chain about
    rho_b c V0; measured 3 % at 20 layers), rebound 0.9 V0 (energy left in the chain's
    internal vibration; measured 0.97 V0).  A wrong series convention of the stiffness
    (k_c = 2 k_body instead of k_body/2) would be a factor 2 off in c."""
    c, d, v0, nz = 20.0, 2e-3, 0.5, 30
    r = run_dem_drop(packing="lattice", lattice=(3, nz), diameter=d, wave_speed=c, restitution=1.0, friction=0.0,
                     gravity=0.0, impact_velocity=v0, duration=4 * nz * d / c, dt_safety=0.1)
    h = nz * d
    m_area = r.setup["mass_per_area"]
    pa = pulse_analysis(r.time, r.pressure)
    assert pa["n_pulses"] == 1
    t_contact = pa["duration"]
    assert t_contact == pytest.approx(2 * h / c, rel=0.03)
    assert 1.0 / (2.0 * t_contact) == pytest.approx(c / (4 * h), rel=0.03)  # quarter-wave frequency
    rho_b = m_area / h
    assert pa["impulse"] / t_contact == pytest.approx(rho_b * c * v0, rel=0.05)
    v_after = -r.deformation_rate[-1]
    assert 0.9 * v0 < v_after <= v0 * (1 + 1e-9)
    # momentum balance of the centroid: the bottom wall takes the whole change of momentum
    assert r.pressure.sum() * r.setup["dt"] == pytest.approx(m_area * (v0 + v_after), rel=1e-6)


def test_resting_lattice_column_rings_at_the_quarter_wave_frequency():
    """The same 3 x 3 x 30 stack settled on the bottom under gravity, then given 2 mm/s
    downwards without damping (ringing_probe): the weight keeps the contacts closed, so the
    column is a fixed-free elastic rod and the bottom pressure rings at the quarter-wave
    frequency f = c/(4H), c = d sqrt(k_c/m).  Tolerance 1 %: the fundamental of a chain of
    30 masses differs from the continuum by O(1/N^2) and the FFT peak is interpolated
    (measured 0.07 %); a rod with a wrong stiffness convention would be sqrt(2) off."""
    c, d, nz = 20.0, 2e-3, 30
    r = run_dem_drop(packing="lattice", lattice=(3, nz), diameter=d, wave_speed=c, restitution=0.3, friction=0.0,
                     gravity=9.81, impact_velocity=1e-6, duration=0.05)
    pr = ringing_probe(r, probe_velocity=0.002, duration=0.05)
    assert pr["frequency"] == pytest.approx(c / (4 * pr["column_height"]), rel=0.01)
    assert pr["pressure"].min() > 0  # contacts with the bottom never opened: linear response
    assert pr["wave_speed_ratio"] == pytest.approx(1.0, rel=0.01)


def _small_random(**kw):
    base = dict(material="corundum_0_40", height=0.096, porosity=0.62, impact_velocity=0.767, n_particles=300,
                width=5.0, duration=0.06, seed=3)
    base.update(kw)
    return run_dem_drop(**base)


def test_random_loose_column_momentum_balance_and_compaction():
    """300 spheres at the paper's eps0 = 0.62 (tau0 = 0.38, an unjammed fill for spheres)
    dropped at V0 = 0.767 m/s with gravity: with frictionless side walls the bottom is the
    only wall that takes vertical force, so sum(P dt) = M (V0 + v_c(T)) + M g T (to 1e-6:
    leapfrog makes this exact up to the first-sample convention).  The column must compact
    to a jammed skeleton and stop: bulk density from the highest grain top between 0.47 and
    0.66 (random close packing 0.64 plus the overlaps under the impact; the lower bound is
    random loose packing 0.55 less ~0.08 for a vessel only 5 grains wide, whose wall
    layering and protruding top grain lower the apparent density: this run gives 0.497,
    the 2000-grain validation runs 0.536-0.547; a column that did not compact stays at
    0.38) (the compaction stops the grains
    inelastically: rebound below 0.3 V0 while e = 0.5 per binary collision)."""
    r = _small_random()
    s = r.setup
    m_area, g, v0 = s["mass_per_area"], s["gravity"], s["impact_velocity"]
    assert s["solid_fraction"] == pytest.approx(0.38, rel=1e-9)
    assert m_area == pytest.approx(3900 * 0.38 * s["height"], rel=1e-9)
    t_end = s["steps"] * s["dt"]
    v_end = -r.deformation_rate[-1]
    assert r.pressure.sum() * s["dt"] == pytest.approx(m_area * (v0 + v_end) + m_area * g * t_end, rel=1e-6)
    top = r.top[np.isfinite(r.top)]
    tau_end = s["mass"] / (s["area"] * top[-1]) / 3900.0
    assert 0.47 < tau_end < 0.66
    ana = pulse_analysis(r.time, r.pressure - m_area * g, smooth=2 * s["diameter"] / v0, min_gap=2 * s["diameter"] / v0)
    i = np.searchsorted(r.time, ana["start"] + ana["duration"])
    v_after = -r.deformation_rate[min(i, r.time.size - 1)]
    assert abs(v_after) < 0.3 * v0
    # first-pulse impulse = the centroid's momentum change M V0 (1 + e), e = v_after / V0:
    # 2 % for the smoothing window, which shifts the pulse edges by up to half a window
    assert ana["impulse"] == pytest.approx(m_area * v0 * (1 + v_after / v0), rel=0.02)


def test_side_wall_friction_takes_part_of_the_momentum():
    """With friction on the side walls the vessel's walls decelerate the fill too, so the
    bottom receives less than the momentum change: sum(P dt) < M (V0 + v_c(T)) + M g T by
    more than 5 % (measured: the bottom takes 68 %).  A check that the frictionless
    default is what makes the bottom the only load path, and that the recorded force is
    the bottom's alone."""
    r = _small_random(wall_friction=0.5, duration=0.04)
    s = r.setup
    m_area = s["mass_per_area"]
    t_end = s["steps"] * s["dt"]
    balance = m_area * (s["impact_velocity"] - r.deformation_rate[-1]) + m_area * s["gravity"] * t_end
    assert r.pressure.sum() * s["dt"] < 0.95 * balance


def test_pulse_analysis_recovers_the_lumped_period():
    """The pulse analysis used on both signals gives, on the lumped series, the model's
    own period (step between its first two compression maxima) to 2 samples, and the FFT
    frequency after the first pulse within one frequency bin of 1/period."""
    lum = run_lumped_drop("corundum_0_40", 0.096, 0.62, 0.767, duration=0.2, samples=20001)
    ev, sol = lum["series"], lum["solution"]
    pa = pulse_analysis(ev["time"], ev["total_pressure"])
    dt = ev["time"][1] - ev["time"][0]
    assert pa["period"] == pytest.approx(sol.measured_period, abs=2 * dt)
    end = pa["start"] + pa["duration"]
    f = dominant_frequency(ev["time"], ev["total_pressure"], end)
    assert f == pytest.approx(1.0 / sol.measured_period, abs=1.0 / (ev["time"][-1] - end))
    # impulse of the first pulse: the centroid's momentum change M (V0 - X'(t_end))
    i = np.searchsorted(ev["time"], end)
    m = lum["params"].mass_per_area
    assert pa["impulse"] == pytest.approx(m * (0.767 - ev["deformation_rate"][i]), rel=0.01)


def test_compare_small_column():
    """compare() runs both models on the same material, H0, V0, tau0: same mass per area
    (so the same momentum), the lumped part is run_lumped_drop's, and the DEM numbers are
    finite and physical (peak above the weight, duration inside the record)."""
    out = compare(porosity=0.62, duration=0.06, n_particles=300, width=5.0, seed=3)
    d, lum = out["dem"], out["lumped"]
    assert d["momentum_per_area"] == pytest.approx(lum["momentum_per_area"], rel=1e-9)
    ref = run_lumped_drop("corundum_0_40", 0.096, 0.62, 0.767, duration=0.06)
    assert lum["measured_period"] == ref["solution"].measured_period
    assert lum["peak_pressure"] == pytest.approx(float(ref["series"]["total_pressure"].max()), rel=1e-3)
    assert d["peak_pressure"] > d["weight_pressure"]
    assert 0.0 < d["pulse_duration"] < 0.06
    assert d["setup"]["n_particles"] == 300


def test_bad_inputs_name_the_field():
    with pytest.raises(ScenarioError, match="porosity"):
        run_dem_drop(porosity=1.2)
    with pytest.raises(ScenarioError, match="packing"):
        run_dem_drop(packing="hexagonal")
    with pytest.raises(ScenarioError, match="material"):
        run_dem_drop(material="sand")
    with pytest.raises(ScenarioError, match="lattice"):
        run_dem_drop(packing="lattice")
    with pytest.raises(ScenarioError, match="width"):
        run_dem_drop(width=1.0)
    with pytest.raises(ScenarioError, match="pulse_analysis"):
        pulse_analysis(np.arange(5.0), np.ones(4))


@pytest.mark.slow
def test_validation_numbers_are_reproduced():
    """The numbers of validation/loose_layer.md (DEM section) come out of
    validation/loose_layer_dem.py: rerun its first case (tau0 = 0.38, c_chain = 5 a,
    seed 1) and compare with the stored JSON.  The lumped numbers must agree to 1e-6.  The
    DEM is deterministic for a seed, but a granular column is chaotic: any change of
    round-off in the DEM kernels (which are being optimised) gives another grain-scale
    history, so the DEM numbers are compared within the spread the validation measured
    between two packings (seeds 1 and 2): duration, impulse and the probe frequency 10 %
    (measured at most 7 %), the peak 35 % (measured 30 %)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("loose_layer_dem", REPO / "validation" / "loose_layer_dem.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    stored = json.loads((REPO / "validation" / "figures" / "loose_layer_dem.json").read_text())
    case = stored["cases"][0]
    out = mod.run_case(case["porosity"], case["wave_speed_factor"], seed=case["seed"])
    assert out["dem"]["setup"]["diameter"] == pytest.approx(case["dem"]["setup"]["diameter"], rel=1e-12)
    for key in ("pulse_duration", "pulse_impulse"):
        assert out["dem"][key] == pytest.approx(case["dem"][key], rel=0.10), key
    assert out["dem"]["probe"]["frequency"] == pytest.approx(case["dem"]["probe"]["frequency"], rel=0.10)
    assert out["dem"]["peak_pressure"] == pytest.approx(case["dem"]["peak_pressure"], rel=0.35)
    for key in ("peak_pressure", "pulse_duration", "measured_period", "peak_skeleton_pressure"):
        assert out["lumped"][key] == pytest.approx(case["lumped"][key], rel=1e-6), key
