"""The ``xval`` command line and run orchestration.

The only module allowed to import every package: it loads the scene, hands it
to an engine (which writes ``trajectory.h5``), asks ``compare`` for the
observables, and writes ``summary.json`` last, by an atomic rename.

Exit codes (docs/spec/interfaces.md): 0 success; 1 comparison outside tolerance or a
physically failed run; 2 bad input; 3 not available yet; 130 interrupted.
"""
from __future__ import annotations

import argparse
import importlib
import json
import math
import shutil
import sys
import time
from pathlib import Path

from . import __version__
from .engine_api import EngineError, PhysicalFailure, RunOptions, atomic_write_text, json_text
from .scene import DEFAULT_SCENE_PATH, SceneError, load_scene

ENGINES = {
    "nscd": "nscd.simulation",
    "lammps": "md_reference.lammps",
    "liggghts": "md_reference.liggghts",
}

EXIT_OK, EXIT_FAIL, EXIT_BAD_INPUT, EXIT_NOT_AVAILABLE, EXIT_INTERRUPTED = 0, 1, 2, 3, 130


class BadInput(Exception):
    """Bad command-line input: one line, exit 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2
        raise BadInput(message)


def _engine_module(name: str):
    if name not in ENGINES:
        raise BadInput(f"--engine: unknown engine {name!r} (known: {', '.join(ENGINES)})")
    try:
        return importlib.import_module(ENGINES[name])
    except ModuleNotFoundError as e:
        if e.name and (e.name == ENGINES[name] or ENGINES[name].startswith(e.name + ".")):
            return None
        raise


def _prepare_out(out: Path, resume: bool, force: bool, dry: bool = False) -> None:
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
    mod = _engine_module(engine)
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

    The caller has validated ``out`` (:func:`_prepare_out`).
    """
    mod = check_engine(scene, engine, options)
    out.mkdir(parents=True, exist_ok=True)
    (out / "scene.toml").write_text(scene.to_toml())
    _test_fail_hook(out)
    result = mod.run(scene, out, options)
    from compare.analysis import summarize
    summary = summarize(out / "trajectory.h5", scene, result, engine=engine)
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


class NotAvailable(Exception):
    """A subcommand or engine not there yet: one line, exit 3."""


# --------------------------------------------------------------------------
# subcommands
# --------------------------------------------------------------------------

def cmd_run(args) -> int:
    scene = load_scene(args.scene, args.set or [])
    out = Path(args.out)
    if args.mpi < 1:
        raise BadInput("--mpi: must be >= 1")
    fclib = _parse_steps(args.export_fclib) if args.export_fclib else ()
    opts = RunOptions(resume=args.resume, mpi=args.mpi, export_fclib=fclib, quiet=args.quiet)
    _prepare_out(out, args.resume, args.force, dry=True)
    check_engine(scene, args.engine, opts)  # bad input -> exit 2 before touching DIR
    _prepare_out(out, args.resume, args.force)
    summary = run_scene(scene, args.engine, out, opts)
    if not args.quiet:
        print(_summary_line(summary))
    return EXIT_OK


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


def _fmt(v, err=_NO_ERR, digits=4):
    """``v +- err``; a quantity whose error is expected but NaN (series too short for an
    honest error, summary.json's ``too_short``) shows ``(no error: too short)``."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "nan"
    if err is _NO_ERR:
        return f"{v:.{digits}g}"
    if err is None or not isinstance(err, (int, float)) or not math.isfinite(err):
        return f"{v:.{digits}g} (too short)"
    return f"{v:.{digits}g} +- {err:.2g}"


def _summary_line(s: dict) -> str:
    return (f"{s['engine']}: mu = {_fmt(s.get('mu'), s.get('mu_err'))}, "
            f"phi = {_fmt(s.get('phi'), s.get('phi_err'))}, z = {_fmt(s.get('z'), s.get('z_err'))}, "
            f"I* = {_fmt(s.get('I_center'), s.get('I_center_err'))}, wall time {s.get('wall_time_s', 0):.1f} s")


DEMO_KEYS = [("mu", "mu_err"), ("mu_wall", "mu_wall_err"), ("phi", "phi_err"), ("z", "z_err"),
             ("z_raw", None), ("rattler_fraction", None), ("I_nominal", None), ("I_center", None),
             ("h_mean", None), ("sigma_yy", None), ("max_overlap", None), ("wall_time_s", None)]


#: the demo's state points: three inertial numbers between 0.003 and 0.05 (ratio 3)
DEMO_INERTIAL_NUMBERS = (0.004, 0.012, 0.036)

DEMO_SWEEP = """# xval demo: the embedded default scene in every available engine at three inertial numbers
[sweep]
name = "demo"
base = {base}
engines = {engines}
replicas = 1
set = {sets}

