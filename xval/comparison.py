"""``xval compare``: pair the runs, judge them, write the report.

Exit with the overall verdict (xval.runner.VERDICT_EXIT): 0 pass, 1 fail, 3
inconclusive; 2 for input that cannot be compared (nothing written). The overall
verdict is over the quantities measured alike on like-for-like pairs
(compare.likeness); ``--allow-unlike`` lets unlike pairs in.
"""
from __future__ import annotations

import shlex
import sys
from pathlib import Path

from .runner import VERDICT_EXIT, BadInput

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
    """``xval compare``: pair, judge, report; exit with the verdict (0 pass, 1 fail, 3 inconclusive)."""
    from compare.judge import CompareInputError, judge, load_runs, pair_runs
    from compare.report import write_report
    from compare.verdict import ToleranceError, load_tolerances
    from compare.verdict_text import verdict_text
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise BadInput(f"--out {out}: exists and is not a directory")
    try:
        tol = load_tolerances(args.tolerances)
        spec = read_pairs(args.pairs) if args.pairs else None
        pairs = pair_runs(load_runs(args.dirs), spec)
    except (CompareInputError, ToleranceError) as e:
        raise BadInput(str(e)) from None
    rep = judge(pairs, tol, allow_unlike=getattr(args, "allow_unlike", False))
    cmd = ["xval", "compare", *args.dirs, "--out", str(out)]
    if args.tolerances:
        cmd += ["--tolerances", args.tolerances]
    if args.pairs:
        cmd += ["--pairs", args.pairs]
    if getattr(args, "allow_unlike", False):
        cmd += ["--allow-unlike"]
    page = write_report(rep, out, command=shlex.join(cmd))
    if not args.quiet:
        print(verdict_text(rep))
        print(f"report: {page}")
    if rep["verdict"] != "pass":
        bad = [f"{r['quantity']} ({r['engines']}) {r['status']}" for r in rep["table"]
               if r.get("in_verdict", True) and r["status"] != "pass"]
        print(f"xval compare: verdict {rep['verdict']}: " + ("; ".join(bad) or rep.get("verdict_reason", "")),
              file=sys.stderr)
    return VERDICT_EXIT[rep["verdict"]]
