"""compare.universe: an xval trajectory opened in MDAnalysis (MemoryReader Universe).

Two trajectories: a synthetic one written with the trajectory writer (exact
checks of every array, frame by frame) and a tiny real NSCD run, on which
MDAnalysis analyses (InterRDF, EinsteinMSD, capped_distance) run and are
checked against the physics and the stored contacts.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

mda = pytest.importorskip("MDAnalysis")

from MDAnalysis.analysis.msd import EinsteinMSD  # noqa: E402
from MDAnalysis.analysis.rdf import InterRDF  # noqa: E402
from MDAnalysis.lib.distances import calc_bonds, self_capped_distance  # noqa: E402

from compare.universe import Z_EXTENT, to_universe  # noqa: E402
from xval.sample import make_sample  # noqa: E402
from xval.trajectory import TrajectoryWriter, open_trajectory  # noqa: E402

F32 = np.float32


def _frame(rng, n, nb, nt, k, stage):
    nc = 9 + k % 3
    return dict(step=100 * k, time=0.01 * k + 1e-3 * k * k, strain=0.02 * k, stage=stage,
                position=rng.random((n, 2)), velocity=rng.normal(size=(n, 2)),
                angular_velocity=rng.normal(size=n), bottom_shift=[-1e-3 * k, 2e-4 * k],
                top_shift=[1e-3 * k, -0.01 + 1e-4 * k], bottom_velocity=[-0.1, 0.0],
                top_velocity=[0.1, 0.002 * k],
                contacts=dict(i=rng.integers(0, n, nc), j=rng.integers(0, n + nb + nt, nc),
                              force=rng.normal(size=(nc, 2)), branch=rng.normal(size=(nc, 2)),
                              active=rng.integers(0, 2, nc)))


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    from xval.scene import scene_from_toml
    from ..conftest import BASE_SCENE
    scene = scene_from_toml(BASE_SCENE, ["particles.n=24", "walls.top_mass=3.0"])
    sample = make_sample(scene)
    path = tmp_path_factory.mktemp("mda") / "trajectory.h5"
    w = TrajectoryWriter.create(path, scene, sample, engine="test", versions={"xval": "0"})
    rng = np.random.default_rng(7)
    n, nb, nt = sample.n, len(sample.bottom_wall), len(sample.top_wall)
    frames = [_frame(rng, n, nb, nt, k, 0 if k < 2 else 1) for k in range(6)]
    for fr in frames:
        w.write_frame(**fr)
    w.finish()
    return scene, sample, path, frames


def test_universe_holds_every_frame_of_the_record(synthetic):
    scene, sample, path, frames = synthetic
    n, nb, nt = sample.n, len(sample.bottom_wall), len(sample.top_wall)
    u = to_universe(path)
    shear = [fr for fr in frames if fr["stage"] == 1]
    assert u.atoms.n_atoms == n + nb + nt and u.trajectory.n_frames == len(shear)
    # topology: segments per body kind, one residue per rigid body, body indices as ids
    assert list(u.segments.segids) == ["grain", "bottom", "top"]
    g, b, t = (u.select_atoms(f"segid {s}") for s in ("grain", "bottom", "top"))
    assert (g.n_atoms, b.n_atoms, t.n_atoms) == (n, nb, nt)
    assert len(u.residues) == n + 2 and b.n_residues == 1 and t.n_residues == 1
    assert u.atoms.ids.tolist() == list(range(n + nb + nt))
    np.testing.assert_array_equal(g.radii, sample.radius)
    np.testing.assert_array_equal(b.radii, sample.wall_radius)
    np.testing.assert_allclose(g.masses, scene.particles.density * math.pi * sample.radius ** 2,
                               rtol=1e-15)
    assert t.masses.sum() == pytest.approx(scene.top_mass, rel=1e-12)
    np.testing.assert_allclose(b.masses, scene.particles.density * math.pi * sample.wall_radius ** 2,
                               rtol=1e-15)
    wall_ref = np.vstack([sample.bottom_wall, sample.top_wall])
    y_all = []
    for ts, fr in zip(u.trajectory, shear):
        # positions, velocities: the float32 rounding of the record, bit for bit; z = 0
        wall = wall_ref + np.vstack([np.repeat([fr["bottom_shift"]], nb, 0),
                                     np.repeat([fr["top_shift"]], nt, 0)])
        p = np.vstack([fr["position"], wall])
        np.testing.assert_array_equal(ts.positions[:, :2], p.astype(F32))
        assert not ts.positions[:, 2].any()
        v = np.vstack([fr["velocity"], np.repeat([fr["bottom_velocity"]], nb, 0),
                       np.repeat([fr["top_velocity"]], nt, 0)])
        np.testing.assert_array_equal(ts.velocities[:, :2], v.astype(F32))
        assert not ts.velocities[:, 2].any()
        # forces: net contact force on each body (f on i, -f on j), by a plain loop
        c = fr["contacts"]
        F = np.zeros((n + nb + nt, 2))
        for i, j, f in zip(c["i"], c["j"], c["force"]):
            F[i] += f
            F[j] -= f
        np.testing.assert_allclose(ts.forces[:, :2], F, rtol=1e-6, atol=1e-6)
        # each frame's own time (not frame * dt) and xval data
        assert ts.time == fr["time"] and ts.data["strain"] == fr["strain"]
        assert ts.data["step"] == fr["step"] and ts.data["stage"] == 1
        np.testing.assert_array_equal(ts.data["angular_velocity"][:n], fr["angular_velocity"])
        assert ts.data["h"] == pytest.approx(sample.height + fr["top_shift"][1] - fr["bottom_shift"][1])
        y_all.append(np.concatenate([p[:, 1] - u.atoms.radii, p[:, 1] + u.atoms.radii]))
        # box: periodic L in x; y twice the extent of every body; z the metre of thickness
        assert ts.dimensions[0] == F32(sample.length)
        assert ts.dimensions[2] == F32(Z_EXTENT) and np.all(ts.dimensions[3:] == 90.0)
    extent = np.ptp(np.concatenate(y_all))
    assert u.dimensions[1] == pytest.approx(2.0 * extent, rel=1e-6)
    # a copy of the reader keeps the per-frame data
    u2 = u.copy()
    u2.trajectory[-1]
    assert u2.trajectory.ts.time == shear[-1]["time"]


def test_universe_stages_and_grains_only(synthetic):
    scene, sample, path, frames = synthetic
    uc = to_universe(path, stage="compression", include_walls=False)
    comp = [fr for fr in frames if fr["stage"] == 0]
    assert uc.atoms.n_atoms == sample.n and list(uc.segments.segids) == ["grain"]
    assert uc.trajectory.n_frames == len(comp)
    for ts, fr in zip(uc.trajectory, comp):
        np.testing.assert_array_equal(ts.positions[:, :2], fr["position"].astype(F32))
        assert ts.data["stage"] == 0
    ua = to_universe(path, stage="all")
    assert ua.trajectory.n_frames == len(frames)
    assert [ts.data["step"] for ts in ua.trajectory] == [fr["step"] for fr in frames]
    with pytest.raises(ValueError, match="stage"):
        to_universe(path, stage="steady")


def test_universe_refuses_a_file_without_frames_of_the_stage(tmp_path, make_scene):
    scene = make_scene("particles.n=24")
    sample = make_sample(scene)
    path = tmp_path / "t.h5"
    w = TrajectoryWriter.create(path, scene, sample, engine="test", versions={"xval": "0"})
    rng = np.random.default_rng(1)
    w.write_frame(**_frame(rng, sample.n, len(sample.bottom_wall), len(sample.top_wall), 0, 0))
    w.finish()
    with pytest.raises(ValueError, match="no frame of stage 'shear'"):
        to_universe(path)


# --------------------------------------------------------------------------
# a tiny real NSCD run analysed with MDAnalysis
# --------------------------------------------------------------------------

@pytest.fixture(scope="module")
def nscd_run(tmp_path_factory):
    import nscd.simulation as sim
    from xval.engine_api import RunOptions
    from xval.scene import scene_from_toml
    from ..conftest import BASE_SCENE
    scene = scene_from_toml(BASE_SCENE, ["particles.n=40", "run.strain=0.05",
                                         "run.output_every=0.01"])
    out = tmp_path_factory.mktemp("mda_nscd")
    result = sim.run(scene, out, RunOptions(quiet=True))
    return scene, out / "trajectory.h5", result


def _pairs_min_image(p, L):
    """Every grain pair's distance, minimum image in x only (y not periodic)."""
    d = p[:, None, :] - p[None, :, :]
    d[..., 0] -= L * np.round(d[..., 0] / L)
    iu = np.triu_indices(len(p), 1)
    return np.hypot(d[..., 0], d[..., 1])[iu], iu


