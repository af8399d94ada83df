"""Profile L2 distance between two runs: debiasing, block-bootstrap error, verdicts, storage."""
from __future__ import annotations

import math

import numpy as np
import pytest

from compare.profiles import (LayerFrames, l2_verdict, layer_frames_from_reference, mean_l2,
                              pack_layer_frames, profile_l2)
from compare.verdict import Estimate

Y = np.linspace(-20, 20, 41)  # bins over a gap of 40 d


def _ar1(rng, shape, tau):
    """AR(1) noise along axis 0 with integrated autocorrelation time tau, unit variance."""
    phi = (tau - 1) / (tau + 1)
    e = rng.standard_normal(shape)
    x = np.empty(shape)
    x[0] = e[0]
    for k in range(1, shape[0]):
        x[k] = phi * x[k - 1] + math.sqrt(1 - phi * phi) * e[k]
    return x


def frames(rng, v_true, y=Y, n=240, noise=0.05, tau=4.0, v_wall=2.0):
    """Layer sums whose window profile is v_true(y) (v_x / v_wall) plus AR(1) frame noise."""
    m = np.full((n, len(y)), 3.0)
    v = v_true(y)[None, :] + noise * _ar1(rng, (n, len(y)), tau)
    return LayerFrames(y, m, m * v * v_wall, v_wall, np.linspace(0, 3, n))


def tanh(y):
    return np.tanh(y / 8.0)


def test_identical_physics_gives_a_debiased_distance_near_zero():
    rng = np.random.default_rng(1)
    r = profile_l2(frames(rng, tanh), frames(rng, tanh))
    assert r["status"] == "ok" and r["n_bins"] == len(Y)
    # the raw distance is all noise; the debiased square is zero within its error
    assert r["L2_raw"] == pytest.approx(r["noise_floor"], rel=0.3)
    assert abs(r["Q"]) < 3 * r["Q_err"]
    # tau = 4 frames: blocks of ~20, ~12 blocks per run
    assert 2.5 < r["tau_frames"][0] < 6 and r["Q_neff"] == pytest.approx(240 / max(r["block_frames"]))


def test_known_distance_is_recovered_and_its_interval_covers():
    """b = a + 0.03 sin(...): true L2 = 0.03 / sqrt(2); 90 % intervals of Q cover ~90 %."""
    rng = np.random.default_rng(2)
    true = 0.03 / math.sqrt(2)
    hits, vals = 0, []
    trials = 30
    for k in range(trials):
        r = profile_l2(frames(rng, tanh), frames(rng, lambda y: tanh(y) + 0.03 * np.sin(y * 2 * np.pi / 10)),
                       n_boot=150, seed=k)
        vals.append(r["L2"])
        from scipy import stats
        t = stats.t.ppf(0.95, r["Q_neff"] - 1)
        hits += abs(r["Q"] - true ** 2) <= t * r["Q_err"]
    assert np.mean(vals) == pytest.approx(true, rel=0.1)
    assert 0.73 <= hits / trials <= 1.0, hits / trials  # nominal 0.90; 100 trials: 0.93


def test_other_bins_are_interpolated():
    # noise-free: a linear profile on bins shifted by a quarter bin is the same profile
    rng = np.random.default_rng(3)
    a = frames(rng, lambda y: y / 20, y=Y + 0.125, noise=0.0)
    b = frames(rng, lambda y: y / 20, noise=0.0)
    r = profile_l2(a, b)
    assert r["L2_raw"] < 1e-12 and r["n_bins"] == len(Y) - 1  # b's last bin lies beyond a's
    c = frames(rng, lambda y: y / 20 + 0.01, noise=0.0)
    assert profile_l2(c, b)["L2_raw"] == pytest.approx(0.01, rel=1e-9)


def test_verdicts_on_known_distances():
    rng = np.random.default_rng(4)
    base = frames(rng, tanh, noise=0.02)
    same = profile_l2(frames(rng, tanh, noise=0.02), base)
    off = profile_l2(frames(rng, lambda y: tanh(y) + 0.08, noise=0.02), base)
    q_same, _ = mean_l2([same])
    q_off, _ = mean_l2([off])
    assert l2_verdict(q_same, 0.03).status == "pass"
    v = l2_verdict(q_off, 0.03)
    assert v.status == "fail" and v.diff == pytest.approx(0.08, rel=0.05) and v.margin == 0.03
    assert v.ci[0] > 0.03
    # a distance on the margin: inconclusive, with a factor on the strain
    v = l2_verdict(Estimate(0.03 ** 2, 2e-4, 20), 0.03)
    assert v.status == "inconclusive" and "straddles" in v.reason
    assert l2_verdict(Estimate(math.nan, math.nan, math.nan), 0.03, reason="not steady").reason == "not steady"


def test_short_runs_have_no_error():
    rng = np.random.default_rng(5)
    r = profile_l2(frames(rng, tanh, n=40, tau=4.0), frames(rng, tanh, n=40, tau=4.0))
    assert r["status"].startswith("too short") and math.isnan(r["Q"]) and math.isfinite(r["L2_raw"])
    q, info = mean_l2([r])
    assert math.isnan(q.value) and info["dropped_samples"] == 1


