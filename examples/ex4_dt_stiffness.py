"""Example 4 — time step and stiffness: each method's resolution and its limits.

MD resolves every contact in time: dt must be a small fraction of the contact
time t_c ~ kappa^-1/2, and a stiffer (more rigid) contact costs more steps.
NSCD resolves no contact in time: a collision's outcome does not depend on dt,
but the positions move by v dt per step with the contacts solved at the
mid-step configuration, so overlaps grow with dt and detection must reach far
enough (d_ver) to see contacts that can close within a step.

Panels:
(a) MD probe (LAMMPS, two d_min disks, the dashpot calibrated at dt = 0.02 t_c):
    measured e against dt / t_c — drifting, then gaining energy (e > 1) near
    the velocity-Verlet limit dt / t_c = 2 / pi; ``xval run`` refuses
    md.dt_fraction > 0.1 (the stress matrix's refused case).
(b) NSCD probe (two disks, gap rule): the post-collision velocity is exact at
    every dt; the end-of-step overlap is a fixed fraction of V dt.
(c, d) work-precision from the benchmark machinery (``xval bench``: one sheared
    sample, NSCD at growing dt, MD at growing kappa): |bias| of mu and phi
    against the tightest NSCD setting and cost per disk per unit strain.
(e) the stress matrix (tests/stress, JSON): what happens past each limit —
    NSCD max overlap against dt (stable / stopped / refused), MD against kappa.

Run: ``python examples/ex4_dt_stiffness.py --out DIR [--quick] [--bench BENCH_JSON_OR_DIR]
[--run-bench DIR] [--stress STRESS_JSON]``.
"""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from examples._common import MD_C, NSCD_C, ROOT, mpl, savefig  # noqa: E402

STORED_BENCH = ROOT / "benchmarks" / "results" / "xval_bench_default_quick.json"
STORED_STRESS = ROOT / "benchmarks" / "results" / "stress_matrix.json"
BENCH_SCENE = ROOT / "inputs" / "bench" / "tiny.toml"
BENCH_AXES = ["nscd.dt=5e-5,1e-4,2e-4,4e-4", "nscd.tolerance=1e-3", "md.stiffness=1e3,3e3,1e4",
              "md.dt_fraction=0.02"]


def md_dt_probe(fractions, phases, kappa=1e4, e=0.5, r=0.005, speed=0.1):
    from md_reference import probes as M
    sc = M.probe_scene(f"md.stiffness={kappa!r}", f"md.restitution={e!r}")
    rows = []
    for f in fractions:
        es = [M.collision(sc, r, r, speed, dt_over_tc=f, phase=ph).restitution for ph in phases]
        rows.append({"dt_over_tc": f, "e": es, "e_mean": float(np.mean(es))})
    return rows, e


def nscd_dt_probe(dts, phases, r=0.005, speed=0.1, rho=2900.0):
    from nscd import probes as P
    rows = []
    for dt in dts:
        res = [P.collision(r, r, rho, speed, e=0.0, dt=dt, phase=ph) for ph in phases]
        rows.append({"dt": dt, "overlap_over_vdt": [x.max_overlap / (speed * dt) for x in res],
                     "v_error": float(max(np.abs(x.v1 - x.exact["v1"]).max() for x in res) / speed)})
    return rows


def read_bench(path) -> dict | None:
    """A bench.json (or a bench directory holding one); None if absent."""
    if path is None:
        return None
    p = Path(path)
    if p.is_dir():
        p = p / "bench.json"
    return json.loads(p.read_text()) if p.exists() else None


def run_bench(out_dir: Path) -> Path:
    """``xval bench`` on the tiny scene with an NSCD dt axis and an MD kappa axis (minutes)."""
    cmd = [sys.executable, "-m", "xval.cli", "bench", str(BENCH_SCENE), "--out", str(out_dir), "--quick",
           "--quiet"]
    for a in BENCH_AXES:
        cmd += ["--axis", a]
    subprocess.run(cmd, cwd=ROOT, check=False)
    return out_dir / "bench.json"


