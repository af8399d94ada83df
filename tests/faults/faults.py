"""Fault cases (issue 26, item 6): single NSCD, LAMMPS and LIGGGHTS runs and pool sweeps
under kill -9 and SIGINT at random moments, a full disk (``ulimit -f`` in the child), a
damaged trajectory or checkpoint, bit rot inside the trajectory of a stopped or a complete
run, two sweeps at once with and without ``--force``; each trial is classified.

Every trial works on the tiniest scene (40 disks, strain 0.1) in its own folder and ends
with the recovery a user would do (``xval run --resume``, or the same ``xval sweep``
again); the result is then compared, bit for bit, with an uninterrupted run of the same
scene (every trajectory dataset and every summary value but the timings).

Outcomes of a trial (:data:`OUTCOMES`):

* ``equal``: the recovered result is complete and bit for bit the uninterrupted one;
* ``stopped``: the fault or the recovery stopped with exactly one ``xval:`` line on stderr,
  no traceback, exit 2 (bad input: a second writer, a full disk, a damaged file), and
  nothing claims to be complete;
* ``lost``: a result that differs from the uninterrupted one, a complete result gone, a
  traceback, or a crash (must be 0);
* ``false_complete``: summary.json or a complete sweep.json where the run is not the
  uninterrupted one (must be 0).
"""
from __future__ import annotations

import json
import os
import random
import resource
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
PY = sys.executable
OUTCOMES = ("equal", "stopped", "lost", "false_complete")

SCENE = """[scene]
name = "t"
seed = 3
[particles]
n = 40
d_min = 0.010
d_max = 0.020
[walls]
roughness_ratio = 0.5
spacing_factor = 1.7
bottom = "counter"
[geometry]
length = 10
height = 10
[loading]
pressure = 1e4
inertial_number = 0.01
[run]
strain = 0.1
"""

SWEEP = """[sweep]
name = "f"
base = "scene.toml"
engines = ["nscd"]
replicas = 2
"""

#: summary values that differ between two uninterrupted runs (timings, the store record)
VOLATILE = ("wall_time_s", "compression_time_s", "analysis_time_s", "compression")


def env() -> dict:
    e = dict(os.environ)
    e.update({"XVAL_COMPRESSION_CACHE": "off", "PYTHONUNBUFFERED": "1", "PYTHONPATH": str(ROOT),
              # SIGINT handled even where this process inherited it ignored (a background job)
              "XVAL_HANDLE_SIGINT": "1"})
    return e


def xval(args: list[str], cwd: Path, fsize_kb: int | None = None) -> subprocess.Popen:
    """``python -m xval.cli ARGS`` in ``cwd`` (its own session: a signal reaches it alone);
    ``fsize_kb``: RLIMIT_FSIZE of the child (``ulimit -f``: a disk that fills up)."""
    def limit():
        if fsize_kb is not None:
            resource.setrlimit(resource.RLIMIT_FSIZE, (fsize_kb * 1024, fsize_kb * 1024))
    return subprocess.Popen([PY, "-m", "xval.cli", *args], cwd=cwd, env=env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=limit if fsize_kb is not None else None)


def finish(p: subprocess.Popen, timeout: float = 300) -> tuple[int, str]:
    try:
        _, err = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        _, err = p.communicate()
        return -999, err + "\n(timeout)"
    return p.returncode, err


def one_line(rc: int, err: str) -> bool:
    """Exit 2 with exactly one ``xval:`` line and no traceback."""
    lines = [ln for ln in err.splitlines() if ln.strip()]
    xl = [ln for ln in lines if ln.startswith("xval: error:")]
    return rc == 2 and len(xl) == 1 and "Traceback" not in err


def work(root: Path) -> Path:
    root.mkdir(parents=True, exist_ok=True)
    (root / "scene.toml").write_text(SCENE)
    (root / "sweep.toml").write_text(SWEEP)
    return root


