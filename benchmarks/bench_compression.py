"""Cost of sample preparation: compression wall time against the settled state
(run on demand; JSON to benchmarks/results/bench_compression.json).

For each case (a scene and compression settings) one compression-only run: the
engine's ordinary run loop with a shear of ``run.strain = 0.005`` (one frame; its
cost is reported apart), no compression store. Recorded per run: compression
wall time [s], compression steps and physical time [s], settled or not, h0 [d],
the settled packing fraction phi0 = grain area / (L (h0 - d_w)) (the grains'
area over the gap between the wall rows' inner edges), and the demanded time
estimate of :func:`xval.settle.compression_time_estimate` (the capped wall's
travel) against the time taken.

Cases vary the settle rule (compression.settle_tolerance), the wall-speed cap
(compression.max_wall_speed) and the step used (nscd.dt, which the scene sets
for both stages) on the demo's default scene (xval/data/default.toml, 300 disks)
and on 600 disks from a loose box (height 60 d, the default cap of
0.05 sqrt(Sigma / rho_s) and a raised one).

Paired measurement (the machine is shared with other jobs): the cases of one
scene run in rounds, each round every case once, the order reversed every other
round; each case's time is also reported as its ratio to the baseline of the
same round (the two ran minutes apart under about the same load), whose spread
over the rounds is the measurement's. The 1-minute load average before each run
is recorded.

Usage: .venv/bin/python benchmarks/bench_compression.py [--rounds 2] [--engine nscd]
       [--scenes default,loose600] [--cases base,tol1e-2,...] [--out FILE]
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from xval.engine_api import RunOptions, json_text  # noqa: E402
from xval.sample import make_sample  # noqa: E402
from xval.scene import DEFAULT_SCENE_PATH, load_scene  # noqa: E402
from xval.settle import compression_time_estimate  # noqa: E402

#: the scenes: name -> overrides of the default scene
SCENES = {
    "default": [],
    "loose600": ["particles.n=600", "geometry.height=60", "compression.max_wall_speed=0.0928",
                 "compression.max_time=20"],
}
#: the cases: name -> overrides (on top of the scene's)
CASES = {
    "base": [],
    "tol3e-3": ["compression.settle_tolerance=3e-3"],
    "tol1e-2": ["compression.settle_tolerance=1e-2"],
    "cap0.1": ["compression.max_wall_speed=0.1"],
    "cap0.2": ["compression.max_wall_speed=0.2"],
    "cap0.4": ["compression.max_wall_speed=0.4"],
    "dt2e-4": ["nscd.dt=2e-4", "nscd.verlet_distance=0.2"],
    # the settle rule's inertial number (compression.settle_inertial_number; default the
    # run's own I_e, 0.01 here): the KE scale grows as its square
    "Is0.004": ["compression.settle_inertial_number=0.004"],
    "Is0.02": ["compression.settle_inertial_number=0.02"],
    "Is0.05": ["compression.settle_inertial_number=0.05"],
}
SHEAR = ["run.strain=0.005", "run.output_every=0.005", "run.z_window=0.005",
         "run.z_window_every=1"]


def phi_settled(scene, sample, h0: float) -> float:
    """Grain area over L (h0 - d_w): the gap between the wall rows' inner edges [-]."""
    area = float(np.sum(math.pi * np.asarray(sample.radius) ** 2))
    return area / (sample.length * (h0 - 2.0 * sample.wall_radius))


def one_run(engine: str, scene, tmp: Path) -> dict:
    from xval.engines import engine_module
    mod = engine_module(engine)
    sample = make_sample(scene)
    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    res = mod.run(scene, tmp, RunOptions(quiet=True))
    total = time.perf_counter() - t0
    steps = res.solver.get("compression_steps", -1)
    if engine == "nscd":
        dt = scene.nscd.dt
    else:
        dt = res.solver.get("dt") or res.engine_physics.get("dt")
    settled = res.solver.get("compression_settled", True)
    return {"compression_wall_s": res.compression_time_s, "shear_wall_s": res.wall_time_s,
            "total_wall_s": total, "load_1min": load, "compression_steps": int(steps),
            "compression_time": int(steps) * float(dt) if steps and dt else None,
            "settled": settled, "h0_d": res.h0 / scene.d,
            "phi0": phi_settled(scene, sample, res.h0),
            "estimated_time": compression_time_estimate(scene, sample)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--engine", default="nscd")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--scenes", default="default,loose600")
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--loose-cases", default="base,cap0.2,cap0.4",
                    help="cases of the loose600 scene (its own cap is its base)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "bench_compression.json"))
    a = ap.parse_args(argv)
    base = load_scene(DEFAULT_SCENE_PATH, [])
    out = {"benchmark": "bench_compression", "engine": a.engine, "rounds": a.rounds,
           "machine": {"platform": platform.platform(), "cpus": os.cpu_count()},
           "method": "paired rounds (order reversed every other round), compression-only runs "
                     "(shear strain 0.005), no compression store; ratio = case / base of the same round",
           "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "scenes": {}}
    for sname in a.scenes.split(","):
        cases = (a.loose_cases if sname == "loose600" else a.cases).split(",")
        rows = {c: [] for c in cases}
        for r in range(a.rounds):
            order = cases if r % 2 == 0 else cases[::-1]
            for c in order:
                ov = SCENES[sname] + CASES[c]
                sc = load_scene(DEFAULT_SCENE_PATH, ov + SHEAR)
                with tempfile.TemporaryDirectory(prefix="bench_comp_") as td:
                    try:
                        row = one_run(a.engine, sc, Path(td) / "run")
                    except Exception as e:  # noqa: BLE001 - an unsettled stop is a result
                        row = {"error": f"{type(e).__name__}: {e}"}
                row["round"] = r
                rows[c].append(row)
                print(f"{sname:9s} {c:8s} round {r}: " + ", ".join(
                    f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in row.items()),
                    flush=True)
        summary = {}
        for c, rs in rows.items():
            ok = [x for x in rs if "error" not in x]
            b = {x["round"]: x for x in rows.get("base", []) if "error" not in x}
            ratio = [x["compression_wall_s"] / b[x["round"]]["compression_wall_s"]
                     for x in ok if x["round"] in b]
            summary[c] = {
                "overrides": SCENES[sname] + CASES[c],
                "compression_wall_s_median": statistics.median([x["compression_wall_s"] for x in ok]) if ok else None,
                "ratio_to_base": ratio,
                "compression_time": ok[0]["compression_time"] if ok else None,
                "steps": ok[0]["compression_steps"] if ok else None,
                "h0_d": ok[0]["h0_d"] if ok else None, "phi0": ok[0]["phi0"] if ok else None,
                "settled": ok[0]["settled"] if ok else None,
                "estimated_time": ok[0]["estimated_time"] if ok else None,
                "errors": [x["error"] for x in rs if "error" in x]}
        out["scenes"][sname] = {"runs": rows, "summary": summary}
        Path(a.out).parent.mkdir(parents=True, exist_ok=True)
        Path(a.out).write_text(json_text(out))
    out["finished"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    Path(a.out).write_text(json_text(out))
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
