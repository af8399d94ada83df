"""Two-disk collisions against closed-form post-collision velocities (docs/spec/method.md §3).

Closed form (Newton restitution + Coulomb, impulsive): with n from disk 2 to
disk 1 at impact, W_nn = 1/m1 + 1/m2, W_tt = W_nn + R1^2/I1 + R2^2/I2,
P_n = -(1 + e) u_n^- / W_nn; P_t = -u_t^- / W_tt if |.| <= mu P_n (stick:
u_t^+ = 0), else -mu P_n sign(u_t^-) (slide).
"""
import numpy as np
import pytest

from nscd import solver as S
from nscd.kernels import layout as K

RHO = 1000.0


def closed_form(x1, x2, v1, v2, w1, w2, R1, R2, e, mu):
    m1, m2 = RHO * np.pi * R1 ** 2, RHO * np.pi * R2 ** 2
    I1, I2 = 0.5 * m1 * R1 ** 2, 0.5 * m2 * R2 ** 2
    d = np.asarray(x1) - np.asarray(x2)
    n = d / np.linalg.norm(d)
    t = np.array([-n[1], n[0]])
    du = np.asarray(v1) - np.asarray(v2)
    un, ut = du @ n, du @ t - (R1 * w1 + R2 * w2)
    wnn = 1 / m1 + 1 / m2
    wtt = wnn + R1 ** 2 / I1 + R2 ** 2 / I2
    pn = -(1 + e) * un / wnn
    pt = -ut / wtt
    stick = abs(pt) <= mu * pn
    if not stick:
        pt = -mu * pn * np.sign(ut)
    P = pn * n + pt * t
    return (np.asarray(v1) + P / m1, np.asarray(v2) - P / m2,
            w1 - R1 * pt / I1, w2 - R2 * pt / I2, stick)


def collide(R1, R2, b, V, e, mu, spin=0.0, activation="closed", dt=1e-6, vt=0.0, gap0=None):
    """Disk 1 moving at (V, vt) towards disk 2 at rest, impact parameter b [m].

    Returns the system after the collision and the analytic impact state
    (positions at first touch)."""
    p = S.Params(dt=dt, dver=0.2 * R1, length=10.0, e=e, mu_gg=mu, activation=activation,
                 tol=1e-13, iter_max=1000, series_every=10 ** 9)
    gap0 = 0.01 * R1 if gap0 is None else gap0
    # disk 2 at origin; disk 1 on the line y = b, approaching along +x
    x2 = np.array([5.0, 0.0])
    c = R1 + R2
    x_touch = x2 + np.array([-np.sqrt(c * c - b * b), b])
    x1 = x_touch - np.array([V, vt]) / np.hypot(V, vt) * gap0
    s = S.make_system([x1, x2], [R1, R2], RHO, p, v=[[V, vt], [0.0, 0.0]], w=[spin, 0.0])
    n_steps = int(3 * gap0 / np.hypot(V, vt) / dt) + 50
    S.advance(s, n_steps)
    return s, x_touch, x2


CASES = [  # R1, R2, b/(R1+R2), e, mu, spin
    (0.01, 0.01, 0.0, 0.0, 0.0, 0.0),
    (0.01, 0.015, 0.0, 0.5, 0.0, 0.0),
    (0.01, 0.007, 0.0, 1.0, 0.0, 0.0),
    (0.01, 0.012, 0.5, 0.0, 0.0, 0.0),
    (0.01, 0.012, 0.5, 0.5, 0.3, 0.0),   # oblique, friction
    (0.01, 0.012, 0.3, 1.0, 0.3, 0.0),
    (0.01, 0.012, 0.6, 0.0, 0.05, 0.0),  # slides (small mu)
    (0.01, 0.012, 0.2, 0.5, 1.0, 0.0),   # sticks (large mu)
    (0.01, 0.01, 0.0, 0.5, 0.3, 200.0),  # head-on with spin
]


@pytest.mark.parametrize("R1,R2,bf,e,mu,spin", CASES)
def test_two_disk_collision_matches_closed_form(R1, R2, bf, e, mu, spin):
    V = 1.0
    s, xt, x2 = collide(R1, R2, bf * (R1 + R2), V, e, mu, spin=spin)
    v1, v2, w1, w2, stick = closed_form(xt, x2, [V, 0.0], [0.0, 0.0], spin, 0.0, R1, R2, e, mu)
    # the solver's contact normal is taken at the mid-step configuration,
    # which differs from the touch normal by O(V dt / R) ~ 1e-4
    tol = 2e-3
    assert np.allclose(s.v[0], v1, atol=tol * V), (s.v[0], v1)
    assert np.allclose(s.v[1], v2, atol=tol * V), (s.v[1], v2)
    wscale = V / R1
    assert abs(s.w[0] - w1) <= tol * wscale + 1e-3 * abs(spin)
    assert abs(s.w[1] - w2) <= tol * wscale


