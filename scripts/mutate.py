#!/usr/bin/env python
"""Mutation testing on demand: simple operator mutants, one at a time, on a copy.

For every Python file given, the mutants are simple operator changes found with
:mod:`ast` (each on one line, written back as text, so the rest of the file is
byte for byte the original):

* ``sign``: a unary minus dropped (``-x`` -> ``x``), or an assigned expression
  negated (``w = a * b`` -> ``w = -(a * b)``);
* ``arith``: ``+`` <-> ``-``, ``*`` <-> ``/`` (binary operators and ``+=`` / ``-=``);
* ``drop``: a term or factor dropped (``a + b`` -> ``a``, ``a - b`` -> ``a``,
  ``a * b`` -> ``a`` or ``b``);
* ``const``: a float literal scaled by 1.6 (``0.0`` and ``1.0`` become 1e-3 and 1.6);
* ``cmp``: ``<`` <-> ``<=``, ``>`` <-> ``>=``, ``==`` <-> ``!=``.

Each mutant is applied to a copy of the working tree (tracked and untracked,
not ignored files; the repository itself is never touched, so other runs in it
are not disturbed), the chosen pytest selection runs there with a timeout and
a fresh ``NUMBA_CACHE_DIR``, and the file is restored (content and mtime) before
the next one. A mutant is *killed* when the selection fails or times out,
*survived* when it passes. The fresh cache is seeded with the baseline's
compiled kernels of the modules that cannot see the mutant (neither the mutated
module nor any module importing it, transitively): numba keys a cached kernel
on its own file only, so everything downstream of the mutant is recompiled.

Mutants of your own (``--custom``, a JSON list of ``[file, line, original text,
mutated text]``) run first, e.g. a known wrong-physics change to prove a test.

Output: JSON (``--out``, default ``benchmarks/results/mutation_<tag>_<UTC>.json``)
with every mutant's file, line, original and mutated text, operator, outcome,
the test run's time and the last lines of a failing run; and the score
killed / (killed + survived).

Usage::

    .venv/bin/python scripts/mutate.py --files nscd/kernels/local.py nscd/kernels/step.py \\
        --tests "tests/unit/test_nscd_physics.py tests/unit/test_nscd_kernels.py" \\
        --sample 30 --seed 1 --timeout 300
    .venv/bin/python scripts/mutate.py --files compare/stats.py --list      # mutants only
    .venv/bin/python scripts/mutate.py --files nscd/kernels/step.py --only 'nscd/kernels/step.py:479:32:sign'
"""
from __future__ import annotations

import argparse
import ast
import datetime as _dt
import json
import os
import random
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

OPS = ("sign", "arith", "drop", "const", "cmp")
_ARITH = {ast.Add: ("+", "-"), ast.Sub: ("-", "+"), ast.Mult: ("*", "/"), ast.Div: ("/", "*")}
_CMP = {ast.Lt: ("<", "<="), ast.LtE: ("<=", "<"), ast.Gt: (">", ">="), ast.GtE: (">=", ">"),
        ast.Eq: ("==", "!="), ast.NotEq: ("!=", "==")}


@dataclass
class Mutant:
    """One mutant: replace ``original`` at (line, col) of ``file`` by ``mutant``."""
    id: str
    file: str
    line: int
    col: int
    original: str
    mutant: str
    op: str
    function: str
    source_line: str


def _docstring_nodes(tree) -> set[int]:
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.FunctionDef, ast.ClassDef, ast.AsyncFunctionDef)):
            if node.body and isinstance(node.body[0], ast.Expr) and isinstance(
                    getattr(node.body[0], "value", None), ast.Constant):
                out.add(id(node.body[0].value))
    return out


def _functions(tree):
    """(node, qualified name) of every function, outermost first."""
    out = []

    def walk(node, prefix):
        for ch in ast.iter_child_nodes(node):
            if isinstance(ch, (ast.FunctionDef, ast.AsyncFunctionDef)):
                name = prefix + ch.name
                out.append((ch, name))
                walk(ch, name + ".")
            elif isinstance(ch, ast.ClassDef):
                walk(ch, prefix + ch.name + ".")
            else:
                walk(ch, prefix)
    walk(tree, "")
    return out


