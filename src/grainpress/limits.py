"""Sizes a run may ask for: steps, memory, campaign plans, checked before anything runs.

A scenario that is valid field by field can still ask for a run that cannot end (a time
step of 1e-300 s) or cannot fit (4e7 particles on a 16 GB machine).  These checks turn
such requests into a :class:`~grainpress.errors.ScenarioError` that names the field and
gives the estimate, *before* the arrays are allocated or the first step is taken:

* :func:`check_steps`: at most :data:`MAX_STEPS` steps (10^9: weeks of computing for the
  smallest systems); the message gives the estimated count and how it was estimated.
* :func:`check_memory`: an estimate of the bytes a run allocates against the memory
  available now (:func:`available_memory`, psutil), with the estimate in the message.
* :data:`MAX_CAMPAIGN_RUNS`: the largest campaign plan.

The per-item byte counts below were measured (peak resident memory of a build plus a few
steps, minus the imports) and rounded up: DEM about 1.1 kB per particle in a loose
packing, bonded DEM about 2 kB, FEM about 0.8 kB per triangle (explicit).
"""

from __future__ import annotations

import math

from .errors import ScenarioError

#: the most steps a run may need (estimated before it starts)
MAX_STEPS = 10**9
#: the most runs a campaign may plan
MAX_CAMPAIGN_RUNS = 1_000_000
#: a time step (or dt_safety) below this fraction of the estimated critical step is refused
MIN_DT_FRACTION = 1e-6

#: estimated bytes per item, see the module docstring
BYTES_PER_DEM_PARTICLE = 1500
BYTES_PER_BONDED_PARTICLE = 3000
BYTES_PER_FEM_TRIANGLE_EXPLICIT = 1500
BYTES_PER_FEM_TRIANGLE_IMPLICIT = 5000
#: a normalized scenario held by a campaign plan (dict of dicts, copied once) [bytes]
BYTES_PER_PLANNED_RUN = 20_000


def available_memory() -> int:
    """Bytes of memory available to a new allocation now (psutil; tests replace this)."""
    try:
        import psutil

        return int(psutil.virtual_memory().available)
    except Exception:  # pragma: no cover - psutil is a dependency; never refuse for want of it
        return 2**62


def format_bytes(n: float) -> str:
    """``1.5 GB`` style (powers of 1000)."""
    for unit in ("B", "kB", "MB", "GB", "TB", "PB"):
        if abs(n) < 1000 or unit == "PB":
            return f"{n:.3g} {unit}" if unit != "B" else f"{int(n)} B"
        n /= 1000.0
    return f"{n:.3g} PB"  # pragma: no cover


def check_memory(field: str, nbytes: float, what: str, hint: str = "") -> None:
    """Refuse a run whose estimated allocation ``nbytes`` exceeds the available memory.

    ``what`` says what is counted, e.g. ``"40000000 particles x ~1.5 kB"``.
    """
    avail = available_memory()
    if not math.isfinite(nbytes) or nbytes > avail:
        raise ScenarioError(
            f"{field}: {what} need about {format_bytes(nbytes)} of memory, more than the "
            f"{format_bytes(avail)} available on this machine{'; ' + hint if hint else ''}")


def check_steps(field: str, steps: float, how: str, hint: str = "") -> None:
    """Refuse a run that needs more than :data:`MAX_STEPS` steps (estimated as ``how``)."""
    if not math.isfinite(steps) or steps > MAX_STEPS:
        shown = f"{steps:.3g}" if math.isfinite(steps) else "infinitely many"
        raise ScenarioError(
            f"{field}: the run would need about {shown} steps ({how}); at most {MAX_STEPS:.0e} steps are "
            f"allowed{'; ' + hint if hint else ''}")


def steps_error(field: str, steps: float, how: str, hint: str = "") -> str | None:
    """The message of :func:`check_steps` as a string, or None when the count is fine
    (for model validators, which raise ValueError)."""
    try:
        check_steps(field, steps, how, hint)
    except ScenarioError as exc:
        return str(exc)
    return None
