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
    # a band that is not a whole number of rows: rows at k s cut at 3.3 s (row 3, cap above a
    # chord 0.3 s over its centre inside) and at 8.8 s (row 9, cap below a chord 0.2 s under it)
    phi_off, *_ = _lattice_stats(pos, L, y0, y0 + 5.5 * s)
    cut = (5 * math.pi * R * R + _segment(0.3 * s, R) + _segment(0.2 * s, R)) * 12
    assert phi_off == pytest.approx(cut / (L * 5.5 * s), rel=1e-12)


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


# --------------------------------------------------------------------------
# exact expectations that a sign flip or a dropped term cannot pass
# --------------------------------------------------------------------------

def _segment(t, r):
    """Area of a disk of radius r beyond a chord at distance t >= 0 from its centre (analytic)."""
    return r * r * math.acos(t / r) - t * math.sqrt(r * r - t * t)


def test_packing_fraction_band_cut_disks_analytic():
    # disks straddling the band edges contribute their clipped area, not all-or-nothing
    # by centre: circle segments of the textbook formula r^2 acos(t/r) - t sqrt(r^2 - t^2)
    r = np.array([0.006, 0.008, 0.005, 0.007, 0.010, 0.004])
    y0, y1, L = 0.10, 0.13, 0.5
    y = np.array([y0 + 0.002,            # centre inside, 0.004 below y0 cut off
                  y0 - 0.003,            # centre outside, its cap above y0 inside
                  y1 - 0.001,            # centre inside, cap above y1 cut off
                  y1 + 0.0035,           # centre outside, cap below y1 inside
                  0.5 * (y0 + y1),       # fully inside (its diameter < band width)
                  y0 + 0.02])            # fully inside
    expected = np.array([math.pi * r[0] ** 2 - _segment(0.002, r[0]), _segment(0.003, r[1]),
                         math.pi * r[2] ** 2 - _segment(0.001, r[2]), _segment(0.0035, r[3]),
                         math.pi * r[4] ** 2, math.pi * r[5] ** 2])
    np.testing.assert_allclose(obs.clipped_area(y, r, y0, y1), expected, rtol=1e-12)
    phi = obs.packing_fraction(y, r, y0, y1, L)
    assert phi == pytest.approx(expected.sum() / (L * (y1 - y0)), rel=1e-12)
    # the centre count would differ by far more than rounding
    by_centre = np.sum(math.pi * r ** 2 * ((y >= y0) & (y < y1))) / (L * (y1 - y0))
    assert abs(phi - by_centre) > 1e-3 * phi
    # a disk wider than the band: the band's strip of it, two segments removed
    big = obs.clipped_area(np.array([y0 + 0.01]), np.array([0.05]), y0, y1)[0]
    assert big == pytest.approx(math.pi * 0.05 ** 2 - _segment(0.01, 0.05) - _segment(0.02, 0.05),
                                rel=1e-12)
    assert math.isnan(obs.packing_fraction(y, r, y1, y0, L))


def test_disk_area_below_is_the_lower_part():
    r = 0.01
    for t in (-0.006, -0.002, 0.0, 0.003, 0.009):
        below = obs.disk_area_below(t, r)
        cap_above = _segment(t, r) if t >= 0 else math.pi * r * r - _segment(-t, r)
        assert below == pytest.approx(math.pi * r * r - cap_above, rel=1e-12)
    assert obs.disk_area_below(-2 * r, r) == 0.0
    assert obs.disk_area_below(2 * r, r) == pytest.approx(math.pi * r * r, rel=1e-15)


def test_kinetic_stress_of_a_synthetic_gas():
    # a gas with a mean drift U: the kinetic stress is (1/V) sum m dv dv about the mean,
    # compression-positive (a positive-definite tensor), Galilean invariant
    rng = np.random.default_rng(3)
    m = rng.uniform(0.2, 0.9, 50)
    w = rng.normal(size=(50, 2)) * [0.7, 0.3] + rng.normal(size=(50, 1)) * [0.4, 0.4]
    U = np.array([1.5, -0.4])
    V = 0.031
    s = obs.kinetic_stress(m, U + w, U, V)
    ref = np.zeros((2, 2))
    for k in range(50):
        for a in range(2):
            for b in range(2):
                ref[a, b] += m[k] * w[k, a] * w[k, b] / V
    np.testing.assert_allclose(s, ref, rtol=1e-13)
    assert s[0, 0] > 0 and s[1, 1] > 0 and np.linalg.det(s) > 0 and s[0, 1] > 0
    np.testing.assert_allclose(obs.kinetic_stress(m, U + w, U + 7.0, V),
                               obs.kinetic_stress(m, w, 7.0, V), rtol=1e-12)
    sel = np.arange(50) % 3 == 0
    np.testing.assert_allclose(obs.kinetic_stress(m, U + w, U, V, sel),
                               obs.kinetic_stress(m[sel], w[sel], 0.0, V), rtol=1e-13)


