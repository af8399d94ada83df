"""The run and sweep locks, the mode a job picks from what its directory holds, and bad
output folders (issue 26, items 1-5): each a one-line refusal (exit 2) or the right mode,
without running an engine (a held lock, a made-up run directory), except where named."""
from __future__ import annotations

import fcntl
import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

from xval.cli import main
from xval.runner import RUN_LOCK
from xval.sweep import execution

from .faults import SCENE, SWEEP, finish, one_line, xval


def _hold(path: Path) -> int:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_RDWR | os.O_CREAT)
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    os.pwrite(fd, b"4242 elsewhere\n", 0)
    return fd


def _one_error(capsys) -> str:
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and err[0].startswith("xval: error:"), err
    return err[0]


def test_a_second_writer_of_a_run_exits_2_naming_the_holder(tmp_path, capsys):
    (tmp_path / "s.toml").write_text(SCENE)
    d = tmp_path / "run"
    fd = _hold(d / RUN_LOCK)
    try:
        for extra in ([], ["--force"], ["--resume"]):
            assert main(["run", str(tmp_path / "s.toml"), "--engine", "nscd", "--out", str(d), *extra]) == 2
            assert f"run {d} is being written by pid 4242" in _one_error(capsys)
        assert sorted(p.name for p in d.iterdir()) == [RUN_LOCK]  # nothing written
    finally:
        os.close(fd)


def test_a_second_sweep_and_a_force_sweep_exit_2_with_one_line(tmp_path, capsys):
    (tmp_path / "scene.toml").write_text(SCENE)
    (tmp_path / "sweep.toml").write_text(SWEEP)
    out = tmp_path / "out"
    (out / "nscd/p000/seed3").mkdir(parents=True)
    (out / "sweep.toml").write_text(SWEEP)
    keep = out / "nscd/p000/seed3/keep"
    keep.write_text("x")
    fd = _hold(out / ".sweep" / "lock")
    try:
        for extra in ([], ["--force"]):
            assert main(["sweep", str(tmp_path / "sweep.toml"), "--out", str(out), "--quiet", *extra]) == 2
            assert "another xval sweep (pid 4242) is running on it" in _one_error(capsys)
        assert keep.exists()  # --force removed nothing
    finally:
        os.close(fd)


def test_force_keeps_the_lock_file_and_waits_for_no_one_when_free(tmp_path):
    from xval.runner import lock_run, prepare_out
    d = tmp_path / "run"
    (d / "sub").mkdir(parents=True)
    (d / "trajectory.h5").write_text("x")
    fd = lock_run(d)
    ino = (d / RUN_LOCK).stat().st_ino
    try:
        prepare_out(d, resume=False, force=True)
        assert [p.name for p in d.iterdir()] == [RUN_LOCK] and (d / RUN_LOCK).stat().st_ino == ino
        with pytest.raises(Exception, match="being written by pid"):
            lock_run(d)  # the same lock file: a second holder is refused
    finally:
        os.close(fd)


def _job(tmp_path, make_scene, mode="fresh"):
    sc = make_scene()
    d = tmp_path / "run"
    h = {"scene_hash": sc.scene_hash(), "sample_hash": sc.sample_hash(), "physics_hash": sc.physics_hash(),
         "engine_hash": sc.engine_hash("nscd")}
    return sc, d, {"run_dir": str(d), "engine": "nscd", "mode": mode, "hashes": h}


