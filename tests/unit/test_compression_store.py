"""The compression store (xval.compression_store): keys, entries, corruption, locking."""
from __future__ import annotations

import json
import multiprocessing as mp
import os
import time

import numpy as np
import pytest

from xval import compression_store as CS
from xval.sample import make_sample
from xval.settle import settle_ke_scale


def _inputs(scene, physics=None):
    return CS.key_inputs(scene, "nscd", physics or {"dt": scene.nscd.dt}, {"xval": "1"})


def _key(scene, physics=None):
    return CS.compression_key(_inputs(scene, physics))


@pytest.mark.parametrize("override", [
    "scene.seed=4", "particles.n=61", "particles.friction=0.3", "particles.restitution=0.2",
    "walls.roughness_ratio=0.4", "geometry.height=13", "compression.max_wall_speed=0.3",
    "compression.settle_tolerance=2e-3", "compression.max_time=4", "compression.pressure=2e4",
    "loading.pressure=2e4", "run.series_every=20"])
def test_every_compression_input_changes_the_key(make_scene, override):
    assert _key(make_scene(override)) != _key(make_scene())


@pytest.mark.parametrize("override", [
    "run.strain=0.5", "run.output_every=0.02", "scene.name=other", "run.z_window=0.01",
    "run.unsettled=\"shear\""])
def test_shear_only_settings_share_the_key(make_scene, override):
    assert _key(make_scene(override)) == _key(make_scene())


def test_inertial_numbers_share_the_key_when_the_settle_rule_fixes_its_own(make_scene):
    """The settle rule's KE scale follows the run's I_e unless
    compression.settle_inertial_number fixes it: only then do I_e share a key."""
    fix = "compression.settle_inertial_number=0.01"
    assert _key(make_scene("loading.inertial_number=0.05")) != _key(make_scene())
    assert _key(make_scene("loading.inertial_number=0.05", fix)) == _key(make_scene(fix))
    assert _key(make_scene(fix)) != _key(make_scene("compression.settle_inertial_number=0.02"))


def test_engine_physics_and_versions_change_the_key(make_scene):
    s = make_scene()
    k = _key(s)
    assert CS.compression_key(CS.key_inputs(s, "nscd", {"dt": 2e-4}, {"xval": "1"})) != k
    assert CS.compression_key(CS.key_inputs(s, "nscd", {"dt": 1e-4}, {"xval": "2"})) != k
    assert CS.compression_key(CS.key_inputs(s, "lammps", {"dt": 1e-4}, {"xval": "1"})) != k


def test_settle_scale_follows_the_settle_inertial_number(make_scene):
    """By default the run's own 1/2 M v(h)^2 (bit for bit); with
    compression.settle_inertial_number the same for every I_e, and equal to the
    default at that I_e."""
    fix = "compression.settle_inertial_number=0.01"
    a, b = make_scene("loading.inertial_number=0.01"), make_scene("loading.inertial_number=0.05")
    smp = make_sample(a)
    rho = a.particles.density
    m = float(np.sum(rho * np.pi * smp.radius ** 2))
    for s in (a, b):
        assert settle_ke_scale(s, smp, rho, 0.2) == pytest.approx(0.5 * m * s.wall_speed(0.2) ** 2,
                                                                  rel=1e-14)
    fa = make_scene("loading.inertial_number=0.01", fix)
    fb = make_scene("loading.inertial_number=0.05", fix)
    assert settle_ke_scale(fa, smp, rho, 0.2) == settle_ke_scale(fb, smp, rho, 0.2) \
        == settle_ke_scale(a, smp, rho, 0.2)
    for bottom in ("fixed", "counter"):
        s = make_scene(f'walls.bottom="{bottom}"', "loading.inertial_number=0.02",
                       "compression.settle_inertial_number=0.02")
        assert settle_ke_scale(s, smp, rho, 0.2) == pytest.approx(0.5 * m * s.wall_speed(0.2) ** 2,
                                                                  rel=1e-14)


def _payload(tmp_path, text=b"state"):
    f = tmp_path / "payload.bin"
    f.write_bytes(text)
    return {"state.bin": f}


def test_put_then_get_returns_the_files_and_facts(tmp_path, make_scene):
    store = CS.CompressionStore(tmp_path / "store")
    s = make_scene()
    key, inputs = _key(s), _inputs(s)
    assert store.get(key) == (None, None)
    e = store.put(key, inputs, "nscd", _payload(tmp_path), {"h0": 0.1})
    assert e.file("state.bin").read_bytes() == b"state" and e.facts == {"h0": 0.1}
    got, why = store.get(key)
    assert why is None and got.path == e.path and got.manifest["inputs"]["seed"] == s.scene.seed
    assert not list(store.root.glob(".tmp-*"))            # staged, then renamed into place


