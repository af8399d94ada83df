"""Constitutive curves over a sweep: mu(I), phi(I), z(I) fitted with errors in both variables.

Each point of a sweep gives I* (from gammadot*) and an observable, both with
standard errors, and the two come from one run, so their errors are
correlated (a run whose central shear rate came out high also has a higher mu).
The fit is an orthogonal distance regression (ODRPACK95 through the PyPI
``odrpack`` package; scipy.odr is deprecated in the pinned SciPy): with a
correlation per point the model is written implicitly, ``g(x, beta) = y -
f(I, beta) = 0`` with x = (I, y), and each point is weighted by the inverse of
its full 2x2 covariance; without one the explicit form weights I and y by
1/s_I^2 and 1/s_y^2. Parameter errors are ODRPACK's covariance for the given
weights, scaled by the residual variance when that exceeds 1 (points
scattering more than their error bars say), never shrunk below it.

Forms (docs/spec/method.md §6):

* ``"linear"``: ``y = c0 + c1 I`` — mu_0 + b I, phi_max - a I (a = -c1),
  z_0 - alpha_z I (alpha_z = -c1); meant for I below about 0.05
  (:data:`LINEAR_I_MAX`): more parameters need a wider range of I.
* ``"mu_I"``: ``mu_0 + (mu_1 - mu_0) / (1 + I_0 / I)`` (three parameters).
* ``"power"``: ``z_0 - alpha I^beta`` (three parameters; z(I) over a wide range of I).

The linear form is what :mod:`compare.judge` compares; the others are there for
curves over a wider range of I.

Two engines' curves are compared through their parameters (difference and
its covariance: :func:`parameter_difference`) and point by point at matched
I (:meth:`CurveFit.predict` gives each curve's value with its error at any I,
so both engines can be read at the same I* although they land at different
I* for the same I_e).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
from scipy import stats as sps

from .verdict import Estimate

__all__ = ["CurveFit", "fit_curve", "parameter_difference", "LINEAR_I_MAX", "CURVE_FORMS"]

#: upper end of I for the linear forms (documented choice)
LINEAR_I_MAX = 0.05


def _linear(I, b):
    return b[0] + b[1] * I


def _mu_I(I, b):
    return b[0] + (b[1] - b[0]) / (1.0 + b[2] / I)


def _power(I, b):
    return b[0] - b[1] * np.abs(I) ** b[2]  # |I|: ODR may try I < 0 while it moves the points


#: name -> (model f(I, beta), parameter names)
CURVE_FORMS = {
    "linear": (_linear, ("c0", "c1")),
    "mu_I": (_mu_I, ("mu_0", "mu_1", "I_0")),
    "power": (_power, ("z_0", "alpha", "beta")),
}


def _start(form: str, I: np.ndarray, y: np.ndarray) -> list[float]:
    """Starting parameters: a line fit, or the data's range for the three-parameter forms."""
    if form == "mu_I":
        return [float(y.min()), float(y.max()) + 0.1, float(np.median(I))]
    if form == "power":  # beta = 1/2 through the points of smallest and largest I
        lo, hi = int(np.argmin(I)), int(np.argmax(I))
        r_lo, r_hi = math.sqrt(abs(I[lo])), math.sqrt(abs(I[hi]))
        alpha = (y[lo] - y[hi]) / (r_hi - r_lo) if r_hi != r_lo else 0.0
        return [float(y[lo] + alpha * r_lo), float(alpha), 0.5]
    c1, c0 = np.polyfit(I, y, 1) if len(I) >= 2 else (0.0, float(y[0]))
    return [c0, c1]


