"""The energy balance of the shear stage, from an engine's cumulative series.

Over the shear stage (its first to its last series row), the work put in must
go somewhere:

    W_drive + W_ext  =  D + dK + dE_el

* ``work_drive``: the walls' imposed motion's work on the grains (cumulative,
  J/m), summed by the engine at every step;
* ``work_external``: the external forces' work on the moving bodies — the load
  on the top wall (its work on h) and gravity;
* ``energy_dissipated``: what the contacts dissipated (NSCD: ``-sum r . u_mid``
  per step, method.md §3's theta scheme, summed from the contacts, not from the
  balance);
* ``kinetic_energy_total``: the grains' kinetic energy, translation + rotation,
  plus the top wall's ``1/2 M_w v_y^2``;
* ``energy_elastic``: the energy stored in the contact springs (MD; 0 in NSCD).

``closure`` is the residual over the work put in; the NSCD engine closes it to
rounding (the identity holds for any impulses once the velocities are updated
consistently with them: a wrong lever arm, sign or wall term breaks it). Two
physical checks ride along: the dissipation never decreases over a series
interval beyond ``dissipation_min_increment`` (reported, relative to the mean
increment), and the drive work agrees with the time integral of the sampled wall
forces times the walls' speeds (``work_drive_from_forces``: the forces mu_wall
is measured from; it differs by the sampling of the series only).
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

#: the series columns the balance needs (cumulative since the run's start)
COLUMNS = ("work_drive", "work_external", "energy_dissipated", "kinetic_energy_total")


def _missing(reason: str) -> dict[str, Any]:
    keys = ("work_drive", "work_external", "dissipated", "kinetic_change", "elastic_change",
            "residual", "closure", "dissipation_min_increment", "work_drive_from_forces",
            "drive_ratio_to_forces")
    return {"status": reason, **{k: math.nan for k in keys}}


def balance(ser: dict[str, np.ndarray], v_top: float, v_bottom: float) -> dict[str, Any]:
    """The shear stage's energy balance from its series rows (``ser``: stage-1 rows).

    Args:
        ser: the series of the shear stage (``ShearAnalysis._series``).
        v_top, v_bottom: the walls' imposed x speeds [m/s] (for the force check).

    Returns:
        dict: status ("ok" or why not), the terms over the stage [J/m], residual,
        closure (residual / work put in), dissipation_min_increment, and the
        drive work from the sampled wall forces with their ratio.
    """
    if not ser or any(c not in ser for c in COLUMNS):
        return _missing("the engine records no energy balance (series work_drive, work_external, "
                        "energy_dissipated, kinetic_energy_total absent)")
    n = len(ser["strain"])
    if n < 2:
        return _missing("fewer than 2 shear series rows")
    col = {c: np.asarray(ser[c], np.float64) for c in COLUMNS}
    el = np.asarray(ser.get("energy_elastic", np.zeros(n)), np.float64)
    if not all(np.isfinite(a).all() for a in (*col.values(), el)):
        return _missing("non-finite energy series")
    d = {c: float(a[-1] - a[0]) for c, a in col.items()}
    w_in = d["work_drive"] + d["work_external"]
    de = float(el[-1] - el[0])
    resid = w_in - d["energy_dissipated"] - d["kinetic_energy_total"] - de
    scale = abs(d["work_drive"]) + abs(d["work_external"])
    inc = np.diff(col["energy_dissipated"])
    mean_inc = float(np.mean(inc)) if len(inc) else math.nan
    out = {"status": "ok",
           "interval_strain": [float(ser["strain"][0]), float(ser["strain"][-1])],
           "work_drive": d["work_drive"], "work_external": d["work_external"],
           "dissipated": d["energy_dissipated"], "kinetic_change": d["kinetic_energy_total"],
           "elastic_change": de, "residual": resid,
           "closure": resid / scale if scale > 0 else math.nan,
           "dissipation_min_increment": float(inc.min() / mean_inc) if mean_inc > 0 else math.nan}
    # the drive work from the sampled wall forces: the grains feel -F_wall
    t = np.asarray(ser.get("time", []), np.float64)
    if len(t) == n and "wall_force_top" in ser and "wall_force_bottom" in ser:
        ft = np.asarray(ser["wall_force_top"], np.float64).reshape(n, -1)[:, 0]
        fb = np.asarray(ser["wall_force_bottom"], np.float64).reshape(n, -1)[:, 0]
        power = -(ft * v_top + fb * v_bottom)
        wf = float(np.trapezoid(power, t)) if hasattr(np, "trapezoid") else float(np.trapz(power, t))
        out["work_drive_from_forces"] = wf
        out["drive_ratio_to_forces"] = d["work_drive"] / wf if wf else math.nan
    else:
        out["work_drive_from_forces"] = math.nan
        out["drive_ratio_to_forces"] = math.nan
    return out
