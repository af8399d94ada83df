"""Helpers of the teaching notebooks (docs/teaching/*.ipynb): the real engines on small scenes.

Every function here runs the project's engines — the NSCD kernels (``nscd.solver``,
``nscd.probes``) and the PyPI LAMMPS with the project's MD mapping
(``md_reference.probes``, ``md_reference.mapping``) — or the project's commands
(``xval sweep``, ``xval compare`` through ``xval.cli.main``). Nothing is mocked.

Lessons:
1. a single contact: :func:`head_on`, :func:`restitution_by_pair`, :func:`md_dt_probe`,
   :func:`nscd_dt_probe`;
2. a pile under its weight: :func:`two_supports`, :func:`pile_sets`, :func:`nlgs_sweeps`;
3. a collision cascade: :func:`nscd_chain`, :func:`md_chain`;
4.–6. dense shear: :func:`shear_sweep` (one resumable ``xval sweep`` shared by lessons 4, 5, 6),
   :func:`verdict` (``xval compare``), :func:`sweep_table`.

``QUICK`` sizes: :func:`quick` reads ``XVAL_TEACHING_QUICK`` (1: the test's reduced sets).
Answers of the exercises are checked with :func:`check` (the solution notebooks).
"""
from __future__ import annotations

import json
import math
import os
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

#: the engines' colours (compare.report's)
NSCD_C, MD_C = "#1f77b4", "#d62728"
RHO, G, MU = 2900.0, 9.81, 0.29


def quick() -> bool:
    """True when XVAL_TEACHING_QUICK is set to 1 (the tests' reduced parameter sets)."""
    return os.environ.get("XVAL_TEACHING_QUICK", "0").strip() not in ("", "0", "false", "no")


def runs_dir() -> Path:
    """Where lessons 4-6 keep their runs: XVAL_TEACHING_RUNS, else examples/out/runs (ignored by git)."""
    d = Path(os.environ.get("XVAL_TEACHING_RUNS") or ROOT / "examples" / "out" / "runs")
    d.mkdir(parents=True, exist_ok=True)
    return d


def mpl():
    """matplotlib.pyplot with readable defaults (inline in a notebook, Agg elsewhere)."""
    import matplotlib
    if "ipykernel" not in sys.modules:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    plt.rcParams.update({"figure.dpi": 90, "font.size": 9, "axes.grid": True, "grid.alpha": 0.3,
                         "legend.fontsize": 8})
    return plt


def show(fig):
    """Display a figure in the notebook and close it (independent of the pyplot backend, which
    ``xval compare`` / ``xval sweep`` set to Agg when they draw their own figures)."""
    import matplotlib.pyplot as plt
    if "ipykernel" in sys.modules:
        from IPython.display import display
        display(fig)
    plt.close(fig)


# --------------------------------------------------------------------------- answers
_ANSWERS: list[dict] = []


def check(label: str, value: float, stated: float, tol: float) -> str:
    """Assert |value - stated| <= tol (an exercise's stated answer); record and describe it."""
    value, stated, tol = float(value), float(stated), float(tol)
    ok = math.isfinite(value) and abs(value - stated) <= tol
    _ANSWERS.append({"label": label, "value": value, "stated": stated, "tol": tol, "ok": ok})
    line = f"{label}: computed {value:.4g}, stated {stated:.4g} +- {tol:.2g} -> {'OK' if ok else 'WRONG'}"
    if not ok:
        raise AssertionError(line)
    return line


def check_true(label: str, cond: bool, what: str) -> str:
    """Assert a stated qualitative answer (a sign, an order); record and describe it."""
    _ANSWERS.append({"label": label, "value": bool(cond), "stated": what, "tol": None, "ok": bool(cond)})
    line = f"{label}: {what} -> {'OK' if cond else 'WRONG'}"
    if not cond:
        raise AssertionError(line)
    return line


