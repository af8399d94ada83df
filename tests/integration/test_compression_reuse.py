"""One compression per key (xval.compression_store): a run that starts its shear
from a stored compression writes the trajectory of a run that compressed itself,
bit for bit; a changed key compresses afresh; a corrupt entry is refused and
rebuilt. NSCD on 40 disks (about 1 s a run), LAMMPS on the pipeline's tiny scene."""
from __future__ import annotations

import numpy as np
import pytest

from xval.engine_api import RunOptions
from xval.scene import scene_from_toml
from xval.trajectory import open_trajectory

from ..conftest import BASE_SCENE

#: compression.settle_inertial_number fixed: the inertial numbers share a compression
NSCD_TINY = ["particles.n=40", "geometry.height=9", "geometry.length=10", "run.strain=0.1",
             "run.output_every=0.02", "compression.settle_inertial_number=0.01"]


def assert_same_trajectory(a_dir, b_dir, tables=()):
    """Every series row, table row and frame equal bit for bit; the headers may differ."""
    with open_trajectory(a_dir / "trajectory.h5") as a, open_trajectory(b_dir / "trajectory.h5") as b:
        sa, sb = a.series(), b.series()
        assert set(sa) == set(sb) and len(sa["step"]) == len(sb["step"])
        for k in sa:
            assert np.array_equal(sa[k], sb[k], equal_nan=True), k
        for name in tables:
            ta, tb = a.table(name), b.table(name)
            for k in ta:
                assert np.array_equal(ta[k], tb[k], equal_nan=True), (name, k)
        assert a.n_frames == b.n_frames and np.array_equal(a.stage, b.stage)
        for k in range(a.n_frames):
            fa, fb = a.frame(k), b.frame(k)
            for f in ("position", "velocity", "angular_velocity", "top_shift", "top_velocity"):
                assert np.array_equal(getattr(fa, f), getattr(fb, f)), (k, f)
            for c in fa.contacts:
                assert np.array_equal(fa.contacts[c], fb.contacts[c]), (k, c)


@pytest.fixture(scope="module")
def nscd_runs(tmp_path_factory):
    """Without a store; compressing into a store; reusing it at another I_e; reusing it."""
    import nscd.simulation as sim
    root = tmp_path_factory.mktemp("reuse_nscd")
    store = str(root / "store")
    sc = scene_from_toml(BASE_SCENE, NSCD_TINY)
    runs = {"plain": sim.run(sc, root / "plain", RunOptions(quiet=True)),
            "fresh": sim.run(sc, root / "fresh", RunOptions(quiet=True, compression_cache=store)),
            "other_I": sim.run(sc.replace(**{"loading.inertial_number": 0.02}), root / "other_I",
                               RunOptions(quiet=True, compression_cache=store)),
            "reused": sim.run(sc, root / "reused", RunOptions(quiet=True, compression_cache=store))}
    return sc, root, runs


def test_nscd_shear_from_the_store_is_the_fresh_shear_bit_for_bit(nscd_runs):
    sc, root, r = nscd_runs
    assert r["fresh"].compression["reused"] is False and "reused" not in r["plain"].compression
    assert r["reused"].compression["reused"] is True and r["other_I"].compression["reused"] is True
    assert r["reused"].compression["key"] == r["fresh"].compression["key"] == r["other_I"].compression["key"]
    assert r["reused"].compression["stored_time_s"] == r["fresh"].compression_time_s
    assert r["reused"].compression_time_s < r["fresh"].compression_time_s
    assert_same_trajectory(root / "fresh", root / "reused", tables=("solver_steps",))
    assert_same_trajectory(root / "plain", root / "fresh", tables=("solver_steps",))  # the store changes nothing
    assert r["other_I"].h0 == r["fresh"].h0 and r["other_I"].wall_speed != r["fresh"].wall_speed
    with open_trajectory(root / "other_I" / "trajectory.h5") as t:
        assert t.scene_hash == sc.replace(**{"loading.inertial_number": 0.02}).scene_hash()


