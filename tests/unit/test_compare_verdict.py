"""Equivalence verdicts (TOST), Welch degrees of freedom, extrapolations, tolerance files."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats as sps

from compare.verdict import (DEFAULT_TOLERANCES_PATH, Estimate, ToleranceError, best_extrapolation,
                             combine, equivalence, estimate_from_summary, extrapolate,
                             load_tolerances, welch_df)


def _sample_estimate(x):
    x = np.asarray(x, np.float64)
    return Estimate(float(x.mean()), float(x.std(ddof=1) / math.sqrt(len(x))), float(len(x)))


def test_welch_df_matches_scipy_welch_test():
    rng = np.random.default_rng(1)
    a, b = rng.normal(0, 1, 12), rng.normal(0, 3, 40)
    res = sps.ttest_ind(a, b, equal_var=False)
    assert welch_df(_sample_estimate(a), _sample_estimate(b)) == pytest.approx(res.df, rel=1e-12)


def test_known_verdicts():
    m = 0.02
    # difference 0.001, tiny errors: the 90 % interval sits well inside +-0.02
    v = equivalence(Estimate(0.281, 0.002, 50), Estimate(0.280, 0.002, 50), m, quantity="mu")
    assert v.status == "pass" and v.scale_to_decide == 1.0 and v.quantity == "mu"
    # difference 0.05 with the same errors: interval entirely above the margin
    v = equivalence(Estimate(0.33, 0.002, 50), Estimate(0.28, 0.002, 50), m)
    assert v.status == "fail"
    v = equivalence(Estimate(0.23, 0.002, 50), Estimate(0.28, 0.002, 50), m)
    assert v.status == "fail" and v.ci[1] < -m
    # difference 0.005, errors of 0.01: interval straddles the margin
    v = equivalence(Estimate(0.285, 0.01, 50), Estimate(0.280, 0.01, 50), m)
    assert v.status == "inconclusive" and "pass at this difference" in v.reason
    assert 1 < v.scale_to_decide < math.inf
    # no error known: inconclusive, never a pass
    v = equivalence(Estimate(0.28, math.nan, math.nan), Estimate(0.28, 0.001, 50), m)
    assert v.status == "inconclusive" and "honest error" in v.reason
    v = equivalence(Estimate(math.nan, 0.001, 10), Estimate(0.28, 0.001, 50), m)
    assert v.status == "inconclusive"
    with pytest.raises(ValueError):
        equivalence(Estimate(1, 1, 3), Estimate(1, 1, 3), 0.0)


def test_interval_uses_t_quantiles_of_the_welch_df():
    a, b = Estimate(1.0, 0.3, 4), Estimate(0.0, 0.4, 6)
    v = equivalence(a, b, 10.0)
    df = welch_df(a, b)
    half = sps.t.ppf(0.95, df) * math.hypot(0.3, 0.4)
    assert v.ci == pytest.approx((1.0 - half, 1.0 + half), rel=1e-12)
    assert df < 8  # far from the normal limit: normal quantiles would be too narrow


def test_tost_equals_two_one_sided_t_tests():
    """The CI90 rule is Schuirmann's two one-sided tests at 5 % (checked with scipy's Welch tests)."""
    rng = np.random.default_rng(7)
    m = 0.5
    for _ in range(200):
        a = rng.normal(rng.uniform(-1, 1), 1.0, 15)
        b = rng.normal(0.0, 1.5, 25)
        v = equivalence(_sample_estimate(a), _sample_estimate(b), m)
        p_lo = sps.ttest_ind(a + m, b, equal_var=False, alternative="greater").pvalue
        p_hi = sps.ttest_ind(a - m, b, equal_var=False, alternative="less").pvalue
        assert (v.status == "pass") == (max(p_lo, p_hi) < 0.05)


@pytest.mark.parametrize("true_diff", [0.02, -0.02])
def test_false_pass_rate_at_the_margin_is_at_most_five_percent(true_diff):
    """Two methods that differ by exactly the margin must pass at most 5 % of the time."""
    rng = np.random.default_rng(11)
    trials, m = 4000, 0.02
    n_a, n_b = 8, 30  # few effective samples, unequal: the Welch df matter
    passes = 0
    for _ in range(trials):
        a = rng.normal(true_diff, 0.02, n_a)
        b = rng.normal(0.0, 0.03, n_b)
        passes += equivalence(_sample_estimate(a), _sample_estimate(b), m).status == "pass"
    rate = passes / trials
    # nominal size 5 %; 3 binomial standard deviations of slack (0.35 %)
    assert rate <= 0.05 + 3 * math.sqrt(0.05 * 0.95 / trials), rate
    # and the test is not trivially conservative: identical methods pass often at this precision
    ok = sum(equivalence(_sample_estimate(rng.normal(0, 0.005, 30)),
                         _sample_estimate(rng.normal(0, 0.005, 30)), m).status == "pass"
             for _ in range(500))
    assert ok / 500 > 0.95


def test_scale_to_decide_decides():
    a, b = Estimate(0.285, 0.01, 200), Estimate(0.280, 0.01, 200)
    v = equivalence(a, b, 0.02)
    assert v.status == "inconclusive"
    k = v.scale_to_decide * 1.05
    sa = Estimate(a.value, a.err / math.sqrt(k), a.neff * k)
    sb = Estimate(b.value, b.err / math.sqrt(k), b.neff * k)
    assert equivalence(sa, sb, 0.02).status == "pass"
    # on the fail side
    v = equivalence(Estimate(0.305, 0.01, 200), b, 0.02)
    assert v.status == "inconclusive" and "fail at this difference" in v.reason
    k = v.scale_to_decide * 1.05
    assert equivalence(Estimate(0.305, 0.01 / math.sqrt(k), 200 * k),
                       Estimate(b.value, b.err / math.sqrt(k), 200 * k), 0.02).status == "fail"


def test_intersection_union():
    P = equivalence(Estimate(0, 0.001, 50), Estimate(0, 0.001, 50), 0.1)
    F = equivalence(Estimate(1, 0.001, 50), Estimate(0, 0.001, 50), 0.1)
    I = equivalence(Estimate(0.1, 0.05, 50), Estimate(0, 0.05, 50), 0.1)
    assert (P.status, F.status, I.status) == ("pass", "fail", "inconclusive")
    assert combine([P, P, P]) == "pass"
    assert combine([P, I, P]) == "inconclusive"
    assert combine([P, I, F]) == "fail"
    assert combine([]) == "inconclusive"


def test_estimate_from_summary_reads_nulls_as_nan():
    e = estimate_from_summary({"mu": 0.28, "mu_err": None}, "mu")
    assert e.value == 0.28 and math.isnan(e.err) and math.isnan(e.neff)
    e = estimate_from_summary({"phi": 0.81, "phi_err": 0.001, "phi_neff": 40}, "phi")
    assert (e.value, e.err, e.neff) == (0.81, 0.001, 40.0)


@pytest.mark.parametrize("form,law", [("1/kappa", lambda k: 0.80 + 30.0 / k),
                                      ("1/sqrt(kappa)", lambda k: 3.10 - 8.0 / np.sqrt(k))])
def test_extrapolation_recovers_synthetic_laws(form, law):
    rng = np.random.default_rng(3)
    kappa = np.array([1e3, 3e3, 1e4, 3e4, 1e5])
    err = np.full(len(kappa), 2e-3)
    a_true = float(law(np.inf))
    hits, picked, trials = 0, 0, 400
    for _ in range(trials):
        y = law(kappa) + rng.normal(0, err)
        r = extrapolate(kappa, y, err, form)
        hits += abs(r.limit.value - a_true) <= 1.96 * r.limit.err
        best, fits = best_extrapolation(kappa, y, err)
        picked += best.form == form
        assert set(fits) == {"1/kappa", "1/sqrt(kappa)"}
    assert 0.90 <= hits / trials <= 0.99  # the limit's error bar covers the truth
    assert picked / trials > 0.9  # the data tell the forms apart at these errors


def test_extrapolation_edge_cases():
    r = extrapolate([1e4], [1.0], [0.1])
    assert math.isnan(r.limit.value)
    r = extrapolate([1e3, 1e4], [1.0, 0.9], [0.1, 0.1], neff=[20, 30])
    assert r.dof == 0 and r.limit.neff == 20 and math.isfinite(r.limit.err)
    with pytest.raises(ValueError):
        extrapolate([1, 2], [1, 2], [1, 1], form="kappa^2")


def test_default_tolerances_load_and_cover_the_headline_quantities():
    tol = load_tolerances()
    assert DEFAULT_TOLERANCES_PATH.exists()
    for q in ("mu", "mu_wall", "phi", "z", "z_raw", "I_center", "gamma_dot_star_ratio", "xi_v"):
        assert q in tol and tol[q].note, q
        assert tol[q].level == 0.90
    assert tol["mu"].margin(0.28) == 0.02
    assert tol["I_center"].margin(0.01) == pytest.approx(0.0025)


@pytest.mark.parametrize("text,word", [
    ("[mu]\nabs = -1\n", "mu.abs"),
    ("[mu]\nabsolute = 0.1\n", "mu.absolute"),
    ("[mu]\nlevel = 0.9\n", "give abs and/or rel"),
    ("[mu]\nabs = 0.1\napplies = \"sometimes\"\n", "mu.applies"),
    ("mu = 3\n", "must be a table"),
    ("[mu\n", "not valid TOML"),
])
def test_bad_tolerance_files(tmp_path, text, word):
    p = tmp_path / "t.toml"
    p.write_text(text)
    with pytest.raises(ToleranceError, match=word.replace("(", r"\(")) as e:
        load_tolerances(p)
    assert "\n" not in str(e.value)


def test_extrapolation_error_grows_with_excess_scatter():
    """Points scattered more than their error bars say: the limit's error takes the scatter."""
    kappa = np.array([1e3, 3e3, 1e4, 3e4, 1e5])
    x = 1.0 / kappa
    err = np.full(5, 1e-3)
    for noise in (np.array([1, -1, 1, -1, 1]) * 5e-3, np.array([1, -1, 1, -1, 1]) * 2e-4):
        y = 0.8 + 30 * x + noise
        r = extrapolate(kappa, y, err, "1/kappa")
        _, cov_u = np.polyfit(x, y, 1, w=1 / err, cov="unscaled")
        _, cov_s = np.polyfit(x, y, 1, w=1 / err, cov=True)  # scaled by chi2 / dof
        want = cov_s if r.chi2 / r.dof > 1 else cov_u
        assert r.limit.err == pytest.approx(math.sqrt(want[1, 1]), rel=1e-9)
        assert r.slope_err == pytest.approx(math.sqrt(want[0, 0]), rel=1e-9)


