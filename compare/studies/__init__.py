"""One module per reference study (docs/spec/method.md §7): each holds that study's
analysis and figures, and :data:`ANALYSES` maps a study's name to its ``analyse``.

``analyse(rows, figs, rec) -> (figures, findings)`` takes the study's point rows
(:func:`compare.studies.common.point_table` with the geometry of
:func:`~compare.studies.common.add_geometry`, each row's ``d`` and first run's
``summary``), the figure folder and the study record (it adds its fits and
estimates there, and figure failures to ``rec["figure_errors"]``), and returns
the figure paths (None where a figure had nothing to draw) and the findings.

Shared parts: :mod:`.common` (runs, point table, stored data, small fits),
:mod:`.figures` (figures several studies draw), :mod:`.roughness` and
:mod:`.rheology` (what two studies of one kind share). The page, the comparison
and the costs are :mod:`compare.study_report`'s.
"""
from __future__ import annotations

from typing import Callable

from . import (pressure_sweep, roughness_sweep, roughness_transition, shear_rate_sweep, thickness,
               thin_films, tiny_periodic)

__all__ = ["ANALYSES"]

#: study name -> its analysis (the order of ``xval study --list``)
ANALYSES: dict[str, Callable] = {m.NAME: m.analyse for m in (
    thin_films, tiny_periodic, roughness_transition, roughness_sweep, shear_rate_sweep, pressure_sweep,
    thickness)}
