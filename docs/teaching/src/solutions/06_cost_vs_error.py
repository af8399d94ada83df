# %% [markdown]
# # Lesson 6 — solutions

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
steps_per_strain = lambda rs: np.mean([r["summary"]["steps"] / r["summary"]["strain"] for r in rs])

# %% [markdown]
# **1. MD.** dt = 0.02 t_c and t_c ~ kappa^-1/2, so the steps per unit strain grow as sqrt(kappa):
# sqrt(10) = 3.16 for a factor 10. (Counts, not times: no load enters.) Tolerance: the strain rate is
# fixed by I_e and the measured pressure, which differ a little between stiffnesses (a few %): 0.1.

# %%
ks = DES["kappas"]
r = steps_per_strain(T.select(rows, "lammps", md__stiffness=ks[1])) / steps_per_strain(T.select(rows, "lammps", md__stiffness=ks[0]))
print(T.check(f"MD steps per strain, kappa {ks[1]:.0e} / {ks[0]:.0e}", r, math.sqrt(ks[1] / ks[0]), 0.1))

# %% [markdown]
# **2. NSCD.** One step advances the strain by gamma_dot dt, so the steps per unit strain are
# 1 / (gamma_dot dt): half the step, twice the steps (a ratio of 2). Checked two ways: steps per strain
# times gamma_dot dt is 1 (gamma_dot: the run's nominal rate, set from the gap at the start of the
# shear; the gap breathes by a few % as the layer dilates: tolerance 0.05), and, where the sweep has
# two dt, the ratio is 2 (tolerance as in 1: 0.1).

# %%
dts = DES["dts"]
ns = T.select(rows, "nscd", nscd__dt=dts[0])
x = np.mean([r["summary"]["steps"] / r["summary"]["strain"] * r["summary"]["gamma_dot_nominal"] * dts[0] for r in ns])
print(T.check(f"NSCD steps per strain x gamma_dot dt (dt {dts[0]:g} s)", x, 1.0, 0.05))
if len(dts) >= 2:
    a = steps_per_strain(T.select(rows, "nscd", nscd__dt=dts[0]))
    b = steps_per_strain(T.select(rows, "nscd", nscd__dt=dts[1]))
    print(T.check(f"NSCD steps per strain, dt {dts[0]:g} / {dts[1]:g}", a / b, dts[1] / dts[0], 0.1))
else:
    print("quick set: one NSCD dt, no ratio to compare")

# **3.** Your own point: run it as the exercise says and add `(cost, paired error)` to the lesson's
# diagram with `T.paired_error`. (No stated number: it is a measurement.)

# %%
print(T.answers_summary())
