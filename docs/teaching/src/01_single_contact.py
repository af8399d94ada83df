# %% [markdown]
# # Lesson 1 — one contact, two philosophies
#
# Two ways of simulating rigid grains (docs/spec/method.md §3–4):
#
# * **soft-contact MD** (the regular method) lets grains overlap and pushes them apart with a
#   spring and a dashpot, `f_n = k_n delta + eta d(delta)/dt`; rigidity is approached by
#   `kappa = k_n / Sigma -> infinity`, and every collision is resolved in time: it lasts
#   `t_c ~ kappa^-1/2`, and the time step is a fraction of it;
# * **NSCD (Moreau–Jean)** keeps the grains rigid and solves, per step, for impulses satisfying
#   Signorini (`u_n >= 0, r_n >= 0, u_n r_n = 0`), Newton's restitution and Coulomb: a collision is
#   one impulse, whatever the step.
#
# This lesson runs both on one contact: the project's NSCD kernels (`nscd.probes`) and the real
# LAMMPS with the project's MD mapping (`md_reference.probes`). A disk (d = 15 mm) falls on a
# fixed support at 0.1 m/s under gravity.
#
# **What to look at:** (a) how long MD's force lasts as kappa grows; (b) how far MD's impulse is
# from NSCD's, and why; (c) how restitution is set in each method; (d) what the MD time step has
# to resolve.

# %% parameters
import os
QUICK = os.environ.get("XVAL_TEACHING_QUICK", "0") == "1"   # 1: the tests' reduced set (seconds)

# %%
import math, sys, pathlib
ROOT = next(p for p in [pathlib.Path.cwd(), *pathlib.Path.cwd().parents] if (p / "pyproject.toml").exists())
sys.path.insert(0, str(ROOT))
import numpy as np
from examples import teaching as T
plt = T.mpl()
KAPPAS = [1e2, 1e3, 1e4] if QUICK else [1e2, 1e3, 1e4, 1e5]
E = 0.5

# %% [markdown]
# ## 1. The force history and the impulse

# %%
ns, md = T.head_on(KAPPAS, e=E)
J_ns = float(ns.total_impulse[1])
m = T.RHO * math.pi * T.R_DISK ** 2
tc = np.array([r.contact_time for r in md])
J_md = np.array([r.impulse[1] for r in md])
err = np.abs(J_md - J_ns) / J_ns
print(f"NSCD: one impulse {J_ns:.5f} N s/m (closed form m (1 + e) v: {m * (1 + E) * T.SPEED:.5f}; "
      f"the rest is gravity over one step)")
for k, t, e_ in zip(KAPPAS, tc, err):
    print(f"MD kappa = {k:7.0e}: contact lasts t_c = {t * 1e3:.3f} ms, impulse off by {100 * e_:.2f} % "
          f"(gravity during the contact, m g t_c / J = {100 * m * T.G * t / J_ns:.2f} %)")
print(f"t_c ratio per decade of kappa: {', '.join(f'{a / b:.3f}' for a, b in zip(tc, tc[1:]))} "
      f"(sqrt(10) = {math.sqrt(10):.3f})")

# %%
fig, ax = plt.subplots(1, 2, figsize=(11, 3.8))
cm = plt.get_cmap("autumn")
for k, (kap, r) in enumerate(zip(KAPPAS, md)):
    sl = T.first_touch_window(r, pad=0)
    t_ms = r.time[sl] * 1e3
    keep = t_ms > 0
    ax[0].plot(t_ms[keep], r.force[sl, 1][keep], color=cm(0.8 * k / max(1, len(KAPPAS) - 1)),
               label=f"MD kappa = {kap:.0e}, t_c = {r.contact_time * 1e3:.3f} ms")
ax[0].axvline(ns.dt * 1e3, color=T.NSCD_C, lw=3, alpha=0.6, label=f"NSCD: one impulse in one step ({ns.dt * 1e3:g} ms)")
ax[0].set(xscale="log", xlabel="t - t_touch [ms] (log)", ylabel="f_y on the disk [N/m]",
          title="(a) MD's force lasts t_c ~ kappa^-1/2")
ax[0].legend()
ax[1].loglog(KAPPAS, err, "o-", color=T.MD_C, label="|J_MD - J_NSCD| / J_NSCD")
ax[1].loglog(KAPPAS, m * T.G * tc / J_ns, "k--", label="m g t_c / J (gravity during the contact)")
ax[1].set(xlabel="kappa = k_n / Sigma", ylabel="relative impulse difference", title="(b) the rigid limit of the impulse")
ax[1].legend()
fig.tight_layout()
T.show(fig)

# %% [markdown]
# The dashpot's force starts at a finite value at first touch (`eta v`). MD's impulse exceeds the
# rigid one by a part of gravity's impulse during the contact (the dashed line: the same slope), so
# the rigid limit is reached as `t_c ~ kappa^-1/2`.
#
# ## 2. Restitution: an input in NSCD, a calibrated output in MD
#
# NSCD applies Newton's law `u_n+ = -e u_n-` exactly. MD has no `e`: the mapping calibrates one
# damping ratio for every pair (on the velocity-Verlet integrator at the scene's `dt / t_c`), and
# `e` comes out of the contact's dynamics — it depends a little on where in a step the contact opens
# (the "phase"), shown as the bars.

