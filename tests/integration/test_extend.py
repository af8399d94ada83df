"""Extending a finished run to a longer strain (``xval run ... --resume --set
run.strain=S``, :func:`xval.extend.extend_run`): the extended run is a run asked
that long from the start, bit for bit (NSCD, LAMMPS), or statistically the same
run and said so (LIGGGHTS); bad extensions exit 2 with one line."""
from __future__ import annotations

import json
import math
from pathlib import Path

import h5py
import numpy as np
import pytest

import nscd.simulation as sim
from xval.cli import main
from xval.engine_api import RunOptions
from xval.extend import EXTENSION_FILE, SUMMARY_BEFORE, extend_run
from xval.scene import load_scene
from xval.trajectory import open_trajectory

from ..conftest import INPUTS


def _untimed(obj):
    """``obj`` without the keys that hold wall times, versions or the extension record."""
    if isinstance(obj, dict):
        return {k: _untimed(v) for k, v in obj.items()
                if "time" not in k and k not in ("version", "versions", "extended_from_strain",
                                                 "extension", "compression")}
    if isinstance(obj, list):
        return [_untimed(v) for v in obj]
    if isinstance(obj, float) and math.isnan(obj):
        return "nan"
    return obj


def assert_same_trajectory(a: Path, b: Path) -> int:
    """Every dataset of two trajectories equal bit for bit (the sample and the
    profiles compare writes aside), and the headers' scene; returns the count."""
    with h5py.File(a) as fa, h5py.File(b) as fb:
        names = []
        fb.visit(lambda n: names.append(n) if isinstance(fb[n], h5py.Dataset) else None)
        for n in names:
            if n.startswith(("sample", "profiles")):
                continue
            x, y = fa[n][()], fb[n][()]
            assert x.shape == y.shape, (n, x.shape, y.shape)
            assert np.array_equal(x, y, equal_nan=True), n
        for k in ("scene_hash", "engine_hash", "scene_toml", "complete", "n_frames", "n_series"):
            assert fa["xval"].attrs[k] == fb["xval"].attrs[k], k
        return len(names)


def assert_same_summary(a: Path, b: Path) -> dict:
    sa, sb = (json.loads((d / "summary.json").read_text()) for d in (a, b))
    assert _untimed(sa) == _untimed(sb)
    return sa


# --------------------------------------------------------------------------
# NSCD
# --------------------------------------------------------------------------

def _nscd_scene_file(tmp: Path) -> Path:
    """default_quick (100 disks) with windows longer than the frame interval, so
    that the window records a run holds at its end matter to the next frames."""
    s = load_scene(INPUTS / "default_quick.toml",
                   ["run.strain=0.1", "run.output_every=0.02", "nscd.checkpoint_every=0.05",
                    "run.z_window=0.03", "run.z_window_every=1"])
    p = tmp / "quick.toml"
    p.write_text(s.to_toml())
    return p


def _run(scene: Path, out: Path, *args: str, engine: str = "nscd") -> int:
    return main(["run", str(scene), "--engine", engine, "--out", str(out), "--quiet", *args])


@pytest.fixture(scope="module")
def nscd_runs(tmp_path_factory):
    """A run to strain 0.1, extended to 0.15 (off the frame grid) and then to 0.2;
    a run straight to 0.2."""
    tmp = tmp_path_factory.mktemp("extend_nscd")
    scene = _nscd_scene_file(tmp)
    ext, ref = tmp / "ext", tmp / "ref"
    assert _run(scene, ext) == 0
    assert _run(scene, ext, "--resume", "--set", "run.strain=0.15") == 0
    assert _run(scene, ext, "--resume", "--set", "run.strain=0.2") == 0
    assert _run(scene, ref, "--set", "run.strain=0.2") == 0
    return scene, ext, ref


