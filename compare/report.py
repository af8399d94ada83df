"""The comparison report: ``report.json``, PNG figures, and one self-contained HTML page.

The page works offline (figures embedded as base64 PNG, no script, no external
style) and answers on its first screen (a 1400 x 900 window): the overall verdict
in plain words, a matrix of the judged quantities (measured alike, on like-for-like
pairs) against the points with a mark and a - b +- error in each cell, and the next
step with its cost. Folded below (closed ``<details>``): rows with no data,
descriptive quantities, unlike pairs, the full verdict table. Then the difference of
every quantity at every point with its 90 % interval against the margin, the
constitutive curves per engine, the velocity profiles side by side (runs that are
not steady dashed and named), the cost of every run, the notes on like-for-like
physics, and the exact runs (paths, hashes, versions) behind every number. The page
is a view of ``report.json``: it adds nothing to it.
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from xval.engine_api import atomic_write_text, json_text
from xval.engines import ENGINES

from .html import STATUS_BG, STATUS_MARK, details, escape, fmt, img, items, num, page, plain, table
from .plotting import COLOURS, pyplot, save
from .next_step import _minutes
from .verdict_text import MEANING, has_value

__all__ = ["write_report"]


# --------------------------------------------------------------------------
# figures
# --------------------------------------------------------------------------

def _fig_differences(rep, png):
    plt = pyplot()
    rows = [(p, q, d) for p in rep["points"] for q, d in p["quantities"].items()]
    qs = sorted({q for _, q, _ in rows}, key=lambda q: [r["quantity"] for r in rep["table"]].index(q)
                if q in [r["quantity"] for r in rep["table"]] else 99)
    if not qs:
        return None
    ncol = min(4, len(qs))
    nrow = (len(qs) + ncol - 1) // ncol
    fig, axes = plt.subplots(nrow, ncol, figsize=(3.4 * ncol + 0.6, 3.0 * nrow + 0.4), squeeze=False)
    for ax in axes.flat[len(qs):]:
        ax.axis("off")
    short = {e.name: e.letter for e in ENGINES}
    for ax, q in zip(axes.flat, qs):
        pts = [(p, d) for p, qq, d in rows if qq == q]
        for k, (p, d) in enumerate(pts):
            m = d["method"]
            lo, hi = (num(x) for x in m["ci"])
            mg, df = num(m["margin"]), num(m["diff"])
            c = {"pass": "green", "fail": "red"}.get(m["status"], "orange")
            if math.isfinite(lo) and mg > 0:
                ax.plot([k, k], [lo / mg, hi / mg], color=c, lw=3)
            ax.plot(k, df / mg if mg > 0 else np.nan, "o", color=c)
        ax.axhspan(-1, 1, color="0.9", zorder=0)
        ax.axhline(0, color="0.5", lw=0.8)
        ax.set_xticks(range(len(pts)))
        ax.set_xticklabels(["".join(short.get(e, e[:1]) for e in p["engines"].split(" vs "))
                            + f"\n{fmt(p.get('I_nominal'), 2)}" for p, _ in pts], fontsize=7)
        ax.set_title(q, fontsize=10)
    for row in axes:
        row[0].set_ylabel("(a - b) / margin")
    fig.suptitle("difference / margin with its 90 % interval, per engine pair (N nscd, L lammps, "
                 "G liggghts) and I_e: pass when the bar lies inside the grey band; orange = "
                 "inconclusive, red = fail", fontsize=9)
    fig.tight_layout()
    return save(fig, png, dpi=100)


def _fig_curves(runs_by_engine, png):
    plt = pyplot()
    from .curves import fit_curve
    keys = ("mu", "phi", "z")
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.8))
    any_pt = False
    for eng, runs in runs_by_engine.items():
        c = COLOURS.get(eng)
        I = np.array([num(s.get("I_center")) for s in runs])
        sI = np.array([num(s.get("I_center_err")) for s in runs])
        for ax, k in zip(axes, keys):
            y = np.array([num(s.get(k)) for s in runs])
            sy = np.array([num(s.get(k + "_err")) for s in runs])
            ok = np.isfinite(I) & np.isfinite(y)
            if not ok.any():
                continue
            any_pt = True
            ax.errorbar(I[ok], y[ok], xerr=np.nan_to_num(sI[ok]), yerr=np.nan_to_num(sy[ok]),
                        fmt="o", color=c, label=eng, capsize=2)
            f = fit_curve(I, y, sI, sy)
            if f.success and np.all(np.isfinite(f.beta)):
                xs = np.linspace(0, max(np.nanmax(I[ok]), 1e-3) * 1.1, 50)
                ax.plot(xs, f.predict(xs)[0], "-", color=c, lw=1,
                        label=f"{eng}: {f.beta[0]:.4g} + {f.beta[1]:.3g} I")
    if not any_pt:
        plt.close(fig)
        return None
    for ax, k in zip(axes, keys):
        ax.set_xlabel("I* (from the central shear rate)")
        ax.set_ylabel(k)
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    fig.suptitle("constitutive curves per engine (orthogonal distance regression below I = 0.05)",
                 fontsize=10)
    fig.tight_layout()
    return save(fig, png, dpi=100)


def _profile(path):
    """(y scaled, v_x scaled, err or None) of a run's stored steady profile, or None."""
    from xval.trajectory import open_trajectory
    if "#" in str(path):  # a run kept in a stored reference
        from .reference import read_reference_profile
        return read_reference_profile(path)
    p = Path(path) / "trajectory.h5"
    if not p.exists():
        return None
    try:
        with open_trajectory(p, allow_incomplete=True) as t:
            pr = t.profiles()
            if "y_scaled" in pr and "v_x_scaled" in pr:
                return pr["y_scaled"], pr["v_x_scaled"], pr.get("v_x_scaled_err")
            if "y" not in pr:
                return None
            h0 = t.attr("h0") or 1.0
            v = t.attr("wall_speed") or 1.0
            d = t.attr("d_nominal") or 1.0
            return (pr["y"] - 0.5 * h0) / d, pr["v_x"] / v, None
    except Exception:  # a report never fails on one unreadable file
        return None


def _steady(r) -> bool | None:
    """Whether a run of the report reached a steady state (its summary's ``steady``; None
    when the summary cannot be read)."""
    s = _summary_of(r["path"])
    return None if s is None or s.get("steady") is None else bool(s["steady"])


