"""Study ``thickness``: gammadot*/gamma_e, mu, phi and z against the gap h at fixed I_e,
the wall speed readjusted to the gap after the transient (:mod:`xval.study`).

Findings: per engine gammadot*/gamma_e at the thinnest and thickest gap and the fit
``r_inf + s d/h`` (weighted least squares); where the wall speed was readjusted, the
pilot's range of h1/h0 and the achieved 2 v / <h> over the target gamma_e.
"""
from __future__ import annotations

import math

import numpy as np

from ..html import num, pm
from .common import LABELS, by, line_fit, try_figure
from .figures import profiles_fig, vs_panels

NAME = "thickness"


def analyse(rows, figs, rec):
    """Figures (paths or None) and findings of the study (module docstring)."""
    F, out = [], []
    for r in rows:
        r["label"] = f"h = {r['h_d']:.3g} d"
        r["dh"] = 1.0 / r["h_d"] if r["h_d"] else math.nan
    out.append(try_figure(rec, vs_panels, rows, "h_d", ["gd_ratio", "mu", "phi", "z"], None,
                          figs / "thickness_vs_h.png", "h / d",
                          "against the gap: gammadot*/gamma_e, mu, phi, z", LABELS))
    out.append(try_figure(rec, profiles_fig, rows, figs / "thickness_profiles.png", lambda r: r["label"],
                          "velocity profiles normalised: v_x / v_wall against (y - y_c) / h", y_over_h=True))
    for eng, rs in sorted(by(rows, "engine").items()):
        rs = sorted(rs, key=lambda r: num(r["h_d"]))
        F.append(f"{eng[0]}: gammadot*/gamma_e = {pm(rs[0]['gd_ratio'], rs[0]['gd_ratio_err'])} at h = "
                 f"{rs[0]['h_d']:.3g} d and {pm(rs[-1]['gd_ratio'], rs[-1]['gd_ratio_err'])} at h = {rs[-1]['h_d']:.3g} d.")
        f = line_fit([r["dh"] for r in rs], [r["gd_ratio"] for r in rs], [r["gd_ratio_err"] for r in rs])
        rec.setdefault("ratio_vs_inverse_h", {})[eng[0]] = f
        if f["status"] == "ok":
            F.append(f"{eng[0]}: gammadot*/gamma_e = r_inf + s d/h with r_inf = {pm(f['c0'], f['c0_err'])}, "
                     f"s = {pm(f['c1'], f['c1_err'])} (chi2 {f['chi2']:.2g} on {f['dof']} dof).")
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
            g = num(r["gamma_dot_measured"])
            if math.isfinite(tgt) and math.isfinite(g):
                ach.append(g / tgt)
                r["rate_achieved"] = g / tgt
        if ach:
            F.append(f"achieved 2 v / <h> over the target gamma_e: {np.mean(ach):.4f} (range {min(ach):.4f} ... "
                     f"{max(ach):.4f}, {len(ach)} runs; 1 = exactly readjusted; without the readjustment "
                     f"about h0/h1 = {1 / max(fac):.4f} ... {1 / min(fac):.4f}).")
    return out, F
