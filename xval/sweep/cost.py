"""The cost model: estimated wall time of a run (the dry run, the progress line's ETA),
refined by the runs already complete; and the dry run."""
from __future__ import annotations

import json
import math
import statistics
from pathlib import Path

from ..scene import Scene
from .index import plan_modes, prepare_dir
from .plan import RunSpec, Sweep

__all__ = ["DEFAULT_RATES", "measured_rates", "estimate_cost", "estimate_split", "fmt_s",
           "dry_run"]

#: default cost model per engine (dry-run and ETA until runs of this DIR refine it):
#: start [s] (interpreter, imports, sample, summary), compression [s per disk],
#: shear [s per disk per second of simulated shear]. Measured on this 2-core machine
#: on 60-300-disk scenes (benchmarks/bench_sweep.py; benchmarks/results/bench_sweep.json).
DEFAULT_RATES = {
    "nscd": {"start_s": 1.7, "compression_s_per_disk": 0.012, "shear_s_per_disk_per_s": 0.055},
    "lammps": {"start_s": 4.0, "compression_s_per_disk": 0.17, "shear_s_per_disk_per_s": 0.24},
    "liggghts": {"start_s": 4.0, "compression_s_per_disk": 0.17, "shear_s_per_disk_per_s": 0.24},
}


def _shear_time(scene: Scene) -> float:
    """Simulated duration of the shear stage [s] (strain / gamma_e)."""
    return scene.run.strain / scene.shear_rate


def measured_rates(runs: list[RunSpec], out: Path) -> dict[str, dict[str, float]]:
    """DEFAULT_RATES refined from the complete runs in ``out`` (medians per engine)."""
    rates = {e: dict(v) for e, v in DEFAULT_RATES.items()}
    acc: dict[str, dict[str, list]] = {}
    for r in runs:
        s = r.state.get("_summary")
        if s is None:
            p = out / r.id / "summary.json"
            if not p.exists():
                continue
            try:
                s = json.loads(p.read_text())
            except (OSError, ValueError):
                continue
        n = r.scene.particles.n
        a = acc.setdefault(r.engine, {"c": [], "k": [], "s": []})
        comp, shear = s.get("compression_time_s"), s.get("wall_time_s")
        if isinstance(comp, (int, float)) and isinstance(shear, (int, float)):
            if not (s.get("compression") or {}).get("reused"):   # a stored one costs ~0
                a["c"].append(comp / n)
            a["k"].append(shear / (n * _shear_time(r.scene)))
            wall = r.state.get("wall_s")
            if isinstance(wall, (int, float)) and r.state.get("mode") in ("fresh", "force"):
                a["s"].append(max(0.0, wall - comp - shear))
    for e, a in acc.items():
        if a["c"]:
            rates[e]["compression_s_per_disk"] = statistics.median(a["c"])
        if a["k"]:
            rates[e]["shear_s_per_disk_per_s"] = statistics.median(a["k"])
        if a["s"]:
            rates[e]["start_s"] = statistics.median(a["s"])
    return rates


def estimate_cost(run: RunSpec, rates: dict) -> float:
    """Estimated wall time of one run [s] from the per-engine rates."""
    r = rates.get(run.engine, DEFAULT_RATES["nscd"])
    n = run.scene.particles.n
    return (r["start_s"] + r["compression_s_per_disk"] * n
            + r["shear_s_per_disk_per_s"] * n * _shear_time(run.scene))


def estimate_split(run: RunSpec, rates: dict) -> tuple[float, float, float]:
    """(start, compression, shear) parts of :func:`estimate_cost` [s]."""
    r = rates.get(run.engine, DEFAULT_RATES["nscd"])
    n = run.scene.particles.n
    return (r["start_s"], r["compression_s_per_disk"] * n,
            r["shear_s_per_disk_per_s"] * n * _shear_time(run.scene))


def fmt_s(s: float) -> str:
    if not math.isfinite(s):
        return "?"
    s = int(round(s))
    if s < 60:
        return f"{s}s"
    if s < 3600:
        return f"{s // 60}m{s % 60:02d}s"
    return f"{s // 3600}h{(s % 3600) // 60:02d}m"


def dry_run(sweep: Sweep, out: Path, workers: int, force: bool = False) -> str:
    """The runs that a sweep would start, and their estimated cost; writes nothing."""
    out = Path(out).resolve()
    prev = prepare_dir(out, sweep, force=force, dry=True)
    plan_modes(sweep, out, prev)
    if force:
        for r in sweep.runs:
            r.state.update(status="pending", mode="fresh")
    rates = measured_rates(sweep.runs, out)
    from ..compression_store import compression_group
    w = max([3] + [len(r.id) for r in sweep.runs])
    lines = [f"{'run':{w}s} {'mode':7s} {'n':>6s} {'strain':>7s} {'cores':>5s} {'comp':>7s} "
             f"{'shear':>7s} {'est':>8s}"]
    total = comp_total = shear_total = 0.0
    groups: set[str] = set()    # runs of one compression group compress once (the store)
    for r in sweep.runs:
        if r.state["mode"] == "skip":
            start = comp = shear = 0.0
        else:
            start, comp, shear = estimate_split(r, rates)
            g = compression_group(r.scene, r.engine, r.cores if r.engine != "nscd" else 1)
            if g in groups:
                comp = 0.0
            groups.add(g)
        est = start + comp + shear
        total += est * r.cores
        comp_total += comp * r.cores
        shear_total += shear * r.cores
        lines.append(f"{r.id:{w}s} {r.state['mode']:7s} {r.scene.particles.n:6d} "
                     f"{r.scene.run.strain:7.3g} {r.cores:5d} {fmt_s(comp):>7s} {fmt_s(shear):>7s} "
                     f"{fmt_s(est):>8s}")
    todo = sum(r.state["mode"] != "skip" for r in sweep.runs)
    lines.append(f"{len(sweep.runs)} runs, {todo} to run, {len(groups)} compressions (runs of one "
                 f"sample, load and engine physics share one): core time about {fmt_s(comp_total)} "
                 f"compression + {fmt_s(shear_total)} shear")
    lines.append(f"{len(sweep.runs)} runs, {todo} to run: about {fmt_s(total)} of core time, "
                 f"{fmt_s(total / max(1, workers))} on {workers} cores "
                 "(rates: " + ", ".join(f"{e} {rates[e]['start_s']:.2g} s + "
                                       f"{rates[e]['compression_s_per_disk']:.2g} s/disk + "
                                       f"{rates[e]['shear_s_per_disk_per_s']:.2g} s/(disk s)"
                                       for e in sweep.engines) + ")")
    return "\n".join(lines)
