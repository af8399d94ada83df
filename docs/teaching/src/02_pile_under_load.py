# %% [markdown]
# # Lesson 2 — grains at rest under load: indeterminacy and what the solver converges to
#
# A disk resting on two supports with friction has 4 force unknowns (N1, T1, N2, T2) and 3 balance
# equations: torque gives T1 + T2 = 0, x-balance N1 = N2, y-balance `N = W / (2 cos a) + T1 tan a`.
# Every T1 inside the Coulomb cones is admissible: a whole segment of force sets. A hexagonal pile
# of disks on supports is hyperstatic even without friction (up to 6 contacts per disk).
#
# * **NSCD** (rigid) solves each step's contact problem with nonlinear Gauss–Seidel (NLGS) sweeps
#   and returns *a* solution: which one depends on where the iterations start (the warm start)
#   and on the order in which they visit the contacts.
# * **MD** returns *the* solution selected by the contact elasticity and the loading history —
#   here by the ratio `k_t / k_n`, not by kappa (linear springs scale out).
# * The resultant they balance — the weight, carried by the supports — is the same in every case.
#
# **What to look at:** (a) where the solutions lie on the admissible segment; (b) per contact of a
# pile, how far the NSCD force sets differ, and what stays fixed; (c) how many NLGS sweeps a
# tolerance costs, and what a warm start from the previous step saves.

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
N_STARTS = 4 if QUICK else 12
MD_SETTINGS = [(1e3, 0.25), (1e3, 1.0)] if QUICK else [(1e3, 0.5), (1e4, 0.25), (1e4, 0.5), (1e4, 1.0)]
SETTLE = 600 if QUICK else 3000   # MD settling time, in contact times

# %% [markdown]
# ## 1. One disk on two supports

# %%
ns2, md2 = T.two_supports(N_STARTS, MD_SETTINGS, settle_tc=SETTLE)
W = ns2[0]["weight"]
lo, hi, N_of_T = T.admissible_segment(W)
T1 = np.array([r["T"][0] for r in ns2])
print(f"admissible T1 / W: [{lo / W:.3f}, {hi / W:.3f}] (balance + Coulomb, mu = {T.MU}, a = {T.HALF_ANGLE} rad)")
print(f"NSCD, {len(ns2)} solves (warm starts x sweep orders): T1 / W from {T1.min() / W:.3f} to {T1.max() / W:.3f}; "
      f"every one at rest (largest speed {max(r['max_speed'] for r in ns2):.1e} m/s), supports carry W to "
      f"{max(abs(r['support_force'][1] / W - 1) for r in ns2):.1e}")
for r in md2:
    print(f"MD kappa = {r['kappa']:.0e}, k_t/k_n = {r['kt_ratio']}: T1 / W = {r['T'][0] / W:+.4f} "
          f"(largest speed after settling {r['max_speed']:.1e} m/s)")

# %%
fig, ax = plt.subplots(figsize=(8, 4))
Ts = np.linspace(lo, hi, 50)
ax.plot(Ts / W, N_of_T(Ts) / W, "k-", lw=4, alpha=0.25, label="admissible set (balance + Coulomb)")
for order, mk, name in ((0, "o", "list order"), (1, "s", "reversed"), (2, "^", "alternating")):
    pts = [r for r in ns2 if r["order"] == order]
    ax.plot([r["T"][0] / W for r in pts], [r["N"][0] / W for r in pts], mk, color=T.NSCD_C, mfc="none", ms=8,
            label=f"NSCD, warm starts, sweep {name}")
for r in md2:
    ax.plot(r["T"][0] / W, r["N"][0] / W, "*", color=T.MD_C, ms=13)
    ax.annotate(f"k_t/k_n={r['kt_ratio']:g}, kappa {r['kappa']:.0e}", (r["T"][0] / W, r["N"][0] / W), fontsize=7,
                xytext=(6, -12 - 8 * (r["kappa"] < 5e3)), textcoords="offset points", color=T.MD_C)
ax.plot([], [], "*", color=T.MD_C, ms=13, label="MD (LAMMPS) after settling")
ax.set(xlabel="T1 / W (tangential force of the left support)", ylabel="N1 / W",
       title="(a) NSCD anywhere on the admissible set, MD where k_t/k_n puts it")
ax.legend(loc="upper left")
fig.tight_layout()
T.show(fig)

# %% [markdown]
# ## 2. A pile: per contact the force sets differ, the resultant does not

