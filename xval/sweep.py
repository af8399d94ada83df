"""``xval sweep``: families of runs, on a local process pool or a Dask cluster, resumable.

Orchestration only: every run is an ordinary ``xval run`` in its own process
(``python -m xval.cli run ...``), so a job owns its numba threads or MPI ranks,
stops cleanly on SIGINT and continues with ``--resume``. No engine is imported
here (the up-front validation calls :func:`xval.runner.check_engine`, which does).

Sweep file (TOML; paths relative to the file)::

    [sweep]
    name = "mu_of_I"                  # optional label [file stem]
    base = "../default_quick.toml"    # the base scene, or inline [base.<section>] tables
    engines = ["nscd", "lammps"]
    replicas = 2                      # seeds base_seed + 0, 1, ... (or seeds = [3, 8])
    set = ["run.strain=0.5"]          # optional overrides of the base (as --set)

    [engine.lammps]
    mpi = 2                           # MPI ranks of each lammps job (xval run --mpi)

    [[axis]]
    key = "loading.inertial_number"   # any dotted scene key but scene.name / scene.seed
    values = [0.005, 0.02]

    [[axis]]
    key = "md.stiffness"              # engine-only axis: [md] keys reach the MD engines,
    values = [1e3, 1e4]               # [nscd] keys NSCD; the physics hash is unchanged

Axes combine as a product; axes sharing ``zip = "group"`` are zipped (equal
lengths) and the group enters the product as one factor.

Layout of DIR::

    DIR/<engine>/<point>/seed<k>/     an ordinary run directory (xval run --resume works)
    DIR/jobs/<engine>/<point>/seed<k>.toml|.log   the run's input scene, its output log
    DIR/sweep.partial.json            the index while a sweep runs / after an interruption
    DIR/sweep.json                    the index, written last (atomic) once every run was tried
    DIR/summaries.csv                 one row per run: settings, status, the summary's scalars
    DIR/sweep.toml                    the sweep file as given
    DIR/.sweep/                       lock and stop files

``sweep.json`` exists only after a sweep invocation tried every run:
``complete`` is true when every run is done, false when some failed (listed
in ``failed``). While running, or after Ctrl-C, the index is
``sweep.partial.json`` (``complete: false``) and there is no ``sweep.json``.
"""
from __future__ import annotations

import csv
import fcntl
import hashlib
import io
import itertools
import json
import math
import os
import queue
import re
import shlex
import shutil
import signal
import statistics
import subprocess
import sys
import threading
import time
import tomllib
import uuid
from collections import deque
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from .engines import MD_ENGINES, NAMES
from .runner import EXIT_OK, BadInput, NotAvailable, check_engine
from .engine_api import RunOptions, atomic_write_text
from .scene import (Scene, SceneError, _merge_overrides, _toml_value, parameter_docs, read_toml_file,
                    scene_from_dict)

__all__ = ["SweepError", "load_sweep", "Sweep", "RunSpec", "run_sweep", "run_job", "estimate_cost", "INDEX",
           "PARTIAL_INDEX", "TABLE", "MD_ENGINES"]

INDEX = "sweep.json"
PARTIAL_INDEX = "sweep.partial.json"
TABLE = "summaries.csv"
FORMAT = "xval-sweep/1"
#: keys no axis may vary (the name labels every run; seeds come from the replicas)
FORBIDDEN_AXIS_KEYS = ("scene.name", "scene.seed")
#: seconds a stopped job gets to checkpoint and exit after SIGINT before SIGKILL [s]
STOP_GRACE_S = 120.0

#: default cost model per engine (dry-run and ETA until runs of this DIR refine it):
#: start [s] (interpreter, imports, sample, summary), compression [s per disk],
#: shear [s per disk per second of simulated shear]. Measured on this 2-core machine
#: on 60-300-disk scenes (benchmarks/bench_sweep.py; benchmarks/results/bench_sweep.json).
DEFAULT_RATES = {
    "nscd": {"start_s": 1.7, "compression_s_per_disk": 0.012, "shear_s_per_disk_per_s": 0.055},
    "lammps": {"start_s": 4.0, "compression_s_per_disk": 0.17, "shear_s_per_disk_per_s": 0.24},
    "liggghts": {"start_s": 4.0, "compression_s_per_disk": 0.17, "shear_s_per_disk_per_s": 0.24},
}

_TOP_KEYS = {"sweep", "base", "engine", "axis"}
_SWEEP_KEYS = {"name", "base", "engines", "replicas", "seeds", "set"}
_ENGINE_KEYS = {"mpi"}
_AXIS_KEYS = {"key", "values", "zip"}


class SweepError(SceneError):
    """A sweep that cannot be run: one line naming the file, key and reason (exit 2).

    A SceneError, so that every caller maps it to exit 2 as it does a bad scene."""


def _bad(msg: str) -> SweepError:
    return SweepError(msg)


# --------------------------------------------------------------------------
# the sweep definition
# --------------------------------------------------------------------------

@dataclass(frozen=True)
class Axis:
    """One ``[[axis]]``: a dotted scene key and its values."""
    key: str
    values: tuple
    zip: str | None = None

    @property
    def section(self) -> str:
        return self.key.split(".")[0]

    def applies_to(self, engine: str) -> bool:
        """[nscd] keys reach only nscd, [md] keys only the MD engines, the rest every engine."""
        if self.section == "nscd":
            return engine == "nscd"
        if self.section == "md":
            return engine in MD_ENGINES
        return True


@dataclass
class RunSpec:
    """One planned run: where it goes, its scene and hashes, and its state."""
    engine: str
    point: str
    replica: str
    seed: int
    settings: dict[str, Any]
    scene: Scene
    mpi: int
    cores: int
    state: dict[str, Any] = field(default_factory=dict)

    @property
    def id(self) -> str:
        return f"{self.engine}/{self.point}/{self.replica}"

    def hashes(self) -> dict[str, str]:
        s = self.scene
        return {"scene_hash": s.scene_hash(), "sample_hash": s.sample_hash(),
                "physics_hash": s.physics_hash(), "engine_hash": s.engine_hash(self.engine)}


