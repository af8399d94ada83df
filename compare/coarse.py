"""Profiles across y: layer binning and Goldhirsch coarse-graining (docs/spec/method.md §5).

Coarse-graining function: the normalised Gaussian of standard deviation l,
``G(r) = exp(-r^2 / 2 l^2) / (2 pi l^2)`` (default l = 1.5 d). Fields are
evaluated on a regular grid of spacing below l:

* 2D maps on an (ny, nx) grid over [0, L) x [y0, y1], x periodic (every image
  within the cutoff counts);
* y-profiles as exact averages along x of the 2D fields: integrating G over
  the periodic x gives the 1D Gaussian ``g(y) = exp(-y^2 / 2 l^2) / (sqrt(2 pi) l)``
  divided by L, so ``rho(y) = (1/L) sum_i m_i g(y - y_i)``.

The contact stress uses the line integral of G along each branch, done
exactly with the error function:
``sigma(r) = sum_c f_c (x) l_c int_0^1 G(r - r_i + s l_c) ds`` (each contact
once, f on i, l = x_i - x_j, compression-positive). In 1D
``int_0^1 g(y - y_i + s l_y) ds = [Phi(y - y_j) - Phi(y - y_i)] / l_y`` with Phi the
Gaussian CDF; in 2D the Gaussian factorises along and across the branch, so
the integral is ``g(p) [Phi(a + |l|) - Phi(a)] / |l|`` with a, p the
components of r - r_i along and across l. For |l_y| < 1e-3 l the 1D form
switches to the midpoint value with its second-order correction (relative
error < 1e-15). The Gaussian is cut at ``cutoff`` l (default 8: tail mass
< 1e-15).

With this ``sigma``, ``d sigma_ab / d r_b = -sum_i F_ia G(r - r_i)`` exactly
(F_i the net contact force on body i): the coarse-grained momentum balance.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
from numba import njit

__all__ = [
    "DEFAULT_WIDTH_FACTOR", "DEFAULT_CUTOFF", "profile_grid", "cg_points_1d",
    "cg_segments_1d", "cg_points_2d", "cg_segments_2d", "CGProfile", "coarse_grain_profile",
    "CGMap", "coarse_grain_map", "centred_gradient", "layer_edges", "layer_mean",
    "layer_packing_fraction", "exponential_filter", "interpolate",
]

#: Gaussian standard deviation in units of d (the source's l = 1.5 d)
DEFAULT_WIDTH_FACTOR = 1.5
#: Gaussian cutoff radius in units of l
DEFAULT_CUTOFF = 8.0

_SQRT2 = math.sqrt(2.0)
_SQRT2PI = math.sqrt(2.0 * math.pi)


def profile_grid(y0: float, y1: float, width: float, per_width: int = 4) -> np.ndarray:
    """Regular grid from y0 to y1 (both included) with spacing <= width / per_width.

    Args:
        y0 (float): first point [m].
        y1 (float): last point [m].
        width (float): Gaussian width l [m].
        per_width (int): points per l (> 1 so the grid is finer than l).

    Returns:
        (ny,) float64: grid [m].
    """
    n = max(3, int(math.ceil((y1 - y0) * per_width / width)) + 1)
    return np.linspace(y0, y1, n)


@njit(cache=True)
def _g1(u, w):
    return math.exp(-0.5 * (u / w) ** 2) / (_SQRT2PI * w)


@njit(cache=True)
def _cdf(u, w):
    return 0.5 * (1.0 + math.erf(u / (_SQRT2 * w)))


@njit(cache=True)
def _seg1(u_i, ly, w):
    """int_0^1 g(u_i + s ly) ds, u_i = y - y_i."""
    if abs(ly) < 1e-3 * w:
        m = u_i + 0.5 * ly
        gm = _g1(m, w)
        return gm * (1.0 + (ly * ly / 24.0) * ((m / w) ** 2 - 1.0) / (w * w))
    return (_cdf(u_i + ly, w) - _cdf(u_i, w)) / ly


@njit(cache=True)
def _cg_points_1d(y_first, dy, ny, y, wts, width, cutoff, out):
    rc = cutoff * width
    nk = wts.shape[1]
    for p in range(len(y)):
        lo = int(math.ceil((y[p] - rc - y_first) / dy))
        hi = int(math.floor((y[p] + rc - y_first) / dy))
        if lo < 0:
            lo = 0
        if hi > ny - 1:
            hi = ny - 1
        for k in range(lo, hi + 1):
            g = _g1(y_first + k * dy - y[p], width)
            for q in range(nk):
                out[k, q] += wts[p, q] * g
    return out


@njit(cache=True)
def _cg_segments_1d(y_first, dy, ny, y_i, l_y, wts, width, cutoff, out):
    rc = cutoff * width
    nk = wts.shape[1]
    for c in range(len(y_i)):
        y_j = y_i[c] - l_y[c]
        a = min(y_i[c], y_j) - rc
        b = max(y_i[c], y_j) + rc
        lo = int(math.ceil((a - y_first) / dy))
        hi = int(math.floor((b - y_first) / dy))
        if lo < 0:
            lo = 0
        if hi > ny - 1:
            hi = ny - 1
        for k in range(lo, hi + 1):
            s = _seg1(y_first + k * dy - y_i[c], l_y[c], width)
            for q in range(nk):
                out[k, q] += wts[c, q] * s
    return out


def _uniform(grid: np.ndarray) -> tuple[float, float, int]:
    grid = np.asarray(grid, np.float64)
    if len(grid) < 2:
        raise ValueError("grid needs >= 2 points")
    dy = (grid[-1] - grid[0]) / (len(grid) - 1)
    if not np.allclose(np.diff(grid), dy, rtol=1e-9, atol=0.0):
        raise ValueError("grid must be uniform")
    return float(grid[0]), float(dy), len(grid)


def _as2(w: np.ndarray, n: int) -> np.ndarray:
    w = np.asarray(w, np.float64)
    if w.ndim == 1:
        w = w[:, None]
    return np.ascontiguousarray(w.reshape(n, -1))


def cg_points_1d(grid: np.ndarray, y: np.ndarray, weights: np.ndarray, width: float,
                 cutoff: float = DEFAULT_CUTOFF) -> np.ndarray:
    """``sum_p w_p g(y_k - y_p)`` on a uniform grid (x-integrated; divide by L for a density).

    Args:
        grid ((ny,) float64): uniform grid [m].
        y ((P,) float64): point heights [m].
        weights ((P,) or (P, k) float64): weights (mass, momentum, ...).
        width (float): Gaussian standard deviation l [m].
        cutoff (float): cut radius [l].

    Returns:
        (ny, k) float64: sums [weight / m].
    """
    y0, dy, ny = _uniform(grid)
    y = np.ascontiguousarray(y, np.float64)
    w = _as2(weights, len(y))
    out = np.zeros((ny, w.shape[1]))
    return _cg_points_1d(y0, dy, ny, y, w, float(width), float(cutoff), out)


def cg_segments_1d(grid: np.ndarray, y_i: np.ndarray, l_y: np.ndarray, weights: np.ndarray,
                   width: float, cutoff: float = DEFAULT_CUTOFF) -> np.ndarray:
    """``sum_c w_c int_0^1 g(y_k - y_i + s l_y) ds`` on a uniform grid (exact erf form).

    Args:
        grid ((ny,) float64): uniform grid [m].
        y_i ((C,) float64): y of body i [m].
        l_y ((C,) float64): branch y component (y_i - y_j) [m].
        weights ((C,) or (C, k) float64): e.g. the four f_a l_b.
        width (float): l [m].
        cutoff (float): cut radius [l].

    Returns:
        (ny, k) float64: sums [weight / m].
    """
    y0, dy, ny = _uniform(grid)
    y_i = np.ascontiguousarray(y_i, np.float64)
    w = _as2(weights, len(y_i))
    out = np.zeros((ny, w.shape[1]))
    return _cg_segments_1d(y0, dy, ny, y_i, np.ascontiguousarray(l_y, np.float64), w,
                           float(width), float(cutoff), out)


@njit(cache=True)
def _cg_points_2d(x_first, dx, nx, y_first, dy, ny, pos, wts, width, cutoff, out):
    rc = cutoff * width
    rc2 = rc * rc
    nk = wts.shape[1]
    norm = 1.0 / (2.0 * math.pi * width * width)
    for p in range(pos.shape[0]):
        xp = pos[p, 0]
        yp = pos[p, 1]
        ylo = max(0, int(math.ceil((yp - rc - y_first) / dy)))
        yhi = min(ny - 1, int(math.floor((yp + rc - y_first) / dy)))
        xlo = int(math.ceil((xp - rc - x_first) / dx))
        xhi = int(math.floor((xp + rc - x_first) / dx))
        for kx in range(xlo, xhi + 1):
            ux = x_first + kx * dx - xp
            ix = kx % nx
            for ky in range(ylo, yhi + 1):
                uy = y_first + ky * dy - yp
                r2 = ux * ux + uy * uy
                if r2 > rc2:
                    continue
                g = norm * math.exp(-0.5 * r2 / (width * width))
                for q in range(nk):
                    out[ky, ix, q] += wts[p, q] * g
    return out


@njit(cache=True)
def _cg_segments_2d(x_first, dx, nx, y_first, dy, ny, pos_i, br, wts, width, cutoff, out):
    rc = cutoff * width
    nk = wts.shape[1]
    for c in range(pos_i.shape[0]):
        xi = pos_i[c, 0]
        yi = pos_i[c, 1]
        lx = br[c, 0]
        ly = br[c, 1]
        ln = math.sqrt(lx * lx + ly * ly)
        if ln > 0.0:
            ex = -lx / ln  # from r_i towards r_j: r_i - s l
            ey = -ly / ln
        else:
            ex = 1.0
            ey = 0.0
        xj = xi - lx
        yj = yi - ly
        ylo = max(0, int(math.ceil((min(yi, yj) - rc - y_first) / dy)))
        yhi = min(ny - 1, int(math.floor((max(yi, yj) + rc - y_first) / dy)))
        xlo = int(math.ceil((min(xi, xj) - rc - x_first) / dx))
        xhi = int(math.floor((max(xi, xj) + rc - x_first) / dx))
        for kx in range(xlo, xhi + 1):
            ux = x_first + kx * dx - xi
            ix = kx % nx
            for ky in range(ylo, yhi + 1):
                uy = y_first + ky * dy - yi
                # components of r - r_i along e (towards j) and across
                a = ux * ex + uy * ey
                p = -ux * ey + uy * ex
                if abs(p) > rc or a < -rc or a > ln + rc:
                    continue
                # r - (r_i - s l) = (r - r_i) + s l: along e its component is a - s ln
                if ln > 1e-3 * width:
                    s = (_cdf(a, width) - _cdf(a - ln, width)) / ln
                else:
                    m = a - 0.5 * ln
                    s = _g1(m, width) * (1.0 + (ln * ln / 24.0) * ((m / width) ** 2 - 1.0)
                                         / (width * width))
                v = _g1(p, width) * s
                for q in range(nk):
                    out[ky, ix, q] += wts[c, q] * v
    return out


def _grid2(length: float, nx: int, y_grid: np.ndarray) -> tuple[float, float, float, float, int]:
    y0, dy, ny = _uniform(y_grid)
    dx = length / nx
    return 0.5 * dx, dx, y0, dy, ny


def cg_points_2d(length: float, nx: int, y_grid: np.ndarray, pos: np.ndarray, weights: np.ndarray,
                 width: float, cutoff: float = DEFAULT_CUTOFF) -> np.ndarray:
    """``sum_p w_p G(r - r_p)`` on the grid x_k = (k + 1/2) L / nx, y = y_grid (x periodic).

    Args:
        length (float): periodic length L [m].
        nx (int): columns.
        y_grid ((ny,) float64): uniform y grid [m].
        pos ((P, 2) float64): points [m].
        weights ((P,) or (P, k) float64): weights.
        width (float): l [m].
        cutoff (float): cut radius [l].

    Returns:
        (ny, nx, k) float64: densities [weight / m^2].
    """
    x0, dx, y0, dy, ny = _grid2(length, nx, y_grid)
    pos = np.ascontiguousarray(pos, np.float64).reshape(-1, 2)
    w = _as2(weights, len(pos))
    out = np.zeros((ny, nx, w.shape[1]))
    return _cg_points_2d(x0, dx, int(nx), y0, dy, ny, pos, w, float(width), float(cutoff), out)


def cg_segments_2d(length: float, nx: int, y_grid: np.ndarray, pos_i: np.ndarray,
                   branch: np.ndarray, weights: np.ndarray, width: float,
                   cutoff: float = DEFAULT_CUTOFF) -> np.ndarray:
    """``sum_c w_c int_0^1 G(r - r_i + s l_c) ds`` on the 2D grid (exact erf form).

    Args:
        length (float): L [m].
        nx (int): columns.
        y_grid ((ny,) float64): uniform y grid [m].
        pos_i ((C, 2) float64): centre of body i [m].
        branch ((C, 2) float64): l = x_i - x_j [m].
        weights ((C,) or (C, k) float64): weights.
        width (float): l [m].
        cutoff (float): cut radius [l].

    Returns:
        (ny, nx, k) float64: densities [weight / m^2].
    """
    x0, dx, y0, dy, ny = _grid2(length, nx, y_grid)
    pos_i = np.ascontiguousarray(pos_i, np.float64).reshape(-1, 2)
    w = _as2(weights, len(pos_i))
    out = np.zeros((ny, nx, w.shape[1]))
    return _cg_segments_2d(x0, dx, int(nx), y0, dy, ny, pos_i,
                           np.ascontiguousarray(branch, np.float64).reshape(-1, 2), w,
                           float(width), float(cutoff), out)


def interpolate(grid: np.ndarray, values: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Linear interpolation of (ny, k) grid values at points y (clamped at the ends)."""
    values = np.asarray(values, np.float64)
    if values.ndim == 1:
        return np.interp(y, grid, values)
    return np.column_stack([np.interp(y, grid, values[:, q]) for q in range(values.shape[1])])