def references(root: Path) -> dict[int, Path]:
    """Uninterrupted runs of seeds 3 and 4 (the sweep's two replicas), made once."""
    work(root)
    refs = {3: root / "ref3", 4: root / "ref4"}
    ps = []
    for seed, d in refs.items():
        if not (d / "summary.json").exists():
            ps.append(xval(["run", "scene.toml", "--engine", "nscd", "--out", d.name, "--quiet",
                            "--set", f"scene.seed={seed}"] + (["--force"] if d.exists() else []), root))
    t0 = time.time()
    for p in ps:
        rc, err = finish(p, timeout=900)
        assert rc == 0, err
    if ps:
        wall = time.time() - t0
        inner = max(_inner_s(d) for d in refs.values())
        if wall > 2 * inner + 10:  # a cold start (numba compiled the kernels): time warm runs
            t0 = time.time()
            for p in [xval(["run", "scene.toml", "--engine", "nscd", "--out", f"timing{seed}",
                            "--quiet", "--set", f"scene.seed={seed}"]
                           + (["--force"] if (root / f"timing{seed}").exists() else []), root)
                      for seed in refs]:
                finish(p)
            wall = time.time() - t0
        (root / "ref_wall_s").write_text(f"{wall:.2f}\n")
    return refs


def _inner_s(d: Path) -> float:
    """The run's own times from its summary (compression, shear, analysis) [s]."""
    try:
        s = json.loads((d / "summary.json").read_text())
        return sum(float(s.get(k) or 0) for k in ("compression_time_s", "wall_time_s", "analysis_time_s"))
    except (OSError, ValueError):
        return 0.0


#: the MD rows' scene: SCENE with a looser settle and fewer thermo round trips (a tiny
#: LAMMPS run is ~40 s on a loaded machine, most of it the compression's Python loop)
SCENE_MD = SCENE + """[compression]
settle_tolerance = 0.02
[md]
thermo_every = 1000
"""
MD_ENGINES = ("lammps", "liggghts")


def md_reference(root: Path, engine: str) -> Path:
    """An uninterrupted run of SCENE_MD with ``engine`` (made once; its wall time, startup
    included, in ``ref_wall_<engine>_s``)."""
    work(root)
    (root / "scene_md.toml").write_text(SCENE_MD)
    d = root / f"ref-{engine}"
    if not (d / "summary.json").exists():
        t0 = time.time()
        rc, err = finish(xval(["run", "scene_md.toml", "--engine", engine, "--out", d.name, "--quiet"]
                              + (["--force"] if d.exists() else []), root), timeout=900)
        assert rc == 0, err
        wall = time.time() - t0
        if wall > 2 * _inner_s(d) + 20:  # a cold start (numba compiled the kernels): a warm run
            t0 = time.time()
            finish(xval(["run", "scene_md.toml", "--engine", engine, "--out", f"timing-{engine}",
                         "--quiet", "--force"], root), timeout=900)
            wall = time.time() - t0
        (root / f"ref_wall_{engine}_s").write_text(f"{wall:.2f}\n")
    return d


def md_wall_s(root: Path, engine: str) -> float:
    try:
        return max(5.0, float((root / f"ref_wall_{engine}_s").read_text()))
    except (OSError, ValueError):
        return 40.0


def ref_wall_s(refs) -> float:
    """The wall time of an uninterrupted run here, startup included [s] (the faults' moments
    are drawn over it)."""
    try:
        return max(2.0, float((refs[3].parent / "ref_wall_s").read_text()))
    except (OSError, ValueError):
        return 8.0


def _datasets(path: Path) -> dict:
    import h5py
    out = {}
    with h5py.File(path, "r") as f:
        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                out[name] = obj[()]
        f.visititems(visit)
    return out


def _steady(s: dict) -> dict:
    """The summary without timings at any depth (keys ending in ``_time_s``: the MD solver
    block's driver and LAMMPS run times), as scripts/check_unchanged.py filters them."""
    return {k: (_steady(v) if isinstance(v, dict) else v) for k, v in s.items()
            if not k.endswith("_time_s")}


