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
