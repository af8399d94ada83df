"""The coordination measured alike: z_window from /window_contacts, counted like z from contacts."""
from __future__ import annotations

import math

import h5py
import numpy as np
import pytest

from compare.analysis import _window_coordination, summarize
from compare.observables import central_band
from compare.synthetic import write_square_shear_trajectory
from xval.trajectory import open_trajectory
from tests.unit.test_compare_analysis import SETS, _result

N_COL, N_ROW = 10, 6


def test_window_pairs_are_counted_with_recursive_rattler_removal():
    # grains 0-5, wall disks 6, 7: a triangle 0-1-2; a chain 0-3-5 (5, then 3, are rattlers);
    # grain 4 held by two wall disks (walls are never removed)
    i = np.array([0, 1, 2, 3, 5, 4, 4])
    j = np.array([1, 2, 0, 0, 3, 6, 7])
    band = np.ones(6, bool)
    z_raw, z, rf = _window_coordination((i, j), 6, band)
    assert z_raw == pytest.approx(12 / 6) and z == pytest.approx(2.0) and rf == pytest.approx(2 / 6)
    # the region: only grains 0 and 3 in it
    z_raw, z, rf = _window_coordination((i, j), 6, np.array([1, 0, 0, 1, 0, 0], bool))
    assert z_raw == pytest.approx(2.5) and z == pytest.approx(2.0) and rf == pytest.approx(0.5)
    assert all(math.isnan(x) for x in _window_coordination(None, 6, band))


def _diagonals(k, contacts):
    """The frame's contacts plus each grain's upper-right diagonal neighbour (periodic in x)."""
    i, j = list(contacts["i"]), list(contacts["j"])
    for r in range(N_ROW - 1):
        for c in range(N_COL):
            i.append(r * N_COL + c)
            j.append((r + 1) * N_COL + (c + 1) % N_COL)
    return np.array(i), np.array(j)


def test_summary_z_window_from_the_record(tmp_path, make_scene):
    scene = make_scene(*SETS, "run.steady_from=0.05")
    path = tmp_path / "trajectory.h5"
    # every 5th shear frame without a record (as after a restart inside the window)
    truth = write_square_shear_trajectory(path, scene, n_col=N_COL, n_row=N_ROW, n_frames=24, seed=1,
                                          window_pairs=lambda k, c: None if k % 5 == 0 else _diagonals(k, c))
    s = summarize(path, scene, _result(truth["h"]), engine="synthetic")
    # the square lattice's grains have 4 contacts; the window adds the two diagonals of every
    # grain with a row above and below it
    y = np.repeat(np.arange(N_ROW), N_COL)
    with h5py.File(path) as f:
        pos = f["particles/grains/position/value"][1]
    with open_trajectory(path) as t:
        fr = t.frame(1)
        y_b = float(t.wall_reference[0, 1] + fr.bottom_shift[1])
    y0, y1 = central_band(y_b, y_b + fr.h, scene.d, 2.0)
    band = (pos[:, 1] >= y0) & (pos[:, 1] < y1)
    want = np.mean(4 + (y[band] > 0) + (y[band] < N_ROW - 1))
    assert s["z"] == pytest.approx(4.0)
    assert s["z_window"] == pytest.approx(want) and s["z_window_raw"] == pytest.approx(want)
    assert want > 5.5  # the diagonals count
    assert s["rattler_fraction_window"] == 0.0
    assert s["z_window_frames"] == s["n_frames_used"] - sum(
        1 for k in range(24) if k % 5 == 0 and k * 0.01 >= s["steady_from"] - 1e-12)
    assert s["z_window_status"].startswith("ok (") and s["z_window_strain"] == scene.run.z_window
    assert s["z_window_err"] == pytest.approx(0.0, abs=1e-12) and "z_window_neff" in s
    with open_trajectory(path) as t:
        pr = t.profiles()
    zw = pr["frame_z_window"]
    assert np.isnan(zw[::5]).all() and np.allclose(zw[1::5], want)


def test_runs_without_the_record_read_nan_with_a_reason(tmp_path, make_scene):
    scene = make_scene(*SETS, "run.steady_from=0.05")
    path = tmp_path / "trajectory.h5"
    truth = write_square_shear_trajectory(path, scene, n_col=N_COL, n_row=N_ROW, n_frames=12, seed=2)
    s = summarize(path, scene, _result(truth["h"]), engine="synthetic")
    assert math.isnan(s["z_window"]) and math.isnan(s["z_window_err"])
    assert "did not fill" in s["z_window_status"] and s["z_window_frames"] == 0
    with h5py.File(path, "r+") as f:  # a file written before the record existed
        del f["window_contacts"]
        del f["frames/window_measured"]
    s = summarize(path, scene, _result(truth["h"]), engine="synthetic")
    assert math.isnan(s["z_window"]) and "before /window_contacts" in s["z_window_status"]
    assert math.isnan(s["z_window_strain"])
