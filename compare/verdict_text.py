"""The verdict of a judge() report as plain text: what ``xval compare``, ``xval demo`` and
``xval decide`` print.

First the overall verdict and the rows that make it (quantities measured alike,
on like-for-like pairs), each with its difference, error and margin, and the
next step of every inconclusive one; then, folded below, the rows that do not
enter the verdict: descriptive quantities (measured differently by the methods),
unlike pairs, and rows with no data at all.
"""
from __future__ import annotations

import math
from typing import Any

__all__ = ["verdict_text", "has_value", "MEANING"]

#: what each verdict means, in plain words
MEANING = {
    "pass": "the methods agree within every margin (90 % confidence)",
    "fail": "the methods differ by more than a margin on at least one quantity",
    "inconclusive": "the runs are too short or too few to tell: follow the next steps below",
}


def _g(x, digits=3) -> str:
    try:
        x = float(x)
    except (TypeError, ValueError):
        return "-"
    return f"{x:.{digits}g}" if math.isfinite(x) else "-"


def has_value(row: dict[str, Any]) -> bool:
    """Whether the row's deciding point has a value at all (else it is folded as 'no data')."""
    w = row.get("worst") or {}
    try:
        return math.isfinite(float(w.get("diff")))
    except (TypeError, ValueError):
        return False


def _line(r: dict[str, Any], wq: int) -> str:
    w = r.get("worst") or {}
    c = r.get("counts") or {}
    pts = f"{c.get(r['status'], 0)}/{r.get('points', 0)}"
    diff = f"{_g(w.get('diff'))} +- {_g(w.get('diff_err'), 2)}"
    return (f"  {r['quantity']:<{wq}}  {r['engines']:<18} {r['status']:<13} {diff:<22} "
            f"+-{_g(w.get('margin'), 2):<8} {pts:<6} {w.get('reason', '')}")


def verdict_text(rep: dict[str, Any]) -> str:
    table = rep.get("table", [])
    judged = [r for r in table if r.get("in_verdict", True)]
    shown = judged
    nodata = [r for r in table if r.get("no_data")]
    desc = [r for r in table if not r.get("in_verdict", True) and r.get("kind") == "descriptive"
            and not r.get("no_data")]
    unlike = [r for r in table if not r.get("in_verdict", True) and r not in desc
              and not r.get("no_data")]
    wq = max([len(r["quantity"]) for r in table] + [8])
    v = rep.get("verdict", "inconclusive")
    engines = sorted({r["engines"] for r in judged})
    out = [f"verdict: {v} — {MEANING.get(v, '')}"]
    if rep.get("verdict_reason"):
        out.append(f"  {rep['verdict_reason']}")
    if judged:
        out.append(f"  judged: {len(judged)} rows, quantities measured alike on like-for-like pairs "
                   f"({', '.join(engines)})")
        out.append(f"  {'quantity':<{wq}}  {'engines':<18} {'status':<13} {'difference +- error':<22} "
                   f"{'margin':<9} {'points':<6} reason")
        out += [_line(r, wq) for r in shown]
    steps = [(r, r["next"]) for r in judged if r.get("next")]
    if steps:
        out.append("next steps:")
        for r, nx in steps:
            out.append(f"  {r['quantity']} ({r['engines']}): {nx['text']}")
    if nodata:
        out.append("no data (not measurable in these runs): "
                   + ", ".join(f"{r['quantity']} ({r['engines']})" for r in nodata))
    if desc:
        out.append("descriptive, not in the verdict (the methods define them differently):")
        out += [_line(r, wq) for r in desc]
        out.append(f"  why: {desc[0].get('kind_reason', '')}")
    if unlike:
        out.append("unlike pairs, not in the verdict (--allow-unlike to include them):")
        for eng in sorted({r["engines"] for r in unlike}):
            rs = [r for r in unlike if r["engines"] == eng]
            why = "; ".join(rs[0].get("unlike") or [])
            st = {s: sum(r["status"] == s for r in rs) for s in ("pass", "fail", "inconclusive")}
            out.append(f"  {eng}: {why} ({st['pass']} pass, {st['fail']} fail, "
                       f"{st['inconclusive']} inconclusive)")
    return "\n".join(out)
