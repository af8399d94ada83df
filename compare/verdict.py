"""Equivalence verdicts: is the difference between two methods inside a margin?

A comparison must be able to say "they agree", not only "no significant
difference was found" (a short noisy run would then agree with anything). For
each scalar the verdict is an equivalence test, the two one-sided tests (TOST,
Schuirmann 1987) at 5 % each, read off the 90 % confidence interval of the
difference of the two runs' means:

* **pass**: CI90 lies inside (-Delta, +Delta);
* **fail**: CI90 and [-Delta, +Delta] do not meet (the difference is
  significantly larger than the margin);
* **inconclusive**: otherwise; the verdict then says by which factor the
  statistics (strain of both runs, or the number of replicas) would have to
  grow, at the measured scatter, for the interval to decide either way.

The interval uses t quantiles with the Welch–Satterthwaite degrees of freedom
built from each run's standard error and effective sample count
(``*_err`` / ``*_neff`` of summary.json): ``nu = (s_a^2 + s_b^2)^2 /
(s_a^4 / (n_a - 1) + s_b^4 / (n_b - 1))``. Across the points of a sweep a
quantity passes only when every point passes (intersection–union: the family
keeps the 5 % size without a multiplicity correction); it fails when Holm's
step-down over the points' fail p-values rejects at least one point; it is
inconclusive otherwise.

Extrapolations to the rigid limit (kappa -> infinity) and to dt -> 0 are
weighted least-squares fits of ``a + b x`` with x = 1/kappa, 1/sqrt(kappa) or
dt (:func:`extrapolate`); the intercept a, with its standard error, is then
tested against the other method like any run mean.

Error control beyond the single test (issue 23; each measured by AR(1)
simulation in tests/validation/test_verdict_errors.py):

* **the estimator's own degrees of freedom**: an :class:`Estimate` may carry
  ``df`` (summary key ``*_dof``: ``n / (2 M + 1)`` of compare.stats.mean_error,
  the lag window's, no more than its peak's); Welch then uses it instead of
  ``neff - 1`` (which is ~5x larger and made 90 % intervals cover 84-86 % just
  past the 20 tau guard).
* **not stationary**: an estimate whose series failed the drift test
  (compare.stats.drift_test; summary list ``not_stationary``) never passes nor
  fails: inconclusive, "not stationary".
* **gross differences on short runs**: a run too short for its own error may
  carry ``err_bound`` (summary key ``*_sd``: the series' standard deviation,
  which bounds the standard error of its mean for any stationary series,
  ``var(mean) <= sigma^2``, used once ``n_eff >= BOUND_MIN_NEFF``: the sample sd
  is itself low when the window is shorter than a few correlation times); an
  interval built from the bounds (normal
  quantiles) that lies outside the margin is a FAIL, said as "gross
  difference"; the bound never grants a pass.
* **relative margins** (:func:`relative_equivalence`): the difference is tested
  relative to the pooled level ``m = (a + b) / 2`` (delta method, the noise of m
  included) against the fixed ``rel``, not against ``rel`` x one noisy run.
* **a family's fail** (:func:`combine`): Holm's step-down over the points'
  fail p-values at the one-sided alpha ``(1 - level) / 2``, so the
  family-wise false-fail rate stays at alpha; pass stays intersection-union.
* **scale_to_decide** is projected with normal quantiles (the statistics grow,
  so do the degrees of freedom) and ``reachable`` says whether it is at most
  :data:`SCALE_CAP`.

Measured (2000 trials per cell): 90 % Welch intervals of two AR(1) runs at
20 / 22 / 25 / 30 tau cover 89.1-90.1 / 91.0-91.2 / 90.9-93.3 / 92.6-93.6 %
with ``*_dof`` (85.2-87.7 / 89.1 / 88.2-91.5 / 90.6-92.1 % with n_eff - 1);
relative margin 0.25 at 5 % relative error per run: one-sided false pass
6.8 % against one run's value, 4.9 % / 4.3 % pooled; 3 and 10 points on the
margin: a family fail 15 % / 37 % by the union rule, 5.0 % / 4.0 % by Holm;
one run shared by two pairs: 90 % intervals cover 87 % counted twice, 92 %
counted once; the conservative bound at 1-19 tau fails a true difference of
the margin at most 2.4 % (at n = tau).
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np
from scipy import stats as sps

__all__ = ["Estimate", "Verdict", "Tolerance", "ToleranceError", "welch_df", "equivalence",
           "relative_equivalence", "combine", "holm", "SCALE_CAP", "Extrapolation", "extrapolate", "best_extrapolation", "load_tolerances",
           "DEFAULT_TOLERANCES_PATH", "estimate_from_summary"]

#: the shipped tolerances (justified in docs/guide/tolerances.md)
DEFAULT_TOLERANCES_PATH = Path(__file__).with_name("data") / "tolerances.toml"

PASS, FAIL, INCONCLUSIVE = "pass", "fail", "inconclusive"

#: factor on the statistics beyond which an inconclusive verdict is called unreachable
#: (``Verdict.reachable``; compare.next_step.MAX_SCALE says the same in the user's units)
SCALE_CAP = 25.0
#: the series' sd bounds the error of its mean only once the window spans a few correlation
#: times (n_eff = n / tau >= this; at n = tau the bound's 90 % interval covers 83 %)
BOUND_MIN_NEFF = 3.0


@dataclass(frozen=True)
class Estimate:
    """One run's (or one fit's) value of a scalar with its uncertainty.

    Attributes:
        value (float): the mean.
        err (float): its standard error (NaN when unknown).
        neff (float): effective sample count behind ``err`` (``inf`` for a
            known-variance estimate).
        df (float): degrees of freedom of ``err`` itself when the estimator
            knows them (compare.stats.MeanError.dof_window); NaN: ``neff - 1``.
        err_bound (float): an upper bound on the standard error that holds for
            any stationary series (its standard deviation), for runs too short
            for ``err``; NaN when unknown.
        stationary (bool): False when the series failed the drift test.
    """
    value: float
    err: float
    neff: float = math.inf
    df: float = math.nan
    err_bound: float = math.nan
    stationary: bool = True

    @property
    def dof(self) -> float:
        return self.df if math.isfinite(self.df) and self.df > 0 else self.neff - 1.0


def estimate_from_summary(summary: dict[str, Any], key: str) -> Estimate:
    """``Estimate`` of ``summary[key]`` with ``_err``, ``_neff``, ``_dof``, ``_sd``, NaN where absent.

    JSON nulls (NaN written by the run) read as NaN; a missing ``*_neff`` reads
    as NaN too, so the verdict cannot silently use normal quantiles. A missing
    ``*_dof`` (summaries written before the key, or errors from blocks) means
    ``neff - 1``; ``stationary`` is False when the key is in the summary's
    ``not_stationary`` list.
    """
    def num(k):
        v = summary.get(k)
        return math.nan if v is None else float(v)
    neff = num(key + "_neff")
    return Estimate(num(key), num(key + "_err"), neff, num(key + "_dof"),
                    num(key + "_sd") if neff >= BOUND_MIN_NEFF else math.nan,
                    key not in (summary.get("not_stationary") or ()))


def welch_df(a: Estimate, b: Estimate) -> float:
    """Welch–Satterthwaite degrees of freedom of ``a - b`` (inf when both are exact)."""
    va, vb = a.err ** 2, b.err ** 2
    den = 0.0
    for v, dof in ((va, a.dof), (vb, b.dof)):
        if v > 0:
            if not dof > 0:
                return math.nan
            if math.isfinite(dof):
                den += v * v / dof
    if den == 0.0:
        return math.inf
    return (va + vb) ** 2 / den


@dataclass(frozen=True)
class Verdict:
    """The equivalence verdict on one quantity at one point.

    Attributes:
        quantity (str): the summary key tested.
        status (str): "pass", "fail" or "inconclusive".
        diff (float): a - b.
        diff_err (float): standard error of the difference.
        df (float): Welch–Satterthwaite degrees of freedom.
        ci (tuple[float, float]): the ``level`` confidence interval of a - b.
        margin (float): Delta, the equivalence margin (same unit as the quantity).
        level (float): confidence level of the interval (0.90 for TOST at 5 %).
        scale_to_decide (float): factor on the statistics (strain, replicas) of
            both runs that would make the interval decide at the measured
            difference and scatter (normal quantiles; 1 when decided; inf when
            the difference sits exactly on the margin or no error is known).
        reason (str): one line, for the report.
        p_pass (float): TOST p-value, the larger of the two one-sided ones
            (pass when below ``(1 - level) / 2``); NaN without an error.
        p_fail (float): one-sided p-value of "|a - b| > margin" on the side of
            the difference (fail when below ``(1 - level) / 2``); Holm's input
            in :func:`combine`. NaN without an error.
        reachable (bool): ``scale_to_decide <= SCALE_CAP``.
        gross (bool): failed on the conservative error bound of a short run.
        cause (str): why this status: "decided", "gross", "straddles", "too short"
            (no honest error), "not stationary", "no value"; "" from verdicts built
            elsewhere.
    """
    quantity: str
    status: str
    diff: float
    diff_err: float
    df: float
    ci: tuple[float, float]
    margin: float
    level: float
    scale_to_decide: float
    reason: str
    p_pass: float = math.nan
    p_fail: float = math.nan
    reachable: bool = True
    gross: bool = False
    cause: str = ""

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["ci"] = list(self.ci)
        return d


def _tq(level: float, df: float) -> float:
    p = 0.5 + 0.5 * level
    return float(sps.norm.ppf(p)) if not math.isfinite(df) else float(sps.t.ppf(p, df))


def _sf(x: float, df: float) -> float:
    return float(sps.norm.sf(x)) if not math.isfinite(df) else float(sps.t.sf(x, df))


def _scale(diff: float, se: float, margin: float, level: float) -> float:
    """Factor k on the statistics for the interval to decide: ``(z se / gap)^2``, z the normal
    quantile of ``level`` (k times the statistics multiplies the degrees of freedom too)."""
    gap = abs(margin - abs(diff))
    return (_tq(level, math.inf) * se / gap) ** 2 if gap > 0 else math.inf


def _decide(quantity: str, diff: float, se: float, df: float, margin: float, level: float,
            label: str = "") -> Verdict:
    """The TOST verdict of a difference with a finite standard error and degrees of freedom."""
    t = _tq(level, df)
    half = t * se
    ci = (diff - half, diff + half)
    ad = abs(diff)
    if se > 0:
        p_pass = max(_sf((diff + margin) / se, df), _sf((margin - diff) / se, df))
        p_fail = _sf((ad - margin) / se, df)
    else:
        p_pass = 0.0 if ad < margin else 1.0
        p_fail = 0.0 if ad > margin else 1.0
    ci_txt = f"CI{level:.0%} [{ci[0]:.3g}, {ci[1]:.3g}]{label}"
    if ci[0] > -margin and ci[1] < margin:
        return Verdict(quantity, PASS, diff, se, df, ci, margin, level, 1.0,
                       f"{ci_txt} inside +-{margin:.3g}", p_pass, p_fail, cause="decided")
    if ci[0] > margin or ci[1] < -margin:
        return Verdict(quantity, FAIL, diff, se, df, ci, margin, level, 1.0,
                       f"{ci_txt} outside +-{margin:.3g}", p_pass, p_fail, cause="decided")
    k = _scale(diff, se, margin, level)
    side = "pass" if ad < margin else "fail"
    reach = k <= SCALE_CAP
    # k < 1 happens where the t quantile of few dof is wider than the normal one k assumes:
    # a little more statistics (the dof grow too) decides it
    tail = (f"about {max(k, 1.5):.2g}x the strain or replicas would decide it ({side} at this difference)"
            if reach else f"not reachable within {SCALE_CAP:g}x the statistics ({k:.0f}x needed; "
                          f"{side} side at this difference)")
    return Verdict(quantity, INCONCLUSIVE, diff, se, df, ci, margin, level, k,
                   f"{ci_txt} straddles +-{margin:.3g}; {tail}", p_pass, p_fail, reach,
                   cause="straddles")


def _gross(quantity: str, diff: float, bound: float, margin: float, level: float, se: float,
           df: float, why: str) -> Verdict | None:
    """FAIL when even the conservative error bound puts the interval outside the margin."""
    if not (math.isfinite(bound) and bound > 0 and math.isfinite(diff)):
        return None
    z = _tq(level, math.inf)
    ci = (diff - z * bound, diff + z * bound)
    if not (ci[0] > margin or ci[1] < -margin):
        return None
    p_fail = float(sps.norm.sf((abs(diff) - margin) / bound))
    return Verdict(quantity, FAIL, diff, se, df, ci, margin, level, 1.0,
                   f"gross difference: {diff:.3g} is {abs(diff) / margin:.2g} margins; even at the "
                   f"most conservative error (+-{bound:.2g}, the series' own standard deviation "
                   f"bounds the error of its mean) CI{level:.0%} [{ci[0]:.3g}, {ci[1]:.3g}] lies "
                   f"outside +-{margin:.3g} ({why})", 1.0, p_fail, True, True, "gross")


def _bound(e: Estimate) -> float:
    """The estimate's error where known, else its conservative bound (NaN when neither)."""
    return e.err if math.isfinite(e.err) else e.err_bound