@dataclass
class Sweep:
    """A validated sweep file: the runs it plans, and its fingerprint."""
    path: Path
    name: str
    text: str
    base: dict
    engines: list[str]
    engine_options: dict[str, dict]
    axes: list[Axis]
    seeds: list[int]
    runs: list[RunSpec]
    fingerprint: str


def _read_sweep_toml(path: Path) -> tuple[str, dict]:
    return read_toml_file(path, "sweep file", SweepError)


def _scalar(v) -> bool:
    return isinstance(v, (bool, int, float, str))


def _apply(data: dict, pairs: list[tuple[str, Any]]) -> dict:
    """``data`` with dotted-key values applied as ``--set`` would (either/or pairs kept consistent)."""
    return _merge_overrides(data, [f"{k}={_toml_value(v)}" for k, v in pairs])


def load_sweep(path: str | Path, overrides: list[str] = (), workers: int | None = None) -> Sweep:
    """Read and validate a sweep file and plan every run; nothing is written.

    Args:
        path: the sweep file (TOML).
        overrides: ``--set KEY=VALUE`` items applied to the base scene (before the axes).
        workers: cores of the local pool [-]; a job needing more is refused (None: no check).

    Returns:
        Sweep: the plan.

    Raises:
        SweepError: one line naming the file, key and reason (exit 2).
        xval.runner.NotAvailable: an engine of the sweep is not installed (exit 3).
    """
    path = Path(path)
    where = str(path)
    text, doc = _read_sweep_toml(path)
    for k in doc:
        if k not in _TOP_KEYS:
            raise _bad(f"{where}: unknown table or key {k!r} (known: {', '.join(sorted(_TOP_KEYS))})")
    sw = doc.get("sweep")
    if not isinstance(sw, dict):
        raise _bad(f"{where}: missing [sweep] table")
    for k in sw:
        if k not in _SWEEP_KEYS:
            raise _bad(f"{where}: sweep.{k}: unknown key (known: {', '.join(sorted(_SWEEP_KEYS))})")
    name = sw.get("name", path.stem)
    if not isinstance(name, str) or not name:
        raise _bad(f"{where}: sweep.name: expected a non-empty string")

    # ---- engines ------------------------------------------------------------
    engines = sw.get("engines")
    if not isinstance(engines, list) or not engines or not all(isinstance(e, str) for e in engines):
        raise _bad(f"{where}: sweep.engines: expected a non-empty list of engine names")
    for e in engines:
        if e not in NAMES:
            raise _bad(f"{where}: sweep.engines: unknown engine {e!r} (known: {', '.join(NAMES)})")
    if len(set(engines)) != len(engines):
        raise _bad(f"{where}: sweep.engines: an engine is listed twice")
    eopts_raw = doc.get("engine", {})
    if not isinstance(eopts_raw, dict):
        raise _bad(f"{where}: engine: expected tables [engine.<name>]")
    engine_options = {e: {"mpi": 1} for e in engines}
    for e, opts in eopts_raw.items():
        if e not in engines:
            raise _bad(f"{where}: engine.{e}: not an engine of this sweep (sweep.engines = {engines})")
        if not isinstance(opts, dict):
            raise _bad(f"{where}: engine.{e}: expected a table")
        for k, v in opts.items():
            if k not in _ENGINE_KEYS:
                raise _bad(f"{where}: engine.{e}.{k}: unknown key (known: {', '.join(sorted(_ENGINE_KEYS))})")
        if "mpi" in opts:
            mpi = opts["mpi"]
            if isinstance(mpi, bool) or not isinstance(mpi, int) or mpi < 1:
                raise _bad(f"{where}: engine.{e}.mpi: expected an integer >= 1, got {mpi!r}")
            if e not in MD_ENGINES and mpi != 1:
                raise _bad(f"{where}: engine.{e}.mpi: only for the MD engines ({', '.join(MD_ENGINES)})")
            engine_options[e]["mpi"] = mpi

    # ---- base scene --------------------------------------------------------
    base_path = sw.get("base")
    inline = doc.get("base")
    if base_path is not None and inline is not None:
        raise _bad(f"{where}: sweep.base and a [base] table: give one base scene")
    if base_path is None and inline is None:
        raise _bad(f"{where}: sweep.base: missing (a scene file, or inline [base.<section>] tables)")
    if base_path is not None:
        if not isinstance(base_path, str):
            raise _bad(f"{where}: sweep.base: expected a path string")
        bp = (path.parent / base_path)
        try:
            base = tomllib.loads(bp.read_text())
        except FileNotFoundError:
            raise _bad(f"{where}: sweep.base: scene file {bp} not found") from None
        except tomllib.TOMLDecodeError as e:
            raise _bad(f"{where}: sweep.base: {bp}: malformed TOML: {e}") from None
    else:
        if not isinstance(inline, dict):
            raise _bad(f"{where}: base: expected tables [base.<section>]")
        base = inline
    set_items = sw.get("set", [])
    if not isinstance(set_items, list) or not all(isinstance(s, str) for s in set_items):
        raise _bad(f"{where}: sweep.set: expected a list of \"KEY=VALUE\" strings")
    try:
        base = _merge_overrides(base, list(set_items) + list(overrides))
        base_scene = scene_from_dict(base)
    except SceneError as e:
        raise _bad(f"{where}: base scene: {e}") from None

    # ---- replicas ----------------------------------------------------------
    if "replicas" in sw and "seeds" in sw:
        raise _bad(f"{where}: sweep.seeds and sweep.replicas: give one")
    if "seeds" in sw:
        seeds = sw["seeds"]
        if (not isinstance(seeds, list) or not seeds
                or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds)):
            raise _bad(f"{where}: sweep.seeds: expected a non-empty list of integers >= 0")
        if len(set(seeds)) != len(seeds):
            raise _bad(f"{where}: sweep.seeds: a seed is listed twice")
    else:
        n = sw.get("replicas", 1)
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise _bad(f"{where}: sweep.replicas: expected an integer >= 1, got {n!r}")
        seeds = [base_scene.scene.seed + r for r in range(n)]

    # ---- axes --------------------------------------------------------------
    known_keys = parameter_docs()
    raw_axes = doc.get("axis", [])
    if not isinstance(raw_axes, list):
        raise _bad(f"{where}: axis: expected [[axis]] tables")
    axes: list[Axis] = []
    for i, a in enumerate(raw_axes):
        if not isinstance(a, dict):
            raise _bad(f"{where}: axis {i + 1}: expected a table")
        for k in a:
            if k not in _AXIS_KEYS:
                raise _bad(f"{where}: axis {i + 1}: unknown key {k!r} (known: {', '.join(sorted(_AXIS_KEYS))})")
        key = a.get("key")
        if not isinstance(key, str):
            raise _bad(f"{where}: axis {i + 1}: missing key = \"section.name\"")
        if key not in known_keys:
            raise _bad(f"{where}: axis {key}: unknown scene key")
        if key in FORBIDDEN_AXIS_KEYS:
            raise _bad(f"{where}: axis {key}: not allowed on an axis "
                       "(every run keeps the base scene's name; seeds come from sweep.replicas / sweep.seeds)")
        if any(x.key == key for x in axes):
            raise _bad(f"{where}: axis {key}: given twice")
        values = a.get("values")
        if not isinstance(values, list):
            raise _bad(f"{where}: axis {key}: values: expected a list")
        if not values:
            raise _bad(f"{where}: axis {key}: values: empty")
        if not all(_scalar(v) for v in values):
            raise _bad(f"{where}: axis {key}: values: expected numbers, strings or booleans")
        if len({json.dumps(v) for v in values}) != len(values):
            raise _bad(f"{where}: axis {key}: values: a value is listed twice")
        zp = a.get("zip")
        if zp is not None and (not isinstance(zp, str) or not zp):
            raise _bad(f"{where}: axis {key}: zip: expected a group name")
        ax = Axis(key, tuple(values), zp)
        if not any(ax.applies_to(e) for e in engines):
            raise _bad(f"{where}: axis {key}: an engine-only key that reaches no engine of this sweep "
                       f"({engines})")
        # each value alone on the base: a wrong type or range of this key names the axis
        # (an error of the combination is reported by the run that has it, below)
        for v in values:
            try:
                scene_from_dict(_apply(base, [(key, v)]))
            except SceneError as e:
                if str(e).startswith(f"{key}:"):
                    raise _bad(f"{where}: axis {key}: value {v!r}: {e}") from None
        axes.append(ax)
    for k in set_items + list(overrides):
        kk = k.split("=", 1)[0].strip()
        if any(x.key == kk for x in axes):
            raise _bad(f"{where}: set {kk}: the key is an axis of this sweep")
    groups: dict[str, list[Axis]] = {}
    for ax in axes:
        if ax.zip:
            groups.setdefault(ax.zip, []).append(ax)
    for g, members in groups.items():
        if len({len(m.values) for m in members}) != 1:
            raise _bad(f"{where}: zip group {g!r}: axes of unequal length "
                       + ", ".join(f"{m.key} ({len(m.values)})" for m in members))

    # ---- plan --------------------------------------------------------------
    labels = _labels(axes)
    runs: list[RunSpec] = []
    checked: set[tuple[str, str, int]] = set()
    for e in engines:
        mpi = engine_options[e]["mpi"]
        for ip, settings in enumerate(_points(axes, e)):
            point = _point_name(ip, settings, labels)
            for seed in seeds:
                pairs = list(settings.items()) + [("scene.seed", seed)]
                rid = f"{e}/{point}/seed{seed}"
                try:
                    scene = scene_from_dict(_apply(base, pairs))
                except SceneError as err:
                    raise _bad(f"{where}: run {rid}: {err}") from None
                cores = scene.nscd.threads if e == "nscd" else mpi
                key = (e, scene.scene_hash() + scene.engine_hash(e), mpi)
                if key not in checked:
                    checked.add(key)
                    try:
                        check_engine(scene, e, RunOptions(mpi=mpi, quiet=True))
                    except SceneError as err:
                        raise _bad(f"{where}: run {rid}: {err}") from None
                    except BadInput as err:
                        raise _bad(f"{where}: run {rid}: {err}") from None
                    except NotAvailable as err:
                        raise NotAvailable(f"sweep {where}: {err}") from None
                if workers is not None and cores > workers:
                    raise _bad(f"{where}: run {rid} takes {cores} cores "
                               f"({'nscd.threads' if e == 'nscd' else 'mpi ranks'}), more than --workers {workers}")
                runs.append(RunSpec(e, point, f"seed{seed}", seed, dict(settings), scene, mpi, cores))
    fingerprint = _hash({
        "format": FORMAT, "base": base_scene.to_dict(), "engines": engines,
        "engine_options": engine_options, "seeds": seeds,
        "axes": [{"key": a.key, "values": list(a.values), "zip": a.zip} for a in axes]})
    return Sweep(path=path, name=name, text=text, base=base, engines=engines,
                 engine_options=engine_options, axes=axes, seeds=list(seeds), runs=runs,
                 fingerprint=fingerprint)


