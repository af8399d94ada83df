"""compare.studies (one module per study), compare.html and compare.plotting helpers."""
from __future__ import annotations

import math

import numpy as np

from compare import html
from compare.studies import ANALYSES
from compare.studies.common import estimate, point_table, replica_mean, wall_angles


def test_every_study_has_its_analysis_module():
    from xval.study import STUDIES
    assert list(ANALYSES) == list(STUDIES)
    for name, fn in ANALYSES.items():
        assert fn.__module__ == f"compare.studies.{name}"


def test_replica_mean_combines_errors_or_uses_the_scatter():
    v, e = replica_mean([(1.0, 0.3), (3.0, 0.4)])
    assert v == 2.0 and e == 0.25  # sqrt(0.09 + 0.16) / 2
    v, e = replica_mean([(1.0, math.nan), (3.0, 0.4)])  # one without an error: the scatter
    assert v == 2.0 and math.isclose(e, np.std([1.0, 3.0], ddof=1) / math.sqrt(2))
    assert math.isnan(replica_mean([(1.0, math.nan)])[1])


def test_point_table_and_derived_keys():
    s = {"gamma_dot_center": 0.9, "gamma_dot_center_err": 0.09, "gamma_dot_measured": 1.8,
         "h_mean": 0.3, "h_mean_err": 0.003, "d_nominal": 0.01, "steady": True, "mu": 0.3, "mu_err": 0.01}
    assert np.allclose(estimate(s, "gd_ratio"), (0.5, 0.05), rtol=1e-12)
    assert np.allclose(estimate(s, "h_d"), (30.0, 0.3), rtol=1e-12)
    runs = [{"engine": "nscd", "point": "p0", "settings": {}, "dir": f"r{k}", "scene": {}, "summary": s}
            for k in range(2)]
    (row,) = point_table(runs, ("mu",))
    assert row["replicas"] == 2 and row["mu"] == 0.3 and math.isclose(row["mu_err"], 0.01 / math.sqrt(2))


def test_roughness_angle():
    R, k, dw = wall_angles({"walls": {"spacing_factor": 1.7, "roughness_ratio": 0.5}})
    assert math.isclose(math.sin(dw), 1.7 * 0.5 / 1.5)
    R2, _, dw2 = wall_angles({"walls": {"spacing_factor": 1.7, "roughness_angle": dw}})
    assert math.isclose(R2, 0.5) and math.isclose(dw2, dw)


def test_html_helpers():
    assert html.fmt(math.nan) == "–" and html.fmt(None) == "–" and html.fmt(0.123456, 3) == "0.123"
    assert html.fmt("<a>") == "&lt;a&gt;"
    assert html.pm(0.25, math.nan) == "0.25 (no honest error)" and html.pm(math.nan, 0.1) == "n/a"
    assert html.pm(0.25, 0.012) == "0.25 +- 0.012"
    assert html.num("x") != html.num("x") and html.num("2") == 2.0
    assert html.items([]) == "" and html.items([], empty="none") == "<li>none</li>"
    assert html.items(["a<b"]) == "<li>a&lt;b</li>"
    assert html.table(("q",), ["<tr><td>1</td></tr>"], "t") == "<table id='t'><tr><th>q</th></tr><tr><td>1</td></tr></table>"
    p = html.page("T", "<h1>x</h1>")
    assert p.startswith("<!DOCTYPE html>") and "<title>T</title>" in p and "<body>\n<h1>x</h1>\n</body>" in p
    assert "no data for this figure" in html.img(None, "fig")


# --------------------------------------------------------------------------
# the studies' estimators on synthetic data with known answers (issue 28)
# Mutants seen failing (each test's docstring names its own): see the test docstrings.
# --------------------------------------------------------------------------

def _hinge_points(rng, x, a, b, xc, e):
    return a + b * np.minimum(x - xc, 0.0) + e * rng.standard_normal(len(x))


