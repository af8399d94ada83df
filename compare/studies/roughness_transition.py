"""Study ``roughness_transition``: the transient from rest against the wall roughness,
around the critical roughness angle.

Besides what both roughness studies show (:mod:`compare.studies.roughness`, here with
the velocity profiles over the averaging window): the central shear rate over strain
from rest, per roughness.
"""
from __future__ import annotations

import math

import numpy as np

from ..html import num
from ..plotting import COLOURS, pyplot, save
from .common import run_profiles, try_figure
from .roughness import analyse_common, wall_orientation_fig

NAME = "roughness_transition"


def analyse(rows, figs, rec):
    """Figures (paths or None) and findings of the study (module docstring)."""
    out, F = analyse_common(
        rows, figs, rec, lambda k: f"velocity profiles over the window (strain "
        f"{rows[0]['summary'].get('steady_from', 0):.2g} to the end), k = {k:.3g}")
    out.append(try_figure(rec, transient_fig, rows, figs / "rough_transient.png"))
    out.append(try_figure(rec, wall_orientation_fig, rows, figs / "rough_wall_orientation.png"))
    return out, F


def transient_fig(rows, png):
    """gammadot* / gamma_e per frame against strain from rest, one line per point."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 3.6))
    drawn = False
    for i, r in enumerate(rows):
        p = run_profiles(r["runs"][0])
        g = num(r["summary"].get("gamma_dot_measured")) or num(r["summary"].get("gamma_dot_nominal"))
        if p is None or "frame_gamma_dot_center" not in p or not math.isfinite(g):
            continue
        ax.plot(p["frame_strain"], np.asarray(p["frame_gamma_dot_center"]) / g, lw=0.7,
                color=COLOURS.get(r["engine"]), alpha=0.4 + 0.6 * i / max(1, len(rows) - 1),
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
    return save(fig, png)
