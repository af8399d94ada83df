"""Study ``shear_rate_sweep``: the constitutive curves at fixed pressure over the imposed
inertial number I_e (:mod:`compare.studies.rheology`); a point is named by its I_e."""
from __future__ import annotations

from ..html import num
from .rheology import analyse_rheology

NAME = "shear_rate_sweep"


def analyse(rows, figs, rec):
    """Figures (paths or None) and findings of the study (module docstring)."""
    return analyse_rheology(rows, figs, rec, lambda r: f"I_e = {num(r['summary'].get('I_nominal')):.3g}")
