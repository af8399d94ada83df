"""Benchmark of the MD pipelines (LAMMPS, LIGGGHTS): atom-steps per second and wall
time per disk per unit strain of the shear stage, for N disks and 1 or 2 MPI ranks.

Run on demand (not a test)::

    python benchmarks/bench_md.py --sizes 500 1000 2000 --ranks 1 2 --strain 0.05
    python benchmarks/bench_md.py --engine liggghts --quick

``--engine lammps|liggghts|both`` picks the pipeline(s) (default lammps);
``--quick`` is N = 500 only, one rank, strain 0.02 (a smoke-size figure).
Writes ``benchmarks/results/bench_md_<engine>.json`` (``bench_md_<engine>_quick.json``
with --quick; one record per run, with the machine: CPU count, load average
before each run). Each scene is the default scene (kappa 1e4, I_e = 0.01, e = 0.1,
R = 0.5, k = 1.7, counter-moving walls) scaled to N disks in a square-ish cell
(L = sqrt(N) d); compression is shortened (max_wall_speed 5 m/s, settle
tolerance 0.05, at most 0.4 s) because only the shear stage is timed. Its wall
time includes the pipeline's own overhead (LAMMPS: overlap sampling every 100
steps, frames, series; LIGGGHTS: the stdin round trips, frames, series), i.e.
what a user gets; ``engine_run_s`` (LAMMPS only) is the time inside LAMMPS ``run``.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from md_reference import lammps as L  # noqa: E402
from md_reference import liggghts as G  # noqa: E402
from xval.engine_api import RunOptions  # noqa: E402
from xval.scene import DEFAULT_SCENE_PATH, SceneError, load_scene  # noqa: E402

ENGINES = {"lammps": L, "liggghts": G}

#: --quick: sizes, ranks, strain
QUICK = ([500], [1], 0.02)


def bench_scene(n: int, strain: float):
    """The default scene scaled to n disks (square-ish cell)."""
    length = max(10.0, math.sqrt(n))
    # loose box: the placement grid holds n disks (pitch 1.05 d_max = 1.4 d)
    ncol = int(length / 1.4)
    height = 1.4 * (math.ceil(n / ncol) + 1) + 1.5
    return load_scene(DEFAULT_SCENE_PATH, [
        f"particles.n={n}", f"geometry.length={length}", f"geometry.height={height}",
        f"run.strain={strain}", "run.output_every=0.01", "compression.max_wall_speed=5.0",
        "compression.settle_tolerance=0.05", "compression.max_time=0.4"])


def bench_one(engine: str, n: int, ranks: int, strain: float) -> dict:
    """One shear run of ``engine`` on the n-disk scene -> a benchmark record."""
    mod = ENGINES[engine]
    scene = bench_scene(n, strain)
    load = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        res = mod.run(scene, Path(tmp) / "run", RunOptions(quiet=True, mpi=ranks))
        total = time.perf_counter() - t0
    n_atoms = n + 2 * scene.n_wall * scene.walls.rows
    engine_s = res.solver.get("shear_lammps_run_time_s")
    return {
        "engine": engine, "n": n, "n_atoms": n_atoms, "ranks": ranks,
        "strain": res.strain, "shear_steps": res.steps, "shear_wall_s": res.wall_time_s,
        "compression_steps": res.solver["compression_steps"],
        "compression_wall_s": res.compression_time_s, "total_wall_s": total,
        "atom_steps_per_s": res.steps * n_atoms / res.wall_time_s,
        "wall_s_per_disk_per_strain": res.wall_time_s / (n * res.strain),
        "engine_run_s": engine_s,
        "engine_atom_steps_per_s": res.steps * n_atoms / engine_s if engine_s else None,
        "dt": res.solver["dt"], "kappa": res.solver["kappa"],
        "machine": {"cpus": os.cpu_count(), "loadavg_before": load,
                    "platform": platform.platform()},
        "engine_version": res.versions.get("engine_version"),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--engine", choices=["lammps", "liggghts", "both"], default="lammps")
    ap.add_argument("--quick", action="store_true",
                    help="N = 500 only, one rank, strain 0.02 (overrides --sizes/--ranks/--strain)")
    ap.add_argument("--sizes", type=int, nargs="+", default=[500, 1000, 2000, 4000, 8000, 16000])
    ap.add_argument("--ranks", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--strain", type=float, default=0.05)
    ap.add_argument("--out", default=None,
                    help="JSON file (one engine) or folder (both); default benchmarks/results/")
    args = ap.parse_args(argv)
    if args.quick:
        args.sizes, args.ranks, args.strain = QUICK
    engines = ["lammps", "liggghts"] if args.engine == "both" else [args.engine]
    results = ROOT / "benchmarks" / "results"
    code = 0
    for engine in engines:
        if not ENGINES[engine].available():
            print(f"bench_md: {engine} not available", file=sys.stderr)
            code = 3
            continue
        name = f"bench_md_{engine}{'_quick' if args.quick else ''}.json"
        if args.out is None:
            out = results / name
        else:
            out = Path(args.out) / name if args.engine == "both" else Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        records = []
        for n in args.sizes:
            for ranks in args.ranks:
                try:
                    rec = bench_one(engine, n, ranks, args.strain)
                except SceneError as e:  # e.g. --mpi without mpirun for LIGGGHTS
                    print(f"bench_md: {engine} N = {n} ranks {ranks} skipped: {e}", file=sys.stderr)
                    continue
                records.append(rec)
                alone = (f"engine alone {rec['engine_atom_steps_per_s']:.3g}; "
                         if rec["engine_atom_steps_per_s"] else "")
                print(f"{engine:8s} N = {n:6d} ranks {ranks}: {rec['atom_steps_per_s']:.3g} atom-steps/s, "
                      f"{rec['wall_s_per_disk_per_strain']:.3g} s per disk per strain ({alone}shear "
                      f"{rec['shear_steps']} steps in {rec['shear_wall_s']:.1f} s; load "
                      f"{rec['machine']['loadavg_before'][0]:.1f})", flush=True)
                out.write_text(json.dumps({"benchmark": "bench_md", "engine": engine,
                                           "quick": bool(args.quick), "records": records}, indent=1))
    return code


if __name__ == "__main__":
    sys.exit(main())
