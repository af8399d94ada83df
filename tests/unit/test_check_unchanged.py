"""scripts/check_unchanged.py: what it compares, what it ignores, how it labels a difference."""
from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import h5py
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def cu():
    spec = importlib.util.spec_from_file_location("check_unchanged", ROOT / "scripts" / "check_unchanged.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _run(d: Path, *, wall=1.0, steps=10, mu=0.3, h=(1.0, 2.0), profile=(0.5,), versions="a"):
    d.mkdir()
    (d / "summary.json").write_text(json.dumps({
        "engine": "nscd", "steps": steps, "wall_time_s": wall, "mu": mu,
        "version": {"numpy": versions}, "solver": {"shear_engine_run_time_s": wall, "sweeps": 3}}))
    with h5py.File(d / "trajectory.h5", "w") as f:
        f.create_dataset("observables/h", data=np.asarray(h, np.float64))
        f.create_dataset("profiles/mu", data=np.asarray(profile, np.float64))
        f.create_group("xval").attrs["versions"] = versions
        f["xval"].attrs["h0"] = 0.1
    return d


def test_identical_runs_but_times_and_versions(cu, tmp_path):
    a = cu.record(_run(tmp_path / "a"))
    b = cu.record(_run(tmp_path / "b", wall=9.0, versions="b"))
    assert cu.differences(a, b) == []


def test_every_change_is_found_and_labelled(cu, tmp_path):
    a = cu.record(_run(tmp_path / "a"))
    b = cu.record(_run(tmp_path / "b", steps=11, mu=0.3000000000000001, h=(1.0, 2.0000000000000004),
                       profile=(0.6,)))
    diff = cu.differences(a, b)
    by_key = {d.split(": ")[1]: cu.kind(d) for d in diff}
    assert by_key == {"steps": "engine", "mu": "analysis", "observables/h": "engine",
                      "profiles/mu": "analysis"}


def test_a_dtype_or_shape_change_with_the_same_bytes_differs(cu, tmp_path):
    a = cu.record(_run(tmp_path / "a", h=(1.0, 2.0)))
    b_dir = _run(tmp_path / "b")
    with h5py.File(b_dir / "trajectory.h5", "a") as f:
        del f["observables/h"]
        f.create_dataset("observables/h", data=np.asarray([[1.0, 2.0]], np.float64))
    assert [d.split(": ")[1] for d in cu.differences(a, cu.record(b_dir))] == ["observables/h"]