def _hash(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=repr).encode()).hexdigest()[:16]


def _labels(axes: list[Axis]) -> dict[str, str]:
    """Short axis labels for point names: the key's last part, the full key where ambiguous."""
    last = [a.key.split(".")[1] for a in axes]
    return {a.key: (n if last.count(n) == 1 else a.key) for a, n in zip(axes, last)}


def _points(axes: list[Axis], engine: str) -> list[dict[str, Any]]:
    """The settings of every point for ``engine``: the product of the factors (single axes
    and zip groups) restricted to the axes that reach this engine, duplicates dropped."""
    factors: list[list[tuple[tuple[str, Any], ...]]] = []
    seen_groups: set[str] = set()
    for ax in axes:
        if ax.zip:
            if ax.zip in seen_groups:
                continue
            seen_groups.add(ax.zip)
            members = [a for a in axes if a.zip == ax.zip and a.applies_to(engine)]
            if not members:
                continue
            entries = [tuple((m.key, m.values[i]) for m in members) for i in range(len(members[0].values))]
        elif ax.applies_to(engine):
            entries = [((ax.key, v),) for v in ax.values]
        else:
            continue
        uniq = list(dict.fromkeys(json.dumps(en) for en in entries))
        factors.append([tuple(tuple(p) for p in json.loads(u)) for u in uniq])
    points = []
    for combo in itertools.product(*factors):
        points.append({k: v for entry in combo for k, v in entry})
    return points