def _unsteady_runs(rep) -> list[str]:
    """Labels of the report's runs whose summary says ``steady`` false: their stored profile
    is the mean over every shear frame, never to be drawn as a steady profile unlabelled."""
    return [lab for lab, r in rep["runs"].items() if _steady(r) is False]


def _profile_style(r) -> tuple[str, str]:
    """(matplotlib line style, legend label) of one run's profile: solid for a steady window,
    dashed and labelled for a run that is not steady."""
    if _steady(r) is False:
        return "--", f"{r['engine']} NOT steady (all shear frames)"
    return "-", r["engine"]


def _fig_profiles(rep, png):
    """One column per state point (I_e): every engine's steady profile on the common coordinate
    (a run that is not steady dashed and labelled so), and below it the bin-by-bin differences
    a - b of each pair with their bootstrap errors (shown, not tested: the L2 distance is the
    tested number)."""
    plt = pyplot()
    by_I: dict[Any, dict[str, dict]] = {}
    resid: dict[Any, list[dict]] = {}
    for p in rep["points"]:
        for la, lb in p["labels"]:
            for lab in (la, lb):
                by_I.setdefault(p.get("I_nominal"), {})[lab] = rep["runs"][lab]
        l2 = p["quantities"].get("v_x_profile_L2")
        if l2:
            resid.setdefault(p.get("I_nominal"), []).extend(
                dict(pr, engines=p["engines"]) for pr in l2.get("profiles", []) if pr.get("diff"))
    keys = sorted(by_I, key=lambda k: (k is None, k or 0))[:4]
    if not keys:
        return None
    rows = 2 if resid else 1
    fig, axes = plt.subplots(rows, len(keys), figsize=(3.6 * len(keys) + 0.5, 4 + 2.6 * (rows - 1)),
                             squeeze=False, sharey=True, gridspec_kw={"height_ratios": [3, 2][:rows]})
    drawn = unsteady = False
    for ax, key in zip(axes[0], keys):
        for lab, r in by_I[key].items():
            pr = _profile(r["path"])
            if pr is None:
                continue
            y, v, e = (np.asarray(a, np.float64) if a is not None else None for a in pr)
            ok = np.isfinite(y) & np.isfinite(v)  # empty bins would break the line
            y, v, e = y[ok], v[ok], (None if e is None else e[ok])
            c = COLOURS.get(r["engine"])
            ls, label = _profile_style(r)
            unsteady = unsteady or ls != "-"
            seen = {t for t in ax.get_legend_handles_labels()[1]}
            ax.plot(v, y, color=c, lw=1, ls=ls, label=None if label in seen else label)
            if e is not None:
                ax.fill_betweenx(y, v - e, v + e, color=c, alpha=0.2)
            drawn = True
        ax.set_title(f"I_e = {fmt(key, 3)}", fontsize=9)
        ax.set_xlabel("v_x / v_wall")
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    axes[0][0].set_ylabel("(y - y_c) / d")
    if rows == 2:
        for ax, key in zip(axes[1], keys):
            prs = resid.get(key, [])
            many = len(prs) > 3  # many samples: each thin, their mean with its error bold
            for k, pr in enumerate(prs):
                y = np.asarray(pr["y_scaled"], np.float64)
                d = np.asarray([num(x) for x in pr["diff"]])
                e = np.asarray([num(x) for x in pr.get("diff_err") or [None] * len(d)])
                c = f"C{k}"
                ax.plot(d, y, color=c, lw=0.6 if many else 1, alpha=0.5 if many else 1,
                        label=None if many else
                        f"{pr['engines']}: L2 {fmt(num(pr.get('L2')), 2)} (raw {fmt(num(pr.get('L2_raw')), 2)})")
                if np.isfinite(e).any() and not many:
                    ax.fill_betweenx(y, d - e, d + e, color=c, alpha=0.2)
            if many:
                y0 = np.asarray(prs[0]["y_scaled"], np.float64)
                lo = max(min(pr["y_scaled"]) for pr in prs)
                hi = min(max(pr["y_scaled"]) for pr in prs)
                g = y0[(y0 >= lo) & (y0 <= hi)]
                D = np.array([np.interp(g, pr["y_scaled"], [num(x) for x in pr["diff"]]) for pr in prs])
                m, se = D.mean(axis=0), D.std(axis=0, ddof=1) / np.sqrt(len(D))
                ax.plot(m, g, color="k", lw=1.6, label=f"mean over {len(D)} samples, +- its error")
                ax.fill_betweenx(g, m - se, m + se, color="k", alpha=0.2)
            ax.axvline(0, color="0.5", lw=0.8)
            ax.set_xlabel("a - b of v_x / v_wall per bin")
            ax.grid(alpha=0.3)
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize=6)
        axes[1][0].set_ylabel("(y - y_c) / d")
    if not drawn:
        plt.close(fig)
        return None
    fig.suptitle(("velocity profiles: solid = steady window, dashed = run NOT steady (mean over "
                  "every shear frame)\n" if unsteady else "steady velocity profiles ")
                 + "(bands: per-bin standard errors)"
                 + ("\nbelow: bin-by-bin differences a - b (odd parts in a\nsymmetric cell; shown, the L2 is tested)"
                    if rows == 2 else ""),
                 fontsize=9)
    fig.tight_layout()
    return save(fig, png, dpi=100)


