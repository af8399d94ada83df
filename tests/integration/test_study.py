"""``xval study``: the reference studies of docs/spec/method.md §7 (xval.study, compare.study_report, compare.studies).

Default tier: the command line (--list, bad NAME / scale / DIR: exit 2, one line,
nothing written), the estimators the findings rest on, the thickness pilot's sweep
files, and one tiny NSCD-only study end to end (tiny_periodic). Slow tier: every
study at the tiny scale end to end (its figures render without error, its findings
are there; the MD studies carry a comparison; the thickness study readjusts its
wall speed), and every study's sweep files validate at every scale.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from compare.studies.roughness import hinge_fit
from compare.studies.tiny_periodic import blocking_period
from xval import study
from xval.cli import main

ROOT = Path(__file__).resolve().parents[2]


def _xval(*args, timeout=900):
    env = dict(os.environ)
    return subprocess.run([sys.executable, "-m", "xval.cli", *args], capture_output=True, text=True,
                          cwd=ROOT, env=env, timeout=timeout)


# --------------------------------------------------------------------------
# command line
# --------------------------------------------------------------------------

def test_list_names_every_study(capsys):
    assert main(["study", "--list"]) == 0
    out = capsys.readouterr().out
    for name in ("thin_films", "tiny_periodic", "roughness_transition", "roughness_sweep",
                 "shear_rate_sweep", "pressure_sweep", "thickness"):
        assert f"{name}:" in out
        assert (study.STUDY_DIR / f"{name}_reduced.toml").exists()
        assert (study.STUDY_DIR / f"{name}_full.toml").exists()
        assert (study.STUDY_DIR / f"{name}_tiny.toml").exists()
    assert "reduced:" in out and "full:" in out


@pytest.mark.parametrize("args, needle", [
    (["study", "no_such_study", "--out", "{d}"], "unknown study 'no_such_study'"),
    (["study", "thin_films", "--scale", "huge", "--out", "{d}"], "--scale: unknown scale 'huge'"),
    (["study", "thin_films"], "--out DIR is required"),
    (["study", "--out", "{d}"], "give a study NAME"),
    (["study", "thin_films", "--out", "{d}", "--workers", "0"], "--workers: must be >= 1"),
])
def test_bad_input_exits_2_with_one_line(tmp_path, capsys, args, needle):
    d = tmp_path / "study"
    rc = main([a.replace("{d}", str(d)) for a in args])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert needle in err and len(err.splitlines()) == 1
    assert not d.exists()  # nothing written


def test_a_foreign_directory_is_refused(tmp_path, capsys):
    d = tmp_path / "busy"
    d.mkdir()
    (d / "something.txt").write_text("not a study")
    assert main(["study", "tiny_periodic", "--scale", "tiny", "--out", str(d)]) == 2
    assert "not a study directory" in capsys.readouterr().err
    (d / "something.txt").unlink()
    (d / ".study").write_text(json.dumps({"name": "thin_films", "scale": "tiny"}))
    assert main(["study", "tiny_periodic", "--scale", "tiny", "--out", str(d)]) == 2
    assert "holds study thin_films" in capsys.readouterr().err


# --------------------------------------------------------------------------
# estimators behind the findings
# --------------------------------------------------------------------------

def test_blocking_period_recovers_a_known_period():
    t = np.arange(0, 40.0, 0.01)
    rng = np.random.default_rng(3)
    mu = 0.3 + 0.1 * np.sin(2 * np.pi * t / 2.5) + 0.01 * rng.standard_normal(len(t))
    b = blocking_period(t, mu, gamma_e=1.0)
    assert b["status"] == "ok" and b["n_intervals"] >= 10
    assert abs(b["period"] - 2.5) < 3 * b["period_err"] + 0.02
    short = blocking_period(t[:300], mu[:300], gamma_e=1.0)
    assert short["status"].startswith("not identified") and math.isnan(short["period"])


def test_hinge_fit_finds_the_breakpoint():
    x = np.linspace(0.3, 0.9, 9)
    y = 1.0 + 0.8 * np.minimum(x - 0.62, 0.0)
    e = np.full_like(x, 0.005)
    rng = np.random.default_rng(1)
    h = hinge_fit(x, y + 0.005 * rng.standard_normal(len(x)), e)
    assert h["status"] == "ok"
    assert h["x_c_lo"] <= 0.62 <= h["x_c_hi"] and abs(h["x_c"] - 0.62) < 0.05
    flat = hinge_fit(x, 1.0 + 0.5 * x, e)  # no plateau: the breakpoint runs to the end
    assert flat["status"].startswith("not identified")


def test_thickness_pilot_and_production_sweep_files(tmp_path):
    red = study.sweep_file("thickness", "reduced")  # NSCD and LAMMPS: the pilot runs NSCD only
    assert "lammps" in tomllib.loads(red.read_text())["sweep"]["engines"]
    pilot = tmp_path / "pilot.toml"
    pilot.write_text(study.pilot_sweep_text(red, 0.15))
    doc = tomllib.loads(pilot.read_text())
    assert doc["sweep"]["engines"] == ["nscd"]
    assert "run.strain=0.15" in doc["sweep"]["set"] and not any(x.startswith("run.strain=5") for x in doc["sweep"]["set"])
    src = study.sweep_file("thickness", "tiny")
    prod = tmp_path / "prod.toml"
    prod.write_text(study.readjusted_sweep_text(src, [1.25, 1.2345678]))
    pd = tomllib.loads(prod.read_text())
    ax = [a for a in pd["axis"] if a["key"] == "loading.shear_rate"]
    assert ax and ax[0]["zip"] == "h" and ax[0]["values"] == [1.25, 1.23457]
    assert pd["base"]["particles"] == tomllib.loads(src.read_text())["base"]["particles"]
    with pytest.raises(study.StudyError):
        study.readjusted_sweep_text(src, [1.0])


# --------------------------------------------------------------------------
# end to end
# --------------------------------------------------------------------------

def _check_study(d: Path, name: str) -> dict:
    rec = json.loads((d / "study.json").read_text())
    assert rec["study"] == name and rec["scale"] == "tiny"
    assert rec["figure_errors"] == [], rec["figure_errors"]
    assert rec["figures"], "no figure"
    for f in rec["figures"]:
        assert (d / f).stat().st_size > 1000
    assert len(rec["findings"]) >= 2
    assert any("cost," in f for f in rec["findings"])
    page = (d / "study.html").read_text()
    assert "<h2>Findings</h2>" in page and page.count("<img") == len(rec["figures"])
    assert (d / "runs" / "sweep.json").exists()
    return rec


def test_tiny_periodic_end_to_end(tmp_path):
    d = tmp_path / "tp"
    r = _xval("study", "tiny_periodic", "--scale", "tiny", "--out", str(d), "--workers", "2", "--quiet")
    assert r.returncode == 0, r.stderr[-2000:]
    rec = _check_study(d, "tiny_periodic")
    assert len(rec["blocking"]) == 2
    assert any("blocking period" in f for f in rec["findings"])
    assert any(f.startswith("no comparison") for f in rec["findings"])
    assert rec["comparison"] is None


@pytest.mark.slow
@pytest.mark.parametrize("name", ["thin_films", "roughness_transition", "roughness_sweep", "shear_rate_sweep",
                                  "pressure_sweep", "thickness"])
def test_every_study_at_tiny_scale(tmp_path, name):
    d = tmp_path / name
    r = _xval("study", name, "--scale", "tiny", "--out", str(d), "--workers", "2", "--quiet")
    assert r.returncode == 0, r.stderr[-2000:]
    rec = _check_study(d, name)
    md = "lammps" in rec["engines"]
    if md:
        assert rec["comparison"] is not None and (d / "compare" / "report.html").exists()
        assert any(f.startswith("comparison verdict") for f in rec["findings"])
    if name == "thickness":
        ra = rec["readjust"]
        assert ra and len(ra["points"]) == 2
        for p in ra["points"]:
            g = p["pilot_runs"][0]
            assert p["factor"] == pytest.approx(g["h1"] / g["h0"])
            assert p["gamma_e_readjusted"] == pytest.approx(p["gamma_e"] * p["factor"])
        # the readjusted rate reached the production runs: v = gamma_e' h0 / 2 (counter)
        idx = json.loads((d / "runs" / "sweep.json").read_text())
        for run, p in zip(sorted(idx["runs"], key=lambda x: x["point"]), ra["points"]):
            s = json.loads((d / "runs" / run["summary"]).read_text())
            assert s["wall_speed"] == pytest.approx(0.5 * p["gamma_e_readjusted"] * s["h0"], rel=1e-4)
        assert any("achieved 2 v / <h>" in f for f in rec["findings"])
    # rerunning continues: every run is skipped, the record rebuilt
    r2 = _xval("study", name, "--scale", "tiny", "--out", str(d), "--workers", "2")
    assert r2.returncode == 0, r2.stderr[-2000:]
    assert "0 to run" in r2.stdout + r2.stderr


@pytest.mark.slow
def test_every_sweep_file_validates():
    from xval.sweep import load_sweep
    for name in study.STUDIES:
        for scale in ("tiny", "classroom", "reduced", "full"):
            plan = load_sweep(study.sweep_file(name, scale), [], workers=None)
            assert plan.runs
            if scale == "reduced":
                assert max(r.scene.particles.n for r in plan.runs) <= 600
            if scale == "classroom":  # <= 5 min on 2 cores at the measured rates, and it says what it cannot give
                assert study.STUDIES[name].cannot["classroom"]
                last = study.dry_run_text(name, "classroom", 2).splitlines()[-1]
                assert float(last.split("about ")[1].split(" core-min")[0]) <= 10.0, last


def test_the_committed_study_sweeps_are_what_make_sweeps_writes(tmp_path):
    """inputs/studies/*.toml are the record of inputs/studies/make_sweeps.py: rerun on a
    copy of inputs/, it writes the same files, byte for byte (hand edits drifted from it
    before: redundant Verlet-distance sets, inline bases without their base's d_ver)."""
    import shutil
    shutil.copytree(ROOT / "inputs", tmp_path / "inputs")
    for f in (tmp_path / "inputs" / "studies").glob("*.toml"):
        f.unlink()
    p = subprocess.run([sys.executable, str(tmp_path / "inputs" / "studies" / "make_sweeps.py")],
                       cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    want = sorted(f.name for f in (ROOT / "inputs" / "studies").glob("*.toml"))
    got = sorted(f.name for f in (tmp_path / "inputs" / "studies").glob("*.toml"))
    assert got == want
    for name in want:
        assert ((tmp_path / "inputs" / "studies" / name).read_text()
                == (ROOT / "inputs" / "studies" / name).read_text()), name


@pytest.mark.slow
def test_classroom_shear_rate_sweep_fits_mu_of_I_with_errors(tmp_path):
    """The classroom scale gives a real finding with an honest error (issue 28 item 3): the shear-rate
    sweep's mu(I*) fitted with errors on both parameters, and the record says what it cannot give.
    (The student's `--scale tiny` gave 'mu(I*) not fitted (0 usable points for 2 parameters)'.)"""
    d = tmp_path / "srs"
    r = _xval("study", "shear_rate_sweep", "--scale", "classroom", "--out", str(d), "--workers", "2", "--quiet",
              timeout=1800)
    assert r.returncode == 0, r.stderr[-2000:]
    rec = json.loads((d / "study.json").read_text())
    assert rec["cannot"] == study.STUDIES["shear_rate_sweep"].cannot["classroom"]
    f = rec["curve_fits"]["nscd mu"]
    assert f["success"] and all(math.isfinite(f["errors"][k]) and f["errors"][k] > 0 for k in ("c0", "c1"))
    assert any(x.startswith("nscd: mu(I*) = ") for x in rec["findings"])