[[axis]]
key = "loading.inertial_number"
values = {values}
"""


def cmd_demo(args) -> int:
    """``xval demo``: the default scene at three I_e in every engine (one sweep), then the
    comparison and its report. Exit 0 when the runs completed, whatever the verdict."""
    import os
    from . import sweep as sw
    from compare.judge import CompareInputError, judge, load_runs, pair_runs
    from compare.report import write_report
    from compare.verdict import load_tolerances
    out = Path(args.out)
    if args.resume and args.force:
        raise BadInput("--resume and --force exclude each other")
    if out.exists() and not out.is_dir():
        raise BadInput(f"--out {out}: exists and is not a directory")
    engines = []
    for engine in ENGINES:
        mod = _engine_module(engine)
        if mod is None or (hasattr(mod, "available") and not mod.available()):
            print(f"demo: engine {engine} not available, skipped", file=sys.stderr)
            continue
        engines.append(engine)
    if len(engines) < 2:
        raise NotAvailable("demo: needs NSCD and at least one MD engine")
    load_scene(DEFAULT_SCENE_PATH, args.set or [])  # bad --set: exit 2 before anything is written
    if out.exists() and args.force:
        shutil.rmtree(out)
    out.mkdir(parents=True, exist_ok=True)
    text = DEMO_SWEEP.format(base=json.dumps(str(DEFAULT_SCENE_PATH)), engines=json.dumps(engines),
                             sets=json.dumps(list(args.set or [])),
                             values=json.dumps(list(DEMO_INERTIAL_NUMBERS)))
    sweep_file = out / "demo_sweep.toml"
    sweep_file.write_text(text)
    workers = len(os.sched_getaffinity(0))
    plan = sw.load_sweep(sweep_file, [], workers=workers)
    t0 = time.perf_counter()
    rc = sw.run_sweep(plan, out / "runs", workers, quiet=args.quiet)
    if rc == EXIT_INTERRUPTED:
        raise KeyboardInterrupt
    try:
        pairs = pair_runs(load_runs([out / "runs"]), strict=False)
    except CompareInputError as e:
        print(f"demo: nothing to compare ({e})", file=sys.stderr)
        return EXIT_FAIL
    rep = judge(pairs, load_tolerances())
    cmd = "xval demo --out " + str(out) + "".join(f" --set {s}" for s in (args.set or []))
    page = write_report(rep, out / "report", command=cmd)
    table = _demo_tables(pairs) + "\n\n" + _verdict_table(rep)
    print(table)
    atomic_write_text(out / "demo.txt", table + "\n")
    print(f"demo: {len(pairs)} pairs in {time.perf_counter() - t0:.0f} s; verdict {rep['verdict']}; "
          f"report {page}", file=sys.stderr)
    return EXIT_OK if rc == EXIT_OK else EXIT_FAIL


def _verdict_table(rep: dict) -> str:
    lines = [f"verdict: {rep['verdict']}"]
    w = max([len(r["quantity"]) for r in rep["table"]] + [8])
    for r in rep["table"]:
        lines.append(f"  {r['quantity']:<{w}}  {r['engines']:<20} {r['status']:<13} {r['worst']['reason']}")
    return "\n".join(lines)


def _demo_tables(pairs) -> str:
    """Per inertial number: every engine's summary values side by side."""
    by_I: dict[float, dict[str, dict]] = {}
    for p in pairs:
        for r in (p.a, p.b):
            by_I.setdefault(r.summary.get("I_nominal"), {})[r.engine] = r.summary
    blocks = []
    for I in sorted(k for k in by_I if k is not None):
        blocks.append(f"I_e = {I:g}\n" + _side_by_side(dict(sorted(
            by_I[I].items(), key=lambda kv: list(ENGINES).index(kv[0])))))
    return "\n\n".join(blocks)


def _side_by_side(summaries: dict[str, dict]) -> str:
    names = list(summaries)
    w = 22
    lines = ["quantity".ljust(18) + "".join(n.ljust(w) for n in names)]
    for key, err in DEMO_KEYS:
        row = key.ljust(18)
        for n in names:
            s = summaries[n]
            row += (_fmt(s.get(key), s.get(err)) if err else _fmt(s.get(key))).ljust(w)
        lines.append(row)
    return "\n".join(lines)