# %%
nsp, mdp, geom, pairs = T.pile_sets(3, 3 if QUICK else 8, [1e3] if QUICK else [1e3, 1e4], settle_tc=SETTLE)
Wp = nsp[0].weight
F_ns = np.array([T.per_contact(r, pairs) for r in nsp]) / Wp
F_md = np.array([T.per_contact(r, pairs) for r in mdp]) / Wp
spread = F_ns.max(axis=0) - F_ns.min(axis=0)
print(f"{len(pairs)} contacts; NSCD over {len(nsp)} warm starts: per-contact spread up to {spread.max():.3f} W; "
      f"{int((F_ns.min(axis=0) < 1e-3).sum())} contacts carry < 1e-3 W in at least one solution")
print("supports carry / W: NSCD " + ", ".join(f"{r.support_force[1] / r.weight:.7f}" for r in nsp)
      + "; MD " + ", ".join(f"{r.support_force[1] / r.weight:.7f}" for r in mdp))

# %%
fig = plt.figure(figsize=(12, 6.5))
gs = fig.add_gridspec(2, 3)
ax = fig.add_subplot(gs[0, :])
x = np.arange(len(pairs))
ax.fill_between(x, F_ns.min(axis=0), F_ns.max(axis=0), step="mid", color=T.NSCD_C, alpha=0.25,
                label=f"NSCD: range over {len(nsp)} warm starts")
for k, r in enumerate(mdp):
    ax.plot(x, F_md[k], "*", color=T.MD_C, ms=9, label=f"MD kappa = {r.params.kappa:.0e}")
ax.set(xlabel="contact (pairs sorted)", ylabel="f_n / weight of the pile", title="(b) per-contact normal forces")
ax.legend()
for k, (r, title, c) in enumerate([(nsp[0], "NSCD, zero warm start", T.NSCD_C),
                                   (nsp[-1], "NSCD, a random warm start", T.NSCD_C),
                                   (mdp[-1], f"MD kappa = {mdp[-1].params.kappa:.0e}", T.MD_C)]):
    T.draw_pile(fig.add_subplot(gs[1, k]), geom, r, title + " (width: f_n)", c)
fig.tight_layout()
T.show(fig)

# %% [markdown]
# ## 3. What NLGS costs, and what a warm start saves
#
# The NLGS stops when the relative change of the impulses over a sweep falls below the tolerance.
# In a shear run each step starts from the previous step's impulses (`warm_start`), which are
# already close to the new solution; from zero the sweeps must build the force network anew.

# %%
ROWS = [2, 3] if QUICK else [2, 3, 4, 5]
TOLS = [1e-2, 1e-3, 1e-4] if QUICK else [1e-2, 1e-3, 1e-4, 1e-5, 1e-6]
cold = T.nlgs_sweeps(ROWS, TOLS, warm="zero", steps=2)
warm = T.nlgs_sweeps(ROWS, TOLS, warm="keep", steps=2)
for rows in ROWS:
    print(f"{rows} rows: sweeps from zero {cold[rows]}, from the previous step {warm[rows]} (tolerances {TOLS})")

# %%
fig, ax = plt.subplots(figsize=(6.5, 3.8))
cm = plt.get_cmap("viridis")
for k, rows in enumerate(ROWS):
    c = cm(k / max(1, len(ROWS) - 1) * 0.85)
    ax.loglog(TOLS, cold[rows], "o-", color=c, label=f"{rows} rows, from zero")
    ax.loglog(TOLS, warm[rows], "s--", color=c, mfc="none", label=f"{rows} rows, warm start")
ax.invert_xaxis()
ax.set(xlabel="NLGS tolerance (tighter to the right)", ylabel="sweeps", title="(c) the cost of a tolerance")
ax.legend(ncol=2)
fig.tight_layout()
T.show(fig)

# %% [markdown]
# ## Exercises (answers in `solutions/02_pile_under_load.ipynb`)
#
# 1. **Remove friction** (`mu = 0`) from the disk on two supports. How many force sets are there now?
#    Predict N1 / W and T1 for every warm start, then run `T.two_supports(4, [], mu=0.0)`.
# 2. **Double the density** of the pile. What happens to each contact force of the zero-start NSCD
#    solution? Run `nscd.probes.pile(3, T.R2, 2 * T.RHO, T.MU)` against `T.RHO`.
# 3. **Warm start.** For the 4-row pile at tolerance 1e-4, which needs fewer sweeps: a step started
#    from zero or from the previous step? By how much? (`T.nlgs_sweeps([4], [1e-4], warm=...)`)
