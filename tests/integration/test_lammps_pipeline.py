"""The LAMMPS pipeline end to end: ``xval run SCENE --engine lammps`` on a tiny scene.

One module-scoped run (40 disks, I_e = 0.05, strain 1, about 10 s on one loaded
core) feeds most checks; error, resume and MPI checks make their own runs.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from md_reference import common
from md_reference import lammps as L
from md_reference.lammps import input as LI
from tests.schema_check import assert_valid
from xval.engine_api import EngineError, PhysicalFailure, RunOptions
from xval.scene import load_scene
from xval.trajectory import ENERGY_TABLE, SERIES_COLUMNS, open_trajectory

pytestmark = [pytest.mark.needs_lammps,
              pytest.mark.skipif(not L.available(), reason="PyPI lammps (with mpich) not importable")]

TINY = """
[scene]
name = "tiny-lammps"
seed = 3
[particles]
n = 40
d_min = 0.010
d_max = 0.020
restitution = 0.0
[walls]
roughness_ratio = 0.5
spacing_factor = 1.7
bottom = "counter"
[geometry]
length = 10
height = 10
[compression]
max_wall_speed = 0.5
settle_tolerance = 1e-2
max_time = 0.5
[loading]
pressure = 10000.0
inertial_number = 0.05
[run]
strain = 1.0
output_every = 0.05
z_window_every = 1
[md]
stiffness = 1e4
restitution = 0.1
"""

#: summary.json keys required by shared/spec/interfaces.md
INTERFACE_KEYS = (
    "engine", "scene", "scene_hash", "engine_hash", "version", "n_particles", "d_nominal",
    "strain", "steps", "wall_time_s", "compression_time_s", "h0", "steady_from",
    "steady_detected", "steady", "mu", "mu_err", "mu_wall", "mu_wall_err", "phi", "phi_err",
    "z", "z_err", "z_raw", "rattler_fraction", "I_nominal", "I_center", "gamma_dot_nominal",
    "gamma_dot_center", "sigma_xx", "sigma_yy", "sigma_xy", "h_mean", "max_overlap",
    "mean_overlap", "solver",
)


def _scene_file(tmp: Path, extra: str = "") -> Path:
    p = tmp / "tiny.toml"
    p.write_text(TINY + extra)
    return p


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """``xval run tiny.toml --engine lammps --out DIR`` (through the CLI)."""
    tmp = tmp_path_factory.mktemp("lammps_run")
    scene_path = _scene_file(tmp)
    out = tmp / "out"
    from xval.cli import main
    rc = main(["run", str(scene_path), "--engine", "lammps", "--out", str(out), "--quiet"])
    assert rc == 0
    return out, load_scene(scene_path)


def test_run_directory_is_complete(run_dir):
    out, scene = run_dir
    for name in ("summary.json", "trajectory.h5", "data.lammps", "in.lammps", "log.lammps"):
        assert (out / name).exists(), name
    log = (out / "log.lammps").read_text()
    assert "read_data data.lammps" in log and "Loop time of" in log
    summary = json.loads((out / "summary.json").read_text())
    missing = [k for k in INTERFACE_KEYS if k not in summary]
    assert not missing
    assert_valid(summary, "summary")  # docs/spec/summary.schema.json
    assert summary["engine"] == "lammps"
    assert summary["strain"] >= scene.run.strain
    assert summary["version"]["engine"] == "lammps" and summary["version"]["engine_version"]
    solver = summary["solver"]
    for k in ("dt", "kappa", "k_n", "e_target", "damping", "inertia"):
        assert k in solver
    assert solver["kappa"] == scene.md.stiffness
    assert 0 < summary["max_overlap"] < 0.01   # in d, kappa = 1e4
    assert 0 < summary["mean_overlap"] < summary["max_overlap"]
    # one overlap definition (md_reference.common.OVERLAP_SAMPLING), from LAMMPS's pair list
    assert summary["overlap_sampling"] == common.OVERLAP_SAMPLING.format(
        every=max(scene.run.series_every, scene.md.thermo_every))
    assert_overlaps_match_frames(out / "trajectory.h5", summary["mean_overlap"])
    # what LAMMPS ran: disc inertia, the measured restitution of every size pair
    phys = summary["engine_physics"]
    assert phys["inertia"] == "disc" and phys["inertia_factor"] == 0.5
    assert phys["dt"] == solver["dt"] and phys["kappa"] == scene.md.stiffness
    assert len(phys["e_measured"]) == 6
    for r in phys["e_measured"]:
        assert r["e_measured"] == pytest.approx(scene.md.restitution, rel=0.05), r
        assert r["e_measured"] == pytest.approx(r["e_model"], rel=0.02), r
    assert summary["not_honoured"] == []


def assert_overlaps_match_frames(traj, mean_overlap: float, rel: float = 0.25) -> None:
    """The reported mean overlap [d] (shear samples, every contact) agrees with the
    mean over the shear frames' contacts (other steps of the same stage: within
    ``rel``; measured 7-10 %). LIGGGHTS's former value (compression included, a
    mean of per-sample means) was 2.6-3x low."""
    with open_trajectory(traj) as t:
        r = t.f["sample/radius"][:]
        ov = []
        for k in range(t.n_frames):
            f = t.frame(k)
            if f.stage == 1:
                c = f.contacts
                o = r[c["i"]] + r[c["j"]] - np.hypot(c["branch"][:, 0], c["branch"][:, 1])
                ov.append(o[o > 0])
        d = t.scene().d
    assert mean_overlap == pytest.approx(np.concatenate(ov).mean() / d, rel=rel)


def test_trajectory_frames_contacts_and_series(run_dir):
    out, scene = run_dir
    with open_trajectory(out / "trajectory.h5") as t:
        assert t.engine == "lammps" and t.scene_hash == scene.scene_hash()
        shear = t.stage == 1
        # frames at every output_every of strain (+ the end of compression and strain 0)
        assert shear.sum() >= round(scene.run.strain / scene.run.output_every) + 1
        sf = t.strain[shear]
        assert sf[0] == 0.0 and sf[-1] >= scene.run.strain * (1 - 1e-9)
        assert np.all(np.diff(sf) > 0)
        # each frame's strain is within one series block of a multiple of output_every
        k = np.round(sf / scene.run.output_every)
        assert np.all(np.abs(sf - k * scene.run.output_every) < 0.002)
        ser = t.series()
        assert set(ser) == set(SERIES_COLUMNS) | {"step", "time"}
        assert np.all(np.diff(ser["step"]) == scene.run.series_every)
        assert ser["wall_force_top"].shape[1] == 2 and ser["stress_contact"].shape[1] == 3
        st = ser["stage"]
        assert st[0] == 0 and st[-1] == 1 and np.all(np.diff(st) >= 0)
        assert np.all(np.diff(ser["strain"]) >= 0) and ser["strain"][-1] >= scene.run.strain
        assert t.attr("h0") == pytest.approx(ser["h"][st == 0][-1])
        assert t.attr("wall_speed") == pytest.approx(scene.wall_speed(t.attr("h0")))
        n = t.n_grains
        for idx in np.nonzero(shear)[0][1:]:
            f = t.frame(int(idx))
            c = f.contacts
            assert len(c["i"]) > 0
            assert np.all(c["i"] < n)                          # a grain is always i
            assert np.all((f.position[:, 0] >= 0) & (f.position[:, 0] < t.length))
            # branch = x_i - x_j (minimum image), from the stored positions
            allpos = np.vstack([f.position, f.wall_position])
            b = allpos[c["i"]] - allpos[c["j"]]
            b[:, 0] -= t.length * np.round(b[:, 0] / t.length)
            assert np.allclose(b, c["branch"], atol=1e-12)
            # walls: top +v, bottom -v (counter)
            v = t.attr("wall_speed")
            assert f.top_velocity[0] == pytest.approx(v, rel=1e-12)
            assert f.bottom_velocity[0] == pytest.approx(-v, rel=1e-12)
            # contact stress of the frame's contacts = the series value at that step
            row = np.searchsorted(ser["step"], f.step)
            assert ser["step"][row] == f.step
            assert f.h == pytest.approx(ser["h"][row], rel=1e-12)


def frame_vs_series(t, ser):
    """Per shear frame after the first (whose walls were set in motion after its
    step): the frame's contact stress (xx, yy, xy) minus the series row of the
    same step, the frame's sum l_x f_y / V minus the series xy, and the row's
    sigma_yy [Pa]."""
    rows = {int(s): k for k, s in enumerate(ser["step"])}
    out = []
    shear = [k for k in range(t.n_frames) if t.frame(k).stage == 1][1:]
    for k in shear:
        f = t.frame(k)
        r = rows[f.step]
        c = f.contacts
        ref = ser["stress_contact"][r]
        s_xy = common.contact_stress(c, t.length, f.h)
        s_yx = np.sum(c["branch"][:, 0] * c["force"][:, 1]) / (t.length * f.h)
        out.append(np.r_[s_xy - ref, s_yx - ref[2], ref[1]])
    return np.array(out)


def test_frame_forces_are_the_step_forces(run_dir):
    """Each shear frame's contact stress equals the series value of its step on
    every component, to rounding (1e-9 sigma_yy): the frame's pair forces are
    recomputed with the velocities the step used (half-step, owned atoms and
    ghosts alike), and the series' xy is sum f_x l_y (pair virial + torques).
    Before: the end-of-step velocities of owned atoms against the ghosts'
    half-step ones gave 0.4-0.8 % of sigma_yy on this run. The bound sees the
    sigma_yx / sigma_xy mix-up (the wall disks' torques), 1e-1 sigma_yy here."""
    out, scene = run_dir
    with open_trajectory(out / "trajectory.h5") as t:
        d = frame_vs_series(t, t.series())
    assert len(d) >= 10
    syy = np.abs(d[:, 4]).mean()
    assert np.all(np.abs(d[:, :3]) < 1e-9 * syy), np.abs(d[:, :3]).max(axis=0) / syy
    # power: sum l_x f_y differs from the series' sum f_x l_y far beyond the bound
    assert np.abs(d[:, 3]).max() > 1e-2 * syy


def test_top_wall_holds_sigma_and_contact_stress_equals_wall_stress(run_dir):
    out, scene = run_dir
    with open_trajectory(out / "trajectory.h5") as t:
        ser = t.series()
        L_ = t.length
    sh = ser["stage"] == 1
    sigma = scene.pressure
    wall_top = ser["wall_force_top"][sh, 1].mean() / L_       # grains push the top wall up
    wall_bottom = ser["wall_force_bottom"][sh, 1].mean() / L_
    contact = ser["stress_contact"][sh, 1].mean()
    assert wall_top == pytest.approx(sigma, rel=5e-3)
    # the packing's contact stress equals the wall stress (both walls)
    assert contact == pytest.approx(wall_top, rel=5e-3)
    # the two walls' forces differ by the grains' momentum change, and their
    # sampled means by sampling noise: within 4 block standard errors (20 blocks)
    # of the difference series (the former fixed 0.5 % was a third of one such
    # error: it passed by luck and failed once the compression ended later)
    diff = (ser["wall_force_top"][sh, 1] + ser["wall_force_bottom"][sh, 1]) / L_
    blocks = np.array([b.mean() for b in np.array_split(diff, 20)])
    se = blocks.std(ddof=1) / np.sqrt(len(blocks))
    assert se < 0.03 * sigma                                   # power (1.5 % seen)
    assert abs(diff.mean()) < 4 * se, (diff.mean(), se)
    # shear stress too: the grains drag the top wall back (-x): sigma_xy = f_x / L < 0
    sxy_wall = ser["wall_force_top"][sh, 0].mean() / L_
    assert sxy_wall < 0
    assert ser["stress_contact"][sh, 2].mean() == pytest.approx(sxy_wall, rel=0.05)


def test_blow_up_is_a_physical_failure_with_incomplete_output(tmp_path):
    # a compaction stress 1000 x the scale kappa was set for crushes the disks
    s = load_scene(_scene_file(tmp_path), ["compression.pressure=1e7", "md.stiffness=1000.0",
                                           "compression.max_wall_speed=20.0"])
    out = tmp_path / "blow"
    with pytest.raises(PhysicalFailure, match="overlap"):
        L.run(s, out, RunOptions(quiet=True))
    assert not (out / LI.RESULT_FILE).exists()
    with pytest.raises(Exception, match="incomplete"):
        open_trajectory(out / "trajectory.h5")


def test_lammps_error_surfaces_as_one_line(tmp_path):
    """A LAMMPS error (here: a corrupt restart file on --resume) -> EngineError
    carrying the LAMMPS message, exit code 1 through the CLI."""
    scene_path = _scene_file(tmp_path)
    out = tmp_path / "bad"
    out.mkdir()
    (out / "restart_0.lmp").write_text("not a restart file\n")
    from md_reference.protocol import State
    from dataclasses import asdict
    (out / common.CHECKPOINT_FILE).write_text(json.dumps(asdict(State(restart_file="restart_0.lmp"))))
    s = load_scene(scene_path)
    from xval.sample import make_sample
    from xval.trajectory import TrajectoryWriter
    TrajectoryWriter.create(out / "trajectory.h5", s, make_sample(s), engine="lammps",
                            versions={}).close()
    with pytest.raises(EngineError) as err:
        L.run(s, out, RunOptions(quiet=True, resume=True))
    msg = str(err.value)
    assert "\n" not in msg and "ERROR" in msg and "restart" in msg.lower()


def test_resume_from_restart_files(tmp_path):
    """Interrupted after a compression checkpoint, resumed and interrupted again
    after a shear checkpoint past strain 0.3 (the protocol's test hooks), then
    --resume: the trajectory equals the uninterrupted run's bit for bit (series,
    frames, window pairs), given the same checkpoint schedule (a checkpoint's
    full setup reorders the force sums, so the schedule is part of the run)."""
    scene_path = _scene_file(tmp_path)
    s = load_scene(scene_path, ["run.strain=0.6"])
    out = tmp_path / "res"
    sched = dict(os.environ, XVAL_MD_CHECKPOINT_STRAIN="0", XVAL_MD_CHECKPOINT_STEPS="50000")
    code = ("import sys; from xval.scene import load_scene; from md_reference import lammps as L;"
            "from xval.engine_api import RunOptions;"
            f"L.run(load_scene({str(scene_path)!r}, ['run.strain=0.6']), {str(out)!r}, "
            "RunOptions(quiet=True, resume=len(sys.argv) > 1))")

    def launch(*args, **env):
        return subprocess.run([sys.executable, "-c", code, *args], env=dict(sched, **env),
                              capture_output=True, text=True)

    p = launch(XVAL_MD_STOP_AT_STEP="60000")
    assert p.returncode != 0 and "interrupted" in p.stderr
    ck = json.loads((out / common.CHECKPOINT_FILE).read_text())
    assert ck["stage"] == 0 and ck["step"] == 100000
    p = launch("resume", XVAL_MD_STOP_AT_STRAIN="0.3")
    assert p.returncode != 0 and "interrupted" in p.stderr
    ck = json.loads((out / common.CHECKPOINT_FILE).read_text())
    assert ck["stage"] == 1 and 0.3 <= ck["strain"] < 0.6 and ck["launches"] == 1
    p = launch("resume")
    assert p.returncode == 0, p.stderr[-500:]
    # checkpoints after every chunk must not disturb the dynamics (write_restart
    # rebuilds ghosts: a following "run pre no" on the stale neighbour list once
    # injected overlaps of ~0.02 d); normal runs of this scene stay below 0.003 d
    assert json.loads((out / LI.RESULT_FILE).read_text())["max_overlap"] < 0.005
    with open_trajectory(out / "trajectory.h5") as t:
        ser = t.series()
        assert np.all(np.diff(ser["step"]) == s.run.series_every)   # no gap, no repeat
        assert np.all(np.diff(ser["strain"]) >= 0)
        assert np.all(np.diff(t.step) >= 0)
        assert t.strain[-1] >= 0.6 and t.frame(t.n_frames - 1).contacts["i"].size > 0
        assert t.attr("h0") == pytest.approx(ck["h0"])
    # bitwise: the same run without the interruptions (same checkpoint schedule)
    ref = tmp_path / "ref"
    p = subprocess.run([sys.executable, "-c", code.replace(repr(str(out)), repr(str(ref)))],
                       env=sched, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr[-500:]
    with open_trajectory(out / "trajectory.h5") as a, open_trajectory(ref / "trajectory.h5") as b:
        sa, sb = a.series(), b.series()
        for k in sa:
            assert np.array_equal(sa[k], sb[k]), k
        assert a.n_frames == b.n_frames
        # the energy table: one row per frame, cut back at the checkpoints like the frames
        ea, eb = a.table(ENERGY_TABLE), b.table(ENERGY_TABLE)
        assert np.array_equal(ea["step"], a.step) and set(ea) == set(eb)
        for k in ea:
            assert np.array_equal(ea[k], eb[k], equal_nan=True), k
        for k in (a.n_frames // 2, a.n_frames - 1):
            fa, fb = a.frame(k), b.frame(k)
            assert np.array_equal(fa.position, fb.position) and np.array_equal(fa.velocity, fb.velocity)
            assert np.array_equal(fa.contacts["force"], fb.contacts["force"])
        # the window record: the same pairs, except the windows a resume cut into (None)
        wa, wb = a.window_measured, b.window_measured
        assert np.all(wa <= wb) and wb.sum() >= a.n_frames - 3 and wa.sum() >= wb.sum() - 1
        for k in np.nonzero(wa)[0]:
            ia, ja = a.frame(int(k)).window_pairs
            ib, jb = b.frame(int(k)).window_pairs
            assert np.array_equal(ia, ib) and np.array_equal(ja, jb)


def test_energy_balance_closes_within_its_sampling_error(tmp_path):
    """Work of the walls and of the load = dissipation + change of kinetic and
    elastic energy over the shear stage: the works summed by LAMMPS over every
    step, the dissipation from the pair forces of 500 frames (dashpots and
    sliding), which closes within 3 of its own standard errors (measured: -5.4 %
    +- 4.5 %; the normal dashpot is 28 % of it, friction the rest); the summed
    drive work is the wall forces' integral; the contacts dissipate at every frame."""
    out = tmp_path / "e"
    from xval.cli import main
    rc = main(["run", str(_scene_file(tmp_path)), "--engine", "lammps", "--out", str(out), "--quiet",
               "--set", "run.output_every=0.002", "--set", "run.z_window_every=1000"])
    assert rc == 0
    eb = json.loads((out / "summary.json").read_text())["energy_balance"]
    assert eb["status"] == "ok" and eb["estimator"] == "sampled dissipation rate"
    assert eb["rate_samples"] >= 495 and 0 < eb["closure_err"] < 0.07
    assert abs(eb["closure_n_err"]) < 3
    assert eb["work_drive"] > 0 and eb["dissipated"] > 0.5 * eb["work_drive"]
    assert abs(eb["drive_ratio_to_forces"] - 1) < 0.01
    assert eb["dissipation_min_increment"] > 0
    assert 0.2 < eb["tangential_share"] < 1
    with open_trajectory(out / "trajectory.h5") as t:
        e = t.table(ENERGY_TABLE)
        assert np.array_equal(e["step"], t.step)
        ser = t.series()
        # the shear frames' works are the series' at the same step (summed every step)
        sh = e["stage"] == 1
        at = np.searchsorted(ser["step"], e["step"][sh])
        assert np.array_equal(ser["step"][at], e["step"][sh])
        for k in ("work_drive", "work_external", "kinetic_energy_total"):
            assert np.array_equal(e[k][sh], ser[k][at]), k


def test_same_seed_same_run_whatever_the_checkpoint_timing(run_dir, tmp_path):
    """A seed fixes a run: the tiny scene run a second time repeats the
    reference run's series and last frame bit for bit. (Checkpoints follow the
    simulation's schedule, every 0.1 shear strain, never the wall clock's: the
    run after a checkpoint does a full setup, which reorders the force sums, so
    the former 60 s clock made a run's result depend on the machine's speed —
    the demo's LAMMPS mu moved from 0.2713 to 0.2671 between two runs.)"""
    out_ref, scene = run_dir
    again = tmp_path / "again"
    from xval.cli import main
    assert main(["run", str(_scene_file(tmp_path)), "--engine", "lammps", "--out", str(again),
                 "--quiet"]) == 0
    with open_trajectory(out_ref / "trajectory.h5") as a, open_trajectory(again / "trajectory.h5") as b:
        sa, sb = a.series(), b.series()
        assert set(sa) == set(sb)
        for k in sa:
            assert np.array_equal(sa[k], sb[k]), k
        assert np.array_equal(a.frame(a.n_frames - 1).position, b.frame(b.n_frames - 1).position)


# --------------------------------------------------------------------------
# the window record (/window_contacts): the coordination measured alike
# --------------------------------------------------------------------------

def window_coordination(t, k: int) -> float:
    """Mean number of window pairs per grain at frame k (walls included) [-]."""
    i, j = t.frame(k).window_pairs
    n = t.n_grains
    return (np.sum(i < n) + np.sum(j < n)) / n


def assert_window_record(t, scene) -> None:
    """Every shear frame after strain 0 observed whole; its window pairs are
    distinct (i < j), include the frame's force-carrying contacts, and carry
    more contacts than one instant does (z_window >= z_raw, > on average; equal
    at a frame whose contacts did not change over the window, seen once)."""
    shear = np.nonzero(t.stage == 1)[0]
    assert not t.window_measured[shear[0]] and not t.window_measured[t.stage == 0].any()
    assert t.window_measured[shear[1:]].all()
    assert t.window_strain == scene.run.z_window
    n = t.n_grains
    zw, zr = [], []
    r = t.f["sample/radius"][:]
    for k in shear[1:]:
        f = t.frame(int(k))
        i, j = f.window_pairs
        assert np.all(i < j) and len(np.unique(i * 10 ** 6 + j)) == len(i)
        assert np.all(i >= 0) and np.all(j < len(r)) and not np.any((i >= n) & (j >= n))
        # pairs that touched within the window are neighbours at its end
        # (relative displacements over z_window strain are far below d)
        pos = np.vstack([f.position, f.wall_position])
        b = pos[i] - pos[j]
        b[:, 0] -= t.length * np.round(b[:, 0] / t.length)
        assert np.all(np.hypot(b[:, 0], b[:, 1]) < r[i] + r[j] + 0.5 * scene.d)
        c = f.contacts
        act = c["active"].astype(bool)
        lo, hi = np.minimum(c["i"], c["j"])[act], np.maximum(c["i"], c["j"])[act]
        assert np.isin(lo * 10 ** 6 + hi, i * 10 ** 6 + j).all()
        zr.append((np.sum(lo < n) + np.sum(hi < n)) / n)
        zw.append(window_coordination(t, int(k)))
    assert np.all(np.array(zw) >= np.array(zr)) and np.mean(zw) > np.mean(zr) + 0.05, (zw, zr)


@pytest.mark.slow
def test_window_record_at_its_sampling_interval_against_every_step(run_dir, tmp_path):
    """The window pairs sampled every k = floor(t_c / 4 dt) = 12 steps against every
    step (k = 1; LAMMPS's sampling leaves the run bit for bit unchanged, so both
    runs are the same flow): the pairs at k are a subset of those at k = 1, and
    the window coordination misses at most 0.05 (of 2-3; measured here: 0.004
    on average over 6 frames, 0.025 at most = one pair of 40 grains: a contact
    shorter than k steps). Slow tier: a second run of the tiny scene (15 s on a
    quiet core, 43 s at load 10)."""
    out, scene = run_dir
    from md_reference.protocol import window_every
    from md_reference.mapping import soft_contact_parameters
    assert window_every(soft_contact_parameters(scene)) == 12
    fine = tmp_path / "fine"
    p = subprocess.run(
        [sys.executable, "-m", "xval.cli", "run", str(_scene_file(tmp_path)), "--engine", "lammps",
         "--out", str(fine), "--quiet", "--set", "run.strain=0.3"],
        env=dict(os.environ, XVAL_MD_WINDOW_EVERY="1"), capture_output=True, text=True)
    assert p.returncode == 0, p.stderr[-800:]
    with open_trajectory(out / "trajectory.h5") as a, open_trajectory(fine / "trajectory.h5") as b:
        assert_window_record(a, scene)
        assert_window_record(b, load_scene(fine / "scene.toml"))
        gaps = []
        for k in np.nonzero(b.window_measured)[0]:
            assert a.step[k] == b.step[k]
            assert np.array_equal(a.frame(int(k)).position, b.frame(int(k)).position)
            ia, ja = a.frame(int(k)).window_pairs
            ib, jb = b.frame(int(k)).window_pairs
            assert np.isin(ia * 10 ** 6 + ja, ib * 10 ** 6 + jb).all()
            gaps.append(window_coordination(b, int(k)) - window_coordination(a, int(k)))
    gaps = np.array(gaps)
    assert len(gaps) >= 5 and gaps.min() >= 0
    assert gaps.max() < 0.05, gaps
    assert gaps.max() > 0     # power: some contact is shorter than the sampling interval


def test_window_criterion_is_the_frames_active_flag(run_dir):
    """md_reference.lammps.adapter.force_carrying (the window samples' f_n > 0, from
    positions, end-of-step velocities and the mapping's spring-dashpot) agrees
    with LAMMPS's own f_n > 0 of the frames' contacts for >= 99 % of them
    (frames: half-step velocities; the difference is dt/2 of acceleration in
    the damping)."""
    out, scene = run_dir
    from md_reference.lammps.adapter import force_carrying
    from md_reference.mapping import body_masses, soft_contact_parameters
    from xval.sample import make_sample
    p = soft_contact_parameters(scene)
    smp = make_sample(scene)
    m, _ = body_masses(smp, p)
    n, nb = smp.n, len(smp.bottom_wall)
    m[n + nb:] = p.top_mass
    agree = total = caught = attractive = 0
    with open_trajectory(out / "trajectory.h5") as t:
        r = t.f["sample/radius"][:]
        for k in np.nonzero(t.stage == 1)[0][1:]:
            f = t.frame(int(k))
            c = f.contacts
            vel = np.vstack([f.velocity, np.repeat(f.bottom_velocity[None], nb, 0),
                             np.repeat(f.top_velocity[None], len(smp.top_wall), 0)])
            b = c["branch"]
            xa = b.copy()
            xa[::2, 0] += t.length       # positions one period apart: the minimum image
            ok = force_carrying(xa, np.zeros_like(b), vel[c["i"]], vel[c["j"]], None,
                                c["i"], c["j"], r, m, p, t.length)
            agree += int(np.sum(ok == c["active"].astype(bool)))
            total += len(ok)
            tail = c["active"] == 0       # overlapping, attractive: not force-carrying
            attractive += int(tail.sum())
            caught += int(np.sum(~ok[tail]))
    assert total > 500 and agree / total >= 0.99, agree / total
    # power: the attractive tail (overlap alone would call it force-carrying) is seen
    assert attractive > 0 and caught >= 0.8 * attractive, (caught, attractive)
