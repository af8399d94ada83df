"""What the two roughness studies (``roughness_sweep``, ``roughness_transition``) share:
gammadot*/gamma_e, mu and z against the wall roughness, the critical roughness angle,
the collapse of two wall spacings on the roughness angle, and the wall disks' contact
orientations.

* **Critical roughness**: the breakpoint delta_c of the hinge
  ``r = a + b min(delta_w - delta_c, 0)`` fitted by weighted least squares to
  gammadot*/gamma_e against delta_w (grid over delta_c, errors from
  delta chi2 = 1); "not identified" when the best breakpoint is an end point
  (:func:`hinge_fit`).
* **Collapse**: the k = k_2 points against the k = k_1 curve (interpolated, both
  errors combined), chi2 per point on delta_w and on R: the smaller one says which
  variable the curves collapse on.
* **Wall-contact orientation**: per wall disk, the major principal direction of
  its window-mean fabric ``G = z <n (x) n>`` (``/profiles/wall_fabric_*``).
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..html import pm
from ..plotting import finish, pyplot
from .common import LABELS, by, first_engine, run_profiles, try_figure
from .figures import profiles_fig, vs_panels

__all__ = ["hinge_fit", "analyse_common", "critical_roughness", "collapse", "wall_orientation_fig"]


def hinge_fit(x, y, e) -> dict[str, Any]:
    """Breakpoint of ``y = a + b min(x - x_c, 0)`` by weighted least squares (module docstring).

    Returns:
        dict: ``x_c`` and its delta chi2 = 1 interval ``x_c_lo``, ``x_c_hi``; the plateau
        ``a`` and the slope ``b`` below x_c with errors (conditional on x_c); ``chi2``,
        ``dof``; ``status`` "ok" or "not identified: ..." (fewer than 4 points with errors,
        or the breakpoint at an end of the range).
    """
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
    # the plateau a and the slope b at the best breakpoint (errors conditional on x_c,
    # scaled by chi2/dof when it exceeds 1)
    A = np.column_stack([np.ones_like(x), np.minimum(x - grid[i], 0.0)]) * np.sqrt(w)[:, None]
    c, *_ = np.linalg.lstsq(A, y * np.sqrt(w), rcond=None)
    dof = int(len(x) - 3)
    try:
        cov = np.linalg.inv(A.T @ A) * (max(1.0, chi[i] / dof) if dof > 0 else 1.0)
    except np.linalg.LinAlgError:
        cov = np.full((2, 2), np.nan)
    res = {"x_c": float(grid[i]), "x_c_lo": float(inside.min()), "x_c_hi": float(inside.max()),
           "a": float(c[0]), "a_err": float(math.sqrt(cov[0, 0])), "b": float(c[1]),
           "b_err": float(math.sqrt(cov[1, 1])), "chi2": float(chi[i]), "dof": dof}
    if i in (0, len(grid) - 1) or inside.min() <= grid[0] or inside.max() >= grid[-1]:
        res["status"] = "not identified: the breakpoint is not inside the range (within delta chi2 = 1)"
    else:
        res["status"] = "ok"
    return res


def analyse_common(rows, figs, rec, profile_title):
    """The shared figures and findings (module docstring); ``profile_title(k)`` titles the
    velocity-profile figure of spacing k. Returns (figures, findings)."""
    F, out = [], []
    for r in rows:
        r["label"] = f"R = {r['R']:.3g}, k = {r['k']:.3g}"
    out.append(try_figure(rec, vs_panels, rows, "R", ["gd_ratio", "mu", "z"], "k", figs / "rough_vs_R.png",
                          "R = d_w / d", "against the roughness ratio R, per spacing k", LABELS))
    out.append(try_figure(rec, vs_panels, rows, "delta_w", ["gd_ratio", "mu", "z"], "k", figs / "rough_vs_delta.png",
                          "roughness angle delta_w [rad]", "against the roughness angle delta_w, per k", LABELS))
    for k, rs in sorted(by(rows, "k").items()):
        out.append(try_figure(rec, profiles_fig, rs, figs / f"rough_profiles_k{k[0]:.3g}.png",
                              lambda r: f"R = {r['R']:.3g}", profile_title(k[0])))
    eng = first_engine(rows)
    F += critical_roughness(rows, rec)
    F += collapse(rows, rec, eng)
    return out, F


def critical_roughness(rows, rec) -> list[str]:
    """Per engine and spacing k: gammadot*/gamma_e at the smoothest and roughest walls and
    the critical roughness angle (:func:`hinge_fit` on gammadot*/gamma_e against delta_w);
    the fits go to ``rec["critical_roughness"]``, the findings are returned."""
    F, crit = [], {}
    for (e, k), rs in sorted(by(rows, "engine", "k").items()):
        h = hinge_fit([r["delta_w"] for r in rs], [r["gd_ratio"] for r in rs], [r["gd_ratio_err"] for r in rs])
        crit[f"{e} k={k:.3g}"] = h
        lo, hi = min(rs, key=lambda r: r["R"]), max(rs, key=lambda r: r["R"])
        F.append(f"{e}, k = {k:.3g}: gammadot*/gamma_e = {pm(lo['gd_ratio'], lo['gd_ratio_err'])} at R = {lo['R']:.3g} "
                 f"(delta_w = {lo['delta_w']:.3g} rad) and {pm(hi['gd_ratio'], hi['gd_ratio_err'])} at R = {hi['R']:.3g} "
                 f"(delta_w = {hi['delta_w']:.3g} rad); mu {pm(lo['mu'], lo['mu_err'])} -> {pm(hi['mu'], hi['mu_err'])}.")
        if h["status"] == "ok":
            F.append(f"{e}, k = {k:.3g}: critical roughness angle delta_c = {h['x_c']:.3g} rad "
                     f"(delta chi2 = 1 interval [{h['x_c_lo']:.3g}, {h['x_c_hi']:.3g}]; source: 0.73 rad).")
        else:
            F.append(f"{e}, k = {k:.3g}: critical roughness {h['status']}.")
    rec["critical_roughness"] = crit
    return F


def collapse(rows, rec, eng) -> list[str]:
    """The k = k_2 points of ``eng`` against its k = k_1 curve, on R and on delta_w (module
    docstring); ``rec["collapse"]``, the findings returned."""
    F = []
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
    return F


def wall_orientation_fig(rows, png):
    """Histogram of the wall disks' contact-fabric directions (module docstring), per point
    of the first engine."""
    plt = pyplot()
    eng = first_engine(rows)
    rs = sorted((r for r in rows if r["engine"] == eng), key=lambda r: (r["k"], r["R"]))
    fig, ax = plt.subplots(figsize=(6, 3.6))
    drawn = False
    bins = np.linspace(0, 180, 19)
    for r in rs:
        p = run_profiles(r["runs"][0])
        if p is None or "wall_fabric_bottom" not in p:
            continue
        G = np.vstack([np.asarray(p["wall_fabric_bottom"], np.float64), np.asarray(p["wall_fabric_top"], np.float64)])
        ok = np.isfinite(G).all(axis=1) & (np.abs(G).sum(axis=1) > 0)
        if not ok.any():
            continue
        th = np.degrees(0.5 * np.arctan2(2 * G[ok, 1], G[ok, 0] - G[ok, 2]) % np.pi)
        ax.hist(th, bins=bins, histtype="step", density=True, label=r["label"])
        drawn = True
    return finish(fig, ax, png, drawn, "major direction of the wall disk's contact fabric [deg from +x]",
                  "density", f"{eng}: wall-disk contact orientations (both walls)")
