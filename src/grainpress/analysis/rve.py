"""Representative volume element statistics over repeated simulations (coke study,
section 3.1.2, eq. 18 and D0/dp).

Eq. (18): ``error = Max(delta sigma_i) / sigma_i x 100`` where, over the repeats of one
RVE size, ``delta sigma_i`` is the standard deviation of the stress at strain point
``i`` and ``sigma_i`` the mean stress at the *same* point ``i`` (the point of maximum
standard deviation), as the text below the equation says.  The paper does not say
which standard deviation; the sample standard deviation (``ddof=1``, five repeats)
is the default here.

``D0 / dp``: ``D0`` is the size of the RVE at the beginning of the loading.  The
paper's values (12.27, 14.023, 15.41 for 2000, 3000 and 4000 spheres) grow as
``N^(1/3)`` (ratios 1.143 and 1.099 against 1.145 and 1.101), so ``D0`` is the edge of
the cube of equal volume, ``V0^(1/3)`` (with a porosity of about 0.43).

"The stress" of eq. 18 is read as the axial stress ``sigma_3`` against the axial strain
``epsilon_3``: Fig. 7 shows the "shear behavior" of the RVEs and the same words label
Fig. 12 (a), whose text says it plots ``sigma_3`` against ``epsilon_3``.

A campaign of runs (``grainpress sweep``, one run directory per run) is read with
:func:`read_rve_runs` (only complete runs) and reduced per size with
:func:`rve_size_table`.  Reading a run directory is the only input/output here.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

from grainpress.analysis._checks import AnalysisError, array, integer, positive


def rve_error_parameter(stress: np.ndarray, ddof: int = 1) -> dict[str, float | np.ndarray]:
    """Eq. (18) for curves sampled at common strain points.

    ``stress`` (R, K): R repeats, K strain points.  Returns ``{"error_percent",
    "index" (the point of maximum standard deviation), "mean" (K,), "std" (K,)}``.
    """
    s = array("stress", stress, (None, None))
    r = s.shape[0]
    d = integer("ddof", ddof, 0)
    if r <= d:
        raise AnalysisError(f"stress: need more than ddof = {d} repeats (rows), got {r}")
    if s.shape[1] == 0:
        raise AnalysisError("stress: no strain points (columns)")
    mean = s.mean(axis=0)
    std = s.std(axis=0, ddof=d)
    i = int(np.argmax(std))
    if mean[i] == 0:
        raise AnalysisError(f"stress: mean stress is zero at the point of maximum scatter (index {i})")
    return {"error_percent": float(std[i] / abs(mean[i]) * 100.0), "index": i, "mean": mean, "std": std}


def common_strain_grid(strains: Sequence[np.ndarray], stresses: Sequence[np.ndarray],
                       n_points: int = 200) -> tuple[np.ndarray, np.ndarray]:
    """Resample repeated stress–strain curves on a common strain grid.

    Each curve ``(strains[r], stresses[r])`` (increasing strain) is interpolated
    linearly on ``n_points`` strains spanning the range covered by *all* curves.
    Returns ``(grid (K,), stress (R, K))`` for :func:`rve_error_parameter`.
    """
    if len(strains) != len(stresses) or len(strains) == 0:
        raise AnalysisError("strains, stresses: need the same, non-zero number of curves")
    k = integer("n_points", n_points, 2)
    curves = []
    for r, (e, s) in enumerate(zip(strains, stresses)):  # repeats, a handful
        e = array(f"strains[{r}]", e, (None,))
        s = array(f"stresses[{r}]", s, (e.size,))
        if e.size < 2 or np.any(np.diff(e) <= 0):
            raise AnalysisError(f"strains[{r}]: need >= 2 strictly increasing strains")
        curves.append((e, s))
    lo = max(c[0][0] for c in curves)
    hi = min(c[0][-1] for c in curves)
    if hi <= lo:
        raise AnalysisError("strains: the curves have no strain range in common")
    grid = np.linspace(lo, hi, k)
    return grid, np.vstack([np.interp(grid, e, s) for e, s in curves])


def rve_size_ratio(volume: float, particle_diameter: float) -> float:
    """``D0 / dp = V0^(1/3) / dp`` (see the module docstring)."""
    return positive("volume", volume) ** (1.0 / 3.0) / positive("particle_diameter", particle_diameter)


def _peak_or_max(summary: dict, peak_key: str, max_key: str) -> float:
    value = summary.get(peak_key)
    if value is None:
        value = summary.get(max_key)
    return float("nan") if value is None else float(value)


def read_rve_runs(output: str | Path, stress: str = "sigma_z") -> dict[str, Any]:
    """The triaxial curves of the complete runs of a campaign output directory.

    ``output`` holds one run directory per run (``grainpress sweep``); every
    sub-directory with a ``metadata.json`` is a run.  Of each *complete* run the rows of
    its (first) ``triaxial`` stage give ``strain`` (``eps_z``) and ``stress`` (the
    series column ``stress``, ``sigma_z`` by default, or ``q``); the solid volume and
    mean particle diameter come from the radii of its first snapshot, ``V0`` (the
    cell volume at the start of the triaxial stage) from the summary's
    ``initial_porosity`` (the porosity when the consolidation ended).

    Returns ``{"runs": [dict per complete run, sorted by (n_particles, seed)],
    "incomplete": [(run_id, status) ...]}``; a run dict has ``run_id, n_particles,
    seed, strain, stress, volume0, mean_diameter, initial_porosity, peak_axial_stress_pa,
    axial_strain_at_peak, wall_time_s, steps``.
    """
    from grainpress.io.rundir import RunDir
    from grainpress.io.series import read_series
    from grainpress.io.snapshots import list_snapshots, read_snapshot

    root = Path(output)
    if not root.is_dir():
        raise AnalysisError(f"output: {str(root)!r} is not a directory")
    runs, incomplete = [], []
    for path in sorted(p for p in root.iterdir() if (p / "metadata.json").is_file()):
        rd = RunDir(path)
        if not rd.is_complete():
            incomplete.append((path.name, rd.status))
            continue
        scenario, md, summary = rd.scenario_dict(), rd.metadata(), rd.summary()
        kinds = [st.get("type") for st in scenario.get("stages", [])]
        if "triaxial" not in kinds:
            raise AnalysisError(f"{path}: the scenario has no triaxial stage (stages {kinds})")
        series = read_series(rd.series_h5)
        if stress not in series:
            raise AnalysisError(f"stress: {stress!r} is not a series column ({', '.join(series)})")
        sel = series["stage"] == kinds.index("triaxial")
        snaps = list_snapshots(rd.snapshots_dir)
        if not snaps:
            raise AnalysisError(f"{path}: no snapshot, the particle radii are unknown")
        radius = np.asarray(read_snapshot(snaps[0][1])["particles"]["radius"], float)
        n0 = float(summary["initial_porosity"])
        runs.append({
            "run_id": path.name, "n_particles": int(radius.size), "seed": int(md.get("seed", scenario["run"]["seed"])),
            "strain": np.asarray(series["eps_z"][sel], float), "stress": np.asarray(series[stress][sel], float),
            "volume0": float((4.0 / 3.0 * np.pi * radius**3).sum() / (1.0 - n0)),
            "mean_diameter": float(2.0 * radius.mean()), "initial_porosity": n0,
            # the largest stress when the test never went past it (summary peak_reached false)
            "peak_axial_stress_pa": float(_peak_or_max(summary, "peak_axial_stress_pa", "max_axial_stress_pa")),
            "axial_strain_at_peak": float(_peak_or_max(summary, "axial_strain_at_peak", "axial_strain_at_max")),
            "wall_time_s": float(md.get("wall_time_s") or float("nan")), "steps": int(md.get("steps") or 0),
        })
    runs.sort(key=lambda r: (r["n_particles"], r["seed"]))
    return {"runs": runs, "incomplete": incomplete}


def rve_size_table(runs: Sequence[dict[str, Any]], n_points: int = 200, ddof: int = 1) -> list[dict[str, Any]]:
    """Eq. (18) and ``D0/dp`` per RVE size over its repeats.

    ``runs``: dicts with ``n_particles, strain, stress, volume0, mean_diameter,
    peak_axial_stress_pa`` (and optionally ``wall_time_s``), e.g. the ``"runs"`` of
    :func:`read_rve_runs`.  The curves of one size are resampled on ``n_points``
    common strains (:func:`common_strain_grid`) and reduced with
    :func:`rve_error_parameter`.  Sizes with fewer than ``ddof + 1`` repeats get NaN
    errors.  One row per size, in increasing size: ``n_particles, repeats,
    d0_over_dp`` (mean over the repeats) ``, d0_over_dp_std, peak_mean_pa,
    peak_std_pa, error_percent, strain_at_max_std, stress_at_max_std_pa,
    wall_time_mean_s, grid, mean, std``.
    """
    if len(runs) == 0:
        raise AnalysisError("runs: no runs")
    sizes = sorted({int(r["n_particles"]) for r in runs})
    table = []
    for n in sizes:  # a handful of sizes
        group = [r for r in runs if int(r["n_particles"]) == n]
        ratios = np.array([rve_size_ratio(r["volume0"], r["mean_diameter"]) for r in group])
        peaks = np.array([r["peak_axial_stress_pa"] for r in group], float)
        walls = np.array([r.get("wall_time_s", np.nan) for r in group], float)
        row: dict[str, Any] = {
            "n_particles": n, "repeats": len(group), "d0_over_dp": float(ratios.mean()),
            "d0_over_dp_std": float(ratios.std(ddof=1)) if len(group) > 1 else float("nan"),
            "peak_mean_pa": float(peaks.mean()),
            "peak_std_pa": float(peaks.std(ddof=1)) if len(group) > 1 else float("nan"),
            "wall_time_mean_s": float(np.nanmean(walls)) if np.isfinite(walls).any() else float("nan"),
            "error_percent": float("nan"), "strain_at_max_std": float("nan"), "stress_at_max_std_pa": float("nan"),
            "grid": None, "mean": None, "std": None,
        }
        if len(group) > ddof:
            grid, st = common_strain_grid([r["strain"] for r in group], [r["stress"] for r in group], n_points)
            err = rve_error_parameter(st, ddof=ddof)
            i = err["index"]
            row.update(error_percent=err["error_percent"], strain_at_max_std=float(grid[i]),
                       stress_at_max_std_pa=float(err["mean"][i]), grid=grid, mean=err["mean"], std=err["std"])
        table.append(row)
    return table
