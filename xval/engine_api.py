"""What an engine hands back to the orchestrator (xval.cli), and shared helpers.

An engine package exposes ``run(scene, out_dir, options) -> EngineResult``.
It writes ``out_dir/trajectory.h5`` with :class:`xval.trajectory.TrajectoryWriter`
(frames with contacts at ``run.output_every``, series at ``run.series_every``),
marks it complete, and returns an :class:`EngineResult`. The orchestrator then
calls ``compare`` on the trajectory and writes ``summary.json`` last.
"""
from __future__ import annotations

import dataclasses
import math
import platform
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


class EngineError(RuntimeError):
    """A run that failed (engine error, blow-up, lost atoms): one-line message."""


class PhysicalFailure(EngineError):
    """A run that failed physically (NaN, runaway, interpenetration): exit code 1."""


@dataclass(frozen=True)
class RunOptions:
    """Options of one ``xval run`` beyond the scene.

    Attributes:
        resume (bool): continue an interrupted run from its checkpoint.
        mpi (int): MPI ranks for MD engines.
        export_fclib (tuple[int, ...]): NSCD steps to export as FCLIB problems.
        quiet (bool): no progress output.
        compression_cache (str | None): directory of the compression store
            (:mod:`xval.compression_store`): a fresh run whose compression is
            stored there starts its shear from it, one that compresses stores
            its end state; None: no store (the default for engines called as a
            library; ``xval run`` resolves ``--compression-cache`` /
            ``$XVAL_COMPRESSION_CACHE`` / the per-user cache with
            :func:`xval.compression_store.resolve_cache_dir`).
    """
    resume: bool = False
    mpi: int = 1
    export_fclib: tuple[int, ...] = ()
    quiet: bool = False
    compression_cache: str | None = None


@dataclass
class EngineResult:
    """Engine-side facts for summary.json (observables come from compare).

    Attributes:
        steps (int): steps of the shear stage.
        strain (float): strain reached in the shear stage.
        wall_time_s (float): wall time of the shear stage [s].
        compression_time_s (float): wall time of the compression stage [s].
        h0 (float): h at the end of compression [m].
        wall_speed (float): top-wall speed v of the shear stage [m/s].
        max_overlap (float): largest overlap seen [d].
        mean_overlap (float): mean overlap of touching pairs [d].
        overlap_sampling (str): where overlaps were sampled ("every step", "every 100 steps").
        solver (dict): NSCD: sweeps mean/max, cap fraction, residual; MD: dt, kappa, e.
        versions (dict): engine name/version and libraries.
        engine_physics (dict): the physics the engine actually ran (inertia, dt, kappa,
            restitution asked and measured, ...), for the comparison to read.
        not_honoured (list[dict]): scene keys the engine could not honour, each
            ``{"key": dotted key, "asked": value, "used": value}``.
        compression (dict): the compression store's record of this run (empty
            without a store): ``reused`` (bool: the shear started from a stored
            compression), ``key``, ``store`` (its directory), ``refused`` (why a
            corrupt entry was rebuilt, or None), ``stored_time_s`` (the wall time
            the stored compression took when it was made) and ``restore_time_s``.
    """
    steps: int
    strain: float
    wall_time_s: float
    compression_time_s: float
    h0: float
    wall_speed: float
    max_overlap: float
    mean_overlap: float
    overlap_sampling: str
    solver: dict[str, Any] = field(default_factory=dict)
    versions: dict[str, Any] = field(default_factory=dict)
    engine_physics: dict[str, Any] = field(default_factory=dict)
    not_honoured: list[dict[str, Any]] = field(default_factory=list)
    compression: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def base_versions() -> dict[str, str]:
    """Versions of xval, Python and the numeric libraries."""
    import h5py
    import numpy
    from . import __version__
    v = {"xval": __version__, "python": sys.version.split()[0], "numpy": numpy.__version__,
         "h5py": h5py.__version__, "platform": platform.platform()}
    try:
        import numba
        v["numba"] = numba.__version__
    except ImportError:
        pass
    try:
        import scipy
        v["scipy"] = scipy.__version__
    except ImportError:
        pass
    return v


