"""The shared start across engines (compression.shared = "nscd") against each
engine's own compression, on several samples (run on demand; JSON to
benchmarks/results/bench_shared_start_<date>.json).

Per sample (scene.seed): one NSCD run (its compression is NSCD's own; the key
ignores compression.shared, so one stored compression serves both), one LAMMPS
run that compresses its own sample ("own") and one that starts from NSCD's
packing relaxed under the load by its ordinary compression stage ("nscd").
Every run is an ordinary ``xval run`` (summary.json with the analysis) with a
private compression store, one at a time under ``nice -n 10``.

Recorded per run: the steady mu, phi, z_window (with their errors), h0, the
compression steps (for the shared start: the relaxation's length) and wall
times, the 1-minute load; per sample the series of mu = sigma_xy / sigma_yy
(contact stress) and h binned by strain (bins of BIN strain). Reported: the
shared - own LAMMPS differences of the steady values (mean over the samples
+- the scatter's standard error, and each difference against its two runs'
errors), and the paired variance of the NSCD - LAMMPS differences at equal
strain: per strain bin the variance over the samples of (NSCD - LAMMPS), for
the shared and the own start, averaged over the bins of a strain range.

Usage: .venv/bin/python benchmarks/bench_shared_start.py [--seeds 1,2,3,4,5]
       [--strain 3] [--inertial 0.02] [--work DIR] [--out FILE]
"""
from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from xval.engine_api import json_text  # noqa: E402
from xval.scene import DEFAULT_SCENE_PATH  # noqa: E402

#: the strain bins of the paired series [-]
BIN = 0.1
#: steady values compared (summary.json keys; *_err their errors)
KEYS = ("mu", "phi", "z_window", "mu_wall", "I_center", "h_mean")
#: strain ranges of the paired-variance average: (from, to)
RANGES = ((0.0, 0.5), (0.5, 1.0), (1.0, 2.0), (2.0, 1e9))


def run_one(engine: str, seed: int, shared: str, a, work: Path) -> Path:
    out = work / f"s{seed}_{engine}_{shared}"
    if (out / "summary.json").exists():
        return out
    sets = [f"scene.seed={seed}", f"run.strain={a.strain!r}", f"loading.inertial_number={a.inertial!r}",
            f"compression.shared={shared}"] + list(a.set)
    cmd = ["nice", "-n", "10", sys.executable, "-m", "xval.cli", "run", str(DEFAULT_SCENE_PATH),
           "--engine", engine, "--out", str(out), "--force", "--quiet",
           "--compression-cache", str(work / "store")]
    for s in sets:
        cmd += ["--set", s]
    t0 = time.perf_counter()
    load = os.getloadavg()[0]
    env = dict(os.environ, PYTHONPATH=str(ROOT))      # this tree's code (a snapshot of it, say)
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=str(ROOT), env=env)
    (out / "bench_run.json").write_text(json.dumps({"cmd": cmd, "rc": r.returncode, "load_1min": load,
                                                    "wall_s": time.perf_counter() - t0,
                                                    "stderr_tail": r.stderr[-2000:]}))
    if not (out / "summary.json").exists():
        print(f"  run failed: {' '.join(cmd)}\n{r.stderr[-1500:]}", file=sys.stderr)
    return out


def binned(out: Path, strain: float) -> dict:
    """mu = sigma_xy / sigma_yy and h of the shear series, mean per strain bin."""
    from xval.trajectory import STAGE_SHEAR, open_trajectory
    with open_trajectory(out / "trajectory.h5") as t:
        s = t.series()
    m = s["stage"] == STAGE_SHEAR
    g = s["strain"][m]
    st = s["stress_contact"][m]
    mu = st[:, 2] / st[:, 1]
    h = s["h"][m]
    edges = np.arange(0.0, strain + BIN / 2, BIN)
    k = np.digitize(g, edges) - 1
    nb = len(edges) - 1
    res = {"mu": [], "h": []}
    for b in range(nb):
        sel = k == b
        res["mu"].append(float(mu[sel].mean()) if sel.any() else math.nan)
        res["h"].append(float(h[sel].mean()) if sel.any() else math.nan)
    res["strain_mid"] = [float(x) for x in 0.5 * (edges[:-1] + edges[1:])]
    return res


def record(out: Path, strain: float) -> dict:
    s = json.loads((out / "summary.json").read_text())
    b = json.loads((out / "bench_run.json").read_text())
    rec = {k: s.get(k) for k in KEYS}
    rec.update({f"{k}_err": s.get(f"{k}_err") for k in KEYS})
    rec.update({"h0_d": s["h0"] / s["d_nominal"], "compression_steps": s["solver"].get("compression_steps"),
                "compression_settled": s["solver"].get("compression_settled"),
                "compression_time_s": s.get("compression_time_s"), "wall_time_s": s.get("wall_time_s"),
                "steady_from": s.get("steady_from"), "too_short": s.get("too_short"),
                "load_1min": b["load_1min"], "run_wall_s": b["wall_s"],
                "compression": s.get("compression"), "series": binned(out, strain)})
    return rec


