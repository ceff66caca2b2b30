"""Verlet list against brute force; history carried over rebuilds and reordering."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from grainpress.dem import Material, Particles, PeriodicCell, Simulation
from grainpress.dem.packing import place_random
from grainpress.dem.neighbors import brute_force_pairs, build_pair_list, merge_history, relabel_pairs


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(2, 400),
    size_ratio=st.sampled_from([1.0, 2.0, 6.0, 10.0]),
    periodic=st.tuples(st.booleans(), st.booleans(), st.booleans()),
    skin_frac=st.floats(0.01, 0.5),
    per_particle=st.sampled_from([1, 3, 12]),
)
def test_pair_list_equals_brute_force(seed, n, size_ratio, periodic, skin_frac, per_particle):
    """Every pair within r_a + r_b + skin (minimum image in periodic directions) is listed
    exactly once, sorted, for random polydisperse sets (size ratio up to 10), whether the
    single-pass search buffer suffices or overflows (per_particle 1)."""
    rng = np.random.default_rng(seed)
    rmin = 0.01
    radius = rmin * np.exp(rng.uniform(0, np.log(size_ratio), n))
    skin = skin_frac * rmin
    size = np.array([1.0, 0.8, 1.3]) * max(1.0, 5 * (2 * radius.max() + skin))
    pos = rng.random((n, 3)) * size
    # some particles slightly outside the cell (they are between two rebuilds)
    pos += rng.normal(0, 0.01, pos.shape)
    pairs, row_start, tr_start, tr_index, _ = build_pair_list(pos, radius, skin, periodic, np.zeros(3), size,
                                                              per_particle=per_particle)
    ref = brute_force_pairs(pos, radius, skin, periodic, size)
    assert np.array_equal(pairs, ref)
    # CSR indices are consistent with the list
    assert np.array_equal(np.repeat(np.arange(n), np.diff(row_start)), pairs[:, 0])
    for b in range(n):
        ks = tr_index[tr_start[b]:tr_start[b + 1]]
        assert np.all(pairs[ks, 1] == b) and np.all(np.diff(ks) > 0)


def test_pair_list_many_chunks_with_overflowing_ones():
    """Several search chunks (1024 particles each), some overflowing their buffer (a few
    large particles among small ones): the list equals the brute-force one."""
    rng = np.random.default_rng(7)
    n = 2600
    radius = np.full(n, 0.03)
    radius[rng.choice(n, 40, replace=False)] = 0.12  # finders of 3.3, 2.1, 1.6 pairs per particle in the 3 chunks
    size = np.full(3, 0.9)
    pos = rng.random((n, 3)) * size
    skin = 0.002
    ref = brute_force_pairs(pos, radius, skin, (True, True, False), size)
    for per_particle in (1, 3, 12):  # 1: chunks 0, 1 overflow, 2 fits; 3: chunk 0 overflows
        pairs = build_pair_list(pos, radius, skin, (True, True, False), np.zeros(3), size, per_particle=per_particle)[0]
        assert np.array_equal(pairs, ref)


def test_merge_history_by_key():
    old = np.array([[0, 1], [0, 5], [2, 3], [4, 7]])
    hist = np.arange(12, dtype=float).reshape(4, 3)
    new = np.array([[0, 1], [1, 2], [2, 3], [4, 6], [4, 7]])
    h = merge_history(old, hist, new, 8)
    assert np.array_equal(h[0], hist[0]) and np.array_equal(h[2], hist[2]) and np.array_equal(h[4], hist[3])
    assert np.all(h[1] == 0) and np.all(h[3] == 0)


def test_relabel_flips_history_of_swapped_pairs():
    pairs = np.array([[0, 1], [1, 2]])
    hist = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    inverse = np.array([2, 0, 1])  # particle 0 -> 2, 1 -> 0, 2 -> 1
    p2, h2 = relabel_pairs(pairs, hist, inverse)
    assert p2.tolist() == [[0, 1], [0, 2]]
    assert h2.tolist() == [[4.0, 5.0, 6.0], [-1.0, -2.0, -3.0]]


def _dense_periodic(rng, n=300, phi=0.3, ratio=3.0):
    """A random polydisperse gas in a periodic cell that the cell compresses quickly."""
    r = 1e-3 * np.exp(rng.uniform(0, np.log(ratio), n))
    L = ((4 / 3 * np.pi * r**3).sum() / phi) ** (1 / 3)
    pos = place_random(rng, r, np.zeros(3), np.full(3, L), periodic=(True, True, True))
    p = Particles.create(pos, r, density=2500.0)
    p.velocity[:] = rng.normal(0, 0.05, (n, 3))
    cell = PeriodicCell(size=(L, L, L), velocity_gradient=(-60.0, -60.0, -60.0))
    return p, cell


def test_contacts_match_brute_force_during_a_run(rng):
    """While particles move (overlapping random start, friction, damping), the contacts
    found through the Verlet list are exactly the overlapping pairs of a brute-force
    search at every sampled step, across many rebuilds."""
    p, cell = _dense_periodic(rng)
    sim = Simulation(p, [Material(kn=1e4, friction=0.4, beta_n=0.3)], cell=cell, local_damping=0.2, max_overlap=0.25)
    for _ in range(10):
        sim.run(37)
        c = sim.contacts()
        ref = brute_force_pairs(p.position, p.radius, 0.0, cell.periodic, cell.size)
        assert np.array_equal(c["pairs"], ref)
    assert sim.rebuilds > 3 and len(c["pairs"]) > p.n  # a dense, contact-rich state


def test_history_survives_rebuild_and_reordering(rng):
    """Reordering particles (and so relabelling contacts) changes nothing physical: runs
    with reordering at every rebuild and never agree to round-off (rtol 1e-9 after 400
    steps; only the order of force sums differs)."""
    p1, cell1 = _dense_periodic(np.random.default_rng(3))
    p2, cell2 = _dense_periodic(np.random.default_rng(3))
    kw = dict(local_damping=0.1, max_overlap=0.25)
    mat = [Material(kn=1e4, friction=0.4)]
    s1 = Simulation(p1, mat, cell=cell1, reorder_every=1, **kw)
    s2 = Simulation(p2, mat, cell=cell2, reorder_every=0, **kw)
    s1.run(400)
    s2.run(400)
    assert s1.rebuilds > 3
    o1 = np.argsort(p1.id)
    assert not np.array_equal(p1.id, np.arange(p1.n))  # it did reorder
    x1 = p1.position[o1]
    d = x1 - p2.position
    d -= cell1.size * np.rint(d / cell1.size)
    assert np.abs(d).max() < 1e-9 * cell1.size[0]
    assert np.allclose(p1.angular_velocity[o1], p2.angular_velocity, rtol=1e-6, atol=1e-9 * np.abs(p2.angular_velocity).max())
    e1, e2 = s1.energy(), s2.energy()
    assert e1["dissipated_friction"] == pytest.approx(e2["dissipated_friction"], rel=1e-8)


def test_reorder_hooks_receive_the_permutation():
    """Extensions that keep particle indices are told about each reordering: after the
    hook, old particle i lives at row inverse[i] (checked through the ids)."""
    p, cell = _dense_periodic(np.random.default_rng(5))
    sim = Simulation(p, [Material(kn=1e4, friction=0.4)], cell=cell, reorder_every=1, max_overlap=0.25)
    seen = []

    def hook(order, inverse):
        seen.append((order.copy(), inverse.copy()))

    sim.reorder_hooks.append(hook)
    ids_before = p.id.copy()
    sim.run(1)
    assert len(seen) == 1
    order, inverse = seen[0]
    assert np.array_equal(p.id, ids_before[order])
    assert np.array_equal(p.id[inverse], ids_before)
