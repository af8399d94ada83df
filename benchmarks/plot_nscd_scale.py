"""The NSCD cost curve against N from a ``bench_nscd.py --tiled`` result (issue 14, item 4).

Reads one ``benchmarks/results/nscd_tiled_*.json``; writes a PNG beside it
(cost per disk per unit strain serial and threaded, the serial sweep per
update, sweeps per step, memory per disk, all against N) and prints the
Markdown table docs/results/bench.md quotes.

Usage: .venv/bin/python benchmarks/plot_nscd_scale.py benchmarks/results/nscd_tiled_<stamp>.json
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def rows(rep: dict) -> list[dict]:
    inter = rep.get("interleaved_serial_sweep", {}).get("sweep_s_per_update", {})
    out = []
    for r in rep["results"]:
        tp = r.get("threaded_probe", {})
        tr = r.get("threaded_run", {})
        n = r["n"]
        out.append({
            "n": n,
            "serial": r["wall_s_per_unit_strain"] / n,
            "threaded": tr.get("wall_s_per_unit_strain", np.nan) / n,
            "probe_ratio": float(np.median(tp["ratio"])) if tp.get("ratio") else np.nan,
            "sweeps": r["sweeps_mean"], "sweeps_threaded": tr.get("sweeps_mean", np.nan),
            "ms_per_step": r["ms_per_step"],
            "sweep_share": r["sweep"]["sweep_s"] * r["sweeps_mean"] / (1e-3 * r["ms_per_step"]),
            "update_s": inter.get(str(n), r["sweep"]["sweep_s"] / r["sweep"]["iterated"]),
            "array_bytes": r["memory_bytes_per_disk"],
            "rss_bytes": tp.get("rss_bytes_per_disk", np.nan),
            "load": r["load_before_after"][1][0],
        })
    return out


def markdown(rs: list[dict]) -> str:
    lines = ["| N | serial s/(disk strain) | threaded (2) | paired step ratio | sweeps/step (thr.) | "
             "ms/step | sweeps' share | s per update | bytes/disk arrays / RSS | load |",
             "|" + "---|" * 10]
    for r in rs:
        lines.append(f"| {r['n']} | {r['serial']:.4f} | {r['threaded']:.4f} | {r['probe_ratio']:.2f} | "
                     f"{r['sweeps']:.1f} ({r['sweeps_threaded']:.1f}) | {r['ms_per_step']:.3g} | "
                     f"{r['sweep_share']:.2f} | {r['update_s']:.3g} | {r['array_bytes']:.0f} / "
                     f"{r['rss_bytes']:.0f} | {r['load']:.2f} |")
    return "\n".join(lines)


def plot(rs: list[dict], path: Path) -> None:
    n = np.array([r["n"] for r in rs], float)
    fig, ax = plt.subplots(1, 3, figsize=(13, 3.8))
    ax[0].loglog(n, [r["serial"] for r in rs], "o-", label="serial")
    ax[0].loglog(n, [r["serial"] / r["probe_ratio"] for r in rs], "s--",
                 label="threaded, 2 cores (serial / paired step ratio)")
    ax[0].set_ylabel("wall s per disk per unit strain")
    ax[0].legend()
    ax[1].semilogx(n, [r["sweeps"] for r in rs], "o-", label="serial")
    ax[1].semilogx(n, [r["sweeps_threaded"] for r in rs], "s--", label="threaded")
    ax[1].set_ylabel("NLGS sweeps per step")
    ax[1].legend()
    ax[2].loglog(n, [1e9 * r["update_s"] for r in rs], "o-", label="serial sweep, ns per update")
    ax[2].loglog(n, [r["rss_bytes"] / 100 for r in rs], "^:",
                 label="RSS per disk / 100 B (small N: allocator granularity)")
    ax[2].loglog(n, [r["array_bytes"] / 100 for r in rs], "v:", label="arrays per disk / 100 B")
    ax[2].legend(fontsize=8)
    for a in ax:
        a.set_xlabel("disks N")
        a.grid(alpha=0.3, which="both")
    fig.suptitle("NSCD cost against N (tiled dense start, I_e = 0.01, dt 1e-4 s, tol 1e-3)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        print(__doc__.strip().splitlines()[-1], file=sys.stderr)
        return 2
    src = Path(argv[0])
    rs = rows(json.loads(src.read_text()))
    png = src.with_suffix(".png")
    plot(rs, png)
    print(markdown(rs))
    print(png)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
