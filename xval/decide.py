"""``xval decide``: judge, then extend or replicate what is inconclusive, within a budget.

A sequential design on top of a sweep (docs/guide/decide.md):

1. **Round 0** runs the sweep (``xval sweep`` into ``DIR/r0``; a sweep already
   run there is reused).
2. **Each look** pairs every completed run (compare.judge) and judges each
   point (one engine pair at one state point, over its samples) on its own,
   at the interval level of a group-sequential boundary (compare.sequential:
   Lan–DeMets alpha spending over at most ``--looks`` looks, information
   fraction = the point's steady strain over all its samples against
   ``max_factor`` times the first look's), so that the false pass over every
   look stays at the 5 % of one look. A quantity that passes or fails at a
   look keeps that verdict; the point goes on while a quantity measured alike
   is inconclusive and reachable.
3. **The next round** gives each undecided point the cheaper, at the runs'
   measured rates (compare.next_step), of extending every run of the point
   (``xval run --resume --set run.strain=S``: the runs continue bit for bit)
   or adding sample pairs (new seeds, each engine), by the factor that would
   decide its worst quantity; the round is shrunk to the budget left, or not
   started when even the smallest step does not fit.
4. It stops when every point is decided, unreachable, out of looks, or the
   budget is spent; ``DIR/decide.txt`` and ``DIR/decide.json`` say the verdict
   per quantity and point, the looks, and what was spent.

Resumable: ``DIR/decide.json`` is written (atomically) before each round's
jobs start and after each look; a rerun after an interruption (kill -9
included) resumes the round's jobs (each ``xval run --resume``) and goes on.
Exit with the overall verdict: 0 pass, 1 fail, 3 inconclusive.
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from .engine_api import atomic_write_text, json_text
from .runner import EXIT_INTERRUPTED, VERDICT_EXIT, BadInput

__all__ = ["cmd_decide", "FORMAT"]

FORMAT = "xval-decide/1"
#: planned cost x this = what a round is allowed to cost against the budget (process start-up,
#: re-reading trajectories, the judge; measured: a tiny round cost 1.2x its estimate on a loaded machine)
COST_SAFETY = 1.3
STATE = "decide.json"


# --------------------------------------------------------------------------
# the state of a decision (decide.json)
# --------------------------------------------------------------------------

def _load_state(out: Path) -> dict | None:
    p = out / STATE
    if not p.exists():
        return None
    try:
        st = json.loads(p.read_text())
    except (OSError, ValueError) as e:
        raise BadInput(f"--out {out}: {STATE} is unreadable ({e}); use --force to start over") from None
    if st.get("format") != FORMAT:
        raise BadInput(f"--out {out}: {STATE} is not an xval decide state; use another --out")
    return st


def _save(out: Path, st: dict) -> None:
    atomic_write_text(out / STATE, json_text(st))


# --------------------------------------------------------------------------
# one look
# --------------------------------------------------------------------------

def _num(x) -> float:
    try:
        return math.nan if x is None else float(x)
    except (TypeError, ValueError):
        return math.nan


def _window(s: dict) -> float:
    """Steady strain of a run (strain - steady_from; 0 when not steady)."""
    if s.get("steady") is False:
        return 0.0
    sf = _num(s.get("steady_from"))
    return max(_num(s.get("strain")) - (sf if math.isfinite(sf) else 0.0), 0.0)


def _info(pairs) -> float:
    """Statistics of a point: the steady strain over its samples (the shorter run of each pair)."""
    return float(sum(min(_window(p.a.summary), _window(p.b.summary)) for p in pairs))


def _groups(pairs) -> dict[str, list]:
    out: dict[str, list] = {}
    for p in pairs:
        out.setdefault(f"{p.engines}|{p.point}", []).append(p)
    return out


def _look(out: Path, st: dict, tolerances, design, allow_unlike: bool) -> dict[str, Any]:
    """Judge every point at its own look level; freeze what decides; return the pairs by point."""
    from compare.judge import CompareInputError, judge, load_runs, pair_runs
    from compare.sequential import look_level
    try:
        runs = load_runs(_run_sources(out, st))
        pairs = pair_runs(runs, strict=False)
    except CompareInputError as e:
        raise BadInput(f"decide: nothing to judge ({e})") from None
    groups = _groups(pairs)
    for key, ps in sorted(groups.items()):
        pt = st["points"].setdefault(key, {"engines": ps[0].engines, "I_nominal": ps[0].a.summary.get("I_nominal"),
                                           "fractions": [], "info": [], "decided": {}, "open": {},
                                           "status": "open"})
        if pt["status"] != "open":
            continue
        info = _info(ps)
        if not pt["info"] or info > pt["info"][-1] * (1 + 1e-6):
            pt["info"].append(info)
        base = pt["info"][0] if pt["info"][0] > 0 else max(info, 1e-9)
        fr = [min(max(x / (design.max_factor * base), 1e-6), 1.0) for x in pt["info"]]
        pt["fractions"] = fr
        level = look_level(design, fr)
        tol = {q: dataclasses.replace(t, level=level) for q, t in tolerances.items()}
        rep = judge(ps, tol, allow_unlike=allow_unlike)
        pt["level"] = level
        pt["labels"] = [[p.a.label, p.b.label] for p in ps]
        pt["open"] = {}
        look = len(fr)
        for row in rep["table"]:
            if not row.get("in_verdict", True):
                continue
            q = row["quantity"]
            if q in pt["decided"]:
                continue
            w = row["worst"]
            entry = {"status": row["status"], "look": look, "level": level, "diff": w.get("diff"),
                     "diff_err": w.get("diff_err"), "margin": w.get("margin"), "reason": w.get("reason"),
                     "scale_to_decide": w.get("scale_to_decide"), "next": row.get("next")}
            if row["status"] in ("pass", "fail"):
                pt["decided"][q] = entry
            else:
                pt["open"][q] = entry
        if not pt["open"]:
            pt["status"] = "decided"
    return groups


def _run_sources(out: Path, st: dict) -> list[Path]:
    src = [out / "r0"]
    for rnd in st["rounds"][1:]:
        src += [out / j["out"] for j in rnd["jobs"] if j["kind"] == "replica"
                and (out / j["out"] / "summary.json").exists()]
    return src


# --------------------------------------------------------------------------
# planning a round
# --------------------------------------------------------------------------

def _factor(entry: dict, pairs, design, fractions) -> tuple[float, str]:
    """(factor on the point's statistics, "" or why it cannot be reached) for one open quantity.

    A quantity without an honest error (windows shorter than 20 correlation times) asks
    for the window that gives one; :func:`_replica_target` says how many samples would
    (their scatter stands in for the runs' own errors from MIN_SCATTER_SAMPLES on)."""
    from compare.next_step import short_factor
    from compare.sequential import next_step
    from compare.verdict import Verdict
    if not math.isfinite(_num(entry.get("diff"))):
        runs = [s for p in pairs for s in (p.a.summary, p.b.summary)]
        if any(s.get("steady") is False for s in runs):
            return 2.0, ""
        return 0.0, "no value in these runs"
    if not math.isfinite(_num(entry.get("diff_err"))):
        runs = [s for p in pairs for s in (p.a.summary, p.b.summary)]
        return min(short_factor(runs, entry.get("quantity", "")), 1.0 / fractions[-1]), ""
    w = entry
    v = Verdict(quantity=w.get("quantity", ""), status="inconclusive", diff=_num(w["diff"]),
                diff_err=_num(w["diff_err"]), df=math.nan, ci=(math.nan, math.nan),
                margin=_num(w["margin"]), level=_num(w["level"]),
                scale_to_decide=_num(w.get("scale_to_decide")), reason=str(w.get("reason")))
    step = next_step(v, design, fractions)
    return (step.factor, "") if step.action == "extend" else (0.0, step.reason)


def _replica_target(entry: dict, n: int, factor: float) -> int:
    """Sample pairs that would decide one open quantity: n x factor, or, for a quantity
    without an honest error, enough samples for the scatter of the paired differences."""
    from compare.next_step import MIN_SCATTER_SAMPLES
    if not math.isfinite(_num(entry.get("diff_err"))) and math.isfinite(_num(entry.get("diff"))):
        return max(MIN_SCATTER_SAMPLES, n + 1)
    return math.ceil(n * factor)


def _plan_round(out: Path, st: dict, groups, design, budget_left: float, cores: int) -> list[dict]:
    """The jobs of the next round (may be empty: nothing reachable or affordable)."""
    from compare.next_step import extend_cost, replica_cost
    jobs: list[dict] = []
    costs = []
    for key, pt in sorted(st["points"].items()):
        if pt["status"] != "open" or key not in groups:
            continue
        ps = groups[key]
        fac, why, target = 1.0, [], len(ps)
        for q, e in pt["open"].items():
            e["quantity"] = q
            f, reason = _factor(e, ps, design, pt["fractions"])
            if f > 0:
                fac = max(fac, f)
                target = max(target, _replica_target(e, len(ps), f))
            else:
                why.append(f"{q}: {reason}")
        if why and fac <= 1.0:
            pt["status"] = "unreachable"
            pt["why"] = "; ".join(why)
            continue
        if len(pt["fractions"]) >= design.looks:
            pt["status"] = "out of looks"
            continue
        room = 1.0 / pt["fractions"][-1]
        fac = min(fac, room)
        samples = [(p.a.summary, p.b.summary) for p in ps]
        runs = [s for pair in samples for s in pair]
        strain, ext_s = extend_cost(runs, fac, cores)
        add, rep_s = replica_cost(samples, target, cores)
        costs.append((key, pt, ps, fac, strain, ext_s, add, rep_s))
    total = COST_SAFETY * sum(min(c[5], c[7]) if math.isfinite(c[7]) and c[6] else c[5] for c in costs)
    scale = 1.0
    if total > budget_left > 0:
        scale = budget_left / total
    for key, pt, ps, fac, strain, ext_s, add, rep_s in costs:
        use_rep = add > 0 and math.isfinite(rep_s) and rep_s < ext_s
        if scale < 1.0:
            fac_s = 1.0 + (fac - 1.0) * scale
            if fac_s < 1.25:
                pt["status"] = "budget spent"
                continue
            samples = [(p.a.summary, p.b.summary) for p in ps]
            strain, ext_s = extend_cost([s for pair in samples for s in pair], fac_s, cores)
            add, rep_s = replica_cost(samples, max(len(ps) + 1, math.ceil(len(ps) * fac_s)), cores)
            use_rep = add > 0 and rep_s < ext_s
        if use_rep:
            seeds = sorted({_seed_of(p.a) for p in ps})
            nxt = max(seeds + [max(st.get("seeds_used", [0]))]) + 1
            for k in range(add):
                seed = nxt + k
                for r in (ps[0].a, ps[0].b):
                    jobs.append({"kind": "replica", "point": key, "engine": r.engine, "seed": seed,
                                 "scene": str(Path(r.path) / "scene.toml"),
                                 "out": f"extra/{r.engine}/{Path(r.path).parent.name}/seed{seed}",
                                 "cost_s": rep_s / max(add, 1) / 2})
                st.setdefault("seeds_used", []).append(seed)
        else:
            for p in ps:
                for r in (p.a, p.b):
                    jobs.append({"kind": "extend", "point": key, "engine": r.engine,
                                 "scene": str(Path(r.path) / "scene.toml"), "out": str(Path(r.path)),
                                 "strain": round(strain, 3), "cost_s": ext_s / max(len(ps), 1) / 2})
    return jobs


def _seed_of(run) -> int:
    name = Path(run.path).name
    return int(name[4:]) if name.startswith("seed") and name[4:].isdigit() else 0


# --------------------------------------------------------------------------
# running a round
# --------------------------------------------------------------------------

def _job_argv(job: dict, out: Path) -> list[str]:
    target = Path(job["out"]) if Path(job["out"]).is_absolute() else out / job["out"]
    argv = [sys.executable, "-m", "xval.cli", "run", job["scene"], "--engine", job["engine"],
            "--out", str(target), "--quiet"]
    if job["kind"] == "extend":
        argv += ["--resume", "--set", f"run.strain={job['strain']!r}"]
    else:
        argv += ["--set", f"scene.seed={job['seed']}"]
        if target.exists():
            argv += ["--resume"]
    return argv


def _job_done(job: dict, out: Path) -> bool:
    target = Path(job["out"]) if Path(job["out"]).is_absolute() else out / job["out"]
    s = target / "summary.json"
    if not s.exists():
        return False
    if job["kind"] == "extend":
        try:
            return _num(json.loads(s.read_text()).get("strain")) >= job["strain"] * (1 - 1e-6)
        except (OSError, ValueError):
            return False
    return True


def _run_jobs(jobs: list[dict], out: Path, workers: int, quiet: bool) -> list[dict]:
    """Run the round's jobs, ``workers`` at a time; returns the failed ones."""
    todo = [j for j in jobs if not _job_done(j, out)]
    logs = out / "logs"
    logs.mkdir(exist_ok=True)
    running: list[tuple[dict, subprocess.Popen, Any]] = []
    failed = []
    done = len(jobs) - len(todo)
    while todo or running:
        while todo and len(running) < workers:
            j = todo.pop(0)
            name = f"{j['kind']}-{j['engine']}-{Path(j['out']).parent.name}-{Path(j['out']).name}.log"
            fh = open(logs / name, "a")
            running.append((j, subprocess.Popen(_job_argv(j, out), stdout=fh, stderr=subprocess.STDOUT,
                                                start_new_session=False), fh))
        time.sleep(0.5)
        for item in list(running):
            j, pr, fh = item
            if pr.poll() is None:
                continue
            fh.close()
            running.remove(item)
            done += 1
            if pr.returncode == EXIT_INTERRUPTED or pr.returncode < 0:
                raise KeyboardInterrupt
            if pr.returncode != 0 or not _job_done(j, out):
                failed.append({**j, "rc": pr.returncode})
            if not quiet:
                print(f"decide:   {done}/{len(jobs)} jobs done ({j['kind']} {j['engine']} -> "
                      f"{j.get('strain', 'seed ' + str(j.get('seed')))})", file=sys.stderr)
    return failed


# --------------------------------------------------------------------------
# the command
# --------------------------------------------------------------------------

def _overall(st: dict) -> str:
    from compare.verdict import FAIL, INCONCLUSIVE, PASS
    statuses = [e["status"] for pt in st["points"].values() for e in pt["decided"].values()]
    opened = sum(len(pt["open"]) for pt in st["points"].values())
    if not statuses and not opened:
        return INCONCLUSIVE
    if any(s == FAIL for s in statuses):
        return FAIL
    return PASS if not opened else INCONCLUSIVE


def _text(st: dict, verdict: str) -> str:
    from compare.verdict_text import MEANING
    spent = st["spent_s"] / 60
    lines = [f"decide: verdict {verdict} — {MEANING.get(verdict, '')}",
             f"  {len(st['rounds'])} round(s), {spent:.1f} of {st['budget_s'] / 60:.0f} min spent; "
             f"looks at most {st['design']['looks']} ({st['design']['kind']} alpha spending)"]
    for key, pt in sorted(st["points"].items(), key=lambda kv: (kv[1]["engines"], _num(kv[1]["I_nominal"]))):
        lines.append(f"point {pt['engines']} at I_e = {pt['I_nominal']}: {pt['status']}, "
                     f"{len(pt['labels'])} sample pair(s), look {len(pt['fractions'])} "
                     f"(interval level {pt.get('level', 0.9):.3f})" + (f": {pt['why']}" if pt.get("why") else ""))
        for q, e in list(pt["decided"].items()) + list(pt["open"].items()):
            d = f"{_num(e['diff']):.3g} +- {_num(e['diff_err']):.2g}"
            lines.append(f"  {q:<22} {e['status']:<13} {d:<22} +-{_num(e['margin']):.2g}  look {e['look']}: "
                         f"{e['reason']}")
    return "\n".join(lines)


def cmd_decide(args) -> int:
    """``xval decide SWEEP --out DIR --budget MIN``: the sequential design (module docstring)."""
    from compare.sequential import Design
    from compare.verdict import ToleranceError, load_tolerances
    from . import sweep as sw
    out = Path(args.out)
    if not args.budget > 0:
        raise BadInput(f"--budget: must be > 0 minutes, got {args.budget!r}")
    try:
        tolerances = load_tolerances(args.tolerances)
    except ToleranceError as e:
        raise BadInput(str(e)) from None
    workers = args.workers or len(os.sched_getaffinity(0))
    plan = sw.load_sweep(args.sweep, args.set or [], workers=workers)  # bad file: exit 2, nothing written
    design = Design(looks=args.looks)
    if out.exists() and not out.is_dir():
        raise BadInput(f"--out {out}: exists and is not a directory")
    if args.force and out.exists() and not args.dry_run:
        import shutil
        if not (out / STATE).exists() and any(out.iterdir()):
            raise BadInput(f"--out {out}: not an xval decide directory; --force removes only those")
        shutil.rmtree(out)
    st = _load_state(out) if out.exists() else None
    if args.dry_run:
        from .sweep.cost import dry_run
        print(dry_run(plan, out / "r0", workers))
        print(f"decide: then up to {design.looks - 1} more round(s) within {args.budget:g} min: each "
              "inconclusive point is extended (xval run --resume, more strain) or given more sample "
              "pairs, whichever its runs' measured rates say is cheaper", file=sys.stderr)
        return 0
    out.mkdir(parents=True, exist_ok=True)
    if st is None:
        st = {"format": FORMAT, "sweep_file": str(Path(args.sweep).resolve()), "budget_s": args.budget * 60,
              "spent_s": 0.0, "design": dataclasses.asdict(design), "rounds": [], "points": {},
              "allow_unlike": bool(args.allow_unlike)}
        _save(out, st)
    quiet = args.quiet
    t_start = time.perf_counter()
    spent0 = st["spent_s"]

    def spent() -> float:
        return spent0 + time.perf_counter() - t_start

    if not st["rounds"]:
        st["rounds"].append({"k": 0, "kind": "sweep", "jobs": [], "state": "running"})
        _save(out, st)
    if st["rounds"][0]["state"] != "done":
        rc = sw.run_sweep(plan, out / "r0", workers, quiet=quiet)
        if rc == EXIT_INTERRUPTED:
            raise KeyboardInterrupt
        st["rounds"][0]["state"] = "done"
        st["spent_s"] = spent()
        _save(out, st)
    while True:
        last = st["rounds"][-1]
        if last["state"] != "done":  # an interrupted round: finish its jobs first
            failed = _run_jobs(last["jobs"], out, workers, quiet)
            last["failed"] = failed
            last["state"] = "done"
            st["spent_s"] = spent()
            _save(out, st)
        groups = _look(out, st, tolerances, design, st["allow_unlike"])
        st["spent_s"] = spent()
        _save(out, st)
        verdict = _overall(st)
        if not quiet:
            n_open = sum(pt["status"] == "open" for pt in st["points"].values())
            print(f"decide: look {len(st['rounds'])}: verdict so far {verdict}; {n_open} point(s) open; "
                  f"{st['spent_s'] / 60:.1f} of {st['budget_s'] / 60:.0f} min spent", file=sys.stderr)
        left = st["budget_s"] - st["spent_s"]
        jobs = _plan_round(out, st, groups, design, left, workers) if left > 0 else []
        if left <= 0:
            for pt in st["points"].values():
                if pt["status"] == "open":
                    pt["status"] = "budget spent"
        if not jobs:
            break
        st["rounds"].append({"k": len(st["rounds"]), "kind": "extend/replica", "jobs": jobs,
                             "state": "running"})
        _save(out, st)
    verdict = _overall(st)
    st["verdict"] = verdict
    _save(out, st)
    text = _text(st, verdict)
    atomic_write_text(out / "decide.txt", text + "\n")
    print(text)
    return VERDICT_EXIT[verdict]
