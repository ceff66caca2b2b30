"""Bond energies in the engine's energy balance (grainpress.dem.bonds, "Energy").

Two spheres of radius r = 0.5 mm, bond radius 0.7 r (kbar_n = 5e12, kbar_s = 2.5e12
Pa/m), free (unlike tests/bonded/test_bond_laws.py, whose driven particles ignore forces,
so that kinetic energy and bond energy exchange), no damping, no gravity unless said.  The
spheres start a gap of 1 % of r apart (bonded across it), so in the elastic tests the
contact law never acts and the bond is the only force."""

import math

import numpy as np
import pytest

from grainpress.dem import Material, Particles
from grainpress.dem.bonds import BROKEN, MODE_SHEAR, MODE_TENSION, BondParams, bonded_simulation

from bond_pair import A, I, J, KN, KS, LAM, R0
GAP = 0.01 * R0
RHO = 2650.0
MASS = RHO * 4.0 / 3.0 * math.pi * R0**3
INERTIA = 0.4 * MASS * R0**2


def pb(**kw):
    base = dict(model="pb", radius_factor=LAM, kn=KN, ks=KS, sigma_c=1e30, tau_c=1e30, contact_bond=False)
    base.update(kw)
    return BondParams(**base)


def dpb(**kw):
    base = dict(model="dpb", radius_factor=LAM, kn=KN, ks=KS, sigma0=1e6, tau0=1e6, omega=0.6, xi1=1.001, xi2=10.0,
                contact_bond=False, breakable=False)
    base.update(kw)
    return BondParams(**base)


def free_pair(params, v_a=(0, 0, 0), v_b=(0, 0, 0), w_a=(0, 0, 0), w_b=(0, 0, 0), flags=0, gap=GAP, material=None, **kw):
    p = Particles.create([[0, 0, 0], [2 * R0 + gap, 0, 0]], R0, density=RHO, flags=flags,
                         velocity=[v_a, v_b], angular_velocity=[w_a, w_b])
    mat = material or Material(kn=4e6, ks=2e6, friction=0.5)
    sim, bonds = bonded_simulation(p, [mat], params, gap=gap * 1.5, **kw)
    assert bonds.n == 1
    return sim, bonds


def _track(sim):
    """Relative displacement and rotation of the bonded pair accumulated by hand from the
    particles' half-step velocities (those the bond step of this step uses): normal from
    the distance itself; shear, twist and bending as sums of ``v_t dt``, ``(w_b - w_a).n dt``
    and the tangential part of ``(w_b - w_a) dt`` in the fixed frame (the normal turns by
    less than 1e-4 rad here, so carrying them along with the bond changes nothing at 1e-6)."""
    p = sim.particles
    d = p.position[1] - p.position[0]
    dist = np.linalg.norm(d)
    n = d / dist
    delta = 2 * R0 - dist
    lev = R0 - 0.5 * delta
    vrel = p.velocity[1] - p.velocity[0] - np.cross(lev * (p.angular_velocity[0] + p.angular_velocity[1]), n)
    vt = vrel - (vrel @ n) * n
    dth = (p.angular_velocity[1] - p.angular_velocity[0]) * sim.dt
    return dist, vt * sim.dt, (dth @ n), dth - (dth @ n) * n


def _oscillate(sim, steps):
    """Step by step: the bond energy reported by ``energy()`` (at this step's positions),
    the hand energy 1/2 kbar_n A U_n^2 + 1/2 kbar_s A |U_s|^2 + 1/2 kbar_s J theta_n^2
    + 1/2 kbar_n I |theta_s|^2, and kinetic + bond energy."""
    # the bond's rest length: the distance one step before the start (its first increment
    # is the half-step velocity v_{-1/2} dt, as for every later step)
    p = sim.particles
    d = p.position[1] - p.position[0]
    n = d / np.linalg.norm(d)
    d0 = np.linalg.norm(d) - (p.velocity[1] - p.velocity[0]) @ n * sim.dt
    us = np.zeros(3)
    tn = 0.0
    ts = np.zeros(3)
    eb, hand, tot = [], [], []
    for _ in range(steps):
        dist, dus, dtn, dts = _track(sim)
        us += dus
        tn += dtn
        ts += dts
        sim.run(1)
        e = sim.energy()
        un = dist - d0
        hand.append(0.5 * KN * A * un**2 + 0.5 * KS * A * us @ us + 0.5 * KS * J * tn**2 + 0.5 * KN * I * ts @ ts)
        eb.append(e["elastic_bond"])
        tot.append(e["kinetic"] + e["elastic_bond"])
        assert e["elastic"] == e["elastic_bond"] and e["dissipated"] == 0.0 and e["work"] == 0.0
        assert e["balance"] == pytest.approx(tot[-1], rel=1e-15)
    return np.array(eb), np.array(hand), np.array(tot)