def test_critical_roughness_of_a_known_hinge_with_its_interval():
    """gammadot*/gamma_e = 1.0 + 2.0 min(delta_w - 0.62, 0) at 9 roughness angles, error 0.02: over
    200 samples the delta chi2 = 1 interval of delta_c covers 0.62 in 68 +- 10 % of them (one
    parameter's 1-sigma profile interval), the plateau's error covers a = 1 likewise, and the study's
    finding states delta_c with that interval.
    Mutants seen failing: the interval at delta chi2 = 0.1 instead of 1 (coverage 0.27); the
    hinge's min(...) as max(...) (delta_c at an end: not identified)."""
    from compare.studies.roughness import critical_roughness, hinge_fit
    rng = np.random.default_rng(7)
    x = np.linspace(0.35, 0.85, 9)
    cov_c = cov_a = 0
    T = 200
    for _ in range(T):
        h = hinge_fit(x, _hinge_points(rng, x, 1.0, 2.0, 0.62, 0.02), np.full(9, 0.02))
        assert h["status"] == "ok"
        cov_c += h["x_c_lo"] <= 0.62 <= h["x_c_hi"]
        cov_a += abs(h["a"] - 1.0) <= h["a_err"]
    assert 0.58 <= cov_c / T <= 0.78, cov_c / T
    assert 0.58 <= cov_a / T <= 0.78, cov_a / T
    rows = [{"engine": "nscd", "k": 1.7, "R": float(r), "delta_w": float(d), "gd_ratio": float(g),
             "gd_ratio_err": 0.02, "mu": 0.25, "mu_err": 0.005}
            for r, d, g in zip(np.linspace(0.2, 0.7, 9), x, _hinge_points(rng, x, 1.0, 2.0, 0.62, 0.02))]
    rec = {}
    F = critical_roughness(rows, rec)
    h = rec["critical_roughness"]["nscd k=1.7"]
    assert any(f"delta_c = {h['x_c']:.3g} rad" in f and f"[{h['x_c_lo']:.3g}, {h['x_c_hi']:.3g}]" in f for f in F)
    assert h["x_c_lo"] - 0.03 <= 0.62 <= h["x_c_hi"] + 0.03


def test_mu_of_h_rise_and_plateau_known():
    """Thin films: mu(h) = 0.27 + 0.008 min(h - 9, 0) at h = 4 ... 14 d, error 0.003: the plateau
    mu_p, the slope and the onset h_c are recovered within their errors (the plateau's error
    covers the truth in 68 +- 10 % of 200 samples); a film series that only rises (no plateau in
    range) is 'not identified'.
    Mutant seen failing: the plateau's errors halved (cov * 0.25: coverage 0.37)."""
    from compare.studies.thin_films import rise_plateau_finding
    rng = np.random.default_rng(11)
    h = np.array([4.0, 5, 6, 7, 8, 10, 12, 14])
    hits = hc = hb = 0
    for _ in range(200):
        rs = [{"h_d": float(a), "mu": float(m), "mu_err": 0.003}
              for a, m in zip(h, _hinge_points(rng, h, 0.27, 0.008, 9.0, 0.003))]
        rec = {}
        line = rise_plateau_finding("nscd", 2 / 3, rs, rec)
        f = rec["mu_of_h"]["nscd R=0.667"]
        assert f["status"] == "ok", line
        hits += abs(f["a"] - 0.27) <= f["a_err"]
        hc += f["x_c_lo"] <= 9.0 <= f["x_c_hi"]
        hb += abs(f["b"] - 0.008) <= f["b_err"]
    assert 0.58 <= hits / 200 <= 0.78, hits / 200
    assert 0.55 <= hc / 200 <= 0.85 and 0.4 <= hb / 200 <= 0.8, (hc / 200, hb / 200)
    assert "then a plateau mu_p =" in line
    rising = [{"h_d": float(a), "mu": 0.2 + 0.005 * a, "mu_err": 0.003} for a in h]
    assert "not identified" in rise_plateau_finding("nscd", 1 / 3, rising, {})


