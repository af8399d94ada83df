"""Regression against stored MD: NSCD runs judged against the shipped LAMMPS reference.

The reference (compare/data/reference/default_lammps, scripts/make_reference.py) is
LAMMPS on 8 samples of the embedded default scene (like for like: e = 0.1, disc
inertia) at I_e = 0.02, strain 9. NSCD on the same 8 samples (about 3 CPU-minutes, two
at a time) must **pass** on every headline quantity, and the same check must **fail**
when the NSCD physics is broken on purpose (mutants below, patched into the engine
in-process; the runs fork from the patched process).

Run it on your own NSCD change with ``make regression``.
"""
from __future__ import annotations

import json
import multiprocessing as mp
from pathlib import Path

import pytest

from compare.judge import load_runs
from tests.schema_check import assert_valid
from xval.scene import DEFAULT_SCENE_PATH, load_scene

REF = Path(__file__).resolve().parents[2] / "compare" / "data" / "reference" / "default_lammps"

#: the reference's samples (scene.seed) and strain; NSCD runs all of them at this strain
SAMPLES = (101, 102, 103, 104, 111, 112, 113, 114)
STRAIN = 9.0
#: quantities the check must decide, and pass. Measured (NSCD at the default dt 1e-4 s on the
#: 8 samples; docs/results/regression.md): mu +0.0012 +- 0.0027, phi -0.0006 +- 0.0008,
#: z_window -0.018 +- 0.005, I* +0.0004 +- 0.0009, the profile L2 (odd parts, symmetric cell)
#: CI90 [-0.026, 0.015] against 0.1: all pass
MUST_PASS = ("mu", "mu_wall", "phi", "z_window", "I_center", "v_x_profile_L2")


def _ref_runs():
    return load_runs([REF])


def _ref_I() -> float:
    """The reference's inertial number as its scene gives it (I_nominal is recomputed, and
    0.019999999999999997 is another sample hash than 0.02)."""
    return float(_ref_runs()[0].scene["loading"]["inertial_number"])


def test_reference_matches_the_current_default_scene():
    """If the scene model or the default scene changes, the reference no longer pairs:
    regenerate it (scripts/make_reference.py, the command recorded in reference.json)."""
    runs = _ref_runs()
    assert len(runs) == len(SAMPLES) and {r.engine for r in runs} == {"lammps"}
    by_seed = {int(r.scene["scene"]["seed"]): r for r in runs}
    assert sorted(by_seed) == sorted(SAMPLES)
    for seed, r in by_seed.items():
        sc = load_scene(DEFAULT_SCENE_PATH, [f"loading.inertial_number={_ref_I()!r}", f"scene.seed={seed}"])
        assert r.sample_hash == sc.sample_hash(), "stale reference: run scripts/make_reference.py"
        s = r.summary
        assert s["strain"] == pytest.approx(STRAIN, abs=0.01)
        for k in ("mu", "phi", "z_window", "mu_err", "version", "engine_physics"):
            assert s.get(k) is not None, k
        assert s["engine_physics"]["e_target"] == pytest.approx(0.1)
        assert s["engine_physics"]["inertia_factor"] == pytest.approx(0.5)
    doc = json.loads((REF / "reference.json").read_text())
    assert doc["command"].startswith("scripts/make_reference.py")
    assert (REF / "reference.json").stat().st_size < 8e6
    assert all(r["profiles"].get("frame_layers") for r in doc["runs"])


def _one(args):
    out, seed, strain = args
    from xval.cli import main
    return main(["run", str(DEFAULT_SCENE_PATH), "--engine", "nscd", "--out", str(out), "--quiet",
                 "--set", f"loading.inertial_number={_ref_I()!r}", "--set", f"run.strain={strain!r}",
                 "--set", f"scene.seed={seed}"])


def _check(tmp_path, name="nscd", samples=SAMPLES, strain=STRAIN):
    """Run NSCD on the reference's samples (two at a time, forked from this process so that a
    mutant patched in stays in) and judge them: (exit code, report, rows by quantity)."""
    from xval.cli import main
    runs = [tmp_path / name / f"seed{s}" for s in samples]
    with mp.get_context("fork").Pool(2) as pool:
        rcs = pool.map(_one, [(r, s, strain) for r, s in zip(runs, samples)])
    assert rcs == [0] * len(runs), rcs
    rc = main(["compare", *map(str, runs), str(REF), "--out", str(tmp_path / f"rep_{name}"), "--quiet"])
    rep = json.loads((tmp_path / f"rep_{name}" / "report.json").read_text())
    return rc, rep, {r["quantity"]: r for r in rep["table"]}


