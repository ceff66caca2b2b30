"""Down-scaled viscoelastic-lattice study (Selvaraju, Joshi & Karanjgaokar, JMPS 2024):
the scenario files and campaign, and the paper's qualitative findings on coarse meshes
(square cell 200 triangles, hexagonal cell 400 per disk; the full runs are in
validation/viscoelastic_lattices.md).  The cases are driven by ``run_case`` of
validation/viscoelastic_lattices_runs.py, the script that writes the validation tables."""

import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "validation"))

from viscoelastic_lattices_runs import analyse, run_case  # noqa: E402

from grainpress.analysis import viscoelastic as ve  # noqa: E402
from grainpress.campaign.sweep import load_campaign, plan_runs  # noqa: E402
from grainpress.scenario import load_scenario  # noqa: E402

SCEN = ROOT / "scenarios" / "viscoelastic"


def _sigma_phi(c, at):
    """Normalized force (eq. 5, nu(t) of eq. A.1) and phi/phi0 interpolated at Delta_bar = at."""
    nu = ve.poisson_ratio(c["time"], c["G0"], c["K0"], c["G_hat"], c["G_hat"], 0.55, c["tau_hat"])
    sig = ve.normalized_force(c["stress"], c["E0"], nu)
    return np.interp(at, c["strain"], sig), np.interp(at, c["strain"], c["porosity"] / c["porosity"][0])


@pytest.fixture(scope="module")
def square_runs():
    """Square cell, G0/Ginf = 85.5, loaded to Delta_bar = 0.2 in 2% steps (no unloading)."""
    runs = {}
    for th, rate in ((1.0, 0.03), (1.0, 0.3), (1.0, 1.0), (0.0, 0.03), (10.0, 0.03)):
        runs[th, rate] = run_case("square", 85.5, th, rate, n_triangles=200, strain_step=0.02, target_strain=0.2,
                                  unload=False)
        assert runs[th, rate]["status"] == "ok"
    return runs


def test_scenarios_and_campaign_parse_with_the_papers_moduli():
    """Both unit cells load; E0 = 2 G0 (1 + nu0) with G0 = 85.5 x 5.607 MPa (the reading in
    the scenario file); the campaign plans the whole grid, 5 x 5 materials x 3 rates x 2
    lattices = 150 distinct runs, with g1 = k1 = 1 - 1/G_hat and tau_k = tau_g / tau_hat; the
    random-packing campaign plans its 5 realizations x 3 materials."""
    for name in ("square_lattice", "hexagonal_lattice"):
        sc = load_scenario(SCEN / f"{name}.toml")
        assert sc.geometry.type == name and sc.geometry.diameter == 1e-3 and sc.contact.friction == 0.1
        assert sc.material.young == pytest.approx(2 * 85.5 * 5.607e6 * 1.4, rel=1e-6) and sc.material.poisson == 0.4
        assert sc.material.shear_prony == [(pytest.approx(1 - 1 / 85.5), 0.55)]
        # the reading that closes the pores (validation document, "Differences", item 1) and the
        # regularization the hexagonal cell needs at 0.3 1/s with it (same document, "Solver")
        assert sc.material.volumetric == "logarithmic" and sc.solver.regularization == 1e-3
    runs = plan_runs(load_campaign(SCEN / "lattice_grid.toml"))
    assert len(runs) == 150 and len({r["run_id"] for r in runs}) == 150
    seen = set()
    for r in runs:
        s = r["scenario"]
        g1, tau_g = s["material"]["shear_prony"][0]
        G_hat = round(1 / (1 - g1), 6)
        bulk = s["material"]["bulk_prony"]
        tau_hat = 0.0 if not bulk else round(tau_g / bulk[0][1], 6)
        assert tau_g == 0.55 and (not bulk or bulk[0][0] == pytest.approx(g1))
        assert s["material"]["volumetric"] == "logarithmic" and s["solver"]["regularization"] == 1e-3
        assert s["solver"]["load_step"] * s["loading"]["strain_rate"] == pytest.approx(0.01)
        seen.add((G_hat, tau_hat, s["loading"]["strain_rate"], s["geometry"]["type"]))
    assert seen == {(g, t, r, lat) for g in (1.5, 3.5, 11.5, 31.5, 85.5) for t in (0.0, 0.5, 1.0, 2.0, 10.0)
                    for r in (0.03, 0.3, 1.0) for lat in ("square_lattice", "hexagonal_lattice")}
    # the random packings of Fig. 1: seeds 0-4 (the realizations whose preparation the document
    # tabulates) x tau_hat 0, 1, 10 of the G_hat = 85.5 material, loading only
    runs = plan_runs(load_campaign(SCEN / "random_periodic_campaign.toml"))
    assert len({r["run_id"] for r in runs}) == 15
    seen = set()
    for r in runs:
        s = r["scenario"]
        assert s["geometry"]["type"] == "random_periodic" and not s["loading"]["unload"]
        bulk = s["material"]["bulk_prony"]
        seen.add((s["run"]["seed"], 0.0 if not bulk else round(0.55 / bulk[0][1], 6)))
    assert seen == {(k, t) for k in range(5) for t in (0.0, 1.0, 10.0)}


