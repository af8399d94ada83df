#!/usr/bin/env python
"""Operator mutation testing of plain-Python (and numba-jitted) modules, run on demand.

Each mutant changes ONE operator of a module (AST level), is written into a
separate git worktree (never the tree you work in: other people run tests
there), and a fast test selection is run against it. A mutant is *killed*
when the tests fail, time out or cannot even import the mutated module
(collection error), and *survives* when they pass; the mutation score is
killed / (killed + survived).

Mutation operators (the wrong-physics edits a sign slip or a lost term makes):

* ``binop``: ``+ <-> -``, ``* <-> /``, ``** -> *``
* ``drop``: ``a + b -> a``, ``a - b -> a`` (a dropped term)
* ``neg``: ``-x -> x`` (a sign flip)
* ``const``: a numeric constant c -> 2 c (0 -> 1, 1 -> 2; constant scaling)
* ``cmp``: ``< <-> <=``, ``> <-> >=``, ``< <-> >``, ``== <-> !=``
* ``aug``: ``+= <-> -=``, ``*= <-> /=``
* ``bool``: ``and <-> or``

Docstrings, strings, type annotations, ``__all__`` and ``raise`` statements
are not mutated. The mutated module is written with :func:`ast.unparse`
(comments go; behaviour does not change otherwise).

numba: every mutant runs with its own ``NUMBA_CACHE_DIR``, a copy of the cache
the unmutated baseline run filled. The mutated file's kernels recompile
(numba's cache index holds each source file's time stamp and size, and every
kernel of a file is stamped with that file); kernels of other files stay
cached, which is safe only when no kernel calls a kernel of another file:
true for compare/ and md_reference/mapping.py (checked by ``--check-callees``
for the modules given; for nscd/kernels use a tool that clears the cache).

Usage::

    git worktree add --detach /tmp/mutc HEAD
    .venv/bin/python scripts/mutate_py.py --worktree /tmp/mutc \\
        --module compare/observables.py --module compare/coarse.py \\
        --tests tests/unit/test_compare_observables.py tests/unit/test_compare_coarse.py \\
        --sample 40 --seed 1 --out benchmarks/results/mutation_compare_observables.json

``--list`` prints the mutants without running them.
"""
from __future__ import annotations

import argparse
import ast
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

_BINOP_SWAP = {ast.Add: ast.Sub, ast.Sub: ast.Add, ast.Mult: ast.Div, ast.Div: ast.Mult,
               ast.Pow: ast.Mult}
_CMP_SWAP = {ast.Lt: [ast.LtE, ast.Gt], ast.LtE: [ast.Lt], ast.Gt: [ast.GtE, ast.Lt],
             ast.GtE: [ast.Gt], ast.Eq: [ast.NotEq], ast.NotEq: [ast.Eq]}
_AUG_SWAP = {ast.Add: ast.Sub, ast.Sub: ast.Add, ast.Mult: ast.Div, ast.Div: ast.Mult}
_SYM = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.Pow: "**", ast.Lt: "<",
        ast.LtE: "<=", ast.Gt: ">", ast.GtE: ">=", ast.Eq: "==", ast.NotEq: "!=",
        ast.And: "and", ast.Or: "or"}


@dataclass
class Mutant:
    """One mutation site and what it does."""
    id: str
    module: str
    line: int
    function: str
    operator: str
    description: str
    status: str = "not run"
    seconds: float = 0.0
    detail: str = ""


def _skip_nodes(tree: ast.AST) -> set[int]:
    """ids of nodes (and their descendants) that are never mutated."""
    skip: set[int] = set()

    def mark(node):
        for n in ast.walk(node):
            skip.add(id(n))

    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef, ast.Module)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                mark(body[0])
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            for a in node.args.args + node.args.kwonlyargs + node.args.posonlyargs:
                if a.annotation is not None:
                    mark(a.annotation)
            if node.returns is not None:
                mark(node.returns)
            for dec in node.decorator_list:
                mark(dec)
        if isinstance(node, ast.AnnAssign):
            mark(node.annotation)
        if isinstance(node, ast.Raise):
            mark(node)
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "__all__"
                                                for t in node.targets):
            mark(node)
        if isinstance(node, ast.JoinedStr):
            mark(node)
    return skip


