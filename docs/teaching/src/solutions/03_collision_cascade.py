# %% [markdown]
# # Lesson 3 — solutions

# %% parameters
import os
QUICK = os.environ.get("XVAL_TEACHING_QUICK", "0") == "1"

# %%
import math, sys, pathlib
ROOT = next(p for p in [pathlib.Path.cwd(), *pathlib.Path.cwd().parents] if (p / "pyproject.toml").exists())
sys.path.insert(0, str(ROOT))
import numpy as np
from examples import teaching as T
V = T.SPEED

# %% [markdown]
# **1. Stiffer springs, touching chain.** The same velocities: linear springs and a dashpot
# calibrated to the same e make the touching chain's dynamics the same in units of t_c, and
# the step is the same fraction of t_c, so the discrete runs are the same up to round-off.
# Stated: a difference below 1e-6 V (round-off of a run of ~1e4 steps).

# %%
a, b = T.md_chain(4, 0.0, 1e5), T.md_chain(4, 0.0, 1e3)
print(T.check("max |v(1e5) - v(1e3)| / V", np.abs(a["v"] - b["v"]).max() / V, 0.0, 1e-6))

# %% [markdown]
# **2. Five disks.** With the striker's velocity v0 and the four others' common velocity v:
# momentum `V = v0 + 4 v` and Newton `v - v0 = e V` give `v0 = V (1 - 4 e) / 5`, i.e. -0.52 V for
# e = 0.9: the striker rebounds. Tolerance: the NLGS tolerance (1e-12 relative), 1e-9 V.

# %%
r = T.nscd_chain(5, 0.0, 1e-4)
print(T.check("striker after / V", r["v"][0] / V, (1 - 4 * 0.9) / 5, 1e-9))
print(T.check("others after / V", r["v"][1:].mean() / V, (1 + 0.9) / 5, 1e-9))

# %% [markdown]
# **3. The cost of rigidity.** t_c ~ kappa^-1/2 and dt = 0.02 t_c: a factor 100 in kappa is a factor 10
# in the steps that close the gaps. The run also ends with 20 t_c for the last contact to open, and
# that part is always 20 / 0.02 = 1000 steps, so the total grows a little less than 10x.
# Stated: the gap-closing steps grow 10x, to one step in thousands (they are rounded up): 0.01.

# %%
from md_reference.mapping import soft_contact_parameters
tail = 20 / soft_contact_parameters(T.md_scene(1e3, 0.9, 0.0)).dt_fraction
s3, s5 = T.md_chain(4, 1e-3, 1e3)["steps"], T.md_chain(4, 1e-3, 1e5)["steps"]
print(f"steps: {s3} at kappa 1e3, {s5} at 1e5 (of which {tail:.0f} each for the last 20 t_c)")
print(T.check("gap-closing steps, kappa 1e5 / 1e3", (s5 - tail) / (s3 - tail), 10.0, 0.01))

# %%
print(T.answers_summary())