# %%
pairs = [(0.005, 0.005), (0.005, 0.01), (0.01, 0.01)]
phases = [0.2, 0.7] if QUICK else [0.1, 0.3, 0.5, 0.7, 0.9]
targets = [0.5] if QUICK else [0.1, 0.5]
rest = {e: T.restitution_by_pair(e, pairs, phases) for e in targets}
for e, rows in rest.items():
    for r in rows:
        print(f"target e = {e}: pair {2e3 * r['pair'][0]:.0f}-{2e3 * r['pair'][1]:.0f} mm: "
              f"MD {r['e_md']:.4f} (phases {r['e_md_lo']:.4f} ... {r['e_md_hi']:.4f}), NSCD {r['e_nscd']:.6f}")

# %%
fig, ax = plt.subplots(figsize=(6, 3.5))
labels = [f"{2e3 * a:.0f}-{2e3 * b:.0f} mm" for a, b in pairs]
for k, (e, rows) in enumerate(rest.items()):
    xs = np.arange(len(rows)) + 0.12 * k
    mid = np.array([r["e_md"] for r in rows])
    ax.errorbar(xs, mid, yerr=[mid - [r["e_md_lo"] for r in rows], [r["e_md_hi"] for r in rows] - mid],
                fmt="o", color=T.MD_C, capsize=3, label="MD (bars: phase range)" if k == 0 else None)
    ax.plot(xs, [r["e_nscd"] for r in rows], "s", color=T.NSCD_C, mfc="none", label="NSCD" if k == 0 else None)
    ax.axhline(e, color="0.6", ls=":")
ax.set_xticks(np.arange(len(pairs)), labels)
ax.set(ylabel="measured e", title="(c) how e is set")
ax.legend()
fig.tight_layout()
T.show(fig)

# %% [markdown]
# ## 3. The MD time step comes from t_c
#
# MD integrates each collision: the mapping sets `dt = dt_fraction * t_c` (default 0.02; `xval run`
# refuses more than 0.1). Below, LAMMPS with the dashpot kept and the step stretched: the measured
# `e` drifts, scatters with the phase, and near the velocity-Verlet limit `dt / t_c = 2 / pi` the
# collision *gains* energy. NSCD's outcome is exact at any step; only its overlap (a fraction of
# `V dt`) grows with dt.

# %%
from md_reference.mapping import soft_contact_parameters
p = soft_contact_parameters(T.md_scene(1e4, E))
print(f"kappa = 1e4: k_n = {p.k_n:.4g} N/m^2, t_c (two d_min disks) = {p.t_c * 1e3:.4f} ms, "
      f"dt = {p.dt_fraction} t_c = {p.dt * 1e6:.3f} us")
fr = [0.02, 0.1, 0.3, 0.6] if QUICK else [0.01, 0.02, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]
mdt = T.md_dt_probe(fr, phases, e=E)
nst = T.nscd_dt_probe([1e-5, 1e-4, 1e-3] if QUICK else [1e-5, 3e-5, 1e-4, 3e-4, 1e-3, 3e-3], phases, e=E)
for r in mdt:
    print(f"MD dt = {r['f']:.2f} t_c: e = {np.mean(r['e']):.3f} (phases {min(r['e']):.3f} ... {max(r['e']):.3f})")
for r in nst:
    print(f"NSCD dt = {r['dt']:.0e} s: |v - Newton| / V = {r['v_error']:.1e}, overlap / (V dt) = "
          f"{min(r['overlap_over_vdt']):.2f} ... {max(r['overlap_over_vdt']):.2f}")

# %%
fig, ax = plt.subplots(1, 2, figsize=(11, 3.6))
f = np.array([r["f"] for r in mdt])
lo = np.array([min(r["e"]) for r in mdt]); hi = np.array([max(r["e"]) for r in mdt])
ax[0].fill_between(f, lo, hi, color=T.MD_C, alpha=0.25, label="MD, range over phases")
ax[0].plot(f, [np.mean(r["e"]) for r in mdt], "o-", color=T.MD_C, label="MD, phase mean")
ax[0].axhline(E, color="0.5", ls=":", label=f"target e = {E}")
ax[0].axvline(0.1, color="k", ls="--", lw=1, label="xval's bound 0.1")
ax[0].axvline(2 / math.pi, color="k", ls="-.", lw=1, label="Verlet limit 2/pi")
ax[0].set(xlabel="dt / t_c", ylabel="measured e", title="(d) MD: e against its step")
ax[0].legend()
dts = np.array([r["dt"] for r in nst])
ax[1].loglog(dts, [max(r["v_error"], 1e-17) for r in nst], "s", color=T.NSCD_C, mfc="none",
             label="NSCD |v - Newton| / V (1e-17: exact)")
ax[1].loglog(dts, [max(r["overlap_over_vdt"]) * T.SPEED * r["dt"] / 0.01 for r in nst], "o-", color=T.NSCD_C,
             label="NSCD max overlap / d")
ax[1].set(xlabel="NSCD dt [s]", ylabel="[-]", title="(e) NSCD: outcome exact, overlap ~ V dt")
ax[1].legend()
fig.tight_layout()
T.show(fig)

# %% [markdown]
# ## Exercises (predict first, then run; answers in `solutions/01_single_contact.ipynb`)
#
# 1. **Quadruple kappa** (1e3 -> 4e3, e = 0.5, the disk on the support). Predict the ratio of the
#    contact times, of the largest overlaps, and of the number of MD steps per collision. Then run
#    `T.head_on([1e3, 4e3])` and compare `contact_time`, `max_overlap` and `contact_time / params.dt`.
# 2. **Lower e to 0.1.** What does NSCD return for `e` (to how many digits)? And MD, for the 10–20 mm
#    pair? Run `T.restitution_by_pair(0.1, [(0.005, 0.01)], [0.2, 0.7])`.
# 3. **Stretch the MD step to 0.6 t_c.** Will the rebound be slower or faster than the approach?
#    Run `T.md_dt_probe([0.6], [0.2, 0.7])`.
