"""The FEM state as dataclasses: the checkpoint is derived from their fields and carries a
version; the facade and the engine share one state."""

import dataclasses

import numpy as np
import pytest

from grainpress.errors import ScenarioError
from grainpress.fem.state import FIELD_GROUP, STATE_VERSION, VERSION_KEY, FemState
from grainpress.scenario import parse_scenario

PLATES = """
kind = "fem"
[run]
threads = 1
[geometry]
type = "disk_between_plates"
diameter = 1.0e-3
n_triangles = 100
[material]
young = 1.0e6
poisson = 0.45
density = 1000.0
[contact]
friction = 0.3
wall_friction = 0.3
[solver]
damping = 4000.0
[loading]
wall_velocity = 0.2
target_strain = 0.05
unload = true
"""


def test_checkpoint_is_the_dataclass_fields_with_a_version():
    eng = parse_scenario(PLATES).build()
    eng.advance(200)
    st = eng.get_state()
    fields = {f.name for g in dataclasses.fields(FemState) for f in dataclasses.fields(getattr(eng.state, g.name))}
    assert fields == set(FIELD_GROUP)
    assert set(st) == fields | {VERSION_KEY, "stage", "curve"}
    assert st[VERSION_KEY] == STATE_VERSION
    assert isinstance(st["step"], int) and st["step"] == 200 and isinstance(st["time"], float)
    # the arrays are copies
    st["x"][:] = 0.0
    assert np.any(eng.state.kinematics.x != 0.0)
    # the facade reads and writes the engine's state
    assert eng.system.x is eng.state.kinematics.x and eng.system.step == 200


@pytest.mark.parametrize("version", [0, STATE_VERSION + 1, None])
def test_checkpoint_of_another_version_is_refused(version):
    a = parse_scenario(PLATES).build()
    a.advance(50)
    st = a.get_state()
    if version is None:
        del st[VERSION_KEY]  # written before the version number
    else:
        st[VERSION_KEY] = version
    b = parse_scenario(PLATES).build()
    with pytest.raises(ScenarioError, match="FEM state version") as err:
        b.set_state(st)
    if version in (0, None):
        assert "before the FEM state had a version" in str(err.value)
    assert b.step == 0  # nothing loaded


def test_checkpoint_missing_field_or_other_shape_is_refused():
    a = parse_scenario(PLATES).build()
    st = a.get_state()
    del st["Qd"]
    with pytest.raises(ScenarioError, match="missing FEM state fields.*Qd"):
        parse_scenario(PLATES).build().set_state(st)
    st = a.get_state()
    st["x"] = st["x"][:-1]
    with pytest.raises(ScenarioError, match="x has shape"):
        parse_scenario(PLATES).build().set_state(st)