# omega of each pure mode (relative coordinate): normal 2 kbar_n A/m, twist 2 kbar_s J/I_p,
# bending 2 kbar_n I/I_p, shear 2 kbar_s A (1/m + l^2/I_p) (the contact point moves with
# the translation and the spins, lever l = r + gap/2)
LEVER = R0 + 0.5 * GAP
V = 1e-2
W_SPIN = 20.0
MODES = {
    "normal": (dict(v_a=(-V, 0, 0), v_b=(V, 0, 0)), 2 * KN * A / MASS),
    "shear": (dict(v_a=(0, -V, 0), v_b=(0, V, 0),  # spins that cancel the orbital angular momentum: no rigid rotation
                   w_a=(0, 0, -MASS * (2 * R0 + GAP) * V / (2 * INERTIA)), w_b=(0, 0, -MASS * (2 * R0 + GAP) * V / (2 * INERTIA))),
              2 * KS * A * (1 / MASS + LEVER**2 / INERTIA)),
    "twist": (dict(w_a=(-W_SPIN, 0, 0), w_b=(W_SPIN, 0, 0)), 2 * KS * J / INERTIA),
    "bending": (dict(w_a=(0, 0, -W_SPIN), w_b=(0, 0, W_SPIN)), 2 * KN * I / INERTIA),
}


@pytest.mark.parametrize("mode", list(MODES))
def test_elastic_oscillation_conserves_kinetic_plus_bond_energy(mode):
    """Pure normal / shear / twisting / bending oscillation of a free bonded pair.

    (1) The reported bond energy equals the hand formula of the accumulated relative
    displacements and rotations: 1e-9 relative to its peak for the modes whose normal does
    not turn (normal, twist, bending: only rounding), 1e-6 for shear (the normal turns by
    U/d ~ 1e-5 and the hand sums ignore the carry).
    (2) kinetic + bond energy: for a linear oscillator the leapfrog with on-step velocities
    ``(v_{n-1/2} + v_{n+1/2})/2`` conserves ``E - (omega dt)^2/4 E_pot`` exactly, so the
    reported energy oscillates between E_max (1 - (omega dt)^2/4) and E_max without drift:
    the measured spread over max must be (omega dt)^2/4 within 5 % (geometric
    nonlinearity of the turning normal is 1e-5; a wrong factor in any bond term would put
    the spread near 1), and the mean over the first and last of the ~6 periods agree to 1e-4
    (the spread, not a drift)."""
    kw, omega2 = MODES[mode]
    sim, b = free_pair(pb(), **kw)
    wdt2 = omega2 * sim.dt**2
    period = 2 * math.pi / math.sqrt(omega2) / sim.dt
    steps = int(6 * period) + 1
    eb, hand, tot = _oscillate(sim, steps)
    assert eb.max() > 0.3 * tot.max()  # the bond really stores a good part of the energy
    tol = 1e-6 if mode == "shear" else 1e-9
    assert np.abs(eb - hand).max() <= tol * hand.max()
    spread = (tot.max() - tot.min()) / tot.max()
    assert spread == pytest.approx(wdt2 / 4, rel=0.05)
    first = tot[: int(period)].mean()
    last = tot[-int(period):].mean()
    assert abs(last - first) <= 1e-4 * tot.max()
    # the other three terms stay zero: the mode is pure
    if mode == "normal":
        assert np.linalg.norm(b.fs[0]) == 0.0 and b.mt[0] == 0.0 and np.linalg.norm(b.mb[0]) == 0.0


