"""Work-precision analysis of an ``xval bench`` sweep: cost and error of every setting.

Reads only the sweep's index (``sweep.json``), the runs' ``summary.json`` and
``scene.toml``, and the steady profiles in each run's ``trajectory.h5``
(``/profiles``). No engine, no second statistics: estimates are the summaries'
own values and standard errors (:func:`compare.verdict.estimate_from_summary`),
the MD rigid limit is :func:`compare.verdict.best_extrapolation`.

* **Point**: one engine and one setting (all replicas of it). Value of a
  quantity = mean over the replicas; its error = the replicas' own errors
  combined (sqrt(sum err^2) / n) when every replica has one, else the scatter
  of the replicas (sd / sqrt(n), n >= 2), else NaN (a run too short for its own
  error, ``too_short`` in its summary).
* **Cost** [s per disk per unit strain]: shear-stage wall time
  (``wall_time_s``) / (``n_particles`` * shear ``strain``), mean over replicas;
  one core (the bench runs ``--workers 1``), the machine's load recorded per point
  (mean load1 and runnable threads over its runs, ``load``): on a shared machine a
  run's wall time grows with the others' load, so compare costs at like loads.
* **Reference** (one per scene, shared by both methods): ``"nscd"`` (default)
  the tightest NSCD setting (smallest dt, then tolerance, then largest
  iter_max), or ``"md_rigid"`` the MD rigid limit kappa -> infinity fitted per
  quantity over the kappa points at the smallest dt_fraction (best of the
  1/kappa and 1/sqrt(kappa) forms). Both are computed and their agreement
  reported in combined standard errors; the profile error needs the NSCD one.
* **Errors** against the reference, each ``{"bias", "err"}``: bias = value -
  reference, err = sqrt(err^2 + err_ref^2) (the runs share one sample: the
  combined error is conservative); for the v_x profile (``v_x_scaled`` on
  ``y_scaled``, interpolated to the reference's bins) ``bias`` is the L2
  distance sqrt(mean (v - v_ref)^2) and ``err`` its noise floor sqrt(mean
  (e^2 + e_ref^2)) (the L2 expected from noise alone).
* **Closures**: mu - mu_wall (contact stress against the wall force) and
  sigma_yy - the imposed pressure, each with its error and in errors.
* **Target table**: a setting reaches a target error eps on q when
  |bias| + 2 err <= eps (err unknown: |bias| <= eps, flagged); per engine the
  cheapest such setting (the reference setting itself excluded), and the cost
  ratio MD / NSCD at each target.
"""
from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from xval.engine_api import atomic_write_text, json_text

from .verdict import best_extrapolation, estimate_from_summary

__all__ = ["QUANTITIES", "TARGETS", "BenchInputError", "load_points", "analyse", "write_outputs",
           "pareto_front", "target_table"]

#: scalar errors measured for every setting (summary keys)
QUANTITIES = ("mu", "phi", "z", "z_raw", "z_window", "gamma_dot_star_ratio", "I_center")
#: target absolute errors of the "settings for a target accuracy" table
TARGETS = {"mu": (0.005, 0.01, 0.02, 0.05), "phi": (0.002, 0.005, 0.01, 0.02)}
from xval.engines import MD_ENGINES as MD, COLOURS  # noqa: E402


class BenchInputError(ValueError):
    """A bench directory that cannot be analysed (one line)."""


def _num(v) -> float:
    return math.nan if v is None else float(v)


def _mean_err(vals: list[float], errs: list[float]) -> tuple[float, float]:
    """Replica mean and its standard error (own errors combined, else the scatter)."""
    ok = [(v, e) for v, e in zip(vals, errs) if math.isfinite(v)]
    if not ok:
        return math.nan, math.nan
    n = len(ok)
    mean = sum(v for v, _ in ok) / n
    if all(math.isfinite(e) for _, e in ok):
        return mean, math.sqrt(sum(e * e for _, e in ok)) / n
    if n >= 2:
        return mean, float(np.std([v for v, _ in ok], ddof=1)) / math.sqrt(n)
    return mean, math.nan