def _fmt_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)


def _point_name(i: int, settings: dict, labels: dict) -> str:
    """``p000_inertial_number-0.005_stiffness-1000``: the index keeps it unique, the slug readable."""
    slug = "_".join(f"{labels[k]}-{_fmt_value(v)}" for k, v in settings.items())
    slug = re.sub(r"[^A-Za-z0-9._+-]", "_", slug)[:80]
    return f"p{i:03d}" + (f"_{slug}" if slug else "")


# --------------------------------------------------------------------------
# cost model
# --------------------------------------------------------------------------

def _shear_time(scene: Scene) -> float:
    """Simulated duration of the shear stage [s] (strain / gamma_e)."""
    return scene.run.strain / scene.shear_rate


def measured_rates(runs: list[RunSpec], out: Path) -> dict[str, dict[str, float]]:
    """DEFAULT_RATES refined from the complete runs in ``out`` (medians per engine)."""
    rates = {e: dict(v) for e, v in DEFAULT_RATES.items()}
    acc: dict[str, dict[str, list]] = {}
    for r in runs:
        s = r.state.get("_summary")
        if s is None:
            p = out / r.id / "summary.json"
            if not p.exists():
                continue
            try:
                s = json.loads(p.read_text())
            except (OSError, ValueError):
                continue
        n = r.scene.particles.n
        a = acc.setdefault(r.engine, {"c": [], "k": [], "s": []})
        comp, shear = s.get("compression_time_s"), s.get("wall_time_s")
        if isinstance(comp, (int, float)) and isinstance(shear, (int, float)):
            a["c"].append(comp / n)
            a["k"].append(shear / (n * _shear_time(r.scene)))
            wall = r.state.get("wall_s")
            if isinstance(wall, (int, float)) and r.state.get("mode") in ("fresh", "force"):
                a["s"].append(max(0.0, wall - comp - shear))
    for e, a in acc.items():
        if a["k"]:
            rates[e]["compression_s_per_disk"] = statistics.median(a["c"])
            rates[e]["shear_s_per_disk_per_s"] = statistics.median(a["k"])
        if a["s"]:
            rates[e]["start_s"] = statistics.median(a["s"])
    return rates


def estimate_cost(run: RunSpec, rates: dict) -> float:
    """Estimated wall time of one run [s] from the per-engine rates."""
    r = rates.get(run.engine, DEFAULT_RATES["nscd"])
    n = run.scene.particles.n
    return (r["start_s"] + r["compression_s_per_disk"] * n
            + r["shear_s_per_disk_per_s"] * n * _shear_time(run.scene))


def _fmt_s(s: float) -> str:
    if not math.isfinite(s):
        return "?"
    s = int(round(s))
    if s < 60:
        return f"{s}s"
    if s < 3600:
        return f"{s // 60}m{s % 60:02d}s"
    return f"{s // 3600}h{(s % 3600) // 60:02d}m"


# --------------------------------------------------------------------------
# one job (runs in a pool thread, or on a Dask worker)
# --------------------------------------------------------------------------

_PROGRESS_RE = re.compile(r"\[(\w+)\]\s+([0-9.eE+-]+)/([0-9.eE+-]+)")


def run_job(job: dict, stop_event: threading.Event | None = None,
            kill_event: threading.Event | None = None) -> dict:
    """Run one ``xval run`` subprocess; stop it with SIGINT when the sweep stops.

    The job stops when ``stop_event`` is set (local pool) or ``job["stop_file"]``
    exists (every executor: the sweep writes it on Ctrl-C), giving the child
    STOP_GRACE_S to checkpoint before SIGKILL. Picklable in and out (Dask).

    Args:
        job: ``id, engine, run_dir, scene_file, log_file, mode ("fresh"|"resume"|"force"),
            mpi, cores, stop_file, session, attempt``.
        stop_event: set by the local pool on Ctrl-C.
        kill_event: set on a third Ctrl-C: SIGKILL at once.

    Returns:
        dict: ``id, status ("done"|"failed"|"interrupted"), rc, wall_s [s], started, ended,
        diagnostic, host``.
    """
    stop_file = Path(job["stop_file"])

    def stopping() -> bool:
        return (stop_event is not None and stop_event.is_set()) or stop_file.exists()

    res = {"id": job["id"], "rc": None, "wall_s": None, "started": None, "ended": None,
           "diagnostic": None, "host": os.uname().nodename}
    if stopping():
        return {**res, "status": "not_started"}
    cmd = [sys.executable, "-m", "xval.cli", "run", job["scene_file"], "--engine", job["engine"],
           "--out", job["run_dir"]]
    if job["mode"] == "resume":
        cmd.append("--resume")
    elif job["mode"] == "force":
        cmd.append("--force")
    if job["mpi"] > 1:
        cmd += ["--mpi", str(job["mpi"])]
    env = dict(os.environ)
    threads = str(job["cores"] if job["engine"] == "nscd" else 1)
    env.update({"OMP_NUM_THREADS": threads, "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
                "PYTHONUNBUFFERED": "1",
                # the sweep stops its jobs by SIGINT: they must handle it even when this
                # process inherited SIGINT ignored (a background job of a non-interactive shell)
                "XVAL_HANDLE_SIGINT": "1"})
    log = Path(job["log_file"])
    log.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    res["started"] = _iso(t0)
    sent = None
    with open(log, "a") as fh:
        fh.write(f"\n# xval sweep {job['session']} attempt {job['attempt']} {res['started']} "
                 f"mode {job['mode']}: {shlex.join(cmd)}\n")
        fh.flush()
        p = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                             env=env, start_new_session=True)
        while True:
            try:
                rc = p.wait(timeout=0.1)
                break
            except subprocess.TimeoutExpired:
                pass
            if sent is None and stopping():
                _signal_group(p, signal.SIGINT)
                sent = time.time()
            elif sent is not None and (time.time() - sent > STOP_GRACE_S
                                       or (kill_event is not None and kill_event.is_set())):
                _signal_group(p, signal.SIGKILL)
        t1 = time.time()
        fh.write(f"\n# xval sweep {job['session']} end rc {rc} after {t1 - t0:.2f} s\n")
    res.update(rc=rc, wall_s=t1 - t0, ended=_iso(t1))
    if rc == 0:
        res["status"] = "done"
    elif sent is not None or rc in (130, -signal.SIGINT):
        res["status"] = "interrupted"
    else:
        res["status"] = "failed"
        res["diagnostic"] = _diagnostic(log, rc)
    return res


