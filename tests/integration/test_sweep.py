"""``xval sweep`` end to end: the local pool and a real Dask LocalCluster give the same
summaries, SIGINT then a rerun finishes without redoing a run, a run made to fail at run
time is isolated, the index and the table match the directories, bad sweep files exit 2.

Default tier: NSCD only, with an engine-only axis (nscd.extrapolate_every) as the second
"engine" setting; the LAMMPS + NSCD variant is marked slow.
"""
from __future__ import annotations

import csv
import json
import signal
import subprocess
import sys
import threading
import time
from datetime import datetime
from pathlib import Path

import pytest

from xval import sweep as sw
from xval.sweep import execution
from xval.cli import main

from ..conftest import ROOT

BASE = """
[base.scene]
name = "t"
seed = 3
[base.particles]
n = 60
d_min = 0.010
d_max = 0.020
[base.walls]
roughness_ratio = 0.5
spacing_factor = 1.7
bottom = "counter"
[base.geometry]
length = 12
height = 12
[base.loading]
pressure = 1e4
inertial_number = 0.01
[base.run]
strain = 0.2
"""

AXES = """
[[axis]]
key = "loading.inertial_number"
values = [0.01, 0.02]

[[axis]]
key = "nscd.extrapolate_every"
values = [0, 4]
"""

#: scalars compared exactly between executors (deterministic per seed)
KEYS = ("steps", "strain", "h0", "h_mean", "phi", "z", "z_raw", "sigma_yy", "sigma_xy", "mu",
        "max_overlap", "mean_overlap", "scene_hash", "engine_hash", "sample_hash", "physics_hash")


def sweep_file(tmp: Path, name: str, head: str, body: str = AXES) -> Path:
    p = tmp / f"{name}.toml"
    p.write_text(f'[sweep]\nname = "{name}"\n{head}\n{BASE}\n{body}')
    return p


def summaries(out: Path) -> dict[str, dict]:
    idx = json.loads((out / sw.INDEX).read_text())
    return {r["id"]: json.loads((out / r["summary"]).read_text()) for r in idx["runs"]}


@pytest.fixture(scope="module")
def pool_and_dask(tmp_path_factory):
    """The 2 x 2 x 2 sweep (engine setting x I x replica) on the pool (2 workers) and on a
    LocalCluster (threads in this process; each job is still its own subprocess)."""
    from distributed import LocalCluster
    tmp = tmp_path_factory.mktemp("sweep")
    f = sweep_file(tmp, "mu_of_I", 'engines = ["nscd"]\nreplicas = 2')
    pool = tmp / "pool"
    assert main(["sweep", str(f), "--out", str(pool), "--workers", "2", "--quiet"]) == 0
    dask = tmp / "dask"
    # threads_per_worker 4 and a 'cores' resource of 2: the resource alone keeps it at 2 at once
    with LocalCluster(n_workers=1, threads_per_worker=4, processes=False, resources={"cores": 2},
                      dashboard_address=None) as cluster:
        assert main(["sweep", str(f), "--out", str(dask), "--dask", cluster.scheduler_address,
                     "--quiet"]) == 0
    return f, pool, dask


def test_pool_and_dask_give_the_same_summaries(pool_and_dask):
    f, pool, dask = pool_and_dask
    a, b = summaries(pool), summaries(dask)
    assert len(a) == 8 and set(a) == set(b)
    for rid in a:
        for k in KEYS:
            assert a[rid].get(k) == b[rid].get(k), (rid, k)
    # replicas: seeds 3 and 4 share the physics hash, not the sample; the engine-only axis
    # changes the engine hash, never the physics
    idx = json.loads((pool / sw.INDEX).read_text())
    assert sorted({r["seed"] for r in idx["runs"]}) == [3, 4]
    for g in idx["groups"]:
        assert len(g["runs"]) == 2
        ph = {a[r]["physics_hash"] for r in g["runs"]}
        assert ph == {g["physics_hash"]} and len({a[r]["sample_hash"] for r in g["runs"]}) == 2
    by_i = {}
    for g in idx["groups"]:
        by_i.setdefault(g["settings"]["loading.inertial_number"], set()).add(
            (g["physics_hash"], g["engine_hash"]))
    for pairs in by_i.values():
        assert len({p for p, _ in pairs}) == 1 and len({e for _, e in pairs}) == 2
    assert len({p for pairs in by_i.values() for p, _ in pairs}) == 2


