"""compare.observables: analytic packings and single contacts."""
from __future__ import annotations

import math

import numpy as np
import pytest

from compare import coarse
from compare import observables as obs
from compare.synthetic import hex_lattice, neighbour_contacts, square_lattice, square_shear_packing

R = 0.0075


def _lattice_stats(pos, L, y0, y1):
    r = np.full(len(pos), R)
    i, j, br = neighbour_contacts(pos, r, L)
    fn = 1.0 + np.arange(len(i)) % 3  # any positive forces
    bearing = obs.force_bearing(fn, np.ones(len(i), np.int8))
    counts = obs.coordination(i, j, bearing, len(pos))
    ratt = obs.rattlers(i, j, bearing, len(pos))
    band = (pos[:, 1] >= y0) & (pos[:, 1] < y1)
    z_raw, z, rf = obs.coordination_stats(counts, ratt, band)
    return obs.packing_fraction(pos[:, 1], r, y0, y1, L), z_raw, z, rf


def test_hexagonal_crystal_phi_and_z():
    pos, L = hex_lattice(12, 14, R)
    s = 2 * R * math.sqrt(3) / 2  # row spacing
    y0 = 3.3 * s
    phi, z_raw, z, rf = _lattice_stats(pos, L, y0, y0 + 6 * s)  # a whole number of row spacings
    assert phi == pytest.approx(math.pi / (2 * math.sqrt(3)), rel=1e-12)
    assert z_raw == 6.0 and z == 6.0 and rf == 0.0
    # a band that is not a whole number of rows does not give the crystal value
    phi_off, *_ = _lattice_stats(pos, L, y0, y0 + 5.5 * s)
    assert abs(phi_off - math.pi / (2 * math.sqrt(3))) > 1e-3


def test_square_lattice_phi_and_z():
    pos, L = square_lattice(10, 12, R)
    a = 2 * R
    phi, z_raw, z, rf = _lattice_stats(pos, L, 2.7 * a, 8.7 * a)
    assert phi == pytest.approx(math.pi / 4, rel=1e-12)
    assert z_raw == 4.0 and z == 4.0 and rf == 0.0


def test_clipped_area_against_quadrature():
    rng = np.random.default_rng(4)
    y = rng.uniform(-1, 2, 20)
    r = rng.uniform(0.2, 0.8, 20)
    y0, y1 = 0.1, 0.9
    a = obs.clipped_area(y, r, y0, y1)
    t = np.linspace(y0, y1, 200001)
    for k in range(len(y)):
        chord = 2 * np.sqrt(np.clip(r[k] ** 2 - (t - y[k]) ** 2, 0, None))
        assert a[k] == pytest.approx(np.trapezoid(chord, t), abs=1e-6)
    assert obs.clipped_area(np.array([0.0]), np.array([1.0]), -5, 5)[0] == pytest.approx(math.pi)


def test_force_bearing_rule():
    fn = np.array([1.0, 2.0, 3.0, 1e-4, 5.0, -1.0])
    act = np.array([1, 1, 1, 1, 0, 1])
    b = obs.force_bearing(fn, act)
    # mean over active positive = (1 + 2 + 3 + 1e-4) / 4; threshold 1e-3 of it
    assert b.tolist() == [True, True, True, False, False, False]
    assert not obs.force_bearing(np.zeros(3), np.ones(3)).any()


def test_rattlers_recursive():
    pos, L = square_lattice(6, 6, R)
    N0 = len(pos)
    i, j, _ = neighbour_contacts(pos, np.full(N0, R), L)
    # dangling chain: grain D touches only E; E touches D and one lattice grain;
    # grain F touches two lattice grains (kept)
    D, E, F = N0, N0 + 1, N0 + 2
    i = np.concatenate([i, [D, E, F, F]])
    j = np.concatenate([j, [E, 0, 7, 8]])
    bearing = np.ones(len(i), bool)
    n = N0 + 3
    ratt = obs.rattlers(i, j, bearing, n)
    assert np.nonzero(ratt)[0].tolist() == [D, E]
    # walls (index >= n) count but are never removed
    ratt2 = obs.rattlers(np.array([0, 0]), np.array([n + 1, n + 2]), np.ones(2, bool), 1)
    assert not ratt2[0]
    counts = obs.coordination(i, j, bearing, n)
    assert counts[D] == 1 and counts[E] == 2 and counts[F] == 2


def _one_contact():
    ri, rj = 0.006, 0.009
    theta = 0.7
    n = np.array([math.cos(theta), math.sin(theta)])
    xj = np.array([0.05, 0.04])
    xi = xj + (ri + rj) * n
    f = np.array([[3.0, -1.2]])  # force on i, with a tangential part
    l = (xi - xj)[None, :]
    return xi, xj, ri, rj, f, l


