"""The report section of one reference study (``xval study``): figures, findings, ``study.json`` data.

Reads what the study's sweep left (``sweep.json``, each run's ``summary.json``,
``scene.toml`` and the ``/profiles`` and time series of its ``trajectory.h5``),
never an engine. Where an MD engine ran beside NSCD the comparison is the
ordinary one (:mod:`compare.judge`, written by :func:`compare.report.write_report`
into ``DIR/compare/``) and its verdict rows become findings. Figures reuse the
comparison report's helpers (constitutive curves, stored profiles, embedded
PNGs).

Findings are sentences generated from the data: every number with its standard
error (``+-``), or the words "no honest error" where the run's series was too
short for one (summary.json's ``too_short``: the value is then a plain mean).
Replicas of one point are averaged; the error of the mean combines the runs'
errors (or, when a run has none and there are >= 2 replicas, their scatter).

Definitions used here (besides summary.json's):

* **gammadot*/gamma_e**: ``gamma_dot_center`` (slope of v_x(y) over the central
  half of the gap, docs/spec/method.md §2) over ``gamma_dot_measured`` (2 v / <h> or
  v / <h>: the imposed rate at the run's mean gap).
* **Roughness angle**: ``sin(delta_w) = k R / (1 + R)`` (docs/spec/method.md §2).
* **Critical roughness**: the breakpoint delta_c of the hinge
  ``r = a + b min(delta_w - delta_c, 0)`` fitted by weighted least squares to
  gammadot*/gamma_e against delta_w (grid over delta_c, errors from
  delta chi2 = 1); "not identified" when the best breakpoint is an end point.
* **Blocking period** (tiny periodic cell): mean time between successive upward
  crossings of the mean by the contact-stress series mu(t) = -sigma_xy / sigma_yy,
  exponentially filtered with tau = 0.05 / gamma_e (docs/spec/method.md §5's filter);
  error = std of the intervals / sqrt(count); at least 3 intervals.
* **Stress direction**: the major principal direction of the (compression-
  positive) contact stress series, 0.5 atan2(2 sigma_xy, sigma_xx - sigma_yy),
  in [0, pi).
* **Wall-contact orientation**: per wall disk, the major principal direction of
  its window-mean fabric ``G = z <n (x) n>`` (``/profiles/wall_fabric_*``).
* **Local viscosity**: ``eta(y) = |sigma_xy(y)| / strain_rate(y)`` of the
  coarse-grained steady profiles, more than 2 d from the wall rows, fitted with
  ``eta* (z_0 - z*) / (z_0 - z)`` (docs/spec/method.md §6), z* the central z; the
  profile points are correlated, so the fit's errors are lower bounds.
"""
from __future__ import annotations

import html
import json
import math
import tomllib
from pathlib import Path
from typing import Any, Callable

import numpy as np

from xval.engine_api import atomic_write_text, json_text

from .html import img as _img, num as _num
from .plotting import COLOURS as _COLOURS
from .report import _fig_curves, _profile, write_report

__all__ = ["write_study_report", "collect_runs", "blocking_period", "hinge_fit", "point_table"]

_MARKERS = "osD^v<>p*h"


# --------------------------------------------------------------------------
# data
# --------------------------------------------------------------------------

def _read(p: Path) -> dict | None:
    try:
        return json.loads(p.read_text())
    except (OSError, ValueError):
        return None


def collect_runs(runs_dir: Path) -> list[dict[str, Any]]:
    """Every completed run of a study's sweep: engine, point, seed, settings, summary, scene, dir."""
    runs_dir = Path(runs_dir)
    idx = _read(runs_dir / "sweep.json") or _read(runs_dir / "sweep.partial.json") or {}
    out = []
    for r in idx.get("runs", []):
        d = runs_dir / r["dir"]
        s = _read(d / "summary.json")
        if r.get("status") != "done" or s is None:
            continue
        try:
            scene = tomllib.loads((d / "scene.toml").read_text())
        except (OSError, tomllib.TOMLDecodeError):
            scene = {}
        out.append({"id": r["id"], "engine": r["engine"], "point": r["point"], "seed": r["seed"],
                    "settings": r.get("settings", {}), "summary": s, "scene": scene, "dir": str(d),
                    "wall_s": r.get("wall_s")})
    return out


def _est(s: dict, key: str) -> tuple[float, float]:
    """(value, standard error) of a summary key; error NaN when the series was too short."""
    if key == "gd_ratio":  # gammadot* / gamma_e (module docstring)
        g, ge = _num(s.get("gamma_dot_center")), _num(s.get("gamma_dot_center_err"))
        m = _num(s.get("gamma_dot_measured")) or _num(s.get("gamma_dot_nominal"))
        if not math.isfinite(m) or m == 0:
            m = _num(s.get("gamma_dot_nominal"))
        return (g / m, ge / abs(m)) if math.isfinite(m) and m != 0 else (math.nan, math.nan)
    if key == "z_A":  # amplitude A of the cosh fit of z(y) (docs/spec/method.md §6)
        f = s.get("z_profile_fit") or {}
        return _num(f.get("A")), _num(f.get("A_err"))
    if key == "h_d":
        d = _num(s.get("d_nominal"))
        return _num(s.get("h_mean")) / d, _num(s.get("h_mean_err")) / d
    return _num(s.get(key)), _num(s.get(key + "_err"))


def _mean(vals: list[tuple[float, float]]) -> tuple[float, float]:
    """Replica mean and its error (module docstring)."""
    v = np.array([a for a, _ in vals], np.float64)
    e = np.array([b for _, b in vals], np.float64)
    ok = np.isfinite(v)
    if not ok.any():
        return math.nan, math.nan
    v, e = v[ok], e[ok]
    n = len(v)
    if np.all(np.isfinite(e)):
        return float(v.mean()), float(math.sqrt(np.sum(e ** 2)) / n)
    if n >= 2:
        return float(v.mean()), float(v.std(ddof=1) / math.sqrt(n))
    return float(v.mean()), math.nan


def point_table(runs: list[dict], keys: tuple[str, ...]) -> list[dict[str, Any]]:
    """One row per (engine, point): its settings, replica count and the mean +- error of each key."""
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in runs:
        groups.setdefault((r["engine"], r["point"]), []).append(r)
    rows = []
    for (eng, pt), rs in sorted(groups.items(), key=lambda kv: (kv[0][1], kv[0][0])):
        row = {"engine": eng, "point": pt, "settings": rs[0]["settings"], "replicas": len(rs),
               "runs": [r["dir"] for r in rs], "scene": rs[0]["scene"],
               "steady": all(bool(r["summary"].get("steady")) for r in rs)}
        for k in keys:
            row[k], row[k + "_err"] = _mean([_est(r["summary"], k) for r in rs])
        rows.append(row)
    return rows


def _pm(v: float, e: float, digits: int = 3) -> str:
    """``v +- e``, or the value with "no honest error" (series too short)."""
    if not math.isfinite(v):
        return "n/a"
    if not math.isfinite(e):
        return f"{v:.{digits}g} (no honest error)"
    return f"{v:.{digits}g} +- {e:.2g}"


def _wall_angles(scene: dict) -> tuple[float, float, float]:
    """(R, k, delta_w [rad]) of a run's scene (sin delta_w = k R / (1 + R))."""
    w = scene.get("walls", {})
    k = _num(w.get("spacing_factor"))
    R = _num(w.get("roughness_ratio"))
    if not math.isfinite(R) and w.get("roughness_angle") is not None:
        s = math.sin(float(w["roughness_angle"]))
        R = s / (k - s)
    s = k * R / (1 + R) if math.isfinite(R) else math.nan
    return R, k, (math.asin(s) if math.isfinite(s) and abs(s) <= 1 else math.nan)


