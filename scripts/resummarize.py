#!/usr/bin/env python3
"""Recompute run summaries with the current analysis, without rerunning the engines.

When compare.analysis changes (new keys, a new estimator), completed runs keep
their trajectories; this rewrites each run's summary.json from its trajectory.h5
and scene.toml with the engine facts of its old summary (xval.engine_api.EngineResult
fields) and the analysis of today. The old summary is kept beside it as
summary.pre_resummarize.json; the new one is written atomically.

    .venv/bin/python scripts/resummarize.py RUN_DIR [RUN_DIR ...]
    .venv/bin/python scripts/resummarize.py SWEEP_DIR        # every done run of its sweep.json
"""
from __future__ import annotations

import dataclasses
import json
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from compare.analysis import summarize  # noqa: E402
from xval.engine_api import EngineResult, atomic_write_text, json_text  # noqa: E402
from xval.scene import load_scene  # noqa: E402


def _runs(paths):
    for p in map(Path, paths):
        if (p / "summary.json").exists():
            yield p
        elif (p / "sweep.json").exists():
            for r in json.loads((p / "sweep.json").read_text()).get("runs", []):
                if r.get("status") == "done" and r.get("summary"):
                    yield (p / r["summary"]).parent
        else:
            raise SystemExit(f"resummarize: {p}: neither a run (summary.json) nor a sweep (sweep.json)")


def resummarize(run: Path) -> dict:
    old = json.loads((run / "summary.json").read_text())
    names = {f.name for f in dataclasses.fields(EngineResult)}
    facts = {k: old[k] for k in names if k in old}
    facts.setdefault("versions", old.get("version", {}))
    result = EngineResult(**facts)
    scene = load_scene(run / "scene.toml")
    new = summarize(run / "trajectory.h5", scene, result, engine=old["engine"])
    for k, v in old.items():  # run facts the analysis does not make (version, timings, store, extension)
        new.setdefault(k, v)
    shutil.copyfile(run / "summary.json", run / "summary.pre_resummarize.json")
    atomic_write_text(run / "summary.json", json_text(new))
    return new


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if not argv:
        print(__doc__, file=sys.stderr)
        return 2
    for run in _runs(argv):
        s = resummarize(run)
        print(f"resummarize: {run}: mu {s.get('mu')}, phi {s.get('phi')}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