def _profile(run_dir: Path):
    """(y_scaled, v_x_scaled, err or None) of a run's steady profile, or None."""
    from xval.trajectory import open_trajectory
    p = run_dir / "trajectory.h5"
    if not p.exists():
        return None
    try:
        with open_trajectory(p, allow_incomplete=True) as t:
            pr = t.profiles()
    except Exception:  # noqa: BLE001 - a missing profile is an unknown error, not a crash
        return None
    if "y_scaled" not in pr or "v_x_scaled" not in pr:
        return None
    return (np.asarray(pr["y_scaled"], float), np.asarray(pr["v_x_scaled"], float),
            None if "v_x_scaled_err" not in pr else np.asarray(pr["v_x_scaled_err"], float))


def load_points(sweep_dir: str | Path) -> list[dict[str, Any]]:
    """Every (engine, setting) of a bench sweep with its replicas' summaries.

    Raises:
        BenchInputError: no sweep index, or no completed run.
    """
    d = Path(sweep_dir)
    idx_path = d / "sweep.json"
    if not idx_path.exists():
        raise BenchInputError(f"{d}: no sweep.json (the sweep did not finish)")
    idx = json.loads(idx_path.read_text())
    points: dict[tuple[str, str], dict[str, Any]] = {}
    for r in idx["runs"]:
        key = (r["engine"], r["point"])
        p = points.setdefault(key, {"engine": r["engine"], "point": r["point"],
                                    "settings": r["settings"], "runs": [], "failed": []})
        if r["status"] != "done":
            p["failed"].append({"id": r["id"], "status": r["status"], "diagnostic": r.get("diagnostic")})
            continue
        s = json.loads((d / r["summary"]).read_text())
        run_dir = d / r["dir"]
        try:
            scene = tomllib.loads((run_dir / "scene.toml").read_text())
        except (OSError, tomllib.TOMLDecodeError):
            scene = {}
        p["runs"].append({"id": r["id"], "dir": run_dir, "summary": s, "scene": scene,
                          "started": r.get("started"), "ended": r.get("ended")})
    out = [p for p in points.values()]
    if not any(p["runs"] for p in out):
        raise BenchInputError(f"{d}: no completed run")
    return out


