"""The stress matrix (issue 14, item 5): each case runs stably or stops with a diagnostic.

Cases, bounds and measurements: :mod:`tests.stress.stress_cases`. A quick subset runs in the
default tier (:data:`QUICK`); the rest is marked slow. A case whose engine produces a result
that looks complete but is wrong is a strict xfail naming the defect (it turns into a failure
once the engine is fixed: then drop the xfail).
"""
from __future__ import annotations

import shutil

import pytest

from .stress_cases import BOUNDS, CASES, Case, measure, run_case, verdict

#: the default-tier subset: every refusal and early stop, and the cheap stable cases (NSCD
#: 1-7 s each on 2 loaded cores; LAMMPS only at kappa 1e2, where its dt is 10 x the default's)
QUICK = {
    "nscd-dt1e-4", "nscd-dt1.1e-3", "nscd-dt1.3e-3", "nscd-dt3e-3-dver1", "nscd-dt9e-3-dver1",
    "nscd-dver0.02", "nscd-I1e-4", "nscd-I1e-4-dt1e-3", "nscd-I0.3-dt1e-4",
    "nscd-Sigma1e2-unsettled", "nscd-Sigma1e6", "nscd-film4d", "nscd-ratio5-1row",
    "nscd-e0.9-closed", "nscd-mu0", "nscd-cap1", "nscd-cap3", "nscd-wall-light",
    "nscd-wall-heavy-unsettled", "lammps-dtf0.11", "lammps-e0", "lammps-kappa1e2",
    "liggghts-dtf0.11", "lammps-wall-light", "liggghts-wall-light", "nscd-fixed-nver-edge",
}


def _available(engine: str) -> bool:
    if engine == "lammps":
        from md_reference import lammps
        return lammps.available()
    if engine == "liggghts":
        from md_reference import liggghts
        return liggghts.available()
    return True


def _marks(c: Case):
    marks = []
    if c.id not in QUICK:
        marks.append(pytest.mark.slow)
    if c.engine in ("lammps", "liggghts"):
        marks.append(getattr(pytest.mark, f"needs_{c.engine}"))
        if c.expect == "stable" or c.expect == "failed":
            marks.append(pytest.mark.skipif(not _available(c.engine),
                                            reason=f"{c.engine} not available"))
    if c.xfail:
        marks.append(pytest.mark.xfail(strict=True, reason=c.xfail))
    return marks


@pytest.mark.parametrize("case", [pytest.param(c, id=c.id, marks=_marks(c)) for c in CASES])
def test_stress_case(case: Case, tmp_path):
    """Runs stably within the bounds, or stops with the diagnostic line and exit code."""
    run = run_case(case, tmp_path / "run")
    m = measure(case, run)
    bad = verdict(case, m)
    shutil.rmtree(tmp_path / "run", ignore_errors=True)
    assert not bad, f"{case.id}: " + "; ".join(bad)
    if case.id == "nscd-film4d":
        # force columns: the shear stress changes sign for part of the time (measured 35 %)
        assert 0.05 < m["neg_xy_fraction"] < 0.95
    if case.id == "nscd-cap3":
        # every step at the cap, and the summary says so
        assert m["cap_fraction"] == 1.0 and m["sweeps_mean"] == 3.0


def test_case_ids_unique_and_quick_subset_known():
    ids = [c.id for c in CASES]
    assert len(ids) == len(set(ids))
    assert QUICK <= set(ids)


def _m(**kw):
    base = {"rc": 0, "message": "", "cost_s": 1.0, "written": True, "summary": True, "nan": False,
            "force_balance": 0.0, "yy_vs_wall": 0.0, "xy_vs_wall": 0.0, "max_overlap": 0.001,
            "kappa": 1e4, "summary_yy_vs_wall": 0.0, "summary_yy_z": 1.0, "h_block_range": 0.0,
            "block_force_balance": 0.0}
    base.update(kw)
    return base


@pytest.mark.parametrize("kw, expect", [
    ({}, ""),
    ({"nan": True}, "non-finite"),
    ({"force_balance": 2 * BOUNDS["force_balance"]}, "force_balance"),
    ({"yy_vs_wall": 0.2}, "yy_vs_wall"),
    ({"xy_vs_wall": 0.2}, "xy_vs_wall"),
    ({"max_overlap": 0.04}, "max_overlap"),
    ({"max_overlap": float("nan")}, "max_overlap"),
    ({"rc": 1, "message": "xval: run failed: x"}, "exit 1"),
    ({"summary_yy_z": 5.0}, "standard errors"),
])
def test_verdict_flags_garbage(kw, expect):
    """The verdict itself: each violated bound of a stable case is named."""
    bad = verdict(Case("x", "nscd"), _m(**kw))
    assert (not bad) if not expect else any(expect in b for b in bad)


def test_verdict_of_stops_checks_code_message_and_leftovers():
    c = Case("x", "nscd", expect="refused", match=r"nscd\.dt: .* 0\.25 d_ver")
    ok = _m(rc=2, message="xval: error: nscd.dt: 1 s moves ... than 0.25 d_ver", written=False,
            summary=False)
    assert verdict(c, ok) == []
    assert any("exit 0" in b for b in verdict(c, {**ok, "rc": 0}))
    assert any("does not match" in b for b in verdict(c, {**ok, "message": "xval: error: other"}))
    assert any("written" in b for b in verdict(c, {**ok, "written": True}))
    f = Case("y", "nscd", expect="failed", match="interpenetration")
    assert any("looks complete" in b
               for b in verdict(f, _m(rc=1, message="interpenetration", summary=True)))
    md = Case("z", "lammps")
    assert verdict(md, _m(max_overlap=0.004, kappa=1e4)) == []      # 40 / kappa
    assert verdict(md, _m(max_overlap=0.006, kappa=1e4)) != []      # 60 / kappa
    # at I = 0.3 the impacts add 3 I / sqrt(kappa) = 0.009 d
    assert verdict(md, _m(max_overlap=0.012, kappa=1e4, I_nominal=0.3)) == []
    assert verdict(md, _m(max_overlap=0.016, kappa=1e4, I_nominal=0.3)) != []
