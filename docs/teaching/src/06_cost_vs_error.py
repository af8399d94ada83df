# %% [markdown]
# # Lesson 6 — cost against error: a small work–precision diagram
#
# Each method has a resolution knob: NSCD's time step dt (the overlap `~ V dt`, the contacts a step can
# miss), MD's stiffness kappa (the overlap `~ 1/kappa` and, through `dt = 0.02 t_c ~ kappa^-1/2`, the
# cost). A work–precision diagram puts every setting at (cost, error): the error of a quantity against a
# reference, paired sample by sample, with its standard error — the noise floor below which no error
# can be seen with these runs.
#
# The runs are lesson 4's sweep. Reference: NSCD at its smallest dt. Cost: the shear stage's wall
# time per unit strain (summary `wall_time_s`; the compression is excluded), measured on this machine
# as it was loaded when the runs ran — compare costs only within one sweep. (`xval bench` makes such
# diagrams for any scene and axes: docs/guide/commands.md.)
#
# **What to look at:** which settings have an error above the noise floor; how the cost of MD grows
# with kappa and that of NSCD with 1/dt; which setting gives a given error for the least cost.

# %% parameters
import os
QUICK = os.environ.get("XVAL_TEACHING_QUICK", "0") == "1"   # 1: the tests' reduced set

# %%
import math, sys, os as _os, pathlib
ROOT = next(p for p in [pathlib.Path.cwd(), *pathlib.Path.cwd().parents] if (p / "pyproject.toml").exists())
sys.path.insert(0, str(ROOT))
import numpy as np
from examples import teaching as T
from compare.verdict import load_tolerances
plt = T.mpl()
DES = T.shear_design(QUICK)
rows = T.sweep_table(T.shear_sweep(QUICK))
TOL = load_tolerances()
strain = DES["strain"]
REF_DT = min(DES["dts"])
REF = T.select(rows, "nscd", nscd__dt=REF_DT)
points = [("nscd", f"NSCD dt {dt:g} s", T.select(rows, "nscd", nscd__dt=dt)) for dt in DES["dts"]]
points += [("lammps", f"MD kappa {k:.0e}", T.select(rows, "lammps", md__stiffness=k)) for k in DES["kappas"]]
QS = ["mu", "phi"]
wp = []
for eng, name, rs in points:
    cost = T.mean_err([r["wall_s"] / strain for r in rs])
    errs = {q: T.paired_error(rs, REF, q) for q in QS}
    wp.append((eng, name, cost, errs))
    print(f"{name:18s} cost {cost[0]:6.2f} s per unit strain; " + "; ".join(
        f"{q} - ref = {errs[q][0]:+.4f} +- {errs[q][1]:.4f}" for q in QS))
print(f"(reference NSCD dt {REF_DT:g} s; load average now {_os.getloadavg()[0]:.1f} on {_os.cpu_count()} cores)")

# %%
fig, ax = plt.subplots(1, len(QS), figsize=(11, 4))
for a, q in zip(ax, QS):
    for eng, name, cost, errs in wp:
        m, e = errs[q]
        if name == f"NSCD dt {REF_DT:g} s":
            continue
        c = T.NSCD_C if eng == "nscd" else T.MD_C
        a.errorbar([cost[0]], [abs(m)], yerr=[[min(e, abs(m) * 0.999) if math.isfinite(e) else 0], [e if math.isfinite(e) else 0]],
                   xerr=[cost[1] if math.isfinite(cost[1]) else 0], fmt="o" if eng == "nscd" else "s", color=c, capsize=3)
        a.annotate(name, (cost[0], abs(m)), fontsize=7, xytext=(5, 4), textcoords="offset points", color=c)
    floor = np.nanmax([errs[q][1] for _e, _n, _c, errs in wp])
    a.axhline(TOL[q].margin(0.0), color="k", ls="--", lw=1, label=f"margin of xval compare ({TOL[q].margin(0.0):g})")
    a.axhspan(1e-9, 2 * floor, color="0.6", alpha=0.2, label="noise floor (2 standard errors)")
    a.set(xscale="log", yscale="log", xlabel="cost: wall s per unit strain (this machine)", ylabel=f"|{q} - reference|",
          title=f"{q}: work against precision")
    a.set_ylim(bottom=max(1e-5, 0.2 * floor))
    a.legend(fontsize=7, loc="best")
fig.tight_layout()
T.show(fig)

# %% [markdown]
# A point inside the grey band has no error these runs can see; a point above the dashed line has
# an error that `xval compare` would call a method difference. The cheapest point below the line and
# the band is the setting to use for this quantity; for another quantity (or a tighter margin) the
# answer can differ.
#
# ## Exercises (answers in `solutions/06_cost_vs_error.ipynb`)
#
# 1. **MD's cost law.** Predict the ratio of MD's number of steps per unit strain between two
#    stiffnesses a factor 10 apart, then read `summary["steps"]` of the runs.
# 2. **NSCD's cost law.** Predict the ratio of NSCD's steps per unit strain between dt and 2 dt.
# 3. **Make your own point**: run one more setting (e.g. `xval run` of the sweep's scene.toml with
#    `--engine lammps --set md.stiffness=3e3`) on the same seeds and place it on the diagram.
