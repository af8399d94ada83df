"""FCLIB local problems (nscd.fclib) and the assembled-W NLGS (nscd.local_problem)."""
from __future__ import annotations

import h5py
import numpy as np
import pytest
import scipy.sparse as sp

from nscd.fclib import (
    INFO_STRINGS,
    check_residual,
    export_solved,
    read_problem,
    write_problem,
)
from nscd.local_problem import local_residual, local_solve, residual, solve


# --------------------------------------------------------------------------- builders
def random_disk_problem(seed=7, n_grains=20, n_pair=19, n_wall=6, wall_mass=3.0):
    """W = G M^-1 G^T for random disks plus a wall translating in y only.

    Bodies: grains 0..n-1 with dofs (vx, vy, omega), then one wall body with
    the single dof vy (x imposed, no rotation). Contact a between body 1 (i)
    and body 2 (j or the wall), n from 2 to 1, t = (-n_y, n_x):
    u_n = n . (v1 - v2), u_t = t . (v1 - v2) - R1 w1 - R2 w2.

    Returns:
        (W csr, q, mu, wall_rows) with wall_rows the contact indices on the wall.
    """
    rng = np.random.default_rng(seed)
    radius = rng.uniform(0.8, 1.2, n_grains)
    mass = np.pi * radius**2
    inertia = 0.5 * mass * radius**2
    ndof = 3 * n_grains + 1
    inv_m = np.zeros(ndof)
    inv_m[0 : 3 * n_grains : 3] = 1.0 / mass
    inv_m[1 : 3 * n_grains : 3] = 1.0 / mass
    inv_m[2 : 3 * n_grains : 3] = 1.0 / inertia
    inv_m[-1] = 1.0 / wall_mass
    n_c = n_pair + n_wall
    G = np.zeros((2 * n_c, ndof))
    pairs = set()
    a = 0
    while a < n_pair:
        i, j = rng.choice(n_grains, 2, replace=False)
        if (i, j) in pairs or (j, i) in pairs:
            continue
        pairs.add((i, j))
        ang = rng.uniform(0, 2 * np.pi)
        n = np.array([np.cos(ang), np.sin(ang)])
        t = np.array([-n[1], n[0]])
        G[2 * a, 3 * i : 3 * i + 2] = n
        G[2 * a, 3 * j : 3 * j + 2] = -n
        G[2 * a + 1, 3 * i : 3 * i + 2] = t
        G[2 * a + 1, 3 * j : 3 * j + 2] = -t
        G[2 * a + 1, 3 * i + 2] = -radius[i]
        G[2 * a + 1, 3 * j + 2] = -radius[j]
        a += 1
    wall_rows = []
    for i in rng.choice(n_grains, n_wall, replace=False):
        ang = rng.uniform(0.2 * np.pi, 0.8 * np.pi)  # the wall below: n_y > 0, oblique (rough)
        n = np.array([np.cos(ang), np.sin(ang)])
        t = np.array([-n[1], n[0]])
        G[2 * a, 3 * i : 3 * i + 2] = n
        G[2 * a, -1] = -n[1]
        G[2 * a + 1, 3 * i : 3 * i + 2] = t
        G[2 * a + 1, 3 * i + 2] = -radius[i]
        G[2 * a + 1, -1] = -t[1]
        wall_rows.append(a)
        a += 1
    W = sp.csr_matrix(G @ (inv_m[:, None] * G.T))
    W.eliminate_zeros()
    q = np.empty(2 * n_c)
    q[0::2] = rng.normal(-0.5, 1.0, n_c)
    q[1::2] = rng.normal(0.0, 1.0, n_c)
    mu = rng.uniform(0.0, 0.8, n_c)
    mu[rng.choice(n_c, 3, replace=False)] = 0.0
    return W, q, mu, np.array(wall_rows)


def naive_diagonal_projection(w_nn, w_tt, q_n, q_t, mu):
    """The disk-disk projection (docs/spec/method.md), wrong when W_nt != 0."""
    r_n = max(0.0, -q_n / w_nn)
    r_t = min(max(-q_t / w_tt, -mu * r_n), mu * r_n)
    return r_n, r_t


