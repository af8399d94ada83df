"""Running the sweep: one job per run (an ``xval run`` subprocess), the local pool and the
Dask executor, Ctrl-C handling, and the index kept current while it runs."""
from __future__ import annotations

import fcntl
import json
import os
import queue
import re
import shlex
import signal
import subprocess
import sys
import threading
import time
import uuid
from collections import deque
from pathlib import Path

from ..engine_api import atomic_write_text
from ..runner import NotAvailable, warn
from .index import INDEX, PARTIAL_INDEX, TABLE, _iso, build_index, plan_modes, prepare_dir, write_table
from .plan import RunSpec, Sweep, _bad
from .progress import SweepProgress, tail

__all__ = ["STOP_GRACE_S", "run_job", "run_sweep"]

#: seconds a stopped job gets to checkpoint and exit after SIGINT before SIGKILL [s]
STOP_GRACE_S = 120.0


def run_job(job: dict, stop_event: threading.Event | None = None,
            kill_event: threading.Event | None = None) -> dict:
    """Run one ``xval run`` subprocess; stop it with SIGINT when the sweep stops.

    The job stops when ``stop_event`` is set (local pool) or ``job["stop_file"]``
    exists (every executor: the sweep writes it on Ctrl-C), giving the child
    STOP_GRACE_S to checkpoint before SIGKILL. Picklable in and out (Dask).

    Args:
        job: ``id, engine, run_dir, scene_file, log_file, mode ("fresh"|"resume"|"force"),
            mpi, cores, stop_file, session, attempt``.
        stop_event: set by the local pool on Ctrl-C.
        kill_event: set on a third Ctrl-C: SIGKILL at once.

    Returns:
        dict: ``id, status ("done"|"failed"|"interrupted"), rc, wall_s [s], started, ended,
        diagnostic, host``.
    """
    stop_file = Path(job["stop_file"])

    def stopping() -> bool:
        return (stop_event is not None and stop_event.is_set()) or stop_file.exists()

    res = {"id": job["id"], "rc": None, "wall_s": None, "started": None, "ended": None,
           "diagnostic": None, "host": os.uname().nodename}
    if stopping():
        return {**res, "status": "not_started"}
    cmd = [sys.executable, "-m", "xval.cli", "run", job["scene_file"], "--engine", job["engine"],
           "--out", job["run_dir"]]
    if job["mode"] == "resume":
        cmd.append("--resume")
    elif job["mode"] == "force":
        cmd.append("--force")
    if job["mpi"] > 1:
        cmd += ["--mpi", str(job["mpi"])]
    env = dict(os.environ)
    threads = str(job["cores"] if job["engine"] == "nscd" else 1)
    env.update({"OMP_NUM_THREADS": threads, "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
                "PYTHONUNBUFFERED": "1",
                # the sweep stops its jobs by SIGINT: they must handle it even when this
                # process inherited SIGINT ignored (a background job of a non-interactive shell)
                "XVAL_HANDLE_SIGINT": "1"})
    log = Path(job["log_file"])
    log.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    res["started"] = _iso(t0)
    sent = None
    with open(log, "a") as fh:
        fh.write(f"\n# xval sweep {job['session']} attempt {job['attempt']} {res['started']} "
                 f"mode {job['mode']}: {shlex.join(cmd)}\n")
        fh.flush()
        p = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                             env=env, start_new_session=True)
        while True:
            try:
                rc = p.wait(timeout=0.1)
                break
            except subprocess.TimeoutExpired:
                pass
            if sent is None and stopping():
                _signal_group(p, signal.SIGINT)
                sent = time.time()
            elif sent is not None and (time.time() - sent > STOP_GRACE_S
                                       or (kill_event is not None and kill_event.is_set())):
                _signal_group(p, signal.SIGKILL)
        t1 = time.time()
        fh.write(f"\n# xval sweep {job['session']} end rc {rc} after {t1 - t0:.2f} s\n")
    res.update(rc=rc, wall_s=t1 - t0, ended=_iso(t1))
    if rc == 0:
        res["status"] = "done"
    elif sent is not None or rc in (130, -signal.SIGINT):
        res["status"] = "interrupted"
    else:
        res["status"] = "failed"
        res["diagnostic"] = _diagnostic(log, rc)
    return res


