"""The trajectory of record: one float64 HDF5 layout (H5MD-style) for every engine.

Layout (schema ``SCHEMA_VERSION``)::

    /h5md                       attrs: version [1, 1]; /h5md/creator attrs name, version
    /xval                       attrs: schema_version, complete (bool), engine,
                                scene_hash, engine_hash, scene_toml, versions (JSON),
                                derived (JSON), n_frames, n_series, n_bodies
    /sample                     radius (n_bodies,) of every body, kind (n_bodies,) int8
                                (0 grain, 1 bottom wall disk, 2 top wall disk),
                                wall_reference (n_b + n_t, 2) wall-disk centres at
                                zero wall shift; attrs length, n_grains, n_bottom, n_top
    /particles/grains/box       attrs dimension = 2, boundary = [periodic, none], edges [L, nan]
    /particles/grains/{position,velocity}/{step,time,value}    (F,), (F,), (F, N, 2)
    /particles/grains/angular_velocity/{step,time,value}      (F, N)
    /particles/grains/radius    (N,)
    /frames/{step,time,strain,stage}   (F,) per frame; stage 0 compression, 1 shear
    /walls/{bottom_shift,top_shift,bottom_velocity,top_velocity}   (F, 2)
                                wall disk k's centre = wall_reference[k] + shift
    /contacts/offset            (F + 1,) int64: frame f's contacts are [offset[f], offset[f+1])
    /contacts/{i,j}             (C,) int64 body indices (grains 0..N-1, bottom wall
                                disks N..N+n_b-1, top wall disks N+n_b..)
    /contacts/force             (C, 2) force on body i [N/m] (NSCD: impulse / dt)
    /contacts/normal_force      (C,) f . n, n = branch / |branch| (repulsive > 0) [N/m]
    /contacts/tangential_force  (C,) f . t, t = (-n_y, n_x) [N/m]
    /contacts/branch            (C, 2) x_i - x_j, minimum image in x [m]
    /contacts/active            (C,) int8 the engine's own flag: the contact carried force
    /window_contacts/offset     (F + 1,) int64: frame f's window pairs are [offset[f], offset[f+1])
    /window_contacts/{i,j}      (W,) int64 the distinct pairs (i < j, body indices as above)
                                whose engine flag ``active`` was set at some engine step
                                within the window of strain ``run.z_window`` ending at the
                                frame (every step in NSCD; MD: sampled at most t_c / 4
                                apart, see the engine). The coordination "measured alike"
                                by every engine is computed from these by compare.
    /frames/window_measured     (F,) int8 1 when the frame's window was observed whole
                                (shear stage, no restart inside it), else 0 (no pairs)
    /observables/step,time      (S,) time-series sampling instants
    /observables/<name>         (S,) or (S, k) series (strain, stage, h, wall forces, energies, ...)
    /profiles/<name>            steady-state profiles, written by compare
    /<table>/{step,time,<name>} optional per-step engine tables (e.g. NSCD's
                                /solver_steps, ARCHITECTURE.md), rows (R,) or (R, k);
                                attrs n_rows (the complete rows); not read by compare

Writes are incremental: each frame (or series chunk) is written, then the
counters ``n_frames`` / ``n_series`` are bumped and the file flushed, so an
interrupted run keeps every complete frame. ``complete`` is set only by
:meth:`TrajectoryWriter.finish`; :func:`open_trajectory` refuses a file that
is not complete unless ``allow_incomplete=True``.

Integrity (issue 26): every chunked dataset carries HDF5's fletcher32 checksum per
chunk, and files are written in the v1.8 format (superblock v2 and object headers v2,
with checksums), so changed bytes in data or metadata fail on reading (chunk indexes and
the global heap of variable-length strings have none).
:func:`verify_trajectory` reads everything (``"verified"``; ``"unverified"`` for a file
written before the checksums, which still loads); :meth:`TrajectoryWriter.reopen`
(every resume) verifies the frames it keeps. A file that fails raises
:class:`TrajectoryError` naming it corrupted.
"""
from __future__ import annotations

import errno
import functools
import json
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np

SCHEMA_VERSION = 1

KIND_GRAIN, KIND_BOTTOM, KIND_TOP = 0, 1, 2
STAGE_COMPRESSION, STAGE_SHEAR = 0, 1

#: name -> trailing shape of the /observables series columns every engine writes
#: (besides step and time); md_reference checks its series blocks against it
SERIES_COLUMNS: dict[str, tuple[int, ...]] = {
    "stage": (), "strain": (), "h": (), "top_y": (), "top_vy": (),
    "wall_force_top": (2,), "wall_force_bottom": (2,), "kinetic_energy": (),
    "stress_contact": (3,),
    # the energy balance (cumulative since the run's start, every row)
    "work_drive": (), "work_external": (), "kinetic_energy_total": (),
}
#: the series columns of the energy balance, in every engine's series [J/m]
SERIES_ENERGY_COLUMNS = ("work_drive", "work_external", "kinetic_energy_total")
#: series columns only NSCD writes: its exact cumulative contact dissipation and
#: the elastic energy of rigid contacts (zero) [J/m]
NSCD_SERIES_COLUMNS = ("energy_dissipated", "energy_elastic")

