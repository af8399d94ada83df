"""The import rule (ARCHITECTURE.md, "Packages and who may import whom").

* the core (``xval``'s scene, units, sample, trajectory, engines, engine_api,
  settle) imports none of ``nscd``, ``md_reference``, ``compare`` and no app module;
* ``nscd``, ``md_reference`` and ``compare`` import the core only: no app module,
  and not each other;
* the app layer (cli, runner, demo, comparison, sweep, study, bench, decide) may
  import everything;
* no import cycle among the ``xval`` modules.

Every import counts: absolute and relative (``from .cli import x``, ``from .. import
y``), at module level and inside functions (``ast.walk`` visits the whole tree).
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("xval", "nscd", "md_reference", "compare")
LOWER = ("nscd", "md_reference", "compare")

#: the core: modules of xval that nscd, md_reference and compare may import
CORE = {"xval", "xval.scene", "xval.units", "xval.hdf5_flags", "xval.sample", "xval.trajectory", "xval.engines",
        "xval.engine_api", "xval.settle", "xval.compression_store"}
#: the app layer (a subpackage counts with its modules)
APP = {"xval.cli", "xval.runner", "xval.demo", "xval.comparison", "xval.sweep", "xval.study",
       "xval.bench", "xval.decide", "xval.extend"}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    mods = {}
    for pkg in PACKAGES:
        for p in sorted((ROOT / pkg).rglob("*.py")):
            mods[_module_name(p)] = p
    return mods


def imports_of(name: str, path: Path, known: set[str]) -> set[str]:
    """Every module ``name`` imports, relative imports resolved, the whole tree walked.

    ``from pkg import x`` counts as importing ``pkg.x`` where that is a module, else ``pkg``.
    """
    tree = ast.parse(path.read_text(), filename=str(path))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base_parts = package.split(".")
                if node.level > 1:
                    base_parts = base_parts[:-(node.level - 1)]
                base = ".".join(base_parts + ([node.module] if node.module else []))
            else:
                base = node.module
            for a in node.names:
                sub = f"{base}.{a.name}"
                out.add(sub if sub in known else base)
    return out


def _layer(mod: str) -> str:
    top = mod.split(".")[0]
    if top != "xval":
        return top
    if mod in CORE:
        return "core"
    if any(mod == a or mod.startswith(a + ".") for a in APP):
        return "app"
    return "unclassified"


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    known = set(mods)
    return {m: imports_of(m, p, known) for m, p in mods.items()}


def _violations(graph: dict[str, set[str]]) -> list[str]:
    bad = []
    for mod, imps in sorted(graph.items()):
        layer = _layer(mod)
        if layer == "unclassified":
            bad.append(f"{mod}: not classified as core or app (add it to CORE or APP in this test)")
            continue
        for imp in sorted(imps):
            top = imp.split(".")[0]
            if top not in PACKAGES:
                continue
            il = _layer(imp)
            if layer == "core" and (top in LOWER or il == "app"):
                bad.append(f"{mod} (core) imports {imp} ({il})")
            elif layer in LOWER and il == "app":
                bad.append(f"{mod} ({layer}) imports the app module {imp}")
            elif layer in LOWER and top in LOWER and top != layer:
                bad.append(f"{mod} ({layer}) imports {imp} ({top})")
    return bad


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The import cycles among xval modules (one per strongly connected component)."""
    nodes = sorted(m for m in graph if m.split(".")[0] == "xval")
    edges = {m: sorted(i for i in graph[m] if i in graph and i.split(".")[0] == "xval" and i != m)
             for m in nodes}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in nodes:
        if v not in index:
            visit(v)
    return out


def test_layers_import_only_downwards():
    graph = _graph()
    assert {"xval.scene", "xval.cli", "nscd.simulation", "compare.analysis"} <= set(graph)
    bad = _violations(graph)
    assert not bad, "\n".join(bad)


def test_no_import_cycle_among_xval_modules():
    cycles = _cycles(_graph())
    assert not cycles, "import cycles: " + "; ".join(" <-> ".join(c) for c in cycles)


def test_every_core_and_app_name_is_a_module_or_a_future_one():
    mods = set(_graph())
    assert CORE - mods <= {"xval.compression_store"}  # (being written beside this test)
    assert APP - mods <= {"xval.decide"}


# --- the checker itself: each rule fails on a stray import ----------------------------

@pytest.mark.parametrize("name,file,text,want", [
    ("xval.scene", "scene.py", "def f():\n    from .cli import main\n", "xval.cli"),  # relative, nested
    ("xval.scene", "scene.py", "from . import sweep\n", "xval.sweep"),               # from . import <module>
    ("xval.sweep.plan", "plan.py", "from ..runner import BadInput\n", "xval.runner"),  # two levels up
    ("xval.sweep.plan", "plan.py", "from .index import x\n", "xval.sweep.index"),
    ("xval.sweep", "__init__.py", "from .plan import x\n", "xval.sweep.plan"),       # a package's own
    ("compare.report", "report.py", "import xval.cli\n", "xval.cli"),
])
def test_imports_of_resolves_relative_and_nested_imports(tmp_path, name, file, text, want):
    p = tmp_path / file
    p.write_text(text)
    known = {"xval.cli", "xval.sweep", "xval.runner", "xval.sweep.index", "xval.sweep.plan"}
    assert want in imports_of(name, p, known)


def test_a_stray_import_is_caught():
    graph = _graph()
    broken = {k: set(v) for k, v in graph.items()}
    broken["xval.scene"].add("xval.cli")                 # core -> app
    broken["compare.analysis"].add("xval.sweep")         # compare -> app
    broken["nscd.simulation"].add("compare.analysis")    # engine -> compare
    broken["xval.sample"].add("md_reference.mapping")    # core -> engine
    bad = "\n".join(_violations(broken))
    for s in ("xval.scene (core) imports xval.cli", "compare.analysis (compare) imports the app module xval.sweep",
              "nscd.simulation (nscd) imports compare.analysis", "xval.sample (core) imports md_reference.mapping"):
        assert s in bad
    broken["xval.runner"].add("xval.cli")                # cli -> runner -> cli
    assert any("xval.cli" in c and "xval.runner" in c for c in _cycles(broken))