def _signal_group(p: subprocess.Popen, sig) -> None:
    try:
        os.killpg(p.pid, sig)
    except (ProcessLookupError, PermissionError):
        pass


def _diagnostic(log: Path, rc: int) -> str:
    """The child's last ``xval:`` line (its one-line diagnostic), else its last line."""
    lines = [ln.strip() for ln in re.split(r"[\r\n]", tail(log)) if ln.strip()]
    lines = [ln for ln in lines if not ln.startswith("# xval sweep")]
    for ln in reversed(lines):
        if ln.startswith("xval:"):
            return ln
    how = f"exit {rc}"
    if rc < 0:
        try:
            how = f"killed by {signal.Signals(-rc).name}"
        except ValueError:
            pass
    return f"{how}: " + (lines[-1] if lines else "no output")


def _local_pool(jobs: list[tuple[RunSpec, dict]], workers: int, on_start, on_done, progress,
                stop_event: threading.Event, kill_event: threading.Event | None = None) -> None:
    """Run jobs on ``workers`` cores: first fit in plan order by each job's cores."""
    q: queue.Queue = queue.Queue()
    pending = deque(jobs)
    running: dict[str, RunSpec] = {}
    free = workers

    def worker(r, job):
        try:
            q.put((r, run_job(job, stop_event, kill_event)))
        except BaseException as e:  # never lose a job's report
            q.put((r, {"id": job["id"], "status": "failed", "rc": None, "wall_s": None,
                       "diagnostic": f"sweep: {type(e).__name__}: {e}"}))

    while pending or running:
        if not stop_event.is_set():
            i = 0
            while i < len(pending):
                r, job = pending[i]
                if r.cores <= free:
                    del pending[i]
                    free -= r.cores
                    running[r.id] = r
                    on_start(r, job)
                    threading.Thread(target=worker, args=(r, job), daemon=True).start()
                else:
                    i += 1
        elif not running:
            break
        try:
            r, res = q.get(timeout=0.25)
        except queue.Empty:
            progress.update(list(running.values()))
            continue
        free += r.cores
        running.pop(r.id, None)
        on_done(r, res)
        progress.update(list(running.values()), force=True)


def _connect_dask(address: str):
    try:
        from distributed import Client
    except ImportError:
        raise NotAvailable("--dask: the distributed package is not installed (pip install distributed)") from None
    try:
        if address.endswith(".json") and Path(address).exists():
            return Client(scheduler_file=address, timeout="10s")
        return Client(address, timeout="10s")
    except (OSError, TimeoutError, ValueError) as e:
        raise _bad(f"--dask {address}: cannot connect to a Dask scheduler ({e})") from None


def _dask_pool(jobs: list[tuple[RunSpec, dict]], client, on_start, on_done, progress,
               stop_event: threading.Event, stop_file: Path, say) -> None:
    """Submit every job to a Dask scheduler; ``cores`` is a worker resource where declared."""
    from distributed import wait
    try:
        workers = client.scheduler_info().get("workers", {})
        use_res = bool(workers) and all("cores" in (w.get("resources") or {}) for w in workers.values())
        if not use_res and any(r.cores > 1 for r, _ in jobs):
            say("sweep: the Dask workers declare no 'cores' resource: each job takes one worker thread; "
                "start workers with --resources cores=N so jobs of several threads / ranks fit")
        futs = {}
        for r, job in jobs:
            kw = {"resources": {"cores": r.cores}} if use_res else {}
            f = client.submit(run_job, job, key=f"xval-sweep-{job['session']}-{r.id}", pure=False, **kw)
            futs[f] = (r, job)
            on_start(r, job)
        left = set(futs)
        stopped = False
        while left:
            try:
                done, left = wait(list(left), timeout=1.0, return_when="FIRST_COMPLETED")
            except TimeoutError:  # nothing finished in this second
                done = set()
            left = set(left)
            for f in done:
                r, job = futs[f]
                if f.status == "finished":
                    res = f.result()
                else:
                    exc = f.exception() if f.status == "error" else f.status
                    res = {"id": r.id, "status": "interrupted" if stopped else "failed", "rc": None,
                           "wall_s": None, "diagnostic": f"dask: {exc!r}"}
                on_done(r, res)
            progress.update([futs[f][0] for f in left if futs[f][0].state.get("status") == "running"])
            if stop_event.is_set() and not stopped:
                stopped = True
                stop_file.parent.mkdir(parents=True, exist_ok=True)
                stop_file.write_text("stop\n")
    finally:
        client.close()