def test_nscd_passes_against_the_stored_reference(tmp_path):
    rc, rep, rows = _check(tmp_path)
    assert_valid(tmp_path / "nscd" / f"seed{SAMPLES[0]}" / "summary.json", "summary")  # docs/spec/*.schema.json
    assert_valid(rep, "report")
    assert len(rep["pairs"]) == len(SAMPLES) and all(p["b"].startswith("default_lammps:") for p in rep["pairs"])
    assert rep["points"][0]["like_for_like"], rep["points"][0]["unlike"]
    for q in MUST_PASS:
        assert rows[q]["status"] == "pass", (q, rows[q]["worst"]["reason"])
    assert rc == 0 and rep["verdict"] == "pass", {q: r["worst"]["reason"] for q, r in rows.items()
                                                  if r["in_verdict"] and r["status"] != "pass"}
    page = (tmp_path / "rep_nscd" / "report.html").read_text()
    assert page.count("data:image/png;base64,") >= 3  # the referenced runs' profiles are drawn too


# --------------------------------------------------------------------------
# mutants: the NSCD physics broken on purpose, the same check must fail
# --------------------------------------------------------------------------

def _friction_up(monkeypatch):
    import nscd.simulation as sim
    orig = sim.scene_params

    def patched(scene, sample):
        p = orig(scene, sample)
        p.mu_gg *= 1.2
        p.mu_gw *= 1.2
        return p
    monkeypatch.setattr(sim, "scene_params", patched)


def _inertia(factor):
    def mutate(monkeypatch):
        """The R^2 / I terms of the Delassus block W_tt scaled by 1 / factor (the grains'
        inertia times factor; 1e9: the rotational terms dropped, grains that cannot roll)."""
        import nscd.solver as solver
        orig = solver.disk_mass

        def patched(radius, density):
            m, inertia = orig(radius, density)
            return m, factor * inertia
        monkeypatch.setattr(solver, "disk_mass", patched)
    return mutate


def _restitution_dropped(monkeypatch):
    import nscd.simulation as sim
    orig = sim.scene_params

    def patched(scene, sample):
        p = orig(scene, sample)
        p.e = 0.0
        return p
    monkeypatch.setattr(sim, "scene_params", patched)


MUTANTS = {"friction_x1.2": _friction_up, "inertia_x2": _inertia(2.0),
           "rotation_dropped": _inertia(1e9), "restitution_dropped": _restitution_dropped}


def _assert_fails(tmp_path, monkeypatch, mutant, **kw):
    MUTANTS[mutant](monkeypatch)
    rc, rep, rows = _check(tmp_path, mutant, **kw)
    failed = sorted(q for q, r in rows.items() if r["in_verdict"] and r["status"] == "fail")
    assert rc == 1 and rep["verdict"] == "fail" and failed, \
        {q: (r["status"], r["worst"]["reason"]) for q, r in rows.items() if r["in_verdict"]}
    return failed, rows


def test_a_broken_delassus_term_fails_the_check(tmp_path, monkeypatch):
    """Rotation dropped from W_tt (grains that cannot roll) is gross: 4 samples at strain 3 fail
    it (measured: mu +0.3, phi -0.02, z_window -0.3)."""
    failed, _ = _assert_fails(tmp_path, monkeypatch, "rotation_dropped", samples=SAMPLES[:4], strain=3.0)
    assert "mu" in failed


@pytest.mark.slow
def test_friction_up_20_percent_fails_the_check(tmp_path, monkeypatch):
    """Friction x 1.2 on the 8 samples (measured, docs/results/regression.md): mu +0.008 +- 0.002
    passes (the friction coefficient of the flow moves little), but the packing and its contacts
    do not: phi -0.0042 +- 0.0004 and z_window -0.075 +- 0.004 fail their margins."""
    failed, rows = _assert_fails(tmp_path, monkeypatch, "friction_x1.2")
    assert {"phi", "z_window"} <= set(failed), failed
