"""The teaching notebooks (docs/teaching/): built from their sources, run headless, answers checked.

Default tier: each lesson's and each solution's quick parameter set (XVAL_TEACHING_QUICK=1) runs top
to bottom with nbclient on this venv's Python (examples.notebooks.execute); a failing cell fails the
test, and every solution notebook asserts its stated answers against the engines' values
(examples.teaching.check: tolerances from each quantity's resolution) and ends with
"answers checked: N of N". Lessons 4-6 share one small sweep (a module-scoped run folder).
Slow tier: the full parameter sets (minutes each; what docs/teaching/html/ shows).
"""
from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from examples import notebooks as NB  # noqa: E402
from md_reference.probes import lammps_available  # noqa: E402

LESSONS = ["01_single_contact", "02_pile_under_load", "03_collision_cascade", "04_dense_shear",
           "05_rigid_limit", "06_cost_vs_error"]
no_lammps = pytest.mark.skipif(not lammps_available(), reason="PyPI lammps (with mpich) not importable")


def test_every_lesson_has_a_source_a_notebook_and_a_solution():
    names = {nb.relative_to(NB.TEACHING).as_posix() for _src, nb in NB.sources()}
    for n in LESSONS:
        assert f"{n}.ipynb" in names and f"solutions/{n}.ipynb" in names, n
        assert (NB.TEACHING / f"{n}.ipynb").exists() and (NB.TEACHING / "solutions" / f"{n}.ipynb").exists()


def test_committed_notebooks_are_their_sources():
    """The .ipynb a student opens is what docs/teaching/src/ says (scripts/render_teaching.py --build)."""
    assert NB.build(check=True) == []


def test_notebooks_start_with_the_quick_parameter_and_carry_no_outputs():
    import nbformat
    for _src, p in NB.sources():
        nb = nbformat.read(str(p), as_version=4)
        code = [c for c in nb.cells if c.cell_type == "code"]
        assert "XVAL_TEACHING_QUICK" in code[0].source and "parameters" in code[0].metadata.get("tags", []), p
        assert all(not c.get("outputs") for c in code), f"{p}: committed with outputs (numbers would go stale)"


_MEASURED = re.compile(r"(?<![\w.])\d+\.0*[1-9]\d{2,}")   # 0.236, 0.7960, 12.10: three significant decimals


def test_no_hand_typed_measurements_in_the_text():
    """Numbers in the lessons' text are inputs or theory (0.1 m/s, e = 0.9, sqrt(10) = 3.16 is allowed
    to two decimals); measured values are printed by the code cells, never typed."""
    import nbformat
    for _src, p in NB.sources():
        nb = nbformat.read(str(p), as_version=4)
        for c in nb.cells:
            if c.cell_type == "markdown":
                hits = _MEASURED.findall(c.source)
                assert not hits, f"{p}: numbers typed in the text: {hits}"


def test_the_kernel_is_this_venvs_python(tmp_path):
    import nbformat
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell("import sys; print(sys.executable)")])
    p = tmp_path / "k.ipynb"
    nbformat.write(nb, str(p))
    out = NB.outputs_text(NB.execute(p, quick=True)).strip()
    assert Path(out).resolve() == Path(sys.executable).resolve()


@pytest.fixture(scope="module")
def shear_runs(tmp_path_factory):
    """One run folder for lessons 4-6 and their solutions (the shared sweep runs once)."""
    return {"XVAL_TEACHING_RUNS": str(tmp_path_factory.mktemp("teaching_runs")),
            "XVAL_COMPRESSION_CACHE": "off"}


def _run(name, solution, env, quick=True):
    p = NB.TEACHING / ("solutions" if solution else "") / f"{name}.ipynb"
    nb = NB.execute(p, quick=quick, env=env)
    text = NB.outputs_text(nb)
    if solution:
        m = re.search(r"answers checked: (\d+) of (\d+)", text)
        assert m, f"{p}: no answers summary"
        assert m.group(1) == m.group(2) and int(m.group(2)) >= 2, m.group(0)
    else:
        assert len(NB.images(nb)) >= 1, f"{p}: figures missing"
        assert "{" not in "".join(line[:1] for line in text.splitlines()), f"{p}: a JSON dump in the output"
    return nb, text


@pytest.mark.needs_lammps
@no_lammps
@pytest.mark.parametrize("name", LESSONS)
@pytest.mark.parametrize("solution", [False, True], ids=["lesson", "solutions"])
def test_notebook_quick_set_runs(name, solution, shear_runs):
    _run(name, solution, shear_runs)


@pytest.mark.slow
@pytest.mark.needs_lammps
@no_lammps
@pytest.mark.parametrize("name", LESSONS)
@pytest.mark.parametrize("solution", [False, True], ids=["lesson", "solutions"])
def test_notebook_full_set_runs(name, solution, tmp_path_factory):
    env = {"XVAL_TEACHING_RUNS": str(tmp_path_factory.getbasetemp() / "teaching_full_runs"),
           "XVAL_COMPRESSION_CACHE": "off"}
    Path(env["XVAL_TEACHING_RUNS"]).mkdir(parents=True, exist_ok=True)
    _run(name, solution, env, quick=False)


def test_check_fails_on_a_wrong_answer():
    """The solutions' assertion is live: a stated answer off by more than its tolerance fails."""
    from examples import teaching as T
    assert "OK" in T.check("x", 1.0, 1.05, 0.1)
    with pytest.raises(AssertionError, match="WRONG"):
        T.check("x", 1.0, 1.2, 0.1)
    with pytest.raises(AssertionError):
        T.check_true("y", False, "must hold")
    assert json.dumps(T._ANSWERS[-1]["ok"]) == "false"