def _run_to_break(sim, b, limit):
    prev = None
    for k in range(limit):
        before = sim.energy()
        sim.run(1)
        if b.status[0] == BROKEN:
            return before, k
        prev = before
    raise AssertionError(f"no breakage in {limit} steps ({prev})")


@pytest.mark.parametrize("mode", ["tension", "shear"])
def test_breakage_releases_the_stored_energy_driven(mode):
    """Brittle parallel bond pulled at a constant rate (driven spheres, as in
    test_bond_laws).  At the step of breakage (the k-th increment, U_k = k v dt) the
    released energy is the stored energy at the half step before it, where the leapfrog
    stops the bond's work: 1/2 kbar U_k^2 + 1/2 dt (power of the vanishing force), that is
    1/2 kbar A U_k U_{k-1}, between the stored energy reported at the step before (1/2 kbar
    A U_{k-1}^2) and that of the breaking state (1e-9: rounding; shear 1e-6, the normal
    turns by U/d).  Nothing is stored afterwards and the release is booked once."""
    sig_c, tau_c = 1.3e6, 1.0e6
    v = 1e-2
    kw = {"tension": dict(v_b=(v, 0, 0)), "shear": dict(v_b=(0, v, 0))}[mode]
    sim, b = free_pair(pb(sigma_c=sig_c, tau_c=tau_c), flags=2, **kw)
    before, k = _run_to_break(sim, b, 20000)
    after = sim.energy()
    nsteps = k + 1  # the bond step of the breaking step adds the (k+1)-th increment
    u_now, u_prev = nsteps * v * sim.dt, k * v * sim.dt
    stiff = KN if mode == "tension" else KS
    rel = 1e-9 if mode == "tension" else 1e-6
    released = after["dissipated_bond_breakage"]
    assert b.break_mode[0] == (MODE_TENSION if mode == "tension" else MODE_SHEAR)
    assert before["elastic_bond"] == pytest.approx(0.5 * stiff * A * u_prev**2, rel=rel)
    assert released == pytest.approx(0.5 * stiff * A * u_now * u_prev, rel=rel)
    assert before["elastic_bond"] < released < 0.5 * stiff * A * u_now**2
    assert after["elastic_bond"] == 0.0 and after["dissipated_bond_damage"] == 0.0
    sim.run(10)
    assert sim.energy()["dissipated_bond_breakage"] == released


def _balance_series(sim, steps):
    """``balance`` after each step, corrected for the integrator's gravity work, which runs
    half a step ahead of the state terms: it sums ``m g . v_n dt`` with the on-step velocity
    ``v_n = (v_{n-1/2} + v_{n+1/2})/2``, the work up to ``(x_n + x_{n+1})/2`` while the elastic
    energies are those of ``x_n``.  Adding back ``1/2 m g . v_{n+1/2} dt`` gives the work up to
    ``x_n``; the corrected balance of a linear oscillator under a constant force is then
    exact up to the leapfrog's bounded O((omega dt)^2) term (uncorrected, the first-order
    term is 1 % of the work here, in the engine's contact-only pair as much as with bonds)."""
    p = sim.particles
    bal, work = [], []
    for _ in range(steps):
        sim.run(1)
        e = sim.energy()
        bal.append(e["balance"] + 0.5 * sim.dt * float((p.mass[:, None] * p.velocity * sim.gravity).sum()))
        work.append(e["work"])
    return np.array(bal), np.array(work), e


