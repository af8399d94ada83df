"""What every study's analysis reads and shares: the completed runs of its sweep, the
per-point table of replica means, the run's stored profiles and series, and small fits.

Reads what the study's sweep left (``sweep.json``, each run's ``summary.json``,
``scene.toml`` and the ``/profiles`` and time series of its ``trajectory.h5``),
never an engine.

Replicas of one point are averaged; the error of the mean combines the runs'
errors (or, when a run has none and there are >= 2 replicas, their scatter). A
value without an error (summary.json's ``too_short``: the series was too short
for one) is a plain mean, and findings say "no honest error" for it
(:func:`compare.html.pm`).

Definitions used here (besides summary.json's):

* **gammadot*/gamma_e** (key ``gd_ratio``): ``gamma_dot_center`` (slope of v_x(y)
  over the central half of the gap, docs/spec/method.md §2) over
  ``gamma_dot_measured`` (2 v / <h> or v / <h>: the imposed rate at the run's mean gap).
* **Roughness angle**: ``sin(delta_w) = k R / (1 + R)`` (docs/spec/method.md §2).
"""
from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from ..html import num

__all__ = ["KEYS", "LABELS", "read_json", "collect_runs", "estimate", "replica_mean", "point_table",
           "wall_angles", "add_geometry", "first_engine", "run_profiles", "run_series", "by",
           "try_figure", "line_fit"]

#: the summary keys averaged per point (``gd_ratio``, ``h_d``, ``z_A``: :func:`estimate`)
KEYS = ("mu", "phi", "z", "z_raw", "I_center", "gd_ratio", "h_d", "xi_v", "xi_z", "z_A", "gamma_dot_measured")
#: axis and column labels of the keys that need one
LABELS = {"gd_ratio": "gammadot* / gamma_e", "h_d": "h / d", "I_center": "I*", "xi_z": "xi_z [m]",
          "xi_v": "xi_v [m]", "z_A": "A (cosh amplitude of z)"}


def read_json(p: Path) -> dict | None:
    """A JSON file's content, None when it is missing or unreadable."""
    try:
        return json.loads(p.read_text())
    except (OSError, ValueError):
        return None


def collect_runs(runs_dir: Path) -> list[dict[str, Any]]:
    """Every completed run of a study's sweep: engine, point, seed, settings, summary, scene, dir."""
    runs_dir = Path(runs_dir)
    idx = read_json(runs_dir / "sweep.json") or read_json(runs_dir / "sweep.partial.json") or {}
    out = []
    for r in idx.get("runs", []):
        d = runs_dir / r["dir"]
        s = read_json(d / "summary.json")
        if r.get("status") != "done" or s is None:
            continue
        try:
            scene = tomllib.loads((d / "scene.toml").read_text())
        except (OSError, tomllib.TOMLDecodeError):
            scene = {}
        out.append({"id": r["id"], "engine": r["engine"], "point": r["point"], "seed": r["seed"],
                    "settings": r.get("settings", {}), "summary": s, "scene": scene, "dir": str(d),
                    "wall_s": r.get("wall_s")})
    return out


def estimate(s: dict, key: str) -> tuple[float, float]:
    """(value, standard error) of a summary key; error NaN when the series was too short.

    ``gd_ratio`` is gammadot*/gamma_e (module docstring), ``z_A`` the amplitude A of
    the cosh fit of z(y) (docs/spec/method.md §6), ``h_d`` the mean gap over d.
    """
    if key == "gd_ratio":
        g, ge = num(s.get("gamma_dot_center")), num(s.get("gamma_dot_center_err"))
        m = num(s.get("gamma_dot_measured")) or num(s.get("gamma_dot_nominal"))
        if not math.isfinite(m) or m == 0:
            m = num(s.get("gamma_dot_nominal"))
        return (g / m, ge / abs(m)) if math.isfinite(m) and m != 0 else (math.nan, math.nan)
    if key == "z_A":
        f = s.get("z_profile_fit") or {}
        return num(f.get("A")), num(f.get("A_err"))
    if key == "h_d":
        d = num(s.get("d_nominal"))
        return num(s.get("h_mean")) / d, num(s.get("h_mean_err")) / d
    return num(s.get(key)), num(s.get(key + "_err"))


def replica_mean(vals: list[tuple[float, float]]) -> tuple[float, float]:
    """Replica mean and its error (module docstring)."""
    v = np.array([a for a, _ in vals], np.float64)
    e = np.array([b for _, b in vals], np.float64)
    ok = np.isfinite(v)
    if not ok.any():
        return math.nan, math.nan
    v, e = v[ok], e[ok]
    n = len(v)
    if np.all(np.isfinite(e)):
        return float(v.mean()), float(math.sqrt(np.sum(e ** 2)) / n)
    if n >= 2:
        return float(v.mean()), float(v.std(ddof=1) / math.sqrt(n))
    return float(v.mean()), math.nan