def test_a_job_picks_its_mode_from_what_the_directory_holds(tmp_path, make_scene):
    sc, d, job = _job(tmp_path, make_scene)
    assert execution._mode_now(job, retry=False) == "fresh"
    d.mkdir()
    (d / RUN_LOCK).write_text("")
    assert execution._mode_now(job, retry=False) == "fresh"  # only a lock: nothing to resume
    (d / "scene.toml").write_text(sc.to_toml())
    assert execution._mode_now(job, retry=True) == "resume"  # a Dask retry, an orphan's work
    assert execution._mode_now({**job, "mode": "force"}, retry=False) == "force"
    assert execution._mode_now({**job, "mode": "force"}, retry=True) == "resume"
    (d / "scene.toml").write_text(make_scene("scene.seed=9").to_toml())
    assert execution._mode_now(job, retry=True) == "force"  # another scene: start over
    (d / "summary.json").write_text(json.dumps({"engine": "nscd", **job["hashes"]}))
    assert execution._mode_now(job, retry=True) == "verified"  # complete: report it, do not rerun
    (d / "summary.json").write_text(json.dumps({"engine": "nscd", **job["hashes"], "scene_hash": "x"}))
    assert execution._mode_now(job, retry=True) == "force"


def test_a_job_waits_for_the_holder_of_its_run_lock(tmp_path, monkeypatch):
    d = tmp_path / "run"
    fd = _hold(d / RUN_LOCK)
    import io
    import threading
    log = io.StringIO()
    threading.Timer(0.6, os.close, args=(fd,)).start()
    assert execution._wait_unlocked(d, lambda: False, log) == "4242"
    assert "being written by pid 4242" in log.getvalue()
    assert execution._wait_unlocked(d, lambda: False, log) is None


