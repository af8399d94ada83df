"""Run stress cases and write the matrix table (issue 14, item 5).

``python -m tests.stress.matrix [--only ID,ID] [--engine E] [--json PATH] [--merge]``: runs
the cases of :mod:`tests.stress.stress_cases` (each in a fresh directory under a temporary
folder), prints one line per case and writes the JSON table (a list of rows: case, engine,
tier, expected, outcome, holds, violations, key numbers, cost in s) with the machine load
sampled before and after each case. ``--merge`` keeps the rows of an existing file for the
cases not run now.
"""
from __future__ import annotations

import argparse
import json
import os
import tempfile
from pathlib import Path

from .stress_cases import BOUNDS, CASES, ROOT, measure, resolve_sets, run_case, verdict

KEYS = ("force_ratio", "wall_momentum", "force_balance", "yy_vs_wall", "xy_vs_wall", "mu",
        "mu_wall", "neg_xy_fraction", "h_drift", "block_force_balance", "h_block_range", "summary_yy_vs_wall", "steady", "max_overlap", "mean_overlap", "sweeps_mean",
        "cap_fraction", "residual_mean", "max_step_dver", "dt", "compression_time_s",
        "shear_wall_s", "steps", "strain")


def outcome(m: dict) -> str:
    return {0: "stable", 1: "stopped (exit 1)", 2: "refused (exit 2)"}.get(m["rc"], f"exit {m['rc']}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--only", default="")
    ap.add_argument("--engine", default="")
    ap.add_argument("--json", default=str(ROOT / "benchmarks" / "results" / "stress_matrix.json"))
    ap.add_argument("--merge", action="store_true")
    a = ap.parse_args(argv)
    only = set(filter(None, a.only.split(",")))
    cases = [c for c in CASES if (not only or c.id in only) and (not a.engine or c.engine == a.engine)]
    path = Path(a.json)
    rows = {}
    if a.merge and path.exists():
        rows = {r["case"]: r for r in json.loads(path.read_text())["rows"]}
    with tempfile.TemporaryDirectory(prefix="xval_stress_") as tmp:
        for c in cases:
            load0 = os.getloadavg()[0]
            r = run_case(c, Path(tmp) / c.id)
            m = measure(c, r)
            bad = verdict(c, m)
            row = {"case": c.id, "engine": c.engine, "what": c.what, "sets": resolve_sets(c.sets),
                   "tier": "slow" if c.slow else "quick", "expected": c.expect,
                   "outcome": outcome(m), "holds": not bad, "violations": bad,
                   "xfail": c.xfail, "message": m["message"], "cost_s": round(m["cost_s"], 2),
                   "load_1min": [round(load0, 2), round(os.getloadavg()[0], 2)]}
            row.update({k: m[k] for k in KEYS if k in m})
            rows[c.id] = row
            print(f"{c.id:24s} {row['outcome']:18s} holds={row['holds']!s:5s} "
                  f"{row['cost_s']:7.1f} s  {'; '.join(bad) or m['message'][:90]}", flush=True)
            doc = {"what": "stress matrix (issue 14 item 5), tests/stress/", "bounds": BOUNDS,
                   "machine": {"cores": os.cpu_count(), "note": "2 cores shared with other jobs; "
                               "load_1min before/after each case"},
                   "rows": [rows[k] for k in [x.id for x in CASES] if k in rows]}
            path.write_text(json.dumps(doc, indent=1, default=float) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