def _profiles(run_dir: str) -> dict[str, np.ndarray] | None:
    from xval.trajectory import open_trajectory
    p = Path(run_dir) / "trajectory.h5"
    try:
        with open_trajectory(p, allow_incomplete=True) as t:
            pr = t.profiles()
            pr["_attrs"] = dict(t.f["profiles"].attrs)
            return pr
    except Exception:  # noqa: BLE001 - one unreadable file leaves its panel empty, never the report
        return None


def _series(run_dir: str) -> dict[str, np.ndarray] | None:
    from xval.trajectory import open_trajectory
    try:
        with open_trajectory(Path(run_dir) / "trajectory.h5", allow_incomplete=True) as t:
            s = t.series()
        st = np.asarray(s["stage"]) == 1
        return {k: np.asarray(v)[st] for k, v in s.items()}
    except Exception:  # noqa: BLE001
        return None


# --------------------------------------------------------------------------
# estimators
# --------------------------------------------------------------------------

def blocking_period(t: np.ndarray, mu: np.ndarray, gamma_e: float) -> dict[str, Any]:
    """Mean interval between upward mean crossings of the filtered mu(t) (module docstring).

    Args:
        t ((n,) float64): times [s], increasing.
        mu ((n,) float64): mu(t) [-].
        gamma_e (float): the imposed shear rate [1/s].

    Returns:
        dict: ``period`` [s], ``period_err`` [s], ``n_intervals``, ``status``.
    """
    t = np.asarray(t, np.float64)
    mu = np.asarray(mu, np.float64)
    ok = np.isfinite(t) & np.isfinite(mu)
    t, mu = t[ok], mu[ok]
    if len(t) < 10:
        return {"period": math.nan, "period_err": math.nan, "n_intervals": 0, "status": "too few samples"}
    dt = float(np.median(np.diff(t)))
    tau = 0.05 / gamma_e
    a = (tau / dt) if dt > 0 else 0.0
    f = np.empty_like(mu)
    f[0] = mu[0]
    for i in range(1, len(mu)):  # s_tau(t) = (s(t) + (tau/dt) s_tau(t - dt)) / (1 + tau/dt)
        f[i] = (mu[i] + a * f[i - 1]) / (1 + a)
    m = f.mean()
    up = np.nonzero((f[:-1] < m) & (f[1:] >= m))[0]
    tc = t[up]
    iv = np.diff(tc)
    if len(iv) < 3:
        return {"period": math.nan, "period_err": math.nan, "n_intervals": int(len(iv)),
                "status": f"not identified: {len(iv)} intervals (< 3)"}
    return {"period": float(iv.mean()), "period_err": float(iv.std(ddof=1) / math.sqrt(len(iv))),
            "n_intervals": int(len(iv)), "status": "ok"}


def hinge_fit(x, y, e) -> dict[str, Any]:
    """Breakpoint of ``y = a + b min(x - x_c, 0)`` by weighted least squares (module docstring)."""
    x, y, e = (np.asarray(v, np.float64) for v in (x, y, e))
    ok = np.isfinite(x) & np.isfinite(y) & np.isfinite(e) & (e > 0)
    x, y, e = x[ok], y[ok], e[ok]
    if len(x) < 4:
        return {"x_c": math.nan, "x_c_lo": math.nan, "x_c_hi": math.nan,
                "status": f"not identified: {len(x)} points with errors (< 4)"}
    grid = np.linspace(x.min(), x.max(), 201)
    w = 1.0 / e ** 2
    chi = []
    for xc in grid:
        A = np.column_stack([np.ones_like(x), np.minimum(x - xc, 0.0)])
        Aw = A * np.sqrt(w)[:, None]
        c, *_ = np.linalg.lstsq(Aw, y * np.sqrt(w), rcond=None)
        chi.append(float(np.sum(w * (y - A @ c) ** 2)))
    chi = np.array(chi)
    i = int(np.argmin(chi))
    inside = grid[chi <= chi[i] + 1.0]
    res = {"x_c": float(grid[i]), "x_c_lo": float(inside.min()), "x_c_hi": float(inside.max()),
           "chi2": float(chi[i]), "dof": int(len(x) - 3)}
    if i in (0, len(grid) - 1) or inside.min() <= grid[0] or inside.max() >= grid[-1]:
        res["status"] = "not identified: the breakpoint is not inside the range (within delta chi2 = 1)"
    else:
        res["status"] = "ok"
    return res


def _line_fit(x, y, e) -> dict[str, Any]:
    """Weighted least squares y = c0 + c1 x with parameter errors (scaled by chi2/dof when > 1)."""
    x, y, e = (np.asarray(v, np.float64) for v in (x, y, e))
    ok = np.isfinite(x) & np.isfinite(y) & np.isfinite(e) & (e > 0)
    x, y, e = x[ok], y[ok], e[ok]
    if len(x) < 3 or np.ptp(x) == 0:
        return {"status": f"not fitted: {len(x)} points with errors (< 3)"}
    A = np.column_stack([np.ones_like(x), x]) / e[:, None]
    c, *_ = np.linalg.lstsq(A, y / e, rcond=None)
    cov = np.linalg.inv(A.T @ A)
    chi2 = float(np.sum(((y - c[0] - c[1] * x) / e) ** 2))
    dof = len(x) - 2
    cov = cov * max(1.0, chi2 / dof)
    return {"c0": float(c[0]), "c0_err": float(math.sqrt(cov[0, 0])), "c1": float(c[1]),
            "c1_err": float(math.sqrt(cov[1, 1])), "chi2": chi2, "dof": dof, "n": int(len(x)),
            "status": "ok"}


# --------------------------------------------------------------------------
# figure helpers
# --------------------------------------------------------------------------

def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _finish(fig, ax, png, drawn: bool, xlabel: str, ylabel: str, title: str):
    """Label, grid, legend and save a one-axes figure; None (figure closed) if nothing was drawn."""
    if not drawn:
        _plt().close(fig)
        return None
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6)
    ax.set_title(title, fontsize=8)
    fig.tight_layout()
    return _save(fig, png)


def _save(fig, png: Path) -> Path:
    fig.savefig(png, dpi=90)
    _plt().close(fig)
    return png


def _errorbar(ax, x, y, e, **kw):
    """Points with error bars; points without an honest error drawn hollow."""
    x, y, e = (np.asarray(v, np.float64) for v in (x, y, e))
    has = np.isfinite(e)
    c = kw.pop("color", None)
    lab = kw.pop("label", None)
    m = kw.pop("marker", "o")
    order = np.argsort(x)
    ax.plot(x[order], y[order], "-", color=c, lw=0.8, alpha=0.6)
    if has.any():
        ax.errorbar(x[has], y[has], yerr=e[has], fmt=m, color=c, capsize=2, label=lab, **kw)
    if (~has).any():
        ax.plot(x[~has], y[~has], m, mfc="none", color=c,
                label=None if has.any() or lab is None else f"{lab} (no honest error)")


def _try(rec: dict, fn, *args, **kw):
    """fn(*args) or None; a failure is recorded in rec["figure_errors"] (the tests require none)."""
    try:
        return fn(*args, **kw)
    except Exception as e:  # noqa: BLE001 - one figure never takes the report down
        rec.setdefault("figure_errors", []).append(f"{getattr(fn, '__name__', fn)}: {type(e).__name__}: {e}")
        return None


def _by(rows, *keys):
    out: dict[tuple, list] = {}
    for r in rows:
        out.setdefault(tuple(r.get(k) for k in keys), []).append(r)
    return out


