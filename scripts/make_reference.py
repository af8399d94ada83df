#!/usr/bin/env python3
"""Regenerate a stored MD reference for `xval compare` (compare/reference.py).

Runs the embedded default scene in one MD engine at the given inertial numbers
and samples through `xval sweep`, then packs the summaries and steady profiles
(with the per-frame layer sums the profile L2 needs) into OUT/reference.json:

    .venv/bin/python scripts/make_reference.py --values 0.02 --set run.strain=9.0 \
        --samples 101-104,111-114                                   # the shipped one
    .venv/bin/python scripts/make_reference.py --engine liggghts --out /tmp/ref_lgt

The shipped reference: compare/data/reference/default_lammps (LAMMPS, kappa 1e4,
dt 0.02 t_c, 8 samples at I_e = 0.02, strain 9: about 20 CPU-minutes; 5.9 MB).
NSCD runs of the default scene on those samples pair with it on sample_hash
(`make regression` runs them and judges them):

    .venv/bin/xval run xval/data/default.toml --engine nscd --out runs/s101 \
        --set loading.inertial_number=0.02 --set run.strain=9.0 --set scene.seed=101
    .venv/bin/xval compare runs/s1* compare/data/reference/default_lammps --out runs/rep

`--from DIR ...` packs finished sweep directories (of these settings) instead of
running them; the recorded command is still the one that regenerates them.
"""
from __future__ import annotations

import argparse
import shlex
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from compare.reference import pack_reference  # noqa: E402
from xval.demo import DEMO_INERTIAL_NUMBERS  # noqa: E402
from xval.engines import MD_ENGINES  # noqa: E402
from xval.scene import DEFAULT_SCENE_PATH  # noqa: E402

DEFAULT_OUT = ROOT / "compare" / "data" / "reference" / "default_lammps"

SWEEP = """[sweep]
name = "reference_default_{engine}"
base = "{base}"
engines = ["{engine}"]
seeds = [{seeds}]
set = [{sets}]

[[axis]]
key = "loading.inertial_number"
values = [{values}]
"""


def sample_seeds(text: str) -> list[int]:
    """'101-104,111-114' -> [101, 102, 103, 104, 111, 112, 113, 114]."""
    out = []
    for part in text.split(","):
        lo, _, hi = part.strip().partition("-")
        a, b = int(lo), int(hi or lo)
        if b < a:
            raise ValueError(f"--samples: {part!r} runs backwards")
        out.extend(range(a, b + 1))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--engine", default="lammps", choices=MD_ENGINES)
    demo = ",".join(f"{v:g}" for v in DEMO_INERTIAL_NUMBERS)
    ap.add_argument("--values", default=demo, help=f"inertial numbers [the demo's: {demo}]")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a key of the default scene (e.g. run.strain=4)")
    ap.add_argument("--samples", default="1",
                    help="sample seeds, ranges allowed (e.g. 101-104,111-114) [1]")
    ap.add_argument("--from", dest="src", nargs="+", metavar="SWEEP_DIR",
                    help="pack these finished sweep directories instead of running (they must be "
                         "what the other options describe: the command recorded is the one that "
                         "regenerates them)")
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--work", help="sweep directory to keep [a temporary one]")
    ap.add_argument("--out", default=str(DEFAULT_OUT))
    a = ap.parse_args(argv)
    try:
        seeds = sample_seeds(a.samples)
    except ValueError as e:
        print(f"make_reference: {e}", file=sys.stderr)
        return 2
    values = ", ".join(repr(float(v)) for v in a.values.split(","))
    # the command that regenerates the reference (what it holds, not where it was made)
    words = ["--engine", a.engine, "--values", a.values, "--samples", a.samples]
    words += [w for x in a.set for w in ("--set", x)]
    if Path(a.out).resolve() != DEFAULT_OUT.resolve():
        words += ["--out", a.out]
    me = "scripts/make_reference.py " + shlex.join(words)
    desc = (f"{a.engine} on the embedded default scene at I_e = {a.values}, samples {a.samples} "
            f"({', '.join(a.set) or 'defaults'})")
    with tempfile.TemporaryDirectory() as tmp:
        if a.src:
            works = [Path(d) for d in a.src]
        else:
            sets = ", ".join(f'"{x}"' for x in a.set)
            text = SWEEP.format(engine=a.engine, base=DEFAULT_SCENE_PATH, sets=sets, values=values,
                                seeds=", ".join(map(str, seeds)))
            work = Path(a.work) if a.work else Path(tmp) / "sweep"
            sf = Path(tmp) / "reference_sweep.toml"
            sf.write_text(text)
            cmd = [sys.executable, "-m", "xval.cli", "sweep", str(sf), "--out", str(work)]
            if a.workers:
                cmd += ["--workers", str(a.workers)]
            rc = subprocess.call(cmd, cwd=ROOT)
            if rc != 0:
                print(f"make_reference: the sweep failed (exit {rc}); nothing packed", file=sys.stderr)
                return rc
            works = [work]
        path = pack_reference(works, a.out, command=me, description=desc, engine=a.engine)
    print(f"make_reference: wrote {path} ({path.stat().st_size / 1024:.0f} kB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