# --------------------------------------------------------------------------
# the sweep
# --------------------------------------------------------------------------

def run_sweep(sweep: Sweep, out: Path, workers: int, dask: str | None = None, force: bool = False,
              quiet: bool = False) -> int:
    """Run (or continue) every run of the sweep into ``out``; returns the exit code.

    0 every run done; 1 some failed (named on stderr, listed in sweep.json);
    130 interrupted (the partial index left, everything resumable).
    """
    out = Path(out).resolve()
    warn(sweep.warnings)
    if force and (out / ".sweep" / "lock").exists():  # never remove a DIR a sweep is running on
        with open(out / ".sweep" / "lock") as fh:
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise _bad(f"--out {out}: another xval sweep is running on it") from None
    client = _connect_dask(dask) if dask else None  # an unreachable scheduler: nothing written
    try:
        prev = prepare_dir(out, sweep, force)
    except BaseException:
        if client is not None:
            client.close()
        raise
    out.mkdir(parents=True, exist_ok=True)
    meta = out / ".sweep"
    meta.mkdir(exist_ok=True)
    lock = open(meta / "lock", "w")
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        if client is not None:
            client.close()
        raise _bad(f"--out {out}: another xval sweep is running on it") from None
    try:
        return _run_locked(sweep, out, prev, workers, dask, client, quiet)
    finally:
        fcntl.flock(lock, fcntl.LOCK_UN)
        lock.close()