def answers_summary() -> str:
    """The last line of a solutions notebook (the tests read it)."""
    n_ok = sum(a["ok"] for a in _ANSWERS)
    return f"answers checked: {n_ok} of {len(_ANSWERS)}"


# --------------------------------------------------------------------------- lesson 1
R_DISK, R_SUP = 0.0075, 0.01   # a d = 15 mm disk on a d_max support
SPEED = 0.1                    # approach speed [m/s]


def md_scene(kappa: float, e: float, mu: float = MU, *extra: str):
    """The probes' scene (the embedded default's material, the MD mapping) at kappa and e."""
    from md_reference import probes as M
    return M.probe_scene(f"md.stiffness={float(kappa)!r}", f"md.restitution={float(e)!r}",
                         f"particles.friction={float(mu)!r}", *extra)


def head_on(kappas, e=0.5, dt_nscd=1e-5, r=R_DISK, speed=SPEED):
    """A disk falls on a fixed support under gravity: NSCD once, LAMMPS at each kappa.

    Returns (nscd CollisionResult, [MDCollision per kappa])."""
    from md_reference import probes as M
    from nscd import probes as P
    ns = P.collision(r, R_SUP, RHO, speed, e=e, mu=MU, support=True, gravity=G, dt=dt_nscd)
    md = [M.collision(md_scene(k, e), r, R_SUP, speed, support=True, gravity=G) for k in kappas]
    return ns, md


def restitution_by_pair(e, pairs, phases, kappa=1e4):
    """MD's measured e per size pair (mean and spread over touch phases) and NSCD's, for a target e."""
    from md_reference import probes as M
    from nscd import probes as P
    sc = md_scene(kappa, e, 0.0)
    rows = []
    for r1, r2 in pairs:
        es = [M.collision(sc, r1, r2, SPEED, phase=ph).restitution for ph in phases]
        ns = P.collision(r1, r2, RHO, SPEED, e=e)
        rows.append({"pair": (r1, r2), "e_md": float(np.mean(es)), "e_md_lo": float(np.min(es)),
                     "e_md_hi": float(np.max(es)), "e_nscd": float((ns.v1 - ns.v2) @ ns.n_impact / SPEED)})
    return rows


def md_dt_probe(fractions, phases, kappa=1e4, e=0.5, r=0.005):
    """LAMMPS: e measured at dt = f t_c (the dashpot calibrated at the scene's dt), per phase."""
    from md_reference import probes as M
    sc = md_scene(kappa, e, 0.0)
    return [{"f": f, "e": [M.collision(sc, r, r, SPEED, dt_over_tc=f, phase=ph).restitution for ph in phases]}
            for f in fractions]


def nscd_dt_probe(dts, phases, e=0.5, r=0.005):
    """NSCD: two disks at dt; the error of the outcome against Newton's closed form, the overlap / (V dt)."""
    from nscd import probes as P
    rows = []
    for dt in dts:
        res = [P.collision(r, r, RHO, SPEED, e=e, dt=dt, phase=ph) for ph in phases]
        rows.append({"dt": dt, "v_error": float(max(np.abs(x.v1 - x.exact["v1"]).max() for x in res) / SPEED),
                     "overlap_over_vdt": [x.max_overlap / (SPEED * dt) for x in res]})
    return rows


def first_touch_window(c, pad=3):
    """Slice of an MDCollision's samples around its contact."""
    on = np.nonzero(np.any(c.force != 0, axis=1))[0]
    return slice(max(on[0] - pad, 0), on[-1] + pad + 1)


# --------------------------------------------------------------------------- lesson 2
R2 = 0.0075
HALF_ANGLE = 0.5  # [rad] each support's normal from the vertical