def equivalence(a: Estimate, b: Estimate, margin: float, level: float = 0.90,
                quantity: str = "") -> Verdict:
    """TOST equivalence verdict on ``a - b`` with margin ``Delta`` (module docstring).

    Args:
        a (Estimate): e.g. the NSCD run's value.
        b (Estimate): e.g. the MD run's value.
        margin (float): Delta > 0, same unit as the values.
        level (float): confidence level of the interval (0.90: two one-sided 5 % tests;
            a group-sequential look passes its boundary's level, compare.sequential).
        quantity (str): the name, carried into the verdict.

    Returns:
        Verdict: "inconclusive" with a reason when a value or an error is unknown
        (a gross difference still fails on the error bounds), or a series is not
        stationary.
    """
    if not margin > 0:
        raise ValueError(f"equivalence: margin must be > 0, got {margin!r}")
    diff = a.value - b.value
    se = math.hypot(a.err, b.err)
    nan_ci = (math.nan, math.nan)
    if not (math.isfinite(diff)):
        return Verdict(quantity, INCONCLUSIVE, diff, se, math.nan, nan_ci, margin, level, math.inf,
                       "no value (run not steady, or the quantity undefined)", reachable=False,
                       cause="no value")
    if not (a.stationary and b.stationary):
        return Verdict(quantity, INCONCLUSIVE, diff, se, math.nan, nan_ci, margin, level, math.inf,
                       "not stationary: the steady window's series drifts (trend test, "
                       "compare.stats.drift_test); extend the run past the drift", reachable=False,
                       cause="not stationary")
    df = welch_df(a, b)
    if not math.isfinite(se) or not df > 0:
        g = _gross(quantity, diff, math.hypot(_bound(a), _bound(b)), margin, level, se, df,
                   "a run too short for its own error")
        if g is not None:
            return g
        return Verdict(quantity, INCONCLUSIVE, diff, se, df, nan_ci, margin, level, math.inf,
                       "no honest error (series too short, or no effective sample count)",
                       reachable=False, cause="too short")
    return _decide(quantity, diff, se, df, margin, level)


