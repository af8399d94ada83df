"""The shared MD protocol (md_reference.protocol.Protocol) with a scripted engine:
what it decides is checked without LAMMPS or LIGGGHTS — the window record's
selection (sampled steps whose strain lies in (s_f - z_window, s_f], plus the
frame's own force-carrying contacts; None where the window was not observed
whole), the frames' schedule, and the LIGGGHTS window-dump parser.
"""
from __future__ import annotations


import numpy as np
import pytest

from md_reference import protocol as P
from md_reference.mapping import protocol_timings, soft_contact_parameters
from xval.sample import make_sample
from xval.scene import DEFAULT_SCENE_PATH, load_scene
from xval.trajectory import open_trajectory

#: strains at which pair (2, 3) carries force: just before the window of the frame
#: at 0.02 (z_window 0.004: sampled, since sampling opens a chunk early, but
#: outside the window) and inside the window of the frame at 0.03
BURSTS = ((0.0155, 0.0159), (0.028, 0.0281))


class ScriptedEngine(P.Engine):
    """h constant, no motion; pair (0, 1) always carries force, pair (2, 3) only at
    the strains of BURSTS, pair (4, 5) only in the frames' contacts (never at a
    sampled step), pair (6, 7) is an inactive frame contact."""
    name, key = "SCRIPT", "lammps"

    def __init__(self, scene, sample, params, timings):
        self.scene, self.sample, self.params, self.t = scene, sample, params, timings
        self.nbody = sample.n + len(sample.bottom_wall) + len(sample.top_wall)
        self.step = 0
        self.every = 0
        self.samples = []
        self.sampled_steps = []
        self.shear_start = None
        self.incr = 0.0
        self.bursts = BURSTS

    def strain_of(self, step):
        return (step - self.shear_start) * self.incr if self.shear_start is not None else -1.0

    def in_burst(self, step):
        x = self.strain_of(step)
        return any(a < x < b for a, b in self.bursts)

    def setup(self, st, resumed):
        self.step = st.step

    def fc_at(self, step):
        keys = [0 * self.nbody + 1]
        if self.in_burst(step):
            keys.append(2 * self.nbody + 3)
        return np.array(keys, np.int64)

    def run(self, n):
        for _ in range(int(n)):
            self.step += 1
            if self.every and self.step % self.every == 0:
                self.samples.append((self.step, self.fc_at(self.step)))
                self.sampled_steps.append(self.step)
        return self.step

    def series(self, after_step, shear_start_step, v):
        s = self.t.series_every
        steps = np.arange((after_step // s + 1) * s, self.step + 1, s, dtype=np.int64)
        steps = steps[steps > after_step]
        if not len(steps):
            return None
        R = len(steps)
        h = np.full(R, self.sample.height)
        shear = (shear_start_step >= 0) & (steps > shear_start_step)
        incr = self.scene.strain_increment(v, self.params.dt, self.sample.height) if shear.any() else 0.0
        z = np.zeros(R)
        return P.SeriesRows(step=steps, h=h, top_vy=z, wall_force_top=np.zeros((R, 2)),
                            wall_force_bottom=np.zeros((R, 2)), kinetic_energy=z,
                            ke_translational=z, stress_contact=np.zeros((R, 3)),
                            dstrain=np.where(shear, s * incr, 0.0))

    def overlaps(self):
        return P.OverlapSample()

    def h(self):
        return self.sample.height

    def start_shear(self, v):
        self.shear_start = self.step
        self.incr = self.scene.strain_increment(v, self.params.dt, self.sample.height)

    def frame(self):
        smp = self.sample
        n = smp.n
        fr = {"position": smp.position.copy(), "velocity": np.zeros((n, 2)),
              "angular_velocity": np.zeros(n), "bottom_shift": np.zeros(2), "top_shift": np.zeros(2),
              "bottom_velocity": np.zeros(2), "top_velocity": np.zeros(2)}
        i, j = np.array([0, 4, 6]), np.array([1, 5, 7])
        contacts = {"i": i, "j": j, "force": np.ones((3, 2)), "branch": np.ones((3, 2)),
                    "active": np.array([1, 1, 0], np.int8)}
        return fr, contacts

    def write_restart(self, step):
        return ""

    def window_open(self, every):
        self.every = every

    def window_close(self):
        self.every = 0

    def window_samples(self):
        out, self.samples = self.samples, []
        return out


@pytest.fixture(scope="module")
def scripted(tmp_path_factory):
    sc = load_scene(DEFAULT_SCENE_PATH, ["particles.n=40", "geometry.length=8", "geometry.height=12",
                                         "run.strain=0.04", "run.output_every=0.01",
                                         "run.z_window=0.004", "run.z_window_every=1"])
    smp = make_sample(sc)
    p = soft_contact_parameters(sc)
    t = protocol_timings(sc, p)
    eng = ScriptedEngine(sc, smp, p, t)
    out = tmp_path_factory.mktemp("proto")
    proto = P.Protocol(eng, sc, smp, p, t, out, resume=False, versions={}, quiet=True)
    st = proto.run()
    return sc, eng, proto, st, out


def test_window_pairs_are_the_sampled_steps_inside_the_window(scripted):
    sc, eng, proto, st, out = scripted
    nb = eng.nbody
    strain_of = eng.strain_of
    assert proto.every == P.window_every(eng.params) >= 1
    with open_trajectory(out / "trajectory.h5") as t:
        shear = np.nonzero(t.stage == 1)[0]
        assert list(t.stage) == [0] + [1] * 5       # compression end, strain 0, 0.01 ... 0.04
        assert not t.window_measured[shear[0]] and t.window_measured[shear[1:]].all()
        strain_of = eng.strain_of
        assert eng.shear_start == st.shear_start_step
        for k in shear[1:]:
            f = t.frame(int(k))
            lo = f.strain - sc.run.z_window
            sampled = [s for s in eng.sampled_steps if lo < strain_of(s) <= f.strain + 1e-15]
            assert sampled and strain_of(sampled[0] - proto.every) <= lo   # sampled from its start
            expect = {(0, 1), (4, 5)}      # always; and the frame's own active contact
            if any(eng.in_burst(s) for s in sampled):
                expect.add((2, 3))
            got = set(zip(*[a.tolist() for a in f.window_pairs]))
            assert got == expect, (k, got, expect)
            assert (6, 7) not in got       # inactive at the frame, never sampled
    # power: pair (2, 3) only in the window of the frame at 0.03; its burst sampled
    # just before the window of the frame at 0.02 is left out
    with open_trajectory(out / "trajectory.h5") as t:
        has = [(2, 3) in set(zip(*[a.tolist() for a in t.frame(int(k)).window_pairs]))
               for k in np.nonzero(t.window_measured)[0]]
    assert has == [False, False, True, False]
    assert any(BURSTS[0][0] < eng.strain_of(s) < BURSTS[0][1] for s in eng.sampled_steps)
    # sampling only inside windows (plus at most one chunk before each)
    w = sc.run.z_window
    chunk = proto.t.sample_every * sc.strain_increment(st.v, eng.params.dt, eng.sample.height)
    with open_trajectory(out / "trajectory.h5") as t:
        frames = t.strain[t.stage == 1]
    for s in eng.sampled_steps:
        x = strain_of(s)
        g = frames[frames >= x - 1e-15].min()      # the frame whose window it serves
        assert g - x <= w + chunk + 1e-12, (s, x, g)
    assert nb > 7


def test_window_every_is_a_quarter_contact_time(scripted):
    sc, eng, *_ = scripted
    p = eng.params
    assert P.window_every(p) == max(1, int(p.t_c / (4 * p.dt)))
    assert P.window_every(p) == 12        # dt = 0.02 t_c
    import dataclasses
    assert P.window_every(dataclasses.replace(p, dt=p.t_c)) == 1


def test_hooks_from_the_environment(monkeypatch):
    monkeypatch.setenv(P.HOOK_CHECKPOINT_STRAIN, "0")
    monkeypatch.setenv(P.HOOK_STOP_AT_STEP, "500")
    monkeypatch.setenv(P.HOOK_WINDOW_EVERY, "0")
    h = P.Hooks.from_env()
    assert h.checkpoint_strain == 0 and h.stop_at_step == 500 and h.window_every == 0
    assert h.stop_at_strain is None and h.checkpoint_steps == P.CHECKPOINT_COMPRESSION_STEPS


def test_liggghts_window_dump_parser():
    """Two samples of a window dump: a pair carries force when f . (x_1 - x_2) > 0
    (minimum image in x: the second pair straddles the periodic boundary)."""
    from md_reference.liggghts.io import parse_window_dump
    L = 1.0
    head = "ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF ENTRIES\n{n}\nITEM: BOX BOUNDS pp ff pp\n0 1\n0 1\n0 1\nITEM: ENTRIES c_cpl[7] c_cpl[8] c_cpl[1] c_cpl[2] c_cpl[4] c_cpl[5] c_cpl[10] c_cpl[11]\n"
    rows1 = ["1 2 0.5 0.5 0.4 0.5 1.0 0.0",      # pushed apart: x1 - x2 = +0.1, f_x > 0
             "3 4 0.01 0.5 0.98 0.5 1.0 0.0",    # image: x1 - x2 = +0.03, f_x > 0
             "5 6 0.5 0.5 0.4 0.5 -1.0 0.0"]     # attractive
    rows2 = ["5 6 0.5 0.5 0.4 0.5 2.0 0.0"]
    text = head.format(step=12, n=3) + "\n".join(rows1) + "\n" + head.format(step=24, n=1) + rows2[0] + "\n"
    out = parse_window_dump(text, L, 10)
    assert [s for s, _ in out] == [12, 24]
    assert sorted(out[0][1].tolist()) == [0 * 10 + 1, 2 * 10 + 3]
    assert out[1][1].tolist() == [4 * 10 + 5]


def test_overlapping_windows_and_a_window_that_starts_before_shear(tmp_path):
    """z_window = 0.015 > output_every = 0.01: the windows overlap (sampling stays
    on, the samples are trimmed frame by frame); the frame at 0.01 has a window
    reaching back before the shear stage: not observed whole (None)."""
    sc = load_scene(DEFAULT_SCENE_PATH, ["particles.n=40", "geometry.length=8", "geometry.height=12",
                                         "run.strain=0.04", "run.output_every=0.01",
                                         "run.z_window=0.015", "run.z_window_every=1"])
    smp = make_sample(sc)
    p = soft_contact_parameters(sc)
    t = protocol_timings(sc, p)
    eng = ScriptedEngine(sc, smp, p, t)
    eng.bursts = BURSTS[:1]
    P.Protocol(eng, sc, smp, p, t, tmp_path, resume=False, versions={}, quiet=True).run()
    with open_trajectory(tmp_path / "trajectory.h5") as tr:
        assert list(tr.window_measured) == [False, False, False, True, True, True]
        for k in (3, 4, 5):
            f = tr.frame(k)
            lo = f.strain - sc.run.z_window
            sampled = [s for s in eng.sampled_steps if lo < eng.strain_of(s) <= f.strain + 1e-15]
            expect = {(0, 1), (4, 5)} | ({(2, 3)} if any(eng.in_burst(s) for s in sampled) else set())
            assert set(zip(*[a.tolist() for a in f.window_pairs])) == expect
        # the burst at 0.0157: in the windows of 0.02 (0.005, 0.02] and 0.03
        # (0.015, 0.03], trimmed away for that of 0.04 (0.025, 0.04]
        has = [(2, 3) in set(zip(*[a.tolist() for a in tr.frame(k).window_pairs])) for k in (3, 4, 5)]
        assert has == [True, True, False]
    # sampling never stopped once the first window opened
    steps = np.array(eng.sampled_steps)
    assert np.all(np.diff(steps) == P.window_every(p))


@pytest.mark.parametrize("zw", [0.004, 0.015])
def test_window_before_every_second_frame_only(tmp_path, zw):
    """run.z_window_every = 2: only the frames at 0.02 and 0.04 get a record (the
    same pairs as with every frame recorded), and no pair is sampled outside
    their windows (the MD cost of the record)."""
    common = ["particles.n=40", "geometry.length=8", "geometry.height=12", "run.strain=0.04",
              "run.output_every=0.01", f"run.z_window={zw}"]
    got = {}
    for m in (1, 2):
        sc = load_scene(DEFAULT_SCENE_PATH, common + [f"run.z_window_every={m}"])
        smp = make_sample(sc)
        p = soft_contact_parameters(sc)
        t = protocol_timings(sc, p)
        eng = ScriptedEngine(sc, smp, p, t)
        eng.bursts = BURSTS[:1]
        out = tmp_path / f"m{m}"
        out.mkdir()
        st = P.Protocol(eng, sc, smp, p, t, out, resume=False, versions={}, quiet=True).run()
        with open_trajectory(out / "trajectory.h5") as tr:
            meas = list(tr.window_measured)
            rec = tr.strain[tr.window_measured]          # the recorded frames' own strains
            got[m] = {round(float(tr.strain[k]), 3): set(zip(*[a.tolist() for a in tr.frame(int(k)).window_pairs]))
                      for k in np.nonzero(tr.window_measured)[0]}
        if m == 2:
            assert meas == [False, False, False, True, False, True]
            chunk = t.sample_every * sc.strain_increment(st.v, p.dt, smp.height)
            for s in eng.sampled_steps:
                x = eng.strain_of(s)
                assert any(-1e-15 <= g - x <= zw + chunk + 1e-12 for g in rec), (s, x, rec)
    assert set(got[2]) == {0.02, 0.04}
    for g in got[2]:
        assert got[2][g] == got[1][g]



def test_unsettled_compression_stops_unless_asked_to_shear(tmp_path, monkeypatch):
    """compression.max_time reached unsettled: run.unsettled = "stop" fails naming the
    limit; "shear" shears the packing and says compression_settled false."""
    from md_reference import common
    from xval.engine_api import PhysicalFailure
    monkeypatch.setattr(common, "settle_check", lambda *a, **k: common.SettleCheck(
        rate=1.0, ke=1.0, ok_windows=0, settled=False))
    for mode in ("stop", "shear"):
        sc = load_scene(DEFAULT_SCENE_PATH, ["particles.n=40", "geometry.length=8", "geometry.height=12",
                                             "run.strain=0.02", "compression.max_time=0.02",
                                             f"run.unsettled={mode}"])
        smp = make_sample(sc)
        p = soft_contact_parameters(sc)
        t = protocol_timings(sc, p)
        out = tmp_path / mode
        out.mkdir()
        proto = P.Protocol(ScriptedEngine(sc, smp, p, t), sc, smp, p, t, out, resume=False,
                           versions={}, quiet=True)
        if mode == "stop":
            with pytest.raises(PhysicalFailure, match=r"did not settle within compression\.max_time = 0\.02 s"):
                proto.run()
            assert not (out / "summary.json").exists()
        else:
            st = proto.run()
            assert st.compression_settled is False and st.strain >= 0.02 * (1 - 1e-9)


class LongChunkEngine(ScriptedEngine):
    """The scripted engine with LIGGGHTS-style long chunks (7 overlap samples each),
    recording every chunk's length."""

    def __init__(self, *a):
        super().__init__(*a)
        self.chunks = []

    def chunk_limit(self, timings):
        return 7 * timings.sample_every

    def run(self, n):
        self.chunks.append(int(n))
        return super().run(n)


def test_long_chunks_leave_frames_and_window_records_unchanged(scripted, tmp_path):
    """A chunk of several overlap samples (md_reference.liggghts.adapter.LiggghtsEngine.chunk_limit)
    changes where the loop stops, not what it records: the same frame steps and
    strains, the same window pairs, no chunk longer than the limit."""
    sc, eng0, _, st0, out0 = scripted
    smp, p, t = eng0.sample, eng0.params, eng0.t
    eng = LongChunkEngine(sc, smp, p, t)
    P.Protocol(eng, sc, smp, p, t, tmp_path, resume=False, versions={}, quiet=True).run()
    assert max(eng.chunks) == 7 * t.sample_every and min(eng.chunks) >= 1
    with open_trajectory(out0 / "trajectory.h5") as a, open_trajectory(tmp_path / "trajectory.h5") as b:
        assert np.array_equal(a.step, b.step) and np.array_equal(a.strain, b.strain)
        assert np.array_equal(a.window_measured, b.window_measured)
        for k in np.nonzero(a.window_measured)[0]:
            wa, wb = a.frame(int(k)).window_pairs, b.frame(int(k)).window_pairs
            assert all(np.array_equal(x, y) for x, y in zip(wa, wb))
        sa, sb = a.series(), b.series()
        assert np.array_equal(sa["step"], sb["step"])      # every series row, in order
        frames = b.strain[b.stage == 1]
    # a long chunk is cut before a window's start: sampling opens at most 3 series
    # rows early (Protocol.window_cut), not a whole chunk of 7 samples early
    incr = sc.strain_increment(st0.v, p.dt, smp.height)
    for step in eng.sampled_steps:
        x = eng.strain_of(step)
        g = frames[frames >= x - 1e-15].min()
        assert g - x <= sc.run.z_window + 3 * t.series_every * incr + 1e-12, (step, x, g)


def test_liggghts_chunks_are_whole_overlap_samples_of_about_5e5_atom_steps():
    from types import SimpleNamespace
    from md_reference.liggghts.adapter import CHUNK_ATOM_STEPS, MAX_CHUNK_SAMPLES, LiggghtsEngine
    eng = LiggghtsEngine.__new__(LiggghtsEngine)
    t = SimpleNamespace(sample_every=100)
    got = {}
    for nbody in (60, 552, 5000, 100_000):
        eng.nbody = nbody
        got[nbody] = eng.chunk_limit(t)
        assert got[nbody] % 100 == 0 and 100 <= got[nbody] <= MAX_CHUNK_SAMPLES * 100
    assert got == {60: 2000, 552: 1000, 5000: 100, 100_000: 100}
    assert 552 * got[552] >= CHUNK_ATOM_STEPS > 552 * (got[552] - 100)