def _vs_panels(rows, xkey, ykeys, group, png, xlabel, title, labels=None):
    """One panel per y key against x, a series per (engine, group value)."""
    plt = _plt()
    fig, axes = plt.subplots(1, len(ykeys), figsize=(3.8 * len(ykeys) + 0.4, 3.5), squeeze=False)
    drawn = False
    for ax, yk in zip(axes[0], ykeys):
        for gi, ((eng, g), rs) in enumerate(sorted(_by(rows, "engine", group).items(), key=str)):
            x = [r[xkey] for r in rs]
            if not np.isfinite(np.asarray(x, float)).any():
                continue
            _errorbar(ax, x, [r[yk] for r in rs], [r[yk + "_err"] for r in rs],
                      color=_COLOURS.get(eng), marker=_MARKERS[gi % len(_MARKERS)],
                      label=f"{eng}" + (f", {group_label(group)} = {g:.3g}" if isinstance(g, float) else ""))
            drawn = True
        ax.set_xlabel(xlabel)
        ax.set_ylabel((labels or {}).get(yk, yk))
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=6)
    if not drawn:
        plt.close(fig)
        return None
    fig.suptitle(title + " (hollow: no honest error)", fontsize=9)
    fig.tight_layout()
    return _save(fig, png)


def group_label(key: str | None) -> str:
    return {"R": "R", "k": "k", "gamma_e": "gamma_e", None: ""}.get(key, str(key))


def _profiles_fig(rows, png, label_of, title, y_over_h=False):
    """Steady v_x / v_wall against the common coordinate, one panel per engine."""
    plt = _plt()
    engines = sorted({r["engine"] for r in rows}, key=lambda e: list(_COLOURS).index(e) if e in _COLOURS else 9)
    fig, axes = plt.subplots(1, len(engines), figsize=(4.2 * len(engines) + 0.4, 4), squeeze=False, sharey=True)
    cmap = plt.get_cmap("viridis")
    drawn = False
    for ax, eng in zip(axes[0], engines):
        rs = [r for r in rows if r["engine"] == eng]
        for i, r in enumerate(rs):
            pr = _profile(r["runs"][0])
            if pr is None:
                continue
            y, v, e = (np.asarray(a, np.float64) if a is not None else None for a in pr)
            if y_over_h and math.isfinite(r.get("h_d", math.nan)):
                y = y / r["h_d"]
            c = cmap(i / max(1, len(rs) - 1))
            ax.plot(v, y, color=c, lw=1, label=label_of(r))
            if e is not None:
                ax.fill_betweenx(y, v - e, v + e, color=c, alpha=0.15)
            drawn = True
        ax.set_title(eng, fontsize=9)
        ax.set_xlabel("v_x / v_wall")
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=6)
    axes[0][0].set_ylabel("(y - y_c) / h" if y_over_h else "(y - y_c) / d")
    if not drawn:
        plt.close(fig)
        return None
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return _save(fig, png)


def _maps_fig(run_rows, png, title):
    """Spatio-temporal maps of sigma_yy, sigma_xy, z over 10 sub-domains along x against strain."""
    plt = _plt()
    run_rows = [r for r in run_rows if r is not None]
    prs = [(r, _profiles(r["runs"][0])) for r in run_rows]
    prs = [(r, p) for r, p in prs if p is not None and "map_strain" in p and len(p["map_strain"]) > 1]
    if not prs:
        return None
    fig, axes = plt.subplots(len(prs), 3, figsize=(12, 2.6 * len(prs) + 0.6), squeeze=False)
    for row, (r, p) in zip(axes, prs):
        s = np.asarray(p["map_strain"], np.float64)
        for ax, key, lab in zip(row, ("map_sigma_yy", "map_sigma_xy", "map_z"),
                                ("sigma_yy [Pa]", "sigma_xy [Pa]", "z")):
            m = np.asarray(p[key], np.float64)
            im = ax.imshow(m.T, aspect="auto", origin="lower", cmap="RdBu_r" if key == "map_sigma_xy" else "viridis",
                           extent=(s[0], s[-1], 0, m.shape[1]), interpolation="nearest")
            fig.colorbar(im, ax=ax, fraction=0.04)
            ax.set_title(f"{lab}: {r['engine']} {r['label']}", fontsize=8)
            ax.set_xlabel("strain")
            ax.set_ylabel("sub-domain along x")
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return _save(fig, png)


def _distributions_fig(run_rows, png, title):
    """Distributions of sigma_xy / sigma_yy (per frame) and z over the steady frames."""
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4))
    drawn = False
    for i, r in enumerate(run_rows):
        p = _profiles(r["runs"][0])
        if p is None or "frame_sxy" not in p:
            continue
        sf = _num(r["summary"].get("steady_from"))
        st = np.asarray(p["frame_strain"], np.float64)
        sel = st >= sf if math.isfinite(sf) else np.ones(len(st), bool)
        if sel.sum() < 3:
            continue
        lab = f"{r['engine']} {r['label']}"
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.asarray(p["frame_sxy"], np.float64)[sel] / np.asarray(p["frame_syy"], np.float64)[sel]
        zz = np.asarray(p["frame_z"], np.float64)[sel]
        for ax, v in ((axes[0], ratio), (axes[1], zz)):
            v = v[np.isfinite(v)]
            if len(v) >= 3:
                ax.hist(v, bins=30, histtype="step", density=True, label=lab)
                drawn = True
    if not drawn:
        plt.close(fig)
        return None
    axes[0].set_xlabel("sigma_xy / sigma_yy per frame (< 0: ordinary shear)")
    axes[1].set_xlabel("z per frame (central band)")
    for ax in axes:
        ax.set_ylabel("density")
        ax.legend(fontsize=6)
        ax.grid(alpha=0.3)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return _save(fig, png)


