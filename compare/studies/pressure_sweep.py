"""Study ``pressure_sweep``: the constitutive curves at fixed shear rate over the confining
pressure Sigma (:mod:`compare.studies.rheology`); a point is named by its Sigma."""
from __future__ import annotations

from .rheology import analyse_rheology

NAME = "pressure_sweep"


def analyse(rows, figs, rec):
    """Figures (paths or None) and findings of the study (module docstring)."""
    return analyse_rheology(rows, figs, rec, lambda r: f"Sigma = {r['pressure']:.3g} Pa")
