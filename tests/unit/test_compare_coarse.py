"""compare.coarse: Goldhirsch coarse-graining identities and the time filter."""
from __future__ import annotations

import math

import numpy as np
import pytest

from compare import coarse
from compare import observables as obs
from compare.synthetic import hex_lattice, neighbour_contacts, square_lattice

R = 0.0075
D = 2 * R
W = 1.5 * D


def _sheared_square(g=3.0, n_col=12, n_row=50):
    pos, L = square_lattice(n_col, n_row, R, y0=0.0)
    vel = np.column_stack([g * pos[:, 1], np.zeros(len(pos))])
    m = obs.grain_mass(np.full(len(pos), R), 2900.0)
    return pos, vel, m, L


def test_affine_shear_strain_rate_1d_exact():
    g = 3.0
    pos, vel, m, L = _sheared_square(g)
    h = pos[:, 1].max()
    grid = coarse.profile_grid(0.0, h, W, 4)
    p = coarse.coarse_grain_profile(grid, L, W, position=pos, velocity=vel,
                                    radius=np.full(len(pos), R), mass=m)
    inner = (grid > 8 * W) & (grid < h - 8 * W)
    assert inner.sum() > 10
    assert np.max(np.abs(p.strain_rate[inner] - g)) < 1e-10 * g
    assert np.max(np.abs(p.velocity[inner, 0] - g * grid[inner])) < 1e-10 * g * h
    # near the edges the profile is not affine (half the kernel is empty)
    assert abs(p.velocity[0, 0] - g * grid[0]) > 1e-4 * g * h


def test_affine_shear_strain_rate_2d():
    g = 3.0
    pos, vel, m, L = _sheared_square(g)
    h = pos[:, 1].max()
    grid = coarse.profile_grid(0.0, h, W, 4)
    mp = coarse.coarse_grain_map(L, 24, grid, W, position=pos, velocity=vel, mass=m)
    inner = (grid > 8 * W) & (grid < h - 8 * W)
    gr = mp.velocity_gradient[inner]
    assert np.max(np.abs(gr[..., 0, 1] - g)) < 1e-10 * g
    assert np.max(np.abs(gr[..., 0, 0])) < 1e-10 * g
    assert np.max(np.abs(gr[..., 1, :])) < 1e-10 * g


def test_mass_integrates_to_total_mass():
    pos, vel, m, L = _sheared_square()
    grid = coarse.profile_grid(-12 * W, pos[:, 1].max() + 12 * W, W, 4)
    p = coarse.coarse_grain_profile(grid, L, W, position=pos, velocity=vel,
                                    radius=np.full(len(pos), R), mass=m)
    dy = grid[1] - grid[0]
    assert np.trapezoid(p.mass, dx=dy) * L == pytest.approx(m.sum(), rel=1e-12)
    mp = coarse.coarse_grain_map(L, 40, grid, W, position=pos, velocity=vel, mass=m)
    assert mp.mass.sum() * (L / 40) * dy == pytest.approx(m.sum(), rel=1e-10)
    # the area fraction field integrates to the disks' area
    assert np.trapezoid(p.phi, dx=dy) * L == pytest.approx(len(pos) * math.pi * R * R, rel=1e-12)


def _random_network(seed=0, balanced=True):
    """Hex crystal with random contact forces; interior grains balanced by projection."""
    rng = np.random.default_rng(seed)
    pos, L = hex_lattice(10, 40, R)
    N = len(pos)
    i, j, br = neighbour_contacts(pos, np.full(N, R), L)
    C = len(i)
    f = rng.normal(size=(C, 2)) + 2.0 * br / np.hypot(br[:, 0], br[:, 1])[:, None]
    interior = (pos[:, 1] > 2.5 * D) & (pos[:, 1] < pos[:, 1].max() - 2.5 * D)
    if balanced:
        # equilibrium matrix A (2 N_int x 2 C): net force on interior grains
        idx = -np.ones(N, int)
        idx[interior] = np.arange(interior.sum())
        A = np.zeros((2 * interior.sum(), 2 * C))
        for c in range(C):
            for b, s in ((i[c], 1.0), (j[c], -1.0)):
                if idx[b] >= 0:
                    A[2 * idx[b], 2 * c] += s
                    A[2 * idx[b] + 1, 2 * c + 1] += s
        x = f.ravel()
        x = x - A.T @ np.linalg.lstsq(A @ A.T, A @ x, rcond=None)[0]
        f = x.reshape(C, 2)
    F = np.zeros((N, 2))
    np.add.at(F, i, f)
    np.add.at(F, j, -f)
    return pos, L, i, f, br, F, interior


