"""Plain-text exchange: particle packings as ``x y z r`` lines, LAMMPS dumps for OVITO,
CSV tables of snapshot arrays.

``x y z r`` (one particle per line, whitespace separated, ``#`` comments) is the common
denominator of packing generators; :func:`read_xyzr` reads it (the parser is
:func:`grainpress.paths.read_xyzr_checked`, which checks a scenario's packing file) and
:func:`write_xyzr` writes a snapshot's packing.  :func:`write_lammps_dump` writes the
LAMMPS "custom" text dump (``ITEM: TIME`` / ``TIMESTEP`` / ``NUMBER OF ATOMS`` /
``BOX BOUNDS`` / ``ATOMS ...``), which OVITO and LAMMPS' ``read_dump`` read;
:func:`read_lammps_dump` reads such files back (e.g. the packing written by
``write_dump all custom f.dump x y z radius`` in the peer input decks).
"""

from __future__ import annotations

import csv
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import GrainpressError
from ..paths import read_xyzr_checked
from .atomic import atomic_path


class PackingFileError(GrainpressError):
    """A packing file cannot be read: the message names the file and the line."""


def write_xyzr(path: str | Path, positions: np.ndarray, radii: np.ndarray, comment: str = "") -> Path:
    """One ``x y z r`` line per particle, floats in round-trip precision."""
    positions = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    radii = np.asarray(radii, dtype=np.float64).reshape(-1)
    if len(radii) != len(positions):
        raise ValueError(f"{len(positions)} positions but {len(radii)} radii")
    path = Path(path)
    header = "".join(f"# {line}\n" for line in comment.splitlines()) + "# x y z r [m]\n"
    with atomic_path(path, durable=False) as tmp:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(header)
            np.savetxt(fh, np.column_stack([positions, radii]), fmt="%.17g")
    return path