def relative_equivalence(d: Estimate, m: Estimate, rel: float, cov: float = 0.0,
                         level: float = 0.90, quantity: str = "") -> Verdict:
    """TOST of a difference relative to a pooled level: ``r = d / m`` against ``+-rel``.

    The margin of a relative tolerance is ``rel |m|`` with m the pooled level of
    both sides (``(a + b) / 2``), and m's own noise is in the error. Testing
    ``a - b`` against ``rel |b|`` instead (one noisy run as the reference) passes
    a true difference of the margin more often than 5 % on one side (6.7 % at a
    relative error of 5 % per run, tests/validation/test_verdict_errors.py).

    With a = m + d/2 and b = m - d/2 of one sign, ``r = 2 tanh(x / 2)`` with
    ``x = ln(a / b)``: the test is run on x (delta method, far closer to normal
    than r at relative errors of 5-10 %) against ``+-ln((1 + rel/2) / (1 - rel/2))``,
    the same hypothesis, and the interval is mapped back. Otherwise (a level near
    or across zero) the delta method on r: ``var(r) = (var d - 2 r cov(d, m) + r^2
    var m) / m^2``.

    Args:
        d (Estimate): the difference a - b (its ``df`` / ``neff`` give the dof).
        m (Estimate): the pooled level, with its standard error.
        rel (float): the relative margin (0 < rel < 2).
        cov (float): covariance of the estimates of d and m (``(var a - var b) / 2``
            for d = a - b and m = (a + b) / 2 of independent runs).
        level (float): as :func:`equivalence`.
        quantity (str): the name.

    Returns:
        Verdict: in the quantity's units (diff = d, and diff_err, ci and margin
        are the relative ones times |m|), so it reads like :func:`equivalence`'s.
    """
    if not 0 < rel < 2:
        raise ValueError(f"relative_equivalence: rel must be in (0, 2), got {rel!r}")
    if not (math.isfinite(m.value) and m.value != 0):
        return Verdict(quantity, INCONCLUSIVE, d.value, d.err, math.nan, (math.nan, math.nan),
                       math.nan, level, math.inf, "no margin (reference level undefined)",
                       reachable=False)
    am = abs(m.value)
    note = f" (relative to the pooled level {m.value:.4g}: margin {rel:g} x |level|)"
    a, b = m.value + 0.5 * d.value, m.value - 0.5 * d.value
    va = m.err ** 2 + 0.25 * d.err ** 2 + cov
    vb = m.err ** 2 + 0.25 * d.err ** 2 - cov
    cab = m.err ** 2 - 0.25 * d.err ** 2
    if a * b > 0 and math.isfinite(d.value):
        x = math.log(a / b)
        vx = va / a ** 2 + vb / b ** 2 - 2.0 * cab / (a * b)
        se_x = math.sqrt(vx) if vx > 0 else (0.0 if vx == 0 else math.nan)
        bx = math.nan
        if math.isfinite(d.err_bound):
            ba = math.hypot(m.err_bound, 0.5 * d.err_bound)
            bx = ba / abs(a) + ba / abs(b)  # |d ln a| + |d ln b|: no correlation assumed
        lx = math.log((1 + rel / 2) / (1 - rel / 2))
        v = equivalence(Estimate(x, se_x, d.neff, d.df, bx, d.stationary and m.stationary),
                        Estimate(0.0, 0.0, math.inf), lx, level, quantity)

        def back(y):  # ln(a / b) -> (a - b) in units of the quantity, sign of the difference
            return 2.0 * math.tanh(0.5 * y) * am if math.isfinite(y) else y
        se_r = se_x * am / (1.0 + 0.25 * (d.value / am) ** 2) if math.isfinite(se_x) else se_x
        # the reason's numbers in the quantity's units
        reason = v.reason
        if math.isfinite(v.ci[0]):
            head = "gross difference: " if v.gross else ""
            word = {PASS: "inside", FAIL: "outside"}.get(v.status, "straddles")
            tail = reason.split("; ", 1)[1] if v.status == INCONCLUSIVE and "; " in reason else ""
            reason = (f"{head}CI{level:.0%} [{back(v.ci[0]):.3g}, {back(v.ci[1]):.3g}] {word} "
                      f"+-{rel * am:.3g}" + (f"; {tail}" if tail else ""))
        return Verdict(**{**asdict(v), "diff": d.value, "diff_err": se_r,
                          "ci": (back(v.ci[0]), back(v.ci[1])), "margin": rel * am,
                          "reason": reason + note})
    r = d.value / m.value
    var = (d.err ** 2 - 2.0 * r * cov + r * r * m.err ** 2) / (m.value * m.value)
    se_r = math.sqrt(var) if var > 0 else (0.0 if var == 0 else math.nan)
    rb = math.nan
    if math.isfinite(d.err_bound):
        rb = math.hypot(d.err_bound, abs(r) * m.err_bound) / am
    # (r m = d: the value stays the difference; its error is se_r |m|)
    e = Estimate(d.value, se_r * am, d.neff, d.df, rb * am, d.stationary and m.stationary)
    v = equivalence(e, Estimate(0.0, 0.0, math.inf), rel * am, level, quantity)
    return Verdict(**{**asdict(v), "reason": v.reason + note})