def _point_stats(p: dict[str, Any]) -> None:
    """Fill a point's values, cost, overlap and closures from its replicas."""
    runs = p["runs"]
    vals = {}
    for q in QUANTITIES + ("mu_wall", "sigma_yy"):
        es = [estimate_from_summary(r["summary"], q) for r in runs]
        vals[q] = _mean_err([e.value for e in es], [e.err for e in es])
    p["values"] = {q: {"value": v, "err": e} for q, (v, e) in vals.items()}
    costs, totals = [], []
    for r in runs:
        s = r["summary"]
        wall, n, strain = _num(s.get("wall_time_s")), _num(s.get("n_particles")), _num(s.get("strain"))
        if n > 0 and strain > 0:
            costs.append(wall / (n * strain))
        totals.append(wall + _num(s.get("compression_time_s")))
    p["cost"] = float(np.mean(costs)) if costs else math.nan
    p["cost_unit"] = "s per disk per unit strain (shear stage, one core)"
    p["wall_s_shear"] = [_num(r["summary"].get("wall_time_s")) for r in runs]
    p["wall_s_total"] = totals
    p["n_particles"] = _num(runs[0]["summary"].get("n_particles")) if runs else math.nan
    p["strain"] = _num(runs[0]["summary"].get("strain")) if runs else math.nan
    d = _num(runs[0]["summary"].get("d_nominal")) if runs else math.nan
    # summary.json's max_overlap is in units of d (docs/spec/interfaces.md); max_overlap here in m
    mo = [_num(r["summary"].get("max_overlap")) for r in runs]
    p["max_overlap_per_d"] = max(mo) if mo else math.nan
    p["max_overlap"] = p["max_overlap_per_d"] * d if d > 0 else math.nan
    p["replicas"] = len(runs)
    p["too_short"] = sorted({q for r in runs for q in (r["summary"].get("too_short") or [])
                             if q in QUANTITIES})
    # force balance: the contact stress against the wall force, sigma_yy against the load
    m, mw = vals["mu"], vals["mu_wall"]
    p["closure"] = {"mu_minus_mu_wall": _closure(m[0] - mw[0], math.hypot(m[1], mw[1]))}
    press = [_num(r["scene"].get("loading", {}).get("pressure")) for r in runs]
    P = press[0] if press else math.nan
    sy = vals["sigma_yy"]
    p["closure"]["sigma_yy_minus_pressure"] = _closure(sy[0] - P, sy[1], scale=P)
    # energy balance over the shear stage (compare.energy): the largest |residual| /
    # work put in over the replicas, NaN with the reason where the engine records none
    # (NSCD: an identity, closure_err 0; MD: the dissipation sampled at the frames, so the
    # closure comes with a standard error: n_err = the largest |closure| / its error)
    ebs = [r["summary"].get("energy_balance") or {} for r in runs]
    cl = [_num(b.get("closure")) for b in ebs]
    cl = [abs(c) for c in cl if math.isfinite(c)]
    nerr = [abs(_num(b.get("closure_n_err"))) for b in ebs]
    nerr = [v for v in nerr if math.isfinite(v)]
    p["closure"]["energy"] = {"relative": max(cl) if cl else math.nan,
                              "err": [_num(b.get("closure_err")) for b in ebs],
                              "n_err": max(nerr) if nerr else math.nan,
                              "estimator": next((b.get("estimator") for b in ebs if b.get("estimator")), None),
                              "status": "ok" if cl else next((b.get("status") for b in ebs if b.get("status")),
                                                             "no energy_balance in the summaries"),
                              "dissipation_min_increment": min(
                                  (_num(b.get("dissipation_min_increment")) for b in ebs), default=math.nan),
                              "drive_ratio_to_forces": [_num(b.get("drive_ratio_to_forces")) for b in ebs]}
    # settings read back (the defaults where a setting is not an axis)
    sc = runs[0]["scene"] if runs else {}
    if p["engine"] == "nscd":
        p["resolution"] = {k: sc.get("nscd", {}).get(k) for k in
                           ("dt", "tolerance", "iter_max", "extrapolate_every")}
    else:
        ep = runs[0]["summary"].get("engine_physics", {}) if runs else {}
        p["resolution"] = {"stiffness": ep.get("kappa", sc.get("md", {}).get("stiffness")),
                           "dt_fraction": ep.get("dt_fraction", sc.get("md", {}).get("dt_fraction")),
                           "dt": ep.get("dt")}


def _closure(diff: float, err: float, scale: float = math.nan) -> dict[str, float]:
    out = {"value": diff, "err": err, "n_err": diff / err if err > 0 else math.nan}
    if math.isfinite(scale) and scale:
        out["relative"] = diff / scale
    return out


def _nscd_reference(points: list[dict]) -> dict | None:
    cands = [p for p in points if p["engine"] == "nscd" and p["runs"]]
    if not cands:
        return None
    def rank(p):
        r = p["resolution"]
        return (_num(r.get("dt")), _num(r.get("tolerance")), -_num(r.get("iter_max")),
                0 if r.get("extrapolate_every") else 1)
    return min(cands, key=rank)


def _md_rigid(points: list[dict]) -> dict[str, Any]:
    """Per MD engine: each quantity's kappa -> infinity limit at the smallest dt_fraction."""
    res = {}
    for eng in MD:
        ps = [p for p in points if p["engine"] == eng and p["runs"]]
        if not ps:
            continue
        dtf = min(_num(p["resolution"]["dt_fraction"]) for p in ps)
        fam = sorted((p for p in ps if _num(p["resolution"]["dt_fraction"]) == dtf),
                     key=lambda p: _num(p["resolution"]["stiffness"]))
        kap = [_num(p["resolution"]["stiffness"]) for p in fam]
        entry = {"dt_fraction": dtf, "kappa": kap, "quantities": {}}
        for q in QUANTITIES:
            y = [p["values"][q]["value"] for p in fam]
            e = [p["values"][q]["err"] for p in fam]
            if len(set(kap)) < 2:
                entry["quantities"][q] = {"value": math.nan, "err": math.nan,
                                          "note": "fewer than 2 kappa values"}
                continue
            best, fits = best_extrapolation(kap, y, e)
            entry["quantities"][q] = {"value": best.limit.value, "err": best.limit.err, "form": best.form,
                                      "chi2": best.chi2, "dof": best.dof,
                                      "note": ("2 points: the forms cannot be told apart" if best.dof == 0
                                               else "") + ("" if math.isfinite(best.limit.value) else
                                                           "no error known at some kappa (runs too short)")}
        res[eng] = entry
    return res


