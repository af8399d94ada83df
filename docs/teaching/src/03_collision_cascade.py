# %% [markdown]
# # Lesson 3 — a collision cascade: stiffness, event order, and why NSCD takes large steps
#
# A striker (d = 10 mm, 0.1 m/s) hits a line of equal disks, e = 0.9, no friction. Three idealised
# answers are possible:
#
# * **sequential** — binary collisions one after the other (the disks are separated by gaps):
#   each collision passes `(1 + e) / 2` of the relative speed on, and the last disk leaves fast;
# * **simultaneous** — the disks touch and NSCD solves all contacts in one step: Newton's law at the
#   striker's contact and Signorini at the others; the striker rebounds and the rest leave together;
# * **a wave** — MD resolves the touching chain in time: springs pass a compression pulse along
#   the line, and the outcome is neither of the two.
#
# With linear springs the touching chain has no time scale but `t_c`: its MD outcome is the same at
# every kappa. With gaps `g`, MD sees separate collisions once a collision is short against the
# time to close a gap, `V t_c << g`.
#
# **What to look at:** (a) the three outcomes of a touching chain; (b) MD's outcome against
# `V t_c / g` — the event order is set by the stiffness; (c) NSCD's outcome against its step; (d) the
# steps each method needs for one cascade.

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
N, E, V = 4, 0.9, T.SPEED
seq, sim = T.sequential_chain(N, E), T.simultaneous_chain(N, E)

# %% [markdown]
# ## 1. A touching chain

# %%
KAPPAS = [1e3, 1e4] if QUICK else [1e3, 1e4, 1e5]
md_touch = {k: T.md_chain(N, 0.0, k, e=E) for k in KAPPAS}
ns_touch = T.nscd_chain(N, 0.0, 1e-4, e=E)
fmt = lambda v: " ".join(f"{x / V:+.3f}" for x in v)
print(f"velocities after / V, disks 0..{N - 1}:")
print(f"  sequential (closed form)   {fmt(seq)}")
print(f"  simultaneous (closed form) {fmt(sim)}")
print(f"  NSCD, dt 1e-4 s            {fmt(ns_touch['v'])}")
for k, r in md_touch.items():
    print(f"  MD kappa = {k:.0e}           {fmt(r['v'])}   ({r['steps']} steps, t_c = {r['t_c'] * 1e6:.1f} us)")
spread = max(np.abs(r["v"] - md_touch[KAPPAS[0]]["v"]).max() for r in md_touch.values()) / V
print(f"MD's outcome changes by {spread:.1e} V over kappa {KAPPAS[0]:.0e} ... {KAPPAS[-1]:.0e}: no rigid limit here")

# %%
fig, ax = plt.subplots(figsize=(7, 3.4))
series = [("sequential (closed form)", seq, "0.6", "//"), ("simultaneous (closed form)", sim, "0.85", ".."),
          ("NSCD, touching", ns_touch["v"], T.NSCD_C, None)]
series += [(f"MD kappa {k:.0e}, touching", r["v"], T.MD_C if i == 0 else "#ff9896", None) for i, (k, r) in enumerate(md_touch.items())]
w = 0.8 / len(series)
for j, (lab, v, c, h) in enumerate(series):
    ax.bar(np.arange(N) + (j - (len(series) - 1) / 2) * w, v / V, w, color=c, hatch=h, edgecolor="0.3", lw=0.5, label=lab)
ax.axhline(0, color="k", lw=0.8)
ax.set_xticks(range(N), ["striker"] + [f"disk {k}" for k in range(1, N)])
ax.set(ylabel="velocity after / V", title="(a) a touching chain: three answers")
ax.legend(fontsize=7, ncol=2)
fig.tight_layout()
T.show(fig)

# %% [markdown]
# ## 2. Separate the disks: event order decided by the stiffness (MD) or by the gaps (NSCD)

