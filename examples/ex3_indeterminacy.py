"""Example 3 — indeterminacy: many admissible force sets, one resultant.

A disk resting on two supports with friction has 4 force unknowns (N1, T1, N2,
T2) and 3 balance equations: with n_k the normals, torque gives T1 + T2 = 0,
the x balance N1 = N2 = N, and the y balance N = W / (2 cos a) + T1 tan a. Every
T1 in [-mu W / (2 cos a (1 + mu tan a)), mu W / (2 cos a (1 - mu tan a))] is
admissible (Coulomb cones). A hexagonal pile on supports is hyperstatic even
without friction (up to 6 contacts per disk).

* NSCD (rigid) returns *a* solution of the step's contact problem: which one
  depends on where the Gauss-Seidel iterations start (warm start) and on the
  order they visit the contacts (nscd.probes, the engine's solver).
* MD returns *the* solution selected by the contact elasticity and the
  loading history: here fixed by the ratio k_t / k_n (not by kappa: linear
  springs scale out).
* The resultant they balance — the weight, carried by the supports — is the
  same to round-off in every case.

Run: ``python examples/ex3_indeterminacy.py --out DIR [--quick]``.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from examples._common import MD_C, NSCD_C, main, mpl, savefig  # noqa: E402

RHO, MU = 2900.0, 0.29
R = 0.0075
HALF_ANGLE = 0.5  # [rad] of each support's normal from the vertical


def admissible_segment(W, a, mu):
    """(T_min, T_max) of the disk on two symmetric supports, and N(T) = W / (2 cos a) + T tan a."""
    c, t = math.cos(a), math.tan(a)
    hi = mu * W / (2 * c * (1 - mu * t)) if mu * t < 1 else math.inf
    lo = -mu * W / (2 * c * (1 + mu * t))
    return lo, hi, (lambda T: W / (2 * c) + T * t)


def two_supports(n_starts, md_settings):
    from md_reference import probes as M
    from nscd import probes as P
    ns = []
    for order in (0, 1, 2):
        for k in range(n_starts):
            ws = "zero" if k == 0 else "random"
            r = P.disk_on_two_supports(R, R, HALF_ANGLE, RHO, MU, warm_start=ws, seed=100 * order + k,
                                       sweep_order=order)
            ns.append({"order": order, "warm_start": ws, "N": r.normal.tolist(), "T": r.tangential.tolist(),
                       "support_force": r.support_force.tolist(), "weight": r.weight,
                       "max_speed": r.max_speed, "i": r.i.tolist(), "j": r.j.tolist()})
    x, sup = P.two_supports_geometry(R, R, HALF_ANGLE)
    md = []
    for kappa, ratio in md_settings:
        sc = M.probe_scene(f"md.stiffness={kappa!r}", f"md.tangential_stiffness_ratio={ratio!r}",
                           f"particles.friction={MU!r}", f"walls.friction={MU!r}")
        r = M.resting(sc, [x], [R], sup, R)
        md.append({"kappa": kappa, "kt_ratio": ratio, "N": r.normal.tolist(), "T": r.tangential.tolist(),
                   "support_force": r.support_force.tolist(), "weight": r.weight, "max_speed": r.max_speed,
                   "max_overlap": r.max_overlap, "j": r.j.tolist()})
    return ns, md


def _key(i, j):
    return (int(min(i, j)), int(max(i, j)))


def pile(rows, n_starts, md_kappas):
    from md_reference import probes as M
    from nscd import probes as P
    ns, md = [], []
    for k in range(n_starts):
        r = P.pile(rows, R, RHO, MU, warm_start="zero" if k == 0 else "random", seed=k)
        ns.append(r)
    x, rad, sup = P.pile_geometry(rows, R)
    for kappa in md_kappas:
        sc = M.probe_scene(f"md.stiffness={kappa!r}", f"particles.friction={MU!r}", f"walls.friction={MU!r}")
        md.append(M.resting(sc, x, rad, sup, R))
    return ns, md, (x, rad, sup)


def _draw_pile(ax, geom, r, title, colour):
    from matplotlib.patches import Circle
    x, rad, sup = geom
    for (cx, cy), rr in zip(x, rad):
        ax.add_patch(Circle((cx, cy), rr, fc="0.93", ec="0.5", lw=0.6))
    for cx, cy in sup:
        ax.add_patch(Circle((cx, cy), R, fc="0.75", ec="0.4", lw=0.6))
    allp = np.vstack([x, sup])
    fmax = max(np.max(np.abs(r.normal)), 1e-300)
    for i, j, fn in zip(r.i, r.j, r.normal):
        a, b = allp[i], allp[j]
        ax.plot([a[0], b[0]], [a[1], b[1]], color=colour, lw=0.3 + 5 * fn / fmax, solid_capstyle="round")
    ax.set_aspect("equal")
    ax.set_xlim(allp[:, 0].min() - 2 * R, allp[:, 0].max() + 2 * R)
    ax.set_ylim(-2 * R, allp[:, 1].max() + 2 * R)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(title, fontsize=9)


def run(out: Path, quick: bool = False) -> dict:
    plt = mpl()
    n_starts = 4 if quick else 15
    md_settings = [(1e3, 0.5), (1e4, 0.25), (1e4, 0.5), (1e4, 1.0)] if quick else \
        [(1e3, 0.5), (1e4, 0.25), (1e4, 0.5), (1e4, 1.0), (1e5, 0.5)]
    ns2, md2 = two_supports(n_starts, md_settings)
    W = ns2[0]["weight"]
    lo, hi, N_of_T = admissible_segment(W, HALF_ANGLE, MU)
    res = {"weight_disk": W, "segment": [lo, hi], "two_supports_nscd": ns2, "two_supports_md": md2}
    rows = 3
    nsp, mdp, geom = pile(rows, 3 if quick else 8, [1e4] if quick else [1e3, 1e4])
    res["pile_nscd"] = [{"support_force": r.support_force.tolist(), "weight": r.weight, "max_speed": r.max_speed,
                         "pairs": [list(_key(i, j)) for i, j in zip(r.i, r.j)], "normal": r.normal.tolist(),
                         "tangential": r.tangential.tolist(), "sweeps": r.sweeps} for r in nsp]
    res["pile_md"] = [{"support_force": r.support_force.tolist(), "weight": r.weight, "max_speed": r.max_speed,
                       "pairs": [list(_key(i, j)) for i, j in zip(r.i, r.j)], "normal": r.normal.tolist(),
                       "tangential": r.tangential.tolist(), "kappa": r.params.kappa} for r in mdp]

    fig = plt.figure(figsize=(16, 8.5))
    gs = fig.add_gridspec(2, 4)
    ax = fig.add_subplot(gs[0, 0:2])
    T = np.linspace(lo, hi, 50)
    ax.plot(T / W, N_of_T(T) / W, "k-", lw=3, alpha=0.3, label="admissible set (balance + Coulomb)")
    marks = {0: "o", 1: "s", 2: "^"}
    names = {0: "list order", 1: "reversed", 2: "alternating"}
    for order in (0, 1, 2):
        pts = [r for r in ns2 if r["order"] == order]
        ax.plot([r["T"][0] / W for r in pts], [r["N"][0] / W for r in pts], marks[order], color=NSCD_C,
                mfc="none", ms=8, label=f"NSCD, warm starts, sweep {names[order]}")
    for r in md2:
        ax.plot(r["T"][0] / W, r["N"][0] / W, "*", color=MD_C, ms=13)
        ax.annotate(f"k_t/k_n={r['kt_ratio']:g}", (r["T"][0] / W, r["N"][0] / W),
                    fontsize=7, xytext=(6, -10), textcoords="offset points", color=MD_C)
    ax.plot([], [], "*", color=MD_C, ms=13, label="MD (LAMMPS) after settling")
    ax.set(xlabel="T1 / W (tangential force of the left support)", ylabel="N1 / W",
           title="(a) disk on two supports: NSCD anywhere on the admissible set, MD where k_t/k_n puts it")
    ax.legend(fontsize=7, loc="upper left")
    axr = fig.add_subplot(gs[0, 2:4])
    # pile: per-contact normal force, NSCD spread vs MD
    pairs = sorted({tuple(p) for r in res["pile_nscd"] + res["pile_md"] for p in r["pairs"]})
    idx = {p: k for k, p in enumerate(pairs)}
    Wp = nsp[0].weight
    for k, r in enumerate(res["pile_nscd"]):
        xs = [idx[tuple(p)] for p in r["pairs"]]
        axr.plot(xs, np.array(r["normal"]) / Wp, "o", color=NSCD_C, mfc="none", alpha=0.7,
                 label="NSCD, one warm start each" if k == 0 else None)
    for k, r in enumerate(res["pile_md"]):
        xs = [idx[tuple(p)] for p in r["pairs"]]
        axr.plot(xs, np.array(r["normal"]) / Wp, "*", color=MD_C, ms=10,
                 label=f"MD kappa = {r['kappa']:g}" if k == 0 else None)
    axr.set(xlabel="contact (pairs sorted)", ylabel="f_n / total weight",
            title=f"(b) {rows}-row pile: per contact, the sets differ; the supports always carry W")
    axr.legend(fontsize=7)
    sup_txt = ", ".join(f"{r['support_force'][1] / r['weight']:.9f}" for r in res["pile_nscd"][:3])
    axr.text(0.02, 0.97, f"support force / W — NSCD: {sup_txt}; MD: "
             f"{res['pile_md'][0]['support_force'][1] / res['pile_md'][0]['weight']:.9f}",
             transform=axr.transAxes, fontsize=7, va="top")
    for k, (r, title, c) in enumerate([(nsp[0], "(c) NSCD, zero warm start", NSCD_C),
                                       (nsp[1], "(d) NSCD, random warm start", NSCD_C),
                                       (nsp[-1], f"(e) NSCD, random warm start {len(nsp) - 1}", NSCD_C),
                                       (mdp[-1], f"(f) MD kappa = {mdp[-1].params.kappa:g}", MD_C)]):
        _draw_pile(fig.add_subplot(gs[1, k]), geom, r, title + " (line width: f_n)", c)
    fig.tight_layout()
    res["figure"] = str(savefig(fig, out, "ex3_indeterminacy"))
    return res


if __name__ == "__main__":
    sys.exit(main(run, __doc__))