def _run_locked(sweep: Sweep, out: Path, prev: dict | None, workers: int, dask: str | None,
                client, quiet: bool) -> int:
    session = uuid.uuid4().hex[:12]
    stop_file = out / ".sweep" / f"stop-{session}"
    if not (out / "sweep.toml").exists():
        atomic_write_text(out / "sweep.toml", sweep.text)
    plan_modes(sweep, out, prev)
    jobs_dir = out / "jobs"
    jobs = []
    for r in sweep.runs:
        if r.state["mode"] == "skip":
            continue
        scene_file = jobs_dir / f"{r.id}.toml"
        scene_file.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(scene_file, r.scene.to_toml())
        jobs.append((r, {"id": r.id, "engine": r.engine, "run_dir": str(out / r.id),
                         "scene_file": str(scene_file), "log_file": str(jobs_dir / f"{r.id}.log"),
                         "mode": r.state["mode"], "mpi": r.mpi, "cores": r.cores,
                         "stop_file": str(stop_file), "session": session,
                         "attempt": r.state["attempts"] + 1}))
    # the dir must not look complete while this runs
    (out / INDEX).unlink(missing_ok=True)
    lock_w = threading.Lock()

    def write_partial():
        with lock_w:
            idx = build_index(sweep, out, session, complete_pass=False)
            atomic_write_text(out / PARTIAL_INDEX, json.dumps(idx, indent=1) + "\n")

    write_partial()
    progress = SweepProgress(sweep, out, session, workers, quiet)
    for r in sweep.runs:
        if r.state.get("note"):
            progress.say(f"sweep: {r.id}: {r.state['note']}")
    skipped = sum(r.state["mode"] == "skip" for r in sweep.runs)
    progress.say(f"sweep {sweep.name}: {len(sweep.runs)} runs, {skipped} complete, {len(jobs)} to run "
                 f"({'dask ' + dask if dask else f'{workers} cores'}) -> {out}")

    def on_start(r, job):
        r.state.update(status="running", mode=job["mode"], diagnostic=None)

    def on_done(r, res):
        st = res["status"]
        if st == "not_started":
            r.state["status"] = "pending"
            return
        r.state["attempts"] += 1
        r.state.update(wall_s=res.get("wall_s"), started=res.get("started"), ended=res.get("ended"),
                       host=res.get("host"), diagnostic=res.get("diagnostic"))
        if st == "done":
            try:
                s = json.loads((out / r.id / "summary.json").read_text())
            except (OSError, ValueError) as e:
                st, r.state["diagnostic"] = "failed", f"sweep: exit 0 but no readable summary.json ({e})"
            else:
                if {k: s.get(k) for k in r.hashes()} != r.hashes():
                    st, r.state["diagnostic"] = "failed", "sweep: summary hashes differ from the planned scene"
                else:
                    r.state["_summary"] = s
        r.state["status"] = st
        if st == "failed":
            progress.say(f"sweep: {r.id} failed: {r.state['diagnostic']}")
        if st == "done":
            progress.refresh_rates()
        write_partial()

    stop_event, kill_event = threading.Event(), threading.Event()
    n_sig = [0]

    def on_sigint(signum, frame):  # Ctrl-C: stop cleanly (the runs checkpoint), never raise
        n_sig[0] += 1
        if n_sig[0] == 1:
            stop_event.set()
            try:
                stop_file.write_text("stop\n")
            except OSError:
                pass
            progress.say("sweep: interrupted; stopping the running runs (they checkpoint; "
                         "Ctrl-C twice more kills them)")
        elif n_sig[0] == 2:
            progress.say("sweep: still stopping: the runs are writing their checkpoints")
        else:
            kill_event.set()

    old_handler = old_term = None
    if threading.current_thread() is threading.main_thread():  # SIGTERM (a batch system's) alike
        old_handler = signal.signal(signal.SIGINT, on_sigint)
        old_term = signal.signal(signal.SIGTERM, on_sigint)
    try:
        if dask:
            _dask_pool(jobs, client, on_start, on_done, progress, stop_event, stop_file, progress.say)
        else:
            _local_pool(jobs, workers, on_start, on_done, progress, stop_event, kill_event)
    finally:
        if old_handler is not None:
            signal.signal(signal.SIGINT, old_handler)
            signal.signal(signal.SIGTERM, old_term)
        for r in sweep.runs:
            if r.state["status"] == "running":
                r.state["status"] = "interrupted"
        progress.end()
    if stop_event.is_set():
        write_partial()
        idx = build_index(sweep, out, session, complete_pass=False)
        write_table(sweep, out, idx)
        print(f"xval: sweep interrupted ({idx['counts']['done']}/{len(sweep.runs)} done); "
              "rerun the same command to continue", file=sys.stderr)
        return 130
    idx = build_index(sweep, out, session, complete_pass=True)
    write_table(sweep, out, idx)
    atomic_write_text(out / INDEX, json.dumps(idx, indent=1) + "\n")
    (out / PARTIAL_INDEX).unlink(missing_ok=True)
    stop_file.unlink(missing_ok=True)
    n = len(sweep.runs)
    if idx["failed"]:
        print(f"xval: sweep {sweep.name}: {idx['counts']['done']}/{n} done, {len(idx['failed'])} failed: "
              + ", ".join(idx["failed"]) + f" (diagnostics in {out / INDEX})", file=sys.stderr)
        return 1
    if not quiet:
        print(f"sweep {sweep.name}: {n}/{n} runs done -> {out / INDEX}, {out / TABLE}")
    return 0
