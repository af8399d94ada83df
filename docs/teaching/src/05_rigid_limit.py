# %% [markdown]
# # Lesson 5 — the rigid limit: MD as kappa grows, extrapolated, against NSCD
#
# MD approaches rigid grains as `kappa = k_n / Sigma -> infinity`. A quantity measured at a few
# stiffnesses can be extrapolated to the limit: its leading correction is `~ 1/kappa` (the static
# overlap) or `~ 1/sqrt(kappa)` (the collisional one, `delta ~ V sqrt(m / k_n)`). `xval compare` fits
# both forms (weighted least squares on the replica means and their errors), keeps the better one,
# and judges NSCD against the extrapolated limit with the quantity's margin.
#
# The runs are lesson 4's sweep (MD at every kappa, the same samples as NSCD).
#
# **What to look at:** how far each quantity moves between kappa values compared with its error
# bars; whether the two forms give the same limit; where NSCD sits against the limit's error.

# %% parameters
import os
QUICK = os.environ.get("XVAL_TEACHING_QUICK", "0") == "1"   # 1: the tests' reduced set

# %%
import math, sys, pathlib
ROOT = next(p for p in [pathlib.Path.cwd(), *pathlib.Path.cwd().parents] if (p / "pyproject.toml").exists())
sys.path.insert(0, str(ROOT))
import numpy as np
from examples import teaching as T
from compare.verdict import best_extrapolation, load_tolerances
plt = T.mpl()
DES = T.shear_design(QUICK)
rows = T.sweep_table(T.shear_sweep(QUICK))
DT = max(DES["dts"]) if QUICK else 1e-4
NS = T.select(rows, "nscd", nscd__dt=DT)
KAPPAS = DES["kappas"]
MD = {k: T.select(rows, "lammps", md__stiffness=k) for k in KAPPAS}
TOL = load_tolerances()
QS = ["mu", "phi", "z_window"]

# %%
lim = {}
for q in QS:
    val = [T.mean_err([r["summary"][q] for r in MD[k]]) for k in KAPPAS]
    best, fits = best_extrapolation(KAPPAS, [v[0] for v in val], [v[1] for v in val])
    ns = T.mean_err([r["summary"][q] for r in NS])
    lim[q] = (val, best, fits, ns)
    print(f"{q}: " + ", ".join(f"kappa {k:.0e}: {m:.4f} +- {e:.4f}" for k, (m, e) in zip(KAPPAS, val)))
    for f, r in fits.items():
        print(f"    limit with {f:14s}: {r.limit.value:.4f} +- {r.limit.err:.4f} (chi2 {r.chi2:.2g} on {r.dof} dof)")
    print(f"    NSCD (dt {DT:g} s): {ns[0]:.4f} +- {ns[1]:.4f}; margin +-{TOL[q].margin(ns[0]):g}; "
          f"limit - NSCD = {best.limit.value - ns[0]:+.4f} +- {math.hypot(best.limit.err, ns[1]):.4f}")

# %%
fig, ax = plt.subplots(1, len(QS), figsize=(12, 3.7))
x = 1 / np.array(KAPPAS)
xx = np.linspace(0, x.max(), 50)
for a, q in zip(ax, QS):
    val, best, fits, ns = lim[q]
    a.errorbar(x, [v[0] for v in val], yerr=[v[1] for v in val], fmt="o", color=T.MD_C, capsize=3, label="MD (replica mean +- se)")
    for f, ls in (("1/kappa", "-"), ("1/sqrt(kappa)", "--")):
        r = fits[f]
        if math.isfinite(r.limit.value):
            xs = xx if f == "1/kappa" else np.sqrt(xx)
            a.plot(xx, r.limit.value + r.slope * xs, ls, color=T.MD_C, lw=1, label=f"fit a + b {f}")
            a.errorbar([0], [r.limit.value], yerr=[r.limit.err], fmt="D" if f == "1/kappa" else "v", color=T.MD_C,
                       mfc="none", capsize=3)
    a.axhspan(ns[0] - ns[1], ns[0] + ns[1], color=T.NSCD_C, alpha=0.3, label="NSCD +- se")
    m = TOL[q].margin(ns[0])
    a.axhspan(ns[0] - m, ns[0] + m, color=T.NSCD_C, alpha=0.08, label="NSCD +- margin")
    a.set(xscale="symlog", xlabel="1 / kappa (0: the rigid limit; symlog)", title=q)
    a.set_xscale("symlog", linthresh=x.min())
ax[0].legend(fontsize=6)
fig.suptitle("MD against 1/kappa, extrapolated to rigid grains, against NSCD", fontsize=9)
fig.tight_layout()
T.show(fig)

# %% [markdown]
# ## The verdict of the limit (`xval compare` on NSCD and every MD stiffness)

# %%
rep = T.verdict([r["dir"] for r in NS] + [r["dir"] for k in KAPPAS for r in MD[k]],
                T.runs_dir() / ("verdicts_quick" if QUICK else "verdicts_full") / "rigid")
for r in rep["rigid_limit"]:
    if r["quantity"] in QS:
        v = r["verdict"] or {}
        print(f"{r['quantity']:9s} best form {r['best_form']:14s} limit vs NSCD: {v.get('status', 'no verdict')} "
              f"({v.get('reason', '')}) — {r['note']}")

# %% [markdown]
# The extrapolation is only as good as its points: a stiffness far from rigid (kappa 100 here) may lie
# outside the range where the leading correction dominates, and two forms that fit equally well but
# give different limits say the data cannot choose.
#
# ## Exercises (answers in `solutions/05_rigid_limit.ipynb`)
#
# 1. **Which quantity moves most with kappa?** Measured in its own margin, predict whether the
#    coordination z_window or mu changes more from the softest to the stiffest MD.
# 2. **Drop the softest point.** Refit with the stiffer kappas only. Does the limit's error grow or
#    shrink, and why?