def read_xyzr(path: str | Path, max_rows: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(positions (N,3), radii (N,))`` from an ``x y z r`` file: the one reader of the
    format, :func:`grainpress.paths.read_xyzr_checked` (the check of a scenario's packing
    file), with its problems as :class:`PackingFileError` naming the file and the line."""
    return read_xyzr_checked(None, path, max_rows, error=PackingFileError)


def _box(snapshot: dict[str, Any]) -> tuple[np.ndarray, np.ndarray, str]:
    cell = snapshot.get("cell")
    if cell is not None:
        o = np.asarray(cell["origin"], float)
        return o, o + np.asarray(cell["size"], float), "pp pp pp"
    part = snapshot["particles"]
    pos = np.asarray(part["position"], float).reshape(-1, 3)
    r = np.asarray(part.get("radius", np.zeros(len(pos))), float)
    if len(pos) == 0:
        return np.zeros(3), np.ones(3), "ff ff ff"
    return (pos - r[:, None]).min(axis=0), (pos + r[:, None]).max(axis=0), "ff ff ff"


def write_lammps_dump(path: str | Path, snapshots: Iterable[dict[str, Any]]) -> Path:
    """Write DEM snapshots as the frames of one LAMMPS custom dump file.

    Columns: ``id type x y z vx vy vz fx fy fz radius omegax omegay omegaz mass``
    (``id`` = snapshot id + 1 and ``type`` = material + 1, since LAMMPS counts from 1;
    only the arrays the snapshot has).
    """
    path = Path(path)
    with atomic_path(path, durable=False) as tmp:
        with open(tmp, "w", encoding="utf-8") as fh:
            for snap in snapshots:
                if snap.get("kind") != "dem":
                    raise GrainpressError("LAMMPS dumps hold particles: only DEM runs can be exported to them")
                p = snap["particles"]
                pos = np.asarray(p["position"], float).reshape(-1, 3)
                n = len(pos)
                lo, hi, bounds = _box(snap)
                cols = {"id": np.asarray(p.get("id", np.arange(n)), np.int64) + 1,
                        "type": np.asarray(p.get("material", np.zeros(n, np.int64)), np.int64) + 1}
                names = ["x", "y", "z"]
                data = [pos]
                for key, labels in (("velocity", ["vx", "vy", "vz"]), ("force", ["fx", "fy", "fz"]),
                                    ("radius", ["radius"]), ("angular_velocity", ["omegax", "omegay", "omegaz"]),
                                    ("mass", ["mass"])):
                    if key in p:
                        names += labels
                        data.append(np.asarray(p[key], float).reshape(n, -1))
                fh.write(f"ITEM: TIME\n{float(snap['time'])!r}\nITEM: TIMESTEP\n{int(snap['step'])}\n")
                fh.write(f"ITEM: NUMBER OF ATOMS\n{n}\nITEM: BOX BOUNDS {bounds}\n")
                for a, b in zip(lo.tolist(), hi.tolist()):
                    fh.write(f"{a!r} {b!r}\n")
                fh.write("ITEM: ATOMS id type " + " ".join(names) + "\n")
                floats = np.hstack(data) if data else np.zeros((n, 0))
                ints = np.column_stack([cols["id"], cols["type"]])
                for i in range(0, n, 65536):
                    block = [" ".join(map(str, ints[j])) + " " + " ".join(map(repr, floats[j].tolist()))
                             for j in range(i, min(n, i + 65536))]
                    fh.write("\n".join(block) + "\n")
    return path


def read_lammps_dump(path: str | Path) -> list[dict[str, Any]]:
    """Frames of a LAMMPS text dump: ``{"timestep", "time", "box" (3,2), "bounds", columns...}``."""
    path = Path(path)
    if not path.is_file():
        raise PackingFileError(f"LAMMPS dump {str(path)!r} does not exist")
    lines = path.read_text(encoding="utf-8").splitlines()
    frames: list[dict[str, Any]] = []
    frame: dict[str, Any] = {}
    i = 0
    try:
        while i < len(lines):
            line = lines[i].strip()
            if line.startswith("ITEM: TIME") and not line.startswith("ITEM: TIMESTEP"):
                frame["time"] = float(lines[i + 1])
                i += 2
            elif line.startswith("ITEM: TIMESTEP"):
                frame["timestep"] = int(lines[i + 1])
                i += 2
            elif line.startswith("ITEM: NUMBER OF ATOMS"):
                frame["n"] = int(lines[i + 1])
                i += 2
            elif line.startswith("ITEM: BOX BOUNDS"):
                frame["bounds"] = line[len("ITEM: BOX BOUNDS"):].strip()
                frame["box"] = np.array([[float(v) for v in lines[i + k].split()[:2]] for k in (1, 2, 3)])
                i += 4
            elif line.startswith("ITEM: ATOMS"):
                names = line.split()[2:]
                n = frame["n"]
                table = np.array([lines[i + 1 + k].split() for k in range(n)], dtype=np.float64).reshape(n, len(names))
                for j, name in enumerate(names):
                    col = table[:, j]
                    frame[name] = col.astype(np.int64) if name in ("id", "type") else col
                frames.append(frame)
                frame = {}
                i += 1 + n
            elif not line:
                i += 1
            else:
                raise ValueError(f"unexpected line {line!r}")
    except (ValueError, IndexError, KeyError) as exc:
        raise PackingFileError(f"{path}:{i + 1}: not a LAMMPS text dump ({exc})") from None
    return frames


def write_table_csv(path: str | Path, columns: dict[str, np.ndarray]) -> Path:
    """Columns of equal length as CSV; (n,k) arrays become ``name_0 .. name_k-1``."""
    names, data = [], []
    for name, values in columns.items():
        a = np.asarray(values)
        if a.ndim == 1:
            names.append(name)
            data.append(a)
        else:
            a = a.reshape(a.shape[0], -1)
            for j in range(a.shape[1]):
                names.append(f"{name}_{'xyz'[j] if a.shape[1] <= 3 else j}")
                data.append(a[:, j])
    n = min((len(d) for d in data), default=0)
    path = Path(path)
    with atomic_path(path, durable=False) as tmp:
        with open(tmp, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(names)
            lists = [d.tolist() for d in data]
            for i in range(n):
                w.writerow([repr(c[i]) if isinstance(c[i], float) else c[i] for c in lists])
    return path
