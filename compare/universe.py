"""Open an xval trajectory in MDAnalysis: :func:`to_universe` -> ``MDAnalysis.Universe``.

MDAnalysis's own H5MD reader takes only 3D atomistic files, so this module
reads the trajectory with :mod:`xval.trajectory` and builds an in-memory
Universe (MDAnalysis's ``MemoryReader``). MDAnalysis is optional: importing
this module without it raises an ImportError that says how to install it.

What the Universe holds:

* **Atoms** are the disks: the grains (body indices 0..N-1), then, with
  ``include_walls=True``, the bottom and the top wall disks (body order of
  the file; ``atom.ids`` is the body index). Segments ``"grain"``,
  ``"bottom"``, ``"top"`` (segids); residues are the rigid bodies: one per
  grain (resname ``GRN``), one for each wall (``BOT``, ``TOP``). Names
  ``G`` / ``B`` / ``T``, types ``grain`` / ``wall``.
* **Per atom**: ``radii`` [m]; ``masses`` [kg/m]: grains ``rho_s pi r^2``;
  top-wall disks share the wall mass M_w equally (their sum is M_w); the
  bottom wall is driven kinematically (no dynamical mass), its disks get
  their own material mass ``rho_s pi r_w^2``.
* **Per frame** (every stored frame of the chosen ``stage``): positions
  ``(x, y, 0)`` [m] as stored (no wrapping, no shift; wall disks at
  ``wall_reference + shift``), velocities ``(v_x, v_y, 0)`` [m/s] (wall disks:
  their wall's velocity), forces: the net contact force on each body from the
  frame's stored contacts, ``(F_x, F_y, 0)`` [N/m]. ``ts.time`` is the
  frame's time [s]; ``ts.data`` holds ``step``, ``strain``, ``stage``,
  ``h`` [m] and ``angular_velocity`` [rad/s] (wall disks 0).
* **Units**: SI values as stored. MDAnalysis labels lengths Å and times ps
  but converts nothing here, so every result is in the file's units (m, s):
  pass ranges and cutoffs in metres.
* **Precision**: MDAnalysis's MemoryReader keeps float32 (positions,
  velocities, forces, box). The Universe therefore holds the float32
  rounding of the float64 record (relative error <= 2^-24, about 1e-8 m on
  a 0.3 m cell); use :mod:`xval.trajectory` for the record itself.
* **Box** ``[L, L_y, L_z, 90, 90, 90]``: x is periodic with the cell length
  L. y is not periodic, and MDAnalysis's boxes are periodic in every
  direction, so L_y is twice the extent in y of every body over the chosen
  frames (min(y - r) to max(y + r), wall disks included): a minimum-image
  distance never wraps in y, and no pair within any cutoff below that
  extent is found through a y image. L_z = 1 m, the metre of thickness the
  per-metre units refer to (all z are 0). Volumes MDAnalysis derives from
  the box (e.g. InterRDF's density normalisation, which is 3D) are therefore
  not the 2D cell's; raw pair counts (``InterRDF.results.count``) are exact.

Example::

    from compare.universe import to_universe
    from MDAnalysis.analysis.rdf import InterRDF
    u = to_universe("run/trajectory.h5", include_walls=False)
    g = u.select_atoms("segid grain")
    rdf = InterRDF(g, g, nbins=60, range=(0.0, 0.045), exclusion_block=(1, 1)).run()
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from xval.units import disk_mass
from xval.trajectory import (KIND_BOTTOM, KIND_GRAIN, KIND_TOP, STAGE_COMPRESSION, STAGE_SHEAR,
                             open_trajectory)

try:
    import MDAnalysis as mda
    from MDAnalysis.coordinates.memory import MemoryReader
except ImportError as e:  # pragma: no cover - exercised only without MDAnalysis
    raise ImportError(
        "compare.universe needs MDAnalysis (pinned in requirements.txt: "
        "`.venv/bin/pip install MDAnalysis==2.11.0`)") from e

__all__ = ["to_universe", "XvalMemoryReader", "STAGES", "Z_EXTENT", "SEGIDS"]

#: stage names accepted by :func:`to_universe` -> stage codes (None: every frame)
STAGES = {"shear": (STAGE_SHEAR,), "compression": (STAGE_COMPRESSION,),
          "all": (STAGE_COMPRESSION, STAGE_SHEAR)}
#: the box's z edge [m]: the metre of thickness of the per-metre units
Z_EXTENT = 1.0
#: segment id of each body kind
SEGIDS = {KIND_GRAIN: "grain", KIND_BOTTOM: "bottom", KIND_TOP: "top"}
_RESNAMES = {KIND_GRAIN: "GRN", KIND_BOTTOM: "BOT", KIND_TOP: "TOP"}
_NAMES = {KIND_GRAIN: "G", KIND_BOTTOM: "B", KIND_TOP: "T"}


class XvalMemoryReader(MemoryReader):
    """MDAnalysis's MemoryReader with each frame's own time and xval data.

    ``frame_data`` maps names to per-frame arrays (first axis: frames);
    ``"time"`` sets ``ts.time``, every other entry is put in ``ts.data``
    (row of the current frame). No ``format`` of its own, so MDAnalysis's
    registry of readers is left as it is.
    """

    def __init__(self, coordinate_array, frame_data=None, **kwargs):
        self._frame_data = dict(frame_data or {})
        super().__init__(coordinate_array, **kwargs)
        self._kwargs["frame_data"] = self._frame_data  # passed on by copy()

    def _read_next_timestep(self, ts=None):
        ts = super()._read_next_timestep(ts)
        k = ts.frame
        for name, values in self._frame_data.items():
            if name == "time":
                ts.time = float(values[k])
            else:
                ts.data[name] = values[k]
        return ts


def _net_forces(i: np.ndarray, j: np.ndarray, force: np.ndarray, n_bodies: int) -> np.ndarray:
    """Net contact force on every body: +f on i, -f on j ((n_bodies, 2) float64) [N/m]."""
    out = np.zeros((n_bodies, 2))
    np.add.at(out, i, force)
    np.add.at(out, j, -force)
    return out


def to_universe(path: str | Path, include_walls: bool = True, stage: str = "shear"):
    """Build an MDAnalysis Universe of an xval trajectory (module docstring).

    Args:
        path (str | Path): ``trajectory.h5`` (an interrupted file is read up
            to its last complete frame).
        include_walls (bool): add the wall disks as segments ``"bottom"`` and
            ``"top"``; otherwise the Universe holds the grains only.
        stage (str): frames to load: ``"shear"`` (stage 1), ``"compression"``
            (stage 0, when the run stored any) or ``"all"``.

    Returns:
        MDAnalysis.Universe: in memory; one trajectory frame per stored frame.

    Raises:
        ValueError: unknown ``stage`` or no frame of that stage.
        xval.trajectory.TrajectoryError: not a readable xval trajectory.
    """
    if stage not in STAGES:
        raise ValueError(f"stage: {stage!r} is not one of {sorted(STAGES)}")
    with open_trajectory(path, allow_incomplete=True) as t:
        frames = [k for k in range(t.n_frames) if int(t.stage[k]) in STAGES[stage]]
        if not frames:
            raise ValueError(f"{path}: no frame of stage {stage!r} (of {t.n_frames} frames)")
        scene = t.scene()
        n, nb, nt = t.n_grains, t.n_bottom, t.n_top
        n_bodies = n + nb + nt
        kind = np.asarray(t.kind, np.int64)
        radius = np.asarray(t.radius, np.float64)
        mass = disk_mass(radius, scene.particles.density)
        if nt:
            mass[kind == KIND_TOP] = scene.top_mass / nt
        body = np.arange(n_bodies) if include_walls else np.arange(n)
        na, nf = len(body), len(frames)
        pos = np.zeros((nf, na, 3))
        vel = np.zeros((nf, na, 3))
        frc = np.zeros((nf, na, 3))
        omega = np.zeros((nf, na))
        h = np.zeros(nf)
        y_lo, y_hi = math.inf, -math.inf
        for q, k in enumerate(frames):
            fr = t.frame(k)
            p = np.vstack([fr.position, fr.wall_position]) if nb + nt else np.asarray(fr.position)
            v = np.vstack([fr.velocity, np.repeat(np.asarray(fr.bottom_velocity)[None], nb, 0),
                           np.repeat(np.asarray(fr.top_velocity)[None], nt, 0)])
            c = fr.contacts
            f = _net_forces(np.asarray(c["i"], np.int64), np.asarray(c["j"], np.int64),
                            np.asarray(c["force"], np.float64).reshape(-1, 2), n_bodies)
            pos[q, :, :2] = p[body]
            vel[q, :, :2] = v[body]
            frc[q, :, :2] = f[body]
            omega[q, :n] = fr.angular_velocity
            h[q] = fr.h
            y_lo = min(y_lo, float(np.min(p[:, 1] - radius)))
            y_hi = max(y_hi, float(np.max(p[:, 1] + radius)))
        sel = frames
        frame_data = {"time": t.time[sel].astype(np.float64), "step": t.step[sel].astype(np.int64),
                      "strain": t.strain[sel].astype(np.float64),
                      "stage": t.stage[sel].astype(np.int64),
                      "h": h, "angular_velocity": omega}
        length = t.length
    box = np.array([length, 2.0 * (y_hi - y_lo), Z_EXTENT, 90.0, 90.0, 90.0])

    kinds = kind[body]
    # residues = rigid bodies: one per grain, one per wall
    res_kind = [KIND_GRAIN] * n + [kk for kk in (KIND_BOTTOM, KIND_TOP) if np.any(kinds == kk)]
    atom_res = np.where(kinds == KIND_GRAIN, body,
                        n + (kinds == KIND_TOP) * (1 if np.any(kinds == KIND_BOTTOM) else 0))
    seg_kind = [kk for kk in (KIND_GRAIN, KIND_BOTTOM, KIND_TOP) if kk in res_kind]
    res_seg = np.array([seg_kind.index(kk) for kk in res_kind])
    u = mda.Universe.empty(na, n_residues=len(res_kind), n_segments=len(seg_kind),
                           atom_resindex=atom_res, residue_segindex=res_seg, trajectory=False)
    u.add_TopologyAttr("ids", body)
    u.add_TopologyAttr("names", [_NAMES[kk] for kk in kinds])
    u.add_TopologyAttr("types", ["grain" if kk == KIND_GRAIN else "wall" for kk in kinds])
    u.add_TopologyAttr("radii", radius[body])
    u.add_TopologyAttr("masses", mass[body])
    u.add_TopologyAttr("resids", np.arange(1, len(res_kind) + 1))
    u.add_TopologyAttr("resnames", [_RESNAMES[kk] for kk in res_kind])
    u.add_TopologyAttr("segids", [SEGIDS[kk] for kk in seg_kind])
    dt = float(np.mean(np.diff(frame_data["time"]))) if nf > 1 else 1.0
    u.load_new(pos, format=XvalMemoryReader, order="fac", dimensions=box, velocities=vel,
               forces=frc, dt=dt, frame_data=frame_data)
    return u
