#!/usr/bin/env python
"""Check that a code change left results unchanged: quick runs of every engine, bit for bit.

Runs a fixed set of short scenes (the smallest that exercise each engine: NSCD
with walls and periodic, LAMMPS on one and two ranks, LIGGGHTS) through
``xval run`` and compares each run's ``summary.json`` and the datasets and
attributes of its ``trajectory.h5`` with a stored baseline, exactly: floats
are compared by their JSON text (Python's shortest round-trip repr), datasets
by the SHA-256 of their bytes, dtype and shape. Only what legitimately varies
between two runs of the same code is left out: the ``version`` block of the
summary and the ``versions`` attribute of the trajectory (library versions,
platform, executable paths), the summary's ``compression`` block (the
compression store's bookkeeping; the runs here use no store,
``XVAL_COMPRESSION_CACHE=off``) and every summary key ending in ``_time_s``
(wall and engine run times).

The code under test is the tree this script lives in: the runs get
``PYTHONPATH=<that tree>`` first, and the script refuses to run when
``xval``, ``nscd``, ``md_reference`` or ``compare`` would be imported from
anywhere else (e.g. from an editable install of another checkout).

Usage::

    .venv/bin/python scripts/check_unchanged.py            # compare with the baseline
    .venv/bin/python scripts/check_unchanged.py --write    # (re)make the baseline
    .venv/bin/python scripts/check_unchanged.py --cases nscd_walls,lammps
    .venv/bin/python scripts/check_unchanged.py --cases all   # also LAMMPS on two ranks
    .venv/bin/python scripts/check_unchanged.py --against 8aa8c2b   # vs a commit, run now
    .venv/bin/python scripts/check_unchanged.py --engine-only       # engines' output only

With ``--against REV`` the baseline is made on the spot from commit REV (a
temporary git worktree; the runs of both trees take twice the time), which
separates a refactor from behaviour changes committed before it. Each
difference is labelled [engine] (the trajectory's engine output, the summary's
EngineResult keys) or [analysis] (the rest of the summary and /profiles, which
compare writes).

``--engine-only`` fails on [engine] differences only (the analysis changes on
purpose more often than the engines do; its differences are still printed).

Exit status: 0 all cases identical; 1 a case differs (each difference is
printed: the key or dataset, baseline and new value); 2 bad usage, a missing
engine or a run that failed.

The baseline (tests/data/check_unchanged_baseline.json) records how it was
made (commit, command, date, machine). Bits are machine-specific (compiler,
CPU, library builds): compare on the machine that made the baseline.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
BASELINE = ROOT / "tests" / "data" / "check_unchanged_baseline.json"
PACKAGES = ("xval", "nscd", "md_reference", "compare")

# The scenes are written out here (not read from inputs/ or xval/data/), so that
# editing a shipped scene file does not read as a change of the code. Each is
# the named file as of commit 8aa8c2b, comments dropped.

#: inputs/default_quick.toml: 100 disks, rough counter-moving walls
WALLS_QUICK = """\
[scene]
name = "default_quick"
seed = 1

[particles]
n = 100
d_min = 0.010
d_max = 0.020
density = 2900.0
friction = 0.29
restitution = 0.0

[walls]
roughness_ratio = 0.5
spacing_factor = 1.7
rows = 1
bottom = "counter"

[geometry]
length = 15
height = 14.7

[compression]
max_wall_speed = 0.2
settle_tolerance = 1e-3

[loading]
pressure = 10000.0
inertial_number = 0.01

[run]
strain = 0.3
output_every = 0.02

[nscd]
dt = 1e-4
tolerance = 1e-3

[md]
stiffness = 1e4
restitution = 0.1
"""

#: inputs/tiny_periodic_quick.toml (40 disks, two wall rows, fixed bottom) with
#: I_e = 0.01 in place of its shear rate (see TINY_MD)
PERIODIC_QUICK = """\
[scene]
name = "tiny_periodic_quick"
seed = 1

[particles]
n = 40
d_min = 0.010
d_max = 0.020
density = 2900.0
friction = 0.29
restitution = 0.0