def centred_gradient(values: np.ndarray, spacing: float, axis: int = 0) -> np.ndarray:
    """Centred differences (second order inside, one-sided second order at the ends)."""
    return np.gradient(np.asarray(values, np.float64), spacing, axis=axis, edge_order=2)


class _ToDict:
    def to_dict(self) -> dict[str, np.ndarray]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True)
class CGProfile(_ToDict):
    """Coarse-grained y-profiles of one frame (x-averaged fields).

    Attributes:
        y ((ny,) float64): grid [m].
        mass ((ny,) float64): mass density rho [kg/m^3].
        phi ((ny,) float64): area fraction (CG of the disk areas) [-].
        momentum ((ny, 2) float64): momentum density [kg/(m^2 s)].
        velocity ((ny, 2) float64): V = momentum / mass [m/s] (NaN where mass ~ 0).
        strain_rate ((ny,) float64): d V_x / d y by centred differences [1/s].
        stress_contact ((ny, 2, 2) float64): contact stress [Pa].
        stress_kinetic ((ny, 2, 2) float64): sum m dv (x) dv G, dv = v - V(y_i) [Pa].
        z_num ((ny,) float64), z_den ((ny,) float64): numerator / denominator of the
            particle-weighted rattler-free coordination field z = z_num / z_den
            (rattlers carry no weight) [1/m], [1/m].
        zraw_num ((ny,) float64), zraw_den ((ny,) float64): the same over every grain, raw counts.
        fabric_num ((ny, 2, 2) float64), fabric_den ((ny,) float64): contact-weighted
            fabric field ``sum n (x) n G(y - y_mid) / sum G(y - y_mid)`` (force-bearing contacts).
    """
    y: np.ndarray
    mass: np.ndarray
    phi: np.ndarray
    momentum: np.ndarray
    velocity: np.ndarray
    strain_rate: np.ndarray
    stress_contact: np.ndarray
    stress_kinetic: np.ndarray
    z_num: np.ndarray
    z_den: np.ndarray
    zraw_num: np.ndarray
    zraw_den: np.ndarray
    fabric_num: np.ndarray
    fabric_den: np.ndarray


