"""One cost figure per study and scale (issue 28 item 4): inputs/studies/costs.json is the record, and every
place that quotes a study's cost reads it from there: ``xval study --list``, ``xval study NAME --dry-run``
(priced at the record's rates, it adds up to the measured core time on the measured sweep), each
``study.json``'s ``cost_note`` (docs/studies/ and a new run's) and the cost table of docs/results/studies.md."""
from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from xval import study
from xval.cli import main

ROOT = Path(__file__).resolve().parents[2]
COSTS = study.load_costs()
ENTRIES = [(n, sc) for n in COSTS for sc in COSTS[n]]


def test_the_record_covers_every_study_at_the_reduced_scale():
    assert set(COSTS) == set(study.STUDIES)
    for name in study.STUDIES:
        c = study.study_cost(name, "reduced")
        assert c and c["core_s"] > 0 and c["wall_s"] > 0 and c["load"] != "?" and c["date"] != "?"
        assert set(c["rates"]) == set(c["engines"])
        # the entry's core time is its engines' (plus the pilot's, where recorded)
        assert c["core_s"] == pytest.approx(sum(v["core_s"] for v in c["engines"].values())
                                            + c.get("pilot_s", 0.0), abs=0.2)


def test_list_quotes_the_record(capsys):
    assert main(["study", "--list"]) == 0
    out = capsys.readouterr().out
    for name, sc in ENTRIES:
        assert study.cost_text(name, sc) in out, (name, sc)
    # one figure: no other core-min number than the record's
    quoted = {float(x) for x in re.findall(r"([\d.]+) core-min", out)}
    assert quoted <= {study.core_min(COSTS[n][sc]) for n, sc in ENTRIES}


@pytest.mark.parametrize("name, scale", ENTRIES)
def test_dry_run_uses_the_measured_rates(capsys, name, scale):
    assert main(["study", name, "--scale", scale, "--dry-run", "--workers", "1"]) == 0
    out = capsys.readouterr().out
    assert study.cost_text(name, scale) in out
    last = out.strip().splitlines()[-1]
    c = COSTS[name][scale]
    m = re.search(r"the study's runs ([\d.]+)\)", last) or re.search(r"about ([\d.]+) core-min", last)
    # priced at the fitted rates, the measured sweep costs what was measured (its runs; the pilot apart)
    runs_core = sum(v["core_s"] for v in c["engines"].values()) / 60
    assert float(m.group(1)) == pytest.approx(runs_core, abs=0.15), last


def test_fit_rates_reproduce_a_known_cost_model():
    """Runs priced at known rates: fit_rates recovers them from the totals alone."""
    from xval.sweep import load_sweep
    from xval.sweep.cost import estimate_split
    plan = load_sweep(study.sweep_file("shear_rate_sweep", "reduced"), [])
    true = {"nscd": {"start_s": 3.0, "compression_s_per_disk": 0.02, "shear_s_per_disk_per_s": 0.07}}
    parts = [estimate_split(r, true) for r in plan.runs]
    m = {"nscd": {"runs": len(parts), "core_s": sum(map(sum, parts)), "shear_s": sum(p[2] for p in parts),
                  "compression_s": sum(p[1] for p in parts)}}
    got = study.fit_rates(plan, m)
    for k, v in true["nscd"].items():
        assert got["nscd"][k] == pytest.approx(v, rel=1e-9), k


def test_the_records_and_the_results_page_quote_the_record():
    recs = sorted((ROOT / "docs" / "studies").glob("*/study.json"))
    assert len(recs) >= 7
    for p in recs:
        d, rec = p.parent, json.loads(p.read_text())
        assert rec["cost_note"] == study.cost_text(rec["study"], rec["scale"]), d.name
    page = (ROOT / "docs" / "results" / "studies.md").read_text()
    assert study.cost_table_md() in page


def test_a_new_study_record_quotes_the_record_and_measures_its_own_cost(tmp_path, monkeypatch):
    """run_study writes cost_note from the record, and its own date, load and per-engine cost
    (the sweep stubbed out: nothing runs)."""
    from xval import sweep as sw
    monkeypatch.setattr(sw, "run_sweep", lambda *a, **k: 0)
    rc = study.run_study("tiny_periodic", tmp_path / "s", "reduced", workers=1, quiet=True,
                         report=lambda info, runs, out: {"cost": {"engines": {
                             "nscd": {"runs": 4, "core_s": 60.0, "shear_s": 40.0, "compression_s": 8.0}}}})
    assert rc == 0
    rec = json.loads((tmp_path / "s" / "study.json").read_text())
    assert rec["cost_note"] == study.cost_text("tiny_periodic", "reduced")
    assert set(rec["load"]) == {"start", "end"} and re.fullmatch(r"\d{4}-\d\d-\d\d", rec["date"])
    e = study.cost_entry(rec)
    assert e["core_s"] == 60.0 and e["engines"]["nscd"]["runs"] == 4 and e["rates"]["nscd"]["start_s"] == 3.0
