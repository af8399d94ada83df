"""Example 2 — the Signorini and Coulomb graphs, rigid and regularised.

NSCD's contact laws are set-valued graphs (docs/spec/method.md §3), traced here by the
engine's own exact local solve (nscd.local_problem.local_solve via nscd.probes):

* Signorini (velocity form): u_n >= 0, r_n >= 0, u_n r_n = 0 — two half-axes;
* Coulomb: |r_t| <= mu r_n, stick (u_t = 0) anywhere inside, sliding at the ends.

Soft-contact MD replaces each graph by a function, measured in the real LAMMPS
on two disks (md_reference.probes, the project's mapping):

* normal: f_n = k_n delta (+ dashpot) — a slope kappa Sigma / d in the units of
  the plot; the overlap at a given force falls as 1/kappa, the graph tends to
  Signorini's right angle;
* tangential: an elastic spring k_t up to the Coulomb cap mu f_n, then sliding;
  reversing the slip unloads along k_t (a hysteresis loop), where the rigid law
  jumps from -mu r_n to +mu r_n at zero slip.

Run: ``python examples/ex2_contact_laws.py --out DIR [--quick]``.
"""
from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from examples._common import MD_C, NSCD_C, main, mpl, savefig  # noqa: E402

R = 0.0075          # two nominal disks (d = 15 mm)
D = 2 * R
F_MAX = 5.0         # largest normal force of the probes, in units of Sigma d


def run(out: Path, quick: bool = False) -> dict:
    from md_reference import probes as M
    from nscd import probes as P
    plt = mpl()
    kappas = [1e3, 1e4] if quick else [3e2, 1e3, 1e4, 1e5]
    res: dict = {"kappa": kappas, "normal": [], "tangential": {}}
    curves = []
    for k in kappas:
        sc = M.probe_scene(f"md.stiffness={k!r}")
        sigma = sc.pressure
        c = M.normal_law(sc, R, F_MAX * D / k, n_samples=30 if quick else 60)
        curves.append(c)
        load = slice(0, len(c.x) // 2)
        x, f = c.x[load], c.force[load]
        touching = x < -1e-3 * D / k
        slope = float(np.polyfit(x[touching], f[touching], 1)[0]) if touching.sum() >= 3 else float("nan")
        res["normal"].append({"kappa": k, "k_n": c.params.k_n, "slope": -slope,
                              "force_at_open_gap_max": float(np.abs(f[x > 1e-9]).max(initial=0.0)),
                              "overlap_at_fmax_per_d": float(-x.min() / D),
                              "max_force_per_sigma_d": float(f.max() / (sigma * D))})
    # tangential law at kappa 1e4 (at the largest kappa of the quick run)
    kt = 1e4
    sc = M.probe_scene(f"md.stiffness={kt!r}")
    mu = sc.particles.friction
    ov = 2.0 * D / kt
    fn = sc.pressure * kt * ov
    slip_max = 3.0 * mu * fn / (0.5 * sc.pressure * kt)  # three times the elastic range
    tl = M.tangential_law(sc, R, ov, slip_max, n_samples=150)
    first = tl.x <= slip_max * 0.999
    first[np.argmax(tl.x):] = False
    el = first & (np.abs(tl.force) < 0.8 * mu * tl.normal_force)
    res["tangential"] = {"k_t": tl.params.k_t, "mu": mu, "normal_force": float(tl.normal_force.mean()),
                         "normal_force_spread": float(np.ptp(tl.normal_force)),
                         "slope": float(-np.polyfit(tl.x[el], tl.force[el], 1)[0]) if el.sum() >= 3 else float("nan"),
                         "plateau_over_mu_fn": float(np.abs(tl.force).max() / (mu * tl.normal_force.mean())),
                         "force_at_zero_slip_after_reversal": float(tl.force[np.argmin(np.abs(tl.x[len(tl.x) // 2:]))
                                                                         + len(tl.x) // 2])}
    # the rigid graphs from the engine's local solve
    wnn = 2.0 / (2900.0 * np.pi * R ** 2)
    qn = np.linspace(-1.0, 1.0, 41)
    un, rn = P.signorini_graph(wnn, qn)
    rn0 = 1.0 / wnn
    qt = np.linspace(-3.0, 3.0, 61)
    wtt = 3.0 * wnn
    ut, rt = P.coulomb_graph(wtt, rn0, mu, qt, w_nn=wnn)
    res["signorini"] = {"min_un": float(un.min()), "min_rn": float(rn.min()),
                        "max_complementarity": float(np.abs(un * rn).max())}
    res["coulomb"] = {"max_cone_excess": float((np.abs(rt) - mu * rn0).max()),
                      "stick_count": int(np.sum(np.abs(ut) < 1e-12)),
                      "slide_sign_ok": bool(np.all(rt[np.abs(ut) > 1e-12] * ut[np.abs(ut) > 1e-12] < 0))}

    fig, ax = plt.subplots(1, 4, figsize=(17, 4.2))
    ax[0].plot(un, rn * wnn, "o", color=NSCD_C, ms=4, label="local_solve (u_n, r_n W_nn)")
    ax[0].plot([0, 0], [0, 1], "k-", lw=1)
    ax[0].plot([0, 1], [0, 0], "k-", lw=1)
    ax[0].set(xlabel="u_n [m/s]", ylabel="r_n W_nn [m/s]", title="(a) NSCD: Signorini graph")
    ax[0].legend(fontsize=7)
    cm = plt.get_cmap("autumn")
    for n, (k, c) in enumerate(zip(kappas, curves)):
        sigma = 1e4
        ax[1].plot(c.x / D, c.force / (sigma * D), "-", color=cm(0.8 * n / max(1, len(kappas) - 1)),
                   label=f"LAMMPS kappa = {k:g}")
    ax[1].plot([0, 0], [0, F_MAX], "k-", lw=2, alpha=0.5, label="rigid (Signorini, gap form)")
    ax[1].plot([0, F_MAX * D / min(kappas) / D], [0, 0], "k-", lw=2, alpha=0.5)
    ax[1].set(xlabel="gap / d (negative: overlap)", ylabel="f_n / (Sigma d)",
              title="(b) MD: the regularised normal law")
    ax[1].legend(fontsize=7)
    ax[2].plot(ut, rt / rn0, "o", color=NSCD_C, ms=4, label="local_solve (u_t, r_t / r_n)")
    ax[2].plot([-3, 0, 0, 3], [mu, mu, -mu, -mu], "k-", lw=1)
    ax[2].set(xlabel="u_t [m/s]", ylabel="r_t / r_n", title=f"(c) NSCD: Coulomb graph (mu = {mu})")
    ax[2].legend(fontsize=7)
    ax[3].plot(tl.x / D, tl.force / tl.normal_force, "-", color=MD_C, label="LAMMPS kappa = 1e4, k_t = k_n / 2")
    ax[3].plot([tl.x.min() / D, 0, 0, tl.x.max() / D], [mu, mu, -mu, -mu], "k-", lw=2, alpha=0.5,
               label="rigid Coulomb")
    ax[3].set(xlabel="tangential displacement / d", ylabel="f_t / f_n",
              title="(d) MD: elastic-then-sliding friction")
    ax[3].legend(fontsize=7)
    fig.tight_layout()
    res["figure"] = str(savefig(fig, out, "ex2_contact_laws"))
    return res


if __name__ == "__main__":
    sys.exit(main(run, __doc__))
