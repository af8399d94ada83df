"""Study ``roughness_sweep``: the steady state against the wall roughness R at two wall
spacings k, with the wall-perturbation profiles.

Besides what both roughness studies show (:mod:`compare.studies.roughness`): the
coordination profiles with their cosh fits, the wall-perturbation lengths xi_z, xi_v
and the z amplitude A against delta_w, the velocity fluctuations T_xx, T_yy near the
walls and the correlation of the layers' velocity fluctuations with the central
layer's. Findings add in how many points xi_z was identified, with its values.
"""
from __future__ import annotations

import math

import numpy as np

from ..html import num, pm
from ..plotting import finish, pyplot, save
from .common import LABELS, first_engine, run_profiles, try_figure
from .figures import vs_panels
from .roughness import analyse_common, wall_orientation_fig

NAME = "roughness_sweep"


def analyse(rows, figs, rec):
    """Figures (paths or None) and findings of the study (module docstring)."""
    out, F = analyse_common(rows, figs, rec, lambda k: f"steady velocity profiles, k = {k:.3g}")
    out.append(try_figure(rec, z_profiles_fig, rows, figs / "rough_z_profiles.png"))
    out.append(try_figure(rec, vs_panels, rows, "delta_w", ["xi_z", "xi_v", "z_A"], "k", figs / "rough_xi.png",
                          "delta_w [rad]", "wall-perturbation lengths xi (z: cosh fit, v_x: sinh fit) and the z "
                          "amplitude A, against delta_w (absent where not identified)", LABELS))
    oks = [r for r in rows if math.isfinite(r["xi_z"])]
    F.append(f"xi_z identified in {len(oks)} of {len(rows)} points"
             + (": " + "; ".join(f"{r['engine']} {r['label']}: {pm(r['xi_z'] / r['d'], r['xi_z_err'] / r['d'])} d, "
                                 f"A = {pm(r['z_A'], r['z_A_err'])}" for r in oks[:6]) if oks else
                " (" + str(rows[0]["summary"].get("xi_z_status")) + " in the first point)") + ".")
    out.append(try_figure(rec, wall_orientation_fig, rows, figs / "rough_wall_orientation.png"))
    out.append(try_figure(rec, temperature_fig, rows, figs / "rough_temperature.png"))
    out.append(try_figure(rec, correlation_fig, rows, figs / "rough_velocity_correlation.png"))
    return out, F


def _centred(p, d: float, key: str = "y") -> np.ndarray:
    """A profile's y grid as (y - y_c) / d (y_c the gap's centre, 0 when unknown)."""
    yc = num(p["_attrs"].get("y_center")) if "_attrs" in p else math.nan
    return (np.asarray(p[key], np.float64) - (yc if math.isfinite(yc) else 0.0)) / d


def temperature_fig(rows, png):
    """T_xx and T_yy (coarse-grained, about the local mean velocity) against y near the
    walls, in units of (gamma_e d)^2, one line per point of the first engine."""
    plt = pyplot()
    eng = first_engine(rows)
    rs = sorted((r for r in rows if r["engine"] == eng), key=lambda r: (r["k"], r["R"]))
    fig, axs = plt.subplots(1, 2, figsize=(9, 3.6), sharey=True)
    cmap = plt.get_cmap("viridis")
    drawn = False
    for i, r in enumerate(rs):
        p = run_profiles(r["runs"][0])
        g = num(r["summary"].get("gamma_dot_nominal"))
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
    return save(fig, png)


def correlation_fig(rows, png):
    """The correlation of the layers' v_x fluctuations (frame to frame) with the
    central layer's, against the layer's y: how far a fluctuation of the middle
    reaches, per point of the first engine (profiles' ``velocity_correlation``)."""
    plt = pyplot()
    eng = first_engine(rows)
    rs = sorted((r for r in rows if r["engine"] == eng), key=lambda r: (r["k"], r["R"]))
    fig, ax = plt.subplots(figsize=(6, 3.6))
    cmap = plt.get_cmap("viridis")
    drawn = False
    for i, r in enumerate(rs):
        p = run_profiles(r["runs"][0])
        if p is None or "velocity_correlation" not in p or "layer_y" not in p:
            continue
        C = np.asarray(p["velocity_correlation"], np.float64)
        y = _centred(p, r["d"], "layer_y_mean" if "layer_y_mean" in p else "layer_y")
        if C.ndim != 2 or C.shape[0] != len(y) or not np.isfinite(C).any():
            continue
        c = int(np.nanargmin(np.abs(y)))
        ax.plot(y, C[c], ".-", ms=3, lw=0.7, color=cmap(i / max(1, len(rs) - 1)), label=r["label"])
        drawn = True
    return finish(fig, ax, png, drawn, "(y - y_c) / d", "corr(dv_x(y), dv_x(y_c))",
                  f"{eng}: correlation of the layers' velocity fluctuations with the central layer's")


def z_profiles_fig(rows, png):
    """Layer-binned z(y) per point of the first engine, with the summary's cosh fit
    ``z* - 2 A (cosh(y / xi) - 1)`` where xi was identified."""
    plt = pyplot()
    eng = first_engine(rows)
    rs = [r for r in rows if r["engine"] == eng]
    fig, ax = plt.subplots(figsize=(6, 4))
    cmap = plt.get_cmap("viridis")
    drawn = False
    for i, r in enumerate(sorted(rs, key=lambda r: (r["k"], r["R"]))):
        p = run_profiles(r["runs"][0])
        if p is None or "layer_z" not in p:
            continue
        yc = num(p["_attrs"].get("y_center")) if "_attrs" in p else math.nan
        d = r["d"]
        y = (np.asarray(p.get("layer_y_mean", p["layer_y"]), np.float64) - (yc if math.isfinite(yc) else 0)) / d
        c = cmap(i / max(1, len(rs) - 1))
        ax.errorbar(y, p["layer_z"], yerr=np.nan_to_num(p.get("layer_z_err", np.zeros_like(y))), fmt=".",
                    color=c, ms=3, lw=0.6, label=r["label"])
        zf = r["summary"].get("z_profile_fit") or {}
        zs, A, xi = num(zf.get("z_star")), num(zf.get("A")), num(zf.get("xi"))
        if all(math.isfinite(v) for v in (zs, A, xi)):
            ys = np.linspace(y.min(), y.max(), 100)
            ax.plot(ys, zs - 2 * A * (np.cosh(ys * d / xi) - 1), "-", color=c, lw=1)
        drawn = True
    return finish(fig, ax, png, drawn, "(y - y_c) / d", "z (layer bins)",
                  f"{eng}: coordination profiles with cosh fits (lines where xi was identified)")
