"""Figures more than one study draws: a quantity against a study's axis, velocity
profiles, spatio-temporal maps, distributions over the steady frames and principal
directions over strain.

Each takes the point rows of :func:`compare.studies.common.point_table` (with the
study's ``label`` per row) and a PNG path, and returns the path, or None when there
was nothing to draw.

* **Stress direction**: the major principal direction of the (compression-positive)
  contact stress series, 0.5 atan2(2 sigma_xy, sigma_xx - sigma_yy), in [0, pi).
"""
from __future__ import annotations

import math

import numpy as np

from ..html import num
from ..plotting import COLOURS, MARKERS, errorbar, pyplot, save
from ..report import _profile
from .common import by, run_profiles, run_series

__all__ = ["vs_panels", "group_label", "profiles_fig", "maps_fig", "distributions_fig", "directions_fig"]


def vs_panels(rows, xkey, ykeys, group, png, xlabel, title, labels=None):
    """One panel per y key against x, a series per (engine, group value)."""
    plt = pyplot()
    fig, axes = plt.subplots(1, len(ykeys), figsize=(3.8 * len(ykeys) + 0.4, 3.5), squeeze=False)
    drawn = False
    for ax, yk in zip(axes[0], ykeys):
        for gi, ((eng, g), rs) in enumerate(sorted(by(rows, "engine", group).items(), key=str)):
            x = [r[xkey] for r in rs]
            if not np.isfinite(np.asarray(x, float)).any():
                continue
            errorbar(ax, x, [r[yk] for r in rs], [r[yk + "_err"] for r in rs],
                     color=COLOURS.get(eng), marker=MARKERS[gi % len(MARKERS)],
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
    return save(fig, png)


def group_label(key: str | None) -> str:
    """The legend name of a grouping key."""
    return {"R": "R", "k": "k", "gamma_e": "gamma_e", None: ""}.get(key, str(key))


def profiles_fig(rows, png, label_of, title, y_over_h=False):
    """Steady v_x / v_wall against the common coordinate, one panel per engine."""
    plt = pyplot()
    engines = sorted({r["engine"] for r in rows}, key=lambda e: list(COLOURS).index(e) if e in COLOURS else 9)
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
    return save(fig, png)


def maps_fig(run_rows, png, title):
    """Spatio-temporal maps of sigma_yy, sigma_xy, z over 10 sub-domains along x against strain."""
    plt = pyplot()
    run_rows = [r for r in run_rows if r is not None]
    prs = [(r, run_profiles(r["runs"][0])) for r in run_rows]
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
    return save(fig, png)


def distributions_fig(run_rows, png, title):
    """Distributions of sigma_xy / sigma_yy (per frame) and z over the steady frames."""
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4))
    drawn = False
    for i, r in enumerate(run_rows):
        p = run_profiles(r["runs"][0])
        if p is None or "frame_sxy" not in p:
            continue
        sf = num(r["summary"].get("steady_from"))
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
    return save(fig, png)


def directions_fig(run_rows, png, title):
    """Principal directions of stress (module docstring), fabric and force-weighted fabric over strain."""
    plt = pyplot()
    fig, axes = plt.subplots(1, len(run_rows), figsize=(4.5 * len(run_rows) + 0.4, 3.4), squeeze=False)
    drawn = False
    for ax, r in zip(axes[0], run_rows):
        p = run_profiles(r["runs"][0])
        ser = run_series(r["runs"][0])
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
    return save(fig, png)