def _fig_limits(rep, png):
    """The rigid limit: each quantity against 1/kappa with both fits, the tested engine at 0."""
    plt = pyplot()
    from .verdict import FORMS
    rl = [r for r in rep.get("rigid_limit", []) if r["quantity"] in ("mu", "phi", "z", "z_raw", "I_center")]
    if not rl:
        return None
    fig, axes = plt.subplots(1, len(rl), figsize=(3.6 * len(rl) + 0.5, 3.6), squeeze=False)
    for ax, r in zip(axes[0], rl):
        k = np.array(r["kappa"], np.float64)
        x = 1.0 / k
        ax.errorbar(x, [num(v) for v in r["values"]], yerr=[num(e) for e in r["errors"]], fmt="o",
                    color=COLOURS.get(r["engines"].split(" vs ")[1]), label=r["engines"].split(" vs ")[1])
        xs = np.linspace(0, x.max() * 1.05, 60)
        ks = np.where(xs > 0, 1.0 / np.maximum(xs, 1e-300), np.inf)
        for form, f in r["fits"].items():
            a, b = num(f["limit"]["value"]), num(f["slope"])
            if math.isfinite(a) and math.isfinite(b):
                fx = FORMS[form](ks) if form != "dt" else xs
                ax.plot(xs, a + b * fx, lw=1, ls="-" if form == r["best_form"] else ":",
                        label=f"a + b {form}", color="0.3")
        t = r["tested"]
        ax.errorbar([0], [num(t["value"])], yerr=[num(t["err"]) if t["err"] is not None else 0],
                    fmt="*", ms=10, color=COLOURS.get(r["engines"].split(" vs ")[0]),
                    label=r["engines"].split(" vs ")[0])
        st = (r.get("verdict") or {}).get("status", "no verdict")
        ax.set_title(f"{r['quantity']}: rigid limit {st}", fontsize=9)
        ax.set_xlabel("1 / kappa")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    fig.tight_layout()
    return save(fig, png, dpi=100)


def _fig_resolution(rep, png):
    """z against each method's time resolution: NSCD dt, MD contact time t_c."""
    plt = pyplot()
    pts: dict[str, list[tuple[float, float, float]]] = {}
    for lab, r in rep["runs"].items():
        s = _summary_of(r["path"])
        if s is None:
            continue
        ep = s.get("engine_physics") or {}
        sol = s.get("solver") or {}
        x = ep.get("dt") if r["engine"] == "nscd" else (ep.get("t_c") or sol.get("t_c"))
        if r["engine"] == "nscd" and x is None:
            x = sol.get("dt")
        z, ze = num(s.get("z")), num(s.get("z_err"))
        zw, zwe = num(s.get("z_window")), num(s.get("z_window_err"))
        if x is not None and (math.isfinite(z) or math.isfinite(zw)):
            pts.setdefault(r["engine"], []).append((float(x), z, ze, zw, zwe))
    if not pts:
        return None
    fig, ax = plt.subplots(figsize=(6.2, 4.0))
    for eng, v in pts.items():
        v = np.array(sorted(v), np.float64)
        name = "dt" if eng == "nscd" else "t_c"
        ax.errorbar(v[:, 0], v[:, 1], yerr=np.nan_to_num(v[:, 2]), fmt="o", ls="-", lw=0.8,
                    color=COLOURS.get(eng), label=f"{eng} z (frame contacts; x = {name})")
        if np.isfinite(v[:, 3]).any():
            ax.errorbar(v[:, 0], v[:, 3], yerr=np.nan_to_num(v[:, 4]), fmt="s", ls="--", lw=0.8,
                        mfc="none", color=COLOURS.get(eng), label=f"{eng} z_window (force within the window)")
    ax.set_xscale("log")
    ax.set_xlabel("time resolution [s]: NSCD dt, MD contact time t_c")
    ax.set_ylabel("rattler-free coordination")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title("z and z_window against each method's time resolution\n(z_window is measured "
                 "alike by every engine: it should not depend on dt or t_c)", fontsize=9)
    fig.tight_layout()
    return save(fig, png, dpi=100)


def _fig_cost(rep, png):
    plt = pyplot()
    labs, cost, cols = [], [], []
    for lab, r in rep["runs"].items():
        w, n, s = num(r.get("wall_time_s")), num(r.get("n_particles")), num(r.get("strain"))
        if math.isfinite(w) and n > 0 and s > 0:
            labs.append(lab)
            cost.append(w / (n * s))
            cols.append(COLOURS.get(r["engine"], "0.5"))
    if not labs:
        return None
    # run labels can be long paths: keep their last three parts (engine/point/seed)
    short = ["/".join(str(lb).replace(":", "/").split("/")[-3:]) for lb in labs]
    fig, ax = plt.subplots(figsize=(max(5, 0.45 * len(labs) + 2), 4.6), layout="constrained")
    ax.bar(range(len(labs)), cost, color=cols)
    ax.set_xticks(range(len(labs)))
    ax.set_xticklabels(short, rotation=60, ha="right", fontsize=6)
    ax.set_yscale("log")
    ax.set_ylabel("wall s per disk per unit strain")
    ax.set_title("cost of every run (shear stage)", fontsize=10)
    return save(fig, png, dpi=100)


# --------------------------------------------------------------------------
# page
# --------------------------------------------------------------------------

_INTRO = """<p>This report compares runs of the <b>same plane-shear scene</b> (identical sample:
equal <code>sample_hash</code>) made by different engines: rigid disks with non-smooth contact
dynamics (<b>nscd</b>) and soft-contact molecular dynamics (<b>lammps</b>, <b>liggghts</b>). For
every quantity and state point the difference a &minus; b of the steady-state means is given with
its 90&nbsp;% confidence interval (t quantiles, Welch&ndash;Satterthwaite degrees of freedom from
each run's effective sample count). A quantity <b>passes</b> when the whole interval lies inside
the margin (&plusmn;&Delta;: the two one-sided tests at 5&nbsp;%), <b>fails</b> when the interval
lies entirely outside it, and is <b>inconclusive</b> otherwise: then the runs are too short to
decide, and the next step says how much longer the runs or how many more samples would decide
it, at what cost. Over several points a quantity passes only if every point passes. The overall
verdict is over the quantities every method measures alike, on pairs run with the same contact
physics; descriptive quantities and unlike pairs are shown, not judged.</p>"""


# --------------------------------------------------------------------------
# first screen: the verdict, the quantity x point matrix, the next step
# --------------------------------------------------------------------------

def _g(x, digits: int = 3) -> str:
    """A number as plain text, "–" when there is none."""
    v = num(x)
    return f"{v:.{digits}g}" if math.isfinite(v) else "–"


