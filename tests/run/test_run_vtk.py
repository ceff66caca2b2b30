"""VTK output read back with meshio (an independent reader) and the standard XML parser."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import meshio
import numpy as np
import pytest

from grainpress.io.vtk import read_pvd, snapshot_to_vtk, vtu_files, write_pvd_indexes


def dem_snapshot(step=10, time=0.5, n=6, periodic=True, contacts=3):
    rng = np.random.default_rng(step)
    pos = rng.random((n, 3))
    pos[0], pos[1] = [0.05, 0.5, 0.5], [0.95, 0.5, 0.5]  # neighbours across the periodic x face
    p = {"position": pos, "radius": rng.random(n) * 0.1 + 0.01, "velocity": rng.standard_normal((n, 3)),
         "angular_velocity": rng.standard_normal((n, 3)), "force": rng.standard_normal((n, 3)),
         "torque": rng.standard_normal((n, 3)), "mass": rng.random(n), "material": np.arange(n, dtype=np.int64) % 2,
         "id": np.arange(n, dtype=np.int64) + 100}
    pairs = np.array([[0, 1], [2, 3], [4, 5]], dtype=np.int64)[:contacts]
    branch = pos[pairs[:, 1]] - pos[pairs[:, 0]]
    if periodic and contacts:
        branch[0] = [-0.1, 0.0, 0.0]  # the periodic image of 1 is at x = -0.05
    snap = {"kind": "dem", "time": time, "step": step, "particles": p,
            "contacts": {"pairs": pairs, "branch": branch, "force": rng.standard_normal((contacts, 3)),
                         "normal_force": rng.random(contacts), "overlap": rng.random(contacts) * 1e-3,
                         "sliding": np.array([True, False, True])[:contacts]},
            "walls": {"kind": np.array(["plane", "plane", "cylinder"]),
                      "point": np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.5, 0.5, 0.0]]),
                      "normal": np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [0.0, 0.0, 1.0]]),
                      "radius": np.array([0.0, 0.0, 0.6]), "force": rng.standard_normal((3, 3))},
            "bonds": {"pairs": np.array([[0, 1], [2, 4]], dtype=np.int64), "force": rng.standard_normal((2, 3)),
                      "moment": rng.standard_normal((2, 3)), "state": np.array([0, 2], dtype=np.int64),
                      "damage": np.array([0.0, 1.0])}}
    if periodic:
        snap["cell"] = {"size": np.ones(3), "origin": np.zeros(3)}
    return snap


def test_dem_snapshot_reads_back_with_meshio(tmp_path):
    snap = dem_snapshot()
    files = snapshot_to_vtk(snap, tmp_path)
    assert set(files) == {"particles", "contacts", "bonds", "walls", "cell"}
    p = snap["particles"]

    m = meshio.read(files["particles"])
    assert np.array_equal(m.points, p["position"])
    assert m.cells[0].type == "vertex" and len(m.cells[0].data) == 6
    for key in ("radius", "velocity", "angular_velocity", "force", "torque", "mass", "material", "id"):
        assert np.array_equal(m.point_data[key].reshape(p[key].shape), p[key]), key
    assert m.field_data["TimeValue"][0] == 0.5

    c = snap["contacts"]
    m = meshio.read(files["contacts"])
    assert m.cells[0].type == "line" and m.cells[0].data.shape == (3, 2)
    seg = m.points[m.cells[0].data]
    assert np.array_equal(seg[:, 0], p["position"][c["pairs"][:, 0]])
    # drawn along the branch vector: short across the periodic face, not across the box
    assert np.allclose(seg[:, 1] - seg[:, 0], c["branch"], rtol=0, atol=1e-15)
    assert np.array_equal(m.cell_data["force"][0], c["force"])
    assert np.array_equal(m.cell_data["normal_force"][0].ravel(), c["normal_force"])
    assert m.cell_data["sliding"][0].ravel().tolist() == [1, 0, 1]
    assert np.array_equal(m.cell_data["pairs"][0], c["pairs"])

    b = snap["bonds"]
    m = meshio.read(files["bonds"])
    seg = m.points[m.cells[0].data]
    # bond 0 joins particles at x = 0.05 and 0.95 of a unit periodic cell: minimum image -0.1
    assert np.allclose(seg[0, 1] - seg[0, 0], [-0.1, 0.0, 0.0], atol=1e-12)
    assert m.cell_data["state"][0].ravel().tolist() == [0, 2]
    assert np.array_equal(m.cell_data["moment"][0], b["moment"])

    m = meshio.read(files["walls"])
    assert m.cells[0].type == "quad"
    wall = m.cell_data["wall"][0].ravel()
    assert sorted(set(wall.tolist())) == [0, 1, 2] and (wall == 2).sum() == 48
    force = m.cell_data["force"][0]
    for w in range(3):
        assert np.array_equal(force[wall == w], np.repeat(snap["walls"]["force"][w][None], (wall == w).sum(), 0))
    quad0 = m.points[m.cells[0].data[wall == 0][0]]
    assert np.allclose(quad0[:, 2], 0.0)  # the plane z = 0
    cyl = m.points[np.unique(m.cells[0].data[wall == 2])]
    assert np.allclose(np.hypot(cyl[:, 0] - 0.5, cyl[:, 1] - 0.5), 0.6)  # on the cylinder r = 0.6

    m = meshio.read(files["cell"])
    assert m.cells[0].type == "hexahedron" and np.array_equal(m.points.max(axis=0), [1.0, 1.0, 1.0])


def test_no_contacts_and_no_walls(tmp_path):
    snap = dem_snapshot(contacts=0, periodic=False)
    del snap["walls"], snap["bonds"]
    files = snapshot_to_vtk(snap, tmp_path)
    assert set(files) == {"particles", "contacts"}
    m = meshio.read(files["particles"])
    assert len(m.points) == 6


def test_fem_mesh_with_stress(tmp_path):
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    tri = np.array([[0, 1, 2], [0, 2, 3]], dtype=np.int64)
    stress = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    snap = {"kind": "fem", "time": 1.5, "step": 3,
            "mesh": {"points": pts, "triangles": tri, "particle": np.array([0, 1], dtype=np.int64),
                     "point_data": {"displacement": pts * 0.1, "velocity": pts * 0.2},
                     "cell_data": {"stress": stress, "pressure": np.array([-1.0, -2.0])}},
            "walls": {"point": np.array([[0.0, 0.0], [0.0, 1.0]]), "normal": np.array([[0.0, 1.0], [0.0, -1.0]]),
                      "force": np.array([[0.0, 5.0], [0.0, -5.0]])},
            "cell": {"size": np.array([1.0, 1.0]), "origin": np.zeros(2)}}
    files = snapshot_to_vtk(snap, tmp_path)
    m = meshio.read(files["mesh"])
    assert m.cells[0].type == "triangle" and np.array_equal(m.cells[0].data, tri)
    assert np.array_equal(m.points[:, :2], pts) and np.all(m.points[:, 2] == 0)
    assert np.array_equal(m.cell_data["stress"][0], stress)  # xx, yy, xy kept
    assert np.array_equal(m.cell_data["particle"][0].ravel(), [0, 1])
    assert np.array_equal(m.point_data["displacement"][:, :2], pts * 0.1)
    assert np.all(m.point_data["displacement"][:, 2] == 0)
    text = files["mesh"].read_text()
    assert 'ComponentName0="xx"' in text and 'ComponentName2="xy"' in text
    m = meshio.read(files["walls"])
    assert m.cells[0].type == "line" and len(m.cells[0].data) == 2
    seg = m.points[m.cells[0].data]
    assert np.allclose(seg[0, :, 1], 0.0) and np.allclose(seg[1, :, 1], 1.0)
    assert np.array_equal(m.cell_data["force"][0][:, :2], snap["walls"]["force"])
    m = meshio.read(files["cell"])
    assert m.cells[0].type == "quad"


def test_pvd_time_index(tmp_path):
    for k, t in enumerate([0.0, 0.25, 0.5]):
        snapshot_to_vtk(dem_snapshot(step=10 * k, time=t), tmp_path)
    written = write_pvd_indexes(tmp_path)
    assert {p.name for p in written} == {"particles.pvd", "contacts.pvd", "bonds.pvd", "walls.pvd", "cell.pvd"}
    entries = read_pvd(tmp_path / "particles.pvd")
    assert [t for t, _ in entries] == [0.0, 0.25, 0.5]
    for t, f in entries:
        assert f.is_file() and meshio.read(f).field_data["TimeValue"][0] == t
    root = ET.parse(tmp_path / "contacts.pvd").getroot()
    assert root.get("type") == "Collection" and len(root.findall("./Collection/DataSet")) == 3
    assert [s for s, _ in vtu_files(tmp_path)["walls"]] == [0, 10, 20]


@pytest.mark.parametrize("kind", ["layer"])
def test_lumped_snapshot_writes_nothing(tmp_path, kind):
    assert snapshot_to_vtk({"kind": kind, "time": 0.0, "step": 0, "X": np.zeros(1)}, tmp_path) == {}
