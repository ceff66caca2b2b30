"""Analysis never mutates: every snapshot function runs on a snapshot whose arrays are
all read-only (a write would raise) and leaves them bit-identical."""

import copy

import numpy as np

from analysis_builders import cylinder_walls, freeze
from grainpress.analysis import bonds, contacts, energy, layers, microstrain, stress


def _cylinder_snapshot(seed=0, n=300):
    rng = np.random.default_rng(seed)
    ang, rad = rng.random(n) * 2 * np.pi, 0.009 * np.sqrt(rng.random(n))
    pos = np.column_stack([rad * np.cos(ang), rad * np.sin(ang), rng.random(n) * 0.04])
    pairs = np.column_stack([np.arange(n - 1), np.arange(1, n)]).astype(np.int64)
    branch = pos[pairs[:, 1]] - pos[pairs[:, 0]]
    walls = cylinder_walls(0.01, 0.0, 0.04)
    walls["force"][1:] = [[0, 0, -3.0], [0, 0, 3.0]]
    return {
        "kind": "dem", "time": 0.1, "step": 10,
        "particles": {"position": pos, "radius": np.full(n, 5e-4), "velocity": rng.normal(size=(n, 3)),
                      "angular_velocity": rng.normal(size=(n, 3)), "force": rng.normal(size=(n, 3)),
                      "torque": np.zeros((n, 3)), "mass": np.full(n, 1e-6),
                      "material": np.zeros(n, np.int64), "id": np.arange(n, dtype=np.int64)},
        "contacts": {"pairs": pairs, "branch": branch, "force": -branch * 10.0,
                     "normal_force": np.linalg.norm(branch, axis=1) * 10.0,
                     "overlap": np.zeros(n - 1), "sliding": np.zeros(n - 1, bool)},
        "walls": walls,
        "bonds": {"pairs": pairs, "force": np.zeros((n - 1, 3)), "moment": np.zeros((n - 1, 3)),
                  "state": rng.integers(0, 3, n - 1), "damage": rng.random(n - 1)},
    }


def _equal(a, b):
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_equal(a[k], b[k]) for k in a)
    return np.array_equal(a, b)


def test_snapshot_functions_do_not_mutate():
    s0 = freeze(_cylinder_snapshot())
    s1 = freeze(_cylinder_snapshot(seed=1))
    keep = copy.deepcopy(s0), copy.deepcopy(s1)
    stress.average_stress(s0)
    stress.wall_stresses(s0)
    stress.porosity(s0)
    contacts.snapshot_coordination(s0, mechanical=True)
    contacts.force_bearing(s0)
    energy.snapshot_kinetic_energy(s0)
    microstrain.snapshot_micro_strain(s0, s1)
    layers.snapshot_layer_void_ratios(s0, 4)
    bonds.snapshot_bond_counts(s0)
    p = s0["particles"]
    microstrain.micro_strain(p["position"], p["velocity"], p["radius"])
    layers.layer_axial_stresses(p["position"], p["force"], 1e4, 0.0, 0.04, np.pi * 1e-4, 4)
    assert _equal(s0, keep[0]) and _equal(s1, keep[1])
