"""The app layer's shared pieces, and ``xval run``.

The errors every command maps to an exit code (:class:`BadInput`,
:class:`NotAvailable`), the exit codes, the engine's input checks
(:func:`check_engine`), the run-directory rule (:func:`prepare_out`) and one run
of one scene with one engine (:func:`run_scene`): the engine writes
``trajectory.h5``, ``compare.analysis.summarize`` computes the observables, and
``summary.json`` is written last, by an atomic rename.

Exit codes (docs/spec/interfaces.md): 0 success; 1 comparison outside tolerance or a
physically failed run; 2 bad input; 3 not available yet; 130 interrupted.
"""
from __future__ import annotations

import errno
import fcntl
import math
import os
import shutil
import sys
from pathlib import Path

from .engine_api import EngineError, PhysicalFailure, RunOptions, atomic_write_text, json_text
from .engines import NAMES, engine_module
from .scene import SceneError, check_plausible, did_you_mean, load_scene, locate_error

__all__ = ["EXIT_OK", "EXIT_FAIL", "EXIT_BAD_INPUT", "EXIT_INCONCLUSIVE", "EXIT_NOT_AVAILABLE",
           "EXIT_INTERRUPTED", "VERDICT_EXIT",
           "BadInput", "NotAvailable", "load_engine", "available_engines", "check_engine",
           "prepare_out", "verify_run", "lock_run", "run_dir_used", "disk_full", "RUN_LOCK", "run_scene", "cmd_run", "fmt_value", "summary_line"]

#: exit codes (docs/spec/interfaces.md): a verdict is 0 pass, 1 fail, 3 inconclusive; 1 is also
#: a physically failed run; 2 bad input; 4 a subcommand or engine not available; 130 interrupted
EXIT_OK, EXIT_FAIL, EXIT_BAD_INPUT, EXIT_INCONCLUSIVE, EXIT_NOT_AVAILABLE, EXIT_INTERRUPTED = \
    0, 1, 2, 3, 4, 130
#: the exit code of each overall verdict
VERDICT_EXIT = {"pass": EXIT_OK, "fail": EXIT_FAIL, "inconclusive": EXIT_INCONCLUSIVE}


class BadInput(Exception):
    """Bad command-line input: one line, exit 2."""


class NotAvailable(Exception):
    """A subcommand or engine not there yet: one line, exit 3."""


def load_engine(name: str, flag: str = "--engine"):
    """The engine module of ``name`` (None when its package is not installed).

    Raises:
        BadInput: ``name`` is not an engine (the message starts with ``flag``).
    """
    if name not in NAMES:
        raise BadInput(f"{flag}: unknown engine {name!r}{did_you_mean(name, NAMES)} (known: {', '.join(NAMES)})")
    return engine_module(name)


def available_engines(names, what: str, strict: bool = False) -> list[str]:
    """The engines of ``names`` that are installed and usable, in the given order.

    Each one left out is named on stderr as ``"<what>: engine E not available, skipped"``;
    with ``strict`` the first one raises :class:`NotAvailable` instead.
    """
    import sys
    keep = []
    for e in names:
        mod = load_engine(e)
        if mod is None or (hasattr(mod, "available") and not mod.available()):
            if strict:
                raise NotAvailable(f"{what}: engine {e} is not available")
            print(f"{what}: engine {e} not available, skipped", file=sys.stderr)
            continue
        keep.append(e)
    return keep


