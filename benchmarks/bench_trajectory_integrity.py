"""What the trajectory checksums cost (issue 26, bit rot): HDF5 fletcher32 on every
dataset and the v1.8 format (metadata checksums) against the old layout, A/B paired.

Writes the same synthetic run (``--grains`` grains, ``--contacts`` contacts per frame,
``--frames`` frames with a flush each, series rows between frames) with and without the
checksums, alternating, ``--repeats`` times; then times :func:`xval.trajectory.verify_trajectory`
(the whole-file read a resume / a complete-run check does) and, for scale, a SHA-256 of
the file and a plain read of every dataset of the old layout.

    .venv/bin/python benchmarks/bench_trajectory_integrity.py [--quick]

Results: benchmarks/results/trajectory_integrity.json (with the load average).
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import h5py
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import xval.trajectory as T  # noqa: E402
from xval.scene import scene_from_toml  # noqa: E402

SCENE = """[scene]
name = "bench"
seed = 1
[particles]
n = {n}
d_min = 0.010
d_max = 0.020
[walls]
roughness_ratio = 0.5
spacing_factor = 1.7
[geometry]
length = 200
height = 200
[loading]
pressure = 1e4
inertial_number = 0.01
[run]
strain = 1
"""


def _sample(n: int, nw: int):
    rng = np.random.default_rng(0)
    return SimpleNamespace(n=n, bottom_wall=rng.random((nw, 2)), top_wall=rng.random((nw, 2)),
                           radius=rng.random(n) * 0.01, wall_radius=0.005, length=1.0, height=1.0,
                           position=rng.random((n, 2)))


def write(path: Path, scene, n: int, nc: int, frames: int, rows: int, checksums: bool) -> float:
    keep = T.FLETCHER32, T.LIBVER
    T.FLETCHER32, T.LIBVER = keep if checksums else (False, None)
    try:
        sample = _sample(n, 64)
        rng = np.random.default_rng(1)
        pos, vel, om = rng.random((n, 2)), rng.random((n, 2)), rng.random(n)
        ci = rng.integers(0, n - 1, nc)
        cj = ci + 1 + rng.integers(0, 1, nc)
        cf, cb = rng.normal(size=(nc, 2)), rng.normal(size=(nc, 2))
        act = rng.integers(0, 2, nc)
        t0 = time.perf_counter()
        w = T.TrajectoryWriter.create(path, scene, sample, engine="bench", versions={"xval": "0"})
        step = 0
        for k in range(frames):
            st = np.arange(step, step + rows)
            w.write_series(step=st, time=st * 1e-4, h=rng.random(rows), strain=rng.random(rows),
                           stress_contact=rng.random((rows, 3)), wall_force_top=rng.random((rows, 2)))
            step += rows
            w.write_frame(step=step, time=step * 1e-4, strain=k * 0.01, stage=1, position=pos,
                          velocity=vel, angular_velocity=om, bottom_shift=[0, 0], top_shift=[k, 0],
                          bottom_velocity=[0, 0], top_velocity=[1, 0],
                          contacts=dict(i=ci, j=cj, force=cf, branch=cb, active=act),
                          window_pairs=(ci[: nc // 2], cj[: nc // 2]))
        w.finish()
        return time.perf_counter() - t0
    finally:
        T.FLETCHER32, T.LIBVER = keep


def read_all(path: Path) -> float:
    t0 = time.perf_counter()
    with h5py.File(path, "r") as f:
        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                obj[()]
        f.visititems(visit)
    return time.perf_counter() - t0


def sha256(path: Path) -> float:
    t0 = time.perf_counter()
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for b in iter(lambda: fh.read(1 << 22), b""):
            h.update(b)
    return time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--grains", type=int, default=10000)
    ap.add_argument("--contacts", type=int, default=25000)
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--rows", type=int, default=100, help="series rows between frames")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json", default=str(ROOT / "benchmarks/results/trajectory_integrity.json"))
    a = ap.parse_args(argv)
    if a.quick:
        a.grains, a.contacts, a.frames, a.repeats = 2000, 5000, 50, 2
    scene = scene_from_toml(SCENE.format(n=a.grains))
    load0 = os.getloadavg()
    res = {"old": [], "checksums": []}
    with tempfile.TemporaryDirectory(prefix="xval-integrity-") as tmp:
        paths = {k: Path(tmp) / f"{k}.h5" for k in res}
        for _ in range(a.repeats):
            for k in ("old", "checksums"):  # paired, alternating
                res[k].append(write(paths[k], scene, a.grains, a.contacts, a.frames, a.rows,
                                    k == "checksums"))
        size = {k: p.stat().st_size for k, p in paths.items()}
        verify = [None, None]
        for i in range(2):
            t0 = time.perf_counter()
            assert T.verify_trajectory(paths["checksums"]) == "verified"
            verify[i] = time.perf_counter() - t0
        doc = {
            "when": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
            "load_before": [round(x, 1) for x in load0],
            "load_after": [round(x, 1) for x in os.getloadavg()],
            "setup": {"grains": a.grains, "contacts_per_frame": a.contacts, "frames": a.frames,
                      "series_rows_per_frame": a.rows, "repeats": a.repeats},
            "write_s": {k: [round(x, 3) for x in v] for k, v in res.items()},
            "write_ratio_median": round(float(np.median(np.array(res["checksums"]) / np.array(res["old"]))), 3),
            "file_bytes": size,
            "size_ratio": round(size["checksums"] / size["old"], 4),
            "verify_s (page cache; first, second)": [round(x, 3) for x in verify],
            "read_all_old_layout_s": round(read_all(paths["old"]), 3),
            "read_all_checksums_s": round(read_all(paths["checksums"]), 3),
            "sha256_file_s": round(sha256(paths["checksums"]), 3),
        }
        doc["verify_MB_per_s"] = round(size["checksums"] / 1e6 / min(verify), 1)
    print(json.dumps(doc, indent=1))
    if not a.quick:
        Path(a.json).write_text(json.dumps(doc, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
