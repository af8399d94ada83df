"""Figure helpers shared by the comparison report (:mod:`compare.report`) and the study
reports (:mod:`compare.studies`): the engines' colours, the non-interactive pyplot,
saving, error bars that mark values without an honest error, and the finish of a
one-axes figure.

Every figure is written as a PNG (matplotlib's Agg backend, no display needed) and
closed after saving, so a long report keeps no figure open.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["COLOURS", "MARKERS", "pyplot", "save", "finish", "errorbar"]

#: the engines' colours, in the report's engine order
from xval.engines import COLOURS  # noqa: E402  (the engine registry's)
#: marker cycle for several series of one engine
MARKERS = "osD^v<>p*h"


def pyplot():
    """matplotlib.pyplot on the Agg backend (PNG output, no display)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def save(fig, png: Path, dpi: int = 90) -> Path:
    """Write ``fig`` to ``png`` at ``dpi`` and close it; returns ``png``."""
    fig.savefig(png, dpi=dpi)
    pyplot().close(fig)
    return png


def finish(fig, ax, png, drawn: bool, xlabel: str, ylabel: str, title: str):
    """Label, grid, legend and save a one-axes figure; None (figure closed) if nothing was drawn."""
    if not drawn:
        pyplot().close(fig)
        return None
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6)
    ax.set_title(title, fontsize=8)
    fig.tight_layout()
    return save(fig, png)


def errorbar(ax, x, y, e, **kw):
    """Points with error bars joined by a faint line in x order; points without an honest
    error (NaN ``e``) drawn hollow.

    Args:
        ax: matplotlib axes.
        x, y, e ((n,) float64): abscissae, values, standard errors (NaN: none).
        **kw: ``color``, ``label``, ``marker`` (default "o"); the rest goes to ``ax.errorbar``.
    """
    x, y, e = (np.asarray(v, np.float64) for v in (x, y, e))
    has = np.isfinite(e)
    c = kw.pop("color", None)
    lab = kw.pop("label", None)
    m = kw.pop("marker", "o")
    order = np.argsort(x)
    ax.plot(x[order], y[order], "-", color=c, lw=0.8, alpha=0.6)
    if has.any():
        ax.errorbar(x[has], y[has], yerr=e[has], fmt=m, color=c, capsize=2, label=lab, **kw)
    if (~has).any():
        ax.plot(x[~has], y[~has], m, mfc="none", color=c,
                label=None if has.any() or lab is None else f"{lab} (no honest error)")