def test_breakage_under_gravity_balance_closes():
    """A free sphere hung by a brittle parallel bond under (large) gravity from a fixed
    one: the sudden load swings the bond to twice its static extension, past the tensile
    strength (static load 0.7 of it), the bond breaks and the sphere falls freely.  The
    work of gravity goes into kinetic + bond energy, then into kinetic + released energy.
    The released energy is 1/2 A sigma_c^2/kbar_n to within one step's increment (U grows by
    ~9 % of itself per step at the swing's speed at dt = 0.2 of the critical step: 20 %),
    70 % of the work done up to the breakage.  The corrected balance (see
    ``_balance_series``) closes to 2e-3 of the work at breakage: the leapfrog's O((omega
    dt)^2) (measured 8e-4; 5e-5 at dt/4); a release booked at the breaking state instead of
    the half step before it gives a jump of O(omega dt) (0.9 % of the work in the
    contact-bond case below, measured before the half step was added); a missing release 0.7."""
    sig_c = 1.3e6
    g = 0.7 * sig_c * A / MASS
    sim, b = free_pair(pb(sigma_c=sig_c, tau_c=1e30), flags=[1, 0], gravity=(g, 0, 0))
    w_break = MASS * g * sig_c / KN  # work of gravity up to the tensile strength, U = sigma_c/kbar_n
    sim.run(1)
    b0 = _balance_series(sim, 1)[0][0]
    bal, work, e = _balance_series(sim, 200)
    assert b.status[0] == BROKEN and b.break_mode[0] == MODE_TENSION
    assert e["dissipated_bond_breakage"] == pytest.approx(0.5 * A * sig_c**2 / KN, rel=0.2)
    assert e["elastic_bond"] == 0.0 and work[-1] > 10 * w_break  # it fell well past the breakage
    assert np.abs(bal - b0).max() <= 2e-3 * w_break


def test_contact_bond_breakage_hands_the_overlap_energy_to_the_contact_law():
    """SPB (parallel + contact bond) of touching spheres under gravity pushing the free one
    into the fixed one and sideways: the bond breaks in shear while the spheres overlap; the
    contact law takes the pair over with its normal energy 1/2 k_n delta^2 (the same spring
    the contact bond had), so only the rest is released.  Frictionless spheres (the contact
    law then stores and dissipates nothing tangentially) and no damping.  The corrected
    balance (``_balance_series``) closes to 2e-3 of the work at the breakage, as above
    (measured 2.3e-4); the handed-over energy, which a double count (released and stored as
    contact energy) or a missed one would add to or take from the balance, is checked to be
    above 10 x that (it is 3.4 % of the work)."""
    tau_c = 1.0e6
    gx, gy = -2.0 * tau_c * A / MASS, 1.5 * tau_c * A / MASS
    kw = dict(flags=[1, 0], gap=0.0, material=Material(kn=4e6, ks=2e6, friction=0.0), gravity=(gx, gy, 0))
    sim, b = free_pair(pb(sigma_c=1e30, tau_c=tau_c, contact_bond=True), **kw)
    sim.run(1)
    b0 = _balance_series(sim, 1)[0][0]
    bal, work, e = _balance_series(sim, 300)
    assert b.status[0] == BROKEN and b.break_mode[0] == MODE_SHEAR
    step = int(b.break_step[0])
    # the same run up to the breaking step: the overlap handed over and the work done
    sim2, _ = free_pair(pb(sigma_c=1e30, tau_c=tau_c, contact_bond=True), **kw)
    sim2.run(step)
    p = sim2.particles
    delta = 2 * R0 - np.linalg.norm(p.position[1] - p.position[0])
    w_break = sim2.energy()["work"]
    assert delta > 0.0
    assert 0.5 * (4e6 / 2) * delta**2 > 10 * 2e-3 * w_break
    assert np.abs(bal - b0).max() <= 2e-3 * w_break