def _groups(rep) -> dict[str, list[dict]]:
    """The table's rows as the first screen shows them (the grouping of compare.verdict_text):
    ``judged`` (in the overall verdict, with a value at some point), ``nodata`` (in the
    verdict without a value at any point, or marked ``no_data``: not measurable in these
    runs), ``descriptive`` and ``unlike`` (not in the verdict)."""
    table = rep.get("table", [])
    valued = {(q, p["engines"]) for p in rep.get("points", []) for q, d in p["quantities"].items()
              if math.isfinite(num(d["method"].get("diff")))}

    def has_data(r):
        return (has_value(r) or r["status"] != "inconclusive"
                or (r["quantity"], r["engines"]) in valued)
    judged = [r for r in table if r.get("in_verdict", True)]
    rest = [r for r in table if not r.get("in_verdict", True) and not r.get("no_data")]
    desc = [r for r in rest if r.get("kind") == "descriptive"]
    return {"judged": [r for r in judged if has_data(r)],
            "nodata": [r for r in judged if not has_data(r)] + [r for r in table if r.get("no_data")],
            "descriptive": desc,
            "unlike": [r for r in rest if r not in desc]}


def _status_of(statuses) -> str:
    """The verdict over several rows, as the overall verdict combines them: fail if one
    fails, pass if all pass, else inconclusive."""
    st = list(statuses)
    if "fail" in st:
        return "fail"
    return "pass" if st and all(x == "pass" for x in st) else "inconclusive"


def _margin_text(r) -> str:
    """The row's margin as declared: absolute, relative to the reference level, or both."""
    t = r.get("tolerance") or {}
    a, rel = t.get("abs"), t.get("rel")
    if a is not None and rel is not None:
        return f"&plusmn;max({_g(a)}, {_g(100 * rel)} %)"
    if rel is not None:
        return f"&plusmn;{_g(100 * rel)} %"
    return f"&plusmn;{_g(a if a is not None else r.get('margin'))}"


def _diff_text(v) -> str:
    """``a - b +- standard error`` of a verdict dict (plain text)."""
    d, e = num(v.get("diff")), num(v.get("diff_err"))
    if not math.isfinite(d):
        return "no data"
    return f"{d:+.3g} \u00b1 {e:.2g}" if math.isfinite(e) else f"{d:+.3g} \u00b1 n/a"


def _point_unsteady(rep, p) -> bool:
    """Whether a run of the point's pairs is not steady (its summary says so)."""
    return any(_steady(rep["runs"][lab]) is False for pair in p.get("labels", []) for lab in pair
               if lab in rep.get("runs", {}))


def _cell(v, span: int = 1, note: str = "", nodata: str = "no data") -> str:
    """One matrix cell: the mark, a - b +- error; the 90 % interval, margin and reason on hover."""
    st = v.get("status", "inconclusive")
    ci = v.get("ci") or [None, None]
    tip = (f"{st}: 90 % CI [{_g(ci[0])}, {_g(ci[1])}], margin \u00b1{_g(v.get('margin'))}; "
           f"{v.get('reason', '')}")
    nx = v.get("next")
    if nx:
        tip += f"; next: {nx.get('text', '')}"
    txt = _diff_text(v)
    cls = "nodata" if txt == "no data" else st
    body = f"{STATUS_MARK.get(st, '?')} {escape(txt)}" if cls != "nodata" else escape(nodata)
    return (f"<td class='c-{cls}'" + (f" colspan='{span}'" if span > 1 else "")
            + f" title='{escape(tip)}'>{body}"
            + (f" <small>{escape(note)}</small>" if note else "") + "</td>")


def _columns(rep, rows) -> list[tuple[str, list[dict]]]:
    """(engine pair, its points in I_e then kappa order) for every pair with a judged row,
    like-for-like pairs first."""
    engs: list[str] = []
    for r in rows:
        if r["engines"] not in engs:
            engs.append(r["engines"])
    # like-for-like pairs first (unlike ones are here only with --allow-unlike)
    unl = {r["engines"] for r in rows if not r.get("like_for_like", True)}
    engs.sort(key=lambda e: e in unl)

    def key(p):
        i, k = num(p.get("I_nominal")), num(p.get("kappa"))
        return (i if math.isfinite(i) else math.inf, k if math.isfinite(k) else math.inf)
    return [(e, sorted((p for p in rep.get("points", []) if p["engines"] == e), key=key))
            for e in engs]


def _point_label(p, pts) -> str:
    """``I_e = 0.02``, with kappa (or a count) where the pair has several points at one I_e."""
    lab = f"I_e = {_g(p.get('I_nominal'))}"
    same = [x for x in pts if _g(x.get("I_nominal")) == _g(p.get("I_nominal"))]
    if len(same) > 1:
        ks = {_g(x.get("kappa")) for x in same}
        lab += (f", \u03ba {_g(p.get('kappa'))}" if len(ks) == len(same)
                else f" ({same.index(p) + 1})")
    return lab


def _spans_points(r, point_qs) -> bool:
    """Whether a row's verdict is not a per-point one (curve parameters, rigid limit)."""
    return (r["quantity"] not in point_qs
            or (r.get("tolerance") or {}).get("applies") == "rigid_limit")


