"""Per-frame observables: pure functions, NumPy in, NumPy out (docs/spec/method.md §5).

Conventions (docs/spec/method.md §0, ARCHITECTURE.md):

* Stress is compression-positive. For a contact with f the force on body i
  and branch l = x_i - x_j, the contact stress of a region of area V is
  ``sigma[a, b] = (1/V) sum f_a l_b`` (first index: force, second: branch).
  ``sigma_xy`` means ``sigma[0, 1] = (1/V) sum f_x l_y``: the component that
  balances the traction on the walls (a static packing's ``sigma[0, 1]`` over
  ``V = L h`` equals the x force on the top wall per length). In a steady
  state ``sigma[1, 0]`` has the same mean (torque balance); both are kept.
  mu = -sigma_xy / sigma_yy.
* The kinetic part is ``(1/V) sum_i m_i dv_i (x) dv_i``, also compression-positive.
* Body indices: grains 0..N-1, then the wall disks (bottom, then top).

**Force-bearing contacts (one rule for every engine).** A stored contact is
force-bearing in a frame when the engine flagged it active AND its normal
force exceeds ``FORCE_BEARING_FRACTION = 1e-3`` times the mean normal force of
that frame's active contacts with positive normal force:
``active & (f_n > 1e-3 * mean(f_n[active & f_n > 0]))``. The coordination of a
grain counts its force-bearing contacts, wall contacts included. Rattlers are
removed recursively: a grain with fewer than 2 force-bearing contacts is
removed together with its contacts, and the rule is applied again until no
grain is removed (wall disks are never removed).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from xval.units import disk_mass

__all__ = [
    "FORCE_BEARING_FRACTION", "grain_mass", "force_bearing", "contact_stress",
    "branch_fraction_in_band", "internal_moments", "moment_stress", "kinetic_stress",
    "wall_friction", "disk_area_below", "clipped_area", "packing_fraction",
    "coordination", "rattlers", "coordination_stats", "contact_normals", "fabric",
    "force_fabric", "anisotropy", "granular_temperature", "central_band", "contact_midpoints",
]

#: force-bearing threshold relative to the frame's mean positive normal force [-]
FORCE_BEARING_FRACTION = 1e-3


#: disk masses m = rho pi r^2 [kg/m] (the core's one definition, xval.units.disk_mass)
grain_mass = disk_mass


def force_bearing(normal_force: np.ndarray, active: np.ndarray,
                  fraction: float = FORCE_BEARING_FRACTION) -> np.ndarray:
    """The one force-bearing rule (module docstring).

    Args:
        normal_force ((C,) float64): f . n, repulsive > 0 [N/m].
        active ((C,) int8 or bool): the engine's active flag.
        fraction (float): threshold relative to the mean positive f_n [-].

    Returns:
        (C,) bool: force-bearing contacts.
    """
    fn = np.asarray(normal_force, np.float64)
    act = np.asarray(active).astype(bool)
    pos = act & (fn > 0.0)
    if not pos.any():
        return np.zeros(len(fn), bool)
    thr = fraction * float(fn[pos].mean())
    return act & (fn > thr)


def contact_stress(force: np.ndarray, branch: np.ndarray, volume: float,
                   weight: np.ndarray | None = None) -> np.ndarray:
    """Contact stress ``sigma[a, b] = (1/V) sum_c w_c f_a l_b`` (compression-positive).

    Args:
        force ((C, 2) float64): force on body i [N/m].
        branch ((C, 2) float64): l = x_i - x_j [m].
        volume (float): region area V [m^2] (per metre of thickness).
        weight ((C,) float64 | None): per-contact weight, e.g. the fraction of
            the branch inside the region (:func:`branch_fraction_in_band`).

    Returns:
        (2, 2) float64: stress [Pa].
    """
    f = np.asarray(force, np.float64).reshape(-1, 2)
    l = np.asarray(branch, np.float64).reshape(-1, 2)
    if weight is not None:
        f = f * np.asarray(weight, np.float64)[:, None]
    return (f.T @ l) / volume


def branch_fraction_in_band(y_i: np.ndarray, l_y: np.ndarray, y0: float, y1: float) -> np.ndarray:
    """Exact fraction of each branch segment [x_j, x_i] lying in the band y0 <= y < y1.

    The segment runs from y_j = y_i - l_y to y_i; a horizontal branch counts
    fully when its y is inside the band. Weighting :func:`contact_stress` with it
    gives the region's stress by the exact line integral of its indicator.

    Args:
        y_i ((C,) float64): y of body i [m].
        l_y ((C,) float64): y component of the branch [m].
        y0 (float): lower band edge [m].
        y1 (float): upper band edge [m].

    Returns:
        (C,) float64: fractions in [0, 1].
    """
    yi = np.asarray(y_i, np.float64)
    yj = yi - np.asarray(l_y, np.float64)
    lo = np.minimum(yi, yj)
    hi = np.maximum(yi, yj)
    span = hi - lo
    inside = np.clip(np.minimum(hi, y1) - np.maximum(lo, y0), 0.0, None)
    flat = span <= 1e-14 * max(abs(y1 - y0), 1e-300)
    safe = np.where(flat, 1.0, span)
    frac = np.where(flat, ((lo >= y0) & (lo < y1)).astype(np.float64), inside / safe)
    return frac


@njit(cache=True)
def _internal_moments(i, j, force, branch, radius, out):
    for c in range(len(i)):
        a = i[c]
        b = j[c]
        ra = radius[a]
        rb = radius[b]
        s = ra + rb
        wa = ra / s
        wb = rb / s
        for p in range(2):
            for q in range(2):
                fl = force[c, p] * branch[c, q]
                out[a, p, q] += wa * fl
                out[b, p, q] += wb * fl
    return out


def internal_moments(i: np.ndarray, j: np.ndarray, force: np.ndarray, branch: np.ndarray,
                     radius: np.ndarray) -> np.ndarray:
    """Per-body internal moments ``M_k = -sum_{c in k} f_c (x) r_c``.

    f_c is the force on body k at contact c and r_c runs from x_k to the
    contact point, placed on the branch so that it splits l in the ratio of
    the radii: r = -l R_i / (R_i + R_j) from body i and +l R_j / (R_i + R_j)
    from body j (the touching point of rigid disks; for overlapping soft
    disks the point on the centre line at the same ratio). Hence
    ``M_i + M_j = f (x) l`` per contact and the moments of all bodies sum to
    ``sum f (x) l`` exactly.

    Args:
        i ((C,) int64): body i of each contact.
        j ((C,) int64): body j.
        force ((C, 2) float64): force on i [N/m].
        branch ((C, 2) float64): x_i - x_j [m].
        radius ((n_bodies,) float64): radii of every body [m].

    Returns:
        (n_bodies, 2, 2) float64: moments [N] (per metre: N m / m).
    """
    radius = np.asarray(radius, np.float64)
    out = np.zeros((len(radius), 2, 2))
    return _internal_moments(np.asarray(i, np.int64), np.asarray(j, np.int64),
                             np.ascontiguousarray(force, np.float64),
                             np.ascontiguousarray(branch, np.float64), radius, out)


def moment_stress(moments: np.ndarray, volume: float, mask: np.ndarray | None = None) -> np.ndarray:
    """Region stress from internal moments: ``sum_{k in region} M_k / V``.

    Args:
        moments ((n, 2, 2) float64): from :func:`internal_moments` [N].
        volume (float): region area [m^2].
        mask ((n,) bool | None): bodies whose centres are in the region (all if None).

    Returns:
        (2, 2) float64: stress [Pa].
    """
    m = moments if mask is None else moments[np.asarray(mask, bool)]
    return m.sum(axis=0) / volume


def kinetic_stress(mass: np.ndarray, velocity: np.ndarray, mean_velocity: np.ndarray,
                   volume: float, mask: np.ndarray | None = None) -> np.ndarray:
    """Kinetic stress ``(1/V) sum_i m_i dv_i (x) dv_i``, dv = v - local mean.

    Args:
        mass ((N,) float64): grain masses [kg/m].
        velocity ((N, 2) float64): grain velocities [m/s].
        mean_velocity ((N, 2) or (2,) float64): local mean velocity at each grain [m/s].
        volume (float): region area [m^2].
        mask ((N,) bool | None): grains in the region.

    Returns:
        (2, 2) float64: stress [Pa].
    """
    dv = np.asarray(velocity, np.float64) - np.asarray(mean_velocity, np.float64)
    m = np.asarray(mass, np.float64)
    if mask is not None:
        mask = np.asarray(mask, bool)
        dv, m = dv[mask], m[mask]
    return (dv * m[:, None]).T @ dv / volume


def wall_friction(wall_force: np.ndarray) -> np.ndarray:
    """Wall friction ``-F_x / F_y`` of the grains' force on the top wall.

    Args:
        wall_force ((..., 2) float64): grains' force on the top wall [N/m].

    Returns:
        (...) float64: friction coefficient [-] (positive in ordinary shear).
    """
    f = np.asarray(wall_force, np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        return -f[..., 0] / f[..., 1]


def disk_area_below(t: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Area of a disk of radius r below the line at height t above its centre (exact).

    ``A(t) = r^2 (pi/2 + asin u + u sqrt(1 - u^2))``, u = clip(t / r, -1, 1).

    Args:
        t (array float64): height of the cut above the centre [m].
        r (array float64): radius [m].

    Returns:
        array float64: area [m^2].
    """
    r = np.asarray(r, np.float64)
    u = np.clip(np.asarray(t, np.float64) / r, -1.0, 1.0)
    return r * r * (0.5 * np.pi + np.arcsin(u) + u * np.sqrt(1.0 - u * u))


