"""NSCD steps against answers computed here, independently of the engine: the
Delassus blocks against W = H M^-1 H^T assembled from the geometry, isolated
contacts solved exactly in one sweep, a contact closing within a step ending it
touching, and the verification pass sweeping every candidate it adds.

Each of these catches a change that converged Gauss-Seidel sweeps would hide
(a wrong diagonal block only slows the sweeps down: their fixed point is the
same), or that only shows in the end-of-step geometry.
"""
import numpy as np
import pytest

from nscd import solver as S
from nscd.kernels import layout as K
from nscd.kernels.step import T_BOTTOM, T_GRAIN, T_TOP

RHO = 1000.0


# --------------------------------------------------------------------------- helpers
def _disk(R):
    m = RHO * np.pi * R * R
    return m, 0.5 * m * R * R


def h_rows(n, Ri, Rj, kind):
    """The rows of H^T (u_n, u_t) of one contact over the dofs
    (v_ix, v_iy, w_i, v_jx, v_jy, w_j) for a grain pair, (v_ix, v_iy, w_i, V_y)
    for a grain under the top wall (V_y its free y velocity), (v_ix, v_iy, w_i)
    on the kinematic bottom wall; n from body j to grain i, t = (-n_y, n_x),
    u_t = t . (v_i - v_j) - R_i w_i - R_j w_j (docs/spec/method.md §3)."""
    t = np.array([-n[1], n[0]])
    if kind == T_GRAIN:
        return np.array([[n[0], n[1], 0.0, -n[0], -n[1], 0.0],
                         [t[0], t[1], -Ri, -t[0], -t[1], -Rj]])
    if kind == T_TOP:
        return np.array([[n[0], n[1], 0.0, -n[1]], [t[0], t[1], -Ri, -t[1]]])
    return np.array([[n[0], n[1], 0.0], [t[0], t[1], -Ri]])


def exact_contact(W, q, mu):
    """The 2D Signorini-Coulomb solution of one contact, u = W r + q, by the
    enumeration of its cases (open, stick, slide either way), written here
    without the engine's local solvers."""
    if q[0] >= 0.0:
        return np.zeros(2)
    r = -np.linalg.solve(W, q)
    if r[0] >= 0.0 and abs(r[1]) <= mu * r[0]:
        return r
    for s in (1.0, -1.0):
        d = W[0, 0] - s * mu * W[0, 1]
        rn = -q[0] / d
        ut = q[1] + W[1, 0] * rn - W[1, 1] * s * mu * rn
        if rn >= 0.0 and s * ut >= 0.0:
            return np.array([rn, -s * mu * rn])
    raise AssertionError("no consistent branch")


def three_isolated_contacts(mu=0.4, top_mass=0.05, tol=1e-12, iter_max=1000):
    """A grain pair, a grain on a bottom wall disk and a grain under a top wall
    disk, far apart (no shared body), each touching at an oblique angle and
    pressed together: grains 0-1, 2 on bottom disk 0 (body 4), 3 under top
    disk 1 (body 5). Returns the system and the per-contact geometry."""
    R = np.array([0.010, 0.006, 0.008, 0.007])
    Rb, Rt = 0.009, 0.012
    ang = {T_GRAIN: np.radians(35.0), T_BOTTOM: np.radians(70.0), T_TOP: np.radians(-120.0)}
    n = {k: np.array([np.cos(a), np.sin(a)]) for k, a in ang.items()}
    touch = 1.0 - 1e-9  # a hair of overlap: closed at the mid-step configuration
    x = np.zeros((4, 2))
    x[1] = [0.1, 0.5]
    x[0] = x[1] + touch * (R[0] + R[1]) * n[T_GRAIN]
    wb = np.array([0.3, 0.5])
    x[2] = wb + touch * (R[2] + Rb) * n[T_BOTTOM]
    wt = np.array([0.5, 0.5])
    x[3] = wt + touch * (R[3] + Rt) * n[T_TOP]
    v = np.array([[-0.3, -0.2], [0.1, 0.25], [0.05, -0.4], [0.2, 0.3]])
    w = np.array([3.0, -5.0, 10.0, -2.0])
    p = S.Params(dt=1e-4, dver=0.002, length=10.0, mu_gg=mu, mu_gw=mu, tol=tol,
                 iter_max=iter_max, top_mass=top_mass, top_force_y=-0.5, series_every=10 ** 9)
    s = S.make_system(x, R, RHO, p, v=v, w=w, wall_centres=[wb, wt], wall_radius=[Rb, Rt],
                      wall_id=[0, 1], wvel=[[0.0, 0.0], [0.0, -0.05]])
    return s, n, R, (Rb, Rt)