def _signal_group(p: subprocess.Popen, sig) -> None:
    try:
        os.killpg(p.pid, sig)
    except (ProcessLookupError, PermissionError):
        pass


def _iso(t: float) -> str:
    return datetime.fromtimestamp(t, timezone.utc).isoformat(timespec="milliseconds")


def _tail(path: Path, nbytes: int = 8192) -> str:
    try:
        with open(path, "rb") as fh:
            fh.seek(0, os.SEEK_END)
            size = fh.tell()
            fh.seek(max(0, size - nbytes))
            return fh.read().decode(errors="replace")
    except OSError:
        return ""


def _diagnostic(log: Path, rc: int) -> str:
    """The child's last ``xval:`` line (its one-line diagnostic), else its last line."""
    lines = [ln.strip() for ln in re.split(r"[\r\n]", _tail(log)) if ln.strip()]
    lines = [ln for ln in lines if not ln.startswith("# xval sweep")]
    for ln in reversed(lines):
        if ln.startswith("xval:"):
            return ln
    how = f"exit {rc}"
    if rc < 0:
        try:
            how = f"killed by {signal.Signals(-rc).name}"
        except ValueError:
            pass
    return f"{how}: " + (lines[-1] if lines else "no output")


def read_progress(log: Path, session: str) -> tuple[str, float, float] | None:
    """(stage, done, total) of a running job from the progress line in its log (this session)."""
    tail = _tail(log, 4096)
    i = tail.rfind(f"# xval sweep {session} attempt")
    if i < 0:
        return None
    m = None
    for m in _PROGRESS_RE.finditer(tail, i):
        pass
    if m is None:
        return ("start", 0.0, 1.0)
    try:
        return (m.group(1), float(m.group(2)), float(m.group(3)))
    except ValueError:
        return None


# --------------------------------------------------------------------------
# the sweep directory
# --------------------------------------------------------------------------

def _read_index(out: Path) -> dict | None:
    for name in (PARTIAL_INDEX, INDEX):
        p = out / name
        if p.exists():
            try:
                return json.loads(p.read_text())
            except (OSError, ValueError):
                raise _bad(f"--out {out}: {name} is unreadable; use --force to start over") from None
    return None


def prepare_dir(out: Path, sweep: Sweep, force: bool, dry: bool = False) -> dict | None:
    """Check DIR against this sweep; returns the previous index (None if new).

    A DIR made by another sweep definition is refused (exit 2); ``force`` removes a
    sweep directory and starts over (a directory that is not one is never removed).
    """
    if not out.exists():
        return None
    if not out.is_dir():
        raise _bad(f"--out {out}: exists and is not a directory")
    prev = _read_index(out) if (out / INDEX).exists() or (out / PARTIAL_INDEX).exists() else None
    is_sweep = prev is not None or (out / "sweep.toml").exists()
    if not is_sweep and any(out.iterdir()):
        raise _bad(f"--out {out}: exists and is not a sweep directory (no {INDEX}); use another --out")
    if force:
        if not dry:
            shutil.rmtree(out)
        return None
    if prev is not None and prev.get("fingerprint") != sweep.fingerprint:
        raise _bad(f"--out {out}: made by another sweep definition ({prev.get('sweep_file')}, "
                   f"fingerprint {prev.get('fingerprint')} != {sweep.fingerprint}); "
                   "use another --out, or --force to start over")
    return prev


def plan_modes(sweep: Sweep, out: Path, prev: dict | None) -> None:
    """Decide each run's mode: skip (complete, hashes checked), resume, fresh or force."""
    prev_runs = {r["id"]: r for r in (prev or {}).get("runs", [])}
    for r in sweep.runs:
        old = prev_runs.get(r.id, {})
        r.state = {"status": "pending", "attempts": int(old.get("attempts", 0)),
                   "wall_s": old.get("wall_s"), "diagnostic": None, "mode": None,
                   "started": old.get("started"), "ended": old.get("ended"), "host": old.get("host")}
        d = out / r.id
        want = r.hashes()
        if not d.exists():
            r.state["mode"] = "fresh"
            continue
        summ = d / "summary.json"
        if summ.exists():
            try:
                s = json.loads(summ.read_text())
            except (OSError, ValueError):
                s = {}
            got = {k: s.get(k) for k in want}
            if s.get("engine") == r.engine and got == want:
                r.state.update(status="done", mode="skip")
                r.state["_summary"] = s
                continue
            r.state["mode"] = "force"  # a stale result (another scene or code): run again
            r.state["note"] = "stale summary (hashes differ): run again"
            continue
        # interrupted: resume when the dir holds this very scene (the engine continues from
        # its checkpoint, or starts over where it has none); anything else starts over
        try:
            from .scene import load_scene
            sc = load_scene(d / "scene.toml")
            same = sc.scene_hash() == want["scene_hash"] and sc.engine_hash(r.engine) == want["engine_hash"]
        except SceneError:
            same = False
        r.state["mode"] = "resume" if same else "force"
        if old.get("status") == "failed":
            r.state["mode"] = "force"  # a failed run starts over


def _run_entry(r: RunSpec) -> dict:
    st = r.state
    e = {"id": r.id, "engine": r.engine, "point": r.point, "replica": r.replica, "seed": r.seed,
         "settings": r.settings, "dir": r.id, **r.hashes(), "n_particles": r.scene.particles.n,
         "mpi": r.mpi, "cores": r.cores, "status": st.get("status", "pending"),
         "attempts": st.get("attempts", 0), "mode": st.get("mode"), "wall_s": st.get("wall_s"),
         "started": st.get("started"), "ended": st.get("ended"), "host": st.get("host"),
         "summary": f"{r.id}/summary.json" if st.get("status") == "done" else None,
         "diagnostic": st.get("diagnostic"), "log": f"jobs/{r.id}.log"}
    return e


