# %% [markdown]
# # Lesson 1 — solutions
#
# Each answer is stated first, then computed by the real engines and checked: `T.check` fails the
# notebook (and its test) when the computed value leaves the stated one by more than the tolerance,
# which is set by the quantity's own resolution (given with each answer).

# %% parameters
import os
QUICK = os.environ.get("XVAL_TEACHING_QUICK", "0") == "1"

# %%
import math, sys, pathlib
ROOT = next(p for p in [pathlib.Path.cwd(), *pathlib.Path.cwd().parents] if (p / "pyproject.toml").exists())
sys.path.insert(0, str(ROOT))
import numpy as np
from examples import teaching as T

# %% [markdown]
# **1. Quadruple kappa.** A linear spring: `t_c = pi / sqrt(k_n / m* - ...)` scales as
# `kappa^-1/2`, so t_c halves (ratio 2). The largest overlap `~ v sqrt(m / k_n)` also halves
# (ratio 2): the damping ratio, hence the shape of the collision, is the same at every kappa.
# The MD step is a fixed fraction of t_c, so the steps per collision do not change (ratio 1).
# Resolution: t_c is counted in steps of `t_c / 50`, so each ratio is good to about 2 steps in 50
# (0.08 on 2, 0.04 on 1); the overlap is sampled once per step (near its maximum the error is
# second order): 0.03.

# %%
ns, (a, b) = T.head_on([1e3, 4e3])
print(T.check("t_c(1e3) / t_c(4e3)", a.contact_time / b.contact_time, 2.0, 0.08))
print(T.check("overlap(1e3) / overlap(4e3)", a.max_overlap / b.max_overlap, 2.0, 0.03))
print(T.check("steps per collision, ratio", (a.contact_time / a.params.dt) / (b.contact_time / b.params.dt), 1.0, 0.04))

# %% [markdown]
# **2. e = 0.1.** NSCD applies Newton's law: e is exact (to the solver's round-off, 1e-9 here).
# MD's e is the calibrated dashpot's output: the target within the phase scatter of a collision
# (about 0.015 at this dt / t_c).

# %%
(r,) = T.restitution_by_pair(0.1, [(0.005, 0.01)], [0.2, 0.7])
print(T.check("NSCD e", r["e_nscd"], 0.1, 1e-9))
print(T.check("MD e (phase mean)", r["e_md"], 0.1, 0.015))

# %% [markdown]
# **3. dt = 0.6 t_c.** Faster: past about half the Verlet limit `2 / pi` the discrete spring-dashpot
# injects energy, and the disk leaves faster than it came (e > 1) — why `xval run` refuses
# `md.dt_fraction > 0.1`.

# %%
(row,) = T.md_dt_probe([0.6], [0.2, 0.7])
print(f"e at 0.6 t_c: {np.mean(row['e']):.3f} (phases {min(row['e']):.3f} ... {max(row['e']):.3f})")
print(T.check_true("MD at 0.6 t_c gains energy", np.mean(row["e"]) > 1.0, "phase-mean e > 1"))

# %%
print(T.answers_summary())
