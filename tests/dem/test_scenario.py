"""The ``dem`` scenario model and DemEngine (the Engine contract)."""

import json
from pathlib import Path

import numpy as np
import pytest

from grainpress.engine import Engine
from grainpress.errors import ScenarioError
from grainpress.scenario import parse_scenario, scenario_from_dict


def _small(**over):
    d = {"kind": "dem", "particles": {"count": 200, "radius": 1e-3, "radius_max": 1.4e-3},
         "domain": {"hi": [0.015, 0.015, 0.04]}, "material": {"kn": 5e3, "beta_n": 0.3, "friction": 0.5},
         "end": {"duration": 0.02}}
    d.update(over)
    return scenario_from_dict(d)


def test_deposition_example_is_a_dem_deposition():
    path = Path(__file__).resolve().parents[2] / "scenarios" / "dem" / "deposition.toml"
    sc = parse_scenario(path.read_text(), path.name)
    assert sc.kind == "dem" and sc.particles.count == 2000 and sc.integration.gravity[2] < 0
    eng = sc.build()
    assert isinstance(eng, Engine)
    assert eng.sim.particles.n == 2000 and eng.sim.dt < eng.sim.critical_dt


@pytest.mark.parametrize("bad, where", [
    ({"particles": {"count": 0}}, "particles.count"),
    ({"particles": {"colour": 1}}, "particles.colour: unknown key"),
    ({"material": {"law": "hooke"}}, "material.law"),
    ({"material": {"law": "hertz"}}, "young"),
    ({"material": {"beta_n": 1.0}}, "material.beta_n"),
    ({"domain": {"lo": [0, 0, 0], "hi": [0.1, -1, 0.1]}}, "hi must exceed lo"),
    ({"domain": {"velocity_gradient": [1, 0, 0]}}, "periodic"),
    ({"end": {"duration": None}}, "duration"),
    ({"integration": {"dt_safety": 2}}, "integration.dt_safety"),
])
def test_invalid_fields_are_named(bad, where):
    with pytest.raises(ScenarioError, match=where.replace("(", r"\(")):
        _small(**bad)


def test_impossible_setups_refused_at_build():
    with pytest.raises(ScenarioError, match="could be placed"):
        _small(particles={"count": 5000, "radius": 1e-3, "radius_max": 1.4e-3}).build()
    with pytest.raises(ScenarioError, match="critical time step"):
        _small(integration={"dt": 1e-2}).build()


def test_engine_contract_snapshot_layout():
    eng = _small(end={"duration": 0.1}).build()
    eng.advance(10**9)
    assert eng.finished and eng.time == pytest.approx(0.1, abs=eng.sim.dt)
    assert eng.advance(10) == 0
    row = eng.record()
    assert {"kinetic_energy", "packing_fraction", "coordination_number", "energy_balance", "wall_z-_fz"} <= row.keys()
    snap = eng.snapshot()
    n = eng.sim.particles.n
    assert snap["kind"] == "dem" and snap["step"] == eng.step
    P = snap["particles"]
    for k, shape in {"position": (n, 3), "radius": (n,), "velocity": (n, 3), "angular_velocity": (n, 3), "force": (n, 3),
                     "torque": (n, 3), "mass": (n,), "material": (n,), "id": (n,)}.items():
        assert P[k].shape == shape, k
    assert P["material"].dtype == np.int64 and P["id"].dtype == np.int64
    C = snap["contacts"]
    m = C["pairs"].shape[0]
    assert m > 0 and C["pairs"].dtype == np.int64
    assert C["branch"].shape == (m, 3) and C["force"].shape == (m, 3) and C["sliding"].dtype == np.bool_
    assert np.all(C["normal_force"] >= 0) or np.all(C["overlap"] > 0)
    # branch from pairs[:,0] to pairs[:,1]
    d = P["position"][C["pairs"][:, 1]] - P["position"][C["pairs"][:, 0]]
    np.testing.assert_allclose(C["branch"], d, rtol=1e-12, atol=1e-15)
    W = snap["walls"]
    assert W["kind"].tolist() == ["plane"] * 6 and W["force"].shape == (6, 3)
    s = eng.summary()
    assert s["n_particles"] == n and s["steps"] == eng.step


def test_figures_are_drawn_by_report_from_the_run_directory(tmp_path):
    """The engine draws nothing: report/ draws packing_fraction.png and kinetic_energy.png
    from series.h5, and draws them again, the same, from the run directory alone."""
    from grainpress.report.protocol_figures import draw_protocol_figures
    from grainpress.runner import run

    d = {"kind": "dem", "run": {"name": "figs", "output": {"record_every": 50}},
         "particles": {"count": 200, "radius": 1e-3, "radius_max": 1.4e-3},
         "domain": {"hi": [0.015, 0.015, 0.04]}, "material": {"kn": 5e3, "beta_n": 0.3, "friction": 0.5},
         "end": {"duration": 0.02}}
    assert not hasattr(_small().build(), "figures")
    res = run(d, tmp_path / "r", progress=False)
    md = json.loads((tmp_path / "r" / "metadata.json").read_text())
    assert res.status == "complete" and md["figures"] == ["packing_fraction.png", "kinetic_energy.png"]
    first = {name: (tmp_path / "r" / name).read_bytes() for name in md["figures"]}
    assert all(len(b) > 1000 for b in first.values())
    for name in first:
        (tmp_path / "r" / name).unlink()
    again = draw_protocol_figures(tmp_path / "r")
    assert {p.name: p.read_bytes() for p in again} == first


def test_kinetic_energy_end_condition_independent_of_chunking():
    """The kinetic-energy test runs at multiples of end.check_every, so advancing in
    different chunks ends on the same step."""
    over = {"end": {"duration": 0.5, "kinetic_energy": 1e-6, "min_time": 0.01, "check_every": 50}}
    a = _small(**over).build()
    while not a.finished:
        a.advance(333)
    b = _small(**over).build()
    while not b.finished:
        b.advance(1000)
    assert a.step == b.step and a.step % 50 == 0 and a.time < 0.5
    assert np.array_equal(a.sim.particles.position, b.sim.particles.position)


def test_particles_from_xyzr_file_and_periodic_cell(tmp_path):
    rng = np.random.default_rng(0)
    g = (np.arange(4) + 0.5) * 2.5e-3
    pos = np.array(np.meshgrid(g, g, g, indexing="ij")).reshape(3, -1).T
    f = tmp_path / "pack.xyzr"
    np.savetxt(f, np.column_stack([pos, np.full(len(pos), 1e-3)]))
    sc = scenario_from_dict({"kind": "dem", "particles": {"file": str(f)}, "domain": {"hi": [0.01] * 3, "periodic": [True] * 3,
                             "velocity_gradient": [-1.0, -1.0, -1.0]}, "integration": {"gravity": [0, 0, 0]},
                             "end": {"duration": 1e-3}})
    eng = sc.build()
    assert eng.sim.particles.n == 64 and eng.sim.walls == []
    eng.advance(10**6)
    row = eng.record()
    assert row["cell_size_x"] == pytest.approx(0.01 * (1 - eng.sim.dt) ** eng.step, rel=1e-9)
    assert "snap" not in row
    assert eng.snapshot()["cell"]["size"].shape == (3,)
    with pytest.raises(ScenarioError, match="does not exist"):
        scenario_from_dict({"kind": "dem", "particles": {"file": str(tmp_path / "nope")}}).build()