@pytest.mark.parametrize("shear", [0.0, 0.02])
def test_dpb_damage_balance_closes(shear):
    """A free sphere pushed by gravity into a fixed one through a damage parallel bond
    (load 1.5 x the compressive onset xi2 sigma0 A, shared with the pair's frictionless
    contact spring): the bond damages on the first swings (D = 0.77), then the sphere
    oscillates with the damaged stiffness.  In the second case a sideways component (2 %)
    brings in the V term of the Neal surface; the frictionless contact leaves all the shear
    to the softening bond, which damages towards D = 1 (not deleted: breakable False) while
    the sphere slides off.  Work of gravity = kinetic + stored (bond (1 - D) E~ + contact)
    + dissipated by damage.  At dt = 0.05 of the critical step the corrected balance
    (``_balance_series``) closes to the leapfrog's O((omega dt)^2) and the mid-step damage
    split's O(dD dE~) (measured 6e-5 and 3e-5 of the work): tolerance 5e-4.  The damage
    dissipation is more than 10 % of the work, 200 x the tolerance."""
    pr = dpb(sigma0=1e5, tau0=1e5)
    onset = pr.xi2 * pr.sigma0 * A
    g = 1.5 * onset / MASS
    sim, b = free_pair(pr, flags=[1, 0], gap=0.0, material=Material(kn=4e6, ks=2e6, friction=0.0),
                       gravity=(-g, shear * g, 0.0), dt_safety=0.05)
    sim.run(1)
    b0 = _balance_series(sim, 1)[0][0]
    bal, work, e = _balance_series(sim, 3000)
    assert b.damage[0] > 0.05 and (shear > 0 or b.damage[0] < 0.99)
    assert e["dissipated_bond_damage"] > 0.1 * e["work"]
    assert e["elastic_bond"] == pytest.approx((1 - b.damage[0]) * (
        b.fn[0]**2 / (KN * A) + b.fs[0] @ b.fs[0] / (KS * A) + b.mt[0]**2 / (KS * J) + b.mb[0] @ b.mb[0] / (KN * I)) / 2, rel=1e-12)
    assert np.abs(bal - b0).max() <= 5e-4 * work.max()


def _oedometer(model, **bonds):
    """The 80-grain bonded specimen of test_bonded_engine (4 macro-voids, porosity 0.7,
    local damping 0.3), with bonds weak enough to damage and break within 5000 steps."""
    from grainpress.scenario import scenario_from_dict

    b = {"model": model, "omega": 0.6}
    b.update(bonds)
    return scenario_from_dict({"kind": "bonded", "run": {"seed": 3},
                               "specimen": {"n_micro": 80, "n_macro": 4, "porosity": 0.7, "grow_steps": 2000},
                               "bonds": b, "loading": {"strain_rate": 10.0, "final_strain": 0.3, "local_damping": 0.3}}).build()


