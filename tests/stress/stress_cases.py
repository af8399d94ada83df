"""The stress matrix (issue 14, item 5): every case, how it is run, and what it must show.

A case is the base scene ``inputs/stress/base.toml`` (80 disks, I_e = 0.01, Sigma = 1e4 Pa,
strain 0.3) plus ``--set`` overrides, run with one engine through ``xval run`` (in process:
:func:`xval.cli.main`, so the exit code and the one-line message are the user's). Each case
either

* **runs stably**: exit 0, a complete run directory, no NaN in the summary or the shear-stage
  series, and the balances closed within :data:`BOUNDS` (time-averaged top-wall force against
  Sigma L, corrected for the wall's momentum change; contact stress against wall stress, in yy
  and xy; the largest overlap), or
* **stops early with a diagnostic**: exit 2 with the one line naming the key and the limit
  (refused at input, nothing written), or exit 1 with the engine's line naming the cause and
  the limit crossed (no ``summary.json``).

Never a silent garbage result. :func:`measure` returns the key numbers a table row shows;
:func:`verdict` the list of violated expectations (empty: the case holds).
``python -m tests.stress.matrix`` runs every case and writes
``benchmarks/results/stress_matrix.json``.
"""
from __future__ import annotations

import contextlib
import io
import json
import math
import re
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
BASE = ROOT / "inputs" / "stress" / "base.toml"

#: stated bounds of a stable run (fractions; overlaps in d)
BOUNDS = {
    # |<F_top,y> - M_w dv_y/T - Sigma L| / (Sigma L): the top wall's momentum balance over the
    # averaging window (strain > 1/3 of the run), samples every series_every steps
    "force_balance": 0.05,
    # |<sigma_yy> - <F_top,y>/L| / Sigma and |<sigma_xy> - <F_top,x>/L| / Sigma: contact stress
    # over V = L h against the wall stress (the grains' momentum change over the window is
    # the difference)
    "stress_vs_wall": 0.05,
    # largest overlap of a rigid-contact run (the engine stops at 0.05 d)
    "overlap_nscd": 0.03,
    # largest MD overlap [d] <= A / kappa + B I / sqrt(kappa), never above overlap_md_abs: the
    # static part (a force chain's force ~ 10 Sigma d on k_n = kappa Sigma) and the impact part
    # (an approach speed c gamma_e d stopped by the spring: c I sqrt(pi / 8) / sqrt(kappa) for
    # an m_eff of two nominal disks; c = 2.4 - 3 measured at I = 0.1, kappa 1e6 and I = 0.3,
    # kappa 1e4, so B = 3 allows c = 4.8)
    "overlap_md_kappa": 50.0,
    "overlap_md_impact": 3.0,
    "overlap_md_abs": 0.2,
    # the summary's sigma_yy (contact + kinetic, sampled on the frames only: single frames
    # scatter by tens of percent, so it is held to its own standard error, when it has one)
    # against the wall stress <F_top,y> / L of every step
    "summary_z": 4.0,
}


@dataclass(frozen=True)
class Case:
    """One stress case.

    Attributes:
        id (str): short name (test id and table row).
        engine (str): "nscd", "lammps" or "liggghts".
        sets (tuple[str, ...]): ``--set`` overrides of the base scene.
        expect (str): "stable", "refused" (exit 2) or "failed" (exit 1).
        match (str): regex the one-line message must match (refused / failed cases).
        slow (bool): slow tier (``-m slow``).
        xfail (str): the defect that makes the case produce garbage today (strict xfail).
        what (str): what the case probes (the table's text).
        bounds (dict): per-case bounds replacing :data:`BOUNDS` entries.
    """
    id: str
    engine: str
    sets: tuple[str, ...] = ()
    expect: str = "stable"
    match: str = ""
    slow: bool = False
    xfail: str = ""
    what: str = ""
    bounds: dict = field(default_factory=dict)


