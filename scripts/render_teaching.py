#!/usr/bin/env python3
"""Build the teaching notebooks from docs/teaching/src/ and render them to HTML.

  .venv/bin/python scripts/render_teaching.py            # write the .ipynb, run each (full set), write html/
  .venv/bin/python scripts/render_teaching.py --build    # only write the .ipynb from their sources
  .venv/bin/python scripts/render_teaching.py --check    # exit 1 if a committed .ipynb differs from its source
  .venv/bin/python scripts/render_teaching.py --quick 01 # the quick set, only lessons whose name starts 01

The HTML (docs/teaching/html/) is the full run's output, stamped with the date and commit.
"""
from __future__ import annotations

import argparse
import datetime
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from examples import notebooks as NB  # noqa: E402


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    p.add_argument("only", nargs="*", help="name prefixes of the notebooks to render [all]")
    p.add_argument("--build", action="store_true", help="only write the notebooks")
    p.add_argument("--check", action="store_true", help="exit 1 if a notebook differs from its source")
    p.add_argument("--quick", action="store_true", help="render the quick parameter set")
    p.add_argument("--no-solutions", action="store_true", help="render the lessons only")
    a = p.parse_args(argv)
    if a.check:
        stale = NB.build(check=True)
        for s in stale:
            print(f"stale: {s.relative_to(ROOT)} (run scripts/render_teaching.py --build)", file=sys.stderr)
        return 1 if stale else 0
    for s in NB.build():
        print(f"wrote {s.relative_to(ROOT)}")
    if a.build:
        return 0
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                            text=True).stdout.strip()
    stamp = f"{datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC, commit {commit}"
    for src, nb in NB.sources():
        if a.only and not any(nb.stem.startswith(o) for o in a.only):
            continue
        if a.no_solutions and nb.parent.name == "solutions":
            continue
        out = NB.HTML / ("solutions" if nb.parent.name == "solutions" else "")
        t = time.time()
        h = NB.render_html(nb, out, quick=a.quick)
        text = h.read_text().replace("<body", f"<!-- rendered {stamp}{' (quick set)' if a.quick else ''} -->\n<body", 1)
        h.write_text(text)
        print(f"rendered {h.relative_to(ROOT)} in {time.time() - t:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