def test_nscd_extension_is_a_straight_run_bit_for_bit(nscd_runs):
    scene, ext, ref = nscd_runs
    assert assert_same_trajectory(ext / "trajectory.h5", ref / "trajectory.h5") > 50
    s = assert_same_summary(ext, ref)
    assert s["extended_from_strain"] == [0.1, 0.15]
    assert s["extension"]["exact"] is True
    assert s["strain"] >= 0.2
    # the windows reaching back past each earlier end were recorded whole
    with open_trajectory(ext / "trajectory.h5") as t:
        shear = t.stage == 1                     # windows of 0.03 from strain 0.04 on
        assert t.window_measured[shear & (t.strain > 0.035)].all()
        assert t.scene().run.strain == 0.2
    assert load_scene(ext / "scene.toml").run.strain == 0.2
    before = json.loads((ext / SUMMARY_BEFORE).read_text())
    assert before["strain"] < 0.2 and "extended_from_strain" in before   # the 0.15 summary
    assert json.loads((ext / EXTENSION_FILE).read_text())["to_strain"] == 0.2


def test_extension_refusals_are_one_line_and_touch_nothing(nscd_runs, tmp_path, capsys):
    scene, ext, _ = nscd_runs
    summary = (ext / "summary.json").read_bytes()
    cases = [(["--set", "run.strain=0.2"], "already complete at strain 0.2"),
             (["--set", "run.strain=0.1"], "already complete at strain 0.2"),
             (["--set", "run.strain=0.3", "--set", "particles.friction=0.5"], "particles.friction"),
             (["--set", "run.strain=0.3", "--set", "nscd.tolerance=1e-4"], "nscd.tolerance"),
             (["--set", "run.strain=0.3", "--set", "run.output_every=0.01"], "run.output_every")]
    for extra, words in cases:
        capsys.readouterr()
        assert _run(scene, ext, "--resume", *extra) == 2, extra
        err = capsys.readouterr().err.strip()
        assert "\n" not in err and words in err, (extra, err)
    capsys.readouterr()
    assert _run(scene, ext, "--resume", "--set", "run.strain=0.3", engine="lammps") == 2
    assert "holds a run of engine nscd" in capsys.readouterr().err
    assert (ext / "summary.json").read_bytes() == summary
    from xval.scene import SceneError
    with pytest.raises(SceneError, match="already complete"):
        extend_run(ext, 0.2)


def test_interrupted_extension_finishes_on_a_second_resume(nscd_runs, tmp_path, monkeypatch, capsys):
    """extend_run interrupted after its first checkpoint leaves no summary.json (the
    old one moved aside) and an incomplete trajectory; the same --resume command
    finishes it, equal to the straight run; a --resume at the old strain is refused."""
    scene, _, ref = nscd_runs
    out = tmp_path / "run"
    assert _run(scene, out) == 0
    monkeypatch.setattr(sim, "_INTERRUPT_AFTER_CHECKPOINTS", 1)
    with pytest.raises(KeyboardInterrupt):
        extend_run(out, 0.2)
    monkeypatch.setattr(sim, "_INTERRUPT_AFTER_CHECKPOINTS", None)
    assert not (out / "summary.json").exists() and (out / SUMMARY_BEFORE).exists()
    with open_trajectory(out / "trajectory.h5", allow_incomplete=True) as t:
        assert not t.f["xval"].attrs["complete"] and 0.1 < t.strain[-1] < 0.2
    capsys.readouterr()
    assert _run(scene, out, "--resume") == 2          # the scene file says 0.1
    err = capsys.readouterr().err
    assert "goes to strain 0.2" in err
    assert _run(scene, out, "--resume", "--set", "run.strain=0.2") == 0
    assert_same_trajectory(out / "trajectory.h5", ref / "trajectory.h5")
    s = assert_same_summary(out, ref)
    assert s["extended_from_strain"] == [0.1]


def test_a_run_that_ends_off_the_grid_drops_its_end_frame_when_extended(tmp_path):
    """The engine alone: a finished run at strain 0.11 (its end frame off the 0.02
    grid) resumed with run.strain 0.14 has the frames of a run to 0.14."""
    base = _nscd_scene_file(tmp_path)
    a, b = tmp_path / "a", tmp_path / "b"
    s1, s2 = load_scene(base, ["run.strain=0.11"]), load_scene(base, ["run.strain=0.14"])
    sim.run(s1, a, RunOptions(quiet=True))
    with open_trajectory(a / "trajectory.h5") as t:
        assert t.strain[-1] < 0.12 and t.strain[-2] > 0.099
    ra = sim.run(s2, a, RunOptions(quiet=True, resume=True))
    rb = sim.run(s2, b, RunOptions(quiet=True))
    assert _untimed(ra.to_dict()) == _untimed(rb.to_dict())
    with h5py.File(a / "trajectory.h5") as fa, h5py.File(b / "trajectory.h5") as fb:
        for n in ("frames/strain", "frames/window_measured", "window_contacts/i",
                  "particles/grains/position/value", "observables/stress_contact",
                  "solver_steps/sweeps"):
            assert np.array_equal(fa[n][()], fb[n][()]), n