def test_wall_friction_sign_and_ratio():
    # top wall dragged at +x: the grains push it up (F_y > 0) and hold it back (F_x < 0)
    assert obs.wall_friction(np.array([-2.0, 8.0])) == pytest.approx(0.25)
    np.testing.assert_allclose(obs.wall_friction(np.array([[-1.0, 4.0], [3.0, 6.0]])), [0.25, -0.5])


def test_central_band_edges():
    assert obs.central_band(0.1, 0.5, 0.015) == pytest.approx((0.13, 0.47))
    assert obs.central_band(0.1, 0.5, 0.015, margin=3.0) == pytest.approx((0.145, 0.455))


def test_contact_normals_and_midpoints():
    br = np.array([[3.0, 4.0], [0.0, -2.0]])
    np.testing.assert_allclose(obs.contact_normals(br), [[0.6, 0.8], [0.0, -1.0]])
    np.testing.assert_allclose(obs.contact_midpoints(np.array([[1.0, 1.0], [0.0, 5.0]]), br),
                               [[-0.5, -1.0], [0.0, 6.0]])


def test_coordination_stats_rattler_free_counts():
    counts = np.array([3, 4, 1, 0, 5, 2])
    ratt = np.array([False, False, True, True, False, False])
    free = np.array([3, 3, 0, 0, 4, 2])
    region = np.array([True, True, True, True, False, True])
    z_raw, z, rf = obs.coordination_stats(counts, ratt, region, free)
    assert z_raw == pytest.approx((3 + 4 + 1 + 0 + 2) / 5)
    assert z == pytest.approx((3 + 3 + 2) / 3)
    assert rf == pytest.approx(2 / 5)
    assert obs.coordination_stats(counts, ratt, region)[1] == pytest.approx((3 + 4 + 2) / 3)
    assert all(math.isnan(v) for v in obs.coordination_stats(counts, ratt, np.zeros(6, bool)))


def test_internal_moments_split_by_radii():
    # M_i = -f (x) r_i with r_i = -l R_i / (R_i + R_j) from i, and on j the reaction -f at
    # r_j = +l R_j / (R_i + R_j): shares R_i / (R_i + R_j) and R_j / (R_i + R_j) of f (x) l
    f = np.array([[2.0, -1.0]])
    l = np.array([[0.01, 0.02]])
    M = obs.internal_moments(np.array([0]), np.array([1]), f, l, np.array([0.003, 0.006]))
    fl = np.outer(f[0], l[0])
    np.testing.assert_allclose(M[0], fl / 3.0, rtol=1e-14)
    np.testing.assert_allclose(M[1], 2.0 * fl / 3.0, rtol=1e-14)
    assert obs.moment_stress(M, 0.5, np.array([False, True])) == pytest.approx(2.0 * fl / 3.0 / 0.5)


# ---- the driver's use of them: whole-sample and central-band stresses with a gas part

GAS_SETS = ["walls.roughness_ratio=1.0", "walls.rows=2", "geometry.height=16",
            "run.output_every=0.01", "run.strain=0.5", "run.steady_from=0"]


def _write_lattice_gas(path, scene, n_col, n_row, n_frames, sig, U, seed):
    """Static square-lattice contact stress sig plus a gas part: per row the velocities are
    U +- w_row (alternating along the row), so every row's mean is U and the coarse-grained
    velocity is U everywhere; dv = +-w_row exactly. Returns the per-frame dv."""
    from compare.synthetic import square_shear_packing
    from xval.sample import Sample
    from xval.trajectory import TrajectoryWriter
    R, Rw = 0.5 * scene.d, 0.5 * scene.d_wall
    p = square_shear_packing(n_col, n_row, R, Rw, sig)
    sample = Sample(position=p["position"], radius=p["radius"], bottom_wall=p["bottom_wall"],
                    top_wall=p["top_wall"], wall_radius=Rw, length=p["length"], height=p["h"])
    w = TrajectoryWriter.create(path, scene, sample, engine="synthetic", versions={"xval": "t"})
    rng = np.random.default_rng(seed)
    N = len(p["position"])
    alt = np.where(np.arange(N) % n_col % 2 == 0, 1.0, -1.0)
    dvs = []
    for k in range(n_frames):
        amp = rng.normal(size=(n_row, 2)) * [1.2, 0.9] + rng.normal(size=(n_row, 1)) * 0.5
        dv = alt[:, None] * np.repeat(amp, n_col, axis=0)
        dvs.append(dv)
        w.write_frame(step=10 * k, time=0.01 * k, strain=0.01 * k, stage=1, position=p["position"],
                      velocity=U + dv, angular_velocity=np.zeros(N), bottom_shift=[0.0, 0.0],
                      top_shift=[0.0, 0.0], bottom_velocity=[0.0, 0.0], top_velocity=[0.0, 0.0],
                      contacts=p["contacts"])
    w.finish()
    return p, np.array(dvs)


