"""Build, execute and render the teaching notebooks (docs/teaching/).

Source of truth: ``docs/teaching/src/*.py`` (lessons) and ``docs/teaching/src/solutions/*.py``
in the "percent" format: a line ``# %%`` starts a code cell, ``# %% [markdown]`` a markdown cell
whose lines are written as ``# text``. :func:`build` writes the ``.ipynb`` a student opens
(no outputs: every number appears when the notebook runs); :func:`execute` runs one headless
with nbclient on this venv's Python (a kernelspec written for the run, so no other Jupyter
kernel on the machine is picked up); :func:`render_html` runs and converts to HTML.
The command line is ``scripts/render_teaching.py``.
"""
from __future__ import annotations

import json
import os
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TEACHING = ROOT / "docs" / "teaching"
SRC = TEACHING / "src"
HTML = TEACHING / "html"
KERNEL = "xval-venv"


def sources() -> list[tuple[Path, Path]]:
    """(source .py, notebook .ipynb) of every lesson and solution."""
    out = [(p, TEACHING / (p.stem + ".ipynb")) for p in sorted(SRC.glob("[0-9]*.py"))]
    out += [(p, TEACHING / "solutions" / (p.stem + ".ipynb")) for p in sorted((SRC / "solutions").glob("[0-9]*.py"))]
    return out


def parse(text: str):
    """Percent-format text -> a nbformat v4 notebook (no outputs)."""
    import nbformat
    cells, kind, buf, tags = [], None, [], []

    def flush():
        if kind is None:
            return
        while buf and not buf[-1].strip():
            buf.pop()
        while buf and not buf[0].strip():
            buf.pop(0)
        if kind == "markdown":
            src = "\n".join(line[2:] if line.startswith("# ") else line.lstrip("#") for line in buf)
            cells.append(nbformat.v4.new_markdown_cell(src))
        else:
            c = nbformat.v4.new_code_cell("\n".join(buf))
            if tags:
                c.metadata["tags"] = list(tags)
            cells.append(c)

    for line in text.splitlines():
        if line.startswith("# %%"):
            flush()
            head = line[4:].strip()
            kind = "markdown" if head.startswith("[markdown]") else "code"
            tags = ["parameters"] if "parameters" in head else []
            buf = []
        elif kind is not None:
            buf.append(line)
    flush()
    nb = nbformat.v4.new_notebook(cells=cells)
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3 (xval .venv)", "language": "python"}
    nb.metadata["language_info"] = {"name": "python"}
    for k, c in enumerate(nb.cells):   # stable ids: the committed files do not change on rebuild
        c["id"] = f"cell-{k:02d}"
    return nb


def notebook_text(src: Path) -> str:
    import nbformat
    return nbformat.writes(parse(src.read_text()), version=4) + "\n"


def build(check: bool = False) -> list[Path]:
    """Write every notebook from its source; with ``check``, write nothing and return those
    that differ from their source (stale)."""
    stale = []
    for src, nb in sources():
        text = notebook_text(src)
        if nb.exists() and nb.read_text() == text:
            continue
        stale.append(nb)
        if not check:
            nb.parent.mkdir(parents=True, exist_ok=True)
            nb.write_text(text)
    return stale


def _kernel_dir() -> Path:
    """A Jupyter data dir holding one kernelspec that runs this Python (the venv's)."""
    d = Path(tempfile.mkdtemp(prefix="xval-kernel-"))
    k = d / "kernels" / KERNEL
    k.mkdir(parents=True)
    (k / "kernel.json").write_text(json.dumps({
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "xval venv", "language": "python"}))
    return d


def execute(nb_path: Path, *, quick: bool, timeout: int = 1800, env: dict | None = None):
    """Run a notebook top to bottom (cwd: its folder) on this Python; the executed notebook.

    ``quick`` sets XVAL_TEACHING_QUICK for the kernel; ``env`` adds variables.
    Raises nbclient.exceptions.CellExecutionError on the first failing cell."""
    import nbformat
    from nbclient import NotebookClient
    nb = nbformat.read(str(nb_path), as_version=4)
    kdir = _kernel_dir()
    saved = {k: os.environ.get(k) for k in ("JUPYTER_PATH", "XVAL_TEACHING_QUICK", *(env or {}))}
    os.environ["JUPYTER_PATH"] = str(kdir) + (os.pathsep + saved["JUPYTER_PATH"] if saved["JUPYTER_PATH"] else "")
    os.environ["XVAL_TEACHING_QUICK"] = "1" if quick else "0"
    os.environ.update(env or {})
    try:
        client = NotebookClient(nb, timeout=timeout, kernel_name=KERNEL,
                                resources={"metadata": {"path": str(Path(nb_path).parent)}})
        client.execute()
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return nb


def outputs_text(nb) -> str:
    """All stream and text/plain outputs of an executed notebook, in order."""
    parts = []
    for c in nb.cells:
        for o in c.get("outputs", []):
            if o.get("output_type") == "stream":
                parts.append(o.get("text", ""))
            elif "data" in o and "text/plain" in o["data"]:
                parts.append(o["data"]["text/plain"])
    return "\n".join(parts)


def images(nb) -> list[bytes]:
    """The PNG figures of an executed notebook."""
    import base64
    out = []
    for c in nb.cells:
        for o in c.get("outputs", []):
            png = (o.get("data") or {}).get("image/png")
            if png:
                out.append(base64.b64decode(png))
    return out


def render_html(nb_path: Path, out_dir: Path, *, quick: bool = False) -> Path:
    """Execute a notebook and write its HTML (with outputs) to out_dir/NAME.html."""
    from nbconvert import HTMLExporter
    nb = execute(nb_path, quick=quick)
    body, _ = HTMLExporter().from_notebook_node(nb)
    out_dir.mkdir(parents=True, exist_ok=True)
    p = out_dir / (Path(nb_path).stem + ".html")
    p.write_text(body)
    return p