def _directions_fig(run_rows, png, title):
    """Principal directions of stress, fabric and force-weighted fabric over strain."""
    plt = _plt()
    fig, axes = plt.subplots(1, len(run_rows), figsize=(4.5 * len(run_rows) + 0.4, 3.4), squeeze=False)
    drawn = False
    for ax, r in zip(axes[0], run_rows):
        p = _profiles(r["runs"][0])
        ser = _series(r["runs"][0])
        if ser is not None and "stress_contact" in ser and len(ser["strain"]):
            sc = np.asarray(ser["stress_contact"], np.float64)
            th = 0.5 * np.arctan2(2 * sc[:, 2], sc[:, 0] - sc[:, 1]) % np.pi
            ax.plot(ser["strain"], np.degrees(th), lw=0.5, color="k", label="stress")
            drawn = True
        if p is not None and "frame_theta_c" in p:
            ax.plot(p["frame_strain"], np.degrees(np.asarray(p["frame_theta_c"]) % np.pi), ".", ms=2,
                    label="fabric")
            ax.plot(p["frame_strain"], np.degrees(np.asarray(p["frame_theta_f"]) % np.pi), ".", ms=2,
                    label="force chains")
            drawn = True
        ax.set_title(f"{r['engine']} {r['label']}", fontsize=8)
        ax.set_xlabel("strain")
        ax.set_ylabel("major direction [deg from +x]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    if not drawn:
        plt.close(fig)
        return None
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return _save(fig, png)


# --------------------------------------------------------------------------
# the studies
# --------------------------------------------------------------------------

_KEYS = ("mu", "phi", "z", "z_raw", "I_center", "gd_ratio", "h_d", "xi_v", "xi_z", "z_A", "gamma_dot_measured")
_LAB = {"gd_ratio": "gammadot* / gamma_e", "h_d": "h / d", "I_center": "I*", "xi_z": "xi_z [m]",
        "xi_v": "xi_v [m]", "z_A": "A (cosh amplitude of z)"}


def _add_geometry(rows):
    for r in rows:
        R, k, dw = _wall_angles(r["scene"])
        r["R"], r["k"], r["delta_w"] = R, k, dw
        ld = r["scene"].get("loading", {})
        r["pressure"] = _num(ld.get("pressure"))
    return rows


def _first_engine(rows):
    engs = [r["engine"] for r in rows]
    return "nscd" if "nscd" in engs else (engs[0] if engs else None)


def _thin_films(rows, figs, rec):
    F, out = [], []
    out.append(_try(rec, _vs_panels, rows, "h_d", ["mu", "phi", "z"], "R", figs / "thin_vs_h.png", "h / d",
                          "thin films: mu, phi, z against the thickness, per roughness R"))
    eng = _first_engine(rows)
    for R, rs in sorted(_by([r for r in rows if r["engine"] == eng], "R").items()):
        rs = sorted((r for r in rs if math.isfinite(r["h_d"])), key=lambda r: r["h_d"])
        if not rs:
            continue
        a, b = rs[0], rs[-1]
        F.append(f"{eng}, R = {R[0]:.3g}: mu = {_pm(a['mu'], a['mu_err'])} at h = {a['h_d']:.3g} d and "
                 f"{_pm(b['mu'], b['mu_err'])} at h = {b['h_d']:.3g} d; phi {_pm(a['phi'], a['phi_err'])} -> "
                 f"{_pm(b['phi'], b['phi_err'])}; z {_pm(a['z'], a['z_err'])} -> {_pm(b['z'], b['z_err'])}.")
        p = _profiles(a["runs"][0])
        if p is not None and "frame_sxy" in p:
            sf = _num(a["summary"].get("steady_from"))
            sel = np.asarray(p["frame_strain"]) >= (sf if math.isfinite(sf) else -1)
            if sel.sum():
                frac = float(np.mean(np.asarray(p["frame_sxy"])[sel] > 0))
                F.append(f"{eng}, R = {R[0]:.3g}, h = {a['h_d']:.3g} d: sigma_xy has the reverse sign (mu < 0) in "
                         f"{100 * frac:.0f} % of {int(sel.sum())} steady frames.")
    thin = []
    for R, rs in sorted(_by([r for r in rows if r["engine"] == eng], "R").items()):
        rs = sorted(rs, key=lambda r: _num(r["h_d"]))
        if rs:
            rs[0]["label"] = f"R = {R[0]:.3g}, h = {rs[0]['h_d']:.3g} d"
            thin.append(rs[0])
    # the same films in every engine that ran them
    others = [r for r in rows if r["engine"] != eng and any(r["point"] == t["point"] for t in thin)]
    for r in others:
        r["label"] = f"R = {r['R']:.3g}, h = {r['h_d']:.3g} d"
    out.append(_try(rec, _maps_fig, thin + others, figs / "thin_maps.png",
                         "thinnest film per roughness: sigma_yy, sigma_xy, z per sub-domain along x against strain"))
    for r in rows:
        r.setdefault("label", f"R = {r['R']:.3g}, h = {r['h_d']:.3g} d")
    out.append(_try(rec, _distributions_fig, [r for r in rows if r["engine"] == eng], figs / "thin_distributions.png",
                                  "distributions over the steady frames"))
    out.append(_try(rec, _directions_fig, thin, figs / "thin_directions.png",
                               "principal directions of stress, fabric and force chains over strain (thinnest films)"))
    return out, F


def _tiny_periodic(rows, figs, rec):
    F, out = [], []
    per = []
    for r in rows:
        g = _num(r["settings"].get("loading.shear_rate")) or _num(r["summary"].get("gamma_dot_nominal"))
        ser = _series(r["runs"][0])
        sf = _num(r["summary"].get("steady_from"))
        b = {"period": math.nan, "period_err": math.nan, "n_intervals": 0, "status": "no series"}
        if ser is not None and len(ser.get("strain", [])):
            sel = ser["strain"] >= (sf if math.isfinite(sf) else 0)
            sc = np.asarray(ser["stress_contact"], np.float64)[sel]
            with np.errstate(divide="ignore", invalid="ignore"):
                mu = -sc[:, 2] / sc[:, 1]
            b = blocking_period(np.asarray(ser["time"], np.float64)[sel], mu, g)
        r["gamma_e"], r["period"], r["period_err"] = g, b["period"], b["period_err"]
        r["label"] = f"gamma_e = {g:.3g} 1/s"
        per.append({"engine": r["engine"], "gamma_e": g, **b})
    rec["blocking"] = per
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5, 3.6))
    drawn = False
    for eng, rs in _by(rows, "engine").items():
        x = np.array([1.0 / r["gamma_e"] for r in rs])
        y = np.array([r["period"] for r in rs])
        e = np.array([r["period_err"] for r in rs])
        if np.isfinite(y).any():
            _errorbar(ax, x, y, e, color=_COLOURS.get(eng[0]), label=eng[0])
            drawn = True
        f = _line_fit(x, y, e)
        rec.setdefault("period_fit", {})[eng[0]] = f
        if f["status"] == "ok":
            xs = np.linspace(0, x.max() * 1.05, 20)
            ax.plot(xs, f["c0"] + f["c1"] * xs, ":", color=_COLOURS.get(eng[0]))
            F.append(f"{eng[0]}: blocking period T = a + b / gamma_e with b = {_pm(f['c1'], f['c1_err'])} "
                     f"(strain per event) and a = {_pm(f['c0'], f['c0_err'])} s (chi2 {f['chi2']:.2g} on "
                     f"{f['dof']} dof): " + ("proportional to 1/gamma_e within errors"
                                             if abs(f["c0"]) <= 2 * f["c0_err"] else "not proportional to 1/gamma_e"))
        else:
            F.append(f"{eng[0]}: blocking period against 1/gamma_e {f['status']}.")
        for r in sorted(rs, key=lambda r: r["gamma_e"]):
            st = next(p["status"] for p in per if p["engine"] == eng[0] and p["gamma_e"] == r["gamma_e"])
            F.append(f"{eng[0]}, gamma_e = {r['gamma_e']:.3g} 1/s: period {_pm(r['period'], r['period_err'])} s "
                     f"({st}); mu = {_pm(r['mu'], r['mu_err'])}.")
    if drawn:
        ax.set_xlabel("1 / gamma_e [s]")
        ax.set_ylabel("blocking period [s]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        ax.set_title("tiny periodic cell: blocking period against 1/gamma_e (dotted: a + b/gamma_e)", fontsize=8)
        fig.tight_layout()
        out.append(_try(rec, _save, fig, figs / "period_vs_rate.png"))
    else:
        plt.close(fig)
    # mu(strain) per rate
    fig, axes = plt.subplots(len(rows), 1, figsize=(8, 1.6 * len(rows) + 0.6), squeeze=False, sharex=True)
    for ax, r in zip(axes[:, 0], sorted(rows, key=lambda r: (r["engine"], r["gamma_e"]))):
        ser = _series(r["runs"][0])
        if ser is not None and len(ser.get("strain", [])):
            sc = np.asarray(ser["stress_contact"], np.float64)
            with np.errstate(divide="ignore", invalid="ignore"):
                ax.plot(ser["strain"], -sc[:, 2] / sc[:, 1], lw=0.5, color=_COLOURS.get(r["engine"]))
        ax.set_ylabel("mu(t)", fontsize=7)
        ax.set_title(f"{r['engine']}, {r['label']}", fontsize=7)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("strain")
    fig.tight_layout()
    out.append(_try(rec, _save, fig, figs / "mu_series.png"))
    slow = sorted(rows, key=lambda r: r["gamma_e"])[:1]
    out.append(_try(rec, _maps_fig, slow, figs / "periodic_maps.png", "spatio-temporal maps at the slowest rate"))
    out.append(_try(rec, _distributions_fig, rows, figs / "periodic_distributions.png", "distributions over the steady frames"))
    return out, F


def _roughness(rows, figs, rec, transition: bool):
    F, out = [], []
    for r in rows:
        r["label"] = f"R = {r['R']:.3g}, k = {r['k']:.3g}"
    out.append(_try(rec, _vs_panels, rows, "R", ["gd_ratio", "mu", "z"], "k", figs / "rough_vs_R.png", "R = d_w / d",
                          "against the roughness ratio R, per spacing k", _LAB))
    out.append(_try(rec, _vs_panels, rows, "delta_w", ["gd_ratio", "mu", "z"], "k", figs / "rough_vs_delta.png",
                          "roughness angle delta_w [rad]", "against the roughness angle delta_w, per k", _LAB))
    for k, rs in sorted(_by(rows, "k").items()):
        out.append(_try(rec, _profiles_fig, rs, figs / f"rough_profiles_k{k[0]:.3g}.png", lambda r: f"R = {r['R']:.3g}",
                                 f"steady velocity profiles, k = {k[0]:.3g}" if not transition else
                                 f"velocity profiles over the window (strain {rows[0]['summary'].get('steady_from', 0):.2g} "
                                 f"to the end), k = {k[0]:.3g}"))
    eng = _first_engine(rows)
    crit = {}
    for (e, k), rs in sorted(_by(rows, "engine", "k").items()):
        h = hinge_fit([r["delta_w"] for r in rs], [r["gd_ratio"] for r in rs], [r["gd_ratio_err"] for r in rs])
        crit[f"{e} k={k:.3g}"] = h
        lo, hi = min(rs, key=lambda r: r["R"]), max(rs, key=lambda r: r["R"])
        F.append(f"{e}, k = {k:.3g}: gammadot*/gamma_e = {_pm(lo['gd_ratio'], lo['gd_ratio_err'])} at R = {lo['R']:.3g} "
                 f"(delta_w = {lo['delta_w']:.3g} rad) and {_pm(hi['gd_ratio'], hi['gd_ratio_err'])} at R = {hi['R']:.3g} "
                 f"(delta_w = {hi['delta_w']:.3g} rad); mu {_pm(lo['mu'], lo['mu_err'])} -> {_pm(hi['mu'], hi['mu_err'])}.")
        if h["status"] == "ok":
            F.append(f"{e}, k = {k:.3g}: critical roughness angle delta_c = {h['x_c']:.3g} rad "
                     f"(delta chi2 = 1 interval [{h['x_c_lo']:.3g}, {h['x_c_hi']:.3g}]; source: 0.73 rad).")
        else:
            F.append(f"{e}, k = {k:.3g}: critical roughness {h['status']}.")
    rec["critical_roughness"] = crit
    # collapse on delta_w (two spacings)
    ks = sorted({r["k"] for r in rows if r["engine"] == eng})
    if len(ks) >= 2:
        col = {}
        for xkey in ("R", "delta_w"):
            a = sorted((r for r in rows if r["engine"] == eng and r["k"] == ks[0]), key=lambda r: r[xkey])
            b = [r for r in rows if r["engine"] == eng and r["k"] == ks[1]]
            xa = np.array([r[xkey] for r in a])
            ya = np.array([r["gd_ratio"] for r in a])
            ea = np.array([r["gd_ratio_err"] for r in a])
            d2, n = 0.0, 0
            for r in b:
                x = r[xkey]
                if not (xa.min() <= x <= xa.max()) or not np.all(np.isfinite(ea)) or not math.isfinite(r["gd_ratio_err"]):
                    continue
                yi, ei = np.interp(x, xa, ya), np.interp(x, xa, ea)
                d2 += (r["gd_ratio"] - yi) ** 2 / (ei ** 2 + r["gd_ratio_err"] ** 2)
                n += 1
            col[xkey] = {"chi2": d2, "n": n}
        rec["collapse"] = col
        if col["R"]["n"] and col["delta_w"]["n"]:
            F.append(f"{eng}: gammadot*/gamma_e of k = {ks[1]:.3g} against the k = {ks[0]:.3g} curve: chi2/n = "
                     f"{col['delta_w']['chi2'] / col['delta_w']['n']:.2g} on delta_w ({col['delta_w']['n']} points) "
                     f"and {col['R']['chi2'] / col['R']['n']:.2g} on R ({col['R']['n']} points): "
                     + ("the curves collapse better on delta_w" if col["delta_w"]["chi2"] / col["delta_w"]["n"]
                        < col["R"]["chi2"] / col["R"]["n"] else "no better collapse on delta_w than on R"))
        else:
            F.append(f"{eng}: collapse on delta_w not tested: no k = {ks[1]:.3g} point inside the k = {ks[0]:.3g} "
                     "range with errors on both.")
    if not transition:
        out.append(_try(rec, _z_profiles_fig, rows, figs / "rough_z_profiles.png"))
        out.append(_try(rec, _vs_panels, rows, "delta_w", ["xi_z", "xi_v", "z_A"], "k", figs / "rough_xi.png",
                        "delta_w [rad]", "wall-perturbation lengths xi (z: cosh fit, v_x: sinh fit) and the z "
                        "amplitude A, against delta_w (absent where not identified)", _LAB))
        oks = [r for r in rows if math.isfinite(r["xi_z"])]
        F.append(f"xi_z identified in {len(oks)} of {len(rows)} points"
                 + (": " + "; ".join(f"{r['engine']} {r['label']}: {_pm(r['xi_z'] / r['d'], r['xi_z_err'] / r['d'])} d, "
                                     f"A = {_pm(r['z_A'], r['z_A_err'])}" for r in oks[:6]) if oks else
                    " (" + str(rows[0]["summary"].get("xi_z_status")) + " in the first point)") + ".")
    else:
        out.append(_try(rec, _transient_fig, rows, figs / "rough_transient.png"))
    out.append(_try(rec, _wall_orientation_fig, rows, figs / "rough_wall_orientation.png"))
    if not transition:
        out.append(_try(rec, _temperature_fig, rows, figs / "rough_temperature.png"))
        out.append(_try(rec, _correlation_fig, rows, figs / "rough_velocity_correlation.png"))
    return out, F


def _centred(p, d: float, key: str = "y") -> np.ndarray:
    """A profile's y grid as (y - y_c) / d (y_c the gap's centre, 0 when unknown)."""
    yc = _num(p["_attrs"].get("y_center")) if "_attrs" in p else math.nan
    return (np.asarray(p[key], np.float64) - (yc if math.isfinite(yc) else 0.0)) / d


def _temperature_fig(rows, png):
    """T_xx and T_yy (coarse-grained, about the local mean velocity) against y near the
    walls, in units of (gamma_e d)^2, one line per point of the first engine."""
    plt = _plt()
    eng = _first_engine(rows)
    rs = sorted((r for r in rows if r["engine"] == eng), key=lambda r: (r["k"], r["R"]))
    fig, axs = plt.subplots(1, 2, figsize=(9, 3.6), sharey=True)
    cmap = plt.get_cmap("viridis")
    drawn = False
    for i, r in enumerate(rs):
        p = _profiles(r["runs"][0])
        g = _num(r["summary"].get("gamma_dot_nominal"))
        if p is None or "T_xx" not in p or not math.isfinite(g) or g <= 0:
            continue
        y, scale = _centred(p, r["d"]), (g * r["d"]) ** 2
        for ax, key in zip(axs, ("T_xx", "T_yy")):
            ax.plot(np.asarray(p[key], np.float64) / scale, y, color=cmap(i / max(1, len(rs) - 1)), lw=0.9,
                    label=r["label"])
        drawn = True
    if not drawn:
        plt.close(fig)
        return None
    for ax, key in zip(axs, ("T_xx", "T_yy")):
        ax.set_xlabel(f"{key} / (gamma_e d)^2")
        ax.grid(alpha=0.3)
    axs[0].set_ylabel("(y - y_c) / d")
    axs[1].legend(fontsize=5)
    fig.suptitle(f"{eng}: velocity fluctuations near the walls (steady window)", fontsize=8)
    fig.tight_layout()
    return _save(fig, png)


def _correlation_fig(rows, png):
    """The correlation of the layers' v_x fluctuations (frame to frame) with the
    central layer's, against the layer's y: how far a fluctuation of the middle
    reaches, per point of the first engine (profiles' ``velocity_correlation``)."""
    plt = _plt()
    eng = _first_engine(rows)
    rs = sorted((r for r in rows if r["engine"] == eng), key=lambda r: (r["k"], r["R"]))
    fig, ax = plt.subplots(figsize=(6, 3.6))
    cmap = plt.get_cmap("viridis")
    drawn = False
    for i, r in enumerate(rs):
        p = _profiles(r["runs"][0])
        if p is None or "velocity_correlation" not in p or "layer_y" not in p:
            continue
        C = np.asarray(p["velocity_correlation"], np.float64)
        y = _centred(p, r["d"], "layer_y_mean" if "layer_y_mean" in p else "layer_y")
        if C.ndim != 2 or C.shape[0] != len(y) or not np.isfinite(C).any():
            continue
        c = int(np.nanargmin(np.abs(y)))
        ax.plot(y, C[c], ".-", ms=3, lw=0.7, color=cmap(i / max(1, len(rs) - 1)), label=r["label"])
        drawn = True
    return _finish(fig, ax, png, drawn, "(y - y_c) / d", "corr(dv_x(y), dv_x(y_c))",
                   f"{eng}: correlation of the layers' velocity fluctuations with the central layer's")


def _z_profiles_fig(rows, png):
    plt = _plt()
    eng = _first_engine(rows)
    rs = [r for r in rows if r["engine"] == eng]
    fig, ax = plt.subplots(figsize=(6, 4))
    cmap = plt.get_cmap("viridis")
    drawn = False
    for i, r in enumerate(sorted(rs, key=lambda r: (r["k"], r["R"]))):
        p = _profiles(r["runs"][0])
        if p is None or "layer_z" not in p:
            continue
        yc = _num(p["_attrs"].get("y_center")) if "_attrs" in p else math.nan
        d = r["d"]
        y = (np.asarray(p.get("layer_y_mean", p["layer_y"]), np.float64) - (yc if math.isfinite(yc) else 0)) / d
        c = cmap(i / max(1, len(rs) - 1))
        ax.errorbar(y, p["layer_z"], yerr=np.nan_to_num(p.get("layer_z_err", np.zeros_like(y))), fmt=".",
                    color=c, ms=3, lw=0.6, label=r["label"])
        zf = r["summary"].get("z_profile_fit") or {}
        zs, A, xi = _num(zf.get("z_star")), _num(zf.get("A")), _num(zf.get("xi"))
        if all(math.isfinite(v) for v in (zs, A, xi)):
            ys = np.linspace(y.min(), y.max(), 100)
            ax.plot(ys, zs - 2 * A * (np.cosh(ys * d / xi) - 1), "-", color=c, lw=1)
        drawn = True
    return _finish(fig, ax, png, drawn, "(y - y_c) / d", "z (layer bins)",
                   f"{eng}: coordination profiles with cosh fits (lines where xi was identified)")


def _transient_fig(rows, png):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 3.6))
    drawn = False
    for i, r in enumerate(rows):
        p = _profiles(r["runs"][0])
        g = _num(r["summary"].get("gamma_dot_measured")) or _num(r["summary"].get("gamma_dot_nominal"))
        if p is None or "frame_gamma_dot_center" not in p or not math.isfinite(g):
            continue
        ax.plot(p["frame_strain"], np.asarray(p["frame_gamma_dot_center"]) / g, lw=0.7,
                color=_COLOURS.get(r["engine"]), alpha=0.4 + 0.6 * i / max(1, len(rows) - 1),
                label=f"{r['engine']} {r['label']}")
        drawn = True
    if not drawn:
        plt.close(fig)
        return None
    ax.set_xlabel("strain from rest")
    ax.set_ylabel("gammadot* / gamma_e per frame")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=5, ncol=2)
    ax.set_title("the transient: central shear rate over strain, per roughness", fontsize=8)
    fig.tight_layout()
    return _save(fig, png)


