"""What each NSCD shortcut saves on one scene, and whether the results stay (issue 14, item 6).

Usage::

    .venv/bin/python benchmarks/bench_shortcuts.py [--scene inputs/default_quick.toml]
        [--strain 1.0] [--repeat 1] [--out benchmarks/results/shortcuts_<stamp>.json]

Every variant is the same scene (same seed, same sample) run with ``xval run --engine nscd``
in this process (numba kernels compiled once), one after the other, with the reference run
first and again last (to bracket a change of the machine's load). Per variant the JSON holds
the shear-stage wall time (``summary.wall_time_s``), the compression time, the sweeps per
step, the list rebuilds, the output size, mu / phi / z / h_mean with their standard errors, the
difference from the reference in units of the combined standard error, and whether the shear
time series (every column, every row) is bitwise the reference's. The 1-minute load average
is sampled before and after each run.

Variants (what "unchanged" means for each):

* ``frictionless`` (particles.friction = 0): other physics; the cost is what is measured.
* ``summary_only`` (run.output_every = (strain - steady_from) / 6: the fewest frames that
  still leave the analysis its min_frames = 5 in the steady window): the dynamics must be
  bitwise the same (identical series); frame-based averages move within their noise.
* ``no_summary_frames`` (run.output_every = strain / 2: 3 frames): the same dynamics, but the
  summary's averages are lost (steady = false): output_every has a ceiling.
* ``fixed_lists`` (nscd.list_rebuild = "fixed", n_ver 10, n_super 20, d_super 0.5 d, the
  source's schedule) against the adaptive rebuild: other candidate lists, the same physics
  within the standard errors.
* ``no_extrapolation`` (nscd.extrapolate_every = 0) against Aitken every 4 sweeps: the same
  converged problem, results within the standard errors.
* ``threads2`` (nscd.threads = 2, the threaded block sweep): below
  ``nscd.solver.Params.threaded_min_contacts`` (8000 iterated contacts, about 4000 disks) a
  step uses the serial sweep, so on a small scene the series must be bitwise the reference's
  and the time the same (the threaded sweep's gain at scale is in the nscd_threaded_* results).
* ``warm_start_off`` (nscd.warm_start = false): only if the key exists in the scene model
  (H1 is adding it); otherwise the JSON says it was not available.
"""
from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import os
import platform
import sys
import tempfile
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

QUANTITIES = ("mu", "phi", "z", "h_mean", "mu_wall")


def variants(strain: float, summary_every: float, warm_start: bool) -> list[tuple[str, list[str]]]:
    v = [("frictionless", ["particles.friction=0.0"]),
         ("summary_only", [f"run.output_every={summary_every!r}"]),
         ("no_summary_frames", [f"run.output_every={strain / 2!r}"]),
         ("fixed_lists", ['nscd.list_rebuild="fixed"', "nscd.n_ver=10", "nscd.n_super=20",
                          "nscd.super_distance=0.5"]),
         ("no_extrapolation", ["nscd.extrapolate_every=0"]),
         ("threads2", ["nscd.threads=2"])]
    if warm_start:
        v.append(("warm_start_off", ["nscd.warm_start=false"]))
    return v


def has_key(section: str, key: str) -> bool:
    from xval.scene import parameter_docs
    return f"{section}.{key}" in parameter_docs()


def run_one(scene: Path, sets: list[str], out: Path) -> dict:
    from xval.cli import main
    from xval.trajectory import open_trajectory
    argv = ["run", str(scene), "--engine", "nscd", "--out", str(out), "--quiet"]
    for s in sets:
        argv += ["--set", s]
    load0 = os.getloadavg()[0]
    err = io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stderr(err):
        rc = main(argv)
    total = time.perf_counter() - t0
    row = {"sets": sets, "rc": rc, "total_s": round(total, 3),
           "load_1min": [round(load0, 2), round(os.getloadavg()[0], 2)]}
    if rc != 0:
        row["message"] = err.getvalue().strip().splitlines()[-1:]
        return row
    s = json.loads((out / "summary.json").read_text())
    sol = s["solver"]
    row.update({"shear_wall_s": s["wall_time_s"], "compression_time_s": s["compression_time_s"],
                "steps": s["steps"], "sweeps_mean": sol.get("sweeps_mean"),
                "cap_fraction": sol.get("cap_fraction"), "rebuilds": sol.get("rebuilds"),
                "super_builds": sol.get("super_builds"),
                "trajectory_bytes": (out / "trajectory.h5").stat().st_size,
                "steady": s.get("steady"), "max_overlap": s.get("max_overlap")})
    for q in QUANTITIES:
        row[q] = s.get(q)
        row[q + "_err"] = s.get(q + "_err")
    with open_trajectory(out / "trajectory.h5") as t:
        ser = t.series()
        row["n_frames"] = t.n_frames
    sh = ser["stage"] == 1
    row["_series"] = {k: np.asarray(v)[sh] for k, v in ser.items()}
    return row