def assert_signorini_coulomb(W, q, mu, u, r, eps=1e-8):
    """Check the contact laws at every contact directly; returns regime counts."""
    np.testing.assert_allclose(u, W @ r + q, rtol=0, atol=1e-12 * np.abs(q).max())
    su = np.abs(q).max()
    sr = max(np.abs(r).max(), 1e-300)
    un, ut, rn, rt = u[0::2], u[1::2], r[0::2], r[1::2]
    assert np.all(un >= -eps * su), un.min()
    assert np.all(rn >= -1e-14 * sr), rn.min()
    assert np.all(np.minimum(np.abs(un) / su, rn / sr) <= eps), "u_n r_n != 0"
    assert np.all(np.abs(rt) <= mu * rn * (1 + 1e-9) + 1e-14 * sr), "outside the cone"
    closed = rn > eps * sr
    stick = closed & (np.abs(rt) < mu * rn * (1 - 1e-6))
    slide = closed & ~stick
    assert np.all(np.abs(ut[stick]) <= eps * su), "sticking contact slips"
    # sliding: r_t = -mu r_n sign(u_t): the impulse opposes the slip (or u_t ~ 0)
    assert np.all(rt[slide] * ut[slide] <= eps * su * sr), "friction does not oppose slip"
    assert np.all(np.abs(rt[slide]) >= mu[slide] * rn[slide] * (1 - 1e-6))
    return int((~closed).sum()), int(stick.sum()), int(slide.sum())


# --------------------------------------------------------------------------- one contact
W_DIAG = (2.0, 0.0, 0.0, 5.0)


@pytest.mark.parametrize(
    "q, expected",
    [
        ((1.0, 3.0), (0.0, 0.0)),  # open: separating
        ((-2.0, 0.5), (1.0, -0.1)),  # stick: |r_t| = 0.1 < mu r_n = 0.5
        ((-2.0, 5.0), (1.0, -0.5)),  # slide, u_t = +2.5
        ((-2.0, -5.0), (1.0, 0.5)),  # slide, u_t = -2.5
    ],
    ids=["open", "stick", "slide+", "slide-"],
)
def test_one_contact_diagonal_block(q, expected):
    w = W_DIAG
    r_n, r_t = local_solve(*w, q[0], q[1], 0.5)
    assert (r_n, r_t) == pytest.approx(expected, abs=1e-14)
    u_n = w[0] * r_n + q[0]
    u_t = w[3] * r_t + q[1]
    assert local_residual(u_n, u_t, r_n, r_t, 0.5) <= 1e-14
    # through the assembled solver as well
    u, r, info = solve(sp.csr_matrix(np.diag([w[0], w[3]])), np.array(q), np.array([0.5]))
    assert info.converged and info.residual <= 1e-14
    np.testing.assert_allclose(r, expected, atol=1e-14)


def test_one_contact_slide_velocity_signs():
    w = W_DIAG
    for q_t, sign in ((5.0, 1.0), (-5.0, -1.0)):
        r_n, r_t = local_solve(*w, -2.0, q_t, 0.5)
        u_t = w[3] * r_t + q_t
        assert np.sign(u_t) == sign and abs(u_t) == pytest.approx(2.5)
        assert r_t == pytest.approx(-0.5 * r_n * sign)


def test_non_diagonal_block_exact_vs_naive():
    """W_nt != 0 (a y-only wall): the naive per-component projection is wrong.

    W = [[1, .6], [.6, 1]], q = (-1, 0), mu = .5. Stick would need
    r = (1.5625, -0.9375), outside the cone; sliding with u_t > 0 gives
    r_n = 1 / (1 - mu w_nt) = 1/0.7, r_t = -mu r_n, u_t = (w_tn - mu w_tt) r_n = 1/7 > 0;
    sliding with u_t < 0 would give u_t = 1.1/1.3 > 0: inconsistent.
    """
    w_nn, w_nt, w_tn, w_tt, mu = 1.0, 0.6, 0.6, 1.0, 0.5
    q_n, q_t = -1.0, 0.0
    r_n, r_t = local_solve(w_nn, w_nt, w_tn, w_tt, q_n, q_t, mu)
    assert r_n == pytest.approx(1 / 0.7, rel=1e-14)
    assert r_t == pytest.approx(-0.5 / 0.7, rel=1e-14)
    u_n = w_nn * r_n + w_nt * r_t + q_n
    u_t = w_tn * r_n + w_tt * r_t + q_t
    assert abs(u_n) <= 1e-14 and u_t == pytest.approx(1 / 7, rel=1e-13)
    assert local_residual(u_n, u_t, r_n, r_t, mu) <= 1e-14
    nr_n, nr_t = naive_diagonal_projection(w_nn, w_tt, q_n, q_t, mu)
    assert (nr_n, nr_t) == (1.0, 0.0)
    nu_n = w_nn * nr_n + w_nt * nr_t + q_n
    nu_t = w_tn * nr_n + w_tt * nr_t + q_t
    assert local_residual(nu_n, nu_t, nr_n, nr_t, mu) > 0.1  # sticks while u_t = 0.6


