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
keeps the 5 % size without a multiplicity correction); it fails when any point
fails; it is inconclusive otherwise.

Extrapolations to the rigid limit (kappa -> infinity) and to dt -> 0 are
weighted least-squares fits of ``a + b x`` with x = 1/kappa, 1/sqrt(kappa) or
dt (:func:`extrapolate`); the intercept a, with its standard error, is then
tested against the other method like any run mean.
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
           "combine", "Extrapolation", "extrapolate", "best_extrapolation", "load_tolerances",
           "DEFAULT_TOLERANCES_PATH", "estimate_from_summary"]

#: the shipped tolerances (justified in the README)
DEFAULT_TOLERANCES_PATH = Path(__file__).with_name("data") / "tolerances.toml"

PASS, FAIL, INCONCLUSIVE = "pass", "fail", "inconclusive"


@dataclass(frozen=True)
class Estimate:
    """One run's (or one fit's) value of a scalar with its uncertainty.

    Attributes:
        value (float): the mean.
        err (float): its standard error (NaN when unknown).
        neff (float): effective sample count behind ``err`` (its degrees of
            freedom are ``neff - 1``; ``inf`` for a known-variance estimate).
    """
    value: float
    err: float
    neff: float = math.inf

    @property
    def dof(self) -> float:
        return self.neff - 1.0


def estimate_from_summary(summary: dict[str, Any], key: str) -> Estimate:
    """``Estimate(summary[key], summary[key + "_err"], summary[key + "_neff"])``, NaN where absent.

    JSON nulls (NaN written by the run) read as NaN; a missing ``*_neff`` reads
    as NaN too, so the verdict cannot silently use normal quantiles.
    """
    def num(k):
        v = summary.get(k)
        return math.nan if v is None else float(v)
    return Estimate(num(key), num(key + "_err"), num(key + "_neff"))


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
            scatter (1 when decided; inf when the difference sits on the margin
            or no error is known).
        reason (str): one line, for the report.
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

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["ci"] = list(self.ci)
        return d


def _tq(level: float, df: float) -> float:
    p = 0.5 + 0.5 * level
    return float(sps.norm.ppf(p)) if not math.isfinite(df) else float(sps.t.ppf(p, df))


def equivalence(a: Estimate, b: Estimate, margin: float, level: float = 0.90,
                quantity: str = "") -> Verdict:
    """TOST equivalence verdict on ``a - b`` with margin ``Delta`` (module docstring).

    Args:
        a (Estimate): e.g. the NSCD run's value.
        b (Estimate): e.g. the MD run's value.
        margin (float): Delta > 0, same unit as the values.
        level (float): confidence level of the interval (0.90: two one-sided 5 % tests).
        quantity (str): the name, carried into the verdict.

    Returns:
        Verdict: "inconclusive" with a reason when a value or an error is unknown.
    """
    if not margin > 0:
        raise ValueError(f"equivalence: margin must be > 0, got {margin!r}")
    diff = a.value - b.value
    se = math.hypot(a.err, b.err)
    nan_ci = (math.nan, math.nan)
    if not (math.isfinite(diff)):
        return Verdict(quantity, INCONCLUSIVE, diff, se, math.nan, nan_ci, margin, level, math.inf,
                       "no value (run not steady, or the quantity undefined)")
    df = welch_df(a, b)
    if not math.isfinite(se) or not df > 0:
        return Verdict(quantity, INCONCLUSIVE, diff, se, df, nan_ci, margin, level, math.inf,
                       "no honest error (series too short, or no effective sample count)")
    t = _tq(level, df)
    half = t * se
    ci = (diff - half, diff + half)
    ad = abs(diff)
    if ci[0] > -margin and ci[1] < margin:
        return Verdict(quantity, PASS, diff, se, df, ci, margin, level, 1.0,
                       f"CI{level:.0%} [{ci[0]:.3g}, {ci[1]:.3g}] inside +-{margin:.3g}")
    if ci[0] > margin or ci[1] < -margin:
        return Verdict(quantity, FAIL, diff, se, df, ci, margin, level, 1.0,
                       f"CI{level:.0%} [{ci[0]:.3g}, {ci[1]:.3g}] outside +-{margin:.3g}")
    # inconclusive: the standard error shrinks as 1/sqrt(k) with k times the statistics
    gap = abs(margin - ad)
    k = (half / gap) ** 2 if gap > 0 else math.inf
    side = "pass" if ad < margin else "fail"
    return Verdict(quantity, INCONCLUSIVE, diff, se, df, ci, margin, level, k,
                   f"CI{level:.0%} [{ci[0]:.3g}, {ci[1]:.3g}] straddles +-{margin:.3g}; "
                   f"about {k:.2g}x the strain or replicas would decide it ({side} at this difference)")


def combine(verdicts: Iterable[Verdict]) -> str:
    """Intersection–union over the points of a sweep: pass if all pass, fail if any fails."""
    st = [v.status for v in verdicts]
    if not st:
        return INCONCLUSIVE
    if any(s == FAIL for s in st):
        return FAIL
    if all(s == PASS for s in st):
        return PASS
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
        rel (float | None): relative margin, of the reference (second) value's magnitude [-].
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
