"""compare.stats: block averaging, steady-state start, central shear rate."""
from __future__ import annotations

import math

import numpy as np
import pytest

from compare import stats


def _ar1(phi, n, seed):
    from scipy.signal import lfilter
    rng = np.random.default_rng(seed)
    e = rng.standard_normal(n)
    e[0] /= math.sqrt(1 - phi * phi)  # start in the stationary law
    return lfilter([1.0], [1.0, -phi], e)


def _exact_se(phi, n):
    var = 1.0 / (1 - phi * phi)
    k = np.arange(1, n)
    return math.sqrt(var / n * (1 + 2 * np.sum((1 - k / n) * phi ** k)))


@pytest.mark.parametrize("phi,seed", [(0.5, 11), (0.9, 12), (0.97, 13)])
def test_blocking_ar1_standard_error(phi, seed):
    n = 2 ** 18
    x = _ar1(phi, n, seed)
    b = stats.blocking(x)
    exact = _exact_se(phi, n)
    assert b.plateau
    assert abs(b.se / exact - 1) < 0.10
    # the naive (level-0) error is far off: blocking matters
    assert b.se_levels[0] < 0.7 * exact
    assert b.block_sizes[b.level] > 1


def test_blocking_short_series_no_plateau():
    # a trend (correlated over the whole series) never reaches a plateau
    x = np.linspace(0.0, 1.0, 40) + 1e-3 * np.random.default_rng(3).standard_normal(40)
    b = stats.blocking(x)
    assert not b.plateau and math.isfinite(b.se)
    assert math.isnan(stats.blocking(np.array([1.0])).se)


def test_ratio_mean_delta_method_uncorrelated():
    rng = np.random.default_rng(5)
    n = 4000
    den = 10.0 + rng.standard_normal(n)
    num = 3.0 + 0.1 * rng.standard_normal(n)
    r, se, _ = stats.ratio_mean(num, den)
    assert r == pytest.approx(num.mean() / den.mean())
    # linearised error: var(num - r den) / (n <den>^2)
    ref = math.sqrt(np.var(num - r * den) / n) / den.mean()
    assert se == pytest.approx(ref, rel=0.2)


def test_mser_detects_transient():
    rng = np.random.default_rng(7)
    t = np.arange(4000)
    x = 5.0 * np.exp(-t / 300.0) + 0.1 * rng.standard_normal(len(t))
    d = stats.mser_start(x)
    assert d is not None and 600 < d < 2000
    assert stats.mser_start(np.full(100, 2.0)) == 0
    assert stats.mser_start(np.linspace(0, 1, 1000)) is None  # a trend never settles
    assert stats.mser_start(np.ones(3)) is None


def test_steady_start_takes_latest():
    rng = np.random.default_rng(8)
    ax = np.linspace(0, 20, 2000)
    a = np.exp(-ax / 0.3) + 0.01 * rng.standard_normal(len(ax))
    b = np.exp(-ax / 1.0) + 0.01 * rng.standard_normal(len(ax))
    start, per = stats.steady_start(ax, {"a": a, "b": b})
    assert start == per["b"] > per["a"]
    start, _ = stats.steady_start(ax, {"a": a, "trend": ax})
    assert math.isnan(start)


def test_central_shear_rate_ignores_walls():
    rng = np.random.default_rng(9)
    y = rng.uniform(0, 1, 5000)
    g = 2.5
    v = g * (y - 0.5)
    near = (y < 0.2) | (y > 0.8)
    v[near] *= 3.0  # a different slope next to the walls
    fit = stats.central_shear_rate(y, v + 1e-3 * rng.standard_normal(len(y)), 0.0, 1.0)
    assert abs(fit.slope - g) < 4 * fit.slope_err + 1e-12
    assert fit.slope_err < 1e-2
    assert abs(stats.linear_fit(y, v).slope - g) > 0.5


# ---- mean_error: integrated autocorrelation time (issue 11 §1) ----------------

def _ar1_tau(tau, n, reps, seed):
    """(reps, n) AR(1) series with integrated autocorrelation time tau = (1 + phi) / (1 - phi)."""
    from scipy.signal import lfilter
    phi = (tau - 1.0) / (tau + 1.0)
    rng = np.random.default_rng(seed)
    e = rng.standard_normal((reps, n))
    e[:, 0] /= math.sqrt(1 - phi * phi)
    return lfilter([1.0], [1.0, -phi], e, axis=1)