def test_index_and_table_match_the_directories(pool_and_dask):
    f, pool, _ = pool_and_dask
    idx = json.loads((pool / sw.INDEX).read_text())
    assert idx["complete"] is True and idx["failed"] == [] and idx["counts"]["done"] == 8
    assert not (pool / sw.PARTIAL_INDEX).exists()
    on_disk = {str(p.parent.relative_to(pool)) for p in pool.glob("*/*/*/summary.json")}
    assert on_disk == {r["id"] for r in idx["runs"]}
    rows = list(csv.DictReader(open(pool / sw.TABLE)))
    assert [r["id"] for r in rows] == [r["id"] for r in idx["runs"]]
    for row, run in zip(rows, idx["runs"]):
        s = json.loads((pool / run["summary"]).read_text())
        assert run["status"] == "done" and run["attempts"] == 1 and run["mode"] == "fresh"
        for k in ("scene_hash", "sample_hash", "physics_hash", "engine_hash"):
            assert run[k] == s[k] == row[k]
        for k, v in run["settings"].items():
            assert float(row[k]) == v
        sc = sw.load_sweep(f).runs  # the planned scene of this run
        planned = next(r for r in sc if r.id == run["id"])
        assert planned.scene.nscd.extrapolate_every == run["settings"]["nscd.extrapolate_every"]
        assert planned.scene.scene.seed == run["seed"] == int(row["seed"])
        for k in ("steps", "h0", "h_mean", "phi", "mu", "max_overlap"):
            assert (row[k] == "") if s[k] is None else (float(row[k]) == s[k]), k
        assert float(row["solver.sweeps_mean"]) == s["solver"]["sweeps_mean"]
        assert run["wall_s"] > s["wall_time_s"]


def peak_concurrency(out: Path) -> int:
    runs = json.loads((out / sw.INDEX).read_text())["runs"]
    ev = sorted([(datetime.fromisoformat(r["started"]), 1) for r in runs]
                + [(datetime.fromisoformat(r["ended"]), -1) for r in runs], key=lambda e: (e[0], e[1]))
    level, peak = 0, 0
    for _, d in ev:
        level += d
        peak = max(peak, level)
    return peak


def test_the_pool_and_the_cluster_ran_two_at_a_time(pool_and_dask):
    _, pool, dask = pool_and_dask
    assert peak_concurrency(pool) == 2 and peak_concurrency(dask) == 2


def test_a_stop_file_stops_a_job_resumably(tmp_path):
    """What a job on a Dask worker does on Ctrl-C: the sweep writes the stop file, the child
    gets SIGINT and exits after its checkpoint; the same job with --resume completes it."""
    # long enough that the stop lands mid-shear on an idle machine too (at strain 1 the
    # 60-disk shear can finish inside one kernel chunk, before SIGINT is seen)
    f = sweep_file(tmp_path, "stop", 'engines = ["nscd"]\nset = ["run.strain=6.0"]', "")
    r = sw.load_sweep(f).runs[0]
    (tmp_path / "s.toml").write_text(r.scene.to_toml())
    run_dir = tmp_path / "run"
    job = {"id": r.id, "engine": "nscd", "run_dir": str(run_dir), "scene_file": str(tmp_path / "s.toml"),
           "log_file": str(tmp_path / "run.log"), "mode": "fresh", "mpi": 1, "cores": 1,
           "stop_file": str(tmp_path / "stop"), "session": "s1", "attempt": 1}
    res = {}
    t = threading.Thread(target=lambda: res.update(sw.run_job(job)))
    t.start()
    t0 = time.time()
    while not (run_dir / "nscd_checkpoint.npz").exists():
        assert t.is_alive() and time.time() - t0 < 120
        time.sleep(0.01)
    (tmp_path / "stop").write_text("stop\n")
    t.join(120)
    assert res["status"] == "interrupted" and res["rc"] == 130
    assert not (run_dir / "summary.json").exists()
    res = sw.run_job({**job, "mode": "resume", "stop_file": str(tmp_path / "stop2"), "session": "s2"})
    assert res["status"] == "done" and (run_dir / "summary.json").exists()
    assert json.loads((run_dir / "summary.json").read_text())["scene_hash"] == r.scene.scene_hash()


