"""The MD contact energies (md_reference.common.contact_energy) on hand-built pairs.

Each case is a pair whose spring, dashpot and Coulomb state are set by hand, so
the elastic energy and the dissipated power are known in closed form: the
normal dashpot's eta_n (d delta/dt)^2, the tangential dashpot's eta_t |u_t|^2
below the Coulomb bound, the sliding power mu F_n |u_t| at it, with the
contact point's velocity from spin included (the lever arms' sign).
"""
from __future__ import annotations

import numpy as np
import pytest

from md_reference.common import contact_energy
from md_reference.mapping import soft_contact_parameters
from xval.scene import DEFAULT_SCENE_PATH, load_scene

R = 0.006          # both disks' radius [m]
M = 0.33           # both disks' mass [kg/m]


@pytest.fixture(scope="module")
def params():
    return soft_contact_parameters(load_scene(DEFAULT_SCENE_PATH), "lammps")


def _pair(params, *, delta, v_rel, omega=(0.0, 0.0), f_t=0.0, n=(0.0, 1.0), mu=None,
          wall=False):
    """Disk 0 above disk 1 along n, overlapping by delta, disk 0 moving at v_rel
    relative to disk 1; normal force = spring + dashpot, tangential force f_t along
    t = z x n (given). Returns (contacts, v, omega, radius, pair_mass, eta_n)."""
    n = np.asarray(n, np.float64) / np.hypot(*n)
    dist = 2 * R - delta
    v = np.array([v_rel, [0.0, 0.0]], np.float64)
    meff = M * M / (2 * M)
    eta = params.damping_coefficient(meff)
    u_n = float(np.dot(v_rel, n))
    f_n = params.k_n * delta - eta * u_n
    t = np.array([-n[1], n[0]])
    force = f_n * n + f_t * t
    contacts = {"i": np.array([0]), "j": np.array([1]), "force": force[None, :],
                "branch": (dist * n)[None, :]}
    n_grains = 1 if wall else 2
    return (contacts, v, np.asarray(omega, np.float64), np.full(2, R), np.full(2, M), eta,
            n_grains)


def test_normal_dashpot_and_spring(params):
    """Approaching pair below the Coulomb bound: D = eta_n u_n^2, E = 1/2 k_n delta^2."""
    delta, u = 2e-6, -0.03
    c, v, w, r, m, eta, ng = _pair(params, delta=delta, v_rel=[0.0, u])
    e = contact_energy(c, v, w, r, m, params, n_grains=ng, tangential_damping_ratio=0.5)
    assert e.normal_rate == pytest.approx(eta * u * u, rel=1e-12)
    assert e.tangential_rate == pytest.approx(0.0, abs=1e-15)
    assert e.elastic == pytest.approx(0.5 * params.k_n * delta ** 2, rel=1e-12)
    # separating: the dashpot still dissipates (the sign of u_n does not matter)
    c, v, w, r, m, eta, ng = _pair(params, delta=delta, v_rel=[0.0, -u])
    e = contact_energy(c, v, w, r, m, params, n_grains=ng, tangential_damping_ratio=0.5)
    assert e.normal_rate == pytest.approx(eta * u * u, rel=1e-12) and e.normal_rate > 0


def test_tangential_dashpot_below_the_bound(params):
    """Sticking pair: D_t = eta_t |u_t|^2, E_t = |F_t + eta_t u_t|^2 / 2 k_t."""
    delta, ut, ratio = 2e-6, 0.01, 0.5
    fn = params.k_n * delta
    f_t = -0.2 * params.friction * fn        # well below mu F_n
    c, v, w, r, m, eta, ng = _pair(params, delta=delta, v_rel=[-ut, 0.0], f_t=f_t)
    e = contact_energy(c, v, w, r, m, params, n_grains=ng, tangential_damping_ratio=ratio)
    # t = z x n = (-1, 0): u_t = -ut x = +ut t
    eta_t = ratio * eta
    assert e.sliding == 0
    assert e.tangential_rate == pytest.approx(eta_t * ut * ut, rel=1e-12)
    f_el = f_t + eta_t * ut
    assert e.elastic == pytest.approx(0.5 * params.k_n * delta ** 2 + f_el ** 2 / (2 * params.k_t),
                                      rel=1e-12)