# --------------------------------------------------------------------------
# LAMMPS and LIGGGHTS
# --------------------------------------------------------------------------

def _md_scene_file(tmp: Path) -> Path:
    from .test_lammps_pipeline import TINY
    p = tmp / "tiny.toml"
    p.write_text(TINY.replace("strain = 1.0", "strain = 0.1"))
    return p


def _md_available(name: str) -> bool:
    from xval.engines import engine_module
    mod = engine_module(name)
    return mod is not None and mod.available()


@pytest.mark.needs_lammps
def test_lammps_extension_is_a_straight_run_bit_for_bit(tmp_path):
    """40 disks, strain 0.1 extended to 0.2 (on the 0.05 frame grid) against a run
    straight to 0.2: every dataset and the summary equal; the final checkpoint
    (restart file, checkpoint.json, the open window's samples) kept in the run."""
    if not _md_available("lammps"):
        pytest.skip("PyPI lammps (with mpich) not importable")
    from xval.runner import run_scene
    scene = _md_scene_file(tmp_path)
    ext, ref = tmp_path / "ext", tmp_path / "ref"
    # windows longer than the frame interval: the one open at the run's end is kept
    # and carried on; both fresh runs share one stored compression (half the time)
    win = ["--set", "run.z_window=0.08"]
    opts = RunOptions(quiet=True, compression_cache=str(tmp_path / "store"))
    run_scene(load_scene(scene, ["run.z_window=0.08"]), "lammps", ext, opts)
    kept = sorted(p.name for p in (ext / "final_checkpoint").iterdir())
    assert "checkpoint.json" in kept and any(k.startswith("restart_") for k in kept)
    assert any(k.startswith("checkpoint_window_") for k in kept)
    assert _run(scene, ext, "--resume", "--set", "run.strain=0.2", *win, engine="lammps") == 0
    run_scene(load_scene(scene, ["run.z_window=0.08", "run.strain=0.2"]), "lammps", ref, opts)
    assert_same_trajectory(ext / "trajectory.h5", ref / "trajectory.h5")
    s = assert_same_summary(ext, ref)
    assert s["extended_from_strain"] == [0.1] and s["extension"]["exact"] is True


@pytest.mark.slow
@pytest.mark.needs_liggghts
def test_liggghts_extension_continues_and_says_it_is_not_bitwise(tmp_path):
    """LIGGGHTS resumes from its last checkpoint (read_restart reorders the atoms:
    not bitwise): the extended run has a straight run's frames and series steps,
    continuous, and summary.json says the extension is not exact."""
    if not _md_available("liggghts"):
        pytest.skip("LIGGGHTS not available")
    from .test_liggghts_run import _tiny
    scene = tmp_path / "tiny.toml"
    scene.write_text(_tiny("run.strain=0.2", "run.output_every=0.05").to_toml())
    ext, ref = tmp_path / "ext", tmp_path / "ref"
    assert _run(scene, ext, engine="liggghts") == 0
    assert (ext / "final_checkpoint" / "checkpoint.json").exists()
    assert _run(scene, ext, "--resume", "--set", "run.strain=0.4", engine="liggghts") == 0
    assert _run(scene, ref, "--set", "run.strain=0.4", engine="liggghts") == 0
    s = json.loads((ext / "summary.json").read_text())
    assert s["extended_from_strain"] == [0.2] and s["extension"]["exact"] is False
    assert "LIGGGHTS" in s["extension"]["how"]
    with open_trajectory(ext / "trajectory.h5") as a, open_trajectory(ref / "trajectory.h5") as b:
        assert a.n_frames == b.n_frames
        sa, sb = a.series(), b.series()
        assert np.array_equal(sa["step"], sb["step"])
        assert np.all(np.diff(sa["step"]) == a.scene().run.series_every)
        assert abs(sa["stress_contact"][sa["stage"] == 1, 1].mean()
                   / sb["stress_contact"][sb["stage"] == 1, 1].mean() - 1) < 0.05