def clipped_area(y: np.ndarray, r: np.ndarray, y0: float, y1: float) -> np.ndarray:
    """Area of each disk inside the band y0 <= y <= y1 (exact circle segments).

    Args:
        y ((N,) float64): centre heights [m].
        r ((N,) float64): radii [m].
        y0 (float): lower band edge [m].
        y1 (float): upper band edge [m].

    Returns:
        (N,) float64: areas [m^2].
    """
    y = np.asarray(y, np.float64)
    return disk_area_below(y1 - y, r) - disk_area_below(y0 - y, r)


def packing_fraction(y: np.ndarray, r: np.ndarray, y0: float, y1: float, length: float) -> float:
    """Packing fraction of a band spanning the periodic length: clipped disk area / (L (y1 - y0)).

    Args:
        y ((N,) float64): grain centre heights [m].
        r ((N,) float64): grain radii [m].
        y0 (float): lower edge [m].
        y1 (float): upper edge [m].
        length (float): periodic length L [m].

    Returns:
        float: phi [-] (NaN for an empty band).
    """
    if not y1 > y0:
        return math.nan
    return float(clipped_area(y, r, y0, y1).sum() / (length * (y1 - y0)))


def coordination(i: np.ndarray, j: np.ndarray, bearing: np.ndarray, n_grains: int) -> np.ndarray:
    """Force-bearing contacts per grain (wall contacts count for the grain).

    Args:
        i ((C,) int64): body i.
        j ((C,) int64): body j.
        bearing ((C,) bool): force-bearing flags (:func:`force_bearing`).
        n_grains (int): N; bodies >= N are wall disks.

    Returns:
        (N,) int64: counts.
    """
    b = np.asarray(bearing, bool)
    ii = np.asarray(i, np.int64)[b]
    jj = np.asarray(j, np.int64)[b]
    c = np.bincount(ii[ii < n_grains], minlength=n_grains)
    c += np.bincount(jj[jj < n_grains], minlength=n_grains)
    return c[:n_grains].astype(np.int64)


