"""Nested dicts of arrays and scalars to HDF5 groups and back, losslessly.

Checkpoints and snapshots both store a tree of ``dict`` / ``numpy.ndarray`` / scalar
values.  Every dataset carries a ``gp_type`` attribute so that the Python type comes back
exactly as it went in (``int`` stays ``int``, ``float`` stays ``float``, an array keeps its
dtype and shape, bytes for bytes): restoring a checkpoint must be bitwise exact.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import h5py
import numpy as np

_INT64_MIN, _INT64_MAX = -(2**63), 2**63 - 1
_STR = h5py.string_dtype(encoding="utf-8")


def write_tree(group: h5py.Group, data: Mapping[str, Any], where: str = "") -> None:
    """Write ``data`` into ``group``: sub-dicts become groups, everything else datasets."""
    for key, value in data.items():
        path = f"{where}.{key}" if where else str(key)
        if not isinstance(key, str) or not key or "/" in key or key in (".",):
            raise TypeError(f"{path}: keys must be non-empty strings without '/'")
        if isinstance(value, Mapping):
            sub = group.create_group(key, track_order=True)
            sub.attrs["gp_type"] = "dict"
            write_tree(sub, value, path)
            continue
        if isinstance(value, (bool, np.bool_)):
            ds, kind = group.create_dataset(key, data=np.bool_(value)), "bool"
        elif isinstance(value, (int, np.integer)) and not isinstance(value, np.ndarray):
            if isinstance(value, np.integer):
                ds, kind = group.create_dataset(key, data=value), "npscalar"
            elif _INT64_MIN <= value <= _INT64_MAX:
                ds, kind = group.create_dataset(key, data=np.int64(value)), "int"
            else:
                ds, kind = group.create_dataset(key, data=str(value), dtype=_STR), "bigint"
        elif isinstance(value, np.floating):
            ds, kind = group.create_dataset(key, data=value), "npscalar"
        elif isinstance(value, float):
            ds, kind = group.create_dataset(key, data=np.float64(value)), "float"
        elif isinstance(value, complex):
            ds, kind = group.create_dataset(key, data=np.complex128(value)), "complex"
        elif isinstance(value, str):
            ds, kind = group.create_dataset(key, data=value, dtype=_STR), "str"
        elif isinstance(value, bytes):
            ds, kind = group.create_dataset(key, data=np.void(value)), "bytes"
        elif value is None:
            ds, kind = group.create_dataset(key, data=h5py.Empty("f8")), "none"
        elif isinstance(value, (np.ndarray, list, tuple)):
            arr = np.asarray(value)
            kind = "array" if isinstance(value, np.ndarray) else type(value).__name__
            if arr.dtype.kind in "US" or (arr.dtype.kind == "O" and all(isinstance(x, str) for x in arr.flat)):
                ds = group.create_dataset(key, data=arr.astype(str).astype(object), dtype=_STR)
                ds.attrs["gp_str_dtype"] = arr.dtype.str if arr.dtype.kind in "US" else "O"
                kind = "str_" + kind
            elif arr.dtype.kind == "O":
                raise TypeError(f"{path}: cannot store an array of Python objects")
            else:
                ds = group.create_dataset(key, data=arr)
        else:
            raise TypeError(f"{path}: cannot store a value of type {type(value).__name__}")
        ds.attrs["gp_type"] = kind


def read_tree(group: h5py.Group) -> dict[str, Any]:
    """Read back what :func:`write_tree` wrote, with the same types."""
    out: dict[str, Any] = {}
    for key, item in group.items():
        if isinstance(item, h5py.Group):
            out[key] = read_tree(item)
            continue
        kind = item.attrs.get("gp_type", "array")
        if kind == "bool":
            out[key] = bool(item[()])
        elif kind == "int":
            out[key] = int(item[()])
        elif kind == "bigint":
            out[key] = int(item.asstr()[()])
        elif kind == "float":
            out[key] = float(item[()])
        elif kind == "complex":
            out[key] = complex(item[()])
        elif kind == "npscalar":
            out[key] = item[()]
        elif kind == "str":
            out[key] = item.asstr()[()]
        elif kind == "bytes":
            out[key] = item[()].tobytes()
        elif kind == "none":
            out[key] = None
        elif kind.startswith("str_"):
            strings = item.asstr()[...]
            dt = item.attrs.get("gp_str_dtype", "O")
            arr = np.array(strings.tolist(), dtype=object if dt == "O" else str).reshape(item.shape)
            if dt != "O":
                arr = arr.astype(dt)
            out[key] = _container(arr, kind[4:])
        else:
            out[key] = _container(item[...], kind)
    return out


def _container(arr: np.ndarray, kind: str) -> Any:
    if kind == "list":
        return arr.tolist()
    if kind == "tuple":
        return tuple(arr.tolist())
    return np.asarray(arr)
