"""Every example does what it says: each scenario under ``scenarios/`` (and the embedded
default, the README's main job) runs at reduced size (examples_helpers.reduce: a few
seconds each) and must end complete with a strict-JSON summary.json, a series.h5 that
opens with a plain ``h5py.File(path, "r")`` and holds more than one row of finite values
in every column series.png plots, every figure it saves with data in every visible axes,
a progress fraction that reaches 100%, and one thread recorded (the systems are small).
Campaign files are validated and planned only.  Files whose reduced forms are the same
scenario (a bonded study's full-size and small variants differ only in size) are run
once for both.  The runs go to two worker processes (~60-90 s in all on two idle cores);
the coke probes run after the triaxial tests that save their states, in the same worker.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import tomllib

import pytest

from examples_helpers import SCENARIOS, label, reduced_key, run_examples, scenario_files

FILES = scenario_files()
DATA = {p: tomllib.loads(p.read_text(encoding="utf-8")) for p in FILES}
CAMPAIGNS = [p for p in FILES if "kind" not in DATA[p]]
RUNS = [p for p in FILES if "kind" in DATA[p]]
_FIRST: dict[str, object] = {}
#: the file whose reduced run stands for each file (itself, or an earlier one with the same reduced scenario)
SAME = {p: _FIRST.setdefault(reduced_key(DATA[p]) if p.parent.name != "coke" else str(p), p) for p in RUNS}


@pytest.mark.parametrize("path", CAMPAIGNS, ids=label)
def test_campaign_example_validates(path):
    from grainpress.campaign.sweep import load_campaign, plan_runs

    assert plan_runs(load_campaign(path))


def _chains(paths):
    """Work for the two workers: the coke scenarios as one ordered chain (triaxial tests
    first, then the probes that start from their saved states), the rest one by one,
    longest first."""
    coke = sorted((p for p in paths if p.parent.name == "coke"), key=lambda p: ("probe" in p.name, p.name))
    rest = [p for p in paths if p.parent.name != "coke" and SAME[p] == p]
    slow = {"bonded": 1, "fem": 0}
    rest.sort(key=lambda p: (-slow.get(DATA[p]["kind"], -1), str(p)))
    chains = [coke] if coke else []
    # pack the rest into small batches so that each worker imports grainpress once per batch
    for i in range(0, len(rest), 6):
        chains.append(rest[i:i + 6])
    return chains


@pytest.fixture(scope="module")
def example_results(tmp_path_factory):
    work = tmp_path_factory.mktemp("examples")
    results = {}
    ctx = multiprocessing.get_context("spawn")
    with cf.ProcessPoolExecutor(max_workers=2, mp_context=ctx) as pool:
        futures = [pool.submit(run_examples, [str(p) for p in chain], str(work)) for chain in _chains(RUNS)]
        for fut in cf.as_completed(futures):
            results.update(fut.result())
    for p, first in SAME.items():
        if first != p:
            results[label(p)] = dict(results[label(first)], same_as=label(first))
    return results


def test_every_example_runs_reduced_and_does_what_it_says(example_results):
    assert set(example_results) == {label(p) for p in RUNS}
    bad = {name: r["problems"] for name, r in sorted(example_results.items()) if r["problems"]}
    assert not bad, "\n".join(f"{name}: {problems}" for name, problems in bad.items())


def test_examples_are_found():
    kinds = {DATA[p]["kind"] for p in RUNS}
    assert kinds >= {"dem", "lab", "bonded", "fem", "layer"}
    assert SCENARIOS / "fem" / "disk_between_plates.toml" in RUNS
    assert any(p.name == "demo_layer_drop.toml" for p in CAMPAIGNS)
