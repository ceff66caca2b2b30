"""Small lab scenarios shared by the tests."""

import numpy as np

from grainpress.scenario import scenario_from_dict


def lab(stages, count=150, porosity=0.7, seed=1, scaling=2000.0, friction_angle=0.31, **extra):
    d = {"kind": "lab", "run": {"seed": seed}, "specimen": {"count": count, "porosity": porosity},
         "material": {"density_scaling": scaling, "friction_angle": friction_angle},
         "integration": {"dt_safety": 0.5}, "stages": stages}
    for k, v in extra.items():
        d.setdefault(k, {}).update(v) if isinstance(v, dict) else d.__setitem__(k, v)
    return scenario_from_dict(d)


def run(engine, chunk=1000, record=True):
    while not engine.finished:
        engine.advance(chunk)
        if record:
            engine.record()
    return engine


def lattice_file(path, n=5, r=1.87e-3):
    """Simple cubic lattice of n^3 touching spheres, written as x y z r."""
    g = (np.arange(n) * 2 * r + r)
    x, y, z = np.meshgrid(g, g, g, indexing="ij")
    pos = np.column_stack([x.ravel(), y.ravel(), z.ravel()])
    from grainpress.io.text import write_xyzr
    write_xyzr(path, pos, np.full(len(pos), r))
    return path