[walls]
roughness_ratio = 0.6666666666666666
spacing_factor = 2.0
rows = 2
bottom = "fixed"

[geometry]
length = 10
height = 9.2

[compression]
max_wall_speed = 0.2
settle_tolerance = 1e-3

[loading]
pressure = 35000.0
inertial_number = 0.01

[run]
strain = 3.0
output_every = 0.02

[nscd]
dt = 1e-4
tolerance = 1e-3

[md]
stiffness = 1e4
restitution = 0.1
"""

#: the tiny scene of tests/integration/test_lammps_pipeline.py at strain 0.3 and
#: I_e = 0.01 (the settle rule's fixed inertial number, xval.settle: the compression
#: then does not depend on I_e, so the case stays valid across that rule's change)
TINY_MD = """\
[scene]
name = "tiny-md"
seed = 3
[particles]
n = 40
d_min = 0.010
d_max = 0.020
restitution = 0.0
[walls]
roughness_ratio = 0.5
spacing_factor = 1.7
bottom = "counter"
[geometry]
length = 10
height = 10
[compression]
max_wall_speed = 0.5
settle_tolerance = 1e-2
max_time = 0.5
[loading]
pressure = 10000.0
inertial_number = 0.01
[run]
strain = 0.3
output_every = 0.05
z_window_every = 1
[md]
stiffness = 1e4
restitution = 0.1
"""

#: xval/data/default.toml (the embedded default scene), for the LIGGGHTS case's overrides
DEFAULT = """\
[scene]
name = "default"
seed = 1

[particles]
n = 300
d_min = 0.010
d_max = 0.020
density = 2900.0
friction = 0.29
restitution = 0.0

[walls]
roughness_ratio = 0.5
spacing_factor = 1.7
rows = 1
bottom = "counter"

[geometry]
length = 25
height = 25.8

[compression]
max_wall_speed = 0.2
settle_tolerance = 1e-3

[loading]
pressure = 10000.0
inertial_number = 0.01

[run]
strain = 2.0

[nscd]
dt = 1e-4
tolerance = 1e-3