class Progress:
    """Progress line on stderr: stage, strain, steps/s, ETA (throttled)."""

    def __init__(self, quiet: bool = False, every_s: float = 2.0):
        self.quiet = quiet
        self.every_s = every_s
        self._last = 0.0
        self._t0 = time.perf_counter()

    def update(self, stage: str, done: float, total: float, steps: int, extra: str = "",
               force: bool = False) -> None:
        if self.quiet:
            return
        now = time.perf_counter()
        if not force and now - self._last < self.every_s:
            return
        self._last = now
        el = now - self._t0
        rate = steps / el if el > 0 else 0.0
        frac = done / total if total > 0 else 0.0
        eta = el * (1 - frac) / frac if frac > 0 else math.inf
        eta_s = f"{eta:6.0f}s" if math.isfinite(eta) else "     ?"
        sys.stderr.write(f"\r[{stage}] {done:8.4f}/{total:g}  {rate:9.0f} steps/s  "
                         f"ETA {eta_s}  {extra}   ")
        sys.stderr.flush()

    def done(self) -> None:
        if not self.quiet:
            sys.stderr.write("\n")
            sys.stderr.flush()

    def reset(self) -> None:
        self._t0 = time.perf_counter()
        self._last = 0.0


def atomic_write_text(path: Path, text: str) -> None:
    """Write text to ``path`` via a temporary file and an atomic rename."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as fh:
        fh.write(text)
        fh.flush()
        import os
        os.fsync(fh.fileno())
    tmp.replace(path)


def _json_default(o):
    import numpy as np
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(repr(o))


def json_nan_to_null(obj):
    """A copy of ``obj`` with NaN / inf floats (numpy's included) as None: JSON has no NaN."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: json_nan_to_null(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_nan_to_null(v) for v in obj]
    try:
        import numpy as np
        if isinstance(obj, np.floating):
            return json_nan_to_null(float(obj))
        if isinstance(obj, np.ndarray):
            return json_nan_to_null(obj.tolist())
    except ImportError:  # pragma: no cover
        pass
    return obj


def json_text(obj, indent: int | None = 2) -> str:
    """Strict JSON text of ``obj`` (NaN as null, numpy scalars and arrays as Python), newline-ended."""
    import json
    return json.dumps(json_nan_to_null(obj), indent=indent, default=_json_default,
                      allow_nan=False) + "\n"


# --------------------------------------------------------------------------
# Ctrl-C that cannot be lost
# --------------------------------------------------------------------------

_INTERRUPT = {"requested": False}


def install_interrupt_flag() -> None:
    """SIGINT sets a flag and raises KeyboardInterrupt, as Python's default does.

    Python raises KeyboardInterrupt in whatever Python code runs next, and a
    weakref or ``__del__`` callback that runs then swallows it ("Exception
    ignored in ..."; seen in NSCD runs stopped by ``xval sweep``): the run
    went on to the end. The flag survives that: :func:`raise_if_interrupted`,
    called by the engines between kernel calls, raises it again.
    Only from the main thread, and not when SIGINT is ignored (inherited, as
    for a background job of a non-interactive shell) unless ``XVAL_HANDLE_SIGINT``
    is "1": ``xval sweep`` sets it for its jobs, which it stops by SIGINT.
    """
    import os
    import signal
    import threading
    if threading.current_thread() is not threading.main_thread():
        return
    if (signal.getsignal(signal.SIGINT) is signal.SIG_IGN
            and os.environ.get("XVAL_HANDLE_SIGINT") != "1"):
        return

    def handler(signum, frame):
        _INTERRUPT["requested"] = True
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, handler)


def raise_if_interrupted() -> None:
    """Raise KeyboardInterrupt if a SIGINT arrived (even one whose exception was swallowed)."""
    if _INTERRUPT["requested"]:
        raise KeyboardInterrupt("interrupted (SIGINT)")
