"""What to do about an inconclusive verdict, in the user's units, from measured rates.

An inconclusive verdict is only useful with its next step: how much longer the
runs must be, or how many more samples, and what that costs on this machine.
The rates are the runs' own (``wall_time_s`` / ``strain`` of the shear stage,
``compression_time_s`` of the preparation), so the estimate is what these runs
measured, not a model.

Three kinds of gap, each with its remedy:

* **not steady** (no value): the steady-state detector found no stationary
  start in the first half of a series; the remedy is a run twice as long.
* **too short for an honest error** (a value, no error): a series needs
  ``compare.stats.MIN_RATIO`` correlation times of steady window; the window
  must grow by MIN_RATIO / neff; with >= ``MIN_SCATTER_SAMPLES`` samples the
  scatter of the paired differences stands in, so adding samples is the other
  remedy.
* **interval straddles the margin**: the standard error falls as 1/sqrt(k)
  with k times the statistics (k = the verdict's ``scale_to_decide``): either
  the steady window of every run grows by k, or the number of sample pairs
  does. Beyond :data:`MAX_SCALE` the difference sits on the margin and no
  affordable run decides it: said as "not reachable".
"""
from __future__ import annotations

import math
import os
from typing import Any, Sequence

__all__ = ["MAX_SCALE", "run_rates", "extend_cost", "replica_cost", "short_factor", "next_step", "annotate"]

#: beyond this factor on the statistics an inconclusive verdict is called unreachable
MAX_SCALE = 25.0
#: the correlation-time ratio below which a series has no honest error (compare.stats.MIN_RATIO)
MIN_RATIO = 20.0
#: fewest samples whose paired-difference scatter stands in for the runs' own errors
MIN_SCATTER_SAMPLES = 3
#: smallest step worth a round: 1.5x the statistics (compare.sequential.MIN_STEP)
MIN_STEP = 1.5


def _cores() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - non-Linux
        return max(1, os.cpu_count() or 1)


def _num(s: dict, k: str) -> float:
    v = s.get(k)
    try:
        return math.nan if v is None else float(v)
    except (TypeError, ValueError):
        return math.nan


def run_rates(s: dict[str, Any]) -> dict[str, float]:
    """One run's measured cost: seconds per unit strain of shear, seconds of compression,
    the strain reached and where its steady window starts."""
    strain, wall = _num(s, "strain"), _num(s, "wall_time_s")
    per = wall / strain if strain > 0 and math.isfinite(wall) else math.nan
    sf = _num(s, "steady_from")
    return {"s_per_strain": per, "compression_s": _num(s, "compression_time_s"),
            "strain": strain, "steady_from": sf if math.isfinite(sf) else 0.0}


def _strain(x: float) -> str:
    """A strain as a person writes it: 9, 13, 120 (never 1.2e+02)."""
    return f"{x:.0f}" if x >= 10 else f"{x:.2g}"


