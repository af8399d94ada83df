"""The NSCD engine end to end on a small plane-shear scene (nscd.simulation.run)."""
import json

import h5py
import numpy as np
import pytest

import nscd.simulation as sim
from xval.engine_api import RunOptions
from xval.scene import SceneError, load_scene
from xval import trajectory as T
from xval.trajectory import open_trajectory

from ..conftest import INPUTS

#: every engine's series columns (xval.trajectory), NSCD's own energy columns, step and time
SERIES_COLUMNS = set(T.SERIES_COLUMNS) | set(T.NSCD_SERIES_COLUMNS) | {"step", "time"}


def quick_scene(*extra):
    return load_scene(INPUTS / "default_quick.toml",
                      ["run.strain=0.3", "run.output_every=0.02", "nscd.checkpoint_every=0.1",
                       *extra])


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("nscd_quick")
    scene = quick_scene()
    # the FCLIB export re-solves copies of two steps: it must not touch the run
    # (the resumed run below, without exports, is compared bit for bit)
    result = sim.run(scene, out, RunOptions(quiet=True, export_fclib=EXPORT_STEPS))
    return scene, out, result


EXPORT_STEPS = (0, 50)


def test_run_writes_a_complete_trajectory(quick_run):
    scene, out, res = quick_run
    with open_trajectory(out / "trajectory.h5") as t:
        assert t.engine == "nscd" and t.complete
        assert t.attr("h0") == pytest.approx(res.h0) and t.attr("wall_speed") == res.wall_speed
        assert res.wall_speed == pytest.approx(scene.wall_speed(res.h0))
        sh = t.stage == 1
        assert sh.all() and t.strain[0] == 0.0
        assert np.allclose(np.diff(t.strain), scene.run.output_every, rtol=0.02)
        assert t.strain[-1] >= scene.run.strain - 1e-9
        assert res.strain >= scene.run.strain
        s = t.series()
        assert set(s) == SERIES_COLUMNS
        assert np.all(np.diff(s["step"]) == scene.run.series_every)
        assert set(np.unique(s["stage"])) == {0.0, 1.0}
        assert s["wall_force_top"].shape[1] == 2 and s["stress_contact"].shape[1] == 3
        assert np.allclose(s["h"], s["top_y"] - 0.0)  # bottom wall fixed in y
        fr = t.frame(t.n_frames - 1)
        assert len(fr.contacts["i"]) > scene.particles.n
        assert (out / sim.CHECKPOINT_NAME).exists()  # the final one (stage "done")
    solver = res.solver
    for k in ("sweeps_mean", "sweeps_max", "cap_fraction", "residual_mean", "residual_max",
              "contacts_mean"):
        assert np.isfinite(solver[k])
    assert res.versions["engine"] == "nscd" and res.overlap_sampling == "every step"
    ep = res.engine_physics
    assert ep["inertia"] == "disc" and ep["inertia_factor"] == 0.5
    assert ep["dt"] == scene.nscd.dt and ep["theta"] == scene.nscd.theta
    assert ep["activation"] == scene.nscd.activation and ep["iter_min"] == scene.nscd.iter_min
    assert ep["restitution"] == scene.particles.restitution == 0.0
    assert res.not_honoured == []
    json.dumps(res.to_dict())  # plain types only


def test_restitution_with_the_gap_rule_is_reported_not_honoured():
    """e > 0 with the gap-aware activation: impacts that close within a step lose
    their restitution, a key not honoured as asked; with the closed rule it is."""
    gap = sim.not_honoured(quick_scene("particles.restitution=0.5"))
    assert len(gap) == 1 and gap[0]["key"] == "particles.restitution" and gap[0]["asked"] == 0.5
    assert sim.not_honoured(quick_scene("particles.restitution=0.5",
                                        'nscd.activation="closed"')) == []
    assert sim.engine_physics(quick_scene())["restitution"] == 0.0


