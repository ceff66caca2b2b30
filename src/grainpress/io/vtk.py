"""VTK XML files for ParaView: one ``.vtu`` per data family and snapshot, plus one
``.pvd`` time index per family.

Written by hand (the format is small and documented in "VTK File Formats", Kitware):
``UnstructuredGrid`` pieces, inline base64 binary data with a UInt64 byte-count
header, little-endian.  The tests read every file back with meshio, an independent
reader.

Families written from a snapshot (layout in :mod:`grainpress.engine`):

DEM
    ``particles``: one VTK_VERTEX per particle; point data ``radius``, ``velocity``,
    ``angular_velocity``, ``force``, ``torque``, ``mass``, ``material``, ``id`` (whatever
    the snapshot has).  In ParaView: Glyph filter, sphere, scale by ``radius``.
    ``contacts``: one VTK_LINE per contact from the centre of ``pairs[:,0]`` to that centre
    plus ``branch`` (so a contact across a periodic boundary is drawn short, not across
    the box); cell data ``force``, ``normal_force``, ``overlap``, ``sliding``, ``pairs``.
    ``bonds``: one VTK_LINE per bond (minimum-image across a periodic cell); cell data
    ``force``, ``moment``, ``state``, ``damage``, ``pairs``.
    ``walls``: planes as VTK_QUAD squares covering the particles' bounding box, cylinders
    as rings of quads; cell data ``force`` (the wall's resultant), ``wall`` (its index).
    ``cell``: the periodic cell as one VTK_HEXAHEDRON.
FEM (2D, written in the z = 0 plane)
    ``mesh``: VTK_TRIANGLE cells; every ``point_data`` array (2-vectors padded with a zero
    z component) and every ``cell_data`` array (``stress`` keeps its three components
    xx, yy, xy, named in the file), and ``particle``.
    ``walls``: VTK_LINE segments along each wall across the mesh's bounding box.
    ``cell``: the periodic cell as one VTK_QUAD.

The loose layer is lumped: it has no VTK output.
"""

from __future__ import annotations

import base64
import re
from pathlib import Path
from typing import Any
from xml.sax.saxutils import quoteattr

import numpy as np

from .atomic import atomic_path

VTK_VERTEX, VTK_LINE, VTK_TRIANGLE, VTK_QUAD, VTK_HEXAHEDRON = 1, 3, 5, 9, 12
_TYPES = {
    np.dtype("float64"): "Float64", np.dtype("float32"): "Float32",
    np.dtype("int64"): "Int64", np.dtype("int32"): "Int32", np.dtype("int16"): "Int16",
    np.dtype("int8"): "Int8", np.dtype("uint64"): "UInt64", np.dtype("uint32"): "UInt32",
    np.dtype("uint16"): "UInt16", np.dtype("uint8"): "UInt8",
}
_COMPONENT_NAMES = {"stress": ("xx", "yy", "xy"), "strain": ("xx", "yy", "xy")}
_NAME = re.compile(r"^([a-z_]+)_(\d{12})\.vtu$")
_TIME = re.compile(rb'Name="TimeValue"[^>]*>\s*([^<\s]+)\s*<')


def _prepare(arr: Any) -> np.ndarray:
    a = np.asarray(arr)
    if a.dtype == np.bool_:
        a = a.astype(np.uint8)
    if a.dtype not in _TYPES:
        a = a.astype(np.float64 if a.dtype.kind == "f" else np.int64)
    return np.ascontiguousarray(a, dtype=a.dtype.newbyteorder("<"))


def _data_array(name: str | None, arr: Any, components: int | None = None) -> str:
    a = _prepare(arr)
    if components is None:
        components = 1 if a.ndim == 1 else int(np.prod(a.shape[1:]))
    raw = a.tobytes()
    payload = base64.b64encode(np.uint64(len(raw)).tobytes() + raw).decode("ascii")
    attrs = f'type="{_TYPES[a.dtype.newbyteorder("=")]}"'
    if name is not None:
        attrs += f" Name={quoteattr(name)}"
    attrs += f' NumberOfComponents="{components}"'
    for i, cname in enumerate(_COMPONENT_NAMES.get(name or "", ())[:components] if components > 1 else ()):
        attrs += f' ComponentName{i}="{cname}"'
    return f'<DataArray {attrs} format="binary">{payload}</DataArray>'


def _as3(a: Any) -> np.ndarray:
    """(n,) -> (n,) ; (n,2) -> (n,3) with z = 0 ; (n,3) unchanged."""
    a = np.asarray(a)
    if a.ndim == 2 and a.shape[1] == 2:
        return np.hstack([a, np.zeros((a.shape[0], 1), dtype=a.dtype)])
    return a