def test_driver_total_and_band_stress_with_a_gas(tmp_path, make_scene):
    from compare.analysis import AnalysisSettings, ShearAnalysis
    from xval.trajectory import open_trajectory
    scene = make_scene(*GAS_SETS)
    n_col, n_row, nf = 10, 8, 6
    sig = np.array([[1.1e4, -3.2e3], [-3.2e3, 1.0e4]])
    U = np.array([0.35, -0.12])
    path = tmp_path / "gas.h5"
    p, dvs = _write_lattice_gas(path, scene, n_col, n_row, nf, sig, U, seed=5)
    margin = 2.25  # band edges cut the second and the last-but-one rows
    with open_trajectory(path) as t:
        an = ShearAnalysis(t, scene, AnalysisSettings(band_margin=margin)).run()
    fs, vals = an.frame_series, an.summary.values
    R, d, L, h = 0.5 * scene.d, scene.d, p["length"], p["h"]
    m = scene.particles.density * math.pi * R * R
    y = p["position"][:, 1]
    y0, y1 = margin * d, h - margin * d
    in_band = (y >= y0) & (y < y1)
    K = np.einsum("fia,fib->fab", dvs, dvs) * m / (L * h)          # whole-sample gas part
    Kb = np.einsum("fia,fib->fab", dvs[:, in_band], dvs[:, in_band]) * m / (L * (y1 - y0))
    a = 2 * R
    cxx = sig[0, 0] * n_row * a / h  # horizontal branches only carry f_x l_x
    np.testing.assert_allclose(fs["kyy"], K[:, 1, 1], rtol=1e-10)
    np.testing.assert_allclose(fs["kxy"], K[:, 0, 1], rtol=1e-10)
    # the total stress mu is made of: contact + kinetic, compression-positive
    np.testing.assert_allclose(fs["syy"], sig[1, 1] + K[:, 1, 1], rtol=1e-10)
    np.testing.assert_allclose(fs["sxy"], sig[0, 1] + K[:, 0, 1], rtol=1e-10)
    np.testing.assert_allclose(fs["sxx"], cxx + K[:, 0, 0], rtol=1e-10)
    assert np.all(K[:, 1, 1] > 0.1 * sig[1, 1])  # the gas part is not negligible
    mu = -np.mean(sig[0, 1] + K[:, 0, 1]) / np.mean(sig[1, 1] + K[:, 1, 1])
    assert vals["mu"] == pytest.approx(mu, rel=1e-10)
    assert vals["sigma_yy"] == pytest.approx(np.mean(sig[1, 1] + K[:, 1, 1]), rel=1e-10)
    assert vals["sigma_kinetic_yy"] == pytest.approx(np.mean(K[:, 1, 1]), rel=1e-10)
    # central band: vertical branches clipped exactly (contact part = sig), gas of its grains
    np.testing.assert_allclose(fs["byy"], sig[1, 1] + Kb[:, 1, 1], rtol=1e-10)
    np.testing.assert_allclose(fs["bxy"], sig[0, 1] + Kb[:, 0, 1], rtol=1e-10)
    mu_b = -np.mean(sig[0, 1] + Kb[:, 0, 1]) / np.mean(sig[1, 1] + Kb[:, 1, 1])
    assert vals["mu_center"] == pytest.approx(mu_b, rel=1e-10)
    # granular temperature of the band's grains about the local mean velocity U
    T = np.einsum("fia,fib->fab", dvs[:, in_band], dvs[:, in_band]) / in_band.sum()
    np.testing.assert_allclose(fs["T_yy"], T[:, 1, 1], rtol=1e-10)
    np.testing.assert_allclose(fs["T_xy"], T[:, 0, 1], rtol=1e-10)
    # phi of the band: clipped disk areas (two cut rows give two segments per column)
    seg = _segment(0.5 * R, R)
    phi = n_col * ((n_row - 4) * math.pi * R * R + 2 * seg) / (L * (y1 - y0))
    np.testing.assert_allclose(fs["phi"], phi, rtol=1e-12)
    assert abs(phi - n_col * (n_row - 4) * math.pi * R * R / (L * (y1 - y0))) > 0.01