@njit(cache=True)
def _rattlers(i, j, n_grains, min_contacts):
    n_c = len(i)
    count = np.zeros(n_grains, np.int64)
    for c in range(n_c):
        if i[c] < n_grains:
            count[i[c]] += 1
        if j[c] < n_grains:
            count[j[c]] += 1
    # CSR adjacency of grains -> contacts
    start = np.zeros(n_grains + 1, np.int64)
    for g in range(n_grains):
        start[g + 1] = start[g] + count[g]
    fill = start[:-1].copy()
    adj = np.empty(start[n_grains], np.int64)
    for c in range(n_c):
        if i[c] < n_grains:
            adj[fill[i[c]]] = c
            fill[i[c]] += 1
        if j[c] < n_grains:
            adj[fill[j[c]]] = c
            fill[j[c]] += 1
    removed = np.zeros(n_grains, np.bool_)
    dead = np.zeros(n_c, np.bool_)
    stack = np.empty(n_grains, np.int64)
    top = 0
    for g in range(n_grains):
        if count[g] < min_contacts:
            removed[g] = True
            stack[top] = g
            top += 1
    while top > 0:
        top -= 1
        g = stack[top]
        for k in range(start[g], start[g + 1]):
            c = adj[k]
            if dead[c]:
                continue
            dead[c] = True
            o = j[c] if i[c] == g else i[c]
            if o < n_grains and not removed[o]:
                count[o] -= 1
                if count[o] < min_contacts:
                    removed[o] = True
                    stack[top] = o
                    top += 1
    return removed


def rattlers(i: np.ndarray, j: np.ndarray, bearing: np.ndarray, n_grains: int,
             min_contacts: int = 2) -> np.ndarray:
    """Rattlers by recursive removal of grains with < ``min_contacts`` force-bearing contacts.

    Args:
        i ((C,) int64): body i.
        j ((C,) int64): body j.
        bearing ((C,) bool): force-bearing flags.
        n_grains (int): N (bodies >= N are wall disks, never removed).
        min_contacts (int): removal threshold [-].

    Returns:
        (N,) bool: True for rattlers.
    """
    b = np.asarray(bearing, bool)
    return _rattlers(np.ascontiguousarray(np.asarray(i, np.int64)[b]),
                     np.ascontiguousarray(np.asarray(j, np.int64)[b]), int(n_grains), int(min_contacts))