def prepare_out(out: Path, resume: bool, force: bool, dry: bool = False) -> None:
    """Check the run directory against --resume/--force; with ``dry`` only check.

    A directory holding nothing (or nothing but the run lock, :data:`RUN_LOCK`) takes a
    fresh run, with or without --resume.
    ``force`` (not ``dry``) empties DIR but keeps the lock file: the caller holds the
    lock on it (:func:`lock_run`), and removing it would let a second writer lock a new one.
    """
    if resume and force:
        raise BadInput("--resume and --force exclude each other")
    if out.exists():
        if not out.is_dir():
            raise BadInput(f"--out {out}: exists and is not a directory")
        if not run_dir_used(out):  # empty (or only locked): a fresh run; --resume starts it
            return
        if (out / "summary.json").exists() and not force:
            verify_run(out)  # a complete run whose trajectory changed: said so, never "complete"
        if (out / "summary.json").exists() and resume:
            raise BadInput(f"--out {out}: the run is already complete (summary.json exists); "
                           "use --force to start over")
        if not resume and not force:
            raise BadInput(f"--out {out}: directory exists; use --resume to continue or --force to start over")
        if force and not dry:
            empty_dir(out, keep=(RUN_LOCK,))
    elif resume:
        raise BadInput(f"--out {out}: nothing to resume (directory does not exist)")


def verify_run(out: Path, then: str = "--force reruns it") -> str:
    """Verify a complete run's ``trajectory.h5`` whole (every chunk's and metadata block's
    checksum, :func:`xval.trajectory.verify_trajectory`): "verified", "unverified" for a
    trajectory written before the checksums (it loads as before), "absent" without one.

    Raises:
        BadInput: the trajectory is missing, cannot be opened or fails a checksum (one
            line naming where, ending in ``then``).
    """
    from .trajectory import TrajectoryError, verify_trajectory
    path = out / "trajectory.h5"
    if not path.exists():  # nothing to verify (the caller's refusal, if any, stands)
        return "absent"
    try:
        return verify_trajectory(path, then)
    except TrajectoryError as e:
        raise BadInput(f"--out {out}: the run is complete but {e}") from None


#: the run lock: DIR/.xval-run.lock, flock-ed by the ``xval run`` writing DIR (its pid inside)
RUN_LOCK = ".xval-run.lock"
#: errno values of a full disk / quota / file-size limit (ulimit -f)
DISK_FULL_ERRNO = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)


def run_dir_used(out: Path) -> bool:
    """Whether DIR holds anything but the run lock."""
    try:
        return any(p.name != RUN_LOCK for p in out.iterdir())
    except FileNotFoundError:
        return False


def empty_dir(out: Path, keep=()) -> None:
    """Remove everything in ``out`` but the names in ``keep``."""
    for p in list(out.iterdir()):
        if p.name in keep:
            continue
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p, ignore_errors=False)
        else:
            p.unlink(missing_ok=True)


def lock_holder(fd: int) -> str:
    """The pid written in a lock file ("?" where there is none)."""
    try:
        text = os.pread(fd, 64, 0).decode(errors="replace").strip()
    except OSError:
        text = ""
    return text.split()[0] if text else "?"


def lock_run(out: Path, wait: bool = False) -> int:
    """Take the run lock of DIR ``out`` (created with DIR where missing); returns its fd.

    The lock is an ``flock`` on DIR/:data:`RUN_LOCK`, held by this process until it exits
    (the kernel releases it when the holder dies, whatever kills it), so a run directory
    has one writer at a time. Writing this pid into the lock file is also the probe that
    DIR is writable and its disk not full.

    Raises:
        BadInput: another live process holds it (``run DIR is being written by pid P``;
            with ``wait`` this waits for it instead), or DIR cannot be written.
    """
    try:
        out.mkdir(parents=True, exist_ok=True)
        fd = os.open(out / RUN_LOCK, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as e:
        raise BadInput(f"--out {out}: cannot write ({e.strerror})") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        pid = lock_holder(fd)
        if not wait:
            os.close(fd)
            raise BadInput(f"run {out} is being written by pid {pid}") from None
        print(f"xval: run {out} is being written by pid {pid}; waiting for it", file=sys.stderr, flush=True)
        fcntl.flock(fd, fcntl.LOCK_EX)
    stop_orphans(out)  # engine processes of an earlier run of DIR whose xval run was killed
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()} {os.uname().nodename}\n".encode(), 0)
        os.fsync(fd)
        probe = out / f".xval-probe-{os.getpid()}"
        with open(probe, "wb") as fh:  # a new file's first block: a full disk refuses it
            fh.write(b"\0" * 65536)
            fh.flush()
            os.fsync(fh.fileno())
        probe.unlink()
    except OSError as e:
        (out / f".xval-probe-{os.getpid()}").unlink(missing_ok=True)
        os.close(fd)
        raise BadInput(f"--out {out}: cannot write ({e.strerror}); nothing run") from None
    return fd


