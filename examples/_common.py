"""Shared bits of the examples: the command line (--out, --quick) and figure saving."""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

DEFAULT_OUT = ROOT / "examples" / "out"

#: the engines' colours (compare.report's)
NSCD_C, MD_C = "#1f77b4", "#d62728"


def main(run, doc: str) -> int:
    """Parse ``--out DIR --quick``, call ``run(out, quick)``, print its numbers as JSON."""
    p = argparse.ArgumentParser(description=doc.strip().splitlines()[0])
    p.add_argument("--out", default=str(DEFAULT_OUT), help="folder for the figures [examples/out]")
    p.add_argument("--quick", action="store_true", help="reduced size (the test's)")
    a = p.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    res = run(out, quick=a.quick)
    print(json.dumps(res, indent=1, default=_jsonable))
    return 0


def _jsonable(x):
    try:
        import numpy as np
        if isinstance(x, np.ndarray):
            return x.tolist()
        if isinstance(x, np.generic):
            return x.item()
    except ImportError:
        pass
    return str(x)


def savefig(fig, out: Path, name: str) -> Path:
    """Save a figure as out/name.png (dpi 110) and close it."""
    import matplotlib.pyplot as plt
    path = Path(out) / f"{name}.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def mpl():
    """matplotlib with the non-interactive backend."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def finite(x) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x)