def _matrix_html(rep, g) -> str:
    """The judged quantities (rows) against the points (columns), grouped by engine pair."""
    rows = g["judged"] + g["nodata"]
    inv = [r for r in rows if r.get("in_verdict", True)]
    if not g["judged"]:
        why = (f"no judged quantity has a value at any point ({len(g['nodata'])} rows: "
               "&lsquo;No data&rsquo; below)" if g["nodata"] else
               "no quantity is judged" + (f": {escape(rep['verdict_reason'])}"
                                          if rep.get("verdict_reason") else ""))
        return f"<p id='verdict-matrix'><i>{why[0].upper() + why[1:]}.</i></p>"
    cols = _columns(rep, inv)
    rows = [r for r in rows if r["engines"] in {e for e, _ in cols}]
    point_qs = {q for p in rep.get("points", []) for q in p["quantities"]}
    h1 = ["<th rowspan='2'>quantity</th><th rowspan='2'>margin</th><th rowspan='2'>verdict</th>"]
    h2 = []
    for eng, pts in cols:
        unl = any(not r.get("like_for_like", True) for r in rows if r["engines"] == eng)
        h1.append(f"<th colspan='{max(1, len(pts))}'>{escape(eng)}"
                  + (" <small class='warn' title='not like for like: included by --allow-unlike'>"
                     "(unlike)</small>" if unl else "") + "</th>")
        h2 += [f"<th>{escape(_point_label(p, pts))}"
               + (" <small class='warn'>not steady</small>" if _point_unsteady(rep, p) else "")
               + "</th>" for p in pts] or ["<th>&ndash;</th>"]
    body = []
    judged_qs = {r["quantity"] for r in g["judged"]}
    for q in dict.fromkeys(r["quantity"] for r in rows):
        if q not in judged_qs:
            continue  # no data anywhere: folded below
        qrows = {r["engines"]: r for r in rows if r["quantity"] == q}
        first = next(iter(qrows.values()))
        inq = [r for r in qrows.values() if r.get("in_verdict", True)]
        st = _status_of(r["status"] for r in inq)
        c = sum(r.get("counts", {}).get(st, 0) for r in inq)
        n = sum(r.get("points", 0) for r in inq)
        tds = [f"<th class='q' title='{escape(first.get('kind_reason', ''))}'>{escape(q)}</th>"
               f"<td class='m'>{_margin_text(first)}</td>"
               f"<td class='c-{st}'><b>{STATUS_MARK[st]} {st}</b> <small>{c}/{n}</small></td>"]
        for eng, pts in cols:
            r = qrows.get(eng)
            span = max(1, len(pts))
            if r is None:
                tds.append(f"<td class='c-nodata' colspan='{span}'>not judged</td>")
            elif _spans_points(r, point_qs):
                what = ("rigid limit" if (r.get("tolerance") or {}).get("applies") == "rigid_limit"
                        else f"curves over {len(pts)} points")
                tds.append(_cell({**r["worst"], "next": r.get("next")}, span, what))
            else:
                tds += [_cell({**p["quantities"][q]["method"], "next": p["quantities"][q].get("next")},
                              nodata="not steady" if _point_unsteady(rep, p) else "no data")
                        if q in p["quantities"] else "<td class='c-nodata'>not judged</td>"
                        for p in pts]
        body.append("<tr>" + "".join(tds) + "</tr>")
    return ("<div class='scroll'><table id='verdict-matrix'><tr>" + "".join(h1) + "</tr><tr>"
            + "".join(h2) + "</tr>" + "".join(body) + "</table></div>"
            "<p class='legend'>Each cell: a &minus; b &plusmn; its standard error at that point; "
            f"{STATUS_MARK['pass']} pass when the 90 % interval lies inside &plusmn;margin, "
            f"{STATUS_MARK['fail']} fail when it lies outside, ? inconclusive (hover a cell for "
            "its interval and reason). The verdict column counts the points that agree with it.</p>")


#: the first screen's style (after the shared one: it overrides the page width)
_CSS = ("body{max-width:1360px;margin:0.4em auto}"
        "#first-screen h1{font-size:1.35em;margin:0.2em 0}"
        "#verdict-line{font-size:1.2em;padding:6px 10px;margin:0.3em 0}"
        ".sub,.legend{margin:0.3em 0}.legend{font-size:12px;color:#444}"
        ".scroll{overflow-x:auto}"
        "#verdict-matrix td,#verdict-matrix th{padding:2px 6px;white-space:nowrap;font-size:13px}"
        "#verdict-matrix th.q{text-align:left}"
        + "".join(f".c-{k}{{background:{v}}}" for k, v in STATUS_BG.items())
        + ".c-nodata{color:#777;background:#f4f4f4}"
        "#next-step{background:#eef3fb;border:1px solid #9ab;padding:4px 10px;margin:0.4em 0}"
        "#next-step ul{margin:0.2em 0;padding-left:1.4em}"
        "details{margin:0.4em 0}summary{cursor:pointer;font-weight:bold}.warn{color:#a30}")


def _all_steps(eng: str, rows: list[dict]) -> str:
    """One engine pair's step that covers every reachable inconclusive row's own: the longest
    of their extensions, or the most of their added sample pairs (HTML line, or "")."""
    nxs = [r["next"] for r in rows if r["next"].get("action") != "unreachable"]
    ext = [(num(n.get("extend_to_strain")), num(n.get("extend_s"))) for n in nxs]
    ext = [e for e in ext if math.isfinite(e[0])]
    add = [(int(n.get("add_samples") or 0), num(n.get("replicas_s"))) for n in nxs]
    add = [a for a in add if a[0] > 0]
    if not ext and not add:
        return ""
    cores = max((int(n.get("cores") or 1) for n in nxs), default=1)
    opts = []
    if ext:
        strain = max(e[0] for e in ext)
        # two significant digits, without an exponent (120, not 1.2e+02)
        st = f"{float(f'{strain:.2g}'):.0f}" if strain >= 10 else f"{strain:.2g}"
        opts.append(f"extend every run to strain {st} "
                    f"({_minutes(max(e[1] for e in ext))} on {cores} cores)")
    if add:
        k = max(a[0] for a in add)
        opts.append(f"add {k} sample pair{'s' * (k > 1)} ({_minutes(max(a[1] for a in add))})")
    n = len(nxs)
    return (f"<li class='all'><b>{escape(eng)}</b>: {escape(' or '.join(opts))} <small>(covers the "
            f"steps of its {n} inconclusive row{'s' * (n > 1)} that can decide)</small></li>")


def _step_cost(nx) -> float:
    v = [x for x in (num(nx.get("extend_s")), num(nx.get("replicas_s"))) if math.isfinite(x)]
    return min(v) if v else -1.0


def _unsteady_steps(rep, engs) -> dict[str, dict]:
    """step text -> point, for every point of the pairs ``engs`` with a run that is not
    steady (the next step of its quantities without a value: the extension)."""
    out: dict[str, dict] = {}
    for p in rep.get("points", []):
        for d in p["quantities"].values():
            t = (d.get("next") or {}).get("text", "")
            if p["engines"] in engs and t.startswith("not steady"):
                out.setdefault(t, p)
    return out