def test_nscd_changed_key_recompresses_and_a_corrupt_entry_is_rebuilt(nscd_runs, tmp_path):
    import nscd.simulation as sim
    sc, root, r = nscd_runs
    store = root / "store"
    key = r["fresh"].compression["key"]
    # another compression setting: another key, compressed afresh
    res = sim.run(sc.replace(**{"compression.max_wall_speed": 0.3}), tmp_path / "v",
                  RunOptions(quiet=True, compression_cache=str(store)))
    assert res.compression["reused"] is False and res.compression["key"] != key
    # a corrupted state file: refused, moved aside, recompressed; the same shear
    f = store / key / sim.STORE_STATE
    b = bytearray(f.read_bytes())
    b[len(b) // 2] ^= 0xFF
    f.write_bytes(bytes(b))
    res = sim.run(sc, tmp_path / "c", RunOptions(quiet=True, compression_cache=str(store)))
    assert res.compression["reused"] is False and "sha256" in res.compression["refused"]
    assert list(store.glob(f".refused-{key}-*"))
    assert_same_trajectory(root / "fresh", tmp_path / "c", tables=("solver_steps",))
    res = sim.run(sc, tmp_path / "d", RunOptions(quiet=True, compression_cache=str(store)))
    assert res.compression["reused"] is True and res.compression["refused"] is None


def test_nscd_resume_of_a_reused_run_keeps_its_record(nscd_runs, tmp_path, monkeypatch):
    """A reused run interrupted in its shear resumes to the same trajectory and
    still says that its compression came from the store."""
    import nscd.simulation as sim
    sc, root, r = nscd_runs
    s = sc.replace(**{"nscd.checkpoint_every": 0.04})
    ref = sim.run(s, tmp_path / "ref", RunOptions(quiet=True))
    opts = RunOptions(quiet=True, compression_cache=str(root / "store"))
    monkeypatch.setattr(sim, "_INTERRUPT_AFTER_CHECKPOINTS", 2)
    with pytest.raises(KeyboardInterrupt):
        sim.run(s, tmp_path / "run", opts)
    monkeypatch.setattr(sim, "_INTERRUPT_AFTER_CHECKPOINTS", None)
    res = sim.run(s, tmp_path / "run", RunOptions(quiet=True, resume=True,
                                                  compression_cache=str(root / "store")))
    assert res.compression["reused"] is True and ref.h0 == res.h0
    assert_same_trajectory(tmp_path / "ref", tmp_path / "run", tables=("solver_steps",))


@pytest.mark.needs_lammps
def test_lammps_shear_from_the_store_is_the_fresh_shear_bit_for_bit(tmp_path):
    """LAMMPS stores its compression and reloads from it; a reuse at the same scene
    writes the same trajectory bit for bit (series, frames, energy rows)."""
    from md_reference import lammps as L
    if not L.available():
        pytest.skip("PyPI lammps (with mpich) not importable")
    from tests.integration.test_lammps_pipeline import TINY
    sc = scene_from_toml(TINY, ["run.strain=0.1"])
    store = str(tmp_path / "store")
    plain = L.run(sc, tmp_path / "plain", RunOptions(quiet=True))
    a = L.run(sc, tmp_path / "fresh", RunOptions(quiet=True, compression_cache=store))
    b = L.run(sc, tmp_path / "reused", RunOptions(quiet=True, compression_cache=store))
    assert "reused" not in plain.compression and plain.compression["max_time_s"] == 0.5
    assert a.compression["reused"] is False
    assert b.compression["reused"] is True
    assert a.compression["key"] == b.compression["key"] and a.h0 == b.h0 == plain.h0
    assert b.compression_time_s < 0.5 * a.compression_time_s
    assert_same_trajectory(tmp_path / "fresh", tmp_path / "reused", tables=("energy_samples",))
    assert not list((tmp_path / "reused").glob("restart_*"))     # intermediates removed
    # the reload from the store leaves the dynamics alone: every series row of the
    # run without a store, bit for bit; the shear start's frame (read after the
    # reload, its forces the stored step's) alike but for the periodic-image pairs,
    # whose ghosts hold the full-step velocities after the reload's run 0 (3 of 59
    # pairs here, 1e-5 of the largest force)
    with open_trajectory(tmp_path / "plain" / "trajectory.h5") as p, \
            open_trajectory(tmp_path / "fresh" / "trajectory.h5") as f:
        sp, sf = p.series(), f.series()
        for k in sp:
            assert np.array_equal(sp[k], sf[k]), k
        k0 = int(np.argmax(p.stage == 1))
        fp, ff = p.frame(k0), f.frame(k0)
        assert np.array_equal(fp.position, ff.position) and np.array_equal(fp.contacts["i"], ff.contacts["i"])
        scale = np.abs(fp.contacts["force"]).max()
        assert np.abs(fp.contacts["force"] - ff.contacts["force"]).max() < 1e-4 * scale


def test_nscd_unusable_store_runs_without_it(tmp_path):
    """A store directory that cannot be created: the run goes on, and says why."""
    import nscd.simulation as sim
    (tmp_path / "file").write_text("not a directory")
    sc = scene_from_toml(BASE_SCENE, NSCD_TINY)
    res = sim.run(sc, tmp_path / "run", RunOptions(quiet=True,
                                                   compression_cache=str(tmp_path / "file" / "store")))
    assert res.compression["reused"] is False and "StoreError" in res.compression["store_error"]
    assert res.strain >= sc.run.strain


def test_unsettled_stop_states_the_time_needed_also_from_the_store(tmp_path):
    """A compression cut by compression.max_time stops the run with the time the
    capped wall would still need (more than max_time); the same packing stored by
    a run.unsettled = "shear" run stops a "stop" run that reuses it, alike."""
    import re

    import nscd.simulation as sim
    from xval.engine_api import PhysicalFailure
    sc = scene_from_toml(BASE_SCENE, NSCD_TINY + ["compression.max_time=0.05"])
    with pytest.raises(PhysicalFailure) as err:
        sim.run(sc, tmp_path / "stop", RunOptions(quiet=True))
    need = float(re.search(r"compression.max_time >= ([0-9.e+-]+) s is needed", str(err.value))[1])
    assert need > 0.05 and "\n" not in str(err.value)
    store = str(tmp_path / "store")
    res = sim.run(sc.replace(**{"run.unsettled": "shear"}), tmp_path / "shear",
                  RunOptions(quiet=True, compression_cache=store))
    assert res.compression["reused"] is False
    with pytest.raises(PhysicalFailure, match="did not settle") as again:
        sim.run(sc, tmp_path / "stop2", RunOptions(quiet=True, compression_cache=store))
    assert str(again.value) == str(err.value)


def _run_nscd(args):
    import nscd.simulation as sim
    out, store, inertial = args
    sc = scene_from_toml(BASE_SCENE, NSCD_TINY + [f"loading.inertial_number={inertial}"])
    return sim.run(sc, out, RunOptions(quiet=True, compression_cache=store)).compression


def test_concurrent_runs_of_one_key_compress_once(tmp_path):
    """Two runs of one key started together (two inertial numbers, as a sweep's
    pool starts them): one compresses under the key's lock, the other waits for
    it and starts from its entry; neither sees a partial entry."""
    import multiprocessing as mp
    store = str(tmp_path / "store")
    with mp.get_context("fork").Pool(2) as pool:
        recs = pool.map(_run_nscd, [(tmp_path / "a", store, 0.01), (tmp_path / "b", store, 0.02)])
    assert sorted(r["reused"] for r in recs) == [False, True]
    assert recs[0]["key"] == recs[1]["key"] and not any(r["refused"] for r in recs)
    assert len([p for p in (tmp_path / "store").iterdir() if p.is_dir()]) == 1   # no .tmp left
    with open_trajectory(tmp_path / "a" / "trajectory.h5") as a, \
            open_trajectory(tmp_path / "b" / "trajectory.h5") as b:
        assert a.attr("h0") == b.attr("h0")
        sa, sb = a.series(), b.series()
        c0 = sa["stage"] == 0
        assert np.array_equal(sa["h"][c0], sb["h"][sb["stage"] == 0])


# ---- compression.max_time derived (issue 29 item 3) -----------------------------

#: a loose start whose capped wall needs 9 s (more than the former fixed 5 s): 40
#: disks from 40 d at 0.06 m/s (the stand-in of the 600-disk 60 d start, below)
LOOSE = ["particles.n=40", "geometry.length=10", "geometry.height=40", "compression.max_wall_speed=0.06",
         "nscd.dt=5e-4", "compression.settle_tolerance=1e-2", "run.strain=0.02", "run.output_every=0.02"]


def test_a_loose_start_settles_within_the_derived_max_time(tmp_path):
    """Without compression.max_time the run settles (9.5 s of compression; the
    former default of 5 s stopped it) and records the limit it ran with; given
    too short, the stop message still names the time needed, which the derived
    limit covers."""
    import re

    import nscd.simulation as sim
    from xval.engine_api import PhysicalFailure
    sc = scene_from_toml(BASE_SCENE, LOOSE)
    assert sc.compression.max_time is None and sc.compression_max_time > 2 * 9.0
    res = sim.run(sc, tmp_path / "derived", RunOptions(quiet=True))
    t_comp = res.solver["compression_steps"] * sc.nscd.dt
    assert 5.0 < t_comp < sc.compression_max_time
    assert res.compression["max_time_derived"] is True
    assert res.compression["max_time_s"] == sc.compression_max_time
    with open_trajectory(tmp_path / "derived" / "trajectory.h5") as t:
        assert t.attr("compression_settled") is True
    with pytest.raises(PhysicalFailure) as err:
        sim.run(sc.replace(**{"compression.max_time": 5.0}), tmp_path / "given", RunOptions(quiet=True))
    msg = str(err.value)
    assert "within compression.max_time = 5 s (h" in msg and "\n" not in msg
    need = float(re.search(r"compression.max_time >= ([0-9.e+-]+) s is needed", msg)[1])
    assert 5.0 < need < sc.compression_max_time


@pytest.mark.slow
def test_the_loose_600_disk_start_settles_without_raising_max_time(tmp_path):
    """Issue 29's case: 600 disks from a box 60 d high at the default cap
    0.05 sqrt(Sigma / rho_s) need about 6.5 s of compression (NSCD; the
    former default of 5 s stopped them): the derived limit lets it settle
    (about 60 s of NSCD)."""
    import nscd.simulation as sim
    from xval.scene import DEFAULT_SCENE_PATH, load_scene
    sc = load_scene(DEFAULT_SCENE_PATH, ["particles.n=600", "geometry.height=60", "run.strain=0.005",
                                         "run.output_every=0.005", "run.z_window=0.005",
                                         "run.z_window_every=1", "compression.max_wall_speed=0.0928"])
    res = sim.run(sc, tmp_path / "run", RunOptions(quiet=True))
    t_comp = res.solver["compression_steps"] * sc.nscd.dt
    assert 5.0 < t_comp < sc.compression_max_time and res.compression["max_time_derived"]


# ---- a shared start across engines (compression.shared, issue 29 item 2) --------

#: the tiny NSCD scene in NSCD's like-for-like setting
SHARED_TINY = NSCD_TINY + ['compression.shared="nscd"', "particles.restitution=0.1",
                           'nscd.activation="closed"']


def test_shared_packing_is_nscds_compressed_state(tmp_path):
    """The shared start is the NSCD run's state at the end of its compression:
    the positions and walls of its first shear frame, its h0; taken from the
    store when NSCD stored it (same key as an NSCD run of the sample)."""
    import nscd.simulation as sim
    from xval.compression_store import SHARED_FILE, load_shared_sample, shared_packing
    from xval.sample import make_sample
    sc = scene_from_toml(BASE_SCENE, SHARED_TINY)
    store = str(tmp_path / "store")
    ref = sim.run(sc, tmp_path / "nscd", RunOptions(quiet=True, compression_cache=store))
    sample = make_sample(sc)
    (tmp_path / "md").mkdir()
    rec = shared_packing(sc, sample, store, tmp_path / "md")
    assert rec["nscd_reused"] is True and rec["nscd_key"] == ref.compression["key"]
    assert rec["h0"] == ref.h0
    sh = load_shared_sample(sample, tmp_path / "md" / SHARED_FILE)
    with open_trajectory(tmp_path / "nscd" / "trajectory.h5") as t:
        f = t.frame(0)
    assert np.array_equal(sh.position[:, 1], f.position[:, 1])
    assert np.allclose(sh.position[:, 0], np.mod(f.position[:, 0], sample.length), rtol=0, atol=1e-15)
    assert np.array_equal(sh.top_wall[:, 1], sample.top_wall[:, 1] + f.top_shift[1])
    assert sh.height == pytest.approx(ref.h0, rel=1e-14) and np.array_equal(sh.radius, sample.radius)
    # rigid contacts within the solver's tolerance: interpenetrations of at most
    # 1.3e-3 d here (an MD spring under the load overlaps by about d / kappa = 1e-4 d)
    walls = np.vstack([sh.bottom_wall, sh.top_wall])
    allx = np.vstack([sh.position, walls])
    allr = np.concatenate([sh.radius, np.full(len(walls), sh.wall_radius)])
    worst = 0.0
    for i in range(sh.n):
        dx = allx[i + 1:] - sh.position[i]
        dx[:, 0] -= sample.length * np.round(dx[:, 0] / sample.length)
        worst = max(worst, float(np.max(sh.radius[i] + allr[i + 1:] - np.hypot(dx[:, 0], dx[:, 1]))))
    assert 0.0 < worst < 5e-3 * sc.d


def test_liggghts_refuses_a_shared_start():
    from md_reference.liggghts import pipeline as LP
    from xval.scene import SceneError
    sc = scene_from_toml(BASE_SCENE, SHARED_TINY)
    with pytest.raises(SceneError, match=r'^compression\.shared = "nscd": not implemented for LIGGGHTS'):
        LP.check(sc)


@pytest.mark.slow
@pytest.mark.needs_lammps
def test_lammps_from_the_shared_start_relaxes_and_shears(tmp_path):
    """LAMMPS started from NSCD's packing: the first compression frame's grains
    are NSCD's, the relaxation under the load is shorter than LAMMPS's own
    compression and leaves the gap within 1 % of NSCD's h0 (the springs'
    overlaps), the record names the start; a second run reuses the stored
    relaxed state (key with the start's digest)."""
    from md_reference import lammps as L
    if not L.available():
        pytest.skip("PyPI lammps (with mpich) not importable")
    from tests.integration.test_lammps_pipeline import TINY
    sc_own = scene_from_toml(TINY, ["run.strain=0.1", "particles.restitution=0.1",
                                    'nscd.activation="closed"'])
    sc = sc_own.replace(**{"compression.shared": "nscd"})
    store = str(tmp_path / "store")
    own = L.run(sc_own, tmp_path / "own", RunOptions(quiet=True))
    a = L.run(sc, tmp_path / "shared", RunOptions(quiet=True, compression_cache=store))
    b = L.run(sc, tmp_path / "again", RunOptions(quiet=True, compression_cache=store))
    rec = a.compression["shared"]
    assert rec["from"] == "nscd" and rec["nscd_settled"]
    assert a.solver["compression_steps"] < own.solver["compression_steps"]
    assert abs(a.h0 - rec["h0"]) < 0.01 * rec["h0"]
    assert b.compression["reused"] is True and b.h0 == a.h0
    with open_trajectory(tmp_path / "shared" / "trajectory.h5") as t:
        assert t.attr("compression_settled") is True
