"""``xval demo``: the main job on the small embedded default scene.

The default scene at three inertial numbers in every available engine (one
sweep into ``DIR/runs``), then the comparison (``DIR/report``) and a side-by-side
table of every engine's values (``DIR/demo.txt``, also printed).
"""
from __future__ import annotations

import json
import os
import shutil
import sys
import time
from pathlib import Path

from .engine_api import atomic_write_text
from .engines import NAMES, ORDER
from .runner import EXIT_FAIL, EXIT_INTERRUPTED, EXIT_OK, BadInput, NotAvailable, available_engines, fmt_value
from .scene import DEFAULT_SCENE_PATH, load_scene

__all__ = ["DEMO_INERTIAL_NUMBERS", "DEMO_KEYS", "cmd_demo"]

#: the summary values of the side-by-side table, each with its error key (None: none)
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
    from . import sweep as sw
    from compare.judge import CompareInputError, judge, load_runs, pair_runs
    from compare.report import write_report
    from compare.verdict import load_tolerances
    out = Path(args.out)
    if args.resume and args.force:
        raise BadInput("--resume and --force exclude each other")
    if out.exists() and not out.is_dir():
        raise BadInput(f"--out {out}: exists and is not a directory")
    engines = available_engines(NAMES, "demo")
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
            by_I[I].items(), key=lambda kv: ORDER[kv[0]]))))
    return "\n\n".join(blocks)


def _side_by_side(summaries: dict[str, dict]) -> str:
    names = list(summaries)
    w = 22
    lines = ["quantity".ljust(18) + "".join(n.ljust(w) for n in names)]
    for key, err in DEMO_KEYS:
        row = key.ljust(18)
        for n in names:
            s = summaries[n]
            row += (fmt_value(s.get(key), s.get(err)) if err else fmt_value(s.get(key))).ljust(w)
        lines.append(row)
    return "\n".join(lines)
