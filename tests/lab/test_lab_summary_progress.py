"""Lab summary and progress (issue 25): no peak reported where the test never went past
its largest stress, a progress fraction for the bar, warnings through logging, and the
main job quasi-static under load by construction."""

from __future__ import annotations

import importlib.resources
import logging
import tomllib

import numpy as np

from grainpress.analysis import inertial_number
from grainpress.protocols.scenario import _ROW_KEYS, LOADED_FRACTION, QUASI_STATIC_I
from lab_helpers import lab, run

STAGES = [{"type": "consolidate", "pressure": 1e5, "stress_tol": 0.2, "unbalanced_tol": 0.5, "rate_max": 2.0},
          {"type": "triaxial", "axial_strain": 0.004, "strain_rate": 0.2}]


def _rows(eng, eps, sigma):
    """Synthetic shear rows (stage 1, the triaxial) for the summary."""
    rows = []
    for e, s in zip(eps, sigma):
        row = dict.fromkeys(_ROW_KEYS, 0.0)
        row.update(stage=1.0, eps_z=e, sigma_z=s, sigma_x=1e5, sigma_y=1e5, eta=0.3, inertial_number=1e-4)
        rows.append([row[k] for k in _ROW_KEYS])
    eng._rows = rows


def test_no_peak_is_reported_where_the_test_never_went_past_its_largest_stress():
    eng = lab(STAGES, count=40).build()
    eps = np.linspace(0.0, 0.1, 11)
    _rows(eng, eps, 1e5 + 1e6 * eps)  # still rising at the end
    s = eng.summary()
    assert s["peak_reached"] is False and s["peak_axial_stress_pa"] is None and s["axial_strain_at_peak"] is None
    assert s["max_axial_stress_pa"] == 2e5 and s["axial_strain_at_max"] == 0.1
    # loading to 10% then unloading: the largest stress is where unloading began, not a peak
    _rows(eng, np.r_[eps, 0.09, 0.08], np.r_[1e5 + 1e6 * eps, 1.5e5, 1.2e5])
    assert eng.summary()["peak_reached"] is False
    # softening past a maximum at 5%: a peak
    sig = 1e5 + 1e6 * np.minimum(eps, 0.05) - 4e5 * np.maximum(eps - 0.05, 0.0)
    _rows(eng, eps, sig)
    s = eng.summary()
    assert s["peak_reached"] is True and s["axial_strain_at_peak"] == 0.05 and s["peak_axial_stress_pa"] == 1.5e5
    assert s["peak_friction_angle_deg"] > 0


def test_progress_fraction_and_warnings_through_logging(caplog):
    eng = lab(STAGES, count=40).build()
    seen = [eng.progress]
    with caplog.at_level(logging.INFO, logger="grainpress"):
        while not eng.finished:
            eng.advance(200)
            seen.append(eng.progress)
    assert seen[0] == 0.0 and seen[-1] == 1.0 and all(0.0 <= f <= 1.0 for f in seen)
    assert max(seen[:-1]) < 1.0 and sorted(seen) == seen  # rises, and reaches 1 only when finished
    assert eng.threads_used == 1
    # the consolidation at rate_max 2 1/s is dynamic under load: a warning on the logger (no Python warning)
    warned = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert warned and all(r.name == "grainpress.lab" for r in warned)
    assert eng.warnings and any("consolidate" in w and "under load" in w for w in eng.warnings)
    assert "loose" in eng.summary()["stage_max_inertial_number"]


def test_the_main_job_is_quasi_static_under_load_by_construction():
    """The embedded default: every strain rate, the consolidation's servo included, keeps
    I below 1e-3 from half the consolidation pressure on (its run says so: no warning)."""
    text = importlib.resources.files("grainpress").joinpath("data", "default.toml").read_text()
    d = tomllib.loads(text)
    rho = d["material"]["density"] * d["material"]["density_scaling"]
    diameter = 2 * d["specimen"]["radius"]
    (cons,) = [s for s in d["stages"] if s["type"] == "consolidate"]
    p_loaded = LOADED_FRACTION * cons["pressure"]
    assert inertial_number(cons["rate_max"], diameter, rho, p_loaded) < QUASI_STATIC_I
    for st in d["stages"]:
        if st["type"] == "triaxial":
            # the lowest mean stress of a drained triaxial at this lateral stress is the lateral stress
            assert inertial_number(st["strain_rate"], diameter, rho, cons["pressure"]) < QUASI_STATIC_I
