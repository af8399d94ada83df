"""Benchmark of the LAMMPS pipeline: atom-steps per second and wall time per disk
per unit strain of the shear stage, for N disks and 1 or 2 MPI ranks.

Run on demand (not a test)::

    python benchmarks/bench_md.py --sizes 500 1000 2000 --ranks 1 2 --strain 0.05

Writes ``benchmarks/results/bench_md_lammps.json`` (one record per run, with the
machine: CPU count, load average before each run). Each scene is the default
scene (kappa 1e4, I_e = 0.01, e = 0.1, R = 0.5, k = 1.7, counter-moving walls)
scaled to N disks in a square-ish cell (L = sqrt(N) d); compression is shortened
(max_wall_speed 5 m/s, settle tolerance 0.05, at most 0.4 s) because only the
shear stage is timed. Its wall time includes the pipeline's own overhead
(overlap sampling every 100 steps, frames, series), i.e. what a user gets.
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
from xval.engine_api import RunOptions  # noqa: E402
from xval.scene import DEFAULT_SCENE_PATH, load_scene  # noqa: E402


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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[500, 1000, 2000, 4000, 8000, 16000])
    ap.add_argument("--ranks", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--strain", type=float, default=0.05)
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "bench_md_lammps.json"))
    args = ap.parse_args(argv)
    if not L.available():
        print("bench_md: LAMMPS not available", file=sys.stderr)
        return 3
    records = []
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    for n in args.sizes:
        scene = bench_scene(n, args.strain)
        for ranks in args.ranks:
            load = os.getloadavg()
            with tempfile.TemporaryDirectory() as tmp:
                t0 = time.perf_counter()
                res = L.run(scene, Path(tmp) / "run", RunOptions(quiet=True, mpi=ranks))
                total = time.perf_counter() - t0
            n_atoms = n + 2 * scene.n_wall * scene.walls.rows
            rec = {
                "engine": "lammps", "n": n, "n_atoms": n_atoms, "ranks": ranks,
                "strain": res.strain, "shear_steps": res.steps, "shear_wall_s": res.wall_time_s,
                "compression_steps": res.solver["compression_steps"],
                "compression_wall_s": res.compression_time_s, "total_wall_s": total,
                "atom_steps_per_s": res.steps * n_atoms / res.wall_time_s,
                "wall_s_per_disk_per_strain": res.wall_time_s / (n * res.strain),
                "lammps_run_s": res.solver["shear_lammps_run_time_s"],
                "lammps_atom_steps_per_s": res.steps * n_atoms / res.solver["shear_lammps_run_time_s"],
                "dt": res.solver["dt"], "kappa": res.solver["kappa"],
                "machine": {"cpus": os.cpu_count(), "loadavg_before": load,
                            "platform": platform.platform()},
                "lammps": res.versions.get("engine_version"),
            }
            records.append(rec)
            print(f"N = {n:6d} ranks {ranks}: {rec['atom_steps_per_s']:.3g} atom-steps/s, "
                  f"{rec['wall_s_per_disk_per_strain']:.3g} s per disk per strain "
                  f"(LAMMPS alone {rec['lammps_atom_steps_per_s']:.3g}; shear {res.steps} steps in {res.wall_time_s:.1f} s; load {load[0]:.1f})",
                  flush=True)
            out.write_text(json.dumps({"benchmark": "bench_md", "records": records}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