def bench_series(rep: dict) -> dict:
    """Per engine, the points along its resolution axis (NSCD dt, MD kappa) at the other
    settings' tightest value: setting, |bias| of mu / phi with errors, cost, overlap."""
    out = {}
    for eng, key in (("nscd", "nscd.dt"), ("lammps", "md.stiffness")):
        pts = [p for p in rep["points"] if p["engine"] == eng and key in p["settings"]]
        if not pts:
            continue
        if eng == "nscd":   # the tightest tolerance
            tmin = min(p["settings"].get("nscd.tolerance", 0.0) for p in pts)
            pts = [p for p in pts if p["settings"].get("nscd.tolerance", 0.0) == tmin]
        else:               # the smallest dt_fraction
            fmin = min(p["settings"].get("md.dt_fraction", 0.0) for p in pts)
            pts = [p for p in pts if p["settings"].get("md.dt_fraction", 0.0) == fmin]
        pts.sort(key=lambda p: p["settings"][key])
        out[eng] = [{"setting": p["settings"][key], "cost": p["cost"],
                     "mu_bias": p["errors"]["mu"]["bias"], "mu_err": p["errors"]["mu"]["err"],
                     "phi_bias": p["errors"]["phi"]["bias"], "phi_err": p["errors"]["phi"]["err"],
                     "max_overlap_per_d": p.get("max_overlap_per_d"), "is_reference": p.get("is_reference")}
                    for p in pts]
    return out


def read_stress(path) -> list[dict] | None:
    if path is None or not Path(path).exists():
        return None
    data = json.loads(Path(path).read_text())
    return data["rows"] if isinstance(data, dict) else data


def _set_value(row, key, default):
    for s in row.get("sets") or []:
        if s.startswith(key + "="):
            try:
                return float(s.split("=", 1)[1])
            except ValueError:
                return default
    return default


def stress_series(rows) -> dict:
    """The stress matrix's single-axis cases: NSCD dt cases, MD kappa and dt_fraction cases."""
    out = {"nscd_dt": [], "md_kappa": [], "md_dtf": []}
    for r in rows:
        sets = [s.split("=", 1)[0] for s in r.get("sets") or []]
        rec = {"case": r["case"], "outcome": r["outcome"], "max_overlap": r.get("max_overlap"),
               "what": r.get("what", "")}
        if r["engine"] == "nscd" and set(sets) <= {"nscd.dt"}:
            out["nscd_dt"].append({**rec, "x": _set_value(r, "nscd.dt", 1e-4)})
        elif r["engine"] == "lammps" and set(sets) <= {"md.stiffness"}:
            out["md_kappa"].append({**rec, "x": _set_value(r, "md.stiffness", 1e4)})
        elif r["engine"] == "lammps" and set(sets) <= {"md.dt_fraction"} and sets:
            out["md_dtf"].append({**rec, "x": _set_value(r, "md.dt_fraction", 0.02)})
    for v in out.values():
        v.sort(key=lambda x: x["x"])
    return out


_MARK = {"stable": "o", "stopped (exit 1)": "X", "refused (exit 2)": "s"}