def cmd_sweep(args) -> int:
    """``xval sweep``: validate the whole sweep first (exit 2, nothing run), then run it."""
    import os
    from . import sweep as sw
    if args.workers is not None and args.workers < 1:
        raise BadInput("--workers: must be >= 1")
    if args.dask and args.workers is not None:
        raise BadInput("--workers: only for the local pool (not with --dask)")
    workers = args.workers or len(os.sched_getaffinity(0))
    try:
        plan = sw.load_sweep(args.sweep, args.set or [], workers=None if args.dask else workers)
        out = Path(args.out)
        if args.dry_run:
            print(sw.dry_run(plan, out, workers, force=args.force))
            return EXIT_OK
        return sw.run_sweep(plan, out, workers, dask=args.dask, force=args.force, quiet=args.quiet)
    except sw.NotAvailable as e:  # xval.cli's class: another one when run as python -m xval.cli
        raise NotAvailable(str(e)) from None


def _read_pairs(path: str) -> list[tuple[str, str]]:
    """A --pairs file: TOML ``pairs = [["run label a", "run label b"], ...]``."""
    import tomllib
    try:
        doc = tomllib.loads(Path(path).read_text())
    except FileNotFoundError:
        raise BadInput(f"--pairs {path}: no such file") from None
    except tomllib.TOMLDecodeError as e:
        raise BadInput(f"--pairs {path}: not valid TOML ({e})") from None
    pairs = doc.get("pairs")
    if (not isinstance(pairs, list) or not pairs or set(doc) != {"pairs"}
            or not all(isinstance(p, list) and len(p) == 2 and all(isinstance(x, str) for x in p)
                       for p in pairs)):
        raise BadInput(f"--pairs {path}: expected only pairs = [[\"label a\", \"label b\"], ...]")
    return [(a, b) for a, b in pairs]


def cmd_compare(args) -> int:
    """``xval compare``: pair, judge, report; exit 0 all pass, 1 any fail or inconclusive."""
    import shlex
    from compare.judge import CompareInputError, judge, load_runs, pair_runs
    from compare.report import write_report
    from compare.verdict import ToleranceError, load_tolerances
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise BadInput(f"--out {out}: exists and is not a directory")
    try:
        tol = load_tolerances(args.tolerances)
        spec = _read_pairs(args.pairs) if args.pairs else None
        pairs = pair_runs(load_runs(args.dirs), spec)
    except (CompareInputError, ToleranceError) as e:
        raise BadInput(str(e)) from None
    rep = judge(pairs, tol)
    cmd = ["xval", "compare", *args.dirs, "--out", str(out)]
    if args.tolerances:
        cmd += ["--tolerances", args.tolerances]
    if args.pairs:
        cmd += ["--pairs", args.pairs]
    page = write_report(rep, out, command=shlex.join(cmd))
    if not args.quiet:
        w = max([len(r["quantity"]) for r in rep["table"]] + [8])
        for r in rep["table"]:
            print(f"{r['quantity']:<{w}}  {r['engines']:<20} {r['status']:<13} {r['worst']['reason']}")
        print(f"report: {page}")
    bad = [f"{r['quantity']} ({r['engines']}) {r['status']}" for r in rep["table"] if r["status"] != "pass"]
    if bad:
        print(f"xval compare: verdict {rep['verdict']}: " + "; ".join(bad), file=sys.stderr)
        return EXIT_FAIL
    return EXIT_OK