#: the table of the MD energy samples (one row per frame): the cumulative works
#: and the total kinetic energy at the frame's step, the elastic energy of the
#: contact springs and the contacts' dissipation rates then; compare.energy
#: balances them
ENERGY_TABLE = "energy_samples"
#: the energy table's columns (besides step, time, stage, sliding) and their units
ENERGY_UNITS = {"work_drive": "J/m", "work_external": "J/m", "kinetic_energy_total": "J/m",
                "energy_elastic": "J/m", "dissipation_rate": "W/m", "dissipation_normal": "W/m",
                "dissipation_tangential": "W/m"}
ENERGY_COLUMNS = tuple(ENERGY_UNITS)


class TrajectoryError(RuntimeError):
    """A trajectory file that cannot be read as asked."""


#: the HDF5 format bounds of a new trajectory: v1.8 (superblock v2 and object headers v2,
#: both with checksums; HDF5 >= 1.8 reads it). Not v1.10: its superblock v3 keeps an
#: "open for write" flag that a killed writer leaves set, and HDF5 then refuses to open the
#: file at all ("file is already open for write ... h5clear"): no resume after kill -9
LIBVER = ("v108", "v108")
#: every chunked dataset's per-chunk checksum (HDF5's fletcher32 filter)
FLETCHER32 = True