def test_one_contact_stress_three_routes():
    xi, xj, ri, rj, f, l = _one_contact()
    V = 0.37
    expected = np.outer(f[0], l[0]) / V
    # 1: contact sum
    assert np.allclose(obs.contact_stress(f, l, V), expected, rtol=1e-14)
    # 2: internal moments of the two bodies
    M = obs.internal_moments(np.array([0]), np.array([1]), f, l, np.array([ri, rj]))
    assert np.allclose(obs.moment_stress(M, V), expected, rtol=1e-14)
    assert not np.allclose(M[0], M[1])  # each body carries its share
    # 3: coarse-grained contact stress, integrated over space (times 1/V)
    width = 0.01
    L = 0.4
    y = np.linspace(-0.1, 0.2, 601)
    s1 = coarse.cg_segments_1d(y, [xi[1]], l[:, 1], np.outer(f[0], l[0]).reshape(1, 4), width)
    assert np.allclose(np.trapezoid(s1, y, axis=0).reshape(2, 2) / V, expected, rtol=1e-10)
    s2 = coarse.cg_segments_2d(L, 160, y, xi[None], l, np.outer(f[0], l[0]).reshape(1, 4), width)
    integ = s2.sum(axis=(0, 1)) * (L / 160) * (y[1] - y[0])
    assert np.allclose(integ.reshape(2, 2) / V, expected, rtol=1e-8)


def test_static_packing_stress_equals_wall_force_per_length():
    sig = np.array([[1.3e4, -2.9e3], [-2.9e3, 1.0e4]])
    p = square_shear_packing(8, 7, R, 0.5 * R, sig)
    c = p["contacts"]
    N = len(p["position"])
    L, h = p["length"], p["h"]
    s = obs.contact_stress(c["force"], c["branch"], L * h)
    top = c["j"] >= N + len(p["bottom_wall"])
    wall_force = -c["force"][top].sum(axis=0)  # grains' force on the top wall
    assert np.allclose(s[:, 1], wall_force / L, rtol=1e-12)
    assert np.allclose(s[:, 1], sig[:, 1], rtol=1e-12)
    assert obs.wall_friction(wall_force) == pytest.approx(2.9e3 / 1.0e4)
    # the internal-moment route over every body gives the same tensor
    r_body = np.concatenate([p["radius"], np.full(16, 0.5 * R)])
    M = obs.internal_moments(c["i"], c["j"], c["force"], c["branch"], r_body)
    assert np.allclose(obs.moment_stress(M, L * h), s, rtol=1e-12)
    # a band between grain rows: branch clipping and moments both give sigma
    y = np.vstack([p["position"], p["bottom_wall"], p["top_wall"]])[:, 1]
    a = 2 * R
    y0, y1 = y[0] + 1.5 * a, y[0] + 4.5 * a  # three rows of centres inside
    Vb = L * (y1 - y0)
    w = obs.branch_fraction_in_band(y[c["i"]], c["branch"][:, 1], y0, y1)
    sb = obs.contact_stress(c["force"], c["branch"], Vb, w)
    assert np.allclose(sb[:, 1], sig[:, 1], rtol=1e-12)
    assert np.allclose(sb, sig, rtol=1e-12)  # inside the lattice the horizontal contacts fill the band
    sm = obs.moment_stress(M, Vb, (y >= y0) & (y < y1))
    assert np.allclose(sm, sig, rtol=1e-12)
    # every grain is in force balance
    F = np.zeros((N + 2 * 8, 2))
    np.add.at(F, c["i"], c["force"])
    np.add.at(F, c["j"], -c["force"])
    assert np.allclose(F[:N], 0.0, atol=1e-9)


def test_branch_fraction_in_band():
    y_i = np.array([1.0, 1.0, 0.5, 3.0, 0.5])
    l_y = np.array([1.0, -1.0, 0.0, 1.0, 0.0])  # segments [0,1], [1,2], point 0.5, [2,3], point
    fr = obs.branch_fraction_in_band(y_i, l_y, 0.25, 1.5)
    assert np.allclose(fr, [0.75, 0.5, 1.0, 0.0, 1.0])


def test_kinetic_stress_and_temperature():
    m = np.array([2.0, 3.0, 5.0])
    v = np.array([[1.0, 0.0], [-1.0, 2.0], [0.5, 0.5]])
    mean = np.array([0.5, 0.5])
    dv = v - mean
    s = obs.kinetic_stress(m, v, mean, 2.0)
    ref = sum(m[k] * np.outer(dv[k], dv[k]) for k in range(3)) / 2.0
    assert np.allclose(s, ref)
    T = obs.granular_temperature(dv, np.array([True, True, False]))
    assert np.allclose(T, (np.outer(dv[0], dv[0]) + np.outer(dv[1], dv[1])) / 2)


def test_fabric_anisotropy_and_direction():
    n_x = np.array([[1.0, 0.0], [-1.0, 0.0]])
    a, th = obs.anisotropy(obs.fabric(n_x))
    assert a == pytest.approx(2.0) and th == pytest.approx(0.0)
    iso = np.array([[1.0, 0], [0, 1.0], [-1.0, 0], [0, -1.0]])
    assert obs.anisotropy(obs.fabric(iso))[0] == pytest.approx(0.0, abs=1e-15)
    q = math.pi / 4
    diag = np.array([[math.cos(q), math.sin(q)], [math.cos(q + math.pi / 2), math.sin(q + math.pi / 2)]])
    a, th = obs.anisotropy(obs.force_fabric(diag, np.array([3.0, 1.0])))
    # <f_n n n> / <f_n> = (3 n1 n1 + n2 n2) / 4: eigenvalues 3/4, 1/4 along 45 deg
    assert a == pytest.approx(2.0 * 0.5) and th == pytest.approx(q)
