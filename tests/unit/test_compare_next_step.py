"""Next steps of inconclusive verdicts, in strain and minutes from the runs' own rates."""
from __future__ import annotations

import math

import pytest

from compare.next_step import MAX_SCALE, next_step


def run(strain=4.0, wall=120.0, comp=30.0, steady_from=1.0, steady=True, **kv):
    return {"strain": strain, "wall_time_s": wall, "compression_time_s": comp,
            "steady_from": steady_from, "steady": steady, **kv}


def verdict(status="inconclusive", diff=0.01, err=0.008, k=4.0, margin=0.02):
    return {"quantity": "mu", "status": status, "diff": diff, "diff_err": err, "margin": margin,
            "scale_to_decide": k, "ci": [diff - 1.7 * err, diff + 1.7 * err]}


def test_decided_has_no_next_step():
    assert next_step(verdict(status="pass", k=1.0), [(run(), run())]) is None


def test_straddling_interval_extends_the_window_by_the_factor():
    nx = next_step(verdict(k=4.0), [(run(wall=120.0), run(wall=240.0))], cores=2)
    # window 3 strain -> 12: strain 1 + 12 = 13; 9 more strain at 30 s and 60 s, on 2 cores
    assert nx["extend_to_strain"] == pytest.approx(13.0)
    assert nx["extend_s"] == pytest.approx((9 * 30 + 9 * 60) / 2)
    # or 3 more sample pairs at (30 + 120) + (30 + 240) s each, on 2 cores
    assert nx["add_samples"] == 3 and nx["replicas_s"] == pytest.approx(3 * 420 / 2)
    assert nx["action"] == "extend"
    assert "extend to strain 13 (about 7 min on 2 cores) or add 3 sample pairs" in nx["text"]
    assert not any(w.endswith("x") and w[0].isdigit() for w in nx["text"].split())  # no "2.9e+02x"


def test_difference_on_the_margin_is_unreachable():
    nx = next_step(verdict(diff=0.0199, err=0.005, k=MAX_SCALE * 4), [(run(), run())], cores=2)
    assert nx["action"] == "unreachable" and nx["text"].startswith("not reachable")
    assert "sits near the margin" in nx["text"]
    wide = next_step(verdict(diff=0.006, err=0.1, k=MAX_SCALE * 2), [(run(), run())], cores=2)
    assert wide["action"] == "unreachable" and "is large against the margin" in wide["text"]


def test_too_short_for_an_error_names_the_strain_and_the_replica_alternative():
    v = verdict(err=math.nan, k=math.inf)
    nx = next_step(v, [(run(mu_neff=5.0), run(mu_neff=10.0))], cores=2)
    # 20 tau needed, the shortest has 5: window x 4.8 (with a 20 % margin)
    assert nx["extend_to_strain"] == pytest.approx(1.0 + 3.0 * 4.8)
    assert nx["add_samples"] == 2 and "their scatter gives the error" in nx["text"]


def test_unsteady_run_is_extended_to_twice_its_strain():
    v = verdict(diff=math.nan, err=math.nan, k=math.inf)
    nx = next_step(v, [(run(steady=False, steady_from=None), run())], cores=2)
    assert nx["action"] == "extend" and nx["extend_to_strain"] == pytest.approx(8.0)
    assert nx["text"].startswith("not steady at strain 4")


def test_a_drifting_window_is_named_as_such():
    v = {**verdict(err=0.004, k=math.inf), "cause": "not stationary"}
    nx = next_step(v, [(run(), run())], cores=2)
    assert nx["text"].startswith("not stationary (its steady window drifts): extend to strain 7")
    assert nx["add_samples"] == 2
