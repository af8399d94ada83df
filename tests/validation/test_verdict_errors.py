"""Error rates of the verdict by AR(1) simulation (issue 23 item 3), >= 2000 trials per cell.

Run: ``.venv/bin/python -m pytest tests/validation/test_verdict_errors.py -m validate -s``
(``-s`` prints the numbers). Each test is a minute or two on one core. Monte Carlo slack:
two binomial standard deviations of the nominal rate.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from . import sim_verdicts as sim

pytestmark = pytest.mark.validate


def _mc(p: float, n: int) -> float:
    return 2.0 * math.sqrt(p * (1 - p) / n)


def test_welch_with_the_estimators_own_dof_covers_at_the_20_tau_boundary():
    rng = np.random.default_rng(20)
    for tau in (5.0, 20.0):
        for ratio in (20.0, 22.0, 25.0, 30.0):
            r = sim.welch_coverage(tau, ratio, 2500 if ratio < 25 else 2000, rng)
            print(f"tau {tau:g} n {ratio:g} tau: {r}")
            own = r["own dof"]
            assert own["coverage"] >= 0.90 - _mc(0.9, own["used"]), (tau, ratio, r)
            assert own["one_sided_miss"] <= 0.05 + _mc(0.05, own["used"]), (tau, ratio, r)


def test_relative_margins_of_the_pooled_level_keep_the_one_sided_size():
    rng = np.random.default_rng(21)
    r = sim.relative_false_pass(2000, rng, rel=0.25, cv=0.05)
    print(r)
    for side, x in r.items():
        assert x["pooled"] <= 0.05 + _mc(0.05, 2000), (side, r)
    assert max(x["old"] for x in r.values()) > 0.06  # the old rule's excess, for contrast


@pytest.mark.parametrize("points", [3, 10])
def test_holm_keeps_the_family_wise_false_fail(points):
    rng = np.random.default_rng(22 + points)
    r = sim.holm_false_fail(points, 2000, rng)
    print(r)
    assert r["holm"] <= 0.05 + _mc(0.05, 2000), r
    assert r["union"] > 0.10


def test_a_shared_run_counts_once():
    rng = np.random.default_rng(23)
    r = sim.shared_run_coverage(2000, rng)
    print(r)
    assert r["shared once"] >= 0.90 - _mc(0.9, 2000), r
    assert r["as independent"] < 0.88


@pytest.mark.parametrize("ratio", [1.0, 3.0, 10.0, 19.0])
def test_the_conservative_bound_never_fails_a_true_difference_of_the_margin(ratio):
    rng = np.random.default_rng(24)
    r = sim.short_run_bound(ratio, 5.0, 2000, rng)
    print(r)
    assert r["false_fail"] <= 0.05 + _mc(0.05, 2000), r


@pytest.mark.parametrize("kind,ratio", [("none", 100), ("none", 300), ("sin", 100), ("sin", 300),
                                        ("rw", 100), ("rw", 300), ("linear", 300)])
def test_drift(kind, ratio):
    """The drift test's size on stationary runs, and what it does on drifting ones.

    Measured, not all asserted: slow drifts (a random walk of 0.2 sd, half a period of a
    0.3 sd sinusoid over the run) move the window's mean by about as much as they change
    across it, so the test flags a minority and the false pass at the margin falls only
    part of the way (see the printout); replicas (>= 3 samples: the scatter of the paired
    differences) are what bound it. Asserted: the size (stationary runs flagged <= 5 %), and
    that a drifting run never passes more often with the test than without it.
    """
    rng = np.random.default_rng(25 + ratio)
    r = sim.drift_rates(kind, ratio, 10.0, 2000, rng)
    print(r)
    if kind == "none":
        assert r["flagged"] <= 0.05 + _mc(0.05, 2000), r
        assert r["false_pass_with_test"] <= 0.05 + _mc(0.05, 2000), r
    else:
        assert r["false_pass_with_test"] <= r["false_pass_without"] + 1e-12, r
        assert r["confident_miss_with_test"] <= r["confident_miss_without"] + 1e-12, r


@pytest.mark.parametrize("kind,ratio", [("rw", 100), ("sin", 100), ("rw", 300)])
def test_replicas_bound_the_false_pass_of_slow_drift(kind, ratio):
    """Four sample pairs whose runs each drift on their own (at 100 tau the drifts the test
    inside one window cannot see): the scatter of the paired differences, checked against the
    runs' own errors (compare.judge._paired, the larger used), holds the false pass at the
    margin."""
    rng = np.random.default_rng(26)
    r = sim.drift_replicas(kind, ratio, 10.0, 2000, rng)
    print(r)
    assert r["with scatter check"] <= 0.05 + _mc(0.05, 2000), r
    assert r["with scatter check"] <= r["own errors only"] + 1e-12, r