def test_momentum_balance_static_packing():
    pos, L, i, f, br, F, interior = _random_network(balanced=True)
    assert np.allclose(F[interior], 0.0, atol=1e-9)
    h = pos[:, 1].max()
    grid = np.linspace(0.0, h, 4001)
    fl = np.einsum("ca,cb->cab", f, br).reshape(-1, 4)
    s = coarse.cg_segments_1d(grid, pos[i, 1], br[:, 1], fl, W).reshape(-1, 2, 2) / L
    dy = grid[1] - grid[0]
    div = coarse.centred_gradient(s[:, :, 1], dy)  # d sigma_ay / dy
    inner = (grid > 2.5 * D + 5 * W) & (grid < h - 2.5 * D - 5 * W)
    scale = np.abs(s[inner]).max() / W
    assert np.max(np.abs(div[inner])) < 1e-3 * scale
    # unbalanced forces: d sigma_ay / dy = -(1/L) sum_i F_ia g(y - y_i)
    pos, L, i, f, br, F, _ = _random_network(seed=1, balanced=False)
    fl = np.einsum("ca,cb->cab", f, br).reshape(-1, 4)
    s = coarse.cg_segments_1d(grid, pos[i, 1], br[:, 1], fl, W).reshape(-1, 2, 2) / L
    div = coarse.centred_gradient(s[:, :, 1], dy)
    rhs = -coarse.cg_points_1d(grid, pos[:, 1], F, W) / L
    assert np.abs(rhs[inner]).max() > 10 * 1e-3 * scale
    assert np.allclose(div[inner], rhs[inner], atol=1e-4 * np.abs(rhs[inner]).max())


def test_contact_stress_integrates_to_sum_f_l():
    pos, L, i, f, br, F, _ = _random_network(seed=2, balanced=False)
    fl = np.einsum("ca,cb->cab", f, br).reshape(-1, 4)
    total = fl.sum(axis=0)
    h = pos[:, 1].max()
    grid = coarse.profile_grid(-10 * W, h + 10 * W, W, 4)
    s1 = coarse.cg_segments_1d(grid, pos[i, 1], br[:, 1], fl, W)
    assert np.allclose(np.trapezoid(s1, grid, axis=0), total, rtol=1e-11)
    s2 = coarse.cg_segments_2d(L, 30, grid, pos[i], br, fl, W)
    assert np.allclose(s2.sum(axis=(0, 1)) * (L / 30) * (grid[1] - grid[0]), total, rtol=1e-9)


def test_segment_integral_matches_quadrature():
    # the exact erf form against a fine midpoint rule, incl. a nearly horizontal branch
    grid = np.linspace(-0.05, 0.05, 41)
    for ly in (0.012, -0.007, 1e-7):
        s = coarse.cg_segments_1d(grid, [0.003], [ly], [1.0], W)[:, 0]
        u = (np.arange(20000) + 0.5) / 20000
        pts = 0.003 - u * ly
        ref = np.array([np.mean(np.exp(-0.5 * ((y - pts) / W) ** 2)) for y in grid]) / (
            math.sqrt(2 * math.pi) * W)
        assert np.allclose(s, ref, rtol=1e-8, atol=1e-12)


def test_layers():
    pos, L = square_lattice(10, 8, R, y0=R)
    e = coarse.layer_edges(0.0, 8 * D, 2 * D)
    phi = coarse.layer_packing_fraction(e, pos[:, 1], np.full(len(pos), R), L)
    assert np.allclose(phi, math.pi / 4, rtol=1e-12)
    mean, w = coarse.layer_mean(e, pos[:, 1], pos[:, 1])
    assert np.allclose(mean, 0.5 * (e[1:] + e[:-1]))
    assert w.tolist() == [20.0] * 4


def test_exponential_filter():
    s = np.ones(50)
    s[:10] = 0.0
    out = coarse.exponential_filter(s, dt=0.1, tau=0.4)
    r = 0.4 / 0.1
    k = np.arange(40)
    # step response after the jump: 1 - (r / (1 + r))^(k + 1)
    assert np.allclose(out[10:], 1 - (r / (1 + r)) ** (k + 1))
    assert np.allclose(out[:10], 0.0)
    const = coarse.exponential_filter(np.full((7, 2), 3.0), 1.0, 5.0)
    assert np.allclose(const, 3.0)