def build_index(sweep: Sweep, out: Path, session: str, complete_pass: bool) -> dict:
    runs = [_run_entry(r) for r in sweep.runs]
    counts = {k: 0 for k in ("done", "failed", "interrupted", "pending")}
    for e in runs:
        counts[e["status"]] = counts.get(e["status"], 0) + 1
    groups: dict[tuple, dict] = {}
    for r, e in zip(sweep.runs, runs):
        g = groups.setdefault((r.engine, e["physics_hash"], e["engine_hash"]),
                              {"engine": r.engine, "point": r.point, "physics_hash": e["physics_hash"],
                               "engine_hash": e["engine_hash"], "settings": r.settings, "runs": []})
        g["runs"].append(r.id)
    return {
        "format": FORMAT, "name": sweep.name, "sweep_file": str(sweep.path.resolve()),
        "fingerprint": sweep.fingerprint, "session": session, "updated": _iso(time.time()),
        "complete": complete_pass and counts["done"] == len(runs),
        "engines": sweep.engine_options,
        "axes": [{"key": a.key, "values": list(a.values), "zip": a.zip} for a in sweep.axes],
        "seeds": sweep.seeds, "counts": counts,
        "failed": [e["id"] for e in runs if e["status"] == "failed"],
        "groups": list(groups.values()), "runs": runs,
    }


def _flat_scalars(s: dict) -> dict:
    row = {}
    for k, v in s.items():
        if isinstance(v, dict):
            for k2, v2 in v.items():
                if _scalar(v2) or v2 is None:
                    row[f"{k}.{k2}"] = v2
        elif _scalar(v) or v is None:
            row[k] = v
    return row


def write_table(sweep: Sweep, out: Path, index: dict) -> None:
    """DIR/summaries.csv: one row per run (id, settings, status, hashes, the summary's scalars)."""
    axis_cols = [a.key for a in sweep.axes]
    head = ["id", "engine", "point", "replica", "seed", "status", "wall_s", "scene_hash", "sample_hash",
            "physics_hash", "engine_hash"]
    rows, extra = [], {}
    for r, e in zip(sweep.runs, index["runs"]):
        row = {k: e.get(k) for k in head}
        row.update({k: r.settings.get(k) for k in axis_cols})
        if e["status"] == "done":
            s = r.state.get("_summary")
            if s is None:
                s = json.loads((out / e["summary"]).read_text())
            for k, v in _flat_scalars(s).items():
                if k not in row:
                    extra.setdefault(k, None)
                    row[k] = v
        rows.append(row)
    cols = head + axis_cols + list(extra)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, extrasaction="ignore")
    w.writeheader()
    for row in rows:
        w.writerow({k: ("" if row.get(k) is None else row.get(k)) for k in cols})
    atomic_write_text(out / TABLE, buf.getvalue())


# --------------------------------------------------------------------------
# progress view
# --------------------------------------------------------------------------

class SweepProgress:
    """One live line: done / running / left, each running run's stage and strain, ETA."""

    def __init__(self, sweep: Sweep, out: Path, session: str, capacity: int, quiet: bool):
        self.sweep, self.out, self.session, self.capacity, self.quiet = sweep, out, session, capacity, quiet
        self.tty = sys.stderr.isatty()
        # a log (not a terminal) gets a line when the counts change, else every 2 minutes
        self.every = 1.0 if self.tty else 120.0
        self._last = 0.0
        self._last_head = ""
        self.rates = measured_rates(sweep.runs, out)

    def refresh_rates(self):
        self.rates = measured_rates(self.sweep.runs, self.out)

    def line(self, running: list[RunSpec]) -> str:
        st = [r.state["status"] for r in self.sweep.runs]
        done, failed = st.count("done"), st.count("failed")
        left = len(st) - done - failed - len(running)
        work = 0.0
        parts = []
        for r in running:
            est = estimate_cost(r, self.rates)
            pr = read_progress(self.out / "jobs" / f"{r.id}.log", self.session)
            frac = 0.0
            if pr is not None:
                stage, d, t = pr
                if stage == "shear" and t > 0:
                    frac = min(1.0, d / t)
                    parts.append(f"{r.id} strain {d:.3g}/{t:g}")
                else:
                    parts.append(f"{r.id} {stage}")
            work += r.cores * est * (1 - frac)
        for r in self.sweep.runs:
            if r.state["status"] in ("pending", "interrupted") and r not in running:
                work += r.cores * estimate_cost(r, self.rates)
        eta = work / max(1, self.capacity)
        head = f"sweep: {done}/{len(st)} done, {len(running)} running, {left} left"
        if failed:
            head += f", {failed} failed"
        return f"{head} | ETA {_fmt_s(eta)} | " + "; ".join(parts)

    def update(self, running: list[RunSpec], force: bool = False):
        if self.quiet:
            return
        now = time.time()
        if self.tty and not force and now - self._last < self.every:
            return
        text = self.line(running)
        head = text.split(" | ", 1)[0]
        if not self.tty and head == self._last_head and now - self._last < self.every:
            return
        self._last, self._last_head = now, head
        if self.tty:
            width = shutil.get_terminal_size((160, 20)).columns - 1
            sys.stderr.write("\r" + text[:width].ljust(width))
        else:
            sys.stderr.write(text + "\n")
        sys.stderr.flush()

    def end(self):
        if not self.quiet and self.tty:
            sys.stderr.write("\n")
            sys.stderr.flush()

    def say(self, text: str):
        if not self.quiet:
            if self.tty:
                sys.stderr.write("\r" + " " * (shutil.get_terminal_size((160, 20)).columns - 1) + "\r")
            sys.stderr.write(text + "\n")
            sys.stderr.flush()


# --------------------------------------------------------------------------
# executors
# --------------------------------------------------------------------------

