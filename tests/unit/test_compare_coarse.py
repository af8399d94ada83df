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