def test_non_diagonal_block_stick_branch():
    """A non-diagonal block whose answer is stick: u = 0 with r = -w^-1 q inside the cone."""
    w = (1.0, 0.6, 0.6, 1.0)
    r_n, r_t = local_solve(*w, -1.0, -0.3, 0.5)  # r = w^-1 (1, .3) = (1.28125, -0.46875)
    assert (r_n, r_t) == pytest.approx((1.28125, -0.46875), rel=1e-14)
    assert abs(r_t) < 0.5 * r_n
    assert w[0] * r_n + w[1] * r_t - 1.0 == pytest.approx(0.0, abs=1e-14)
    assert w[2] * r_n + w[3] * r_t - 0.3 == pytest.approx(0.0, abs=1e-14)


def test_local_solve_random_blocks_satisfy_the_laws():
    """Random SPD blocks (w_nn - mu |w_nt| > 0): every branch lands on a solution."""
    rng = np.random.default_rng(3)
    worst = 0.0
    seen = set()
    for _ in range(3000):
        a = rng.normal(size=(2, 2))
        w = a @ a.T + 0.05 * np.eye(2)
        mu = rng.uniform(0, 1.0) if rng.random() > 0.1 else 0.0
        if w[0, 0] - mu * abs(w[0, 1]) <= 1e-3:
            continue
        q_n, q_t = rng.normal(size=2)
        r_n, r_t = local_solve(w[0, 0], w[0, 1], w[1, 0], w[1, 1], q_n, q_t, mu)
        u_n = w[0, 0] * r_n + w[0, 1] * r_t + q_n
        u_t = w[1, 0] * r_n + w[1, 1] * r_t + q_t
        scale = abs(q_n) + abs(q_t) + abs(r_n) + abs(r_t)
        worst = max(worst, local_residual(u_n, u_t, r_n, r_t, mu) / scale)
        if r_n == 0.0:
            seen.add("open")
        elif abs(r_t) < mu * r_n * (1 - 1e-9):
            seen.add("stick")
        else:
            seen.add("slide")
    assert worst <= 1e-12
    assert seen == {"open", "stick", "slide"}


def test_local_residual_detects_violations():
    mu = 0.5
    assert local_residual(0.0, 0.0, 1.0, 0.2, mu) == 0.0  # stick
    assert local_residual(0.0, 2.0, 1.0, -0.5, mu) == pytest.approx(0.0, abs=1e-15)  # slide
    assert local_residual(1.0, 3.0, 0.0, 0.0, mu) == 0.0  # open
    assert local_residual(-1.0, 0.0, 0.0, 0.0, mu) > 0.5  # penetrating, no impulse
    assert local_residual(0.0, 2.0, 1.0, 0.5, mu) > 0.5  # friction drives the slip
    assert local_residual(0.0, 0.0, 1.0, 0.8, mu) > 0.1  # outside the cone
    assert local_residual(1.0, 0.0, 1.0, 0.0, mu) > 0.5  # impulse on an open contact


# --------------------------------------------------------------------------- many contacts
def test_random_disk_problem_satisfies_signorini_coulomb():
    W, q, mu, wall = random_disk_problem()
    blocks = W.toarray()
    w_nt_wall = np.array([blocks[2 * a, 2 * a + 1] for a in wall])
    assert np.abs(w_nt_wall).max() > 1e-2  # the wall blocks really are non-diagonal
    assert np.linalg.eigvalsh(blocks).min() > -1e-12  # W = G M^-1 G^T: symmetric PSD
    u, r, info = solve(W, q, mu, tol=1e-12, max_sweeps=20000)
    assert info.converged, info
    assert info.residual <= 1e-9
    n_open, n_stick, n_slide = assert_signorini_coulomb(W, q, mu, u, r)
    assert n_open > 0 and n_stick > 0 and n_slide > 0, (n_open, n_stick, n_slide)


