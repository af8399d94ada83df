"""Trajectory integrity (issue 26, bit rot): checksums on every dataset (HDF5 fletcher32)
and on the file's metadata (the v1.10 format); a resume verifies what it keeps, a complete
run is verified before it is called complete; files written before the checksums load,
"unverified"."""
from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

import xval.trajectory as T
from xval.runner import BadInput, prepare_out, verify_run
from xval.trajectory import TrajectoryError, TrajectoryWriter, open_trajectory, verify_trajectory

from tests.unit.test_trajectory import _write


def _flip(path, offset: int, n: int = 4) -> None:
    with open(path, "r+b") as fh:
        fh.seek(offset)
        b = fh.read(n)
        fh.seek(offset)
        fh.write(bytes(x ^ 0xA5 for x in b))


def _chunk_offset(path, name: str, k: int = 0) -> int:
    with h5py.File(path, "r") as f:
        return f[name].id.get_chunk_info(k).byte_offset


def test_every_dataset_is_checksummed(tmp_path, make_scene):
    path = tmp_path / "t.h5"
    _write(path, make_scene())
    T.write_profiles(path, {"y": np.arange(5.0), "m": np.ones((3, 2)), "e": np.zeros(0)})
    with h5py.File(path, "r") as f:
        plain = []
        f.visititems(lambda n, o: plain.append(n) if isinstance(o, h5py.Dataset) and o.size
                     and not o.fletcher32 else None)
        assert plain == []
    assert open(path, "rb").read(9)[8] >= 2  # superblock v2+: metadata with checksums
    assert verify_trajectory(path) == "verified"


def test_changed_frame_bytes_fail_verification_and_reads(tmp_path, make_scene):
    path = tmp_path / "t.h5"
    _write(path, make_scene())
    _flip(path, _chunk_offset(path, "particles/grains/position/value", 1) + 8)
    with pytest.raises(TrajectoryError, match="corrupted.*position/value"):
        verify_trajectory(path)
    with open_trajectory(path) as t:  # a plain read fails too (HDF5 checks on reading)
        t.frame(0)
        with pytest.raises(OSError):
            t.frame(1)


def test_changed_header_bytes_fail_verification(tmp_path, make_scene):
    """Bytes of an object header (the /xval group's counter attributes): its checksum (the
    v1.10 format; mutant: LIBVER None, the old format, lets the change through or fails
    otherwise). Variable-length strings (the scene TOML, the JSON run information) live in
    HDF5's global heap, which has no checksum: not covered."""
    path = tmp_path / "t.h5"
    _write(path, make_scene())
    raw = open(path, "rb").read()
    at = raw.find(b"n_series")
    assert at > 0
    _flip(path, at + len(b"n_series") + 12, 1)
    with pytest.raises(TrajectoryError, match="damaged|corrupted|cannot open"):
        verify_trajectory(path)


def test_resume_verifies_the_kept_frames_only(tmp_path, make_scene):
    scene = make_scene()
    a, b = tmp_path / "a.h5", tmp_path / "b.h5"
    _write(a, scene, nframes=4, finish=False)
    _write(b, scene, nframes=4, finish=False)
    # a kept frame changed: the resume refuses, naming it corrupted
    _flip(a, _chunk_offset(a, "particles/grains/velocity/value", 1) + 16)
    with pytest.raises(TrajectoryError, match="corrupted .*velocity/value.*--force"):
        TrajectoryWriter.reopen(a, n_frames=2, n_series=4)
    # a frame the checkpoint did not keep changed: dropped, the resume goes on
    _flip(b, _chunk_offset(b, "particles/grains/velocity/value", 3) + 16)
    w = TrajectoryWriter.reopen(b, n_frames=2, n_series=4)
    assert w.integrity == "verified"
    w.finish()
    assert verify_trajectory(b) == "verified"


def test_file_without_checksums_loads_unverified(tmp_path, make_scene, monkeypatch, capsys):
    path = tmp_path / "old.h5"
    monkeypatch.setattr(T, "FLETCHER32", False)
    monkeypatch.setattr(T, "LIBVER", None)
    _, frames = _write(path, make_scene(), nframes=3, finish=False)
    monkeypatch.undo()
    assert open(path, "rb").read(9)[8] == 0
    w = TrajectoryWriter.reopen(path, n_frames=2, n_series=4)
    assert w.integrity == "unverified"
    assert "unverified" in capsys.readouterr().err
    w.write_frame(**frames[2])
    w.finish()
    assert open(path, "rb").read(9)[8] == 0  # its own format kept
    with open_trajectory(path) as t:
        np.testing.assert_array_equal(t.frame(2).position, frames[2]["position"])
    assert verify_trajectory(path) == "unverified"


