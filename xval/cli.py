"""The ``xval`` command line: the parser and the dispatch to each command.

Every subcommand's handler lives in the app module of its command and is named
here as ``"module:function"`` (imported only when that command runs, so that
``xval run`` loads no sweep or report code): a new command is a subparser with
``set_defaults(func="xval.<module>:cmd_<name>")``. The handlers raise the
errors of :mod:`xval.runner`; :func:`main` maps them to the exit codes
(docs/spec/interfaces.md): 0 success (a verdict: pass); 1 a verdict of fail, or a
physically failed run; 2 bad input; 3 a verdict of inconclusive; 4 not available;
130 interrupted.
"""
from __future__ import annotations

import os
import signal
import sys


def _early_sigint(signum, frame):  # a Ctrl-C while the imports below run: main() stops cleanly
    _EARLY_SIGINT.append(signum)


#: SIGINTs that arrived before main() installed its handler (during the imports, ~1 s on a
#: loaded machine): without this a Ctrl-C there printed an import traceback and the process
#: died by the signal (rc -2; issue 26, fault matrix run-sigint)
_EARLY_SIGINT: list = []
if (signal.getsignal(signal.SIGINT) is signal.default_int_handler
        or (signal.getsignal(signal.SIGINT) is signal.SIG_IGN and os.environ.get("XVAL_HANDLE_SIGINT") == "1")):
    signal.signal(signal.SIGINT, _early_sigint)

import argparse  # noqa: E402
import importlib  # noqa: E402

from . import __version__  # noqa: E402
from .engine_api import EngineError, PhysicalFailure  # noqa: E402
from .runner import (EXIT_BAD_INPUT, EXIT_FAIL, EXIT_INTERRUPTED, EXIT_NOT_AVAILABLE, BadInput,  # noqa: E402
                     NotAvailable)
from .scene import SceneError  # noqa: E402

__all__ = ["build_parser", "main"]


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2
        raise BadInput(message)


