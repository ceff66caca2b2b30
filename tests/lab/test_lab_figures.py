"""The lab figures are drawn by report/ from the run directory (series.h5, scenario.json)."""

import json

from grainpress.report.protocol_figures import _lab_stage_types, draw_protocol_figures
from grainpress.runner import run
from grainpress.scenario import normalized, scenario_from_dict

from lab_helpers import lab


def test_stage_types_from_scenario_json_are_the_engines_stages(tmp_path):
    """The normalized scenario gives the stage types of LabScenario.all_stages (a [probe]
    table last), which the stage column of the series indexes."""
    d = {"kind": "lab", "specimen": {"count": 100, "porosity": 0.7},
         "stages": [{"type": "consolidate", "pressure": 5e4}, {"type": "save", "file": str(tmp_path / "s.npz")},
                    {"type": "hold"}],
         "probe": {"alpha_deg": 45, "norm": 1e4}}
    sc = scenario_from_dict(d)
    data = json.loads(json.dumps(normalized(sc)))
    assert _lab_stage_types(data) == [s.type for s in sc.all_stages()] == ["consolidate", "save", "hold", "probe"]


def test_run_without_a_shear_stage_gets_its_four_figures(tmp_path):
    """A consolidation and a hold: the stress-strain figures show the hold, drawn again
    the same from the run directory alone."""
    sc = lab([{"type": "consolidate", "pressure": 5e4}, {"type": "hold"}], count=120)
    res = run(sc, tmp_path / "r", progress=False)
    md = json.loads((tmp_path / "r" / "metadata.json").read_text())
    names = ["stress_strain.png", "volumetric_strain.png", "kinetic_energy.png", "q_p.png"]
    assert res.status == "complete" and md["figures"] == names and md["figure_error"] is None
    first = {n: (tmp_path / "r" / n).read_bytes() for n in names}
    assert all(len(b) > 1000 for b in first.values())
    assert "![stress_strain](stress_strain.png)" in (tmp_path / "r" / "report.md").read_text()
    for n in names:
        (tmp_path / "r" / n).unlink()
    assert {p.name: p.read_bytes() for p in draw_protocol_figures(tmp_path / "r")} == first