def coarse_grain_profile(grid: np.ndarray, length: float, width: float, *,
                         position: np.ndarray, velocity: np.ndarray, radius: np.ndarray,
                         mass: np.ndarray, body_position: np.ndarray | None = None,
                         ci: np.ndarray | None = None, force: np.ndarray | None = None,
                         branch: np.ndarray | None = None, bearing: np.ndarray | None = None,
                         counts: np.ndarray | None = None, counts_free: np.ndarray | None = None,
                         rattler: np.ndarray | None = None,
                         cutoff: float = DEFAULT_CUTOFF) -> CGProfile:
    """Coarse-grained y-profiles of one frame (see the module docstring).

    Args:
        grid ((ny,) float64): uniform y grid [m].
        length (float): periodic length L [m].
        width (float): Gaussian l [m].
        position ((N, 2) float64): grain centres [m].
        velocity ((N, 2) float64): grain velocities [m/s].
        radius ((N,) float64): grain radii [m].
        mass ((N,) float64): grain masses [kg/m].
        body_position ((n_bodies, 2) float64 | None): every body's centre (grains
            then wall disks), for the contacts [m].
        ci ((C,) int64 | None): body i of each contact.
        force ((C, 2) float64 | None): force on i [N/m].
        branch ((C, 2) float64 | None): l = x_i - x_j [m].
        bearing ((C,) bool | None): force-bearing flags (for the fabric field).
        counts ((N,) int64 | None): force-bearing contacts per grain (z_raw field).
        counts_free ((N,) int64 | None): contacts per grain after rattler removal.
        rattler ((N,) bool | None): rattler flags.
        cutoff (float): Gaussian cut [l].

    Returns:
        CGProfile: the fields.
    """
    grid = np.asarray(grid, np.float64)
    ny = len(grid)
    y = np.asarray(position, np.float64)[:, 1]
    v = np.asarray(velocity, np.float64)
    m = np.asarray(mass, np.float64)
    n = len(m)
    area = np.pi * np.asarray(radius, np.float64) ** 2
    cols = [m, m * v[:, 0], m * v[:, 1], area]
    if counts is not None:
        c = np.asarray(counts, np.float64)
        keep = (~np.asarray(rattler, bool) if rattler is not None else np.ones(n, bool)).astype(np.float64)
        cf = np.asarray(counts_free if counts_free is not None else counts, np.float64)
        cols += [c, np.ones(n), cf * keep, keep]
    s = cg_points_1d(grid, y, np.column_stack(cols), width, cutoff) / length
    rho, mom, phi = s[:, 0], s[:, 1:3], s[:, 3]
    if counts is not None:
        zrn, zrd, zn, zd = s[:, 4], s[:, 5], s[:, 6], s[:, 7]
    else:
        zn = zd = zrn = zrd = np.zeros(ny)
    with np.errstate(divide="ignore", invalid="ignore"):
        vel = mom / rho[:, None]
    tiny = rho <= 1e-12 * max(float(rho.max()) if ny else 0.0, 1e-300)
    vel[tiny] = np.nan
    dy = (grid[-1] - grid[0]) / (ny - 1)
    rate = centred_gradient(vel[:, 0], dy)
    # kinetic part about the CG velocity at each grain (NaN-safe interpolation)
    vfill = np.where(np.isfinite(vel), vel, 0.0)
    dv = v - interpolate(grid, vfill, y)
    kin = cg_points_1d(grid, y, np.column_stack([m * dv[:, 0] * dv[:, 0], m * dv[:, 0] * dv[:, 1],
                                                 m * dv[:, 1] * dv[:, 0], m * dv[:, 1] * dv[:, 1]]),
                       width, cutoff).reshape(ny, 2, 2) / length
    sc = np.zeros((ny, 2, 2))
    fab_num = np.zeros((ny, 2, 2))
    fab_den = np.zeros(ny)
    if ci is not None and len(ci):
        f = np.asarray(force, np.float64).reshape(-1, 2)
        l = np.asarray(branch, np.float64).reshape(-1, 2)
        yi = np.asarray(body_position, np.float64)[np.asarray(ci, np.int64), 1]
        fl = np.einsum("ca,cb->cab", f, l).reshape(-1, 4)
        sc = cg_segments_1d(grid, yi, l[:, 1], fl, width, cutoff).reshape(ny, 2, 2) / length
        if bearing is not None and np.any(bearing):
            b = np.asarray(bearing, bool)
            lb = l[b]
            nrm = lb / np.hypot(lb[:, 0], lb[:, 1])[:, None]
            nn = np.einsum("ca,cb->cab", nrm, nrm).reshape(-1, 4)
            out = cg_points_1d(grid, yi[b] - 0.5 * lb[:, 1], np.column_stack([nn, np.ones(len(nrm))]),
                               width, cutoff)
            fab_num = out[:, :4].reshape(ny, 2, 2) / length
            fab_den = out[:, 4] / length
    return CGProfile(y=grid, mass=rho, phi=phi, momentum=mom, velocity=vel, strain_rate=rate,
                     stress_contact=sc, stress_kinetic=kin, z_num=zn, z_den=zd,
                     zraw_num=zrn, zraw_den=zrd, fabric_num=fab_num, fabric_den=fab_den)