@dataclass(frozen=True)
class CurveFit:
    """A fitted constitutive curve.

    Attributes:
        form (str): key of :data:`CURVE_FORMS`.
        names (tuple[str, ...]): parameter names.
        beta ((p,) float64): parameters.
        cov ((p, p) float64): their covariance.
        chi2 (float): weighted residual sum of squares.
        dof (int): points - parameters.
        p_value (float): of chi2 (NaN when dof = 0).
        n (int): points used.
        neff (float): effective sample count behind the parameter errors (the
            smallest of the points'; inf when not given).
        method (str): "implicit-ODR" (correlated points), "explicit-ODR".
        success (bool): ODRPACK converged.
        reason (str): why the fit is NaN, "" otherwise.
    """
    form: str
    names: tuple[str, ...]
    beta: np.ndarray
    cov: np.ndarray
    chi2: float
    dof: int
    p_value: float
    n: int
    neff: float
    method: str
    success: bool
    reason: str = ""

    def param(self, name: str) -> Estimate:
        """One parameter as an :class:`~compare.verdict.Estimate`."""
        k = self.names.index(name)
        return Estimate(float(self.beta[k]), float(math.sqrt(self.cov[k, k])), self.neff)

    def predict(self, I: float | Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
        """The curve at I, with its standard error (delta method, numerical gradient)."""
        f = CURVE_FORMS[self.form][0]
        I = np.atleast_1d(np.asarray(I, np.float64))
        y = f(I, self.beta)
        J = np.empty((len(I), len(self.beta)))
        for k in range(len(self.beta)):
            h = 1e-6 * max(abs(self.beta[k]), 1e-8)
            bp, bm = self.beta.copy(), self.beta.copy()
            bp[k] += h
            bm[k] -= h
            J[:, k] = (f(I, bp) - f(I, bm)) / (2 * h)
        se = np.sqrt(np.einsum("ik,kl,il->i", J, self.cov, J))
        return y, se

    def to_dict(self) -> dict[str, Any]:
        return {"form": self.form, "params": dict(zip(self.names, self.beta.tolist())),
                "errors": dict(zip(self.names, np.sqrt(np.diag(self.cov)).tolist())),
                "cov": self.cov.tolist(), "chi2": self.chi2, "dof": self.dof,
                "p_value": self.p_value, "n": self.n, "neff": self.neff, "method": self.method,
                "success": self.success, "reason": self.reason}


def _nan_fit(form, n, reason):
    names = CURVE_FORMS[form][1]
    p = len(names)
    return CurveFit(form, names, np.full(p, np.nan), np.full((p, p), np.nan), math.nan,
                    max(n - p, 0), math.nan, n, math.nan, "", False, reason)


def fit_curve(I: Sequence[float], y: Sequence[float], sI: Sequence[float], sy: Sequence[float],
              rho: Sequence[float] | None = None, form: str = "linear",
              I_max: float | None = None, neff: Sequence[float] | None = None,
              beta0: Sequence[float] | None = None) -> CurveFit:
    """Orthogonal distance regression of y(I) with errors in both (module docstring).

    Args:
        I ((P,) float64): inertial numbers (e.g. I_center of each run).
        y ((P,) float64): the observable (mu, phi, z).
        sI ((P,) float64): standard errors of I (> 0).
        sy ((P,) float64): standard errors of y (> 0).
        rho ((P,) float64 | None): correlation of the errors of I and y per point.
        form (str): key of :data:`CURVE_FORMS`.
        I_max (float | None): leave out points above it (default: LINEAR_I_MAX
            for "linear", none for the others).
        neff ((P,) float64 | None): effective sample counts of the points.
        beta0 ((p,) float64 | None): starting parameters (default: :func:`_start`).

    Returns:
        CurveFit: NaN parameters with a reason when there are too few points.
    """
    import odrpack

    if form not in CURVE_FORMS:
        raise ValueError(f"fit_curve: unknown form {form!r} (known: {', '.join(CURVE_FORMS)})")
    f, names = CURVE_FORMS[form]
    p = len(names)
    I, y, sI, sy = (np.asarray(a, np.float64) for a in (I, y, sI, sy))
    r = np.zeros(len(I)) if rho is None else np.asarray(rho, np.float64)
    ne = np.full(len(I), np.inf) if neff is None else np.asarray(neff, np.float64)
    if I_max is None and form == "linear":
        I_max = LINEAR_I_MAX
    ok = (np.isfinite(I) & np.isfinite(y) & np.isfinite(sI) & np.isfinite(sy) & (sI > 0)
          & (sy > 0) & np.isfinite(r) & (np.abs(r) < 1))
    if I_max is not None:
        ok &= I <= I_max
    I, y, sI, sy, r, ne = I[ok], y[ok], sI[ok], sy[ok], r[ok], ne[ok]
    n = len(I)
    if n < p + (1 if form != "linear" else 0) or (n >= 1 and np.ptp(I) == 0):
        return _nan_fit(form, n, f"{n} usable points for {p} parameters")
    beta0 = np.asarray(_start(form, I, y) if beta0 is None else beta0, np.float64)
    if np.any(r != 0):
        cov = np.empty((2, 2, n))
        cov[0, 0], cov[1, 1] = sI ** 2, sy ** 2
        cov[0, 1] = cov[1, 0] = r * sI * sy
        W = np.linalg.inv(cov.transpose(2, 0, 1)).transpose(1, 2, 0)
        res = odrpack.odr_fit(lambda X, b: X[1] - f(X[0], b), np.vstack([I, y]), np.zeros(n),
                              beta0, weight_x=W, task="implicit-ODR", maxit=200)
        method = "implicit-ODR"
    else:
        res = odrpack.odr_fit(f, I, y, beta0, weight_x=1.0 / sI ** 2, weight_y=1.0 / sy ** 2,
                              maxit=200)
        method = "explicit-ODR"
    dof = n - p
    chi2 = float(res.sum_square)
    scale = max(1.0, chi2 / dof) if dof > 0 else 1.0
    cov_b = np.asarray(res.cov_beta, np.float64) * scale
    pval = float(sps.chi2.sf(chi2, dof)) if dof > 0 else math.nan
    return CurveFit(form, names, np.asarray(res.beta, np.float64), cov_b, chi2, dof, pval, n,
                    float(np.min(ne)), method, bool(res.success),
                    "" if res.success else f"ODRPACK: {res.stopreason}")


def parameter_difference(a: CurveFit, b: CurveFit) -> dict[str, Any]:
    """Difference of two engines' parameters (independent fits): values, covariance, and the
    chi-square test of "same curve" (Mahalanobis distance with p - 0 degrees of freedom).

    Returns:
        dict: ``diff`` {name: value}, ``err`` {name: se}, ``chi2``, ``dof``, ``p_value``.
    """
    if a.form != b.form:
        raise ValueError(f"parameter_difference: forms differ ({a.form} vs {b.form})")
    d = a.beta - b.beta
    C = a.cov + b.cov
    try:
        chi2 = float(d @ np.linalg.solve(C, d))
    except np.linalg.LinAlgError:
        chi2 = math.nan
    k = len(d)
    return {"diff": dict(zip(a.names, d.tolist())),
            "err": dict(zip(a.names, np.sqrt(np.diag(C)).tolist())),
            "chi2": chi2, "dof": k,
            "p_value": float(sps.chi2.sf(chi2, k)) if math.isfinite(chi2) else math.nan}
