"""Wall-perturbation fits of layer-binned profiles, and a weighted least-squares helper
(docs/spec/method.md §6).

* :func:`wall_profile_fits`: y from the centre of the gap,
  ``z(y) = z* - 2 A (cosh(y / xi) - 1)`` and ``v_x(y) = v0 + c1 y + c2 xi sinh(y / xi)``,
  gammadot* = c1 + c2 (docs/spec/method.md §6, sign erratum applied), fitted to the
  window profiles of per-frame layer sums, errors by a block jackknife over frames
  (used by :mod:`compare.analysis` for summary.json's ``xi_v``, ``xi_z`` and
  ``z_profile_fit``);
* :func:`layer_profile`: a window profile of per-frame layer sums with per-bin errors
  from the correlated frame series;
* :func:`fit` (``scipy.optimize.curve_fit``, results as :class:`FitResult`) and the
  local viscosity ``eta(z) = eta* (z_0 - z*) / (z_0 - z)`` (:func:`local_viscosity`),
  fitted by the rheology studies (:mod:`compare.studies.rheology`).

The constitutive curves mu(I), phi(I), z(I) are :mod:`compare.curves`' (errors in
both variables).
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy.optimize import OptimizeWarning, curve_fit

__all__ = ["FitResult", "fit", "local_viscosity", "layer_profile", "wall_profile_fits"]


@dataclass(frozen=True)
class FitResult:
    """A least-squares fit.

    Attributes:
        names (tuple[str, ...]): parameter names.
        params ((p,) float64): best-fit values.
        cov ((p, p) float64): covariance.
        chi2 (float): weighted sum of squared residuals.
        dof (int): degrees of freedom (points - parameters).
    """
    names: tuple[str, ...]
    params: np.ndarray
    cov: np.ndarray
    chi2: float
    dof: int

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
        return d


def fit(func, x, y, p0, names, sigma=None, bounds=(-np.inf, np.inf)) -> FitResult:
    """Weighted least squares of ``y = func(x, *p)``.

    With ``sigma`` the covariance is absolute (``absolute_sigma=True``); without, it is
    scaled by the residual variance.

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


# --------------------------------------------------------------------------
# wall-perturbation fits of layer-binned profiles (errors from frame blocks)
# --------------------------------------------------------------------------

#: fewest fitted bins beyond the parameter count
_MIN_EXTRA_BINS = 3
#: fewest frame blocks for a block-jackknife error
MIN_FIT_BLOCKS = 5
#: most frame blocks of the block jackknife
MAX_FIT_BLOCKS = 20
#: block length in units of the per-bin integrated autocorrelation time (median over bins)
BLOCK_TAU_FACTOR = 5.0
#: xi below this many bin widths is not identified (the perturbation would sit in the wall layers)
MIN_XI_BINS = 3.0
#: the wall perturbation at the fit edge must exceed this many errors (the xi search picks
#: the best of many shapes: 2 errors let noise in the outer bins pass as a perturbation)
MIN_AMPLITUDE_SIGMAS = 3.0
#: a xi with a larger relative error is not a measurement
MAX_XI_REL_ERR = 0.5
#: xi search range: from this fraction of the bin width ...
_XI_MIN_BINS = 0.25
#: ... to this multiple of the half gap
_XI_MAX_HALF_GAPS = 20.0
#: condition number of the scaled normal matrix above which a fit is ill-conditioned
_MAX_COND = 1e12


def _series_error(x: np.ndarray) -> tuple[float, float, float]:
    """(mean, standard error, effective sample count) of one correlated series in time order.

    The one place that picks the estimator for the per-bin errors:
    ``compare.stats.mean_error`` (integrated autocorrelation time; NaN error for
    a series shorter than 20 tau, n_eff still given).
    """
    from . import stats
    r = stats.mean_error(np.asarray(x, np.float64))
    return r.mean, r.se, r.n_eff