def holm(pvalues: Sequence[float], alpha: float) -> list[bool]:
    """Holm's step-down: which hypotheses are rejected at family-wise level alpha.

    NaN p-values are never rejected and count in the family (conservative).
    """
    p = np.array([x if math.isfinite(x) else np.inf for x in pvalues], np.float64)
    m = len(p)
    rej = [False] * m
    for rank, i in enumerate(np.argsort(p, kind="stable")):
        if p[i] <= alpha / (m - rank):
            rej[int(i)] = True
        else:
            break
    return rej


def combine(verdicts: Iterable[Verdict]) -> str:
    """The family verdict over the points of a sweep.

    pass: every point passes (intersection–union, 5 % without correction); fail:
    Holm's step-down over the points' ``p_fail`` at the one-sided alpha
    ``(1 - level) / 2`` rejects at least one point (a point's own fail with no
    p-value, e.g. from a verdict built elsewhere, counts as p = 0); inconclusive
    otherwise. At one point this is the point's own verdict.
    """
    vs = list(verdicts)
    if not vs:
        return INCONCLUSIVE
    if all(v.status == PASS for v in vs):
        return PASS
    alpha = (1.0 - min(v.level for v in vs)) / 2.0
    ps = [(v.p_fail if math.isfinite(v.p_fail) else 0.0) if v.status == FAIL else
          v.p_fail for v in vs]
    if any(holm(ps, alpha)):
        return FAIL
    return INCONCLUSIVE