def test_solve_cap_and_warm_start():
    W, q, mu, _ = random_disk_problem(seed=11)
    _, r, info = solve(W, q, mu, tol=1e-12)
    assert info.converged
    _, _, capped = solve(W, q, mu, tol=1e-12, max_sweeps=2)
    assert capped.sweeps == 2 and not capped.converged and capped.residual > info.residual
    _, r2, warm = solve(W, q, mu, tol=1e-12, r0=r)
    assert warm.converged and warm.sweeps < info.sweeps
    np.testing.assert_allclose(r2, r, rtol=0, atol=1e-10 * np.abs(r).max())


def test_residual_sees_a_wrong_velocity():
    W, q, mu, _ = random_disk_problem(seed=5)
    u, r, info = solve(W, q, mu, tol=1e-12)
    assert residual(W, q, mu, u, r) == pytest.approx(info.residual)
    assert residual(W, q, mu, u + 1e-3, r) > 1e-4


def _with_open_candidate(W, q, mu, shift=50.0):
    """The problem plus one decoupled candidate that stays open: its q_n holds a
    large activation shift (as a gap-rule candidate g / (theta dt) away)."""
    n = q.size
    W2 = sp.block_diag([W, sp.csr_matrix(np.array([[1.0, 0.0], [0.0, 3.0]]))]).tocsr()
    return W2, np.concatenate([q, [shift, 0.3]]), np.concatenate([mu, [0.5]]), n


@pytest.mark.parametrize("shift", [50.0, 1e-4])
def test_residual_is_normalised_by_the_force_bearing_contacts_only(shift):
    """An open candidate (q_n > 0, r_n = 0) adds nothing to the residual, however
    large its activation shift: the norm of q is taken over the contacts that
    carry or can carry force (q_n < 0 or r_n > 0; an open candidate barely
    separating, q_n = 1e-4, is out too). Normalised by all of q the residual of
    the same (u, r) would read several times small."""
    W, q, mu, _ = random_disk_problem(seed=5)
    _, r, _ = solve(W, q, mu, tol=1e-2)  # an inexact solution: a residual to compare
    # a separating contact (q_n > 0) given a tiny normal impulse: it carries force
    a0 = int(np.nonzero((q[0::2] > 0) & (r[0::2] == 0))[0][0])
    r[2 * a0] = 1e-7
    u = W @ r + q
    base = residual(W, q, mu, u, r)
    assert 1e-6 < base < 1.0
    W2, q2, mu2, n = _with_open_candidate(W, q, mu, shift)
    r2 = np.concatenate([r, [0.0, 0.0]])
    u2 = W2 @ r2 + q2
    assert residual(W2, q2, mu2, u2, r2) == pytest.approx(base, rel=1e-12)
    # the definition by hand: e_a = W_nn |r - P_K(r - u~ / W_nn)|, q over q_n < 0 or r_n > 0
    from nscd.kernels.local import project_cone
    e2 = 0.0
    for a in range(mu.size):
        wnn = W[2 * a, 2 * a]
        un, ut, rn, rt = u[2 * a], u[2 * a + 1], r[2 * a], r[2 * a + 1]
        pn, pt = project_cone(rn - (un + mu[a] * abs(ut)) / wnn, rt - ut / wnn, mu[a])
        e2 += wnn ** 2 * ((rn - pn) ** 2 + (rt - pt) ** 2)
    F = (q[0::2] < 0) | (r[0::2] > 0)
    assert 0 < F.sum() < mu.size  # some contacts are outside the normalisation
    qF = np.sqrt(np.sum(q[0::2][F] ** 2 + q[1::2][F] ** 2))
    assert base == pytest.approx(np.sqrt(e2) / qF, rel=1e-12)


def test_residual_of_a_problem_without_force_bearing_velocities_stays_at_round_off():
    """Force-bearing contacts with q = 0 (a grain riding the top wall at its speed
    cap) and an open candidate ending with a round-off penetration: the norm of
    q_F is floored at 1e-6 of |q|, so the residual reads round-off, not round-off
    over round-off (5 was seen in a compression step)."""
    W = sp.csr_matrix(np.diag([2.0, 5.0, 1.0, 3.0]))
    q = np.array([-1e-33, 0.0, 0.4, 0.1])
    r = np.array([1e-18, 0.0, 0.0, 0.0])
    u = W @ r + q
    u[0] = -1e-17  # round-off
    res = residual(W, q, [0.3, 0.3], u, r)
    assert 0.0 < res < 1e-9


