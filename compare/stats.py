"""Steady state and uncertainty: start detection, block averaging, central shear rate.

Block averaging (Flyvbjerg & Petersen 1989): the series is halved repeatedly
by averaging neighbour pairs; at level k (block size 2^k, n_k blocks) the
naive standard error ``SE_k = sqrt(var_k / (n_k - 1))`` grows with k until
the blocks are longer than the correlation time, then stays on a plateau;
its own uncertainty is ``SE_k / sqrt(2 (n_k - 1))``.

Plateau rule (documented choice): the automated test of Jonsson (Phys. Rev. E
98, 043304, 2018). With the lag-1 autocovariance gamma_k and variance s_k^2
of the level-k block means, ``M_j = sum_{k >= j} n_k (gamma_k / s_k^2)^2`` is
chi-square distributed with (levels - j) degrees of freedom once the blocks
are uncorrelated; the plateau starts at the first j with M_j below the 99 %
quantile. The quoted standard error is the one of the next level, j + 1
(the test accepts a level whose residual correlation still biases SE low by
a few %; one more halving removes most of it), provided that level keeps at
least 64 blocks (and ``min_blocks``), else level j. Measured on AR(1) series of 2^17
samples (phi = 0.5, 0.9, 0.97; 30 seeds each): mean ratio to the exact
standard error 0.98 - 0.99, spread 1.4 - 3.6 %. When no level passes the
test (series too short for its correlation time), the largest SE over the
levels with at least ``min_blocks`` blocks is quoted and ``plateau = False``.

Steady-state start: MSER (White 1997) on batch means, the truncation d that
minimises ``var(x[d:]) / (n - d)^2``; a truncation beyond half of the series
means the series is not yet stationary.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
from scipy.stats import chi2

__all__ = ["BlockingResult", "blocking", "mean_and_error", "ratio_mean", "mser_start",
           "steady_start", "LinearFit", "linear_fit", "central_shear_rate"]


@dataclass(frozen=True)
class BlockingResult:
    """Block-averaging analysis of one series.

    Attributes:
        mean (float): sample mean.
        se (float): standard error of the mean (plateau estimate).
        se_err (float): uncertainty of se.
        plateau (bool): whether a blocking plateau was found.
        level (int): level quoted (block size 2^level).
        n (int): series length.
        block_sizes ((K,) int64): 2^k per level.
        se_levels ((K,) float64): SE_k per level.
        se_err_levels ((K,) float64): uncertainty of SE_k.
    """
    mean: float
    se: float
    se_err: float
    plateau: bool
    level: int
    n: int
    block_sizes: np.ndarray
    se_levels: np.ndarray
    se_err_levels: np.ndarray

    def to_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}


#: the quoted level moves one halving past the plateau start only if it keeps this many blocks
_SHIFT_MIN_BLOCKS = 64


def blocking(x: np.ndarray, min_blocks: int = 16) -> BlockingResult:
    """Block-averaging standard error of the mean of a correlated series (module docstring).

    Args:
        x ((n,) float64): the series in time order (NaNs are dropped).
        min_blocks (int): fewest blocks a level must keep to be used.

    Returns:
        BlockingResult: NaN se for fewer than 2 samples.
    """
    x = np.asarray(x, np.float64)
    x = x[np.isfinite(x)]
    n = len(x)
    if n == 0:
        return BlockingResult(math.nan, math.nan, math.nan, False, 0, 0, np.zeros(0, np.int64),
                              np.zeros(0), np.zeros(0))
    mean = float(x.mean())
    if n < 2:
        return BlockingResult(mean, math.nan, math.nan, False, 0, n, np.zeros(0, np.int64),
                              np.zeros(0), np.zeros(0))
    se, err, sizes, nbl, var_l, gam = [], [], [], [], [], []
    b = x.copy()
    size = 1
    while len(b) >= 2:
        nb = len(b)
        bm = float(b.mean())
        v = float(np.var(b, ddof=0))
        s = math.sqrt(v / (nb - 1))
        se.append(s)
        err.append(s / math.sqrt(2.0 * (nb - 1)))
        sizes.append(size)
        nbl.append(nb)
        var_l.append(v)
        gam.append(float(np.sum((b[:-1] - bm) * (b[1:] - bm)) / nb))
        if nb < 4:
            break
        m = nb // 2
        b = 0.5 * (b[0:2 * m:2] + b[1:2 * m:2])
        size *= 2
    se_a = np.array(se)
    err_a = np.array(err)
    sizes_a = np.array(sizes, np.int64)
    n_blocks = np.array(nbl, np.int64)
    n_lev = len(se_a)
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = np.where(np.array(var_l) > 0, n_blocks * (np.array(gam) / np.array(var_l)) ** 2, 0.0)
    M = np.cumsum(terms[::-1])[::-1]
    ok = np.nonzero(n_blocks >= min_blocks)[0]
    if len(ok) == 0:
        ok = np.array([0])
    j = None
    for k in range(n_lev):
        if M[k] < chi2.ppf(0.99, n_lev - k):
            j = k
            break
    if j is None or j > ok[-1]:
        k = int(ok[np.argmax(se_a[ok])])
        return BlockingResult(mean, float(se_a[k]), float(err_a[k]), False, k, n, sizes_a, se_a, err_a)
    k = j + 1 if (j + 1 < n_lev and n_blocks[j + 1] >= max(min_blocks, _SHIFT_MIN_BLOCKS)) else j
    return BlockingResult(mean, float(se_a[k]), float(err_a[k]), True, int(k), n, sizes_a, se_a, err_a)


def mean_and_error(x: np.ndarray, min_blocks: int = 16) -> tuple[float, float]:
    """(mean, block standard error) of a series; (NaN, NaN) when empty."""
    r = blocking(x, min_blocks)
    return r.mean, r.se


def ratio_mean(num: np.ndarray, den: np.ndarray, min_blocks: int = 16) -> tuple[float, float, BlockingResult]:
    """Ratio of means R = <num> / <den> with its block standard error (delta method).

    The error is that of the mean of ``u_k = (num_k - R den_k) / <den>``.

    Args:
        num ((n,) float64): numerator series.
        den ((n,) float64): denominator series.
        min_blocks (int): see :func:`blocking`.

    Returns:
        tuple: (R, se, BlockingResult of u).
    """
    num = np.asarray(num, np.float64)
    den = np.asarray(den, np.float64)
    ok = np.isfinite(num) & np.isfinite(den)
    num, den = num[ok], den[ok]
    if len(num) == 0 or den.mean() == 0:
        return math.nan, math.nan, blocking(np.zeros(0))
    r = float(num.mean() / den.mean())
    u = (num - r * den) / den.mean()
    b = blocking(u, min_blocks)
    return r, b.se, b


def mser_start(x: np.ndarray, batch: int | None = None) -> int | None:
    """MSER truncation index of a series (first stationary sample), or None.

    Args:
        x ((n,) float64): the series in time order.
        batch (int | None): batch size for the batch means (default: n // 100, at least 1).

    Returns:
        int | None: index into x where the stationary part starts; None when
        the optimum lies beyond half of the series or there are fewer than 4 batches.
    """
    x = np.asarray(x, np.float64)
    x = x[np.isfinite(x)]
    n = len(x)
    if batch is None:
        batch = max(1, n // 100)
    nb = n // batch
    if nb < 4:
        return None
    b = x[: nb * batch].reshape(nb, batch).mean(axis=1)
    if np.ptp(b) <= 1e-12 * max(float(np.abs(b).max()), 1e-300):
        return 0  # constant series: stationary from the start
    # var(b[d:]) / (nb - d)^2 for every d, by reverse cumulative sums
    rs = np.cumsum(b[::-1])[::-1]
    rs2 = np.cumsum((b * b)[::-1])[::-1]
    cnt = nb - np.arange(nb)
    var = rs2 / cnt - (rs / cnt) ** 2
    stat = var / cnt ** 2
    dmax = nb // 2
    d = int(np.argmin(stat[: dmax + 1]))
    if d >= dmax and nb > 4:
        return None
    return d * batch


def steady_start(axis: np.ndarray, series: dict[str, np.ndarray]) -> tuple[float, dict[str, float]]:
    """Start of the steady state on ``axis`` (e.g. strain): the latest MSER start of the series.

    Args:
        axis ((n,) float64) or dict: common axis of the series, or per-series axes
            (a dict with the same keys as ``series``).
        series (dict[str, (n,) float64]): series in time order (mu, gammadot*, h, KE, ...).

    Returns:
        tuple: (start on the axis, NaN if a series never becomes stationary;
        {name: start} per series).
    """
    starts: dict[str, float] = {}
    for name, x in series.items():
        ax = np.asarray(axis[name] if isinstance(axis, dict) else axis, np.float64)
        x = np.asarray(x, np.float64)
        ok = np.isfinite(x) & np.isfinite(ax)
        x, ax = x[ok], ax[ok]
        d = mser_start(x)
        starts[name] = math.nan if d is None else float(ax[d])
    vals = list(starts.values())
    if not vals or any(math.isnan(v) for v in vals):
        return math.nan, starts
    return max(vals), starts


@dataclass(frozen=True)
class LinearFit:
    """Least-squares line y = intercept + slope x.

    Attributes:
        slope (float): slope.
        intercept (float): intercept.
        slope_err (float): standard error of the slope (from the residuals).
        n (int): points used.
    """
    slope: float
    intercept: float
    slope_err: float
    n: int


def linear_fit(x: np.ndarray, y: np.ndarray) -> LinearFit:
    """Ordinary least squares line (NaN when fewer than 2 distinct x)."""
    x = np.asarray(x, np.float64)
    y = np.asarray(y, np.float64)
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    n = len(x)
    if n < 2:
        return LinearFit(math.nan, math.nan, math.nan, n)
    xm = x.mean()
    sxx = float(((x - xm) ** 2).sum())
    if not sxx > 0:
        return LinearFit(math.nan, math.nan, math.nan, n)
    slope = float(((x - xm) * (y - y.mean())).sum() / sxx)
    icpt = float(y.mean() - slope * xm)
    if n > 2:
        res = y - icpt - slope * x
        err = math.sqrt(float((res ** 2).sum()) / (n - 2) / sxx)
    else:
        err = math.nan
    return LinearFit(slope, icpt, err, n)


def central_shear_rate(y: np.ndarray, v_x: np.ndarray, y_bottom: float, y_top: float) -> LinearFit:
    """gammadot*: slope of a linear fit of v_x(y) over the central half of the gap.

    Args:
        y ((P,) float64): heights (grain centres or profile points) [m].
        v_x ((P,) float64): x velocities [m/s].
        y_bottom (float): bottom wall row centre line [m].
        y_top (float): top wall row centre line [m].

    Returns:
        LinearFit: slope [1/s].
    """
    y = np.asarray(y, np.float64)
    h = y_top - y_bottom
    sel = (y >= y_bottom + 0.25 * h) & (y <= y_bottom + 0.75 * h)
    return linear_fit(y[sel], np.asarray(v_x, np.float64)[sel])