def _enclosing_functions(tree: ast.AST) -> dict[int, str]:
    owner: dict[int, str] = {}

    def visit(node, name):
        for child in ast.iter_child_nodes(node):
            nm = child.name if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef,
                                                  ast.ClassDef)) else name
            owner[id(child)] = nm
            visit(child, nm)
    visit(tree, "<module>")
    return owner


def _sites(tree: ast.AST) -> list[tuple[int, str, str, int]]:
    """(node index in ast.walk order, operator, description, variant) of every mutation."""
    skip = _skip_nodes(tree)
    out = []
    for k, node in enumerate(ast.walk(tree)):
        if id(node) in skip:
            continue
        if isinstance(node, ast.BinOp) and type(node.op) in _BINOP_SWAP:
            a, b = _SYM[type(node.op)], _SYM[_BINOP_SWAP[type(node.op)]]
            out.append((k, "binop", f"{a} -> {b}", 0))
            if isinstance(node.op, (ast.Add, ast.Sub)):
                out.append((k, "drop", f"a {a} b -> a", 1))
        elif isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
            out.append((k, "neg", "-x -> x", 0))
        elif (isinstance(node, ast.Constant) and type(node.value) in (int, float)
              and not isinstance(node.value, bool)):
            v = node.value
            nv = 1 if v == 0 else 2 * v
            out.append((k, "const", f"{v!r} -> {nv!r}", 0))
        elif isinstance(node, ast.Compare):
            for q, op in enumerate(node.ops):
                for r, new in enumerate(_CMP_SWAP.get(type(op), [])):
                    out.append((k, "cmp", f"{_SYM[type(op)]} -> {_SYM[new]}", 10 * q + r))
        elif isinstance(node, ast.AugAssign) and type(node.op) in _AUG_SWAP:
            out.append((k, "aug", f"{_SYM[type(node.op)]}= -> {_SYM[_AUG_SWAP[type(node.op)]]}=", 0))
        elif isinstance(node, ast.BoolOp):
            new = ast.Or if isinstance(node.op, ast.And) else ast.And
            out.append((k, "bool", f"{_SYM[type(node.op)]} -> {_SYM[new]}", 0))
    return out


def _apply(src: str, index: int, operator: str, variant: int) -> ast.AST:
    t = ast.parse(src)  # a fresh tree: ast.walk order is the same as at enumeration
    nodes = list(ast.walk(t))
    node = nodes[index]
    if operator == "binop":
        node.op = _BINOP_SWAP[type(node.op)]()
    elif operator == "drop":
        _replace(t, node, node.left)
    elif operator == "neg":
        _replace(t, node, node.operand)
    elif operator == "const":
        node.value = 1 if node.value == 0 else 2 * node.value
    elif operator == "cmp":
        q, r = divmod(variant, 10)
        node.ops[q] = _CMP_SWAP[type(node.ops[q])][r]()
    elif operator == "aug":
        node.op = _AUG_SWAP[type(node.op)]()
    elif operator == "bool":
        node.op = ast.Or() if isinstance(node.op, ast.And) else ast.And()
    return ast.fix_missing_locations(t)


def _replace(tree: ast.AST, old: ast.AST, new: ast.AST) -> None:
    for parent in ast.walk(tree):
        for field, value in ast.iter_fields(parent):
            if value is old:
                setattr(parent, field, new)
                return
            if isinstance(value, list):
                for i, v in enumerate(value):
                    if v is old:
                        value[i] = new
                        return
    raise RuntimeError("node not found")


