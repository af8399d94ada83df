#!/usr/bin/env python
"""NSCD time step against overlap and bias, with and without the position projection
(``nscd.stabilisation``; issue 24 item 1).

Runs ``xval run --engine nscd`` on the headline scene (inputs/bench/headline.toml:
600 disks, I_e = 0.01) for each (dt, stabilisation, tolerance) of the grid, one
run at a time, and records per run: the exit status (a run stopped at the
overlap limit exits 1, its message kept), the max and mean overlap [d]
(mid-step configuration, every shear step), mu, phi, z, z_window with their
errors, the sweeps per step, the projection's sweeps, largest displacement and
work against the load (and that work over the walls' drive work), the energy
closure, the shear wall time, its cost in s per disk per unit strain and the
1-minute load before and after. Biases are taken against the committed
reference (NSCD dt 1e-4 s, tol 1e-3, strain 8, two replicas:
``benchmarks/results/xval_bench_headline_600_strain8_20261217.json``) with the
combined error sqrt(err^2 + err_ref^2), and against the committed dt 5e-4 s
point of that bench.

The detection distance follows dt (the input bound: the walls may move at most
d_ver / 4 per step): 0.2 d up to 5e-4 s, 0.4 d to 1.5e-3 s, 0.6 d above;
it changes which pairs are candidates, not the contact law.

Usage::

    nice -n 10 .venv/bin/python benchmarks/bench_nscd_dt.py --out DIR \
        [--strain 4] [--runs p1.5e-3,n1.5e-3,...] [--json benchmarks/results/X.json]

A run name is <p|e|n><dt>[t<tol>]: p = "projection", e = "projection_end",
n = "none" (e.g. p1.5e-3, n5e-4, p1.5e-3t1e-2).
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

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "inputs" / "bench" / "headline.toml"
REF = ROOT / "benchmarks" / "results" / "xval_bench_headline_600_strain8_20261217.json"
STAB = {"p": "projection", "e": "projection_end", "n": "none"}
DEFAULT_RUNS = ("p1.5e-3,n1.5e-3,p2e-3,p1e-3,n1e-3,p5e-4,n5e-4,n2e-3,e1.5e-3,p1.5e-3t1e-2")
QUANTITIES = ("mu", "phi", "z", "z_window", "mu_wall")


def parse_name(name: str) -> dict:
    stab = STAB[name[0]]
    rest = name[1:]
    tol = 1e-3
    if "t" in rest:
        rest, t = rest.split("t")
        tol = float(t)
    dt = float(rest)
    return {"stabilisation": stab, "dt": dt, "tolerance": tol}


def dver_for(dt: float) -> float:
    return 0.2 if dt <= 5e-4 else (0.4 if dt <= 1.5e-3 else 0.6)


def reference_points() -> dict:
    d = json.loads(REF.read_text())
    ref = d["reference"]["quantities"]
    p5 = next(p for p in d["points"] if p["engine"] == "nscd"
              and p["settings"] == {"nscd.dt": 5e-4, "nscd.tolerance": 1e-3})
    return {"reference": {k: ref[k] for k in ref}, "reference_point": d["reference"]["point"],
            "dt5e-4_tol1e-3": {k: p5["values"][k] for k in p5["values"]},
            "dt5e-4_tol1e-3_max_overlap_d": p5["max_overlap_per_d"],
            "source": str(REF.relative_to(ROOT))}


def one_run(name: str, out: Path, strain: float) -> dict:
    s = parse_name(name)
    run_dir = out / name
    cmd = [sys.executable, "-m", "xval.cli", "run", str(SCENE), "--engine", "nscd", "--out",
           str(run_dir), "--force", "--quiet", "--compression-cache", "off",
           "--set", f"nscd.dt={s['dt']}", "--set", f"nscd.tolerance={s['tolerance']}",
           "--set", f"nscd.verlet_distance={dver_for(s['dt'])}",
           "--set", f"nscd.stabilisation={s['stabilisation']}",
           "--set", f"run.strain={strain}", "--set", "run.steady_from=1.0"]
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    rec = {"name": name, **s, "verlet_distance_d": dver_for(s["dt"]), "strain_asked": strain,
           "rc": p.returncode, "wall_s_total": time.perf_counter() - t0, "load1_before": load0,
           "load1_after": os.getloadavg()[0]}
    if p.returncode != 0:
        rec["message"] = (p.stderr.strip().splitlines() or [""])[-1]
        return rec
    summ = json.loads((run_dir / "summary.json").read_text())
    sol = summ["solver"]
    rec.update({
        "strain": summ["strain"], "steps": summ["steps"], "wall_s_shear": summ["wall_time_s"],
        "cost": summ["wall_time_s"] / (summ["n_particles"] * summ["strain"]),
        "max_overlap_d": summ["max_overlap"], "mean_overlap_d": summ["mean_overlap"],
        "sweeps_mean": sol["sweeps_mean"], "cap_fraction": sol["cap_fraction"],
        "contacts_mean": sol["contacts_mean"], "updates_per_strain": sol["updates"] / summ["strain"],
        "first_step_max_overlap_d": first_step_overlap(run_dir, summ["d_nominal"]),
        "values": {q: {"value": summ.get(q), "err": summ.get(q + "_err")} for q in QUANTITIES},
        "energy": {k: summ["energy_balance"].get(k) for k in
                   ("closure", "work_drive", "work_external", "dissipated", "kinetic_change",
                    "dissipation_min_increment")},
    })
    for k in ("projection_work", "projection_sweeps_mean", "projection_max_displacement"):
        if k in sol:
            rec[k] = sol[k]
    if "projection_work" in sol and summ["energy_balance"].get("work_drive"):
        rec["projection_work_over_drive"] = sol["projection_work"] / summ["energy_balance"]["work_drive"]
    return rec


def first_step_overlap(run_dir: Path, d: float) -> list:
    """The largest overlap of the first shear step and of every later one [d]."""
    import h5py
    import numpy as np
    with h5py.File(run_dir / "trajectory.h5", "r") as f:
        t = f["solver_steps"]
        ov = t["max_overlap"][:][t["stage"][:] == 1] / d
    return [float(ov[0]), float(ov[1:].max())] if len(ov) > 1 else [float(ov.max())]


def biases(rec: dict, refs: dict) -> None:
    if "values" not in rec:
        return
    for label in ("reference", "dt5e-4_tol1e-3"):
        out = {}
        for q in ("mu", "phi", "z", "z_window"):
            v = rec["values"][q]
            r = refs[label].get(q)
            if v["value"] is None or r is None:
                continue
            e = math.hypot(v["err"] or 0.0, r["err"] or 0.0)
            out[q] = {"bias": v["value"] - r["value"], "err": e,
                      "err_run": v["err"], "err_ref": r["err"]}
        rec["bias_vs_" + label] = out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--strain", type=float, default=4.0)
    ap.add_argument("--runs", default=DEFAULT_RUNS)
    ap.add_argument("--json", type=Path,
                    default=ROOT / "benchmarks" / "results" / "nscd_dt_projection_20261225.json")
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    refs = reference_points()
    doc = {"format": "nscd-dt-projection/1", "scene": str(SCENE.relative_to(ROOT)),
           "strain": a.strain, "steady_from": 1.0, "seed": "scene's (1)", "references": refs,
           "machine": {"cpu_count": os.cpu_count(), "time": time.strftime("%Y-%m-%dT%H:%M:%SZ",
                                                                          time.gmtime())},
           "runs": []}
    if a.json.exists():
        old = json.loads(a.json.read_text())
        doc["runs"] = [r for r in old.get("runs", []) if r["name"] not in a.runs.split(",")]
    for name in a.runs.split(","):
        rec = one_run(name, a.out, a.strain)
        biases(rec, refs)
        doc["runs"].append(rec)
        a.json.write_text(json.dumps(doc, indent=1) + "\n")
        keep = {k: rec.get(k) for k in ("name", "rc", "max_overlap_d", "mean_overlap_d",
                                        "sweeps_mean", "projection_sweeps_mean",
                                        "projection_work_over_drive", "cost", "load1_before",
                                        "message")}
        b = rec.get("bias_vs_reference", {})
        keep["bias"] = {q: (round(x["bias"], 4), round(x["err"], 4)) for q, x in b.items()}
        print(json.dumps(keep), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