# --------------------------------------------------------------------------
# tolerances
# --------------------------------------------------------------------------

class ToleranceError(ValueError):
    """A tolerance file that cannot be used; ``str(err)`` is one line naming the key."""


@dataclass(frozen=True)
class Tolerance:
    """The margin of one observable.

    Attributes:
        quantity (str): summary key.
        abs (float | None): absolute margin [unit of the quantity].
        rel (float | None): relative margin, of the pooled level of both sides ((a + b) / 2,
            compare.judge; tested on ln(a / b) by :func:`relative_equivalence`) [-].
        level (float): confidence level of the interval [-].
        applies (str): "per_kappa" (each MD stiffness on its own) or
            "rigid_limit" (the kappa -> infinity extrapolation).
        note (str): why this number (shown in the report).
    """
    quantity: str
    abs: float | None = None
    rel: float | None = None
    level: float = 0.90
    applies: str = "per_kappa"
    note: str = ""

    def margin(self, reference: float) -> float:
        """Delta: the larger of the absolute margin and ``rel * |reference|``."""
        parts = [m for m in (self.abs, None if self.rel is None else self.rel * abs(reference))
                 if m is not None and math.isfinite(m)]
        return max(parts) if parts else math.nan


_TOL_KEYS = {"abs", "rel", "level", "applies", "note"}