def _ratio_error(num: np.ndarray, den: np.ndarray) -> tuple[float, float, float, float]:
    """Ratio of window sums of correlated series, with its error (delta method).

    The error is that of the mean of ``u_k = (num_k - R den_k) / <den>`` (:func:`_series_error`).

    Returns:
        tuple: (R = sum num / sum den, standard error (NaN if the series is too
        short), n_eff, weight error ``std(u) / sqrt(n_eff)``, finite whenever n_eff is:
        for fit weights only).
    """
    num = np.asarray(num, np.float64)
    den = np.asarray(den, np.float64)
    ok = np.isfinite(num) & np.isfinite(den)
    num, den = num[ok], den[ok]
    if len(num) == 0 or den.sum() <= 0:
        return math.nan, math.nan, math.nan, math.nan
    r = float(num.sum() / den.sum())
    if len(num) < 2:
        return r, math.nan, math.nan, math.nan
    u = (num - r * den) / den.mean()
    _, se, neff = _series_error(u)
    sw = float(np.std(u, ddof=1)) / math.sqrt(neff) if neff > 0 else math.nan
    return r, se, neff, sw


def layer_profile(num: np.ndarray, den: np.ndarray, weights: bool = False):
    """Window profile of per-frame layer sums, with per-bin errors from the frame series.

    The profile of bin b is the ratio of window sums ``sum_f num[f, b] / sum_f den[f, b]``
    (e.g. momentum / mass -> v_x, contact counts / grains -> z); its error comes from the
    correlated frame series of that bin (:func:`_ratio_error`, delta method).

    Args:
        num ((F, B) float64): per-frame numerators (frames in time order).
        den ((F, B) float64): per-frame denominators (>= 0).
        weights (bool): also return the fit-weight errors (finite for short series).

    Returns:
        tuple: (value (B,), standard error (B,), n_eff (B,)[, weight error (B,)]);
        NaN where a bin is empty.
    """
    num = np.asarray(num, np.float64)
    den = np.asarray(den, np.float64)
    out = np.full((4, num.shape[1]), np.nan)
    for b in range(num.shape[1]):
        out[:, b] = _ratio_error(num[:, b], den[:, b])
    return (out[0], out[1], out[2], out[3]) if weights else (out[0], out[1], out[2])


def _basis(kind: str, t: np.ndarray, xi: float) -> np.ndarray:
    """Columns of the model linear in its amplitudes at fixed xi (t, xi in one unit)."""
    u = t / xi
    if kind == "v":  # v0 + g t + c2 (xi sinh(t/xi) - t)
        return np.column_stack([np.ones_like(t), t, xi * np.sinh(u) - t])
    return np.column_stack([np.ones_like(t), -2.0 * (np.cosh(u) - 1.0)])  # z* - 2 A (cosh - 1)


def _dbasis_dxi(kind: str, t: np.ndarray, xi: float, amp: float) -> np.ndarray:
    u = t / xi
    if kind == "v":
        return amp * (np.sinh(u) - u * np.cosh(u))
    return amp * 2.0 * u * np.sinh(u) / xi


def _solve(kind, t, y, w, xi):
    """Weighted linear least squares at fixed xi: (amplitudes, chi2)."""
    B = _basis(kind, t, xi) * w[:, None]
    yw = y * w
    sc = np.sqrt(np.sum(B * B, axis=0))
    sc[sc == 0] = 1.0
    coef, *_ = np.linalg.lstsq(B / sc, yw, rcond=None)
    coef = coef / sc
    r = yw - B @ coef
    return coef, float(r @ r)


def _fit_profile(kind, t, y, w, xi_lo, xi_hi, xi0=None):
    """Variable projection: chi2(xi) minimised over log xi in [xi_lo, xi_hi]; returns (xi, coef, chi2)."""
    from scipy.optimize import minimize_scalar
    f = lambda lx: _solve(kind, t, y, w, math.exp(lx))[1]  # noqa: E731
    a, b = math.log(xi_lo), math.log(xi_hi)
    if xi0 is not None and xi_lo < xi0 < xi_hi:  # refit near a known optimum (jackknife)
        grid = np.log(xi0) + np.linspace(-0.7, 0.7, 15)
        grid = grid[(grid > a) & (grid < b)]
    else:
        grid = np.linspace(a, b, 80)
    c = np.array([f(g) for g in grid])
    k = int(np.argmin(c))
    step = grid[1] - grid[0] if len(grid) > 1 else 0.1
    lo, hi = max(a, grid[k] - step), min(b, grid[k] + step)
    res = minimize_scalar(f, bounds=(lo, hi), method="bounded", options={"xatol": 1e-6})
    lx = float(res.x) if res.fun <= c[k] else float(grid[k])
    xi = math.exp(lx)
    coef, chi2 = _solve(kind, t, y, w, xi)
    return xi, coef, chi2