def _next_html(rep, g, most: int = 3) -> str:
    """The next step under the matrix: first the extension of points whose runs are not
    steady (they measure nothing), then per engine pair the one step that covers its rows'
    own (the longest extension, the most added samples), then the distinct steps of the
    judged inconclusive rows with the quantities each decides, an unreachable one first, then
    the costliest; rows without a value in these runs are counted (their lines are folded)."""
    rows = g["judged"] + g["nodata"]
    steps: dict[str, list[dict]] = {}
    for r in rows:
        nx = r.get("next")
        # a step that only says the quantity has no value in these runs is the fold's
        if nx and r["status"] == "inconclusive" and nx.get("action") not in ("rerun", "none"):
            steps.setdefault(nx["text"], []).append(r)
    unsteady = _unsteady_steps(rep, {r["engines"] for r in rows if r.get("in_verdict", True)})
    open_rows = [r for r in g["judged"] if r["status"] == "inconclusive" and not r.get("next")]
    tail = ""
    nd = len(g["nodata"])
    if nd:
        tail += (f"<li><small>{nd} row{'s' * (nd > 1)} without a value in these runs "
                 "(not measured, not measurable or not steady): &lsquo;No data&rsquo; below</small></li>")
    for r in open_rows[:2]:  # no step computed (curve fits): the verdict's own reason says how far
        tail += (f"<li><b>{escape(r['quantity'])}</b> <small>({escape(r['engines'])})</small>: no step "
                 f"computed; {escape((r.get('worst') or {}).get('reason', ''))}</li>")
    if len(open_rows) > 2:
        tail += (f"<li><small>{len(open_rows) - 2} more rows without a computed step: "
                 "&lsquo;Every row of the verdict table&rsquo; below</small></li>")
    if not steps and not unsteady:
        v = rep.get("verdict")
        if v == "fail":
            fails = [f"{r['quantity']} ({r['engines']})" for r in rows if r["status"] == "fail"]
            txt = ("none to decide: " + ", ".join(fails) + " differ by more than the margin; "
                   "check the runs' physics and settings (below) before rerunning")
        elif v == "pass":
            txt = "none: every judged quantity is decided"
        else:
            txt = "none computed for these runs' inconclusive rows (each one's reason below)"
        return (f"<div id='next-step'><b>Next step:</b> {escape(txt)}"
                + (f"<ul>{tail}</ul>" if tail else "") + "</div>")
    lines = [f"<li><b>{escape(p['engines'])}, I_e = {_g(p.get('I_nominal'))}</b>: {escape(t)}</li>"
             for t, p in list(unsteady.items())[:2]]
    by_eng: dict[str, list[dict]] = {}
    for rs in steps.values():
        for r in rs:
            by_eng.setdefault(r["engines"], []).append(r)
    # the covering step, where a pair has several steps of its own
    lines += [x for x in (_all_steps(eng, rs) for eng, rs in
                          sorted(by_eng.items(), key=lambda kv: not kv[1][0].get("like_for_like", True))
                          if len({r["next"]["text"] for r in rs}) > 1) if x]
    # costliest first (to 10 s: equal costs keep the table's order), an unreachable step
    # (the quantity will not decide) before all
    order = sorted(steps.items(), key=lambda kv: -round(max(_step_cost(r["next"]) for r in kv[1]), -1))
    order.sort(key=lambda kv: kv[1][0]["next"].get("action") != "unreachable")
    for text, rs in order[:most]:
        qs = ", ".join(dict.fromkeys(r["quantity"] for r in rs))
        engs = ", ".join(dict.fromkeys(r["engines"] for r in rs))
        lines.append(f"<li><b>{escape(qs)}</b> <small>({escape(engs)})</small>: {escape(text)}</li>")
    more = len(order) - most
    if more > 0:
        tail = (f"<li><small>{more} more step{'s' * (more > 1)}: "
                "&lsquo;Every row of the verdict table&rsquo; below</small></li>") + tail
    return (f"<div id='next-step'><b>Next step</b> <small>(from these runs' measured rates; "
            f"every point must decide)</small>"
            f"<ul>{''.join(lines)}{tail}</ul></div>")


def _summary_line(rep, g) -> str:
    judged = [r for r in g["judged"] + g["nodata"] if r.get("in_verdict", True)]
    engs = ", ".join(dict.fromkeys(r["engines"] for r in judged))
    npts = len({(p["engines"], p["point"]) for p in rep.get("points", [])
                if p["engines"] in {r["engines"] for r in judged}})
    c = {s: sum(r["status"] == s for r in judged) for s in ("pass", "fail", "inconclusive")}
    folded = [f"{len(g['descriptive'])} descriptive rows" if g["descriptive"] else "",
              f"{len({r['engines'] for r in g['unlike']})} unlike pair(s)" if g["unlike"] else "",
              f"{len(g['nodata'])} rows with no data" if g["nodata"] else ""]
    folded = [f for f in folded if f]
    if not judged:
        return ""
    which = " (unlike pairs included: --allow-unlike)" if rep.get("allow_unlike") else ""
    nq = len({r["quantity"] for r in g["judged"]})
    return (f"<p class='sub'>In the verdict: {len(judged)} rows (quantity and engine pair) of "
            f"quantities measured alike, on {escape(engs)}{which}, at {npts} point{'s' * (npts != 1)}: "
            f"{c['pass']} pass, {c['fail']} fail, {c['inconclusive']} inconclusive; the "
            f"{nq} quantit{'ies' if nq != 1 else 'y'} with data below."
            + (f" Folded further down: {', '.join(folded)}." if folded else "") + "</p>")


def _first_screen(rep, g) -> str:
    v = rep.get("verdict", "inconclusive")
    why = (f"<br><small>{escape(rep['verdict_reason'])}</small>" if rep.get("verdict_reason") else "")
    return (f"<section id='first-screen'><h1>xval comparison</h1>"
            f"<p id='verdict-line' style='background:{STATUS_BG.get(v, '#fff')}'>"
            f"Verdict: <b><span id='verdict'>{escape(v)}</span></b> &mdash; {escape(MEANING.get(v, ''))}"
            f"{why}</p>{_summary_line(rep, g)}{_matrix_html(rep, g)}{_next_html(rep, g)}</section>")


# --------------------------------------------------------------------------
# folded below: rows with no data, descriptive quantities, unlike pairs
# --------------------------------------------------------------------------

def _row_line(r) -> str:
    """One row in one line (plain text): status, deciding point's a - b +- error, margin, points."""
    w = r.get("worst") or {}
    c = r.get("counts") or {}
    if not math.isfinite(num(w.get("diff"))):
        return f"{r['quantity']} ({r['engines']}): no data: {w.get('reason', '')}"
    return (f"{r['quantity']} ({r['engines']}): {r['status']}, {_diff_text(w)} at the deciding "
            f"point, margin \u00b1{_g(w.get('margin'), 2)}, {c.get(r['status'], 0)}/{r.get('points', 0)} "
            f"points {r['status']}")


