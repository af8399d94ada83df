"""xval decide's looks and rounds on synthetic runs (no engine): what freezes, what is
extended, what gets replicas, and the budget."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from compare.sequential import Design
from compare.verdict import Tolerance
from xval.decide import FORMAT, _look, _plan_round

LIKE = {"nscd": {"restitution": 0.1, "activation": "closed", "inertia_factor": 0.5},
        "lammps": {"e_target": 0.1, "inertia_factor": 0.5, "tangential_damping_ratio": 0.5,
                   "normal_damping": "coeff_restitution (one zeta for every pair)"}}
TOL = {"mu": Tolerance("mu", abs=0.02), "phi": Tolerance("phi", abs=0.003)}


def _summary(engine, seed, mu, phi, wall, comp, strain=4.0):
    return {"engine": engine, "sample_hash": f"s{seed}", "physics_hash": "P", "engine_hash": engine + "-h",
            "I_nominal": 0.05, "engine_physics": LIKE[engine], "not_honoured": [], "strain": strain,
            "steady": True, "steady_from": 1.0, "wall_time_s": wall, "compression_time_s": comp,
            "mu": mu[0], "mu_err": mu[1], "mu_neff": 60, "phi": phi[0], "phi_err": phi[1], "phi_neff": 60}


def _sweep(root: Path, runs: dict[str, dict]) -> Path:
    r0 = root / "r0"
    entries = []
    for rid, s in runs.items():
        d = r0 / rid
        d.mkdir(parents=True)
        (d / "summary.json").write_text(json.dumps(s))
        (d / "scene.toml").write_text("")
        entries.append({"id": rid, "status": "done", "summary": f"{rid}/summary.json"})
    (r0 / "sweep.json").write_text(json.dumps({"runs": entries}))
    return root


def _state():
    return {"format": FORMAT, "rounds": [{"k": 0, "kind": "sweep", "jobs": [], "state": "done"}],
            "points": {}, "spent_s": 0.0, "budget_s": 600.0}


def test_a_decided_quantity_freezes_and_the_open_one_is_extended(tmp_path):
    """mu passes at the first look (tight); phi straddles its margin: the round extends
    every run of the point (NSCD cheap, MD dear: extension beats new samples)."""
    runs = {}
    for seed in (1, 2):
        runs[f"nscd/p000/seed{seed}"] = _summary("nscd", seed, (0.280, 0.001), (0.8000, 0.0009), 40.0, 20.0)
        runs[f"lammps/p000/seed{seed}"] = _summary("lammps", seed, (0.281, 0.001), (0.8020, 0.0009), 120.0, 60.0)
    out = _sweep(tmp_path, runs)
    st, design = _state(), Design(looks=4)
    groups = _look(out, st, TOL, design, False)
    (key, pt), = st["points"].items()
    assert pt["decided"]["mu"]["status"] == "pass" and pt["decided"]["mu"]["look"] == 1
    assert set(pt["open"]) == {"phi"} and pt["status"] == "open"
    assert pt["level"] > 0.90  # the first look's boundary is stricter than one test's 90 %
    jobs = _plan_round(out, st, groups, design, budget_left=3600.0, cores=2)
    assert {j["kind"] for j in jobs} == {"extend"} and len(jobs) == 4
    strain = jobs[0]["strain"]
    assert 1.0 + 3.0 * 1.5 <= strain <= 1.0 + 3.0 * design.max_factor  # at least MIN_STEP, at most the plan
    # a second look with the same runs keeps mu's first verdict
    _look(out, st, TOL, design, False)
    assert st["points"][key]["decided"]["mu"]["look"] == 1


def test_cheap_samples_get_replicas_and_the_budget_shrinks_or_stops_a_round(tmp_path):
    """phi has no honest error (2 correlation times of window, 20 needed): extending the
    window 8x costs more than a third sample pair, whose scatter gives the error."""
    runs = {}
    for seed in (1, 2):
        for e, wall in (("nscd", 40.0), ("lammps", 40.0)):
            s = _summary(e, seed, (0.280, 0.004), (0.80 + 0.001 * seed, None), wall, 0.0, strain=1.2)
            s["phi_neff"] = 2.0
            s["steady_from"] = 1.0  # window 0.2 of 1.2 strain
            runs[f"{e}/p000/seed{seed}"] = s
    out = _sweep(tmp_path, runs)
    st, design = _state(), Design(looks=4)
    groups = _look(out, st, {"phi": TOL["phi"]}, design, False)
    jobs = _plan_round(out, st, groups, design, budget_left=3600.0, cores=2)
    assert jobs and {j["kind"] for j in jobs} == {"replica"}
    assert {j["seed"] for j in jobs} == {3} and sorted(j["engine"] for j in jobs) == ["lammps", "nscd"]
    assert all(j["out"].startswith("extra/") for j in jobs)
    # no budget for even the smallest step: no round, the point says why it stopped
    st2 = _state()
    groups = _look(out, st2, {"phi": TOL["phi"]}, design, False)
    assert _plan_round(out, st2, groups, design, budget_left=1.0, cores=2) == []
    assert next(iter(st2["points"].values()))["status"] == "budget spent"
