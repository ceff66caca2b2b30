"""The ``layer`` scenario: validation messages, the engine contract, exact continuation, the runner."""

import math

import numpy as np
import pytest

from grainpress.engine import Engine
from grainpress.errors import GrainpressError, ScenarioError, SimulationError
from grainpress.scenario import load_scenario, scenario_from_dict

from layer_helpers import SCENARIOS

BASE = {
    "kind": "layer",
    "run": {"name": "t", "output": {"record_every": 1}},
    "material": {"name": "ash", "relaxation_time": 2e-4},
    "layer": {"height": 0.1, "porosity": 0.6},
    "drop": {"height": 0.03},
    "simulation": {"duration": 0.05},
}


def _with(**tables):
    data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in BASE.items()}
    for table, values in tables.items():
        if values is None:
            data.pop(table, None)
        else:
            data[table] = {**data.get(table, {}), **values}
    return data


def _build(data):
    return scenario_from_dict(data).build()


@pytest.mark.parametrize(
    "fname,mode",
    [("fig2a_single_collision", "single_collision"), ("fig2b_multiple_collisions", "multiple_collisions"),
     ("fig2c_primarily_impact", "primarily_impact")],
)
def test_fig2_scenario_files_give_their_mode(fname, mode):
    engine = load_scenario(SCENARIOS / f"{fname}.toml").build()
    assert engine.solution.mode == mode
    assert engine.summary()["mode"] == mode


def test_drop_height_gives_v0():
    e = _build(BASE)
    assert e.params.impact_velocity == pytest.approx(math.sqrt(2 * 9.81 * 0.03), rel=1e-14)


@pytest.mark.parametrize(
    "tables,pattern",
    [
        ({"layer": {"porosity": 1.2}}, r"layer.porosity: Input should be less than 1"),
        ({"layer": {"porosity": 0.3}}, r"layer.porosity: .* must lie in \[tau_min, tau_max\]"),
        ({"material": {"porosity_cr": 0.58}}, r"tau_min < tau_b < tau_cr < tau_max"),
        ({"material": {"name": "sand"}}, r"material.name: unknown material 'sand'"),
        ({"drop": {"velocity": 1.0}}, r"exactly one of drop.height \[m\] or drop.velocity"),
        ({"layer": {"heigth": 0.1}}, r"layer.heigth: unknown key"),
        ({"material": {"relaxation_time": 0.5}}, r"^material.relaxation_time: .* overdamped"),
        ({"model": {"alpha12": "initial"}}, r"model.alpha12: 'initial' .* needs tau_b < 1 - layer.porosity < tau_cr"),
        ({"model": {"alpha12": -3.0}}, r"model.alpha12"),
        ({"simulation": {"sample_interval": 1e-12}}, r"simulation.sample_interval: .* at most 1e7"),
    ],
)
def test_impossible_scenarios_are_refused_with_the_field_named(tables, pattern):
    with pytest.raises(ScenarioError, match=pattern):
        _build(_with(**tables))


def test_user_material_needs_every_field():
    data = _with()
    data["material"] = {"particle_density": 2500.0, "alpha1": 0.1}
    with pytest.raises(ScenarioError, match=r"material.particle_diameter, material.porosity_loose"):
        _build(data)
    data["material"] = {"particle_density": 2500.0, "particle_diameter": 10e-6, "porosity_loose": 0.62,
                        "porosity_b": 0.58, "porosity_cr": 0.54, "porosity_dense": 0.45, "alpha1": 0.15,
                        "alpha2": 100.0}
    e = _build(data)
    assert e.params.tau_b == pytest.approx(0.42) and e.params.alpha2 == 100.0


def test_engine_protocol_and_records():
    e = _build(BASE)
    assert isinstance(e, Engine) and e.kind == "layer"
    row0 = e.record()
    assert set(row0) == set(e.RECORD_KEYS) and row0["time"] == 0.0 and row0["deformation"] == 0.0
    assert row0["deformation_rate"] == pytest.approx(e.params.impact_velocity, rel=1e-14)
    total = 0
    while not e.finished:
        total += e.advance(97)
    assert total == e.total_steps == e.step
    assert e.time == pytest.approx(e.solution.end_time, rel=1e-12)
    assert e.advance(10) == 0
    snap = e.snapshot()
    assert snap["kind"] == "layer" and snap["step"] == e.step and snap["layer"]["deformation"].shape == (1,)
    s = e.summary()
    assert all(isinstance(v, (int, float, str)) for v in s.values())


def test_state_gives_bitwise_identical_continuation():
    a = _build(BASE)
    a.advance(123)
    state = a.get_state()
    b = _build(BASE)
    b.set_state(state)
    rows_a, rows_b = [], []
    while not a.finished:
        a.advance(7)
        b.advance(7)
        rows_a.append(a.record())
        rows_b.append(b.record())
    assert rows_a == rows_b and b.finished


def test_state_of_another_scenario_is_refused():
    state = _build(BASE).get_state()
    other = _build(_with(drop={"height": 0.05}))
    with pytest.raises(SimulationError, match="different scenario"):
        other.set_state(state)


def test_runner_writes_series_and_figures(tmp_path):
    from grainpress.runner import run

    result = run(load_scenario(SCENARIOS / "fig2c_primarily_impact.toml"), tmp_path / "run")
    assert result.status == "complete"
    run_dir = tmp_path / "run"
    assert (run_dir / "loose_layer_drop_test.png").stat().st_size > 10_000
    lines = (run_dir / "series.csv").read_text().splitlines()
    header = lines[0].split(",")
    for key in ("deformation", "deformation_rate", "total_pressure", "gas_pressure", "skeleton_pressure"):
        assert key in header
    engine = load_scenario(SCENARIOS / "fig2c_primarily_impact.toml").build()
    assert len(lines) - 1 == engine.total_steps + 1  # one row per output sample
    col = header.index("total_pressure")
    written = np.array([float(line.split(",")[col]) for line in lines[1:]])
    assert np.allclose(written, engine.series["total_pressure"], rtol=1e-12, atol=0)  # CSV keeps full precision


def test_errors_are_grainpress_errors():
    with pytest.raises(GrainpressError):
        _build(_with(layer={"porosity": 0.0}))