def resolve_sets(sets) -> list[str]:
    """The overrides with ``walls.top_mass=@light`` / ``@heavy`` replaced by 1e-3 / 1e3 times
    the default top-wall mass (its disks' mass) of the scene the other overrides make."""
    from xval.scene import load_scene
    plain = [s for s in sets if "=@" not in s]
    out = list(plain)
    for s in sets:
        if "=@" in s:
            key, tag = s.split("=@")
            m0 = load_scene(BASE, plain).top_mass
            out.append(f"{key}={m0 * {'light': 1e-3, 'heavy': 1e3}[tag]!r}")
    return out


def run_case(case: Case, out: Path) -> dict:
    """Run a case through ``xval run`` in this process.

    Args:
        case (Case): the case.
        out (Path): run directory (must not exist).

    Returns:
        dict: rc (exit code; -1 for an exception that escaped ``xval.cli.main``, a traceback
        instead of a diagnostic line), message (the last stderr line), cost_s (wall seconds
        of the whole ``xval run``), out (the directory).
    """
    from xval.cli import main
    argv = ["run", str(BASE), "--engine", case.engine, "--out", str(out), "--quiet"]
    for s in resolve_sets(case.sets):
        argv += ["--set", s]
    err = io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stderr(err):
        try:
            rc = main(argv)
        except Exception as e:  # an uncaught error is a traceback, not a diagnostic line
            rc = -1
            print(f"uncaught {type(e).__name__}: {e}", file=err)
    cost = time.perf_counter() - t0
    lines = [ln for ln in err.getvalue().splitlines() if ln.strip()]
    return {"rc": rc, "message": lines[-1] if lines else "", "cost_s": cost, "out": out}


def _finite(x) -> bool:
    return x is not None and isinstance(x, (int, float)) and math.isfinite(x)


