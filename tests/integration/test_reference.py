"""Regression against stored MD: an NSCD run judged against the shipped LAMMPS reference."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from compare.judge import load_runs
from tests.schema_check import assert_valid
from xval.demo import DEMO_INERTIAL_NUMBERS
from xval.scene import DEFAULT_SCENE_PATH, load_scene

REF = Path(__file__).resolve().parents[2] / "compare" / "data" / "reference" / "default_lammps"


def test_reference_matches_the_current_default_scene():
    """If the scene model or the default scene changes, the reference no longer pairs:
    regenerate it (scripts/make_reference.py)."""
    runs = load_runs([REF])
    assert sorted(r.summary["I_nominal"] for r in runs) == pytest.approx(sorted(DEMO_INERTIAL_NUMBERS))
    hashes = {r.sample_hash for r in runs}
    for I in DEMO_INERTIAL_NUMBERS:
        sc = load_scene(DEFAULT_SCENE_PATH, [f"loading.inertial_number={I!r}"])
        assert sc.sample_hash() in hashes, "stale reference: run scripts/make_reference.py"
    for r in runs:
        assert r.engine == "lammps"
        for k in ("mu", "phi", "z", "mu_err", "phi_neff", "version", "engine_physics"):
            assert k in r.summary, k
    doc = json.loads((REF / "reference.json").read_text())
    assert doc["command"].startswith("scripts/make_reference.py")
    assert (REF / "reference.json").stat().st_size < 3e6
    assert all(r["profiles"].get("v_x_scaled") for r in doc["runs"])


def test_nscd_run_is_judged_against_the_stored_reference(tmp_path, capsys):
    from xval.cli import main
    I = DEMO_INERTIAL_NUMBERS[1]
    run = tmp_path / "nscd"
    assert main(["run", str(DEFAULT_SCENE_PATH), "--engine", "nscd", "--out", str(run), "--quiet",
                 "--set", f"loading.inertial_number={I!r}"]) == 0
    rc = main(["compare", str(run), str(REF), "--out", str(tmp_path / "rep"), "--quiet"])
    assert rc in (0, 1)  # a verdict either way; bad input would be 2
    assert_valid(run / "summary.json", "summary")  # docs/spec/*.schema.json
    rep = json.loads((tmp_path / "rep" / "report.json").read_text())
    assert_valid(rep, "report")
    assert len(rep["pairs"]) == 1 and rep["pairs"][0]["b"].startswith("default_lammps:")
    assert {r["quantity"] for r in rep["table"]} >= {"mu", "phi", "z", "I_center"}
    assert rep["points"][0]["engines"] == "nscd vs lammps"
    page = (tmp_path / "rep" / "report.html").read_text()
    assert page.count("data:image/png;base64,") >= 3  # the referenced run's profile is drawn too