def point_table(runs: list[dict], keys: tuple[str, ...]) -> list[dict[str, Any]]:
    """One row per (engine, point): its settings, replica count and the mean +- error of each key."""
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in runs:
        groups.setdefault((r["engine"], r["point"]), []).append(r)
    rows = []
    for (eng, pt), rs in sorted(groups.items(), key=lambda kv: (kv[0][1], kv[0][0])):
        row = {"engine": eng, "point": pt, "settings": rs[0]["settings"], "replicas": len(rs),
               "runs": [r["dir"] for r in rs], "scene": rs[0]["scene"],
               "steady": all(bool(r["summary"].get("steady")) for r in rs)}
        for k in keys:
            row[k], row[k + "_err"] = replica_mean([estimate(r["summary"], k) for r in rs])
        rows.append(row)
    return rows


def wall_angles(scene: dict) -> tuple[float, float, float]:
    """(R, k, delta_w [rad]) of a run's scene (sin delta_w = k R / (1 + R))."""
    w = scene.get("walls", {})
    k = num(w.get("spacing_factor"))
    R = num(w.get("roughness_ratio"))
    if not math.isfinite(R) and w.get("roughness_angle") is not None:
        s = math.sin(float(w["roughness_angle"]))
        R = s / (k - s)
    s = k * R / (1 + R) if math.isfinite(R) else math.nan
    return R, k, (math.asin(s) if math.isfinite(s) and abs(s) <= 1 else math.nan)


def add_geometry(rows):
    """Each row's wall roughness ``R``, spacing ``k``, angle ``delta_w`` and ``pressure``."""
    for r in rows:
        R, k, dw = wall_angles(r["scene"])
        r["R"], r["k"], r["delta_w"] = R, k, dw
        ld = r["scene"].get("loading", {})
        r["pressure"] = num(ld.get("pressure"))
    return rows


def first_engine(rows):
    """The engine whose runs the single-engine figures show: nscd when it ran."""
    engs = [r["engine"] for r in rows]
    return "nscd" if "nscd" in engs else (engs[0] if engs else None)


def run_profiles(run_dir: str) -> dict[str, np.ndarray] | None:
    """A run's ``/profiles`` datasets, their attributes under ``_attrs``; None if unreadable."""
    from xval.trajectory import open_trajectory
    p = Path(run_dir) / "trajectory.h5"
    try:
        with open_trajectory(p, allow_incomplete=True) as t:
            pr = t.profiles()
            pr["_attrs"] = dict(t.f["profiles"].attrs)
            return pr
    except Exception:  # noqa: BLE001 - one unreadable file leaves its panel empty, never the report
        return None


def run_series(run_dir: str) -> dict[str, np.ndarray] | None:
    """A run's time series over the shear stage (stage 1); None if unreadable."""
    from xval.trajectory import open_trajectory
    try:
        with open_trajectory(Path(run_dir) / "trajectory.h5", allow_incomplete=True) as t:
            s = t.series()
        st = np.asarray(s["stage"]) == 1
        return {k: np.asarray(v)[st] for k, v in s.items()}
    except Exception:  # noqa: BLE001
        return None


def by(rows, *keys):
    """Rows grouped by the tuple of their values of ``keys`` (insertion order)."""
    out: dict[tuple, list] = {}
    for r in rows:
        out.setdefault(tuple(r.get(k) for k in keys), []).append(r)
    return out


def try_figure(rec: dict, fn, *args, **kw):
    """fn(*args) or None; a failure is recorded in rec["figure_errors"] (the tests require none)."""
    try:
        return fn(*args, **kw)
    except Exception as e:  # noqa: BLE001 - one figure never takes the report down
        rec.setdefault("figure_errors", []).append(f"{getattr(fn, '__name__', fn)}: {type(e).__name__}: {e}")
        return None


def line_fit(x, y, e) -> dict[str, Any]:
    """Weighted least squares y = c0 + c1 x with parameter errors (scaled by chi2/dof when > 1)."""
    x, y, e = (np.asarray(v, np.float64) for v in (x, y, e))
    ok = np.isfinite(x) & np.isfinite(y) & np.isfinite(e) & (e > 0)
    x, y, e = x[ok], y[ok], e[ok]
    if len(x) < 3 or np.ptp(x) == 0:
        return {"status": f"not fitted: {len(x)} points with errors (< 3)"}
    A = np.column_stack([np.ones_like(x), x]) / e[:, None]
    c, *_ = np.linalg.lstsq(A, y / e, rcond=None)
    cov = np.linalg.inv(A.T @ A)
    chi2 = float(np.sum(((y - c[0] - c[1] * x) / e) ** 2))
    dof = len(x) - 2
    cov = cov * max(1.0, chi2 / dof)
    return {"c0": float(c[0]), "c0_err": float(math.sqrt(cov[0, 0])), "c1": float(c[1]),
            "c1_err": float(math.sqrt(cov[1, 1])), "chi2": chi2, "dof": dof, "n": int(len(x)),
            "status": "ok"}