def write_vtu(path: str | Path, points: np.ndarray, cells: np.ndarray, cell_type: int,
              point_data: dict[str, np.ndarray] | None = None,
              cell_data: dict[str, np.ndarray] | None = None, time: float | None = None) -> Path:
    """Write one unstructured grid whose cells all have one type.

    ``points`` (n,3) or (n,2); ``cells`` (m, k) int point indices, k points per cell.
    """
    points = _as3(np.asarray(points, dtype=np.float64)).reshape(-1, 3)
    cells = np.asarray(cells, dtype=np.int64)
    m = cells.shape[0]
    k = cells.shape[1] if cells.ndim == 2 else 1
    parts = ['<?xml version="1.0"?>',
             '<VTKFile type="UnstructuredGrid" version="1.0" byte_order="LittleEndian" header_type="UInt64">',
             "<UnstructuredGrid>"]
    if time is not None:
        parts.append(f'<FieldData><DataArray type="Float64" Name="TimeValue" NumberOfTuples="1" '
                     f'format="ascii">{float(time)!r}</DataArray></FieldData>')
    parts.append(f'<Piece NumberOfPoints="{points.shape[0]}" NumberOfCells="{m}">')
    for tag, data in (("PointData", point_data), ("CellData", cell_data)):
        parts.append(f"<{tag}>")
        for name, values in (data or {}).items():
            values = np.asarray(values)
            if values.dtype.kind not in "biuf" or values.ndim == 0:
                continue  # strings and scalars are no VTK attributes
            if values.ndim == 2 and values.shape[1] == 2 and name not in _COMPONENT_NAMES and name != "pairs":
                values = _as3(values)
            parts.append(_data_array(name, values))
        parts.append(f"</{tag}>")
    parts.append("<Points>" + _data_array("Points", points, 3) + "</Points>")
    parts.append("<Cells>")
    parts.append(_data_array("connectivity", cells.reshape(-1), 1))
    parts.append(_data_array("offsets", np.arange(1, m + 1, dtype=np.int64) * k, 1))
    parts.append(_data_array("types", np.full(m, cell_type, dtype=np.uint8), 1))
    parts.append("</Cells></Piece></UnstructuredGrid></VTKFile>\n")
    path = Path(path)
    with atomic_path(path, durable=False) as tmp:
        tmp.write_text("\n".join(parts), encoding="utf-8")
    return path


# geometry helpers ---------------------------------------------------------------------
def _bbox(points: np.ndarray, pad: np.ndarray | float = 0.0, cell: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
    dim = points.shape[1] if points.ndim == 2 and points.size else (3 if cell is None else len(cell["size"]))
    if points.size:
        lo = (points - np.asarray(pad)[..., None] if np.ndim(pad) else points - pad).min(axis=0)
        hi = (points + np.asarray(pad)[..., None] if np.ndim(pad) else points + pad).max(axis=0)
    else:
        lo, hi = np.full(dim, -0.5), np.full(dim, 0.5)
    if cell is not None:
        o, s = np.asarray(cell["origin"], float), np.asarray(cell["size"], float)
        lo, hi = np.minimum(lo, o), np.maximum(hi, o + s)
    return lo, hi


def _plane_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = n / np.linalg.norm(n)
    helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(n, helper)
    u /= np.linalg.norm(u)
    return u, np.cross(n, u)


def _min_image(d: np.ndarray, cell: dict | None) -> np.ndarray:
    if cell is None:
        return d
    size = np.asarray(cell["size"], dtype=float)
    return d - size * np.round(d / size)


def _walls_3d(walls: dict, lo: np.ndarray, hi: np.ndarray, segments: int = 48):
    pts, quads, wall_index = [], [], []
    centre, diag = 0.5 * (lo + hi), float(np.linalg.norm(hi - lo)) or 1.0
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    kinds = np.asarray(walls.get("kind", ["plane"] * len(walls["point"])))
    for w in range(len(walls["point"])):
        p, n = np.asarray(walls["point"][w], float), np.asarray(walls["normal"][w], float)
        base = sum(len(x) for x in pts)
        if str(kinds[w]) == "cylinder":
            a = n / np.linalg.norm(n)
            r = float(np.asarray(walls["radius"])[w])
            t = (corners - p) @ a
            u, v = _plane_basis(a)
            ang = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
            ring = np.cos(ang)[:, None] * u + np.sin(ang)[:, None] * v
            pts.append(np.vstack([p + t.min() * a + r * ring, p + t.max() * a + r * ring]))
            i = np.arange(segments)
            j = (i + 1) % segments
            quads.append(base + np.stack([i, j, segments + j, segments + i], axis=1))
            wall_index.append(np.full(segments, w))
        else:
            u, v = _plane_basis(n)
            c = centre - np.dot(centre - p, n / np.linalg.norm(n)) * n / np.linalg.norm(n)
            h = 0.6 * diag
            pts.append(np.array([c - h * u - h * v, c + h * u - h * v, c + h * u + h * v, c - h * u + h * v]))
            quads.append(base + np.array([[0, 1, 2, 3]]))
            wall_index.append(np.array([w]))
    if not pts:
        return np.zeros((0, 3)), np.zeros((0, 4), np.int64), np.zeros(0, np.int64)
    return np.vstack(pts), np.vstack(quads), np.concatenate(wall_index)


def _walls_2d(walls: dict, lo: np.ndarray, hi: np.ndarray):
    centre, diag = 0.5 * (lo + hi), float(np.linalg.norm(hi - lo)) or 1.0
    pts = []
    for w in range(len(walls["point"])):
        p, n = np.asarray(walls["point"][w], float), np.asarray(walls["normal"][w], float)
        n = n / np.linalg.norm(n)
        t = np.array([-n[1], n[0]])
        c = centre - np.dot(centre - p, n) * n
        pts.append([c - 0.6 * diag * t, c + 0.6 * diag * t])
    pts = np.array(pts, dtype=float).reshape(-1, 2)
    return pts, np.arange(len(pts)).reshape(-1, 2)


def _cell_box(cell: dict) -> tuple[np.ndarray, np.ndarray]:
    o, s = np.asarray(cell["origin"], float), np.asarray(cell["size"], float)
    if len(s) == 2:
        pts = np.array([o, o + [s[0], 0], o + s, o + [0, s[1]]])
        return pts, np.array([[0, 1, 2, 3]])
    unit = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], float)
    return o + unit * s, np.arange(8).reshape(1, 8)