def test_false_pass_rate_with_the_run_error_estimator_on_correlated_series():
    """End to end with compare.stats.mean_error on AR(1) series (tau ~ 10): two runs whose
    true means differ by the margin pass at most 5 % of the time."""
    from compare.stats import mean_error
    rng = np.random.default_rng(21)
    phi_ar, n, trials, m = 0.82, 600, 600, 0.02  # tau = (1 + phi) / (1 - phi) ~ 10

    from scipy.signal import lfilter

    def ar1(mu, sd):
        e = rng.normal(0, sd * math.sqrt(1 - phi_ar ** 2), n)
        e[0] = rng.normal(0, sd)  # stationary start
        return mu + lfilter([1.0], [1.0, -phi_ar], e)

    passes = decided = 0
    for _ in range(trials):
        ea, eb = mean_error(ar1(m, 0.05)), mean_error(ar1(0.0, 0.05))
        if ea.too_short or eb.too_short:
            continue
        decided += 1
        v = equivalence(Estimate(ea.mean, ea.se, ea.n_eff), Estimate(eb.mean, eb.se, eb.n_eff), m)
        passes += v.status == "pass"
    assert decided > 0.9 * trials
    assert passes / decided <= 0.05 + 3 * math.sqrt(0.05 * 0.95 / decided), passes / decided