def _cov(kind, t, w, xi, coef) -> tuple[np.ndarray, float]:
    """Covariance (absolute weights) of (amplitudes..., xi) and the scaled condition number."""
    amp = coef[-1]
    J = np.column_stack([_basis(kind, t, xi), _dbasis_dxi(kind, t, xi, amp)]) * w[:, None]
    sc = np.sqrt(np.sum(J * J, axis=0))
    sc[sc == 0] = 1.0
    Js = J / sc
    A = Js.T @ Js
    cond = float(np.linalg.cond(A))
    try:
        cov = np.linalg.inv(A) / np.outer(sc, sc)
    except np.linalg.LinAlgError:
        cov = np.full(A.shape, np.nan)
    return cov, cond


def _wall_fit(kind: str, y: np.ndarray, num: np.ndarray, den: np.ndarray, sel: np.ndarray,
              half_gap: float, bin_width: float) -> dict:
    """One wall-perturbation fit of window-averaged layer profiles: value, errors, status."""
    names = (("v0", "c1", "c2", "xi", "gamma_dot_star", "rate_excess_edge") if kind == "v"
             else ("z_star", "A", "xi", "z_drop_edge"))
    out: dict = {n: math.nan for n in names}
    out.update({n + "_err": math.nan for n in names})
    out.update({n + "_err_wls": math.nan for n in names})
    out.update(xi_raw=math.nan, chi2=math.nan, dof=0, n_bins=0, y_fit_max=math.nan, n_blocks=0,
               block_frames=0, tau_frames=math.nan, cond=math.nan, status="", error_status="")
    val, _, neff, se = layer_profile(num, den, weights=True)
    sel = sel & np.isfinite(val) & np.isfinite(se)
    n_par = 4 if kind == "v" else 3
    out["n_bins"] = int(sel.sum())
    if sel.sum() < n_par + _MIN_EXTRA_BINS:
        out["status"] = f"too few bins: {int(sel.sum())} < {n_par + _MIN_EXTRA_BINS}"
        out["error_status"] = "no fit"
        return out
    scale = float(np.max(np.abs(y[sel])))  # fit in t = y / scale, |t| <= 1
    out["y_fit_max"] = scale
    t = y[sel] / scale
    s = se[sel]
    pos = s[s > 0]
    floor = 1e-3 * float(np.median(pos)) if len(pos) else 1.0
    w = 1.0 / np.maximum(s, floor)  # exact (noise-free) profiles: equal weights
    xi_lo = _XI_MIN_BINS * bin_width / scale
    xi_hi = _XI_MAX_HALF_GAPS * half_gap / scale
    fr = np.asarray(num)[:, sel], np.asarray(den)[:, sel]

    def params(q):  # fitted (amplitudes..., xi) in t units -> names order, lengths in metres
        if kind == "v":
            v0, g, c2, xi = q
            return np.array([v0, (g - c2) / scale, c2 / scale, xi * scale, g / scale,
                             c2 * (math.cosh(1.0 / xi) - 1.0) / scale])
        zs, A, xi = q
        return np.array([zs, A, xi * scale, 2.0 * A * (math.cosh(1.0 / xi) - 1.0)])

    xi, coef, chi2 = _fit_profile(kind, t, val[sel], w, xi_lo, xi_hi)
    q = np.append(coef, xi)
    p = params(q)
    cov, cond = _cov(kind, t, w, xi, coef)
    # WLS errors (bins taken independent: a lower bound when bins are correlated), delta method
    J = np.empty((len(names), len(q)))
    for k in range(len(q)):
        dq = 1e-6 * max(abs(q[k]), 1e-12)
        qp, qm = q.copy(), q.copy()
        qp[k] += dq
        qm[k] -= dq
        J[:, k] = (params(qp) - params(qm)) / (2 * dq)
    cw = J @ cov @ J.T
    for n, e in zip(names, np.sqrt(np.abs(np.diag(cw)))):
        out[n + "_err_wls"] = float(e)
    out.update({n: float(v) for n, v in zip(names, p)})
    out.update(chi2=chi2, dof=int(sel.sum()) - n_par, cond=cond, xi_raw=float(p[names.index("xi")]))
    # block jackknife over frames: blocks of >= BLOCK_TAU_FACTOR tau frames
    nf = fr[0].shape[0]
    tau = float(np.nanmedian(nf / neff[sel])) if np.isfinite(neff[sel]).any() else math.nan
    tau = max(tau, 1.0) if math.isfinite(tau) else 1.0
    blen = max(int(math.ceil(BLOCK_TAU_FACTOR * tau)), int(math.ceil(nf / MAX_FIT_BLOCKS)))
    nb = nf // blen
    out.update(tau_frames=tau, block_frames=blen, n_blocks=nb)
    if nb >= MIN_FIT_BLOCKS:
        edges = np.linspace(0, nf, nb + 1).astype(int)
        sn, sd = fr[0].sum(axis=0), fr[1].sum(axis=0)
        est = []
        for k in range(nb):
            bn = fr[0][edges[k]:edges[k + 1]].sum(axis=0)
            bd = fr[1][edges[k]:edges[k + 1]].sum(axis=0)
            with np.errstate(divide="ignore", invalid="ignore"):
                vk = (sn - bn) / (sd - bd)
            ok = np.isfinite(vk)
            if ok.sum() < n_par + _MIN_EXTRA_BINS:
                est.append(np.full(len(names), np.nan))
                continue
            xk, ck, _ = _fit_profile(kind, t[ok], vk[ok], w[ok], xi_lo, xi_hi, xi0=xi)
            est.append(params(np.append(ck, xk)))
        est = np.asarray(est)
        if np.all(np.isfinite(est)):
            jk = np.sqrt((nb - 1) / nb * np.sum((est - est.mean(axis=0)) ** 2, axis=0))
            out.update({n + "_err": float(e) for n, e in zip(names, jk)})
            out["error_status"] = "ok"
        else:
            out["error_status"] = "a jackknife refit had too few bins"
    else:
        out["error_status"] = (f"too few frame blocks: {nb} < {MIN_FIT_BLOCKS} "
                               f"({nf} frames, blocks of {blen} = {BLOCK_TAU_FACTOR:g} tau)")
    # identifiability of xi
    amp_n = "rate_excess_edge" if kind == "v" else "z_drop_edge"
    amp_e = out[amp_n + "_err"] if math.isfinite(out[amp_n + "_err"]) else out[amp_n + "_err_wls"]
    xi_e = out["xi_err"] if math.isfinite(out["xi_err"]) else out["xi_err_wls"]
    xi_m = out["xi"]
    if not np.all(np.isfinite(p)):
        status = "fit failed"
    elif xi_m > half_gap:
        status = "unidentifiable: xi beyond h/2"
    elif xi_m < MIN_XI_BINS * bin_width:
        status = f"unidentifiable: xi below {MIN_XI_BINS:g} bin widths"
    elif cond > _MAX_COND:
        status = f"ill-conditioned: condition number {cond:.1e}"
    elif not abs(out[amp_n]) > MIN_AMPLITUDE_SIGMAS * amp_e:
        status = (f"unidentifiable: wall perturbation ({amp_n}) within "
                  f"{MIN_AMPLITUDE_SIGMAS:g} errors of 0")
    elif not xi_e < MAX_XI_REL_ERR * xi_m:
        status = f"ill-conditioned: xi error exceeds {MAX_XI_REL_ERR:g} xi"
    else:
        status = "ok"
    out["status"] = status
    if status != "ok":  # xi (and the wall amplitudes) mean nothing: NaN, raw values kept
        for n in ("xi", "c1", "c2") if kind == "v" else ("xi", "A"):
            out[n + "_raw"] = out[n]
            out[n] = out[n + "_err"] = out[n + "_err_wls"] = math.nan
    return out


