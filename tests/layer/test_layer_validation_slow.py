"""The numbers of validation/loose_layer.md, regenerated (slow: ~10 s)."""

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