def test_initial_porosities():
    """Paper: phi0 = 0.2146 (square), 0.0931 (hexagonal).  The disks are inscribed polygons
    whose area falls short of the circle's by ~(2 pi / n_b)^2 / 6, so the scenario meshes
    (square 1000 triangles, hexagonal 600 per disk) are within 1e-3 of the paper's values
    and above them."""
    for name, ref in (("square_lattice", 0.2146), ("hexagonal_lattice", 0.0931)):
        s = load_scenario(SCEN / f"{name}.toml").build().system
        phi0 = 1 - s.packing_fraction()
        assert ref - 1e-4 < phi0 < ref + 1e-3, (name, phi0)


def test_stiffer_at_higher_strain_rate(square_runs):
    """Paper section 3.1: at a given tau_hat the response becomes stiffer with increasing
    strain rate.  The normalized force at Delta_bar = 0.1 and 0.2 rises by more than 5% from
    each rate to the next, a margin far above the solver's noise (Newton tolerance 1e-7; the
    mesh is the same for all rates).  Measured: x3.5 and x4.8 from 0.03 to 0.3, x1.18 and
    x1.45 from 0.3 to 1."""
    for at in (0.1, 0.2):
        s = [_sigma_phi(square_runs[1.0, r], at)[0] for r in (0.03, 0.3, 1.0)]
        assert s[0] > 0 and s[1] > 1.05 * s[0] and s[2] > 1.05 * s[1], (at, s)


def test_more_compliant_and_slower_compaction_with_larger_tau_hat(square_runs):
    """Paper sections 3.1-3.2 (Figs. 3, 7): at 0.03 1/s the response becomes more compliant
    and the porosity falls more slowly as tau_g/tau_k grows (0 -> 1 -> 10): force at
    Delta_bar = 0.2 lower by more than 10% per step, phi/phi0 higher by more than 0.02."""
    out = [_sigma_phi(square_runs[th, 0.03], 0.2) for th in (0.0, 1.0, 10.0)]
    (s0, p0), (s1, p1), (s10, p10) = out
    assert s1 < 0.9 * s0 and s10 < 0.9 * s1, out
    assert p1 > p0 + 0.02 and p10 > p1 + 0.02, out


def test_hexagonal_stiffer_and_faster_compaction_than_square(square_runs):
    """Paper section 5.1.2 (Fig. 10, G_hat = 85.5, 0.03 1/s): the hexagonal lattice is stiffer
    (normalized force at equal normalized displacement) and its porosity evolves faster
    (phi/phi0 lower) than the square one.  Checked at Delta_bar = 0.05, 0.1, 0.2 with a 20%
    margin on the force (measured: 1.5-1.8x)."""
    hexa = run_case("hexagonal", 85.5, 1.0, 0.03, n_triangles=400, strain_step=0.02, target_strain=0.2, unload=False)
    assert hexa["status"] == "ok"
    assert abs(hexa["porosity"][0] - 0.0931) < 2e-3  # coarse polygons: +1.3e-3 measured
    for at in (0.05, 0.1, 0.2):
        sh, ph = _sigma_phi(hexa, at)
        ss, ps = _sigma_phi(square_runs[1.0, 0.03], at)
        assert sh > 1.2 * ss and ph < ps, (at, sh, ss, ph, ps)