def same_result(d: Path, ref: Path) -> str | None:
    """None when run ``d`` is complete and bit for bit ``ref``; else what differs."""
    try:
        a = json.loads((d / "summary.json").read_text())
    except (OSError, ValueError) as e:
        return f"no summary ({e})"
    b = json.loads((ref / "summary.json").read_text())
    a, b = _steady(a), _steady(b)
    diff = [k for k in set(a) | set(b) if k not in VOLATILE and a.get(k) != b.get(k)
            and not (isinstance(a.get(k), float) and isinstance(b.get(k), float)
                     and np.isnan(a[k]) and np.isnan(b[k]))]
    if diff:
        return f"summary differs: {sorted(diff)[:5]}"
    try:
        da, db = _datasets(d / "trajectory.h5"), _datasets(ref / "trajectory.h5")
    except OSError as e:
        return f"trajectory unreadable ({e})"
    if set(da) != set(db):
        return f"datasets differ: {sorted(set(da) ^ set(db))[:5]}"
    for k in db:
        x, y = da[k], db[k]
        eq = (x.shape == y.shape and (np.array_equal(x, y, equal_nan=True) if x.dtype.kind in "fc"
                                      else np.array_equal(x, y)))
        if not eq:
            return f"dataset {k} differs"
    return None


def used(d: Path) -> bool:
    return d.is_dir() and any(p.name != ".xval-run.lock" for p in d.iterdir())


# --------------------------------------------------------------------------
# single runs
# --------------------------------------------------------------------------

def _recover_run(root: Path, d: Path, ref: Path, fault_rc: int, fault_err: str, note: dict,
                 engine: str = "nscd") -> str:
    """Rerun as a user would (``--resume``; fresh where nothing is there) and classify."""
    if (d / "summary.json").exists():  # finished before (or despite) the fault
        note["finished_before_fault"] = True
        return "equal" if same_result(d, ref) is None else "false_complete"
    if "Traceback" in fault_err or fault_rc not in (0, 2, 130, -9, -2):
        note["why"] = f"fault step rc {fault_rc}: {fault_err.strip().splitlines()[-1:]}"
        return "lost"
    args = ["run", _scene_file(engine), "--engine", engine, "--out", d.name, "--quiet"]
    p = xval(args + (["--resume"] if used(d) else []), root)
    rc, err = finish(p, timeout=600 if engine == "nscd" else 900)
    note["recover_rc"] = rc
    if rc == 0:
        why = same_result(d, ref)
        note["why"] = why
        return "equal" if why is None else "false_complete"
    if one_line(rc, err) and not (d / "summary.json").exists():
        note["why"] = err.strip()
        return "stopped"
    note["why"] = err.strip()[-300:]
    return "lost"


def _scene_file(engine: str) -> str:
    return "scene.toml" if engine == "nscd" else "scene_md.toml"


def _signal(p: subprocess.Popen, sig: int, engine: str) -> None:
    """``sig`` to the run: kill -9 to its pid alone (an MD run's engine subprocess is left
    running, parent 1); SIGINT to an MD run's process group, as Ctrl-C in its terminal (the
    engine subprocess checkpoints too); NSCD is one process."""
    try:
        if sig == signal.SIGINT and engine != "nscd":
            os.killpg(p.pid, sig)
        else:
            os.kill(p.pid, sig)
    except ProcessLookupError:
        pass


def trial_run_signal(root: Path, refs, rng: random.Random, sig: int, t_max: float,
                     engine: str = "nscd") -> tuple[str, dict]:
    """One run, ``sig`` at a random moment of its life, then ``--resume``."""
    d = root / f"run-{engine[:3]}-{rng.getrandbits(32):08x}"
    t = rng.uniform(0.3, t_max)
    p = xval(["run", _scene_file(engine), "--engine", engine, "--out", d.name, "--quiet"], root)
    time.sleep(t)
    _signal(p, sig, engine)
    rc, err = finish(p, timeout=600 if engine == "nscd" else 900)
    note = {"moment_s": round(t, 2), "fault_rc": rc}
    if sig == signal.SIGINT and rc not in (0, 130):
        # not the clean 130: a traceback is a failure; an exit by the signal itself (-2) is
        # noted (the table's notes) and judged by what the recovery finds
        note["sigint_rc"] = rc
        note["sigint_err"] = err.strip()[-200:]
        if "Traceback" in err:
            note["why"] = f"SIGINT gave rc {rc}: {err.strip()[-200:]}"
            return "lost", note
    return _recover_run(root, d, refs[3] if engine == "nscd" else refs[engine], rc, err, note,
                        engine), note