def test_residual_does_not_depend_on_the_unit_of_mass():
    """W -> W / k, r -> k r (another unit of mass; u, q unchanged): the same residual
    (rho = 1 / W_nn per contact; a fixed rho = 1 would add impulses to velocities)."""
    W, q, mu, _ = random_disk_problem(seed=3)
    _, r, _ = solve(W, q, mu, tol=1e-2)
    u = W @ r + q
    base = residual(W, q, mu, u, r)
    for k in (1e-3, 7.0, 1e4):
        assert residual(W / k, q, mu, u, r * k) == pytest.approx(base, rel=1e-10)


# --------------------------------------------------------------------------- files
def test_write_read_resolve_same_solution(tmp_path):
    W, q, mu, _ = random_disk_problem(seed=7)
    path = tmp_path / "step.h5"
    stats = export_solved(path, W, q, mu, tol=1e-12, info={"step": 42, "dt": 1e-4})
    assert stats.converged
    pb = read_problem(path)
    assert isinstance(pb.W, sp.csr_matrix) and pb.n_contacts == mu.size
    assert abs(pb.W - W).max() == 0.0
    np.testing.assert_array_equal(pb.q, q)
    np.testing.assert_array_equal(pb.mu, mu)
    assert pb.info["step"] == 42 and pb.info["dt"] == 1e-4
    assert pb.info["title"] == "xval nscd local problem"
    u, r, info = solve(pb.W, pb.q, pb.mu, tol=1e-12)
    assert info.converged
    scale = np.abs(pb.r).max()
    np.testing.assert_allclose(r, pb.r, rtol=0, atol=1e-10 * scale)
    np.testing.assert_allclose(u, pb.u, rtol=0, atol=1e-10 * np.abs(q).max())
    # warm-started from the stored solution it stays there
    _, r_w, info_w = solve(pb.W, pb.q, pb.mu, tol=1e-12, r0=pb.r)
    assert info_w.sweeps <= 3
    np.testing.assert_allclose(r_w, pb.r, rtol=0, atol=1e-11 * scale)


def test_stored_solution_residual_below_stated_bound(tmp_path):
    W, q, mu, _ = random_disk_problem(seed=9)
    path = tmp_path / "step.h5"
    export_solved(path, W, q, mu, tol=1e-12, residual_bound=1e-9)
    pb = read_problem(path)
    bound = pb.info["residual_bound"]
    assert bound == 1e-9 and pb.info["bound_met"] == 1
    res = check_residual(pb)
    assert res < bound
    assert res == pytest.approx(pb.info["residual"], rel=1e-6, abs=1e-15)
    # the check can fail: a perturbed solution is far above the bound
    bad = read_problem(write_problem(tmp_path / "bad.h5", W, q, mu, u=pb.u, r=pb.r * 1.01))
    assert check_residual(bad) > 1e3 * bound


