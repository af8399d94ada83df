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


def test_ratio_mean_delta_method():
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