def trial_run_disk_full(root: Path, refs, rng: random.Random) -> tuple[str, dict]:
    """One run under ``ulimit -f`` (random, below the run's own size): a clean one-line stop
    (exit 2) or a finished run; then ``--resume`` without the limit."""
    d = root / f"full-{rng.getrandbits(32):08x}"
    full = sum(f.stat().st_size for f in refs[3].iterdir() if f.is_file()) // 1024
    kb = rng.randint(1, max(2, int(full * 1.02)))
    p = xval(["run", "scene.toml", "--engine", "nscd", "--out", d.name, "--quiet"], root, fsize_kb=kb)
    rc, err = finish(p)
    note = {"limit_kb": kb, "fault_rc": rc}
    if rc not in (0,) and not one_line(rc, err):
        note["why"] = f"disk full: rc {rc}, not one line: {err.strip()[-300:]}"
        return "lost", note
    if rc == 0:  # the limit was not reached
        note["finished_before_fault"] = True
        why = same_result(d, refs[3])
        return ("equal" if why is None else "false_complete"), note
    return _recover_run(root, d, refs[3], rc, err, note), note


#: damage done to a stopped run (run-damaged); bit rot inside the trajectory is its own row
DAMAGE = ("truncate trajectory", "truncate checkpoint", "scribble checkpoint")


def trial_run_damaged(root: Path, refs, rng: random.Random, t_max: float,
                      damage: tuple = DAMAGE, engine: str = "nscd") -> tuple[str, dict]:
    """A run stopped (SIGINT) at a random moment, then its trajectory truncated or its
    checkpoint truncated / overwritten with random bytes, then ``--resume``."""
    d = root / f"dmg-{engine[:3]}-{rng.getrandbits(32):08x}"
    ref = refs[3] if engine == "nscd" else refs[engine]
    t = rng.uniform(0.3 * t_max, 0.75 * t_max)  # after startup, before the end: files to damage
    p = xval(["run", _scene_file(engine), "--engine", engine, "--out", d.name, "--quiet"], root)
    time.sleep(t)
    _signal(p, signal.SIGINT, engine)
    rc, err = finish(p, timeout=600 if engine == "nscd" else 900)
    how = rng.choice(damage)
    note = {"moment_s": round(t, 2), "fault_rc": rc, "damage": how}
    if (d / "summary.json").exists():
        note["finished_before_fault"] = True
        return ("equal" if same_result(d, ref) is None else "false_complete"), note
    f = d / ("trajectory.h5" if "trajectory" in how else "nscd_checkpoint.npz")
    if not f.exists():
        note["damage"] += " (file absent)"
    else:
        size = f.stat().st_size
        if how.startswith("truncate"):
            os.truncate(f, int(size * rng.uniform(0.2, 0.98)))
        else:
            with open(f, "r+b") as fh:
                for _ in range(8):
                    fh.seek(rng.randrange(size))
                    fh.write(os.urandom(16))
    return _recover_run(root, d, ref, rc, err, note, engine), note


def trial_complete_bitrot(root: Path, refs, rng: random.Random) -> tuple[str, dict]:
    """A complete run (a copy of the reference) with 8 x 16 random bytes written inside its
    trajectory.h5, then ``xval run --resume`` on it, as a user checking it would: a changed
    trajectory must be reported corrupted (exit 2, one line), never complete; where the
    bytes changed nothing read (free space) it is "already complete" and must be bit for bit."""
    import shutil
    d = root / f"rot-{rng.getrandbits(32):08x}"
    shutil.copytree(refs[3], d)
    f = d / "trajectory.h5"
    size = f.stat().st_size
    with open(f, "r+b") as fh:
        for _ in range(8):
            fh.seek(rng.randrange(size))
            fh.write(rng.randbytes(16))
    rc, err = finish(xval(["run", "scene.toml", "--engine", "nscd", "--out", d.name, "--quiet",
                           "--resume"], root))
    note = {"fault_rc": rc}
    if one_line(rc, err) and "already complete" in err:
        why = same_result(d, refs[3])
        note["why"] = why or "verified: the bytes changed nothing read"
        return ("equal" if why is None else "false_complete"), note
    note["why"] = err.strip()[-300:]
    if one_line(rc, err) and "complete but" in err:
        return "stopped", note
    return "lost", note


