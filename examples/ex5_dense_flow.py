"""Example 5 — a dense flow, both ways.

The same sheared sample (one scene, one seed: identical initial disks, the same
``sample_hash``) run by ``xval run`` with the NSCD engine and with LAMMPS; the
pictures are drawn from either engine's trajectory (xval.trajectory frames: the
analysis cannot tell which engine wrote them):

* force chains of the last frame (line width ~ normal force): rigid impulses / dt
  in NSCD, spring forces in MD — the same kind of network, leaning against the
  shear (the force-weighted fabric's direction, near 135 deg for a top wall
  moving at +x);
* the steady profiles the analysis stored (compare.analysis: coarse-grained
  mu, phi, z and v_x / v_wall across the gap), overlaid.

Run: ``python examples/ex5_dense_flow.py --out DIR [--quick]`` (``--quick``: the
60-disk bench scene to strain 0.5; default: the 100-disk quick default scene to
strain 1.5, a few minutes).
"""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from examples._common import MD_C, NSCD_C, ROOT, main, mpl, savefig  # noqa: E402

ENGINES = ("nscd", "lammps")


def run_engines(out: Path, scene: Path, sets: list[str]) -> dict[str, Path]:
    """``xval run`` of the scene with each engine into out/runs/ENGINE (reused when complete)."""
    dirs = {}
    for e in ENGINES:
        d = out / "runs" / e
        if not (d / "summary.json").exists():
            cmd = [sys.executable, "-m", "xval.cli", "run", str(scene), "--engine", e, "--out", str(d),
                   "--force", "--quiet"]
            for s in sets:
                cmd += ["--set", s]
            p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
            if p.returncode != 0:
                raise RuntimeError(f"xval run --engine {e} failed ({p.returncode}): {p.stderr[-2000:]}")
        dirs[e] = d
    return dirs


def steady_theta_f(prof: dict, steady_from: float) -> float:
    """Mean direction [deg, in [0, 180)] of the force-weighted fabric over the steady frames
    (axial mean: of 2 theta)."""
    th = np.asarray(prof["frame_theta_f"])
    keep = np.asarray(prof["frame_strain"]) >= steady_from
    if not keep.any():
        keep[:] = True
    a = math.atan2(np.mean(np.sin(2 * th[keep])), np.mean(np.cos(2 * th[keep])))
    return math.degrees(a / 2) % 180.0


def _draw_chains(ax, traj, frame, colour, d):
    from matplotlib.collections import LineCollection
    from matplotlib.patches import Circle
    n = traj.n_grains
    pos = frame.position
    L = traj.length
    for (x, y), r in zip(pos, traj.radius[:n]):
        for sh in (-L, 0.0, L):
            if -2 * d < x + sh < L + 2 * d:
                ax.add_patch(Circle((x + sh, y), r, fc="0.94", ec="0.7", lw=0.4))
    for (x, y) in frame.wall_position:
        xm = x % L
        for sh in (-L, 0.0, L):
            ax.add_patch(Circle((xm + sh, y), traj.wall_radius, fc="0.6", ec="0.45", lw=0.4))
    c = frame.contacts
    fn = np.asarray(c["normal_force"], float)
    act = np.asarray(c["active"]).astype(bool) & (fn > 0)
    i = np.asarray(c["i"])[act]
    br = np.asarray(c["branch"])[act]
    fn = fn[act]
    xi = pos[i]
    xj = xi - br
    mean = fn.mean() if len(fn) else 1.0
    segs, widths = [], []
    for a, b, f in zip(xi, xj, fn):
        for sh in (-L, 0.0, L):
            segs.append([(a[0] + sh, a[1]), (b[0] + sh, b[1])])
            widths.append(0.4 + 1.6 * f / mean)
    ax.add_collection(LineCollection(segs, linewidths=widths, colors=colour, capstyle="round"))
    ax.set_xlim(0, L)
    ys = np.concatenate([pos[:, 1], frame.wall_position[:, 1]])
    ax.set_ylim(ys.min() - d, ys.max() + d)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    return len(fn)


def run(out: Path, quick: bool = False) -> dict:
    from compare.report import _profile  # the report's reader of a run's steady v_x profile
    from xval.trajectory import open_trajectory
    plt = mpl()
    if quick:
        scene, sets = ROOT / "inputs" / "bench" / "tiny.toml", ["run.strain=0.5"]
    else:
        scene, sets = ROOT / "inputs" / "default_quick.toml", ["run.strain=1.5", "run.steady_from=0.5"]
    dirs = run_engines(out, scene, sets)
    res: dict = {"scene": str(scene), "sets": sets, "runs": {}}
    fig = plt.figure(figsize=(16, 8))
    gs = fig.add_gridspec(2, 4, height_ratios=[1.0, 1.0])
    prof_axes = [fig.add_subplot(gs[1, k]) for k in range(4)]
    for k, e in enumerate(ENGINES):
        s = json.loads((dirs[e] / "summary.json").read_text())
        colour = NSCD_C if e == "nscd" else MD_C
        with open_trajectory(dirs[e] / "trajectory.h5") as t:
            shear = [q for q in range(len(t)) if t.stage[q] == 1]
            fr = t.frame(shear[-1])
            d = float(s["d_nominal"])
            ax = fig.add_subplot(gs[0, 2 * k:2 * k + 2])
            nc = _draw_chains(ax, t, fr, colour, d)
            pr = t.profiles()
            h0 = t.attr("h0") or s["h_mean"]
        th = steady_theta_f(pr, float(s["steady_from"]))
        ax.set_title(f"({'ab'[k]}) {e}: force chains at strain {fr.strain:.2f} (width ~ f_n; "
                     f"{nc} force-bearing contacts; chains at {th:.0f} deg)", fontsize=9)
        res["runs"][e] = {"dir": str(dirs[e]), "sample_hash": s.get("sample_hash"), "mu": s["mu"], "phi": s["phi"],
                          "z": s["z"], "z_raw": s["z_raw"], "sigma_yy": s["sigma_yy"], "mu_wall": s["mu_wall"],
                          "theta_f_deg": th, "contacts_last_frame": nc, "h_mean": s["h_mean"],
                          "pressure": s.get("pressure")}
        yc = (np.asarray(pr["y"]) - 0.5 * h0) / d
        lab = f"{e} (mu {s['mu']:.3f}, phi {s['phi']:.3f}, z {s['z']:.2f})"
        prof_axes[0].plot(pr["mu"], yc, color=colour, label=lab)
        prof_axes[1].plot(pr["phi"], yc, color=colour)
        prof_axes[2].plot(pr["z"], yc, color=colour)
        vp = _profile(dirs[e])
        if vp is not None:
            prof_axes[3].plot(vp[1], vp[0], color=colour)
    for a, lab in zip(prof_axes, ["mu = -sigma_xy / sigma_yy", "phi", "z (rattlers removed)", "v_x / v_wall"]):
        a.set_xlabel(lab)
        a.grid(alpha=0.3)
    prof_axes[0].set_ylabel("(y - h0/2) / d")
    prof_axes[0].legend(fontsize=7)
    prof_axes[0].set_title("(c) steady profiles (compare.analysis)", fontsize=9)
    fig.tight_layout()
    res["figure"] = str(savefig(fig, out, "ex5_dense_flow"))
    return res


if __name__ == "__main__":
    sys.exit(main(run, __doc__))
