"""The import rule: the core imports none of nscd, md_reference, compare."""
from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
FORBIDDEN = {"nscd", "md_reference", "compare"}


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


def test_core_imports_no_engine_or_analysis():
    core = [p for p in (ROOT / "xval").glob("*.py") if p.name != "cli.py"]
    assert core
    for p in core:
        bad = _imports(p) & FORBIDDEN
        assert not bad, f"{p.name} imports {bad}"


def test_engines_and_compare_do_not_import_each_other():
    for pkg in FORBIDDEN:
        for p in (ROOT / pkg).rglob("*.py"):
            bad = _imports(p) & (FORBIDDEN - {pkg})
            assert not bad, f"{p.relative_to(ROOT)} imports {bad}"