def find_mutants(path: Path, rel: str, ops=OPS, functions: str | None = None,
                 exclude: str | None = None) -> list[Mutant]:
    """The mutants of one file (inside functions only; docstrings, and lines
    marked ``# no mutate``, skipped)."""
    import re
    src = path.read_text()
    lines = src.splitlines()
    tree = ast.parse(src)
    docs = _docstring_nodes(tree)
    pat = re.compile(functions) if functions else None
    xpat = re.compile(exclude) if exclude else None
    seen = set()
    out: list[Mutant] = []

    def add(line, col, original, mutant, op, fname):
        text = lines[line - 1]
        if text[col:col + len(original)] != original or "no mutate" in text:
            return
        key = (line, col, op, mutant)
        if key in seen:
            return
        seen.add(key)
        out.append(Mutant(f"{rel}:{line}:{col}:{op}:{mutant.strip()}", rel, line, col, original,
                          mutant, op, fname, text.strip()))

    def between(a, b, sym):
        """Column of operator ``sym`` between node a's end and node b's start (one line)."""
        if a.end_lineno != b.lineno:
            return None
        seg = lines[a.end_lineno - 1][a.end_col_offset:b.col_offset]
        if seg.replace("(", "").replace(")", "").strip() != sym:
            return None
        return a.end_col_offset + seg.index(sym)

    for fn, fname in _functions(tree):
        if (pat and not pat.search(fname)) or (xpat and xpat.search(fname)):
            continue
        for node in ast.walk(fn):
            if getattr(node, "lineno", None) is None:
                continue
            one_line = getattr(node, "end_lineno", node.lineno) == node.lineno
            if isinstance(node, ast.BinOp) and type(node.op) in _ARITH:
                sym, alt = _ARITH[type(node.op)]
                col = between(node.left, node.right, sym)
                if col is None:
                    continue
                if "arith" in ops:
                    add(node.lineno, col, sym, alt, "arith", fname)
                if "drop" in ops and one_line and type(node.op) in (ast.Add, ast.Sub, ast.Mult):
                    line = lines[node.lineno - 1]
                    whole = line[node.col_offset:node.end_col_offset]
                    left = line[node.left.col_offset:node.left.end_col_offset]
                    right = line[node.right.col_offset:node.right.end_col_offset]
                    if node.left.lineno == node.lineno and node.left.end_lineno == node.lineno:
                        add(node.lineno, node.col_offset, whole, left, "drop", fname)
                        if isinstance(node.op, ast.Mult):  # a * b -> b: a factor dropped
                            add(node.lineno, node.col_offset, whole, right, "drop", fname)
            elif isinstance(node, ast.AugAssign) and type(node.op) in (ast.Add, ast.Sub):
                sym, alt = _ARITH[type(node.op)]
                if node.target.end_lineno != node.value.lineno:
                    continue
                seg = lines[node.lineno - 1][node.target.end_col_offset:node.value.col_offset]
                if seg.strip() != sym + "=":
                    continue
                col = node.target.end_col_offset + seg.index(sym + "=")
                if "arith" in ops:
                    add(node.lineno, col, sym + "=", alt + "=", "arith", fname)
            elif (isinstance(node, ast.Assign) and len(node.targets) == 1 and one_line
                  and isinstance(node.value, ast.BinOp) and "sign" in ops):
                line = lines[node.lineno - 1]
                val = line[node.value.col_offset:node.value.end_col_offset]
                add(node.lineno, node.value.col_offset, val, f"-({val})", "sign", fname)
            elif isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub) and one_line:
                if "sign" in ops:
                    line = lines[node.lineno - 1]
                    whole = line[node.col_offset:node.end_col_offset]
                    inner = line[node.operand.col_offset:node.operand.end_col_offset]
                    if whole.startswith("-"):
                        add(node.lineno, node.col_offset, whole, inner, "sign", fname)
            elif isinstance(node, ast.Compare) and len(node.ops) == 1 and type(node.ops[0]) in _CMP:
                sym, alt = _CMP[type(node.ops[0])]
                col = between(node.left, node.comparators[0], sym)
                if col is not None and "cmp" in ops:
                    add(node.lineno, col, sym, alt, "cmp", fname)
            elif (isinstance(node, ast.Constant) and isinstance(node.value, float)
                  and id(node) not in docs and one_line and "const" in ops):
                text = lines[node.lineno - 1][node.col_offset:node.end_col_offset]
                v = node.value
                new = "1e-3" if v == 0.0 else repr(v * 1.6)
                add(node.lineno, node.col_offset, text, new, "const", fname)
    out.sort(key=lambda m: (m.file, m.line, m.col, m.op))
    return out


# --------------------------------------------------------------------------- the copy
def copy_tree(dst: Path) -> None:
    """Copy the working tree's tracked and untracked-not-ignored files to dst;
    the virtual environment is linked, not copied."""
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=ROOT,
                           capture_output=True, check=True).stdout.decode().split("\0")
    for f in files:
        if not f:
            continue
        s = ROOT / f
        if not s.is_file() or s.is_symlink():
            continue
        d = dst / f
        d.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(s, d)
    if (ROOT / ".venv").exists():
        (dst / ".venv").symlink_to(ROOT / ".venv")