@pytest.mark.parametrize("damage", ["flip", "truncate", "missing", "manifest", "foreign"])
def test_a_corrupt_entry_is_refused_moved_aside_and_rebuilt(tmp_path, make_scene, damage):
    store = CS.CompressionStore(tmp_path / "store")
    s = make_scene()
    key, inputs = _key(s), _inputs(s)
    e = store.put(key, inputs, "nscd", _payload(tmp_path, b"0123456789"), {})
    f = e.file("state.bin")
    if damage == "flip":
        f.write_bytes(b"0123456788")
    elif damage == "truncate":
        f.write_bytes(b"01234")
    elif damage == "missing":
        f.unlink()
    elif damage == "manifest":
        (e.path / CS.MANIFEST).write_text("{not json")
    else:                                               # a manifest whose inputs are another key's
        man = json.loads((e.path / CS.MANIFEST).read_text())
        man["inputs"]["seed"] += 1
        (e.path / CS.MANIFEST).write_text(json.dumps(man))
    got, why = store.get(key)
    assert got is None and why
    assert not (store.root / key).exists() and list(store.root.glob(f".refused-{key}-*"))
    e2 = store.put(key, inputs, "nscd", _payload(tmp_path, b"0123456789"), {})
    assert store.get(key)[0].file("state.bin").read_bytes() == b"0123456789" and e2.key == key


def test_a_second_writer_keeps_the_first_entry(tmp_path, make_scene):
    store = CS.CompressionStore(tmp_path / "store")
    s = make_scene()
    key, inputs = _key(s), _inputs(s)
    store.put(key, inputs, "nscd", _payload(tmp_path, b"first"), {"n": 1})
    e = store.put(key, inputs, "nscd", _payload(tmp_path, b"second"), {"n": 2})
    assert e.facts == {"n": 1} and not list(store.root.glob(".tmp-*"))


def _hold_lock(root, key, ready, seconds):
    store = CS.CompressionStore(root)
    with store.lock(key):
        ready.set()
        time.sleep(seconds)


def test_the_lock_makes_a_second_run_wait(tmp_path):
    """A run holding a key's lock (compressing it) makes another wait on it."""
    ctx = mp.get_context("fork")
    ready = ctx.Event()
    p = ctx.Process(target=_hold_lock, args=(str(tmp_path), "k", ready, 1.0))
    p.start()
    try:
        assert ready.wait(20)
        t0 = time.perf_counter()
        with CS.CompressionStore(tmp_path).lock("k"):
            waited = time.perf_counter() - t0
    finally:
        p.join(20)
    assert waited > 0.5