def test_uniform_stress_lattice_cg_stress_is_sigma():
    from compare.synthetic import square_shear_packing
    sig = np.array([[1.2e4, -3.0e3], [-3.0e3, 1.0e4]])
    p = square_shear_packing(10, 40, R, R, sig)
    c = p["contacts"]
    bodies = np.vstack([p["position"], p["bottom_wall"], p["top_wall"]])
    N = len(p["position"])
    grid = coarse.profile_grid(0.0, p["h"], W, 4)
    prof = coarse.coarse_grain_profile(grid, p["length"], W, position=p["position"],
                                       velocity=np.zeros((N, 2)), radius=p["radius"],
                                       mass=obs.grain_mass(p["radius"], 2900.0), body_position=bodies,
                                       ci=c["i"], force=c["force"], branch=c["branch"])
    inner = (grid > 8 * W) & (grid < p["h"] - 8 * W)
    assert inner.sum() > 5
    assert np.allclose(prof.stress_contact[inner], sig, rtol=1e-10)
    assert np.allclose(prof.stress_kinetic, 0.0)
    assert np.allclose(prof.phi[inner], math.pi / 4, rtol=1e-10)


# --------------------------------------------------------------------------
# exact expectations that a sign flip, a transposition or a dropped term cannot pass
# --------------------------------------------------------------------------

def _row_gas(U, seed=0, n_col=8, n_row=6, gap=6.0):
    """Rows of grains (rows gap d apart); in each row v = U +- w_row alternately, so every
    row's mean velocity is U and the coarse-grained velocity is U at every y."""
    rng = np.random.default_rng(seed)
    pos, L = square_lattice(n_col, n_row, R, y0=0.0)
    pos[:, 1] *= gap
    alt = np.where(np.arange(len(pos)) % n_col % 2 == 0, 1.0, -1.0)
    w = alt[:, None] * np.repeat(rng.normal(size=(n_row, 2)) + [0.0, 0.3], n_col, axis=0)
    m = obs.grain_mass(np.full(len(pos), R), 2900.0)
    return pos, U + w, w, m, L


def test_cg_kinetic_stress_of_a_gas_integrates_to_sum_m_dv_dv():
    U = np.array([0.8, -0.3])
    pos, vel, w, m, L = _row_gas(U)
    h = pos[:, 1].max()
    grid = coarse.profile_grid(-10 * W, h + 10 * W, W, 4)
    p = coarse.coarse_grain_profile(grid, L, W, position=pos, velocity=vel,
                                    radius=np.full(len(pos), R), mass=m)
    ok = p.mass > 1e-6 * p.mass.max()
    np.testing.assert_allclose(p.velocity[ok], np.broadcast_to(U, p.velocity[ok].shape), rtol=1e-10)
    dy = grid[1] - grid[0]
    total = np.einsum("i,ia,ib->ab", m, w, w)
    assert total[0, 1] != 0.0 and total[1, 1] > 0
    np.testing.assert_allclose(np.trapezoid(p.stress_kinetic, dx=dy, axis=0) * L, total, rtol=1e-10)
    np.testing.assert_allclose(np.trapezoid(p.momentum, dx=dy, axis=0) * L, m @ vel, rtol=1e-10)
    # Galilean invariance: the kinetic field is the same without the drift
    p0 = coarse.coarse_grain_profile(grid, L, W, position=pos, velocity=w,
                                     radius=np.full(len(pos), R), mass=m)
    np.testing.assert_allclose(p.stress_kinetic, p0.stress_kinetic, atol=1e-9 * np.abs(total).max())


