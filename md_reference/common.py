"""What the two MD pipelines (LAMMPS, LIGGGHTS) share after the scene mapping:
the conversion of engine output into the xval trajectory format, the protocol
decisions (compression settled, next shear chunk), the readers of the files both
engines write (LIGGGHTS is a LAMMPS fork: same dump and series formats), and the
run-directory bookkeeping (resume, overlap facts).

Both MD pipelines hand numpy arrays (whatever engine produced them) to these
pure functions and pass the results to :class:`xval.trajectory.TrajectoryWriter`.
Engine-specific text stays in the engine packages (md_reference.lammps, md_reference.liggghts).

Public API (stable):

* the time-series columns every engine writes are
  :data:`xval.trajectory.SERIES_COLUMNS` (:func:`series_block` checks against them).
* :func:`frame_from_atoms` ``(ids, x, v, omega_z, image_x, sample) -> dict``:
  keyword arguments of ``TrajectoryWriter.write_frame`` except step, time,
  strain, stage, contacts (grain positions wrapped into [0, L), wall shifts and
  velocities from the wall disks' unwrapped positions).
* :func:`contacts_from_pairs` ``(id1, id2, force_on_1, branch_1_2, n_grains, n_bodies)``:
  the ``contacts`` dict of ``write_frame`` from per-pair engine output (atom ids
  = body index + 1; pairs reordered so that a grain is ``i`` whenever one is;
  ``active`` = normal force > 0).
* :func:`contact_stress` ``(contacts, length, h) -> (3,)``: (xx, yy, xy) of
  ``(1 / L h) sum f (x) l``, compression-positive [Pa].
* :func:`overlaps` ``(x, radius, length, ...) -> ndarray``: overlaps of touching
  pairs from positions (minimum image in x; a check of the engines' own pair data).
* :func:`pair_overlaps` ``(id1, id2, dist, radius) -> ndarray``: overlaps of the
  touching pairs an engine lists (its own neighbour data) [m].
* :data:`OVERLAP_SAMPLING`: the one overlap definition of every MD engine
  (shear stage, every touching pair of a sample, mean over all contact
  samples); :func:`reduced_overlap_samples` turns per-sample engine
  reductions (max, mean, sum) into it.
* :func:`half_step_velocities` ``(v, omega, force, torque, ...) -> (v, omega)``:
  the velocities the step's forces were computed with (velocity Verlet), so a
  frame's contact forces are the step's own.
* :func:`series_block` ``(**columns) -> dict``: checks and shapes the series
  columns for ``TrajectoryWriter.write_series``.
* :func:`contact_energy` ``(contacts, v, omega, radius, pair_mass, params, ...)
  -> ContactEnergy``: the elastic energy stored in the contact springs and the
  rate at which the contacts dissipate, from one frame's pair forces and the
  velocities they were computed with (the MD side of the energy balance,
  :data:`xval.trajectory.ENERGY_TABLE`).
* :func:`settle_check` ``(h_start, h_end, steps, dt, ke_max, ke_scale, tolerance,
  ok_windows) -> SettleCheck``: the compression settle rule of both pipelines
  (|dh/dt| / h over a window and the window's largest KE / :func:`xval.settle.settle_ke_scale`
  below ``compression.settle_tolerance``, :data:`SETTLE_WINDOWS` windows in a row).
* :func:`chunk_steps` ``(strain, goal, increment, series_every, max_steps) -> int``:
  the length of the next shear chunk (whole series rows, up to the next frame).
* :class:`SeriesReader` ``(path, tag=None, engine="MD")``: incremental reader of
  the text series files the engines append to (LAMMPS ``fix ave/time``,
  LIGGGHTS ``fix print``).
* :func:`read_dump` ``(path) -> (step, columns, rows)``: a LAMMPS-family
  ``dump custom`` / ``dump local`` / ``write_dump`` file (both engines write it).
* :func:`resume_checkpoint` ``(out, scene, engine, restart_key) -> dict | None``:
  the checkpoint of an interrupted run in DIR that ``--resume`` can continue.
* :func:`overlap_facts` ``(ov_max, ov_sum, ov_count, d) -> dict``: the
  ``max_overlap`` / ``mean_overlap`` of :class:`xval.engine_api.EngineResult`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from xval.engine_api import EngineError
from xval.scene import SceneError
from xval.trajectory import SERIES_COLUMNS
from xval.units import minimum_image

__all__ = ["frame_from_atoms", "wall_state", "contacts_from_pairs",
           "contact_stress", "overlaps", "pair_overlaps", "OVERLAP_SAMPLING", "reduced_overlap_samples",
           "half_step_velocities", "series_block", "ContactEnergy", "contact_energy",
           "SETTLE_WINDOWS", "SettleCheck",
           "settle_check", "chunk_steps", "SeriesReader", "read_dump",
           "CHECKPOINT_FILE", "FINAL_CHECKPOINT_DIR", "resume_checkpoint", "overlap_facts"]



def wall_state(x_unwrapped: np.ndarray, v: np.ndarray, sample) -> dict[str, np.ndarray]:
    """Shifts and velocities of the two rigid walls.

    Args:
        x_unwrapped ((n_b + n_t, 2) float64): wall-disk centres, unwrapped in x
            (body-index order: bottom then top) [m].
        v ((n_b + n_t, 2) float64): wall-disk velocities [m/s].
        sample (xval.sample.Sample): the sample (reference positions).

    Returns:
        dict: bottom_shift, top_shift, bottom_velocity, top_velocity, each (2,).
    """
    nb = len(sample.bottom_wall)
    ref = np.vstack([sample.bottom_wall, sample.top_wall])
    d = np.asarray(x_unwrapped, np.float64) - ref
    v = np.asarray(v, np.float64)
    return {"bottom_shift": d[:nb].mean(axis=0), "top_shift": d[nb:].mean(axis=0),
            "bottom_velocity": v[:nb].mean(axis=0), "top_velocity": v[nb:].mean(axis=0)}


def frame_from_atoms(ids, x, v, omega_z, image_x, sample) -> dict[str, np.ndarray]:
    """Per-atom engine arrays -> the body arrays of one trajectory frame.

    Args:
        ids ((n,) int): atom ids (body index + 1), any order.
        x ((n, 2) float64): positions as the engine holds them (wrapped) [m].
        v ((n, 2) float64): velocities [m/s].
        omega_z ((n,) float64): angular velocities about z [rad/s].
        image_x ((n,) int): periodic image counts in x (unwrapped x = x + image L).
        sample (xval.sample.Sample): the sample.

    Returns:
        dict: position (N, 2) wrapped into [0, L), velocity (N, 2),
        angular_velocity (N,), and the :func:`wall_state` keys.
    """
    ids = np.asarray(ids, np.int64)
    nbody = sample.n + len(sample.bottom_wall) + len(sample.top_wall)
    if len(ids) != nbody or not np.array_equal(np.sort(ids), np.arange(1, nbody + 1)):
        raise ValueError(f"expected atom ids 1..{nbody}, got {len(ids)} atoms")
    order = np.argsort(ids)
    x = np.asarray(x, np.float64)[order, :2]
    v = np.asarray(v, np.float64)[order, :2]
    w = np.asarray(omega_z, np.float64)[order]
    L = sample.length
    xu = x.copy()
    xu[:, 0] += np.asarray(image_x, np.float64)[order] * L
    n = sample.n
    pos = x[:n].copy()
    pos[:, 0] = np.mod(pos[:, 0], L)
    pos[:, 0] = np.where(pos[:, 0] >= L, 0.0, pos[:, 0])
    out = {"position": pos, "velocity": v[:n].copy(), "angular_velocity": w[:n].copy()}
    out.update(wall_state(xu[n:], v[n:], sample))
    return out


def contacts_from_pairs(id1, id2, force_on_1, branch_1_2, n_grains: int,
                        normal_force=None) -> dict[str, np.ndarray]:
    """Per-pair engine output -> the ``contacts`` dict of ``write_frame``.

    Args:
        id1, id2 ((C,) int): atom ids of the pair (body index + 1).
        force_on_1 ((C, 2) float64): total contact force on atom 1 [N/m].
        branch_1_2 ((C, 2) float64): x_1 - x_2, minimum image [m].
        n_grains (int): N; bodies >= N are wall disks.
        normal_force ((C,) float64 | None): the engine's normal force (repulsive
            > 0) used for the active flag; default f . n from force and branch.

    Returns:
        dict: i, j (body indices, a grain as i whenever the pair has one), force
        on i, branch x_i - x_j, active (normal force > 0).
    """
    i = np.asarray(id1, np.int64).reshape(-1) - 1
    j = np.asarray(id2, np.int64).reshape(-1) - 1
    f = np.asarray(force_on_1, np.float64).reshape(-1, 2).copy()
    b = np.asarray(branch_1_2, np.float64).reshape(-1, 2).copy()
    swap = (i >= n_grains) & (j < n_grains)
    i[swap], j[swap] = j[swap].copy(), i[swap].copy()
    f[swap] *= -1.0
    b[swap] *= -1.0
    if normal_force is None:
        lb = np.hypot(b[:, 0], b[:, 1])
        lb = np.where(lb > 0, lb, 1.0)
        fn = (f[:, 0] * b[:, 0] + f[:, 1] * b[:, 1]) / lb
    else:
        fn = np.asarray(normal_force, np.float64).reshape(-1)
    return {"i": i, "j": j, "force": f, "branch": b, "active": (fn > 0).astype(np.int8)}


def contact_stress(contacts: dict[str, np.ndarray], length: float, h: float) -> np.ndarray:
    """Contact stress (xx, yy, xy) = (1 / L h) sum f (x) l, compression-positive [Pa]."""
    f = np.asarray(contacts["force"], np.float64).reshape(-1, 2)
    b = np.asarray(contacts["branch"], np.float64).reshape(-1, 2)
    V = length * h
    return np.array([np.sum(f[:, 0] * b[:, 0]), np.sum(f[:, 1] * b[:, 1]),
                     np.sum(f[:, 0] * b[:, 1])]) / V


def overlaps(x: np.ndarray, radius: np.ndarray, length: float,
             exclude_among: np.ndarray | None = None) -> np.ndarray:
    """Overlaps r_i + r_j - |x_i - x_j| > 0 of every touching pair [m].

    Args:
        x ((n, 2) float64): centres [m] (x periodic with ``length``).
        radius ((n,) float64): radii [m].
        length (float): periodic length L [m].
        exclude_among ((n,) bool | None): bodies whose mutual pairs are skipped
            (the wall disks).
    """
    from scipy.spatial import cKDTree
    x = np.asarray(x, np.float64)
    r = np.asarray(radius, np.float64)
    if len(x) < 2:
        return np.zeros(0)
    y0 = x[:, 1].min()
    span = x[:, 1].max() - y0
    pts = np.column_stack([np.mod(x[:, 0], length), x[:, 1] - y0])
    pts[:, 0] = np.where(pts[:, 0] >= length, 0.0, pts[:, 0])
    tree = cKDTree(pts, boxsize=[length, 4.0 * span + 4.0 * r.max() + 1.0])
    pairs = tree.query_pairs(2.0 * r.max(), output_type="ndarray")
    if len(pairs) == 0:
        return np.zeros(0)
    a, b = pairs[:, 0], pairs[:, 1]
    if exclude_among is not None:
        ex = np.asarray(exclude_among, bool)
        keep = ~(ex[a] & ex[b])
        a, b = a[keep], b[keep]
    d = x[a] - x[b]
    d[:, 0] = minimum_image(d[:, 0], length)
    ov = r[a] + r[b] - np.hypot(d[:, 0], d[:, 1])
    return ov[ov > 0]


def pair_overlaps(id1, id2, dist, radius) -> np.ndarray:
    """Overlaps r_i + r_j - dist of the pairs an engine lists, positive ones only [m].

    Args:
        id1, id2 ((C,) int): atom ids of the pairs (body index + 1).
        dist ((C,) float64): centre distance of each pair (the engine's) [m].
        radius ((n,) float64): radius of every body, body-index order [m].
    """
    i = np.asarray(id1, np.int64).reshape(-1) - 1
    j = np.asarray(id2, np.int64).reshape(-1) - 1
    r = np.asarray(radius, np.float64)
    ov = r[i] + r[j] - np.asarray(dist, np.float64).reshape(-1)
    return ov[ov > 0]


#: the overlap statistics every MD engine reports (summary.json ``overlap_sampling``)
OVERLAP_SAMPLING = ("shear stage only, every {every} steps; every touching pair (grain-grain "
                    "and grain-wall) of the engine's own pair list; mean_overlap = mean over all "
                    "contact samples (not a mean of per-sample means), max_overlap = the largest")


def reduced_overlap_samples(ov_max, ov_mean, ov_sum) -> tuple[float, float, int]:
    """Overlap samples given as an engine's reductions over each sample's touching
    pairs (LIGGGHTS: ``compute reduce max / ave / sum`` of pair/gran/local's
    delta) -> (largest overlap, sum of all overlaps, number of contact samples)
    for :data:`OVERLAP_SAMPLING`: the mean is sum / count over every contact,
    not the mean of per-sample means. Samples without a touching pair (mean or
    sum <= 0) are skipped.

    Args:
        ov_max, ov_mean, ov_sum ((S,) float64): per sample [m].

    Returns:
        tuple: (max [m], total [m], count [-]).
    """
    mx = np.asarray(ov_max, np.float64).reshape(-1)
    mean = np.asarray(ov_mean, np.float64).reshape(-1)
    tot = np.asarray(ov_sum, np.float64).reshape(-1)
    ok = (mean > 0) & (tot > 0)
    if not ok.any():
        return 0.0, 0.0, 0
    count = np.rint(tot[ok] / mean[ok])
    return float(mx[ok].max()), float(tot[ok].sum()), int(count.sum())


def half_step_velocities(v, omega_z, force, torque_z, mass, radius, inertia_factor: float,
                         dt: float, n_grains: int, n_bottom: int, top_mass: float):
    """The velocities a velocity-Verlet step computed its forces with.

    At the end of a step LAMMPS / LIGGGHTS hold v(t + dt), but the step's
    contact forces (and the series' virial) used v(t + dt/2) = v(t + dt) -
    dt/2 F / m. A frame whose contact forces are recomputed from the stored
    velocities (``compute pair/local``) gets the step's own forces when the
    velocities are set back to these values for the recomputation: grains by
    their force and torque; the rigid top wall (v_x imposed, free in y) by the
    total y force on its disks over its mass; the bottom wall (imposed
    velocity) unchanged.

    Args:
        v ((n, 2+) float64): end-of-step velocities, body-index order [m/s].
        omega_z ((n,) float64): end-of-step angular velocities [rad/s].
        force ((n, 2+) float64): the step's total force on every body [N/m].
        torque_z ((n,) float64): the step's torque on every body [N].
        mass ((n,) float64): body masses (grains used) [kg/m].
        radius ((n,) float64): radii [m].
        inertia_factor (float): I / (m r^2) of the grains [-].
        dt (float): time step [s].
        n_grains, n_bottom (int): grains, bottom-wall disks [-].
        top_mass (float): the rigid top wall's mass M_w [kg/m].

    Returns:
        tuple: (v_half, omega_half), copies shaped like the inputs.
    """
    v = np.array(v, np.float64)
    w = np.array(omega_z, np.float64)
    f = np.asarray(force, np.float64)
    tq = np.asarray(torque_z, np.float64)
    m = np.asarray(mass, np.float64)
    r = np.asarray(radius, np.float64)
    n, nb = int(n_grains), int(n_bottom)
    dtf = 0.5 * dt
    v[:n, 0] -= dtf / m[:n] * f[:n, 0]
    v[:n, 1] -= dtf / m[:n] * f[:n, 1]
    w[:n] -= dtf / (inertia_factor * r[:n] ** 2 * m[:n]) * tq[:n]
    top = slice(n + nb, None)
    v[top, 1] -= dtf * float(np.sum(f[top, 1])) / top_mass
    return v, w


@dataclass(frozen=True)
class ContactEnergy:
    """One frame's contact energies (:func:`contact_energy`).

    Attributes:
        elastic (float): energy in the springs, sum 1/2 k_n delta^2 + |F_t,el|^2 / 2 k_t [J/m].
        dissipation_rate (float): power the contacts dissipate [W/m] (>= 0).
        normal_rate, tangential_rate (float): its normal (dashpot) and tangential
            (dashpot, or sliding) parts [W/m].
        sliding (int): pairs at the Coulomb bound [-].
    """
    elastic: float
    dissipation_rate: float
    normal_rate: float
    tangential_rate: float
    sliding: int


#: relative tolerance of the Coulomb bound: a pair with |F_t| >= mu |F_n| (1 - it) slides
SLIDING_RTOL = 1e-6


def contact_energy(contacts: dict, v: np.ndarray, omega_z: np.ndarray, radius: np.ndarray,
                   pair_mass: np.ndarray, params, *, n_grains: int,
                   tangential_damping_ratio: float) -> ContactEnergy:
    """The springs' elastic energy and the contacts' dissipation rate at one step.

    The MD contact law (``hooke`` + ``linear_history``, LAMMPS; ``hooke/stiffness``
    + ``tangential history``, LIGGGHTS): normal force F_n = k_n delta + eta_n
    d(delta)/dt, tangential F_t = -k_t xi - eta_t u_t with the spring xi rescaled
    so that |F_t| <= mu |F_n|. Per pair, with u the relative velocity of the
    contact points (lever arms the radii, as the engines take them):

    * normal: E = 1/2 k_n delta^2 and D = (F_n - k_n delta) d(delta)/dt, the
      dashpot's eta_n (d delta/dt)^2 whatever eta_n is (and the attractive end of
      a collision included);
    * tangential: the spring's force is F_t + eta_t u_t (both engines rescale xi
      so that this holds at the bound too), E = |F_t + eta_t u_t|^2 / 2 k_t; below
      the bound D = eta_t |u_t|^2 (the spring stores the rest), at the bound
      D = -F_t . u_t (the spring's length held).

    Not counted: the spring energy still in xi when a pair separates (both
    engines delete the history then) and the change of the spring energy at
    the bound as F_n moves; both scale as 1/kappa (under 1 % of the
    dissipation at kappa 1e3, measured against the balance in the tests).

    Args:
        contacts (dict): ``i``, ``j`` (body indices), ``force`` (total on i [N/m]),
            ``branch`` (x_i - x_j, minimum image [m]) of every touching pair.
        v ((B, 2+) float64), omega_z ((B,) float64): the velocities the forces were
            computed with (:func:`half_step_velocities`), body-index order.
        radius ((B,) float64): radii [m].
        pair_mass ((B,) float64): the mass each body has in a pair's m_eff [kg/m].
        params (md_reference.mapping.SoftContactParameters): the mapping.
        n_grains (int): N (bodies >= N are wall disks: the wall friction).
        tangential_damping_ratio (float): eta_t / eta_n of the engine's law (0: no
            tangential dashpot).
    """
    i = np.asarray(contacts["i"], np.int64)
    if len(i) == 0:
        return ContactEnergy(0.0, 0.0, 0.0, 0.0, 0)
    j = np.asarray(contacts["j"], np.int64)
    f = np.asarray(contacts["force"], np.float64).reshape(-1, 2)
    b = np.asarray(contacts["branch"], np.float64).reshape(-1, 2)
    v = np.asarray(v, np.float64)[:, :2]
    w = np.asarray(omega_z, np.float64)
    r = np.asarray(radius, np.float64)
    dist = np.hypot(b[:, 0], b[:, 1])
    n = b / np.where(dist > 0, dist, 1.0)[:, None]
    t = np.column_stack([-n[:, 1], n[:, 0]])
    delta = r[i] + r[j] - dist
    # u: velocity of i's contact point relative to j's, omega x (-r_i n) - omega_j x (r_j n)
    wr = r[i] * w[i] + r[j] * w[j]
    u = v[i] - v[j] - wr[:, None] * t
    u_n = np.einsum("ck,ck->c", u, n)
    u_t = u - u_n[:, None] * n
    f_n = np.einsum("ck,ck->c", f, n)
    f_t = f - f_n[:, None] * n
    k_n, k_t = float(params.k_n), float(params.k_t)
    e_n = 0.5 * k_n * delta ** 2
    d_n = (f_n - k_n * delta) * (-u_n)
    mi, mj = pair_mass[i], pair_mass[j]
    meff = mi * mj / (mi + mj)
    eta_n = (params.damping_factor * np.sqrt(meff * k_n) if params.damping == "restitution"
             else params.eta_n0 * meff)
    eta_t = float(tangential_damping_ratio) * eta_n
    f_el = f_t + eta_t[:, None] * u_t
    e_t = np.einsum("ck,ck->c", f_el, f_el) / (2.0 * k_t)
    mu = np.where(j >= n_grains, params.wall_friction, params.friction)
    ft_mag = np.hypot(f_t[:, 0], f_t[:, 1])
    slide = ft_mag >= mu * np.abs(f_n) * (1.0 - SLIDING_RTOL)   # mu = 0: F_t = 0, nothing lost
    d_t = np.where(slide, -np.einsum("ck,ck->c", f_t, u_t), eta_t * np.einsum("ck,ck->c", u_t, u_t))
    dn, dtn = float(d_n.sum()), float(d_t.sum())
    return ContactEnergy(elastic=float(e_n.sum() + e_t.sum()), dissipation_rate=dn + dtn,
                         normal_rate=dn, tangential_rate=dtn, sliding=int(slide.sum()))


def series_block(**columns) -> dict[str, np.ndarray]:
    """Check a block of series rows against :data:`SERIES_COLUMNS`; float64 arrays."""
    if set(columns) != set(SERIES_COLUMNS):
        missing = set(SERIES_COLUMNS) - set(columns)
        extra = set(columns) - set(SERIES_COLUMNS)
        raise ValueError(f"series columns: missing {sorted(missing)}, unexpected {sorted(extra)}")
    out = {}
    n = None
    for k, tail in SERIES_COLUMNS.items():
        a = np.asarray(columns[k], np.float64).reshape((-1, *tail))
        if n is None:
            n = a.shape[0]
        elif a.shape[0] != n:
            raise ValueError(f"series column {k}: {a.shape[0]} rows, expected {n}")
        out[k] = a
    return out


# --------------------------------------------------------------------------
# protocol decisions shared by the pipelines
# --------------------------------------------------------------------------

#: consecutive settled windows that end the compression stage [-]
SETTLE_WINDOWS = 2


@dataclass(frozen=True)
class SettleCheck:
    """The verdict of :func:`settle_check` on one compression window.

    Attributes:
        rate (float): |dh/dt| / h over the window [1/s].
        ke (float): the window's largest KE / ke_scale [-].
        ok_windows (int): consecutive windows below the tolerance, this one
            included (0 when this one is not) [-].
        settled (bool): ok_windows >= :data:`SETTLE_WINDOWS`.
    """
    rate: float
    ke: float
    ok_windows: int
    settled: bool


def settle_check(h_start: float, h_end: float, steps: int, dt: float, ke_max: float,
                 ke_scale: float, tolerance: float, ok_windows: int) -> SettleCheck:
    """The compression settle rule (the same for every MD pipeline).

    A window is settled when ``|h_end - h_start| / (h_end steps dt)`` and
    ``ke_max / ke_scale`` are both below ``tolerance``; compression ends after
    :data:`SETTLE_WINDOWS` settled windows in a row.

    Args:
        h_start (float): h at the start of the window [m].
        h_end (float): h at its end [m].
        steps (int): steps of the window [-].
        dt (float): time step [s].
        ke_max (float): the largest translational kinetic energy of the grains in
            the window [J/m].
        ke_scale (float): its scale, :func:`xval.settle.settle_ke_scale` [J/m].
        tolerance (float): compression.settle_tolerance [1/s and -].
        ok_windows (int): settled windows in a row before this one [-].

    Returns:
        SettleCheck: rate, normalised KE, the new count, and the verdict.
    """
    rate = abs(h_end - h_start) / (h_end * steps * dt)
    ke = ke_max / ke_scale
    ok = ok_windows + 1 if (rate < tolerance and ke < tolerance) else 0
    return SettleCheck(rate=rate, ke=ke, ok_windows=ok, settled=ok >= SETTLE_WINDOWS)


def chunk_steps(strain: float, goal: float, increment: float, series_every: int,
                max_steps: int) -> int:
    """Steps of the next shear chunk: whole series rows (at least one) enough to
    reach ``goal`` at the present strain rate, at most ``max_steps``.

    Args:
        strain (float): the strain now [-].
        goal (float): the strain of the next frame (or the end) [-].
        increment (float): strain per step at the present h,
            ``scene.strain_increment(v, dt, h)`` [-].
        series_every (int): steps per series row [-].
        max_steps (int): cap, a multiple of series_every [-].
    """
    need = max(1, int(math.ceil((goal - strain) / increment - 1e-9)))
    return min(series_every * int(math.ceil(need / series_every)), max_steps)


# --------------------------------------------------------------------------
# readers of what the engines write (LIGGGHTS is a LAMMPS fork: same formats)
# --------------------------------------------------------------------------

class SeriesReader:
    """Incremental reader of a text series file the engine appends rows to.

    Only complete lines are read; the next call continues after them.

    Args:
        path (Path): the file (may not exist yet).
        tag (str | None): keep only the rows ``TAG v1 v2 ...`` (tag dropped;
            LIGGGHTS ``fix print``); None: every non-empty line not starting
            with ``#`` (LAMMPS ``fix ave/time ... file``).
        engine (str): named in the error for an unreadable row.
    """

    def __init__(self, path: Path, tag: str | None = None, engine: str = "MD"):
        self.path = Path(path)
        self.tag = tag
        self.engine = engine
        self.offset = 0
        self._fh = None       # kept open once the file exists (a read per chunk)
        self._rest = b""      # an incomplete last line, completed by the next read

    def __del__(self):
        if self._fh is not None:
            self._fh.close()

    def read(self) -> np.ndarray:
        """New complete rows since the last call, as an (R, k) float64 array
        ((0, 0) when there are none).

        Raises:
            EngineError: a row that is not all numbers.
        """
        if self._fh is None:
            try:
                self._fh = open(self.path, "rb")
            except FileNotFoundError:
                return np.zeros((0, 0))
            self._fh.seek(self.offset)
        chunk = self._rest + self._fh.read()
        end = chunk.rfind(b"\n") + 1
        self._rest = chunk[end:]
        self.offset += end
        lines = chunk[:end].decode().splitlines()
        if self.tag is None:
            rows = [ln.split() for ln in lines if ln and not ln.startswith("#")]
        else:
            rows = [ln.split()[1:] for ln in lines if ln.startswith(self.tag + " ")]
        if not rows:
            return np.zeros((0, 0))
        try:
            return np.array(rows, dtype=np.float64)
        except ValueError:
            bad = next((r for r in rows if not _floats(r)), rows[0])
            raise EngineError(f"{self.engine}: unreadable row in {self.path.name}: "
                              f"{' '.join(bad)}") from None


def _floats(r) -> bool:
    try:
        [float(x) for x in r]
        return True
    except ValueError:
        return False


def read_dump(path) -> tuple[int, list[str], np.ndarray]:
    """A ``dump custom`` / ``dump local`` / ``write_dump`` file of LAMMPS or LIGGGHTS.

    Returns:
        tuple: (step, column names, (R, ncol) float64 rows).

    Raises:
        EngineError: no ``ITEM: ATOMS`` / ``ITEM: ENTRIES`` section.
    """
    with open(path) as fh:
        lines = fh.read().split("\n")
    step = int(lines[1].strip())
    for k, line in enumerate(lines):
        if line.startswith("ITEM: ATOMS") or line.startswith("ITEM: ENTRIES"):
            cols = line.split()[2:]
            rows = [ln.split() for ln in lines[k + 1:] if ln.strip()]
            if not rows:
                return step, cols, np.zeros((0, len(cols)))
            return step, cols, np.array(rows, dtype=np.float64).reshape(len(rows), -1)
    raise EngineError(f"dump {path}: no data section")


# --------------------------------------------------------------------------
# run-directory bookkeeping
# --------------------------------------------------------------------------

#: the checkpoint of both pipelines in DIR (names the engine's restart file)
CHECKPOINT_FILE = "checkpoint.json"
#: where a finished run keeps its last checkpoint (md_reference.protocol.Protocol.finish)
FINAL_CHECKPOINT_DIR = "final_checkpoint"


def resume_checkpoint(out, scene, engine: str, restart_key: str,
                      checkpoint: str = CHECKPOINT_FILE) -> dict | None:
    """The checkpoint ``--resume`` continues from, or None (start over).

    A run in ``out`` is resumable when the checkpoint, the restart file it names
    (under ``restart_key``) and ``trajectory.h5`` all exist. Whenever the
    checkpoint and the trajectory exist, the trajectory's scene and engine
    hashes must be the scene's (so a --resume never starts another scene over
    in that directory). A finished run's last checkpoint, kept in
    ``FINAL_CHECKPOINT_DIR``, is moved back into ``out`` first when ``out`` has
    none (a --resume that extends the run, or one whose summary was missing).

    Args:
        out (Path): the run directory.
        scene (xval.scene.Scene): the scene asked for.
        engine (str): "lammps" or "liggghts".
        restart_key (str): the checkpoint key naming the restart file.
        checkpoint (str): the checkpoint file name in ``out``.

    Returns:
        dict | None: the checkpoint, or None without a usable one.

    Raises:
        SceneError: the trajectory holds a run of another scene or md settings.
    """
    import json
    out = Path(out)
    path, traj = out / checkpoint, out / "trajectory.h5"
    final = out / FINAL_CHECKPOINT_DIR
    if not ((path.exists() or (final / checkpoint).exists()) and traj.exists()):
        return None
    import h5py
    with h5py.File(traj, "r") as f:
        if (str(f["xval"].attrs["scene_hash"]) != scene.scene_hash()
                or str(f["xval"].attrs["engine_hash"]) != scene.engine_hash(engine)):
            raise SceneError(f"--resume: {out} holds a run of another scene or md settings")
    if not path.exists():
        import os
        for p in sorted(final.iterdir(), key=lambda p: p.name == checkpoint):  # the checkpoint last
            os.replace(p, out / p.name)
        final.rmdir()
    ck = json.loads(path.read_text())
    restart = ck.get(restart_key)
    if not restart or not (out / restart).exists():
        return None
    return ck


def overlap_facts(ov_max: float, ov_sum: float, ov_count: int, d: float) -> dict[str, float]:
    """``max_overlap`` and ``mean_overlap`` [d] from a run's overlap sums.

    Args:
        ov_max (float): largest overlap seen [m].
        ov_sum (float): sum of every sampled overlap [m].
        ov_count (int): contact samples in ov_sum [-].
        d (float): nominal diameter [m].
    """
    return {"max_overlap": ov_max / d, "mean_overlap": (ov_sum / ov_count / d) if ov_count else 0.0}