@pytest.mark.parametrize("R1,R2,bf,e,mu,spin", CASES)
def test_dissipation_summed_from_the_contacts_is_the_collision_loss(R1, R2, bf, e, mu, spin):
    """The engine's dissipation D = -sum r . (u(t) + u(t+dt)) / 2 over the steps
    (summed from the contact, not from the bodies) is the kinetic energy lost,
    to rounding, and the closed-form loss of the impulsive collision (to the
    mid-step normal's O(V dt / R)); 0 for the elastic frictionless cases."""
    V = 1.0
    m1, m2 = RHO * np.pi * R1 ** 2, RHO * np.pi * R2 ** 2
    I1 = 0.5 * m1 * R1 ** 2
    ke0 = 0.5 * m1 * V ** 2 + 0.5 * I1 * spin ** 2
    s, xt, x2 = collide(R1, R2, bf * (R1 + R2), V, e, mu, spin=spin)
    D = s.FS[K.FS_DISS]
    assert D == pytest.approx(ke0 - s.kinetic_energy(), abs=1e-12 * ke0)
    v1, v2, w1, w2, _ = closed_form(xt, x2, [V, 0.0], [0.0, 0.0], spin, 0.0, R1, R2, e, mu)
    ke1 = 0.5 * (m1 * v1 @ v1 + m2 * v2 @ v2 + I1 * w1 ** 2 + 0.5 * m2 * R2 ** 2 * w2 ** 2)
    assert D == pytest.approx(ke0 - ke1, abs=3e-3 * ke0)
    assert D >= -1e-12 * ke0
    assert s.FS[K.FS_W_DRIVE] == 0.0 and s.FS[K.FS_W_EXT] == 0.0


def _slip_after(s, R1, R2):
    """The solver's tangential relative velocity at the contact after the impact
    (u_t = t . (v1 - v2) - R1 w1 - R2 w2 in the final frame) [m/s]."""
    d = s.x[0] - s.x[1]
    n = d / np.linalg.norm(d)
    t = np.array([-n[1], n[0]])
    return (s.v[0] - s.v[1]) @ t - (R1 * s.w[0] + R2 * s.w[1])


def test_stick_slide_switch_with_friction():
    """Below the critical mu the solver's collision slides (the contact leaves
    with slip), above it sticks (no slip): the regime read from the solver's
    velocities agrees with the closed form at every mu, and the sequence
    crosses the switch."""
    R, b, V, e = 0.01, 0.8, 1.0, 0.0
    mus = [0.05, 0.1, 0.2, 0.4, 0.8]
    sticks = []
    for mu in mus:
        s, xt, x2 = collide(R, R, b * 2 * R, V, e, mu)
        v1, v2, w1, w2, stick = closed_form(xt, x2, [V, 0], [0, 0], 0, 0, R, R, e, mu)
        assert np.allclose(s.v[0], v1, atol=3e-3) and np.allclose(s.v[1], v2, atol=3e-3)
        slip = abs(_slip_after(s, R, R))
        solver_sticks = slip < 1e-3 * V
        assert solver_sticks == stick, (mu, slip, stick)
        if not stick:
            assert slip > 0.05 * V  # a real slip, not round-off
        sticks.append(solver_sticks)
    assert not sticks[0] and sticks[-1]  # the solver's sequence crosses the switch


@pytest.mark.parametrize("bf,mu", [(0.0, 0.0), (0.5, 0.3), (0.7, 0.05)])
def test_gap_rule_gives_the_plastic_collision(bf, mu):
    """e = 0 with the gap-aware rule: the same post-collision state as the closed form."""
    R1, R2, V = 0.01, 0.012, 1.0
    s, xt, x2 = collide(R1, R2, bf * (R1 + R2), V, 0.0, mu, activation="gap")
    v1, v2, w1, w2, _ = closed_form(xt, x2, [V, 0.0], [0.0, 0.0], 0.0, 0.0, R1, R2, 0.0, mu)
    assert np.allclose(s.v[0], v1, atol=2e-3) and np.allclose(s.v[1], v2, atol=2e-3)
    # gap-aware: the step where the gap closes ends touching, with the approach
    # speed left at -g_h / (theta dt); the next step removes it, leaving an overlap
    # of at most (1 - theta) dt V (the closed rule leaves up to dt V)
    d = np.linalg.norm(s.x[0] - s.x[1])
    dt = s.params.dt
    assert d >= R1 + R2 - 0.5 * dt * V * (1 + 1e-6)


