"""The per-step solver record of an NSCD run (/solver_steps of trajectory.h5),
and kernel-call chunking (chunk_steps) that never changes results."""
import h5py
import numpy as np
import pytest

import nscd.simulation as sim
from xval.engine_api import RunOptions
from xval.trajectory import TrajectoryWriter, open_trajectory

from .test_nscd_run import quick_scene as run_quick_scene

COLUMNS = {"step", "time", "stage", "sweeps", "converged", "criterion", "residual", "contacts",
           "active", "candidates", "max_overlap", "added", "extrapolations"}


def quick_scene(*extra):
    return run_quick_scene("run.strain=0.2", "nscd.checkpoint_every=0.05", *extra)


@pytest.fixture(scope="module")
def ref_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("nscd_stepstats")
    scene = quick_scene()
    return scene, out, sim.run(scene, out, RunOptions(quiet=True))


def _table(out):
    with open_trajectory(out / "trajectory.h5") as t:
        return t.table(sim.SOLVER_STEPS_TABLE), t


def _datasets(path):
    with h5py.File(path) as f:
        names = []
        f.visit(lambda n: names.append(n) if isinstance(f[n], h5py.Dataset) else None)
        return {n: f[n][()] for n in names if not n.startswith(("sample", "profiles"))}


def test_one_row_per_step_with_the_summary_means(ref_run):
    """Every step of the run (compression, then shear) has its row; over the shear
    steps the means are the aggregated solver statistics of summary.json."""
    scene, out, res = ref_run
    tab, _ = _table(out)
    assert set(tab) == COLUMNS
    n_comp = res.solver["compression_steps"]
    assert len(tab["step"]) == n_comp + res.steps
    assert np.array_equal(tab["step"], np.arange(1, n_comp + res.steps + 1))
    assert np.all(np.diff(tab["time"]) > 0)
    sh = tab["stage"] == 1
    assert sh.sum() == res.steps and np.all(tab["stage"][:n_comp] == 0)
    sv = res.solver
    assert tab["sweeps"][sh].mean() == pytest.approx(sv["sweeps_mean"], rel=1e-12)
    assert tab["sweeps"][sh].max() == sv["sweeps_max"]
    assert 1.0 - tab["converged"][sh].mean() == pytest.approx(sv["cap_fraction"], abs=1e-12)
    assert tab["residual"][sh].mean() == pytest.approx(sv["residual_mean"], rel=1e-12)
    assert tab["residual"][sh].max() == sv["residual_max"]
    assert tab["criterion"][sh].mean() == pytest.approx(sv["criterion_mean"], rel=1e-12)
    assert tab["contacts"][sh].mean() == pytest.approx(sv["contacts_mean"], rel=1e-12)
    assert tab["active"][sh].mean() == pytest.approx(sv["active_mean"], rel=1e-12)
    assert tab["candidates"][sh].mean() == pytest.approx(sv["candidates_mean"], rel=1e-12)
    assert tab["extrapolations"][sh].mean() == pytest.approx(sv["extrapolations_mean"], rel=1e-12)
    assert sv["extrapolations_mean"] > 0  # the scene default extrapolates
    assert tab["max_overlap"][sh].max() / scene.d == pytest.approx(res.max_overlap, rel=1e-14)
    # the steps that stopped on the criterion solved the contact law to about the
    # tolerance: their natural-map residual (another measure than the criterion,
    # normalised over the force-bearing contacts) is a few tol (measured: median
    # 1.9 tol, largest 6.5 tol over 1583 shear steps at tol 1e-3); the others used
    # every sweep
    ok = tab["converged"] == 1
    tol = scene.nscd.tolerance
    assert ok[sh].sum() > 0.9 * sh.sum()
    assert np.median(tab["residual"][ok & sh]) < 3 * tol
    assert tab["residual"][ok & sh].max() < 15 * tol
    assert np.all(tab["sweeps"][~ok] >= scene.nscd.iter_max)
    with h5py.File(out / "trajectory.h5") as f:
        assert f["solver_steps/max_overlap"].attrs["unit"] == "m"
        assert f["solver_steps"].attrs["n_rows"] == len(tab["step"])


def test_resumed_run_has_the_same_per_step_record(ref_run, tmp_path, monkeypatch):
    """Interrupted after a checkpoint, rows written past the checkpoint are
    dropped on resume; the resumed record is bit for bit the uninterrupted one."""
    scene, out_ref, res_ref = ref_run
    out = tmp_path / "run"
    monkeypatch.setattr(sim, "_INTERRUPT_AFTER_CHECKPOINTS", 2)
    with pytest.raises(KeyboardInterrupt):
        sim.run(scene, out, RunOptions(quiet=True))
    monkeypatch.setattr(sim, "_INTERRUPT_AFTER_CHECKPOINTS", None)
    # rows of steps the checkpoint did not see (as a kill between writes would leave)
    with open_trajectory(out / "trajectory.h5", allow_incomplete=True) as t:
        nf, ns = t.n_frames, t.n_series
        n_ck = len(t.table(sim.SOLVER_STEPS_TABLE)["step"])
    w = TrajectoryWriter.reopen(out / "trajectory.h5", nf, ns)
    junk = {k: np.zeros(5, np.int8 if k in ("stage", "converged") else np.float64)
            for k in COLUMNS - {"step", "time"}}
    w.write_table(sim.SOLVER_STEPS_TABLE, np.arange(5), np.zeros(5), **junk)
    w.close()
    res = sim.run(scene, out, RunOptions(resume=True, quiet=True))
    assert res.steps == res_ref.steps
    a, b = _table(out)[0], _table(out_ref)[0]
    assert n_ck < len(b["step"])
    for k in COLUMNS:
        assert np.array_equal(a[k], b[k]), k