def _wall_orientation_fig(rows, png):
    plt = _plt()
    eng = _first_engine(rows)
    rs = sorted((r for r in rows if r["engine"] == eng), key=lambda r: (r["k"], r["R"]))
    fig, ax = plt.subplots(figsize=(6, 3.6))
    drawn = False
    bins = np.linspace(0, 180, 19)
    for r in rs:
        p = _profiles(r["runs"][0])
        if p is None or "wall_fabric_bottom" not in p:
            continue
        G = np.vstack([np.asarray(p["wall_fabric_bottom"], np.float64), np.asarray(p["wall_fabric_top"], np.float64)])
        ok = np.isfinite(G).all(axis=1) & (np.abs(G).sum(axis=1) > 0)
        if not ok.any():
            continue
        th = np.degrees(0.5 * np.arctan2(2 * G[ok, 1], G[ok, 0] - G[ok, 2]) % np.pi)
        ax.hist(th, bins=bins, histtype="step", density=True, label=r["label"])
        drawn = True
    return _finish(fig, ax, png, drawn, "major direction of the wall disk's contact fabric [deg from +x]",
                   "density", f"{eng}: wall-disk contact orientations (both walls)")


def _rheology(rows, figs, rec, what: str):
    from .curves import fit_curve
    F, out = [], []
    runs_by_engine: dict[str, list[dict]] = {}
    for r in rows:
        r["label"] = (f"I_e = {_num(r['summary'].get('I_nominal')):.3g}" if what == "rate"
                      else f"Sigma = {r['pressure']:.3g} Pa")
        for d in r["runs"]:
            s = _read(Path(d) / "summary.json")
            if s is not None:
                runs_by_engine.setdefault(r["engine"], []).append(s)
    out.append(_try(rec, _fig_curves, runs_by_engine, figs / "curves.png"))
    fits = {}
    for eng, ss in runs_by_engine.items():
        I = [_num(s.get("I_center")) for s in ss]
        sI = [_num(s.get("I_center_err")) for s in ss]
        for q in ("mu", "phi", "z"):
            f = fit_curve(I, [_num(s.get(q)) for s in ss], sI, [_num(s.get(q + "_err")) for s in ss])
            fits[f"{eng} {q}"] = f.to_dict()
            if f.success and np.all(np.isfinite(f.beta)):
                e = np.sqrt(np.diag(f.cov))
                F.append(f"{eng}: {q}(I*) = {_pm(f.beta[0], e[0], 4)} + ({_pm(f.beta[1], e[1])}) I* "
                         f"(ODR, {f.n} points, chi2 {f.chi2:.2g} on {f.dof} dof).")
            else:
                F.append(f"{eng}: {q}(I*) not fitted ({f.reason or 'ODR failed'}).")
    rec["curve_fits"] = fits
    for eng, rs in sorted(_by(rows, "engine").items()):
        rs = sorted(rs, key=lambda r: _num(r["I_center"]))
        F.append(f"{eng[0]}: I* from {_pm(rs[0]['I_center'], rs[0]['I_center_err'])} ({rs[0]['label']}) to "
                 f"{_pm(rs[-1]['I_center'], rs[-1]['I_center_err'])} ({rs[-1]['label']}); gammadot*/gamma_e "
                 f"{_pm(rs[0]['gd_ratio'], rs[0]['gd_ratio_err'])} -> {_pm(rs[-1]['gd_ratio'], rs[-1]['gd_ratio_err'])}.")
    out.append(_try(rec, _profiles_fig, rows, figs / "profiles_normalised.png", lambda r: r["label"],
                             "velocity profiles, normalised: v_x / v_wall against (y - y_c) / h", y_over_h=True))
    out.append(_try(rec, _vs_panels, rows, "I_center", ["xi_z", "xi_v"], None, figs / "xi_vs_I.png", "I*",
                          "wall-perturbation lengths against I* (NaN where not identified)"))
    oks = [r for r in rows if math.isfinite(r["xi_v"])]
    F.append(f"xi_v identified in {len(oks)} of {len(rows)} points"
             + ("" if oks else f" ({rows[0]['summary'].get('xi_v_status')} in the first)") + ".")
    v, fv = _try(rec, _viscosity_fig, rows, figs / "viscosity_vs_z.png") or (None, [])
    out.append(v)
    rec["viscosity_fits"] = fv
    okv = [f for f in fv if f.get("status") == "ok"]
    if okv:
        F.append("local viscosity eta(z) = eta* (z_0 - z*) / (z_0 - z): z_0 = "
                 + ", ".join(f"{f['z0']:.3g} +- {f['z0_err']:.2g} ({f['label']})" for f in okv[:4])
                 + " (fit errors are lower bounds: the profile points are correlated).")
    else:
        F.append(f"local viscosity against z: z_0 identified in none of {len(fv)} fitted points "
                 "(eta nearly flat in z over the central band, or too few profile points).")
    return out, F