def _coverage(estimate, tau, n, reps, seed):
    """(coverage of the unflagged series' t(n_eff - 1) 95 % intervals of the true mean 0, flag rate)."""
    from scipy.stats import t as student_t
    hit, flagged = [], 0
    for x in _ar1_tau(tau, n, reps, seed):
        m, se, neff = estimate(x)
        if not math.isfinite(se):
            flagged += 1
            continue
        hit.append(abs(m) <= student_t.ppf(0.975, max(neff - 1.0, 1.0)) * se)
    return (float(np.mean(hit)) if hit else math.nan), flagged / reps


def _new(x):
    r = stats.mean_error(x)
    return r.mean, r.se, r.n_eff


def _old_blocking(x):
    b = stats.blocking(x)
    return b.mean, b.se, float(len(x))


@pytest.mark.parametrize("phi,seed", [(0.5, 21), (0.9, 22), (0.97, 23)])
def test_mean_error_long_ar1_is_exact(phi, seed):
    n = 2 ** 16
    x = _ar1(phi, n, seed)
    r = stats.mean_error(x)
    tau = (1 + phi) / (1 - phi)
    assert not r.too_short and r.n == n
    assert r.tau == pytest.approx(tau, rel=0.1)
    assert r.n_eff == pytest.approx(n / r.tau)
    assert r.se == pytest.approx(_exact_se(phi, n), rel=0.1)
    assert r.window >= stats.WINDOW_C * r.tau


def test_mean_error_too_short_gives_nan_never_a_small_number():
    x = _ar1_tau(50.0, 100, 1, 31)[0]  # n = 2 tau
    r = stats.mean_error(x)
    assert r.too_short and math.isnan(r.se) and math.isfinite(r.mean)
    # a trend is correlated over the whole series
    r = stats.mean_error(np.linspace(0.0, 1.0, 400) + 1e-3 * np.random.default_rng(3).standard_normal(400))
    assert r.too_short and math.isnan(r.se)
    # white noise of 100 samples is long enough, with the iid error
    x = np.random.default_rng(4).standard_normal(100)
    r = stats.mean_error(x)
    assert not r.too_short and r.se == pytest.approx(x.std(ddof=1) / 10, rel=0.25)
    assert math.isnan(stats.mean_error(np.array([1.0])).se)
    assert math.isnan(stats.mean_error(np.zeros(0)).mean)
    c = stats.mean_error(np.full(50, 4.0))  # a constant is known exactly
    assert c.se == 0.0 and c.mean == 4.0 and not c.too_short
    assert stats.mean_and_error(x) == (r.mean, r.se)


@pytest.mark.parametrize("n,tau", [(150, 3.0), (400, 9.0), (1000, 20.0)])
def test_mean_error_coverage_small_monte_carlo(n, tau):
    """Over AR(1) series not flagged, t(n_eff - 1) 95 % intervals cover the truth
    90 - 98 % of the time (full grid: tests/validation/test_error_coverage.py)."""
    cov, flag = _coverage(_new, tau, n, 300, 41)
    assert flag < 0.3
    assert 0.90 <= cov <= 0.98, (cov, flag)


def test_old_blocking_error_undercovers_short_series():
    """The contrast that motivated mean_error: 200 samples, tau = 9."""
    cov_old, _ = _coverage(_old_blocking, 9.0, 200, 300, 42)
    assert cov_old < 0.87, cov_old


def test_mean_error_flags_series_shorter_than_their_correlation():
    _, flag = _coverage(_new, 20.0, 100, 200, 43)  # n = 5 tau
    assert flag > 0.9


def test_ratio_mean_correlated_ar1_coverage():
    """mu = <num> / <den> of correlated AR(1) numerator and denominator (tau 10,
    correlation 0.8): the delta-method error on the joint series covers the known
    ratio; an error that ignores the correlation in time (iid) does not."""
    from scipy.stats import t as student_t
    n, reps, R0 = 2000, 200, 0.35
    a = _ar1_tau(10.0, n, reps, 51)
    b = 0.8 * a + 0.6 * _ar1_tau(10.0, n, reps, 52)
    den = 1e4 * (1.0 + 0.05 * a)
    num = R0 * 1e4 * (1.0 + 0.05 * b)
    hit, hit_iid = [], []
    for nu, de in zip(num, den):
        r, se, e = stats.ratio_mean(nu, de)
        assert not e.too_short and 4 < e.tau < 30
        hit.append(abs(r - R0) <= student_t.ppf(0.975, e.n_eff - 1) * se)
        u = (nu - r * de) / de.mean()
        hit_iid.append(abs(r - R0) <= 1.96 * u.std(ddof=1) / math.sqrt(n))
    assert 0.90 <= np.mean(hit) <= 0.98, np.mean(hit)
    assert np.mean(hit_iid) < 0.6