#: command-line words of the MD engines' processes (the LAMMPS driver, LIGGGHTS, mpiexec's ranks)
_ENGINE_WORDS = ("md_reference", "liggghts", "lmp")


def engine_orphans(out: Path) -> list[int]:
    """Pids of engine processes working in DIR ``out`` (cwd DIR, an MD engine's command line:
    the LAMMPS driver, LIGGGHTS, their MPI ranks), this process's children excepted.

    Called under DIR's run lock: whatever is found belongs to an earlier ``xval run`` of DIR
    that was killed (kill -9 of the run alone leaves its engine subprocess running, parent 1,
    still writing DIR). Linux (/proc); elsewhere none are found."""
    try:
        real = os.path.realpath(out)
        pids = [int(p) for p in os.listdir("/proc") if p.isdigit()]
    except OSError:
        return []
    me, found = os.getpid(), []
    for pid in pids:
        if pid == me:
            continue
        try:
            if os.path.realpath(f"/proc/{pid}/cwd") != real:
                continue
            with open(f"/proc/{pid}/cmdline", "rb") as fh:
                words = fh.read().decode(errors="replace").lower().split("\0")
            with open(f"/proc/{pid}/stat", "rb") as fh:
                ppid = int(fh.read().rsplit(b")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            continue
        if ppid != me and any(w in a for a in words for w in _ENGINE_WORDS):
            found.append(pid)
    return found


def stop_orphans(out: Path, grace_s: float = 60.0) -> None:
    """Stop the :func:`engine_orphans` of DIR cleanly before this run writes it: SIGINT (the
    LAMMPS driver checkpoints and exits), then SIGKILL after ``grace_s``; one line each on
    stderr. A run directory has one writer: never this run beside an orphan."""
    import signal
    import time
    pids = engine_orphans(out)
    if not pids:
        return
    print(f"xval: run {out}: stopping pid {', '.join(map(str, pids))}, engine process(es) of an "
          "earlier run of it whose xval run is gone", file=sys.stderr, flush=True)
    for pid in pids:
        try:
            os.kill(pid, signal.SIGINT)
        except OSError:
            pass
    t0 = time.time()
    while time.time() - t0 < grace_s:
        left = [p for p in pids if os.path.exists(f"/proc/{p}") and not _zombie(p)]
        if not left:
            return
        time.sleep(0.1)
    for pid in pids:
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass
    time.sleep(0.2)


def _zombie(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            return fh.read().rsplit(b")", 1)[1].split()[0] == b"Z"
    except OSError:
        return True


def disk_full(e: BaseException) -> bool:
    """Whether ``e`` (or what caused it) is a full disk, a quota or a file-size limit.

    h5py reports HDF5's failed write as an OSError without errno, naming it in the text."""
    seen = 0
    while e is not None and seen < 8:
        if isinstance(e, (OSError, RuntimeError)) and getattr(e, "errno", None) in DISK_FULL_ERRNO:
            return True
        text = str(e)
        if any(f"errno = {n}," in text or os.strerror(n) in text for n in DISK_FULL_ERRNO):
            return True
        e, seen = (e.__cause__ or e.__context__), seen + 1
    return False


def watch_parent() -> None:
    """Stop this run when the ``xval sweep`` (or Dask worker) that started it dies.

    ``xval sweep`` starts each job in its own session (its SIGINT must not reach the
    others) with ``XVAL_PARENT_PID``; a sweep killed by SIGKILL would leave the job
    running as an orphan. Design: a watchdog thread on the parent pid rather than
    ``prctl(PR_SET_PDEATHSIG)``: the death signal follows the parent *thread* that
    forked (a Dask worker's pool thread may end before the process), a ``preexec_fn``
    is unsafe in a threaded parent (a Dask worker), and the watchdog can stop the job's
    whole session (an MD engine's driver subprocess too) with SIGINT, as the sweep does
    (the run checkpoints: resumable), then SIGKILL after the sweep's grace time. A
    parent that died before this runs is seen at once (getppid differs).
    """
    want = os.environ.pop("XVAL_PARENT_PID", None)  # not for this run's own children
    if not want or not want.isdigit():
        return
    import signal
    import threading
    import time
    grace = float(os.environ.get("XVAL_PARENT_GRACE_S", "120"))

    def watch():
        while os.getppid() == int(want):
            time.sleep(0.2)
        print(f"xval: the parent process {want} is gone: stopping this run (resumable)",
              file=sys.stderr, flush=True)
        try:
            os.killpg(os.getpgrp(), signal.SIGINT)
        except OSError:
            os.kill(os.getpid(), signal.SIGINT)
        time.sleep(grace)
        try:
            os.killpg(os.getpgrp(), signal.SIGKILL)
        except OSError:
            os.kill(os.getpid(), signal.SIGKILL)

    threading.Thread(target=watch, name="xval-parent-watch", daemon=True).start()


def check_engine(scene, engine: str, options: RunOptions):
    """The engine module, after its input checks (before anything is written)."""
    mod = load_engine(engine)
    if mod is None:
        raise NotAvailable(f"engine {engine!r} is not available yet")
    if engine != "nscd" and options.export_fclib:
        raise BadInput("--export-fclib: only for --engine nscd")
    if engine == "nscd" and options.mpi != 1:
        raise BadInput("--mpi: only for the MD engines")
    if hasattr(mod, "check"):
        mod.check(scene, options)  # engine-specific input checks (raise SceneError)
    return mod


def run_scene(scene, engine: str, out: Path, options: RunOptions) -> dict:
    """Run one scene with one engine into ``out`` and return the summary.

    The caller has validated ``out`` (:func:`prepare_out`).
    """
    mod = check_engine(scene, engine, options)
    out.mkdir(parents=True, exist_ok=True)
    (out / "scene.toml").write_text(scene.to_toml())
    _test_fail_hook(out)
    result = mod.run(scene, out, options)
    from compare.analysis import summarize
    import time
    t_an = time.perf_counter()
    # the finished trajectory read back whole before anything calls it complete: a resume
    # checks what it keeps, but bytes changed where no checksum covers them (the v1.8
    # format's chunk indexes) show only when a chunk is read again (fault matrix run-bitrot)
    from .trajectory import verify_trajectory
    verify_trajectory(out / "trajectory.h5", "--force starts over")
    try:
        summary = summarize(out / "trajectory.h5", scene, result, engine=engine)
    except (KeyError, OSError) as e:  # h5py: a trajectory damaged by an earlier failed write
        from .trajectory import TrajectoryError, _damage, _short
        if _damage(e) == "corrupted":  # a checksum failed (bytes changed where no read looked before)
            raise TrajectoryError(f"{out / 'trajectory.h5'}: corrupted, cannot be analysed ({_short(e)}); "
                                  "--force starts over") from None
        if isinstance(e, OSError) and disk_full(e) or "Unable to" not in str(e):
            raise
        raise TrajectoryError(f"{out / 'trajectory.h5'}: damaged, cannot be analysed ({e}); "
                              "--force starts over") from None
    # the cost split: compression_time_s, wall_time_s (shear) and this (analysis) [s]
    summary["analysis_time_s"] = time.perf_counter() - t_an
    summary["compression"] = dict(getattr(result, "compression", None) or {})
    atomic_write_text(out / "summary.json", json_text(summary))
    return summary


def _test_fail_hook(out: Path) -> None:
    """Test hook: ``XVAL_TEST_FAIL_RUN`` (a glob on the run directory's absolute path) makes
    that run fail physically at run time (PhysicalFailure, exit 1), after its directory and
    scene.toml are written, as a blow-up would."""
    import fnmatch
    import os
    pat = os.environ.get("XVAL_TEST_FAIL_RUN")
    if pat and fnmatch.fnmatch(str(out.resolve()), pat):
        raise PhysicalFailure(f"XVAL_TEST_FAIL_RUN: run {out} made to fail (test hook)")


# --------------------------------------------------------------------------
# xval run
# --------------------------------------------------------------------------

def cmd_run(args) -> int:
    """``xval run``: one scene, one engine; bad input exits 2 before DIR is touched.

    DIR is locked (:func:`lock_run`) for the whole run; the lock goes with this process
    (or at the end of this call, for callers in-process)."""
    import zipfile
    import zlib
    from .trajectory import TrajectoryError
    held: list[int] = []
    try:
        return _cmd_run(args, held)
    except TrajectoryError as e:  # a trajectory cut short or damaged (a crash, a full disk)
        msg = str(e) if "--force" in str(e) else f"{e}; the run cannot continue: --force starts over"
        raise BadInput(msg) from None
    except EngineError as e:  # an MD driver subprocess refusing a damaged / corrupted trajectory
        text = str(e)
        if "trajectory.h5: " in text and "--force starts over" in text and (
                "corrupted (" in text or "damaged" in text):
            raise BadInput(text) from None
        raise
    except (zipfile.BadZipFile, zlib.error, EOFError) as e:  # a checkpoint cut short or damaged
        if not args.resume:
            raise
        raise BadInput(f"--out {args.out}: its checkpoint is damaged ({type(e).__name__}: {e}); "
                       "the run cannot continue: --force starts over") from None
    finally:
        for fd in held:
            os.close(fd)


def _cmd_run(args, held: list) -> int:
    scene = load_scene(args.scene, args.set or [])
    out = Path(args.out)
    if args.mpi < 1:
        raise BadInput("--mpi: must be >= 1")
    fclib = _parse_steps(args.export_fclib) if args.export_fclib else ()
    from .compression_store import resolve_cache_dir
    opts = RunOptions(resume=args.resume, mpi=args.mpi, export_fclib=fclib, quiet=args.quiet,
                      compression_cache=resolve_cache_dir(getattr(args, "compression_cache", None)))
    watch_parent()  # a job of a sweep: stopped when the sweep dies
    # --resume: the run lock first (an orphan writing DIR: refuse or wait), so the resume
    # check reads a run no one else writes; otherwise DIR is locked (made where missing)
    # after the input checks: bad input never touches DIR
    lock = None
    if not args.resume:
        prepare_out(out, args.resume, args.force, dry=True)
    elif out.is_dir():
        lock = lock_run(out, wait=getattr(args, "wait", False))
        held.append(lock)
    if args.resume and not args.force and (out / "summary.json").exists():
        verify_run(out)  # a complete run whose trajectory changed: said so, never "complete"
    # --resume: the run's scene, or the run extended (run.strain grows; xval.extend)
    extend = (args.resume and not args.force and out.is_dir() and run_dir_used(out)
              and _resume_plan(out, scene, args.engine) == "extend")
    if not extend:
        prepare_out(out, args.resume, args.force, dry=True)
    warnings = check_plausible(scene, args.scene, args.set or [])  # refusals: exit 2
    try:
        check_engine(scene, args.engine, opts)  # bad input -> exit 2 before touching DIR
    except SceneError as e:  # an engine's own bound: named at its line in the scene file
        try:
            text = Path(args.scene).read_text()
        except OSError:
            raise e from None
        raise SceneError(locate_error(str(e), Path(args.scene), text, args.set or [])) from None
    warn(warnings)
    if lock is None:
        lock = lock_run(out, wait=getattr(args, "wait", False))
        held.append(lock)
        prepare_out(out, args.resume, args.force, dry=True)  # made meanwhile by another run?
    try:
        if extend:
            from .extend import extend_scene
            summary = extend_scene(out, scene, args.engine, opts)
        else:
            prepare_out(out, args.resume, args.force)
            summary = run_scene(scene, args.engine, out, opts)
    except (OSError, RuntimeError) as e:
        from .trajectory import TrajectoryError
        if isinstance(e, TrajectoryError) and "damaged" in str(e):
            raise BadInput(str(e)) from None
        if not disk_full(e):
            raise
        if "profiles" in str(e):  # the analysis writing into a finished trajectory: HDF5 damages it
            msg = (f"--out {out}: the disk is full ({getattr(e, 'strerror', None) or e}); the run "
                   "stopped at its analysis, trajectory.h5 is likely damaged: free space, then --resume "
                   "(which says so if it is) or --force")
        else:
            msg = (f"--out {out}: the disk is full ({getattr(e, 'strerror', None) or e}); the run "
                   "stopped, what it wrote is kept: free space, then continue with --resume")
        from . import trajectory
        if trajectory._FAILED_FILES:  # HDF5 tearing down a file whose writes failed can crash
            print(f"xval: error: {msg}", file=sys.stderr, flush=True)
            os._exit(EXIT_BAD_INPUT)
        raise BadInput(msg) from None
    if not args.quiet:
        print(summary_line(summary))
    return EXIT_OK


def _resume_plan(out: Path, scene, engine: str) -> str:
    """:func:`xval.extend.resume_plan` (raises SceneError: exit 2)."""
    from .extend import resume_plan
    return resume_plan(out, scene, engine)


def warn(lines) -> None:
    """Each line on stderr as ``xval: warning: ...`` (also with --quiet: not progress)."""
    import sys
    for line in lines:
        print(f"xval: warning: {line}", file=sys.stderr)


def _parse_steps(text: str) -> tuple[int, ...]:
    steps = []
    for part in text.split(","):
        part = part.strip()
        try:
            if "-" in part:
                a, b = part.split("-")
                steps.extend(range(int(a), int(b) + 1))
            else:
                steps.append(int(part))
        except ValueError:
            raise BadInput(f"--export-fclib: expected steps like 100,200 or 100-105, got {text!r}") from None
    if any(s < 0 for s in steps):
        raise BadInput("--export-fclib: steps must be >= 0")
    return tuple(sorted(set(steps)))


_NO_ERR = object()


def fmt_value(v, err=_NO_ERR, digits=4):
    """``v +- err``; a quantity whose error is expected but NaN (series too short for an
    honest error, summary.json's ``too_short``) shows ``(too short)``."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "nan"
    if err is _NO_ERR:
        return f"{v:.{digits}g}"
    if err is None or not isinstance(err, (int, float)) or not math.isfinite(err):
        return f"{v:.{digits}g} (too short)"
    return f"{v:.{digits}g} +- {err:.2g}"


def summary_line(s: dict) -> str:
    """What ``xval run`` prints: mu, phi, z_window, I* with their errors and the wall time;
    a run that found no steady state says so, with the strain that should make it steady
    (twice its own, compare.next_step)."""
    line = (f"{s['engine']}: mu = {fmt_value(s.get('mu'), s.get('mu_err'))}, "
            f"phi = {fmt_value(s.get('phi'), s.get('phi_err'))}, "
            f"z_window = {fmt_value(s.get('z_window'), s.get('z_window_err'))}, "
            f"I* = {fmt_value(s.get('I_center'), s.get('I_center_err'))}, wall time {s.get('wall_time_s', 0):.1f} s")
    if s.get("steady") is False:
        strain = float(s.get("strain") or 0.0)
        line += (f"\n{s['engine']}: not steady at strain {strain:.3g} (no stationary start in the first "
                 f"half of its series): rerun or extend it to strain {2 * strain:.3g} "
                 f"(xval run ... --resume --set run.strain={2 * strain:.3g})")
    return line