def wall_profile_fits(y: np.ndarray, frames: dict[str, np.ndarray], half_gap: float, margin: float,
                      bin_width: float) -> dict[str, dict]:
    """Wall-perturbation fits of layer-binned profiles, errors by a block jackknife over frames.

    Forms (y from the centre of the gap, docs/spec/method.md §6):
    ``v_x(y) = v0 + c1 y + c2 xi sinh(y / xi)`` (gammadot* = c1 + c2, fitted directly) and
    ``z(y) = z* - 2 A (cosh(y / xi) - 1)``.

    Method:

    * profile of bin b: ratio of window sums (momentum / mass, contact counts / grains)
      at the bin's mean height (mass-weighted for v_x), its error from the bin's
      correlated frame series (:func:`layer_profile`); bins whose mean height lies
      within ``margin`` of a wall row are left out;
    * weighted least squares by variable projection: at fixed xi the model is linear
      in its amplitudes (solved exactly); chi2(xi) is minimised over log xi from a
      quarter of the bin width to 20 half gaps (80-point grid, then Brent);
    * errors (``*_err``): delete-one-block jackknife over contiguous frame blocks,
      blocks of ``BLOCK_TAU_FACTOR`` times the median per-bin integrated
      autocorrelation time (at most ``MAX_FIT_BLOCKS`` blocks); NaN with
      ``error_status`` when fewer than ``MIN_FIT_BLOCKS`` blocks fit. The WLS
      errors, which take the bins as independent, are kept as ``*_err_wls``;
    * ``status``: "ok", or why xi is not identified ("unidentifiable: xi beyond
      h/2", "unidentifiable: xi below ``MIN_XI_BINS`` bin widths", "unidentifiable:
      wall perturbation ... within ``MIN_AMPLITUDE_SIGMAS`` errors of 0",
      "ill-conditioned: ..." (condition number, or a xi error over
      ``MAX_XI_REL_ERR`` xi), "fit failed", "too few bins: ..."); then xi and the
      amplitudes (c1 and c2, or A) are NaN and their fitted values kept as ``*_raw``.
      gammadot* (the central slope) stays defined when xi is not.

    Args:
        y ((B,) float64): bin centres from the centre of the gap [m].
        frames (dict): per-frame layer sums, (F, B) each, frames in time order:
            ``m`` (mass), ``px`` (x momentum), ``z_num`` (contact counts of the
            non-rattlers), ``z_den`` (non-rattlers); optional ``y_m`` (sum of m y) and
            ``y_z`` (sum of y over the non-rattlers), y from the centre: the fits then use
            each bin's mean height instead of its centre (layered packings).
        half_gap (float): h / 2, wall-row centre line to the centre [m].
        margin (float): bins with |y| > half_gap - margin are left out [m].
        bin_width (float): layer width [m].

    Returns:
        dict: {"v": sinh fit dict, "z": cosh fit dict} (keys: parameters, ``*_err``,
        ``*_err_wls``, chi2, dof, n_bins, n_blocks, block_frames, tau_frames, cond,
        status, error_status).
    """
    y = np.asarray(y, np.float64)
    out = {}
    for kind, num, den, ysum in (("v", "px", "m", "y_m"), ("z", "z_num", "z_den", "y_z")):
        yk = y
        if ysum in frames:  # the bins' mean heights (layered packings: off the bin centres)
            with np.errstate(divide="ignore", invalid="ignore"):
                ym = np.sum(frames[ysum], axis=0) / np.sum(frames[den], axis=0)
            yk = np.where(np.isfinite(ym), ym, y)
        sel = np.abs(yk) <= half_gap - margin
        out[kind] = _wall_fit(kind, yk, frames[num], frames[den], sel, half_gap, bin_width)
    return out