def test_cg_contact_stress_orientation_is_f_then_l():
    # one contact with f (x) l far from symmetric: the profile and the map keep sigma[a, b] =
    # f_a l_b (force index first), integrated over space
    f = np.array([[3.0, -0.5]])
    l = np.array([[0.004, 0.012]])
    pos_i = np.array([[0.05, 0.03]])
    fl = np.outer(f[0], l[0])
    assert abs(fl[0, 1] - fl[1, 0]) > 1.0 * abs(fl[0, 1])
    L = 0.2
    grid = np.linspace(-0.17, 0.22, 781)  # 8 l beyond both ends of the branch
    bodies = np.vstack([pos_i, pos_i - l])
    p = coarse.coarse_grain_profile(grid, L, W, position=bodies, velocity=np.zeros((2, 2)),
                                    radius=np.full(2, R), mass=np.ones(2), body_position=bodies,
                                    ci=np.array([0]), force=f, branch=l)
    dy = grid[1] - grid[0]
    np.testing.assert_allclose(np.trapezoid(p.stress_contact, dx=dy, axis=0) * L, fl, rtol=1e-9)
    mp = coarse.coarse_grain_map(L, 80, grid, W, position=bodies, velocity=np.zeros((2, 2)),
                                 mass=np.ones(2), body_position=bodies, ci=np.array([0]), force=f,
                                 branch=l)
    np.testing.assert_allclose(mp.stress_contact.sum(axis=(0, 1)) * (L / 80) * dy, fl, rtol=1e-8)


def test_layer_packing_fraction_of_cut_disks():
    # disks cut by uneven bin edges: each bin gets exactly the clipped areas of its disks
    rng = np.random.default_rng(11)
    y = rng.uniform(0.0, 0.2, 40)
    r = rng.uniform(0.004, 0.012, 40)
    edges = np.array([-0.02, 0.013, 0.05, 0.061, 0.11, 0.1875, 0.23])
    L = 0.3
    phi = coarse.layer_packing_fraction(edges, y, r, L)
    ref = [obs.clipped_area(y, r, a, b).sum() / (L * (b - a)) for a, b in zip(edges[:-1], edges[1:])]
    np.testing.assert_allclose(phi, ref, rtol=1e-12)
    # every disk inside the edges: the bins hold all the area
    assert np.sum(phi * L * np.diff(edges)) == pytest.approx(np.sum(np.pi * r * r), rel=1e-12)


def test_layer_mean_weighted():
    e = np.array([0.0, 1.0, 2.0, 3.0])
    y = np.array([0.5, 0.2, 1.5, 1.7, 9.0, -1.0])
    v = np.array([1.0, 4.0, 2.0, 6.0, 100.0, 100.0])
    wt = np.array([3.0, 1.0, 1.0, 3.0, 1.0, 1.0])
    mean, wsum = coarse.layer_mean(e, y, v, wt)
    np.testing.assert_allclose(mean[:2], [(3 + 4) / 4, (2 + 18) / 4])
    assert math.isnan(mean[2])
    np.testing.assert_array_equal(wsum, [4.0, 4.0, 0.0])
    m2, _ = coarse.layer_mean(e, y, np.column_stack([v, -v]), wt)
    np.testing.assert_allclose(m2[:2], [[1.75, -1.75], [5.0, -5.0]])


def test_cg_coordination_and_fabric_fields():
    # two rows far apart (beyond the Gaussian cut): row A, counts 3 (one rattler with count 1),
    # row B, counts 5; force-bearing contacts: horizontal in A, vertical in B
    n = 10
    a = 2 * R
    xa = np.arange(n) * a
    sep = 30 * W
    pos = np.vstack([np.column_stack([xa, np.zeros(n)]), np.column_stack([xa, np.full(n, sep)])])
    L = n * a
    counts = np.r_[np.full(n, 3), np.full(n, 5)]
    counts[2] = 1
    rattler = np.zeros(2 * n, bool)
    rattler[2] = True
    counts_free = counts.copy()
    counts_free[[1, 3]] = 2  # their contacts with the rattler no longer count
    counts_free[2] = 0
    # row A also has vertical contacts that carry no force (not force-bearing)
    ci = np.r_[np.arange(n), n + np.arange(n), np.arange(n)]
    br = np.vstack([np.tile([-a, 0.0], (n, 1)), np.tile([0.0, 0.5 * a], (n, 1)),
                    np.tile([0.0, 0.5 * a], (n, 1))])
    bearing = np.r_[np.ones(2 * n, bool), np.zeros(n, bool)]
    grid = coarse.profile_grid(-4 * W, sep + 4 * W, W, 4)
    p = coarse.coarse_grain_profile(grid, L, W, position=pos, velocity=np.zeros((2 * n, 2)),
                                    radius=np.full(2 * n, R), mass=np.ones(2 * n), body_position=pos,
                                    ci=ci, force=np.zeros((3 * n, 2)), branch=br, bearing=bearing,
                                    counts=counts, counts_free=counts_free, rattler=rattler)
    at_a = np.abs(grid) < 2 * W
    at_b = np.abs(grid - sep) < 2 * W
    with np.errstate(invalid="ignore", divide="ignore"):  # empty between the rows
        zf = p.z_num / p.z_den
        zr = p.zraw_num / p.zraw_den
        fab = p.fabric_num / p.fabric_den[:, None, None]
    keep = ~rattler[:n]
    np.testing.assert_allclose(zf[at_a], counts_free[:n][keep].mean(), rtol=1e-10)
    np.testing.assert_allclose(zr[at_a], counts[:n].mean(), rtol=1e-10)
    np.testing.assert_allclose(zf[at_b], 5.0, rtol=1e-10)
    np.testing.assert_allclose(fab[at_a], np.broadcast_to([[1.0, 0.0], [0.0, 0.0]], fab[at_a].shape),
                               atol=1e-12)
    np.testing.assert_allclose(fab[at_b], np.broadcast_to([[0.0, 0.0], [0.0, 1.0]], fab[at_b].shape),
                               atol=1e-12)