def admissible_segment(W, a=HALF_ANGLE, mu=MU):
    """The disk on two symmetric supports: (T_min, T_max) of the left support's tangential force
    and N(T) = W / (2 cos a) + T tan a (balance of forces and torque, Coulomb cones)."""
    c, t = math.cos(a), math.tan(a)
    hi = mu * W / (2 * c * (1 - mu * t)) if mu * t < 1 else math.inf
    lo = -mu * W / (2 * c * (1 + mu * t))
    return lo, hi, (lambda T: W / (2 * c) + T * t)


def two_supports(n_starts, md_settings, mu=MU, orders=(0, 1, 2), settle_tc=3000.0):
    """NSCD from several warm starts and sweep orders; LAMMPS settled at (kappa, k_t/k_n) settings."""
    from md_reference import probes as M
    from nscd import probes as P
    ns = []
    for order in orders:
        for k in range(n_starts):
            ws = "zero" if k == 0 else "random"
            r = P.disk_on_two_supports(R2, R2, HALF_ANGLE, RHO, mu, warm_start=ws, seed=100 * order + k,
                                       sweep_order=order)
            ns.append({"order": order, "warm_start": ws, "N": r.normal, "T": r.tangential,
                       "support_force": r.support_force, "weight": r.weight, "max_speed": r.max_speed})
    x, sup = P.two_supports_geometry(R2, R2, HALF_ANGLE)
    md = []
    for kappa, ratio in md_settings:
        sc = M.probe_scene(f"md.stiffness={kappa!r}", f"md.tangential_stiffness_ratio={ratio!r}",
                           f"particles.friction={mu!r}", f"walls.friction={mu!r}")
        r = M.resting(sc, [x], [R2], sup, R2, settle_tc=settle_tc)
        md.append({"kappa": kappa, "kt_ratio": ratio, "N": r.normal, "T": r.tangential,
                   "support_force": r.support_force, "weight": r.weight, "max_speed": r.max_speed})
    return ns, md


def _key(i, j):
    return (int(min(i, j)), int(max(i, j)))


def pile_sets(rows, n_starts, md_kappas, mu=MU, tol=1e-6, settle_tc=3000.0):
    """The hexagonal pile at rest: NSCD from n_starts warm starts, LAMMPS at each kappa.

    Returns (nscd results, md results, geometry (x, radii, supports), sorted contact pairs)."""
    from md_reference import probes as M
    from nscd import probes as P
    ns = [P.pile(rows, R2, RHO, mu, warm_start="zero" if k == 0 else "random", seed=k, tol=tol)
          for k in range(n_starts)]
    geom = P.pile_geometry(rows, R2)
    md = []
    for kappa in md_kappas:
        sc = M.probe_scene(f"md.stiffness={kappa!r}", f"particles.friction={mu!r}", f"walls.friction={mu!r}")
        md.append(M.resting(sc, geom[0], geom[1], geom[2], R2, settle_tc=settle_tc))
    pairs = sorted({_key(i, j) for r in ns + md for i, j in zip(r.i, r.j)})
    return ns, md, geom, pairs


def per_contact(r, pairs):
    """A resting result's normal force on each of ``pairs`` (0 where it carries none)."""
    d = {_key(i, j): f for i, j, f in zip(r.i, r.j, r.normal)}
    return np.array([d.get(p, 0.0) for p in pairs])


def nlgs_sweeps(rows_list, tols, warm="zero", mu=MU, steps=1):
    """NLGS sweeps to reach each tolerance for piles of each number of rows (the engine's count)."""
    from nscd import probes as P
    out = {}
    for rows in rows_list:
        out[rows] = [P.pile(rows, R2, RHO, mu, warm_start=warm, tol=t, iter_max=200000, steps=steps).sweeps
                     for t in tols]
    return out


