"""Pairing runs on one sample, and the verdict table over points (synthetic summaries)."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from compare.judge import CompareInputError, load_runs, pair_runs, judge
from compare.verdict import Tolerance


#: the contact physics each engine reports when run like for like (e 0.1, disc inertia)
LIKE = {"nscd": {"restitution": 0.1, "activation": "closed", "inertia_factor": 0.5, "dt": 1e-4},
        "lammps": {"e_target": 0.1, "inertia_factor": 0.5, "tangential_damping_ratio": 0.5,
                   "normal_damping": "coeff_restitution (one zeta for every pair)"},
        "liggghts": {"e_target": 0.1, "inertia_factor": 0.4, "tangential_damping_ratio": 0.0,
                     "normal_damping": "gamman per mass-class pair"}}


def summary(engine, sample, physics, physics_of=None, **vals):
    s = {"engine": engine, "sample_hash": sample, "physics_hash": physics,
         "engine_hash": engine + "-h", "I_nominal": 0.01,
         "engine_physics": dict(physics_of or LIKE[engine]), "not_honoured": []}
    for k, (v, e, n) in vals.items():
        s[k], s[k + "_err"], s[k + "_neff"] = v, e, n
    return s


def write_run(root, name, s):
    d = root / name
    d.mkdir(parents=True)
    (d / "summary.json").write_text(json.dumps(s))
    return d


TOL = {"mu": Tolerance("mu", abs=0.02), "phi": Tolerance("phi", abs=0.003)}


def test_verdicts_on_known_differences(tmp_path):
    # point 1: mu agrees tightly (pass); phi differs by 0.01 (fail)
    write_run(tmp_path, "n1", summary("nscd", "s1", "P1", mu=(0.280, 0.002, 60), phi=(0.810, 0.0005, 60)))
    write_run(tmp_path, "l1", summary("lammps", "s1", "P1", mu=(0.282, 0.002, 60), phi=(0.800, 0.0005, 60)))
    runs = load_runs([tmp_path / "n1", tmp_path / "l1"])
    pairs = pair_runs(runs)
    assert len(pairs) == 1 and pairs[0].a.engine == "nscd" and pairs[0].b.engine == "lammps"
    rep = judge(pairs, TOL)
    st = {r["quantity"]: r["status"] for r in rep["table"]}
    assert st == {"mu": "pass", "phi": "fail"}
    assert rep["verdict"] == "fail"
    assert all(r["like_for_like"] and r["in_verdict"] for r in rep["table"])
    assert not rep["notes"]


def test_unlike_pairs_are_labelled_and_left_out_of_the_verdict(tmp_path):
    """NSCD at e = 0 against MD at e = 0.1: the rows say so and the overall verdict
    ignores them unless allow_unlike."""
    e0 = {**LIKE["nscd"], "restitution": 0.0}
    write_run(tmp_path, "n1", summary("nscd", "s1", "P1", e0, mu=(0.280, 0.002, 60), phi=(0.810, 0.0005, 60)))
    write_run(tmp_path, "l1", summary("lammps", "s1", "P1", mu=(0.282, 0.002, 60), phi=(0.800, 0.0005, 60)))
    pairs = pair_runs(load_runs([tmp_path / "n1", tmp_path / "l1"]))
    rep = judge(pairs, TOL)
    assert {r["quantity"]: r["status"] for r in rep["table"]} == {"mu": "pass", "phi": "fail"}
    assert all(not r["like_for_like"] and not r["in_verdict"] for r in rep["table"])
    assert "restitution nscd 0 vs lammps 0.1" in rep["table"][0]["unlike"]
    assert rep["points"][0]["like_for_like"] is False
    assert rep["verdict"] == "inconclusive" and "no like-for-like pair" in rep["verdict_reason"]
    assert any("not like for like (restitution nscd 0 vs lammps 0.1)" in n for n in rep["notes"])
    assert "restitution" in {d["key"] for d in rep["pairs"][0]["settings_differ"]}
    assert judge(pairs, TOL, allow_unlike=True)["verdict"] == "fail"


def test_descriptive_quantities_never_decide(tmp_path):
    """z (frame coordination, defined differently by the methods) fails grossly while mu
    passes: the overall verdict is pass, the z row is shown as descriptive."""
    tol = {"mu": Tolerance("mu", abs=0.02), "z": Tolerance("z", abs=0.1)}
    write_run(tmp_path, "n1", summary("nscd", "s1", "P1", mu=(0.280, 0.002, 60), z=(3.2, 0.01, 60)))
    write_run(tmp_path, "l1", summary("lammps", "s1", "P1", mu=(0.281, 0.002, 60), z=(2.8, 0.01, 60)))
    rep = judge(pair_runs(load_runs([tmp_path / "n1", tmp_path / "l1"])), tol)
    rows = {r["quantity"]: r for r in rep["table"]}
    assert rows["z"]["status"] == "fail" and rows["z"]["kind"] == "descriptive"
    assert not rows["z"]["in_verdict"] and rows["mu"]["in_verdict"]
    assert rep["verdict"] == "pass"


def test_intersection_union_over_points(tmp_path):
    paths = []
    for k, (mu_a, err) in enumerate([(0.280, 0.002), (0.281, 0.002), (0.29, 0.012)]):
        paths.append(write_run(tmp_path, f"n{k}", summary("nscd", f"s{k}", f"P{k}", mu=(mu_a, err, 50))))
        paths.append(write_run(tmp_path, f"l{k}", summary("lammps", f"s{k}", f"P{k}", mu=(0.280, err, 50))))
    rep = judge(pair_runs(load_runs(paths)), {"mu": TOL["mu"]})
    assert len(rep["points"]) == 3
    st = [p["quantities"]["mu"]["method"]["status"] for p in rep["points"]]
    assert sorted(st) == ["inconclusive", "pass", "pass"]
    assert rep["table"][0]["status"] == "inconclusive" and rep["verdict"] == "inconclusive"
    assert rep["table"][0]["worst"]["status"] == "inconclusive"


def test_replicas_are_paired_differences_and_material_means(tmp_path):
    paths = []
    # three samples of one physics; quenched disorder moves both engines alike (+-0.01)
    for k, shift in enumerate([-0.01, 0.0, 0.01]):
        paths.append(write_run(tmp_path, f"n{k}", summary("nscd", f"s{k}", "P", mu=(0.28 + shift, 0.003, 40))))
        paths.append(write_run(tmp_path, f"l{k}", summary("lammps", f"s{k}", "P", mu=(0.281 + shift, 0.003, 40))))
    rep = judge(pair_runs(load_runs(paths)), {"mu": TOL["mu"]})
    q = rep["points"][0]["quantities"]["mu"]
    m = q["method"]
    assert q["n_samples"] == 3
    assert m["diff"] == pytest.approx(-0.001)
    assert m["diff_err"] == pytest.approx(math.sqrt(3 * 2 * 0.003 ** 2) / 3)
    # paired: the disorder cancels (differences all -0.001), the material test sees it
    assert q["diff_scatter_err"] == pytest.approx(0.0, abs=1e-12)
    assert q["material"]["diff_err"] == pytest.approx(math.sqrt(2) * 0.01 / math.sqrt(3))
    assert m["status"] == "pass"


def test_unpaired_runs_are_refused_unless_named(tmp_path):
    a = write_run(tmp_path, "n", summary("nscd", "s1", "P", mu=(0.28, 0.002, 50)))
    b = write_run(tmp_path, "l", summary("lammps", "s2", "P", mu=(0.285, 0.002, 50)))
    runs = load_runs([a, b])
    with pytest.raises(CompareInputError, match="no run of another engine on the sample"):
        pair_runs(runs)
    pairs = pair_runs(runs, pairs=[("n", "l")])
    assert pairs[0].explicit
    assert judge(pairs, {"mu": TOL["mu"]})["table"][0]["status"] == "pass"
    with pytest.raises(CompareInputError, match="unknown run 'x'"):
        pair_runs(runs, pairs=[("n", "x")])


def test_bad_inputs(tmp_path):
    with pytest.raises(CompareInputError, match="no such file"):
        load_runs([tmp_path / "nope"])
    (tmp_path / "empty").mkdir()
    with pytest.raises(CompareInputError, match="not a run directory"):
        load_runs([tmp_path / "empty"])
    a = write_run(tmp_path, "n", summary("nscd", "s1", "P"))
    with pytest.raises(CompareInputError, match="at least two runs"):
        pair_runs(load_runs([a]))
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "summary.json").write_text("{")
    with pytest.raises(CompareInputError, match="not valid JSON"):
        load_runs([bad])


def test_sweep_and_reference_sources(tmp_path):
    sw = tmp_path / "sw"
    r1 = write_run(sw, "nscd/p0/r0", summary("nscd", "s1", "P", mu=(0.28, 0.002, 50)))
    write_run(sw, "lammps/p0/r0", summary("lammps", "s1", "P", mu=(0.28, 0.002, 50)))
    (sw / "sweep.json").write_text(json.dumps({"runs": [
        {"status": "done", "summary": "nscd/p0/r0/summary.json"},
        {"status": "done", "summary": str(sw / "lammps/p0/r0/summary.json")},
        {"status": "failed", "summary": None}]}))
    runs = load_runs([sw])
    assert sorted(r.engine for r in runs) == ["lammps", "nscd"] and r1.exists()
    ref = tmp_path / "ref"
    ref.mkdir()
    (ref / "reference.json").write_text(json.dumps({"runs": [
        {"label": "lmp-I0.01", "summary": summary("lammps", "s9", "P9", mu=(0.3, 0.002, 50))}]}))
    n = write_run(tmp_path, "n9", summary("nscd", "s9", "P9", mu=(0.35, 0.002, 50)))
    rep = judge(pair_runs(load_runs([n, ref])), {"mu": TOL["mu"]})
    assert rep["verdict"] == "fail"


def _cli(argv, capsys):
    from xval.cli import main
    rc = main(argv)
    return rc, capsys.readouterr()


def test_xval_compare_exit_codes_and_report(tmp_path, capsys):
    n = write_run(tmp_path, "n", summary("nscd", "s1", "P", mu=(0.280, 0.002, 60), phi=(0.810, 0.0005, 60)))
    l = write_run(tmp_path, "l", summary("lammps", "s1", "P", mu=(0.281, 0.002, 60), phi=(0.8101, 0.0005, 60)))
    tol = tmp_path / "tol.toml"
    tol.write_text("[mu]\nabs = 0.02\n[phi]\nabs = 0.003\n")
    rc, io = _cli(["compare", str(n), str(l), "--tolerances", str(tol), "--out", str(tmp_path / "rep")], capsys)
    assert rc == 0, io.err
    rep = json.loads((tmp_path / "rep" / "report.json").read_text())
    assert rep["verdict"] == "pass" and {r["quantity"] for r in rep["table"]} == {"mu", "phi"}
    page = (tmp_path / "rep" / "report.html").read_text()
    assert "verdict-table" in page and "data:image/png;base64," in page
    # a failing quantity: exit 1, the line names it
    l2 = write_run(tmp_path, "l2", summary("lammps", "s2", "P", mu=(0.281, 0.002, 60), phi=(0.80, 0.0005, 60)))
    n2 = write_run(tmp_path, "n2", summary("nscd", "s2", "P", mu=(0.280, 0.002, 60), phi=(0.81, 0.0005, 60)))
    rc, io = _cli(["compare", str(n2), str(l2), "--tolerances", str(tol), "--out", str(tmp_path / "r2")], capsys)
    assert rc == 1 and "phi (nscd vs lammps) fail" in io.err and "mu (" not in io.err
    # an interval straddling the margin: exit 3, the printout names the next step
    l3 = write_run(tmp_path, "l3", summary("lammps", "s3", "P", mu=(0.292, 0.006, 60), phi=(0.81, 0.0005, 60),
                                           strain=(4.0, 0, 0), wall_time_s=(120.0, 0, 0)))
    n3 = write_run(tmp_path, "n3", summary("nscd", "s3", "P", mu=(0.282, 0.006, 60), phi=(0.81, 0.0005, 60),
                                           strain=(4.0, 0, 0), wall_time_s=(40.0, 0, 0)))
    rc, io = _cli(["compare", str(n3), str(l3), "--tolerances", str(tol), "--out", str(tmp_path / "r3")], capsys)
    assert rc == 3 and "verdict inconclusive: mu (nscd vs lammps) inconclusive" in io.err
    assert "verdict: inconclusive" in io.out and "next steps:" in io.out
    assert "mu (nscd vs lammps): extend to strain" in io.out


@pytest.mark.parametrize("make,word", [
    (lambda t: [str(t / "nope")], "no such file"),
    (lambda t: [str(t / "n"), str(t / "lx")], "no run of another engine"),
    (lambda t: [str(t / "n"), str(t / "l"), "--tolerances", str(t / "missing.toml")], "no such file"),
    (lambda t: [str(t / "n"), str(t / "l"), "--pairs", str(t / "pairs.toml")], "expected only pairs"),
])
def test_xval_compare_bad_input(tmp_path, capsys, make, word):
    write_run(tmp_path, "n", summary("nscd", "s1", "P", mu=(0.28, 0.002, 60)))
    write_run(tmp_path, "l", summary("lammps", "s1", "P", mu=(0.28, 0.002, 60)))
    write_run(tmp_path, "lx", summary("lammps", "s9", "P", mu=(0.28, 0.002, 60)))
    (tmp_path / "pairs.toml").write_text('pairs = [["n"]]\n')
    rc, io = _cli(["compare", *make(tmp_path), "--out", str(tmp_path / "rep")], capsys)
    assert rc == 2 and word in io.err and io.err.count("\n") == 1
    assert not (tmp_path / "rep").exists()


def _kappa_runs(tmp_path, law, kappas, nscd_phi, err=2e-4):
    paths = [write_run(tmp_path, "n", summary("nscd", "s1", "P", phi=(nscd_phi, err, 80)))]
    for k in kappas:
        s = summary("lammps", "s1", "P", phi=(law(k), err, 80))
        s["engine_hash"] = f"lmp-{k:g}"
        s["engine_physics"]["kappa"] = k
        paths.append(write_run(tmp_path, f"l{k:g}", s))
    return paths


def test_rigid_limit_extrapolation_is_tested_against_nscd(tmp_path):
    """MD phi = 0.812 - 30/kappa: the softest runs fail per kappa, the limit passes."""
    law = lambda k: 0.812 - 30.0 / k  # noqa: E731
    paths = _kappa_runs(tmp_path, law, [1e3, 3e3, 1e4, 1e5], 0.812)
    runs = load_runs(paths)
    per_kappa = judge(pair_runs(runs), {"phi": Tolerance("phi", abs=0.003)})
    st = {p["kappa"]: p["quantities"]["phi"]["method"]["status"] for p in per_kappa["points"]}
    assert st[1e3] == "fail" and st[1e5] == "pass"  # 0.03 off at kappa 1e3
    assert per_kappa["table"][0]["status"] == "fail"
    rl = per_kappa["rigid_limit"][0]
    assert rl["best_form"] == "1/kappa" and rl["forms_distinguishable"]
    lim = rl["fits"]["1/kappa"]["limit"]
    assert abs(lim["value"] - 0.812) < 3 * lim["err"]
    rep = judge(pair_runs(runs), {"phi": Tolerance("phi", abs=0.003, applies="rigid_limit")})
    assert rep["table"][0]["status"] == "pass" and rep["table"][0]["points"] == 1
    # an NSCD value off the limit by 0.01 fails the rigid-limit test
    rep = judge(pair_runs(load_runs(_kappa_runs(tmp_path / "b", law, [1e3, 3e3, 1e4, 1e5], 0.822))),
                {"phi": Tolerance("phi", abs=0.003, applies="rigid_limit")})
    assert rep["table"][0]["status"] == "fail"


def test_rigid_limit_tells_the_sqrt_law(tmp_path):
    law = lambda k: 3.10 - 20.0 / np.sqrt(k)  # noqa: E731
    rep = judge(pair_runs(load_runs(_kappa_runs(tmp_path, law, [1e3, 3e3, 1e4, 3e4, 1e5], 3.1))),
                {"phi": Tolerance("phi", abs=0.05, applies="rigid_limit")})
    rl = rep["rigid_limit"][0]
    assert rl["best_form"] == "1/sqrt(kappa)"
    assert rl["fits"]["1/kappa"]["p_value"] < 1e-3 < rl["fits"]["1/sqrt(kappa)"]["p_value"]


def test_runs_too_short_for_their_own_errors_fall_back_on_the_paired_scatter(tmp_path):
    paths = []
    for k, shift in enumerate([-0.004, 0.0, 0.004, 0.002]):
        na = summary("nscd", f"s{k}", "P", phi=(0.800 + shift, None, 3.0))
        nb = summary("lammps", f"s{k}", "P", phi=(0.830 + shift + 0.001 * (k % 2), None, 2.0))
        paths += [write_run(tmp_path, f"n{k}", na), write_run(tmp_path, f"l{k}", nb)]
    runs = load_runs(paths)
    rep = judge(pair_runs(runs), {"phi": TOL["phi"]})
    q = rep["points"][0]["quantities"]["phi"]
    assert "scatter of the paired differences over 4 samples" in q["used"]
    assert q["method"]["df"] == pytest.approx(3.0)
    assert rep["table"][0]["status"] == "fail"  # -0.03 +- ~0.001: decided without own errors
    # two samples are not enough to stand in: inconclusive
    rep = judge(pair_runs(load_runs(paths[:4])), {"phi": TOL["phi"]})
    assert rep["table"][0]["status"] == "inconclusive"


def test_dt_limit_on_the_nscd_side(tmp_path):
    """NSCD mu = 0.28 + 40 dt at dt = 5e-5 ... 4e-4 s against one MD run: the dt -> 0 limit."""
    paths = [write_run(tmp_path, "l", summary("lammps", "s1", "P", mu=(0.280, 0.001, 80)))]
    for dt in (5e-5, 1e-4, 2e-4, 4e-4):
        s = summary("nscd", "s1", "P", mu=(0.28 + 40 * dt, 0.001, 80))
        s["engine_hash"] = f"n-{dt:g}"
        s["engine_physics"]["dt"] = dt
        paths.append(write_run(tmp_path, f"n{dt:g}", s))
    rep = judge(pair_runs(load_runs(paths)), {"mu": Tolerance("mu", abs=0.01)})
    lim = rep["dt_limit"][0]
    assert lim["dt"] == [5e-5, 1e-4, 2e-4, 4e-4] and lim["linear_in_dt"]
    f = lim["fit"]["limit"]
    assert abs(f["value"] - 0.28) < 3 * f["err"]
    assert lim["verdict"]["status"] == "pass"
    # per-dt verdicts stay in the table: the coarsest (0.296) fails the 0.01 margin
    assert rep["table"][0]["status"] == "fail"


def test_a_sample_without_a_steady_value_is_left_out(tmp_path):
    paths = []
    for k in range(4):
        na = summary("nscd", f"s{k}", "P", phi=(0.800 + 0.002 * k, None, 3.0))
        nb = summary("lammps", f"s{k}", "P", phi=(None if k == 0 else 0.830 + 0.002 * k, None, 2.0))
        paths += [write_run(tmp_path, f"n{k}", na), write_run(tmp_path, f"l{k}", nb)]
    rep = judge(pair_runs(load_runs(paths)), {"phi": TOL["phi"]})
    q = rep["points"][0]["quantities"]["phi"]
    assert q["n_samples"] == 3 and q["dropped_samples"] == 1
    assert q["method"]["diff"] == pytest.approx(-0.03)


CURVE_TOL = {q: Tolerance(q, abs=m) for q, m in (("curve_mu_0", 0.02), ("curve_mu_b", 0.4),
                                                 ("curve_mu_at_I", 0.02), ("curve_phi_0", 0.003),
                                                 ("curve_phi_a", 0.06), ("curve_phi_at_I", 0.003))}


def _curve_runs(root, mu0_b, phi0_b=0.815, I_e=(0.005, 0.015, 0.03, 0.045)):
    """NSCD lands at I* = 0.8 I_e, LAMMPS at 1.2 I_e; both on exact lines mu0 + 1.5 I*,
    phi0 - 0.3 I*: a pointwise difference at one I_e mixes in the slope, the curves do not."""
    paths = []
    for k, I in enumerate(I_e):
        for eng, f, mu0, phi0 in (("nscd", 0.8, 0.26, 0.815), ("lammps", 1.2, mu0_b, phi0_b)):
            Is = f * I
            s = summary(eng, f"s{k}", f"P{k}", mu=(mu0 + 1.5 * Is, 0.002, 60),
                        phi=(phi0 - 0.3 * Is, 0.0004, 60), I_center=(Is, 0.02 * Is, 60))
            s["I_nominal"] = I
            paths.append(write_run(root, f"{eng}{k}", s))
    return paths


def test_curves_are_judged_through_parameters_and_matched_I(tmp_path):
    rep = judge(pair_runs(load_runs(_curve_runs(tmp_path / "same", 0.26))), CURVE_TOL)
    st = {r["quantity"]: r["status"] for r in rep["table"]}
    assert st == {q: "pass" for q in CURVE_TOL}, rep["table"]
    c = rep["curves"][0]
    assert c["points"] == 4 and c["engines"] == "nscd vs lammps"
    assert c["fits"]["mu:a"]["params"]["c0"] == pytest.approx(0.26, abs=1e-6)
    assert c["fits"]["mu:b"]["params"]["c1"] == pytest.approx(1.5, rel=1e-4)
    row = {r["quantity"]: r for r in rep["table"]}
    assert row["curve_mu_at_I"]["points"] == 4
    # the matched I* is the mean of both engines' I* at each point: 1.0 I_e
    assert sorted(m["I"] for m in c["matched"] if m["quantity"] == "curve_mu_at_I") == \
        pytest.approx([0.005, 0.015, 0.03, 0.045])
    # phi's slope a is reported with its sign (phi_0 - a I): +0.3
    assert row["curve_phi_a"]["worst"]["diff"] == pytest.approx(0.0, abs=1e-6)
    assert c["parameters"]["curve_phi_a"]["a"]["value"] == pytest.approx(0.3, rel=1e-4)
    assert c["parameters"]["curve_mu_b"]["b"]["value"] == pytest.approx(1.5, rel=1e-4)
    assert c["parameters"]["curve_mu_0"]["a"]["neff"] == 60  # exact lines: the points' counts
    # LAMMPS mu_0 higher by 0.04, phi_0 lower by 0.01: those parameters and the matched values fail
    rep = judge(pair_runs(load_runs(_curve_runs(tmp_path / "off", 0.30, 0.805))), CURVE_TOL)
    st = {r["quantity"]: r["status"] for r in rep["table"]}
    assert st["curve_mu_0"] == "fail" and st["curve_mu_at_I"] == "fail"
    assert st["curve_phi_0"] == "fail" and st["curve_phi_at_I"] == "fail"
    assert st["curve_mu_b"] == "pass" and st["curve_phi_a"] == "pass"
    assert {r["quantity"]: r for r in rep["table"]}["curve_mu_0"]["worst"]["diff"] == pytest.approx(-0.04, abs=1e-4)
    assert rep["curves"][0]["parameter_difference"]["mu"]["p_value"] < 1e-6


def test_curves_with_a_slope_off_by_its_margin_are_inconclusive_or_fail(tmp_path):
    # noisy slope: two points only have no residual dof; a doubled slope on wide errors
    paths = []
    for k, I in enumerate((0.01, 0.04)):
        for eng, b in (("nscd", 1.5), ("lammps", 1.9)):
            s = summary(eng, f"s{k}", f"P{k}", mu=(0.26 + b * I, 0.006, 30), I_center=(I, 0.05 * I, 30))
            paths.append(write_run(tmp_path, f"{eng}{k}", s))
    rep = judge(pair_runs(load_runs(paths)), {"curve_mu_b": CURVE_TOL["curve_mu_b"]})
    r = rep["table"][0]
    assert r["quantity"] == "curve_mu_b" and r["status"] == "inconclusive"
    assert r["worst"]["diff"] == pytest.approx(-0.4, abs=1e-3)


def test_a_single_point_has_no_curve(tmp_path):
    paths = _curve_runs(tmp_path, 0.26, I_e=(0.01,))
    rep = judge(pair_runs(load_runs(paths)), CURVE_TOL)
    assert rep["curves"] == [] and rep["table"] == []


def test_curve_scatter_beyond_the_error_bars_sets_the_degrees_of_freedom(tmp_path):
    # points scattering 5x their errors: parameter errors from the residuals, count dof + 1 = 3
    paths = []
    for k, (I, off) in enumerate(((0.005, 0.01), (0.015, -0.01), (0.03, -0.01), (0.045, 0.01))):
        for eng in ("nscd", "lammps"):
            s = summary(eng, f"s{k}", f"P{k}", mu=(0.26 + 1.5 * I + off, 0.002, 60), I_center=(I, 0.02 * I, 60))
            paths.append(write_run(tmp_path, f"{eng}{k}", s))
    rep = judge(pair_runs(load_runs(paths)), {"curve_mu_0": CURVE_TOL["curve_mu_0"]})
    c = rep["curves"][0]
    assert c["parameters"]["curve_mu_0"]["a"]["neff"] == 3
    assert rep["table"][0]["worst"]["df"] == pytest.approx(4.0, rel=1e-6)


def test_old_summaries_without_z_window_are_inconclusive_with_the_reason(tmp_path):
    a = summary("nscd", "s1", "P", z_window=(3.2, 0.01, 50))
    a["z_window_status"] = "ok"
    b = summary("lammps", "s1", "P")  # made before the key existed
    rep = judge(pair_runs(load_runs([write_run(tmp_path, "n", a), write_run(tmp_path, "l", b)])),
                {"z_window": Tolerance("z_window", abs=0.05)})
    r = rep["table"][0]
    assert r["status"] == "inconclusive" and "lammps: not in the summary" in r["worst"]["reason"]
    b["z_window"], b["z_window_status"] = None, "no window record (trajectory written before /window_contacts)"
    rep = judge(pair_runs(load_runs([write_run(tmp_path, "n2", a), write_run(tmp_path, "l2", b)])),
                {"z_window": Tolerance("z_window", abs=0.05)})
    assert "before /window_contacts" in rep["table"][0]["worst"]["reason"]


def _profile_run(root, name, engine, scene, profile, seed):
    from compare.analysis import summarize
    from compare.synthetic import write_square_shear_trajectory
    from tests.unit.test_compare_analysis import _result
    d = root / name
    d.mkdir(parents=True)
    truth = write_square_shear_trajectory(d / "trajectory.h5", scene, n_col=4, n_row=16, n_frames=40,
                                          velocity_profile=profile, velocity_noise=2e-3, seed=seed)
    s = summarize(d / "trajectory.h5", scene, _result(truth["h"]), engine="synthetic")
    s.update(engine=engine, sample_hash="s1", physics_hash="P", engine_hash=engine + "-h")
    (d / "summary.json").write_text(json.dumps(s, default=float).replace("NaN", "null"))
    return d


def test_profile_l2_is_judged_from_the_runs_trajectories(tmp_path, make_scene):
    """A run against a copy of itself passes the L2 margin (distance 0); a profile 20 % steeper
    (v_x / v_wall with the engine's wall speed) fails it; a stored reference of the steeper run
    carries what the L2 needs and gives the same distance."""
    import shutil
    from compare.reference import pack_reference
    from tests.unit.test_compare_analysis import SETS
    scene = make_scene(*SETS[:2], "geometry.height=16", "run.output_every=0.01", "run.strain=0.4",
                       "run.steady_from=0.0")
    n = _profile_run(tmp_path, "n", "nscd", scene, lambda y: 0.5 * y, 1)
    steep = _profile_run(tmp_path / "sw", "l2", "lammps", scene, lambda y: 0.6 * y, 3)
    same = tmp_path / "l"
    shutil.copytree(n, same)
    s = json.loads((same / "summary.json").read_text())
    (same / "summary.json").write_text(json.dumps({**s, "engine": "lammps", "engine_hash": "lammps-h"}))
    tol = {"v_x_profile_L2": Tolerance("v_x_profile_L2", abs=0.05)}
    rep = judge(pair_runs(load_runs([n, same])), tol)
    q = rep["points"][0]["quantities"]["v_x_profile_L2"]
    assert rep["table"][0]["status"] == "pass", q["method"]["reason"]
    pr = q["profiles"][0]
    assert pr["status"] == "ok" and pr["n_bins"] >= 14 and pr["folded"] and len(pr["diff"]) == pr["n_bins"]
    assert pr["L2_raw"] == 0.0
    rep = judge(pair_runs(load_runs([n, steep])), tol)
    q = rep["points"][0]["quantities"]["v_x_profile_L2"]
    m, pr = q["method"], q["profiles"][0]
    y = np.array(pr["y_scaled"])
    want = np.sqrt(np.mean((0.1 * y * scene.d / 0.05) ** 2))  # wall speed 0.05 m/s (_result)
    assert m["status"] == "fail" and m["diff"] == pytest.approx(want, rel=0.05)
    assert pr["L2_raw"] > pr["L2"]  # noise made the raw distance larger
    # the report draws the overlays and the bin-by-bin differences
    import matplotlib
    matplotlib.use("Agg")
    from compare.report import _fig_profiles
    assert _fig_profiles(rep, tmp_path / "profiles.png").stat().st_size > 1000
    # the stored reference: the same distance
    (tmp_path / "sw" / "sweep.json").write_text(json.dumps({"runs": [
        {"status": "done", "summary": str(steep / "summary.json")}]}))
    pack_reference(tmp_path / "sw", tmp_path / "ref", command="test")
    rep_ref = judge(pair_runs(load_runs([n, tmp_path / "ref"])), tol)
    a = rep_ref["points"][0]["quantities"]["v_x_profile_L2"]["profiles"][0]
    assert a["L2_raw"] == pytest.approx(pr["L2_raw"], rel=1e-4)
    assert a["Q"] == pytest.approx(pr["Q"], rel=1e-3)


def test_a_run_shared_by_two_pairs_counts_once(tmp_path):
    """Two NSCD runs on one sample paired with one LAMMPS run: the LAMMPS error enters the
    mean difference once, with full weight (err^2 = (0.01^2 + 0.01^2) / 4 + 0.01^2), not
    as two independent samples ((0.01^2 + 0.01^2) / 4 + 0.01^2 / 2)."""
    paths = [write_run(tmp_path, "n1", summary("nscd", "s", "P", mu=(0.30, 0.01, 100.0))),
             write_run(tmp_path, "n2", summary("nscd", "s", "P", mu=(0.31, 0.01, 100.0))),
             write_run(tmp_path, "l1", summary("lammps", "s", "P", mu=(0.30, 0.01, 100.0)))]
    rep = judge(pair_runs(load_runs(paths)), {"mu": TOL["mu"]})
    q = rep["points"][0]["quantities"]["mu"]
    assert q["method"]["diff"] == pytest.approx(0.005)
    assert q["method"]["diff_err"] == pytest.approx(math.sqrt(0.0002 / 4 + 0.0001))
    assert q["shared_runs"] == 1 and "counted once" in q["error_from"]


def test_with_three_samples_the_larger_of_own_errors_and_scatter_is_used(tmp_path):
    paths = []
    for k, shift in enumerate([-0.03, 0.0, 0.03, 0.01]):  # the differences scatter by ~0.025
        paths += [write_run(tmp_path, f"n{k}", summary("nscd", f"s{k}", "P", mu=(0.30 + shift, 0.002, 200.0))),
                  write_run(tmp_path, f"l{k}", summary("lammps", f"s{k}", "P", mu=(0.30, 0.002, 200.0)))]
    rep = judge(pair_runs(load_runs(paths)), {"mu": TOL["mu"]})
    q = rep["points"][0]["quantities"]["mu"]
    d = np.array([-0.03, 0.0, 0.03, 0.01])
    assert q["method"]["diff_err"] == pytest.approx(d.std(ddof=1) / 2)
    assert "larger than the runs' own" in q["method"]["reason"]
    assert q["method"]["status"] != "pass"  # own errors alone (0.0014) would pass at +-0.02


def test_relative_margin_is_of_the_pooled_level(tmp_path):
    paths = [write_run(tmp_path, "n", summary("nscd", "s", "P", I_center=(0.0125, 0.0002, 200.0))),
             write_run(tmp_path, "l", summary("lammps", "s", "P", I_center=(0.0100, 0.0002, 200.0)))]
    rep = judge(pair_runs(load_runs(paths)), {"I_center": Tolerance("I_center", rel=0.25)})
    v = rep["points"][0]["quantities"]["I_center"]["method"]
    assert v["margin"] == pytest.approx(0.25 * 0.01125)  # not 0.25 x the LAMMPS run's 0.0100
    assert "pooled level" in v["reason"]


def test_gross_difference_on_a_short_nscd_run_fails_phi(tmp_path):
    """600 disks, strain 6: LAMMPS kappa 100 phi 0.8329 +- 0.0008 against NSCD 0.8125, too
    short for its own error: seven margins apart, it fails on the conservative bound."""
    sn = summary("nscd", "s", "P", phi=(0.8125, None, 8.0))
    sn["phi_sd"] = 0.0025
    sl = summary("lammps", "s", "P", phi=(0.8329, 0.0008, 150.0))
    rep = judge(pair_runs(load_runs([write_run(tmp_path, "n", sn), write_run(tmp_path, "l", sl)])),
                {"phi": TOL["phi"]})
    v = rep["points"][0]["quantities"]["phi"]["method"]
    assert v["status"] == "fail" and v["gross"] and "even at the most conservative error" in v["reason"]


def test_relative_margin_and_unmeasurable_rows_with_short_runs(tmp_path):
    """Four samples of runs too short for their own errors: a relative margin (I_center)
    takes its reference level's error from the samples' scatter too, and decides; a
    quantity no steady run could measure (xi_v) is 'no data', outside the verdict."""
    tol = {"I_center": Tolerance("I_center", rel=0.25), "xi_v": Tolerance("xi_v", rel=0.3)}
    paths = []
    for k, (ia, ib) in enumerate([(0.0175, 0.0202), (0.0211, 0.0202), (0.0215, 0.0222), (0.0210, 0.0197)]):
        sa = summary("nscd", f"s{k}", "P", I_center=(ia, None, 8.0), xi_v=(None, None, None))
        sb = summary("lammps", f"s{k}", "P", I_center=(ib, None, 8.0), xi_v=(None, None, None))
        sa["steady"] = sb["steady"] = True
        paths += [write_run(tmp_path, f"n{k}", sa), write_run(tmp_path, f"l{k}", sb)]
    rep = judge(pair_runs(load_runs(paths)), tol)
    rows = {r["quantity"]: r for r in rep["table"]}
    assert rows["I_center"]["status"] == "pass", rows["I_center"]["worst"]["reason"]
    assert rows["xi_v"]["no_data"] and not rows["xi_v"]["in_verdict"]
    assert rep["verdict"] == "pass"
    # the same quantity missing because a run is not steady stays in the verdict, inconclusive
    s = json.loads((paths[0] / "summary.json").read_text())
    (paths[0] / "summary.json").write_text(json.dumps({**s, "steady": False}))
    rep = judge(pair_runs(load_runs(paths)), tol)
    rows = {r["quantity"]: r for r in rep["table"]}
    assert rows["xi_v"]["in_verdict"] and rep["verdict"] == "inconclusive"


def test_a_family_fails_only_after_holm_over_its_points(tmp_path):
    """Five points; one differs by 1.2 margins with p = 0.012 alone: after Holm over five
    points (needs p <= 0.01) the row is inconclusive and says why; at 2 margins it fails."""
    def rows(shift):
        paths = []
        for k in range(5):
            d = shift if k == 0 else 0.0
            paths += [write_run(tmp_path / f"{shift}", f"n{k}", summary("nscd", f"s{k}", f"P{k}", mu=(0.30 + d, 0.002, 1e6))),
                      write_run(tmp_path / f"{shift}", f"l{k}", summary("lammps", f"s{k}", f"P{k}", mu=(0.30, 0.0001, 1e6)))]
        return judge(pair_runs(load_runs(paths)), {"mu": TOL["mu"]})["table"][0]
    r = rows(0.0245)
    assert r["counts"]["fail"] == 1 and r["status"] == "inconclusive"
    assert "Holm" in r["worst"]["reason"]
    assert rows(0.04)["status"] == "fail"


def test_one_drifting_run_among_enough_samples_does_not_block_the_verdict(tmp_path):
    """A run whose steady window the drift test flags makes its point 'not stationary' with
    one or two samples; from three on the samples' scatter checks the errors and decides."""
    def runs(n, root):
        paths = []
        for k in range(n):
            sa = summary("nscd", f"s{k}", "P", mu=(0.280 + 0.001 * k, 0.003, 60))
            sb = summary("lammps", f"s{k}", "P", mu=(0.281 + 0.001 * k, 0.003, 60))
            if k == 0:
                sa["not_stationary"] = ["mu"]
            paths += [write_run(root, f"n{k}", sa), write_run(root, f"l{k}", sb)]
        return judge(pair_runs(load_runs(paths)), {"mu": TOL["mu"]})
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    two, four = runs(2, tmp_path / "a"), runs(4, tmp_path / "b")
    assert two["table"][0]["status"] == "inconclusive"
    assert "not stationary" in two["table"][0]["worst"]["reason"]
    assert four["table"][0]["status"] == "pass"
    assert four["points"][0]["quantities"]["mu"]["drift_flagged_runs"] == 1


def test_refusal_of_unpaired_runs_names_the_setting_that_differs(tmp_path):
    """Runs of two engines on different samples: the refusal names the nearest other-engine
    run and the sample settings in which they differ (seed, n, ...)."""
    from xval.scene import DEFAULT_SCENE_PATH, load_scene
    a = write_run(tmp_path, "n", summary("nscd", "s1", "P", mu=(0.28, 0.002, 50)))
    b = write_run(tmp_path, "l", summary("lammps", "s2", "P", mu=(0.285, 0.002, 50)))
    (a / "scene.toml").write_text(load_scene(DEFAULT_SCENE_PATH).to_toml())
    (b / "scene.toml").write_text(load_scene(DEFAULT_SCENE_PATH, ["scene.seed=3", "particles.n=280"]).to_toml())
    with pytest.raises(CompareInputError) as e:
        pair_runs(load_runs([a, b]))
    msg = str(e.value)
    assert "nearest: l (lammps) differs in scene.seed (1 vs 3), particles.n (300 vs 280)" in msg