# ---- error control (issue 23 item 3): fast subsets of tests/validation/test_verdict_errors.py

def test_welch_uses_the_estimators_own_dof():
    a = Estimate(0.0, 1.0, 40.0, 6.0)
    b = Estimate(0.0, 1.0, 40.0, 6.0)
    assert a.dof == 6.0 and welch_df(a, b) == pytest.approx(12.0)
    assert Estimate(0.0, 1.0, 40.0).dof == 39.0  # no df: n_eff - 1
    e = estimate_from_summary({"mu": 0.3, "mu_err": 0.01, "mu_neff": 40, "mu_dof": 6.5}, "mu")
    assert e.dof == 6.5


def test_holm_over_points_holds_the_family_wise_false_fail():
    from tests.validation.sim_verdicts import holm_false_fail
    r = holm_false_fail(10, 300, np.random.default_rng(5))
    assert r["union"] > 0.25  # the union rule: ~38 % at 10 points on the margin
    assert r["holm"] <= 0.08, r


def test_combine_fails_only_where_holm_rejects():
    F_weak = equivalence(Estimate(1.2, 0.09, 1e6), Estimate(0, 0, math.inf), 1.0)  # p ~ 0.013
    P = equivalence(Estimate(0, 0.001, 50), Estimate(0, 0.001, 50), 0.1)
    assert F_weak.status == "fail" and 0.01 < F_weak.p_fail < 0.025
    assert combine([F_weak]) == "fail"
    assert combine([F_weak] + [P] * 4) == "inconclusive"  # 0.013 > 0.05 / 5
    F_strong = equivalence(Estimate(2.0, 0.09, 1e6), Estimate(0, 0, math.inf), 1.0)
    assert combine([F_strong] + [P] * 4) == "fail"