def _l2(prof, ref) -> tuple[float, float]:
    if prof is None or ref is None:
        return math.nan, math.nan
    (y, v, e), (yr, vr, er) = prof, ref
    ok, okr = np.isfinite(y) & np.isfinite(v), np.isfinite(yr) & np.isfinite(vr)
    if e is not None:
        e = np.where(np.isfinite(e), e, np.nan)
    if ok.sum() < 2 or okr.sum() < 2:
        return math.nan, math.nan
    y, v, e = y[ok], v[ok], (None if e is None else e[ok])
    yr, vr, er = yr[okr], vr[okr], (None if er is None else er[okr])
    lo, hi = max(np.min(y), np.min(yr)), min(np.max(y), np.max(yr))
    sel = (yr >= lo) & (yr <= hi)  # the reference's bins inside both profiles
    if sel.sum() < 2:
        return math.nan, math.nan
    o = np.argsort(y)
    vi = np.interp(yr[sel], y[o], v[o])
    l2 = float(np.sqrt(np.mean((vi - vr[sel]) ** 2)))
    if e is None or er is None:
        return l2, math.nan
    ei = np.interp(yr[sel], y[o], e[o])
    noise = float(np.sqrt(np.mean(ei ** 2 + er[sel] ** 2)))
    return l2, noise if math.isfinite(noise) else math.nan


def pareto_front(costs: list[float], errors: list[float]) -> list[int]:
    """Indices of the points no other point beats on both cost and error (both finite)."""
    idx = [i for i in range(len(costs)) if math.isfinite(costs[i]) and math.isfinite(errors[i])]
    idx.sort(key=lambda i: (costs[i], errors[i]))
    front, best = [], math.inf
    for i in idx:
        if errors[i] < best:
            front.append(i)
            best = errors[i]
    return front


def _bound(b: dict) -> tuple[float, bool]:
    """(|bias| + 2 err, err known)."""
    bias, err = b.get("bias", math.nan), b.get("err", math.nan)
    if not math.isfinite(bias):
        return math.nan, False
    if math.isfinite(err):
        return abs(bias) + 2 * err, True
    return abs(bias), False


def _run_load(runs: list[dict], samples) -> dict[str, Any]:
    """Mean load1 and runnable count over each run's [started, ended] (NaN where not sampled)."""
    from datetime import datetime
    per = []
    for r in runs:
        try:
            t0 = datetime.fromisoformat(r["started"]).timestamp()
            t1 = datetime.fromisoformat(r["ended"]).timestamp()
        except (TypeError, ValueError, KeyError):
            per.append({"load1": math.nan, "runnable": math.nan})
            continue
        sel = [x for x in samples if t0 <= x[0] <= t1]
        per.append({"load1": float(np.mean([x[1] for x in sel])) if sel else math.nan,
                    "runnable": float(np.mean([x[2] for x in sel])) if sel and all(x[2] >= 0 for x in sel)
                    else math.nan})
    fin = [x["load1"] for x in per if math.isfinite(x["load1"])]
    run = [x["runnable"] for x in per if math.isfinite(x["runnable"])]
    return {"load1_mean": float(np.mean(fin)) if fin else math.nan,
            "runnable_mean": float(np.mean(run)) if run else math.nan, "per_run": per}


