# %% [markdown]
# # Lesson 4 — solutions
#
# These reuse the runs of the lesson (the same resumable sweep: run the lesson first, or this
# notebook runs them).

# %% parameters
import os
QUICK = os.environ.get("XVAL_TEACHING_QUICK", "0") == "1"

# %%
import math, sys, pathlib
ROOT = next(p for p in [pathlib.Path.cwd(), *pathlib.Path.cwd().parents] if (p / "pyproject.toml").exists())
sys.path.insert(0, str(ROOT))
import numpy as np
from examples import teaching as T
DES = T.shear_design(QUICK)
rows = T.sweep_table(T.shear_sweep(QUICK))
NS = T.select(rows, "nscd", nscd__dt=max(DES["dts"]) if QUICK else 1e-4)
LIKE = T.select(rows, "lammps", md__stiffness=DES["like_kappa"])
SOFT = T.select(rows, "lammps", md__stiffness=DES["unlike_kappa"])
by_seed = lambda rs: {r["seed"]: r["summary"] for r in rs}

# %% [markdown]
# **1. Sign.** Soft contacts overlap, so MD at kappa 100 packs *denser* (phi larger) and its disks touch
# more neighbours (z_window larger): NSCD - MD < 0 for both. Stated with its noise: the mean paired
# difference is below zero by more than 3 of its standard errors — checked where the runs resolve it
# (|difference| > 3 standard errors; the quick set's short runs resolve z_window, not always phi).

# %%
a, b = by_seed(NS), by_seed(SOFT)
for q in ("phi", "z_window"):
    d = np.array([a[k][q] - b[k][q] for k in a if k in b])
    m, se = d.mean(), d.std(ddof=1) / math.sqrt(len(d))
    print(f"{q}: NSCD - MD(kappa 100) = {m:+.4f} +- {se:.4f} over {len(d)} samples")
    if abs(m) > 3 * se or q == "z_window":
        print(T.check_true(f"{q} denser in soft MD", m + 3 * se < 0, "mean paired difference + 3 standard errors < 0"))
    else:
        print(f"  {q}: not resolved by these runs (|difference| < 3 standard errors): no answer to check")

# %% [markdown]
# **2. Overlap.** `delta ~ f_n / k_n ~ Sigma d / (kappa Sigma)`, so `delta / d ~ 1 / kappa` = 0.01 at
# kappa 100. An order-of-magnitude estimate (the collisions add overlap, the force on a contact is not
# exactly `Sigma d`): stated as `log10(kappa delta / d) = 0 +- 0.3` (within a factor 2).

# %%
ov = np.mean([r["summary"]["mean_overlap"] for r in SOFT])
print(f"mean overlap / d at kappa 100: {ov:.4f}")
print(T.check("log10(kappa * mean overlap / d)", math.log10(DES["unlike_kappa"] * ov), 0.0, 0.3))

# %% [markdown]
# **3. Both answers.** Like for like, no quantity can *fail*: a fail means the 90 % interval lies
# outside the margin, and the margins are set above the known modelling effects of like-for-like
# settings (compare/data/tolerances.toml). The stiffness-off pair must fail: kappa 100 moves phi and
# the coordination z_window by many times their margins, and at least one of them is decided even on
# the quick set's short runs (on the full set both are).

# %%
out = T.runs_dir() / ("verdicts_quick" if QUICK else "verdicts_full")
like = T.verdict([r["dir"] for r in NS + LIKE], out / "like_sol")
soft = T.verdict([r["dir"] for r in NS + SOFT], out / "soft_sol")
st_like = {r["quantity"]: r["status"] for r in like["table"] if r["in_verdict"]}
st_soft = {r["quantity"]: r["status"] for r in soft["table"] if r["in_verdict"]}
print("like for like:", st_like)
print("stiffness off:", st_soft)
print(T.check_true("no fail like for like", "fail" not in st_like.values(), "no judged quantity fails"))
print(T.check_true("soft MD fails", "fail" in (st_soft.get("phi"), st_soft.get("z_window")), "phi or z_window: fail"))
print(T.check_true("soft MD's overall verdict", soft["verdict"] == "fail", "overall: fail"))

# %%
print(T.answers_summary())