def enumerate_mutants(root: Path, module: str) -> list[Mutant]:
    """Every mutation site of ``module`` (path relative to ``root``); sources: :func:`mutant_source`."""
    src = (root / module).read_text()
    tree = ast.parse(src)
    owner = _enclosing_functions(tree)
    nodes = list(ast.walk(tree))
    mutants = []
    for index, operator, desc, variant in _sites(tree):
        node = nodes[index]
        mid = f"{Path(module).stem}:{node.lineno}:{operator}:{index}:{variant}"
        seg = ast.get_source_segment(src, node) or ""
        seg = " ".join(seg.split())
        if len(seg) > 80:
            seg = seg[:77] + "..."
        mutants.append(Mutant(id=mid, module=module, line=node.lineno,
                              function=owner.get(id(node), "<module>"), operator=operator,
                              description=f"{desc} in `{seg}`"))
    return mutants


def mutant_source(root: Path, mutant: Mutant) -> str | None:
    """The mutated module's source, or None when it unparses to the original (equivalent)."""
    src = (root / mutant.module).read_text()
    _, _, _, index, variant = mutant.id.split(":")
    new = ast.unparse(_apply(src, int(index), mutant.operator, int(variant)))
    return None if new == ast.unparse(ast.parse(src)) else new


def check_callees(root: Path, modules: list[str]) -> list[str]:
    """Names of jitted functions of a module called from another given module's kernels (should
    be empty for the cache copy to be safe)."""
    jitted: dict[str, set[str]] = {}
    for m in modules:
        tree = ast.parse((root / m).read_text())
        jitted[m] = {n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)
                     and any("njit" in ast.unparse(d) or "jit" in ast.unparse(d) for d in n.decorator_list)}
    bad = []
    for m in modules:
        tree = ast.parse((root / m).read_text())
        for fn in ast.walk(tree):
            if isinstance(fn, ast.FunctionDef) and fn.name in jitted[m]:
                for call in ast.walk(fn):
                    if isinstance(call, ast.Call) and isinstance(call.func, ast.Attribute):
                        name = call.func.attr
                        for other, names in jitted.items():
                            if other != m and name in names:
                                bad.append(f"{m}:{fn.name} -> {other}:{name}")
    return bad


