"""Down-scaled runs of the bonded study (Table II variants) for validation/bonded_oedometer.md.

Each run: the same specimen (seed 0, 0.03 x Table II's grains, the macro-void count by
section 2.1's 1 kPa rule: Table II's ratio jams a specimen this small), one parameter changed; the curve (axial strain, platen and radial stresses,
bond counts) is written to validation/figures/bonded_<name>.json.
    PYTHONPATH=src python validation/bonded_study_runs.py [--final-strain=0.07] NAME [NAME ...]
Names: dpb_w04, dpb_w08 (Fig. 13), spb_l03, spb_l07, spb_v00, spb_v06 (Fig. 7)."""

import json
import sys
import time
from pathlib import Path

from grainpress.scenario import scenario_from_dict

OUT = Path(__file__).parent / "figures"
SCALE = 0.03
RUNS = {
    "dpb_w04": ({"model": "dpb", "omega": 0.4}, {"strain_rate": 2.75}),
    "dpb_w08": ({"model": "dpb", "omega": 0.8}, {"strain_rate": 2.75}),
    # SPB at 2.75/s instead of Table II's 0.76/s (3.6 times fewer steps; stated in the doc)
    "spb_l03": ({"model": "spb"}, {"strain_rate": 2.75, "local_damping": 0.3}),
    "spb_l07": ({"model": "spb"}, {"strain_rate": 2.75, "local_damping": 0.7}),
    "spb_v00": ({"model": "spb"}, {"strain_rate": 2.75, "viscous_damping": 0.0}),
    "spb_v06": ({"model": "spb"}, {"strain_rate": 2.75, "viscous_damping": 0.6}),
}


def run(name, final_strain=0.07, record_every=2000):
    bonds, loading = RUNS[name]
    sc = scenario_from_dict({"kind": "bonded", "run": {"name": name, "seed": 0},
                             "specimen": {"n_micro": int(round(16492 * SCALE)), "porosity": 0.7},
                             "bonds": bonds, "loading": dict(loading, final_strain=final_strain)})
    t = time.perf_counter()
    e = sc.build()
    e.record()
    while not e.finished:
        e.advance(record_every)
        e.record()
    c = {k: v.tolist() for k, v in e.curve().items()}
    out = {"name": name, "wall_s": time.perf_counter() - t, "summary": e.summary(), "curve": c}
    OUT.mkdir(exist_ok=True)
    tag = "" if abs(final_strain - 0.07) < 1e-12 else f"_to{int(round(100 * final_strain))}"
    out["name"] = name + tag
    (OUT / f"bonded_{name}{tag}.json").write_text(json.dumps(out, default=str))
    print(name, json.dumps(out["summary"], default=str))


if __name__ == "__main__":
    args = sys.argv[1:]
    fs = 0.07
    if args and args[0].startswith("--final-strain="):
        fs = float(args.pop(0).split("=", 1)[1])
    for n in args:
        run(n, final_strain=fs)
