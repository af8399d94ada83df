"""``xval compare``: pair the runs, judge them, write the report.

Exit 0 when every judged quantity passes, 1 when any fails or is inconclusive,
2 for input that cannot be compared (nothing written).
"""
from __future__ import annotations

import shlex
import sys
from pathlib import Path

from .runner import EXIT_FAIL, EXIT_OK, BadInput

__all__ = ["cmd_compare", "read_pairs"]


def read_pairs(path: str) -> list[tuple[str, str]]:
    """A --pairs file: TOML ``pairs = [["run label a", "run label b"], ...]``."""
    import tomllib
    try:
        doc = tomllib.loads(Path(path).read_text())
    except FileNotFoundError:
        raise BadInput(f"--pairs {path}: no such file") from None
    except tomllib.TOMLDecodeError as e:
        raise BadInput(f"--pairs {path}: not valid TOML ({e})") from None
    pairs = doc.get("pairs")
    if (not isinstance(pairs, list) or not pairs or set(doc) != {"pairs"}
            or not all(isinstance(p, list) and len(p) == 2 and all(isinstance(x, str) for x in p)
                       for p in pairs)):
        raise BadInput(f"--pairs {path}: expected only pairs = [[\"label a\", \"label b\"], ...]")
    return [(a, b) for a, b in pairs]


def cmd_compare(args) -> int:
    """``xval compare``: pair, judge, report; exit 0 all pass, 1 any fail or inconclusive."""
    from compare.judge import CompareInputError, judge, load_runs, pair_runs
    from compare.report import write_report
    from compare.verdict import ToleranceError, load_tolerances
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise BadInput(f"--out {out}: exists and is not a directory")
    try:
        tol = load_tolerances(args.tolerances)
        spec = read_pairs(args.pairs) if args.pairs else None
        pairs = pair_runs(load_runs(args.dirs), spec)
    except (CompareInputError, ToleranceError) as e:
        raise BadInput(str(e)) from None
    rep = judge(pairs, tol)
    cmd = ["xval", "compare", *args.dirs, "--out", str(out)]
    if args.tolerances:
        cmd += ["--tolerances", args.tolerances]
    if args.pairs:
        cmd += ["--pairs", args.pairs]
    page = write_report(rep, out, command=shlex.join(cmd))
    if not args.quiet:
        w = max([len(r["quantity"]) for r in rep["table"]] + [8])
        for r in rep["table"]:
            print(f"{r['quantity']:<{w}}  {r['engines']:<20} {r['status']:<13} {r['worst']['reason']}")
        print(f"report: {page}")
    bad = [f"{r['quantity']} ({r['engines']}) {r['status']}" for r in rep["table"] if r["status"] != "pass"]
    if bad:
        print(f"xval compare: verdict {rep['verdict']}: " + "; ".join(bad), file=sys.stderr)
        return EXIT_FAIL
    return EXIT_OK
