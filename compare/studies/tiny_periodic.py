"""Study ``tiny_periodic``: the tiny periodic cell's blocking events against the shear rate.

* **Blocking period**: mean time between successive upward crossings of the mean by
  the contact-stress series mu(t) = -sigma_xy / sigma_yy, exponentially filtered
  with tau = 0.05 / gamma_e (docs/spec/method.md §5's filter); error = std of the
  intervals / sqrt(count); at least 3 intervals (:func:`blocking_period`).

Findings: per engine the fit T = a + b / gamma_e (b: strain per event; proportional
to 1/gamma_e when a is within 2 errors of 0), and each rate's period and mu.
Figures: period against 1/gamma_e, mu(t) per rate, maps at the slowest rate,
distributions over the steady frames.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..html import num, pm
from ..plotting import COLOURS, errorbar, pyplot, save
from .common import by, line_fit, run_series, try_figure
from .figures import distributions_fig, maps_fig

NAME = "tiny_periodic"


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


def analyse(rows, figs, rec):
    """Figures (paths or None) and findings of the study (module docstring)."""
    F, out = [], []
    per = []
    for r in rows:
        g = num(r["settings"].get("loading.shear_rate")) or num(r["summary"].get("gamma_dot_nominal"))
        ser = run_series(r["runs"][0])
        sf = num(r["summary"].get("steady_from"))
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
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5, 3.6))
    drawn = False
    for eng, rs in by(rows, "engine").items():
        x = np.array([1.0 / r["gamma_e"] for r in rs])
        y = np.array([r["period"] for r in rs])
        e = np.array([r["period_err"] for r in rs])
        if np.isfinite(y).any():
            errorbar(ax, x, y, e, color=COLOURS.get(eng[0]), label=eng[0])
            drawn = True
        f = line_fit(x, y, e)
        rec.setdefault("period_fit", {})[eng[0]] = f
        if f["status"] == "ok":
            xs = np.linspace(0, x.max() * 1.05, 20)
            ax.plot(xs, f["c0"] + f["c1"] * xs, ":", color=COLOURS.get(eng[0]))
            F.append(f"{eng[0]}: blocking period T = a + b / gamma_e with b = {pm(f['c1'], f['c1_err'])} "
                     f"(strain per event) and a = {pm(f['c0'], f['c0_err'])} s (chi2 {f['chi2']:.2g} on "
                     f"{f['dof']} dof): " + ("proportional to 1/gamma_e within errors"
                                             if abs(f["c0"]) <= 2 * f["c0_err"] else "not proportional to 1/gamma_e"))
        else:
            F.append(f"{eng[0]}: blocking period against 1/gamma_e {f['status']}.")
        for r in sorted(rs, key=lambda r: r["gamma_e"]):
            st = next(p["status"] for p in per if p["engine"] == eng[0] and p["gamma_e"] == r["gamma_e"])
            F.append(f"{eng[0]}, gamma_e = {r['gamma_e']:.3g} 1/s: period {pm(r['period'], r['period_err'])} s "
                     f"({st}); mu = {pm(r['mu'], r['mu_err'])}.")
    if drawn:
        ax.set_xlabel("1 / gamma_e [s]")
        ax.set_ylabel("blocking period [s]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        ax.set_title("tiny periodic cell: blocking period against 1/gamma_e (dotted: a + b/gamma_e)", fontsize=8)
        fig.tight_layout()
        out.append(try_figure(rec, save, fig, figs / "period_vs_rate.png"))
    else:
        plt.close(fig)
    # mu(strain) per rate
    fig, axes = plt.subplots(len(rows), 1, figsize=(8, 1.6 * len(rows) + 0.6), squeeze=False, sharex=True)
    for ax, r in zip(axes[:, 0], sorted(rows, key=lambda r: (r["engine"], r["gamma_e"]))):
        ser = run_series(r["runs"][0])
        if ser is not None and len(ser.get("strain", [])):
            sc = np.asarray(ser["stress_contact"], np.float64)
            with np.errstate(divide="ignore", invalid="ignore"):
                ax.plot(ser["strain"], -sc[:, 2] / sc[:, 1], lw=0.5, color=COLOURS.get(r["engine"]))
        ax.set_ylabel("mu(t)", fontsize=7)
        ax.set_title(f"{r['engine']}, {r['label']}", fontsize=7)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("strain")
    fig.tight_layout()
    out.append(try_figure(rec, save, fig, figs / "mu_series.png"))
    slow = sorted(rows, key=lambda r: r["gamma_e"])[:1]
    out.append(try_figure(rec, maps_fig, slow, figs / "periodic_maps.png", "spatio-temporal maps at the slowest rate"))
    out.append(try_figure(rec, distributions_fig, rows, figs / "periodic_distributions.png",
                          "distributions over the steady frames"))
    return out, F