[md]
stiffness = 1e4
restitution = 0.1
"""

#: the tiny LIGGGHTS overrides of tests/integration/test_liggghts_run.py, at I_e = 0.01
#: (as TINY_MD) and strain 0.3
TINY_LIGGGHTS = ["particles.n=40", "geometry.length=8", "geometry.height=12", "md.stiffness=1e3",
                 "loading.inertial_number=0.01", "run.strain=0.3", "run.output_every=0.05",
                 "compression.max_time=1.0", "run.z_window_every=1"]

#: short NSCD runs: a looser settle tolerance (compression in about a second) and a
#: window record every frame
NSCD_SHORT = ["compression.settle_tolerance=1e-2", "run.z_window_every=1"]

#: name -> (engine, scene text, --set overrides, MPI ranks)
CASES: dict[str, tuple[str, str, list[str], int]] = {
    "nscd_walls": ("nscd", WALLS_QUICK, ["run.strain=0.2", *NSCD_SHORT], 1),
    "nscd_periodic": ("nscd", PERIODIC_QUICK, ["run.strain=0.3", *NSCD_SHORT], 1),
    "lammps": ("lammps", TINY_MD, [], 1),
    "lammps_mpi2": ("lammps", TINY_MD, ["run.strain=0.1"], 2),
    "liggghts": ("liggghts", DEFAULT, TINY_LIGGGHTS, 1),
}

#: the cases run by default (about a minute on an idle 2-core machine); lammps_mpi2
#: (two ranks under mpiexec, whose ranks busy-wait: 3-4 minutes on a loaded
#: 2-core machine) runs with --cases all or by name
DEFAULT_CASES = ("nscd_walls", "nscd_periodic", "lammps", "liggghts")

#: top-level summary blocks left out: library versions; the compression store's
#: bookkeeping (key, store path, reused: the runs here run with the store off)
IGNORED_SUMMARY = ("version", "compression")
IGNORED_SUFFIX = "_time_s"          # wall / engine run times, at any depth
IGNORED_ATTRS = {"xval": ("versions",), "h5md/creator": ("version",)}


class Failure(Exception):
    """A case could not be run (exit 2)."""


def _env(root: Path) -> dict[str, str]:
    env = dict(os.environ)
    # every case compresses afresh: a stored compression (xval.compression_store)
    # would make a run depend on what earlier runs left in the store
    env["XVAL_COMPRESSION_CACHE"] = "off"
    env["PYTHONPATH"] = os.pathsep.join([str(root)] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    return env


def check_imports(root: Path = ROOT) -> dict[str, str]:
    """Where the runs will import the packages from; refuse if not from ``root``."""
    code = ("import importlib, json, sys\n"
            f"print(json.dumps({{p: importlib.import_module(p).__file__ for p in {PACKAGES!r}}}))")
    out = subprocess.run([sys.executable, "-c", code], env=_env(root), cwd=tempfile.gettempdir(),
                         capture_output=True, text=True)
    if out.returncode != 0:
        raise Failure(f"importing {', '.join(PACKAGES)} failed: {out.stderr.strip().splitlines()[-1:]}")
    where = json.loads(out.stdout)
    wrong = {p: f for p, f in where.items() if not Path(f).resolve().is_relative_to(root)}
    if wrong:
        raise Failure(f"packages import from outside {root}: {wrong}")
    return where


def run_case(name: str, work: Path, root: Path = ROOT) -> Path:
    """Run one case with ``xval run`` (the code in ``root``) in a subprocess; its run directory."""
    engine, text, sets, mpi = CASES[name]
    path = work / f"{name}.toml"
    path.write_text(text)
    out = work / name
    argv = ["run", str(path), "--engine", engine, "--out", str(out), "--quiet"]
    for s in sets:
        argv += ["--set", s]
    if mpi > 1:
        argv += ["--mpi", str(mpi)]
    cmd = [sys.executable, "-c", "import sys; from xval.cli import main; sys.exit(main(sys.argv[1:]))", *argv]
    proc = subprocess.run(cmd, env=_env(root), cwd=str(work), capture_output=True, text=True)
    if proc.returncode != 0:
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-3:]
        raise Failure(f"{name}: xval {' '.join(argv)} exited {proc.returncode}: {' | '.join(tail)}")
    return out


def _jsonable(v):
    if isinstance(v, np.ndarray):
        return [_jsonable(x) for x in v.tolist()] if v.ndim else _jsonable(v.item())
    if isinstance(v, list):
        return [_jsonable(x) for x in v]
    if isinstance(v, (bytes, np.bytes_)):
        return v.decode()
    if isinstance(v, np.generic):
        return v.item()
    return v


def _filter(d: dict) -> dict:
    return {k: (_filter(v) if isinstance(v, dict) else v) for k, v in d.items() if not k.endswith(IGNORED_SUFFIX)}


def record(run_dir: Path) -> dict:
    """The compared content of one run: the filtered summary and the trajectory's digests."""
    summary = json.loads((run_dir / "summary.json").read_text())
    summary = _filter({k: v for k, v in summary.items() if k not in IGNORED_SUMMARY})
    datasets: dict[str, str] = {}
    attrs: dict[str, object] = {}
    with h5py.File(run_dir / "trajectory.h5", "r") as f:
        def visit(name, obj):
            skip = IGNORED_ATTRS.get(name, ())
            for k, v in obj.attrs.items():
                if k not in skip:
                    attrs[f"{name}@{k}"] = json.dumps(_jsonable(v), sort_keys=True)
            if isinstance(obj, h5py.Dataset):
                a = np.ascontiguousarray(obj[()])
                h = hashlib.sha256(f"{a.dtype.str}{a.shape}".encode())
                h.update(a.tobytes())
                datasets[name] = h.hexdigest()
        visit("/", f)
        f.visititems(visit)
    return {"summary": summary, "trajectory_attrs": attrs, "trajectory_datasets": datasets}


