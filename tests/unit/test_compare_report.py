"""The comparison page (compare.report) on synthetic summaries: what the first screen says,
what is folded, how runs that are not steady are drawn, and text escaped once."""
from __future__ import annotations

import re

import numpy as np
import pytest

from compare import report
from compare.judge import judge, load_runs, pair_runs
from compare.verdict import Tolerance
from tests.unit.test_compare_judge import LIKE, summary, write_run

TOL = {"mu": Tolerance("mu", abs=0.02), "phi": Tolerance("phi", abs=0.003),
       "z": Tolerance("z", abs=0.1)}


@pytest.fixture
def no_figures(monkeypatch):
    """The page without the figures these tests do not look at (they cost most of its time)."""
    for f in ("_fig_differences", "_fig_curves", "_fig_cost", "_fig_limits", "_fig_resolution"):
        monkeypatch.setattr(report, f, lambda *a: None)


def _rep(tmp_path, lammps_steady=True, **lmp):
    n = summary("nscd", "s1", "P", {**LIKE["nscd"], "top_wall": {"mass": 1.5, "x": "imposed"}},
                mu=(0.280, 0.002, 60), phi=(0.810, 0.0005, 60), z=(3.1, 0.01, 60))
    vals = dict(mu=(0.282, 0.002, 60), phi=(0.8101, 0.0005, 60), z=(3.3, 0.01, 60))
    vals.update(lmp)
    b = summary("lammps", "s1", "P", **vals)
    for s in (n, b):
        s.update(strain=2.0, wall_time_s=30.0, steady=True, steady_from=0.5)
    b["steady"] = lammps_steady
    runs = [write_run(tmp_path, "n", n), write_run(tmp_path, "l", b)]
    return judge(pair_runs(load_runs(runs)), TOL)


def _page(rep, tmp_path):
    return report.write_report(rep, tmp_path / "rep").read_text()


def _first_screen(html):
    return html.split("<section id='first-screen'>", 1)[1].split("</section>", 1)[0]


def test_first_screen_has_verdict_matrix_and_next_step_and_folds_the_rest(tmp_path, no_figures):
    rep = _rep(tmp_path, mu=(0.292, 0.006, 60))  # mu straddles its margin: inconclusive
    html = _page(rep, tmp_path)
    first = _first_screen(html)
    assert "<span id='verdict'>inconclusive</span>" in first
    assert "follow the next steps below" in first  # compare.verdict_text.MEANING
    mat = first.split("id='verdict-matrix'", 1)[1].split("</table>", 1)[0]
    assert re.findall(r"<th class='q'[^>]*>(\w+)</th>", mat) == ["mu", "phi"]  # z: descriptive
    assert "&plusmn;0.02" in mat and "I_e = 0.01" in mat
    assert "? -0.012 \u00b1 0.0063" in mat  # mark, a - b +- standard error
    nxt = first.split("id='next-step'", 1)[1]
    assert "<b>mu</b>" in nxt and re.search(r"extend to strain 3 \(about \d+ s on \d cores\)", nxt)
    # folded, closed: the descriptive z with its reason; the whole table
    fold = html.split("<details id='fold-descriptive'>", 1)[1].split("</details>", 1)[0]
    assert "z (nscd vs lammps): fail" in fold and "impulse passed during the step" in fold
    assert "<details id='fold-table'>" in html and "id='verdict-table'" in html


def test_no_text_is_escaped_twice(tmp_path, no_figures):
    html = _page(_rep(tmp_path), tmp_path)
    assert "top_wall=(mass 1.5, x imposed)" in html
    assert "&amp;#x27;" not in html and "&#x27;mass" not in html


def test_a_run_that_is_not_steady_is_drawn_dashed_and_named(tmp_path, no_figures, monkeypatch):
    """The profile figure and its section label a run whose summary says steady false,
    never drawing it under 'steady profiles' unlabelled."""
    y = np.linspace(-5, 5, 11)
    monkeypatch.setattr(report, "_profile", lambda path: (y, 0.1 * y, None))
    seen = {}
    save = report.save

    def keep(fig, png, dpi=100):
        if png.name != "profiles.png":
            return save(fig, png, dpi)
        ax = fig.axes[0]
        seen["labels"] = [t.get_text() for t in ax.get_legend().get_texts()]
        seen["styles"] = [ln.get_linestyle() for ln in ax.get_lines()]
        seen["title"] = fig._suptitle.get_text()
        return save(fig, png, dpi)
    monkeypatch.setattr(report, "save", keep)
    html = _page(_rep(tmp_path, lammps_steady=False), tmp_path)
    assert seen["labels"] == ["nscd", "lammps NOT steady (all shear frames)"]
    assert seen["styles"] == ["-", "--"]
    assert "dashed = run NOT steady" in seen["title"]
    warn = html.split("id='unsteady-profiles'>", 1)[1].split("</p>", 1)[0]
    assert "Not steady" in warn and "l" in warn.rsplit(":", 1)[1]
    # the matrix marks the point whose run is not steady
    assert "I_e = 0.01 <small class='warn'>not steady</small>" in _first_screen(html)
    # all steady: the plain title, no warning
    html = _page(_rep(tmp_path / "b"), tmp_path / "b")
    assert seen["styles"] == ["-", "-"] and seen["title"].startswith("steady velocity profiles")
    assert "unsteady-profiles" not in html


def test_runs_without_any_value_say_so_and_the_next_step_extends_them(tmp_path, no_figures):
    """Every quantity without a value (a run not steady): the matrix says there is none and the
    next step is the extension, with its strain and cost."""
    rep = _rep(tmp_path, lammps_steady=False, mu=(None, None, 0), phi=(None, None, 0),
               z=(None, None, 0))
    first = _first_screen(_page(rep, tmp_path))
    assert "No judged quantity has a value at any point (2 rows" in first
    nxt = first.split("id='next-step'", 1)[1]
    assert "not steady at strain 2: extend to strain" in nxt