def coordination_stats(counts: np.ndarray, rattler: np.ndarray, in_region: np.ndarray,
                       counts_free: np.ndarray | None = None) -> tuple[float, float, float]:
    """z_raw, z (rattler-free) and rattler fraction over the grains of a region.

    Args:
        counts ((N,) int64): force-bearing contacts per grain.
        rattler ((N,) bool): rattler flags.
        in_region ((N,) bool): grains whose centres lie in the region.
        counts_free ((N,) int64 | None): counts after rattler removal (contacts
            with rattlers dropped); if None, ``counts`` is used for non-rattlers.

    Returns:
        tuple: (z_raw, z, rattler_fraction) [-], NaN where undefined.
    """
    reg = np.asarray(in_region, bool)
    n = int(reg.sum())
    if n == 0:
        return math.nan, math.nan, math.nan
    z_raw = float(counts[reg].mean())
    keep = reg & ~np.asarray(rattler, bool)
    cf = counts if counts_free is None else counts_free
    z = float(cf[keep].mean()) if keep.any() else math.nan
    return z_raw, z, float((reg & rattler).sum() / n)


def contact_normals(branch: np.ndarray) -> np.ndarray:
    """Unit normals n = l / |l| ((C, 2) float64)."""
    l = np.asarray(branch, np.float64).reshape(-1, 2)
    nrm = np.hypot(l[:, 0], l[:, 1])
    return l / np.where(nrm > 0, nrm, 1.0)[:, None]


def contact_midpoints(pos_i: np.ndarray, branch: np.ndarray) -> np.ndarray:
    """Midpoints x_i - l / 2 of the branches ((C, 2) float64) [m]."""
    return np.asarray(pos_i, np.float64) - 0.5 * np.asarray(branch, np.float64)


def fabric(normals: np.ndarray, weight: np.ndarray | None = None) -> np.ndarray:
    """Fabric tensor ``F = <n (x) n>`` (weighted mean if ``weight`` given).

    Args:
        normals ((C, 2) float64): unit contact normals.
        weight ((C,) float64 | None): weights (e.g. f_n for the force-weighted fabric).

    Returns:
        (2, 2) float64: fabric (trace 1); NaN if there is no contact.
    """
    n = np.asarray(normals, np.float64).reshape(-1, 2)
    w = np.ones(len(n)) if weight is None else np.asarray(weight, np.float64)
    sw = w.sum()
    if len(n) == 0 or not sw > 0:
        return np.full((2, 2), np.nan)
    return (n * w[:, None]).T @ n / sw


def force_fabric(normals: np.ndarray, normal_force: np.ndarray) -> np.ndarray:
    """Force-weighted fabric ``<f_n n (x) n> / <f_n>`` (trace 1; force-chain direction)."""
    return fabric(normals, np.asarray(normal_force, np.float64))


def anisotropy(tensor: np.ndarray) -> tuple[float, float]:
    """Anisotropy ``a = 2 (F1 - F2)`` and major direction of a symmetric 2x2 tensor.

    Args:
        tensor ((2, 2) float64): e.g. the fabric (its symmetric part is used).

    Returns:
        tuple: (a [-] (for a trace-1 tensor), theta [rad] in [0, pi), anticlockwise from +x).
    """
    t = np.asarray(tensor, np.float64)
    if not np.all(np.isfinite(t)):
        return math.nan, math.nan
    a, b, c = t[0, 0], 0.5 * (t[0, 1] + t[1, 0]), t[1, 1]
    r = math.hypot(0.5 * (a - c), b)
    theta = 0.5 * math.atan2(2.0 * b, a - c)
    return 2.0 * (2.0 * r), theta % math.pi


def granular_temperature(dv: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """Granular temperature tensor ``T = <dv (x) dv>`` over grains [m^2/s^2].

    Args:
        dv ((N, 2) float64): velocity fluctuations [m/s].
        mask ((N,) bool | None): grains to average over.

    Returns:
        (2, 2) float64: T (NaN if empty).
    """
    v = np.asarray(dv, np.float64)
    if mask is not None:
        v = v[np.asarray(mask, bool)]
    if len(v) == 0:
        return np.full((2, 2), np.nan)
    return v.T @ v / len(v)


def central_band(y_bottom: float, y_top: float, d: float, margin: float = 2.0) -> tuple[float, float]:
    """The central band: the gap between the wall rows minus ``margin`` d next to each.

    Args:
        y_bottom (float): bottom first-row centre line [m].
        y_top (float): top first-row centre line [m].
        d (float): nominal diameter [m].
        margin (float): excluded width next to each row [d].

    Returns:
        tuple: (y0, y1) [m]; y1 <= y0 when the gap is too thin.
    """
    return y_bottom + margin * d, y_top - margin * d