def load_tolerances(path: str | Path | None = None) -> dict[str, Tolerance]:
    """Read a tolerance TOML file: one table per quantity (``[mu] abs = 0.02 ...``).

    A ``[defaults]`` table may give ``level`` and ``applies`` for every quantity.

    Raises:
        ToleranceError: unknown keys, wrong types, a quantity with no margin.
    """
    path = Path(path) if path is not None else DEFAULT_TOLERANCES_PATH
    try:
        doc = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ToleranceError(f"--tolerances {path}: no such file") from None
    except tomllib.TOMLDecodeError as e:
        raise ToleranceError(f"--tolerances {path}: not valid TOML ({e})") from None
    defaults = doc.pop("defaults", {})
    if not isinstance(defaults, dict) or set(defaults) - {"level", "applies"}:
        raise ToleranceError(f"{path}: [defaults] takes only level and applies")
    out: dict[str, Tolerance] = {}
    for q, t in doc.items():
        if not isinstance(t, dict):
            raise ToleranceError(f"{path}: {q} must be a table ([{q}] abs = ...)")
        bad = set(t) - _TOL_KEYS
        if bad:
            raise ToleranceError(f"{path}: {q}.{sorted(bad)[0]}: unknown key (known: {', '.join(sorted(_TOL_KEYS))})")
        t = {**defaults, **t}
        for k in ("abs", "rel", "level"):
            if k in t and (isinstance(t[k], bool) or not isinstance(t[k], (int, float))
                           or not t[k] > 0):
                raise ToleranceError(f"{path}: {q}.{k}: must be a positive number, got {t[k]!r}")
        if "abs" not in t and "rel" not in t:
            raise ToleranceError(f"{path}: {q}: give abs and/or rel")
        if not t.get("level", 0.9) < 1:
            raise ToleranceError(f"{path}: {q}.level: must be below 1, got {t['level']!r}")
        if t.get("applies", "per_kappa") not in ("per_kappa", "rigid_limit"):
            raise ToleranceError(f"{path}: {q}.applies: must be \"per_kappa\" or \"rigid_limit\"")
        out[q] = Tolerance(quantity=q, abs=None if "abs" not in t else float(t["abs"]),
                           rel=None if "rel" not in t else float(t["rel"]),
                           level=float(t.get("level", 0.90)),
                           applies=str(t.get("applies", "per_kappa")), note=str(t.get("note", "")))
    return out