def _viscosity_fig(rows, png):
    from .fits import fit, local_viscosity
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    fits = []
    drawn = False
    for r in rows:
        p = _profiles(r["runs"][0])
        if p is None or "strain_rate" not in p:
            continue
        y = np.asarray(p["y"], np.float64)
        yc = _num(p["_attrs"].get("y_center"))
        h = r["h_d"] * r["d"]
        if not (math.isfinite(yc) and math.isfinite(h)):
            continue
        sel = np.abs(y - yc) < 0.5 * h - 2 * r["d"]
        gd = np.abs(np.asarray(p["strain_rate"], np.float64))[sel]
        eta = np.abs(np.asarray(p["sigma_xy"], np.float64))[sel] / np.where(gd > 0, gd, np.nan)
        z = np.asarray(p["z"], np.float64)[sel]
        ok = np.isfinite(eta) & np.isfinite(z) & (eta > 0)
        if ok.sum() < 4:
            continue
        ax.semilogy(z[ok], eta[ok], ".", ms=3, color=_COLOURS.get(r["engine"]), alpha=0.6)
        drawn = True
        zs = _num(r["z"])
        if not math.isfinite(zs):
            continue
        f = fit(lambda zz, es, z0: local_viscosity(zz, es, z0, zs), z[ok], eta[ok],
                (float(np.median(eta[ok])), zs + 0.5), ("eta_star", "z0"))
        z0, z0e = float(f.params[1]), float(f.error("z0"))
        if np.all(np.isfinite(f.params)) and math.isfinite(z0e) and z0 > zs and z0e < 0.5 * (z0 - zs):
            fits.append({"label": f"{r['engine']} {r['label']}", "eta_star": float(f.params[0]),
                         "z0": z0, "z0_err": z0e, "status": "ok"})
        else:  # eta flat in z (z0 -> infinity) or the fit failed: z_0 not identified
            fits.append({"label": f"{r['engine']} {r['label']}", "z0": z0, "z0_err": z0e,
                         "status": "not identified (z_0 undetermined: eta nearly flat in z, or no fit)"})
    if not drawn:
        plt.close(fig)
        return None, fits
    ax.set_xlabel("z (coarse-grained)")
    ax.set_ylabel("|sigma_xy| / gammadot [Pa s]")
    ax.grid(alpha=0.3)
    ax.set_title("local viscosity against coordination (> 2 d from the walls)", fontsize=8)
    fig.tight_layout()
    return _save(fig, png), fits