@pytest.mark.parametrize("what", ["directory", "not utf-8"])
def test_a_bad_sweep_base_is_one_line(tmp_path, capsys, what):
    if what == "directory":
        (tmp_path / "b").mkdir()
    else:
        (tmp_path / "b").write_bytes(b"\xff\xfe[scene]\n")
    (tmp_path / "sw.toml").write_text('[sweep]\nbase = "b"\nengines = ["nscd"]\n')
    assert main(["sweep", str(tmp_path / "sw.toml"), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    line = _one_error(capsys)
    assert "sweep.base" in line and ("directory" in line or "UTF-8" in line)
    assert not (tmp_path / "o").exists()


def test_an_unreadable_base_is_one_line(tmp_path, capsys):
    if os.geteuid() == 0:
        pytest.skip("root reads a mode-000 file")
    (tmp_path / "b").write_text(SCENE)
    (tmp_path / "b").chmod(0)
    (tmp_path / "sw.toml").write_text('[sweep]\nbase = "b"\nengines = ["nscd"]\n')
    assert main(["sweep", str(tmp_path / "sw.toml"), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert "cannot read" in _one_error(capsys)


def test_an_out_under_a_file_is_one_line(tmp_path, capsys):
    (tmp_path / "s.toml").write_text(SCENE)
    (tmp_path / "f").write_text("")
    assert main(["run", str(tmp_path / "s.toml"), "--engine", "nscd", "--out", str(tmp_path / "f/run")]) == 2
    assert "cannot write" in _one_error(capsys)


@pytest.fixture
def tmpfs(tmp_path):
    """A small tmpfs (root, where mount works), unmounted after."""
    m = tmp_path / "mnt"
    m.mkdir()
    if os.geteuid() != 0 or subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(m)],
                                           capture_output=True).returncode != 0:
        pytest.skip("no tmpfs mount here")
    yield m
    subprocess.run(["umount", "-l", str(m)], capture_output=True)


def test_a_read_only_or_full_out_is_refused_before_the_run(tmp_path, tmpfs, capsys):
    (tmp_path / "s.toml").write_text(SCENE)
    args = ["run", str(tmp_path / "s.toml"), "--engine", "nscd", "--quiet"]
    # full: a file takes the whole tmpfs
    with open(tmpfs / "fill", "wb") as fh:
        try:
            while True:
                fh.write(b"\0" * 65536)
                fh.flush()
        except OSError:
            pass
    assert main(args + ["--out", str(tmpfs / "run")]) == 2
    line = _one_error(capsys)
    assert "cannot write (No space left on device); nothing run" in line
    assert not (tmpfs / "run" / "scene.toml").exists()
    os.unlink(tmpfs / "fill")
    subprocess.run(["mount", "-o", "remount,ro", str(tmpfs)], check=True)
    assert main(args + ["--out", str(tmpfs / "run2")]) == 2
    assert "cannot write (Read-only file system)" in _one_error(capsys)
    assert main(["sweep", str(_sweep_file(tmp_path)), "--out", str(tmpfs / "sw"), "--quiet"]) == 2
    assert "cannot write (Read-only file system)" in _one_error(capsys)


def _sweep_file(tmp_path):
    (tmp_path / "scene.toml").write_text(SCENE)
    (tmp_path / "sweep.toml").write_text(SWEEP)
    return tmp_path / "sweep.toml"


@pytest.mark.slow
def test_a_disk_that_fills_mid_run_stops_with_one_line_and_resumes_bit_for_bit(tmp_path, tmpfs):
    """A real tmpfs of 3 MiB (the run writes ~3.7 MB): one line, exit 2; grown, --resume
    finishes the run bit for bit (a run that fits is the reference)."""
    from .faults import references, same_result, work
    refs = references(work(tmp_path / "w"))
    subprocess.run(["mount", "-o", "remount,size=3m", str(tmpfs)], check=True)
    shutil.copy(tmp_path / "w" / "scene.toml", tmpfs.parent / "scene.toml")
    rc, err = finish(xval(["run", "scene.toml", "--engine", "nscd", "--out", "mnt/run", "--quiet"], tmpfs.parent))
    assert one_line(rc, err) and "disk is full" in err, err
    subprocess.run(["mount", "-o", "remount,size=16m", str(tmpfs)], check=True)
    rc, err = finish(xval(["run", "scene.toml", "--engine", "nscd", "--out", "mnt/run", "--quiet", "--resume"],
                          tmpfs.parent))
    assert rc == 0, err
    assert same_result(tmpfs / "run", refs[3]) is None


def test_an_orphaned_engine_process_is_stopped_before_a_run_writes_its_dir(tmp_path, capsys):
    """kill -9 of an MD ``xval run`` alone leaves its engine subprocess (the LAMMPS driver,
    parent 1) writing DIR; the next run of DIR stops it (SIGINT, then SIGKILL) under the run
    lock before writing (mutant: lock_run without stop_orphans leaves it running)."""
    import sys
    import time

    from xval.runner import engine_orphans, lock_run
    d = tmp_path / "run"
    d.mkdir()
    other = tmp_path / "other"
    other.mkdir()
    sleeper = [sys.executable, "-c", "import time; time.sleep(120)", "md_reference.lammps.driver"]
    # two grandchildren of this test (parent 1 once their starter exits), SIGINT not ignored
    # (as the driver subprocess of an xval run): one in DIR, one elsewhere
    starter = ("import subprocess, sys\n"
               f"for c in {[str(d), str(other)]!r}:\n"
               f"    print(subprocess.Popen({sleeper!r}, cwd=c, stdout=subprocess.DEVNULL, "
               "stderr=subprocess.DEVNULL).pid)\n")
    out = subprocess.run([sys.executable, "-c", starter], capture_output=True, text=True,
                         check=True).stdout.split()
    pid, pid_other = int(out[0]), int(out[1])
    try:
        time.sleep(0.3)
        assert engine_orphans(d) == [pid]
        fd = lock_run(d)
        os.close(fd)
        t0 = time.time()
        while os.path.exists(f"/proc/{pid}") and time.time() - t0 < 5:
            time.sleep(0.05)
        assert not os.path.exists(f"/proc/{pid}") or open(f"/proc/{pid}/stat").read().split()[2] == "Z"
        assert os.path.exists(f"/proc/{pid_other}")  # another directory's: left alone
        assert f"stopping pid {pid}" in capsys.readouterr().err
    finally:
        for p in (pid, pid_other):
            try:
                os.kill(p, 9)
            except OSError:
                pass