def test_hdf5_layout_matches_fclib(tmp_path):
    W, q, mu, _ = random_disk_problem(seed=2)
    W = W.tolil()
    W[4, 4] = 0.0  # an explicit zero diagonal must still be stored (no empty column)
    W = W.tocsr()
    W.eliminate_zeros()
    n = W.shape[0]
    u, r, _ = solve(W, q, mu)
    info = {"title": "a title", "description": "d", "math_info": "PSD", "numberOfDegreeOfFreedom": 61}
    path = write_problem(tmp_path / "p.h5", W, q, mu, u=u, r=r, info=info)
    i32, f64 = np.dtype("<i4"), np.dtype("<f8")
    with h5py.File(path, "r") as f:
        assert set(f.keys()) == {"fclib_local", "solution"}
        g = f["fclib_local"]
        assert set(g.keys()) == {"spacedim", "W", "vectors", "info"}
        assert g["spacedim"].dtype == i32 and g["spacedim"].shape == (1,) and g["spacedim"][0] == 2
        w = g["W"]
        assert set(w.keys()) == {"nzmax", "m", "n", "nz", "p", "i", "x"}
        for k in ("nzmax", "m", "n", "nz"):
            assert w[k].dtype == i32 and w[k].shape == (1,), k
        nzmax = int(w["nzmax"][0])
        assert (int(w["m"][0]), int(w["n"][0]), int(w["nz"][0])) == (n, n, -1)
        assert w["p"].dtype == i32 and w["p"].shape == (n + 1,)
        assert w["i"].dtype == i32 and w["i"].shape == (nzmax,)
        assert w["x"].dtype == f64 and w["x"].shape == (nzmax,)
        p, i, x = w["p"][()], w["i"][()], w["x"][()]
        assert p[0] == 0 and p[-1] == nzmax and np.all(np.diff(p) >= 1)  # CSC, no empty column
        assert np.all((i >= 0) & (i < n))
        dense = np.zeros((n, n))
        for c in range(n):
            dense[i[p[c] : p[c + 1]], c] += x[p[c] : p[c + 1]]
            assert c in i[p[c] : p[c + 1]]  # diagonal stored
        np.testing.assert_array_equal(dense, W.toarray())
        v = g["vectors"]
        assert set(v.keys()) == {"q", "mu"}
        assert v["q"].dtype == f64 and v["q"].shape == (n,)
        assert v["mu"].dtype == f64 and v["mu"].shape == (n // 2,)
        gi = g["info"]
        assert set(gi.keys()) == set(INFO_STRINGS)
        for key in INFO_STRINGS:
            ds = gi[key]
            tid = ds.id.get_type()
            assert ds.shape == () and tid.get_class() == h5py.h5t.STRING
            assert not tid.is_variable_str()
            assert tid.get_strpad() == h5py.h5t.STR_NULLTERM
            assert tid.get_cset() == h5py.h5t.CSET_ASCII
            assert tid.get_size() == len(info[key]) + 1
            assert ds[()].rstrip(b"\0").decode() == info[key]
        attr = gi.attrs["numberOfDegreeOfFreedom"]
        assert attr.dtype == i32 and attr.shape == (1,) and attr[0] == 61
        s = f["solution"]
        assert set(s.keys()) == {"u", "r"}
        assert s["u"].dtype == f64 and s["u"].shape == (n,)
        assert s["r"].dtype == f64 and s["r"].shape == (n,)
    pb = read_problem(path)
    assert {k: pb.info[k] for k in info} == info


def _write_raw(path, m, nz, p, i, x, q, mu):
    with h5py.File(path, "w") as f:
        g = f.create_group("fclib_local")
        g["spacedim"] = np.array([2], "<i4")
        w = g.create_group("W")
        for k, val in (("nzmax", len(x)), ("m", m), ("n", m), ("nz", nz)):
            w[k] = np.array([val], "<i4")
        w["p"] = np.asarray(p, "<i4")
        w["i"] = np.asarray(i, "<i4")
        w["x"] = np.asarray(x, "<f8")
        g["vectors/q"] = q
        g["vectors/mu"] = mu


def test_reader_accepts_csr_and_triplet(tmp_path):
    A = np.array([[2.0, 0.3, 0, 0], [0.3, 5.0, 0.1, 0], [0, 0.1, 1.0, 0], [0, 0, 0, 4.0]])
    q, mu = np.array([-1.0, 0.2, -0.5, 0.0]), np.array([0.3, 0.0])
    csr = sp.csr_matrix(A)
    _write_raw(tmp_path / "csr.h5", 4, -2, csr.indptr, csr.indices, csr.data, q, mu)
    coo = sp.coo_matrix(A)
    # triplet the CSparse / Siconos way: i = rows, p = columns
    _write_raw(tmp_path / "tri.h5", 4, coo.nnz, coo.col, coo.row, coo.data, q, mu)
    for name in ("csr.h5", "tri.h5"):
        pb = read_problem(tmp_path / name)
        np.testing.assert_array_equal(pb.W.toarray(), A)
        assert pb.u is None and pb.r is None and pb.info == {}


def test_reader_rejects_3d_and_writer_rejects_bad_input(tmp_path):
    W, q, mu, _ = random_disk_problem(seed=1)
    path = write_problem(tmp_path / "p.h5", W, q, mu)
    with h5py.File(path, "r+") as f:
        f["fclib_local/spacedim"][0] = 3
    with pytest.raises(ValueError, match="spacedim"):
        read_problem(path)
    with pytest.raises(ValueError):
        write_problem(tmp_path / "x.h5", W, q[:-2], mu)
    with pytest.raises(ValueError):
        write_problem(tmp_path / "x.h5", W, q, mu, u=q)
    with pytest.raises(ValueError):
        write_problem(tmp_path / "x.h5", W, q, -mu - 1.0)
    assert not (tmp_path / "x.h5").exists()