@pytest.mark.parametrize("model,bonds", [("spb", dict(sigma_c=1e6, tau_c=1e6)), ("dpb", dict(sigma0=2e5, tau0=2e5))])
def test_bonded_oedometer_balance_closes(model, bonds):
    """Small bonded oedometer (80 grains, cylinder and platens, local damping 0.3, the top
    platen at 10/s): over 5000 steps (0.5 % strain; bonds break, DPB bonds damage) the
    balance kinetic + elastic (contacts, walls, bonds) + dissipated (local damping,
    friction, bond breakage and damage) - work of the platen, sampled every 10 steps, stays
    within a small fraction of the work done.  The residual is the engine's own first-order
    terms: the platen's work is summed as F_n . u dt with the force at the start of the
    step, half a step ahead of the elastic energies of x_n (adding back 1/2 F_n . u dt, as
    ``_balance_series`` does for gravity, halves it), and the local damping, friction and
    each breakage are booked at the integrator's stages (tests/dem/test_conservation.py:
    about 1 % there).

    The run is chaotic: the kernels' FMA contraction and vector width differ between CPUs,
    and the trajectory with them (2 to 5 bonds broken).  The residual follows the
    trajectory, so the tolerances are twice the largest residual measured over builds,
    not one machine's value.  Measured (uncorrected / corrected, of the work), SPB and
    DPB: 1.4e-3 / 6.8e-4 and 1.8e-3 / 9.2e-4 on the Intel machine that wrote the test;
    AMD EPYC host build 3.3e-3 / 1.7e-3 and 3.1e-3 / 1.8e-3; ``NUMBA_CPU_NAME=generic``
    2.5e-3 / 1.7e-3 and 2.4e-3 / 1.3e-3: tolerances 7e-3 and 3.5e-3.  The bond terms
    (stored change + released + damage; 4.7e-2 to 1.3e-1 of the work) are what the test
    guards: the balance without them must miss by more than 5 x the tolerance, and each of
    breakage (SPB) and damage (DPB) alone must exceed the tolerance.  The record row
    carries them."""
    eng = _oedometer(model, **bonds)
    sim = eng.sim

    def corrected(e):  # platen work up to x_n (sim._wvel: the velocities the integrator used)
        return e["balance"] - 0.5 * sim.dt * float((sim.wall_force * sim._wvel).sum())

    def without_bonds(e):  # the balance as it would read if the bond terms were left out
        return corrected(e) - e["elastic_bond"] - e["dissipated_bond"]

    eng.advance(1)
    e0 = sim.energy()
    c0, n0 = corrected(e0), without_bonds(e0)
    dev = cdev = ndev = 0.0
    for _ in range(500):
        eng.advance(10)
        e = sim.energy()
        dev = max(dev, abs(e["balance"] - e0["balance"]))
        cdev = max(cdev, abs(corrected(e) - c0))
        ndev = max(ndev, abs(without_bonds(e) - n0))
    assert e["work"] > 0.0
    assert dev <= 7e-3 * e["work"]
    tol = 3.5e-3 * e["work"]
    assert cdev <= tol
    assert ndev > 5 * tol
    assert e["dissipated_bond_breakage"] > 0.0 and eng.bonds.counts()["broken"] > 0
    if model == "dpb":
        assert e["dissipated_bond_damage"] > tol
    else:
        assert e["dissipated_bond_breakage"] > tol and e["elastic_bond_contact"] > 0.0
    assert e["elastic"] == pytest.approx(e["elastic_normal"] + e["elastic_tangential"] + e["elastic_wall"] + e["elastic_bond"], rel=1e-12)
    row = eng.record()
    assert row["bond_elastic_energy"] == e["elastic_bond"] and row["bond_dissipated_energy"] == e["dissipated_bond"]
    assert row["energy_balance"] == e["balance"] and row["work"] == e["work"]


def test_bond_energies_survive_an_exact_restart():
    """The bond energy sums are part of the exact state: a run restarted from a state saved
    mid-way reports the same energy terms, bit for bit, as the uninterrupted run."""
    a = _oedometer("dpb", sigma0=2e5, tau0=2e5)
    a.advance(1500)
    st = a.get_state()
    a.advance(1500)
    b = _oedometer("dpb", sigma0=2e5, tau0=2e5)
    b.set_state(st)
    b.advance(1500)
    ea, eb = a.sim.energy(), b.sim.energy()
    assert ea["dissipated_bond_damage"] > 0.0 and ea["dissipated_bond_breakage"] > 0.0
    assert ea == eb


def test_energy_sums_switch_leaves_the_trajectory_and_gives_nan():
    """``contact_sums`` off also runs the bond kernel without its energy sums: the same bits
    (positions, bond actions, damage), and the bond terms are NaN as the contact ones (the
    stored ones while off, the accumulated ones from then on)."""
    runs = []
    for sums in (True, False):
        eng = _oedometer("dpb", sigma0=2e5, tau0=2e5)
        eng.sim.contact_sums = sums
        eng.advance(2000)
        runs.append(eng)
    a, b = runs
    assert a.sim.particles.position.tobytes() == b.sim.particles.position.tobytes()
    for k in ("fn", "fs", "mt", "mb", "damage", "status"):
        assert getattr(a.bonds, k).tobytes() == getattr(b.bonds, k).tobytes(), k
    ea, eb = a.sim.energy(), b.sim.energy()
    assert ea["dissipated_bond_damage"] > 0.0 and np.isfinite(ea["balance"])
    for k in ("elastic_bond", "dissipated_bond", "dissipated_bond_damage", "balance"):
        assert math.isnan(eb[k]), k
    b.sim.contact_sums = True
    b.advance(1)
    eb = b.sim.energy()
    assert np.isfinite(eb["elastic_bond"]) and math.isnan(eb["dissipated_bond"])