# --------------------------------------------------------------------------
# extrapolation to the rigid limit / dt -> 0
# --------------------------------------------------------------------------

#: x(kappa) of each form; "dt" is the identity (x = dt)
FORMS = {
    "1/kappa": lambda k: 1.0 / np.asarray(k, np.float64),
    "1/sqrt(kappa)": lambda k: 1.0 / np.sqrt(np.asarray(k, np.float64)),
    "dt": lambda k: np.asarray(k, np.float64),
}


@dataclass(frozen=True)
class Extrapolation:
    """Weighted least-squares fit ``y = a + b x(s)`` and its limit x -> 0.

    Attributes:
        form (str): "1/kappa", "1/sqrt(kappa)" or "dt".
        limit (Estimate): a, with its standard error (scaled by sqrt(chi2/dof)
            when that exceeds 1) and dof + 1 as effective count.
        slope (float): b.
        slope_err (float): its standard error.
        chi2 (float): weighted residual sum of squares.
        dof (int): points - 2.
        p_value (float): of chi2 with dof degrees of freedom (NaN when dof = 0).
    """
    form: str
    limit: Estimate
    slope: float
    slope_err: float
    chi2: float
    dof: int
    p_value: float

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["limit"] = asdict(self.limit)
        return d


def extrapolate(s: Sequence[float], y: Sequence[float], err: Sequence[float],
                form: str = "1/kappa", neff: Sequence[float] | None = None) -> Extrapolation:
    """Fit ``y = a + b x(s)`` by weighted least squares and return the limit x -> 0.

    Args:
        s ((P,) float64): the resolution parameter per point (kappa, or dt).
        y ((P,) float64): the observable per point.
        err ((P,) float64): its standard error per point (> 0).
        form (str): key of :data:`FORMS`.
        neff ((P,) float64 | None): effective sample counts of the points; the
            limit's count is the smallest of them when the fit has no residual
            degrees of freedom (two points), else dof + 1 when the residual
            scatter sets the error, else the smallest point count.

    Returns:
        Extrapolation: NaN limit with fewer than 2 usable points.
    """
    if form not in FORMS:
        raise ValueError(f"extrapolate: unknown form {form!r} (known: {', '.join(FORMS)})")
    s, y, e = (np.asarray(a, np.float64) for a in (s, y, err))
    ne = np.full(len(s), np.inf) if neff is None else np.asarray(neff, np.float64)
    ok = np.isfinite(s) & np.isfinite(y) & np.isfinite(e) & (e > 0)
    x, y, e, ne = FORMS[form](s[ok]), y[ok], e[ok], ne[ok]
    n = len(x)
    nan = Extrapolation(form, Estimate(math.nan, math.nan, math.nan), math.nan, math.nan,
                        math.nan, max(n - 2, 0), math.nan)
    if n < 2 or np.ptp(x) == 0:
        return nan
    A = np.column_stack([np.ones(n), x]) / e[:, None]
    beta, *_ = np.linalg.lstsq(A, y / e, rcond=None)
    cov = np.linalg.inv(A.T @ A)
    res = (y - beta[0] - beta[1] * x) / e
    chi2 = float(res @ res)
    dof = n - 2
    scale = max(1.0, chi2 / dof) if dof > 0 else 1.0
    cov = cov * scale
    p = float(sps.chi2.sf(chi2, dof)) if dof > 0 else math.nan
    n_lim = float(dof + 1) if scale > 1.0 else float(np.min(ne))
    return Extrapolation(form, Estimate(float(beta[0]), float(math.sqrt(cov[0, 0])), n_lim),
                         float(beta[1]), float(math.sqrt(cov[1, 1])), chi2, dof, p)


def best_extrapolation(s: Sequence[float], y: Sequence[float], err: Sequence[float],
                       forms: Sequence[str] = ("1/kappa", "1/sqrt(kappa)"),
                       neff: Sequence[float] | None = None
                       ) -> tuple[Extrapolation, dict[str, Extrapolation]]:
    """Fit every form and return the one with the smallest chi2 (same parameter count), and all.

    With two points every form fits exactly; the first form is then returned
    and the report must say the data cannot tell the forms apart.
    """
    fits = {f: extrapolate(s, y, err, f, neff) for f in forms}
    ranked = sorted(fits.values(), key=lambda r: (not math.isfinite(r.chi2), r.chi2))
    return ranked[0], fits
