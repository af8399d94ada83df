"""Gravity cases with analytic answers: incline, loaded column, frictional pile,
energy balance.

The incline is built by rotating gravity: g = g0 (sin theta, -cos theta) over
a flat support, one kinematic wall disk of radius 1000 m (its top surface
deviates from a plane by x^2 / (2 R) = 5e-6 m over the 0.1 m the disk travels,
a tilt of 1e-4 rad).
"""
import numpy as np
import pytest

from nscd import solver as S
from nscd.kernels import layout as K

RHO = 2000.0
G0 = 9.81


def incline(theta, mu, T=0.1, dt=1e-4, r=0.01):
    RW = 1000.0
    p = S.Params(dt=dt, dver=0.2 * r, length=5.0, mu_gw=mu, tol=1e-12, iter_max=100,
                 gravity=(G0 * np.sin(theta), -G0 * np.cos(theta)))
    s = S.make_system([[1.0, r]], [r], RHO, p, wall_centres=[[1.0, -RW]], wall_radius=RW,
                      wall_id=[0])
    S.advance(s, int(round(T / dt)))
    return s


@pytest.mark.parametrize("theta_deg", [10.0, 30.0, 40.0])
def test_disk_rolls_without_slipping_below_the_critical_angle(theta_deg):
    mu = 0.29  # tan(theta) <= 3 mu = 0.87 up to 41 deg
    th = np.radians(theta_deg)
    assert np.tan(th) <= 3 * mu
    T, r = 0.1, 0.01
    s = incline(th, mu, T=T, r=r)
    a = 2.0 / 3.0 * G0 * np.sin(th)
    assert s.v[0, 0] == pytest.approx(a * T, rel=2e-3)
    assert abs(s.v[0, 1]) < 1e-4 * a * T  # the support curvature: v D / R_w
    assert s.w[0] == pytest.approx(-s.v[0, 0] / r, rel=1e-6)  # no slip at the contact


@pytest.mark.parametrize("theta_deg", [45.0, 60.0])
def test_disk_slides_and_spins_up_above_the_critical_angle(theta_deg):
    mu = 0.29
    th = np.radians(theta_deg)
    assert np.tan(th) > 3 * mu
    T, r = 0.1, 0.01
    s = incline(th, mu, T=T, r=r)
    a = G0 * (np.sin(th) - mu * np.cos(th))
    alpha = 2.0 * mu * G0 * np.cos(th) / r  # torque mu m g cos / I, I = m r^2 / 2
    assert s.v[0, 0] == pytest.approx(a * T, rel=2e-3)
    assert s.w[0] == pytest.approx(-alpha * T, rel=2e-3)
    assert -s.w[0] * r < s.v[0, 0]  # slipping


def test_frictionless_incline_has_free_sliding_and_no_spin():
    th = np.radians(20.0)
    s = incline(th, 0.0)
    assert s.v[0, 0] == pytest.approx(G0 * np.sin(th) * 0.1, rel=2e-3)
    assert s.w[0] == 0.0


def test_loaded_vertical_column_carries_the_load_exactly():
    """A column of disks on a fixed wall disk under gravity and a loaded top
    wall: the force between each grain and the one below equals the top load
    + the top wall's weight + the weight of the grains above (determinate)."""
    radii = np.array([0.01, 0.015, 0.008, 0.012])
    rb, rt = 0.01, 0.01
    y = [rb + radii[0]]
    for k in range(1, len(radii)):
        y.append(y[-1] + radii[k - 1] + radii[k])
    ytop = y[-1] + radii[-1] + rt
    F, M = 50.0, 0.3
    p = S.Params(dt=1e-4, dver=0.002, length=1.0, mu_gg=0.3, mu_gw=0.3, tol=1e-13,
                 iter_max=20000, gravity=(0.0, -G0), top_mass=M, top_force_y=-F)
    x = np.column_stack([np.full(len(radii), 0.5), y])
    s = S.make_system(x, radii, RHO, p, wall_centres=[[0.5, 0.0], [0.5, ytop]],
                      wall_radius=[rb, rt], wall_id=[0, 1])
    S.advance(s, 20)
    m = RHO * np.pi * radii ** 2
    c = s.contacts()
    assert len(c["i"]) == len(radii) + 1
    n = len(radii)
    for i, j, f in zip(c["i"], c["j"], c["force"]):
        # the body above in the pair, and the force on it
        if j == n + 1:      # grain i under the top wall: f on i is downward load
            expected = F + M * G0
            assert f[1] == pytest.approx(-expected, rel=1e-9)
        elif j == n:        # grain i on the bottom wall disk
            assert f[1] == pytest.approx(F + M * G0 + m.sum() * G0, rel=1e-9)
        else:               # i below j: f on i points down, the load of j and above
            expected = F + M * G0 + m[j:].sum() * G0
            assert f[1] == pytest.approx(-expected, rel=1e-9)
        assert abs(f[0]) < 1e-9 * abs(f[1])
    assert np.abs(s.v).max() < 1e-10 and abs(s.wvel[1, 1]) < 1e-10