def test_mdanalysis_rdf_of_an_nscd_run(nscd_run):
    scene, path, result = nscd_run
    u = to_universe(path)
    g = u.select_atoms("segid grain")
    d_min, d_max = scene.particles.d_min, scene.particles.d_max
    r_max = 3.0 * d_max
    rdf = InterRDF(g, g, nbins=150, range=(0.0, r_max), exclusion_block=(1, 1)).run()
    count, edges = rdf.results.count, rdf.results.edges
    # the raw pair counts are exactly the minimum-image (x only) pair histogram of the record:
    # MDAnalysis sees the periodic x and no y image through the box chosen
    own = np.zeros(len(count))
    with open_trajectory(path) as t:
        L = t.length
        for fr in t.frames(stage=1):
            r, _ = _pairs_min_image(fr.position, L)
            own += 2 * np.histogram(r, bins=edges)[0]
    np.testing.assert_array_equal(count, own)
    # physics: no weight inside the smallest contact distance beyond the engine's overlap
    ov = result.max_overlap * scene.d          # EngineResult.max_overlap is in units of d
    assert 0.0 < ov < 0.1 * d_min
    assert count[edges[1:] <= d_min - ov].sum() == 0
    # ... while the first shell (contacts) is populated: weight right above d_min
    assert count[(edges[:-1] >= d_min - ov) & (edges[1:] <= d_max + 1e-3)].sum() > 0
    # pairwise: no two grains closer than r_i + r_j minus that overlap (float32 positions)
    for ts in u.trajectory:
        pairs, dist = self_capped_distance(g.positions, d_max * 1.05, box=ts.dimensions)
        gap = dist - g.radii[pairs[:, 0]] - g.radii[pairs[:, 1]]
        assert gap.min() >= -ov - 1e-6