# snapshot -> files ---------------------------------------------------------------------
def snapshot_to_vtk(snapshot: dict[str, Any], directory: str | Path) -> dict[str, Path]:
    """Write the VTU files of one snapshot; return ``{family: path}``."""
    directory = Path(directory)
    step, time = int(snapshot["step"]), float(snapshot["time"])
    kind = snapshot.get("kind")
    if kind in ("dem", "fem"):
        directory.mkdir(parents=True, exist_ok=True)
    out: dict[str, Path] = {}

    def name(family: str) -> Path:
        return directory / f"{family}_{step:012d}.vtu"

    cell = snapshot.get("cell")
    if kind == "dem":
        part = snapshot["particles"]
        pos = np.asarray(part["position"], float).reshape(-1, 3)
        n = pos.shape[0]
        pdata = {k: v for k, v in part.items() if k != "position"}
        out["particles"] = write_vtu(name("particles"), pos, np.arange(n).reshape(-1, 1), VTK_VERTEX,
                                     point_data=pdata, time=time)
        con = snapshot.get("contacts")
        if con is not None:
            pairs = np.asarray(con["pairs"], np.int64).reshape(-1, 2)
            p0 = pos[pairs[:, 0]]
            if "branch" in con:
                p1 = p0 + np.asarray(con["branch"], float).reshape(-1, 3)
            else:
                p1 = p0 + _min_image(pos[pairs[:, 1]] - p0, cell)
            m = pairs.shape[0]
            pts = np.empty((2 * m, 3))
            pts[0::2], pts[1::2] = p0, p1
            cdata = {k: v for k, v in con.items() if k not in ("branch",)}
            out["contacts"] = write_vtu(name("contacts"), pts, np.arange(2 * m).reshape(-1, 2), VTK_LINE,
                                        cell_data=cdata, time=time)
        bonds = snapshot.get("bonds")
        if bonds is not None:
            pairs = np.asarray(bonds["pairs"], np.int64).reshape(-1, 2)
            p0 = pos[pairs[:, 0]]
            p1 = p0 + _min_image(pos[pairs[:, 1]] - p0, cell)
            b = pairs.shape[0]
            pts = np.empty((2 * b, 3))
            pts[0::2], pts[1::2] = p0, p1
            out["bonds"] = write_vtu(name("bonds"), pts, np.arange(2 * b).reshape(-1, 2), VTK_LINE,
                                     cell_data=dict(bonds), time=time)
        walls = snapshot.get("walls")
        radius = np.asarray(part.get("radius", np.zeros(n)), float)
        lo, hi = _bbox(pos, radius, cell)
        if walls is not None and len(walls.get("point", [])):
            pts, quads, idx = _walls_3d(walls, lo, hi)
            cdata = {"wall": idx}
            if "force" in walls:
                cdata["force"] = np.asarray(walls["force"], float).reshape(-1, 3)[idx]
            out["walls"] = write_vtu(name("walls"), pts, quads, VTK_QUAD, cell_data=cdata, time=time)
        if cell is not None:
            pts, hexa = _cell_box(cell)
            out["cell"] = write_vtu(name("cell"), pts, hexa, VTK_HEXAHEDRON, time=time)
    elif kind == "fem":
        mesh = snapshot["mesh"]
        pts = np.asarray(mesh["points"], float).reshape(-1, 2)
        tri = np.asarray(mesh["triangles"], np.int64).reshape(-1, 3)
        cdata = dict(mesh.get("cell_data", {}))
        if "particle" in mesh:
            cdata["particle"] = mesh["particle"]
        out["mesh"] = write_vtu(name("mesh"), pts, tri, VTK_TRIANGLE, point_data=dict(mesh.get("point_data", {})),
                                cell_data=cdata, time=time)
        walls = snapshot.get("walls")
        if walls is not None and len(walls.get("point", [])):
            lo, hi = _bbox(pts, 0.0, cell)
            wpts, lines = _walls_2d(walls, lo, hi)
            cdata = {"wall": np.arange(len(lines))}
            if "force" in walls:
                cdata["force"] = np.asarray(walls["force"], float).reshape(-1, 2)
            out["walls"] = write_vtu(name("walls"), wpts, lines, VTK_LINE, cell_data=cdata, time=time)
        if cell is not None:
            cpts, quad = _cell_box(cell)
            out["cell"] = write_vtu(name("cell"), cpts, quad, VTK_QUAD, time=time)
    return out


