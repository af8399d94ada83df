"""Synthetic packings and trajectories with known answers (tests, benchmarks).

* :func:`hex_lattice`, :func:`square_lattice`: touching disks, periodic in x.
* :func:`neighbour_contacts`: touching pairs (minimum image in x).
* :func:`square_shear_packing`: a square lattice between two rows of wall
  disks (one disk above / below each column) carrying the contact forces of a
  uniform symmetric stress ``sigma`` (compression-positive): on grain i from
  the neighbour at ``x_i + a e_b``, ``f = -a sigma e_b``; every grain is in
  force and torque balance, the contact stress over V = L h has
  ``sigma[:, 1] = sigma[:, 1]`` exactly and the grains' force on the top wall
  is ``(sigma_xy, sigma_yy) L``.
* :func:`write_square_shear_trajectory`: a trajectory of such frames with an
  affine velocity field, for the driver.
* :func:`wall_profile_frames`: per-frame layer sums (mass, momentum, contact
  counts) of exact wall-perturbed profiles (docs/spec/method.md §6 sinh / cosh forms),
  optionally with time-correlated noise, for the profile fits;
  :func:`cg_wall_profile`: the Gaussian-coarse-grained version of the same
  profiles (grains only between the wall rows), as the analysis smooths them.
"""
from __future__ import annotations

import math

import numpy as np

from xval.sample import Sample
from xval.trajectory import STAGE_COMPRESSION, STAGE_SHEAR, TrajectoryWriter

__all__ = ["hex_lattice", "square_lattice", "neighbour_contacts", "square_shear_packing",
           "write_square_shear_trajectory", "wall_profile_truth", "wall_profile_frames",
           "cg_wall_profile"]


def hex_lattice(n_col: int, n_row: int, radius: float, y0: float = 0.0) -> tuple[np.ndarray, float]:
    """Touching disks on a triangular lattice (rows along x, even n_row for periodicity).

    Args:
        n_col (int): disks per row.
        n_row (int): rows.
        radius (float): disk radius [m].
        y0 (float): first row height [m].

    Returns:
        tuple: (positions (n_col n_row, 2) [m], periodic length L [m]).
    """
    a = 2.0 * radius
    L = n_col * a
    rows = []
    for r in range(n_row):
        x = (np.arange(n_col) + 0.5 * (r % 2)) * a
        rows.append(np.column_stack([x, np.full(n_col, y0 + r * a * math.sqrt(3.0) / 2.0)]))
    return np.vstack(rows), L


def square_lattice(n_col: int, n_row: int, radius: float, y0: float = 0.0) -> tuple[np.ndarray, float]:
    """Touching disks on a square lattice; returns (positions, L)."""
    a = 2.0 * radius
    x, y = np.meshgrid(np.arange(n_col) * a, y0 + np.arange(n_row) * a)
    return np.column_stack([x.ravel(), y.ravel()]), n_col * a


