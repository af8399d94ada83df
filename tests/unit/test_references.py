"""References that cannot drift: the generated docs equal what scripts/gen_refs.py writes
now, and what the writers write validates against docs/spec/*.schema.json."""
from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

from compare.analysis import SUMMARY_KEYS, summarize
from compare.synthetic import write_square_shear_trajectory
from tests.schema_check import assert_valid, validator
from xval.engine_api import EngineResult

ROOT = Path(__file__).resolve().parents[2]
REFERENCE = ROOT / "compare" / "data" / "reference" / "default_lammps" / "reference.json"


def _gen_refs():
    spec = importlib.util.spec_from_file_location("gen_refs", ROOT / "scripts" / "gen_refs.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_committed_references_are_current():
    stale = []
    for path, text in _gen_refs().references().items():
        if not path.exists() or path.read_text() != text:
            stale.append(str(path.relative_to(ROOT)))
    assert not stale, (f"stale generated references: {', '.join(stale)}; "
                       "run `.venv/bin/python scripts/gen_refs.py` and commit its output")


def test_scene_key_reference_lists_every_key_and_its_bounds():
    from xval.scene import parameter_docs
    text = (ROOT / "docs" / "guide" / "scene-keys.md").read_text()
    for key in parameter_docs():
        assert f"| `{key}` |" in text, key
    assert "must be in (0, 1]" in text  # a bound read from the scene model's checks
    assert "| `nscd.dt` | NSCD |" in text  # an engine's check
    from xval import scene
    for b in getattr(scene, "PLAUSIBLE", ()):
        assert f"| `{b.key}` | " in text.split("## Legal but implausible values")[1], b.key


def test_cli_reference_lists_every_subcommand_and_option():
    from xval.cli import build_parser
    import argparse
    text = (ROOT / "docs" / "guide" / "cli.md").read_text()
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    for name, sp in sub.choices.items():
        assert f"## xval {name}\n" in text, name
        for a in sp._actions:
            if isinstance(a, argparse._HelpAction):
                continue
            for opt in a.option_strings:
                assert f"`{opt}" in text or f", {opt}" in text, (name, opt)


def test_margin_reference_lists_every_tolerance():
    import tomllib
    text = (ROOT / "docs" / "guide" / "tolerances.md").read_text()
    doc = tomllib.loads((ROOT / "compare" / "data" / "tolerances.toml").read_text())
    for q in doc:
        if q != "defaults":
            assert f"| `{q}` |" in text, q


def test_schemas_are_valid_and_require_the_interface_keys():
    s = validator("summary").schema
    assert s["required"] == list(SUMMARY_KEYS)  # docs/spec/interfaces.md's table
    assert all(k in s["properties"] for k in SUMMARY_KEYS)
    validator("report")


def _result(h0):
    return EngineResult(steps=500, strain=0.5, wall_time_s=2.0, compression_time_s=1.0, h0=h0,
                        wall_speed=0.05, max_overlap=0.0, mean_overlap=0.0,
                        overlap_sampling="every step", solver={"sweeps_mean": 3.0},
                        versions={"xval": "0.1.0", "engine": "synthetic"})


SETS = ["walls.roughness_ratio=1.0", "walls.rows=2", "geometry.height=16", "run.output_every=0.01",
        "run.strain=0.5"]


@pytest.fixture(scope="module")
def summaries(tmp_path_factory):
    """summary.json of a steady and of a too-short synthetic run, as xval run writes them."""
    from xval.engine_api import atomic_write_text, json_text
    from xval.scene import scene_from_toml
    from tests.conftest import BASE_SCENE
    scene = scene_from_toml(BASE_SCENE, SETS)
    out = {}
    for name, n_frames in (("steady", 40), ("short", 3)):
        d = tmp_path_factory.mktemp(name)
        truth = write_square_shear_trajectory(d / "trajectory.h5", scene, n_col=10, n_row=6,
                                              n_frames=n_frames, mu=0.3, shear_rate=2.0,
                                              noise=0.02, velocity_noise=1e-5, seed=1)
        s = summarize(d / "trajectory.h5", scene, _result(truth["h"]), engine="nscd")
        atomic_write_text(d / "summary.json", json_text(s))
        out[name] = d
    return out


def test_summary_of_the_writer_validates(summaries):
    assert json.loads((summaries["steady"] / "summary.json").read_text())["steady"] is True
    assert json.loads((summaries["short"] / "summary.json").read_text())["steady"] is False
    for d in summaries.values():
        assert_valid(d / "summary.json", "summary")


def test_schema_refuses_an_undocumented_or_missing_key(summaries):
    s = json.loads((summaries["steady"] / "summary.json").read_text())
    with pytest.raises(AssertionError, match="undocumented_key"):
        assert_valid({**s, "undocumented_key": 1.0}, "summary")
    with pytest.raises(AssertionError, match="'mu_err' is a required property"):
        assert_valid({k: v for k, v in s.items() if k != "mu_err"}, "summary")
    with pytest.raises(AssertionError, match="steady"):
        assert_valid({**s, "steady": "yes"}, "summary")


def test_stored_reference_summaries_validate():
    for r in json.loads(REFERENCE.read_text())["runs"]:
        assert_valid(r["summary"], "summary")


def test_report_of_xval_compare_validates(summaries, tmp_path):
    from xval.cli import main
    s = json.loads((summaries["steady"] / "summary.json").read_text())
    md = tmp_path / "md"
    md.mkdir()
    (md / "summary.json").write_text(json.dumps({**s, "engine": "lammps", "engine_hash": "lmp-h"}))
    rc = main(["compare", str(summaries["steady"]), str(md), "--out", str(tmp_path / "rep"), "--quiet"])
    assert rc in (0, 1, 3)  # a verdict, whichever; bad input would be 2
    assert_valid(tmp_path / "rep" / "report.json", "report")