def test_top_wall_force_balances_the_confining_stress(quick_run):
    """Steady shear: the grains' mean force on the top wall is Sigma L (the wall's
    momentum change over the window, M dv / T, is the only difference)."""
    scene, out, res = quick_run
    with open_trajectory(out / "trajectory.h5") as t:
        s = t.series()
        L = t.length
    sh = (s["stage"] == 1) & (s["strain"] > 0.1)
    fy = s["wall_force_top"][sh, 1].mean()
    assert fy == pytest.approx(scene.pressure * L, rel=0.03)
    # the bottom wall carries the same load on average (no gravity; the grains'
    # own momentum change over this short window makes the looser bound)
    assert -s["wall_force_bottom"][sh, 1].mean() == pytest.approx(scene.pressure * L, rel=0.1)
    assert s["stress_contact"][sh, 1].mean() == pytest.approx(scene.pressure, rel=0.05)
    # the shear stress too: the contact stress's xy (every contact, branch vectors
    # to the wall disks' centres, symmetric part) balances the top wall's traction
    # (measured 0.3 % apart over strain 0.1-0.3), so mu from the stress is mu from
    # the wall forces (0.266 vs 0.268)
    sxy = s["stress_contact"][sh, 2].mean()
    ftx = s["wall_force_top"][sh, 0].mean()
    assert sxy == pytest.approx(ftx / L, rel=0.03)
    assert ftx < 0  # the grains drag the top wall back
    mu = -sxy / s["stress_contact"][sh, 1].mean()
    assert mu == pytest.approx(-ftx / s["wall_force_top"][sh, 1].mean(), rel=0.03)


def test_energy_balance_closes_and_the_contacts_dissipate(quick_run):
    """Work in = dissipation + change of kinetic energy, in each stage, to rounding:
    the dissipation is summed from the contacts (-r . u_mid), the kinetic energy
    from the bodies, the drive work from the wall contacts' impulses; in shear the
    contacts dissipate over every series interval and the drive work is the time
    integral of the sampled wall forces times the walls' speeds."""
    from compare import energy
    scene, out, res = quick_run
    with open_trajectory(out / "trajectory.h5") as t:
        s = t.series()
    for stage in (0, 1):
        m = s["stage"] == stage
        W = s["work_drive"][m] + s["work_external"][m]
        D, K = s["energy_dissipated"][m], s["kinetic_energy_total"][m]
        resid = (W - W[0]) - (D - D[0]) - (K - K[0])
        assert np.abs(resid).max() <= 1e-9 * (abs(W[-1] - W[0]) + abs(D[-1] - D[0]))
        assert D[-1] - D[0] > 0
    sh = s["stage"] == 1
    assert np.all(np.diff(s["energy_dissipated"][sh]) > 0)
    assert np.all(s["energy_elastic"] == 0)
    # compression: no drive (the walls do not move in x); shear: the walls drive
    c = s["stage"] == 0
    assert np.all(s["work_drive"][c] == 0)
    v = res.wall_speed
    eb = energy.balance({k: a[sh] for k, a in s.items()}, v, -v)
    assert eb["status"] == "ok" and abs(eb["closure"]) < 1e-12
    assert eb["work_drive"] > 0 and eb["dissipated"] > 0
    assert eb["drive_ratio_to_forces"] == pytest.approx(1.0, abs=0.05)
    from compare.analysis import summarize
    summ = summarize(out / "trajectory.h5", scene, res, "nscd")
    assert summ["energy_balance"]["status"] == "ok"
    assert abs(summ["energy_balance"]["closure"]) < 1e-12


