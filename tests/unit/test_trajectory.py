"""Trajectory format: round trip, incremental writes, interrupted files, resume truncation."""
from __future__ import annotations

import h5py
import numpy as np
import pytest

from xval.sample import make_sample
from xval.trajectory import (SCHEMA_VERSION, TrajectoryError, TrajectoryWriter, open_trajectory,
                             write_profiles)


def _frame(rng, n, nb, nt, step):
    nc = 7 + step % 3
    i = rng.integers(0, n, nc)
    j = rng.integers(0, n + nb + nt, nc)
    return dict(step=step, time=step * 1e-4, strain=step * 1e-3, stage=1,
                position=rng.random((n, 2)), velocity=rng.random((n, 2)),
                angular_velocity=rng.random(n), bottom_shift=[-1e-3 * step, 0.0],
                top_shift=[1e-3 * step, -0.01], bottom_velocity=[-0.1, 0], top_velocity=[0.1, 0.002],
                contacts=dict(i=i, j=j, force=rng.normal(size=(nc, 2)), branch=rng.normal(size=(nc, 2)),
                              active=rng.integers(0, 2, nc)))


def _write(path, scene, nframes=4, finish=True):
    sample = make_sample(scene)
    w = TrajectoryWriter.create(path, scene, sample, engine="test", versions={"xval": "0"})
    rng = np.random.default_rng(1)
    n, nb, nt = sample.n, len(sample.bottom_wall), len(sample.top_wall)
    frames = [_frame(rng, n, nb, nt, 10 * k) for k in range(nframes)]
    for fr in frames:
        w.write_frame(**fr)
        w.write_series(step=[fr["step"], fr["step"] + 5], time=[fr["time"], fr["time"] + 5e-4],
                       h=[0.2, 0.21], wall_force_top=rng.random((2, 2)))
    w.set_attrs(h0=0.2)
    if finish:
        w.finish()
    else:
        w.close()
    return sample, frames


def test_round_trip(tmp_path, make_scene):
    scene = make_scene()
    path = tmp_path / "t.h5"
    sample, frames = _write(path, scene)
    with open_trajectory(path) as t:
        assert t.complete and len(t) == 4
        assert t.engine == "test" and t.scene_hash == scene.scene_hash()
        assert t.scene() == scene
        assert t.attr("h0") == 0.2
        np.testing.assert_array_equal(t.radius[: sample.n], sample.radius)
        for k, fr in enumerate(frames):
            f = t.frame(k)
            assert f.step == fr["step"] and f.stage == 1
            np.testing.assert_array_equal(f.position, fr["position"])
            np.testing.assert_array_equal(f.velocity, fr["velocity"])
            np.testing.assert_array_equal(f.angular_velocity, fr["angular_velocity"])
            c = f.contacts
            np.testing.assert_array_equal(c["i"], fr["contacts"]["i"])
            np.testing.assert_array_equal(c["force"], fr["contacts"]["force"])
            # normal/tangential components consistent with force and branch
            b = fr["contacts"]["branch"]
            n = b / np.linalg.norm(b, axis=1)[:, None]
            np.testing.assert_allclose(c["normal_force"], np.sum(c["force"] * n, axis=1))
            t_ = np.column_stack([-n[:, 1], n[:, 0]])
            np.testing.assert_allclose(c["tangential_force"], np.sum(c["force"] * t_, axis=1))
            # wall disks moved with their walls
            nb = t.n_bottom
            np.testing.assert_allclose(f.wall_position[:nb], sample.bottom_wall + fr["bottom_shift"])
            np.testing.assert_allclose(f.wall_position[nb:], sample.top_wall + fr["top_shift"])
            assert f.h == pytest.approx(sample.height - 0.01)
        s = t.series()
        assert len(s["step"]) == 8 and s["wall_force_top"].shape == (8, 2)
    with h5py.File(path) as f:
        assert f["xval"].attrs["schema_version"] == SCHEMA_VERSION
        assert f["particles/grains/position/value"].dtype == np.float64
        assert f["particles/grains/position/value"].attrs["unit"] == "m"
    write_profiles(path, {"y": np.arange(3.0), "v_x": np.ones(3)})
    with open_trajectory(path) as t:
        np.testing.assert_array_equal(t.profiles()["y"], np.arange(3.0))


def test_interrupted_file_refused_unless_asked(tmp_path, make_scene):
    path = tmp_path / "t.h5"
    _write(path, make_scene(), finish=False)
    with pytest.raises(TrajectoryError, match="incomplete"):
        open_trajectory(path)
    with open_trajectory(path, allow_incomplete=True) as t:
        assert not t.complete and len(t) == 4
        t.frame(3)


def test_partial_frame_is_not_visible(tmp_path, make_scene):
    # a crash in the middle of a frame: datasets grown but the counter not bumped
    path = tmp_path / "t.h5"
    _write(path, make_scene(), nframes=2, finish=False)
    with h5py.File(path, "r+") as f:
        ds = f["particles/grains/position/value"]
        ds.resize(3, axis=0)
    with open_trajectory(path, allow_incomplete=True) as t:
        assert len(t) == 2 and len(t.step) == 2
        with pytest.raises(IndexError):
            t.frame(2)


