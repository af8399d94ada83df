"""Steady state and uncertainty: start detection, errors of correlated means, gammadot*.

Errors (what summary.json quotes): :func:`mean_error`, the integrated
autocorrelation time ``tau = 1 + 2 sum_k rho(k)`` (statistical inefficiency,
the emcee / pymbar convention) over Sokal's self-consistent lag window
``M >= c tau`` (c = 2.5), with the mean-subtraction bias removed
(``var_mean = sum_{|k| <= M} C(k) / (n - 2 M - 1)``), made non-decreasing in
M, and a small-sample factor ``t_0.975(nu) / t_0.975(n_eff - 1)``
(``nu = n / (2 M* + 1)``, the error estimate's own degrees of freedom) so that
``mean +- t_0.975(n_eff - 1) se`` is a 95 % interval. ``n_eff = n / tau``. A
series with ``n < 20 tau`` is too short: se = NaN, ``too_short`` = True.
Measured (AR(1), 1000 series per cell, tests/validation/test_error_coverage.py):
t(n_eff - 1) 95 % intervals of the series not flagged cover the truth 91-98 %
for n = 100 ... 10^4 wherever n >= 20 tau (91 % at n = 20 tau exactly, where
half the series are flagged); the guard flags 93-100 % of the series with
n <= 10 tau (the old blocking error covered 38-83 % there). Ratios (:func:`ratio_mean`) use the delta-method
series ``u_k = (num_k - R den_k) / <den>`` with the same estimator.

For the verdict each error also carries its own degrees of freedom for a
t-based test, ``n / (2 M + 1)`` over the whole lag window
(:attr:`MeanError.dof_window`, summary ``*_dof``), the series' standard
deviation (``*_sd``: it bounds the standard error of the mean of any
stationary series, the conservative error of a run too short for its own),
and the p-value of a batch-means drift test (:func:`drift_test`, linear and
quadratic trend of 10 batch means against the error; summary ``drift_p``,
and ``not_stationary`` lists the keys below :data:`DRIFT_ALPHA`).

Block averaging (Flyvbjerg & Petersen 1989; kept for diagnostics,
``blocking_curves``: its plateau test has little power below a few thousand
samples, on 200 AR(1) samples with tau = 9 it quotes a median 0.69 of the
true error): the series is halved repeatedly by averaging neighbour pairs; at level k (block size 2^k, n_k blocks) the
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
minimises ``sum_{i >= d} (x_i - mean(x[d:]))^2 / (n - d)^2``, i.e.
``var(x[d:]) / (n - d)`` with the plain variance of the remaining points; a
truncation beyond half of the series means the series is not yet stationary.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
from scipy.stats import chi2
from scipy.stats import f as f_dist
from scipy.stats import t as student_t

__all__ = ["BlockingResult", "blocking", "MeanError", "mean_error", "mean_and_error", "ratio_mean",
           "mser_start", "drift_test", "DRIFT_ALPHA", "DRIFT_BATCHES",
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


@dataclass(frozen=True)
class MeanError:
    """Mean of a correlated series with an honest standard error (:func:`mean_error`).

    Attributes:
        mean (float): sample mean.
        se (float): standard error of the mean to quote, with the small-sample
            factor (see :func:`mean_error`); NaN when ``too_short``.
        se_raw (float): the estimate ``sqrt(var_mean)`` without that factor; NaN when too short.
        tau (float): integrated autocorrelation time ``1 + 2 sum_k rho(k)``
            (statistical inefficiency) [samples].
        n_eff (float): effective sample count ``n / tau``.
        n (int): series length (finite samples).
        window (int): self-consistent lag window M [samples].
        peak (int): the lag M* <= M where the running maximum of ``var_M`` was
            attained: the quoted variance is ``var_{M*}`` [samples].
        dof (float): degrees of freedom of the error estimate itself, ``n / (2 M* + 1)``.
        too_short (bool): ``n < min_ratio * tau``, or no self-consistent window
            below n / 2: the series cannot give an error, ``se`` is NaN.
        sd (float): the series' standard deviation (ddof 1): for any stationary
            series it bounds the standard error of the mean (``var(mean) <=
            sigma^2``), the conservative error of a run too short for ``se``.
        drift_p (float): p-value of :func:`drift_test` (also for a series too short
            for its error: a strong drift is what makes many of them so).
    """
    mean: float
    se: float
    se_raw: float
    tau: float
    n_eff: float
    n: int
    window: int
    peak: int
    dof: float
    too_short: bool
    sd: float = math.nan
    drift_p: float = math.nan

    @property
    def dof_window(self) -> float:
        """Degrees of freedom of the error for a t-based test, ``n / (2 M + 1)`` over the
        whole lag window M (>= M*, so no more than ``dof``): what the verdict's Welch uses
        (summary ``*_dof``). Measured: 90 % Welch intervals of two AR(1) runs just past the
        20 tau guard cover 89.5-93 % with it, 86-87 % with ``n_eff - 1``."""
        if self.too_short or not self.n > 0:
            return math.nan
        return self.n / (2.0 * self.window + 1.0)

    def to_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}


#: window factor c of the self-consistent window M >= c tau (see :func:`mean_error`)
WINDOW_C = 2.5
#: a series is too short for an error when n < MIN_RATIO * tau
MIN_RATIO = 20.0


def _lag_sums(xc: np.ndarray) -> np.ndarray:
    """``sum_{t < n - k} xc_t xc_{t+k}`` for k = 0 .. n-1 (zero-padded FFT)."""
    n = len(xc)
    m = 1 << (2 * n - 1).bit_length()
    f = np.fft.rfft(xc, m)
    return np.fft.irfft(f * np.conj(f), m)[:n]


def _var_mean_curve(a: np.ndarray) -> np.ndarray:
    """Variance of the mean over lag windows M = 0 .. (n - 2) // 2 from the lag sums ``a``.

    ``var_M = [C(0) + 2 sum_{k=1}^{M} C(k)] / (n - 2 M - 1)`` with ``C(k) = a_k / (n - k)``:
    unbiased for white noise at every M (``E C(k) = -sigma^2 / n`` for k >= 1 about the
    sample mean), and for a correlated series once M spans its correlation.
    """
    n = len(a)
    mmax = (n - 2) // 2
    lag = np.arange(0, mmax + 1)
    cu = a[: mmax + 1] / (n - lag)
    S = cu[0] + 2.0 * np.concatenate([[0.0], np.cumsum(cu[1:])])
    return S / (n - 2 * lag - 1)


def _short(mean: float, n: int, tau: float = math.nan, window: int = 0,
           sd: float = math.nan, drift_p: float = math.nan) -> MeanError:
    return MeanError(mean, math.nan, math.nan, tau, n / tau if tau > 0 else math.nan, n, window,
                     window, math.nan, True, sd, drift_p)


def mean_error(x: np.ndarray, c: float = WINDOW_C, min_ratio: float = MIN_RATIO) -> MeanError:
    """Mean and standard error of a correlated series by its integrated autocorrelation time.

    The estimator (module docstring, "Errors"): with the lag-unbiased
    autocovariances ``C(k) = sum_t dx_t dx_{t+k} / (n - k)`` (dx about the
    sample mean, FFT as in emcee.autocorr.function_1d), the variance of the
    mean over a lag window M is

        ``var_M = [C(0) + 2 sum_{k=1}^{M} C(k)] / (n - 2 M - 1)``,

    the denominator removing the bias of subtracting the sample mean (each
    C(k) is low by about var(mean); for M = 0 this is the iid ``s^2 / n``).
    ``var_M`` is made non-decreasing in M (running maximum: a short series'
    autocorrelation estimate dips below zero before its tail is summed, so a
    later, smaller value is not trusted). The window is Sokal's self-consistent
    one (Sokal 1997, "Monte Carlo methods in statistical mechanics"; emcee's
    ``auto_window``): the first M with ``M >= c tau_M``, ``tau_M = n var_M / s^2``.
    The quoted error is ``sqrt(var_M) * t_0.975(nu) / t_0.975(n_eff - 1)`` with
    ``nu = n / (2 M* + 1)`` the degrees of freedom of the error estimate itself
    (``var_M = var_{M*}``, M* <= M the lag of the running maximum; the relative
    variance of a rectangular lag-window sum at zero frequency is
    ``2 (2 M* + 1) / n``, Priestley 1981 §6.2): a ``t(n_eff - 1)`` 95 % interval
    with it is the ``t(nu)`` one. Too short (``se`` NaN): ``n < min_ratio * tau``
    or no window below n / 2.

    Args:
        x ((n,) float64): the series in time order (NaNs are dropped).
        c (float): window factor: 2.5 with tau = 1 + 2 sum rho is Sokal's c = 5 in his
            tau = 1/2 + sum rho convention (he advises 4-6); on AR(1) series c = 2 ... 3
            gives the same coverage, c = 5 (emcee's default in this convention) with the
            running maximum covers 99 % on 100-300 samples (too wide).
        min_ratio (float): fewest samples per autocorrelation time.

    Returns:
        MeanError: a constant series gives se = 0, tau = 1.
    """
    x = np.asarray(x, np.float64)
    x = x[np.isfinite(x)]
    n = len(x)
    if n == 0:
        return _short(math.nan, 0)
    mean = float(x.mean())
    if n < 4:
        return _short(mean, n)
    xc = x - mean
    a = _lag_sums(xc)
    if not a[0] > 1e-24 * n * mean * mean:  # constant series (up to rounding): exact mean
        return MeanError(mean, 0.0, 0.0, 1.0, float(n), n, 0, 0, float(n - 1), False, 0.0, 1.0)
    s2 = a[0] / (n - 1)
    sd = math.sqrt(s2)
    raw = _var_mean_curve(a)
    var_mean = np.maximum.accumulate(raw)
    mmax = len(var_mean) - 1
    lag = np.arange(0, mmax + 1)
    tau = n * var_mean / s2
    ok = np.nonzero(lag >= c * tau)[0]
    if len(ok) == 0 or not var_mean[ok[0]] > 0:
        # (a strong drift inflates tau: the drift test still says so)
        return _short(mean, n, float(tau[-1]) if tau[-1] > 0 else math.nan, mmax, sd, drift_test(x))
    j = int(ok[0])
    t = float(tau[j])
    n_eff = n / t
    if n < min_ratio * t:
        return _short(mean, n, t, j, sd, drift_test(x))
    peak = int(np.argmax(raw[: j + 1]))  # var_mean[j] == raw[peak]
    dof = n / (2.0 * peak + 1.0)
    se_raw = math.sqrt(float(var_mean[j]))
    se = se_raw * float(student_t.ppf(0.975, dof) / student_t.ppf(0.975, n_eff - 1.0))
    p = drift_test(x)
    return MeanError(mean, se, se_raw, t, n_eff, n, j, peak, dof, False, sd, p)


#: batches of :func:`drift_test`
DRIFT_BATCHES = 10
#: a series whose drift test gives p below this is "not stationary"
DRIFT_ALPHA = 0.05


def _detrended_error(x: np.ndarray, c: float = WINDOW_C) -> tuple[float, float]:
    """(variance of the mean, its dof ``n / (2 M + 1)``) of x about a quadratic in time, by
    the lag-window estimator of :func:`mean_error` (running maximum, self-consistent window);
    (NaN, NaN) when no window is found."""
    n = len(x)
    s = np.linspace(-1.0, 1.0, n)
    A = np.column_stack([np.ones(n), s, 1.5 * s * s - 0.5])
    beta, *_ = np.linalg.lstsq(A, x, rcond=None)
    r = x - A @ beta
    a = _lag_sums(r)
    if not a[0] > 0:
        return math.nan, math.nan
    var_mean = np.maximum.accumulate(_var_mean_curve(a))
    lag = np.arange(len(var_mean))
    tau = n * var_mean / (a[0] / (n - 1))
    ok = np.nonzero(lag >= c * tau)[0]
    if len(ok) == 0 or not var_mean[ok[0]] > 0:
        return math.nan, math.nan
    j = int(ok[0])
    return float(var_mean[j]), n / (2.0 * j + 1.0)


def drift_test(x: np.ndarray, batches: int = DRIFT_BATCHES) -> float:
    """p-value of a batch-means trend test: does the window's mean move along it?

    The series is cut into ``batches`` batch means b_i (each ~ n / B samples,
    many correlation times); their linear and quadratic Legendre components
    ``c_k = sum P_k(s_i) b_i / sum P_k(s_i)^2`` (s_i the batch centres on [-1, 1])
    are, for a stationary series, independent with variance
    ``B se^2 / sum P_k^2`` (se the error of the whole mean, so each batch mean
    has variance ``B se^2``). ``F = sum_k c_k^2 sum P_k^2 / (2 B se^2)`` follows
    F(2, dof). se and dof are those of the lag-window estimator (mean_error's)
    on the series less its fitted quadratic in time: a drift left in would
    inflate the autocorrelation, the error and so hide itself (a linear drift
    of 20 standard errors across 200 tau was flagged less often than one of 12).
    A monotone drift (a transient MSER did not cut) loads the linear term, a
    hump or a dip the quadratic one.

    What it can and cannot see (tests/validation/test_verdict_errors.py, AR(1),
    2000 pairs per cell, tau 10, TOST at a true difference of a margin of 4
    standard errors of the difference): stationary series are flagged 4.1 %
    (100 tau) and 5.0 % (300 tau) of the time; half a period of a 0.3 sigma
    sinusoid over 300 tau is flagged 65 % and the false pass falls from 24 % to
    3.5 %; over 100 tau (where it moves the mean by about two standard errors
    but changes across the window by as little) from 11.9 % to 8.4 %; a random
    walk of 0.2 sigma from 20.8 % to 13.5 % (300 tau) and 11.1 % to 9.6 %
    (100 tau); a line of 0.3 sigma across 300 tau from 4.2 % to 2.3 %. A drift
    that changes across the window by less than a few standard errors of the
    mean cannot be told from the noise inside one window; replicas can
    (compare.judge: with >= 3 samples the scatter of the paired differences
    checks the runs' own errors): with 4 sample pairs of such runs the false
    pass at the margin is 2.8 % (random walk, 100 tau), 0.5 % (sinusoid, 100
    tau), 1.1 % (random walk, 300 tau), against 5.5, 1.0 and 4.6 % on the runs'
    own errors.

    Args:
        x ((n,) float64): the series (finite samples, time order).
        batches (int): B.

    Returns:
        float: p-value; NaN with fewer than 4 samples per batch or no error.
    """
    x = np.asarray(x, np.float64)
    n = len(x)
    if n < 4 * batches:
        return math.nan
    var, dof = _detrended_error(x)
    if not (var > 0 and dof > 0):
        return math.nan
    # batches of (nearly) equal length covering the whole series
    edges = np.linspace(0, n, batches + 1).round().astype(np.int64)
    cs = np.concatenate([[0.0], np.cumsum(x)])
    cnt = np.diff(edges).astype(np.float64)
    b = (cs[edges[1:]] - cs[edges[:-1]]) / cnt
    s = (edges[:-1] + 0.5 * cnt) / n * 2.0 - 1.0
    p1 = s
    p2 = 1.5 * s * s - 0.5
    p2 = p2 - np.sum(p2 * p1) / np.sum(p1 * p1) * p1 - p2.mean()  # orthogonal on the batches
    p1 = p1 - p1.mean()
    vb = var * n / cnt  # variance of each batch mean
    stat = 0.0
    for pk in (p1, p2):
        w = pk / vb
        cc = float(np.sum(w * b))
        stat += cc * cc / float(np.sum(pk * pk / vb))
    return float(f_dist.sf(stat / 2.0, 2, dof))


def mean_and_error(x: np.ndarray) -> tuple[float, float]:
    """(mean, standard error) of a series by :func:`mean_error`; NaN error when too short."""
    r = mean_error(x)
    return r.mean, r.se


def ratio_mean(num: np.ndarray, den: np.ndarray, c: float = WINDOW_C,
               min_ratio: float = MIN_RATIO) -> tuple[float, float, MeanError]:
    """Ratio of means R = <num> / <den> with its standard error (delta method).

    The error is that of the mean of ``u_k = (num_k - R den_k) / <den>``
    (:func:`mean_error` on u, so the joint correlation of numerator and
    denominator is in it).

    Args:
        num ((n,) float64): numerator series.
        den ((n,) float64): denominator series (same samples).
        c (float): see :func:`mean_error`.
        min_ratio (float): see :func:`mean_error`.

    Returns:
        tuple: (R, se, MeanError of u: its tau, n_eff, too_short).
    """
    num = np.asarray(num, np.float64)
    den = np.asarray(den, np.float64)
    ok = np.isfinite(num) & np.isfinite(den)
    num, den = num[ok], den[ok]
    if len(num) == 0 or den.mean() == 0:
        return math.nan, math.nan, _short(math.nan, 0)
    r = float(num.mean() / den.mean())
    u = (num - r * den) / den.mean()
    e = mean_error(u, c, min_ratio)
    return r, e.se, e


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
    # White's statistic sum_{i >= d} (b_i - mean_d)^2 / (nb - d)^2 = var(b[d:]) / (nb - d)
    # (plain variance of the remaining batches) for every d, by reverse cumulative sums
    rs = np.cumsum(b[::-1])[::-1]
    rs2 = np.cumsum((b * b)[::-1])[::-1]
    cnt = nb - np.arange(nb)
    var = rs2 / cnt - (rs / cnt) ** 2
    stat = var / cnt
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