def analyse(runs: dict, seeds: list[int]) -> dict:
    out: dict = {"shared_minus_own": {}, "paired_variance": {}}
    for k in KEYS:
        d, z = [], []
        for sd in seeds:
            a, b = runs.get(f"s{sd}_lammps_nscd"), runs.get(f"s{sd}_lammps_own")
            if not a or not b or a.get(k) is None or b.get(k) is None:
                continue
            d.append(a[k] - b[k])
            ea, eb = a.get(f"{k}_err"), b.get(f"{k}_err")
            if ea is not None and eb is not None and math.isfinite(ea) and math.isfinite(eb):
                z.append((a[k] - b[k]) / math.hypot(ea, eb))
        if d:
            n = len(d)
            out["shared_minus_own"][k] = {
                "n": n, "mean": float(np.mean(d)),
                "se": float(np.std(d, ddof=1) / math.sqrt(n)) if n > 1 else None,
                "per_sample": d, "z_per_sample": z}
    for q in ("mu", "h"):
        per = {}
        for start in ("nscd", "own"):
            diffs = []
            for sd in seeds:
                a, b = runs.get(f"s{sd}_nscd_nscd"), runs.get(f"s{sd}_lammps_{start}")
                if not a or not b:
                    continue
                x, y = np.array(a["series"][q]), np.array(b["series"][q])
                n = min(len(x), len(y))
                diffs.append(x[:n] - y[:n])
            if len(diffs) < 2:
                continue
            n = min(len(v) for v in diffs)
            D = np.array([v[:n] for v in diffs])
            var = np.nanvar(D, axis=0, ddof=1)
            mid = np.array(next(iter(runs.values()))["series"]["strain_mid"][:n])
            per[start] = {"var_by_bin": [float(v) for v in var], "strain_mid": [float(v) for v in mid],
                          "mean_diff_by_bin": [float(v) for v in np.nanmean(D, axis=0)],
                          "by_range": {f"{lo:g}-{hi:g}": float(np.nanmean(var[(mid >= lo) & (mid < hi)]))
                                       for lo, hi in RANGES if np.any((mid >= lo) & (mid < hi))}}
        if "nscd" in per and "own" in per:
            per["ratio_shared_over_own"] = {r: per["nscd"]["by_range"][r] / per["own"]["by_range"][r]
                                            for r in per["nscd"]["by_range"]}
        out["paired_variance"][q] = per
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1,2,3,4,5")
    ap.add_argument("--strain", type=float, default=3.0)
    ap.add_argument("--inertial", type=float, default=0.02)
    ap.add_argument("--set", action="append", default=[], help="more scene overrides")
    ap.add_argument("--runs", default="nscd:nscd,lammps:nscd,lammps:own",
                    help="engine:start pairs run per seed (e.g. nscd:nscd alone)")
    ap.add_argument("--work", default="/tmp/xval_bench_shared")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" /
                                         f"bench_shared_start_{time.strftime('%Y%m%d')}.json"))
    a = ap.parse_args(argv)
    seeds = [int(s) for s in a.seeds.split(",")]
    work = Path(a.work)
    work.mkdir(parents=True, exist_ok=True)
    res = {"benchmark": "bench_shared_start", "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
           "scene": "xval/data/default.toml", "seeds": seeds, "strain": a.strain, "inertial_number": a.inertial,
           "set": a.set, "bin": BIN, "machine": {"cpus": os.cpu_count()},
           "method": "per seed: NSCD, LAMMPS own compression, LAMMPS from NSCD's packing (compression.shared "
                     "= nscd); xval run one at a time under nice -n 10, private compression store",
           "runs": {}}
    for sd in seeds:
        for engine, shared in (r.split(":") for r in a.runs.split(",")):
            name = f"s{sd}_{engine}_{shared}"
            print(f"{time.strftime('%H:%M:%S')} {name} (load {os.getloadavg()[0]:.1f})", flush=True)
            out = run_one(engine, sd, shared, a, work)
            if (out / "summary.json").exists():
                res["runs"][name] = record(out, a.strain)
            res["analysis"] = analyse(res["runs"], seeds)
            Path(a.out).write_text(json_text(res))
    print(json.dumps(res["analysis"]["shared_minus_own"], indent=1)[:3000])
    return 0


if __name__ == "__main__":
    sys.exit(main())
