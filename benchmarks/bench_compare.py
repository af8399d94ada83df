"""Benchmark of compare: coarse-graining of one large frame, and a full trajectory analysis.

1. Coarse-graining of a 6000-disk frame (square lattice with contacts,
   ~12000 contacts) on a 64 x 128 grid (2D map: mass, momentum, contact
   stress by the exact erf line integral) and as a 1D y-profile.
2. ``compare.analysis.summarize`` of a synthetic steady trajectory of 1000
   frames (1000 disks; ``--quick``: 100 frames); the time per frame, per unit
   strain at frames every 0.01 strain, and (when benchmarks/results holds an
   NSCD benchmark) its fraction of the NSCD run time per unit strain, scaled
   linearly to the same number of disks.

Warm numba cache (each kernel is called once before timing).
Usage: .venv/bin/python benchmarks/bench_compare.py [--quick]
Writes benchmarks/results/bench_compare.json.
"""
from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from compare import coarse, observables as obs  # noqa: E402
from compare.analysis import summarize  # noqa: E402
from compare.synthetic import square_shear_packing, write_square_shear_trajectory  # noqa: E402
from xval.engine_api import EngineResult  # noqa: E402
from xval.scene import scene_from_toml  # noqa: E402

SCENE = """
[scene]
name = "bench"
[particles]
n = {n}
d_min = 0.010
d_max = 0.020
[walls]
roughness_ratio = 1.0
spacing_factor = 1.7
rows = 2
[geometry]
length = {length}
height = {height}
[loading]
pressure = 1e4
inertial_number = 0.01
[run]
strain = {strain}
output_every = 0.01
"""


def _best(f, repeat=3):
    f()  # warm-up (JIT)
    t = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        t.append(time.perf_counter() - t0)
    return min(t)


def bench_cg_frame() -> dict:
    R = 0.0075
    p = square_shear_packing(60, 100, R, R, np.array([[1e4, -3e3], [-3e3, 1e4]]))
    pos = p["position"]
    N = len(pos)
    rng = np.random.default_rng(0)
    vel = rng.standard_normal((N, 2)) * 0.01
    m = obs.grain_mass(p["radius"], 2900.0)
    c = p["contacts"]
    bodies = np.vstack([pos, p["bottom_wall"], p["top_wall"]])
    L, h = p["length"], p["h"]
    width = 1.5 * 2 * R
    y2 = np.linspace(0.0, h, 128)
    t_map = _best(lambda: coarse.coarse_grain_map(L, 64, y2, width, position=pos, velocity=vel, mass=m,
                                                  body_position=bodies, ci=c["i"], force=c["force"],
                                                  branch=c["branch"]))
    y1 = coarse.profile_grid(0.0, h, width, 4)
    t_prof = _best(lambda: coarse.coarse_grain_profile(y1, L, width, position=pos, velocity=vel,
                                                       radius=p["radius"], mass=m, body_position=bodies,
                                                       ci=c["i"], force=c["force"], branch=c["branch"],
                                                       bearing=np.ones(len(c["i"]), bool),
                                                       counts=np.full(N, 4), rattler=np.zeros(N, bool)))
    return {"n_disks": N, "n_contacts": len(c["i"]), "grid_2d": [128, 64], "cg_map_2d_s": t_map,
            "grid_1d": len(y1), "cg_profile_1d_s": t_prof}


def bench_summarize(n_frames: int) -> dict:
    n_col, n_row = 25, 40
    n = n_col * n_row
    strain = n_frames * 0.01 + 0.01
    scene = scene_from_toml(SCENE.format(n=n, length=40, height=90, strain=strain))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "trajectory.h5"
        t0 = time.perf_counter()
        truth = write_square_shear_trajectory(path, scene, n_col=n_col, n_row=n_row, n_frames=n_frames,
                                              velocity_noise=1e-4, series_per_frame=10)
        t_write = time.perf_counter() - t0
        res = EngineResult(steps=0, strain=strain, wall_time_s=0.0, compression_time_s=0.0,
                           h0=truth["h"], wall_speed=0.0, max_overlap=0.0, mean_overlap=0.0,
                           overlap_sampling="")
        small = Path(tmp) / "warm.h5"
        write_square_shear_trajectory(small, scene, n_col=n_col, n_row=n_row, n_frames=6)
        summarize(small, scene, res, engine="synthetic")  # JIT warm-up
        t0 = time.perf_counter()
        s = summarize(path, scene, res, engine="synthetic")
        t_sum = time.perf_counter() - t0
        size = path.stat().st_size
    return {"n_disks": n, "n_frames": n_frames, "file_MB": size / 1e6, "write_s": t_write,
            "summarize_s": t_sum, "per_frame_ms": 1e3 * t_sum / n_frames,
            "steady": s["steady"], "mu": s["mu"], "phi": s["phi"], "z": s["z"]}


def main(argv) -> int:
    quick = "--quick" in argv
    out = {"benchmark": "compare", "quick": quick,
           "cg_frame": bench_cg_frame(),
           "summarize": bench_summarize(100 if quick else 1000)}
    res = ROOT / "benchmarks" / "results"
    res.mkdir(parents=True, exist_ok=True)
    # analysis cost per unit strain (frames every 0.01 strain) against the latest NSCD benchmark
    per_strain = out["summarize"]["per_frame_ms"] * 1e-3 / 0.01
    out["analysis_s_per_unit_strain"] = per_strain
    nscd = sorted(res.glob("nscd_*.json"))
    if nscd:
        r = json.loads(nscd[-1].read_text())["results"][0]
        run = r["wall_s_per_unit_strain"] * out["summarize"]["n_disks"] / r["n"]  # scaled to n disks
        out["nscd_reference"] = {"file": nscd[-1].name, "n": r["n"],
                                 "wall_s_per_unit_strain": r["wall_s_per_unit_strain"],
                                 "scaled_to_n_disks": run,
                                 "analysis_fraction_of_run": per_strain / run}
    (res / "bench_compare.json").write_text(json.dumps(out, indent=2) + "\n")
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
