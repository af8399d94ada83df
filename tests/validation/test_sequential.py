"""The extend-and-retest loop with a group-sequential boundary (issue 23 item 4), by simulation.

AR(1) runs of both engines start at 40 tau and are extended by compare.sequential.next_step's
factor up to three times (within 8x); 2000 trials per cell. The size (false pass over all
looks at a true difference equal to the margin) and the power curve are written to
benchmarks/results/sequential_power.json (one key per policy). Run:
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
TRIALS = 2000


def _record(key: str, design: Design, rows: list[dict]) -> None:
    doc = json.loads(OUT.read_text()) if OUT.exists() else {}
    doc.update({
        "what": "false pass over all looks and power of the extend-and-retest loop "
                "(compare.sequential; tests/validation/test_sequential.py)",
        "runs": "AR(1), tau 5 samples, unit marginal sd; both engines' runs start at 40 tau "
                "(n_eff 40); margin 0.5 sd (2.2 standard errors of the difference at the first "
                "look); extended by next_step's factor (>= 1.5, quarter steps) within max_factor",
        "trials_per_cell": TRIALS})
    doc[key] = {"design": {"looks": design.looks, "alpha": design.alpha, "kind": design.kind,
                           "max_factor": design.max_factor,
                           "stop_unreachable": design.stop_unreachable}, "cells": rows}
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(doc, indent=1) + "\n")


def _run(design, diffs, seed, naive=False):
    rng = np.random.default_rng(seed)
    rows = []
    for x in diffs:
        r = sim.sequential_loop(x, TRIALS, rng, design, naive=naive)
        rows.append(r)
        print(("naive 90 % at every look " if naive else "sequential ") + str(r))
    return rows


MC = 2 * math.sqrt(0.05 * 0.95 / TRIALS)


def test_sequential_loop_stopping_when_unreachable():
    design = Design()
    rows = _run(design, (1.0, -1.0, 0.0, 0.5, 0.75, 1.5), 40)
    _record("stop_when_unreachable", design, rows)
    for r in rows:
        if abs(r["true_diff_over_margin"]) == 1.0:
            assert r["pass"] <= 0.05 + MC, r
    assert rows[2]["pass"] > 0.5  # equal methods: mostly decided
    assert rows[5]["fail"] > 0.3  # 1.5 margins apart: often failed (46 % measured)


def test_sequential_loop_to_the_end_of_the_plan_and_the_naive_loop():
    design = Design(stop_unreachable=False)
    rows = _run(design, (1.0, -1.0, 0.0, 0.5), 41)
    _record("extend_to_the_plan_end", design, rows)
    naive = _run(design, (1.0,), 42, naive=True)
    _record("naive_fixed_90_percent_each_look", design, naive)
    for r in rows:
        if abs(r["true_diff_over_margin"]) == 1.0:
            assert r["pass"] <= 0.05 + MC, r
    assert naive[0]["pass"] > rows[0]["pass"]
