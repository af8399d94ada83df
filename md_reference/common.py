"""Engine-neutral conversion of MD output arrays into the xval trajectory format.

Both MD pipelines hand numpy arrays (whatever engine produced them) to these
pure functions and pass the results to :class:`xval.trajectory.TrajectoryWriter`.

Public API (stable):

* :data:`SERIES_COLUMNS`: the time-series columns every engine writes
  (ARCHITECTURE.md), with their trailing shapes.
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
  pairs from positions (minimum image in x), for overlap statistics.
* :func:`series_block` ``(**columns) -> dict``: checks and shapes the series
  columns for ``TrajectoryWriter.write_series``.
"""
from __future__ import annotations

import numpy as np

__all__ = ["SERIES_COLUMNS", "frame_from_atoms", "wall_state", "contacts_from_pairs",
           "contact_stress", "overlaps", "series_block"]

#: name -> trailing shape of the time-series columns (ARCHITECTURE.md)
SERIES_COLUMNS: dict[str, tuple[int, ...]] = {
    "stage": (), "strain": (), "h": (), "top_y": (), "top_vy": (),
    "wall_force_top": (2,), "wall_force_bottom": (2,), "kinetic_energy": (),
    "stress_contact": (3,),
}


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
    d[:, 0] -= length * np.round(d[:, 0] / length)
    ov = r[a] + r[b] - np.hypot(d[:, 0], d[:, 1])
    return ov[ov > 0]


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
