"""Run every benchmark in this folder (bench_*.py); each writes JSON to benchmarks/results/.

Usage: .venv/bin/python benchmarks/run_all.py [--quick] [NAME ...]
Benchmarks are measurements on demand, never timed unit tests.
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main(argv: list[str]) -> int:
    quick = "--quick" in argv
    names = [a for a in argv if not a.startswith("--")]
    rc = 0
    for script in sorted(HERE.glob("bench_*.py")):
        if names and script.stem.removeprefix("bench_") not in names:
            continue
        cmd = [sys.executable, str(script)] + (["--quick"] if quick else [])
        print("==", " ".join(cmd), flush=True)
        rc |= subprocess.call(cmd)
    return rc


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