def _libver_of(path) -> tuple[str, str] | None:
    """The format bounds to reopen ``path`` with: :data:`LIBVER` for a file written with
    them (superblock version >= 2), None (HDF5's default) for an older one, so objects
    added on resume get the file's own kind of metadata."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(9)
    except OSError:
        return None
    if head[:8] != b"\x89HDF\r\n\x1a\n" or head[8] < 2:
        return None
    return ("v110", "v110") if head[8] >= 3 else LIBVER  # v3: written in the v1.10 format


def _fixed(group: h5py.Group, name: str, data, unit: str | None = None) -> h5py.Dataset:
    """A dataset of fixed ``data``, stored as one checksummed chunk (contiguous when empty
    or a scalar: HDF5 cannot chunk those)."""
    a = np.asarray(data)
    kw = {"chunks": a.shape, "fletcher32": True} if FLETCHER32 and a.ndim and a.size else {}
    ds = group.create_dataset(name, data=a, **kw)
    if unit is not None:
        ds.attrs["unit"] = unit
    return ds


class _Column:
    """An extendable dataset appended to row by row, with its row count, dtype and
    last row kept here (h5py's shape / dtype / path lookups cost more than the
    write itself for a frame's few rows), written through the low-level
    ``h5d`` calls (one extent change and one hyperslab write: 65 us a row
    against 250 us for ``ds.resize`` and a sliced assignment)."""
    __slots__ = ("ds", "dtype", "n", "tail", "_last")

    def __init__(self, ds: h5py.Dataset):
        self.ds, self.dtype, self.n = ds, ds.dtype, int(ds.shape[0])
        self.tail = tuple(int(k) for k in ds.shape[1:])
        self._last = None

    def append(self, values) -> None:
        v = np.ascontiguousarray(values, dtype=self.dtype)
        if v.ndim != 1 + len(self.tail) or v.shape[1:] != self.tail:
            raise ValueError(f"{self.ds.name}: rows of shape {v.shape[1:]}, expected {self.tail}")
        k = v.shape[0]
        if k == 0:
            return
        m = self.n + k
        dsid = self.ds.id
        dsid.set_extent((m, *self.tail))
        fs = dsid.get_space()
        fs.select_hyperslab((self.n,) + (0,) * len(self.tail), v.shape)
        dsid.write(h5py.h5s.create_simple(v.shape), fs, v)
        self.n = m
        self._last = v[-1]

    def last(self):
        """The last row (read once from the file, then kept)."""
        if self._last is None:
            self._last = self.ds[self.n - 1]
        return self._last


def _set_attr(obj, name: str, value) -> None:
    """Set an attribute that may exist already, in place when it does.

    h5py's ``attrs[name] = value`` replaces an existing attribute by deleting it
    and creating it anew (h5py 3.16; a temporary and a rename in older ones): a
    KeyboardInterrupt (Ctrl-C, or ``xval sweep`` stopping its jobs) landing in
    between loses the attribute, and a run stopped there could not be resumed
    ("can't locate attribute: 'n_series'", seen once in the sweep's SIGINT test).
    ``attrs.modify`` writes an existing attribute of the same type and shape in
    one call (a JSON string keeps its variable-length type); one that changes
    type or shape is replaced as before.
    """
    try:
        obj.attrs.modify(name, value)
    except TypeError:
        obj.attrs[name] = value


def _extendable(group: h5py.Group, name: str, tail: tuple[int, ...], dtype=np.float64,
                unit: str | None = None, chunk_rows: int = 64) -> h5py.Dataset:
    ds = group.create_dataset(name, shape=(0, *tail), maxshape=(None, *tail), dtype=dtype,
                              chunks=(chunk_rows, *tail) if tail else (max(chunk_rows, 1024),),
                              fletcher32=FLETCHER32)
    if unit is not None:
        ds.attrs["unit"] = unit
    return ds


class DiskFull(OSError):
    """A trajectory write failed for a full disk, a quota or a file-size limit (errno ENOSPC,
    EDQUOT or EFBIG): the run stops; the trajectory up to its last checkpoint is resumable."""


#: errno values of a full disk / quota / file-size limit
_DISK_FULL_ERRNO = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)
#: files whose writes failed: kept open, never flushed again (HDF5 crashes tearing them down)
_FAILED_FILES: list = []


def is_disk_full(e: BaseException) -> bool:
    """Whether ``e`` is a full disk / quota / file-size limit (h5py names HDF5's errno in
    the text of an OSError or RuntimeError)."""
    if isinstance(e, OSError) and e.errno in _DISK_FULL_ERRNO:
        return True
    text = str(e)
    return any(f"errno = {n}," in text or os.strerror(n) in text for n in _DISK_FULL_ERRNO)


def _disk_guard(method):
    """A writer method that turns a full disk into :class:`DiskFull`, once, and leaves the
    file alone afterwards (no flush on close)."""
    @functools.wraps(method)
    def wrapper(self, *args, **kwargs):
        if self._failed:
            raise DiskFull(errno.ENOSPC, f"{self.path}: an earlier write failed (disk full)")
        try:
            return method(self, *args, **kwargs)
        except (OSError, RuntimeError) as e:
            if isinstance(e, DiskFull) or not is_disk_full(e):
                raise
            self._failed = True
            _FAILED_FILES.append(self.f)
            m = re.search(r"error message = '([^']*)'", str(e))
            raise DiskFull(errno.ENOSPC, f"{self.path}: write failed ({m.group(1) if m else e})") from None
    return wrapper


class TrajectoryWriter:
    """Write one run's trajectory incrementally.

    Create with :meth:`create` (new file) or :meth:`reopen` (resume: keeps the
    first ``n_frames`` frames and ``n_series`` series rows, drops the rest).
    Engine tables of per-step rows: :meth:`write_table` (resume: ``reopen(...,
    tables={name: rows})``).
    """

    def __init__(self, f: h5py.File):
        self.f = f
        self.path = f.filename
        self._failed = False
        self._series_names: list[str] | None = None
        self._cols: dict[str, _Column] = {}
        #: what reopen found of the kept data: "verified", "unverified" (no checksums)
        self.integrity = "new"

    def _col(self, path: str) -> _Column:
        c = self._cols.get(path)
        if c is None:
            c = self._cols[path] = _Column(self.f[path])
        return c

    # ---- construction -------------------------------------------------
    @classmethod
    def create(cls, path: str | Path, scene, sample, *, engine: str,
               versions: dict[str, Any]) -> "TrajectoryWriter":
        """New file for ``scene`` run by ``engine``, with the sample geometry."""
        f = h5py.File(path, "w", libver=LIBVER)
        h = f.create_group("h5md")
        h.attrs["version"] = np.array([1, 1])
        c = h.create_group("creator")
        c.attrs["name"] = "xval"
        c.attrs["version"] = str(versions.get("xval", "?"))
        x = f.create_group("xval")
        x.attrs["schema_version"] = SCHEMA_VERSION
        x.attrs["complete"] = False
        x.attrs["engine"] = engine
        x.attrs["scene_hash"] = scene.scene_hash()
        x.attrs["engine_hash"] = scene.engine_hash(engine)
        x.attrs["scene_toml"] = scene.to_toml()
        x.attrs["versions"] = json.dumps(versions, sort_keys=True)
        x.attrs["derived"] = json.dumps(scene.derived(), sort_keys=True)
        x.attrs["n_frames"] = 0
        x.attrs["n_series"] = 0

        n, nb, nt = sample.n, len(sample.bottom_wall), len(sample.top_wall)
        x.attrs["n_bodies"] = n + nb + nt
        s = f.create_group("sample")
        s.attrs["length"] = sample.length
        s.attrs["height"] = sample.height
        s.attrs["wall_radius"] = sample.wall_radius
        s.attrs["n_grains"], s.attrs["n_bottom"], s.attrs["n_top"] = n, nb, nt
        s.attrs["body_index"] = "grains 0..N-1, bottom wall disks N..N+n_bottom-1, top wall disks after"
        radius = np.concatenate([sample.radius, np.full(nb + nt, sample.wall_radius)])
        _fixed(s, "radius", radius, "m")
        kind = np.concatenate([np.full(n, KIND_GRAIN), np.full(nb, KIND_BOTTOM), np.full(nt, KIND_TOP)])
        _fixed(s, "kind", kind.astype(np.int8))
        _fixed(s, "wall_reference", np.vstack([sample.bottom_wall, sample.top_wall]), "m")
        _fixed(s, "initial_position", sample.position, "m")

        g = f.create_group("particles/grains")
        box = g.create_group("box")
        box.attrs["dimension"] = 2
        box.attrs["boundary"] = np.array([b"periodic", b"none"])
        box.attrs["edges"] = np.array([sample.length, np.nan])
        _fixed(g, "radius", sample.radius, "m")
        for name, tail, unit in (("position", (n, 2), "m"), ("velocity", (n, 2), "m/s"),
                                 ("angular_velocity", (n,), "rad/s")):
            e = g.create_group(name)
            _extendable(e, "step", (), np.int64)
            _extendable(e, "time", (), unit="s")
            _extendable(e, "value", tail, unit=unit, chunk_rows=1)
        fr = f.create_group("frames")
        _extendable(fr, "step", (), np.int64)
        _extendable(fr, "time", (), unit="s")
        _extendable(fr, "strain", ())
        _extendable(fr, "stage", (), np.int8)
        _extendable(fr, "window_measured", (), np.int8)
        w = f.create_group("walls")
        for name, unit in (("bottom_shift", "m"), ("top_shift", "m"),
                           ("bottom_velocity", "m/s"), ("top_velocity", "m/s")):
            _extendable(w, name, (2,), unit=unit)
        ct = f.create_group("contacts")
        ct.create_dataset("offset", data=np.zeros(1, np.int64), maxshape=(None,), chunks=(1024,),
                          fletcher32=FLETCHER32)
        _extendable(ct, "i", (), np.int64)
        _extendable(ct, "j", (), np.int64)
        _extendable(ct, "force", (2,), unit="N/m", chunk_rows=4096)
        _extendable(ct, "normal_force", (), unit="N/m")
        _extendable(ct, "tangential_force", (), unit="N/m")
        _extendable(ct, "branch", (2,), unit="m", chunk_rows=4096)
        _extendable(ct, "active", (), np.int8)
        wc = f.create_group("window_contacts")
        wc.attrs["window_strain"] = float(scene.run.z_window)
        wc.create_dataset("offset", data=np.zeros(1, np.int64), maxshape=(None,), chunks=(1024,),
                          fletcher32=FLETCHER32)
        _extendable(wc, "i", (), np.int64)
        _extendable(wc, "j", (), np.int64)
        ob = f.create_group("observables")
        _extendable(ob, "step", (), np.int64)
        _extendable(ob, "time", (), unit="s")
        f.create_group("profiles")
        f.flush()
        return cls(f)

    @classmethod
    def reopen(cls, path: str | Path, n_frames: int, n_series: int,
               tables: dict[str, int] | None = None) -> "TrajectoryWriter":
        """Reopen for appending after a checkpoint: keep ``n_frames`` frames and
        ``n_series`` series rows (those the checkpoint saw), drop anything later;
        likewise the first ``tables[name]`` rows of each engine table named (a
        table not in the file is created by its next :meth:`write_table`).

        A file cut short by a write that failed (a full disk: HDF5 says ``truncated
        file: eof = A ... stored_eof = B``) is padded back to its stored end first; what
        the checkpoint kept lies before the failed write."""
        libver = _libver_of(path)
        try:
            try:
                f = h5py.File(path, "r+", libver=libver)
            except OSError as e:
                if "already open for write" not in str(e):
                    raise
                # a v1.10-format file (superblock v3) whose writer was killed: its flags
                # cleared (the caller, a run, holds the run's lock: there is no live writer)
                from .hdf5_flags import clear_hdf5_open_flags
                clear_hdf5_open_flags(Path(path))
                f = h5py.File(path, "r+", libver=libver)
        except OSError as e:
            m = re.search(r"truncated file: eof = (\d+),.*stored_eof = (\d+)", str(e))
            if not m or int(m.group(2)) <= int(m.group(1)):
                raise TrajectoryError(f"{path}: damaged, cannot be resumed ({_short(e)}); --force starts over") from None
            os.truncate(path, int(m.group(2)))
            try:
                f = h5py.File(path, "r+", libver=libver)
            except OSError as e2:
                raise TrajectoryError(f"{path}: damaged, cannot be resumed ({_short(e2)}); --force starts over") from None
        try:
            cls._cut_to(f, path, n_frames, n_series, tables)
            # the kept frames, rows and header, read back whole: HDF5 checks every chunk's
            # checksum and every metadata block's (a resume never builds on changed bytes)
            integrity = _verify_open(f, path, "cannot be resumed; --force starts over")
        except TrajectoryError:
            try:
                f.close()
            except Exception:
                pass
            raise
        except (OSError, KeyError, ValueError, RuntimeError) as e:  # h5py: damaged structures
            try:
                f.close()
            except Exception:
                pass
            raise TrajectoryError(f"{path}: {_damage(e)}, cannot be resumed ({_short(e)}); "
                                  "--force starts over") from None
        if integrity == "unverified":
            import sys
            print(f"xval: warning: {path} was written without checksums (before xval had them): "
                  "the frames this resume keeps are unverified", file=sys.stderr, flush=True)
        w = cls(f)
        w.integrity = integrity
        names = [k for k in f["observables"].keys() if k not in ("step", "time")]
        w._series_names = names or None
        return w

    @staticmethod
    def _cut_to(f, path, n_frames: int, n_series: int, tables) -> None:
        """Keep the first ``n_frames`` frames, ``n_series`` series rows and table rows."""
        x = f["xval"]
        if n_frames > x.attrs["n_frames"] or n_series > x.attrs["n_series"]:
            f.close()
            raise TrajectoryError(f"{path}: holds fewer frames/series than the checkpoint")
        _set_attr(x, "complete", False)
        off = f["contacts/offset"]
        nc = int(off[n_frames])
        for name in ("position", "velocity", "angular_velocity"):
            for k in ("step", "time", "value"):
                f[f"particles/grains/{name}/{k}"].resize(n_frames, axis=0)
        for ds in list(f["frames"].values()) + list(f["walls"].values()):
            ds.resize(n_frames, axis=0)
        off.resize(n_frames + 1, axis=0)
        for k in ("i", "j", "force", "normal_force", "tangential_force", "branch", "active"):
            f[f"contacts/{k}"].resize(nc, axis=0)
        if "window_contacts" in f:
            woff = f["window_contacts/offset"]
            nw = int(woff[n_frames])
            woff.resize(n_frames + 1, axis=0)
            for k in ("i", "j"):
                f[f"window_contacts/{k}"].resize(nw, axis=0)
        for ds in f["observables"].values():
            ds.resize(n_series, axis=0)
        for k in list(f["profiles"].keys()):
            del f[f"profiles/{k}"]
        for name, rows in (tables or {}).items():
            if name in f:
                g = f[name]
                if rows > int(g.attrs["n_rows"]):
                    f.close()
                    raise TrajectoryError(f"{path}: /{name} holds fewer rows than the checkpoint")
                for ds in g.values():
                    ds.resize(rows, axis=0)
                _set_attr(g, "n_rows", rows)
        _set_attr(x, "n_frames", n_frames)
        _set_attr(x, "n_series", n_series)
        f.flush()

    # ---- counters -----------------------------------------------------
    @property
    def n_frames(self) -> int:
        return int(self.f["xval"].attrs["n_frames"])

    @property
    def n_series(self) -> int:
        return int(self.f["xval"].attrs["n_series"])

    # ---- frames -------------------------------------------------------
    @_disk_guard
    def write_frame(self, *, step: int, time: float, strain: float, stage: int,
                    position: np.ndarray, velocity: np.ndarray, angular_velocity: np.ndarray,
                    bottom_shift, top_shift, bottom_velocity, top_velocity,
                    contacts: dict[str, np.ndarray],
                    window_pairs: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        """Append one frame. ``contacts`` has keys i, j, force (C,2), branch (C,2),
        active; normal_force and tangential_force are computed here from force and
        branch unless given. ``window_pairs`` = (i, j): the distinct body pairs
        that carried force at some engine step within the ``run.z_window``
        strain ending at this frame (stored with i < j, duplicates removed), or
        None when the window was not observed whole (compression, a restart
        inside it)."""
        f, col = self.f, self._col
        for name, val in (("position", position), ("velocity", velocity),
                          ("angular_velocity", angular_velocity)):
            col(f"particles/grains/{name}/step").append([step])
            col(f"particles/grains/{name}/time").append([time])
            col(f"particles/grains/{name}/value").append(np.asarray(val, np.float64)[None])
        col("frames/step").append([step])
        col("frames/time").append([time])
        col("frames/strain").append([strain])
        col("frames/stage").append([stage])
        col("frames/window_measured").append([0 if window_pairs is None else 1])
        for name, val in (("bottom_shift", bottom_shift), ("top_shift", top_shift),
                          ("bottom_velocity", bottom_velocity), ("top_velocity", top_velocity)):
            col(f"walls/{name}").append(np.asarray(val, np.float64).reshape(1, 2))
        c = contact_arrays(**contacts)
        for k, v in c.items():
            col(f"contacts/{k}").append(v)
        off = col("contacts/offset")
        off.append([int(off.last()) + len(c["i"])])
        wi, wj = _pair_set(window_pairs)
        col("window_contacts/i").append(wi)
        col("window_contacts/j").append(wj)
        woff = col("window_contacts/offset")
        woff.append([int(woff.last()) + len(wi)])
        _set_attr(f["xval"], "n_frames", self.n_frames + 1)
        f.flush()

    # ---- time series --------------------------------------------------
    @_disk_guard
    def write_series(self, step: np.ndarray, time: np.ndarray, flush: bool = True,
                     **columns: np.ndarray) -> None:
        """Append rows of time series (all columns the same length; the set of
        names is fixed by the first call); ``flush=False`` leaves the HDF5 flush to
        the next write that flushes."""
        step = np.atleast_1d(np.asarray(step, np.int64))
        ob = self.f["observables"]
        if self._series_names is None:
            for k, v in columns.items():
                v = np.asarray(v, np.float64)
                _extendable(ob, k, v.shape[1:])
            self._series_names = sorted(columns)
        if sorted(columns) != self._series_names:
            raise ValueError(f"series columns {sorted(columns)} != {self._series_names}")
        if len(step) == 0:
            return
        for k, v in columns.items():
            if np.shape(v)[0] != len(step):
                raise ValueError(f"series column {k}: {np.shape(v)[0]} rows for {len(step)} steps")
        self._col("observables/step").append(step)
        self._col("observables/time").append(np.atleast_1d(time))
        for k, v in columns.items():
            self._col(f"observables/{k}").append(np.asarray(v, np.float64))
        _set_attr(self.f["xval"], "n_series", self.n_series + len(step))
        if flush:
            self.f.flush()

    def table_rows(self, name: str) -> int:
        """Rows of the engine table ``/name`` (0 if it does not exist yet)."""
        return int(self.f[name].attrs["n_rows"]) if name in self.f else 0

    @_disk_guard
    def write_table(self, name: str, step: np.ndarray, time: np.ndarray,
                    units: dict[str, str] | None = None, **columns: np.ndarray) -> None:
        """Append rows to the engine table ``/name`` (step, time and columns of
        one length; the group, its column names and dtypes are fixed by the
        first call; ``units`` are stored as attributes then)."""
        step = np.atleast_1d(np.asarray(step, np.int64))
        if name not in self.f:
            g = self.f.create_group(name)
            g.attrs["n_rows"] = 0
            _extendable(g, "step", (), np.int64)
            _extendable(g, "time", (), unit="s")
            for k, v in columns.items():
                v = np.asarray(v)
                _extendable(g, k, v.shape[1:], v.dtype, unit=(units or {}).get(k))
        g = self.f[name]
        if sorted(columns) != sorted(k for k in g.keys() if k not in ("step", "time")):
            raise ValueError(f"/{name}: columns {sorted(columns)} differ from the table's")
        if len(step) == 0:
            return
        for k, v in columns.items():
            if np.shape(v)[0] != len(step):
                raise ValueError(f"/{name} column {k}: {np.shape(v)[0]} rows for {len(step)} steps")
        self._col(f"{name}/step").append(step)
        self._col(f"{name}/time").append(np.atleast_1d(time))
        for k, v in columns.items():
            self._col(f"{name}/{k}").append(v)
        _set_attr(g, "n_rows", int(g.attrs["n_rows"]) + len(step))
        self.f.flush()

    @_disk_guard
    def set_attrs(self, **attrs: Any) -> None:
        """Extra run information stored as JSON under /xval (e.g. h0, wall speed)."""
        for k, v in attrs.items():
            _set_attr(self.f["xval"], k, json.dumps(v))
        self.f.flush()

    @_disk_guard
    def finish(self) -> None:
        """Mark the file complete and close it."""
        _set_attr(self.f["xval"], "complete", True)
        self.f.flush()
        self.f.close()

    def close(self) -> None:
        """Close without marking complete (interrupted run)."""
        if self._failed:  # a write failed (disk full): closing would write again
            return
        if self.f.id.valid:
            self.f.flush()
            self.f.close()


def _pair_set(pairs) -> tuple[np.ndarray, np.ndarray]:
    """(i, j) as sorted distinct pairs with i < j (empty for None)."""
    if pairs is None:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    i, j = (np.asarray(a, np.int64).ravel() for a in pairs)
    if i.shape != j.shape:
        raise ValueError(f"window pairs: {i.size} i for {j.size} j")
    if np.any(i == j):
        raise ValueError("window pairs: a body paired with itself")
    lo, hi = np.minimum(i, j), np.maximum(i, j)
    key = np.unique(lo * (int(hi.max(initial=0)) + 1) + hi) if lo.size else np.zeros(0, np.int64)
    m = int(hi.max(initial=0)) + 1
    return key // m, key % m


def contact_arrays(i, j, force, branch, active, normal_force=None,
                   tangential_force=None) -> dict[str, np.ndarray]:
    """Normalise a frame's contact arrays (computing f_n, f_t from force and branch)."""
    i = np.asarray(i, np.int64).reshape(-1)
    j = np.asarray(j, np.int64).reshape(-1)
    force = np.asarray(force, np.float64).reshape(-1, 2)
    branch = np.asarray(branch, np.float64).reshape(-1, 2)
    active = np.asarray(active).astype(np.int8).reshape(-1)
    if normal_force is None or tangential_force is None:
        lb = np.hypot(branch[:, 0], branch[:, 1])
        lb = np.where(lb > 0, lb, 1.0)
        n = branch / lb[:, None]
        normal_force = force[:, 0] * n[:, 0] + force[:, 1] * n[:, 1]
        tangential_force = -force[:, 0] * n[:, 1] + force[:, 1] * n[:, 0]
    return {"i": i, "j": j, "force": force, "branch": branch, "active": active,
            "normal_force": np.asarray(normal_force, np.float64).reshape(-1),
            "tangential_force": np.asarray(tangential_force, np.float64).reshape(-1)}


# --------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------

@dataclass(frozen=True)
class Frame:
    """One stored frame. Body positions cover grains then wall disks."""
    index: int
    step: int
    time: float
    strain: float
    stage: int
    position: np.ndarray          # (N, 2) grains
    velocity: np.ndarray          # (N, 2)
    angular_velocity: np.ndarray  # (N,)
    bottom_shift: np.ndarray      # (2,)
    top_shift: np.ndarray         # (2,)
    bottom_velocity: np.ndarray   # (2,)
    top_velocity: np.ndarray      # (2,)
    wall_position: np.ndarray     # (n_b + n_t, 2) wall-disk centres
    contacts: dict[str, np.ndarray]
    window_pairs: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def h(self) -> float:
        """Distance between the first rows' centre lines [m]."""
        return float(self._h)

    _h: float = 0.0


class Trajectory:
    """Read access to a trajectory file (use :func:`open_trajectory`)."""

    def __init__(self, path: str | Path, allow_incomplete: bool = False):
        self.path = Path(path)
        try:
            self.f = h5py.File(self.path, "r")
        except (OSError, FileNotFoundError) as e:
            raise TrajectoryError(f"{self.path}: cannot open as HDF5 ({e})") from None
        if "xval" not in self.f:
            self.f.close()
            raise TrajectoryError(f"{self.path}: not an xval trajectory (no /xval group)")
        x = self.f["xval"].attrs
        if int(x["schema_version"]) != SCHEMA_VERSION:
            self.f.close()
            raise TrajectoryError(f"{self.path}: schema version {x['schema_version']}, "
                                  f"this reader knows {SCHEMA_VERSION}")
        self.complete = bool(x["complete"])
        if not self.complete and not allow_incomplete:
            self.f.close()
            raise TrajectoryError(f"{self.path}: trajectory is marked incomplete (interrupted run); "
                                  "pass allow_incomplete=True to read its complete frames")
        s = self.f["sample"]
        self.length = float(s.attrs["length"])
        self.n_grains = int(s.attrs["n_grains"])
        self.n_bottom = int(s.attrs["n_bottom"])
        self.n_top = int(s.attrs["n_top"])
        self.wall_radius = float(s.attrs["wall_radius"])
        self.radius = s["radius"][()]            # every body
        self.kind = s["kind"][()]
        self.wall_reference = s["wall_reference"][()]
        self.n_frames = int(x["n_frames"])
        self.n_series = int(x["n_series"])
        self.engine = str(x["engine"])
        self.scene_hash = str(x["scene_hash"])
        self.engine_hash = str(x["engine_hash"])
        self.versions = json.loads(x["versions"])
        self.derived = json.loads(x["derived"])
        fr = self.f["frames"]
        self.step = fr["step"][: self.n_frames]
        self.time = fr["time"][: self.n_frames]
        self.strain = fr["strain"][: self.n_frames]
        self.stage = fr["stage"][: self.n_frames]
        self._offset = self.f["contacts/offset"][: self.n_frames + 1]
        if "window_contacts" in self.f and "window_measured" in fr:
            self.window_strain = float(self.f["window_contacts"].attrs["window_strain"])
            self.window_measured = fr["window_measured"][: self.n_frames].astype(bool)
            self._woffset = self.f["window_contacts/offset"][: self.n_frames + 1]
        else:                                   # written before the window record existed
            self.window_strain = float("nan")
            self.window_measured = np.zeros(self.n_frames, bool)
            self._woffset = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        if self.f.id.valid:
            self.f.close()

    def __len__(self):
        return self.n_frames

    @property
    def scene_toml(self) -> str:
        return str(self.f["xval"].attrs["scene_toml"])

    def scene(self):
        from .scene import scene_from_toml
        return scene_from_toml(self.scene_toml)

    def attr(self, name: str, default=None):
        a = self.f["xval"].attrs
        return json.loads(a[name]) if name in a else default

    def frame(self, k: int) -> Frame:
        if not -self.n_frames <= k < self.n_frames:
            raise IndexError(k)
        k %= self.n_frames
        g = self.f["particles/grains"]
        w = self.f["walls"]
        bs, ts = w["bottom_shift"][k], w["top_shift"][k]
        nb = self.n_bottom
        wall = self.wall_reference.copy()
        wall[:nb] += bs
        wall[nb:] += ts
        lo, hi = int(self._offset[k]), int(self._offset[k + 1])
        ct = self.f["contacts"]
        contacts = {name: ct[name][lo:hi] for name in
                    ("i", "j", "force", "normal_force", "tangential_force", "branch", "active")}
        h0 = float(self.wall_reference[nb, 1] - self.wall_reference[0, 1]) if self.n_top else 0.0
        window = None
        if self.window_measured[k]:
            wlo, whi = int(self._woffset[k]), int(self._woffset[k + 1])
            wc = self.f["window_contacts"]
            window = (wc["i"][wlo:whi], wc["j"][wlo:whi])
        return Frame(index=k, step=int(self.step[k]), time=float(self.time[k]),
                     strain=float(self.strain[k]), stage=int(self.stage[k]),
                     position=g["position/value"][k], velocity=g["velocity/value"][k],
                     angular_velocity=g["angular_velocity/value"][k],
                     bottom_shift=bs, top_shift=ts,
                     bottom_velocity=w["bottom_velocity"][k], top_velocity=w["top_velocity"][k],
                     wall_position=wall, contacts=contacts, window_pairs=window,
                     _h=h0 + float(ts[1] - bs[1]))

    def frames(self, stage: int | None = None):
        for k in range(self.n_frames):
            if stage is None or self.stage[k] == stage:
                yield self.frame(k)

    def series(self) -> dict[str, np.ndarray]:
        """All time series, trimmed to the complete rows."""
        ob = self.f["observables"]
        return {k: ob[k][: self.n_series] for k in ob.keys()}

    def profiles(self) -> dict[str, np.ndarray]:
        return {k: self.f["profiles"][k][()] for k in self.f["profiles"].keys()}

    def table(self, name: str) -> dict[str, np.ndarray]:
        """An engine table written by :meth:`TrajectoryWriter.write_table`
        (e.g. ``"solver_steps"``), trimmed to its complete rows."""
        if name not in self.f or "n_rows" not in self.f[name].attrs:
            raise TrajectoryError(f"{self.path}: no table /{name}")
        g = self.f[name]
        n = int(g.attrs["n_rows"])
        return {k: g[k][:n] for k in g.keys()}


def _short(e: BaseException) -> str:
    """h5py's error text without HDF5's error stack (its first line)."""
    return " ".join(str(e).split("\n")[0].split())[:300]


def _damage(e: BaseException) -> str:
    """'corrupted' when HDF5 says a checksum failed, else 'damaged'."""
    t = str(e).lower()
    return "corrupted" if ("checksum" in t or "filter returned failure" in t
                           or "fletcher" in t) else "damaged"


#: rows read at a time when verifying a large dataset (bounded memory) [bytes]
_VERIFY_BLOCK = 1 << 26


def _verify_open(f: h5py.File, path, then: str) -> str:
    """Read every object, attribute and (checksummed) dataset of the open file ``f``;
    HDF5 checks the checksums on the way. Returns "verified" when every dataset with data
    carries fletcher32 (a file of this format), "unverified" when some do not (a file
    written before the checksums: nothing to check them against).

    Raises:
        TrajectoryError: ``PATH: corrupted (where: why); THEN`` where a read fails.
    """
    where = ["/"]
    plain = []

    def visit(name, obj):
        where[0] = "/" + name
        for _ in obj.attrs.items():
            pass
        if not isinstance(obj, h5py.Dataset) or obj.size == 0:
            return
        if not obj.fletcher32:
            plain.append(name)
            return
        if obj.ndim == 0:
            obj[()]
            return
        row = max(1, obj.dtype.itemsize * int(np.prod(obj.shape[1:], dtype=np.int64)))
        step = max(1, _VERIFY_BLOCK // row)
        if obj.chunks:  # whole chunks per read
            step = max(obj.chunks[0], step - step % obj.chunks[0])
        for a in range(0, obj.shape[0], step):
            obj[a:a + step]

    try:
        visit("", f)
        f.visititems(visit)
    except (OSError, KeyError, ValueError, RuntimeError, TypeError, UnicodeDecodeError) as e:
        raise TrajectoryError(f"{path}: {_damage(e)} (reading {where[0]}: {_short(e)}); {then}") from None
    return "unverified" if plain else "verified"


def verify_trajectory(path: str | Path, then: str = "--force reruns it") -> str:
    """Verify a trajectory file whole (every chunk's checksum and every metadata block's).

    Returns:
        str: "verified", or "unverified" for a file written before the checksums (it
        loads as before; nothing to check it against).

    Raises:
        TrajectoryError: the file cannot be opened, or a read fails (``corrupted`` when a
            checksum does): one line ending in ``then``.
    """
    try:
        f = h5py.File(path, "r")
    except (OSError, FileNotFoundError) as e:
        raise TrajectoryError(f"{path}: cannot open as HDF5 ({_short(e)}); {then}") from None
    try:
        return _verify_open(f, path, then)
    finally:
        try:
            f.close()
        except Exception:
            pass


def open_trajectory(path: str | Path, allow_incomplete: bool = False) -> Trajectory:
    """Open a trajectory for reading; refuses an incomplete file unless asked."""
    return Trajectory(path, allow_incomplete=allow_incomplete)


def write_profiles(path: str | Path, profiles: dict[str, np.ndarray],
                   attrs: dict[str, Any] | None = None) -> None:
    """Store steady-state profiles under /profiles (replacing any there); a full disk
    raises :class:`DiskFull` (the file is left alone afterwards)."""
    f = h5py.File(path, "r+", libver=_libver_of(path))
    keep: list = [f]  # every h5py object made: kept alive if a write fails (no teardown writes)
    try:
        _write_profiles(f, profiles, attrs, keep)
    except (OSError, RuntimeError) as e:
        if isinstance(e, DiskFull) or not is_disk_full(e):
            f.close()
            raise
        _FAILED_FILES.append(keep)
        raise DiskFull(errno.ENOSPC, f"{path}: write failed (profiles; disk full)") from None
    f.close()


def _write_profiles(f, profiles, attrs, keep: list) -> None:
    p = f["profiles"]
    keep.append(p)
    for k in list(p.keys()):
        del p[k]
    for k, v in profiles.items():
        keep.append(_fixed(p, k, np.asarray(v, np.float64)))
    for k, v in (attrs or {}).items():
        p.attrs[k] = json.dumps(v)
    f.flush()