def test_mu_and_phi_of_I_fits_with_covariances_known():
    """Rheology: mu = 0.25 + 1.5 I*, phi = 0.82 - 0.6 I* at 6 points (errors on I* and on the
    quantity): the study's ODR fits recover both lines within 3 errors, record a covariance
    that is the errors' (symmetric, positive diagonal = error^2) and a negative c0-c1 correlation
    (all I* > 0), and the findings state it; over 150 samples the mu intercept's error covers
    the truth in 68 +- 10 %.
    Mutant seen failing: the I* errors dropped (sI x 1e-6: the mu slope's error too small,
    coverage of c1 0.55 against the 0.58 floor)."""
    from compare.studies.rheology import curve_findings
    rng = np.random.default_rng(5)
    I = np.array([0.002, 0.004, 0.007, 0.01, 0.015, 0.02])
    sI, smu, sphi = 0.25 * I, 0.003, 0.002

    def sample():
        It = I + sI * rng.standard_normal(6)  # the measured I*, scattered about the truth
        return [{"I_center": float(a), "I_center_err": float(s), "mu": float(0.25 + 1.5 * i + smu * rng.standard_normal()),
                 "mu_err": smu, "phi": float(0.82 - 0.6 * i + sphi * rng.standard_normal()), "phi_err": sphi,
                 "z": 3.3, "z_err": 0.02} for a, i, s in zip(It, I, sI)]
    hits0 = hits1 = 0
    T = 150
    for _ in range(T):
        rec = {}
        curve_findings({"nscd": sample()}, rec)
        f = rec["curve_fits"]["nscd mu"]
        hits0 += abs(f["params"]["c0"] - 0.25) <= f["errors"]["c0"]
        hits1 += abs(f["params"]["c1"] - 1.5) <= f["errors"]["c1"]
    assert 0.58 <= hits0 / T <= 0.78 and 0.58 <= hits1 / T <= 0.78, (hits0 / T, hits1 / T)
    rec = {}
    F = curve_findings({"nscd": sample()}, rec)
    for q, c0, c1 in (("mu", 0.25, 1.5), ("phi", 0.82, -0.6)):
        f = rec["curve_fits"][f"nscd {q}"]
        cov = np.array(f["cov"])
        assert np.allclose(cov, cov.T) and np.allclose(np.sqrt(np.diag(cov)), [f["errors"]["c0"], f["errors"]["c1"]])
        assert abs(f["params"]["c0"] - c0) < 3 * f["errors"]["c0"] and abs(f["params"]["c1"] - c1) < 3 * f["errors"]["c1"]
        assert cov[0, 1] < 0
        assert any(s.startswith(f"nscd: {q}(I*) = ") and "correlation of the two parameters -" in s for s in F)


def test_thickness_ratio_against_inverse_gap_known():
    """Thickness: gammadot*/gamma_e = 0.3 + 4 d/h at h = 12 ... 96 d, errors 0.005 ... 0.03 (the
    thick gaps' larger): the weighted line in d/h (line_fit, the fit the study's finding states)
    recovers r_inf and s, its r_inf error covering the truth in 68 +- 10 % of 300 samples.
    Mutant seen failing: the fit weighted by e instead of 1/e (coverage 1.0)."""
    from compare.studies.common import line_fit
    rng = np.random.default_rng(2)
    h = np.array([12.0, 24, 36, 48, 72, 96])
    e = np.linspace(0.005, 0.03, 6)
    hits = 0
    for _ in range(300):
        f = line_fit(1 / h, 0.3 + 4 / h + e * rng.standard_normal(6), e)
        assert f["status"] == "ok"
        hits += abs(f["c0"] - 0.3) <= f["c0_err"]
    assert 0.58 <= hits / 300 <= 0.78, hits / 300
    assert abs(f["c0"] - 0.3) < 4 * f["c0_err"] and abs(f["c1"] - 4.0) < 4 * f["c1_err"]


def test_the_results_pages_are_the_records(tmp_path):
    """docs/results/study-NAME.md are what compare.study_report writes from docs/studies/NAME_reduced
    (python -m xval.study), byte for byte: findings, verdicts and cost from the record."""
    from pathlib import Path
    from compare.study_report import write_results_pages
    root = Path(__file__).resolve().parents[2]
    from xval.study import STUDIES, cost_text
    got = write_results_pages(root, STUDIES, cost_text, out_dir=tmp_path)
    assert len(got) == 7
    for p in got:
        assert p.read_text() == (root / "docs" / "results" / p.name).read_text(), p.name


def test_the_trends_table_of_the_results_index_is_the_records():
    from pathlib import Path
    from compare.study_report import trends_table_md
    root = Path(__file__).resolve().parents[2]
    from xval.study import STUDIES
    assert trends_table_md(root, STUDIES) in (root / "docs" / "results" / "studies.md").read_text()
