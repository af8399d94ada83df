"""The sweep directory: its index (sweep.json / sweep.partial.json), the table
(summaries.csv), and each run's mode from what the directory holds."""
from __future__ import annotations

import csv
import io
import json
import shutil
import time
from datetime import datetime, timezone
from pathlib import Path

from ..engine_api import atomic_write_text
from ..runner import BadInput, verify_run
from ..scene import SceneError, load_scene
from .plan import FORMAT, RunSpec, Sweep, SweepError, _bad, _scalar

__all__ = ["INDEX", "PARTIAL_INDEX", "TABLE", "prepare_dir", "plan_modes", "build_index", "write_table"]

INDEX = "sweep.json"
PARTIAL_INDEX = "sweep.partial.json"
TABLE = "summaries.csv"


def _iso(t: float) -> str:
    return datetime.fromtimestamp(t, timezone.utc).isoformat(timespec="milliseconds")


def _read_index(out: Path) -> dict | None:
    for name in (PARTIAL_INDEX, INDEX):
        p = out / name
        if p.exists():
            try:
                return json.loads(p.read_text())
            except (OSError, ValueError):
                raise _bad(f"--out {out}: {name} is unreadable; use --force to start over") from None
    return None


def prepare_dir(out: Path, sweep: Sweep, force: bool, dry: bool = False) -> dict | None:
    """Check DIR against this sweep; returns the previous index (None if new).

    A DIR made by another sweep definition is refused (exit 2); ``force`` (not ``dry``:
    the caller holds DIR/.sweep/lock) empties a sweep directory but that lock file, each
    run directory only once no process writes it (:func:`_remove_runs`), and starts over
    (a directory that is not a sweep directory is never removed).
    """
    if not out.exists():
        return None
    if not out.is_dir():
        raise _bad(f"--out {out}: exists and is not a directory")
    prev = None
    if (out / INDEX).exists() or (out / PARTIAL_INDEX).exists():
        try:
            prev = _read_index(out)
        except SweepError:
            if not force:
                raise
    is_sweep = prev is not None or (out / "sweep.toml").exists() or (out / ".sweep" / "lock").exists()
    if not is_sweep and any(out.iterdir()):
        raise _bad(f"--out {out}: exists and is not a sweep directory (no {INDEX}); use another --out")
    if force:
        if not dry:
            _remove_runs(out)
            for p in list(out.iterdir()):
                if p.name == ".sweep":
                    for q in list(p.iterdir()):
                        if q.name != "lock":
                            shutil.rmtree(q) if q.is_dir() else q.unlink(missing_ok=True)
                elif p.is_dir() and not p.is_symlink():
                    shutil.rmtree(p)
                else:
                    p.unlink(missing_ok=True)
        return None
    if prev is not None and prev.get("fingerprint") != sweep.fingerprint:
        raise _bad(f"--out {out}: made by another sweep definition ({prev.get('sweep_file')}, "
                   f"fingerprint {prev.get('fingerprint')} != {sweep.fingerprint}); "
                   "use another --out, or --force to start over")
    return prev


#: how long --force waits for a run's writer (an orphan of a killed sweep stopping) [s]
FORCE_WAIT_S = 180.0


def _remove_runs(out: Path) -> None:
    """Remove every run directory of DIR, each with its run lock held (its writer gone)."""
    import fcntl
    import os
    import sys
    from ..runner import RUN_LOCK, lock_holder
    for f in sorted(out.glob(f"*/*/*/{RUN_LOCK}")):
        try:
            fd = os.open(f, os.O_RDWR)
        except FileNotFoundError:
            continue
        try:
            t0, said = time.time(), False
            while True:
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                    break
                except BlockingIOError:
                    if time.time() - t0 > FORCE_WAIT_S:
                        raise _bad(f"--force: run {f.parent} is being written by pid {lock_holder(fd)}; "
                                   "nothing removed after it; stop it first") from None
                    if not said:
                        said = True
                        print(f"xval: run {f.parent} is being written by pid {lock_holder(fd)}; "
                              "waiting for it to stop", file=sys.stderr, flush=True)
                    time.sleep(0.2)
            shutil.rmtree(f.parent)
        finally:
            os.close(fd)