def test_rerun_of_a_complete_sweep_runs_nothing(pool_and_dask, capsys):
    f, pool, _ = pool_and_dask
    mt = {p: p.stat().st_mtime_ns for p in pool.glob("*/*/*/summary.json")}
    assert main(["sweep", str(f), "--out", str(pool), "--workers", "2", "--quiet"]) == 0
    assert {p: p.stat().st_mtime_ns for p in pool.glob("*/*/*/summary.json")} == mt
    idx = json.loads((pool / sw.INDEX).read_text())
    assert all(r["attempts"] == 1 and r["mode"] == "skip" for r in idx["runs"])
    # the dry run sees every run complete and writes nothing
    before = sorted(str(p) for p in pool.rglob("*"))
    assert main(["sweep", str(f), "--out", str(pool), "--dry-run"]) == 0
    text = capsys.readouterr().out
    assert text.count(" skip ") == 8 and "8 runs, 0 to run" in text
    assert main(["sweep", str(f), "--out", str(pool), "--dry-run", "--force"]) == 0
    assert capsys.readouterr().out.count(" fresh ") == 8  # --force would start over
    assert sorted(str(p) for p in pool.rglob("*")) == before


def test_a_summary_of_another_scene_is_run_again(pool_and_dask, tmp_path):
    """Complete runs are skipped only when their summary's hashes are the planned scene's."""
    import shutil
    f, pool, _ = pool_and_dask
    out = tmp_path / "copy"
    shutil.copytree(pool, out)
    ids = [r["id"] for r in json.loads((out / sw.INDEX).read_text())["runs"]]
    p = out / ids[0] / "summary.json"
    s = json.loads(p.read_text())
    s["engine_hash"] = "0" * 16
    p.write_text(json.dumps(s))
    assert main(["sweep", str(f), "--out", str(out), "--workers", "2", "--quiet"]) == 0
    runs = {r["id"]: r for r in json.loads((out / sw.INDEX).read_text())["runs"]}
    assert runs[ids[0]]["mode"] == "force" and runs[ids[0]]["attempts"] == 2
    assert json.loads(p.read_text())["engine_hash"] == runs[ids[0]]["engine_hash"]
    assert all(runs[i]["mode"] == "skip" for i in ids[1:])