def _run_tests(worktree: Path, python: str, tests: list[str], cache: Path, timeout: float,
               boundscheck: bool = False):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), PYTHONDONTWRITEBYTECODE="1")
    if boundscheck:  # numba then raises IndexError on out-of-bounds accesses
        env["NUMBA_BOUNDSCHECK"] = "1"
    cmd = [python, "-m", "pytest", *tests, "-x", "-q", "-p", "no:cacheprovider"]
    t0 = time.perf_counter()
    try:
        r = subprocess.run(cmd, cwd=worktree, env=env, capture_output=True, text=True,
                           timeout=timeout)
    except subprocess.TimeoutExpired:
        return "timeout", time.perf_counter() - t0, ""
    dt = time.perf_counter() - t0
    tail = [ln for ln in r.stdout.splitlines() if ln.strip()][-1:] or [""]
    if r.returncode == 0:
        return "survived", dt, tail[0]
    if r.returncode in (2, 3):  # the mutated module fails at import / collection: detected
        return "killed", dt, f"collection error (pytest rc {r.returncode}): {tail[0]}"[:200]
    failed = [ln for ln in r.stdout.splitlines() if ln.startswith("FAILED") or ln.startswith("ERROR")]
    return "killed", dt, (failed[0] if failed else tail[0])[:200]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--worktree", required=True, type=Path,
                    help="a linked git worktree (git worktree add --detach DIR HEAD)")
    ap.add_argument("--module", action="append", required=True, help="module path (repeatable)")
    ap.add_argument("--tests", nargs="+", required=True, help="pytest selection run per mutant")
    ap.add_argument("--sample", type=int, default=0, help="random mutants per module (0: all)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--only", nargs="*", default=None, help="mutant ids to run (overrides --sample)")
    ap.add_argument("--out", type=Path, help="results JSON")
    ap.add_argument("--list", action="store_true", help="print the mutants, run nothing")
    ap.add_argument("--boundscheck", action="store_true",
                    help="NUMBA_BOUNDSCHECK=1: out-of-bounds writes of a mutated kernel raise")
    ap.add_argument("--python", default=None, help="interpreter (default: WORKTREE/.venv/bin/python)")
    args = ap.parse_args(argv)

    wt = args.worktree.resolve()
    if not (wt / ".git").is_file():
        print(f"mutate_py: {wt} is not a linked git worktree (its .git must be a file): "
              "refusing to mutate a main working tree", file=sys.stderr)
        return 2
    for m in args.module:
        if not (wt / m).is_file():
            print(f"mutate_py: no module {m} in {wt}", file=sys.stderr)
            return 2
    python = args.python or str(wt / ".venv" / "bin" / "python")
    if not Path(python).exists():
        print(f"mutate_py: no interpreter {python} (pass --python)", file=sys.stderr)
        return 2
    bad = check_callees(wt, args.module)
    if bad:
        print("mutate_py: kernels call kernels of other mutated modules (the numba cache copy "
              f"would be stale): {bad}", file=sys.stderr)
        return 2

    rng = random.Random(args.seed)
    chosen: list[Mutant] = []
    totals = {}
    for m in args.module:
        muts = enumerate_mutants(wt, m)
        totals[m] = len(muts)
        if args.only is not None:
            pick = [x for x in muts if x.id in set(args.only)]
        elif args.sample and args.sample < len(muts):
            pick = sorted(rng.sample(muts, args.sample), key=lambda x: x.line)
        else:
            pick = muts
        chosen += pick
    if args.list:
        for x in chosen:
            print(f"{x.id:40s} {x.function:28s} {x.description}")
        print(f"{len(chosen)} of {sum(totals.values())} mutants ({totals})")
        return 0

    originals = {m: (wt / m).read_bytes() for m in args.module}
    work = Path(tempfile.mkdtemp(prefix="mutate_py_"))
    base_cache = work / "cache_base"
    base_cache.mkdir()  # stays empty when the tests compile no kernel
    status, base_s, detail = _run_tests(wt, python, args.tests, base_cache, timeout=1800,
                                        boundscheck=args.boundscheck)
    if status != "survived":
        print(f"mutate_py: the tests fail on the unmutated tree ({status}: {detail})", file=sys.stderr)
        return 1
    timeout = 3.0 * base_s + 60.0
    print(f"baseline: tests pass in {base_s:.1f} s; timeout per mutant {timeout:.0f} s", flush=True)
    t_start = time.perf_counter()
    try:
        for k, x in enumerate(chosen):
            target = wt / x.module
            src = mutant_source(wt, x)
            if src is None:
                x.status = "equivalent"
                continue
            target.write_text(src)
            cache = work / f"cache_{k}"
            shutil.copytree(base_cache, cache)
            try:
                x.status, x.seconds, x.detail = _run_tests(wt, python, args.tests, cache, timeout,
                                                           args.boundscheck)
            finally:
                target.write_bytes(originals[x.module])
                shutil.rmtree(cache, ignore_errors=True)
            print(f"[{k + 1}/{len(chosen)}] {x.status:11s} {x.seconds:6.1f} s  {x.id:36s} "
                  f"{x.function}: {x.description}", flush=True)
    finally:
        for m, b in originals.items():
            (wt / m).write_bytes(b)
        shutil.rmtree(work, ignore_errors=True)
    counts = {s: sum(1 for x in chosen if x.status == s)
              for s in ("killed", "timeout", "survived", "equivalent", "not run")}
    killed = counts["killed"] + counts["timeout"]
    denom = killed + counts["survived"]
    score = killed / denom if denom else float("nan")
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=wt, capture_output=True, text=True).stdout.strip()
    result = {"tool": "scripts/mutate_py.py", "commit": head, "modules": args.module,
              "tests": args.tests, "seed": args.seed, "boundscheck": args.boundscheck, "sample_per_module": args.sample,
              "mutants_total": totals, "mutants_run": len(chosen), "counts": counts,
              "score": score, "baseline_test_s": base_s,
              "wall_s": time.perf_counter() - t_start,
              "mutants": [asdict(x) for x in chosen]}
    print(f"score {score:.3f}: {counts}")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
