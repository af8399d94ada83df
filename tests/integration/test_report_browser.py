"""The comparison report in a real browser: Debian's chromium, headless, driven by Selenium.

The page must answer on its first screen: in a 1400 x 900 window the overall verdict, the
quantity x point matrix and the next step lie above the fold; descriptive quantities, unlike
pairs and rows without data are folded (closed ``<details>``) below; no text is escaped twice.
"""
from __future__ import annotations

import math
import shutil

import pytest

from tests.unit.test_compare_judge import LIKE, summary, write_run

# scripts/setup.sh installs Debian's chromium and chromium-driver: never skipped

#: the window the first screen is made for (the viewport is smaller: the browser's own bars)
WINDOW = (1400, 900)


def _report(tmp_path):
    """nscd and lammps like for like at three I_e; liggghts at the same points with sphere
    inertia (unlike both); z descriptive; several quantities not measured (no data). Every run
    reports a nested engine_physics entry (the one whose quotes were escaped twice)."""
    from compare.judge import judge, load_runs, pair_runs
    from compare.report import write_report
    from compare.verdict import load_tolerances
    paths = []
    for k, I in enumerate((0.003, 0.01, 0.03)):
        for eng, dmu in (("nscd", 0.0), ("lammps", 0.003), ("liggghts", 0.01)):
            phys = {**LIKE[eng], "top_wall": {"mass": 1.5374, "x": "imposed"}}
            s = summary(eng, f"s{k}", f"P{k}", phys, mu=(0.26 + 1.5 * I + dmu, 0.003, 40),
                        phi=(0.815 - 0.3 * I, 0.0006, 40), z=(3.1 - 3 * I, 0.01, 40),
                        I_center=(I, 0.1 * I, 40))
            s.update(I_nominal=I, wall_time_s=10.0, n_particles=300, strain=2.0, steady=True)
            paths.append(write_run(tmp_path / "runs", f"{eng}-{k}", s))
    rep = judge(pair_runs(load_runs(paths)), load_tolerances())
    return write_report(rep, tmp_path / "report", command="xval compare ..."), rep


@pytest.fixture(scope="module")
def browser():
    from selenium import webdriver
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service
    opts = Options()
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
              f"--window-size={WINDOW[0]},{WINDOW[1]}"):
        opts.add_argument(a)
    opts.binary_location = shutil.which("chromium") or "/usr/bin/chromium"
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    drv = webdriver.Chrome(service=Service(shutil.which("chromedriver") or "/usr/bin/chromedriver"),
                           options=opts)
    drv.set_window_size(*WINDOW)
    try:
        yield drv
    finally:
        drv.quit()


def test_report_answers_on_its_first_screen(tmp_path, browser):
    from selenium.webdriver.common.by import By
    drv = browser
    page, rep = _report(tmp_path)
    drv.get(page.as_uri())
    view_h = drv.execute_script("return window.innerHeight")
    assert 0 < view_h <= WINDOW[1]
    # the verdict in plain words, over the like-for-like quantities
    assert drv.find_element(By.ID, "verdict").text == rep["verdict"] == "inconclusive"
    from compare.verdict_text import MEANING
    assert MEANING["inconclusive"] in drv.find_element(By.ID, "verdict-line").text
    # verdict, matrix and next step above the fold of a 1400 x 900 window
    for el in ("verdict-line", "verdict-matrix", "next-step"):
        r = drv.execute_script("return arguments[0].getBoundingClientRect()",
                               drv.find_element(By.ID, el))
        assert r["top"] >= 0 and r["bottom"] <= view_h, (el, r["bottom"], view_h)
    # the matrix: a row per judged quantity, a column per point of the like-for-like pair
    mat = drv.find_element(By.ID, "verdict-matrix")
    heads = [th.text for th in mat.find_elements(By.CSS_SELECTOR, "th.q")]
    assert heads[:3] == ["mu", "phi", "I_center"] and "curve_mu_0" in heads
    assert "z" not in heads and "mu_wall" not in heads  # descriptive; no data: folded
    cols = mat.find_elements(By.TAG_NAME, "tr")[1].text
    assert cols.split() == ["I_e", "=", "0.003", "I_e", "=", "0.01", "I_e", "=", "0.03"]
    assert "liggghts" not in mat.text  # unlike pairs are not in the matrix
    mu = mat.find_elements(By.TAG_NAME, "tr")[2].text
    assert mu.startswith("mu ±0.02 ✓ pass 3/3") and mu.count("-0.003 ± 0.0042") == 3
    # the next step names what decides the open rows
    assert "curve_mu_b" in drv.find_element(By.ID, "next-step").text
    # descriptive quantities, unlike pairs, rows with no data: folded, closed, one line each
    for fold, text in (("fold-descriptive", "z (nscd vs lammps): pass"),
                       ("fold-unlike", "nscd vs liggghts: rotational inertia"),
                       ("fold-nodata", "mu_wall (nscd vs lammps)"),
                       ("fold-table", "curve_mu_0")):
        d = drv.find_element(By.ID, fold)
        assert d.tag_name == "details" and not d.get_property("open"), fold
        assert text in d.get_attribute("textContent"), fold
        assert not d.find_elements(By.TAG_NAME, "li") or not d.find_element(By.TAG_NAME, "li").is_displayed()
    nodata = drv.find_element(By.ID, "fold-nodata").find_elements(By.TAG_NAME, "li")
    # one line per row without a value: in the verdict, or marked not measurable (no_data)
    assert len(nodata) == sum(1 for r in rep["table"] if (r["in_verdict"] or r.get("no_data"))
                              and not math.isfinite(r["worst"]["diff"])) >= 6
    # every fold opened: no text escaped twice anywhere on the page
    drv.execute_script("document.querySelectorAll('details').forEach(d => d.open = true)")
    body = drv.find_element(By.TAG_NAME, "body").text
    assert "top_wall=(mass 1.54, x imposed)" in body
    assert "&#x27;" not in body and "&amp;" not in body and "&#" not in body
    imgs = drv.find_elements(By.TAG_NAME, "img")
    assert len(imgs) >= 3  # differences, curves, cost (no trajectories: no profile figure)
    for im in imgs:
        ok = drv.execute_script("return arguments[0].complete && arguments[0].naturalWidth > 0", im)
        assert ok, im.get_attribute("alt")
    severe = [e for e in drv.get_log("browser") if e.get("level") == "SEVERE"]
    assert not severe, severe
    drv.save_screenshot(str(tmp_path / "first_screen.png"))