def test_samples_are_averaged():
    rs = [{"Q": 1e-4, "Q_err": 2e-5, "Q_neff": 11.0}, {"Q": 3e-4, "Q_err": 2e-5, "Q_neff": 11.0}]
    q, info = mean_l2(rs)
    assert q.value == pytest.approx(2e-4) and q.err == pytest.approx(math.sqrt(2) * 2e-5 / 2)
    assert q.neff == pytest.approx(21.0) and info["n_samples"] == 2


def test_reference_packing_round_trip():
    rng = np.random.default_rng(6)
    a = frames(rng, tanh, n=50)
    a.mass[:, 0] = 0.0  # an empty bin
    b, why = layer_frames_from_reference(pack_layer_frames(a))
    assert why == "" and b.v_wall == a.v_wall
    assert np.allclose(b.profile(), a.profile(), rtol=1e-5, atol=1e-6, equal_nan=True)
    assert layer_frames_from_reference(None)[0] is None


def test_scatter_l2_is_unbiased_and_its_jackknife_error_covers():
    """Paired profile differences of S samples = a known mean profile + per-sample noise
    much larger than it: Q from the scatter is unbiased for the squared L2 of the mean
    difference (the naive mean of squares is not), and the 90 % interval covers."""
    from compare.profiles import scatter_l2
    from scipy import stats as sps
    rng = np.random.default_rng(3)
    y = np.linspace(-5, 5, 21)
    true = 0.08 * np.sin(y / 2.0)
    q_true = float(np.mean(true ** 2))
    qs, cover, naive = [], 0, []
    trials, S = 400, 5
    for _ in range(trials):
        res = [{"y_scaled": (y + rng.normal(0, 0.05)).tolist(),
                "diff": (true + rng.normal(0, 0.1, len(y)) + rng.normal(0, 0.05)).tolist()}
               for _ in range(S)]
        q, info = scatter_l2(res)
        assert info["n_samples"] == S and q.dof == S - 1
        qs.append(q.value)
        naive.append(np.mean([np.mean(np.asarray(r["diff"]) ** 2) for r in res]))
        t = sps.t.ppf(0.95, S - 1)
        cover += abs(q.value - q_true) <= t * q.err
    qs = np.array(qs)
    assert abs(qs.mean() - q_true) < 3 * qs.std() / np.sqrt(trials)  # unbiased
    assert np.mean(naive) > 2 * q_true  # the noise would dominate without the debiasing
    assert 0.85 <= cover / trials <= 0.97
    q, info = scatter_l2(res[:2])
    assert not np.isfinite(q.value) and "3 needed" in info["reasons"][0]


def _plug(rng, v_true, shift, y=Y, n=240, noise=0.02, tau=4.0, v_wall=2.0):
    """Frames of a symmetric cell's run whose bulk drifts as a plug by ``shift`` (v_x / v_wall,
    an even part with zero mean over samples) on top of the odd profile v_true."""
    m = np.full((n, len(y)), 3.0)
    v = v_true(y)[None, :] + shift + noise * _ar1(rng, (n, len(y)), tau)
    return LayerFrames(y, m, m * v * v_wall, v_wall, np.linspace(0, 3, n))


def test_folding_removes_a_plug_drift_and_keeps_an_odd_difference():
    """A symmetric cell's profile is odd in expectation: the fold (odd parts) removes each
    sample's even plug drift (noise, zero mean) and keeps a true odd difference exactly."""
    from compare.profiles import scatter_l2
    rng = np.random.default_rng(7)
    odd = lambda y: 0.05 * np.sin(y * np.pi / 20)  # noqa: E731 - an odd difference, L2 0.05/sqrt(2)
    res_f, res_u = [], []
    for _ in range(8):
        a = _plug(rng, lambda y: tanh(y) + odd(y), rng.normal(0, 0.15))
        b = _plug(rng, tanh, rng.normal(0, 0.15))
        res_f.append(profile_l2(a, b, n_boot=60, fold=True))
        res_u.append(profile_l2(a, b, n_boot=60))
    rf = res_f[0]
    assert rf["folded"] and rf["status"] == "ok" and rf["n_bins"] == len(Y)
    assert np.allclose(np.asarray(rf["y_scaled"]), Y)
    # the odd part of a - b is the odd difference (up to the frames' noise): the plug is gone
    assert rf["even_rms"] > 0.05 and np.max(np.abs(np.asarray(rf["diff"]) - odd(Y))) < 0.02
    qf, _ = scatter_l2(res_f)
    qu, _ = scatter_l2(res_u)
    true = float(np.mean(odd(Y) ** 2))
    assert abs(qf.value - true) < 3 * qf.err  # unbiased for the true (odd) squared distance
    assert qu.err > 5 * qf.err  # the plug drift dominates the unfolded error
    assert l2_verdict(qf, 0.10).status == "pass" and l2_verdict(qu, 0.10).status != "pass"


def test_judge_folds_only_symmetric_cells():
    from compare.judge import symmetric_cell
    assert symmetric_cell({}) and symmetric_cell({"walls": {"bottom": "counter"}, "loading": {"gravity": 0.0}})
    assert not symmetric_cell({"walls": {"bottom": "fixed"}})
    assert not symmetric_cell({"loading": {"gravity": 9.81}})