def test_sliding_power_from_spin_has_the_right_lever_arm(params):
    """Disk 0 on top spinning counter-clockwise, no translation: its contact point
    (at the bottom) moves at +omega R in x against disk 1's, friction on disk 0
    points to -x at mu F_n: D = mu F_n omega R (positive), the same with disk 1
    spinning the other way (both lever arms add)."""
    delta, om = 2e-6, 3.0
    fn = params.k_n * delta
    mu = params.friction
    # t = (-1, 0): friction along -x is +mu F_n along t
    for omega, slip in (((om, 0.0), om * R), ((0.0, om), om * R), ((om, om), 2 * om * R)):
        c, v, w, r, m, eta, ng = _pair(params, delta=delta, v_rel=[0.0, 0.0], omega=omega,
                                       f_t=mu * fn)
        e = contact_energy(c, v, w, r, m, params, n_grains=ng, tangential_damping_ratio=0.0)
        assert e.sliding == 1
        assert e.tangential_rate == pytest.approx(mu * fn * slip, rel=1e-9)
        assert e.tangential_rate > 0
    # a grain-wall pair slides at the wall friction, a grain-grain one at the grains':
    # a force between the two coefficients slides on one and sticks on the other
    import dataclasses
    p2 = dataclasses.replace(params, friction=0.3, wall_friction=0.6)
    for wall, sliding in ((True, 0), (False, 1)):
        c, v, w, r, m, eta, ng = _pair(p2, delta=delta, v_rel=[0.0, 0.0], omega=(om, 0.0),
                                       f_t=0.45 * fn, wall=wall)
        e = contact_energy(c, v, w, r, m, p2, n_grains=ng, tangential_damping_ratio=0.0)
        assert e.sliding == sliding
        assert e.tangential_rate == pytest.approx(sliding * 0.45 * fn * om * R, abs=1e-12)


def test_mass_velocity_damping(params):
    """md.damping = "mass_velocity": eta_n = eta_n0 m_eff enters the tangential dashpot."""
    import dataclasses
    pm = dataclasses.replace(params, damping="mass_velocity")
    delta, ut, ratio = 2e-6, 0.01, 0.5
    f_t = -0.2 * pm.friction * pm.k_n * delta
    c, v, w, r, m, eta, ng = _pair(pm, delta=delta, v_rel=[-ut, 0.0], f_t=f_t)
    e = contact_energy(c, v, w, r, m, pm, n_grains=ng, tangential_damping_ratio=ratio)
    eta_t = ratio * pm.eta_n0 * (M / 2)
    assert e.tangential_rate == pytest.approx(eta_t * ut * ut, rel=1e-12)


def test_frictionless_pairs_lose_nothing_tangentially(params):
    """mu = 0 (F_t = 0): no tangential dissipation whatever the slip."""
    import dataclasses
    p0 = dataclasses.replace(params, friction=0.0, wall_friction=0.0)
    c, v, w, r, m, eta, ng = _pair(p0, delta=2e-6, v_rel=[0.05, 0.0], omega=(2.0, 1.0))
    e = contact_energy(c, v, w, r, m, p0, n_grains=ng, tangential_damping_ratio=0.5)
    assert e.tangential_rate == 0.0 and e.sliding == 1


def test_no_pairs():
    e = contact_energy({"i": np.zeros(0, int), "j": np.zeros(0, int), "force": np.zeros((0, 2)),
                        "branch": np.zeros((0, 2))}, np.zeros((2, 2)), np.zeros(2), np.ones(2),
                       np.ones(2), None, n_grains=2, tangential_damping_ratio=0.0)
    assert e.elastic == 0.0 and e.dissipation_rate == 0.0


def test_liggghts_top_wall_pairs_get_the_step_s_own_forces():
    """md_reference.liggghts.adapter.top_wall_step_forces: a grain under the top wall
    (n from the wall disk to the grain = -y), the wall 0.1 m/s faster upward at
    the end of the step than at its half step: the step's dashpot pushed less,
    F_n = F_n,rec - eta dv . n = 10 + 2 x 0.1; a tangential force the recomputation
    capped at its own mu F_n is the step's cap mu F_n instead; one below the cap
    and a grain-grain pair are left alone."""
    from md_reference.liggghts.adapter import top_wall_step_forces
    first_top = 5
    contacts = {"i": np.array([0, 1, 2]), "j": np.array([first_top, first_top + 1, 3]),
                "branch": np.array([[0.0, -1.0], [0.0, -1.0], [1.0, 0.0]]),
                "force": np.array([[5.0, -10.0], [3.0, -10.0], [7.0, 1.0]]),
                "active": np.array([1, 1, 1], np.int8)}
    out = top_wall_step_forces(contacts, np.array([0.0, 0.1]), np.full(3, 2.0), np.full(3, 0.5),
                               first_top)
    f = out["force"]
    assert f[0] == pytest.approx([0.5 * 10.2, -10.2], rel=1e-14)   # capped: mu F_n of the step
    assert f[1] == pytest.approx([3.0, -10.2], rel=1e-14)          # below the cap: the spring
    assert np.array_equal(f[2], [7.0, 1.0]) and out["active"].tolist() == [1, 1, 1]
    assert np.array_equal(contacts["force"][0], [5.0, -10.0])      # the input is not changed
    # a wall pulled away fast enough makes the pair attractive in the step: inactive
    away = top_wall_step_forces(contacts, np.array([0.0, -6.0]), np.full(3, 2.0), np.full(3, 0.5),
                                first_top)
    assert away["force"][0][1] == pytest.approx(2.0) and away["active"].tolist() == [0, 0, 1]