def plan_modes(sweep: Sweep, out: Path, prev: dict | None) -> None:
    """Decide each run's mode: skip (complete, hashes checked), resume, fresh or force."""
    prev_runs = {r["id"]: r for r in (prev or {}).get("runs", [])}
    for r in sweep.runs:
        old = prev_runs.get(r.id, {})
        r.state = {"status": "pending", "attempts": int(old.get("attempts", 0)),
                   "wall_s": old.get("wall_s"), "diagnostic": None, "mode": None,
                   "started": old.get("started"), "ended": old.get("ended"), "host": old.get("host"),
                   "worker": old.get("worker"), "scheduler": old.get("scheduler")}
        d = out / r.id
        want = r.hashes()
        if not d.exists():
            r.state["mode"] = "fresh"
            continue
        summ = d / "summary.json"
        if summ.exists():
            try:
                s = json.loads(summ.read_text())
            except (OSError, ValueError):
                s = {}
            got = {k: s.get(k) for k in want}
            if s.get("engine") == r.engine and got == want:
                try:
                    verify_run(d)  # its trajectory's checksums (issue 26: bit rot)
                except BadInput as e:
                    r.state["mode"] = "force"
                    r.state["note"] = f"complete but corrupted: run again ({e})"
                    continue
                r.state.update(status="done", mode="skip")
                r.state["_summary"] = s
                continue
            r.state["mode"] = "force"  # a stale result (another scene or code): run again
            r.state["note"] = "stale summary (hashes differ): run again"
            continue
        # interrupted: resume when the dir holds this very scene (the engine continues from
        # its checkpoint, or starts over where it has none); anything else starts over
        try:
            sc = load_scene(d / "scene.toml")
            same = sc.scene_hash() == want["scene_hash"] and sc.engine_hash(r.engine) == want["engine_hash"]
        except SceneError:
            same = False
        r.state["mode"] = "resume" if same else "force"
        if old.get("status") == "failed":
            r.state["mode"] = "force"  # a failed run starts over


def _run_entry(r: RunSpec) -> dict:
    st = r.state
    e = {"id": r.id, "engine": r.engine, "point": r.point, "replica": r.replica, "seed": r.seed,
         "settings": r.settings, "dir": r.id, **r.hashes(), "n_particles": r.scene.particles.n,
         "mpi": r.mpi, "cores": r.cores, "status": st.get("status", "pending"),
         "attempts": st.get("attempts", 0), "mode": st.get("mode"), "wall_s": st.get("wall_s"),
         "started": st.get("started"), "ended": st.get("ended"), "host": st.get("host"),
         "worker": st.get("worker"), "scheduler": st.get("scheduler"),
         "summary": f"{r.id}/summary.json" if st.get("status") == "done" else None,
         "diagnostic": st.get("diagnostic"), "log": f"jobs/{r.id}.log"}
    return e


def build_index(sweep: Sweep, out: Path, session: str, complete_pass: bool) -> dict:
    runs = [_run_entry(r) for r in sweep.runs]
    counts = {k: 0 for k in ("done", "failed", "interrupted", "running", "pending")}
    for e in runs:
        counts[e["status"]] = counts.get(e["status"], 0) + 1
    groups: dict[tuple, dict] = {}
    for r, e in zip(sweep.runs, runs):
        g = groups.setdefault((r.engine, e["physics_hash"], e["engine_hash"]),
                              {"engine": r.engine, "point": r.point, "physics_hash": e["physics_hash"],
                               "engine_hash": e["engine_hash"], "settings": r.settings, "runs": []})
        g["runs"].append(r.id)
    return {
        "format": FORMAT, "name": sweep.name, "sweep_file": str(sweep.path.resolve()),
        "fingerprint": sweep.fingerprint, "session": session, "updated": _iso(time.time()),
        "complete": complete_pass and counts["done"] == len(runs),
        "engines": sweep.engine_options,
        "axes": [{"key": a.key, "values": list(a.values), "zip": a.zip} for a in sweep.axes],
        "seeds": sweep.seeds, "counts": counts,
        "failed": [e["id"] for e in runs if e["status"] == "failed"],
        "groups": list(groups.values()), "runs": runs,
    }


def _flat_scalars(s: dict) -> dict:
    row = {}
    for k, v in s.items():
        if isinstance(v, dict):
            for k2, v2 in v.items():
                if _scalar(v2) or v2 is None:
                    row[f"{k}.{k2}"] = v2
        elif _scalar(v) or v is None:
            row[k] = v
    return row


def write_table(sweep: Sweep, out: Path, index: dict) -> None:
    """DIR/summaries.csv: one row per run (id, settings, status, hashes, the summary's scalars)."""
    axis_cols = [a.key for a in sweep.axes]
    head = ["id", "engine", "point", "replica", "seed", "status", "wall_s", "scene_hash", "sample_hash",
            "physics_hash", "engine_hash"]
    rows, extra = [], {}
    for r, e in zip(sweep.runs, index["runs"]):
        row = {k: e.get(k) for k in head}
        row.update({k: r.settings.get(k) for k in axis_cols})
        if e["status"] == "done":
            s = r.state.get("_summary")
            if s is None:
                s = json.loads((out / e["summary"]).read_text())
            for k, v in _flat_scalars(s).items():
                if k not in row:
                    extra.setdefault(k, None)
                    row[k] = v
        rows.append(row)
    cols = head + axis_cols + list(extra)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, extrasaction="ignore")
    w.writeheader()
    for row in rows:
        w.writerow({k: ("" if row.get(k) is None else row.get(k)) for k in cols})
    atomic_write_text(out / TABLE, buf.getvalue())