def draw_pile(ax, geom, r, title, colour):
    """Disks of a pile with its normal forces as line widths."""
    from matplotlib.patches import Circle
    x, rad, sup = geom
    for (cx, cy), rr in zip(x, rad):
        ax.add_patch(Circle((cx, cy), rr, fc="0.93", ec="0.5", lw=0.6))
    for cx, cy in sup:
        ax.add_patch(Circle((cx, cy), R2, fc="0.75", ec="0.4", lw=0.6))
    allp = np.vstack([x, sup])
    fmax = max(float(np.max(np.abs(r.normal))), 1e-300)
    for i, j, fn in zip(r.i, r.j, r.normal):
        a, b = allp[i], allp[j]
        ax.plot([a[0], b[0]], [a[1], b[1]], color=colour, lw=0.3 + 5 * fn / fmax, solid_capstyle="round")
    ax.set_aspect("equal")
    ax.set_xlim(allp[:, 0].min() - 2 * R2, allp[:, 0].max() + 2 * R2)
    ax.set_ylim(-2 * R2, allp[:, 1].max() + 2 * R2)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.grid(False)
    ax.set_title(title, fontsize=9)


# --------------------------------------------------------------------------- lesson 3
R3 = 0.005   # chain disks: d = 10 mm


def chain_positions(n, gap, r=R3):
    """x of n equal disks on a line, ``gap`` [m] between neighbours; disk 0 is the striker."""
    return np.array([[k * (2 * r + gap), 0.0] for k in range(n)])


def nscd_chain(n, gap, dt, e=0.9, speed=SPEED, r=R3, t_end=None, tol=1e-12):
    """NSCD: disk 0 hits a line of n - 1 disks (gaps ``gap``) at ``speed``; velocities after.

    Returns dict: v (n,) final x velocities, steps, dt, t_end."""
    from nscd.solver import Params, advance, make_system
    x = chain_positions(n, gap, r)
    L = 1000.0 * float(x[-1, 0] + 4 * r)
    p = Params(dt=dt, dver=max(0.5 * r, 2 * speed * dt), length=L, e=e, mu_gg=0.0, mu_gw=0.0,
               activation="closed", tol=tol, iter_max=100000, gravity=(0.0, 0.0), series_every=10 ** 9)
    v = np.zeros((n, 2))
    v[0, 0] = speed
    s = make_system(x + np.array([0.25 * L, 0.5 * L]), np.full(n, r), RHO, p, v=v)
    t_end = t_end or 2 * n * gap / speed + 5 * dt
    steps = int(math.ceil(t_end / dt))
    advance(s, steps)
    return {"v": s.v[:, 0].copy(), "steps": steps, "dt": dt, "t_end": steps * dt}


def md_chain(n, gap, kappa, e=0.9, speed=SPEED, r=R3, t_end=None):
    """LAMMPS (the project's contact law at kappa, e): the same cascade; velocities after.

    Returns dict: v (n,), steps, dt, t_c (of two chain disks)."""
    from md_reference import probes as M
    from md_reference.mapping import soft_contact_parameters
    sc = md_scene(kappa, e, 0.0)
    p = soft_contact_parameters(sc)
    x = chain_positions(n, gap, r)
    lmp, _ = M._build(p, [(1, r, xx, yy) for xx, yy in x], mu_grain=0.0, mu_support=0.0)
    try:
        lmp.command("velocity grains set 0.0 0.0 0.0 units box")
        lmp.command(f"set atom 1 vx {speed!r} vy 0.0")
        m = M._atoms(lmp, "rmass", 1)[0, 0]
        tc = p.contact_time(0.5 * m)
        t_end = t_end or 2 * n * gap / speed + 20 * tc
        steps = int(math.ceil(t_end / p.dt))
        lmp.command("run 0")
        lmp.command(f"run {steps} pre no post no")
        v = M._atoms(lmp, "v", 3)[:, 0].copy()
    finally:
        lmp.close()
    return {"v": v, "steps": steps, "dt": p.dt, "t_c": tc}