#: summary keys the engine's EngineResult gives (xval.engine_api); every other
#: summary key, and the trajectory's /profiles (written by compare), is analysis
ENGINE_SUMMARY_KEYS = ("engine", "scene", "scene_hash", "engine_hash", "sample_hash", "physics_hash",
                       "n_particles", "d_nominal", "steps", "strain", "h0", "wall_speed",
                       "max_overlap", "mean_overlap", "overlap_sampling", "solver", "engine_physics",
                       "not_honoured", "compression")


def kind(line: str) -> str:
    """'engine' or 'analysis': which side of the code a difference line comes from."""
    part, key = line.split(": ", 2)[:2]
    if part == "summary":
        return "engine" if key.split(".")[0] in ENGINE_SUMMARY_KEYS else "analysis"
    return "analysis" if key.startswith("profiles") else "engine"


def _leaves(o, prefix=""):
    if isinstance(o, dict):
        for k, v in o.items():
            yield from _leaves(v, f"{prefix}.{k}" if prefix else k)
    else:
        yield prefix, json.dumps(o, sort_keys=True)


def differences(base: dict, new: dict) -> list[str]:
    """Every leaf that differs between two records (added, removed or changed)."""
    out = []
    for part in ("summary", "trajectory_attrs", "trajectory_datasets"):
        a = dict(_leaves(base.get(part, {})))
        b = dict(_leaves(new.get(part, {})))
        for k in sorted(set(a) | set(b)):
            if a.get(k) != b.get(k):
                av, bv = a.get(k, "<absent>"), b.get(k, "<absent>")
                out.append(f"{part}: {k}: baseline {av[:120]} != now {bv[:120]}")
    return out


def _git(*args: str) -> str:
    r = subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True)
    return r.stdout.strip() if r.returncode == 0 else "?"


