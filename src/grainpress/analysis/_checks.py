"""Input checks shared by the analysis functions (shape errors name the expected shape)."""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from grainpress.errors import GrainpressError


class AnalysisError(GrainpressError):
    """An analysis function got an argument it cannot use (wrong shape, missing key,
    impossible value).  The message names the argument and what is allowed."""


def array(name: str, value: Any, shape: tuple, dtype=np.float64) -> np.ndarray:
    """Return ``value`` as a read-only-safe array of ``dtype`` checked against ``shape``.

    ``shape`` holds ints (exact size), ``None`` (any size) or a str (a size that must
    agree with other arguments; the caller checks that).  The input is never modified:
    :func:`numpy.asarray` may return the same object, and no function here writes into it.
    """
    try:
        a = np.asarray(value, dtype=dtype)
    except (TypeError, ValueError) as exc:
        raise AnalysisError(f"{name}: expected a numeric array of shape {_fmt(shape)}; "
                            f"could not convert ({exc})") from None
    if a.ndim != len(shape) or any(
            isinstance(s, int) and not isinstance(s, bool) and a.shape[i] != s
            for i, s in enumerate(shape)):
        raise AnalysisError(f"{name}: expected shape {_fmt(shape)}, got {a.shape}")
    if dtype is np.float64 and a.size and not np.all(np.isfinite(a)):
        raise AnalysisError(f"{name}: contains NaN or infinite values; all entries must be finite")
    return a


def same_length(**arrays: np.ndarray) -> int:
    """Check that all arrays share their first dimension; return it."""
    lengths = {k: v.shape[0] for k, v in arrays.items()}
    if len(set(lengths.values())) > 1:
        desc = ", ".join(f"{k} has {n}" for k, n in lengths.items())
        raise AnalysisError(f"arrays must have the same number of rows: {desc}")
    return next(iter(lengths.values()))


def positive(name: str, value: float, allow_zero: bool = False) -> float:
    v = float(value)
    if not np.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        rel = ">= 0" if allow_zero else "> 0"
        raise AnalysisError(f"{name}: must be a finite number {rel}, got {value!r}")
    return v


def integer(name: str, value: Any, minimum: int) -> int:
    try:
        v = int(value)
    except (TypeError, ValueError):
        raise AnalysisError(f"{name}: must be an integer >= {minimum}, got {value!r}") from None
    if v != value or v < minimum:
        raise AnalysisError(f"{name}: must be an integer >= {minimum}, got {value!r}")
    return v


def section(snapshot: Mapping[str, Any], key: str) -> Mapping[str, Any]:
    """``snapshot[key]`` of a DEM snapshot (see :mod:`grainpress.engine`)."""
    if not isinstance(snapshot, Mapping):
        raise AnalysisError(f"snapshot: expected a DEM snapshot dict, got {type(snapshot).__name__}")
    if snapshot.get("kind", "dem") != "dem":
        raise AnalysisError(f"snapshot['kind']: expected 'dem', got {snapshot.get('kind')!r}")
    if key not in snapshot:
        raise AnalysisError(f"snapshot: missing the {key!r} section required by this analysis")
    return snapshot[key]


def field(sec: Mapping[str, Any], secname: str, key: str) -> Any:
    if key not in sec:
        raise AnalysisError(f"snapshot[{secname!r}]: missing key {key!r}")
    return sec[key]


def _fmt(shape: tuple) -> str:
    return "(" + ", ".join("any" if s is None else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"
