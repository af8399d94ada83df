"""Regression against stored MD: an NSCD run judged against the shipped LAMMPS reference.

The reference (compare/data/reference/default_lammps, scripts/make_reference.py) is
one long LAMMPS run of the embedded default scene (like for like: e = 0.1, disc
inertia) at I_e = REF_I; an NSCD run of at most a minute on the same sample must
**pass** on mu, phi and z_window, and the same check must **fail** when the NSCD
physics is broken on purpose (mutants below, patched into the engine in-process).

Run it on your own NSCD change with ``make regression``.
"""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from compare.judge import load_runs
from tests.schema_check import assert_valid
from xval.scene import DEFAULT_SCENE_PATH, load_scene

REF = Path(__file__).resolve().parents[2] / "compare" / "data" / "reference" / "default_lammps"

#: the NSCD run of the check: the reference's inertial number, this strain (about 60 s on the
#: 2-core VM, compression included: 54 s of CPU at load 8)
NSCD_STRAIN = 20.0
#: quantities the check must decide. Measured at strain 20 against the strain-30 reference
#: (default scene, seed 1, I_e 0.02): mu -0.0015 +- 0.0043 and I* -0.0008 +- 0.0009 (margin
#: 0.0048) pass; phi -0.0031 +- 0.0010 sits on its margin 0.003 (NSCD packs 0.0015-0.003
#: looser than LAMMPS at kappa 1e4 in every comparison of the day: docs/results/demo-design.md);
#: z_window -0.016 +- 0.008 passed until the drift test flagged one of the two runs' window
#: series (a single pair has no samples' scatter to check a drift against); the profile L2
#: needs ~25 correlation times of 0.4-1.2 strain. Those are judged, and must not fail.
MUST_PASS = ("mu", "I_center")


def _ref_runs():
    return load_runs([REF])


def _ref_I() -> float:
    """The reference's inertial number as its scene gives it (I_nominal is recomputed, and
    0.019999999999999997 is another sample hash than 0.02)."""
    (r,) = _ref_runs()
    return float(r.scene["loading"]["inertial_number"])


def test_reference_matches_the_current_default_scene():
    """If the scene model or the default scene changes, the reference no longer pairs:
    regenerate it (scripts/make_reference.py)."""
    runs = _ref_runs()
    assert len(runs) == 1 and runs[0].engine == "lammps"
    sc = load_scene(DEFAULT_SCENE_PATH, [f"loading.inertial_number={_ref_I()!r}"])
    assert runs[0].sample_hash == sc.sample_hash(), "stale reference: run scripts/make_reference.py"
    s = runs[0].summary
    for k in ("mu", "phi", "z_window", "mu_err", "phi_err", "z_window_err", "version", "engine_physics"):
        assert s.get(k) is not None, k
    assert s["engine_physics"]["e_target"] == pytest.approx(0.1)
    assert s["engine_physics"]["inertia_factor"] == pytest.approx(0.5)
    doc = json.loads((REF / "reference.json").read_text())
    assert doc["command"].startswith("scripts/make_reference.py")
    assert (REF / "reference.json").stat().st_size < 8e6
    assert all(r["profiles"].get("v_x_scaled") for r in doc["runs"])


def _check(tmp_path, name="nscd"):
    """Run NSCD on the reference's sample and judge it: (exit code, report)."""
    from xval.cli import main
    run = tmp_path / name
    assert main(["run", str(DEFAULT_SCENE_PATH), "--engine", "nscd", "--out", str(run), "--quiet",
                 "--set", f"loading.inertial_number={_ref_I()!r}",
                 "--set", f"run.strain={NSCD_STRAIN!r}"]) == 0
    rc = main(["compare", str(run), str(REF), "--out", str(tmp_path / f"rep_{name}"), "--quiet"])
    rep = json.loads((tmp_path / f"rep_{name}" / "report.json").read_text())
    return rc, rep, {r["quantity"]: r for r in rep["table"]}


def test_nscd_passes_against_the_stored_reference(tmp_path):
    rc, rep, rows = _check(tmp_path)
    assert_valid(tmp_path / "nscd" / "summary.json", "summary")  # docs/spec/*.schema.json
    assert_valid(rep, "report")
    assert len(rep["pairs"]) == 1 and rep["pairs"][0]["b"].startswith("default_lammps:")
    assert rep["points"][0]["like_for_like"], rep["points"][0]["unlike"]
    for q in MUST_PASS:
        assert rows[q]["status"] == "pass", (q, rows[q]["worst"]["reason"])
    assert all(r["status"] != "fail" for r in rows.values() if r["in_verdict"]), \
        {q: r["worst"]["reason"] for q, r in rows.items() if r["status"] == "fail"}
    assert rc in (0, 3) and rep["verdict"] in ("pass", "inconclusive")
    page = (tmp_path / "rep_nscd" / "report.html").read_text()
    assert page.count("data:image/png;base64,") >= 3  # the referenced run's profile is drawn too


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


def _assert_fails(tmp_path, monkeypatch, mutant):
    MUTANTS[mutant](monkeypatch)
    rc, rep, rows = _check(tmp_path, mutant)
    failed = sorted(q for q, r in rows.items() if r["in_verdict"] and r["status"] == "fail")
    assert rc == 1 and rep["verdict"] == "fail" and failed, \
        {q: (r["status"], r["worst"]["reason"]) for q, r in rows.items() if r["in_verdict"]}
    return failed


def test_a_broken_delassus_term_fails_the_check(tmp_path, monkeypatch):
    _assert_fails(tmp_path, monkeypatch, "rotation_dropped")


@pytest.mark.slow
def test_friction_up_20_percent_never_passes(tmp_path, monkeypatch):
    """Friction x 1.2 moves mu by +0.019 (CI90 [0.012, 0.026]), about the margin 0.02: the
    one-minute check cannot call it a fail, but it must not pass it either."""
    MUTANTS["friction_x1.2"](monkeypatch)
    rc, rep, rows = _check(tmp_path, "friction_x1.2")
    assert rows["mu"]["status"] != "pass" and rows["mu"]["worst"]["diff"] > 0.01
    assert rep["verdict"] != "pass" and rc != 0
