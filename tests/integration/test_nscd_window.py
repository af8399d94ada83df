"""NSCD's window pairs (/window_contacts, the coordination measured alike):
every distinct pair whose contact had r_n > 0 (the frames' ``active``) at some
step with strain in (s_f - run.z_window, s_f], recorded by the kernel.

One scene with z_window (0.008) longer than output_every (0.005), so windows
overlap and the first frames' windows start before the shear stage; a checkpoint
(0.0135) inside the windows of the frames at 0.015 and 0.02.
"""
import h5py
import numpy as np
import pytest

from compare import observables as obs
from nscd import simulation as sim
from nscd.kernels import layout as K
from tests.conftest import INPUTS
from xval.engine_api import RunOptions
from xval.scene import load_scene
from xval.trajectory import open_trajectory

Z_WINDOW = 0.008
OUT_EVERY = 0.005
CKPT = 0.0135


def _scene(every=1):
    return load_scene(INPUTS / "default_quick.toml",
                      ["particles.n=60", "geometry.height=10", "run.strain=0.03",
                       f"run.output_every={OUT_EVERY}", f"run.z_window={Z_WINDOW}",
                       f"run.z_window_every={every}", f"nscd.checkpoint_every={CKPT}"])


def _pairs(i, j):
    lo, hi = np.minimum(i, j), np.maximum(i, j)
    return set(zip(lo.tolist(), hi.tolist()))


@pytest.fixture(scope="module")
def stepwise_run(tmp_path_factory):
    """The run with one shear step per kernel call, the active pairs of every
    shear step recorded in Python from the system's contacts (independently of the
    kernel's window records)."""
    out = tmp_path_factory.mktemp("nscd_window")
    steps = []
    real = sim.solver.advance

    def one_step(s, nsteps, stage=K.STAGE_PLAIN, **kw):
        if stage != K.STAGE_SHEAR:
            return real(s, nsteps, stage=stage, **kw)
        res = real(s, 1, stage=stage, **kw)
        c = s.contacts(active_only=True)
        steps.append((s.strain, _pairs(c["i"], c["j"])))
        return res

    mp = pytest.MonkeyPatch()
    mp.setattr(sim.solver, "advance", one_step)
    try:
        sim.run(_scene(), out, RunOptions(quiet=True))
    finally:
        mp.undo()
    return out, steps


def _frames(out):
    with open_trajectory(out / "trajectory.h5") as t:
        return [t.frame(k) for k in range(t.n_frames)], t.n_grains


def test_window_pairs_are_the_union_of_the_steps_active_pairs(stepwise_run):
    out, steps = stepwise_run
    frames, n = _frames(out)
    assert len(frames) == 7
    measured = 0
    for f in frames:
        s_f = f.strain
        if s_f - Z_WINDOW < -1e-12:  # the window starts before the shear stage
            assert f.window_pairs is None, s_f
            continue
        measured += 1
        union = set().union(*[p for e, p in steps if s_f - Z_WINDOW < e <= s_f])
        got = _pairs(*f.window_pairs)
        assert got == union, s_f
        assert len(got) == len(f.window_pairs[0])  # distinct
        # the frame's own force-carrying contacts are among them
        a = f.contacts["active"].astype(bool)
        assert _pairs(f.contacts["i"][a], f.contacts["j"][a]) <= got
        # and the window holds pairs that the frame does not (contacts open and close)
        assert len(got) > a.sum()
        # coordination from the window pairs, counted as z_raw is, is at least z_raw
        zw = obs.coordination(*f.window_pairs, np.ones(len(got), bool), n).mean()
        zr = obs.coordination(f.contacts["i"], f.contacts["j"], a, n).mean()
        assert zw >= zr
    assert measured == 5  # 0.01 ... 0.03


def test_resume_gives_the_same_record_also_across_the_resume(stepwise_run, tmp_path,
                                                             monkeypatch):
    """Interrupted after the checkpoint at CKPT and resumed, with run.z_window_every = 2:
    the frames k = 2, 4, 6 have the reference run's records (every frame recorded),
    also the one whose window holds the resume (the checkpoint carries the window
    records), the odd ones none."""
    ref, _ = stepwise_run
    out = tmp_path / "run"
    monkeypatch.setattr(sim, "_INTERRUPT_AFTER_CHECKPOINTS", 2)  # after compression, after CKPT
    with pytest.raises(KeyboardInterrupt):
        sim.run(_scene(every=2), out, RunOptions(quiet=True))
    monkeypatch.setattr(sim, "_INTERRUPT_AFTER_CHECKPOINTS", None)
    sim.run(_scene(every=2), out, RunOptions(resume=True, quiet=True))
    fa, _ = _frames(out)
    fb, _ = _frames(ref)
    assert len(fa) == len(fb)
    for k, (a, b) in enumerate(zip(fa, fb)):
        assert a.step == b.step
        if k % 2 == 1:  # not a recorded frame
            assert a.window_pairs is None, a.strain
        elif a.strain - Z_WINDOW < CKPT and a.strain > CKPT:  # the resume lies in the window
            assert a.window_pairs is not None and b.window_pairs is not None, a.strain
            assert np.array_equal(a.window_pairs[0], b.window_pairs[0]), a.strain
        elif b.window_pairs is None:
            assert a.window_pairs is None
        else:
            assert np.array_equal(a.window_pairs[0], b.window_pairs[0]), a.strain
            assert np.array_equal(a.window_pairs[1], b.window_pairs[1]), a.strain
    # recorded: 0.01 (before the interruption), 0.02 (its window holds the resume), 0.03
    assert [f.window_pairs is not None for f in fa] == [False, False, True, False, True,
                                                        False, True]
    # the rest of the trajectory is bitwise the uninterrupted one
    with h5py.File(out / "trajectory.h5") as ha, h5py.File(ref / "trajectory.h5") as hb:
        for n in ("particles/grains/position/value", "contacts/force", "observables/h"):
            assert np.array_equal(ha[n][()], hb[n][()]), n
