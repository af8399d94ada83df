# %% [markdown]
# # Lesson 4 — dense shear with both methods: mu, phi, z, the profiles, and the verdict
#
# The same sheared samples (one scene, one seed per replica: identical initial disks, the same
# `sample_hash` in both engines) run by `xval sweep` with the NSCD engine and with LAMMPS. The scene is
# like for like: one restitution e = 0.1 in both, NSCD applying it to every impact (activation
# "closed"). MD runs at several stiffnesses kappa; lesson 5 uses them for the rigid limit, lesson 6 for
# cost against error (the three lessons share these runs: the sweep is resumable, the second lesson
# reuses what the first ran).
#
# **What to look at:** (a) each quantity's replica means with their errors, against the margin that
# `xval compare` allows; (b) the profiles across the gap with their error bands; (c) the verdict of
# `xval compare` on the like-for-like pair, and on a pair whose stiffness is deliberately off
# (MD at kappa 100, overlaps of about 1 % of d).

# %% parameters
import os
QUICK = os.environ.get("XVAL_TEACHING_QUICK", "0") == "1"   # 1: the tests' reduced set

# %%
import math, sys, pathlib
ROOT = next(p for p in [pathlib.Path.cwd(), *pathlib.Path.cwd().parents] if (p / "pyproject.toml").exists())
sys.path.insert(0, str(ROOT))
import numpy as np
from examples import teaching as T
from compare.verdict import load_tolerances
plt = T.mpl()
DES = T.shear_design(QUICK)
sweep = T.shear_sweep(QUICK)          # minutes the first time; reused afterwards
rows = T.sweep_table(sweep)
NS = T.select(rows, "nscd", nscd__dt=max(DES["dts"]) if QUICK else 1e-4)
LIKE = T.select(rows, "lammps", md__stiffness=DES["like_kappa"])
UNLIKE = T.select(rows, "lammps", md__stiffness=DES["unlike_kappa"])
TOL = load_tolerances()
print(f"{DES['n']} disks, I_e = 0.05, strain {DES['strain']} (averages from {DES['steady']}), {DES['replicas']} replicas")
print(f"runs: NSCD dt = {NS[0]['settings'].get('nscd.dt')} s; MD kappa = {DES['like_kappa']:.0e} (like for like) "
      f"and {DES['unlike_kappa']:.0e} (stiffness off)")
same = all(a["summary"]["sample_hash"] == b["summary"]["sample_hash"]
           for a in NS for b in LIKE + UNLIKE if a["seed"] == b["seed"])
print(f"the same sample in every engine, replica by replica: {same}")

# %% [markdown]
# ## 1. mu, phi and z: replica means against the margin

# %%
QS = [("mu", "mu = -sigma_xy / sigma_yy"), ("phi", "phi (central band)"), ("z_window", "z_window (measured alike)")]
groups = [("NSCD", NS, T.NSCD_C), (f"MD kappa {DES['like_kappa']:.0e}", LIKE, T.MD_C),
          (f"MD kappa {DES['unlike_kappa']:.0e}", UNLIKE, "#ff7f0e")]
stats = {}
for q, _ in QS:
    for name, rs, _c in groups:
        stats[(q, name)] = T.mean_err([r["summary"].get(q) for r in rs])
        m, e = stats[(q, name)]
        print(f"{q:9s} {name:14s} {m:.4f} +- {e:.4f} (standard error over {len(rs)} replicas)")

# %%
fig, ax = plt.subplots(1, 3, figsize=(12, 3.6))
for a, (q, lab) in zip(ax, QS):
    m0 = stats[(q, "NSCD")][0]
    marg = TOL[q].margin(m0)
    a.axhspan(m0 - marg, m0 + marg, color=T.NSCD_C, alpha=0.12, label=f"NSCD mean +- margin ({marg:g})")
    for k, (name, rs, c) in enumerate(groups):
        m, e = stats[(q, name)]
        xs = np.full(len(rs), k) + np.linspace(-0.15, 0.15, len(rs))
        a.plot(xs, [r["summary"].get(q) for r in rs], ".", color=c, alpha=0.5)
        a.errorbar([k + 0.3], [m], yerr=[e], fmt="o", color=c, capsize=4)
    a.set_xticks(range(len(groups)), ["NSCD", "MD like", "MD soft"])
    a.set(title=lab, ylabel=q)
ax[0].legend(loc="lower left", fontsize=7)
fig.suptitle("(a) dots: replicas; bars: mean +- standard error; band: the margin of xval compare", fontsize=9)
fig.tight_layout()
T.show(fig)

# %% [markdown]
# ## 2. Profiles across the gap (mean over replicas, band: +- standard error)