def import_graph(tree_root: Path, package_dirs) -> dict[Path, set[Path]]:
    """file -> files it imports (within tree_root), from the import statements."""
    graph: dict[Path, set[Path]] = {}

    def resolve(mod: str) -> Path | None:
        p = tree_root.joinpath(*mod.split("."))
        if p.with_suffix(".py").is_file():
            return p.with_suffix(".py")
        if (p / "__init__.py").is_file():
            return p / "__init__.py"
        return None

    for d in package_dirs:
        for f in sorted(Path(d).rglob("*.py")):
            rel = f.relative_to(tree_root).with_suffix("")
            pkg = list(rel.parts[:-1]) if f.name != "__init__.py" else list(rel.parts[:-1])
            deps = set()
            try:
                tree = ast.parse(f.read_text())
            except SyntaxError:
                continue
            for node in ast.walk(tree):
                if isinstance(node, ast.Import):
                    for a in node.names:
                        r = resolve(a.name)
                        if r:
                            deps.add(r)
                elif isinstance(node, ast.ImportFrom):
                    if node.level:
                        base = pkg[:len(pkg) - (node.level - 1)] if node.level > 1 else pkg
                        mod = ".".join(base + ([node.module] if node.module else []))
                    else:
                        mod = node.module or ""
                    r = resolve(mod) if mod else None
                    if r:
                        deps.add(r)
                    for a in node.names:  # from pkg import module
                        r2 = resolve(f"{mod}.{a.name}" if mod else a.name)
                        if r2:
                            deps.add(r2)
            graph[f] = deps
    return graph


def dependents(graph, target: Path) -> set[Path]:
    """target and every file that imports it, transitively."""
    out = {target}
    changed = True
    while changed:
        changed = False
        for f, deps in graph.items():
            if f not in out and deps & out:
                out.add(f)
                changed = True
    return out


def seed_cache(base: Path, dst: Path, stale: set[Path]) -> None:
    """Copy the baseline numba cache, minus the kernels of the stale files (cache
    subdirectory ``<dir name>_<hash>``, file names ``<stem>.<function>-...``)."""
    if not base.exists():
        return
    for sub in base.iterdir():
        if not sub.is_dir():
            continue
        for f in sub.iterdir():
            drop = any(sub.name.startswith(p.parent.name + "_") and f.name.startswith(p.stem + ".")
                       for p in stale)
            if not drop:
                (dst / sub.name).mkdir(parents=True, exist_ok=True)
                shutil.copy2(f, dst / sub.name / f.name)


