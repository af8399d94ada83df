"""The fault matrix (issue 26, item 6): no fault loses a result or leaves one that claims
to be complete; each trial either resumes bit for bit or stops with one line.

Rows and trials: :mod:`tests.faults.faults`; the default tier runs each row's ``quick``
trials (one kill -9 of an NSCD run and of a LAMMPS run, one full disk, one bit-rot of a
stopped and of a complete run, one kill -9 of a pool sweep with its immediate rerun, two
--force sweeps at once), the slow tier the full counts.
"""
from __future__ import annotations

import pytest

from .faults import MD_ENGINES, ROWS, Row, references, run_row


@pytest.fixture(scope="module")
def refs(tmp_path_factory):
    root = tmp_path_factory.mktemp("faults")
    return root, references(root)


def _available(engine: str) -> bool:
    from xval.runner import load_engine
    mod = load_engine(engine)
    return mod is not None and (not hasattr(mod, "available") or mod.available())


def _params(tier: str):
    out = []
    for r in ROWS:
        n = r.quick if tier == "quick" else r.slow
        if n:
            marks = [pytest.mark.slow] if tier == "slow" else []
            engine = r.id.split("-")[0]
            if engine in MD_ENGINES and not _available(engine):
                marks.append(pytest.mark.skip(reason=f"engine {engine} not available"))
            if r.xfail:  # a known defect: strict, so a fix shows (then drop the xfail)
                marks.append(pytest.mark.xfail(strict=True, reason=r.xfail))
            out.append(pytest.param(r, n, id=r.id, marks=marks))
    return out


def _check(row: Row, res: dict):
    c = res["counts"]
    bad = [n for n in res["notes"] if n["outcome"] in ("lost", "false_complete")]
    assert c["lost"] == 0 and c["false_complete"] == 0, f"{row.id}: {c}: {bad[:3]}"
    assert c["equal"] + c["stopped"] == res["trials"]


@pytest.mark.parametrize("row,trials", _params("quick"))
def test_fault_row_quick(row, trials, refs):
    root, r = refs
    _check(row, run_row(row, root, r, trials))


@pytest.mark.parametrize("row,trials", _params("slow"))
def test_fault_row_slow(row, trials, refs):
    root, r = refs
    _check(row, run_row(row, root, r, trials))


def test_outcome_classes_can_fail(refs, tmp_path):
    """The comparison sees a changed dataset and a changed summary value (a matrix that
    cannot fail proves nothing)."""
    import json
    import shutil

    import h5py
    from .faults import same_result
    root, r = refs
    d = tmp_path / "copy"
    shutil.copytree(r[3], d)
    assert same_result(d, r[3]) is None
    assert same_result(d, r[4]) is not None  # another seed
    with h5py.File(d / "trajectory.h5", "r+") as f:
        ds = f["frames"][list(f["frames"].keys())[0]]
        ds[-1] = ds[-1] + 1
    assert "differs" in same_result(d, r[3])
    shutil.copy(r[3] / "trajectory.h5", d / "trajectory.h5")
    s = json.loads((d / "summary.json").read_text())
    s["mu"] = (s.get("mu") or 0) + 1e-15
    (d / "summary.json").write_text(json.dumps(s))
    assert "summary differs" in same_result(d, r[3])
