#!/usr/bin/env python3
"""How often does `xval demo` decide? Its design run on several seeds, against the prediction.

Each repeat is the whole demo (`xval demo --set scene.seed=K`): its sample pairs are
seeds K, K+1, ... (the sweep's replicas). Per headline quantity it records the
verdict and, beside it, the decision probability predicted from that demo's own
measured difference and error (normal approximation of the TOST at the interval's
level: P(|d_hat| + t s < margin) with d_hat ~ N(d, s), t from the verdict's dof).
JSON in benchmarks/results/demo_decisions_<date>.json.

    .venv/bin/python benchmarks/bench_demo.py --seeds 1,11,21,31,41      # ~6 min each, quiet machine
"""
from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

from scipy import stats as sps

ROOT = Path(__file__).resolve().parents[1]
HEADLINE = ("mu", "phi", "z_window", "I_center", "v_x_profile_L2")


def predicted(w: dict) -> float:
    d, s, m = (float(w.get(k) or math.nan) for k in ("diff", "diff_err", "margin"))
    df = float(w.get("df") or math.nan)
    if not all(math.isfinite(x) for x in (d, s, m)) or s <= 0:
        return math.nan
    t = float(sps.t.ppf(0.95, df)) if math.isfinite(df) and df > 0 else 1.645
    lim = m - t * s  # pass when |d_hat| < lim; fail when |d_hat| > m + t s
    p_pass = max(0.0, sps.norm.cdf((lim - d) / s) - sps.norm.cdf((-lim - d) / s)) if lim > 0 else 0.0
    hi = m + t * s
    p_fail = sps.norm.sf((hi - d) / s) + sps.norm.cdf((-hi - d) / s)
    return float(p_pass + p_fail)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1,11,21,31,41")
    ap.add_argument("--work", default="/tmp/xval-bench-demo")
    ap.add_argument("--extra", nargs=argparse.REMAINDER, default=[], help="more xval demo arguments")
    a = ap.parse_args(argv)
    out = {"kind": "xval-bench-demo", "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
           "machine": {"cores": len(os.sched_getaffinity(0)), "loadavg_before": os.getloadavg()},
           "repeats": []}
    for seed in (int(s) for s in a.seeds.split(",")):
        d = Path(a.work) / f"seed{seed}"
        t0 = time.perf_counter()
        rc = subprocess.call([sys.executable, "-m", "xval.cli", "demo", "--out", str(d), "--force", "--quiet",
                              "--set", f"scene.seed={seed}", *a.extra], cwd=ROOT)
        wall = time.perf_counter() - t0
        rep = json.loads((d / "report" / "report.json").read_text())
        rows = {r["quantity"]: r for r in rep["table"] if r.get("in_verdict")}
        out["repeats"].append({
            "seed": seed, "rc": rc, "wall_s": wall, "verdict": rep["verdict"],
            "quantities": {q: {"status": rows[q]["status"], "diff": rows[q]["worst"].get("diff"),
                               "diff_err": rows[q]["worst"].get("diff_err"),
                               "predicted_decision": predicted(rows[q]["worst"])}
                           for q in HEADLINE if q in rows}})
        print(f"bench_demo: seed {seed}: verdict {rep['verdict']} in {wall / 60:.1f} min", file=sys.stderr)
        _write(out)  # after every repeat: an interrupted benchmark keeps what it measured
    _write(out)
    return 0


def _write(out: dict) -> None:
    rates = {}
    for q in HEADLINE:
        st = [r["quantities"][q]["status"] for r in out["repeats"] if q in r["quantities"]]
        pr = [r["quantities"][q]["predicted_decision"] for r in out["repeats"] if q in r["quantities"]]
        pr = [p for p in pr if math.isfinite(p)]
        rates[q] = {"decided": sum(s != "inconclusive" for s in st), "of": len(st),
                    "predicted_mean": sum(pr) / len(pr) if pr else None}
    out["decision_rates"] = rates
    res = ROOT / "benchmarks" / "results" / f"demo_decisions_{datetime.now():%Y%m%d}.json"
    res.write_text(json.dumps(out, indent=1) + "\n")
    print(f"bench_demo: wrote {res}", file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())