def test_chunk_sizing():
    f = sim.chunk_steps
    assert f(0, 0.0) == sim.CHUNK_FIRST                            # nothing measured yet
    assert f(1000, 1.0) == int(1000 * sim.CHUNK_SECONDS)          # 0.5 s at the last rate
    assert f(1000, 1.0, target_s=2.0) == sim.CHUNK_STEPS          # clamped above
    assert f(10, 100.0) == 1                                      # clamped below
    assert f(100, 0.0) == sim.CHUNK_STEPS                         # too fast to time
    assert f(300, 0.3, target_s=0.5, most=10 ** 6) == 500
    assert f(50, 1.0, most=3) == 3 and f(5, 1.0) == 2


def test_results_do_not_depend_on_the_chunking(ref_run, tmp_path, monkeypatch):
    """Kernel calls of at most 7 steps: the same trajectory (every dataset, bit for
    bit), final checkpoint and result as calls of up to 2000 steps."""
    scene, out_ref, res_ref = ref_run
    most, first = 7, 3
    calls = []
    orig = sim.solver.advance

    def counting(s, nsteps, **kw):
        calls.append(nsteps)
        return orig(s, nsteps, **kw)

    monkeypatch.setattr(sim, "CHUNK_STEPS", most)
    monkeypatch.setattr(sim, "CHUNK_FIRST", first)
    monkeypatch.setattr(sim.solver, "advance", counting)
    out = tmp_path / "chunked"
    res = sim.run(scene, out, RunOptions(quiet=True))
    assert max(calls) <= most and len(calls) >= (res.steps + res.solver["compression_steps"]) / most
    a, b = res.to_dict(), res_ref.to_dict()
    for k in ("wall_time_s", "compression_time_s", "versions"):
        a.pop(k), b.pop(k)
    assert a == b
    da, db = _datasets(out / "trajectory.h5"), _datasets(out_ref / "trajectory.h5")
    assert set(da) == set(db) and len(da) > 20
    for n in db:
        assert np.array_equal(da[n], db[n], equal_nan=True), n
    ca = np.load(out / sim.CHECKPOINT_NAME)
    cb = np.load(out_ref / sim.CHECKPOINT_NAME)
    for k in cb.files:
        if k.startswith("state_"):
            assert np.array_equal(ca[k], cb[k]), k


def test_a_failed_run_keeps_the_record_up_to_the_failed_step(tmp_path, monkeypatch):
    """The rows of the kernel call that failed are written too: the record ends
    at the step named in the diagnostic, with the overlap that stopped it."""
    import re

    from xval.engine_api import PhysicalFailure
    monkeypatch.setattr(sim, "OVERLAP_LIMIT_D", 1e-4)
    scene = quick_scene()
    with pytest.raises(PhysicalFailure, match="interpenetration") as e:
        sim.run(scene, tmp_path / "run", RunOptions(quiet=True))
    step = int(re.search(r"at step (\d+)", str(e.value)).group(1))
    with open_trajectory(tmp_path / "run" / "trajectory.h5", allow_incomplete=True) as t:
        tab = t.table(sim.SOLVER_STEPS_TABLE)
        ser = t.series()
    assert np.array_equal(tab["step"], np.arange(1, step + 1))
    assert tab["max_overlap"][-1] > 1e-4 * scene.d >= tab["max_overlap"][:-1].max()
    assert step - scene.run.series_every <= ser["step"][-1] <= step  # series kept too


def test_fixed_mode_run_with_super_lists_resumes_bitwise(tmp_path, monkeypatch):
    """list_rebuild = "fixed": lists every n_ver = 10 steps filtered from super-lists
    built every n_super = 20; the checkpoint carries the super-list, so an
    interrupted run resumes bit for bit."""
    scene = quick_scene('nscd.list_rebuild="fixed"', "run.strain=0.1")
    ref = sim.run(scene, tmp_path / "ref", RunOptions(quiet=True))
    steps = ref.steps + ref.solver["compression_steps"]
    assert ref.solver["super_builds"] == -(-steps // 20)
    assert ref.solver["rebuilds"] == -(-steps // 10)
    monkeypatch.setattr(sim, "_INTERRUPT_AFTER_CHECKPOINTS", 2)
    with pytest.raises(KeyboardInterrupt):
        sim.run(scene, tmp_path / "run", RunOptions(quiet=True))
    monkeypatch.setattr(sim, "_INTERRUPT_AFTER_CHECKPOINTS", None)
    res = sim.run(scene, tmp_path / "run", RunOptions(resume=True, quiet=True))
    a, b = res.to_dict(), ref.to_dict()
    for k in ("wall_time_s", "compression_time_s", "versions"):
        a.pop(k), b.pop(k)
    assert a == b
    da, db = _datasets(tmp_path / "run" / "trajectory.h5"), _datasets(tmp_path / "ref" / "trajectory.h5")
    for n in db:
        assert np.array_equal(da[n], db[n], equal_nan=True), n
