"""What the two rheology studies (``shear_rate_sweep``, ``pressure_sweep``) share: the
constitutive curves mu(I*), phi(I*), z(I*) per engine, normalised velocity profiles,
the wall-perturbation lengths against I*, and the local viscosity against z.

* **Curves**: ``c0 + c1 I*`` by orthogonal distance regression below I* = 0.05
  (:func:`compare.curves.fit_curve`), one fit per engine and quantity over every run.
* **Local viscosity**: ``eta(y) = |sigma_xy(y)| / strain_rate(y)`` of the
  coarse-grained steady profiles, more than 2 d from the wall rows, fitted with
  ``eta* (z_0 - z*) / (z_0 - z)`` (docs/spec/method.md §6), z* the central z; the
  profile points are correlated, so the fit's errors are lower bounds; z_0 is
  "not identified" when it is not above z* by more than twice its error
  (eta nearly flat in z).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..html import num, pm
from ..plotting import COLOURS, pyplot, save
from ..report import _fig_curves
from .common import by, read_json, run_profiles, try_figure
from .figures import profiles_fig, vs_panels

__all__ = ["analyse_rheology", "curve_findings", "viscosity_fig"]


def analyse_rheology(rows, figs, rec, label_of):
    """The shared figures and findings (module docstring); ``label_of(row)`` names a point.
    Returns (figures, findings)."""
    F, out = [], []
    runs_by_engine: dict[str, list[dict]] = {}
    for r in rows:
        r["label"] = label_of(r)
        for d in r["runs"]:
            s = read_json(Path(d) / "summary.json")
            if s is not None:
                runs_by_engine.setdefault(r["engine"], []).append(s)
    out.append(try_figure(rec, _fig_curves, runs_by_engine, figs / "curves.png"))
    F += curve_findings(runs_by_engine, rec)
    for eng, rs in sorted(by(rows, "engine").items()):
        rs = sorted(rs, key=lambda r: num(r["I_center"]))
        F.append(f"{eng[0]}: I* from {pm(rs[0]['I_center'], rs[0]['I_center_err'])} ({rs[0]['label']}) to "
                 f"{pm(rs[-1]['I_center'], rs[-1]['I_center_err'])} ({rs[-1]['label']}); gammadot*/gamma_e "
                 f"{pm(rs[0]['gd_ratio'], rs[0]['gd_ratio_err'])} -> {pm(rs[-1]['gd_ratio'], rs[-1]['gd_ratio_err'])}.")
    out.append(try_figure(rec, profiles_fig, rows, figs / "profiles_normalised.png", lambda r: r["label"],
                          "velocity profiles, normalised: v_x / v_wall against (y - y_c) / h", y_over_h=True))
    out.append(try_figure(rec, vs_panels, rows, "I_center", ["xi_z", "xi_v"], None, figs / "xi_vs_I.png", "I*",
                          "wall-perturbation lengths against I* (NaN where not identified)"))
    oks = [r for r in rows if math.isfinite(r["xi_v"])]
    F.append(f"xi_v identified in {len(oks)} of {len(rows)} points"
             + ("" if oks else f" ({rows[0]['summary'].get('xi_v_status')} in the first)") + ".")
    v, fv = try_figure(rec, viscosity_fig, rows, figs / "viscosity_vs_z.png") or (None, [])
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


def curve_findings(runs_by_engine: dict[str, list[dict]], rec: dict) -> list[str]:
    """mu(I*), phi(I*), z(I*) = c0 + c1 I* per engine over its runs' summaries (ODR with the
    errors of I* and of the quantity, :func:`compare.curves.fit_curve`); the fits with their
    covariances go to ``rec["curve_fits"]``, the findings are returned."""
    from ..curves import fit_curve
    F, fits = [], {}
    for eng, ss in runs_by_engine.items():
        I = [num(s.get("I_center")) for s in ss]
        sI = [num(s.get("I_center_err")) for s in ss]
        for q in ("mu", "phi", "z"):
            f = fit_curve(I, [num(s.get(q)) for s in ss], sI, [num(s.get(q + "_err")) for s in ss])
            fits[f"{eng} {q}"] = f.to_dict()
            if f.success and np.all(np.isfinite(f.beta)):
                e = np.sqrt(np.diag(f.cov))
                rho = f.cov[0, 1] / (e[0] * e[1]) if e[0] > 0 and e[1] > 0 else math.nan
                F.append(f"{eng}: {q}(I*) = {pm(f.beta[0], e[0], 4)} + ({pm(f.beta[1], e[1])}) I* "
                         f"(ODR, {f.n} points, chi2 {f.chi2:.2g} on {f.dof} dof, correlation of the "
                         f"two parameters {rho:.2f}).")
            else:
                F.append(f"{eng}: {q}(I*) not fitted ({f.reason or 'ODR failed'}).")
    rec["curve_fits"] = fits
    return F


def viscosity_fig(rows, png):
    """eta(y) against z(y) per point, and the local-viscosity fits (module docstring).

    Returns:
        tuple: (the PNG path or None, one fit record per point with enough profile points).
    """
    from ..fits import fit, local_viscosity
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    fits = []
    drawn = False
    for r in rows:
        p = run_profiles(r["runs"][0])
        if p is None or "strain_rate" not in p:
            continue
        y = np.asarray(p["y"], np.float64)
        yc = num(p["_attrs"].get("y_center"))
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
        ax.semilogy(z[ok], eta[ok], ".", ms=3, color=COLOURS.get(r["engine"]), alpha=0.6)
        drawn = True
        zs = num(r["z"])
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
    return save(fig, png), fits
