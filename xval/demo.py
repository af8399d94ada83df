"""``xval demo``: the main job on the small embedded default scene, ending in a verdict.

The default scene (like for like in every engine: e = 0.1, disc inertia) run in
NSCD and LAMMPS on :data:`DEMO_REPLICAS` samples at each of
:data:`DEMO_INERTIAL_NUMBERS`, sheared to :data:`DEMO_STRAIN` (one sweep into
``DIR/runs``), then the comparison (``DIR/report``) and a side-by-side table of
both engines' replica means (``DIR/demo.txt``, also printed). The design is
chosen from measured costs and errors (docs/results/demo-design.md): paired samples let
the scatter of the NSCD - MD differences give honest errors where single runs
this short cannot (phi, I*, the profile); 8 samples at strain 9 decide phi (it drifts
slowly: a run holds few independent values of it); I_e = 0.02 is the densest inertial
number whose MD runs fit the 10-minute budget (MD costs ~1/I_e per unit strain), with
LAMMPS at dt = 0.05 t_c (:data:`DEMO_SETTINGS`). LIGGGHTS integrates sphere inertia, so it is not paired
with these disc-inertia runs (``xval compare`` pairs it with LAMMPS runs of
``md.inertia = "sphere"``). Exit with the verdict: 0 pass, 1 fail, 3 inconclusive.
"""
from __future__ import annotations

import json
import math
import os
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from .engine_api import atomic_write_text
from .engines import ORDER
from .runner import (EXIT_FAIL, EXIT_INTERRUPTED, VERDICT_EXIT, BadInput, NotAvailable,
                     available_engines, fmt_value)
from .scene import DEFAULT_SCENE_PATH, load_scene

__all__ = ["DEMO_ENGINES", "DEMO_INERTIAL_NUMBERS", "DEMO_REPLICAS", "DEMO_STRAIN", "DEMO_SETTINGS", "DEMO_KEYS",
           "cmd_demo"]

#: the summary values of the side-by-side table
DEMO_KEYS = ("mu", "mu_wall", "phi", "z_window", "I_center", "z", "z_raw", "rattler_fraction",
             "h_mean", "sigma_yy", "max_overlap", "wall_time_s", "compression_time_s")

#: the demo's design (docs/results/demo-design.md): engines paired like for like, inertial numbers,
#: samples (replica pairs) per point, shear strain of every run, and the settings it adds to the
#: default scene: LAMMPS at dt = 0.05 t_c (2.5x fewer steps than the default 0.02; on 8 paired
#: samples it moved mu by +0.003 +- 0.002, phi by +0.0001 +- 0.0005, z_window by -0.002 +- 0.004,
#: all within a sixth of their margins)
DEMO_ENGINES = ("nscd", "lammps")
DEMO_INERTIAL_NUMBERS = (0.02,)
DEMO_REPLICAS = 8
DEMO_STRAIN = 9.0
DEMO_SETTINGS = ("md.dt_fraction=0.05",)

DEMO_SWEEP = """# xval demo: the embedded default scene in NSCD and LAMMPS on {replicas} samples per inertial number
[sweep]
name = "demo"
base = {base}
engines = {engines}
replicas = {replicas}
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
    from compare.verdict_text import verdict_text
    out = Path(args.out)
    if args.resume and args.force:
        raise BadInput("--resume and --force exclude each other")
    if out.exists() and not out.is_dir():
        raise BadInput(f"--out {out}: exists and is not a directory")
    engines = available_engines(DEMO_ENGINES, "demo")
    if len(engines) < 2:
        raise NotAvailable("demo: needs NSCD and LAMMPS")
    scene = load_scene(DEFAULT_SCENE_PATH, args.set or [])  # bad --set: exit 2 before anything is written
    if out.exists() and args.force:
        shutil.rmtree(out)
    out.mkdir(parents=True, exist_ok=True)
    samples = getattr(args, "samples", None) or DEMO_REPLICAS
    strain = getattr(args, "strain", None) or DEMO_STRAIN
    if samples < 1 or not strain > 0:
        raise BadInput("demo: --samples must be >= 1 and --strain > 0")
    sets = [f"run.strain={strain!r}", *DEMO_SETTINGS] + list(args.set or [])
    text = DEMO_SWEEP.format(base=json.dumps(str(DEFAULT_SCENE_PATH)), engines=json.dumps(engines),
                             sets=json.dumps(sets), replicas=samples,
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
    secs = time.perf_counter() - t0
    head = (f"xval demo: the default scene ({scene.particles.n} disks, e = {scene.particles.restitution:g}, "
            f"disc inertia) in {' and '.join(engines)} "
            f"on {samples} samples at I_e = {', '.join(f'{v:g}' for v in DEMO_INERTIAL_NUMBERS)}, "
            f"strain {strain:g}{''.join(f', {x}' for x in DEMO_SETTINGS)}; {len(pairs)} sample pairs, "
            f"runs {secs / 60:.1f} min")
    table = head + "\n\n" + _demo_tables(pairs) + "\n\n" + verdict_text(rep) + "\n\nreport: " + str(page)
    print(table)
    atomic_write_text(out / "demo.txt", table + "\n")
    if rc != 0:
        print(f"demo: some runs failed (sweep exit {rc}); the verdict is over the runs that completed",
              file=sys.stderr)
        return EXIT_FAIL
    return VERDICT_EXIT[rep["verdict"]]


def _demo_tables(pairs) -> str:
    """Per inertial number: each engine's mean over its samples, +- the standard error of
    that mean from the samples' scatter (the runs' own errors where there is one sample)."""
    by_I: dict[float, dict[str, dict[str, dict]]] = {}
    for p in pairs:
        for r in (p.a, p.b):
            by_I.setdefault(r.summary.get("I_nominal"), {}).setdefault(r.engine, {})[r.label] = r.summary
    blocks = []
    for I in sorted(k for k in by_I if k is not None):
        eng = dict(sorted(by_I[I].items(), key=lambda kv: ORDER.get(kv[0], 9)))
        n = max(len(v) for v in eng.values())
        blocks.append(f"I_e = {I:g} (mean over {n} sample{'s' * (n > 1)} +- its scatter)\n"
                      + _side_by_side(eng))
    return "\n\n".join(blocks)


def _mean(summaries: list[dict], key: str) -> str:
    x = np.array([float(s[key]) for s in summaries if isinstance(s.get(key), (int, float))])
    x = x[np.isfinite(x)]
    if not len(x):
        return "nan"
    if len(x) == 1:
        return fmt_value(float(x[0]), summaries[0].get(key + "_err"))
    return fmt_value(float(x.mean()), float(x.std(ddof=1) / math.sqrt(len(x))))


def _side_by_side(by_engine: dict[str, dict[str, dict]]) -> str:
    names = list(by_engine)
    w = 22
    lines = ["quantity".ljust(20) + "".join(n.ljust(w) for n in names)]
    for key in DEMO_KEYS:
        lines.append(key.ljust(20) + "".join(_mean(list(by_engine[n].values()), key).ljust(w)
                                             for n in names))
    return "\n".join(lines)
