"""The compression store: one compressed packing per sample, pressure, compression
settings and engine physics, shared by every run that would compress alike.

A run's compression depends on the sample (seed, particles, walls, geometry),
the compaction load and its cap, the settle rule and the engine's physics during
compression, not on the run length or the output schedule of the shear, and
on the inertial number only through the settle rule's KE scale (the shear
flow's at the run's I_e), which ``compression.settle_inertial_number`` fixes:
with it the inertial numbers of a sweep share one compression, as reruns and
the engine-setting points of one seed always do. The first run compresses and
stores its end state; the others start their shear from it. A stored compression is the engine's state at the
end of compression *plus the trajectory written up to then* (its compression
series, solver record and frames), so a run started from it writes the same
trajectory, bit for bit, as a run that compressed itself (timings aside).

What decides a compression (:func:`key_inputs`) is hashed into its key; any
change (a compression setting, kappa, restitution, inertia, dt, the tolerance,
the solver, run.series_every, the engine's or the libraries' versions, the
engine's or the core's source code)
gives another key, hence a fresh compression. The inputs are stored with the
entry (``manifest.json``) so that a key can be explained.

Location: the directory given by ``xval run --compression-cache DIR``, else
the environment variable ``XVAL_COMPRESSION_CACHE`` (``off`` disables the
store), else the per-user cache ``$XDG_CACHE_HOME/xval/compressed`` (default
``~/.cache/xval/compressed``) (:func:`resolve_cache_dir`). Engines called as a
library use the store only when ``RunOptions.compression_cache`` names it.

Layout of the store::

    ROOT/<key>/manifest.json   format, key, the key's inputs, engine, facts, sha256 of each file
    ROOT/<key>/<files>         the engine's payload (NSCD: state.npz, meta.json, trajectory.h5;
                               MD: the restart file, state.json, forces.npz, trajectory.h5)
    ROOT/<key>.lock            flock: held while one run compresses that key
    ROOT/.tmp-*/               entries being written (renamed into place when complete)

Concurrency: a run that finds no entry takes the key's lock (``fcntl.flock``)
before compressing, looks again under the lock and releases it once the entry
is stored, so a second run of the same key waits for the first one's packing
instead of compressing again. An entry is written into a temporary directory
beside the others and renamed into place whole (``os.rename`` of a directory,
atomic), its manifest written last, so a reader sees a complete entry or none.
Corruption: every file's sha256 is checked against the manifest when an entry
is opened; an entry that fails (missing file, other hash, unreadable or foreign
manifest) is refused: moved aside (``ROOT/.refused-*``, for inspection) and
rebuilt by the run that found it.
"""
from __future__ import annotations

import contextlib
import fcntl
import functools
import hashlib
import json
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

__all__ = ["STORE_FORMAT", "ENV_CACHE", "OFF", "default_cache_dir", "resolve_cache_dir",
           "key_inputs", "compression_key", "compression_group", "Entry", "CompressionStore", "open_store",
           "restamp_trajectory", "StoreError", "SHARED_FILE", "shared_packing", "load_shared_sample",
           "max_time_record"]

#: the payload layout's version (part of every key)
STORE_FORMAT = 1
#: environment variable naming the store directory ("off": no store)
ENV_CACHE = "XVAL_COMPRESSION_CACHE"
#: the value that disables the store
OFF = "off"
MANIFEST = "manifest.json"


from .hdf5_flags import HDF5FlagsError, clear_hdf5_open_flags  # noqa: E402,F401 (re-exported)


class StoreError(RuntimeError):
    """A store entry that cannot be used (the caller rebuilds it)."""