@dataclass(frozen=True)
class CGMap(_ToDict):
    """Coarse-grained 2D fields of one frame on an (ny, nx) grid.

    Attributes:
        x ((nx,) float64): column centres [m].
        y ((ny,) float64): rows [m].
        mass ((ny, nx) float64): mass density [kg/m^3].
        momentum ((ny, nx, 2) float64): momentum density [kg/(m^2 s)].
        velocity ((ny, nx, 2) float64): V = momentum / mass [m/s].
        velocity_gradient ((ny, nx, 2, 2) float64): dV_a / dx_b by centred differences
            (periodic in x) [1/s].
        stress_contact ((ny, nx, 2, 2) float64): contact stress [Pa].
    """
    x: np.ndarray
    y: np.ndarray
    mass: np.ndarray
    momentum: np.ndarray
    velocity: np.ndarray
    velocity_gradient: np.ndarray
    stress_contact: np.ndarray


def coarse_grain_map(length: float, nx: int, y_grid: np.ndarray, width: float, *,
                     position: np.ndarray, velocity: np.ndarray, mass: np.ndarray,
                     body_position: np.ndarray | None = None, ci: np.ndarray | None = None,
                     force: np.ndarray | None = None, branch: np.ndarray | None = None,
                     cutoff: float = DEFAULT_CUTOFF) -> CGMap:
    """2D coarse-grained mass, momentum, velocity, its gradient and contact stress.

    Args:
        length (float): L [m].
        nx (int): grid columns.
        y_grid ((ny,) float64): uniform rows [m].
        width (float): l [m].
        position ((N, 2) float64): grain centres [m].
        velocity ((N, 2) float64): grain velocities [m/s].
        mass ((N,) float64): grain masses [kg/m].
        body_position ((n_bodies, 2) float64 | None): every body's centre [m].
        ci ((C,) int64 | None): body i per contact.
        force ((C, 2) float64 | None): force on i [N/m].
        branch ((C, 2) float64 | None): x_i - x_j [m].
        cutoff (float): Gaussian cut [l].

    Returns:
        CGMap: the fields.
    """
    y_grid = np.asarray(y_grid, np.float64)
    ny = len(y_grid)
    m = np.asarray(mass, np.float64)
    v = np.asarray(velocity, np.float64)
    s = cg_points_2d(length, nx, y_grid, position, np.column_stack([m, m * v[:, 0], m * v[:, 1]]),
                     width, cutoff)
    rho, mom = s[..., 0], s[..., 1:3]
    with np.errstate(divide="ignore", invalid="ignore"):
        vel = mom / rho[..., None]
    dx = length / nx
    dy = (y_grid[-1] - y_grid[0]) / (ny - 1)
    grad = np.empty((ny, nx, 2, 2))
    for a in range(2):
        grad[..., a, 0] = (np.roll(vel[..., a], -1, axis=1) - np.roll(vel[..., a], 1, axis=1)) / (2 * dx)
        grad[..., a, 1] = centred_gradient(vel[..., a], dy, axis=0)
    sc = np.zeros((ny, nx, 2, 2))
    if ci is not None and len(ci):
        f = np.asarray(force, np.float64).reshape(-1, 2)
        l = np.asarray(branch, np.float64).reshape(-1, 2)
        pi = np.asarray(body_position, np.float64)[np.asarray(ci, np.int64)]
        fl = np.einsum("ca,cb->cab", f, l).reshape(-1, 4)
        sc = cg_segments_2d(length, nx, y_grid, pi, l, fl, width, cutoff).reshape(ny, nx, 2, 2)
    x = (np.arange(nx) + 0.5) * dx
    return CGMap(x=x, y=y_grid, mass=rho, momentum=mom, velocity=vel, velocity_gradient=grad,
                 stress_contact=sc)


