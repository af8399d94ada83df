"""The extend-and-retest loop with a group-sequential boundary (issue 23 item 4), by simulation.

AR(1) runs of both engines start at 40 tau and are extended by compare.sequential.next_step's
factor up to three times (within 8x); 2000 trials per cell. The size (false pass over all
looks at a true difference equal to the margin) and the power curve are written to
benchmarks/results/sequential_power.json. Run:
``.venv/bin/python -m pytest tests/validation/test_sequential.py -m validate -s``
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from compare.sequential import Design

from . import sim_verdicts as sim

pytestmark = pytest.mark.validate

OUT = Path(__file__).resolve().parents[2] / "benchmarks" / "results" / "sequential_power.json"


def test_sequential_loop_size_and_power():
    rng = np.random.default_rng(40)
    design = Design()
    trials = 2000
    rows, naive = [], []
    for x in (1.0, -1.0, 0.0, 0.5, 0.75, 1.5):
        r = sim.sequential_loop(x, trials, rng, design)
        rows.append(r)
        print("sequential", r)
    for x in (1.0,):
        r = sim.sequential_loop(x, trials, rng, design, naive=True)
        naive.append(r)
        print("naive 90 % at every look", r)
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps({
        "what": "false pass over all looks and power of the extend-and-retest loop "
                "(compare.sequential, tests/validation/test_sequential.py)",
        "design": {"looks": design.looks, "alpha": design.alpha, "kind": design.kind,
                   "max_factor": design.max_factor},
        "runs": "AR(1), tau 5 samples, unit marginal sd, both engines' runs start at 40 tau; "
                "margin 0.5 sd; extended by next_step's factor (>= 1.5, quarter steps)",
        "trials_per_cell": trials, "sequential": rows, "naive_fixed_90": naive}, indent=1) + "\n")
    mc = 2 * math.sqrt(0.05 * 0.95 / trials)
    for r in rows:
        if abs(r["true_diff_over_margin"]) == 1.0:
            assert r["pass"] <= 0.05 + mc, r
    assert naive[0]["pass"] > rows[0]["pass"]
    zero = next(r for r in rows if r["true_diff_over_margin"] == 0.0)
    assert zero["pass"] > 0.5  # the loop still decides most equal methods
