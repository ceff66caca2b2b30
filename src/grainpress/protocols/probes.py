"""Stress probes from one saved equilibrium state (coke study, section 4.1).

A probe is an independent run: ``specimen.method = "state"`` restores the exact state a
``save`` stage wrote, and the ``[probe]`` table applies one Rendulic increment
(``sqrt(2) dsigma_lateral = |dsigma| cos(alpha)``, ``dsigma_axial = |dsigma| sin(alpha)``,
see :mod:`grainpress.analysis.secondorder` for this reading of eq. 23) with every wall
stress-controlled.  The 36 directions of the study are 36 runs, so they go through
``grainpress sweep`` (:func:`write_probe_campaign`) or, in-process,
:func:`run_probes`; :func:`probe_table` turns their summaries into the normalised
second-order work of eq. 25 per direction and the cones of unstable directions.
:func:`hold_state` holds a state once (a ``hold`` stage) and saves it, so that the 36
probes start from the held state instead of each repeating the hold, and
``python -m grainpress.protocols.probes STATE --hold ...`` runs the 36 probes of a state
and prints / writes their table (validation/coke_triaxial.md, "Stress probes").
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


def state_material(state_file: str | Path) -> dict[str, Any]:
    """The ``[material]`` of the run that saved ``state_file`` (a save stage records it)."""
    import json

    from ..errors import ScenarioError

    from ..paths import check_state_file, load_npz

    if not Path(state_file).exists():
        raise ScenarioError(f"specimen.state_file: {str(state_file)!r} does not exist (write it with a stage type = 'save')")
    path = check_state_file("specimen.state_file", state_file, ("lab.material",))
    try:
        return json.loads(str(load_npz("specimen.state_file", path)["lab.material"]))
    except ValueError:
        raise ScenarioError(f"specimen.state_file: {str(state_file)!r}: lab.material is not the JSON of a "
                            f"[material] table; it was not written by a lab save stage") from None


def hold_state(state_file: str | Path, out: str | Path, integration: dict[str, Any] | None = None,
               chunk: int = 1000, **hold) -> dict[str, Any]:
    """Run a ``hold`` stage (keyword arguments: its fields, e.g. ``creep_rate``,
    ``unbalanced_tol``, ``max_time``) from a saved state and save the held state to ``out``;
    returns the run's summary plus ``hold_time`` (its simulated duration [s]).  Holding once and probing the held state gives the same
    probes as a hold stage in every probe run (the state is exact), 36 times cheaper."""
    d = {"kind": "lab", "run": {"name": "hold"}, "specimen": {"method": "state", "state_file": str(state_file)},
         "material": state_material(state_file), "stages": [{"type": "hold", **hold}, {"type": "save", "file": str(out)}]}
    if integration:
        d["integration"] = copy.deepcopy(integration)
    with np.load(state_file, allow_pickle=False) as z:
        t0 = float(z["time"])
    s = _run(d, chunk)
    s["hold_time"] = float(s["time"]) - t0
    return s


def _main(argv=None) -> None:
    """``python -m grainpress.protocols.probes STATE [--hold k=v ...] [--duration S|none]
    [--reference] [--json OUT]``: the 36 probes (10 kPa) of a saved state, optionally
    after a hold stage, printed as one JSON line (raw and, with ``--reference``,
    creep-subtracted second-order work and cones)."""
    import argparse
    import json
    import tempfile
    import time

    ap = argparse.ArgumentParser(prog="python -m grainpress.protocols.probes")
    ap.add_argument("state")
    ap.add_argument("--hold", nargs="*", default=None, help="hold stage fields k=v (none: no hold)")
    ap.add_argument("--duration", default="0.04", help="fixed probe duration [s] or 'none' (equilibrium end)")
    ap.add_argument("--norm", type=float, default=1e4)
    ap.add_argument("--rate-max", type=float, default=0.05)
    ap.add_argument("--probe", nargs="*", default=[], help="more probe fields k=v (creep_rate, max_time, ...)")
    ap.add_argument("--servo-law", choices=("proportional", "pi"), default="proportional",
                    help="servo law of the hold and the probes (protocols.loading; default proportional)")
    ap.add_argument("--integral-periods", type=float, default=4.0, help="PI law: integral time in servo time constants")
    ap.add_argument("--reference", action="store_true", help="also run norm = 0 and subtract its strain")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)

    def kv(items, flag):
        out = {}
        for x in items:
            k, sep, v = x.partition("=")
            try:
                out[k] = float(v)
            except ValueError:
                ap.error(f"{flag}: expected field=number, got {x!r}")
            if not sep or not k:
                ap.error(f"{flag}: expected field=number, got {x!r}")
        return out

    t0 = time.perf_counter()
    servo = {"servo_law": a.servo_law, "integral_periods": a.integral_periods}
    state = a.state
    info: dict[str, Any] = {"state": state}
    with tempfile.TemporaryDirectory() as tmp:
        if a.hold is not None:
            hold = {**kv(a.hold, "--hold"), **servo}
            held = str(Path(tmp) / "held.npz")
            hs = hold_state(state, held, **hold)
            info.update(hold=hold, hold_status=hs["stage_status"], hold_time_s=hs["hold_time"])
            state = held
        probe = {"rate_max": a.rate_max, **servo, **kv(a.probe, "--probe")}
        if a.duration != "none":
            try:
                probe["duration"] = float(a.duration)
            except ValueError:
                ap.error(f"--duration: expected seconds or 'none', got {a.duration!r}")
        scs = probe_scenarios(state, state_material(state), norm=a.norm, **probe)
        summaries = [_run(d, 1000) for d in scs]
        t = probe_table(summaries)
        info.update(probe=probe, alpha_deg=t["alpha_deg"].tolist(), raw_second_order_work=t["second_order_work"].tolist(),
                    deps_lateral=t["deps_lateral"].tolist(), deps_axial=t["deps_axial"].tolist(), status=t["status"],
                    raw_cones=[[c["start"], c["end"]] for c in t["unstable_cones"]])
        # the achieved stress increments (the servo may lag the imposed ones) and eq. 25
        # with them instead of the imposed ones, as a check of the imposed-increment reading
        by_alpha = {s["probe_alpha_deg"]: s for s in summaries}
        ach_l = np.array([by_alpha[x]["probe_dsigma_lateral"] for x in t["alpha_deg"]])
        ach_a = np.array([by_alpha[x]["probe_dsigma_axial"] for x in t["alpha_deg"]])
        w_ach = rendulic_second_order_work(ach_l, ach_a, t["deps_lateral"], t["deps_axial"])
        imp = rendulic_probe_directions(a.norm, t["alpha_deg"])
        miss = np.hypot(np.sqrt(2.0) * (ach_l - imp["lateral"]), ach_a - imp["axial"]) / a.norm if a.norm > 0 else np.zeros_like(ach_l)
        info.update(dsigma_lateral=ach_l.tolist(), dsigma_axial=ach_a.tolist(), achieved_second_order_work=w_ach.tolist(),
                    achieved_cones=[[c["start"], c["end"]] for c in unstable_cones(t["alpha_deg"], w_ach)],
                    increment_miss_max=float(miss.max()), increment_miss_mean=float(miss.mean()))
        if a.reference:
            ref = copy.deepcopy(scs[0])
            ref["probe"]["norm"] = 0.0
            rs = _run(ref, 1000)
            tc = probe_table(summaries, rs, norm=a.norm)
            info.update(reference_deps=[rs["probe_deps_lateral"], rs["probe_deps_axial"]],
                        second_order_work=tc["second_order_work"].tolist(),
                        cones=[[c["start"], c["end"]] for c in tc["unstable_cones"]])
    info["wall_s"] = round(time.perf_counter() - t0, 1)
    if a.json:
        Path(a.json).write_text(json.dumps(info), encoding="utf-8")
    print(json.dumps({k: v for k, v in info.items()
                      if k not in ("deps_lateral", "deps_axial", "status", "dsigma_lateral", "dsigma_axial")}))


if __name__ == "__main__":
    _main()