def sequential_chain(n, e=0.9, speed=SPEED):
    """The event-by-event answer: one pass of binary Newton collisions in order along the
    line (equal masses: the catching disk keeps (1 - e)/2 of the relative speed, the caught
    one gets (1 + e)/2), velocities after the first pass."""
    v = np.zeros(n)
    v[0] = speed
    for k in range(n - 1):
        u = v[k] - v[k + 1]
        if u > 0:
            v[k] -= 0.5 * (1 + e) * u
            v[k + 1] += 0.5 * (1 + e) * u
    return v


def simultaneous_chain(n, e=0.9, speed=SPEED):
    """The NSCD answer of a touching chain solved in one step (equal masses): Newton's law at the
    one closing contact (the striker's) and Signorini at the others: the striker rebounds, the
    n - 1 others leave together (momentum and u_n+ = -e u_n- at contact 0)."""
    # v0' = V - P / m, vrest' = P / ((n - 1) m);  vrest' - v0' = e V
    m_rest = n - 1
    P = (1 + e) * speed / (1 + 1 / m_rest)
    v = np.full(n, P / m_rest)
    v[0] = speed - P
    return v


# --------------------------------------------------------------------------- lessons 4-6
SHEAR_SCENE = """# lessons 4-6: 100 disks (60 in the quick set), I_e = 0.05, like for like
# (e = 0.1 in both methods, NSCD applies it to every impact: activation "closed")
[scene]
name = "teaching_shear"
seed = 1
[particles]
n = {n}
d_min = 0.010
d_max = 0.020
restitution = 0.1
[walls]
roughness_ratio = 0.5
spacing_factor = 1.7
bottom = "counter"
[geometry]
length = {length}
height = {height}
[compression]
max_wall_speed = 0.5
settle_tolerance = 1e-2
[loading]
pressure = 10000.0
inertial_number = 0.05
[run]
strain = {strain}
steady_from = {steady}
output_every = 0.02
[nscd]
activation = "closed"
[md]
stiffness = 1e4
"""

SHEAR_SWEEP = """[sweep]
name = "teaching_shear"
base = "scene.toml"
engines = ["nscd", "lammps"]
replicas = {replicas}

[[axis]]
key = "md.stiffness"
values = {kappas}

[[axis]]
key = "nscd.dt"
values = {dts}
"""


def shear_design(quick_set: bool) -> dict:
    """The shared sweep of lessons 4-6 (sizes of the quick and full sets)."""
    if quick_set:
        return {"n": 60, "length": 10, "height": 15, "strain": 0.4, "steady": 0.1, "replicas": 3,
                "kappas": [100.0, 1e3], "dts": [2e-4], "like_kappa": 1e3, "unlike_kappa": 100.0}
    return {"n": 100, "length": 12, "height": 20, "strain": 6.0, "steady": 1.0, "replicas": 5,
            "kappas": [100.0, 1e3, 1e4], "dts": [1e-4, 2e-4], "like_kappa": 1e4, "unlike_kappa": 100.0}


def shear_sweep(quick_set: bool, out: Path | None = None) -> Path:
    """Run (or continue: complete runs are reused) the shared ``xval sweep``; its directory."""
    from xval.cli import main
    des = shear_design(quick_set)
    base = (out or runs_dir()) / ("shear_quick" if quick_set else "shear_full")
    base.mkdir(parents=True, exist_ok=True)
    (base / "scene.toml").write_text(SHEAR_SCENE.format(**des))
    (base / "sweep.toml").write_text(SHEAR_SWEEP.format(replicas=des["replicas"], kappas=des["kappas"],
                                                        dts=des["dts"]))
    sweep = base / "sweep"
    idx = sweep / "sweep.json"
    if idx.exists() and not json.loads(idx.read_text()).get("failed"):
        return sweep                      # complete: reused
    rc = main(["sweep", str(base / "sweep.toml"), "--out", str(sweep), "--quiet"])
    if rc == 1 and idx.exists():          # rerunning continues: a failed run starts over once
        rc = main(["sweep", str(base / "sweep.toml"), "--out", str(sweep), "--quiet"])
    if rc != 0:
        if not idx.exists():
            raise RuntimeError(f"xval sweep exited {rc} (see {sweep})")
        failed = json.loads(idx.read_text()).get("failed") or []
        print(f"note: xval sweep exited {rc}; {len(failed)} run(s) of {sweep} are left out: {', '.join(failed)}")
    return sweep


