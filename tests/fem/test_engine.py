"""The fem scenario and FemEngine: validation, Engine protocol, exact restart, figures."""

import numpy as np
import pytest

from grainpress.engine import Engine
from grainpress.errors import ScenarioError
from grainpress.scenario import parse_scenario, scenario_from_dict

BOX = """
kind = "fem"
[run]
seed = 4
threads = 1
[geometry]
type = "box"
n_particles = 6
d_min = 0.01
d_max = 0.012
packing_fraction = 0.6
n_triangles = 40
[material]
young = 1e6
poisson = 0.45
density = 1000.0
[contact]
friction = 0.3
penalty = 3.0
[solver]
damping = 100.0
target_dt = 5e-6
[loading]
wall_velocity = 1.0
target_packing_fraction = 0.7
unload = true
"""

CELL = """
kind = "fem"
[run]
threads = 1
[geometry]
type = "square_lattice"
diameter = 1e-3
n_triangles = 200
[material]
model = "abaqus"
young = 1.337e9
poisson = 0.4
density = 1200.0
shear_prony = [[0.988, 0.55]]
bulk_prony = [[0.988, 0.55]]
[contact]
friction = 0.1
[solver]
type = "implicit"
load_step = 0.5
[loading]
strain_rate = 0.03
target_strain = 0.12
unload = true
"""


def _run_all(engine, chunk=1000):
    while not engine.finished:
        engine.advance(chunk)
    return engine


def test_scenario_validation_names_the_field():
    with pytest.raises(ScenarioError, match="material.poisson"):
        parse_scenario(CELL.replace("poisson = 0.4", "poisson = 0.5"))
    with pytest.raises(ScenarioError, match="geometry.colour"):
        parse_scenario(CELL.replace('type = "square_lattice"', 'type = "square_lattice"\ncolour = 1'))
    with pytest.raises(ScenarioError, match="d_min"):
        scenario_from_dict({"kind": "fem", "geometry": {"d_min": 0.02, "d_max": 0.01}})
    with pytest.raises(ScenarioError, match="abaqus"):
        parse_scenario(CELL.replace('model = "abaqus"', 'model = "neohookean"')).build()


def test_box_engine_loads_unloads_and_restarts_bitwise(tmp_path):
    sc = parse_scenario(BOX)
    a = sc.build()
    assert isinstance(a, Engine)
    a.advance(300)
    state = a.get_state()
    b = sc.build()
    b.set_state(state)
    a.advance(400)
    b.advance(400)
    sa, sb = a.get_state(), b.get_state()
    for k in sa:
        if isinstance(sa[k], np.ndarray):
            assert np.array_equal(sa[k], sb[k]), k
        else:
            assert sa[k] == sb[k], k
    assert a.record() == b.record()
    _run_all(a)
    rows = a.record()
    assert a.finished and rows["stage"] == 2.0
    snap = a.snapshot()
    assert snap["kind"] == "fem" and snap["mesh"]["cell_data"]["stress"].shape == (snap["mesh"]["triangles"].shape[0], 3)
    assert snap["walls"]["force"].shape == (4, 2)
    assert snap["particles"]["area"].shape == (6,)
    summ = a.summary()
    # the box reached the target packing fraction before unloading
    assert summ["max_stress"] > 0
    curve = np.array(a._curve)
    assert curve[:, 0].max() >= 0.7
    assert abs(summ["energy_balance_error"]) < 0.01 * summ["energy_external"]
    figs = a.figures(tmp_path)
    assert figs and figs[0].stat().st_size > 1000
    import meshio

    from grainpress.io.vtk import snapshot_to_vtk
    back = meshio.read(snapshot_to_vtk(snap, tmp_path / "vtk")["mesh"])
    assert np.allclose(back.points[:, :2], snap["mesh"]["points"])
    assert np.allclose(back.cell_data["stress"][0], snap["mesh"]["cell_data"]["stress"])


def test_viscoelastic_cell_engine_implicit():
    eng = _run_all(parse_scenario(CELL).build())
    curve = np.array(eng._curve)
    s = eng.system
    assert s.cell_strain() <= 1e-12 and eng.finished
    # porosity starts at 1 - pi/4 up to the inscribed polygon's area deficit
    nb = s.mesh.boundary_ptr[1]
    assert abs((1 - curve[0, 0]) - (1 - 0.125 * nb * np.sin(2 * np.pi / nb))) < 1e-12
    assert abs((1 - curve[0, 0]) - (1 - np.pi / 4)) < 2.5e-3
    assert curve[:, 1].max() > 0
    e = s.energies()
    # 3%: trapezoidal work sums over coarse 0.5 s load steps (strain 0.015 per step) of a
    # strongly viscous response through contact opening; finer steps reach 1% (other test)
    assert e["viscous"] > 0 and abs(e["balance_error"]) < 0.03 * e["external"]
