import numpy as np

from grainpress.campaign.sweep import load_campaign, plan_runs
from grainpress.protocols.probes import probe_scenarios, probe_table, write_probe_campaign
from grainpress.scenario import scenario_from_dict


def test_36_probe_scenarios_validate_and_cover_the_rendulic_circle():
    scs = probe_scenarios("state.npz", {"density_scaling": 100.0}, norm=1e4)
    assert len(scs) == 36
    alphas = [scenario_from_dict(d).probe.alpha_deg for d in scs]
    assert np.allclose(alphas, np.arange(0, 360, 10))


def test_probe_campaign_sweeps_alpha(tmp_path):
    base = tmp_path / "probe.toml"
    base.write_text('kind = "lab"\n[specimen]\nmethod = "state"\nstate_file = "s.npz"\n[probe]\nalpha_deg = 0.0\n')
    camp = write_probe_campaign(tmp_path / "probes.toml", "probe.toml", "p", "out")
    runs = plan_runs(load_campaign(camp))
    got = sorted(r["scenario"]["probe"]["alpha_deg"] for r in runs)
    assert len(runs) == 36
    assert np.allclose(got, np.arange(0, 360, 10))


def test_probe_table_reports_the_unstable_cone():
    # synthetic summaries: negative work between 225 and 255 degrees
    a = np.arange(0, 360, 10.0)
    w = np.where((a >= 230) & (a <= 250), -0.2, 0.5)
    summ = [{"probe_alpha_deg": x, "second_order_work": y, "probe_deps_lateral": 0.0, "probe_deps_axial": 0.0}
            for x, y in zip(a[::-1], w[::-1])]
    t = probe_table(summ)
    assert np.array_equal(t["alpha_deg"], a)
    (cone,) = t["unstable_cones"]
    assert cone["first"] == 230 and cone["last"] == 250


def test_probe_table_subtracts_the_creep_reference():
    # responses = elastic 2 dsigma / E plus a common creep (1e-4, 2e-4); after subtraction
    # eq. (25) is +1 in every direction (strain parallel to stress)
    from grainpress.analysis import rendulic_probe_directions
    d = rendulic_probe_directions(1e4)
    E = 681e6
    summ = [{"probe_alpha_deg": a, "second_order_work": 0.0, "probe_deps_lateral": 2 * l / E + 1e-4,
             "probe_deps_axial": 2 * x / E + 2e-4} for a, l, x in zip(d["alpha_deg"], d["lateral"], d["axial"])]
    ref = {"probe_deps_lateral": 1e-4, "probe_deps_axial": 2e-4}
    t = probe_table(summ, ref, norm=1e4)
    assert np.allclose(t["second_order_work"], 1.0)
    assert t["unstable_cones"] == []
    # without the subtraction the creep makes unloading directions look unstable
    from grainpress.analysis import rendulic_second_order_work
    raw = rendulic_second_order_work(d["lateral"], d["axial"], [s["probe_deps_lateral"] for s in summ],
                                     [s["probe_deps_axial"] for s in summ])
    assert raw.min() < 0


def test_probe_from_a_held_state_equals_a_probe_run_with_a_hold_stage(tmp_path):
    # hold_state runs the hold once and saves it; probing the saved state must give the
    # same response as a probe run whose own first stage is that hold.  Tolerance: 1e-9 of
    # the response (the saved state is exact, so only the order of float operations
    # could differ)
    from grainpress.protocols.probes import hold_state, state_material
    from lab_helpers import lab, run

    state = tmp_path / "iso.npz"
    run(lab([{"type": "consolidate", "pressure": 1e5}, {"type": "save", "file": str(state)}]).build(), record=False)
    held = tmp_path / "held.npz"
    hold = {"creep_rate": 5e-3, "unbalanced_tol": 0.01, "max_time": 0.05}
    hs = hold_state(state, held, **hold)
    assert hs["stage_status"] in ("done", "timeout")
    mat = state_material(state)
    probe = {"alpha_deg": 230.0, "norm": 1e4, "duration": 0.01}
    a = scenario_from_dict({"kind": "lab", "specimen": {"method": "state", "state_file": str(held)},
                            "material": mat, "probe": probe}).build()
    b = scenario_from_dict({"kind": "lab", "specimen": {"method": "state", "state_file": str(state)},
                            "material": mat, "stages": [{"type": "hold", **hold}], "probe": probe}).build()
    sa, sb = run(a, record=False).summary(), run(b, record=False).summary()
    scale = abs(sb["probe_deps_axial"]) + abs(sb["probe_deps_lateral"])
    assert scale > 0
    assert abs(sa["probe_deps_axial"] - sb["probe_deps_axial"]) <= 1e-9 * scale
    assert abs(sa["probe_deps_lateral"] - sb["probe_deps_lateral"]) <= 1e-9 * scale
