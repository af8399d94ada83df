"""``xval bench``: the work-precision sweep end to end (NSCD and LAMMPS on a 60-disk scene),
and its analysis (compare.bench) on synthetic summaries with known answers.

Default tier: one ``xval bench --quick`` of 8 short runs on inputs/bench/tiny.toml (about two
minutes on the 2-core machine), the rest without any engine.
"""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from compare import bench as cb
from xval.cli import main

from ..conftest import ROOT

TINY = ROOT / "inputs" / "bench" / "tiny.toml"


# --------------------------------------------------------------------------
# end to end
# --------------------------------------------------------------------------

@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench") / "b"
    p = subprocess.run([sys.executable, "-m", "xval.cli", "bench", str(TINY), "--out", str(out), "--quick",
                        "--quiet"], cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert p.returncode == 0, p.stderr[-3000:]
    return out, json.loads((out / "bench.json").read_text())


def test_quick_bench_writes_points_of_both_methods(quick):
    out, rep = quick
    pts = rep["points"]
    assert len(pts) >= 6 and {p["engine"] for p in pts} == {"nscd", "lammps"}
    assert sum(p["engine"] == "nscd" for p in pts) == 4 and sum(p["engine"] == "lammps" for p in pts) == 4
    for p in pts:
        assert p["cost"] > 0
        assert set(p["errors"]) == set(cb.QUANTITIES) | {"v_x_profile_L2"}
        for q in ("mu", "phi", "z", "z_raw"):
            assert p["errors"][q]["bias"] is not None, (p["point"], q)
        assert p["max_overlap"] > 0
        # summary.json's max_overlap is already in d: a few per cent at most at kappa >= 1e3
        # (divided by d once more it read 0.56-0.64 "d" at kappa 1e3)
        assert 0 < p["max_overlap_per_d"] < 0.05, (p["point"], p["max_overlap_per_d"])
        assert p["load"]["load1_mean"] is not None and p["load"]["runnable_mean"] is not None
    assert (out / "bench.png").stat().st_size > 10_000
    md = (out / "bench.md").read_text()
    assert "## Settings for a target accuracy" in md and "target on mu" in md and "target on phi" in md
    m = rep["machine"]
    assert m["workers"] == 1 and len(m["loadavg_before"]) == 3 and m["cores_available"] >= 1
    assert rep["versions"]["lammps"]["engine_version"]


def test_quick_bench_cost_and_bias_read_back_from_the_summaries(quick):
    """cost = shear wall time / (disks * strain); bias = value - the tightest NSCD setting's."""
    out, rep = quick
    idx = json.loads((out / "sweep" / "sweep.json").read_text())
    summ = {(r["engine"], r["point"]): json.loads((out / "sweep" / r["summary"]).read_text())
            for r in idx["runs"]}
    ref = [p for p in rep["points"] if p["is_reference"]]
    assert len(ref) == 1 and ref[0]["engine"] == "nscd"
    dts = {p["resolution"]["dt"] for p in rep["points"] if p["engine"] == "nscd"}
    tols = {p["resolution"]["tolerance"] for p in rep["points"] if p["engine"] == "nscd"}
    assert ref[0]["resolution"]["dt"] == min(dts) == 0.5e-4 and ref[0]["resolution"]["tolerance"] == min(tols)
    sr = summ[("nscd", ref[0]["point"])]
    for p in rep["points"]:
        s = summ[(p["engine"], p["point"])]
        assert p["cost"] == pytest.approx(s["wall_time_s"] / (s["n_particles"] * s["strain"]), rel=1e-12)
        assert s["strain"] == pytest.approx(0.6, rel=1e-2)
        if not p["is_reference"]:
            assert p["errors"]["mu"]["bias"] == pytest.approx(s["mu"] - sr["mu"], abs=1e-12)
            assert p["errors"]["phi"]["bias"] == pytest.approx(s["phi"] - sr["phi"], abs=1e-12)
        # the energy balance: NSCD closes it to rounding; MD within its sampling error (the
        # dissipation sampled at the few frames of a strain-0.6 run: an error of 5-20 %)
        ec = p["closure"]["energy"]
        assert ec["status"] == "ok"
        if p["engine"] == "nscd":
            assert ec["relative"] < 1e-10 and ec["estimator"] == "summed per step"
        else:
            assert ec["estimator"] == "sampled dissipation rate"
            errs = [v for v in ec["err"] if v is not None]
            assert ec["relative"] < (3 * max(errs) if errs else 0.3), ec
        # the MD runs really ran at the grid's kappa and dt_fraction
        if p["engine"] == "lammps":
            assert s["engine_physics"]["kappa"] == p["settings"]["md.stiffness"]
            assert s["engine_physics"]["dt_fraction"] == p["settings"]["md.dt_fraction"]
    # a stiffer MD contact overlaps less (max overlap ~ 1/kappa at the same load)
    ov = {p["settings"]["md.stiffness"]: p["max_overlap_per_d"] for p in rep["points"]
          if p["engine"] == "lammps" and p["settings"]["md.dt_fraction"] == 0.02}
    assert ov[1e4] < 0.5 * ov[1e3]


@pytest.mark.parametrize("argv, msg", [
    (["--axis", "nscd.theta=0.5,1"], "not a bench axis"),
    (["--axis", "nscd.dt=fast"], "not a number"),
    (["--axis", "nscd.dt=-1e-4,1e-4"], "nscd.dt"),
    (["--axis", "nscd.extrapolate_every=1,4"], "extrapolate_every"),
    (["--engines", "gromacs"], "unknown engine"),
    (["--set", "particles.n=-3"], "particles.n"),
])
def test_bad_input_exits_2_with_one_line_and_writes_nothing(tmp_path, capsys, argv, msg):
    out = tmp_path / "b"
    rc = main(["bench", str(TINY), "--out", str(out), "--quick", *argv])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and msg in err and len(err.splitlines()) == 1, err
    assert not out.exists()


def test_a_scene_that_fails_to_load_exits_2(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[particles]\nn = 'many'\n")
    for scene in (bad, tmp_path / "missing.toml"):
        rc = main(["bench", str(scene), "--out", str(tmp_path / "b"), "--quick"])
        err = capsys.readouterr().err.strip()
        assert rc == 2 and len(err.splitlines()) == 1, err
    assert not (tmp_path / "b").exists()


# --------------------------------------------------------------------------
# the analysis on synthetic summaries (known answers)
# --------------------------------------------------------------------------

def _fake_sweep(root: Path, runs: list[dict]) -> Path:
    """A sweep directory with the given runs: {engine, point, settings, summary, scene}."""
    d = root / "sweep"
    entries = []
    for r in runs:
        rid = f"{r['engine']}/{r['point']}/seed1"
        (d / rid).mkdir(parents=True)
        (d / rid / "summary.json").write_text(json.dumps(r["summary"]))
        (d / rid / "scene.toml").write_text(r["scene"])
        entries.append({"id": rid, "engine": r["engine"], "point": r["point"], "settings": r["settings"],
                        "status": "done", "summary": f"{rid}/summary.json", "dir": rid})
    (d / "sweep.json").write_text(json.dumps({"runs": entries}))
    return d


def _summary(engine, mu, phi, err, wall=10.0, n=100, strain=2.0, kappa=None, dtf=None, z=3.0):
    s = {"engine": engine, "n_particles": n, "strain": strain, "wall_time_s": wall, "d_nominal": 0.015,
         "max_overlap": 1e-4, "mu_wall": mu, "mu_wall_err": err, "sigma_yy": 1e4, "sigma_yy_err": 50.0,
         "version": {"xval": "t"}}
    for q, v in (("mu", mu), ("phi", phi), ("z", z), ("z_raw", z - 0.4), ("gamma_dot_star_ratio", 1.0),
                 ("I_center", 0.01)):
        s[q], s[q + "_err"], s[q + "_neff"] = v, err, 50.0
    if kappa is not None:
        s["engine_physics"] = {"kappa": kappa, "dt_fraction": dtf}
    return s


def test_analysis_reference_biases_rigid_limit_and_ratio(tmp_path):
    """NSCD: mu = 0.30 at the tightest setting, 0.309 and 0.34 at coarser ones; LAMMPS:
    mu = 0.30 + 50/kappa exactly (rigid limit 0.30, agreeing with NSCD's), costs known."""
    nscd_scene = "[loading]\npressure = 10000.0\n[nscd]\ndt = {dt}\ntolerance = {tol}\niter_max = 200\n" \
                 "extrapolate_every = 4\n"
    md_scene = "[loading]\npressure = 10000.0\n[md]\nstiffness = {k}\ndt_fraction = 0.02\n"
    runs = []
    for i, (dt, tol, mu, wall) in enumerate([(5e-5, 1e-4, 0.30, 40.0), (1e-4, 1e-3, 0.309, 10.0),
                                             (2e-4, 1e-2, 0.34, 4.0)]):
        runs.append({"engine": "nscd", "point": f"p{i}", "settings": {"nscd.dt": dt, "nscd.tolerance": tol},
                     "summary": _summary("nscd", mu, 0.80 + (mu - 0.30), 0.001, wall=wall),
                     "scene": nscd_scene.format(dt=dt, tol=tol)})
    for i, (k, wall) in enumerate([(1e3, 30.0), (1e4, 90.0), (1e5, 300.0)]):
        mu = 0.30 + 50.0 / k
        runs.append({"engine": "lammps", "point": f"p{i}", "settings": {"md.stiffness": k},
                     "summary": _summary("lammps", mu, 0.80 - 5.0 / k, 0.001, wall=wall, kappa=k, dtf=0.02),
                     "scene": md_scene.format(k=k)})
    rep = cb.analyse(_fake_sweep(tmp_path, runs))
    pts = {(p["engine"], p["point"]): p for p in rep["points"]}
    assert rep["reference"]["used"] == "nscd" and rep["reference"]["point"] == "p0"
    assert pts[("nscd", "p0")]["is_reference"]
    assert pts[("nscd", "p1")]["errors"]["mu"]["bias"] == pytest.approx(0.009)
    assert pts[("nscd", "p1")]["errors"]["mu"]["err"] == pytest.approx(math.sqrt(2) * 0.001)
    assert pts[("lammps", "p0")]["errors"]["mu"]["bias"] == pytest.approx(0.05)
    assert pts[("nscd", "p1")]["cost"] == pytest.approx(10.0 / (100 * 2.0))
    # the rigid limit: y = a + b / kappa fitted exactly
    rl = rep["references"]["md_rigid_lammps"]["quantities"]["mu"]
    assert rl["value"] == pytest.approx(0.30, abs=1e-9) and rl["form"] == "1/kappa"
    ag = rep["reference_agreement"]["md_rigid_lammps"]["mu"]
    assert abs(ag["diff"]) < 1e-9
    # closures: mu_wall = mu, sigma_yy = P + 0: both closed
    assert pts[("nscd", "p1")]["closure"]["mu_minus_mu_wall"]["value"] == pytest.approx(0.0)
    assert pts[("nscd", "p1")]["closure"]["sigma_yy_minus_pressure"]["value"] == pytest.approx(0.0)
    # target 0.02 on mu: NSCD p1 (|0.009| + 2 sqrt2 0.001 = 0.0118), MD kappa 1e4 (0.005 + 0.0028):
    # costs 0.05 and 0.45 s per disk per strain -> ratio 9
    row = next(r for r in rep["targets"]["mu"] if r["target"] == 0.02)
    assert row["engines"]["nscd"]["point"] == "p1" and row["engines"]["lammps"]["point"] == "p1"
    assert row["ratio_md_over_nscd"]["lammps"] == pytest.approx(9.0)
    # target 0.01: NSCD p1's bias alone (0.009) is below it, not with its error bars
    row = next(r for r in rep["targets"]["mu"] if r["target"] == 0.01)
    assert row["engines"]["nscd"] is None and row["ratio_md_over_nscd"]["lammps"] is None
    row = next(r for r in rep["targets"]["mu"] if r["target"] == 0.005)
    assert row["engines"]["nscd"] is None and row["engines"]["lammps"]["point"] == "p2"
    # the other reference: the MD rigid limit
    rep2 = cb.analyse(tmp_path / "sweep", reference="md_rigid")
    p0 = next(p for p in rep2["points"] if p["engine"] == "nscd" and p["point"] == "p0")
    assert not p0["is_reference"] and abs(p0["errors"]["mu"]["bias"]) < 1e-9
    cb.write_outputs({**rep, "machine": {}}, tmp_path)
    assert (tmp_path / "bench.png").exists() and json.loads((tmp_path / "bench.json").read_text())["points"]


def test_replicas_errors_fall_back_on_their_scatter():
    assert cb._mean_err([1.0, 3.0], [0.1, 0.1]) == pytest.approx((2.0, math.sqrt(0.02) / 2))
    v, e = cb._mean_err([1.0, 3.0], [math.nan, 0.1])
    assert v == 2.0 and e == pytest.approx(np.std([1.0, 3.0], ddof=1) / math.sqrt(2))
    assert math.isnan(cb._mean_err([1.0], [math.nan])[1])


def test_profile_l2_of_a_known_shift_on_other_bins():
    y = np.linspace(-3, 3, 13)
    yr = np.linspace(-3, 3, 25)
    ref = (yr, 0.3 * yr, np.full(25, 0.01))
    l2, noise = cb._l2((y, 0.3 * y + 0.05, np.full(13, 0.02)), ref)
    assert l2 == pytest.approx(0.05, rel=1e-9) and noise == pytest.approx(math.sqrt(0.0005))
    assert cb._l2((y, 0.3 * y, None), ref) == (pytest.approx(0.0, abs=1e-12), pytest.approx(math.nan, nan_ok=True))


def test_pareto_front():
    costs = [1.0, 2.0, 3.0, 0.5, 4.0, math.nan]
    errs = [0.1, 0.05, 0.07, 0.2, 0.01, 0.0]
    assert cb.pareto_front(costs, errs) == [3, 0, 1, 4]


def test_load_of_a_run_is_the_mean_over_its_interval():
    from datetime import datetime, timezone
    iso = lambda t: datetime.fromtimestamp(t, timezone.utc).isoformat(timespec="milliseconds")
    samples = [(100.0 + i, float(i), i % 3) for i in range(20)]
    runs = [{"started": iso(102.0), "ended": iso(105.0)}, {"started": None, "ended": None}]
    ld = cb._run_load(runs, samples)
    assert ld["per_run"][0]["load1"] == pytest.approx(3.5) and ld["per_run"][0]["runnable"] == pytest.approx(1.25)
    assert math.isnan(ld["per_run"][1]["load1"]) and ld["load1_mean"] == pytest.approx(3.5)


def test_dry_run_lists_the_quick_grid_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "b"
    assert main(["bench", str(TINY), "--out", str(out), "--quick", "--dry-run"]) == 0
    text = capsys.readouterr().out
    assert text.count(" fresh ") == 8 and "nscd/p000_dt-5e-05_tolerance-0.0001/seed1" in text
    assert "lammps/p003_stiffness-10000_dt_fraction-0.05/seed1" in text and not out.exists()