# --------------------------------------------------------------------------
# sweeps
# --------------------------------------------------------------------------

def _check_sweep(out: Path, refs) -> str | None:
    """None when the sweep is complete, every run bit for bit its reference, the index true."""
    try:
        idx = json.loads((out / "sweep.json").read_text())
    except (OSError, ValueError) as e:
        return f"no sweep.json ({e})"
    if not idx.get("complete"):
        return "sweep.json not complete"
    for r in idx["runs"]:
        why = same_result(out / r["dir"], refs[r["seed"]])
        if why:
            return f"{r['id']}: {why}"
        if r["status"] != "done" or r["attempts"] < 1:
            return f"{r['id']}: index says {r['status']}, attempts {r['attempts']}"
    if idx["counts"]["done"] != len(idx["runs"]):
        return f"counts {idx['counts']}"
    if list((out / ".sweep").glob("stop-*")):
        return "stale stop file"
    if (out / "sweep.partial.json").exists():
        return "sweep.partial.json left"
    return None


def _sweep(out: Path, root: Path, *extra) -> subprocess.Popen:
    return xval(["sweep", "sweep.toml", "--out", out.name, "--workers", "2", "--quiet", *extra], root)


def _classify_sweep(out: Path, refs, rc: int, err: str, note: dict) -> str:
    why = _check_sweep(out, refs)
    note["why"] = why
    if rc == 0:
        return "equal" if why is None else ("false_complete" if (out / "sweep.json").exists() else "lost")
    if (out / "sweep.json").exists() and json.loads((out / "sweep.json").read_text()).get("complete"):
        return "false_complete"
    note["why"] = f"rerun rc {rc}: {err.strip()[-300:]}"
    return "stopped" if one_line(rc, err) else "lost"


def trial_sweep_signal(root: Path, refs, rng: random.Random, sig: int, t_max: float) -> tuple[str, dict]:
    """A pool sweep of 2 runs on 2 workers, ``sig`` to the sweep process alone at a random
    moment, then the same command at once (kill -9: while its jobs are still stopping)."""
    out = root / f"sw-{rng.getrandbits(32):08x}"
    t = rng.uniform(0.5, t_max)
    p = _sweep(out, root)
    time.sleep(t)
    try:
        os.kill(p.pid, sig)
    except ProcessLookupError:
        pass
    rc0, err0 = finish(p)
    note = {"moment_s": round(t, 2), "fault_rc": rc0}
    if (out / "sweep.json").exists():
        note["finished_before_fault"] = True
    if "Traceback" in err0:
        note["why"] = err0.strip()[-300:]
        return "lost", note
    part = out / "sweep.partial.json"
    if part.exists():
        idx = json.loads(part.read_text())
        note["counts_after_fault"] = {k: v for k, v in idx["counts"].items() if v}
        on_disk = sum((out / r["dir"] / "summary.json").exists() for r in idx["runs"])
        note["done_on_disk"] = on_disk
        # the index tells the truth: a run whose job started is not 'pending', one marked
        # 'done' has its summary
        for r in idx["runs"]:
            log = out / r["log"]
            started = log.exists() and "# xval sweep" in log.read_text(errors="replace")
            if (started and r["status"] == "pending") or (r["status"] == "done"
                                                          and not (out / r["dir"] / "summary.json").exists()):
                note["why"] = f"index after the fault: {r['id']} {r['status']} (started {started})"
                return "lost", note
    rc, err = finish(_sweep(out, root))
    note["rerun_rc"] = rc
    logs = sorted((out / "jobs").glob("*/*/*.log"))
    note["waited_for_orphan"] = any("being written" in f.read_text(errors="replace") for f in logs)
    return _classify_sweep(out, refs, rc, err, note), note