# %%
grid = np.linspace(-3.5, 3.5, 29)
bands = {name: T.profile_band([r["dir"] for r in rs], grid) for name, rs, _c in groups}
fig, ax = plt.subplots(1, 4, figsize=(13, 3.8), sharey=True)
for k, (key, lab) in enumerate([("v_x", "v_x / v_wall"), ("mu", "mu"), ("phi", "phi"), ("z", "z")]):
    for name, _rs, c in groups:
        m, se = bands[name][key]
        ax[k].plot(m, grid, color=c, label=name)
        ax[k].fill_betweenx(grid, m - se, m + se, color=c, alpha=0.25)
    ax[k].set(xlabel=lab)
    ax[k].locator_params(axis="x", nbins=4)
ax[0].set_ylabel("(y - centre) / d")
ax[0].legend(fontsize=7)
fig.suptitle("(b) steady profiles (compare.analysis), band: +- standard error over replicas", fontsize=9)
fig.tight_layout()
T.show(fig)

# %% [markdown]
# ## 3. The verdict
#
# `xval compare` pairs the runs sample by sample and, per quantity, asks whether the 90 % confidence
# interval of the paired difference lies inside the margin (**pass**), outside it (**fail**), or
# straddles it (**inconclusive**: too short or too few runs to tell). The overall verdict passes only
# when every judged quantity passes.

# %%
out = T.runs_dir() / ("verdicts_quick" if QUICK else "verdicts_full")
rep_like = T.verdict([r["dir"] for r in NS + LIKE], out / "like")
rep_soft = T.verdict([r["dir"] for r in NS + UNLIKE], out / "soft")
for name, rep in (("like for like", rep_like), ("stiffness off", rep_soft)):
    print(f"{name}: overall {rep['verdict']}")
    for r in rep["table"]:
        if r["in_verdict"] and r.get("worst"):
            w = r["worst"]
            print(f"  {r['quantity']:20s} {r['status']:12s} NSCD - MD = {w['diff']:+.4f}, CI90 "
                  f"[{w['ci'][0]:+.4f}, {w['ci'][1]:+.4f}], margin +-{w['margin']:.3g}")

# %%
fig, ax = plt.subplots(1, 2, figsize=(12, 3.8), sharey=True)
LIM = 5.0   # x range in margins; intervals beyond are clipped, their value written
for a, (name, rep) in zip(ax, (("like for like", rep_like), ("stiffness off (MD kappa 100)", rep_soft))):
    rr = [r for r in rep["table"] if r["in_verdict"] and r.get("worst") and r["worst"].get("ci")]
    for k, r in enumerate(rr):
        w = r["worst"]
        c = {"pass": "tab:green", "fail": "tab:red"}.get(r["status"], "0.5")
        lo, hi, d = (np.clip(v / w["margin"], -LIM, LIM) for v in (w["ci"][0], w["ci"][1], w["diff"]))
        a.plot([lo, hi], [k, k], "-", color=c, lw=5, alpha=0.7)
        a.plot([d], [k], "o", color="k", ms=4)
        txt = r["status"] + ("" if abs(w["diff"] / w["margin"]) <= LIM else f" ({w['diff'] / w['margin']:+.0f} margins)")
        a.annotate(txt, (hi + 0.15 if hi < LIM - 1.5 else lo - 0.15, k), va="center", ha="left" if hi < LIM - 1.5 else "right",
                   fontsize=7, color=c)
    a.axvspan(-1, 1, color="tab:green", alpha=0.1)
    a.set_yticks(range(len(rr)), [r["quantity"] for r in rr])
    a.set(xlabel="paired difference / margin (bar: CI90; green band: the margin)", xlim=(-LIM, LIM),
          title=f"{name}: {rep['verdict']}")
fig.suptitle("(c) what decides it: the interval against the margin (green band)", fontsize=9)
fig.tight_layout()
T.show(fig)

# %% [markdown]
# What decides a verdict is the interval against the margin, not the mean difference alone: the
# like-for-like pair's intervals lie inside the band where the runs are long enough and straddle
# it where they are not — then the overall verdict stays inconclusive, and the report's "next step"
# says how much longer or how many more samples would decide (`xval decide` does it within a budget).
# The soft-contact pair's intervals on phi and the coordination lie outside it — MD at kappa 100
# packs denser, its contacts overlap — and one fail is enough for the overall verdict.
#
# ## Exercises (answers in `solutions/04_dense_shear.ipynb`)
#
# 1. **Sign of the soft-contact error.** Before reading the table: is phi of MD at kappa 100 larger or
#    smaller than NSCD's? And z_window?
# 2. **How much do soft contacts overlap?** The contact force scales as `Sigma d` and `k_n = kappa Sigma`:
#    predict MD's mean overlap / d at kappa 100 (`summary["mean_overlap"]`, in units of d).
# 3. **Both answers.** Which verdict can the like-for-like pair *not* get on any quantity, and which
#    quantities must the stiffness-off pair fail?
