"""Stress probes from one saved equilibrium state (coke study, section 4.1).

A probe is an independent run: ``specimen.method = "state"`` restores the exact state a
``save`` stage wrote, and the ``[probe]`` table applies one Rendulic increment
(``sqrt(2) dsigma_lateral = |dsigma| cos(alpha)``, ``dsigma_axial = |dsigma| sin(alpha)``,
see :mod:`grainpress.analysis.secondorder` for this reading of eq. 23) with every wall
stress-controlled.  The 36 directions of the study are 36 runs, so they go through
``grainpress sweep`` (:func:`write_probe_campaign`) or, in-process,
:func:`run_probes`; :func:`probe_table` turns their summaries into the normalised
second-order work of eq. 25 per direction and the cones of unstable directions.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np

from ..analysis import rendulic_probe_directions, rendulic_second_order_work, unstable_cones
from ..scenario import scenario_from_dict


def probe_scenarios(state_file: str, material: dict[str, Any], norm: float = 1e4, alphas=None,
                    name: str = "probe", integration: dict[str, Any] | None = None, **probe) -> list[dict[str, Any]]:
    """One scenario dict per direction (default alpha = 0, 10, ..., 350 degrees); the
    ``material`` must be the one of the run that saved the state."""
    dirs = rendulic_probe_directions(norm, None if alphas is None else np.asarray(alphas, float))
    out = []
    for a in dirs["alpha_deg"]:
        d = {"kind": "lab", "run": {"name": f"{name}-{a:03.0f}"},
             "specimen": {"method": "state", "state_file": str(state_file)}, "material": copy.deepcopy(material),
             "probe": {"alpha_deg": float(a), "norm": float(norm), **probe}}
        if integration:
            d["integration"] = copy.deepcopy(integration)
        out.append(d)
    return out


def write_probe_campaign(path: str | Path, base: str, name: str, output: str, norm: float = 1e4) -> Path:
    """A campaign file sweeping ``probe.alpha_deg`` over 0..350 every 10 degrees on the
    probe scenario ``base`` (relative to the campaign file)."""
    path = Path(path)
    text = (f'# 36 stress probes (coke study section 4.1) from the state of {base}\n'
            f"#     grainpress sweep {path}\n"
            f'base = "{base}"\n\n[campaign]\nname = "{name}"\noutput = "{output}"\nrepeats = 1\nseed = 1\n\n'
            f'# The creep reference is one more run of the base with probe.norm = 0; subtract it with\n'
            f'# grainpress.protocols.probes.probe_table(summaries, reference, norm) (see validation/coke_triaxial.md).\n'
            f'[parameters]\n"probe.alpha_deg" = {{linspace = [0.0, 350.0, 36]}}\n"probe.norm" = [{norm!r}]\n')
    path.write_text(text, encoding="utf-8")
    return path


def probe_table(summaries: list[dict[str, Any]], reference: dict[str, Any] | None = None,
                norm: float | None = None) -> dict[str, Any]:
    """Per-direction arrays (sorted by alpha) and the unstable cones from probe summaries.

    With ``reference`` (the summary of a ``norm = 0`` probe of the same fixed
    ``duration`` from the same state) its strain, the creep of the state, is subtracted
    from every response and eq. (25) is recomputed with the imposed increments of
    ``norm`` [Pa] (:func:`grainpress.analysis.rendulic_second_order_work`)."""
    rows = sorted(((s["probe_alpha_deg"], s["second_order_work"], s["probe_deps_lateral"], s["probe_deps_axial"],
                    s.get("stage_status", "")) for s in summaries), key=lambda r: r[0])
    a = np.array([r[0] for r in rows])
    w = np.array([r[1] for r in rows])
    el = np.array([r[2] for r in rows])
    ea = np.array([r[3] for r in rows])
    if reference is not None:
        if norm is None:
            raise ValueError("norm: give the probes' |dsigma| [Pa] with a reference")
        el = el - reference["probe_deps_lateral"]
        ea = ea - reference["probe_deps_axial"]
        d = rendulic_probe_directions(norm, a)
        w = rendulic_second_order_work(d["lateral"], d["axial"], el, ea)
    return {"alpha_deg": a, "second_order_work": w, "deps_lateral": el, "deps_axial": ea, "status": [r[4] for r in rows],
            "unstable_cones": unstable_cones(a, w) if a.size >= 2 else []}


def _run(d, chunk):
    eng = scenario_from_dict(d).build()
    while not eng.finished:
        eng.advance(chunk)
    return eng.summary()


def run_probes(scenarios: list[dict[str, Any]], chunk: int = 1000, subtract_creep: bool = False) -> dict[str, Any]:
    """Run probe scenarios one after the other in this process; :func:`probe_table` of
    them.  ``subtract_creep``: the probes must have a fixed ``duration``; a reference
    run with ``norm = 0`` is added and its strain subtracted."""
    summaries = [_run(d, chunk) for d in scenarios]
    if not subtract_creep:
        return probe_table(summaries)
    ref = copy.deepcopy(scenarios[0])
    ref["probe"]["norm"] = 0.0
    ref["run"]["name"] = ref["run"]["name"] + "-reference"
    out = probe_table(summaries, _run(ref, chunk), norm=float(scenarios[0]["probe"]["norm"]))
    return out