def test_mdanalysis_contacts_and_msd_of_an_nscd_run(nscd_run):
    scene, path, result = nscd_run
    u = to_universe(path)
    g = u.select_atoms("segid grain")
    N = g.n_atoms
    crossing = 0
    with open_trajectory(path) as t:
        frames = list(t.frames(stage=1))
    for ts, fr in zip(u.trajectory, frames):
        c = fr.contacts
        i, j, br = np.asarray(c["i"]), np.asarray(c["j"]), np.asarray(c["branch"])
        # every stored contact's branch length is MDAnalysis's minimum-image distance
        dist = calc_bonds(u.atoms.positions[i], u.atoms.positions[j], box=ts.dimensions)
        np.testing.assert_allclose(dist, np.hypot(br[:, 0], br[:, 1]), rtol=0, atol=1e-7)
        raw = fr.position[i[j < N]] - fr.position[j[j < N]]
        crossing += int(np.sum(np.abs(raw[:, 0]) > 0.5 * t.length))
        # every overlapping grain pair MDAnalysis finds is a stored contact
        pairs, dd = self_capped_distance(g.positions, scene.particles.d_max, box=ts.dimensions)
        over = dd < g.radii[pairs[:, 0]] + g.radii[pairs[:, 1]] - 1e-6
        stored = {(min(a, b), max(a, b)) for a, b in zip(i, j) if b < N}
        found = {(int(min(a, b)), int(max(a, b))) for a, b in pairs[over]}
        assert found and found <= stored
    assert crossing > 0  # some contacts go through the periodic x boundary
    # EinsteinMSD along y (not periodic) with the frames' own times: the frames are at equal
    # strain, not equal time, so MDAnalysis groups the displacements by the actual lag times
    msd = EinsteinMSD(g, msd_type="y", fft=False).run()
    y = np.array([fr.position[:, 1] for fr in frames]).astype(F32).astype(np.float64)
    tf = np.array([fr.time for fr in frames])
    by_lag = {0.0: [0.0]}
    for a in range(len(tf)):
        for b in range(a + 1, len(tf)):
            by_lag.setdefault(tf[b] - tf[a], []).append(np.mean((y[b] - y[a]) ** 2))
    lags = sorted(by_lag)
    assert len(lags) > len(tf)  # uneven frame times reached MDAnalysis
    np.testing.assert_array_equal(msd.results.delta_t_values, lags)
    np.testing.assert_allclose(msd.results.timeseries, [np.mean(by_lag[k]) for k in lags],
                               rtol=1e-12, atol=0)
    assert msd.results.timeseries[-1] > 0.0
