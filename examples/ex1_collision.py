"""Example 1 — one collision, two philosophies.

A disk falls on a fixed support disk under gravity (head-on) and two free disks
collide obliquely, in the real LAMMPS (soft contact, md_reference.probes, kappa and
e by the project's mapping) and in the NSCD engine (rigid, nscd.probes):

* MD: a force-time history lasting t_c ~ kappa^-1/2; its impulse converges to the
  NSCD impulse as kappa grows (the gap is gravity's impulse during the contact,
  m g t_c).
* NSCD: one impulse in one step, Newton's law u_n+ = -e u_n- with e an input.
* Oblique impacts: NSCD gives the closed form of Newton + Coulomb (stick: u_t+ = 0);
  MD's tangential spring stores and returns energy, so in the stick regime its
  rebound spin differs (a tangential restitution the rigid law has not).
* How e is set: MD calibrates a dashpot (e is an output of the contact's
  dynamics, checked per size pair); NSCD takes e as Newton's coefficient.

Run: ``python examples/ex1_collision.py --out DIR [--quick]``.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from examples._common import MD_C, NSCD_C, main, mpl, savefig  # noqa: E402

RHO, G = 2900.0, 9.81
R_DISK, R_SUP = 0.0075, 0.01   # the nominal disk (d = 15 mm) on a d_max support
SPEED = 0.1                    # approach speed at touch [m/s]
E = 0.5                        # restitution of both methods (MD: md.restitution target)
MU = 0.29


def head_on(kappas, dt_nscd=1e-5):
    """MD collisions at each kappa and the NSCD one: impulses and histories."""
    from md_reference import probes as M
    from nscd import probes as P
    ns = P.collision(R_DISK, R_SUP, RHO, SPEED, e=E, mu=MU, support=True, gravity=G, dt=dt_nscd)
    md = []
    for k in kappas:
        sc = M.probe_scene(f"md.stiffness={k!r}", f"md.restitution={E!r}", f"particles.friction={MU!r}")
        md.append(M.collision(sc, R_DISK, R_SUP, SPEED, support=True, gravity=G))
    return ns, md


def oblique(angles, kappa=1e4, mu=MU, r1=0.005, r2=0.0075):
    """Free-disk oblique collisions: NSCD, MD and the closed form against the obliquity."""
    from md_reference import probes as M
    from nscd import probes as P
    sc = M.probe_scene(f"md.stiffness={kappa!r}", f"md.restitution={E!r}", f"particles.friction={mu!r}")
    rows = []
    for a in angles:
        ns = P.collision(r1, r2, RHO, SPEED, angle=a, e=E, mu=mu)
        md = M.collision(sc, r1, r2, SPEED, angle=a)
        ex = ns.exact
        rows.append({"angle": a, "stick": ex["stick"], "w_exact": ex["w1"], "w_nscd": ns.w1, "w_md": md.w1,
                     "vn_exact": float(ex["v1"] @ ex["n"]), "vn_nscd": float(ns.v1 @ ex["n"]),
                     "vn_md": float(md.v1 @ ex["n"]), "e_md": md.restitution,
                     "v_nscd": ns.v1.tolist(), "v_exact": ex["v1"].tolist()})
    return rows


def restitution_by_pair(targets, pairs, phases, kappa=1e4):
    """MD's measured e per size pair (phase-averaged) for each target, and NSCD's."""
    from md_reference import probes as M
    from nscd import probes as P
    out = {}
    for e in targets:
        sc = M.probe_scene(f"md.stiffness={kappa!r}", f"md.restitution={e!r}")
        row = []
        for r1, r2 in pairs:
            es = [M.collision(sc, r1, r2, SPEED, phase=ph).restitution for ph in phases]
            ns = P.collision(r1, r2, RHO, SPEED, e=e)
            e_ns = float((ns.v1 - ns.v2) @ ns.n_impact / SPEED)
            row.append({"pair": [r1, r2], "e_md": float(np.mean(es)), "e_md_spread": float(np.ptp(es)),
                        "e_nscd": e_ns})
        out[e] = row
    return out


def run(out: Path, quick: bool = False) -> dict:
    plt = mpl()
    kappas = [1e2, 1e3, 1e4] if quick else [1e2, 1e3, 1e4, 1e5]
    angles = np.radians([10.0, 60.0] if quick else np.arange(0.0, 80.0, 7.5))
    ns, md = head_on(kappas)
    J_ns = float(ns.total_impulse[1])
    m = RHO * math.pi * R_DISK ** 2
    res = {"J_nscd": J_ns, "J_exact": float(ns.exact["impulse"][1]), "kappa": kappas,
           "J_md": [float(r.impulse[1]) for r in md], "t_c": [r.contact_time for r in md],
           "gravity_impulse": [m * G * r.contact_time for r in md],
           "e_md_head_on": [r.restitution for r in md],
           "v_nscd_after": float(ns.exact["v1"][1]), "nscd_dt": ns.dt}
    res["J_rel_err"] = [abs(j - J_ns) / J_ns for j in res["J_md"]]
    rows = oblique(angles)
    res["oblique"] = rows
    pairs = [(0.005, 0.005), (0.005, 0.01), (0.01, 0.01)]
    eby = restitution_by_pair([0.1, 0.5] if not quick else [0.5], pairs, [0.1, 0.4, 0.7] if not quick else [0.3])
    res["restitution"] = {str(k): v for k, v in eby.items()}

    fig, ax = plt.subplots(2, 3, figsize=(14, 8))
    cm = plt.get_cmap("autumn")
    for k, (kap, r) in enumerate(zip(kappas, md)):
        c = cm(0.8 * k / max(1, len(kappas) - 1))
        on = np.nonzero(np.any(r.force != 0, axis=1))[0]
        sl = slice(max(on[0] - 3, 0), on[-1] + 4)
        ax[0, 0].plot(r.time[sl] * 1e3, r.force[sl, 1], color=c, label=f"MD kappa = {kap:g}")
        ax[0, 1].plot(r.time[sl] * 1e3, np.cumsum(r.force[:, 1])[sl] * r.params.dt, color=c)
    ax[0, 0].axvline(0, color=NSCD_C, lw=3, alpha=0.6, label=f"NSCD: one impulse {J_ns:.4f} N s/m")
    ax[0, 0].set(xlabel="t - t_touch [ms]", ylabel="contact force on the disk, f_y [N/m]",
                 title="(a) force histories: t_c shrinks as kappa^-1/2")
    ax[0, 0].legend(fontsize=7)
    ax[0, 1].axhline(J_ns, color=NSCD_C, lw=2, label="NSCD impulse (one step)")
    ax[0, 1].set(xlabel="t - t_touch [ms]", ylabel="cumulated impulse [N s/m]",
                 title="(b) impulse: MD converges to NSCD")
    ax[0, 1].legend(fontsize=7)
    ax[0, 2].loglog(kappas, res["J_rel_err"], "o-", color=MD_C, label="|J_MD - J_NSCD| / J_NSCD")
    ax[0, 2].loglog(kappas, np.array(res["gravity_impulse"]) / J_ns, "k--",
                    label="m g t_c / J (gravity during contact)")
    ax[0, 2].set(xlabel="kappa = k_n / Sigma", ylabel="relative impulse difference",
                 title="(c) the rigid limit of the impulse")
    ax[0, 2].legend(fontsize=7)
    a_deg = np.degrees([r["angle"] for r in rows])
    r1 = 0.005
    ax[1, 0].plot(a_deg, [r["w_exact"] * r1 / SPEED for r in rows], "k-", label="closed form (Newton + Coulomb)")
    ax[1, 0].plot(a_deg, [r["w_nscd"] * r1 / SPEED for r in rows], "s", color=NSCD_C, mfc="none", label="NSCD")
    ax[1, 0].plot(a_deg, [r["w_md"] * r1 / SPEED for r in rows], "o", color=MD_C, label="MD kappa 1e4")
    for r in rows:
        if r["stick"]:
            ax[1, 0].axvspan(np.degrees(r["angle"]) - 3.75, np.degrees(r["angle"]) + 3.75, color="0.9", zorder=0)
    ax[1, 0].set(xlabel="obliquity [deg]", ylabel="spin after, omega r1 / V",
                 title="(d) oblique impact (grey: rigid law sticks)")
    ax[1, 0].legend(fontsize=7)
    ax[1, 1].plot(a_deg, [r["vn_exact"] / SPEED for r in rows], "k-", label="closed form")
    ax[1, 1].plot(a_deg, [r["vn_nscd"] / SPEED for r in rows], "s", color=NSCD_C, mfc="none", label="NSCD")
    ax[1, 1].plot(a_deg, [r["vn_md"] / SPEED for r in rows], "o", color=MD_C, label="MD kappa 1e4")
    ax[1, 1].set(xlabel="obliquity [deg]", ylabel="disk 1 normal velocity after / V",
                 title="(e) normal rebound")
    ax[1, 1].legend(fontsize=7)
    labels = [f"{2e3 * a:.0f}-{2e3 * b:.0f} mm" for a, b in pairs]
    for k, (e, row) in enumerate(eby.items()):
        xs = np.arange(len(row)) + 0.15 * k
        ax[1, 2].errorbar(xs, [r["e_md"] for r in row], yerr=[0.5 * r["e_md_spread"] for r in row],
                          fmt="o", color=MD_C, capsize=3, label="MD (dashpot calibrated)" if k == 0 else None)
        ax[1, 2].plot(xs, [r["e_nscd"] for r in row], "s", color=NSCD_C, mfc="none",
                      label="NSCD (Newton's law)" if k == 0 else None)
        ax[1, 2].axhline(e, color="0.6", ls=":")
    ax[1, 2].set_xticks(np.arange(len(pairs)), labels)
    ax[1, 2].set(ylabel="measured e", title="(f) how e is set (bars: phase scatter)")
    ax[1, 2].legend(fontsize=7)
    fig.tight_layout()
    res["figure"] = str(savefig(fig, out, "ex1_collision"))
    return res


if __name__ == "__main__":
    sys.exit(main(run, __doc__))