def analyse(sweep_dir: str | Path, reference: str = "nscd", load_samples=None) -> dict[str, Any]:
    """Cost and error of every setting of a bench sweep (the dict of bench.json, less machine facts).

    Args:
        sweep_dir: the bench's sweep directory.
        reference: "nscd" (tightest NSCD setting) or "md_rigid" (MD rigid limit, first MD engine).
        load_samples: ``(time [s], load1, runnable)`` readings taken while the sweep ran
            (xval.bench.LoadSampler); each point gets the mean over its runs' intervals.

    Raises:
        BenchInputError: nothing to analyse, or the reference is not available.
    """
    points = load_points(sweep_dir)
    for p in points:
        if p["runs"]:
            _point_stats(p)
    done = [p for p in points if p["runs"]]
    nref = _nscd_reference(done)
    rigid = _md_rigid(done)
    refs: dict[str, Any] = {}
    if nref is not None:
        refs["nscd"] = {"kind": "tightest NSCD setting", "engine": "nscd", "point": nref["point"],
                        "settings": nref["resolution"],
                        "quantities": {q: dict(nref["values"][q]) for q in QUANTITIES}}
    for eng, r in rigid.items():
        refs[f"md_rigid_{eng}"] = {"kind": f"{eng} rigid limit (kappa -> inf) at dt_fraction {r['dt_fraction']}",
                                   "engine": eng, "kappa": r["kappa"], "quantities": r["quantities"]}
    # agreement of the two limits, in combined standard errors
    agreement = {}
    if "nscd" in refs:
        for k, r in refs.items():
            if not k.startswith("md_rigid"):
                continue
            agreement[k] = {}
            for q in QUANTITIES:
                a, b = refs["nscd"]["quantities"][q], r["quantities"][q]
                diff = a["value"] - b["value"]
                err = math.hypot(a["err"], b["err"])
                agreement[k][q] = {"diff": diff, "err": err, "n_err": diff / err if err > 0 else math.nan}
    if reference == "nscd":
        if "nscd" not in refs:
            raise BenchInputError("reference nscd: no completed NSCD run")
        ref_key, ref_point = "nscd", nref
    elif reference == "md_rigid":
        keys = [k for k in refs if k.startswith("md_rigid")]
        if not keys:
            raise BenchInputError("reference md_rigid: no MD engine with >= 2 kappa values")
        ref_key, ref_point = keys[0], None
    else:
        raise BenchInputError(f"reference {reference!r}: expected nscd or md_rigid")
    refq = refs[ref_key]["quantities"]
    ref_prof = _profile(nref["runs"][0]["dir"]) if nref is not None else None
    out_points = []
    for p in done:
        is_ref = p is ref_point
        errs = {}
        for q in QUANTITIES:
            v, r = p["values"][q], refq[q]
            if is_ref:
                errs[q] = {"bias": 0.0, "err": 0.0}
            else:
                errs[q] = {"bias": v["value"] - r["value"], "err": math.hypot(v["err"], r["err"])}
        prof = _profile(p["runs"][0]["dir"])
        l2, noise = (0.0, 0.0) if p is nref else _l2(prof, ref_prof)
        errs["v_x_profile_L2"] = {"bias": l2, "err": noise}
        out_points.append({
            "engine": p["engine"], "point": p["point"], "settings": p["settings"],
            "resolution": p["resolution"], "is_reference": is_ref, "cost": p["cost"],
            "cost_unit": p["cost_unit"], "wall_s_shear": p["wall_s_shear"], "wall_s_total": p["wall_s_total"],
            "n_particles": p["n_particles"], "strain": p["strain"], "replicas": p["replicas"],
            "values": p["values"], "errors": errs, "max_overlap": p["max_overlap"],
            "max_overlap_per_d": p["max_overlap_per_d"], "closure": p["closure"],
            "too_short": p["too_short"], "failed": p["failed"],
            "load": _run_load(p["runs"], load_samples or [])})
    failed = [f for p in points for f in p["failed"]]
    versions = {}
    for p in done:
        versions.setdefault(p["engine"], p["runs"][0]["summary"].get("version"))
    rep = {"format": "xval-bench/1", "reference": {"used": ref_key, **refs[ref_key]},
           "references": refs, "reference_agreement": agreement, "points": out_points,
           "failed": failed, "versions": versions}
    # the Pareto front of the settings measured against the reference (the reference excluded)
    rep["pareto"] = {q: [out_points[i]["point"] + "@" + out_points[i]["engine"]
                         for i in pareto_front([p["cost"] for p in out_points],
                                               [math.nan if p["is_reference"] else _bound(p["errors"][q])[0]
                                                for p in out_points])]
                     for q in ("mu", "phi")}
    rep["targets"] = target_table(out_points)
    return rep