def default_cache_dir() -> Path:
    """The per-user store: ``$XDG_CACHE_HOME/xval/compressed`` (``~/.cache/...``)."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "xval" / "compressed"


def resolve_cache_dir(option: str | None) -> str | None:
    """The store directory of an ``xval run``: ``option`` (``--compression-cache``)
    if given, else ``$XVAL_COMPRESSION_CACHE``, else :func:`default_cache_dir`;
    None when the value is ``off``."""
    v = option if option is not None else os.environ.get(ENV_CACHE)
    if v is None or v == "":
        v = str(default_cache_dir())
    return None if v.strip().lower() == OFF else str(Path(v).expanduser())


#: the source a compression depends on besides its engine's package: the sample, the
#: settle rule, the trajectory writer and this store (paths relative to the tree's root)
CORE_SOURCES = ("xval/sample.py", "xval/settle.py", "xval/trajectory.py", "xval/scene.py",
                "xval/compression_store.py", "xval/units.py")


@functools.lru_cache(maxsize=None)
def source_hash(*packages: str) -> str:
    """sha256 (16 hex digits) of the Python source of ``packages`` (directories
    relative to the tree's root, searched recursively) and :data:`CORE_SOURCES`:
    part of every key, so that a changed engine (a version string need not change
    with the code) compresses afresh instead of reusing another code's packing."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    files = [root / f for f in CORE_SOURCES]
    for pkg in packages:
        files += sorted((root / pkg).rglob("*.py"))
    for f in files:
        if f.is_file():
            h.update(str(f.relative_to(root)).encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:16]


def key_inputs(scene, engine: str, physics: dict[str, Any], versions: dict[str, Any]) -> dict:
    """Everything that decides the compressed state of ``scene`` in ``engine``.

    The sample (seed, particles, walls, geometry), the compression section, the
    load (loading.pressure, the default compaction stress, and gravity, not the
    shear rate), run.series_every (the compression's series rows) and the
    engine's own compression physics ``physics`` (NSCD: its [nscd] settings and
    kernel parameters; MD: the contact mapping, timings, ranks) with the
    ``versions`` of the engine and its libraries, and the hash of the engine's and
    the core's source (:func:`source_hash`).
    """
    d = scene.to_dict()
    load = d["loading"]
    if engine == "nscd":       # NSCD compresses its sample whatever compression.shared says
        d["compression"].pop("shared", None)
    return {
        "format": STORE_FORMAT, "engine": engine,
        "source": source_hash("nscd" if engine == "nscd" else "md_reference"),
        "seed": d["scene"]["seed"], "particles": d["particles"], "walls": d["walls"],
        "geometry": d["geometry"], "compression": d["compression"],
        "loading": {"pressure": load["pressure"], "gravity": load["gravity"]},
        "series_every": d["run"]["series_every"],
        # the settle rule's velocity scale: the run's I_e unless
        # compression.settle_inertial_number fixes it (then shared across I_e)
        "settle_speed_coefficient": _settle_speed_coefficient(scene),
        "physics": physics, "versions": versions,
    }


#: engine settings that act in the shear stage only (not part of a compression group)
SHEAR_ONLY = {"nscd": ("checkpoint_every", "cap_fraction_limit"), "md": ()}


def compression_group(scene, engine: str, mpi: int = 1) -> str:
    """A cheap stand-in for the key, without the engine (for cost estimates such as
    ``xval sweep --dry-run``): runs of one group share one compression. The same
    inputs as :func:`key_inputs` with the engine's scene section (less its
    shear-only keys) and the MD ranks as physics, no versions."""
    sec = "nscd" if engine == "nscd" else "md"
    d = scene.to_dict()[sec]
    phys = {sec: {k: v for k, v in d.items() if k not in SHEAR_ONLY[sec]},
            "ranks": 1 if engine == "nscd" else int(mpi)}
    return compression_key(key_inputs(scene, engine, phys, {}))


def _settle_speed_coefficient(scene) -> float:
    from .settle import settle_speed_coefficient
    return settle_speed_coefficient(scene)


def compression_key(inputs: dict) -> str:
    """sha256 (24 hex digits) of the key inputs' canonical JSON."""
    text = json.dumps(inputs, sort_keys=True, separators=(",", ":"), default=repr)
    return hashlib.sha256(text.encode()).hexdigest()[:24]


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


@dataclass(frozen=True)
class Entry:
    """A verified store entry.

    Attributes:
        key (str): its key.
        path (Path): its directory.
        manifest (dict): format, key, inputs, engine, facts, files.
    """
    key: str
    path: Path
    manifest: dict

    @property
    def facts(self) -> dict:
        """What the compressing run recorded (steps, h0, settled, its time, ...)."""
        return dict(self.manifest.get("facts", {}))

    def file(self, name: str) -> Path:
        return self.path / name


class CompressionStore:
    """The store rooted at ``root`` (created on first use)."""

    def __init__(self, root: str | Path):
        self.root = Path(root)

    def _ensure(self) -> None:
        try:
            self.root.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise StoreError(f"compression store {self.root}: cannot create ({e})") from None

    @contextlib.contextmanager
    def lock(self, key: str) -> Iterator[None]:
        """Hold the key's lock (blocking; released on exit, also when the process dies)."""
        self._ensure()
        fh = open(self.root / f"{key}.lock", "a")
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX)
            yield
        finally:
            fcntl.flock(fh.fileno(), fcntl.LOCK_UN)
            fh.close()

    def verify(self, key: str) -> Entry:
        """The entry of ``key``, its files checked against the manifest.

        Raises:
            FileNotFoundError: no entry.
            StoreError: the entry is corrupt (reason in the message).
        """
        path = self.root / key
        if not path.is_dir():
            raise FileNotFoundError(path)
        try:
            man = json.loads((path / MANIFEST).read_text())
        except (OSError, ValueError) as e:
            raise StoreError(f"unreadable manifest ({type(e).__name__})") from None
        if not isinstance(man, dict) or man.get("key") != key or man.get("format") != STORE_FORMAT:
            raise StoreError("manifest of another key or format")
        if compression_key(man.get("inputs", {})) != key:
            raise StoreError("manifest inputs do not hash to the key")
        files = man.get("files")
        if not isinstance(files, dict) or not files:
            raise StoreError("manifest lists no files")
        for name, digest in files.items():
            f = path / name
            if not f.is_file():
                raise StoreError(f"{name} missing")
            if _sha256(f) != digest:
                raise StoreError(f"{name} does not match its sha256")
        return Entry(key, path, man)

    def get(self, key: str) -> tuple[Entry | None, str | None]:
        """(entry, None) when ``key`` holds a sound entry; (None, reason) when it
        held a corrupt one, now moved aside; (None, None) when there is none."""
        try:
            return self.verify(key), None
        except FileNotFoundError:
            return None, None
        except StoreError as e:
            self._refuse(key)
            return None, str(e)

    def _refuse(self, key: str) -> None:
        src = self.root / key
        dst = self.root / f".refused-{key}-{os.getpid()}-{time.time_ns()}"
        try:
            os.rename(src, dst)
        except OSError:
            shutil.rmtree(src, ignore_errors=True)

    def put(self, key: str, inputs: dict, engine: str, files: dict[str, Path],
            facts: dict[str, Any]) -> Entry:
        """Store ``files`` (name -> path, copied) under ``key``; returns the entry.

        Written into ``ROOT/.tmp-*`` (files, then the manifest with their sha256)
        and renamed into place; when another writer got there first with a sound
        entry, that one is kept (both hold the same state)."""
        self._ensure()
        tmp = self.root / f".tmp-{key}-{os.getpid()}-{time.time_ns()}"
        tmp.mkdir()
        try:
            digests = {}
            for name, src in files.items():
                dst = tmp / name
                shutil.copyfile(src, dst)
                if name.endswith(".h5"):
                    try:
                        clear_hdf5_open_flags(dst)
                    except HDF5FlagsError as e:
                        raise StoreError(str(e)) from None
                digests[name] = _sha256(dst)
            man = {"format": STORE_FORMAT, "key": key, "engine": engine, "inputs": inputs,
                   "facts": facts, "files": digests, "created": time.strftime(
                       "%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
            from .engine_api import json_text
            (tmp / MANIFEST).write_text(json_text(man))
            for f in tmp.iterdir():
                with open(f, "rb") as fh:
                    os.fsync(fh.fileno())
            final = self.root / key
            if final.exists():
                entry, _ = self.get(key)      # a sound entry stays; a corrupt one is moved aside
                if entry is not None:
                    shutil.rmtree(tmp, ignore_errors=True)
                    return entry
            os.rename(tmp, final)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        return self.verify(key)


def open_store(root: str | None) -> CompressionStore | None:
    """The store at ``root`` (RunOptions.compression_cache), or None for no store."""
    return None if not root else CompressionStore(root)


def restamp_trajectory(path: Path, scene, sample, engine: str, versions: dict) -> None:
    """Give a trajectory copied from the store this run's header: every attribute
    :meth:`xval.trajectory.TrajectoryWriter.create` derives from the scene, the
    engine and the versions (scene TOML and hashes, derived values, the window
    strain, the creator), taken from a header written by ``create`` itself; the
    data (the compression's rows and frames) and the counters stay."""
    from .trajectory import TrajectoryWriter
    import h5py
    path = Path(path)
    hdr = path.with_name(path.name + ".header.tmp")
    TrajectoryWriter.create(hdr, scene, sample, engine=engine, versions=versions).close()
    keep = {"n_frames", "n_series", "complete"}
    try:
        with h5py.File(hdr, "r") as src, h5py.File(path, "r+") as dst:
            def copy(name, obj):
                if name in dst:
                    for k, v in obj.attrs.items():
                        if name == "xval" and k in keep:
                            continue
                        dst[name].attrs[k] = v
            src.visititems(copy)
            dst.flush()
    finally:
        hdr.unlink(missing_ok=True)


# --------------------------------------------------------------------------
# the run record of compression.max_time
# --------------------------------------------------------------------------

def max_time_record(scene) -> dict:
    """What a run records of its compression limit (summary.json's compression
    block): the value used, whether it was derived (compression.max_time not
    given) and what it was derived from."""
    c = scene.compression
    rec = {"max_time_s": scene.compression_max_time, "max_time_derived": c.max_time is None}
    if c.max_time is None:
        rec["max_time_travel_s"] = scene.compression_travel_time()
    return rec


# --------------------------------------------------------------------------
# a shared start across engines (compression.shared = "nscd")
# --------------------------------------------------------------------------

#: the run directory's file holding the shared start (the sample an MD run starts from)
SHARED_FILE = "shared_start.npz"
#: the NSCD run that gives the packing: shear this short after the compression [-]
_SHARED_SHEAR = ("run.strain=0.005", "run.output_every=0.005", "run.z_window=0.005",
                 "run.z_window_every=1")


def shared_packing(scene, sample, cache: str | None, out_dir: str | Path) -> dict:
    """NSCD's compressed packing of ``scene`` as the start of another engine's run
    (compression.shared = "nscd"), written to ``out_dir/SHARED_FILE``; returns the
    run record (summary.json's compression block gets it as ``shared``).

    The packing is the NSCD run's own: NSCD runs the scene (its compression,
    reused from the store ``cache`` when stored there, as an NSCD run of this
    sample would; then a shear of 0.005 to write the shear's first frame) in a
    temporary directory; its first shear frame (strain 0, the state at the end
    of compression) gives the grains' positions and the walls' shifts. The
    other engine starts from it at rest: the grains at NSCD's positions, the
    wall rows where NSCD's compression left them (h0), and relaxes it to its own
    contact law by its ordinary compression stage (the load, the speed cap and
    the settle rule), whose steps are the relaxation's length.
    """
    import tempfile
    import numpy as np
    from .engine_api import RunOptions
    from .engines import engine_module
    sim = engine_module("nscd")  # the core reaches an engine only through the registry
    from .trajectory import STAGE_SHEAR, open_trajectory
    t0 = time.perf_counter()
    sc = scene.replace(**{k: _literal(v) for k, v in (o.split("=", 1) for o in _SHARED_SHEAR)})
    with tempfile.TemporaryDirectory(prefix="xval-shared-") as tmp:
        res = sim.run(sc, Path(tmp), RunOptions(quiet=True, compression_cache=cache))
        with open_trajectory(Path(tmp) / "trajectory.h5") as tr:
            f = tr.frame(0)
            settled = bool(tr.attr("compression_settled", True))
    if f.stage != STAGE_SHEAR or f.strain != 0.0:
        raise StoreError("shared start: the NSCD run's first frame is not the shear's start")
    pos = np.array(f.position, np.float64)
    pos[:, 0] = np.mod(pos[:, 0], sample.length)
    bottom = np.asarray(sample.bottom_wall, np.float64) + np.asarray(f.bottom_shift, np.float64)
    top = np.asarray(sample.top_wall, np.float64) + np.asarray(f.top_shift, np.float64)
    height = float(sample.height + f.top_shift[1] - f.bottom_shift[1])
    out = Path(out_dir) / SHARED_FILE
    tmp_out = out.with_name(out.name + ".tmp.npz")
    np.savez(tmp_out, position=pos, bottom_wall=bottom, top_wall=top, height=np.float64(height))
    os.replace(tmp_out, out)
    h = hashlib.sha256()
    for a in (pos, bottom, top, np.float64(height)):
        h.update(np.ascontiguousarray(a).tobytes())
    comp = dict(res.compression or {})
    return {"from": "nscd", "digest": h.hexdigest()[:24], "h0": height,
            "nscd_compression_steps": int(res.solver.get("compression_steps", -1)),
            "nscd_settled": settled,
            "nscd_key": comp.get("key"), "nscd_reused": comp.get("reused"),
            "nscd_wall_s": time.perf_counter() - t0}


def _literal(v: str):
    import tomllib
    return tomllib.loads(f"v = {v}")["v"]


def load_shared_sample(sample, path: str | Path):
    """``sample`` with the shared start of ``path`` (:data:`SHARED_FILE`): the
    grains' positions, the wall rows and the gap of the packing."""
    import dataclasses
    import numpy as np
    with np.load(path) as z:
        return dataclasses.replace(sample, position=z["position"], bottom_wall=z["bottom_wall"],
                                   top_wall=z["top_wall"], height=float(z["height"]))