def _pile(n=12, mu=0.5, tol=1e-8, seed=2, steps=6000, series_every=10, extrap_every=0):
    """Grains dropped on a rough bottom wall (periodic), settled under gravity."""
    rng = np.random.default_rng(seed)
    L, rw = 0.1, 0.005
    nw = 10
    wall = np.column_stack([(np.arange(nw) + 0.5) * L / nw, np.zeros(nw)])
    rad = rng.uniform(0.005, 0.008, n)
    cols = 5
    x = np.column_stack([(np.arange(n) % cols + 0.5) * L / cols + rng.uniform(-1e-3, 1e-3, n),
                         0.02 + 0.018 * (np.arange(n) // cols)])
    p = S.Params(dt=1e-4, dver=0.001, length=L, mu_gg=mu, mu_gw=mu, tol=tol, iter_max=5000,
                 gravity=(0.0, -G0), series_every=series_every, h_ref=1.0,
                 extrap_every=extrap_every)
    s = S.make_system(x, rad, RHO, p, wall_centres=wall, wall_radius=rw, wall_id=np.zeros(nw))
    return s


@pytest.mark.parametrize("extrap_every", [0, 4])
def test_frictional_pile_support_equals_its_weight(extrap_every):
    """Indeterminate forces, determinate resultant: after settling, the grains'
    force on the bottom wall is their weight (and no net x force); with and
    without the Aitken extrapolation of the NLGS iterates (the scenes' default)."""
    s = _pile(extrap_every=extrap_every)
    res = S.advance(s, 6000)
    W = (RHO * np.pi * s.rad ** 2).sum() * G0
    assert s.kinetic_energy() < 1e-12 * W * 0.1
    fb = res.series[-1, [K.S_WFB_X, K.S_WFB_Y]]
    assert fb[1] == pytest.approx(-W, rel=1e-6)
    assert abs(fb[0]) < 1e-6 * W
    c = s.contacts(active_only=True)
    assert len(c["i"]) >= len(s.rad)  # every grain supported (a pile, not a column)


@pytest.mark.parametrize("extrap_every", [0, 4])
def test_energy_balance_of_a_falling_frictional_pile(extrap_every):
    """Contacts only dissipate: in every step the impulses do no positive work
    on the end-of-step velocities (Signorini with e = 0, the gap rule's
    u_n = -g / (theta dt) <= 0, Coulomb's r_t u_t <= 0), so the kinetic energy
    the contacts remove from the free velocities v_f = v + dt g is at least the
    impulses' own, KE(v_f) - KE(v+) >= KE_M(v+ - v_f) (= 1/2 r W r), computed
    from body velocities only; and the cumulative dissipation W_gravity - dKE
    (theta = 1/2, kinematic wall at rest) is >= 0 and grows with the impacts.
    With and without the Aitken extrapolation. (The per-step identity
    W_gravity - dKE = -sum r . (u+ + u-) / 2 holds for any impulses with
    consistent velocities, so it is not tested.)"""
    s = _pile(tol=1e-10, seed=5, extrap_every=extrap_every)
    m = 1 / s.inv_m
    I = 1 / s.inv_I
    L = s.params.length
    W_scale = (m * G0).sum() * 0.05
    Dcum = 0.0
    g = np.array(s.params.gravity)
    dt = s.params.dt

    def ke(v, w):
        return 0.5 * (m @ np.sum(v ** 2, axis=1) + I @ w ** 2)

    worst = np.inf
    for step in range(1500):
        x0, v0, w0, ke0 = s.x.copy(), s.v.copy(), s.w.copy(), s.kinetic_energy()
        S.advance(s, 1)
        vf = v0 + dt * g
        loss = ke(vf, w0) - ke(s.v, s.w)
        jump = ke(s.v - vf, s.w - w0)
        worst = min(worst, (loss - jump) / W_scale)
        assert loss >= jump - 1e-9 * W_scale, (step, loss, jump)
        dx = s.x - x0
        dx[:, 0] -= L * np.round(dx[:, 0] / L)
        Wg = (m[:, None] * g[None, :] * dx).sum()
        Dcum += Wg - (s.kinetic_energy() - ke0)
        assert Dcum >= -1e-9 * W_scale
    assert Dcum > 1e-3 * W_scale  # impacts dissipated