def target_table(points: list[dict[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    """Per quantity (mu, phi) and target: the cheapest setting per engine reaching it, the MD/NSCD ratio."""
    engines = sorted({p["engine"] for p in points}, key=lambda e: ("nscd", *MD).index(e))
    table = {}
    for q, targets in TARGETS.items():
        rows = []
        for eps in targets:
            row = {"target": eps, "engines": {}}
            for e in engines:
                best = None
                for p in points:
                    if p["engine"] != e or p["is_reference"] or not math.isfinite(p["cost"]):
                        continue
                    bnd, known = _bound(p["errors"][q])
                    if math.isfinite(bnd) and bnd <= eps and (best is None or p["cost"] < best["cost"]):
                        best = {"point": p["point"], "settings": p["settings"], "cost": p["cost"],
                                "bound": bnd, "err_known": known}
                row["engines"][e] = best
            n = row["engines"].get("nscd")
            row["ratio_md_over_nscd"] = {
                e: (row["engines"][e]["cost"] / n["cost"] if n and row["engines"].get(e) else None)
                for e in engines if e in MD}
            rows.append(row)
        table[q] = rows
    return table


# --------------------------------------------------------------------------
# outputs
# --------------------------------------------------------------------------

def _g(v, d=3) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "nan"
    return f"{v:.{d}g}"


def _settings_text(s: dict) -> str:
    return ", ".join(f"{k.split('.', 1)[1]}={_g(v)}" for k, v in s.items()) or "(scene's)"


def _plot(rep: dict[str, Any], png: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    pts = [p for p in rep["points"] if not p["is_reference"]]
    fig, axs = plt.subplots(1, 3, figsize=(15, 4.5))
    colors = COLOURS
    for ax, q in zip(axs, ("mu", "phi", "v_x_profile_L2")):
        allc, alle = [], []
        for e in colors:
            ps = sorted((p for p in pts if p["engine"] == e), key=lambda p: p["cost"])
            if not ps:
                continue
            c = [p["cost"] for p in ps]
            bnd = [_bound(p["errors"][q])[0] for p in ps]  # |bias| + 2 err, as the table and bench.json
            bias = [abs(p["errors"][q]["bias"]) if p["errors"][q]["bias"] is not None else math.nan
                    for p in ps]
            b = [x if math.isfinite(x) else math.nan for x in bnd]
            bb = [max(x, 1e-6) if math.isfinite(x) else math.nan for x in b]
            ax.plot(c, bb, "o", color=colors[e], alpha=0.7, label=f"{e}: |bias| + 2 err")
            ax.plot(c, [max(x, 1e-6) if math.isfinite(x) else math.nan for x in bias], "_", color=colors[e],
                    ms=10, label=f"{e}: |bias|")
            fr = pareto_front(c, b)
            ax.plot([c[i] for i in fr], [bb[i] for i in fr], "-", color=colors[e])
            allc += c
            alle += b
        g = pareto_front(allc, alle)
        if not g:  # nothing finite to draw on a log scale
            ax.text(0.5, 0.5, f"no {q} error known", ha="center", transform=ax.transAxes)
            ax.set_title(q)
            continue
        ax.plot([allc[i] for i in g], [max(alle[i], 1e-6) for i in g], "ks", mfc="none", ms=10,
                label="Pareto front (all)")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("cost [s per disk per unit strain, one core]")
        ax.set_ylabel(f"error of {q} vs reference" if q != "v_x_profile_L2"
                      else "L2 of v_x/v_wall profile (+ 2 noise)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"work-precision; reference: {rep['reference']['kind']}")
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    plt.close(fig)


def _markdown(rep: dict[str, Any]) -> str:
    m = rep.get("machine", {})
    lines = [f"# Run time against error ({rep.get('scene', '')})", "",
             f"Reference: {rep['reference']['kind']}"
             + (f" ({rep['reference'].get('point')})" if rep['reference'].get('point') else "") + ".",
             f"Machine: {m.get('cpu_model', '?')}, {m.get('cores_available', '?')} cores; load average "
             f"{_g((m.get('loadavg_before') or [math.nan])[0])} before, "
             f"{_g((m.get('loadavg_after') or [math.nan])[0])} after; every run on one core, "
             f"{m.get('workers', 1)} at a time (--workers {m.get('workers', 1)}).",
             "", "Cost: shear-stage wall seconds per disk per unit strain. Error: value - reference +- "
             "combined standard error (nan: run too short for its own error).", "",
             "## Settings for a target accuracy", "",
             "A setting reaches a target when |bias| + 2 err <= target (* error unknown: |bias| alone); "
             "the cheapest per engine, the reference setting excluded.", ""]
    for q, rows in rep["targets"].items():
        engines = list(rows[0]["engines"]) if rows else []
        lines.append(f"| target on {q} | " + " | ".join(f"{e}: cheapest setting (cost)" for e in engines)
                     + " | " + " | ".join(f"{e}/nscd" for e in engines if e != "nscd") + " |")
        lines.append("|" + "---|" * (1 + len(engines) + sum(e != "nscd" for e in engines)))
        for r in rows:
            cells = []
            for e in engines:
                b = r["engines"][e]
                cells.append("none" if b is None else
                             f"{_settings_text(b['settings'])} ({_g(b['cost'])}){'' if b['err_known'] else ' *'}")
            ratios = [_g(r["ratio_md_over_nscd"].get(e)) if r["ratio_md_over_nscd"].get(e) else "-"
                      for e in engines if e != "nscd"]
            lines.append(f"| {r['target']:g} | " + " | ".join(cells) + " | " + " | ".join(ratios) + " |")
        lines.append("")
    lines += ["## Every setting", "",
              "| engine | settings | cost | mu | phi | z | z_raw | z_window | gd*/ge | I* | L2 v_x | "
              "max ovl/d | mu-mu_wall [err] | (s_yy-P)/P | energy closure | load1 / runnable |", "|" + "---|" * 16]
    for p in sorted(rep["points"], key=lambda p: (p["engine"], p["cost"])):
        e = p["errors"]
        def be(q):
            b, r = e[q]["bias"], e[q]["err"]
            return f"{_g(b, 2)} +- {_g(r, 2)}"
        c = p["closure"]
        lines.append(f"| {p['engine']}{' (ref)' if p['is_reference'] else ''} | {_settings_text(p['settings'])} | "
                     f"{_g(p['cost'])} | " + " | ".join(be(q) for q in QUANTITIES + ("v_x_profile_L2",))
                     + f" | {_g(p['max_overlap_per_d'], 2)} | {_g(c['mu_minus_mu_wall']['n_err'], 2)} | "
                     f"{_g(c['sigma_yy_minus_pressure'].get('relative'), 2)} | "
                     f"{_energy_text(c.get('energy', {}))} | "
                     f"{_g(p['load']['load1_mean'], 2)} / {_g(p['load']['runnable_mean'], 2)} |")
    lines += ["", "## Reference agreement (NSCD tightest vs MD rigid limit, in combined errors)", ""]
    for k, a in rep["reference_agreement"].items():
        lines.append(f"- {k}: " + ", ".join(f"{q} {_g(v['diff'], 2)} ({_g(v['n_err'], 2)} err)"
                                            for q, v in a.items()))
    if rep["failed"]:
        lines += ["", "## Failed runs", ""] + [f"- {f['id']}: {f['status']} {f.get('diagnostic') or ''}"
                                               for f in rep["failed"]]
    return "\n".join(lines) + "\n"


def _energy_text(e: dict) -> str:
    """The energy closure cell: NSCD's identity as a number, MD's sampled one with
    its error (the largest of the replicas')."""
    errs = [v for v in (e.get("err") or []) if isinstance(v, (int, float)) and math.isfinite(v)]
    if e.get("estimator") == "sampled dissipation rate" and errs:
        return f"{_g(e.get('relative'), 2)} +- {_g(max(errs), 2)}"
    return _g(e.get("relative"), 2)


def write_outputs(rep: dict[str, Any], out: str | Path) -> None:
    """DIR/bench.png, DIR/bench.md, then DIR/bench.json (atomic, last)."""
    out = Path(out)
    _plot(rep, out / "bench.png")
    (out / "bench.md").write_text(_markdown(rep))
    atomic_write_text(out / "bench.json", json_text(rep))
