"""Steady state and uncertainty: start detection, block averaging, central shear rate.

Block averaging (Flyvbjerg & Petersen 1989): the series is halved repeatedly
by averaging neighbour pairs; at level k (block size 2^k, n_k blocks) the
naive standard error ``SE_k = sqrt(var_k / (n_k - 1))`` grows with k until
the blocks are longer than the correlation time, then stays on a plateau;
its own uncertainty is ``SE_k / sqrt(2 (n_k - 1))``.

Plateau rule (documented choice): among the levels with at least
``min_blocks`` blocks, the plateau starts at the first level k whose SE_k
agrees with every later level j within twice their combined uncertainty,
``|SE_j - SE_k| <= 2 sqrt(err_j^2 + err_k^2)``, and whose increment to the
next level is below its own uncertainty. The quoted standard error is the
largest SE over the plateau start and the next level (the blocking estimate
approaches the plateau from below). When no level qualifies (series too
short), the largest SE over the admissible levels is quoted and
``plateau = False``.

Steady-state start: MSER (White 1997) on batch means, the truncation d that
minimises ``var(x[d:]) / (n - d)^2``; a truncation beyond half of the series
means the series is not yet stationary.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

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
    se, err, sizes = [], [], []
    b = x.copy()
    size = 1
    while len(b) >= 2:
        nb = len(b)
        v = float(np.var(b, ddof=0))
        s = math.sqrt(v / (nb - 1))
        se.append(s)
        err.append(s / math.sqrt(2.0 * (nb - 1)))
        sizes.append(size)
        if nb < 4:
            break
        m = nb // 2
        b = 0.5 * (b[0:2 * m:2] + b[1:2 * m:2])
        size *= 2
    se_a = np.array(se)
    err_a = np.array(err)
    sizes_a = np.array(sizes, np.int64)
    n_blocks = n // sizes_a
    ok = np.nonzero(n_blocks >= min_blocks)[0]
    if len(ok) == 0:
        ok = np.array([0])
    plateau_level = None
    for k in ok:
        later = ok[ok > k]
        if len(later) == 0:
            break
        tol = 2.0 * np.sqrt(err_a[later] ** 2 + err_a[k] ** 2)
        if np.all(np.abs(se_a[later] - se_a[k]) <= tol) and se_a[later[0]] - se_a[k] <= err_a[k]:
            plateau_level = int(k)
            break
    if plateau_level is None:
        k = int(ok[np.argmax(se_a[ok])])
        return BlockingResult(mean, float(se_a[k]), float(err_a[k]), False, k, n, sizes_a, se_a, err_a)
    cand = [c for c in (plateau_level, plateau_level + 1) if c in set(ok.tolist())]
    k = max(cand, key=lambda c: se_a[c])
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
