"""The report of one reference study (``xval study``): figures, findings, ``study.json`` data
and the page ``study.html``.

The analysis and the figures are the study's own module (:mod:`compare.studies`,
:data:`compare.studies.ANALYSES`); this module runs it on the point table of the
study's completed runs, adds the comparison where two engines ran, the cost of the
runs, and writes the page. Where an MD engine ran beside NSCD the comparison is the
ordinary one (:mod:`compare.judge`, written by :func:`compare.report.write_report`
into ``DIR/compare/``) and its verdict rows become findings.

Findings are sentences generated from the data: every number with its standard
error (``+-``), or the words "no honest error" where the run's series was too
short for one (summary.json's ``too_short``: the value is then a plain mean).
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from xval.engine_api import atomic_write_text

from .html import escape, img, items, num, page, pm, table
from .report import write_report
from .studies import ANALYSES
from .studies.common import KEYS, LABELS, add_geometry, by, collect_runs, point_table

__all__ = ["write_study_report"]


def _comparison(runs_dir: Path, out: Path, command: str) -> tuple[dict | None, list[str]]:
    """judge + write_report into out/compare where two engines ran on one sample; findings lines."""
    from .judge import CompareInputError, judge, load_runs, pair_runs
    from .verdict import load_tolerances
    try:
        pairs = pair_runs(load_runs([runs_dir]), strict=False)
    except CompareInputError as e:
        return None, [f"no comparison: {e}"]
    rep = judge(pairs, load_tolerances())
    report_page = write_report(rep, out / "compare", command=command)
    lines = [f"comparison verdict: {rep['verdict']} (report {report_page.relative_to(out)})"]
    label_of = {}
    for lab, r in rep["runs"].items():
        label_of[lab] = Path(r["path"]).parent.name
    for eng, rows in by(rep["table"], "engines").items():
        parts = []
        for st in ("pass", "fail", "inconclusive"):
            qs = [r for r in rows if r["status"] == st]
            if not qs:
                continue
            if st == "inconclusive":
                parts.append("inconclusive: " + ", ".join(r["quantity"] for r in qs))
            else:
                parts.append(f"{st}: " + ", ".join(
                    f"{r['quantity']} (difference {num(r['worst'].get('diff')):.3g}, {_ci(r['worst'].get('ci'))}, "
                    f"margin +-{num(r['margin']):.3g}, {r['points']} points)" for r in qs))
        lines.append(f"{eng[0]}: " + "; ".join(parts) + ".")
    for p in rep["points"]:  # where they disagree, say so point by point
        where = label_of.get(p["labels"][0][0], "?")
        for q, d in p["quantities"].items():
            m = d["method"]
            if m["status"] == "fail":
                s0 = d["samples"][0]
                lines.append(f"disagreement at {where} ({p['engines']}): {q} = {pm(num(s0['a']), num(s0['a_err']))} "
                             f"vs {pm(num(s0['b']), num(s0['b_err']))}, difference {num(m['diff']):.3g}, "
                             f"{_ci(m['ci'])} outside +-{num(m['margin']):.3g}")
    return rep, lines


def _ci(c) -> str:
    lo, hi = (num(x) for x in (c or [None, None]))
    return f"CI90 [{lo:.3g}, {hi:.3g}]" if math.isfinite(lo) and math.isfinite(hi) else "no interval (no honest error)"


def _cost(runs: list[dict]) -> dict[str, dict]:
    """Per engine: runs, core_s (the runs' wall times, one core each), shear_s, compression_s [s]."""
    out = {}
    for eng, rs in sorted(by(runs, "engine").items()):
        out[eng[0]] = {"runs": len(rs),
                       "core_s": float(np.nansum([num(r["wall_s"]) for r in rs])),
                       "shear_s": float(np.nansum([num(r["summary"].get("wall_time_s")) for r in rs])),
                       "compression_s": float(np.nansum([num(r["summary"].get("compression_time_s")) for r in rs]))}
    return out


def _cost_lines(runs: list[dict]) -> list[str]:
    out = []
    for eng, rs in sorted(by(runs, "engine").items()):
        wall = [num(r["wall_s"]) for r in rs]
        shear = [num(r["summary"].get("wall_time_s")) for r in rs]
        comp = [num(r["summary"].get("compression_time_s")) for r in rs]
        out.append(f"cost, {eng[0]}: {len(rs)} runs, {np.nansum(wall) / 60:.1f} core-min in all "
                   f"(shear {np.nansum(shear) / 60:.1f}, compression {np.nansum(comp) / 60:.1f}).")
    return out


def _rows_html(rows) -> str:
    keys = ("mu", "phi", "z", "I_center", "gd_ratio", "h_d")
    head = ["engine", "point", "replicas", "steady"] + [escape(LABELS.get(k, k)) for k in keys]
    out = []
    for r in rows:
        cells = "".join(f"<td>{escape(pm(r[k], r[k + '_err'], 4))}</td>" for k in keys)
        out.append(f"<tr><td>{r['engine']}</td><td>{escape(r['point'])}</td><td>{r['replicas']}</td>"
                   f"<td>{'yes' if r['steady'] else 'no'}</td>{cells}</tr>")
    return table(head, out, "points")


def write_study_report(info: dict[str, Any], runs_dir: Path, out: Path) -> dict[str, Any]:
    """Figures, findings and the page of one study; returns the record's analysis part.

    Args:
        info (dict): the study's facts from :func:`xval.study.run_study` (``study``, ``title``,
            ``scale``, ``engines_why``, ``precision``, ``readjust``, ``command``, ...).
        runs_dir (Path): the study's sweep directory.
        out (Path): the study directory (``figures/``, ``study.html``, ``compare/``).

    Returns:
        dict: ``points`` (per engine and point), ``findings`` (sentences), ``figures``,
        ``figure_errors``, ``comparison`` (verdict table or None), analysis details
        (fits, critical roughness, blocking periods, ...), ``page``.
    """
    out = Path(out)
    figs = out / "figures"
    figs.mkdir(parents=True, exist_ok=True)
    runs = collect_runs(runs_dir)
    rows = add_geometry(point_table(runs, KEYS))
    for r in rows:
        r["d"] = num(runs[0]["summary"].get("d_nominal")) if runs else math.nan
        sm = [x for x in runs if x["dir"] == r["runs"][0]]
        r["summary"] = sm[0]["summary"] if sm else {}
    fig_errors: list[str] = []
    rec: dict[str, Any] = {"readjust": info.get("readjust"), "figure_errors": fig_errors}
    findings: list[str] = []
    paths: list[Path] = []
    if not rows:
        findings.append("no completed run: nothing to analyse.")
    else:
        try:
            p, F = ANALYSES[info["study"]](rows, figs, rec)
            paths += [x for x in p if x]
            findings += F
        except Exception as e:  # noqa: BLE001 - the record says what failed; the tests require none
            fig_errors.append(f"{info['study']} analysis: {type(e).__name__}: {e}")
        n_ns = sum(not r["steady"] for r in rows)
        if n_ns:
            findings.append(f"{n_ns} of {len(rows)} points have no steady window (their averages are NaN).")
    engines = sorted({r["engine"] for r in runs})
    comp, clines = (None, [])
    if len(engines) >= 2:
        try:
            comp, clines = _comparison(runs_dir, out, info.get("command", ""))
        except Exception as e:  # noqa: BLE001
            fig_errors.append(f"comparison: {type(e).__name__}: {e}")
    else:
        clines = [f"no comparison: only {', '.join(engines) or 'no engine'} ran at this scale ({info.get('engines_why')})."]
    findings += clines
    findings += _cost_lines(runs)
    rec.update({"findings": findings, "cost": {"engines": _cost(runs)},
                "figures": [str(p.relative_to(out)) for p in paths],
                "figure_errors": fig_errors,
                "points": [{k: v for k, v in r.items() if k not in ("scene", "summary")} for r in rows],
                "comparison": None if comp is None else {"verdict": comp["verdict"], "table": comp["table"],
                                                          "report": "compare/report.html"}})
    rec["page"] = str(_page(info, rec, paths, rows, out))
    return rec


def _page(info, rec, paths, rows, out: Path) -> Path:
    figs = "".join(img(p, p.stem.replace("_", " ")) for p in paths)
    ra = ""
    if info.get("readjust"):
        rr = info["readjust"]
        ra = ("<h2>Wall-speed readjustment</h2>"
              + table(("point", "gamma_e", "h1/h0", "readjusted gamma_e"), [
                  f"<tr><td>{escape(json.dumps(p['settings']))}</td><td>{p['gamma_e']:.4g}</td>"
                  f"<td>{p['factor']:.5f}</td><td>{p['gamma_e_readjusted']:.5g}</td></tr>" for p in rr["points"]])
              + "<p>What an engine must do for the one-run protocol: "
              + escape(info.get("engine_readjust_needed") or "") + "</p>")
    comp = ""
    if rec.get("comparison"):
        comp = (f"<p>Comparison verdict: <b>{rec['comparison']['verdict']}</b> &mdash; "
                f"<a href='compare/report.html'>the full comparison report</a>.</p>")
    body = f"""<h1>Study {escape(info['study'])} &mdash; scale {escape(info['scale'])}</h1>
<p>{escape(info['title'])}. Varies: {escape(info['varies'])}.</p>
<p><b>Engines:</b> {escape(', '.join(info['engines']))} &mdash; {escape(info['engines_why'])}.</p>
<p><b>What this scale costs in precision:</b> {escape(info['precision'])}.</p>
{f"<p><b>What this scale cannot give:</b> {escape(info['cannot'])}.</p>" if info.get('cannot') else ""}
<h2>Findings</h2><ul id="findings">{items(rec["findings"])}</ul>
{comp}
<h2>Figures</h2>{figs}
<h2>Points</h2>{_rows_html(rows)}
{ra}
<h2>Figure errors</h2><ul id="figure-errors">{items(rec["figure_errors"], empty="none")}</ul>
<p>Command: <code>{escape(info.get('command', ''))}</code>; sweep file <code>{escape(info['sweep_file'])}</code>.</p>"""
    atomic_write_text(out / "study.html", page(f"xval study {escape(info['study'])} ({info['scale']})", body,
                                               cell_css="font-size:12px"))
    return out / "study.html"


# --------------------------------------------------------------------------
# the results page of a study (docs/results/study-NAME.md), from its committed record
# --------------------------------------------------------------------------

#: what the source reports, per study (docs/spec/method.md §5-§7; qualitative where it gives no number)
SOURCE_TRENDS: dict[str, list[tuple[str, str]]] = {
    "thin_films": [("force columns", "films thinner than about 10 d are dominated by wall-to-wall force "
                                     "columns: one extreme localisation at a time, sigma_xy changing sign"),
                   ("mu, phi, z against h", "studied for R = 2/3 and 1/3 (no number in the spec)")],
    "tiny_periodic": [("blocking events", "a period of the blocking events, studied against 1/gamma_e "
                                          "(no number in the spec)")],
    "roughness_transition": [("gammadot*/gamma_e against delta_w", "rises with the roughness angle up to a "
                                                                  "critical roughness, 0.73 rad")],
    "roughness_sweep": [("critical roughness", "delta_c = 0.73 rad"),
                        ("collapse", "the curves of the two spacings k collapse on delta_w")],
    "shear_rate_sweep": [("mu(I)", "mu_0 + b I at small I (docs/spec/method.md §6)"),
                         ("phi(I), z(I)", "phi_max - a I; z_0 - alpha_z I"),
                         ("regime", "below I_e ~ 0.003 the flow is intermittent (shear localises at either "
                                    "wall in turn)")],
    "pressure_sweep": [("mu(I), phi(I), z(I)", "the same laws as the shear-rate sweep, over Sigma = 3.5e3 ... "
                                               "9e4 Pa")],
    "thickness": [("gammadot*/gamma_e against h", "at fixed I_e ~ 0.01 over h = 50 ... 150 d (no number in "
                                                  "the spec)")],
}


def _md_cell(s: str) -> str:
    return str(s).replace("|", "\\|").replace("\n", " ")


def results_page_md(rec: dict, fig_rel: str, cost: str, extra: str = "") -> str:
    """The Markdown results page of one study from its ``study.json`` record.

    Args:
        rec: the record (``study``, ``scale``, ``findings``, ``comparison``, ``figures``, ...).
        fig_rel: the figures' folder relative to the page (e.g. ``../studies/thickness_reduced``).
        cost: the study's cost sentence (:func:`xval.study.cost_text`).
        extra: Markdown appended (e.g. what was measured since the record).
    """
    name, scale = rec["study"], rec["scale"]
    date = cost.split(":")[0].replace("measured ", "") if cost.startswith("measured") else "?"
    out = [f"# Study {name} at `--scale {scale}`", "",
           f"{rec.get('title', '')}. Varies: {rec.get('varies', '')}.", "",
           f"- **Command**: `xval study {name} --scale {scale} --out DIR --workers 1` "
           f"(sweep file `inputs/studies/{name}_{scale}.toml`)",
           f"- **Run**: {date}; cost: {cost}",
           f"- **Engines**: {', '.join(rec.get('engines', []))} — {rec.get('engines_why', '')}",
           f"- **What this scale costs in precision**: {rec.get('precision', '')}", ""]
    if rec.get("cannot"):
        out += [f"- **What this scale cannot give**: {rec['cannot']}", ""]
    if date < "2026-12-25":
        out += ["**Not like for like**: recorded with the study scenes of that day, NSCD at restitution 0 "
                "(activation \"gap\") against MD at 0.1; the scenes run restitution 0.1 in every engine "
                "(NSCD activation \"closed\") since 2026-12-25 (commit c01cd0c), and the verdicts below "
                "predate that.", ""]
    out += ["## Findings", "", "| # | finding (every number with its standard error, or \"no honest error\") |",
            "| --- | --- |"]
    out += [f"| {i} | {_md_cell(f)} |" for i, f in enumerate(rec.get("findings", []), 1)]
    comp = rec.get("comparison")
    out += ["", "## Verdicts (NSCD against MD)", ""]
    if comp:
        out += [f"Overall: **{comp['verdict']}**.", "",
                "| quantity | engines | status | worst point: difference | CI90 | margin | points |",
                "| --- | --- | --- | --- | --- | --- | --- |"]
        for r in comp["table"]:
            w = r.get("worst") or {}
            ci = w.get("ci") or [None, None]
            cis = (f"[{num(ci[0]):.3g}, {num(ci[1]):.3g}]" if all(math.isfinite(num(c)) for c in ci)
                   else "no interval")
            out.append(f"| {r['quantity']} | {r['engines']} | {r['status']} | {num(w.get('diff')):.3g} | {cis} | "
                       f"+-{num(r.get('margin')):.3g} | {r.get('points')} |")
    else:
        out.append("No MD engine ran at this scale (see Engines above): no verdict.")
    trends = SOURCE_TRENDS.get(name, [])
    out += ["", "## Against the source", "", "| what | the source | here |", "| --- | --- | --- |"]
    for what, src in trends:
        here = [f for f in rec.get("findings", []) if any(w in f for w in _KEYWORDS.get((name, what), ()))]
        out.append(f"| {what} | {_md_cell(src)} | {_md_cell('; '.join(here[:2]) or 'not measured at this scale')} |")
    out += ["", "## Figures", ""]
    out += [f"![{Path(f).stem.replace('_', ' ')}]({fig_rel}/{Path(f).name})" for f in rec.get("figures", [])]
    if extra:
        out += ["", extra.strip()]
    return "\n".join(out) + "\n"


#: which findings answer which source trend (words they contain)
_KEYWORDS = {("thin_films", "force columns"): ("reverse sign",), ("thin_films", "mu, phi, z against h"): ("mu = ", "mu(h)"),
             ("tiny_periodic", "blocking events"): ("blocking period",),
             ("roughness_transition", "gammadot*/gamma_e against delta_w"): ("critical roughness", "gammadot*/gamma_e = "),
             ("roughness_sweep", "critical roughness"): ("critical roughness",),
             ("roughness_sweep", "collapse"): ("collapse",),
             ("shear_rate_sweep", "mu(I)"): ("mu(I*)",), ("shear_rate_sweep", "phi(I), z(I)"): ("phi(I*)", "z(I*)"),
             ("shear_rate_sweep", "regime"): ("I* from",),
             ("pressure_sweep", "mu(I), phi(I), z(I)"): ("mu(I*)", "z(I*)"),
             ("thickness", "gammadot*/gamma_e against h"): ("gammadot*/gamma_e = ",)}


def trends_table_md(root: Path, names, scale: str = "reduced") -> str:
    """One table: every study's (``names``, xval.study.STUDIES) findings against the source's
    reported trends (docs/results/studies.md)."""
    rows = ["| study | what | the source | here (`--scale " + scale + "`, docs/studies records) |",
            "| --- | --- | --- | --- |"]
    for name in names:
        p = Path(root) / "docs" / "studies" / f"{name}_{scale}" / "study.json"
        rec = json.loads(p.read_text()) if p.exists() else {"findings": []}
        for what, src in SOURCE_TRENDS.get(name, []):
            here = [f for f in rec["findings"] if any(w in f for w in _KEYWORDS.get((name, what), ()))]
            rows.append(f"| [{name}](study-{name}.md) | {what} | {_md_cell(src)} | "
                        f"{_md_cell('; '.join(here[:2]) or 'not measured at this scale')} |")
    return "\n".join(rows)


def write_results_pages(root: Path, names, cost_text, scale: str = "reduced",
                        out_dir: Path | None = None) -> list[Path]:
    """docs/results/study-NAME.md (or in ``out_dir``) for every study of ``names`` with a record
    in docs/studies/NAME_SCALE/ (and its ``since.md``: what was measured since, appended);
    ``cost_text(name, scale)`` gives its cost sentence (xval.study.cost_text). ``python -m
    xval.study`` rewrites them."""
    root = Path(root)
    out = []
    for name in names:
        d = root / "docs" / "studies" / f"{name}_{scale}"
        if not (d / "study.json").exists():
            continue
        rec = json.loads((d / "study.json").read_text())
        extra_p = root / "docs" / "studies" / f"{name}_{scale}" / "since.md"
        extra = extra_p.read_text() if extra_p.exists() else ""
        page_p = Path(out_dir or root / "docs" / "results") / f"study-{name}.md"
        atomic_write_text(page_p, results_page_md(rec, f"../studies/{name}_{scale}", cost_text(name, scale), extra))
        out.append(page_p)
    return out