def test_reopen_truncates_to_checkpoint(tmp_path, make_scene):
    path = tmp_path / "t.h5"
    scene = make_scene()
    sample, frames = _write(path, scene, nframes=4, finish=False)
    w = TrajectoryWriter.reopen(path, n_frames=2, n_series=4)
    assert w.n_frames == 2 and w.n_series == 4
    w.write_frame(**frames[3])
    w.write_series(step=[99], time=[1.0], h=[0.3], wall_force_top=[[1.0, 2.0]])
    w.finish()
    with open_trajectory(path) as t:
        assert len(t) == 3
        np.testing.assert_array_equal(t.frame(2).position, frames[3]["position"])
        np.testing.assert_array_equal(t.frame(1).position, frames[1]["position"])
        assert len(t.frame(2).contacts["i"]) == len(frames[3]["contacts"]["i"])
        s = t.series()
        assert len(s["step"]) == 5 and s["step"][-1] == 99


def test_not_a_trajectory(tmp_path):
    p = tmp_path / "x.h5"
    with h5py.File(p, "w") as f:
        f["a"] = 1
    with pytest.raises(TrajectoryError, match="not an xval trajectory"):
        open_trajectory(p)
    (tmp_path / "y.h5").write_text("garbage")
    with pytest.raises(TrajectoryError, match="cannot open"):
        open_trajectory(tmp_path / "y.h5")


def test_window_pairs_round_trip_and_resume(tmp_path, make_scene):
    # the coordination record: distinct pairs, stored i < j, None = window not observed
    scene = make_scene()
    path = tmp_path / "t.h5"
    sample = make_sample(scene)
    rng = np.random.default_rng(3)
    n, nb, nt = sample.n, len(sample.bottom_wall), len(sample.top_wall)
    w = TrajectoryWriter.create(path, scene, sample, engine="test", versions={"xval": "0"})
    w.write_frame(**_frame(rng, n, nb, nt, 0))                        # compression: no window
    w.write_frame(**_frame(rng, n, nb, nt, 10), window_pairs=([3, 1, 1, 5], [1, 3, 3, 0]))
    w.write_frame(**_frame(rng, n, nb, nt, 20), window_pairs=([], []))
    w.close()
    w = TrajectoryWriter.reopen(path, n_frames=2, n_series=0)        # drop the third frame
    w.write_frame(**_frame(rng, n, nb, nt, 30), window_pairs=([7], [n + 1]))
    w.finish()
    with open_trajectory(path) as t:
        assert t.window_strain == scene.run.z_window
        assert list(t.window_measured) == [False, True, True]
        assert t.frame(0).window_pairs is None
        i, j = t.frame(1).window_pairs
        assert list(zip(i, j)) == [(0, 5), (1, 3)]
        i, j = t.frame(2).window_pairs
        assert list(zip(i, j)) == [(7, n + 1)]
    with pytest.raises(ValueError, match="itself"):
        TrajectoryWriter.create(tmp_path / "u.h5", scene, sample, engine="test",
                                versions={}).write_frame(**_frame(rng, n, nb, nt, 0),
                                                         window_pairs=([2], [2]))


def test_an_interrupt_inside_an_attribute_update_loses_no_counter(tmp_path, make_scene, monkeypatch):
    """Ctrl-C (or ``xval sweep`` stopping a job) inside a counter's update must not
    lose the counter: h5py's ``attrs[name] = value`` deletes the old attribute and
    renames a temporary one, and an interrupt between the two left a file
    without ``n_series`` that no --resume could reopen (seen in the sweep's
    SIGINT test). Here every attribute creation is interrupted (h5py 3.16: delete,
    create, write); the writer updates existing attributes in place."""
    scene = make_scene()
    path = tmp_path / "t.h5"
    sample = make_sample(scene)
    w = TrajectoryWriter.create(path, scene, sample, engine="test", versions={"xval": "0"})
    rng = np.random.default_rng(2)
    fr = _frame(rng, sample.n, len(sample.bottom_wall), len(sample.top_wall), 10)
    w.write_frame(**fr)
    w.write_series(step=[10, 15], time=[1e-3, 1.5e-3], h=[0.2, 0.21])
    w.set_attrs(h0=0.1)

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(h5py.h5a, "create", interrupted)
    for write in (lambda: w.write_series(step=[20], time=[2e-3], h=[0.22]),
                  lambda: w.write_frame(**{**fr, "step": 20}), lambda: w.set_attrs(h0=0.2),
                  w.finish):
        try:
            write()
        except KeyboardInterrupt:
            pass
    monkeypatch.undo()
    w.close()
    with h5py.File(path, "r") as f:
        assert {"n_frames", "n_series", "complete", "h0"} <= set(f["xval"].attrs)
    with open_trajectory(path) as t:
        assert len(t) == 2 and t.complete and t.attr("h0") == 0.2
        assert list(t.series()["step"]) == [10, 15, 20]
    TrajectoryWriter.reopen(path, 1, 2).close()        # a resume from the first checkpoint
