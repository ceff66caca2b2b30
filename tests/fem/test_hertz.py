"""Hertz line contact of two equal elastic disks (moved here from test_contact.py)."""

import numpy as np
import pytest

from grainpress.errors import ScenarioError
from grainpress.fem import contact as C
from grainpress.fem.materials import Material
from grainpress.fem.mesh import _signed_areas, assemble_disks, n_boundary_of_unit_mesh, refined_unit_disk_mesh
from grainpress.fem.solvers import ContactSettings, FemSystem, Walls

R = 0.01
NB = 353  # boundary segments per disk: the contact half-width spans about 5.4 of them


def _two_disks():
    """Two equal disks stacked on x = 0 between a bottom and a top wall, meshed finer
    near both poles (the contact spots); the upper disk's mesh is turned by half a
    boundary segment so that the two surfaces' nodes interleave in the contact."""
    unit = refined_unit_disk_mesh(NB, np.array([0.5 * np.pi, -0.5 * np.pi]), fine_radius=0.1, growth=0.3)
    m = assemble_disks(np.array([[0, R], [0, 3 * R]]), np.array([R, R]), unit_mesh=unit)
    th = np.pi / NB
    rot = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    sel = m.node_particle == 1
    m.points[sel] = (m.points[sel] - [0, 3 * R]) @ rot.T + [0, 3 * R]
    return m


def test_two_disks_hertz_line_contact_half_width_and_pressure_profile():
    """Half-width a = sqrt(4 F R / (pi E*)), 1/R = 1/R1 + 1/R2, 1/E* = 2 (1 - nu^2)/E
    (Johnson, Contact Mechanics, eq. 4.43; a disk on a rigid plane, R = R1 and
    E* = E/(1 - nu^2), gives the same a), F the force per unit thickness [N/m].  The disks
    are compressed by 6e-4 m (F/(E R) ~ 0.008, a/R ~ 0.1) with the implicit solver;
    sticking friction keeps the column from sliding sideways (identical elastic bodies
    develop no tangential traction, so it does not change the Hertz solution).

    a is estimated from the second moment of the nodal contact forces, <(x - xc)^2> = a^2/4
    for the Hertz profile p(x) = (2F/(pi a^2)) sqrt(a^2 - x^2).  The profile is checked at
    its centre: the nodal pressure p_i = 2 f_i / l_i (both passes sample the same gap) of
    the most loaded node against p(x_i) with a = a_Hertz, i.e. the peak pressure
    p0 = 2F/(pi a_Hertz) (measured: 1.004 p(x_i)).  Near the edge the nodal forces of the
    two interleaved surfaces alternate about the Hertz profile (+-25% at |x| > 0.75 a, the
    two-pass node-to-segment sampling), so the profile is not compared node by node there.

    Mesh: the disks are refined near the poles (element side = boundary segment within
    0.1 R of the contact, see refined_unit_disk_mesh).  The default mesh, graded from the
    whole boundary, has elements whose size grows with the depth, so at the depth of the
    Hertz field (~a) it is coarse whatever the number of boundary nodes, and too stiff:
    a/a_Hertz = 0.930 at 1600 and at 3200 triangles per disk (validation/fem_engine.md (c)).

    Tolerance 3.5% on a: measured 0.978 (2500 triangles per disk).  The deficit is the
    finite strain of the neo-Hookean disks (peak strain ~ a/(2R) = 5%): on meshes scaled
    with a, a/a_Hertz = 0.960, 0.978, 0.997 at F/(E R) = 0.044, 0.008, 0.0016; plus
    penalty 10 (0.3%: 0.975 at penalty 40), the nodal sampling of the estimator (<= 0.5%)
    and the mesh (0.981 with twice the boundary nodes).  Tolerance 3% on the peak
    pressure: the same finite-strain and penalty terms (measured 0.4%)."""
    nu = 0.3
    m = _two_disks()
    mat = Material(1e6, nu, density=1000.0)
    walls = Walls(np.array([[0, 0.0], [0, 4 * R]]), np.array([[0, 1.0], [0, -1.0]]), np.array([[0, 0.0], [0, -6e-4]]))
    s = FemSystem(m, mat, ContactSettings(penalty=10, friction=1.0, wall_friction=1.0), walls)
    for _ in range(3):
        s.implicit_step(1.0 / 3)
    used = s.slot_code >= 0
    node = np.broadcast_to(m.boundary_nodes[:, None], used.shape)[used]
    disk_disk = np.abs(s.x[node, 1] - 2 * R) < 0.5 * R
    f = s.slot_rec[:, :, C.C_FN][used][disk_disk]
    xs = s.x[node[disk_disk], 0]
    F = f.sum()
    # equilibrium: the disk-disk force equals the wall force (0.5%: the solver's
    # regularisation springs, regularization = 1e-4 mu per node)
    assert abs(F - s.wall_force[1, 1]) < 5e-3 * F
    a_hertz = np.sqrt(4 * F * (R / 2) * 2 * (1 - nu ** 2) / (np.pi * mat.young))
    xc = np.sum(xs * f) / F
    a2 = 2 * np.sqrt(np.sum((xs - xc) ** 2 * f) / F)
    assert abs(a2 / a_hertz - 1) < 0.035, a2 / a_hertz
    fn = np.zeros(m.boundary_nodes.size)  # normal force per boundary node, all its slots
    np.add.at(fn, np.nonzero(used)[0], s.slot_rec[:, :, C.C_FN][used])
    fn[np.abs(s.x[m.boundary_nodes, 1] - 2 * R) > 0.5 * R] = 0.0  # the disk-disk contact only
    i = np.argmax(fn)
    p_i = 2 * fn[i] / s.l0[i]
    xi = s.x[m.boundary_nodes[i], 0] - xc
    p_hertz = 2 * F / (np.pi * a_hertz ** 2) * np.sqrt(a_hertz ** 2 - xi ** 2)
    assert abs(p_i / p_hertz - 1) < 0.03, p_i / p_hertz
    assert abs(xi) < 0.1 * a_hertz  # the most loaded node is at the centre


def test_refined_unit_disk_mesh_is_fine_near_the_spots_and_keeps_the_boundary():
    """The first n_boundary nodes are the ordered boundary (the contact code needs it),
    all triangles are counter-clockwise, and within fine_radius of a spot the longest
    element edge is below 1.3 h0 (measured 1.14 h0: the target side is h0, and Triangle's
    30-degree quality refinement allows edges somewhat above the equilateral side)."""
    nb = 120
    p, t = refined_unit_disk_mesh(nb, np.array([0.5 * np.pi]), fine_radius=0.2, growth=0.3)
    th = 2 * np.pi * np.arange(nb) / nb
    assert np.allclose(p[:nb], np.column_stack([np.cos(th), np.sin(th)]))
    assert n_boundary_of_unit_mesh(p) == nb
    assert np.all(_signed_areas(p, t) > 0)
    c = p[t].mean(axis=1)
    near = np.hypot(c[:, 0], c[:, 1] - 1.0) < 0.2
    edges = np.linalg.norm(p[t] - p[np.roll(t, 1, axis=1)], axis=2).max(axis=1)
    h0 = 2 * np.pi / nb
    assert near.sum() > 20 and edges[near].max() < 1.3 * h0
    assert edges[~near].max() > 2 * h0  # coarser away from the spot
    with pytest.raises(ScenarioError, match="n_boundary"):
        refined_unit_disk_mesh(4, np.array([0.0]))
    with pytest.raises(ScenarioError, match="growth"):
        refined_unit_disk_mesh(64, np.array([0.0]), growth=0.0)