def _handler(ref: str):
    """``"module:function"`` -> the function."""
    mod, name = ref.split(":")
    return getattr(importlib.import_module(mod), name)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="xval", description="Cross-validate NSCD against soft-contact MD on plane shear.")
    p.add_argument("--version", action="version", version=f"xval {__version__}")
    sub = p.add_subparsers(dest="command", metavar="{run,sweep,compare,decide,bench,study,demo}", parser_class=_Parser)

    r = sub.add_parser("run", help="run one scene with one engine")
    r.add_argument("scene", help="scene file (TOML)")
    r.add_argument("--engine", required=True, help="nscd | lammps | liggghts")
    r.add_argument("--out", required=True, help="run directory")
    r.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scene key (dotted path)")
    r.add_argument("--resume", action="store_true", help="continue an interrupted run")
    r.add_argument("--force", action="store_true", help="start over in an existing directory")
    r.add_argument("--wait", action="store_true",
                   help="if another process is writing the run directory, wait for it "
                        "(default: exit 2 naming its pid)")
    r.add_argument("--mpi", type=int, default=1, help="MPI ranks (MD engines)")
    r.add_argument("--export-fclib", metavar="STEPS", help="NSCD: export these steps as FCLIB problems")
    r.add_argument("--quiet", action="store_true", help="no progress output")
    r.add_argument("--compression-cache", metavar="DIR",
                   help="compression store: start the shear from a stored compression of the same "
                        "sample, load and engine physics, or store this run's ('off': none) "
                        "[$XVAL_COMPRESSION_CACHE, else ~/.cache/xval/compressed]")
    r.set_defaults(func="xval.runner:cmd_run")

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
    s.set_defaults(func="xval.sweep:cmd_sweep")

    c = sub.add_parser("compare", help="equivalence verdict and report for runs on identical samples")
    c.add_argument("dirs", nargs="+", help="run directories, sweep directories or stored references")
    c.add_argument("--tolerances", help="tolerance file (TOML) [compare/data/tolerances.toml]")
    c.add_argument("--pairs", help="TOML file naming the pairs explicitly (runs on different samples)")
    c.add_argument("--out", required=True, help="report directory (report.html, report.json, figures/)")
    c.add_argument("--allow-unlike", action="store_true",
                   help="let pairs whose contact physics differ (restitution, inertia, damping) "
                        "enter the overall verdict")
    c.add_argument("--quiet", action="store_true", help="print only the verdict line")
    c.set_defaults(func="xval.comparison:cmd_compare")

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
    b.set_defaults(func="xval.bench:cmd_bench")

    st = sub.add_parser("study", help="one of the source's reference studies (docs/spec/method.md §7)")
    st.add_argument("name", nargs="?", help="study name (see --list)")
    st.add_argument("--out", help="study directory")
    st.add_argument("--scale", default="reduced",
                    help="classroom (<= 5 min on 2 cores) | reduced (about an hour on 2 cores) | full (a cluster's)")
    st.add_argument("--list", action="store_true", help="list the studies")
    st.add_argument("--workers", type=int, default=None, help="cores of the local pool [all]")
    st.add_argument("--force", action="store_true", help="start the study directory over")
    st.add_argument("--dry-run", action="store_true",
                    help="list the study's runs priced at its measured rates (inputs/studies/costs.json); run nothing")
    st.add_argument("--quiet", action="store_true", help="no progress output")
    st.set_defaults(func="xval.study:cmd_study")

    dc = sub.add_parser("decide", help="judge a sweep, then extend or replicate what is inconclusive, "
                                       "within a time budget (group-sequential)")
    dc.add_argument("sweep", help="sweep file (TOML), as for xval sweep")
    dc.add_argument("--out", required=True, help="decision directory (r0/ the sweep, extra/, decide.json, decide.txt)")
    dc.add_argument("--budget", type=float, required=True, metavar="MIN",
                    help="wall-clock minutes the whole decision may take (rounds that do not fit are shrunk or not started)")
    dc.add_argument("--looks", type=int, default=4, help="most looks (judgements) per point [4]")
    dc.add_argument("--workers", type=int, help="runs at a time [all cores]")
    dc.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a key of the sweep's base scene")
    dc.add_argument("--tolerances", help="tolerance file (TOML) [compare/data/tolerances.toml]")
    dc.add_argument("--allow-unlike", action="store_true", help="let unlike pairs enter the verdict")
    dc.add_argument("--dry-run", action="store_true", help="print the first round's runs and costs; run nothing")
    dc.add_argument("--force", action="store_true", help="start the decision directory over")
    dc.add_argument("--quiet", action="store_true", help="no progress output")
    dc.set_defaults(func="xval.decide:cmd_decide")

    d = sub.add_parser("demo", help="the main job on the small embedded default scene")
    d.add_argument("--out", default="xval-demo", help="output directory [xval-demo]")
    d.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a key of the default scene")
    d.add_argument("--samples", type=int, help="sample pairs (the design's: 4; fewer decide less)")
    d.add_argument("--strain", type=float, help="shear strain of every run (the design's: 9)")
    d.add_argument("--resume", action="store_true")
    d.add_argument("--force", action="store_true")
    d.add_argument("--quiet", action="store_true")
    d.set_defaults(func="xval.demo:cmd_demo")
    return p


def main(argv: list[str] | None = None) -> int:
    """The program; as the program itself (``argv`` None: the console script, ``python -m
    xval.cli``) a SIGINT after the command ended is ignored, so the exit code stays what
    happened (a late Ctrl-C during the interpreter's teardown killed it: rc -2)."""
    rc = _main(argv)
    if argv is None:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    return rc


def _main(argv: list[str] | None) -> int:
    from .engine_api import install_interrupt_flag
    try:
        install_interrupt_flag()  # Ctrl-C reaches the engines even if an exception swallowed it
        if _EARLY_SIGINT:  # a Ctrl-C while the program started: stopped before doing anything
            del _EARLY_SIGINT[:]
            raise KeyboardInterrupt
        parser = build_parser()
        args = parser.parse_args(argv)
        if not getattr(args, "command", None):
            parser.print_help()
            return EXIT_BAD_INPUT
        return _handler(args.func)(args)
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