def cmd_bench(args) -> int:
    """``xval bench``: a sweep over solver / contact-model settings on one scene (xval.bench),
    then cost and error of every setting against one reference (compare.bench). Exit 0 when
    every run completed, 1 when some failed (the analysis uses the rest), 2 bad input."""
    import os
    import tempfile
    from . import bench as bn
    from . import sweep as sw
    from compare.bench import BenchInputError, analyse, write_outputs
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise BadInput(f"--out {out}: exists and is not a directory")
    if args.workers < 1:
        raise BadInput("--workers: must be >= 1")
    engines = None
    if args.engines:
        engines = [e.strip() for e in args.engines.split(",") if e.strip()]
        for e in engines:
            if e not in ENGINES:
                raise BadInput(f"--engines: unknown engine {e!r} (known: {', '.join(ENGINES)})")
    if args.replicas is not None and args.replicas < 1:
        raise BadInput("--replicas: must be >= 1")
    grid = bn.bench_grid(args.scene, args.quick, args.set or [], args.axis or [], engines)
    if args.replicas is not None:
        grid["replicas"] = args.replicas
    avail = []
    for e in grid["engines"]:
        mod = _engine_module(e)
        if mod is None or (hasattr(mod, "available") and not mod.available()):
            if engines:
                raise NotAvailable(f"bench: engine {e} is not available")
            print(f"bench: engine {e} not available, skipped", file=sys.stderr)
            continue
        avail.append(e)
    grid["engines"] = avail
    if "nscd" not in avail and args.reference == "nscd":
        raise BadInput("--reference nscd: the bench has no nscd engine")
    text = bn.sweep_text(args.scene, grid, args.set or [])
    with tempfile.TemporaryDirectory() as td:  # validate the whole grid before DIR is touched
        tmp = Path(td) / "bench_sweep.toml"
        tmp.write_text(text)
        checked = sw.load_sweep(tmp, [], workers=args.workers)
    if args.dry_run:  # the runs and their estimated cost; nothing written
        print(sw.dry_run(checked, out / "sweep", args.workers, force=args.force))
        return EXIT_OK
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench.json").unlink(missing_ok=True)  # never a stale result beside a new sweep
    atomic_write_text(out / "bench_sweep.toml", text)
    plan = sw.load_sweep(out / "bench_sweep.toml", [], workers=args.workers)
    before = bn.machine_facts()
    t0 = time.perf_counter()
    with bn.LoadSampler() as load:
        rc = sw.run_sweep(plan, out / "sweep", args.workers, force=args.force, quiet=args.quiet)
    if rc == EXIT_INTERRUPTED:
        raise KeyboardInterrupt
    after = bn.machine_facts()
    try:
        rep = analyse(out / "sweep", reference=args.reference, load_samples=load.samples)
    except BenchInputError as e:
        print(f"xval bench: {e}", file=sys.stderr)
        return EXIT_FAIL
    rep["scene"] = str(Path(args.scene).resolve())
    rep["grid"] = grid
    rep["machine"] = {**{k: v for k, v in before.items() if k != "loadavg"},
                      "loadavg_before": before["loadavg"], "loadavg_after": after["loadavg"],
                      "workers": args.workers, "sweep_wall_s": time.perf_counter() - t0,
                      "load1_during": [min((x[1] for x in load.samples), default=None),
                                       max((x[1] for x in load.samples), default=None)]}
    write_outputs(rep, out)
    if not args.quiet:
        print((out / "bench.md").read_text())
    print(f"bench: {len(rep['points'])} settings; {out / 'bench.json'}", file=sys.stderr)
    return EXIT_OK if rc == EXIT_OK else EXIT_FAIL


