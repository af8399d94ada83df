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

import math
import shutil
from pathlib import Path

from .engine_api import PhysicalFailure, RunOptions, atomic_write_text, json_text
from .engines import NAMES, engine_module
from .scene import SceneError, check_plausible, did_you_mean, load_scene, locate_error

__all__ = ["EXIT_OK", "EXIT_FAIL", "EXIT_BAD_INPUT", "EXIT_INCONCLUSIVE", "EXIT_NOT_AVAILABLE",
           "EXIT_INTERRUPTED", "VERDICT_EXIT",
           "BadInput", "NotAvailable", "load_engine", "available_engines", "check_engine",
           "prepare_out", "run_scene", "cmd_run", "fmt_value", "summary_line"]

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
    """Check the run directory against --resume/--force; with ``dry`` only check."""
    if resume and force:
        raise BadInput("--resume and --force exclude each other")
    if out.exists():
        if not out.is_dir():
            raise BadInput(f"--out {out}: exists and is not a directory")
        if (out / "summary.json").exists() and resume:
            raise BadInput(f"--out {out}: the run is already complete (summary.json exists); "
                           "use --force to start over")
        if not resume and not force:
            raise BadInput(f"--out {out}: directory exists; use --resume to continue or --force to start over")
        if force and not dry:
            shutil.rmtree(out)
    elif resume:
        raise BadInput(f"--out {out}: nothing to resume (directory does not exist)")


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
    summary = summarize(out / "trajectory.h5", scene, result, engine=engine)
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
    """``xval run``: one scene, one engine; bad input exits 2 before DIR is touched."""
    scene = load_scene(args.scene, args.set or [])
    out = Path(args.out)
    if args.mpi < 1:
        raise BadInput("--mpi: must be >= 1")
    fclib = _parse_steps(args.export_fclib) if args.export_fclib else ()
    from .compression_store import resolve_cache_dir
    opts = RunOptions(resume=args.resume, mpi=args.mpi, export_fclib=fclib, quiet=args.quiet,
                      compression_cache=resolve_cache_dir(getattr(args, "compression_cache", None)))
    # --resume: the run's scene, or the run extended (run.strain grows; xval.extend)
    extend = (args.resume and not args.force and out.is_dir()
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
    if extend:
        from .extend import extend_scene
        summary = extend_scene(out, scene, args.engine, opts)
    else:
        prepare_out(out, args.resume, args.force)
        summary = run_scene(scene, args.engine, out, opts)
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
    """The one line ``xval run`` prints: mu, phi, z, I* with their errors, wall time."""
    return (f"{s['engine']}: mu = {fmt_value(s.get('mu'), s.get('mu_err'))}, "
            f"phi = {fmt_value(s.get('phi'), s.get('phi_err'))}, z = {fmt_value(s.get('z'), s.get('z_err'))}, "
            f"I* = {fmt_value(s.get('I_center'), s.get('I_center_err'))}, wall time {s.get('wall_time_s', 0):.1f} s")
