"""The energy balance of the shear stage, from an engine's cumulative series.

Over the shear stage (its first to its last series row), the work put in must
go somewhere:

    W_drive + W_ext  =  D + dK + dE_el

* ``work_drive``: the walls' imposed motion's work on the grains (cumulative,
  J/m), summed by the engine at every step;
* ``work_external``: the external forces' work on the moving bodies — the load
  on the top wall (its work on h) and gravity;
* ``energy_dissipated``: what the contacts dissipated (NSCD: ``-sum r . u_mid``
  per step, docs/spec/method.md §3's theta scheme, summed from the contacts, not from the
  balance);
* ``kinetic_energy_total``: the grains' kinetic energy, translation + rotation,
  plus the top wall's ``1/2 M_w v_y^2``;
* ``energy_elastic``: the energy stored in the contact springs (MD; 0 in NSCD).

The MD pipelines (:func:`balance` with ``samples``, the trajectory table
:data:`xval.trajectory.ENERGY_TABLE`) take the works from the series rows (the
drive power of every row times its steps, the load's work F dh), but the
dissipation of a spring-dashpot contact with a Coulomb-capped tangential spring
is not tallied by LAMMPS or LIGGGHTS: it is measured from the pair forces at
every frame (dashpot and sliding power, ``md_reference.common.contact_energy``)
and integrated over the stage by the trapezoid rule. What is wanted is the
integral over this trajectory, not an ensemble mean, so the error is the
quadrature's: the rate's slow part (force-chain rearrangements over many frames)
is followed by the frames, its fast part (collisions, a few t_c) is not and
decorrelates between frames. With that fast variance s_f^2 estimated from the
second differences of the samples (var(r_{k+1} - 2 r_k + r_{k-1}) = 6 s_f^2 for
a part uncorrelated between frames, plus the slow part's small curvature: an
upper estimate), the integral's standard error is T s_f / sqrt(n) for n frames
over the duration T (:func:`quadrature_error`). Its coverage, checked on
synthetic slow + fast series (tests/unit/test_compare_energy.py): the 95 %
interval holds in 98-99 % of them, the error quoted 1.15-1.35 x the actual one
(the trapezoid also follows some of a fast part correlated over part of a frame
interval): an upper estimate. The mean rate's own error
(:func:`compare.stats.mean_error`, the ensemble view) is larger on the
runs measured (2-4 x). So the MD closure is an estimate with an error bar
(``closure_err``, ``closure_n_err`` = residual / its error), where NSCD's is an
identity (``closure_err`` 0); it also carries the velocity Verlet
time-discretisation error and the spring energy lost when pairs separate, both
of which a good setting keeps small against the error.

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

from xval.trajectory import NSCD_SERIES_COLUMNS, SERIES_ENERGY_COLUMNS

#: NSCD's exact cumulative contact dissipation, a series column
_DISSIPATED = NSCD_SERIES_COLUMNS[0]
#: the series columns the summed balance needs (cumulative since the run's start): every
#: engine's energy columns and NSCD's dissipation (its elastic energy, zero, may be absent)
COLUMNS = SERIES_ENERGY_COLUMNS + (_DISSIPATED,)


def _missing(reason: str) -> dict[str, Any]:
    keys = ("work_drive", "work_external", "dissipated", "kinetic_change", "elastic_change",
            "residual", "closure", "closure_err", "closure_n_err", "dissipation_min_increment",
            "work_drive_from_forces", "drive_ratio_to_forces")
    return {"status": reason, **{k: math.nan for k in keys}}


def balance(ser: dict[str, np.ndarray], v_top: float, v_bottom: float,
            samples: dict[str, np.ndarray] | None = None) -> dict[str, Any]:
    """The shear stage's energy balance from its series rows (``ser``: stage-1 rows).

    Args:
        ser: the series of the shear stage (``ShearAnalysis._series``).
        v_top, v_bottom: the walls' imposed x speeds [m/s] (for the force check).
        samples: the MD engines' per-frame energy table (``energy_samples``, every
            stage); used when the series carry no ``energy_dissipated``.

    Returns:
        dict: status ("ok" or why not), estimator ("summed per step" or "sampled
        dissipation rate"), the terms over the stage [J/m], residual, closure
        (residual / work put in) with its standard error, dissipation_min_increment,
        and the drive work from the sampled wall forces with their ratio.
    """
    if ser and _DISSIPATED not in ser and samples:
        return _sampled(ser, v_top, v_bottom, samples)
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
    out = {"status": "ok", "estimator": "summed per step",
           "interval_strain": [float(ser["strain"][0]), float(ser["strain"][-1])],
           "work_drive": d["work_drive"], "work_external": d["work_external"],
           "dissipated": d["energy_dissipated"], "kinetic_change": d["kinetic_energy_total"],
           "elastic_change": de, "residual": resid,
           "closure": resid / scale if scale > 0 else math.nan, "closure_err": 0.0,
           "closure_n_err": math.nan,
           "dissipation_min_increment": float(inc.min() / mean_inc) if mean_inc > 0 else math.nan}
    out.update(_drive_from_forces(ser, v_top, v_bottom, d["work_drive"]))
    return out


def _drive_from_forces(ser: dict[str, np.ndarray], v_top: float, v_bottom: float,
                       work_drive: float) -> dict[str, float]:
    """The drive work from the series' wall forces (trapezoid in time) and its
    ratio to the engine's own tally (``work_drive``)."""
    out = {}
    n = len(ser["strain"])
    t = np.asarray(ser.get("time", []), np.float64)
    if len(t) == n and "wall_force_top" in ser and "wall_force_bottom" in ser:
        ft = np.asarray(ser["wall_force_top"], np.float64).reshape(n, -1)[:, 0]
        fb = np.asarray(ser["wall_force_bottom"], np.float64).reshape(n, -1)[:, 0]
        power = -(ft * v_top + fb * v_bottom)
        wf = float(np.trapezoid(power, t)) if hasattr(np, "trapezoid") else float(np.trapz(power, t))
        out["work_drive_from_forces"] = wf
        out["drive_ratio_to_forces"] = work_drive / wf if wf else math.nan
    else:
        out["work_drive_from_forces"] = math.nan
        out["drive_ratio_to_forces"] = math.nan
    return out


def quadrature_error(rate: np.ndarray, duration: float) -> float:
    """Standard error of the trapezoid integral of a sampled rate over ``duration``
    whose part not followed by the samples is uncorrelated between them:
    duration * sqrt(var(second differences) / 6 / n) (NaN below 5 samples)."""
    r = np.asarray(rate, np.float64)
    r = r[np.isfinite(r)]
    if len(r) < 5:
        return math.nan
    d2 = r[2:] - 2.0 * r[1:-1] + r[:-2]
    return float(duration * math.sqrt(float(np.var(d2)) / 6.0 / len(r)))


#: the MD energy table's columns the sampled balance needs (of :data:`xval.trajectory.ENERGY_COLUMNS`)
SAMPLE_COLUMNS = ("stage", "time", *SERIES_ENERGY_COLUMNS, "energy_elastic", "dissipation_rate")


def _sampled(ser: dict[str, np.ndarray], v_top: float, v_bottom: float,
             samples: dict[str, np.ndarray]) -> dict[str, Any]:
    """The MD balance: works, kinetic and elastic energy at the first and last
    shear frames, the dissipation = the trapezoid of the sampled rate over them
    +- its quadrature error."""
    from . import stats
    if any(c not in samples for c in SAMPLE_COLUMNS):
        return _missing("the energy table lacks columns " + ", ".join(
            c for c in SAMPLE_COLUMNS if c not in samples))
    tab = {c: np.asarray(samples[c], np.float64) for c in SAMPLE_COLUMNS}
    row = ((tab["stage"] == 1) & np.isfinite(tab["work_drive"]) & np.isfinite(tab["work_external"])
           & np.isfinite(tab["kinetic_energy_total"]) & np.isfinite(tab["energy_elastic"]))
    idx = np.nonzero(row)[0]
    if len(idx) < 2:
        return _missing("fewer than 2 shear frames with finite works and energies (MD with "
                        "gravity: its work on the grains is not tallied)")
    a, b = int(idx[0]), int(idx[-1])
    t0, t1 = float(tab["time"][a]), float(tab["time"][b])
    tt = tab["time"][a:b + 1]
    rate_all = tab["dissipation_rate"][a:b + 1]
    good = (tab["stage"][a:b + 1] == 1) & np.isfinite(rate_all)
    rate = rate_all[good]
    if len(rate) < 2:
        return _missing("fewer than 2 shear frames with a dissipation rate")
    me = stats.mean_error(rate)
    dur = t1 - t0
    # the trapezoid over [t0, t1]; a frame without a rate (the shear start) takes its neighbour's
    filled = np.interp(tt, tt[good], rate)
    diss = float(np.trapezoid(filled, tt)) if hasattr(np, "trapezoid") else float(np.trapz(filled, tt))
    diss_err = quadrature_error(rate, dur)
    d = {c: float(tab[c][b] - tab[c][a]) for c in ("work_drive", "work_external",
                                                   "kinetic_energy_total", "energy_elastic")}
    resid = d["work_drive"] + d["work_external"] - diss - d["kinetic_energy_total"] - d["energy_elastic"]
    scale = abs(d["work_drive"]) + abs(d["work_external"])
    strain = np.asarray(ser["strain"], np.float64)
    st = np.asarray(ser.get("time", []), np.float64)
    s0, s1 = (np.interp([t0, t1], st, strain) if len(st) == len(strain) and len(st) > 1
              else (math.nan, math.nan))
    out = {"status": "ok", "estimator": "sampled dissipation rate",
           "interval_strain": [float(s0), float(s1)],
           "work_drive": d["work_drive"], "work_external": d["work_external"],
           "dissipated": diss, "dissipated_err": diss_err, "kinetic_change": d["kinetic_energy_total"],
           "elastic_change": d["energy_elastic"], "residual": resid,
           "closure": resid / scale if scale > 0 else math.nan,
           "closure_err": diss_err / scale if scale > 0 else math.nan,
           "closure_n_err": resid / diss_err if diss_err > 0 else math.nan,
           "rate_samples": int(len(rate)), "rate_tau": me.tau,
           "dissipated_err_ensemble": me.se * dur,
           "dissipation_min_increment": (float(rate.min() / me.mean) if len(rate) and me.mean > 0
                                         else math.nan)}
    if "dissipation_tangential" in samples:
        tg = np.asarray(samples["dissipation_tangential"], np.float64)[a:b + 1]
        tg = tg[np.isfinite(tg)]
        out["tangential_share"] = float(tg.mean() / me.mean) if len(tg) and me.mean > 0 else math.nan
    wd = np.asarray(ser.get("work_drive", [math.nan]), np.float64)
    out.update(_drive_from_forces(ser, v_top, v_bottom, float(wd[-1] - wd[0])))
    return out
