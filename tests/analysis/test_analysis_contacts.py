import numpy as np
import pytest

from analysis_builders import cubic_lattice, freeze, lattice_snapshot
from grainpress.analysis import AnalysisError
from grainpress.analysis import contacts as C


def _lattice_with_rattlers():
    """64-particle periodic cubic lattice (6 contacts each) plus planted rattlers:
    64 floating (0 contacts), 65 with one contact to the lattice, and a dangling chain
    66-67 (66 touches only 67; 67 touches 66 and the lattice), which the iterative
    definition removes in two rounds."""
    pos, pairs, branch = cubic_lattice(4, 1.0)
    extra = np.array([[65, 0], [66, 67], [67, 5]], dtype=np.int64)
    return np.vstack([pairs, extra]), 68


def test_standard_coordination_of_cubic_lattice_is_six():
    _, pairs, _ = cubic_lattice(4, 1.0)
    assert C.coordination_number(pairs, 64) == 6.0
    np.testing.assert_array_equal(C.contacts_per_particle(pairs, 64), 6)


def test_mechanical_coordination_excludes_planted_rattlers():
    pairs, n = _lattice_with_rattlers()
    keep = C.non_rattlers(pairs, n)
    assert keep[:64].all() and not keep[64:].any()
    # iterative: only the lattice is left, with its 192 contacts -> exactly 6
    assert C.mechanical_coordination_number(pairs, n) == 6.0
    # Thornton's single pass: N0 = 1 (64), N1 = 2 (65, 66); M = 195
    assert C.mechanical_coordination_number(pairs, n, method="thornton") == pytest.approx((2 * 195 - 2) / (68 - 1 - 2))
    # the standard number is diluted by the rattlers
    assert C.coordination_number(pairs, n) == pytest.approx(2 * 195 / 68)


def test_fabric_trace_equals_coordination_on_cubic_lattice():
    _, pairs, branch = cubic_lattice(4, 1.0)
    f = C.fabric_tensor(branch, 64)
    np.testing.assert_allclose(f, 2.0 * np.eye(3), atol=1e-14)   # isotropic
    assert np.trace(f) == pytest.approx(C.coordination_number(pairs, 64), rel=1e-14)
    np.testing.assert_allclose(C.fabric_tensor(branch), np.eye(3) / 3, atol=1e-14)


def test_snapshot_coordination_and_force_statistics():
    snap = freeze(lattice_snapshot(n=3, spacing=1.0, normal_forces=(1.0, 2.0, 6.0)))
    assert C.snapshot_coordination(snap) == 6.0
    assert C.snapshot_coordination(snap, mechanical=True) == 6.0
    # only the z-contacts carry more than 5 N: each particle keeps 2 of them
    assert C.snapshot_coordination(snap, min_normal_force=5.0) == 2.0
    st = C.contact_force_statistics(snap["contacts"]["force"])
    vals = np.repeat([1.0, 2.0, 6.0], 27)
    assert st["count"] == 81
    assert st["mean"] == pytest.approx(vals.mean(), rel=1e-14)
    assert st["std"] == pytest.approx(vals.std(), rel=1e-14)


def test_bad_pairs_are_rejected():
    with pytest.raises(AnalysisError, match="pairs: particle indices"):
        C.coordination_number(np.array([[0, 5]]), 3)
    with pytest.raises(AnalysisError, match="itself"):
        C.coordination_number(np.array([[1, 1]]), 3)
    with pytest.raises(AnalysisError, match="method"):
        C.mechanical_coordination_number(np.array([[0, 1]]), 3, method="x")