def _folds_html(rep, g) -> str:
    out = []
    if g["nodata"]:
        out.append(details(
            f"No data: {len(g['nodata'])} rows without a value at any point (quantities these "
            "runs did not measure or cannot identify, curves without usable points)",
            "<ul>" + items(f"{r['quantity']} ({r['engines']}): {(r.get('worst') or {}).get('reason', '')}"
                           for r in g["nodata"]) + "</ul>", "fold-nodata"))
    if g["descriptive"]:
        whys = list(dict.fromkeys(r.get("kind_reason", "") for r in g["descriptive"]))
        out.append(details(
            f"Descriptive quantities: {len(g['descriptive'])} rows, shown and not in the verdict "
            "(the methods define them differently)",
            "<ul>" + items(_row_line(r) for r in g["descriptive"]) + "</ul>"
            + "".join(f"<p><b>why:</b> {escape(w)}</p>" for w in whys if w), "fold-descriptive"))
    if g["unlike"]:
        lines = []
        for eng in dict.fromkeys(r["engines"] for r in g["unlike"]):
            rs = [r for r in g["unlike"] if r["engines"] == eng]
            st = {s: sum(r["status"] == s for r in rs) for s in ("pass", "fail", "inconclusive")}
            vals = "; ".join(f"{r['quantity']} {r['status']} {_diff_text(r.get('worst') or {})}"
                             for r in rs if math.isfinite(num((r.get("worst") or {}).get("diff"))))
            lines.append(f"{eng}: {'; '.join(rs[0].get('unlike') or ['unlike'])} \u2014 "
                         f"{st['pass']} pass, {st['fail']} fail, {st['inconclusive']} inconclusive"
                         f"{': ' + vals if vals else ''}")
        out.append(details(
            f"Unlike pairs: {len(lines)}, not in the verdict (their contact physics differ; "
            "--allow-unlike to include them)",
            "<ul>" + items(lines) + "</ul>", "fold-unlike"))
    return "\n".join(out)


def _table_html(rep):
    head = ("quantity", "engines", "kind", "in verdict", "verdict", "points", "margin &Delta;",
            "deciding point: a &minus; b [90 % CI]", "why (deciding point)", "next step")
    rows = []
    for r in rep["table"]:
        w = r["worst"]
        ci = w.get("ci") or [None, None]
        rows.append(
            f"<tr style='background:{STATUS_BG.get(r['status'], '#fff')}'>"
            f"<td>{escape(r['quantity'])}</td><td>{escape(r['engines'])}</td>"
            f"<td>{escape(str(r.get('kind', '')))}</td>"
            f"<td>{'yes' if r.get('in_verdict', True) else 'no'}</td>"
            f"<td><b>{r['status']}</b></td><td>{_counts(r)}</td><td>{fmt(r['margin'], 3)}</td>"
            f"<td>{fmt(w.get('diff'), 3)} [{fmt(ci[0], 3)}, {fmt(ci[1], 3)}]</td>"
            f"<td>{escape(w.get('reason', ''))}</td>"
            f"<td>{escape((r.get('next') or {}).get('text', ''))}</td></tr>")
    return table(head, rows, "verdict-table")


def _counts(r) -> str:
    c = r.get("counts") or {}
    parts = [f"{c[k]} {k}" for k in ("pass", "fail", "inconclusive") if c.get(k)]
    return f"{r['points']}" + (f"<br><small>{', '.join(parts)}</small>" if parts else "")


def _energy_text(eb: dict | None) -> str:
    """closure (residual / work put in) +- its error, or why there is none."""
    eb = eb or {}
    c = num(eb.get("closure"))
    if not math.isfinite(c):
        return str(eb.get("status") or "not recorded")
    e = num(eb.get("closure_err"))
    txt = f"closure {c:.2g}" + (f" +- {e:.2g}" if math.isfinite(e) and e > 0 else "")
    return txt + f" ({eb.get('estimator')})" if eb.get("estimator") else txt


def _runs_html(rep):
    head = ("run", "engine", "N", "strain", "wall s", "sample_hash", "physics_hash", "energy balance",
            "engine physics", "versions")
    rows = []
    for lab, r in rep["runs"].items():
        # plain text, escaped once below (fmt returns HTML: escaping it again showed &#x27;)
        ep = ", ".join(f"{k}={plain(v)}" for k, v in (r.get("engine_physics") or {}).items())
        ver = ", ".join(f"{k} {v}" for k, v in (r.get("version") or {}).items() if k != "platform")
        rows.append(f"<tr><td>{escape(lab)}<br><small>{escape(str(r['path']))}</small></td>"
                    f"<td>{r['engine']}</td><td>{fmt(r.get('n_particles'))}</td>"
                    f"<td>{fmt(r.get('strain'), 3)}</td><td>{fmt(r.get('wall_time_s'), 3)}</td>"
                    f"<td><code>{r['sample_hash']}</code></td><td><code>{r['physics_hash']}</code></td>"
                    f"<td><small>{escape(_energy_text(r.get('energy_balance')))}</small></td>"
                    f"<td><small>{escape(ep)}</small></td><td><small>{escape(ver)}</small></td></tr>")
    return table(head, rows)


def _points_html(rep):
    head = ("engines", "I_e", "quantity", "a", "b", "a &minus; b [90 % CI]", "verdict", "samples",
            "material test")
    rows = []
    for p in rep["points"]:
        for q, d in p["quantities"].items():
            m = d["method"]
            s0 = d["samples"][0]
            a = f"{fmt(s0['a'])} &plusmn; {fmt(s0['a_err'], 2)}"
            b = f"{fmt(s0['b'])} &plusmn; {fmt(s0['b_err'], 2)}"
            mat = d.get("material")
            mtxt = f"{mat['status']} (replica scatter {fmt(mat['diff_err'], 2)})" if mat else "needs &ge; 2 replicas"
            ci = m["ci"]
            rows.append(f"<tr style='background:{STATUS_BG.get(m['status'], '#fff')}'>"
                        f"<td>{escape(p['engines'])}</td><td>{fmt(p.get('I_nominal'), 3)}</td>"
                        f"<td>{q}</td><td>{a}</td><td>{b}</td>"
                        f"<td>{fmt(m['diff'], 3)} [{fmt(ci[0], 3)}, {fmt(ci[1], 3)}]</td>"
                        f"<td>{m['status']}</td><td>{d['n_samples']}</td><td>{mtxt}</td></tr>")
    return table(head, rows)