def test_no_interpenetration_and_no_false_contacts(quick_run):
    """Overlaps stay far below d (every step); every contact that carried an
    impulse ends its step touching (no force across an open gap)."""
    scene, out, res = quick_run
    assert res.max_overlap < 5e-3 and 0 < res.mean_overlap < res.max_overlap
    with open_trajectory(out / "trajectory.h5") as t:
        for k in (0, t.n_frames // 2, t.n_frames - 1):
            f = t.frame(k)
            pos = np.vstack([f.position, f.wall_position])
            c = f.contacts
            dx = pos[c["i"]] - pos[c["j"]]
            dx[:, 0] -= t.length * np.round(dx[:, 0] / t.length)
            gap = np.hypot(dx[:, 0], dx[:, 1]) - t.radius[c["i"]] - t.radius[c["j"]]
            act = c["active"] == 1
            assert act.sum() > 0.8 * scene.particles.n  # a dense, loaded packing
            assert gap[act].max() < 1e-4 * scene.d
            assert c["normal_force"][act].min() > 0.0


def test_resume_after_interruption_is_bitwise_identical(quick_run, tmp_path, monkeypatch):
    scene, out_ref, res_ref = quick_run
    out = tmp_path / "run"
    monkeypatch.setattr(sim, "_INTERRUPT_AFTER_CHECKPOINTS", 2)
    with pytest.raises(KeyboardInterrupt):
        sim.run(scene, out, RunOptions(quiet=True))
    # the interrupted directory is valid: readable, incomplete, with a checkpoint
    assert (out / sim.CHECKPOINT_NAME).exists()
    with pytest.raises(Exception):
        open_trajectory(out / "trajectory.h5")
    with open_trajectory(out / "trajectory.h5", allow_incomplete=True) as t:
        assert 0 < t.n_frames < 16
    monkeypatch.setattr(sim, "_INTERRUPT_AFTER_CHECKPOINTS", None)
    res = sim.run(scene, out, RunOptions(resume=True, quiet=True))
    a, b = res.to_dict(), res_ref.to_dict()
    for k in ("wall_time_s", "compression_time_s", "versions"):
        a.pop(k), b.pop(k)
    assert a == b
    with h5py.File(out / "trajectory.h5") as fa, h5py.File(out_ref / "trajectory.h5") as fb:
        names = []
        fb.visit(lambda n: names.append(n) if isinstance(fb[n], h5py.Dataset) else None)
        assert len(names) > 20
        for n in names:
            if n.startswith("sample") or n.startswith("profiles"):
                continue
            assert np.array_equal(fa[n][()], fb[n][()], equal_nan=True), n
        assert bool(fa["xval"].attrs["complete"])
    # resuming a finished run returns its result without running again
    again = sim.run(scene, out, RunOptions(resume=True, quiet=True))
    assert again.to_dict() == res.to_dict()


def test_check_refuses_a_time_step_beyond_the_list_bound():
    with pytest.raises(SceneError, match="nscd.dt"):
        sim.check(quick_scene("nscd.dt=5e-3"), RunOptions())
    sim.check(quick_scene(), RunOptions())
    assert sim.available()


def test_fclib_export_round_trip(quick_run):
    """Each exported step: read back, its stored solution satisfies the law to the
    stated bound, u = W r + q matches, and nscd's own NLGS re-solves it."""
    from nscd import fclib
    from nscd import local_problem as lp
    scene, out, res = quick_run
    files = sorted((out / "fclib").glob("step_*.hdf5"))
    assert [f.name for f in files] == [f"step_{k:08d}.hdf5" for k in EXPORT_STEPS]
    for f in files:
        P = fclib.read_problem(f)
        assert P.n_contacts > 0.8 * scene.particles.n
        assert P.info["step"] in EXPORT_STEPS
        assert fclib.check_residual(P) <= P.info["residual_bound"] == 1e-8
        assert np.allclose(P.u, P.W @ P.r + P.q, rtol=0, atol=1e-12 * np.abs(P.q).max())
        assert np.all(P.mu == scene.particles.friction)  # single-row rough walls: same mu
        # warm-started from the stored solution: stays there
        u1, r1, st1 = lp.solve(P.W, P.q, P.mu, tol=1e-12, max_sweeps=1000, r0=P.r)
        assert np.allclose(r1, P.r, rtol=0, atol=1e-8 * np.abs(P.r).max())
        # from zero: a solution within the bound, with the same velocities (the
        # impulses of a jammed frictional packing need not be unique)
        u2, r2, st2 = lp.solve(P.W, P.q, P.mu, tol=1e-12, max_sweeps=200000)
        assert st2.residual <= 1e-8
        assert np.allclose(u2, P.u, rtol=0, atol=1e-6 * np.abs(P.q).max())


def test_assembled_problem_matches_the_engine_step(quick_run):
    """W r + q reproduces the engine's end-of-step local velocities."""
    from nscd.export import assemble, solve_step_tightly
    scene, _, _ = quick_run
    s = sim.build_system(scene)
    from nscd import solver as S
    from nscd.kernels import layout as K
    S.advance(s, 40000, stage=K.STAGE_COMPRESSION)  # until settled: a loaded packing
    assert s.st[K.ST_NACTIVE] > 0.8 * scene.particles.n
    c, free = solve_step_tightly(s)
    p = assemble(c, free)
    assert len(p["mu"]) > 50
    assert np.allclose(p["u"], p["u_engine"], rtol=0, atol=1e-9 * np.abs(p["q"]).max())
    W = p["W"].toarray()
    assert np.allclose(W, W.T) and np.linalg.eigvalsh(W).min() > -1e-9 * np.abs(W).max()
    # the engine's per-step residual is nscd.local_problem.residual of the step's
    # assembled problem (one definition; checked on an inexact solve, 3 sweeps)
    import copy
    from nscd.export import free_velocities
    from nscd.local_problem import residual
    e = copy.deepcopy(s)
    e.params = copy.copy(s.params)
    e.params.iter_min, e.params.iter_max = 1, 3
    free = free_velocities(e)
    S.advance(e, 1)
    p = assemble(e, free)
    res = residual(p["W"], p["q"], p["mu"], p["u_engine"], p["r"])
    assert e.st[K.ST_RES] == pytest.approx(res, rel=1e-9) and res > 1e-4
    # open candidates iterated with their activation shifts hold most of |q|^2:
    # the normalisation over force-bearing contacts (q_n < 0 or r_n > 0) leaves them out
    q, r = p["q"], p["r"]
    F = (q[0::2] < 0) | (r[0::2] > 0)
    qF2 = np.sum(q[0::2][F] ** 2 + q[1::2][F] ** 2)
    assert qF2 < 0.5 * (q @ q), (qF2, q @ q)


def _false_contacts(out, d):
    false = total = 0
    with open_trajectory(out / "trajectory.h5") as t:
        for f in t.frames():
            pos = np.vstack([f.position, f.wall_position])
            c = f.contacts
            dx = pos[c["i"]] - pos[c["j"]]
            dx[:, 0] -= t.length * np.round(dx[:, 0] / t.length)
            gap = np.hypot(dx[:, 0], dx[:, 1]) - t.radius[c["i"]] - t.radius[c["j"]]
            act = c["active"] == 1
            false += int(np.sum(gap[act] > 1e-4 * d))
            total += int(act.sum())
    return false, total


def test_gap_aware_activation_halves_overlaps_without_false_contacts(tmp_path):
    """The two activation rules on the same scene, three seeds: neither puts
    force across an open gap (0 of ~700-800 force-bearing contacts in 6 frames
    per run); the gap-aware rule (default) leaves smaller overlaps. Measured over
    seeds 1-6 with the default solver: mean overlap 8.9e-5 d vs 1.9e-4 d (ratio
    0.32-0.77 per seed, 0.59 over seeds 1-3), largest 1.2e-3 d vs 2.2e-3 d;
    without the extrapolation 7.5e-5 vs 2.0e-4 d."""
    tot = {"gap": [0.0, 0.0], "closed": [0.0, 0.0]}
    for seed in (1, 2, 3):
        for act in ("gap", "closed"):
            scene = quick_scene("run.strain=0.1", f"nscd.activation={act}", f"scene.seed={seed}")
            out = tmp_path / f"{act}{seed}"
            r = sim.run(scene, out, RunOptions(quiet=True))
            false, total = _false_contacts(out, scene.d)
            assert total > 500 and false == 0, (act, seed, false, total)
            assert r.max_overlap < 5e-3
            tot[act][0] += r.mean_overlap
            tot[act][1] = max(tot[act][1], r.max_overlap)
    assert tot["gap"][0] < 0.7 * tot["closed"][0], tot
    assert tot["gap"][1] < tot["closed"][1], tot


def test_the_engine_takes_the_scenes_restitution_and_friction():
    """The dense-flow regression (tests/integration/test_reference.py) cannot see NSCD's
    restitution dropped (e = 0 against MD's 0.1 passes every quantity at I_e = 0.02:
    docs/results/regression.md), so the hand-over from the scene to the kernels is checked
    here; the restitution law itself is the collision tests' (tests/unit/test_nscd_collisions.py)."""
    from xval.sample import make_sample
    sc = quick_scene("particles.restitution=0.3", "nscd.activation=\"closed\"", "particles.friction=0.4")
    p = sim.scene_params(sc, make_sample(sc))
    assert p.e == 0.3 and p.mu_gg == 0.4