def cmd_study(args) -> int:
    """``xval study``: one study of docs/spec/method.md §7 (xval.study), its report by compare.study_report."""
    import shlex
    from . import study
    from compare.study_report import write_study_report
    if args.list:
        print(study.list_text())
        return EXIT_OK
    if not args.out:
        study.check_args(args.name, args.scale)  # a bad NAME or scale is named first
        raise BadInput("study: --out DIR is required")
    cmd = shlex.join(["xval", "study", args.name or "", "--out", args.out, "--scale", args.scale])
    from . import sweep as sw
    try:  # bad input is a SceneError (exit 2), nothing written
        return study.run_study(args.name, args.out, args.scale, args.workers, args.quiet, args.force,
                               report=write_study_report, command=cmd)
    except sw.NotAvailable as e:  # xval.cli's class: another one when run as python -m xval.cli
        raise NotAvailable(str(e)) from None


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="xval", description="Cross-validate NSCD against soft-contact MD on plane shear.")
    p.add_argument("--version", action="version", version=f"xval {__version__}")
    sub = p.add_subparsers(dest="command", metavar="{run,sweep,compare,bench,study,demo}", parser_class=_Parser)

    r = sub.add_parser("run", help="run one scene with one engine")
    r.add_argument("scene", help="scene file (TOML)")
    r.add_argument("--engine", required=True, help="nscd | lammps | liggghts")
    r.add_argument("--out", required=True, help="run directory")
    r.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scene key (dotted path)")
    r.add_argument("--resume", action="store_true", help="continue an interrupted run")
    r.add_argument("--force", action="store_true", help="start over in an existing directory")
    r.add_argument("--mpi", type=int, default=1, help="MPI ranks (MD engines)")
    r.add_argument("--export-fclib", metavar="STEPS", help="NSCD: export these steps as FCLIB problems")
    r.add_argument("--quiet", action="store_true", help="no progress output")
    r.set_defaults(func=cmd_run)

    s = sub.add_parser("sweep", help="run a family of scenes on several engines (resumable)")
    s.add_argument("sweep", help="sweep file (TOML)")
    s.add_argument("--out", required=True, help="sweep directory (rerun the command to continue it)")
    s.add_argument("--workers", type=int, default=None,
                   help="cores of the local pool [all]; jobs are scheduled by their cores")
    s.add_argument("--dask", metavar="ADDRESS",
                   help="submit the runs to this Dask scheduler (tcp://host:8786 or a scheduler file)")
    s.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a key of the base scene")
    s.add_argument("--dry-run", action="store_true", help="list the runs and their estimated cost; run nothing")
    s.add_argument("--force", action="store_true", help="start the sweep directory over")
    s.add_argument("--quiet", action="store_true", help="no progress output")
    s.set_defaults(func=cmd_sweep)

    c = sub.add_parser("compare", help="equivalence verdict and report for runs on identical samples")
    c.add_argument("dirs", nargs="+", help="run directories, sweep directories or stored references")
    c.add_argument("--tolerances", help="tolerance file (TOML) [compare/data/tolerances.toml]")
    c.add_argument("--pairs", help="TOML file naming the pairs explicitly (runs on different samples)")
    c.add_argument("--out", required=True, help="report directory (report.html, report.json, figures/)")
    c.add_argument("--quiet", action="store_true", help="print only the verdict line")
    c.set_defaults(func=cmd_compare)

    b = sub.add_parser("bench", help="run time against error (work-precision)")
    b.add_argument("scene", help="scene file (TOML)")
    b.add_argument("--out", required=True, help="bench directory (rerun the command to continue it)")
    b.add_argument("--quick", action="store_true", help="the small grid (8 runs) instead of the full one")
    b.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a key of the scene")
    b.add_argument("--axis", action="append", metavar="KEY=V1,V2",
                   help="replace a grid axis (nscd.dt, nscd.tolerance, nscd.iter_max, "
                        "nscd.extrapolate_every, md.stiffness, md.dt_fraction; absolute values)")
    b.add_argument("--engines", help="comma-separated engines [the grid's: quick nscd,lammps]")
    b.add_argument("--replicas", type=int, help="samples per setting [the grid's: quick 1, full 2]")
    b.add_argument("--reference", choices=("nscd", "md_rigid"), default="nscd",
                   help="the reference the errors are measured against [nscd: tightest NSCD setting]")
    b.add_argument("--workers", type=int, default=1, help="cores of the pool [1: cost is one core's]")
    b.add_argument("--force", action="store_true", help="start the bench directory over")
    b.add_argument("--dry-run", action="store_true", help="list the runs and their estimated cost; run nothing")
    b.add_argument("--quiet", action="store_true", help="no progress output")
    b.set_defaults(func=cmd_bench)

    st = sub.add_parser("study", help="one of the source's reference studies (docs/spec/method.md §7)")
    st.add_argument("name", nargs="?", help="study name (see --list)")
    st.add_argument("--out", help="study directory")
    st.add_argument("--scale", default="reduced", help="reduced (about an hour on 2 cores) | full (a cluster's)")
    st.add_argument("--list", action="store_true", help="list the studies")
    st.add_argument("--workers", type=int, default=None, help="cores of the local pool [all]")
    st.add_argument("--force", action="store_true", help="start the study directory over")
    st.add_argument("--quiet", action="store_true", help="no progress output")
    st.set_defaults(func=cmd_study)

    d = sub.add_parser("demo", help="the main job on the small embedded default scene")
    d.add_argument("--out", default="xval-demo", help="output directory [xval-demo]")
    d.add_argument("--set", action="append", metavar="KEY=VALUE")
    d.add_argument("--resume", action="store_true")
    d.add_argument("--force", action="store_true")
    d.add_argument("--quiet", action="store_true")
    d.set_defaults(func=cmd_demo)
    return p


def main(argv: list[str] | None = None) -> int:
    from .engine_api import install_interrupt_flag
    install_interrupt_flag()  # Ctrl-C reaches the engines even if an exception swallowed it
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        if not getattr(args, "command", None):
            parser.print_help()
            return EXIT_BAD_INPUT
        return args.func(args)
    except (BadInput, SceneError) as e:
        print(f"xval: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except NotAvailable as e:
        print(f"xval: {e}", file=sys.stderr)
        return EXIT_NOT_AVAILABLE
    except PhysicalFailure as e:
        print(f"xval: run failed: {e}", file=sys.stderr)
        return EXIT_FAIL
    except EngineError as e:
        print(f"xval: engine error: {e}", file=sys.stderr)
        return EXIT_FAIL
    except KeyboardInterrupt:
        print("\nxval: interrupted; the run directory can be continued with --resume", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