# %%
GAPS = [1e-7, 1e-6, 1e-5, 1e-4] if QUICK else list(np.logspace(-8, -4, 9))
md_gap = [T.md_chain(N, g, 1e4, e=E) for g in GAPS]
x_md = np.array([V * r["t_c"] / g for r, g in zip(md_gap, GAPS)])
DTS = [1e-4, 1e-2] if QUICK else [1e-5, 1e-4, 1e-3, 1e-2, 5e-2]
G_NS = 1e-3
ns_gap = [T.nscd_chain(N, G_NS, dt, e=E) for dt in DTS]
x_ns = np.array([V * dt / G_NS for dt in DTS])
for g, x, r in zip(GAPS, x_md, md_gap):
    print(f"MD kappa 1e4, gap {g:.0e} m (V t_c / g = {x:8.3g}): last disk {r['v'][-1] / V:.4f} V, striker {r['v'][0] / V:+.4f} V")
for dt, x, r in zip(DTS, x_ns, ns_gap):
    print(f"NSCD gap {G_NS:.0e} m, dt {dt:.0e} s (V dt / g = {x:6.3g}): last disk {r['v'][-1] / V:.4f} V, "
          f"striker {r['v'][0] / V:+.4f} V, {r['steps']} steps")

# %%
fig, ax = plt.subplots(1, 3, figsize=(13, 3.8))
for a, xs, rows, c, lab, xl in ((ax[0], x_md, md_gap, T.MD_C, "MD kappa 1e4", "V t_c / g (collision time / time to close a gap)"),
                                (ax[1], x_ns, ns_gap, T.NSCD_C, "NSCD", "V dt / g (step / time to close a gap)")):
    a.semilogx(xs, [r["v"][-1] / V for r in rows], "o-", color=c, label=f"{lab}: last disk")
    a.semilogx(xs, [r["v"][0] / V for r in rows], "s--", color=c, mfc="none", label=f"{lab}: striker")
    for y, ls, name in ((seq, ":", "sequential"), (sim, "-.", "simultaneous")):
        a.axhline(y[-1] / V, color="0.4", ls=ls, lw=1, label=f"{name}: last disk")
    a.axhline(md_touch[KAPPAS[0]]["v"][-1] / V, color=T.MD_C, lw=4, alpha=0.2, label="MD touching: last disk")
    a.set(xlabel=xl, ylabel="velocity after / V")
    a.legend(fontsize=7)
ax[0].set_title("(b) MD: gaps resolved once V t_c << g")
ax[1].set_title("(c) NSCD: the gaps decide, not the step")
ks = np.logspace(2, 6, 5)
from md_reference.mapping import soft_contact_parameters
t_end = 2 * N * G_NS / V
md_steps = [t_end / soft_contact_parameters(T.md_scene(k, E, 0.0)).dt for k in ks]
ax[2].loglog(ks, md_steps, "o-", color=T.MD_C, label="MD: t_end / (0.02 t_c)")
ax[2].axhline(ns_gap[-1]["steps"], color=T.NSCD_C, label=f"NSCD at dt = {DTS[-1]:g} s (any kappa: none)")
ax[2].set(xlabel="kappa", ylabel="steps for one cascade (gap 1 mm)", title="(d) cost of one cascade")
ax[2].legend(fontsize=7)
fig.tight_layout()
T.show(fig)

# %% [markdown]
# NSCD's steps are limited by what must not be missed — here the order in which gaps close, and
# in dense flows the overlap `~ V dt` and the detection distance — not by any contact's duration:
# a collision is one impulse at any step. MD's step is a fraction of `t_c ~ kappa^-1/2`: the
# stiffer (more rigid) the contact, the more steps.
#
# ## Exercises (answers in `solutions/03_collision_cascade.ipynb`)
#
# 1. **Stiffer springs, touching chain.** Predict MD's velocities at kappa 1e5 compared with 1e3.
#    Run `T.md_chain(4, 0.0, 1e5)` and `T.md_chain(4, 0.0, 1e3)`.
# 2. **Five disks.** Predict the striker's velocity after NSCD's simultaneous solve of a touching chain
#    of 5 (momentum and Newton's law at the striker's contact), then run `T.nscd_chain(5, 0.0, 1e-4)`.
# 3. **The cost of rigidity.** By what factor does the number of MD steps for one cascade (gap 1 mm)
#    grow from kappa 1e3 to 1e5? (`T.md_chain(4, 1e-3, k)['steps']`)