def _minutes(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "cost unknown"
    if seconds < 90:
        return f"about {max(1, round(seconds / 10) * 10):.0f} s"
    return f"about {seconds / 60:.0f} min" if seconds < 5400 else f"about {seconds / 3600:.1f} h"


def extend_cost(runs: Sequence[dict], factor: float, cores: int) -> tuple[float, float]:
    """(strain to extend every run to, wall seconds on ``cores``) for a window ``factor`` longer."""
    targets, cost = [], 0.0
    for s in runs:
        r = run_rates(s)
        window = max(r["strain"] - r["steady_from"], 1e-9)
        target = r["steady_from"] + factor * window
        targets.append(target)
        cost += (target - r["strain"]) * r["s_per_strain"]
    return max(targets), cost / min(cores, max(1, len(runs)))


def replica_cost(samples: Sequence[Sequence[dict]], n_target: int, cores: int) -> tuple[int, float]:
    """(sample pairs to add, wall seconds) to reach ``n_target`` samples at the runs' length."""
    add = max(0, n_target - len(samples))
    per_sample = 0.0
    for s in samples[0] if samples else ():
        r = run_rates(s)
        comp = r["compression_s"] if math.isfinite(r["compression_s"]) else 0.0
        per_sample += comp + r["strain"] * r["s_per_strain"]
    return add, add * per_sample / cores


def short_factor(runs: Sequence[dict], quantity: str) -> float:
    """Factor on the steady window that gives the shortest run MIN_RATIO correlation times
    of its series (with 20 % to spare); 2 when no run says its effective count."""
    neffs = [_num(s, quantity + "_neff") for s in runs]
    neffs = [x for x in neffs if math.isfinite(x) and x > 0]
    return max(MIN_RATIO / min(neffs) * 1.2, 1.2) if neffs else 2.0


def next_step(verdict: dict[str, Any], samples: Sequence[Sequence[dict]],
              cores: int | None = None) -> dict[str, Any] | None:
    """The next step for one quantity at one point, or None when it is decided.

    Args:
        verdict: a Verdict's ``to_dict()`` (status, diff, diff_err, ci, margin,
            scale_to_decide).
        samples: per sample pair, the two runs' summaries.
        cores (int | None): cores the next round may use [default: this machine's].

    Returns:
        dict: ``action`` ("extend", "replicas", "unreachable", "rerun"),
        ``text`` (one line for the user), ``extend_to_strain``, ``extend_s``,
        ``add_samples``, ``replicas_s`` (wall seconds on ``cores``), ``cores``.
    """
    if verdict.get("status") != "inconclusive" or not samples:
        return None
    cores = cores or _cores()
    runs = [s for pair in samples for s in pair]
    n = len(samples)
    diff, margin = _num(verdict, "diff"), _num(verdict, "margin")
    out = {"cores": cores, "extend_to_strain": math.nan, "extend_s": math.nan,
           "add_samples": 0, "replicas_s": math.nan}
    if not math.isfinite(diff):
        # no value: a run was not steady (or the quantity is undefined for it)
        unsteady = [s for s in runs if s.get("steady") is False]
        if unsteady:
            strain, secs = extend_cost(unsteady, 2.0, cores)
            out.update(action="extend", extend_to_strain=strain, extend_s=secs,
                       text=f"not steady at strain {_strain(max(_num(s, 'strain') for s in unsteady))}: "
                            f"extend to strain {_strain(strain)} ({_minutes(secs)} on {cores} cores)")
        else:
            out.update(action="none", text="not measurable in these runs (see the reason: e.g. a "
                                           "fit parameter the profiles do not identify)")
        return out
    k = _num(verdict, "scale_to_decide")
    if verdict.get("cause") == "not stationary":
        # the steady window drifts: a longer window (the drift averages out or the detector
        # moves the start) or more samples (their scatter bounds a slow drift) decide it
        strain, secs = extend_cost(runs, 2.0, cores)
        add, rsecs = replica_cost(samples, max(MIN_SCATTER_SAMPLES, n + 1), cores)
        out.update(action="extend" if secs <= rsecs else "replicas", extend_to_strain=strain,
                   extend_s=secs, add_samples=add, replicas_s=rsecs,
                   text=f"not stationary (its steady window drifts): extend to strain {_strain(strain)} "
                        f"({_minutes(secs)} on {cores} cores), or add {add} sample pair"
                        f"{'s' * (add > 1)} ({_minutes(rsecs)}: their scatter bounds a slow drift)")
        return out
    if not math.isfinite(k) or not math.isfinite(_num(verdict, "diff_err")):
        # a value without an honest error: windows too short for their correlation time
        k = short_factor(runs, verdict.get("quantity", ""))
        strain, secs = extend_cost(runs, k, cores)
        add, rsecs = replica_cost(samples, MIN_SCATTER_SAMPLES, cores)
        out.update(extend_to_strain=strain, extend_s=secs, add_samples=add, replicas_s=rsecs)
        alt = (f", or add {add} sample pair{'s' * (add > 1)} ({_minutes(rsecs)}: with "
               f">= {MIN_SCATTER_SAMPLES} samples their scatter gives the error)") if add else ""
        out.update(action="extend" if not add or secs <= rsecs else "replicas",
                   text=f"too short for an honest error: extend to strain {_strain(strain)} "
                        f"({_minutes(secs)} on {cores} cores){alt}")
        return out
    k = max(k, MIN_STEP)  # an interval that barely misses (k near or below 1) still needs a real step
    if k > MAX_SCALE:
        why = (f"the difference {diff:.3g} sits near the margin +-{margin:.3g}"
               if abs(abs(diff) - margin) < 0.25 * margin else
               f"the error {_num(verdict, 'diff_err'):.2g} is large against the margin +-{margin:.3g} "
               "(larger systems, or many more samples)")
        out.update(action="unreachable",
                   text=f"not reachable: deciding needs about {k:.0f}x these runs' statistics: {why}")
        return out
    strain, secs = extend_cost(runs, k, cores)
    add, rsecs = replica_cost(samples, math.ceil(n * k), cores)
    alt = f" or add {add} sample pair{'s' * (add > 1)} ({_minutes(rsecs)})" if add else ""
    out.update(extend_to_strain=strain, extend_s=secs, add_samples=add, replicas_s=rsecs,
               action="extend" if not add or secs <= rsecs else "replicas",
               text=f"extend to strain {_strain(strain)} ({_minutes(secs)} on {cores} cores){alt}")
    return out


def annotate(rep: dict[str, Any], summaries: dict[str, dict], cores: int | None = None) -> None:
    """Add ``next`` to every inconclusive point verdict of a judge() report, and to each
    table row the costliest next step among its points (every point must decide)."""
    by_eng: dict[str, list[dict]] = {}
    for pt in rep.get("points", []):
        samples = [(summaries[a], summaries[b]) for a, b in pt["labels"]
                   if a in summaries and b in summaries]
        for q, qd in pt["quantities"].items():
            nx = next_step({**qd["method"], "quantity": q}, samples, cores)
            qd["next"] = nx
            if nx is not None:
                by_eng.setdefault(f"{q}|{pt['engines']}", []).append(nx)
    for row in rep.get("table", []):
        cands = by_eng.get(f"{row['quantity']}|{row['engines']}", [])
        if row["status"] != "inconclusive" or not cands:
            row["next"] = None
            continue
        unreachable = [c for c in cands if c["action"] == "unreachable"]

        def cost(c):
            v = [x for x in (c["extend_s"], c["replicas_s"]) if math.isfinite(x)]
            return min(v) if v else -1.0
        row["next"] = unreachable[0] if unreachable else max(cands, key=cost)