def _thickness(rows, figs, rec):
    F, out = [], []
    for r in rows:
        r["label"] = f"h = {r['h_d']:.3g} d"
        r["dh"] = 1.0 / r["h_d"] if r["h_d"] else math.nan
    out.append(_try(rec, _vs_panels, rows, "h_d", ["gd_ratio", "mu", "phi", "z"], None, figs / "thickness_vs_h.png", "h / d",
                          "against the gap: gammadot*/gamma_e, mu, phi, z", _LAB))
    out.append(_try(rec, _profiles_fig, rows, figs / "thickness_profiles.png", lambda r: r["label"],
                             "velocity profiles normalised: v_x / v_wall against (y - y_c) / h", y_over_h=True))
    for eng, rs in sorted(_by(rows, "engine").items()):
        rs = sorted(rs, key=lambda r: _num(r["h_d"]))
        F.append(f"{eng[0]}: gammadot*/gamma_e = {_pm(rs[0]['gd_ratio'], rs[0]['gd_ratio_err'])} at h = "
                 f"{rs[0]['h_d']:.3g} d and {_pm(rs[-1]['gd_ratio'], rs[-1]['gd_ratio_err'])} at h = {rs[-1]['h_d']:.3g} d.")
        f = _line_fit([r["dh"] for r in rs], [r["gd_ratio"] for r in rs], [r["gd_ratio_err"] for r in rs])
        rec.setdefault("ratio_vs_inverse_h", {})[eng[0]] = f
        if f["status"] == "ok":
            F.append(f"{eng[0]}: gammadot*/gamma_e = r_inf + s d/h with r_inf = {_pm(f['c0'], f['c0_err'])}, "
                     f"s = {_pm(f['c1'], f['c1_err'])} (chi2 {f['chi2']:.2g} on {f['dof']} dof).")
        else:
            F.append(f"{eng[0]}: gammadot*/gamma_e against d/h {f['status']}.")
    ra = rec.get("readjust") or {}
    if ra.get("points"):
        fac = [p["factor"] for p in ra["points"]]
        F.append(f"wall speed readjusted after the transient (pilot of {ra['pilot_strain']:.3g} strain): "
                 f"h1/h0 = {min(fac):.4f} ... {max(fac):.4f}.")
        ach = []
        for r in rows:
            tgt = next((p["gamma_e"] for p in ra["points"]
                        if all(r["settings"].get(k) == v for k, v in p["settings"].items())), math.nan)
            g = _num(r["gamma_dot_measured"])
            if math.isfinite(tgt) and math.isfinite(g):
                ach.append(g / tgt)
                r["rate_achieved"] = g / tgt
        if ach:
            F.append(f"achieved 2 v / <h> over the target gamma_e: {np.mean(ach):.4f} (range {min(ach):.4f} ... "
                     f"{max(ach):.4f}, {len(ach)} runs; 1 = exactly readjusted; without the readjustment "
                     f"about h0/h1 = {1 / max(fac):.4f} ... {1 / min(fac):.4f}).")
    return out, F


_ANALYSES: dict[str, Callable] = {
    "thin_films": _thin_films,
    "tiny_periodic": _tiny_periodic,
    "roughness_transition": lambda rows, figs, rec: _roughness(rows, figs, rec, transition=True),
    "roughness_sweep": lambda rows, figs, rec: _roughness(rows, figs, rec, transition=False),
    "shear_rate_sweep": lambda rows, figs, rec: _rheology(rows, figs, rec, "rate"),
    "pressure_sweep": lambda rows, figs, rec: _rheology(rows, figs, rec, "pressure"),
    "thickness": _thickness,
}


# --------------------------------------------------------------------------
# the comparison and the page
# --------------------------------------------------------------------------

def _comparison(runs_dir: Path, out: Path, command: str) -> tuple[dict | None, list[str]]:
    """judge + write_report into out/compare where two engines ran on one sample; findings lines."""
    from .judge import CompareInputError, judge, load_runs, pair_runs
    from .verdict import load_tolerances
    try:
        pairs = pair_runs(load_runs([runs_dir]), strict=False)
    except CompareInputError as e:
        return None, [f"no comparison: {e}"]
    rep = judge(pairs, load_tolerances())
    page = write_report(rep, out / "compare", command=command)
    lines = [f"comparison verdict: {rep['verdict']} (report {page.relative_to(out)})"]
    label_of = {}
    for lab, r in rep["runs"].items():
        label_of[lab] = Path(r["path"]).parent.name
    for eng, rows in _by(rep["table"], "engines").items():
        parts = []
        for st in ("pass", "fail", "inconclusive"):
            qs = [r for r in rows if r["status"] == st]
            if not qs:
                continue
            if st == "inconclusive":
                parts.append("inconclusive: " + ", ".join(r["quantity"] for r in qs))
            else:
                parts.append(f"{st}: " + ", ".join(
                    f"{r['quantity']} (difference {_num(r['worst'].get('diff')):.3g}, {_ci(r['worst'].get('ci'))}, "
                    f"margin +-{_num(r['margin']):.3g}, {r['points']} points)" for r in qs))
        lines.append(f"{eng[0]}: " + "; ".join(parts) + ".")
    for p in rep["points"]:  # where they disagree, say so point by point
        where = label_of.get(p["labels"][0][0], "?")
        for q, d in p["quantities"].items():
            m = d["method"]
            if m["status"] == "fail":
                s0 = d["samples"][0]
                lines.append(f"disagreement at {where} ({p['engines']}): {q} = {_pm(_num(s0['a']), _num(s0['a_err']))} "
                             f"vs {_pm(_num(s0['b']), _num(s0['b_err']))}, difference {_num(m['diff']):.3g}, "
                             f"{_ci(m['ci'])} outside +-{_num(m['margin']):.3g}")
    return rep, lines