def _local_pool(jobs: list[tuple[RunSpec, dict]], workers: int, on_start, on_done, progress,
                stop_event: threading.Event, kill_event: threading.Event | None = None) -> None:
    """Run jobs on ``workers`` cores: first fit in plan order by each job's cores."""
    q: queue.Queue = queue.Queue()
    pending = deque(jobs)
    running: dict[str, RunSpec] = {}
    free = workers

    def worker(r, job):
        try:
            q.put((r, run_job(job, stop_event, kill_event)))
        except BaseException as e:  # never lose a job's report
            q.put((r, {"id": job["id"], "status": "failed", "rc": None, "wall_s": None,
                       "diagnostic": f"sweep: {type(e).__name__}: {e}"}))

    while pending or running:
        if not stop_event.is_set():
            i = 0
            while i < len(pending):
                r, job = pending[i]
                if r.cores <= free:
                    del pending[i]
                    free -= r.cores
                    running[r.id] = r
                    on_start(r, job)
                    threading.Thread(target=worker, args=(r, job), daemon=True).start()
                else:
                    i += 1
        elif not running:
            break
        try:
            r, res = q.get(timeout=0.25)
        except queue.Empty:
            progress.update(list(running.values()))
            continue
        free += r.cores
        running.pop(r.id, None)
        on_done(r, res)
        progress.update(list(running.values()), force=True)


def _connect_dask(address: str):
    try:
        from distributed import Client
    except ImportError:
        raise NotAvailable("--dask: the distributed package is not installed (pip install distributed)") from None
    try:
        if address.endswith(".json") and Path(address).exists():
            return Client(scheduler_file=address, timeout="10s")
        return Client(address, timeout="10s")
    except (OSError, TimeoutError, ValueError) as e:
        raise _bad(f"--dask {address}: cannot connect to a Dask scheduler ({e})") from None


def _dask_pool(jobs: list[tuple[RunSpec, dict]], client, on_start, on_done, progress,
               stop_event: threading.Event, stop_file: Path, say) -> None:
    """Submit every job to a Dask scheduler; ``cores`` is a worker resource where declared."""
    from distributed import wait
    try:
        workers = client.scheduler_info().get("workers", {})
        use_res = bool(workers) and all("cores" in (w.get("resources") or {}) for w in workers.values())
        if not use_res and any(r.cores > 1 for r, _ in jobs):
            say("sweep: the Dask workers declare no 'cores' resource: each job takes one worker thread; "
                "start workers with --resources cores=N so jobs of several threads / ranks fit")
        futs = {}
        for r, job in jobs:
            kw = {"resources": {"cores": r.cores}} if use_res else {}
            f = client.submit(run_job, job, key=f"xval-sweep-{job['session']}-{r.id}", pure=False, **kw)
            futs[f] = (r, job)
            on_start(r, job)
        left = set(futs)
        stopped = False
        while left:
            try:
                done, left = wait(list(left), timeout=1.0, return_when="FIRST_COMPLETED")
            except TimeoutError:  # nothing finished in this second
                done = set()
            left = set(left)
            for f in done:
                r, job = futs[f]
                if f.status == "finished":
                    res = f.result()
                else:
                    exc = f.exception() if f.status == "error" else f.status
                    res = {"id": r.id, "status": "interrupted" if stopped else "failed", "rc": None,
                           "wall_s": None, "diagnostic": f"dask: {exc!r}"}
                on_done(r, res)
            progress.update([futs[f][0] for f in left if futs[f][0].state.get("status") == "running"])
            if stop_event.is_set() and not stopped:
                stopped = True
                stop_file.parent.mkdir(parents=True, exist_ok=True)
                stop_file.write_text("stop\n")
    finally:
        client.close()


# --------------------------------------------------------------------------
# the sweep
# --------------------------------------------------------------------------

def run_sweep(sweep: Sweep, out: Path, workers: int, dask: str | None = None, force: bool = False,
              quiet: bool = False) -> int:
    """Run (or continue) every run of the sweep into ``out``; returns the exit code.

    0 every run done; 1 some failed (named on stderr, listed in sweep.json);
    130 interrupted (the partial index left, everything resumable).
    """
    out = Path(out).resolve()
    if force and (out / ".sweep" / "lock").exists():  # never remove a DIR a sweep is running on
        with open(out / ".sweep" / "lock") as fh:
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise _bad(f"--out {out}: another xval sweep is running on it") from None
    client = _connect_dask(dask) if dask else None  # an unreachable scheduler: nothing written
    try:
        prev = prepare_dir(out, sweep, force)
    except BaseException:
        if client is not None:
            client.close()
        raise
    out.mkdir(parents=True, exist_ok=True)
    meta = out / ".sweep"
    meta.mkdir(exist_ok=True)
    lock = open(meta / "lock", "w")
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        if client is not None:
            client.close()
        raise _bad(f"--out {out}: another xval sweep is running on it") from None
    try:
        return _run_locked(sweep, out, prev, workers, dask, client, quiet)
    finally:
        fcntl.flock(lock, fcntl.LOCK_UN)
        lock.close()