def sweep_table(sweep: Path) -> list[dict]:
    """One row per run of the sweep: engine, settings, seed, dir, summary, wall_s (the shear
    stage's wall time, summary wall_time_s)."""
    idx = json.loads((Path(sweep) / "sweep.json").read_text())
    rows = []
    for r in idx["runs"]:
        if r.get("status") != "done":
            continue
        d = Path(sweep) / r["dir"]
        s = json.loads((d / "summary.json").read_text())
        rows.append({"engine": r["engine"], "settings": r.get("settings") or {}, "seed": r.get("seed"),
                     "dir": d, "summary": s, "wall_s": s.get("wall_time_s")})
    return rows


def paired_error(rows_a, rows_b, q):
    """Mean over samples of (a - b) of quantity q, paired by seed, and its standard error."""
    b = {r["seed"]: r["summary"].get(q) for r in rows_b}
    return mean_err([r["summary"][q] - b[r["seed"]] for r in rows_a if b.get(r["seed"]) is not None])


def select(rows, engine, **settings):
    """The rows of one engine whose settings match (keys with '.' written as '__')."""
    want = {k.replace("__", "."): v for k, v in settings.items()}
    return [r for r in rows if r["engine"] == engine
            and all(float(r["settings"].get(k, math.nan)) == float(v) for k, v in want.items())]


def verdict(run_dirs, out: Path) -> dict:
    """``xval compare`` on these run directories (printed verdict line) and its report.json."""
    from xval.cli import main
    rc = main(["compare", *map(str, run_dirs), "--out", str(out), "--quiet"])
    rep = json.loads((Path(out) / "report.json").read_text())
    rep["_rc"] = rc
    return rep


def verdict_rows(rep) -> dict:
    """quantity -> (status, difference, error, margin) from a report's verdict table."""
    out = {}
    for r in rep["table"]:
        out[r["quantity"]] = r
    return out


def mean_err(values):
    """Mean over replicas and its standard error (ddof 1)."""
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], float)
    if len(v) < 2:
        return (float(v.mean()) if len(v) else math.nan), math.nan
    return float(v.mean()), float(v.std(ddof=1) / math.sqrt(len(v)))


def run_profiles(d: Path, grid: np.ndarray) -> dict:
    """A run's steady coarse-grained profiles (compare.analysis, stored in its trajectory) of mu,
    phi, z and v_x / v_wall, interpolated on ``grid`` = (y - centre) / d_nominal."""
    from xval.trajectory import open_trajectory
    with open_trajectory(Path(d) / "trajectory.h5") as t:
        pr = t.profiles()
    y = np.asarray(pr["y_cg_scaled"], float)
    inside = (grid >= y.min() + 0.5) & (grid <= y.max() - 0.5)   # the coarse-graining width off the walls
    out = {k: np.where(inside, np.interp(grid, y, np.asarray(pr[k], float)), np.nan) for k in ("mu", "phi", "z")}
    out["v_x"] = np.where(inside, np.interp(grid, y, np.asarray(pr["v_x_cg_scaled"], float)), np.nan)
    return out


def profile_band(dirs, grid) -> dict:
    """Mean and standard error over replicas of each profile (the error band of the plots)."""
    ps = [run_profiles(d, grid) for d in dirs]
    out = {}
    for k in ps[0]:
        a = np.array([p[k] for p in ps])
        m = a.mean(axis=0)               # NaN where a run does not reach: only the common range is drawn
        se = a.std(axis=0, ddof=1) / np.sqrt(len(ps)) if len(ps) > 1 else np.full_like(m, np.nan)
        out[k] = (m, se)
    return out
