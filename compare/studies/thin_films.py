"""Study ``thin_films``: mu, phi and z against the film thickness h per wall roughness R,
and what the thinnest films do in time (maps, distributions, principal directions).

Findings: per R, mu, phi and z at the thinnest and the thickest film; the rise and
plateau of mu(h): the hinge ``mu = mu_p + b min(h - h_c, 0)`` by weighted least squares
(:func:`compare.studies.roughness.hinge_fit`: the plateau mu_p and the slope b with
errors, the onset h_c with its delta chi2 = 1 interval; "not identified" when the best
onset is an end of the range: no plateau, or no rise, within the films run); the share
of steady frames in which the thinnest film's sigma_xy has the reverse sign (mu < 0).
"""
from __future__ import annotations

import math

import numpy as np

from ..html import num, pm
from .common import by, first_engine, run_profiles, try_figure
from .figures import directions_fig, distributions_fig, maps_fig, vs_panels
from .roughness import hinge_fit

NAME = "thin_films"


def rise_plateau_finding(eng, R, rs, rec) -> str:
    """mu(h) = mu_p + b min(h - h_c, 0) over one roughness's films (module docstring); the
    fit goes to ``rec["mu_of_h"]``, the finding is returned."""
    f = hinge_fit([r["h_d"] for r in rs], [r["mu"] for r in rs], [r["mu_err"] for r in rs])
    rec.setdefault("mu_of_h", {})[f"{eng} R={R:.3g}"] = f
    if f["status"] != "ok":
        return f"{eng}, R = {R:.3g}: rise and plateau of mu(h) {f['status']}."
    return (f"{eng}, R = {R:.3g}: mu(h) rises by {pm(f['b'], f['b_err'])} per d (error given h_c: a lower bound) up to h_c = {f['x_c']:.3g} d "
            f"(delta chi2 = 1 interval [{f['x_c_lo']:.3g}, {f['x_c_hi']:.3g}] d), then a plateau "
            f"mu_p = {pm(f['a'], f['a_err'])} (chi2 {f['chi2']:.2g} on {f['dof']} dof).")


def analyse(rows, figs, rec):
    """Figures (paths or None) and findings of the study (module docstring)."""
    F, out = [], []
    out.append(try_figure(rec, vs_panels, rows, "h_d", ["mu", "phi", "z"], "R", figs / "thin_vs_h.png", "h / d",
                          "thin films: mu, phi, z against the thickness, per roughness R"))
    eng = first_engine(rows)
    for R, rs in sorted(by([r for r in rows if r["engine"] == eng], "R").items()):
        rs = sorted((r for r in rs if math.isfinite(r["h_d"])), key=lambda r: r["h_d"])
        if not rs:
            continue
        a, b = rs[0], rs[-1]
        F.append(f"{eng}, R = {R[0]:.3g}: mu = {pm(a['mu'], a['mu_err'])} at h = {a['h_d']:.3g} d and "
                 f"{pm(b['mu'], b['mu_err'])} at h = {b['h_d']:.3g} d; phi {pm(a['phi'], a['phi_err'])} -> "
                 f"{pm(b['phi'], b['phi_err'])}; z {pm(a['z'], a['z_err'])} -> {pm(b['z'], b['z_err'])}.")
        F.append(rise_plateau_finding(eng, R[0], rs, rec))
        p = run_profiles(a["runs"][0])
        if p is not None and "frame_sxy" in p:
            sf = num(a["summary"].get("steady_from"))
            sel = np.asarray(p["frame_strain"]) >= (sf if math.isfinite(sf) else -1)
            if sel.sum():
                frac = float(np.mean(np.asarray(p["frame_sxy"])[sel] > 0))
                F.append(f"{eng}, R = {R[0]:.3g}, h = {a['h_d']:.3g} d: sigma_xy has the reverse sign (mu < 0) in "
                         f"{100 * frac:.0f} % of {int(sel.sum())} steady frames.")
    thin = []
    for R, rs in sorted(by([r for r in rows if r["engine"] == eng], "R").items()):
        rs = sorted(rs, key=lambda r: num(r["h_d"]))
        if rs:
            rs[0]["label"] = f"R = {R[0]:.3g}, h = {rs[0]['h_d']:.3g} d"
            thin.append(rs[0])
    # the same films in every engine that ran them
    others = [r for r in rows if r["engine"] != eng and any(r["point"] == t["point"] for t in thin)]
    for r in others:
        r["label"] = f"R = {r['R']:.3g}, h = {r['h_d']:.3g} d"
    out.append(try_figure(rec, maps_fig, thin + others, figs / "thin_maps.png",
                          "thinnest film per roughness: sigma_yy, sigma_xy, z per sub-domain along x against strain"))
    for r in rows:
        r.setdefault("label", f"R = {r['R']:.3g}, h = {r['h_d']:.3g} d")
    out.append(try_figure(rec, distributions_fig, [r for r in rows if r["engine"] == eng],
                          figs / "thin_distributions.png", "distributions over the steady frames"))
    out.append(try_figure(rec, directions_fig, thin, figs / "thin_directions.png",
                          "principal directions of stress, fabric and force chains over strain (thinnest films)"))
    return out, F