def test_cache_directory_resolution(monkeypatch, tmp_path):
    monkeypatch.delenv(CS.ENV_CACHE, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert CS.resolve_cache_dir(None) == str(tmp_path / "xval" / "compressed")
    assert CS.resolve_cache_dir(str(tmp_path / "x")) == str(tmp_path / "x")
    assert CS.resolve_cache_dir("off") is None
    monkeypatch.setenv(CS.ENV_CACHE, "off")
    assert CS.resolve_cache_dir(None) is None
    assert CS.resolve_cache_dir(str(tmp_path / "y")) == str(tmp_path / "y")   # the option wins
    monkeypatch.setenv(CS.ENV_CACHE, str(tmp_path / "z"))
    assert CS.resolve_cache_dir(None) == str(tmp_path / "z")


def test_restamp_gives_the_copy_this_runs_header(tmp_path, make_scene):
    from xval.trajectory import TrajectoryWriter, open_trajectory
    a, b = make_scene(), make_scene("loading.inertial_number=0.05", "scene.name=b", "run.z_window=0.01")
    smp = make_sample(a)
    w = TrajectoryWriter.create(tmp_path / "t.h5", a, smp, engine="nscd", versions={"xval": "1"})
    w.write_series(np.array([10, 20]), np.array([0.1, 0.2]), h=np.array([1.0, 2.0]))
    w.close()
    CS.restamp_trajectory(tmp_path / "t.h5", b, smp, "nscd", {"xval": "2"})
    with open_trajectory(tmp_path / "t.h5", allow_incomplete=True) as t:
        assert t.scene_hash == b.scene_hash() and t.scene().name == "b"
        assert t.versions == {"xval": "2"} and t.window_strain == 0.01
        assert t.n_series == 2 and list(t.series()["h"]) == [1.0, 2.0] and not t.complete


def test_compression_group_follows_the_key(make_scene):
    """The engine-free stand-in groups runs as the key does: run length (and I_e
    under a fixed settle inertial number) share, compression settings, [nscd]
    physics and the engine split."""
    s = make_scene()
    g = CS.compression_group(s, "nscd")
    assert CS.compression_group(make_scene("run.strain=1"), "nscd") == g
    fix = "compression.settle_inertial_number=0.01"
    assert CS.compression_group(make_scene("loading.inertial_number=0.05", fix), "nscd") == \
        CS.compression_group(make_scene(fix), "nscd")
    assert CS.compression_group(make_scene("loading.inertial_number=0.05"), "nscd") != g
    assert CS.compression_group(make_scene("nscd.checkpoint_every=0.5"), "nscd") == g
    for o in ("compression.max_wall_speed=0.3", "nscd.dt=2e-4", "scene.seed=9"):
        assert CS.compression_group(make_scene(o), "nscd") != g
    assert CS.compression_group(s, "lammps") != g
    assert CS.compression_group(make_scene("md.stiffness=1e3"), "lammps") != CS.compression_group(s, "lammps")
    assert CS.compression_group(s, "lammps", mpi=2) != CS.compression_group(s, "lammps")


def test_the_key_follows_the_source(make_scene, monkeypatch):
    """A changed engine or core source gives another key (no packing of other code)."""
    s = make_scene()
    k = _key(s)
    monkeypatch.setattr(CS, "source_hash", lambda *pkgs: "changed")
    assert _key(s) != k


# ---- compression.max_time derived, compression.shared (issue 29 items 2-3) ----------

#: the loose start of issue 29: 600 disks from a box 60 d high at the default cap
LOOSE600 = ["particles.n=600", "geometry.height=60", "geometry.length=25"]


def test_max_time_is_derived_from_the_wall_travel(make_scene):
    """Not given: max(5 s, 2 x the capped wall's travel time + 1 s); given: as given.
    The loose 600-disk start needs 6.5 s of compression at the default cap (NSCD,
    benchmarks/results/bench_compression_nscd.json: the capped travel 6.3 s):
    the derived limit covers it, the former fixed 5 s did not."""
    from xval.scene import DEFAULT_SCENE_PATH, load_scene
    s = load_scene(DEFAULT_SCENE_PATH, LOOSE600)
    s_cap = s.replace(**{"compression.max_wall_speed": 0.05 * (1e4 / 2900) ** 0.5})
    t = s_cap.compression_travel_time()
    assert t == pytest.approx(6.3, abs=0.15)
    assert s_cap.compression.max_time is None
    assert s_cap.compression_max_time == pytest.approx(2 * t + 1.0) and s_cap.compression_max_time > 6.5 * 1.5
    assert s_cap.replace(**{"compression.max_time": 3.0}).compression_max_time == 3.0
    # a packed start keeps the former default
    d = load_scene(DEFAULT_SCENE_PATH)
    assert d.compression_max_time == 5.0
    # an override of the sample re-derives it (the derived default stays derived)
    assert s_cap.replace(**{"particles.n": 300}).compression_max_time > s_cap.compression_max_time
    rec = CS.max_time_record(s_cap)
    assert rec["max_time_derived"] is True and rec["max_time_s"] == s_cap.compression_max_time
    assert CS.max_time_record(d.replace(**{"compression.max_time": 5.0}))["max_time_derived"] is False


def test_new_keys_keep_existing_hashes(make_scene):
    """A scene that gives neither key hashes (and writes its TOML) as before: the
    derived max_time is the former 5 s where that sufficed, compression.shared at
    "own" is left out of to_dict; "nscd" is another sample."""
    s = make_scene()
    given = make_scene("compression.max_time=5.0", 'compression.shared="own"')
    assert s.compression_max_time == 5.0
    assert s.to_dict() == given.to_dict() and s.sample_hash() == given.sample_hash()
    assert "shared" not in s.to_dict()["compression"]
    sh = make_scene('compression.shared="nscd"')
    assert sh.sample_hash() != s.sample_hash() and sh.to_dict()["compression"]["shared"] == "nscd"
    # the default scene still pairs with the shipped reference (its sample hash)
    from xval.scene import DEFAULT_SCENE_PATH, load_scene
    assert load_scene(DEFAULT_SCENE_PATH, ["loading.inertial_number=0.02"]).sample_hash() == "cebeba86155bce1e"


@pytest.mark.parametrize("value", ['"NSCD"', '"lammps"', "1", '""'])
def test_bad_shared_value_is_one_line(make_scene, value):
    from xval.scene import SceneError
    with pytest.raises(SceneError, match=r"^compression\.shared: ") as e:
        make_scene(f"compression.shared={value}")
    assert "\n" not in str(e.value)


def test_bad_max_time_is_one_line(make_scene):
    from xval.scene import SceneError
    with pytest.raises(SceneError, match=r"^compression\.max_time: must be > 0$"):
        make_scene("compression.max_time=0")


def test_shared_start_keys(make_scene):
    """NSCD compresses its sample whatever compression.shared says (one key); an MD
    run from the shared start is another compression (another key)."""
    own, sh = make_scene(), make_scene('compression.shared="nscd"')
    assert _key(own) == _key(sh)
    md = lambda s: CS.compression_key(CS.key_inputs(s, "lammps", {"dt": 1e-6}, {"xval": "1"}))  # noqa: E731
    assert md(own) != md(sh)