def _contact_of(s, i):
    c = np.nonzero(s.ci[:s.nc] == i)[0]
    assert len(c) == 1
    return int(c[0])


# --------------------------------------------------------------------------- Delassus blocks
def test_delassus_blocks_are_those_of_the_assembled_w():
    """The per-contact blocks (W_nn, W_nt, W_tt) the sweeps use are the diagonal
    blocks of W = H M^-1 H^T built here from the geometry, for a grain pair, a
    grain on the bottom wall and a grain under the (free-in-y) top wall, whose
    W_nt = n_x n_y / M_w is not zero; and the diagonal blocks of the assembled
    W of the FCLIB export (nscd.export.assemble) are the same."""
    from nscd.export import assemble, free_velocities
    s, n, R, (Rb, Rt) = three_isolated_contacts()
    M = s.params.top_mass
    free = free_velocities(s)
    S.advance(s, 1)
    m = [_disk(r)[0] for r in R]
    I = [_disk(r)[1] for r in R]
    cases = {T_GRAIN: (0, np.diag([1 / m[0], 1 / m[0], 1 / I[0], 1 / m[1], 1 / m[1], 1 / I[1]]), R[1]),
             T_BOTTOM: (2, np.diag([1 / m[2], 1 / m[2], 1 / I[2]]), Rb),
             T_TOP: (3, np.diag([1 / m[3], 1 / m[3], 1 / I[3], 1 / M]), Rt)}
    prob = assemble(s, free)
    Wa = prob["W"].toarray()
    for kind, (i, Minv, Rj) in cases.items():
        c = _contact_of(s, i)
        assert s.ctype[c] == kind
        # the mid-step normal (velocities move the bodies by (1 - theta) dt v)
        nn = np.array([s.cnx[c], s.cny[c]])
        assert np.allclose(nn, n[kind], atol=1e-3)
        H = h_rows(nn, R[i], Rj, kind)
        W = H @ Minv @ H.T
        got = np.array([[s.cwnn[c], s.cwnt[c]], [s.cwnt[c], s.cwtt[c]]])
        tol = 1e-13 * np.abs(W).max()
        np.testing.assert_allclose(got, W, rtol=1e-12, atol=tol)
        a = int(np.nonzero(prob["contacts"] == c)[0][0])
        np.testing.assert_allclose(Wa[2 * a:2 * a + 2, 2 * a:2 * a + 2], W, rtol=1e-12, atol=tol)
        assert s.cinn[c] == pytest.approx(1.0 / W[0, 0], rel=1e-14)
        assert s.citt[c] == pytest.approx(1.0 / W[1, 1], rel=1e-14)
        if kind == T_TOP:
            assert abs(W[0, 1]) > 0.5 * abs(nn[0] * nn[1]) / M > 0  # really non-diagonal
        else:
            assert s.cwnt[c] == 0.0