def test_strain_rate_sign_and_centred_gradient():
    y = np.linspace(0.0, 1.0, 11)
    np.testing.assert_allclose(coarse.centred_gradient(3.0 * y ** 2 - y, 0.1), 6.0 * y - 1.0,
                               atol=1e-12)
    g = coarse.interpolate(y, np.column_stack([y, -2 * y]), np.array([0.25, 2.0]))
    np.testing.assert_allclose(g, [[0.25, -0.5], [1.0, -2.0]])


# ---- found by mutation testing (scripts/mutate_py.py)

def test_cg_fields_are_translation_invariant():
    # the same packing 1 m higher, on a grid 1 m higher: the same profile (the kernel loop
    # bounds are relative to the grid's first point)
    pos, vel, m, L = _sheared_square(n_row=12)
    h = pos[:, 1].max()
    grid = coarse.profile_grid(-10 * W, h + 10 * W, W, 4)
    kw = dict(velocity=vel, radius=np.full(len(pos), R), mass=m)
    p0 = coarse.coarse_grain_profile(grid, L, W, position=pos, **kw)
    p1 = coarse.coarse_grain_profile(grid + 1.0, L, W, position=pos + [0.0, 1.0], **kw)
    np.testing.assert_allclose(p1.mass, p0.mass, rtol=1e-9, atol=1e-12 * p0.mass.max())
    dy = grid[1] - grid[0]
    assert np.trapezoid(p1.mass, dx=dy) * L == pytest.approx(m.sum(), rel=1e-10)
    s0 = coarse.cg_segments_1d(grid, [0.02], [0.012], [1.0], W)
    s1 = coarse.cg_segments_1d(grid + 1.0, [1.02], [0.012], [1.0], W)
    np.testing.assert_allclose(s1, s0, rtol=1e-9, atol=1e-12 * s0.max())
    m0 = coarse.cg_points_2d(L, 12, grid, pos, m, W)
    m1 = coarse.cg_points_2d(L, 12, grid + 1.0, pos + [0.0, 1.0], m, W)
    np.testing.assert_allclose(m1, m0, rtol=1e-9, atol=1e-12 * m0.max())


def test_cg_segment_field_sits_on_the_branch():
    # first moments: the coarse-grained line density of a branch from x_i to x_j = x_i - l is
    # centred on the midpoint x_i - l / 2, with the segment's second moment along it
    L = 0.6  # wide enough that no Gaussian tail wraps around x
    xi = np.array([[0.3, 0.05]])
    for l in (np.array([[0.02, 0.012]]), np.array([[-0.018, 0.006]]), np.array([[0.0, -0.02]])):
        grid = np.linspace(-0.15, 0.25, 801)
        s = coarse.cg_segments_2d(L, 600, grid, xi, l, [1.0], W)[..., 0]
        x = (np.arange(600) + 0.5) * L / 600
        tot = s.sum()
        mid = xi[0] - 0.5 * l[0]
        assert (s.sum(axis=0) @ x) / tot == pytest.approx(mid[0], abs=1e-9)
        assert (s.sum(axis=1) @ grid) / tot == pytest.approx(mid[1], abs=1e-9)
        # second moment along y: Gaussian l^2 plus the uniform segment's l_y^2 / 12
        var_y = (s.sum(axis=1) @ (grid - mid[1]) ** 2) / tot
        assert var_y == pytest.approx(W * W + l[0, 1] ** 2 / 12.0, rel=1e-6)
        var_x = (s.sum(axis=0) @ (x - mid[0]) ** 2) / tot
        assert var_x == pytest.approx(W * W + l[0, 0] ** 2 / 12.0, rel=1e-4)