def test_mser_white_statistic_finds_the_end_of_a_transient():
    """AR(0.9) (sd 2.3) with the first 120 of 1000 samples shifted by +3: White's
    statistic var(x[d:]) / (n - d) truncates near 120; var / (n - d)^2 (the old
    code) penalises truncation and keeps most of the transient (median ~40)."""
    starts = []
    for seed in range(40):
        x = _ar1(0.9, 1000, 1000 + seed)
        x[:120] += 3.0
        starts.append(stats.mser_start(x))
    starts = np.array(starts, float)
    assert 90 <= np.median(starts) <= 160, np.median(starts)
    assert np.mean(starts >= 80) > 0.6


def test_variance_of_mean_curve_is_unbiased_about_the_sample_mean():
    """The window sum of lag-unbiased autocovariances over n - 2 M - 1 has no
    mean-subtraction bias: white noise (n = 50, M = 10; without the correction
    it reads (n - 2 M - 1) / n = 0.58 of the truth) and AR(1) tau = 10 (n = 200,
    M = 30 = 3 tau: 0.7 without)."""
    from scipy.signal import lfilter
    rng = np.random.default_rng(71)
    x = rng.standard_normal((2500, 50))
    v = np.mean([stats._var_mean_curve(stats._lag_sums(r - r.mean()))[10] for r in x])
    assert v * 50 == pytest.approx(1.0, abs=0.06)
    X = _ar1_tau(10.0, 200, 2500, 72)
    v = np.mean([stats._var_mean_curve(stats._lag_sums(r - r.mean()))[30] for r in X])
    phi = 9.0 / 11.0
    assert v == pytest.approx(_exact_se(phi, 200) ** 2, rel=0.08)


def test_mean_error_small_sample_factor():
    """The quoted error carries t_0.975(nu) / t_0.975(n_eff - 1), nu = n / (2 M* + 1)
    the error estimate's own degrees of freedom (> 1 where nu < n_eff - 1)."""
    from scipy.stats import t as student_t
    x = _ar1_tau(10.0, 400, 1, 73)[0]
    r = stats.mean_error(x)
    assert not r.too_short and 0 < r.peak <= r.window
    assert r.dof == pytest.approx(400 / (2 * r.peak + 1))
    curve = stats._var_mean_curve(stats._lag_sums(x - x.mean()))
    assert r.se_raw ** 2 == pytest.approx(curve[: r.window + 1].max(), rel=1e-12)
    f = student_t.ppf(0.975, r.dof) / student_t.ppf(0.975, r.n_eff - 1)
    assert f > 1.03 and r.se == pytest.approx(r.se_raw * f, rel=1e-12)


def test_drift_test_size_and_power_fast():
    """Fast subset of tests/validation/test_verdict_errors.py::test_drift: stationary AR(1)
    series are flagged about 5 % of the time or less; a linear drift of 12 standard errors
    of the mean across the window, and a hump of the same height, are flagged most of the time."""
    from tests.validation.sim_verdicts import ar1
    rng = np.random.default_rng(8)
    n, tau = 1000, 5.0
    X = ar1(tau, n, 300, rng)
    se = math.sqrt(tau / n)
    s = np.arange(n) / n
    flag = lambda Y: np.mean([stats.mean_error(y).drift_p < stats.DRIFT_ALPHA for y in Y])  # noqa: E731
    assert flag(X) <= 0.08
    assert flag(X + 12 * se * (s - 0.5)) >= 0.8
    assert flag(X + 12 * se * np.sin(np.pi * s)) >= 0.8
    e = stats.mean_error(X[0])
    assert e.dof_window == pytest.approx(n / (2 * e.window + 1)) and e.dof_window <= e.dof
    assert e.sd == pytest.approx(float(np.std(X[0], ddof=1)))
