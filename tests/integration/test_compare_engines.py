"""`xval compare` on real engines: softer MD contacts and a wrong friction are caught.

Five samples (seeds) of one small scene (100 disks, I_e = 0.05, strain 3,
averages from strain 1) run in NSCD and in LAMMPS at kappa = 100 (same sample
and physics hashes, much softer contacts), and in frictionless LAMMPS (another
physics: paired on purpose with --pairs). Runs this short are too short for
their own error of phi (n < 20 tau): the verdict then uses the scatter of the
paired differences over the samples (compare.judge), which is what decides.
Slow tier (15 runs, about 3 minutes on 2 cores): the default tier judges a real
NSCD run against the stored LAMMPS reference (test_reference.py) and the
verdict logic on synthetic summaries (tests/unit/test_compare_judge.py).
"""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from md_reference import lammps as L

pytestmark = [pytest.mark.slow, pytest.mark.needs_lammps,
              pytest.mark.skipif(not L.available(), reason="PyPI lammps (with mpich) not importable")]

SCENE = """
[scene]
name = "compare-engines"
seed = 5
[particles]
n = 100
d_min = 0.010
d_max = 0.020
[walls]
roughness_ratio = 0.5
spacing_factor = 1.7
bottom = "counter"
[geometry]
length = 12
height = 20
[compression]
max_wall_speed = 0.5
settle_tolerance = 1e-2
[loading]
pressure = 10000.0
inertial_number = 0.05
[run]
strain = 3.0
steady_from = 1.0
output_every = 0.02
[md]
stiffness = 1e3
restitution = 0.1
"""

SWEEP = """
[sweep]
name = "{name}"
base = "scene.toml"
engines = {engines}
replicas = 5
set = {sets}
"""


def _main(argv):
    from xval.cli import main
    return main([str(a) for a in argv])


@pytest.fixture(scope="module")
def sweeps(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("compare_engines")
    (tmp / "scene.toml").write_text(SCENE)
    (tmp / "soft.toml").write_text(SWEEP.format(name="soft", engines='["nscd", "lammps"]',
                                                sets='["md.stiffness=100.0"]'))
    (tmp / "rough.toml").write_text(SWEEP.format(name="rough", engines='["lammps"]',
                                                 sets='["particles.friction=0.0"]'))
    for name in ("soft", "rough"):
        rc = _main(["sweep", tmp / f"{name}.toml", "--out", tmp / name, "--quiet"])
        assert rc == 0, name
    return tmp


def _report(d: Path) -> dict:
    return json.loads((d / "report.json").read_text())


def test_softer_md_contacts_fail_on_phi(sweeps, capsys):
    out = sweeps / "rep_soft"
    rc = _main(["compare", sweeps / "soft", "--out", out, "--quiet"])
    err = capsys.readouterr().err
    rep = _report(out)
    st = {r["quantity"]: r["status"] for r in rep["table"]}
    assert rc == 1 and st["phi"] == "fail", st
    assert "phi (nscd vs lammps) fail" in err
    q = rep["points"][0]["quantities"]["phi"]
    assert q["n_samples"] == 5
    # the kappa = 100 packing is denser: overlaps of ~1 % of d
    assert q["method"]["diff"] < -0.01
    # like-for-like notes: MD e = 0.1 against NSCD e = 0
    assert any("restitution" in n for n in rep["notes"])
    # every run's energy balance in the run table: NSCD's identity, LAMMPS's sampled estimate
    eb = {r["engine"]: r["energy_balance"] for r in rep["runs"].values()}
    assert eb["nscd"]["estimator"] == "summed per step" and abs(eb["nscd"]["closure"]) < 1e-10
    assert eb["lammps"]["estimator"] == "sampled dissipation rate" and eb["lammps"]["status"] == "ok"
    assert "sampled dissipation rate" in (out / "report.html").read_text()


def test_frictionless_md_paired_on_purpose_fails_on_mu(sweeps, capsys):
    idx_n = json.loads((sweeps / "soft" / "sweep.json").read_text())
    idx_r = json.loads((sweeps / "rough" / "sweep.json").read_text())
    nscd = sorted(str(sweeps / "soft" / r["dir"]) for r in idx_n["runs"] if r["engine"] == "nscd")
    rough = sorted(str(sweeps / "rough" / r["dir"]) for r in idx_r["runs"])
    assert len(nscd) == len(rough) == 5
    dirs = nscd + rough  # run directories; their labels are these paths (names repeat)
    # without --pairs: different physics, refused with one line
    rc = _main(["compare", *dirs, "--out", sweeps / "rep_refused"])
    assert rc == 2 and "--pairs" in capsys.readouterr().err
    pairs = sweeps / "pairs.toml"
    pairs.write_text("pairs = [" + ", ".join(f'["{a}", "{b}"]' for a, b in zip(nscd, rough)) + "]\n")
    out = sweeps / "rep_rough"
    rc = _main(["compare", *dirs, "--pairs", pairs, "--out", out, "--quiet"])
    rep = _report(out)
    st = {r["quantity"]: r["status"] for r in rep["table"]}
    assert rc == 1 and st["mu"] == "fail", st
    # frictionless disks flow at a much lower mu than frictional ones (NSCD - MD > 0)
    assert rep["points"][0]["quantities"]["mu"]["method"]["diff"] > 0.05
