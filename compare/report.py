"""The comparison report: ``report.json``, PNG figures, and one self-contained HTML page.

The page works offline (figures embedded as base64 PNG, no script, no external
style) and starts with the verdict table; then the difference of every
quantity at every point with its 90 % interval against the margin, the
constitutive curves per engine, the velocity profiles side by side, the cost of
every run, the notes on like-for-like physics, and the exact runs (paths,
hashes, versions) behind every number.
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from xval.engine_api import atomic_write_text, json_text
from xval.engines import ENGINES

from .html import STATUS_BG, escape, fmt, img, items, num, page, table
from .plotting import COLOURS, pyplot, save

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


def _fig_profiles(rep, png):
    """One column per state point (I_e): every engine's steady profile on the common coordinate,
    and below it the bin-by-bin differences a - b of each pair with their bootstrap errors
    (shown, not tested: the L2 distance is the tested number)."""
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
    drawn = False
    for ax, key in zip(axes[0], keys):
        for lab, r in by_I[key].items():
            pr = _profile(r["path"])
            if pr is None:
                continue
            y, v, e = (np.asarray(a, np.float64) if a is not None else None for a in pr)
            ok = np.isfinite(y) & np.isfinite(v)  # empty bins would break the line
            y, v, e = y[ok], v[ok], (None if e is None else e[ok])
            c = COLOURS.get(r["engine"])
            ax.plot(v, y, color=c, lw=1, label=r["engine"])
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
            for k, pr in enumerate(resid.get(key, [])):
                y = np.asarray(pr["y_scaled"], np.float64)
                d = np.asarray([num(x) for x in pr["diff"]])
                e = np.asarray([num(x) for x in pr.get("diff_err") or [None] * len(d)])
                c = f"C{k}"
                ax.plot(d, y, color=c, lw=1,
                        label=f"{pr['engines']}: L2 {fmt(num(pr.get('L2')), 2)} (raw {fmt(num(pr.get('L2_raw')), 2)})")
                if np.isfinite(e).any():
                    ax.fill_betweenx(y, d - e, d + e, color=c, alpha=0.2)
            ax.axvline(0, color="0.5", lw=0.8)
            ax.set_xlabel("a - b of v_x / v_wall per bin")
            ax.grid(alpha=0.3)
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize=6)
        axes[1][0].set_ylabel("(y - y_c) / d")
    if not drawn:
        plt.close(fig)
        return None
    fig.suptitle("steady velocity profiles (bands: per-bin standard errors)"
                 + ("\nbelow: bin-by-bin differences a - b,\nbootstrap errors (not tested)" if rows == 2 else ""),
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
decide, and the table says by which factor the strain or the number of replicas would have to
grow. Over several points a quantity passes only if every point passes.</p>"""


def _table_html(rep):
    head = ("quantity", "engines", "verdict", "points", "margin &Delta;",
            "deciding point: a &minus; b [90 % CI]", "why (deciding point)")
    rows = []
    for r in rep["table"]:
        w = r["worst"]
        ci = w.get("ci") or [None, None]
        rows.append(
            f"<tr style='background:{STATUS_BG.get(r['status'], '#fff')}'>"
            f"<td>{escape(r['quantity'])}</td><td>{escape(r['engines'])}</td>"
            f"<td><b>{r['status']}</b></td><td>{_counts(r)}</td><td>{fmt(r['margin'], 3)}</td>"
            f"<td>{fmt(w.get('diff'), 3)} [{fmt(ci[0], 3)}, {fmt(ci[1], 3)}]</td>"
            f"<td>{escape(w.get('reason', ''))}</td></tr>")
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
        ep = ", ".join(f"{k}={fmt(v, 3)}" for k, v in (r.get("engine_physics") or {}).items())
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
    body = f"""<h1>xval comparison &mdash; verdict: <span id="verdict" style="background:{STATUS_BG.get(rep['verdict'], '#fff')}">{rep['verdict']}</span></h1>
<h2>Verdict table</h2>
{_table_html(rep)}
{_INTRO}
<h2>Differences against the margins</h2>
{img(f_diff, "difference / margin per quantity and point, with 90 % intervals")}
<h2>Notes on like-for-like physics</h2><ul id="notes">{notes}</ul>
<h2>Constitutive curves</h2>
{img(f_curves, "mu(I*), phi(I*), z(I*) per engine, errors in both variables")}
{_curves_html(rep)}
<h2>Velocity profiles</h2>
{img(f_prof, "steady v_x / v_wall against (y - y_c) / d per point; below, bin-by-bin differences")}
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
{_points_html(rep)}
<h2>Cost</h2>
{img(f_cost, "wall seconds per disk per unit strain of every run")}
<h2>Runs, scenes and versions</h2>
{_runs_html(rep)}
<p>Command: <code>{escape(command)}</code></p>"""
    html = page(f"xval comparison: {rep['verdict']}", body, cell_css="font-size:13px;vertical-align:top",
                extra_css="code{font-size:12px}")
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