def _curves_html(rep) -> str:
    """Per curve family: each engine's parameters with errors, and the difference's verdicts."""
    fams = rep.get("curves") or []
    if not fams:
        return "<p><i>No curve: the comparison has fewer than two state points per engine pair.</i></p>"
    head = ("engines", "points", "quantity", "a", "b", "a &minus; b [90 % CI]", "verdict")
    rows = []
    for c in fams:
        for q, pvs in c["verdicts"].items():
            for pt, v in pvs:
                par = (c.get("parameters") or {}).get(q)
                if par:
                    a = f"{fmt(par['a']['value'])} &plusmn; {fmt(par['a']['err'], 2)}"
                    b = f"{fmt(par['b']['value'])} &plusmn; {fmt(par['b']['err'], 2)}"
                else:
                    a = b = escape(pt)
                ci = v["ci"]
                rows.append(f"<tr style='background:{STATUS_BG.get(v['status'], '#fff')}'>"
                            f"<td>{escape(c['engines'])}</td><td>{c['points']}</td><td>{q}</td>"
                            f"<td>{a}</td><td>{b}</td>"
                            f"<td>{fmt(v['diff'], 3)} [{fmt(ci[0], 3)}, {fmt(ci[1], 3)}]</td>"
                            f"<td>{v['status']}</td></tr>")
    return ("<p>Each engine's mu(I*) = mu_0 + b I* and phi(I*) = phi_0 &minus; a I* (orthogonal "
            "distance regression below I* = 0.05, errors in both variables); rows <code>*_at_I</code> "
            "read both curves at the mean I* of the two engines at each point.</p>"
            + table(head, rows, "curve-table"))


def write_report(rep: dict[str, Any], out: Path, command: str = "") -> Path:
    """Write ``report.json``, ``figures/*.png`` and ``report.html`` into ``out``; return the page.

    Files are written to temporary names and renamed, the page last.
    """
    out = Path(out)
    figs = out / "figures"
    figs.mkdir(parents=True, exist_ok=True)
    rep = dict(rep)
    rep["command"] = command
    runs_by_engine: dict[str, list[dict]] = {}
    # the curves need each run's summary: read them back from the paths
    for lab, r in rep["runs"].items():
        s = _summary_of(r["path"])
        if s is not None:
            runs_by_engine.setdefault(r["engine"], []).append(s)
    f_diff = _fig_differences(rep, figs / "differences.png")
    f_curves = _fig_curves(runs_by_engine, figs / "curves.png")
    f_prof = _fig_profiles(rep, figs / "profiles.png")
    f_cost = _fig_cost(rep, figs / "cost.png")
    f_lim = _fig_limits(rep, figs / "rigid_limit.png")
    f_res = _fig_resolution(rep, figs / "z_resolution.png")
    rep["figures"] = [str(p.relative_to(out)) for p in (f_diff, f_curves, f_prof, f_cost, f_lim, f_res)
                      if p]
    atomic_write_text(out / "report.json", json_text(rep))
    notes = items(rep.get("notes", []), empty="none")
    g = _groups(rep)
    unsteady = _unsteady_runs(rep)
    prof_alt = ("v_x / v_wall against (y - y_c) / d per point: solid, the steady window of each run"
                + ("; dashed, runs NOT steady (mean over every shear frame, not a steady profile)"
                   if unsteady else "") + "; below, bin-by-bin differences")
    prof_warn = (f"<p class='warn' id='unsteady-profiles'><b>Not steady</b> (drawn dashed and "
                 f"labelled: their profile is the mean over every shear frame, not a steady "
                 f"profile): {escape(', '.join(unsteady))}</p>" if unsteady else "")
    body = f"""{_first_screen(rep, g)}
<h2>Folded: what is not in the verdict</h2>
{_folds_html(rep, g)}
{details("Every row of the verdict table (report.json's <code>table</code>), with its reason and next step",
         _table_html(rep), "fold-table")}
{_INTRO}
<h2>Differences against the margins</h2>
{img(f_diff, "difference / margin per quantity and point, with 90 % intervals")}
<h2>Notes on like-for-like physics</h2><ul id="notes">{notes}</ul>
<h2>Constitutive curves</h2>
{img(f_curves, "mu(I*), phi(I*), z(I*) per engine, errors in both variables")}
{_curves_html(rep)}
<h2>Velocity profiles</h2>
{prof_warn}
{img(f_prof, prof_alt)}
<p>The tested number is the L2 distance of the two profiles on the bins of run b (run a
interpolated onto them), debiased for the runs' noise (<code>v_x_profile_L2</code> in the verdict
table; error by a moving-block bootstrap over each run's frames). The bin-by-bin differences are
shown, not tested: dozens of correlated bins would make a bin-wise test nearly always
inconclusive.</p>
<h2>Rigid limit (MD at several kappa)</h2>
{img(f_lim, "each quantity against 1/kappa with a + b/kappa and a + b/sqrt(kappa); NSCD at 1/kappa = 0")}
<h2>Coordination against time resolution</h2>
{img(f_res, "z (frame contacts) and z_window (pairs that carried force within the window) against NSCD dt and MD contact time t_c")}
<h2>Every point</h2>
{details("Every quantity at every point: both runs' values, the difference, the material test",
         _points_html(rep), "fold-points")}
<h2>Cost</h2>
{img(f_cost, "wall seconds per disk per unit strain of every run")}
<h2>Runs, scenes and versions</h2>
{_runs_html(rep)}
<p>Command: <code>{escape(command)}</code></p>"""
    html = page(f"xval comparison: {rep['verdict']}", body, cell_css="font-size:13px;vertical-align:top",
                extra_css="code{font-size:12px}" + _CSS)
    atomic_write_text(out / "report.html", html)
    return out / "report.html"


def _summary_of(path: str) -> dict | None:
    p = Path(str(path).split("#")[0])
    if p.name == "reference.json":
        label = str(path).split("#", 1)[1] if "#" in str(path) else None
        try:
            ref = json.loads(p.read_text())
        except (OSError, json.JSONDecodeError):
            return None
        for r in ref.get("runs", []):
            if r.get("label") == label:
                return r["summary"]
        return None
    s = p / "summary.json"
    try:
        return json.loads(s.read_text())
    except (OSError, json.JSONDecodeError):
        return None
