"""Constitutive and wall-perturbation fits with parameter covariances (method.md §6).

Every fit is a weighted least-squares fit (``scipy.optimize.curve_fit``):
with ``sigma`` given, the covariance is absolute (``absolute_sigma=True``);
without, it is scaled by the residual variance. Results are
:class:`FitResult` objects (frozen; ``to_dict()``).

Forms:

* ``mu(I) = mu_0 + (mu_1 - mu_0) / (1 + I_0 / I)`` and, at small I, ``mu_0 + b I``;
* ``phi(I) = phi_max - a I``; ``z(I) = z_0 - alpha_z I`` or ``z_0 - alpha I^beta``;
* wall-perturbed profiles, y from the centre of the gap:
  ``z(y) = z* - 2 A (cosh(y / xi) - 1)`` and
  ``v_x(y) = c1 y + c2 xi sinh(y / xi)``, gammadot* = c1 + c2 (method.md §6,
  sign erratum applied);
* local viscosity ``eta(z) = eta* (z_0 - z*) / (z_0 - z)``.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import OptimizeWarning, curve_fit

__all__ = ["FitResult", "fit", "fit_mu_I", "fit_mu_I_linear", "fit_phi_I", "fit_z_I",
           "fit_z_I_power", "fit_z_cosh", "fit_vx_sinh", "local_viscosity",
           "mu_I", "z_cosh", "vx_sinh"]


@dataclass(frozen=True)
class FitResult:
    """A least-squares fit.

    Attributes:
        names (tuple[str, ...]): parameter names.
        params ((p,) float64): best-fit values.
        cov ((p, p) float64): covariance.
        chi2 (float): weighted sum of squared residuals.
        dof (int): degrees of freedom (points - parameters).
        derived (dict[str, tuple[float, float]]): derived quantities (value, error).
    """
    names: tuple[str, ...]
    params: np.ndarray
    cov: np.ndarray
    chi2: float
    dof: int
    derived: dict = field(default_factory=dict)

    @property
    def errors(self) -> np.ndarray:
        """Standard errors sqrt(diag(cov))."""
        return np.sqrt(np.diag(self.cov))

    def __getitem__(self, name: str) -> float:
        return float(self.params[self.names.index(name)])

    def error(self, name: str) -> float:
        """Standard error of one parameter."""
        return float(self.errors[self.names.index(name)])

    def to_dict(self) -> dict:
        d = {n: float(v) for n, v in zip(self.names, self.params)}
        d.update({n + "_err": float(e) for n, e in zip(self.names, self.errors)})
        d["cov"] = self.cov.tolist()
        d["chi2"], d["dof"] = self.chi2, self.dof
        for k, (v, e) in self.derived.items():
            d[k], d[k + "_err"] = v, e
        return d


def fit(func, x, y, p0, names, sigma=None, bounds=(-np.inf, np.inf)) -> FitResult:
    """Weighted least squares of ``y = func(x, *p)`` (module docstring).

    Args:
        func (callable): model.
        x ((n,) float64): abscissae.
        y ((n,) float64): data.
        p0 (sequence): starting values.
        names (sequence[str]): parameter names.
        sigma ((n,) float64 | None): standard errors of y (absolute covariance).
        bounds: as scipy's curve_fit.

    Returns:
        FitResult: the fit (NaN parameters if it fails or has no degree of freedom).
    """
    x = np.asarray(x, np.float64)
    y = np.asarray(y, np.float64)
    ok = np.isfinite(x) & np.isfinite(y)
    s = None
    if sigma is not None:
        s = np.asarray(sigma, np.float64)
        ok &= np.isfinite(s) & (s > 0)
        s = s[ok]
    x, y = x[ok], y[ok]
    p = len(p0)
    nan = FitResult(tuple(names), np.full(p, np.nan), np.full((p, p), np.nan), math.nan,
                    len(x) - p)
    if len(x) <= p:
        return nan
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", OptimizeWarning)  # degenerate data: inf covariance
            popt, pcov = curve_fit(func, x, y, p0=p0, sigma=s, absolute_sigma=s is not None,
                                   bounds=bounds, maxfev=20000)
    except (RuntimeError, ValueError):
        return nan
    r = y - func(x, *popt)
    chi2 = float(np.sum((r / s) ** 2)) if s is not None else float(np.sum(r ** 2))
    return FitResult(tuple(names), np.asarray(popt), np.asarray(pcov), chi2, len(x) - p)


def mu_I(I, mu0, mu1, I0):
    """mu(I) = mu_0 + (mu_1 - mu_0) / (1 + I_0 / I)."""
    return mu0 + (mu1 - mu0) / (1.0 + I0 / np.asarray(I, np.float64))


def fit_mu_I(I, mu, sigma=None, p0=(0.25, 0.6, 0.3)) -> FitResult:
    """Fit mu(I) = mu_0 + (mu_1 - mu_0) / (1 + I_0 / I) (I_0 > 0)."""
    return fit(mu_I, I, mu, p0, ("mu0", "mu1", "I0"), sigma,
               bounds=([-np.inf, -np.inf, 1e-12], [np.inf, np.inf, np.inf]))


def _line(x, c0, c1):
    return c0 + c1 * np.asarray(x, np.float64)


def fit_mu_I_linear(I, mu, sigma=None) -> FitResult:
    """Fit mu(I) = mu_0 + b I (small I)."""
    return fit(_line, I, mu, (float(np.nanmean(mu)), 0.0), ("mu0", "b"), sigma)


def _dec(x, c0, c1):
    return c0 - c1 * np.asarray(x, np.float64)


def fit_phi_I(I, phi, sigma=None) -> FitResult:
    """Fit phi(I) = phi_max - a I."""
    return fit(_dec, I, phi, (float(np.nanmax(phi)), 0.0), ("phi_max", "a"), sigma)


def fit_z_I(I, z, sigma=None) -> FitResult:
    """Fit z(I) = z_0 - alpha_z I."""
    return fit(_dec, I, z, (float(np.nanmax(z)), 0.0), ("z0", "alpha_z"), sigma)


def _power(x, z0, alpha, beta):
    return z0 - alpha * np.asarray(x, np.float64) ** beta


def fit_z_I_power(I, z, sigma=None, p0=None) -> FitResult:
    """Fit z(I) = z_0 - alpha I^beta (beta > 0)."""
    p0 = p0 or (float(np.nanmax(z)), 1.0, 0.5)
    return fit(_power, I, z, p0, ("z0", "alpha", "beta"), sigma,
               bounds=([-np.inf, -np.inf, 1e-6], [np.inf, np.inf, 10.0]))


def z_cosh(y, z_star, A, xi):
    """z(y) = z* - 2 A (cosh(y / xi) - 1), y from the centre."""
    return z_star - 2.0 * A * (np.cosh(np.asarray(y, np.float64) / xi) - 1.0)


def fit_z_cosh(y, z, sigma=None, p0=None) -> FitResult:
    """Fit the coordination profile z(y) = z* - 2 A (cosh(y / xi) - 1) (y from the centre, xi > 0).

    Args:
        y ((n,) float64): distance from the centre of the gap [m].
        z ((n,) float64): coordination [-].
        sigma ((n,) float64 | None): errors of z.
        p0 (tuple | None): (z*, A, xi) start.

    Returns:
        FitResult: z_star, A, xi.
    """
    y = np.asarray(y, np.float64)
    if p0 is None:
        p0 = (float(np.nanmax(z)), 0.01, 0.25 * float(np.nanmax(np.abs(y))) or 1.0)
    return fit(z_cosh, y, z, p0, ("z_star", "A", "xi"), sigma,
               bounds=([-np.inf, -np.inf, 1e-12], [np.inf, np.inf, np.inf]))


def vx_sinh(y, c1, c2, xi):
    """v_x(y) = c1 y + c2 xi sinh(y / xi), y from the centre."""
    y = np.asarray(y, np.float64)
    return c1 * y + c2 * xi * np.sinh(y / xi)


def fit_vx_sinh(y, v_x, sigma=None, p0=None) -> FitResult:
    """Fit v_x(y) = c1 y + c2 xi sinh(y / xi); derived gammadot* = c1 + c2 with its error.

    Args:
        y ((n,) float64): distance from the centre [m].
        v_x ((n,) float64): velocity [m/s] (zero mean at y = 0: subtract the centre velocity).
        sigma ((n,) float64 | None): errors of v_x.
        p0 (tuple | None): (c1, c2, xi) start.

    Returns:
        FitResult: c1, c2, xi; derived["gamma_dot_star"] = (c1 + c2, error).
    """
    y = np.asarray(y, np.float64)
    v = np.asarray(v_x, np.float64)
    if p0 is None:
        ok = np.isfinite(v)
        slope = float(np.polyfit(y[ok], v[ok], 1)[0]) if ok.sum() > 1 else 1.0
        p0 = (slope, 0.1 * slope, 0.25 * float(np.nanmax(np.abs(y))) or 1.0)
    r = fit(vx_sinh, y, v, p0, ("c1", "c2", "xi"), sigma,
            bounds=([-np.inf, -np.inf, 1e-12], [np.inf, np.inf, np.inf]))
    g = r.params[0] + r.params[1]
    ge = math.sqrt(max(r.cov[0, 0] + r.cov[1, 1] + 2 * r.cov[0, 1], 0.0)) if np.all(np.isfinite(r.cov)) \
        else math.nan
    return FitResult(r.names, r.params, r.cov, r.chi2, r.dof, {"gamma_dot_star": (float(g), ge)})


def local_viscosity(z, eta_star: float, z0: float, z_star: float):
    """eta(z) = eta* (z_0 - z*) / (z_0 - z): the local viscosity from the coordination.

    Args:
        z (array float64): coordination [-].
        eta_star (float): viscosity at z* [Pa s].
        z0 (float): the z_0 of the z(I) law [-].
        z_star (float): bulk coordination [-].

    Returns:
        array float64: eta [Pa s].
    """
    return eta_star * (z0 - z_star) / (z0 - np.asarray(z, np.float64))