def measure(case: Case, run: dict) -> dict:
    """The key numbers of a finished case (a stable one: from summary.json and the trajectory).

    Returns:
        dict: rc, message, cost_s, and for exit 0: nan (any non-finite value in the
        shear-stage series or in a summary average that should exist), force_balance,
        force_ratio (<F_top,y> / Sigma L), wall_momentum (M_w dv_y / T over Sigma L),
        yy_vs_wall, xy_vs_wall (over Sigma), mu, mu_wall (from the window's series),
        neg_xy_fraction (share of series samples with sigma_xy > 0, i.e. mu < 0),
        h_drift (relative change of the mean h between the window's first and last thirds),
        max_overlap [d], mean_overlap [d], compression_time_s, shear_wall_s, steps, and for
        NSCD: sweeps_mean, cap_fraction, residual_mean, max_step_dver (largest grain speed in
        the frames x dt / d_ver).
    """
    from xval.scene import load_scene
    from xval.trajectory import open_trajectory
    m = {k: run[k] for k in ("rc", "message", "cost_s")}
    out = Path(run["out"])
    m["written"] = out.exists() and any(out.iterdir())
    m["summary"] = (out / "summary.json").exists()
    if run["rc"] != 0:
        return m
    s = json.loads((out / "summary.json").read_text())
    scene = load_scene(BASE, resolve_sets(case.sets))
    with open_trajectory(out / "trajectory.h5") as t:
        ser = t.series()
        L = t.length
        vmax = 0.0
        for k in range(t.n_frames):
            fr = t.frame(k)
            if fr.stage == 1 and len(fr.velocity):
                vmax = max(vmax, float(np.hypot(fr.velocity[:, 0], fr.velocity[:, 1]).max()))
    sh = ser["stage"] == 1
    nan = not all(np.all(np.isfinite(np.asarray(v)[sh])) for v in ser.values())
    for k in ("max_overlap", "mean_overlap"):
        nan |= not _finite(s.get(k))
    if s.get("steady"):
        need = ["mu", "mu_wall", "sigma_yy", "sigma_xy", "h_mean"]
        # phi and z are central-band averages: defined when the band (the gap less
        # central_band_margin_d next to each wall row) holds at least one d
        margin = s.get("central_band_margin_d") or 2.0
        if _finite(s.get("h_mean")) and s["h_mean"] > (2 * margin + 1) * scene.d:
            need += ["phi", "z"]
        for k in need:
            nan |= not _finite(s.get(k))
    strain = ser["strain"]
    start = scene.run.steady_from
    if isinstance(start, str):
        start = strain[sh].max() / 3
    w = sh & (strain >= start)
    time_ = ser["time"][w]
    T = float(time_[-1] - time_[0]) if w.sum() > 1 else float("nan")
    SL = scene.pressure * L
    fy = float(ser["wall_force_top"][w, 1].mean())
    fx = float(ser["wall_force_top"][w, 0].mean())
    vy = ser["top_vy"][w]
    mom = scene.top_mass * float(vy[-1] - vy[0]) / T / SL if T > 0 else float("nan")
    syy = float(ser["stress_contact"][w, 1].mean())
    sxy = float(ser["stress_contact"][w, 2].mean())
    h = ser["h"][w]
    n3 = max(1, len(h) // 3)
    # drift: five blocks of the window, each with its own momentum-corrected balance
    blocks_f, blocks_h = [], []
    idx = np.flatnonzero(w)
    for b in np.array_split(idx, 5):
        if len(b) < 2:
            continue
        Tb = float(ser["time"][b[-1]] - ser["time"][b[0]])
        mb = scene.top_mass * float(ser["top_vy"][b[-1]] - ser["top_vy"][b[0]]) / Tb / SL
        blocks_f.append(float(ser["wall_force_top"][b, 1].mean()) / SL - mb - 1.0)
        blocks_h.append(float(ser["h"][b].mean()))
    sy = s.get("sigma_yy")
    m.update({
        "nan": bool(nan),
        "force_ratio": fy / SL,
        "wall_momentum": mom,
        "force_balance": abs(fy / SL - mom - 1.0),
        "yy_vs_wall": abs(syy - fy / L) / scene.pressure,
        "xy_vs_wall": abs(sxy - fx / L) / scene.pressure,
        "mu": -sxy / syy,
        "mu_wall": -fx / fy,
        "neg_xy_fraction": float(np.mean(ser["stress_contact"][w, 2] > 0)),
        "h_drift": float((h[-n3:].mean() - h[:n3].mean()) / h.mean()),
        "block_force_balance": float(np.max(np.abs(blocks_f))) if blocks_f else float("nan"),
        "h_block_range": (float((max(blocks_h) - min(blocks_h)) / np.mean(blocks_h))
                          if blocks_h else float("nan")),
        "summary_yy_vs_wall": abs(sy - fy / L) / scene.pressure if _finite(sy) else None,
        "summary_yy_z": (abs(sy - fy / L) / s["sigma_yy_err"]
                         if _finite(sy) and _finite(s.get("sigma_yy_err")) and s["sigma_yy_err"] > 0
                         else None),
        "steady": s.get("steady"),
        "max_overlap": s.get("max_overlap"),
        "mean_overlap": s.get("mean_overlap"),
        "compression_time_s": s.get("compression_time_s"),
        "shear_wall_s": s.get("wall_time_s"),
        "steps": s.get("steps"),
        "strain": s.get("strain"),
    })
    sol = s.get("solver") or {}
    if case.engine == "nscd":
        dver = scene.nscd.verlet_distance * scene.d
        m.update({k: sol.get(k) for k in ("sweeps_mean", "cap_fraction", "residual_mean")})
        m["max_step_dver"] = vmax * scene.nscd.dt / dver
    else:
        m.update({"dt": sol.get("dt"), "kappa": sol.get("kappa")})
    m["I_nominal"] = scene.inertial_number
    return m


def verdict(case: Case, m: dict) -> list[str]:
    """What the case's result violates (empty: the case holds).

    Args:
        case (Case): the case.
        m (dict): :func:`measure`'s numbers.

    Returns:
        list[str]: one line per violated expectation.
    """
    bad = []
    b = {**BOUNDS, **case.bounds}
    if case.expect in ("refused", "failed"):
        want = 2 if case.expect == "refused" else 1
        if m["rc"] != want:
            bad.append(f"exit {m['rc']}, expected {want} ({case.expect})")
        if not re.search(case.match, m["message"]):
            bad.append(f"message {m['message']!r} does not match {case.match!r}")
        if "\n" in m["message"]:
            bad.append("message spans several lines")
        if case.expect == "refused" and m["written"]:
            bad.append("refused at input but the run directory was written")
        if m["summary"]:
            bad.append("summary.json written: the run looks complete")
        return bad
    if m["rc"] != 0:
        return [f"exit {m['rc']}: {m['message']}"]
    if m["nan"]:
        bad.append("non-finite values in the series or the summary")
    for key in ("force_balance", "yy_vs_wall", "xy_vs_wall"):
        lim = b["force_balance"] if key == "force_balance" else b["stress_vs_wall"]
        if not m[key] <= lim:
            bad.append(f"{key} = {m[key]:.3g} > {lim}")
    ov = m["max_overlap"]
    if case.engine == "nscd":
        lim = b["overlap_nscd"]
    else:
        lim = min(b["overlap_md_abs"], b["overlap_md_kappa"] / m["kappa"]
                  + b["overlap_md_impact"] * m.get("I_nominal", 0.0) / math.sqrt(m["kappa"]))
    if not (_finite(ov) and ov <= lim):
        bad.append(f"max_overlap = {ov} d > {lim:.3g} d")
    z = m.get("summary_yy_z")
    if z is not None and not z <= b["summary_z"]:
        bad.append(f"summary sigma_yy is {z:.2g} of its standard errors off the wall stress "
                   f"(bound {b['summary_z']})")
    if "drift" in b:
        if not m["h_block_range"] <= b["drift"]:
            bad.append(f"h_block_range = {m['h_block_range']:.3g} > {b['drift']}")
        if not m["block_force_balance"] <= b["force_balance"]:
            bad.append(f"block_force_balance = {m['block_force_balance']:.3g} > {b['force_balance']}")
    return bad


# --------------------------------------------------------------------------
# the matrix
# --------------------------------------------------------------------------

#: collisional flows (I = 0.1 - 0.3): the contact-stress series departs from the wall stress
#: by more than the kinetic stress explains (measured at I = 0.3: NSCD 7 %, LAMMPS 15 % at
#: strain 1, kinetic part 2 %; at I = 0.1 over strain 10-100 NSCD is 0.6 % off: the short
#: windows' transients), so it gets a looser bound
COLLISIONAL = {"stress_vs_wall": 0.15}


def _c(*a, **k) -> Case:
    return Case(*a, **k)


CASES: list[Case] = [
    # ---- NSCD time step: up to the input bound, and beyond it ----
    _c("nscd-dt1e-4", "nscd", (), what="base scene, dt = 1e-4 s"),
    _c("nscd-dt5e-4", "nscd", ("nscd.dt=5e-4",), what="dt = 5e-4 s"),
    _c("nscd-dt1.1e-3", "nscd", ("nscd.dt=1.1e-3",),
       what="dt = 1.1e-3 s, just under the input bound (the fastest wall, here the shearing "
            "one's gamma_e x loose height = 0.33 m/s, moves <= 0.25 d_ver per step)"),
    _c("nscd-dt1.3e-3", "nscd", ("nscd.dt=1.3e-3",), expect="refused",
       match=r"nscd\.dt: .* more than 0\.25 d_ver", what="dt = 1.3e-3 s, past the wall bound"),
    _c("nscd-dt3e-3-dver1", "nscd", ("nscd.dt=3e-3", "nscd.verlet_distance=1.0"),
       what="dt = 3e-3 s, d_ver = 1 d (passes the input bounds): the compaction wall moves "
            "0.06 d per step; settled before the shear it runs (when the shear started on the "
            "still-falling wall, the overlap limit 0.05 d stopped it)"),
    _c("nscd-dt9e-3-dver1", "nscd", ("nscd.dt=9e-3", "nscd.verlet_distance=1.0"),
       expect="refused", match=r"nscd\.dt: Sigma dt\^2 / \(rho_s d\) = .* >= d_ver",
       what="dt = 9e-3 s with d_ver = 1 d: the confining-stress bound"),
    _c("nscd-dver0.02", "nscd", ("nscd.verlet_distance=0.02", "nscd.dt=2.2e-4"),
       what="d_ver = 0.02 d at its largest dt (wall moves 0.25 d_ver per step)"),
    _c("nscd-fixed-nver-edge", "nscd",
       ("loading.inertial_number=0.3", "nscd.dt=2e-5", 'nscd.list_rebuild="fixed"',
        "nscd.n_ver=50", "nscd.n_super=50", "nscd.super_distance=1.0", "run.strain=3",
        "run.steady_from=1", "run.output_every=0.05"),
       expect="refused", match=r"nscd\.n_ver: 4 n_ver dt gamma_e d = .* >= d_ver",
       what="fixed rebuilds every 50 steps at I = 0.3 (0.37 d_ver by the plain bound, max overlap "
            "0.041 d when it ran): refused by the bound with the safety factor 4"),
    _c("nscd-fixed-nver20", "nscd",
       ("loading.inertial_number=0.3", "nscd.dt=2e-5", 'nscd.list_rebuild="fixed"',
        "nscd.n_ver=20", "nscd.n_super=20", "nscd.super_distance=1.0", "run.strain=3",
        "run.steady_from=1", "run.output_every=0.05"),
       bounds=COLLISIONAL, slow=True,
       what="fixed rebuilds every 20 steps at I = 0.3 (0.6 of the bound with the factor 4)"),
    # ---- inertial number ----
    # I = 1e-4: the packing settles geometrically (|dh/dt|/h ~ 3e-7 1/s) but its residual KE stays
    # 0.04-0.1 of the quasi-static shear's 1/2 M v(h)^2 (the settle rule's scale, 1e4 x smaller
    # than at I = 0.01): these cases shear the packing as it is (run.unsettled = "shear")
    _c("nscd-I1e-4", "nscd", ("loading.inertial_number=1e-4", "nscd.dt=2.5e-4", "run.strain=0.1",
                              "run.steady_from=0.03", "run.output_every=0.01",
                              'run.unsettled="shear"'),
       what="I = 1e-4 (quasi-static, intermittent), dt = 2.5e-4 s, strain 0.1 (at 5e-4 s the "
            "max overlap is 0.036 d, past the 0.03 d bound)"),
    _c("nscd-I1e-4-dt1e-3", "nscd", ("loading.inertial_number=1e-4", "nscd.dt=1e-3",
                                     "run.strain=0.1", "run.steady_from=0.03",
                                     "run.output_every=0.01", 'run.unsettled="shear"'),
       expect="failed", match=r"nscd: interpenetration .* \(limit 0\.00075 m\)",
       what="I = 1e-4 at dt = 1e-3 s (inside the input bounds): the overlap limit stops it"),
    _c("nscd-I0.3-dt1e-4", "nscd", ("loading.inertial_number=0.3",), expect="refused",
       match=r"nscd\.dt: .* more than 0\.25 d_ver",
       what="I = 0.3 at the default dt: the shearing wall crosses d_ver/4 per step"),
    _c("nscd-I0.3", "nscd", ("loading.inertial_number=0.3", "nscd.dt=2e-5", "run.strain=3",
                             "run.steady_from=1", "run.output_every=0.05"),
       bounds=COLLISIONAL,
       what="I = 0.3 (collisional), dt = 2e-5 s, strain 3"),
    # ---- confining stress (dt scaled as Sigma^-1/2: the same step in inertial time) ----
    _c("nscd-Sigma1e2", "nscd", ("loading.pressure=1e2", "nscd.dt=1e-3",
                                 "compression.max_wall_speed=0.03", "compression.max_time=10"),
       what="Sigma = 1e2 Pa, dt = 1e-3 s (compression.max_time 10 s: the wall at 0.03 m/s "
            "needs 5 s to reach the packing)"),
    _c("nscd-Sigma1e2-unsettled", "nscd", ("loading.pressure=1e2", "nscd.dt=1e-3",
                                           "compression.max_wall_speed=0.03",
                                           "compression.max_time=0.5"),
       expect="failed", match=r"compression did not settle within compression\.max_time",
       what="Sigma = 1e2 Pa with compression.max_time 0.5 s: not settled (stops)"),
    _c("nscd-Sigma1e6", "nscd", ("loading.pressure=1e6", "nscd.dt=1e-5",
                                 "compression.max_wall_speed=3.0"),
       what="Sigma = 1e6 Pa, dt = 1e-5 s"),
    # ---- thin film: 4 d, fixed bottom, two-row walls ----
    _c("nscd-film4d", "nscd",
       ("particles.n=60", "geometry.length=20", "geometry.height=9", "walls.rows=2",
        "walls.roughness_ratio=0.6666666666666666", "walls.spacing_factor=2.0",
        'walls.bottom="fixed"', "loading.pressure=3.5e4", "loading.shear_rate=0.5",
        "run.strain=1.0", "run.output_every=0.1"),
       what="film h ~ 4 d (force columns), fixed bottom, gamma_e = 0.5 1/s, strain 1"),
    # ---- size ratio 5 ----
    _c("nscd-ratio5-1row", "nscd", ("particles.d_min=0.005", "particles.d_max=0.025",
                                    "geometry.height=22"), expect="refused",
       match=r"walls\.spacing_factor: single-row wall gap .* lets the smallest disk",
       what="size ratio 5 with single-row walls: the smallest disk fits through the wall"),
    _c("nscd-ratio5", "nscd", ("particles.d_min=0.005", "particles.d_max=0.025",
                               "geometry.height=30", "walls.rows=2",
                               "compression.max_time=3"),
       what="size ratio 5 (d_min 5 mm, d_max 25 mm), two-row walls"),
    # ---- restitution ----
    _c("nscd-e0.5-closed", "nscd", ("particles.restitution=0.5", 'nscd.activation="closed"'),
       what="e = 0.5 (closed-gap activation, which honours e)"),
    _c("nscd-e0.9-closed", "nscd", ("particles.restitution=0.9", 'nscd.activation="closed"',
                                    'run.unsettled="shear"'),
       what="e = 0.9 (closed-gap activation; its packing never gets quiet enough for the settle "
            "rule within 3 s, KE 0.5 of the scale: sheared as it is)"),
    _c("nscd-e0.9-gap", "nscd", ("particles.restitution=0.9",),
       what="e = 0.9 with the gap rule (reported not honoured)"),
    # ---- friction ----
    _c("nscd-mu0", "nscd", ("particles.friction=0.0",), what="frictionless"),
    _c("nscd-mu1", "nscd", ("particles.friction=1.0",), what="friction 1"),
    # ---- sweep cap ----
    # every step ends at a cap of 1-5 sweeps: past nscd.cap_fraction_limit (0.25) the run
    # stops naming it; with the limit at 1 it shears on (mu 0.21-0.23 against 0.28)
    _c("nscd-cap1", "nscd", ("nscd.iter_max=1",), expect="failed",
       match=r"ended unconverged at nscd\.iter_max = 1 .* more than nscd\.cap_fraction_limit = 0\.25",
       what="sweep cap 1: every step at the cap, stopped by nscd.cap_fraction_limit"),
    _c("nscd-cap3", "nscd", ("nscd.iter_max=3", "nscd.cap_fraction_limit=1"),
       what="sweep cap 3 with nscd.cap_fraction_limit = 1 (shears on, every step at the cap)"),
    _c("nscd-cap5", "nscd", ("nscd.iter_max=5",), expect="failed",
       match=r"ended unconverged at nscd\.iter_max = 5 .* more than nscd\.cap_fraction_limit",
       what="sweep cap 5: stopped by nscd.cap_fraction_limit"),
    # ---- top-wall mass ----
    _c("nscd-wall-light", "nscd", ("walls.top_mass=@light",), what="top wall 1e3 x lighter"),
    _c("nscd-wall-heavy", "nscd", ("walls.top_mass=@heavy", "compression.max_time=3"),
       what="top wall 1e3 x heavier (compression.max_time 3 s to settle)"),
    _c("nscd-wall-heavy-unsettled", "nscd", ("walls.top_mass=@heavy", "compression.max_time=0.5"),
       expect="failed", match=r"compression did not settle within compression\.max_time",
       what="top wall 1e3 x heavier, compression.max_time 0.5 s: not settled (stops)"),
    # ---- long run ----
    _c("nscd-strain100", "nscd", ("loading.inertial_number=0.1", "run.strain=100",
                                  "run.output_every=1", "run.steady_from=10",
                                  "nscd.checkpoint_every=10"),
       slow=True, bounds={**COLLISIONAL, "drift": 0.02}, what="strain 100 at I = 0.1: no drift in h or in the force balance"),
    # ---- MD ----
    _c("lammps-base", "lammps", (), what="base scene, kappa 1e4, dt_fraction 0.02"),
    _c("lammps-kappa1e2", "lammps", ("md.stiffness=1e2",), what="kappa = 1e2"),
    _c("lammps-kappa1e6", "lammps", ("md.stiffness=1e6", "loading.inertial_number=0.1",
                                     "run.strain=0.5", "run.steady_from=0.2",
                                     "run.output_every=0.02", "compression.max_wall_speed=1.0"),
       slow=True, bounds=COLLISIONAL, what="kappa = 1e6, I = 0.1, strain 0.5"),
    _c("lammps-dtf0.08", "lammps", ("md.dt_fraction=0.08",),
       what="dt_fraction 0.08 (the base scene's top wall refuses 0.09: dt 0.102 t_w)"),
    _c("lammps-dtf0.1", "lammps", ("md.dt_fraction=0.1",), expect="refused",
       match=r"walls\.top_mass: .* above the stability bound 0\.1",
       what="dt_fraction 0.1: the top wall's own contact oscillation (t_w < t_c) binds first"),
    _c("lammps-dtf0.11", "lammps", ("md.dt_fraction=0.11",), expect="refused",
       match=r"md\.dt_fraction: 0\.11 exceeds the stability bound 0\.1",
       what="dt_fraction 0.11, past the bound"),
    _c("lammps-e0", "lammps", ("md.restitution=0.0",), expect="refused",
       match=r"md\.restitution: must be in \(0, 1\]", what="MD e = 0 (MD needs e > 0)"),
    _c("lammps-e0.9", "lammps", ("md.restitution=0.9",), what="e = 0.9"),
    _c("lammps-I0.3", "lammps", ("loading.inertial_number=0.3", "run.strain=3",
                                 "run.steady_from=1", "run.output_every=0.05"),
       bounds=COLLISIONAL, what="I = 0.3, strain 3 (as nscd-I0.3: at strain 1 from rest the "
       "grains' momentum still changes, sigma_yy - F/L 0.37 Sigma)"),
    _c("lammps-ratio5", "lammps", ("particles.d_min=0.005", "particles.d_max=0.025",
                                   "geometry.height=30", "walls.rows=2",
                                   "compression.max_time=3"), what="size ratio 5"),
    _c("lammps-mu0", "lammps", ("particles.friction=0.0",), what="frictionless"),
    _c("lammps-wall-light", "lammps", ("walls.top_mass=@light",), expect="refused",
       match=r"walls\.top_mass.*t_w.*stability bound",
       what="top wall 1e3 x lighter (refused: dt against the wall's period on its contacts)"),
    _c("liggghts-wall-light", "liggghts", ("walls.top_mass=@light",), expect="refused",
       match=r"walls\.top_mass.*t_w.*stability bound",
       what="top wall 1e3 x lighter (refused at input)"),
    _c("lammps-wall-heavy", "lammps", ("walls.top_mass=@heavy", "compression.max_time=3"),
       what="top wall 1e3 x heavier (compression.max_time 3 s)"),
    _c("lammps-wall-heavy-unsettled", "lammps", ("walls.top_mass=@heavy", "compression.max_time=0.5"),
       expect="failed", match=r"compression did not settle within compression\.max_time", slow=True,
       what="top wall 1e3 x heavier, compression.max_time 0.5 s: not settled (stops, exit 1)"),
    _c("liggghts-kappa1e2", "liggghts", ("md.stiffness=1e2",), what="kappa = 1e2"),
    _c("liggghts-base", "liggghts", (), what="base scene, kappa 1e4"),
    _c("liggghts-dtf0.11", "liggghts", ("md.dt_fraction=0.11",), expect="refused",
       match=r"md\.dt_fraction: 0\.11 exceeds the stability bound 0\.1",
       what="dt_fraction 0.11"),
]