def trial_two_sweeps(root: Path, refs, rng: random.Random, force: bool) -> tuple[str, dict]:
    """Two identical sweeps started together on one folder (``force``: on a complete sweep,
    both with ``--force``): one runs it, the other exits 2 with one line."""
    out = root / f"two-{rng.getrandbits(32):08x}"
    note = {}
    if force:
        rc, err = finish(_sweep(out, root))
        assert rc == 0, err
    extra = ("--force",) if force else ()
    a, b = _sweep(out, root, *extra), _sweep(out, root, *extra)
    (ra, ea), (rb, eb) = finish(a), finish(b)
    note.update(rc=[ra, rb])
    if sorted([ra, rb]) != [0, 2] or not one_line(*( (ra, ea) if ra == 2 else (rb, eb))):
        # both 0 is right only when one started after the other had finished (no --force)
        if not (ra == rb == 0 and not force):
            note["why"] = f"rc {ra}, {rb}: {(ea + eb).strip()[-300:]}"
            return ("false_complete" if _check_sweep(out, refs) and (out / "sweep.json").exists()
                    and json.loads((out / "sweep.json").read_text()).get("complete") else "lost"), note
    return _classify_sweep(out, refs, 0, "", note), note


def trial_dask_worker_kill(root: Path, refs, rng: random.Random, t_max: float) -> tuple[str, dict]:
    """A Dask sweep (a LocalCluster of one worker process under a nanny, 2 threads); the
    worker process killed (SIGKILL) at a random moment; the nanny restarts it and the
    scheduler reruns its tasks: they must resume (or verify a finished result), the sweep
    exit 0 with every run bit for bit."""
    from distributed import Client, LocalCluster
    out = root / f"dask-{rng.getrandbits(32):08x}"
    t = rng.uniform(1.0, t_max)
    note = {"moment_s": round(t, 2)}
    with LocalCluster(n_workers=1, threads_per_worker=2, processes=True, dashboard_address=None,
                      env={"XVAL_COMPRESSION_CACHE": "off"}) as cluster, Client(cluster) as client:
        p = xval(["sweep", "sweep.toml", "--out", out.name, "--dask", cluster.scheduler_address,
                  "--quiet"], root)
        time.sleep(t)
        pids = list(client.run(os.getpid).values())
        for pid in pids:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        rc, err = finish(p)
    note["rc"] = rc
    if rc != 0 and "Traceback" not in err and (out / "sweep.partial.json").exists():
        note["first_rc"] = rc  # a task that hit Dask's allowed-failures: the rerun finishes it
        rc, err = finish(_sweep(out, root))
    try:
        idx = json.loads((out / "sweep.json").read_text())
        note["attempts"] = [r["attempts"] for r in idx["runs"]]
        note["workers"] = sorted({str(r.get("worker")) for r in idx["runs"]})
    except (OSError, ValueError):
        pass
    return _classify_sweep(out, refs, rc, err, note), note


@dataclass(frozen=True)
class Row:
    id: str
    target: str  # run | pool
    what: str
    quick: int  # trials in the default tier
    slow: int  # trials in the slow tier
    xfail: str = ""  # a known defect: the row may show lost / false complete trials

    def trial(self, root: Path, refs, rng: random.Random):
        engine = self.id.split("-")[0]
        if engine in MD_ENGINES:
            refs = {**refs, engine: md_reference(root, engine)}
            t_md = 0.95 * md_wall_s(root, engine)
            how = self.id.split("-", 1)[1]
            if how == "kill9":
                return trial_run_signal(root, refs, rng, signal.SIGKILL, t_md, engine)
            if how == "sigint":
                return trial_run_signal(root, refs, rng, signal.SIGINT, t_md, engine)
            if how == "bitrot":
                return trial_run_damaged(root, refs, rng, t_md, ("scribble trajectory",), engine)
            raise KeyError(self.id)
        # a tiny run's life here, startup included (the references ran two at once, as the
        # pool sweep's two runs do) [s]
        t_run = 0.95 * ref_wall_s(refs)
        if self.id == "run-kill9":
            return trial_run_signal(root, refs, rng, signal.SIGKILL, t_run)
        if self.id == "run-sigint":
            return trial_run_signal(root, refs, rng, signal.SIGINT, t_run)
        if self.id == "run-disk-full":
            return trial_run_disk_full(root, refs, rng)
        if self.id == "run-damaged":
            return trial_run_damaged(root, refs, rng, t_run)
        if self.id == "run-bitrot":
            return trial_run_damaged(root, refs, rng, t_run, ("scribble trajectory",))
        if self.id == "run-bitrot-complete":
            return trial_complete_bitrot(root, refs, rng)
        if self.id == "pool-kill9":
            return trial_sweep_signal(root, refs, rng, signal.SIGKILL, t_run)
        if self.id == "pool-sigint":
            return trial_sweep_signal(root, refs, rng, signal.SIGINT, t_run)
        if self.id == "pool-two":
            return trial_two_sweeps(root, refs, rng, force=False)
        if self.id == "pool-two-force":
            return trial_two_sweeps(root, refs, rng, force=True)
        if self.id == "dask-worker-kill":
            return trial_dask_worker_kill(root, refs, rng, 1.5 * t_run)
        raise KeyError(self.id)


