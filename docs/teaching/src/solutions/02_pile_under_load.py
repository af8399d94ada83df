# %% [markdown]
# # Lesson 2 — solutions

# %% parameters
import os
QUICK = os.environ.get("XVAL_TEACHING_QUICK", "0") == "1"

# %%
import math, sys, pathlib
ROOT = next(p for p in [pathlib.Path.cwd(), *pathlib.Path.cwd().parents] if (p / "pyproject.toml").exists())
sys.path.insert(0, str(ROOT))
import numpy as np
from examples import teaching as T
from nscd import probes as P

# %% [markdown]
# **1. No friction.** Without tangential forces the disk on two supports has 2 unknowns and 2
# equations: one solution, `T1 = T2 = 0` and `N1 = N2 = W / (2 cos a)`, whatever the warm start or the
# sweep order. Tolerance: the NLGS tolerance of the probe (1e-12 relative), so 1e-9 W.

# %%
ns, _ = T.two_supports(4, [], mu=0.0)
W = ns[0]["weight"]
N1 = np.array([r["N"][0] for r in ns])
print(T.check("N1 / W, largest over starts", N1.max() / W, 1 / (2 * math.cos(T.HALF_ANGLE)), 1e-9))
print(T.check("N1 / W, smallest over starts", N1.min() / W, 1 / (2 * math.cos(T.HALF_ANGLE)), 1e-9))
print(T.check("|T1| / W, largest", max(abs(r["T"][0]) for r in ns) / W, 0.0, 1e-9))

# %% [markdown]
# **2. Double the density.** Every force doubles: the problem is linear in the weight (Signorini and
# Coulomb are positively homogeneous), and from the same (zero) start the NLGS iterates are the
# same numbers times two. Tolerance: round-off, 1e-9 of the weight.

# %%
a = P.pile(3, T.R2, T.RHO, T.MU, tol=1e-6)
b = P.pile(3, T.R2, 2 * T.RHO, T.MU, tol=1e-6)
pairs = sorted({T._key(i, j) for r in (a, b) for i, j in zip(r.i, r.j)})
fa, fb = T.per_contact(a, pairs), T.per_contact(b, pairs)
print(T.check("weight ratio", b.weight / a.weight, 2.0, 1e-12))
print(T.check("max |f(2 rho) - 2 f(rho)| / W(2 rho)", np.abs(fb - 2 * fa).max() / b.weight, 0.0, 1e-9))

# %% [markdown]
# **3. Warm start.** The step started from the previous step's impulses needs far fewer sweeps: its
# start is already (almost) the answer. Stated: fewer than a third of the sweeps from zero. (A count:
# the sweeps are deterministic for a given pile, tolerance and start.)

# %%
cold = T.nlgs_sweeps([4], [1e-4], warm="zero", steps=2)[4][0]
warm = T.nlgs_sweeps([4], [1e-4], warm="keep", steps=2)[4][0]
print(f"4 rows, tol 1e-4: {cold} sweeps from zero, {warm} from the previous step")
print(T.check_true("warm start saves sweeps", warm < cold / 3, "warm-start sweeps < 1/3 of the sweeps from zero"))

# %%
print(T.answers_summary())
