"""Table 1 materials and their validation."""

import pytest

from grainpress.errors import ScenarioError
from grainpress.layer.materials import TABLE1, material


def test_table1_rows_as_printed():
    ash = TABLE1["ash"]
    assert (ash.particle_density, ash.porosity_loose, ash.porosity_b, ash.porosity_cr) == (1950, 0.630, 0.560, 0.516)
    assert (ash.alpha1, ash.alpha2) == (0.162, 106)
    cor = TABLE1["corundum_0_40"]
    # Fig. 2 caption quotes eps_b = 0.613 and alpha1 = 0.124 for corundum d = 20 um
    assert (cor.porosity_b, cor.alpha1) == (0.613, 0.124)
    assert TABLE1["cinders"].alpha2 == 112  # Fig. 2c caption: alpha12 = 112 above tau_cr
    for m in TABLE1.values():
        m.check()  # every row is ordered tau_min < tau_b < tau_cr < tau_max


@pytest.mark.parametrize("name", ["cinders", "corundum_100_125", "corundum_125_160"])
def test_table_b_cr_column_is_eq4_with_tau_cr(name):
    """b_cr of Table 1 equals 1 - tau0/tau_cr (eq. 4 with tau_b -> tau_cr) for these rows.

    Tolerance 0.002: the table prints three decimals and the porosities are rounded to 0.001.
    (The ash and fine corundum rows do not agree; see validation/loose_layer.md.)
    """
    m = TABLE1[name]
    tau0 = 1.0 - m.porosity_loose
    assert abs((1.0 - tau0 / m.tau_cr) - m.table_b_cr) < 0.002


def test_unknown_material_lists_the_table():
    with pytest.raises(ScenarioError, match="Table 1 materials: cinders, ash"):
        material("sand")


def test_ordering_is_enforced():
    with pytest.raises(ScenarioError, match="tau_b < tau_cr"):
        material("ash", porosity_cr=0.6)  # eps_cr above eps_b: tau_cr < tau_b
    with pytest.raises(ScenarioError, match=r"porosity_b: a porosity must lie in \(0, 1\)"):
        material("ash", porosity_b=1.2)
    with pytest.raises(ScenarioError, match="alpha2"):
        material("ash", alpha2=0.1)


def test_stokes_relaxation_time():
    m = TABLE1["corundum_0_40"]
    # rho_p d^2 / (18 mu) = 3900 * (20e-6)^2 / (18 * 1.81e-5)
    assert m.tau_v() == pytest.approx(3900 * 4e-10 / (18 * 1.81e-5), rel=1e-12)
    assert material("ash", relaxation_time=1e-3).tau_v() == 1e-3