@pytest.mark.parametrize("mu", [0.0, 0.03, 2.0])
def test_isolated_contacts_are_solved_exactly_in_one_sweep(mu):
    """Three contacts that share no body: the first sweep's exact local solves
    are the step's solution (the second sweep changes nothing), and the
    end-of-step velocities are those of the contact problem solved here with W
    from the geometry (sliding at mu = 0.03, sticking at mu = 2)."""
    s, n, R, (Rb, Rt) = three_isolated_contacts(mu=mu)
    M = s.params.top_mass
    dt = s.params.dt
    v0, w0, V0 = s.v.copy(), s.w.copy(), s.wvel[1, 1] + dt * s.params.top_force_y / M
    S.advance(s, 1)
    assert s.st[K.ST_SWEEPS] == 2 and s.st[K.ST_CRIT] < 1e-14 and s.st[K.ST_CONVERGED] == 1.0
    assert s.st[K.ST_NACTIVE] == 3
    regimes = []
    for i, j, kind, Rj in ((0, 1, T_GRAIN, R[1]), (2, None, T_BOTTOM, Rb), (3, None, T_TOP, Rt)):
        c = _contact_of(s, i)
        nn = np.array([s.cnx[c], s.cny[c]])
        H = h_rows(nn, R[i], Rj, kind)
        mi, Ii = _disk(R[i])
        if kind == T_GRAIN:
            mj, Ij = _disk(R[j])
            Minv = np.diag([1 / mi, 1 / mi, 1 / Ii, 1 / mj, 1 / mj, 1 / Ij])
            V = np.concatenate([v0[i], [w0[i]], v0[j], [w0[j]]])
        elif kind == T_TOP:
            Minv = np.diag([1 / mi, 1 / mi, 1 / Ii, 1 / M])
            V = np.concatenate([v0[i], [w0[i]], [V0]])
        else:
            Minv = np.diag([1 / mi, 1 / mi, 1 / Ii])
            V = np.concatenate([v0[i], [w0[i]]])
        W = H @ Minv @ H.T
        q = H @ V
        r = exact_contact(W, q, mu)
        Vend = V + Minv @ H.T @ r
        scale = np.abs(V).max() * max(R)
        got = np.concatenate([s.v[i], [s.w[i]]])
        np.testing.assert_allclose(got[:2], Vend[:2], rtol=0, atol=1e-12 * np.abs(V[:2]).max())
        assert abs(got[2] * R[i] - Vend[2] * R[i]) <= 1e-11 * scale / max(R)
        if kind == T_GRAIN:
            np.testing.assert_allclose(s.v[j], Vend[3:5], rtol=0, atol=1e-12 * np.abs(V[:2]).max())
            assert abs(s.w[j] - Vend[5]) * R[j] <= 1e-11 * scale / max(R)
        elif kind == T_TOP:
            assert s.wvel[1, 1] == pytest.approx(Vend[3], rel=1e-12)
        np.testing.assert_allclose([s.rn[c], s.rt[c]], r, rtol=1e-11, atol=0)
        regimes.append("stick" if abs(r[1]) < mu * r[0] * (1 - 1e-9) else "slide")
    if mu == 2.0:
        assert regimes == ["stick"] * 3
    elif mu == 0.03:
        assert regimes == ["slide"] * 3


# --------------------------------------------------------------------------- activation
@pytest.mark.parametrize("R2,vfac", [(0.01, 1.0), (0.004, 3.0)])
def test_a_contact_closing_within_the_step_ends_it_touching(R2, vfac):
    """Gap-aware activation: two disks approaching head-on with a positive gap
    g_h at the mid-step configuration that the step would more than close. The
    law u_n >= -g_h / (theta dt) makes the end-of-step gap g_h + theta dt u_n
    exactly zero (u_n >= -g_h / dt would leave half of it open); the disks
    then move together (e = 0)."""
    R1, V, dt = 0.01, 1.0, 1e-4
    p = S.Params(dt=dt, dver=0.002, length=10.0, tol=1e-13, iter_max=100, series_every=10 ** 9)
    th = p.theta
    g_h = 0.3 * th * dt * (1 + vfac) * V  # closed after 30 % of the theta part of the step
    # x at the start so that the mid-step gap (after (1 - theta) dt of approach) is g_h
    d0 = R1 + R2 + g_h + (1 - th) * dt * (1 + vfac) * V
    s = S.make_system([[1.0, 0.5], [1.0 + d0, 0.5]], [R1, R2], RHO, p,
                      v=[[V, 0.0], [-vfac * V, 0.0]])
    S.advance(s, 1)
    c = 0
    assert s.cgap[c] == pytest.approx(g_h, rel=1e-9) and s.rn[c] > 0.0
    gap_end = s.x[1, 0] - s.x[0, 0] - R1 - R2
    assert abs(gap_end) <= 1e-9 * dt * V, gap_end
    # the relative normal velocity is the one that just closes the gap
    assert s.v[0, 0] - s.v[1, 0] == pytest.approx(g_h / (th * dt), rel=1e-9)
    # momentum is shared (the impulse acts on both): a plastic impact within the step
    m1, m2 = _disk(R1)[0], _disk(R2)[0]
    assert m1 * s.v[0, 0] + m2 * s.v[1, 0] == pytest.approx(m1 * V - m2 * vfac * V, rel=1e-12)