def test_collision_error_is_first_order_in_dt():
    """Oblique collision: the normal error of the mid-step frame shrinks ~ dt
    (the impact placed at the same fraction of a step for every dt)."""
    R1, R2, V, e, mu = 0.01, 0.012, 1.0, 0.5, 0.3
    b = 0.5 * (R1 + R2)
    errs = []
    dts = [4e-5, 2e-5, 1e-5]
    for dt in dts:
        s, xt, x2 = collide(R1, R2, b, V, e, mu, dt=dt, gap0=10.3 * V * dt)
        v1, *_ = closed_form(xt, x2, [V, 0], [0, 0], 0, 0, R1, R2, e, mu)
        errs.append(np.linalg.norm(s.v[0] - v1))
    order = np.polyfit(np.log(dts), np.log(errs), 1)[0]
    assert 0.6 < order < 1.6, (errs, order)
    assert errs[-1] < 2e-3


def test_frictional_gas_never_gains_energy_in_a_step():
    """Frictional, plastic collisions of many disks with no walls (periodic in x,
    free in y, no gravity, e = 0): by Signorini-Coulomb the impulses do no positive
    work on the end-of-step velocities (r . u+ <= 0), so with theta = 1/2 the
    kinetic energy never grows in a step, by at least the impulses' own kinetic
    energy 1/2 r W r: KE(t) - KE(t+dt) >= KE(v(t+dt) - v(t)). A friction or a
    normal law of the wrong sign would inject energy. (Momentum is conserved by
    construction, +-r on the two bodies, so it is not tested.)"""
    rng = np.random.default_rng(7)
    n = 40
    L = 0.4
    side = int(np.ceil(np.sqrt(n)))
    g = (np.arange(side) + 0.5) * L / side
    X, Y = np.meshgrid(g, g)
    x = np.column_stack([X.ravel(), Y.ravel()])[:n]
    rad = rng.uniform(0.022, 0.028, n)
    v = rng.normal(scale=0.5, size=(n, 2))
    p = S.Params(dt=1e-4, dver=0.003, length=L, e=0.0, mu_gg=0.4, tol=1e-10, iter_max=5000)
    s = S.make_system(x, rad, RHO, p, v=v, w=rng.normal(scale=10, size=n))
    m = 1 / s.inv_m
    I = 1 / s.inv_I
    KE0 = s.kinetic_energy()
    hits = 0
    d0 = s.FS[K.FS_DISS]
    for _ in range(1500):
        v0, w0, ke0 = s.v.copy(), s.w.copy(), s.kinetic_energy()
        S.advance(s, 1)
        jump = 0.5 * (m @ np.sum((s.v - v0) ** 2, axis=1) + I @ (s.w - w0) ** 2)
        loss = ke0 - s.kinetic_energy()
        assert loss >= jump - 1e-9 * KE0, (loss, jump)
        # the dissipation summed from the contacts is that loss
        assert s.FS[K.FS_DISS] - d0 == pytest.approx(loss, abs=1e-9 * KE0)
        d0 = s.FS[K.FS_DISS]
        hits += jump > 1e-6 * KE0
    assert hits > 30  # collisions happened
    assert s.kinetic_energy() < 0.9 * KE0  # and dissipated


def test_elastic_frictionless_gas_conserves_energy():
    """e = 1, mu = 0, closed rule: each impact reverses u_n, so KE is conserved."""
    rng = np.random.default_rng(8)
    n = 30
    L = 0.5
    g = (np.arange(6) + 0.5) * L / 6
    X, Y = np.meshgrid(g, g)
    x = np.column_stack([X.ravel(), Y.ravel()])[:n]
    rad = rng.uniform(0.03, 0.038, n)
    p = S.Params(dt=1e-4, dver=0.004, length=L, e=1.0, activation="closed", tol=1e-12,
                 iter_max=2000)
    s = S.make_system(x, rad, RHO, p, v=rng.normal(scale=0.5, size=(n, 2)))
    KE0 = s.kinetic_energy()
    S.advance(s, 2000)
    st = S.SolverStats.from_system(s)
    assert st.active_mean * st.steps > 20
    assert abs(s.kinetic_energy() - KE0) <= 1e-6 * KE0
