"""The numbers of validation/loose_layer.md, regenerated (slow: ~40 s)."""

import pytest

from grainpress.layer import validation


@pytest.mark.slow
def test_validation_numbers(tmp_path):
    f2 = validation.fig2(tmp_path)
    assert [f2[k]["mode"] for k in "abc"] == ["single_collision", "multiple_collisions", "primarily_impact"]
    for case in (validation.fig3d(tmp_path, "ash", 0.1, n=16), validation.fig3d(tmp_path, "cinders", 0.051, n=16)):
        sig = case["deviation_from_eq15_signal"]
        assert max(abs(x) for x in sig["below_tau_b_elastic_runs"]) < 1e-6  # elastic plateau exact
        assert max(abs(x) for x in sig["above_tau_cr"]) < 0.05  # the paper's 5 %
    w = validation.worked_numbers()
    assert w["tau_v_1e-4"]["V2_cr_eq5"] == pytest.approx(3.7, abs=0.05)  # paper: 3.7 m/s (2 digits)
    pair = w["paper_pair_from_table_b_cr"]  # the explained difference for V''' and H'''
    assert pair["V3"] == pytest.approx(6.5, abs=0.05) and pair["H3_V0_1"] == pytest.approx(2.35e-3, rel=0.01)
    m = validation.modes(tmp_path, n=40)
    assert m["runs"] == 1600 and m["eq5_boundary_agreement"] > 0.97  # boundary within the neglected decay
    assert len(list(tmp_path.glob("loose_layer_*.png"))) == 4


@pytest.mark.slow
def test_issue27_parts(tmp_path):
    """Figs. 3b-d, 4, Table 1, tau_vp, the transition and tau_v: the page's statements, regenerated."""
    f3 = validation.fig3d_all(tmp_path, n=24)["materials"]
    assert len(f3) == 6 and all(abs(c["deviation_from_eq15_signal"]["below_tau_b_elastic_runs"][1]) < 1e-6 for c in f3.values())
    bc = validation.fig3bc(tmp_path, n=12)
    ind = bc["independence_one_structure"]
    assert ind["spread_Pp_dimensionless_zeta_from_0.25"] < 0.1 < 0.5 < ind["spread_Pg_dimensionless"]
    f4 = validation.fig4(tmp_path)
    assert all(abs(c["stiffness_model_kPa_per_mm"] / c["stiffness_closed_form_kPa_per_mm"] - 1) < 1e-9 for c in f4["ash"].values())
    vp = validation.tau_vp_boundary()
    assert vp["difference_over_tau_b_range"][1] < 0.05
    tr = validation.transition(tmp_path, n=10)["materials"]
    assert all(max(abs(x) for x in r["closed_form_over_model_no_damping"]) < 1e-3 for r in tr.values())
    tv = validation.relaxation_time_study(tmp_path, n_grid=8)
    assert tv["fig2"]["b"]["at_marks"]["Stokes"]["mode_code"] == 1  # Fig. 2b is single with Stokes' tau_v
    assert {p.name for p in tmp_path.glob("*.png")} >= {"loose_layer_fig3d.png", "loose_layer_fig3bc.png",
                                                      "loose_layer_fig4.png", "loose_layer_transition.png",
                                                      "loose_layer_tauv.png"}