def compare_rows(ref: dict, row: dict) -> dict:
    """Differences from the reference: per quantity in combined standard errors, and whether
    the shear series are bitwise equal."""
    d = {}
    for q in QUANTITIES:
        a, b = ref.get(q), row.get(q)
        ea, eb = ref.get(q + "_err"), row.get(q + "_err")
        if None in (a, b, ea, eb) or not all(map(math.isfinite, (a, b, ea, eb))):
            d[q] = None
            continue
        se = math.hypot(ea, eb)
        d[q] = round((b - a) / se, 3) if se > 0 else (0.0 if a == b else float("inf"))
    for q in QUANTITIES:
        a, b = ref.get(q), row.get(q)
        d[q + "_rel"] = (round((b - a) / abs(a), 5) if None not in (a, b) and a != 0
                         and math.isfinite(a) and math.isfinite(b) else None)
    sa, sb = ref.get("_series"), row.get("_series")
    d["series_bitwise_equal"] = bool(
        sa is not None and sb is not None and sa.keys() == sb.keys()
        and all(sa[k].shape == sb[k].shape and np.array_equal(sa[k], sb[k]) for k in sa))
    return d


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default=str(ROOT / "inputs" / "default_quick.toml"))
    ap.add_argument("--strain", type=float, default=1.0)
    ap.add_argument("--steady-from", type=float, default=0.3)
    ap.add_argument("--output-every", type=float, default=0.02)
    ap.add_argument("--out", default="")
    a = ap.parse_args(argv)
    warm = has_key("nscd", "warm_start")
    base = [f"run.strain={a.strain!r}", f"run.steady_from={a.steady_from!r}",
            f"run.output_every={a.output_every!r}"]
    stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%S")
    out_path = Path(a.out) if a.out else ROOT / "benchmarks" / "results" / f"shortcuts_{stamp}.json"
    runs = {}
    with tempfile.TemporaryDirectory(prefix="xval_shortcuts_") as tmp:
        # warm the kernels (numba cache load) so the first timed run is not charged for it
        run_one(Path(a.scene), [*base[:0], "run.strain=0.02", "run.steady_from=0.0",
                                "run.output_every=0.005"], Path(tmp) / "warmup")
        # the fewest frames that still give a summary: min_frames (5) in the steady window
        summary_every = round((a.strain - a.steady_from) / 6, 6)
        plan = ([("reference", [])] + variants(a.strain, summary_every, warm)
                + [("reference_again", [])])
        for name, sets in plan:
            r = run_one(Path(a.scene), base + sets, Path(tmp) / name)
            runs[name] = r
            print(f"{name:18s} rc {r['rc']} shear {r.get('shear_wall_s', float('nan')):7.2f} s "
                  f"sweeps {r.get('sweeps_mean') or float('nan'):6.1f} mu {r.get('mu')} "
                  f"load {r['load_1min']}", flush=True)
    ref = runs["reference"]
    t_ref = 0.5 * (ref["shear_wall_s"] + runs["reference_again"]["shear_wall_s"])
    for name, r in runs.items():
        if r["rc"] == 0:
            r["vs_reference"] = compare_rows(ref, r)
            r["shear_time_ratio"] = round(r["shear_wall_s"] / t_ref, 3)
    for r in runs.values():
        r.pop("_series", None)
    doc = {
        "what": "NSCD shortcuts on one scene (issue 14 item 6): benchmarks/bench_shortcuts.py",
        "scene": str(Path(a.scene).relative_to(ROOT)) if Path(a.scene).is_relative_to(ROOT) else a.scene,
        "base_overrides": base,
        "machine": {"cores": os.cpu_count(), "platform": platform.platform(),
                    "note": "2 cores shared with other jobs; load_1min before/after each run; "
                            "shear_time_ratio is over the mean of the two reference runs"},
        "warm_start": ("measured (nscd.warm_start = false)" if warm else
                       "not measured: the scene key nscd.warm_start does not exist in main yet"),
        "reference_shear_wall_s": [ref["shear_wall_s"], runs["reference_again"]["shear_wall_s"]],
        "runs": runs,
    }
    out_path.write_text(json.dumps(doc, indent=1, default=float) + "\n")
    print(f"wrote {out_path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