def test_two_regime_and_porosity_fits_to_pore_closure():
    """Square cell, 85.5, tau_hat = 1, 0.03 1/s, loaded to pore closure and unloaded: the
    energy ratio peaks above 1 inside the loading (section 3.1: at 0.03 1/s every curve has
    E_peak > 1), so eq. (6) has two regimes; its R^2 >= 0.97 and eq. (10)'s R^2 >= 0.99 (the
    paper's ~0.97 and ~0.99).  Unloading returns the cell to zero strain with the porosity
    recovering by more than half of phi0 (G_hat = 85.5: mostly viscoelastic recovery,
    section 5.4).

    With the scenario file's logarithmic volumetric form the porosity falls monotonically
    to the file's target (0.002, the paper's zero-porosity end of loading; measured 0.0010
    at Delta = 0.50 on this mesh) and the second regime stiffens, beta1 > 1 (section 3.1;
    measured 1.96, asserted > 1.2).  Both checks fail with the quadratic form U = K/2 (J-1)^2
    that the study used before (same mesh: the porosity stops at 0.044 phi0 = 0.0095 and turns
    back up, beta1 = 0.75; validation document, "Differences", items 1-2), so this test
    pins the reading that reproduces the paper."""
    c = run_case("square", 85.5, 1.0, 0.03, n_triangles=200, strain_step=0.02)
    assert c["status"] == "ok" and abs(c["strain"][-1]) < 1e-12
    r = analyse(c)
    assert r["E_peak"] > 1 and 0 < r["fit_threshold"] < r["strain_at_load_end"]
    assert r["fit_r2"] >= 0.97 and r["r2_porosity"] >= 0.99, r
    phi = c["porosity"][: c["i_load"] + 1]
    assert phi[-1] <= 0.002 and np.all(np.diff(phi) < 0), phi[-3:]
    assert r["fit_beta1"] > 1.2, r["fit_beta1"]
    assert r["phi_end_over_phi0"] - r["phi_min_over_phi0"] > 0.5
    assert r["recovery_viscoelastic"] > r["recovery_elastic"]


def test_normalized_response_does_not_depend_on_the_modulus_scale():
    """The reading of the grid's moduli (G0 fixed, Ginf = G0 / G_hat) versus the other
    (Ginf fixed at 5.607 MPa, G0 = G_hat Ginf) cannot matter for normalized results: the
    quasi-static solver has no inertia and the contact penalty scales with E.  A 10x softer
    material gives the same normalized force and porosity within 1e-6 (Newton tolerance)."""
    a = run_case("square", 3.5, 2.0, 0.3, n_triangles=200, strain_step=0.02, target_strain=0.1, unload=False)
    b = run_case("square", 3.5, 2.0, 0.3, n_triangles=200, strain_step=0.02, target_strain=0.1, unload=False,
                 overrides={"material.young": a["E0"] / 10})
    assert b["E0"] == pytest.approx(a["E0"] / 10)
    sa, sb = a["stress"] / a["E0"], b["stress"] / b["E0"]
    assert np.allclose(sa, sb, rtol=1e-6, atol=1e-9 * sa.max())
    assert np.allclose(a["porosity"], b["porosity"], atol=1e-8)


def test_sweep_output_is_tabulated_like_the_script_runs(tmp_path):
    """A two-run grid (square cell, 200 triangles, G_hat = 85.5, tau_hat = 1, 0.03 and 0.3 1/s,
    loading to Delta_bar = 0.15 in 1% steps) through ``grainpress sweep``: the tables of the
    validation script rebuilt from the run directories give the same normalized force and
    porosity as ``run_case`` with the same settings (the engine and the script take the same
    load steps: 1e-9 relative, round-off), and the trend count sees the rate stiffening."""
    from viscoelastic_lattices_runs import grid_report, sweep_tables

    from grainpress.campaign.sweep import campaign_from_dict, sweep

    spec = {"campaign": {"name": "mini-grid", "output": "out", "seed": 1},
            "base": str(SCEN / "square_lattice.toml"),
            "parameters": {"geometry.n_triangles": [200], "loading.target_strain": [0.15], "loading.unload": [False]},
            "points": [{"loading.strain_rate": r, "solver.load_step": 0.01 / r} for r in (0.03, 0.3)]}
    rows = sweep(campaign_from_dict(spec, root=tmp_path), workers=1)
    assert all(r["status"] == "complete" for r in rows)
    _, tab = sweep_tables(tmp_path / "out", "mini", fig_dir=tmp_path)
    assert (tmp_path / "viscoelastic_mini.json").exists() and len(tab) == 2
    for r in tab.values():
        ref = analyse(run_case("square", 85.5, 1.0, r["rate"], n_triangles=200, strain_step=0.01, target_strain=0.15,
                               unload=False))
        assert r["status"] == "ok", r["status"]
        for k in ("sigma_bar_at_0.1", "phi_over_phi0_at_0.1", "phi0", "E_peak"):
            assert r[k] == pytest.approx(ref[k], rel=1e-9), k
    assert "stiffer at the next higher rate (sigma_bar at 0.1): 1 of 1" in grid_report(tab, at=0.1)