def vtu_files(directory: str | Path) -> dict[str, list[tuple[int, Path]]]:
    """``{family: [(step, path), ...]}`` of the VTU files in ``directory``."""
    directory = Path(directory)
    found: dict[str, list[tuple[int, Path]]] = {}
    if directory.is_dir():
        for p in directory.iterdir():
            m = _NAME.match(p.name)
            if m:
                found.setdefault(m.group(1), []).append((int(m.group(2)), p))
    return {k: sorted(v) for k, v in sorted(found.items())}


_TIME_CACHE: dict[tuple[str, int, int], float] = {}


def _file_time(path: Path) -> float:
    """The TimeValue written in a VTU file's FieldData (cached by name, size and mtime)."""
    st = path.stat()
    key = (str(path), st.st_size, st.st_mtime_ns)
    if key not in _TIME_CACHE:
        with open(path, "rb") as fh:
            head = fh.read(4096)
        m = _TIME.search(head)
        if len(_TIME_CACHE) > 100_000:
            _TIME_CACHE.clear()
        _TIME_CACHE[key] = float(m.group(1)) if m else 0.0
    return _TIME_CACHE[key]


def write_pvd_indexes(directory: str | Path) -> list[Path]:
    """(Re)write ``<family>.pvd`` for every family of VTU files in ``directory``.

    Open ``particles.pvd`` (etc.) in ParaView to get the whole time series.
    """
    directory = Path(directory)
    written = []
    for family, files in vtu_files(directory).items():
        lines = ['<?xml version="1.0"?>',
                 '<VTKFile type="Collection" version="1.0" byte_order="LittleEndian">', "<Collection>"]
        for _, p in files:
            lines.append(f'<DataSet timestep="{_file_time(p)!r}" group="" part="0" file={quoteattr(p.name)}/>')
        lines += ["</Collection>", "</VTKFile>", ""]
        path = directory / f"{family}.pvd"
        with atomic_path(path, durable=False) as tmp:
            tmp.write_text("\n".join(lines), encoding="utf-8")
        written.append(path)
    return written


def read_pvd(path: str | Path) -> list[tuple[float, Path]]:
    """``(time, file)`` entries of a ``.pvd`` index (parsed with the standard library)."""
    import xml.etree.ElementTree as ET

    path = Path(path)
    root = ET.parse(path).getroot()
    return [(float(ds.get("timestep")), path.parent / ds.get("file")) for ds in root.iter("DataSet")]


def remove_vtk_after(directory: str | Path, step: int) -> None:
    """Remove VTU files of steps after ``step`` (a resume rewrites them) and fix the indexes."""
    for files in vtu_files(directory).values():
        for s, p in files:
            if s > step:
                p.unlink(missing_ok=True)
    write_pvd_indexes(directory)