def run(out: Path, quick: bool = False, bench=STORED_BENCH, stress=STORED_STRESS) -> dict:
    plt = mpl()
    fractions = [0.02, 0.1, 0.3, 0.6] if quick else [0.01, 0.02, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]
    phases = [0.2, 0.7] if quick else [0.1, 0.3, 0.5, 0.7, 0.9]
    md_rows, e_target = md_dt_probe(fractions, phases)
    ns_rows = nscd_dt_probe([1e-5, 1e-4, 1e-3] if quick else [1e-5, 3e-5, 1e-4, 3e-4, 1e-3, 3e-3],
                            [0.2, 0.7] if quick else [0.1, 0.3, 0.5, 0.7, 0.9])
    res = {"md_dt": md_rows, "e_target": e_target, "nscd_dt": ns_rows}
    rep = read_bench(bench)
    res["bench"] = bench_series(rep) if rep else None
    res["bench_source"] = str(bench) if rep else None
    srows = read_stress(stress)
    res["stress"] = stress_series(srows) if srows else None

    fig, axs = plt.subplots(2, 3, figsize=(16, 9))
    ax = axs.ravel()
    ax[5].axis("off")
    ax[5].text(0.0, 0.95, __doc__.split("Panels:")[1].split("Run:")[0].strip(), va="top", fontsize=8,
               family="monospace", transform=ax[5].transAxes)
    f = np.array([r["dt_over_tc"] for r in md_rows])
    for k, ph in enumerate(phases):
        ax[0].plot(f, [r["e"][k] for r in md_rows], ".", color=MD_C, alpha=0.5)
    ax[0].plot(f, [r["e_mean"] for r in md_rows], "-", color=MD_C, label="MD, phase mean (dots: phases)")
    ax[0].axhline(e_target, color="0.5", ls=":", label=f"target e = {e_target}")
    ax[0].axvline(0.1, color="k", ls="--", lw=1, label="xval's bound 0.1 t_c")
    ax[0].axvline(2 / math.pi, color="k", ls="-.", lw=1, label="Verlet limit 2/pi")
    ax[0].set(xlabel="dt / t_c", ylabel="measured e", title="(a) MD: e against dt (dashpot fixed)")
    ax[0].legend(fontsize=7)
    dts = np.array([r["dt"] for r in ns_rows])
    ov = np.array([max(r["overlap_over_vdt"]) for r in ns_rows])
    ax[1].loglog(dts, ov * 0.1 * dts / 0.01, "o-", color=NSCD_C, label="NSCD max overlap / d (gap rule)")
    ax[1].loglog(dts, 0.5 * 0.1 * dts / 0.01, "k--", label="(1 - theta) V dt / d")
    ax[1].loglog(dts, [max(r["v_error"], 1e-17) for r in ns_rows], "s", color=NSCD_C, mfc="none",
                 label="|v - closed form| / V")
    ax[1].set(xlabel="dt [s]", ylabel="[-]", title="(b) NSCD: outcome exact, overlap ~ V dt")
    ax[1].legend(fontsize=7)
    b = res["bench"]
    if b:
        for eng, c, lab, xf in (("nscd", NSCD_C, "NSCD dt [s]", lambda s: s), ("lammps", MD_C, "MD 1/kappa", lambda s: 1 / s)):
            rows = [r for r in b.get(eng, []) if not r["is_reference"]]
            if not rows:
                continue
            x = [xf(r["setting"]) for r in rows]
            ax[2].errorbar(x, [abs(r["mu_bias"]) for r in rows], yerr=[r["mu_err"] for r in rows], fmt="o-",
                           color=c, capsize=3, label=f"|bias mu|, {lab}")
            ax[2].errorbar(x, [abs(r["phi_bias"]) for r in rows], yerr=[r["phi_err"] for r in rows], fmt="s--",
                           color=c, mfc="none", capsize=3, label=f"|bias phi|, {lab}")
            ax[3].loglog(x, [r["cost"] for r in b[eng]][-len(x):] if False else [r["cost"] for r in rows], "o-",
                         color=c, label=f"cost, {lab}")
        ax[2].set(xscale="log", xlabel="NSCD dt [s] / MD 1/kappa", ylabel="|bias| vs tightest NSCD",
                  title="(c) error (xval bench)")
        ax[2].legend(fontsize=6)
        ax[3].set(xlabel="NSCD dt [s] / MD 1/kappa", ylabel="s per disk per unit strain", title="(d) cost (xval bench)")
        ax[3].legend(fontsize=7)
    else:
        for a in ax[2:4]:
            a.text(0.5, 0.5, "no bench.json\n(--bench or --run-bench)", ha="center", transform=a.transAxes)
    s = res["stress"]
    if s:
        for key, c, lab in (("nscd_dt", NSCD_C, "NSCD, x = dt / 1e-4 s"), ("md_kappa", MD_C, "MD, x = kappa / 1e4"),
                            ("md_dtf", "#ff7f0e", "MD, x = dt_fraction / 0.02")):
            base = {"nscd_dt": 1e-4, "md_kappa": 1e4, "md_dtf": 0.02}[key]
            for r in s[key]:
                y = r["max_overlap"] if r["max_overlap"] is not None else 0.05
                ax[4].plot(r["x"] / base, y, _MARK.get(r["outcome"], "d"), color=c,
                           mfc="none" if r["max_overlap"] is None else c, ms=8)
            pts = [(r["x"] / base, r["max_overlap"]) for r in s[key] if r["max_overlap"] is not None]
            if pts:
                ax[4].plot(*zip(*pts), "-", color=c, lw=1, label=lab)
        for o, m in _MARK.items():
            ax[4].plot([], [], m, color="k", mfc="none", label=o)
        ax[4].set(xscale="log", yscale="log", xlabel="setting / base value", ylabel="max overlap / d "
                  "(open: no run)", title="(e) stress matrix: past the limits")
        ax[4].legend(fontsize=6)
    else:
        ax[4].text(0.5, 0.5, "no stress matrix JSON\n(--stress)", ha="center", transform=ax[4].transAxes)
    fig.tight_layout()
    res["figure"] = str(savefig(fig, out, "ex4_dt_stiffness"))
    return res


def _main() -> int:
    import argparse
    from examples._common import DEFAULT_OUT, _jsonable
    p = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    p.add_argument("--out", default=str(DEFAULT_OUT))
    p.add_argument("--quick", action="store_true")
    p.add_argument("--bench", default=str(STORED_BENCH), help="bench.json or bench directory [the stored one]")
    p.add_argument("--run-bench", metavar="DIR", help="run xval bench on inputs/bench/tiny.toml into DIR first")
    p.add_argument("--stress", default=str(STORED_STRESS), help="stress matrix JSON")
    a = p.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    bench = run_bench(Path(a.run_bench)) if a.run_bench else a.bench
    print(json.dumps(run(out, a.quick, bench=bench, stress=a.stress), indent=1, default=_jsonable))
    return 0


if __name__ == "__main__":
    sys.exit(_main())
