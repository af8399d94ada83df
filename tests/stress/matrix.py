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
        "mu_wall", "neg_xy_fraction", "h_drift", "block_force_balance", "h_block_range", "summary_yy_vs_wall", "summary_yy_z", "steady", "max_overlap", "mean_overlap", "sweeps_mean",
        "cap_fraction", "residual_mean", "max_step_dver", "dt", "compression_time_s",
        "shear_wall_s", "steps", "strain")


def outcome(m: dict) -> str:
    return {0: "stable", 1: "stopped (exit 1)", 2: "refused (exit 2)",
            -1: "crashed (uncaught exception)"}.get(m["rc"], f"exit {m['rc']}")


def _fmt(v, nd=3):
    if v is None:
        return "-"
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, float):
        return f"{v:.{nd}g}"
    return str(v)


def markdown(rows: list[dict]) -> str:
    """Markdown table (docs/results/stress-matrix.md): case, engine, outcome, key numbers, cost."""
    out = ["| case | engine | what | outcome | key numbers | cost [s] |",
           "| --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        if r["outcome"] == "stable":
            keys = (f"F/ΣL−1−MΔv {_fmt(r.get('force_balance'), 2)}; "
                    f"σ_yy−F/L {_fmt(r.get('yy_vs_wall'), 2)} Σ; σ_xy−F_x/L {_fmt(r.get('xy_vs_wall'), 2)} Σ; "
                    f"max ov {_fmt(r.get('max_overlap'), 2)} d; mu {_fmt(r.get('mu'), 3)}")
            if r["engine"] == "nscd":
                keys += f"; sweeps {_fmt(r.get('sweeps_mean'), 3)}, cap {_fmt(r.get('cap_fraction'), 2)}"
            if r.get("neg_xy_fraction") and r["neg_xy_fraction"] > 0.1:
                keys += f"; σ_xy > 0 in {100 * r['neg_xy_fraction']:.0f} % of samples"
            if r["case"].endswith("strain100"):
                keys += (f"; h blocks {_fmt(r.get('h_block_range'), 2)}, "
                         f"block balance {_fmt(r.get('block_force_balance'), 2)}")
        else:
            keys = r["message"].replace("xval: ", "").replace("|", "/")[:160]
        flag = "" if r["holds"] else (" **(xfail: defect)**" if r["xfail"] else " **(violates)**")
        out.append(f"| {r['case']} | {r['engine']} | {r['what']} | {r['outcome']}{flag} | {keys} | "
                   f"{r['cost_s']:.1f} |")
    return "\n".join(out) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--only", default="")
    ap.add_argument("--engine", default="")
    ap.add_argument("--json", default=str(ROOT / "benchmarks" / "results" / "stress_matrix.json"))
    ap.add_argument("--merge", action="store_true")
    ap.add_argument("--markdown", default="", help="write the markdown table here (docs/results/stress-matrix.md)")
    ap.add_argument("--render", action="store_true", help="no runs: the table of --json to --markdown")
    a = ap.parse_args(argv)
    only = set(filter(None, a.only.split(",")))
    if a.render:
        Path(a.markdown).write_text(markdown(json.loads(Path(a.json).read_text())["rows"]))
        return 0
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
    if a.markdown:
        doc = json.loads(path.read_text())
        Path(a.markdown).write_text(markdown(doc["rows"]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