# --------------------------------------------------------------------------
# layer binning
# --------------------------------------------------------------------------

def layer_edges(y0: float, y1: float, width: float) -> np.ndarray:
    """Bin edges from y0 to y1 with bins of about ``width`` (a whole number of bins)."""
    n = max(1, int(round((y1 - y0) / width)))
    return np.linspace(y0, y1, n + 1)


def layer_mean(edges: np.ndarray, y: np.ndarray, values: np.ndarray,
               weights: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Weighted mean of values over the points whose y falls in each bin.

    Args:
        edges ((nb + 1,) float64): bin edges [m].
        y ((P,) float64): point heights [m].
        values ((P,) or (P, k) float64): values.
        weights ((P,) float64 | None): weights (e.g. masses); 1 if None.

    Returns:
        tuple: (means (nb,) or (nb, k) (NaN in empty bins), total weight per bin (nb,)).
    """
    y = np.asarray(y, np.float64)
    vals = np.asarray(values, np.float64)
    w = np.ones(len(y)) if weights is None else np.asarray(weights, np.float64)
    nb = len(edges) - 1
    k = np.searchsorted(edges, y, side="right") - 1
    ok = (k >= 0) & (k < nb)
    wsum = np.bincount(k[ok], weights=w[ok], minlength=nb)
    # (P, k) columns; an empty selection (e.g. every grain a rattler) keeps its column count
    v2 = vals.reshape(len(y), -1) if len(y) else vals.reshape(0, vals.shape[1] if vals.ndim == 2 else 1)
    num = np.column_stack([np.bincount(k[ok], weights=(w * v2[:, q])[ok], minlength=nb)
                           for q in range(v2.shape[1])])
    with np.errstate(divide="ignore", invalid="ignore"):
        mean = num / wsum[:, None]
    if vals.ndim == 1:
        mean = mean[:, 0]
    return mean, wsum


@njit(cache=True)
def _cum_area(edges, y, r, out):
    ne = len(edges)
    full = np.zeros(ne + 1)
    for p in range(len(y)):
        lo = np.searchsorted(edges, y[p] - r[p])
        hi = np.searchsorted(edges, y[p] + r[p])
        for k in range(lo, hi):
            u = (edges[k] - y[p]) / r[p]
            if u < -1.0:
                u = -1.0
            elif u > 1.0:
                u = 1.0
            out[k] += r[p] * r[p] * (0.5 * math.pi + math.asin(u) + u * math.sqrt(1.0 - u * u))
        full[hi] += math.pi * r[p] * r[p]
    acc = 0.0
    for k in range(ne):
        acc += full[k]
        out[k] += acc
    return out


def layer_packing_fraction(edges: np.ndarray, y: np.ndarray, radius: np.ndarray,
                           length: float) -> np.ndarray:
    """Packing fraction per bin with the disks clipped exactly to each bin.

    Args:
        edges ((nb + 1,) float64): increasing bin edges [m].
        y ((N,) float64): grain heights [m].
        radius ((N,) float64): radii [m].
        length (float): L [m].

    Returns:
        (nb,) float64: phi per bin [-].
    """
    edges = np.ascontiguousarray(edges, np.float64)
    cum = _cum_area(edges, np.ascontiguousarray(y, np.float64),
                    np.ascontiguousarray(radius, np.float64), np.zeros(len(edges)))
    return np.diff(cum) / (length * np.diff(edges))


# --------------------------------------------------------------------------
# time filter
# --------------------------------------------------------------------------

def exponential_filter(series: np.ndarray, dt: float, tau: float) -> np.ndarray:
    """Exponential filter in time order: ``s_tau(t) = (s(t) + (tau/dt) s_tau(t - dt)) / (1 + tau/dt)``.

    Starts from ``s_tau(t_0) = s(t_0)``.

    Args:
        series ((T, ...) float64): samples at uniform spacing dt, time first.
        dt (float): sample spacing [s] (or any time-like unit, e.g. strain).
        tau (float): filter time [same unit as dt].

    Returns:
        (T, ...) float64: filtered series.
    """
    s = np.asarray(series, np.float64)
    out = np.empty_like(s)
    if len(s) == 0:
        return out
    r = tau / dt
    out[0] = s[0]
    for k in range(1, len(s)):
        out[k] = (s[k] + r * out[k - 1]) / (1.0 + r)
    return out