def neighbour_contacts(pos: np.ndarray, radius: np.ndarray, length: float,
                       tol: float = 1e-9) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pairs within r_i + r_j (1 + tol): (i, j, branch = x_i - x_j minimum image)."""
    pos = np.asarray(pos, np.float64)
    radius = np.broadcast_to(np.asarray(radius, np.float64), (len(pos),))
    d = pos[:, None, :] - pos[None, :, :]
    d[..., 0] -= length * np.round(d[..., 0] / length)
    dist = np.hypot(d[..., 0], d[..., 1])
    touch = dist <= (radius[:, None] + radius[None, :]) * (1.0 + tol)
    i, j = np.nonzero(np.triu(touch, 1))
    return i.astype(np.int64), j.astype(np.int64), d[i, j]


def square_shear_packing(n_col: int, n_row: int, radius: float, wall_radius: float,
                         sigma: np.ndarray) -> dict:
    """Square lattice between wall rows with the forces of a uniform stress (module docstring).

    Args:
        n_col (int): columns (the periodic length is n_col 2 radius).
        n_row (int): grain rows.
        radius (float): grain radius [m].
        wall_radius (float): wall-disk radius [m].
        sigma ((2, 2) float64): symmetric stress, compression-positive [Pa].

    Returns:
        dict: position (N, 2), radius (N,), bottom_wall (n_col, 2), top_wall
        (n_col, 2), length, h, contacts {i, j, force, branch, active}.
    """
    sigma = np.asarray(sigma, np.float64)
    a = 2.0 * radius
    aw = radius + wall_radius
    pos, L = square_lattice(n_col, n_row, radius, y0=aw)
    pos[:, 0] += 0.5 * a  # columns at (c + 1/2) a: off the slab edges k L / n
    N = len(pos)
    h = (n_row - 1) * a + 2.0 * aw
    xs = (np.arange(n_col) + 0.5) * a
    bottom = np.column_stack([xs, np.zeros(n_col)])
    top = np.column_stack([xs, np.full(n_col, h)])
    ci, cj, fo, br = [], [], [], []
    ex, ey = np.array([1.0, 0.0]), np.array([0.0, 1.0])
    for r in range(n_row):
        for c in range(n_col):
            g = r * n_col + c
            ci.append(g)
            cj.append(r * n_col + (c + 1) % n_col)
            fo.append(-a * sigma @ ex)
            br.append(-a * ex)
            if r + 1 < n_row:
                ci.append(g)
                cj.append(g + n_col)
                fo.append(-a * sigma @ ey)
                br.append(-a * ey)
    for c in range(n_col):
        ci.append(c)                       # bottom row grain on bottom wall disk c
        cj.append(N + c)
        fo.append(a * sigma @ ey)
        br.append(aw * ey)
        g = (n_row - 1) * n_col + c        # top row grain under top wall disk c
        ci.append(g)
        cj.append(N + n_col + c)
        fo.append(-a * sigma @ ey)
        br.append(-aw * ey)
    contacts = {"i": np.array(ci), "j": np.array(cj), "force": np.array(fo),
                "branch": np.array(br), "active": np.ones(len(ci), np.int8)}
    return {"position": pos, "radius": np.full(N, radius), "bottom_wall": bottom, "top_wall": top,
            "length": L, "h": h, "contacts": contacts}


def write_square_shear_trajectory(path, scene, *, n_col: int, n_row: int, n_frames: int,
                                  mu: float = 0.3, shear_rate: float = 1.0,
                                  noise: float = 0.02, velocity_noise: float = 0.0,
                                  series_per_frame: int = 5, seed: int = 0,
                                  compression_frames: int = 1, transient: float = 0.0,
                                  transient_strain: float = 0.05, velocity_profile=None,
                                  window_pairs=None) -> dict:
    """Write a trajectory of a statically stressed square lattice with an affine shear flow.

    Each frame's stress is ``sigma_yy = scene.pressure``, ``sigma_xy = -mu
    sigma_yy (1 + noise xi)``, ``sigma_xx = sigma_yy``; velocities
    ``v_x = shear_rate (y - h/2) + velocity_noise eta``. The series carry the
    matching wall forces, h and contact stress.

    Args:
        path: output file.
        scene: the scene stamped into the file (its d should be 2 radius).
        n_col (int): columns.
        n_row (int): rows.
        n_frames (int): shear frames.
        mu (float): imposed friction [-].
        shear_rate (float): affine rate [1/s].
        noise (float): relative frame-to-frame noise on sigma_xy [-].
        velocity_noise (float): velocity noise [m/s].
        series_per_frame (int): series rows per frame (0: no series at all).
        seed (int): random seed.
        compression_frames (int): stage-0 frames written first (ignored by the analysis).
        transient (float): start-up overshoot: sigma_xy carries the factor
            ``1 + transient exp(-strain / transient_strain)`` [-].
        transient_strain (float): decay strain of the overshoot [-].
        velocity_profile (callable | None): ``v_x(y - h/2)`` [m/s] in place of the affine
            field (e.g. a sinh wall-perturbed profile); the walls move at its value at +-h/2.
        window_pairs (callable | None): ``window_pairs(k, contacts)`` -> (i, j) or None, the
            shear frame k's ``/window_contacts`` record (None: not recorded; compression
            frames never have one).

    Returns:
        dict: the truth (mu, phi, z, h, length, sigma_yy, shear_rate, n).
    """
    rng = np.random.default_rng(seed)
    R = 0.5 * scene.d
    Rw = 0.5 * scene.d_wall
    syy = scene.pressure
    base = square_shear_packing(n_col, n_row, R, Rw, np.diag([syy, syy]))
    L, h = base["length"], base["h"]
    sample = Sample(position=base["position"], radius=base["radius"], bottom_wall=base["bottom_wall"],
                    top_wall=base["top_wall"], wall_radius=Rw, length=L, height=h)
    w = TrajectoryWriter.create(path, scene, sample, engine="synthetic", versions={"xval": "test"})
    v_top = 0.5 * shear_rate * h if velocity_profile is None else float(velocity_profile(0.5 * h))
    de = scene.run.output_every
    y = base["position"][:, 1]
    N = len(y)
    step = 0
    t = 0.0
    dt_frame = de / shear_rate
    for k in range(compression_frames + n_frames):
        stage = STAGE_COMPRESSION if k < compression_frames else STAGE_SHEAR
        kk = k - compression_frames
        strain = 0.0 if stage == STAGE_COMPRESSION else kk * de
        over = 1.0 + transient * math.exp(-strain / transient_strain)
        sxy = -mu * syy * (1.0 + noise * rng.standard_normal()) * over
        sig = np.array([[syy, sxy], [sxy, syy]])
        pk = square_shear_packing(n_col, n_row, R, Rw, sig)
        vel = np.zeros((N, 2))
        if stage == STAGE_SHEAR:
            vel[:, 0] = (shear_rate * (y - 0.5 * h) if velocity_profile is None
                         else velocity_profile(y - 0.5 * h))
        vel += velocity_noise * rng.standard_normal((N, 2))
        w.write_frame(step=step, time=t, strain=strain, stage=stage, position=base["position"],
                      velocity=vel, angular_velocity=np.zeros(N), bottom_shift=[0.0, 0.0],
                      top_shift=[0.0, 0.0], bottom_velocity=[-v_top, 0.0], top_velocity=[v_top, 0.0],
                      contacts=pk["contacts"],
                      window_pairs=(None if window_pairs is None or stage != STAGE_SHEAR
                                    else window_pairs(kk, pk["contacts"])))
        m = series_per_frame
        t += dt_frame
        if m == 0:
            step += 1
            continue
        ss = step + np.arange(m)
        tt = t - dt_frame + np.arange(m) * dt_frame / m
        st = strain + np.arange(m) * (de / m if stage == STAGE_SHEAR else 0.0)
        over = 1.0 + transient * np.exp(-st / transient_strain)
        sxy_rows = -mu * syy * (1.0 + noise * rng.standard_normal(m)) * over
        ke = 0.5 * scene.particles.density * math.pi * R * R * float((vel ** 2).sum()) * np.ones(m)
        w.write_series(ss, tt, stage=np.full(m, stage, float), strain=st, h=np.full(m, h),
                       top_y=np.full(m, h), top_vy=np.zeros(m),
                       wall_force_top=np.column_stack([sxy_rows * L, np.full(m, syy * L)]),
                       wall_force_bottom=np.column_stack([-sxy_rows * L, np.full(m, -syy * L)]),
                       kinetic_energy=ke,
                       stress_contact=np.column_stack([np.full(m, syy), np.full(m, syy), sxy_rows]))
        step += m
    w.finish()
    return {"mu": mu, "phi": math.pi / 4.0, "z": 4.0, "h": h, "length": L, "sigma_yy": syy,
            "shear_rate": shear_rate, "n": N}


def wall_profile_truth(h: float, d: float, xi_v: float, xi_z: float | None = None,
                       gamma_star: float = 1.0, rate_excess: float = 1.0, z_star: float = 3.5,
                       z_drop: float = 0.5) -> dict:
    """Parameters of exact wall-perturbed profiles (docs/spec/method.md §6), y from the centre.

    ``v_x = c1 y + c2 xi_v sinh(y / xi_v)`` with ``c1 + c2 = gamma_star`` and the
    strain rate at a wall row (|y| = h / 2) ``gamma_star (1 + rate_excess)``;
    ``z = z* - 2 A (cosh(y / xi_z) - 1)`` dropping by ``z_drop`` at a wall row.

    Args:
        h (float): gap, wall-row centre line to centre line [m].
        d (float): grain diameter [m].
        xi_v (float): velocity perturbation length [m].
        xi_z (float | None): coordination perturbation length (xi_v if None) [m].
        gamma_star (float): central strain rate [1/s].
        rate_excess (float): relative excess strain rate at the wall rows [-].
        z_star (float): central coordination [-].
        z_drop (float): drop of z at the wall rows [-].

    Returns:
        dict: h, d, xi_v, xi_z, gamma_star, c1, c2, z_star, A.
    """
    xi_z = xi_v if xi_z is None else xi_z
    c2 = rate_excess * gamma_star / (math.cosh(0.5 * h / xi_v) - 1.0)
    A = z_drop / (2.0 * (math.cosh(0.5 * h / xi_z) - 1.0))
    return {"h": h, "d": d, "xi_v": xi_v, "xi_z": xi_z, "gamma_star": gamma_star,
            "c1": gamma_star - c2, "c2": c2, "z_star": z_star, "A": A}


def _v_int(y, t):
    """Antiderivative of c1 y + c2 xi sinh(y / xi)."""
    return 0.5 * t["c1"] * y * y + t["c2"] * t["xi_v"] ** 2 * np.cosh(y / t["xi_v"])


def _z_int(y, t):
    """Antiderivative of z* - 2 A (cosh(y / xi) - 1)."""
    return (t["z_star"] + 2.0 * t["A"]) * y - 2.0 * t["A"] * t["xi_z"] * np.sinh(y / t["xi_z"])


def _ar1(rng, shape, tau: float) -> np.ndarray:
    """Unit-variance AR(1) series along axis 0 with integrated autocorrelation time tau [frames]."""
    rho = (tau - 1.0) / (tau + 1.0)
    e = rng.standard_normal(shape)
    x = np.empty(shape)
    x[0] = e[0]
    for k in range(1, shape[0]):
        x[k] = rho * x[k - 1] + math.sqrt(1.0 - rho * rho) * e[k]
    return x


def wall_profile_frames(truth: dict, *, n_frames: int = 100, layer_width: float | None = None,
                        gap: float | None = None, grains_per_d: float = 10.0,
                        noise_v: float = 0.0, noise_common: float = 0.0, noise_z: float = 0.0,
                        tau: float = 1.0, seed: int = 0) -> dict:
    """Per-frame layer sums of exact wall-perturbed profiles, as ``ShearAnalysis`` accumulates them.

    Bins of ``layer_width`` (d / 2) tile the gap between the wall-row centre lines
    (y = -h/2 ... h/2); grain centres fill [-h/2 + gap, h/2 - gap] uniformly
    (``gap`` = d: equal grain and wall-disk sizes). Each bin holds the exact bin
    averages over its occupied part: mass ``grains_per_d`` per d of occupied
    height, momentum = mass <v_x>, contact counts = grains <z>. Noise, in
    time-correlated AR(1) form along the frames (integrated autocorrelation
    time ``tau`` frames; zero mean, so the truth is the expectation):
    ``v_x`` per bin ``+ noise_v eta_fb + noise_common gamma_star y eps_f`` (the
    common part a fluctuation of the whole profile's slope, correlated across
    bins), ``z`` per bin ``+ noise_z zeta_fb``.

    Args:
        truth (dict): :func:`wall_profile_truth`.
        n_frames (int): frames.
        layer_width (float | None): bin width (d / 2) [m].
        gap (float | None): wall-row centre line to the nearest grain centre (d) [m].
        grains_per_d (float): grains per d of occupied height and frame [-].
        noise_v (float): per-bin velocity noise [m/s].
        noise_common (float): relative slope noise, common to every bin [-].
        noise_z (float): per-bin coordination noise [-].
        tau (float): integrated autocorrelation time of the noise [frames].
        seed (int): random seed.

    Returns:
        dict: ``y`` (B,) bin centres from the centre [m], ``edges`` (B + 1,),
        ``frames`` {m, px, z_num, z_den} (F, B) each, ``truth``.
    """
    h, d = truth["h"], truth["d"]
    lw = 0.5 * d if layer_width is None else layer_width
    gap = d if gap is None else gap
    n = max(1, int(round(h / lw)))
    e = np.linspace(-0.5 * h, 0.5 * h, n + 1)
    lo = np.clip(e[:-1], -0.5 * h + gap, 0.5 * h - gap)
    hi = np.clip(e[1:], -0.5 * h + gap, 0.5 * h - gap)
    occ = hi - lo
    with np.errstate(divide="ignore", invalid="ignore"):
        vb = np.where(occ > 0, (_v_int(hi, truth) - _v_int(lo, truth)) / occ, 0.0)
        zb = np.where(occ > 0, (_z_int(hi, truth) - _z_int(lo, truth)) / occ, 0.0)
    mass = grains_per_d * occ / d
    yc = 0.5 * (e[1:] + e[:-1])
    rng = np.random.default_rng(seed)
    F = int(n_frames)
    v = np.broadcast_to(vb, (F, n)).copy()
    z = np.broadcast_to(zb, (F, n)).copy()
    if noise_v:
        v += noise_v * _ar1(rng, (F, n), tau)
    if noise_common:
        v += noise_common * truth["gamma_star"] * yc[None, :] * _ar1(rng, (F, 1), tau)
    if noise_z:
        z += noise_z * _ar1(rng, (F, n), tau)
    m = np.broadcast_to(mass, (F, n)).copy()
    return {"y": yc, "edges": e, "truth": truth,
            "frames": {"m": m, "px": m * v, "z_num": m * z, "z_den": m.copy()}}


def cg_wall_profile(truth: dict, grid: np.ndarray, width: float, gap: float | None = None,
                    n_points: int = 20000) -> dict:
    """The exact profiles coarse-grained as ``compare.coarse`` does it (grains only in the gap).

    Points uniform over [-h/2 + gap, h/2 - gap] carry v_x and z; the profiles are
    the Gaussian-weighted means ``sum v G / sum G`` (the CG velocity p / rho and
    the particle-weighted z field), truncated at the walls as in a real packing.

    Args:
        truth (dict): :func:`wall_profile_truth`.
        grid ((ny,) float64): uniform grid from the centre [m].
        width (float): Gaussian l [m].
        gap (float | None): wall-row centre line to the nearest grain centre (d) [m].
        n_points (int): points.

    Returns:
        dict: y, v_x, z on the grid.
    """
    from .coarse import cg_points_1d
    h = truth["h"]
    gap = truth["d"] if gap is None else gap
    y = np.linspace(-0.5 * h + gap, 0.5 * h - gap, n_points)
    t = truth
    v = t["c1"] * y + t["c2"] * t["xi_v"] * np.sinh(y / t["xi_v"])
    z = t["z_star"] - 2.0 * t["A"] * (np.cosh(y / t["xi_z"]) - 1.0)
    s = cg_points_1d(grid, y, np.column_stack([np.ones_like(y), v, z]), width)
    with np.errstate(divide="ignore", invalid="ignore"):
        return {"y": np.asarray(grid), "v_x": s[:, 1] / s[:, 0], "z": s[:, 2] / s[:, 0]}
