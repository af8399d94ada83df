"""Does a cheaper NLGS criterion change the physics? (run on demand; JSON out)

The issue's 600-disk plane-shear scene (Sigma = 1e4 Pa, I_e = 0.01, counter-moving
rough walls, dt = 1e-4 s; the default scene with n = 600) is run end to end with
``xval run --engine nscd`` (compression, shear, the shared analysis) once per
NLGS configuration (tolerance, or any [nscd] settings), each from the same seed. The summaries' mu, phi, z, z_raw,
I*, h (with their block errors) and the steady profiles (v_x / v, phi, z per
layer) are compared against the tightest tolerance: differences over the
combined standard error, and the solver cost (sweeps, cap share, wall time per
unit strain measured by the run itself).

Usage: .venv/bin/python benchmarks/study_nscd_tolerance.py [--tol 1e-4,1e-3,2e-3,3e-3]
       [--strain 12] [--steady-from 2] [--out /tmp/xval_tol_study] [--jobs 1]
       [--config LABEL:key=value,key=value ...]   (the first --config is the reference)

The solver study in results/nscd_solver_study_20261213T042118.json:
  --strain 12 --steady-from 2 --jobs 2
  --config gs_extrap4_tol1e-4:nscd.tolerance=1e-4,nscd.relax=1.0,nscd.extrapolate_every=4,nscd.iter_max=1000
  --config gs_extrap4_tol1e-3:nscd.tolerance=1e-3,nscd.relax=1.0,nscd.extrapolate_every=4
  --config sor1.7_tol1e-3:nscd.tolerance=1e-3,nscd.relax=1.7,nscd.extrapolate_every=0
  --config gs_extrap4_tol3e-3:nscd.tolerance=3e-3,nscd.relax=1.0,nscd.extrapolate_every=4

The time-step study in results/nscd_tolerance_study_20261213T055902.json (same
scene, strain 12, averages over 2-12, reference dt = 2.5e-5 s):
  --config dt_2.5e-5:nscd.dt=2.5e-5 --config dt_5e-5:nscd.dt=5e-5
  --config dt_1e-4:nscd.dt=1e-4 --config dt_2e-4:nscd.dt=2e-4
mu, phi, I* and the v_x profile agree with the reference within about 2 combined
standard errors for dt <= 1e-4 s (the default); at 2e-4 s phi is off by 3.1 and
the v_x profile by 3.0 (rms). z grows by about 0.038 per doubling of dt
(3.010, 3.049, 3.088, 3.120), z_raw by about 0.064, with no plateau down to
2.5e-5 s: a contact counts when an impulse passed in the step (docs/spec/method.md §5).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import h5py
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
SCENE = ROOT / "inputs" / "default.toml"
#: the default scene grown to 600 disks (height holding the placement grid, as
#: bench_nscd.scene_for(600))
SETS = ["particles.n=600", "geometry.length=25", "geometry.height=51.4"]
KEYS = ("mu", "mu_wall", "phi", "z", "z_raw", "I_center", "h_mean")


def run_one(label: str, sets: list[str], strain: float, steady_from: float, out: Path) -> Path:
    d = out / label
    cmd = [sys.executable, "-m", "xval.cli", "run", str(SCENE), "--engine", "nscd", "--out", str(d),
           "--quiet"]
    for s in SETS + sets + [f"run.strain={strain!r}", f"run.steady_from={steady_from!r}"]:
        cmd += ["--set", s]
    if (d / "summary.json").exists():
        return d
    if d.exists():
        cmd.append("--resume")
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, cwd=ROOT)
    (d / "wall_s.txt").write_text(f"{time.perf_counter() - t0}\n")
    return d


def parse_configs(tols: str, configs: list[str]) -> dict[str, list[str]]:
    """``LABEL:key=value,key=value`` configurations, or one per tolerance."""
    if configs:
        out = {}
        for c in configs:
            label, _, rest = c.partition(":")
            out[label] = [x for x in rest.split(",") if x]
        return out
    return {f"tol_{float(t):g}": [f"nscd.tolerance={float(t)!r}"] for t in tols.split(",")}


def _val(summary: dict, key: str):
    v = summary.get(key)
    e = summary.get(f"{key}_err")
    if isinstance(v, dict):
        v, e = v.get("value"), v.get("err", v.get("error"))
    return v, e


def profiles(d: Path, steady_from: float, n_layers: int = 16, blocks: int = 8) -> dict:
    """Steady layer profiles with block errors, from the trajectory's frames:
    v_x / v and phi in ``n_layers`` layers between the wall rows (height over h,
    so frames with different h line up); errors from ``blocks`` contiguous blocks."""
    from compare.coarse import layer_mean, layer_packing_fraction
    from xval.trajectory import open_trajectory
    vx, ph = [], []
    with open_trajectory(d / "trajectory.h5") as t:
        v = float(json.loads((d / "summary.json").read_text())["wall_speed"])
        r = t.radius[: t.n_grains]
        for fr in t.frames(stage=1):
            if fr.strain < steady_from:
                continue
            yb = float(t.wall_reference[0, 1] + fr.bottom_shift[1])
            edges = yb + np.linspace(0.0, 1.0, n_layers + 1) * fr.h
            y = fr.position[:, 1]
            vx.append(layer_mean(edges, y, fr.velocity[:, 0])[0] / v)
            ph.append(layer_packing_fraction(edges, y, r, t.length))
    out = {}
    for name, a in (("v_x_over_v", np.array(vx)), ("phi", np.array(ph))):
        b = np.array([c.mean(axis=0) for c in np.array_split(a, blocks)])
        out[name] = b.mean(axis=0)
        out[f"{name}_err"] = b.std(axis=0, ddof=1) / np.sqrt(blocks)
    out["frames"] = len(vx)
    return out


def compare(a: dict, b: dict) -> dict:
    """Profile differences over the combined block errors, per profile."""
    res = {}
    for k in ("v_x_over_v", "phi"):
        se = np.sqrt(a[f"{k}_err"] ** 2 + b[f"{k}_err"] ** 2)
        ok = np.isfinite(se) & (se > 0)
        zz = (b[k] - a[k])[ok] / se[ok]
        res[k] = {"max_abs_z": float(np.max(np.abs(zz))), "rms_z": float(np.sqrt(np.mean(zz ** 2))),
                  "layers": int(ok.sum()), "max_abs_diff": float(np.max(np.abs(b[k] - a[k])))}
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tol", default="3e-3,2e-3,1e-3,1e-4")
    ap.add_argument("--config", action="append", default=[],
                    help="LABEL:key=value,... (repeatable; the first is the reference); "
                         "default: one configuration per --tol, the smallest the reference")
    ap.add_argument("--strain", type=float, default=12.0)
    ap.add_argument("--out", default="/tmp/xval_tol_study")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--steady-from", type=float, default=2.0, help="strain where averages start")
    ap.add_argument("--set", action="append", default=[], help="extra scene overrides")
    a = ap.parse_args(argv)
    cfg = parse_configs(a.tol, a.config)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    labels = list(cfg)
    with ThreadPoolExecutor(a.jobs) as ex:
        dirs = dict(zip(labels, ex.map(lambda k: run_one(k, cfg[k] + a.set, a.strain, a.steady_from,
                                                         out), labels)))
    if a.config:
        ref = labels[0]
    else:
        ref = min(labels, key=lambda k: float(cfg[k][0].split("=")[1]))
    rows = []
    ref_sum = json.loads((dirs[ref] / "summary.json").read_text())
    prof = {k: profiles(dirs[k], a.steady_from) for k in labels}
    for k in labels:
        sm = json.loads((dirs[k] / "summary.json").read_text())
        wall = float((dirs[k] / "wall_s.txt").read_text()) if (dirs[k] / "wall_s.txt").exists() else None
        row = {"label": k, "sets": cfg[k], "dir": str(dirs[k]), "solver": sm.get("solver"),
               "wall_time_s": sm.get("wall_time_s"), "process_wall_s": wall,
               "wall_s_per_unit_strain": (sm["wall_time_s"] / sm["strain"]
                                          if sm.get("wall_time_s") and sm.get("strain") else None),
               "max_overlap_d": sm.get("max_overlap"), "mean_overlap_d": sm.get("mean_overlap")}
        for q in KEYS:
            v, e = _val(sm, q)
            rv, re_ = _val(ref_sum, q)
            row[q] = v
            row[f"{q}_err"] = e
            if None not in (v, e, rv, re_) and k != ref:
                row[f"{q}_z_vs_ref"] = (v - rv) / float(np.hypot(e, re_))
        if k != ref:
            row["profiles_vs_ref"] = compare(prof[ref], prof[k])
        row["profiles"] = {q: np.asarray(v).tolist() for q, v in prof[k].items()}
        rows.append(row)
        print(json.dumps({q: row[q] for q in row if q not in ("profiles", "solver")}, default=str),
              flush=True)
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / f"nscd_tolerance_study_{time.strftime('%Y%m%dT%H%M%S')}.json"
    path.write_text(json.dumps({"benchmark": "nscd_tolerance_study", "scene": str(SCENE), "sets": SETS,
                                "strain": a.strain, "steady_from": a.steady_from, "reference": ref,
                                "machine": {"platform": platform.platform(), "cpu_count": os.cpu_count(),
                                            "load": os.getloadavg()},
                                "results": rows}, indent=2, default=str) + "\n")
    print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