def test_relative_margin_of_the_pooled_level():
    from compare.verdict import relative_equivalence
    # a = 1.25, b = 1.0: against rel |b| the difference sits on the margin 0.25; of the pooled
    # level 1.125 the margin is 0.281, and the interval is of ln(a / b) mapped back
    d = Estimate(0.25, 0.01, 1e6)
    m = Estimate(1.125, 0.005, 1e6)
    v = relative_equivalence(d, m, 0.25)
    assert v.margin == pytest.approx(0.28125) and v.status == "pass"
    assert v.ci[0] < 0.25 < v.ci[1] < v.margin
    # the one-sided excess of the old rule at a relative error of 5 % per run
    from tests.validation.sim_verdicts import relative_false_pass
    r = relative_false_pass(600, np.random.default_rng(3), rel=0.25, cv=0.05)
    assert r["a above b"]["pooled"] <= 0.05 + 2 * math.sqrt(0.05 * 0.95 / 600), r


def test_gross_difference_on_a_short_run_fails():
    """600 disks, strain 6: LAMMPS kappa 100 phi 0.8329 +- 0.0008 against NSCD 0.8125, whose
    window is too short for an error (its sd 0.002 bounds the error of its mean)."""
    nscd = estimate_from_summary({"phi": 0.8125, "phi_err": None, "phi_neff": 12.0,
                                  "phi_sd": 0.002}, "phi")
    md = Estimate(0.8329, 0.0008, 200.0)
    v = equivalence(nscd, md, 0.003, quantity="phi")
    assert v.status == "fail" and v.gross and "gross difference" in v.reason and v.cause == "gross"
    assert "most conservative error" in v.reason
    # a difference near the margin stays inconclusive on the bound
    near = estimate_from_summary({"phi": 0.8329 - 0.004, "phi_neff": 12.0, "phi_sd": 0.002}, "phi")
    assert equivalence(near, md, 0.003).status == "inconclusive"
    # a window shorter than 3 correlation times has no usable bound
    tiny = estimate_from_summary({"phi": 0.8125, "phi_neff": 2.0, "phi_sd": 0.002}, "phi")
    assert equivalence(tiny, md, 0.003).status == "inconclusive"


def test_not_stationary_never_decides():
    e = estimate_from_summary({"mu": 0.5, "mu_err": 0.001, "mu_neff": 100,
                               "not_stationary": ["mu"]}, "mu")
    v = equivalence(e, Estimate(0.3, 0.001, 100), 0.02)
    assert v.status == "inconclusive" and "not stationary" in v.reason
    assert v.cause == "not stationary" and not v.reachable


def test_scale_to_decide_is_bounded_and_says_reachable():
    # df 0.04 made the t quantile (and the factor) explode; normal quantiles do not
    v = equivalence(Estimate(0.01, 0.01, 1.04), Estimate(0.0, 0.0, math.inf), 0.02)
    assert v.status == "inconclusive" and v.scale_to_decide < 10 and v.reachable
    v = equivalence(Estimate(0.0199, 0.01, 100), Estimate(0.0, 0.0, math.inf), 0.02)
    assert not v.reachable and "not reachable" in v.reason
    assert math.isfinite(v.scale_to_decide) and v.scale_to_decide > 25


def test_sequential_boundaries_and_steps():
    from compare.sequential import Design, boundaries, look_level, next_step, sequential_verdict
    # Lan-DeMets O'Brien-Fleming and Pocock, one-sided 0.025, four equal looks (published)
    assert boundaries([0.25, 0.5, 0.75, 1.0], 0.025, "obf") == pytest.approx(
        [4.333, 2.963, 2.359, 2.014], abs=2e-3)
    assert boundaries([0.25, 0.5, 0.75, 1.0], 0.025, "pocock") == pytest.approx(
        [2.368, 2.366, 2.358, 2.351], abs=2e-3)
    assert boundaries([1.0], 0.05) == pytest.approx([1.6449], abs=1e-4)
    d = Design()
    assert look_level(d, [1 / 8]) > 0.97  # stricter than 90 % at every look
    v = sequential_verdict(Estimate(0.01, 0.02, 200), Estimate(0.0, 0.02, 200), 0.05, d, [1 / 8])
    st = next_step(v, d, [1 / 8])
    assert v.status == "inconclusive" and st.action == "extend" and 1.5 <= st.factor <= 8
    v = sequential_verdict(Estimate(0.0499, 0.01, 200), Estimate(0.0, 0.01, 200), 0.05, d, [1 / 8])
    assert next_step(v, d, [1 / 8]).action == "stop"


def test_sequential_extends_a_drifting_or_short_run():
    from compare.sequential import Design, next_step, sequential_verdict
    d = Design()
    drifting = Estimate(0.01, 0.005, 200, stationary=False)
    v = sequential_verdict(drifting, Estimate(0.0, 0.005, 200), 0.05, d, [1 / 8])
    st = next_step(v, d, [1 / 8])
    assert v.cause == "not stationary" and st.action == "extend" and st.factor == 2.0
    v = sequential_verdict(Estimate(0.01, math.nan, 5), Estimate(0.0, 0.005, 200), 0.05, d, [0.5])
    assert next_step(v, d, [0.5]).action == "extend"
