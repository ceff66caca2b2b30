"""Rigid-disk compaction of random periodic packings (geometry.preparation) and the
implicit loading it makes possible (viscoelastic-lattice study, random packings)."""

from pathlib import Path

import numpy as np
import pytest

from grainpress.errors import ScenarioError
from grainpress.fem.mesh import _relax_periodic, random_periodic_packing
from grainpress.scenario import load_scenario, scenario_from_dict

ROOT = Path(__file__).resolve().parents[2]
D_MIN, D_MAX = 0.93e-3, 1.07e-3  # 1.00 +/- 0.07 mm (mean -/+ one sd of the normal distribution)


def _pairs(centers, radii, cell):
    """Surface gaps d - r_i - r_j of all pairs, minimum-image convention (plain numpy,
    independent of the kernels)."""
    d = centers[None, :, :] - centers[:, None, :]
    d -= cell[None, None, :] * np.round(d / cell[None, None, :])
    gap = np.hypot(d[..., 0], d[..., 1]) - radii[:, None] - radii[None, :]
    iu = np.triu_indices(radii.size, 1)
    return gap[iu], iu


def _jammed_against(centers, radii, cell, uniaxial, rel=1e-3):
    """True if the centres cannot be made overlap-free once the packing fraction is raised
    by the relative amount ``rel`` (cell shrunk along y, or both ways)."""
    s = (1.0, 1.0 / (1.0 + rel)) if uniaxial else (1.0 / np.sqrt(1.0 + rel),) * 2
    pos = centers * np.array(s)[None, :]
    lx, ly = cell[0] * s[0], cell[1] * s[1]
    return _relax_periodic(pos, radii.copy(), lx, ly, 1e-6 * 2 * radii.min(), 200000, 2000) == 0


@pytest.mark.parametrize("mode", ["uniaxial", "isotropic"])
def test_preparation_jams_without_overlap(mode):
    """A loose packing (0.70, no contacts) compacted as rigid disks: every overlap left is
    below the relaxation tolerance 1e-6 d_min (checked here with an independent pair
    computation; 1e-9 of slack for round-off), the packing cannot be compacted by another
    0.1% (it is jammed), and the non-rattler disks have a mean coordination close to the
    isostatic value 4 of frictionless disks (>= 3.5: contacts are counted at gaps below
    1e-4 d_min, and the stall criterion of the relaxation stops within 1e-5 of phi_J, so a
    contact or two of the last increments can be missed).  The loose packing itself is not
    jammed, which shows the check can fail."""
    m = random_periodic_packing(30, D_MIN, D_MAX, 0.70, "normal", seed=1, n_triangles=30, preparation=mode)
    p = m.preparation
    gap, _ = _pairs(m.center, m.radius, m.cell)
    assert -gap.min() <= 1e-6 * 2 * m.radius.min() * (1 + 1e-9)
    assert p.max_overlap <= 1e-6 * (1 + 1e-9)
    assert p.jammed
    assert _jammed_against(m.center, m.radius, m.cell, mode == "uniaxial")
    assert p.mean_coordination >= 3.5
    assert p.rattlers.size <= 6  # 2D frictionless jammed packings: a few % to ~15% rattlers
    assert np.array_equal(np.sort(np.flatnonzero(np.bincount(p.pairs.ravel(), minlength=30) < 3)), p.rattlers)
    # uniaxial keeps L_x; isotropic keeps the cell square
    loose = random_periodic_packing(30, D_MIN, D_MAX, 0.70, "normal", seed=1, n_triangles=30)
    if mode == "uniaxial":
        assert m.cell[0] == loose.cell[0] and m.cell[1] < loose.cell[1]
    else:
        assert m.cell[0] == pytest.approx(m.cell[1], rel=1e-12)
    assert loose.preparation is None
    assert not _jammed_against(loose.center, loose.radius, loose.cell, mode == "uniaxial")
    # packing fraction of the circles: between the loose start and the densest disk packing
    phi = np.sum(np.pi * m.radius ** 2) / np.prod(m.cell)
    assert phi == pytest.approx(p.packing_fraction, rel=1e-12)
    assert 0.75 < phi < np.pi / (2 * np.sqrt(3))