def _ci(c) -> str:
    lo, hi = (_num(x) for x in (c or [None, None]))
    return f"CI90 [{lo:.3g}, {hi:.3g}]" if math.isfinite(lo) and math.isfinite(hi) else "no interval (no honest error)"


def _cost_lines(runs: list[dict]) -> list[str]:
    out = []
    for eng, rs in sorted(_by(runs, "engine").items()):
        wall = [_num(r["wall_s"]) for r in rs]
        shear = [_num(r["summary"].get("wall_time_s")) for r in rs]
        comp = [_num(r["summary"].get("compression_time_s")) for r in rs]
        out.append(f"cost, {eng[0]}: {len(rs)} runs, {np.nansum(wall) / 60:.1f} core-min in all "
                   f"(shear {np.nansum(shear) / 60:.1f}, compression {np.nansum(comp) / 60:.1f}).")
    return out


def _rows_html(rows) -> str:
    keys = ("mu", "phi", "z", "I_center", "gd_ratio", "h_d")
    head = "".join(f"<th>{html.escape(_LAB.get(k, k))}</th>" for k in keys)
    out = [f"<tr><th>engine</th><th>point</th><th>replicas</th><th>steady</th>{head}</tr>"]
    for r in rows:
        cells = "".join(f"<td>{html.escape(_pm(r[k], r[k + '_err'], 4))}</td>" for k in keys)
        out.append(f"<tr><td>{r['engine']}</td><td>{html.escape(r['point'])}</td><td>{r['replicas']}</td>"
                   f"<td>{'yes' if r['steady'] else 'no'}</td>{cells}</tr>")
    return "<table id='points'>" + "".join(out) + "</table>"


def write_study_report(info: dict[str, Any], runs_dir: Path, out: Path) -> dict[str, Any]:
    """Figures, findings and the page of one study; returns the record's analysis part.

    Args:
        info (dict): the study's facts from :func:`xval.study.run_study` (``study``, ``title``,
            ``scale``, ``engines_why``, ``precision``, ``readjust``, ``command``, ...).
        runs_dir (Path): the study's sweep directory.
        out (Path): the study directory (``figures/``, ``study.html``, ``compare/``).

    Returns:
        dict: ``points`` (per engine and point), ``findings`` (sentences), ``figures``,
        ``figure_errors``, ``comparison`` (verdict table or None), analysis details
        (fits, critical roughness, blocking periods, ...), ``page``.
    """
    out = Path(out)
    figs = out / "figures"
    figs.mkdir(parents=True, exist_ok=True)
    runs = collect_runs(runs_dir)
    rows = _add_geometry(point_table(runs, _KEYS))
    for r in rows:
        r["d"] = _num(runs[0]["summary"].get("d_nominal")) if runs else math.nan
        sm = [x for x in runs if x["dir"] == r["runs"][0]]
        r["summary"] = sm[0]["summary"] if sm else {}
    fig_errors: list[str] = []
    rec: dict[str, Any] = {"readjust": info.get("readjust"), "figure_errors": fig_errors}
    findings: list[str] = []
    paths: list[Path] = []
    if not rows:
        findings.append("no completed run: nothing to analyse.")
    else:
        try:
            p, F = _ANALYSES[info["study"]](rows, figs, rec)
            paths += [x for x in p if x]
            findings += F
        except Exception as e:  # noqa: BLE001 - the record says what failed; the tests require none
            fig_errors.append(f"{info['study']} analysis: {type(e).__name__}: {e}")
        n_ns = sum(not r["steady"] for r in rows)
        if n_ns:
            findings.append(f"{n_ns} of {len(rows)} points have no steady window (their averages are NaN).")
    engines = sorted({r["engine"] for r in runs})
    comp, clines = (None, [])
    if len(engines) >= 2:
        try:
            comp, clines = _comparison(runs_dir, out, info.get("command", ""))
        except Exception as e:  # noqa: BLE001
            fig_errors.append(f"comparison: {type(e).__name__}: {e}")
    else:
        clines = [f"no comparison: only {', '.join(engines) or 'no engine'} ran at this scale ({info.get('engines_why')})."]
    findings += clines
    findings += _cost_lines(runs)
    rec.update({"findings": findings, "figures": [str(p.relative_to(out)) for p in paths],
                "figure_errors": fig_errors,
                "points": [{k: v for k, v in r.items() if k not in ("scene", "summary")} for r in rows],
                "comparison": None if comp is None else {"verdict": comp["verdict"], "table": comp["table"],
                                                          "report": "compare/report.html"}})
    page = _page(info, rec, paths, rows, out)
    rec["page"] = str(page)
    return rec


def _page(info, rec, paths, rows, out: Path) -> Path:
    figs = "".join(_img(p, p.stem.replace("_", " ")) for p in paths)
    fl = "".join(f"<li>{html.escape(f)}</li>" for f in rec["findings"])
    errs = "".join(f"<li>{html.escape(e)}</li>" for e in rec["figure_errors"]) or "<li>none</li>"
    ra = ""
    if info.get("readjust"):
        rr = info["readjust"]
        ra = ("<h2>Wall-speed readjustment</h2><table><tr><th>point</th><th>gamma_e</th><th>h1/h0</th>"
              "<th>readjusted gamma_e</th></tr>" + "".join(
                  f"<tr><td>{html.escape(json.dumps(p['settings']))}</td><td>{p['gamma_e']:.4g}</td>"
                  f"<td>{p['factor']:.5f}</td><td>{p['gamma_e_readjusted']:.5g}</td></tr>" for p in rr["points"])
              + "</table><p>What an engine must do for the one-run protocol: "
              + html.escape(info.get("engine_readjust_needed") or "") + "</p>")
    comp = ""
    if rec.get("comparison"):
        comp = (f"<p>Comparison verdict: <b>{rec['comparison']['verdict']}</b> &mdash; "
                f"<a href='compare/report.html'>the full comparison report</a>.</p>")
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>xval study {html.escape(info['study'])} ({info['scale']})</title>
<style>body{{font-family:sans-serif;max-width:1200px;margin:1em auto;padding:0 1em}}
table{{border-collapse:collapse;margin:0.5em 0}}td,th{{border:1px solid #999;padding:3px 6px;font-size:12px}}
th{{background:#eee}}img{{max-width:100%}}</style></head><body>
<h1>Study {html.escape(info['study'])} &mdash; scale {html.escape(info['scale'])}</h1>
<p>{html.escape(info['title'])}. Varies: {html.escape(info['varies'])}.</p>
<p><b>Engines:</b> {html.escape(', '.join(info['engines']))} &mdash; {html.escape(info['engines_why'])}.</p>
<p><b>What this scale costs in precision:</b> {html.escape(info['precision'])}.</p>
<h2>Findings</h2><ul id="findings">{fl}</ul>
{comp}
<h2>Figures</h2>{figs}
<h2>Points</h2>{_rows_html(rows)}
{ra}
<h2>Figure errors</h2><ul id="figure-errors">{errs}</ul>
<p>Command: <code>{html.escape(info.get('command', ''))}</code>; sweep file <code>{html.escape(info['sweep_file'])}</code>.</p>
</body></html>
"""
    atomic_write_text(out / "study.html", page)
    return out / "study.html"