# ---- found by mutation testing (scripts/mutate_py.py): edges of the rules

def test_force_bearing_threshold_edges():
    # the threshold is 1e-3 of the mean over active contacts with f_n > 0 (exactly zero
    # excluded): mean (2 + 4 + 1.4e-3 + 1.6e-3) / 4, threshold 1.50075e-3 (with the zero
    # counted it would be 1.2006e-3 and 1.4e-3 would bear)
    fn = np.array([2.0, 4.0, 0.0, 1.4e-3, 1.6e-3])
    act = np.ones(len(fn), np.int8)
    assert obs.force_bearing(fn, act).tolist() == [True, True, False, False, True]
    # a larger fraction moves the edge: 2e-3 of the mean = 3.0015e-3
    assert obs.force_bearing(fn, act, 2e-3).tolist() == [True, True, False, False, False]


def test_branch_fraction_half_open_band_for_flat_branches():
    fr = obs.branch_fraction_in_band(np.array([0.25, 1.5, 1.0]), np.zeros(3), 0.25, 1.5)
    assert fr.tolist() == [1.0, 0.0, 1.0]  # [y0, y1): on y0 in, on y1 out


def test_coordination_with_a_wall_disk_as_body_i():
    # contacts may list the wall disk first: it counts for the grain only
    n = 3
    i = np.array([n, 0, n + 1, 1])
    j = np.array([0, 1, 2, n])
    c = obs.coordination(i, j, np.ones(4, bool), n)
    assert c.tolist() == [2, 2, 1]


def _rattlers_brute(i, j, n):
    alive = np.ones(n, bool)
    edges = [(a, b) for a, b in zip(i, j)]
    while True:
        cnt = np.zeros(n, int)
        for a, b in edges:
            if (a >= n or alive[a]) and (b >= n or alive[b]):
                if a < n:
                    cnt[a] += 1
                if b < n:
                    cnt[b] += 1
        drop = alive & (cnt < 2)
        if not drop.any():
            return ~alive
        alive &= ~drop


def test_rattlers_match_brute_force_on_random_networks():
    rng = np.random.default_rng(8)
    for trial in range(30):
        n = int(rng.integers(5, 40))
        nc = int(rng.integers(0, 3 * n))
        i = rng.integers(0, n + 4, nc)  # a few wall disks (>= n) too
        j = rng.integers(0, n + 4, nc)
        keep = i != j
        i, j = i[keep], j[keep]
        bearing = rng.random(len(i)) < 0.8
        ref = _rattlers_brute(i[bearing], j[bearing], n)
        np.testing.assert_array_equal(obs.rattlers(i, j, bearing, n), ref, err_msg=f"trial {trial}")


def test_fabric_of_one_and_of_weightless_contacts():
    n = np.array([[0.6, 0.8]])
    np.testing.assert_allclose(obs.fabric(n), [[0.36, 0.48], [0.48, 0.64]], rtol=1e-15)
    assert np.isnan(obs.fabric(np.zeros((0, 2)))).all()
    assert np.isnan(obs.force_fabric(np.array([[1.0, 0.0], [0.0, 1.0]]), np.zeros(2))).all()


def test_anisotropy_direction_at_a_general_angle():
    for q in (math.radians(30.0), math.radians(110.0)):
        n = np.array([[math.cos(q), math.sin(q)]])
        a, th = obs.anisotropy(obs.fabric(n))
        assert a == pytest.approx(2.0) and th == pytest.approx(q, abs=1e-12)
    # a symmetric tensor with eigenvalues 0.7, 0.3 along 20 deg
    q = math.radians(20.0)
    rot = np.array([[math.cos(q), -math.sin(q)], [math.sin(q), math.cos(q)]])
    a, th = obs.anisotropy(rot @ np.diag([0.7, 0.3]) @ rot.T)
    assert a == pytest.approx(0.8) and th == pytest.approx(q, abs=1e-12)
