# %% [markdown]
# # Lesson 5 — solutions

# %% parameters
import os
QUICK = os.environ.get("XVAL_TEACHING_QUICK", "0") == "1"

# %%
import math, sys, pathlib
ROOT = next(p for p in [pathlib.Path.cwd(), *pathlib.Path.cwd().parents] if (p / "pyproject.toml").exists())
sys.path.insert(0, str(ROOT))
import numpy as np
from examples import teaching as T
from compare.verdict import extrapolate, load_tolerances
DES = T.shear_design(QUICK)
rows = T.sweep_table(T.shear_sweep(QUICK))
KAPPAS = DES["kappas"]
MD = {k: T.select(rows, "lammps", md__stiffness=k) for k in KAPPAS}
TOL = load_tolerances()
val = {q: [T.mean_err([r["summary"][q] for r in MD[k]]) for k in KAPPAS] for q in ("mu", "phi")}

# %% [markdown]
# **1. z_window.** Soft contacts overlap: a disk touches more neighbours at kappa 100, so the
# coordination moves by many of its margins (0.05), mu by about one of its (0.02) or less. Stated: the
# change of z_window in margins exceeds that of mu, and it is resolved: more than 2 standard errors of
# the paired (same sample) difference.

# %%
soft, stiff = MD[KAPPAS[0]], MD[KAPPAS[-1]]
chg = {}
for q in ("mu", "z_window"):
    m, se = T.paired_error(soft, stiff, q)
    chg[q] = (abs(m) / TOL[q].margin(0.0), abs(m) / se)
    print(f"{q}: softest -> stiffest moves by {chg[q][0]:.2f} margins ({chg[q][1]:.1f} paired standard errors)")
print(T.check_true("z_window moves more than mu, in margins", chg["z_window"][0] > chg["mu"][0],
                   "z_window's change / margin > mu's"))
print(T.check_true("z_window's change is resolved", chg["z_window"][1] > 2, "z_window's change > 2 standard errors"))

# **2. Fewer points.** The error of the limit grows: the fit loses its lever arm and (with only two
# points left) its residual degrees of freedom. Stated: the limit's error with the stiffer points only
# is larger than with all. (With two points in the quick set the refit has one point: no limit, shown
# as nan; the statement is then that the refit cannot be made.)

# %%
q = "phi"
m = [v[0] for v in val[q]]; e = [v[1] for v in val[q]]
all_ = extrapolate(KAPPAS, m, e, "1/kappa")
part = extrapolate(KAPPAS[1:], m[1:], e[1:], "1/kappa")
print(f"phi limit, all kappas: {all_.limit.value:.4f} +- {all_.limit.err:.4f}; without the softest: "
      f"{part.limit.value:.4f} +- {part.limit.err:.4f}")
ok = (not math.isfinite(part.limit.err)) or part.limit.err > all_.limit.err
print(T.check_true("fewer points, larger error", ok, "error without the softest point > error with all (or no fit)"))

# %%
print(T.answers_summary())
