"""Benchmark of ``xval sweep``: its overhead per run against ``xval run`` alone, and the
local pool's throughput at 1 and 2 workers.

Run on demand (not a test)::

    python benchmarks/bench_sweep.py                 # about 2-4 minutes on 2 cores
    python benchmarks/bench_sweep.py --runs 4 --strain 0.5 --n 60

The scene is the tests' small one (``--n`` disks, ``--strain``, NSCD). Each run is
a fresh process either way, so the sweep's cost is what it adds around the runs:
its own start and validation (``fixed_s``, once per sweep: the interpreter, the
plan, check_engine for each scene) and its bookkeeping per run (``per_run_s``:
index writes, the log, the poll loop, reading the summary back). Measured as

    fixed_s   = wall time of ``xval sweep --dry-run`` on the same file
    per_run_s = (sweep wall - fixed_s - sum of the same runs by ``xval run``) / runs

with ``xval run`` and ``xval sweep --workers 1`` interleaved over ``--reps``
repetitions (medians), so both see the same machine load. The overhead of a run of
T seconds in a sweep of K runs is (per_run_s + fixed_s / K) / T; the JSON gives it
for T = 60 s and K = 1 and 10. Throughput: one sweep of ``--runs`` runs at 1 and at
2 workers (runs per minute). Writes ``benchmarks/results/bench_sweep.json``.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"

BASE = """
[base.scene]
name = "bench"
seed = 3
[base.particles]
n = {n}
d_min = 0.010
d_max = 0.020
[base.walls]
roughness_ratio = 0.5
spacing_factor = 1.7
bottom = "counter"
[base.geometry]
length = {length}
height = {height}
[base.loading]
pressure = 1e4
inertial_number = 0.01
[base.run]
strain = {strain}
"""


def _wall(cmd: list[str]) -> float:
    t = time.perf_counter()
    subprocess.run(cmd, cwd=ROOT, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=60, help="disks [60]")
    ap.add_argument("--strain", type=float, default=0.4, help="shear strain of each run [0.4]")
    ap.add_argument("--runs", type=int, default=3, help="runs per sweep (replicas) [3]")
    ap.add_argument("--reps", type=int, default=2, help="interleaved repetitions [2]")
    ap.add_argument("--out", default=str(RESULTS / "bench_sweep.json"))
    a = ap.parse_args(argv)
    py = sys.executable
    side = max(12, int(round((a.n / 60) ** 0.5 * 12)))
    base = BASE.format(n=a.n, strain=a.strain, length=side, height=side)
    rec = {"benchmark": "bench_sweep", "n": a.n, "strain": a.strain, "runs": a.runs, "reps": a.reps,
           "engine": "nscd",
           "machine": {"cpus": os.cpu_count(), "platform": platform.platform(),
                       "loadavg_before": list(os.getloadavg())}}
    with tempfile.TemporaryDirectory(prefix="xval_bench_sweep_") as tmp:
        tmp = Path(tmp)
        sweep = tmp / "bench.toml"
        sweep.write_text(f'[sweep]\nname = "bench"\nengines = ["nscd"]\nreplicas = {a.runs}\n{base}')
        scenes = []
        for k in range(a.runs):  # the very scenes the sweep runs
            p = tmp / f"scene{k}.toml"
            from xval.sweep import load_sweep
            p.write_text(load_sweep(sweep).runs[k].scene.to_toml())
            scenes.append(p)
        # warm numba's cache before timing anything
        _wall([py, "-m", "xval.cli", "run", str(scenes[0]), "--engine", "nscd", "--out",
               str(tmp / "warm"), "--quiet"])
        alone, swept, dry = [], [], []
        for rep in range(a.reps):
            t_runs = 0.0
            for k, p in enumerate(scenes):
                t_runs += _wall([py, "-m", "xval.cli", "run", str(p), "--engine", "nscd", "--out",
                                 str(tmp / f"alone{rep}_{k}"), "--quiet"])
            alone.append(t_runs)
            dry.append(_wall([py, "-m", "xval.cli", "sweep", str(sweep), "--out", str(tmp / "dry"),
                              "--dry-run"]))
            swept.append(_wall([py, "-m", "xval.cli", "sweep", str(sweep), "--out",
                                str(tmp / f"sweep{rep}"), "--workers", "1", "--quiet"]))
        fixed = statistics.median(dry)
        per_run = [(s - fixed - r) / a.runs for s, r in zip(swept, alone)]
        t_run = statistics.median(alone) / a.runs
        idx = json.loads((tmp / "sweep0" / "sweep.json").read_text())
        summ = [json.loads((tmp / "sweep0" / r["summary"]).read_text()) for r in idx["runs"]]
        rec.update({
            "xval_run_wall_s": alone, "sweep_wall_s": swept, "dry_run_wall_s": dry,
            "run_wall_s_mean": t_run,
            "run_inside_s_mean": statistics.mean(s["wall_time_s"] + s["compression_time_s"] for s in summ),
            "fixed_s": fixed, "per_run_s": statistics.median(per_run), "per_run_s_all": per_run,
            "overhead_per_run_fraction_here": statistics.median(per_run) / t_run,
        })
        for K in (1, 10):
            rec[f"overhead_fraction_60s_runs_K{K}"] = (max(0.0, rec["per_run_s"]) + fixed / K) / 60.0
        # throughput of the pool
        thr = {}
        for w in (1, 2):
            t = _wall([py, "-m", "xval.cli", "sweep", str(sweep), "--out", str(tmp / f"thr{w}"),
                       "--workers", str(w), "--quiet"])
            thr[str(w)] = {"wall_s": t, "runs_per_min": 60.0 * a.runs / t}
        rec["throughput"] = thr
        rec["speedup_2_workers"] = thr["1"]["wall_s"] / thr["2"]["wall_s"]
    rec["machine"]["loadavg_after"] = list(os.getloadavg())
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(rec, indent=1) + "\n")
    print(json.dumps({k: v for k, v in rec.items() if not isinstance(v, list)}, indent=1))
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    sys.exit(main())