def _run_locked(sweep: Sweep, out: Path, prev: dict | None, workers: int, dask: str | None,
                client, quiet: bool) -> int:
    session = uuid.uuid4().hex[:12]
    stop_file = out / ".sweep" / f"stop-{session}"
    if not (out / "sweep.toml").exists():
        atomic_write_text(out / "sweep.toml", sweep.text)
    plan_modes(sweep, out, prev)
    jobs_dir = out / "jobs"
    jobs = []
    for r in sweep.runs:
        if r.state["mode"] == "skip":
            continue
        scene_file = jobs_dir / f"{r.id}.toml"
        scene_file.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(scene_file, r.scene.to_toml())
        jobs.append((r, {"id": r.id, "engine": r.engine, "run_dir": str(out / r.id),
                         "scene_file": str(scene_file), "log_file": str(jobs_dir / f"{r.id}.log"),
                         "mode": r.state["mode"], "mpi": r.mpi, "cores": r.cores,
                         "stop_file": str(stop_file), "session": session,
                         "attempt": r.state["attempts"] + 1}))
    # the dir must not look complete while this runs
    (out / INDEX).unlink(missing_ok=True)
    lock_w = threading.Lock()

    def write_partial():
        with lock_w:
            idx = build_index(sweep, out, session, complete_pass=False)
            atomic_write_text(out / PARTIAL_INDEX, json.dumps(idx, indent=1) + "\n")

    write_partial()
    progress = SweepProgress(sweep, out, session, workers, quiet)
    for r in sweep.runs:
        if r.state.get("note"):
            progress.say(f"sweep: {r.id}: {r.state['note']}")
    skipped = sum(r.state["mode"] == "skip" for r in sweep.runs)
    progress.say(f"sweep {sweep.name}: {len(sweep.runs)} runs, {skipped} complete, {len(jobs)} to run "
                 f"({'dask ' + dask if dask else f'{workers} cores'}) -> {out}")

    def on_start(r, job):
        r.state.update(status="running", mode=job["mode"], diagnostic=None)

    def on_done(r, res):
        st = res["status"]
        if st == "not_started":
            r.state["status"] = "pending"
            return
        r.state["attempts"] += 1
        r.state.update(wall_s=res.get("wall_s"), started=res.get("started"), ended=res.get("ended"),
                       host=res.get("host"), diagnostic=res.get("diagnostic"))
        if st == "done":
            try:
                s = json.loads((out / r.id / "summary.json").read_text())
            except (OSError, ValueError) as e:
                st, r.state["diagnostic"] = "failed", f"sweep: exit 0 but no readable summary.json ({e})"
            else:
                if {k: s.get(k) for k in r.hashes()} != r.hashes():
                    st, r.state["diagnostic"] = "failed", "sweep: summary hashes differ from the planned scene"
                else:
                    r.state["_summary"] = s
        r.state["status"] = st
        if st == "failed":
            progress.say(f"sweep: {r.id} failed: {r.state['diagnostic']}")
        if st == "done":
            progress.refresh_rates()
        write_partial()

    stop_event, kill_event = threading.Event(), threading.Event()
    n_sig = [0]

    def on_sigint(signum, frame):  # Ctrl-C: stop cleanly (the runs checkpoint), never raise
        n_sig[0] += 1
        if n_sig[0] == 1:
            stop_event.set()
            try:
                stop_file.write_text("stop\n")
            except OSError:
                pass
            progress.say("sweep: interrupted; stopping the running runs (they checkpoint; "
                         "Ctrl-C twice more kills them)")
        elif n_sig[0] == 2:
            progress.say("sweep: still stopping: the runs are writing their checkpoints")
        else:
            kill_event.set()

    old_handler = old_term = None
    if threading.current_thread() is threading.main_thread():  # SIGTERM (a batch system's) alike
        old_handler = signal.signal(signal.SIGINT, on_sigint)
        old_term = signal.signal(signal.SIGTERM, on_sigint)
    try:
        if dask:
            _dask_pool(jobs, client, on_start, on_done, progress, stop_event, stop_file, progress.say)
        else:
            _local_pool(jobs, workers, on_start, on_done, progress, stop_event, kill_event)
    finally:
        if old_handler is not None:
            signal.signal(signal.SIGINT, old_handler)
            signal.signal(signal.SIGTERM, old_term)
        for r in sweep.runs:
            if r.state["status"] == "running":
                r.state["status"] = "interrupted"
        progress.end()
    if stop_event.is_set():
        write_partial()
        idx = build_index(sweep, out, session, complete_pass=False)
        write_table(sweep, out, idx)
        print(f"xval: sweep interrupted ({idx['counts']['done']}/{len(sweep.runs)} done); "
              "rerun the same command to continue", file=sys.stderr)
        return 130
    idx = build_index(sweep, out, session, complete_pass=True)
    write_table(sweep, out, idx)
    atomic_write_text(out / INDEX, json.dumps(idx, indent=1) + "\n")
    (out / PARTIAL_INDEX).unlink(missing_ok=True)
    stop_file.unlink(missing_ok=True)
    n = len(sweep.runs)
    if idx["failed"]:
        print(f"xval: sweep {sweep.name}: {idx['counts']['done']}/{n} done, {len(idx['failed'])} failed: "
              + ", ".join(idx["failed"]) + f" (diagnostics in {out / INDEX})", file=sys.stderr)
        return 1
    if not quiet:
        print(f"sweep {sweep.name}: {n}/{n} runs done -> {out / INDEX}, {out / TABLE}")
    return 0


def dry_run(sweep: Sweep, out: Path, workers: int, force: bool = False) -> str:
    """The runs that a sweep would start, and their estimated cost; writes nothing."""
    out = Path(out).resolve()
    prev = prepare_dir(out, sweep, force=force, dry=True)
    plan_modes(sweep, out, prev)
    if force:
        for r in sweep.runs:
            r.state.update(status="pending", mode="fresh")
    rates = measured_rates(sweep.runs, out)
    w = max([3] + [len(r.id) for r in sweep.runs])
    lines = [f"{'run':{w}s} {'mode':7s} {'n':>6s} {'strain':>7s} {'cores':>5s} {'est':>8s}"]
    total = 0.0
    for r in sweep.runs:
        est = 0.0 if r.state["mode"] == "skip" else estimate_cost(r, rates)
        total += est * r.cores
        lines.append(f"{r.id:{w}s} {r.state['mode']:7s} {r.scene.particles.n:6d} "
                     f"{r.scene.run.strain:7.3g} {r.cores:5d} {_fmt_s(est):>8s}")
    todo = sum(r.state["mode"] != "skip" for r in sweep.runs)
    lines.append(f"{len(sweep.runs)} runs, {todo} to run: about {_fmt_s(total)} of core time, "
                 f"{_fmt_s(total / max(1, workers))} on {workers} cores "
                 "(rates: " + ", ".join(f"{e} {rates[e]['start_s']:.2g} s + "
                                       f"{rates[e]['compression_s_per_disk']:.2g} s/disk + "
                                       f"{rates[e]['shear_s_per_disk_per_s']:.2g} s/(disk s)"
                                       for e in sweep.engines) + ")")
    return "\n".join(lines)


def cmd_sweep(args) -> int:
    """``xval sweep``: validate the whole sweep first (exit 2, nothing run), then run it."""
    if args.workers is not None and args.workers < 1:
        raise BadInput("--workers: must be >= 1")
    if args.dask and args.workers is not None:
        raise BadInput("--workers: only for the local pool (not with --dask)")
    workers = args.workers or len(os.sched_getaffinity(0))
    plan = load_sweep(args.sweep, args.set or [], workers=None if args.dask else workers)
    out = Path(args.out)
    if args.dry_run:
        print(dry_run(plan, out, workers, force=args.force))
        return EXIT_OK
    return run_sweep(plan, out, workers, dask=args.dask, force=args.force, quiet=args.quiet)
