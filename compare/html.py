"""Page helpers shared by the comparison report (:mod:`compare.report`) and the study
reports (:mod:`compare.study_report`): values as text, escaping, tables, embedded
figures and the page shell.

Pages are self-contained: figures are embedded as base64 PNG, there is no script
and no external style, so a page opens offline and can be mailed as one file.
"""
from __future__ import annotations

import base64
import math
from html import escape
from pathlib import Path

__all__ = ["escape", "num", "fmt", "pm", "plain", "STATUS_BG", "STATUS_MARK", "items", "table", "img",
           "details", "page"]

#: row background per verdict status
STATUS_BG = {"pass": "#c8f7c5", "fail": "#f7c5c5", "inconclusive": "#f7ebc5"}
#: a one-character mark per verdict status (read with its word or the cell's colour)
STATUS_MARK = {"pass": "\u2713", "fail": "\u2717", "inconclusive": "?"}

_CSS = ("body{{font-family:sans-serif;max-width:1200px;margin:1em auto;padding:0 1em}}\n"
        "table{{border-collapse:collapse;margin:0.5em 0}}td,th{{border:1px solid #999;padding:3px 6px;{cell}}}\n"
        "th{{background:#eee}}img{{max-width:100%}}{extra}")


def num(v) -> float:
    """A value read from JSON as a float; NaN for None and for what is not a number."""
    try:
        return math.nan if v is None else float(v)
    except (TypeError, ValueError):
        return math.nan


def fmt(v, digits: int = 4) -> str:
    """A table cell's text: floats to ``digits`` significant digits, "–" for None or NaN,
    anything else escaped."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    return escape(str(v))


def plain(v, digits: int = 3) -> str:
    """A value as plain text (not HTML: escape it once where it goes into a page): floats
    to ``digits`` significant digits ("–" for NaN), dicts as ``key value, ...`` in
    parentheses, lists of dicts by their count (the values are in the JSON beside the
    page), other lists item by item."""
    if v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:.{digits}g}" if math.isfinite(v) else "–"
    if isinstance(v, dict):
        return "(" + ", ".join(f"{k} {plain(x, digits)}" for k, x in v.items()) + ")"
    if isinstance(v, (list, tuple)):
        if v and all(isinstance(x, dict) for x in v):
            return f"{len(v)} entries"
        return "[" + ", ".join(plain(x, digits) for x in v) + "]"
    return str(v)


def pm(v: float, e: float, digits: int = 3) -> str:
    """``v +- e`` (plain text), or the value with "no honest error" when ``e`` is NaN
    (series too short for an error); "n/a" when ``v`` is NaN."""
    if not math.isfinite(v):
        return "n/a"
    if not math.isfinite(e):
        return f"{v:.{digits}g} (no honest error)"
    return f"{v:.{digits}g} +- {e:.2g}"


def items(lines, empty: str | None = None) -> str:
    """``<li>`` elements of escaped text lines; ``<li>empty</li>`` when there are none
    and ``empty`` is given."""
    out = "".join(f"<li>{escape(x)}</li>" for x in lines)
    return out or (f"<li>{escape(empty)}</li>" if empty is not None else "")


def table(head, rows, id: str | None = None) -> str:
    """A table: a header row of ``head`` cells (HTML) and the body ``rows`` (``<tr>`` HTML)."""
    ths = "".join(f"<th>{h}</th>" for h in head)
    return (f"<table id='{id}'>" if id else "<table>") + f"<tr>{ths}</tr>" + "".join(rows) + "</table>"


def img(png: Path | None, alt: str) -> str:
    """A figure embedded as base64 PNG with its caption, or a line saying it has no data."""
    if png is None or not Path(png).exists():
        return f"<p><i>{escape(alt)}: no data for this figure.</i></p>"
    data = base64.b64encode(Path(png).read_bytes()).decode()
    return (f"<figure><img alt='{escape(alt)}' src='data:image/png;base64,{data}'>"
            f"<figcaption>{escape(alt)}</figcaption></figure>")


def details(summary: str, body: str, id: str | None = None, open: bool = False) -> str:
    """A folded section: ``<details>`` with its ``<summary>`` line (both HTML), closed
    unless ``open``."""
    attrs = (f" id='{id}'" if id else "") + (" open" if open else "")
    return f"<details{attrs}><summary>{summary}</summary>\n{body}\n</details>"


def page(title: str, body: str, cell_css: str = "font-size:13px", extra_css: str = "") -> str:
    """The page shell: doctype, title (HTML), the shared style and ``body`` (HTML)."""
    css = _CSS.format(cell=cell_css, extra=extra_css)
    return (f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8"><title>{title}</title>\n'
            f"<style>{css}</style></head>\n<body>\n{body}\n</body></html>\n")
