"""Slow: the same scene on 1 and on 2 MPI ranks gives the same mu, phi and z.

The two runs are not bitwise equal (the domain decomposition changes the
summation order, and the flow is chaotic), so they are compared as two
independent samples of the same steady state: equivalent when
|a - b| <= 3 sqrt(err_a^2 + err_b^2) (block-averaging standard errors from
the shared compare code), and the test has power only if those errors are
small (mu_err <= 0.03, phi_err <= 0.01, z_err <= 0.15 each).
"""
from __future__ import annotations

import json
import math

import pytest

from md_reference import lammps as L

pytestmark = [pytest.mark.needs_lammps, pytest.mark.slow,
              pytest.mark.skipif(not L.available(), reason="PyPI lammps (with mpich) not importable")]

SCENE = """
[scene]
name = "mpi-equivalence"
seed = 5
[particles]
n = 60
d_min = 0.010
d_max = 0.020
[walls]
roughness_ratio = 0.5
spacing_factor = 1.7
bottom = "counter"
[geometry]
length = 10
height = 14
[compression]
max_wall_speed = 0.5
settle_tolerance = 1e-2
max_time = 0.5
[loading]
pressure = 10000.0
inertial_number = 0.05
[run]
strain = 8.0
output_every = 0.05
steady_from = 1.0
[md]
stiffness = 1e4
restitution = 0.1
"""

POWER = {"mu": 0.03, "phi": 0.01, "z": 0.15}


def test_two_ranks_give_the_same_rheology(tmp_path):
    from xval.cli import main
    (tmp_path / "s.toml").write_text(SCENE)
    summaries = {}
    for ranks in (1, 2):
        out = tmp_path / f"r{ranks}"
        assert main(["run", str(tmp_path / "s.toml"), "--engine", "lammps", "--out", str(out),
                     "--mpi", str(ranks), "--quiet"]) == 0
        summaries[ranks] = json.loads((out / "summary.json").read_text())
    assert summaries[2]["solver"]["mpi_ranks"] == 2
    a, b = summaries[1], summaries[2]
    for key, max_err in POWER.items():
        ea, eb = a[f"{key}_err"], b[f"{key}_err"]
        assert ea is not None and eb is not None and math.isfinite(ea) and math.isfinite(eb)
        assert ea <= max_err and eb <= max_err, f"{key}: errors {ea}, {eb} too large for power"
        margin = 3.0 * math.hypot(ea, eb)
        assert abs(a[key] - b[key]) <= margin, f"{key}: {a[key]} vs {b[key]} (margin {margin})"


def test_two_ranks_frames_carry_the_step_forces(tmp_path):
    """On 2 ranks the frames' pair forces are the step's own too (inter-rank pairs:
    ghosts at the half-step velocities, owned atoms set back to them for the
    dump): contact stress = series at the same step to 1e-9 sigma_yy on every
    component; the overlaps come from the ranks' pair lists (write_dump path),
    and the window record from both ranks' pair samples."""
    from tests.integration.test_lammps_pipeline import (TINY, assert_overlaps_match_frames,
                                                        frame_vs_series)
    from xval.engine_api import RunOptions
    from xval.scene import scene_from_toml
    from xval.trajectory import open_trajectory
    import numpy as np
    s = scene_from_toml(TINY, ["run.strain=0.3"])
    res = L.run(s, tmp_path / "mpi", RunOptions(quiet=True, mpi=2))
    assert res.solver["mpi_ranks"] == 2
    from tests.integration.test_lammps_pipeline import assert_window_record
    with open_trajectory(tmp_path / "mpi" / "trajectory.h5") as t:
        d = frame_vs_series(t, t.series())
        # the window record merges both ranks' pair samples: valid, and most grains
        # have a window pair (1 rank, strain 1: 33-39 of 40 per frame; one rank's
        # pairs alone would leave the grains of the other rank's domain out)
        assert_window_record(t, s)
        for k in np.nonzero(t.window_measured)[0]:
            i, j = t.frame(int(k)).window_pairs
            seen = np.unique(np.concatenate([i[i < t.n_grains], j[j < t.n_grains]]))
            assert len(seen) >= 0.75 * t.n_grains, (k, len(seen))
    syy = np.abs(d[:, 4]).mean()
    assert len(d) >= 4 and np.all(np.abs(d[:, :3]) < 1e-9 * syy)
    assert_overlaps_match_frames(tmp_path / "mpi" / "trajectory.h5", res.mean_overlap)