def run_tests(work: Path, tests: str, cache: Path, timeout: float) -> tuple[str, float, str]:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), PYTHONDONTWRITEBYTECODE="1")
    cmd = [str(work / ".venv" / "bin" / "python"), "-m", "pytest", "-x", "-q",
           "-p", "no:cacheprovider", *tests.split()]
    t = time.perf_counter()
    try:
        p = subprocess.run(cmd, cwd=work, env=env, capture_output=True, text=True,
                           timeout=timeout)
    except subprocess.TimeoutExpired:
        return "timeout", time.perf_counter() - t, ""
    tail = "\n".join((p.stdout + p.stderr).strip().splitlines()[-6:])
    return ("passed" if p.returncode == 0 else "failed"), time.perf_counter() - t, tail


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--files", nargs="+", required=True, help="files to mutate (repo-relative)")
    ap.add_argument("--tests", default="tests/unit", help="pytest arguments (one string)")
    ap.add_argument("--ops", default=",".join(OPS), help="operators: " + ",".join(OPS))
    ap.add_argument("--functions", default=None, help="regex on function names to mutate")
    ap.add_argument("--exclude", default=None, help="regex on function names not to mutate")
    ap.add_argument("--sample", type=int, default=0, help="random sample of this many (0: all)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--only", default=None, help="comma-separated mutant ids (see --list)")
    ap.add_argument("--custom", default=None,
                    help="JSON file: list of [file, line, original text, mutated text] mutants "
                         "(run before any --sample of the generated ones)")
    ap.add_argument("--timeout", type=float, default=600.0, help="per test run [s]")
    ap.add_argument("--list", action="store_true", help="list the mutants and exit")
    ap.add_argument("--tag", default="run")
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    ops = tuple(o.strip() for o in a.ops.split(","))
    bad = [o for o in ops if o not in OPS]
    if bad:
        print(f"mutate.py: unknown operator(s) {bad}; choose from {OPS}", file=sys.stderr)
        return 2
    muts: list[Mutant] = []
    for f in a.files:
        p = ROOT / f
        if not p.is_file():
            print(f"mutate.py: no such file {f}", file=sys.stderr)
            return 2
        muts += find_mutants(p, f, ops, a.functions, a.exclude)
    if a.custom:
        custom = []
        for f, line, original, mutant in json.loads(Path(a.custom).read_text()):
            text = (ROOT / f).read_text().splitlines()[line - 1]
            col = text.find(original)
            if col < 0:
                print(f"mutate.py: {f}:{line} has no {original!r}", file=sys.stderr)
                return 2
            custom.append(Mutant(f"{f}:{line}:{col}:custom:{mutant.strip()}", f, line, col,
                                 original, mutant, "custom", "", text.strip()))
        muts = custom + muts
    if a.only:
        want = [s.strip() for s in a.only.split(",")]
        by_id = {m.id: m for m in muts}
        missing = [w for w in want if w not in by_id]
        if missing:
            print(f"mutate.py: unknown mutant id(s) {missing}", file=sys.stderr)
            return 2
        chosen = [by_id[w] for w in want]
    elif a.sample and a.sample < len(muts):
        gen = [m for m in muts if m.op != "custom"]
        chosen = [m for m in muts if m.op == "custom"] + sorted(
            random.Random(a.seed).sample(gen, min(a.sample, len(gen))),
            key=lambda m: (m.file, m.line, m.col))
    else:
        chosen = muts
    if a.list:
        for m in chosen:
            print(f"{m.id}\t{m.function}\t{m.source_line}")
        print(f"{len(chosen)} of {len(muts)} mutants", file=sys.stderr)
        return 0
    stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y%m%dT%H%M%S")
    out = Path(a.out) if a.out else ROOT / "benchmarks" / "results" / f"mutation_{a.tag}_{stamp}.json"
    tmp = Path(tempfile.mkdtemp(prefix="xval_mutate_"))
    work = tmp / "tree"
    results = []
    try:
        copy_tree(work)
        graph = import_graph(work, sorted({(work / f).parent for f in a.files}
                                          | {work / f.split("/")[0] for f in a.files}))
        base_cache = tmp / "cache_base"
        status, secs, tail = run_tests(work, a.tests, base_cache, a.timeout)
        print(f"baseline: {status} in {secs:.0f} s", flush=True)
        if status != "passed":
            print(f"mutate.py: the unmutated selection does not pass:\n{tail}", file=sys.stderr)
            return 2
        for k, m in enumerate(chosen):
            target = work / m.file
            orig = target.read_bytes()
            st = target.stat()
            try:
                lines = orig.decode().split("\n")
                line = lines[m.line - 1]
                lines[m.line - 1] = line[:m.col] + m.mutant + line[m.col + len(m.original):]
                target.write_text("\n".join(lines))
                cache = tmp / f"cache_{k}"
                seed_cache(base_cache, cache, dependents(graph, target))
                status, secs, tail = run_tests(work, a.tests, cache, a.timeout)
            finally:
                target.write_bytes(orig)
                os.utime(target, ns=(st.st_atime_ns, st.st_mtime_ns))
                shutil.rmtree(tmp / f"cache_{k}", ignore_errors=True)
            outcome = "survived" if status == "passed" else "killed"
            results.append({**asdict(m), "outcome": outcome, "status": status,
                            "seconds": round(secs, 1), "tail": tail if outcome == "killed" else ""})
            print(f"[{k + 1}/{len(chosen)}] {outcome:8s} {status:7s} {secs:6.0f} s  {m.id}  "
                  f"({m.source_line})", flush=True)
            _write(out, a, ops, muts, chosen, results, stamp, complete=False)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    doc = _write(out, a, ops, muts, chosen, results, stamp, complete=len(results) == len(chosen))
    print(f"score {doc['killed']}/{doc['killed'] + doc['survived']}; {out}")
    return 0


def _write(out: Path, a, ops, muts, chosen, results, stamp, complete: bool) -> dict:
    """The JSON report, rewritten after every mutant (``complete`` false until the
    last one: an interrupted run keeps what it measured)."""
    killed = sum(r["outcome"] == "killed" for r in results)
    survived = sum(r["outcome"] == "survived" for r in results)
    doc = {"files": a.files, "tests": a.tests, "ops": list(ops), "functions": a.functions,
           "exclude": a.exclude, "custom": a.custom,
           "seed": a.seed, "sample": a.sample, "candidates": len(muts), "chosen": len(chosen),
           "run": len(results), "complete": complete, "killed": killed, "survived": survived,
           "score": killed / (killed + survived) if results else None,
           "when": stamp, "python": sys.version.split()[0], "results": results}
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp")
    tmp.write_text(json.dumps(doc, indent=1) + "\n")
    os.replace(tmp, out)
    return doc


if __name__ == "__main__":
    raise SystemExit(main())