def test_a_dir_of_another_sweep_is_refused(pool_and_dask, tmp_path, capsys):
    f, pool, _ = pool_and_dask
    g = sweep_file(tmp_path, "mu_of_I", 'engines = ["nscd"]\nreplicas = 3')
    capsys.readouterr()
    assert main(["sweep", str(g), "--out", str(pool), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "another sweep definition" in err
    assert (pool / sw.INDEX).exists() and json.loads((pool / sw.INDEX).read_text())["complete"]


def test_dry_run_estimates_and_writes_nothing(tmp_path, capsys):
    f = sweep_file(tmp_path, "d", 'engines = ["nscd"]\nreplicas = 2')
    out = tmp_path / "never"
    assert main(["sweep", str(f), "--out", str(out), "--dry-run", "--workers", "2"]) == 0
    text = capsys.readouterr().out
    assert text.count(" fresh ") == 8 and "on 2 cores" in text and not out.exists()


def test_sigint_then_rerun_finishes_with_no_run_done_twice(tmp_path):
    """Ctrl-C during the second run: it stops after a checkpoint, the partial index does not
    look complete; the same command continues: the done run untouched, the other resumed
    from its checkpoint, with the result of an uninterrupted run."""
    # long enough a shear stage (strain 0.8) that the stop lands inside it
    f = sweep_file(tmp_path, "cut", 'engines = ["nscd"]\nreplicas = 2\nset = ["run.strain=0.8"]', "")
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "xval.cli", "sweep", str(f), "--out", str(out), "--workers", "1",
           "--quiet"]
    p = subprocess.Popen(cmd, cwd=ROOT, stderr=subprocess.PIPE, text=True)
    t0 = time.time()

    def second_under_way():  # a run in its shear stage (its post-compression checkpoint written)
        return [c for c in out.glob("nscd/*/*/nscd_checkpoint.npz")
                if not (c.parent / "summary.json").exists()]

    while not (list(out.glob("nscd/*/*/summary.json")) and second_under_way()):
        assert p.poll() is None and time.time() - t0 < 120
        time.sleep(0.01)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    assert "interrupted" in err and not (out / sw.INDEX).exists()
    part = json.loads((out / sw.PARTIAL_INDEX).read_text())
    assert part["complete"] is False
    st = {r["id"]: r["status"] for r in part["runs"]}
    done1 = [i for i, s in st.items() if s == "done"]
    assert len(done1) == 1 and "interrupted" in st.values()
    assert all(s in ("done", "interrupted", "pending") for s in st.values())
    assert len(list(out.glob("nscd/*/*/summary.json"))) == len(done1)
    mt = {i: (out / i / "summary.json").stat().st_mtime_ns for i in done1}

    assert main(["sweep", str(f), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    idx = json.loads((out / sw.INDEX).read_text())
    assert idx["complete"] and not (out / sw.PARTIAL_INDEX).exists()
    for r in idx["runs"]:
        if r["id"] in done1:
            assert r["attempts"] == 1 and r["mode"] == "skip"
            assert (out / r["id"] / "summary.json").stat().st_mtime_ns == mt[r["id"]]
        elif st[r["id"]] == "interrupted":  # continued from its checkpoint
            assert r["attempts"] == 2 and r["mode"] == "resume"
            assert "--resume" in (out / r["log"]).read_text()
        else:
            assert r["attempts"] == 1 and r["mode"] == "fresh"
    # the interrupted-and-resumed run gives the uninterrupted run's result
    cut = next(i for i, s in st.items() if s == "interrupted")
    ref = tmp_path / "ref"
    subprocess.run([sys.executable, "-m", "xval.cli", "run", str(out / "jobs" / f"{cut}.toml"),
                    "--engine", "nscd", "--out", str(ref), "--quiet"], cwd=ROOT, check=True)
    a = json.loads((ref / "summary.json").read_text())
    b = json.loads((out / cut / "summary.json").read_text())
    for key in ("steps", "strain", "h0", "h_mean", "phi", "z", "sigma_yy", "sigma_xy", "max_overlap",
                "scene_hash", "engine_hash"):
        assert a[key] == b[key], key


def test_a_failing_run_is_isolated_and_reported(tmp_path, monkeypatch, capsys):
    f = sweep_file(tmp_path, "fail", 'engines = ["nscd"]\nreplicas = 2\nset = ["run.strain=0.1"]', "")
    out = tmp_path / "out"
    monkeypatch.setenv("XVAL_TEST_FAIL_RUN", "*/seed4")
    assert main(["sweep", str(f), "--out", str(out), "--workers", "2", "--quiet"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert "1/2 done, 1 failed: nscd/p000/seed4" in err[-1]
    idx = json.loads((out / sw.INDEX).read_text())
    assert idx["complete"] is False and idx["failed"] == ["nscd/p000/seed4"]
    runs = {r["id"]: r for r in idx["runs"]}
    assert runs["nscd/p000/seed3"]["status"] == "done"
    bad = runs["nscd/p000/seed4"]
    assert bad["status"] == "failed" and "XVAL_TEST_FAIL_RUN" in bad["diagnostic"]
    assert bad["diagnostic"].startswith("xval: run failed") and bad["summary"] is None
    assert not (out / "nscd/p000/seed4/summary.json").exists()
    rows = {r["id"]: r for r in csv.DictReader(open(out / sw.TABLE))}
    assert rows["nscd/p000/seed4"]["status"] == "failed" and rows["nscd/p000/seed4"]["phi"] == ""
    assert rows["nscd/p000/seed3"]["phi"] != ""
    # the failure gone, the rerun runs only the failed run (over again)
    monkeypatch.delenv("XVAL_TEST_FAIL_RUN")
    assert main(["sweep", str(f), "--out", str(out), "--workers", "2", "--quiet"]) == 0
    runs = {r["id"]: r for r in json.loads((out / sw.INDEX).read_text())["runs"]}
    assert runs["nscd/p000/seed3"]["mode"] == "skip" and runs["nscd/p000/seed3"]["attempts"] == 1
    assert runs["nscd/p000/seed4"]["mode"] == "force" and runs["nscd/p000/seed4"]["attempts"] == 2


def test_the_pool_schedules_by_cores(monkeypatch):
    """First fit by cores: never more cores at once than workers; a 2-core job runs alone."""
    lock, level, peak, log = threading.Lock(), [0], [0], []

    def fake(job, stop_event=None, kill_event=None):
        with lock:
            level[0] += job["cores"]
            peak[0] = max(peak[0], level[0])
            log.append((job["id"], level[0]))
        time.sleep(0.05)
        with lock:
            level[0] -= job["cores"]
        return {"id": job["id"], "status": "done"}

    monkeypatch.setattr(execution, "run_job", fake)

    class R:
        def __init__(self, i, c):
            self.id, self.cores, self.state = f"j{i}", c, {}

    class P:
        def update(self, *a, **k):
            pass

    jobs = [(R(i, c), {"id": f"j{i}", "cores": c}) for i, c in enumerate([1, 2, 1, 1, 2, 1])]
    done = []
    execution._local_pool(jobs, 2, lambda r, j: None, lambda r, res: done.append(r.id), P(),
                   threading.Event())
    assert sorted(done) == sorted(j["id"] for _, j in jobs) and peak[0] == 2
    assert all(lv <= 2 for _, lv in log)
    assert dict(log)["j1"] == 2 and dict(log)["j4"] == 2  # alone


def test_the_example_sweeps_plan_engine_only_axes_zips_and_mpi():
    """Planning only (nothing runs): engine-only axes reach only their engines and leave the
    physics hash alone; zipped axes pair up; mpi = N is the job's cores."""
    sweeps = ROOT / "inputs" / "sweeps"
    rl = sw.load_sweep(sweeps / "rigid_limit_quick.toml")
    nscd = [r for r in rl.runs if r.engine == "nscd"]
    md = [r for r in rl.runs if r.engine == "lammps"]
    assert len(nscd) == 2 * 2 and len(md) == 3 * 2  # nscd.dt x seeds; md.stiffness x seeds
    assert all(set(r.settings) == {"nscd.dt"} for r in nscd)
    assert all(set(r.settings) == {"md.stiffness"} and r.mpi == 2 and r.cores == 2 for r in md)
    for seed in rl.seeds:
        same = [r for r in rl.runs if r.seed == seed]
        assert len({r.scene.sample_hash() for r in same}) == 1
        assert len({r.hashes()["engine_hash"] for r in same}) == 5
    assert len({r.scene.physics_hash() for r in rl.runs}) == 1
    ro = sw.load_sweep(sweeps / "roughness_quick.toml")
    pairs = {(r.settings["walls.roughness_ratio"], r.settings["walls.spacing_factor"]) for r in ro.runs}
    assert pairs == {(0.3, 1.5), (0.5, 1.7), (1.0, 1.3)} and len(ro.runs) == 3 * 2 * 3
    assert sorted({r.seed for r in ro.runs}) == [10, 11, 12]
    mi = sw.load_sweep(sweeps / "mu_of_I_quick.toml")
    assert len(mi.runs) == 2 * 3 * 2 and all(r.scene.run.strain == 1.0 for r in mi.runs)
    for sweep in (mi, rl):  # the NSCD-MD example sweeps pair like for like (compare.likeness)
        assert all(r.scene.particles.restitution == 0.1 and r.scene.nscd.activation == "closed"
                   for r in sweep.runs)


BAD = [
    ("[foo]\nx = 1\n", "unknown table or key 'foo'"),
    ("", "engines", {"head": 'engines = ["gromacs"]'}),
    ('[[axis]]\nkey = "loading.inertial_number"\nvalues = []\n', "values: empty"),
    ('[[axis]]\nkey = "loading.inertial_number"\nvalues = ["fast", "slow"]\n', "expected a number"),
    ('[[axis]]\nkey = "walls.rows"\nvalues = [1, 3]\n', "walls.rows: must be 1 or 2"),
    ('[[axis]]\nkey = "scene.seed"\nvalues = [1, 2]\n', "not allowed on an axis"),
    ('[[axis]]\nkey = "scene.name"\nvalues = ["a", "b"]\n', "not allowed on an axis"),
    ('[[axis]]\nkey = "loading.speed"\nvalues = [1.0]\n', "unknown scene key"),
    ('[[axis]]\nkey = "md.stiffness"\nvalues = [1e3, 1e4]\n', "reaches no engine"),
    ('[[axis]]\nkey = "loading.inertial_number"\nvalues = [0.01]\nzip = "a"\n'
     '[[axis]]\nkey = "loading.pressure"\nvalues = [1e4, 2e4]\nzip = "a"\n', "unequal length"),
    ('[[axis]]\nkey = "loading.inertial_number"\nvalues = [0.01]\nbogus = 1\n', "unknown key 'bogus'"),
    ("[engine.nscd]\nmpi = 2\n", "only for the MD engines"),
    ("", "sweep.replicas", {"head": 'engines = ["nscd"]\nreplicas = 0'}),
    ("", "sweep.colour: unknown key", {"head": 'engines = ["nscd"]\ncolour = "red"'}),
    ('[[axis]]\nkey = "nscd.threads"\nvalues = [1, 4]\n', "more than --workers 2"),
    ('[[axis]]\nkey = "loading.inertial_number"\nvalues = [0.01, 0.02]\n', "is an axis of this sweep",
     {"args": ["--set", "loading.inertial_number=0.1"]}),
    ("", "sweep.replica: unknown key; did you mean sweep.replicas?", {"head": 'engines = ["nscd"]\nreplica = 2'}),
    ("", "unknown engine 'nsdc'; did you mean nscd?", {"head": 'engines = ["nsdc"]'}),
    ('[[axis]]\nkey = "particles.frction"\nvalues = [0.3]\n', "unknown scene key; did you mean particles.friction?"),
    ('[[axis]]\nkey = "particles.friction"\nvalues = [0.3, 50]\n', "particles.friction: 50 is above 10, refused"),
]


@pytest.mark.parametrize("case", BAD, ids=[c[1] for c in BAD])
def test_bad_sweep_files_exit_2_with_one_line_and_run_nothing(case, tmp_path, capsys):
    body, expect = case[0], case[1]
    extra = case[2] if len(case) > 2 else {}
    f = sweep_file(tmp_path, "bad", extra.get("head", 'engines = ["nscd"]'), body)
    out = tmp_path / "out"
    rc = main(["sweep", str(f), "--out", str(out), "--workers", "2", *extra.get("args", [])])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and expect in err, err
    assert not out.exists()


def test_sweep_errors_name_the_file_line_and_warnings_are_one_line_each(tmp_path, capsys):
    f = sweep_file(tmp_path, "l", 'engines = ["nscd"]\nreplica = 2')
    head = f.read_text().splitlines()
    rc = main(["sweep", str(f), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and f"{f}:{head.index('replica = 2') + 1}: sweep.replica: unknown key" in err, err
    body = '[[axis]]\nkey = "particles.friction"\nvalues = [0.3, 50]\n'
    f = sweep_file(tmp_path, "v", 'engines = ["nscd"]', body)
    line = f.read_text().splitlines().index("values = [0.3, 50]") + 1
    rc = main(["sweep", str(f), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and f"{f}:{line}: run nscd/p001_friction-50/seed3: particles.friction: 50 is above 10" in err, err
    f = sweep_file(tmp_path, "w", 'engines = ["nscd"]', body.replace("50", "5"))
    rc = main(["sweep", str(f), "--out", str(tmp_path / "o"), "--dry-run"])
    cap = capsys.readouterr()
    warns = cap.err.strip().splitlines()
    assert rc == 0 and len(warns) == 1 and warns[0].startswith("xval: warning: particles.friction: 5 is above 2")
    assert not (tmp_path / "o").exists()
    f = tmp_path / "scene.toml"
    f.write_text(BASE.replace("base.", ""))
    rc = main(["sweep", str(f), "--out", str(tmp_path / "o")])
    assert rc == 2 and "a scene file, not a sweep file" in capsys.readouterr().err


def test_bad_input_through_python_m(tmp_path):
    """``python -m xval.cli`` loads xval.cli twice: the sweep's errors still exit 2."""
    f = sweep_file(tmp_path, "bad", 'engines = ["nscd"]', '[[axis]]\nkey = "scene.seed"\nvalues = [1]\n')
    p = subprocess.run([sys.executable, "-m", "xval.cli", "sweep", str(f), "--out", str(tmp_path / "o")],
                       cwd=ROOT, capture_output=True, text=True)
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1 and "scene.seed" in p.stderr


@pytest.mark.slow
def test_nscd_and_lammps_on_pool_and_dask(tmp_path):
    """The issue's 2 engines x 2 I x 2 replicas with LAMMPS: pool and LocalCluster agree exactly
    (same binary, one rank); the MD engine-only axis would not reach NSCD."""
    from distributed import LocalCluster
    f = sweep_file(tmp_path, "two", 'engines = ["nscd", "lammps"]\nreplicas = 2',
                   '[[axis]]\nkey = "loading.inertial_number"\nvalues = [0.01, 0.02]\n')
    pool, dask = tmp_path / "pool", tmp_path / "dask"
    assert main(["sweep", str(f), "--out", str(pool), "--workers", "2", "--quiet"]) == 0
    with LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                      dashboard_address=None) as cluster:
        assert main(["sweep", str(f), "--out", str(dask), "--dask", cluster.scheduler_address,
                     "--quiet"]) == 0
    a, b = summaries(pool), summaries(dask)
    assert len(a) == 8 and set(a) == set(b)
    for rid in a:
        for k in KEYS:
            assert a[rid].get(k) == b[rid].get(k), (rid, k)
    # the same sample (seed, I) in both engines
    by = {}
    for rid, s in a.items():
        by.setdefault(rid.split("/", 1)[1], set()).add(s["sample_hash"])
    assert all(len(v) == 1 for v in by.values())


def test_the_index_records_each_run_when_it_starts_and_counts_attempts(tmp_path, monkeypatch):
    """While a job runs, sweep.partial.json says it runs (attempts counted, host recorded);
    a job the sweep finds complete on disk is verified, not rerun; a second sweep counts
    the attempts on (issue 26 item 4)."""
    f = sweep_file(tmp_path, "idx", 'engines = ["nscd"]\nreplicas = 2', "")
    out = tmp_path / "out"
    seen = {}

    def fake(job, stop_event=None, kill_event=None):
        idx = json.loads((out / sw.PARTIAL_INDEX).read_text())
        seen[job["id"]] = {r["id"]: (r["status"], r["attempts"]) for r in idx["runs"]}
        d = Path(job["run_dir"])
        d.mkdir(parents=True, exist_ok=True)
        (d / "summary.json").write_text(json.dumps({"engine": "nscd", **job["hashes"]}))
        return {"id": job["id"], "status": "done", "rc": 0, "wall_s": 0.1, "started": None, "ended": None,
                "diagnostic": None, "host": "h", "worker": "w", "mode": job["mode"], "tries": 2}

    monkeypatch.setattr(execution, "run_job", fake)
    assert main(["sweep", str(f), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    first, second = seen["nscd/p000/seed3"], seen["nscd/p000/seed4"]
    assert first["nscd/p000/seed3"] == ("running", 1) and first["nscd/p000/seed4"] == ("pending", 0)
    assert second["nscd/p000/seed3"][0] == "done" and second["nscd/p000/seed4"] == ("running", 1)
    idx = json.loads((out / sw.INDEX).read_text())
    assert [(r["attempts"], r["host"], r["worker"]) for r in idx["runs"]] == [(2, "h", "w")] * 2  # 'tries' 2
    assert not list((out / ".sweep").glob("stop-*"))
    # a stale stop file of a killed session is removed by the next one
    (out / ".sweep" / "stop-deadbeef").write_text("stop\n")
    assert main(["sweep", str(f), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    assert not list((out / ".sweep").glob("stop-*"))


def test_a_job_finds_its_run_complete_and_reports_it_done_without_running(tmp_path, make_scene):
    """A Dask retry (or a rerun after an orphan finished the run) verifies the result."""
    sc = make_scene()
    d = tmp_path / "run"
    d.mkdir()
    h = {"scene_hash": sc.scene_hash(), "sample_hash": sc.sample_hash(), "physics_hash": sc.physics_hash(),
         "engine_hash": sc.engine_hash("nscd")}
    (d / "summary.json").write_text(json.dumps({"engine": "nscd", **h}))
    job = {"id": "x", "engine": "nscd", "run_dir": str(d), "scene_file": "/nonexistent.toml",
           "log_file": str(tmp_path / "x.log"), "mode": "fresh", "mpi": 1, "cores": 1,
           "stop_file": str(tmp_path / "stop"), "session": "s1", "attempt": 1, "hashes": h}
    res = execution.run_job(job)
    assert res["status"] == "done" and res.get("verified") and res["mode"] == "verified"
    assert "verified" in (tmp_path / "x.log").read_text()