# --------------------------------------------------------------------------- verification
def test_verification_pass_sweeps_every_candidate_it_adds():
    """A cascade that needs one verification round per contact: a light disk S
    squeezed between two disks of imposed velocity (inverse mass 0) closing
    head-on at +-v is ejected upwards at V = v cot(alpha) = 50 v, far faster
    than the bound on the approach speed that decides which candidates are
    iterated; above it a column of 10 disks separated by gaps g just above that
    bound. Each gap closes within the step (gap-aware rule: the relative speed
    left is c = g / (theta dt)), so disk m of the column ends at V - m c, and
    each round's verification finds only the next gap violated, after the disk
    below was set moving: 11 rounds. Every added contact must be swept: no gap
    of the column ends the step negative. (An 8-round cap left the last
    contact unswept and the step reported converged.)"""
    v, dt, th = 0.01, 1e-3, 0.5
    Rw, r, k = 0.01, 0.005, 10
    cot = 50.0
    alpha = np.arctan(1.0 / cot)
    a = (Rw + r) * np.cos(alpha)
    delta = (Rw + r) * np.sin(alpha)
    reach = th * dt * 2.0 * (2.0 * v)  # theta dt x the kernel's approach bound (walls at rest)
    g = 1.02 * reach
    # A, B touch S at the mid-step configuration: at the start (1 - theta) dt v further out
    sh = (1 - th) * dt * v
    x = [[-a - sh + 1.0, 0.5], [a + sh + 1.0, 0.5], [1.0, 0.5 + delta]]
    for m in range(k):
        x.append([1.0, 0.5 + delta + (m + 1) * (2 * r + g)])
    rad = [Rw, Rw] + [r] * (k + 1)
    n = len(rad)
    vel = np.zeros((n, 2))
    vel[0, 0], vel[1, 0] = v, -v
    inv_m = np.full(n, 1.0 / _disk(r)[0])
    inv_m[:2] = 0.0
    # the wedge is ill-conditioned for Gauss-Seidel: the extrapolation shortens it
    p = S.Params(dt=dt, theta=th, dver=0.002, length=10.0, tol=1e-10, iter_max=50000,
                 extrap_every=4, series_every=10 ** 9)
    s = S.make_system(x, rad, RHO, p, v=vel, inv_m=inv_m)
    S.advance(s, 1)
    assert s.st[K.ST_ADDED] == k            # S-G1 and the 9 gaps of the column
    assert s.st[K.ST_CONVERGED] == 1.0
    c = g / (th * dt)
    np.testing.assert_allclose(s.v[2:, 1], v * cot - np.arange(k + 1) * c, rtol=1e-5)
    np.testing.assert_allclose(s.v[2:, 0], 0.0, atol=1e-6 * v)
    gaps = np.diff(s.x[2:, 1]) - 2 * r
    assert gaps.min() >= -1e-6 * g, gaps
    assert s.st[K.ST_RES] < 1e-6


def test_series_kinetic_energy_is_the_bodies_translation_and_rotation():
    """The series' kinetic_energy column (kernel) is 1/2 m v^2 + 1/2 I w^2 of the
    grains, computed here from the masses of the disks."""
    s, n, R, _ = three_isolated_contacts()
    s.params.series_every = 1
    res = S.advance(s, 3)
    m = np.array([_disk(r)[0] for r in R])
    I = np.array([_disk(r)[1] for r in R])
    ke = 0.5 * (m @ np.sum(s.v ** 2, axis=1) + I @ s.w ** 2)
    assert abs(s.w).max() > 1.0  # rotation carries part of it
    assert res.series[-1, K.S_KE] == pytest.approx(ke, rel=1e-12)