def test_complete_run_corrupted_is_refused_not_complete(tmp_path, make_scene):
    d = tmp_path / "run"
    d.mkdir()
    _write(d / "trajectory.h5", make_scene())
    (d / "summary.json").write_text(json.dumps({"engine": "test"}))
    assert verify_run(d) == "verified"
    with pytest.raises(BadInput, match="already complete"):
        prepare_out(d, resume=True, force=False, dry=True)
    _flip(d / "trajectory.h5", _chunk_offset(d / "trajectory.h5", "observables/h") + 8)
    for resume in (True, False):
        with pytest.raises(BadInput, match=r"complete but .*corrupted .*observables/h.*--force reruns it"):
            prepare_out(d, resume=resume, force=False, dry=True)
    prepare_out(d, resume=False, force=True)  # --force reruns it
    assert not (d / "summary.json").exists()


def test_sigint_while_the_program_starts_exits_130_with_one_line(tmp_path):
    """A Ctrl-C during the imports (before main() ran: ~1 s on a loaded machine) used to print an
    import traceback and kill the process by the signal (rc -2, issue 26's run-sigint trials).
    Here the SIGINT arrives after the imports, before main() (mutant: the early handler
    removed, ``signal.default_int_handler`` put back after the import: traceback, rc -2)."""
    import subprocess
    import sys
    code = ("import os, signal, sys\n"
            "import xval.cli as c\n"
            "os.kill(os.getpid(), signal.SIGINT)\n"  # arrives after the imports, before main()
            "sys.exit(c.main())\n")
    p = subprocess.run([sys.executable, "-c", code, "run", "x.toml", "--engine", "nscd", "--out", "o"],
                       cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert p.returncode == 130, (p.returncode, p.stderr)
    assert "Traceback" not in p.stderr and "xval: interrupted" in p.stderr
    assert not (tmp_path / "o").exists()


def test_xval_run_resume_on_a_corrupted_complete_run_says_so(tmp_path, make_scene, capsys):
    """Through the command line: --resume on a complete run is checked before the extension
    plan ('already complete at strain ...' was said of a corrupted run)."""
    from xval.cli import main
    scene = make_scene()
    (tmp_path / "s.toml").write_text(scene.to_toml())
    d = tmp_path / "run"
    d.mkdir()
    _write(d / "trajectory.h5", scene)
    (d / "scene.toml").write_text(scene.to_toml())
    (d / "summary.json").write_text(json.dumps({"engine": "nscd"}))
    _flip(d / "trajectory.h5", _chunk_offset(d / "trajectory.h5", "observables/h") + 8)
    rc = main(["run", str(tmp_path / "s.toml"), "--engine", "nscd", "--out", str(d), "--resume", "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and "complete but" in err and "corrupted" in err and "Traceback" not in err, err


def test_a_file_whose_writer_was_killed_opens_and_resumes(tmp_path):
    """kill -9 of the writer: the file opens for reading and reopens for a resume. (The v1.10
    format's superblock v3 can keep a killed writer's 'open for write' flag, after which HDF5
    refuses every open: seen with a small file, not reliably with this one; hence v1.8.)"""
    import subprocess
    import sys
    path = tmp_path / "k.h5"
    code = ("import os, sys\n"
            "sys.path.insert(0, os.getcwd())\n"
            "from tests.conftest import BASE_SCENE\n"
            "from tests.unit.test_trajectory import _write\n"
            "from xval.scene import scene_from_toml\n"
            "import xval.trajectory as T\n"
            f"T.LIBVER = {T.LIBVER!r}\n"
            "T.TrajectoryWriter.close = lambda self: self.f.flush()  # left open, as killed\n"
            f"_write({str(path)!r}, scene_from_toml(BASE_SCENE), nframes=3, finish=False)\n"
            "os.kill(os.getpid(), 9)\n")
    subprocess.run([sys.executable, "-c", code], cwd=str(T.Path(__file__).resolve().parents[2]), check=False)
    with open_trajectory(path, allow_incomplete=True) as t:
        assert len(t) == 3
    w = TrajectoryWriter.reopen(path, n_frames=2, n_series=4)
    assert w.integrity == "verified"
    w.finish()


def test_an_md_driver_refusing_a_corrupted_trajectory_is_one_line_exit_2(tmp_path, make_scene,
                                                                       monkeypatch, capsys):
    """The LAMMPS driver subprocess reports TrajectoryError through its error file; the
    pipeline raises EngineError (exit 1 'engine error', seen in the fault matrix's
    lammps-bitrot row): xval run makes it the one-line refusal, exit 2."""
    import xval.runner as R
    from xval.cli import main
    from xval.engine_api import EngineError
    (tmp_path / "s.toml").write_text(make_scene().to_toml())

    def refuse(scene, engine, out, options):
        raise EngineError(f"LAMMPS: {out}/trajectory.h5: corrupted (reading /observables/h: "
                          "filter returned failure during read); cannot be resumed; --force starts over")
    monkeypatch.setattr(R, "run_scene", refuse)
    rc = main(["run", str(tmp_path / "s.toml"), "--engine", "nscd", "--out", str(tmp_path / "o"), "--quiet"])
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert rc == 2 and len(err) == 1 and err[0].startswith("xval: error:") and "corrupted" in err[0], err
