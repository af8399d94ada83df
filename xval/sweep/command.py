"""``xval sweep SWEEP.toml --out DIR``: the command."""
from __future__ import annotations

import os
from pathlib import Path

from ..runner import EXIT_OK, BadInput, warn
from .cost import dry_run
from .execution import run_sweep
from .plan import load_sweep

__all__ = ["cmd_sweep"]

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
        warn(plan.warnings)
        print(dry_run(plan, out, workers, force=args.force))
        return EXIT_OK
    return run_sweep(plan, out, workers, dask=args.dask, force=args.force, quiet=args.quiet)
