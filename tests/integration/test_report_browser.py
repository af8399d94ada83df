"""The comparison report in a real browser: Debian's chromium, headless, driven by Selenium."""
from __future__ import annotations

import shutil

from tests.unit.test_compare_judge import summary, write_run

# scripts/setup.sh installs Debian's chromium and chromium-driver: never skipped


def _report(tmp_path):
    from compare.judge import judge, load_runs, pair_runs
    from compare.report import write_report
    from compare.verdict import load_tolerances
    paths = []
    for k, I in enumerate((0.003, 0.01, 0.03)):
        for eng, dmu in (("nscd", 0.0), ("lammps", 0.003)):
            s = summary(eng, f"s{k}", f"P{k}", mu=(0.26 + 1.5 * I + dmu, 0.003, 40),
                        phi=(0.815 - 0.3 * I, 0.0006, 40), z=(3.1 - 3 * I, 0.01, 40),
                        I_center=(I, 0.1 * I, 40))
            s.update(I_nominal=I, wall_time_s=10.0, n_particles=300, strain=2.0)
            paths.append(write_run(tmp_path / "runs", f"{eng}-{k}", s))
    rep = judge(pair_runs(load_runs(paths)), load_tolerances())
    return write_report(rep, tmp_path / "report", command="xval compare ...")


def test_report_renders_in_headless_chromium(tmp_path):
    from selenium import webdriver
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service
    from selenium.webdriver.common.by import By

    page = _report(tmp_path)
    opts = Options()
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage"):
        opts.add_argument(a)
    opts.binary_location = shutil.which("chromium") or "/usr/bin/chromium"
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    drv = webdriver.Chrome(service=Service(shutil.which("chromedriver") or "/usr/bin/chromedriver"),
                           options=opts)
    try:
        drv.get(page.as_uri())
        assert drv.find_element(By.ID, "verdict").text in ("pass", "fail", "inconclusive")
        rows = drv.find_elements(By.CSS_SELECTOR, "#verdict-table tr")
        assert len(rows) >= 5  # header + a row per judged quantity
        # the constitutive curves are judged: parameters and matched-I* rows
        assert drv.find_elements(By.CSS_SELECTOR, "#curve-table tr")
        assert "curve_mu_0" in drv.find_element(By.ID, "verdict-table").text
        imgs = drv.find_elements(By.TAG_NAME, "img")
        assert len(imgs) >= 3  # differences, curves, cost (no trajectories: no profile figure)
        for im in imgs:
            ok = drv.execute_script("return arguments[0].complete && arguments[0].naturalWidth > 0", im)
            assert ok, im.get_attribute("alt")
        severe = [e for e in drv.get_log("browser") if e.get("level") == "SEVERE"]
        assert not severe, severe
    finally:
        drv.quit()
