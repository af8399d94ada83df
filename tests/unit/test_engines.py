"""The engine registry (xval.engines) is the one list of engines."""
from __future__ import annotations

import ast
from pathlib import Path

from xval import engines as E

ROOT = Path(__file__).resolve().parents[2]
#: the code that must read the registry instead of listing engines (tests may list them)
CODE = ("xval", "nscd", "md_reference", "compare", "benchmarks", "scripts", "examples", "inputs")


def test_registry_entries_are_consistent():
    assert E.NAMES == tuple(e.name for e in E.ENGINES) and len(set(E.NAMES)) == len(E.NAMES)
    assert E.ORDER == {n: i for i, n in enumerate(E.NAMES)}
    assert set(E.MD_ENGINES) == {e.name for e in E.ENGINES if e.family == "md"}
    assert {e.family for e in E.ENGINES} == {"nscd", "md"}
    assert len({e.colour for e in E.ENGINES}) == len(E.ENGINES)
    assert len({e.letter for e in E.ENGINES}) == len(E.ENGINES)
    assert E.engine("nosuch") is None and E.engine("nscd").module == "nscd.simulation"


def test_engine_module_imports_or_says_none():
    mod = E.engine_module("nscd")
    assert mod is not None and callable(mod.run) and callable(mod.check)
    for name in E.NAMES:
        mod = E.engine_module(name)  # None only when the engine's package is not installed
        assert mod is None or all(callable(getattr(mod, f)) for f in ("run", "check", "available"))


def test_every_engine_has_a_default_cost_rate():
    from xval.sweep import DEFAULT_RATES
    assert set(DEFAULT_RATES) == set(E.NAMES)


def _engine_lists(path: Path) -> list[str]:
    """Literal sequences naming every engine or every MD engine, and literal engine -> constant maps."""
    names, md = set(E.NAMES), set(E.MD_ENGINES)
    found = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, (ast.Tuple, ast.List, ast.Set)):
            got = {x.value for x in node.elts if isinstance(x, ast.Constant) and isinstance(x.value, str)}
            if got >= md or got >= names:
                found.append(f"{path.relative_to(ROOT)}:{node.lineno}: {sorted(got & names)}")
        elif isinstance(node, ast.Dict):
            keys = {k.value for k in node.keys if isinstance(k, ast.Constant) and isinstance(k.value, str)}
            if len(keys & names) >= 2 and all(isinstance(v, ast.Constant) for v in node.values):
                found.append(f"{path.relative_to(ROOT)}:{node.lineno}: map {sorted(keys & names)}")
    return found


#: literals that hold engine names but are no list of engines
NOT_ENGINE_LISTS = {"scripts/check_unchanged.py": "DEFAULT_CASES: names of check cases"}


def test_no_other_list_of_engines():
    found = []
    for top in CODE:
        for p in sorted((ROOT / top).rglob("*.py")):
            if p != ROOT / "xval" / "engines.py" and str(p.relative_to(ROOT)) not in NOT_ENGINE_LISTS:
                found += _engine_lists(p)
    assert not found, "engine lists outside xval/engines.py (read the registry):\n" + "\n".join(found)


def test_the_check_finds_a_list(tmp_path):
    p = ROOT / "xval" / "_tmp_engine_list_probe.py"
    try:
        p.write_text('A = ("lammps", "liggghts")\nB = {"nscd": 0, "lammps": 1}\nC = ["nscd", "lammps"]\n')
        got = _engine_lists(p)
    finally:
        p.unlink()
    assert len(got) == 2 and ":1:" in got[0] and "map" in got[1]