def baseline_at(rev: str, names: list[str]) -> dict:
    """A baseline made now from commit ``rev`` (a temporary ``git worktree``)."""
    sha = _git("rev-parse", "--verify", "--quiet", f"{rev}^{{commit}}")
    if sha == "?" or not sha:
        raise Failure(f"--against: {rev!r} is not a commit of {ROOT}")
    with tempfile.TemporaryDirectory(prefix="check_unchanged_base_") as tmp:
        tree = Path(tmp) / "tree"
        r = subprocess.run(["git", "worktree", "add", "--detach", "--quiet", str(tree), sha],
                           cwd=ROOT, capture_output=True, text=True)
        if r.returncode != 0:
            raise Failure(f"--against: git worktree add failed: {r.stderr.strip()}")
        try:
            check_imports(tree)
            print(f"baseline code: {tree} (commit {sha[:10]})")
            work = Path(tmp) / "runs"
            work.mkdir()
            cases = {}
            for name in names:
                t0 = time.perf_counter()
                cases[name] = record(run_case(name, work, tree))
                print(f"  ran {name:14s} {time.perf_counter() - t0:6.1f} s (baseline)", flush=True)
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(tree)], cwd=ROOT,
                           capture_output=True)
    return {"made_with": {"commit": sha, "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())},
            "cases": cases}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--write", action="store_true", help="make the baseline instead of comparing with it")
    p.add_argument("--baseline", type=Path, default=BASELINE, help=f"baseline file (default {BASELINE})")
    p.add_argument("--cases", default=",".join(DEFAULT_CASES),
                   help=f"comma-separated cases, or 'all' (default: {','.join(DEFAULT_CASES)}; "
                        f"known: {', '.join(CASES)})")
    p.add_argument("--keep", type=Path, default=None, help="keep the run directories here")
    p.add_argument("--engine-only", action="store_true",
                   help="fail on differences in the engines' output only; those in the analysis "
                        "(summary statistics, /profiles) are counted but do not fail")
    p.add_argument("--against", metavar="REV", default=None,
                   help="compare with a commit instead of the stored baseline: its code is checked "
                        "out in a temporary git worktree and run first (twice the time)")
    a = p.parse_args(argv)
    names = list(CASES) if a.cases == "all" else [c for c in a.cases.split(",") if c]
    unknown = [c for c in names if c not in CASES]
    if unknown:
        print(f"check_unchanged: unknown case(s) {unknown}; known: {', '.join(CASES)}", file=sys.stderr)
        return 2
    base = None
    if a.against:
        if a.write:
            print("check_unchanged: --against and --write exclude each other", file=sys.stderr)
            return 2
        try:
            base = baseline_at(a.against, names)
        except Failure as e:
            print(f"check_unchanged: {e}", file=sys.stderr)
            return 2
    elif not a.write:
        if not a.baseline.exists():
            print(f"check_unchanged: no baseline at {a.baseline} (make one with --write)", file=sys.stderr)
            return 2
        base = json.loads(a.baseline.read_text())
    try:
        where = check_imports()
        print(f"code under test: {ROOT} (commit {_git('rev-parse', '--short', 'HEAD')}"
              f"{', with uncommitted changes' if _git('status', '--porcelain', '--untracked-files=no') else ''})")
        for pkg, f in where.items():
            print(f"  {pkg:13s} {f}")
        records: dict[str, dict] = {}
        with tempfile.TemporaryDirectory(prefix="check_unchanged_") as tmp:
            work = a.keep or Path(tmp)
            work.mkdir(parents=True, exist_ok=True)
            for name in names:
                t0 = time.perf_counter()
                records[name] = record(run_case(name, work))
                print(f"  ran {name:14s} {time.perf_counter() - t0:6.1f} s", flush=True)
    except Failure as e:
        print(f"check_unchanged: {e}", file=sys.stderr)
        return 2
    if a.write:
        doc = {"made_with": {
            "commit": _git("rev-parse", "HEAD"),
            "uncommitted_changes": bool(_git("status", "--porcelain", "--untracked-files=no")),
            "command": "python scripts/check_unchanged.py --write --cases " + ",".join(names),
            "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "machine": f"{platform.node()} {platform.platform()} {platform.processor() or platform.machine()}",
            "python": sys.version.split()[0],
            "ignored": {"summary_blocks": list(IGNORED_SUMMARY), "summary_key_suffix": IGNORED_SUFFIX,
                        "trajectory_attrs": {k: list(v) for k, v in IGNORED_ATTRS.items()}},
        }, "cases": {n: {"engine": CASES[n][0], "scene_toml": CASES[n][1], "set": CASES[n][2],
                         "mpi": CASES[n][3], **records[n]} for n in names}}
        if a.baseline.exists() and set(names) != set(CASES):   # a subset: keep the other cases
            old = json.loads(a.baseline.read_text())
            doc["cases"] = {**old.get("cases", {}), **doc["cases"]}
        a.baseline.parent.mkdir(parents=True, exist_ok=True)
        a.baseline.write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")
        print(f"baseline written: {a.baseline} ({len(names)} cases)")
        return 0
    bad = 0
    for name in names:
        if name not in base.get("cases", {}):
            print(f"{name}: not in the baseline")
            bad += 1
            continue
        diff = differences(base["cases"][name], records[name])
        n_summary = sum(1 for _ in _leaves(records[name]["summary"]))
        n_data = len(records[name]["trajectory_datasets"])
        if diff:
            n_eng = sum(kind(x) == "engine" for x in diff)
            bad += 1 if (n_eng or not a.engine_only) else 0
            print(f"{name}: {len(diff)} difference(s): {n_eng} in the engine's output, "
                  f"{len(diff) - n_eng} in the analysis")
            eng = [x for x in diff if kind(x) == "engine"]
            ana = [x for x in diff if kind(x) == "analysis"]
            shown = eng[:40] + ana[:max(0, 40 - len(eng))]
            for line in shown:
                print(f"    [{kind(line)}] {line}")
            if len(diff) > len(shown):
                print(f"    ... and {len(diff) - len(shown)} more")
        else:
            print(f"{name}: identical ({n_summary} summary values, {n_data} datasets)")
    made = base.get("made_with", {})
    print(f"baseline: {a.baseline.name if not a.against else 'run now'}, commit "
          f"{str(made.get('commit', '?'))[:10]}, {made.get('date_utc', '?')}")
    what = "the engines' output" if a.engine_only else "results"
    print(f"UNCHANGED ({what})" if not bad else f"CHANGED: {bad} of {len(names)} case(s) differ")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
