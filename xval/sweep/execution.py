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
from ..runner import RUN_LOCK, BadInput, NotAvailable, lock_holder, run_dir_used, verify_run, warn
from ..scene import SceneError, load_scene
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

    The child is started in its own session (the sweep's SIGINT must not reach it
    directly) with ``XVAL_PARENT_PID``: it stops itself when this process dies
    (:func:`xval.runner.watch_parent`). Before it starts, this waits while another
    process (an orphan of a killed sweep or worker) holds the run's lock, then decides
    the mode from what DIR holds now (:func:`_mode_now`): a result that is complete and
    of this scene is verified and reported done without running; a retried task (Dask,
    after a worker was lost) resumes instead of starting over.

    Args:
        job: ``id, engine, run_dir, scene_file, log_file, mode ("fresh"|"resume"|"force"),
            mpi, cores, stop_file, session, attempt, hashes`` (and ``scheduler`` on Dask).
        stop_event: set by the local pool on Ctrl-C.
        kill_event: set on a third Ctrl-C: SIGKILL at once.

    Returns:
        dict: ``id, status ("done"|"failed"|"interrupted"|"not_started"), rc, wall_s [s],
        started, ended, diagnostic, host, worker, mode, tries`` (``tries``: the attempts of
        this session, a Dask retry included; ``verified``: done without running).
    """
    stop_file = Path(job["stop_file"])

    def stopping() -> bool:
        return (stop_event is not None and stop_event.is_set()) or stop_file.exists()

    res = {"id": job["id"], "rc": None, "wall_s": None, "started": None, "ended": None,
           "diagnostic": None, "host": os.uname().nodename, "worker": _dask_worker(),
           "mode": job["mode"], "tries": 1}
    if stopping():
        return {**res, "status": "not_started"}
    log = Path(job["log_file"])
    log.parent.mkdir(parents=True, exist_ok=True)
    tries = _session_attempts(log, job["session"]) + 1
    res["tries"] = tries
    t0 = time.time()
    res["started"] = _iso(t0)
    with open(log, "a") as fh:
        fh.write(f"\n# xval sweep {job['session']} attempt {job['attempt']} try {tries} {res['started']} "
                 f"on {res['worker'] or res['host']}\n")
        fh.flush()
        holder = _wait_unlocked(Path(job["run_dir"]), stopping, fh)
        if holder is not None and stopping():
            return {**res, "status": "not_started"}
        mode = _mode_now(job, retry=tries > 1 or holder is not None)
        if mode == "verified":
            try:
                verify_run(Path(job["run_dir"]))  # its trajectory's checksums (issue 26: bit rot)
            except BadInput as e:
                fh.write(f"# xval sweep {job['session']}: {e}: run again\n")
                mode = "force"
        res["mode"] = mode
        if mode == "verified":
            t1 = time.time()
            fh.write(f"# xval sweep {job['session']} verified: {job['run_dir']} holds the complete "
                     "result of this scene; not run again\n")
            return {**res, "status": "done", "rc": 0, "wall_s": 0.0, "ended": _iso(t1), "verified": True}
        cmd = [sys.executable, "-m", "xval.cli", "run", job["scene_file"], "--engine", job["engine"],
               "--out", job["run_dir"]]
        if mode == "resume":
            cmd.append("--resume")
        elif mode == "force":
            cmd.append("--force")
        if job["mpi"] > 1:
            cmd += ["--mpi", str(job["mpi"])]
        env = dict(os.environ)
        threads = str(job["cores"] if job["engine"] == "nscd" else 1)
        env.update({"OMP_NUM_THREADS": threads, "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
                    "PYTHONUNBUFFERED": "1",
                    # the sweep stops its jobs by SIGINT: they must handle it even when this
                    # process inherited SIGINT ignored (a background job of a non-interactive shell)
                    "XVAL_HANDLE_SIGINT": "1",
                    # the job stops itself if this process dies (xval.runner.watch_parent)
                    "XVAL_PARENT_PID": str(os.getpid()), "XVAL_PARENT_GRACE_S": str(STOP_GRACE_S)})
        sent = None
        fh.write(f"# xval sweep {job['session']} mode {mode}: {shlex.join(cmd)}\n")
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


def _dask_worker() -> str | None:
    """The address of the Dask worker running this (None outside one)."""
    if "distributed" not in sys.modules:
        return None
    try:
        from distributed import get_worker
        return get_worker().address
    except Exception:  # not in a worker
        return None


def _size(path: Path) -> int:
    try:
        return path.stat().st_size
    except OSError:
        return -1


def _session_attempts(log: Path, session: str) -> int:
    """How many times this session started the job before (its headers in the log)."""
    try:
        with open(log, "rb") as fh:
            return fh.read().decode(errors="replace").count(f"# xval sweep {session} attempt ")
    except OSError:
        return 0


def _wait_unlocked(run_dir: Path, stopping, fh) -> str | None:
    """Wait while another process holds the run lock of ``run_dir``; its pid, None if free.

    Only looks (flock and release): the ``xval run`` takes the lock itself."""
    f = run_dir / RUN_LOCK
    if not f.exists():
        return None
    try:
        fd = os.open(f, os.O_RDONLY)
    except OSError:
        return None
    holder = None
    try:
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
                return holder
            except BlockingIOError:
                if holder is None:
                    holder = lock_holder(fd)
                    fh.write(f"# run {run_dir} is being written by pid {holder} (an orphan of a killed "
                             "sweep or worker?); waiting for it to stop\n")
                    fh.flush()
                if stopping():
                    return holder
                time.sleep(0.2)
    finally:
        os.close(fd)  # releases the probe lock


def _mode_now(job: dict, retry: bool) -> str:
    """The mode from what the run directory holds now (another process may have written
    it since the sweep planned it): "verified" (its complete result of this scene),
    "fresh", "resume" (a partial run of this scene: a retry never starts it over) or
    "force"."""
    d = Path(job["run_dir"])
    want = job.get("hashes") or {}
    summ = d / "summary.json"
    if summ.exists():
        try:
            s = json.loads(summ.read_text())
        except (OSError, ValueError):
            s = {}
        if want and s.get("engine") == job["engine"] and all(s.get(k) == v for k, v in want.items()):
            return "verified"
        return "force"  # a stale result
    if not run_dir_used(d):
        return "fresh"
    if job["mode"] == "force" and not retry:
        return "force"
    try:
        sc = load_scene(d / "scene.toml")
        same = (sc.scene_hash() == want.get("scene_hash")
                and sc.engine_hash(job["engine"]) == want.get("engine_hash"))
    except (SceneError, OSError):
        same = False
    return "resume" if same else "force"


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
    """Submit every job to a Dask scheduler; ``cores`` is a worker resource where declared.

    A job counts as running once it has started on a worker (its header in its log), not
    at submission; a finished future is released at once, so losing a worker never makes
    Dask recompute a finished run (a retried one resumes: :func:`run_job`)."""
    from distributed import wait
    try:
        scheduler = getattr(client.scheduler, "address", None)
        workers = client.scheduler_info().get("workers", {})
        use_res = bool(workers) and all("cores" in (w.get("resources") or {}) for w in workers.values())
        if not use_res and any(r.cores > 1 for r, _ in jobs):
            say("sweep: the Dask workers declare no 'cores' resource: each job takes one worker thread; "
                "start workers with --resources cores=N so jobs of several threads / ranks fit")
        futs = {}
        waiting = {}  # submitted, not yet started on a worker: id -> (r, job)
        for r, job in jobs:
            job["scheduler"] = scheduler
            kw = {"resources": {"cores": r.cores}} if use_res else {}
            f = client.submit(run_job, job, key=f"xval-sweep-{job['session']}-{r.id}", pure=False, **kw)
            futs[f] = (r, job)
            waiting[r.id] = [r, job, _session_attempts(Path(job["log_file"]), job["session"]),
                             _size(Path(job["log_file"]))]
        left = set(futs)
        stopped = False
        while left:
            try:
                done, left = wait(list(left), timeout=1.0, return_when="FIRST_COMPLETED")
            except TimeoutError:  # nothing finished in this second
                done = set()
            left = set(left)
            for rid, (r, job, n0, size0) in list(waiting.items()):
                log = Path(job["log_file"])
                if _size(log) != size0 and _session_attempts(log, job["session"]) > n0:
                    del waiting[rid]
                    on_start(r, job)
            for f in done:
                r, job = futs.pop(f)
                if f.status == "finished":
                    res = f.result()
                else:
                    exc = f.exception() if f.status == "error" else f.status
                    res = {"id": r.id, "status": "interrupted" if stopped else "failed", "rc": None,
                           "wall_s": None, "diagnostic": f"dask: {exc!r}"}
                f.release()
                res.setdefault("scheduler", scheduler)
                if r.id in waiting:  # finished before its start was seen
                    del waiting[r.id]
                    if res.get("status") != "not_started":
                        on_start(r, job)
                    else:
                        r.state["attempts"] += 1  # on_done takes the not-started attempt back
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
    prepare_dir(out, sweep, force, dry=True)  # refusals before anything is written
    client = _connect_dask(dask) if dask else None  # an unreachable scheduler: nothing written
    try:
        lock = _lock_sweep(out)
    except BaseException:
        if client is not None:
            client.close()
        raise
    try:
        try:
            # under the lock: checked again (another sweep may have changed DIR meanwhile);
            # --force empties DIR but its .sweep/lock, and each run only once its writer is gone
            prev = prepare_dir(out, sweep, force)
        except BaseException:
            if client is not None:
                client.close()
            raise
        return _run_locked(sweep, out, prev, workers, dask, client, quiet)
    finally:
        fcntl.flock(lock, fcntl.LOCK_UN)
        os.close(lock)


def _lock_sweep(out: Path) -> int:
    """Take DIR/.sweep/lock (flock: released by the kernel when this process dies); its fd.

    Taken before anything in DIR is removed or written but the lock file itself; another
    sweep holding it: one line, exit 2."""
    meta = out / ".sweep"
    try:
        meta.mkdir(parents=True, exist_ok=True)
        fd = os.open(meta / "lock", os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as e:
        raise _bad(f"--out {out}: cannot write ({e.strerror})") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        pid = lock_holder(fd)
        os.close(fd)
        raise _bad(f"--out {out}: another xval sweep (pid {pid}) is running on it") from None
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()} {os.uname().nodename}\n".encode(), 0)
    except OSError as e:
        os.close(fd)
        raise _bad(f"--out {out}: cannot write ({e.strerror})") from None
    return fd


def _run_locked(sweep: Sweep, out: Path, prev: dict | None, workers: int, dask: str | None,
                client, quiet: bool) -> int:
    session = uuid.uuid4().hex[:12]
    stop_file = out / ".sweep" / f"stop-{session}"
    for old_stop in (out / ".sweep").glob("stop-*"):  # of earlier sessions: stale (we hold the lock)
        old_stop.unlink(missing_ok=True)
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
                         "attempt": r.state["attempts"] + 1, "hashes": r.hashes()}))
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

    def on_start(r, job):  # recorded when it starts (the index is true after a kill -9)
        r.state["attempts"] += 1
        r.state.update(status="running", mode=job["mode"], diagnostic=None, started=_iso(time.time()),
                       ended=None, host=None, worker=None, scheduler=job.get("scheduler"))
        write_partial()

    def on_done(r, res):
        st = res["status"]
        if st == "not_started":
            r.state["attempts"] -= 1
            r.state["status"] = "pending"
            write_partial()
            return
        r.state["attempts"] += max(0, int(res.get("tries") or 1) - 1)  # Dask retried it
        r.state.update(wall_s=res.get("wall_s"), started=res.get("started") or r.state.get("started"),
                       ended=res.get("ended"), host=res.get("host"), worker=res.get("worker"),
                       scheduler=res.get("scheduler", r.state.get("scheduler")),
                       diagnostic=res.get("diagnostic"), mode=res.get("mode") or r.state.get("mode"))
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
    stop_file.unlink(missing_ok=True)  # every job has returned: none still looks for it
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
    n = len(sweep.runs)
    if idx["failed"]:
        print(f"xval: sweep {sweep.name}: {idx['counts']['done']}/{n} done, {len(idx['failed'])} failed: "
              + ", ".join(idx["failed"]) + f" (diagnostics in {out / INDEX})", file=sys.stderr)
        return 1
    if not quiet:
        print(f"sweep {sweep.name}: {n}/{n} runs done -> {out / INDEX}, {out / TABLE}")
    return 0