def test_preparation_stops_at_requested_packing_fraction():
    """With preparation_packing_fraction below jamming the compaction stops exactly there
    (the last increment is clipped to it; 1e-12 round-off), overlap-free, not jammed."""
    m = random_periodic_packing(30, D_MIN, D_MAX, 0.70, "normal", seed=2, n_triangles=30,
                                preparation="uniaxial", preparation_packing_fraction=0.76)
    p = m.preparation
    assert not p.jammed
    assert p.packing_fraction == pytest.approx(0.76, rel=1e-12)
    gap, _ = _pairs(m.center, m.radius, m.cell)
    assert -gap.min() <= 1e-6 * 2 * m.radius.min() * (1 + 1e-9)
    assert not _jammed_against(m.center, m.radius, m.cell, True)


def test_preparation_is_deterministic_for_a_seed():
    a = random_periodic_packing(25, D_MIN, D_MAX, 0.70, "normal", seed=3, n_triangles=30, preparation="uniaxial")
    b = random_periodic_packing(25, D_MIN, D_MAX, 0.70, "normal", seed=3, n_triangles=30, preparation="uniaxial")
    c = random_periodic_packing(25, D_MIN, D_MAX, 0.70, "normal", seed=4, n_triangles=30, preparation="uniaxial")
    assert np.array_equal(a.points, b.points) and np.array_equal(a.cell, b.cell)
    assert np.array_equal(a.preparation.pairs, b.preparation.pairs)
    assert not np.array_equal(a.center, c.center)


def _fem(geometry):
    return scenario_from_dict({"kind": "fem", "geometry": geometry})


def test_bad_preparation_values_name_the_field():
    with pytest.raises(ScenarioError, match=r"geometry\.preparation: .*'none', 'isotropic' or 'uniaxial'"):
        _fem({"type": "random_periodic", "preparation": "jam"})
    with pytest.raises(ScenarioError, match=r"preparation = 'uniaxial' applies only to type = 'random_periodic'"):
        _fem({"type": "square_lattice", "preparation": "uniaxial"})
    with pytest.raises(ScenarioError, match=r"preparation_packing_fraction \(0\.6\) must exceed packing_fraction \(0\.7\)"):
        _fem({"type": "random_periodic", "packing_fraction": 0.7, "preparation": "uniaxial",
              "preparation_packing_fraction": 0.6})
    with pytest.raises(ScenarioError, match=r"geometry\.preparation_packing_fraction"):
        _fem({"type": "random_periodic", "preparation": "isotropic", "preparation_packing_fraction": 1.5})
    with pytest.raises(ScenarioError, match=r"geometry\.preparation: 'none', 'isotropic' or 'uniaxial' \(got 'x'\)"):
        random_periodic_packing(10, D_MIN, D_MAX, 0.6, "normal", preparation="x")
    # default: no preparation, the loose packing of before
    assert _fem({"type": "random_periodic"}).geometry.preparation == "none"


def test_prepared_packing_loads_implicitly():
    """The scenario file, down-scaled (12 disks, 30 triangles each): the prepared packing
    is jammed in uniaxial strain, so the implicit solver loads it from the first step:
    8 load steps (2.4% strain) converge, the stress on the cell is positive and rising and
    the porosity falls (the loose packing of the same seed has no contact at all)."""
    sc = load_scenario(ROOT / "scenarios/viscoelastic/random_periodic.toml")
    sc.geometry.n_particles = 12
    sc.geometry.n_triangles = 30
    sc.run.threads = 1
    eng = sc.build()
    p = eng.system.mesh.preparation
    assert p.jammed and p.pairs.shape[0] >= 12
    por, sig = [1 - eng.system.packing_fraction()], [eng._stress()]
    for _ in range(8):
        eng.advance(1)
        por.append(1 - eng.system.packing_fraction())
        sig.append(eng._stress())
    assert eng.system.cell_strain() == pytest.approx(0.024, rel=1e-9)
    assert np.all(np.diff(sig) > 0) and sig[-1] > 0
    assert np.all(np.diff(por) < 0)