def test_nearly_flat_branch_correction_is_exact():
    # |l_y| < 1e-3 l switches to the midpoint value with its second-order correction: against
    # the exact erf difference to 1e-11 (the correction itself is ~ 3e-8 there)
    ly = 0.9e-3 * W
    grid = np.linspace(-5 * W, 5 * W, 41)
    s = coarse.cg_segments_1d(grid, [0.0], [ly], [1.0], W)[:, 0]
    sq = math.sqrt(2.0) * W

    def dphi(u):  # Phi(u + ly) - Phi(u) from the tail nearer to u (no cancellation)
        if u + 0.5 * ly < 0:
            return 0.5 * (math.erfc(-(u + ly) / sq) - math.erfc(-u / sq))
        return 0.5 * (math.erfc(u / sq) - math.erfc((u + ly) / sq))
    exact = np.array([dphi(u) for u in grid]) / ly
    np.testing.assert_allclose(s, exact, rtol=1e-11, atol=1e-14 * exact.max())
    mid = np.exp(-0.5 * ((grid + 0.5 * ly) / W) ** 2) / (math.sqrt(2 * math.pi) * W)
    assert np.max(np.abs(s / mid - 1.0)) > 1e-8  # the correction matters at this tolerance


def test_map_velocity_gradient_along_x_and_columns():
    # v_y = A sin(k x) on a square lattice: Gaussian smoothing of a lattice sum is exact to
    # exp(-2 pi^2 l^2 / a^2) ~ 1e-19, so V_y = A exp(-k^2 l^2 / 2) sin(k x) and the centred
    # difference along x is A exp(-k^2 l^2 / 2) cos(k x) sin(k dx) / dx
    pos, L = square_lattice(12, 40, R, y0=0.0)
    A, k = 0.3, 2 * math.pi / L
    vel = np.column_stack([np.zeros(len(pos)), A * np.sin(k * pos[:, 0])])
    m = obs.grain_mass(np.full(len(pos), R), 2900.0)
    h = pos[:, 1].max()
    grid = coarse.profile_grid(0.0, h, W, 4)
    nx = 30
    mp = coarse.coarse_grain_map(L, nx, grid, W, position=pos, velocity=vel, mass=m)
    dx = L / nx
    np.testing.assert_allclose(mp.x, (np.arange(nx) + 0.5) * dx, rtol=1e-15)
    inner = (grid > 8 * W) & (grid < h - 8 * W)
    damp = A * math.exp(-0.5 * (k * W) ** 2)
    np.testing.assert_allclose(mp.velocity[inner, :, 1], np.broadcast_to(damp * np.sin(k * mp.x),
                               (inner.sum(), nx)), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(mp.velocity_gradient[inner, :, 1, 0],
                               np.broadcast_to(damp * np.cos(k * mp.x) * math.sin(k * dx) / dx,
                                               (inner.sum(), nx)), rtol=1e-9, atol=1e-10)
    assert np.max(np.abs(mp.velocity_gradient[inner, :, 1, 1])) < 1e-9


def test_map_contact_stress_of_a_uniform_stress_lattice():
    from compare.synthetic import square_shear_packing
    sig = np.array([[1.2e4, -3.0e3], [-3.0e3, 1.0e4]])
    p = square_shear_packing(12, 30, R, R, sig)
    c = p["contacts"]
    bodies = np.vstack([p["position"], p["bottom_wall"], p["top_wall"]])
    N = len(p["position"])
    grid = coarse.profile_grid(0.0, p["h"], W, 4)
    mp = coarse.coarse_grain_map(p["length"], 24, grid, W, position=p["position"],
                                 velocity=np.zeros((N, 2)), mass=np.ones(N), body_position=bodies,
                                 ci=c["i"], force=c["force"], branch=c["branch"])
    inner = (grid > 8 * W) & (grid < p["h"] - 8 * W)
    assert inner.sum() > 5
    np.testing.assert_allclose(mp.stress_contact[inner],
                               np.broadcast_to(sig, mp.stress_contact[inner].shape), rtol=1e-9)


def test_short_branch_2d_correction_is_exact():
    # |l| < 1e-3 l in 2D: midpoint value plus its second-order correction, against the exact
    # g(across) [Phi(along + |l|) - Phi(along)] / |l| (branch along x)
    ln = 0.9e-3 * W
    L = 1.0
    xi = np.array([[0.5, 0.0]])
    grid = np.linspace(-4 * W, 4 * W, 17)
    nx = 400
    s = coarse.cg_segments_2d(L, nx, grid, xi, np.array([[ln, 0.0]]), [1.0], W)[..., 0]
    x = (np.arange(nx) + 0.5) * L / nx
    sq = math.sqrt(2.0) * W

    def dphi(u):
        if u + 0.5 * ln < 0:
            return 0.5 * (math.erfc(-(u + ln) / sq) - math.erfc(-u / sq))
        return 0.5 * (math.erfc(u / sq) - math.erfc((u + ln) / sq))
    # int_0^1 G(r - r_i + s l) ds with r - r_i = (ux, y): g(y) [Phi(ux + |l|) - Phi(ux)] / |l|
    ux = x - xi[0, 0]
    near = np.abs(ux) < 4 * W
    gy = np.exp(-0.5 * (grid / W) ** 2) / (math.sqrt(2 * math.pi) * W)
    exact = gy[:, None] * np.array([dphi(u) for u in ux[near]])[None, :] / ln
    np.testing.assert_allclose(s[:, near], exact, rtol=1e-11, atol=1e-14 * exact.max())


def test_cg_points_at_the_grid_ends_by_direct_sum():
    # a grid that ends inside the packing: every grid point, the two ends included, holds the
    # direct sum over every point within the cutoff
    rng = np.random.default_rng(5)
    y = rng.uniform(0.0, 0.3, 60)
    w = rng.uniform(0.5, 2.0, 60)
    grid = np.linspace(0.05, 0.25, 37)
    s = coarse.cg_points_1d(grid, y, w, W)[:, 0]
    g = np.exp(-0.5 * ((grid[:, None] - y[None, :]) / W) ** 2) / (math.sqrt(2 * math.pi) * W)
    g[np.abs(grid[:, None] - y[None, :]) > coarse.DEFAULT_CUTOFF * W] = 0.0
    np.testing.assert_allclose(s, g @ w, rtol=1e-13)


def test_2d_segments_translation_invariant_and_layer_edges_offset():
    grid = np.linspace(-0.1, 0.2, 121)
    pos_i = np.array([[0.05, 0.03], [0.1, 0.06]])
    br = np.array([[0.01, 0.012], [-0.006, -0.014]])
    s0 = coarse.cg_segments_2d(0.3, 30, grid, pos_i, br, [1.0, 2.0], W)
    s1 = coarse.cg_segments_2d(0.3, 30, grid + 1.0, pos_i + [0.0, 1.0], br, [1.0, 2.0], W)
    np.testing.assert_allclose(s1, s0, rtol=1e-9, atol=1e-12 * s0.max())
    e = coarse.layer_edges(1.0, 1.1, 0.02)
    np.testing.assert_allclose(e, np.linspace(1.0, 1.1, 6), rtol=1e-15)


def test_exponential_filter_starts_from_the_first_sample():
    out = coarse.exponential_filter(np.array([1.0, 0.0, 0.0, 3.0]), dt=1.0, tau=1.0)
    np.testing.assert_allclose(out, [1.0, 0.5, 0.25, 1.625])
    np.testing.assert_array_equal(coarse.exponential_filter(np.array([2.5]), 1.0, 1.0), [2.5])
    assert coarse.exponential_filter(np.zeros(0), 1.0, 1.0).shape == (0,)


def test_layer_mean_of_no_points():
    """A frame whose grains are all rattlers selects no point: NaN means, zero weights."""
    from compare.coarse import layer_mean
    edges = np.linspace(0.0, 1.0, 5)
    m, w = layer_mean(edges, np.zeros(0), np.zeros(0))
    assert m.shape == (4,) and np.all(np.isnan(m)) and np.all(w == 0)
    m, w = layer_mean(edges, np.zeros(0), np.zeros((0, 3)))
    assert m.shape == (4, 3) and np.all(np.isnan(m))