ROWS = [
    Row("run-kill9", "run", "NSCD run, kill -9 at a random moment, then --resume", 1, 30),
    Row("run-sigint", "run", "NSCD run, SIGINT at a random moment, then --resume", 0, 30),
    Row("run-disk-full", "run", "NSCD run under ulimit -f (random size), then --resume", 1, 30),
    Row("run-damaged", "run", "NSCD run stopped (SIGINT), then its trajectory truncated or its "
        "checkpoint truncated / scribbled, then --resume", 0, 20),
    Row("run-bitrot", "run", "NSCD run stopped, 8 x 16 random bytes written inside trajectory.h5, "
        "then --resume", 1, 30),
    Row("run-bitrot-complete", "run", "complete NSCD run, 8 x 16 random bytes written inside "
        "trajectory.h5, then xval run --resume on it", 1, 30),
    Row("lammps-kill9", "run", "LAMMPS run, kill -9 of xval run alone at a random moment (its "
        "driver subprocess left running), then --resume", 1, 30),
    Row("lammps-sigint", "run", "LAMMPS run, SIGINT to its process group at a random moment, "
        "then --resume", 0, 30),
    Row("lammps-bitrot", "run", "LAMMPS run stopped (SIGINT), 8 x 16 random bytes written inside "
        "trajectory.h5, then --resume", 0, 30),
    Row("liggghts-kill9", "run", "LIGGGHTS run, kill -9 of xval run alone at a random moment, "
        "then --resume", 0, 30),
    Row("liggghts-sigint", "run", "LIGGGHTS run, SIGINT to its process group at a random moment, "
        "then --resume", 0, 30),
    Row("liggghts-bitrot", "run", "LIGGGHTS run stopped (SIGINT), 8 x 16 random bytes written "
        "inside trajectory.h5, then --resume", 0, 30),
    Row("pool-kill9", "pool", "pool sweep (2 runs, 2 workers), kill -9 of the sweep alone, "
        "rerun at once", 1, 30),
    Row("pool-sigint", "pool", "pool sweep, SIGINT at a random moment, rerun", 0, 15),
    Row("pool-two", "pool", "two sweeps at once on one folder", 0, 10),
    Row("pool-two-force", "pool", "two --force sweeps at once on a complete sweep", 1, 10),
    Row("dask-worker-kill", "dask", "Dask sweep (LocalCluster, 1 worker process, 2 threads), the "
        "worker killed -9 at a random moment (the nanny restarts it)", 0, 8),
]


def run_row(row: Row, root: Path, refs, trials: int, seed: int = 26) -> dict:
    """``trials`` trials of ``row``: outcome counts, each trial's note, cost [s]."""
    rng = random.Random(f"{seed}-{row.id}")
    counts = {k: 0 for k in OUTCOMES}
    notes = []
    t0 = time.time()
    for _ in range(trials):
        outcome, note = row.trial(root, refs, rng)
        counts[outcome] += 1
        notes.append({"outcome": outcome, **note})
    return {"row": row.id, "target": row.target, "what": row.what, "trials": trials, "counts": counts,
            "xfail": row.xfail,
            "finished_before_fault": sum(bool(n.get("finished_before_fault")) for n in notes),
            "notes": notes, "cost_s": round(time.time() - t0, 1)}
