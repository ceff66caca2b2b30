"""No locking at nu = 0.495 (FEM engine issue 19, point 4): the average-nodal-pressure
triangles converge in the bulk, so the quasi-static force-approach curve of the neo-Hookean
study's disk is nearly the same on 400 and 1600 triangles.  (The lattice cells are not yet within
1 %: validation/fem_engine.md, "Per-body solver", measures 1-3 % on the square cell and up
to 7 % on the hexagonal one, from the contact zones.)"""

import numpy as np

from grainpress.scenario import scenario_from_dict


def _plates(ntri, strain=0.2, nsteps=20, V=0.01, D=0.0125):
    sc = {"kind": "fem", "run": {"threads": 1}, "geometry": {"type": "disk_between_plates", "diameter": D,
                                                              "n_triangles": ntri},
          "material": {"young": 4.485e5, "poisson": 0.495, "density": 1180.0}, "contact": {"friction": 0.0},
          "solver": {"type": "implicit", "load_step": strain * D / V / nsteps},
          "loading": {"wall_velocity": V, "target_strain": strain}}
    eng = scenario_from_dict(sc).build()
    out = []
    while not eng.finished:
        eng.advance(1)
        out.append((eng._strain(), eng.state.forces.wall_force[1, 1]))
    return np.array(out)


def test_disk_force_approach_same_on_400_and_1600_triangles():
    """Implicit, frictionless plates, 20 load steps to 20 % strain: 400 against 1600
    triangles within 1 % at every step from 6 % strain on (measured at most 0.7 %), and
    within 1.5 % from 2 % on: the issue's 1 % is missed at 4 % strain (measured 1.04 %),
    where the contact spans only a few of the coarse mesh's 108 boundary segments (the
    contact sampling, not the bulk: 6400 triangles differ from 1600 by at most 0.5 %
    there).  A locking element would be stiffer on the coarse mesh throughout; the plain
    element-wise volumetric term is shown to lock in
    test_explicit.py::test_near_incompressibility_without_locking."""
    a, b = _plates(400), _plates(1600)
    assert np.allclose(a[:, 0], b[:, 0])
    rel = a[:, 1] / b[:, 1] - 1.0
    assert np.abs(rel[a[:, 0] >= 0.06]).max() < 0.01, rel
    assert np.abs(rel[a[:, 0] >= 0.02]).max() < 0.015, rel
