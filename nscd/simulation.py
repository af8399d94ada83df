"""``xval run --engine nscd``: the run loop (compression, then shear), writers
fired on a schedule, checkpoints and resume.

The loop reads like the protocol::

    system = build_system(scene, sample)
    compress until settled (or max_time)           # stage 0, series only
    h0 = h; v = scene.wall_speed(h0); walls move   # frame at strain 0
    shear to run.strain                            # stage 1: frames, series, checkpoints
    writer.finish(); return EngineResult

Each call of :func:`nscd.solver.advance` runs many steps inside one numba
kernel; it returns at the next output event (a frame or checkpoint strain,
an FCLIB export step, the end) so that frames and contacts are gathered only
then. Series rows are produced inside the kernel every ``run.series_every``
steps and appended after each call, with the solver record of every step
(``/solver_steps``, ARCHITECTURE.md). A call lasts about ``CHUNK_SECONDS`` of
wall time (:func:`chunk_steps`: the previous call's steps per second, at most
``CHUNK_STEPS``), so Ctrl-C takes effect within about that; chunking never
changes results (every event is scheduled by step count or strain).

Compression store (``RunOptions.compression_cache``, :mod:`xval.compression_store`):
a fresh run whose compression (:func:`compression_physics`, the key) is stored
starts from the stored end state (the system state and the trajectory up to
the end of compression, as a checkpoint would hold them) and goes straight to
the shear; a run that compresses stores that state (under the key's lock,
which a second run of the same key waits on). The shear is the same bit for
bit either way: it depends on the state only (as a resume does).

Step and time in the trajectory are global (compression steps first); the
``--export-fclib`` step numbers count the shear stage only (step 0 is the
first shear step).

Checkpoints (``nscd_checkpoint.npz``, written to a temporary file and renamed)
hold the full system state (positions, velocities, wall shifts and
velocities, the candidate list with its warm-start impulses, the list's
reference positions, counters and statistics accumulators), the writer's
frame and series counts, and in the shear the window records (the pairs that
carried force since the open windows began, :func:`_restore_window`); a resumed run reproduces the uninterrupted one bit
for bit (timing aside), because every step depends on that state only. A
finished run keeps its final checkpoint (stage done, with the window records
the run held): a ``--resume`` whose run.strain is longer extends the run from
there, bit for bit as a run asked that long from the start
(:func:`_begin_extension`; the caller restamps the trajectory's header,
:mod:`xval.extend`).
"""
from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import math
import os
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from xval.compression_store import max_time_record
from xval.engine_api import (EngineResult, PhysicalFailure, Progress, RunOptions, base_versions,
                             raise_if_interrupted)
from xval.sample import make_sample
from xval.scene import STABILISATIONS, SceneError
from xval.scene import ACCELERATIONS, CONTACT_ORDERS  # nscd.acceleration, nscd.contact_order
from xval.settle import settle_ke_scale, unsettled_message
from xval.trajectory import (NSCD_SERIES_COLUMNS, SERIES_COLUMNS, STAGE_COMPRESSION, STAGE_SHEAR,
                             TrajectoryWriter)

from . import solver
from .kernels import layout as K
from .solver import Params, SolverStats, System

__all__ = ["run", "check", "available", "build_system", "scene_params", "CHECKPOINT_NAME",
           "compression_physics"]

CHECKPOINT_NAME = "nscd_checkpoint.npz"
#: checkpoint stage of a finished run (after compression 0 and shear 1)
STAGE_DONE = 2
#: interpenetration that stops a run [d]
OVERLAP_LIMIT_D = 0.05
#: the settle criterion must hold this long to end the compression [s]
SETTLE_WINDOW_S = 0.01
#: steps per kernel call at most (progress and Ctrl-C granularity)
CHUNK_STEPS = 2000
#: wall time a kernel call aims at [s] (Ctrl-C takes effect after the current call)
CHUNK_SECONDS = 0.5
#: steps of the first kernel call of a run (before any rate is measured)
CHUNK_FIRST = 10
#: the trajectory table of the per-step solver record
SOLVER_STEPS_TABLE = "solver_steps"
#: compression checkpoints every this many steps
COMPRESSION_CHECKPOINT_STEPS = 20000
#: factor on gamma_e d in the fixed-rebuild bounds: at I = 0.3 (stress matrix,
#: 80 disks) n_ver = 50, 0.37 d_ver by the plain bound n_ver dt gamma_e d, let
#: grains close gaps between rebuilds (max overlap 0.041 d), n_ver = 20 (0.15)
#: did not (0.0011 d, as adaptive lists); 4 puts the limit at 0.25 of the plain bound
FIXED_LIST_SAFETY = 4.0

#: largest top-wall or imposed displacement per step, as a fraction of d_ver
MAX_STEP_FRACTION = 0.25
#: measured on the 600-disk benchmark scene (I_e = 0.01, tol 1e-3), the record behind the
#: defaults of nscd.relax (1.0) and nscd.extrapolate_every (4) in xval/scene.py: sweeps per
#: step and share of steps at the cap for projected SOR at relax = 1.0 ... 1.8 without
#: extrapolation (the previous default was 1.7), and for plain Gauss-Seidel with Aitken
#: extrapolation every k sweeps (key "extrap k"); a converged step's result depends on
#: neither (the exact local solves and the Gauss-Seidel criterion are unchanged)
NLGS_RELAX_MEASURED = {1.0: (156, 0.29), 1.3: (142, 0.23), 1.5: (126, 0.14), 1.6: (118, 0.09),
                       1.7: (112, 0.07), 1.8: (134, 0.32), "extrap 3": (53, 0.004),
                       "extrap 4": (52, 0.002), "extrap 5": (54, 0.001)}
#: fault injection for the tests: raise KeyboardInterrupt right after this many
#: shear-stage checkpoints of one run() call (None: never)
_INTERRUPT_AFTER_CHECKPOINTS: int | None = None


def available() -> bool:
    """The native engine is always available."""
    return True


def check(scene, options: RunOptions | None = None) -> None:
    """Engine-specific input checks (raise :class:`xval.scene.SceneError`).

    The list-validity bounds of docs/spec/method.md §3: the wall and the fastest
    imposed motion must not cross more than a quarter of d_ver per step, and
    ``Sigma dt^2 / (rho_s d) < d_ver`` (the distance a grain is pushed by the
    confining stress in one step); in fixed-interval rebuild mode also
    ``n_ver dt gamma_e d < d_ver`` and, for the super-lists,
    ``n_super dt gamma_e d < d_super - d_ver``.
    """
    ns = scene.nscd
    dt = ns.dt
    d = scene.d
    dver = ns.verlet_distance * d
    vmax = max(scene.max_wall_speed, scene.shear_rate * scene.height0)
    if vmax * dt > MAX_STEP_FRACTION * dver:
        raise SceneError(f"nscd.dt: {dt} s moves the walls {vmax * dt / d:.3g} d per step, more "
                         f"than {MAX_STEP_FRACTION} d_ver = {MAX_STEP_FRACTION * dver / d:.3g} d; "
                         "lower nscd.dt or raise nscd.verlet_distance")
    p = max(scene.pressure, scene.compression_pressure)
    if p * dt * dt / (scene.particles.density * d) >= dver:
        raise SceneError(f"nscd.dt: Sigma dt^2 / (rho_s d) = "
                         f"{p * dt * dt / (scene.particles.density * d):.3g} m >= d_ver")
    # fixed mode: neighbours approach at about gamma_e d on average, faster in
    # collisional flow (the velocity fluctuations exceed the mean shear there):
    # the bound carries FIXED_LIST_SAFETY on gamma_e d
    approach = FIXED_LIST_SAFETY * dt * scene.shear_rate * d    # per step [m]
    if ns.list_rebuild == "fixed" and ns.n_ver * approach >= dver:
        raise SceneError(f"nscd.n_ver: {FIXED_LIST_SAFETY:g} n_ver dt gamma_e d = "
                         f"{ns.n_ver * approach:.3g} m >= d_ver = {dver:.3g} m; lower nscd.n_ver "
                         "or use nscd.list_rebuild = \"adaptive\"")
    n_sup = -(-ns.n_super // ns.n_ver) * ns.n_ver  # super-list interval actually used
    if (ns.list_rebuild == "fixed"
            and n_sup * approach >= (ns.super_distance - ns.verlet_distance) * d):
        raise SceneError(f"nscd.n_super: {FIXED_LIST_SAFETY:g} n_super dt gamma_e d = "
                         f"{n_sup * approach:.3g} m >= d_super - d_ver = "
                         f"{(ns.super_distance - ns.verlet_distance) * d:.3g} m")
    if options is not None and any(s < 0 for s in options.export_fclib):
        raise SceneError("--export-fclib: steps must be >= 0")


def scene_params(scene, sample) -> Params:
    """The engine parameters of a scene (compression-stage values)."""
    ns = scene.nscd
    d = scene.d
    rho = scene.particles.density
    p = max(scene.pressure, scene.compression_pressure)
    vmax = max(scene.max_wall_speed, scene.shear_rate * scene.height0)
    return Params(
        dt=ns.dt, theta=ns.theta, tol=ns.tolerance, iter_min=ns.iter_min, iter_max=ns.iter_max,
        dver=ns.verlet_distance * d, mu_gg=scene.particles.friction, mu_gw=scene.wall_friction,
        e=scene.particles.restitution, activation=ns.activation, rebuild=ns.list_rebuild,
        n_ver=ns.n_ver, n_super=ns.n_super, dsuper=ns.super_distance * d,
        top_mass=scene.top_mass,
        top_force_y=-scene.compression_pressure * sample.length, vcap=scene.max_wall_speed,
        gravity=(0.0, -scene.loading.gravity), length=sample.length, h_ref=sample.height,
        strain_factor=2.0 if scene.walls.bottom == "counter" else 1.0, wall_speed=0.0,
        overlap_limit=OVERLAP_LIMIT_D * d,
        vel_limit=100.0 * (math.sqrt(p / rho) + vmax
                           + math.sqrt(2.0 * scene.loading.gravity * scene.height0)),
        settle_tol=scene.compression.settle_tolerance,
        # the settle rule of every engine: translational KE against 1/2 M v(h)^2,
        # v proportional to h, so the kernel takes the scale at h = 1 m times h^2
        settle_scale=settle_ke_scale(scene, sample, rho, 1.0),
        settle_steps=max(1, int(round(SETTLE_WINDOW_S / ns.dt))),
        max_time=scene.compression_max_time, series_every=scene.run.series_every,
        relax=scene.nscd.relax, extrap_every=scene.nscd.extrapolate_every,
        threaded=scene.nscd.threads > 1, threads=scene.nscd.threads,
        warm_start=scene.nscd.warm_start,
        accel=ACCELERATIONS[scene.nscd.acceleration], accel_mem=scene.nscd.anderson_memory,
        contact_order=CONTACT_ORDERS[scene.nscd.contact_order],
        stabilisation=STABILISATIONS[scene.nscd.stabilisation])


def build_system(scene, sample=None) -> System:
    """The system of a scene at the start of compression (grains at rest)."""
    sample = make_sample(scene) if sample is None else sample
    params = scene_params(scene, sample)
    nb, nt = len(sample.bottom_wall), len(sample.top_wall)
    walls = np.vstack([sample.bottom_wall, sample.top_wall])
    wid = np.concatenate([np.zeros(nb, np.int64), np.ones(nt, np.int64)])
    return solver.make_system(sample.position, sample.radius, scene.particles.density, params,
                              wall_centres=walls, wall_radius=sample.wall_radius, wall_id=wid)


#: [nscd] keys that act in the shear stage only (not part of the compression key)
SHEAR_ONLY_KEYS = ("checkpoint_every", "cap_fraction_limit")


def compression_physics(scene, sample) -> dict:
    """What decides the compressed state besides the sample and the load (the
    compression store's key, :func:`xval.compression_store.key_inputs`): the
    [nscd] settings but the shear-only ones (dt, tolerance, restitution through
    the kernel parameters, the solver and its lists), the kernel parameters of
    the compression stage (:func:`scene_params`; without ``vel_limit``, a
    failure bound that follows the shear rate) and this module's settle window
    and overlap bound."""
    par = dataclasses.asdict(scene_params(scene, sample))
    par.pop("vel_limit", None)
    ns = {k: v for k, v in scene.to_dict()["nscd"].items() if k not in SHEAR_ONLY_KEYS}
    if scene.nscd.stabilisation == "none":  # the keys of the runs stored before the option
        par.pop("stabilisation", None)
        ns.pop("stabilisation", None)
    if par.get("accel") == 0 and par.get("contact_order") == 0:  # (nscd.acceleration, contact_order)
        for k in ("accel", "accel_mem", "accel_every", "contact_order"):
            par.pop(k, None)
    return {"nscd": ns, "params": par, "settle_window_s": SETTLE_WINDOW_S,
            "overlap_limit_d": OVERLAP_LIMIT_D}


def _key_versions(versions: dict) -> dict:
    """The versions that decide the bits (xval, numba, numpy; not h5py or the platform)."""
    return {k: versions.get(k) for k in ("engine", "xval", "numpy", "numba", "python")}


#: the store entry's files (a checkpoint at the end of compression, the trajectory up to it)
STORE_STATE = "state.npz"
STORE_TRAJECTORY = "trajectory.h5"
#: the last step's contact geometry (not state: each step recomputes it), stored too
#: because the shear's first frame reports it (System.contacts)
FRAME_ARRAYS = ("cnx", "cny", "cgap", "cdist", "ctype")


def _store_compression(store, key: str, inputs: dict, s: System, meta: dict,
                       writer: TrajectoryWriter, out_dir: Path, facts: dict) -> str | None:
    """Store the end-of-compression state (a checkpoint of it) and the trajectory
    written so far; returns None, or the reason it could not be stored (the run
    goes on: the store is an optimisation)."""
    from xval.compression_store import StoreError
    tmp = out_dir / (STORE_STATE + ".tmp")
    try:
        m = dict(meta, n_frames=writer.n_frames, n_series=writer.n_series,
                 n_solver_steps=writer.table_rows(SOLVER_STEPS_TABLE))
        writer.f.flush()
        _save_checkpoint(tmp, s, m, {k: getattr(s, k)[:s.nc].copy() for k in FRAME_ARRAYS})
        store.put(key, inputs, "nscd", {STORE_STATE: tmp, STORE_TRAJECTORY: out_dir / "trajectory.h5"},
                  facts)
        return None
    except (OSError, StoreError) as e:
        return f"{type(e).__name__}: {e}"
    finally:
        tmp.unlink(missing_ok=True)


def _restore_compression(entry, s: System, meta: dict, scene, sample, versions: dict,
                         traj_path: Path) -> TrajectoryWriter:
    """Start from a stored compression: its state into ``s`` and ``meta``, its
    trajectory copied to ``traj_path`` with this run's header; returns the writer."""
    from xval.compression_store import restamp_trajectory
    state, m = _load_checkpoint(entry.file(STORE_STATE))
    meta.update({k: (v.item() if hasattr(v, "item") else v) for k, v in m.items()})
    s.load_state(state)
    with np.load(entry.file(STORE_STATE)) as z:
        for k in FRAME_ARRAYS:
            a = z[f"extra_{k}"]
            getattr(s, k)[:len(a)] = a
    tmp = traj_path.with_name(traj_path.name + ".tmp")
    shutil.copyfile(entry.file(STORE_TRAJECTORY), tmp)
    restamp_trajectory(tmp, scene, sample, "nscd", versions)
    os.replace(tmp, traj_path)
    return TrajectoryWriter.reopen(traj_path, int(meta["n_frames"]), int(meta["n_series"]),
                                   tables={SOLVER_STEPS_TABLE: int(meta["n_solver_steps"])})


# --------------------------------------------------------------------------
# outputs
# --------------------------------------------------------------------------

#: shear steps before the share of steps at the sweep cap is judged
CAP_CHECK_MIN_STEPS = 500


def check_cap_fraction(s: solver.System, ns) -> None:
    """Stop (PhysicalFailure: exit 1) when more than ``nscd.cap_fraction_limit`` of
    the shear steps so far ended at ``nscd.iter_max`` unconverged (from
    CAP_CHECK_MIN_STEPS shear steps on): such a run's impulses are not the
    contact law's (docs/spec/interfaces.md: non-convergence beyond an allowed bound)."""
    n = float(s.ACC[K.A_STEPS])
    cap = float(s.ACC[K.A_CAP])
    if n >= CAP_CHECK_MIN_STEPS and cap > ns.cap_fraction_limit * n:
        raise PhysicalFailure(
            f"nscd: {cap / n:.0%} of the {int(n)} shear steps so far ended unconverged at "
            f"nscd.iter_max = {ns.iter_max} (tolerance {ns.tolerance:g}), more than "
            f"nscd.cap_fraction_limit = {ns.cap_fraction_limit:g}: raise nscd.iter_max or "
            f"nscd.tolerance (nscd.cap_fraction_limit = 1 shears on regardless)")


def _write_series(writer: TrajectoryWriter, res: solver.AdvanceResult) -> None:
    S = res.series
    if len(S) == 0:
        return
    cols = dict(
        stage=S[:, K.S_STAGE], strain=S[:, K.S_STRAIN], h=S[:, K.S_H], top_y=S[:, K.S_TOP_Y],
        top_vy=S[:, K.S_TOP_VY], wall_force_top=S[:, [K.S_WFT_X, K.S_WFT_Y]],
        wall_force_bottom=S[:, [K.S_WFB_X, K.S_WFB_Y]], kinetic_energy=S[:, K.S_KE],
        stress_contact=S[:, [K.S_SXX, K.S_SYY, K.S_SXY]],
        kinetic_energy_total=S[:, K.S_KE_TOT], work_drive=S[:, K.S_W_DRIVE],
        work_external=S[:, K.S_W_EXT], energy_dissipated=S[:, K.S_DISS],
        energy_elastic=np.zeros(len(S)))
    # the core's names: every engine's series columns and NSCD's own energy columns
    assert cols.keys() == SERIES_COLUMNS.keys() | set(NSCD_SERIES_COLUMNS), sorted(cols)
    writer.write_series(res.series_step, S[:, K.S_TIME], **cols)


def _write_solver_steps(writer: TrajectoryWriter, res: solver.AdvanceResult, stage: int) -> None:
    cols = solver.solver_step_columns(res.solver_steps)
    units = {k: u for k, (_, _, u) in solver.SOLVER_STEP_COLUMNS.items() if u}
    step, t = cols.pop("step"), cols.pop("time")
    writer.write_table(SOLVER_STEPS_TABLE, step, t, units=units,
                       stage=np.full(len(step), stage, np.int8), **cols)


def chunk_steps(prev_steps: int, prev_seconds: float, target_s: float | None = None,
                most: int | None = None) -> int:
    """Steps of the next kernel call: the previous call's rate times the target
    wall time (``CHUNK_SECONDS``), clamped to [1, ``CHUNK_STEPS``]; ``CHUNK_FIRST``
    before any call."""
    target_s = CHUNK_SECONDS if target_s is None else target_s
    most = CHUNK_STEPS if most is None else most
    if prev_steps <= 0:
        return max(1, min(most, CHUNK_FIRST))
    if prev_seconds <= 0.0:
        return max(1, most)
    return max(1, min(most, int(prev_steps * target_s / prev_seconds)))


def window_pairs(s: System, strain: float, z_window: float, observed_from: float,
                 eps: float = 0.0) -> tuple[np.ndarray, np.ndarray] | None:
    """The frame's window pairs (``TrajectoryWriter.write_frame``): the distinct pairs
    with r_n > 0 at some step whose strain lies in (strain - z_window, strain], from
    the system's window records; None when the window starts before
    ``observed_from`` (the shear start or the resume strain of this process, less
    ``eps``, the frame schedule's round-off) [-]."""
    if observed_from > strain - z_window + eps:
        return None
    i, j, at = s.window_records()
    keep = at > strain - z_window
    return i[keep], j[keep]


def _write_frame(writer: TrajectoryWriter, s: System, stage: int,
                 window: tuple[np.ndarray, np.ndarray] | None = None) -> None:
    c = s.contacts()
    writer.write_frame(
        step=s.step, time=s.time, strain=s.strain, stage=stage, position=s.x, velocity=s.v,
        angular_velocity=s.w, bottom_shift=s.wshift[0], top_shift=s.wshift[1],
        bottom_velocity=s.wvel[0], top_velocity=s.wvel[1],
        contacts={"i": c["i"], "j": c["j"], "force": c["force"], "branch": c["branch"],
                  "active": c["active"]}, window_pairs=window)


def _save_checkpoint(path: Path, s: System, meta: dict, extra: dict | None = None) -> None:
    arrays = {f"state_{k}": v for k, v in s.state().items()}
    for k, v in meta.items():
        arrays[f"meta_{k}"] = np.asarray(v)
    for k, v in (extra or {}).items():
        arrays[f"extra_{k}"] = np.asarray(v)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as fh:
        fh.write(buf.getvalue())
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def _load_checkpoint(path: Path) -> tuple[dict, dict]:
    with np.load(path) as z:
        state = {k[6:]: z[k] for k in z.files if k.startswith("state_")}
        meta = {k[5:]: z[k][()] for k in z.files if k.startswith("meta_")}
    return state, meta


# --------------------------------------------------------------------------
# the run
# --------------------------------------------------------------------------

def _set_shear(s: System, scene, h0: float, v: float | None = None) -> float:
    """Switch the system to the shear stage; returns the wall speed v [m/s]
    (``v``: the run's stored speed, on a resume or an extension; else from h0)."""
    v = scene.wall_speed(h0) if v is None else float(v)
    p = s.params
    p.wall_speed = v
    p.top_force_y = -scene.pressure * p.length
    p.vcap = math.inf
    s.wvel[1, 0] = v
    s.wvel[0, 0] = -v if scene.walls.bottom == "counter" else 0.0
    return v


#: the final checkpoint's window records (System.window_records) and the strain they start from
WINDOW_META = ("window_i", "window_j", "window_s", "window_from")


def _with_window(meta: dict, s: System, window_from: float | None) -> dict:
    """``meta`` with the window records of ``s`` and the strain they start from
    (NaN before the shear), for a checkpoint (WINDOW_META)."""
    wi, wj, ws = s.window_records()
    return dict(meta, window_i=wi, window_j=wj, window_s=ws,
                window_from=math.nan if window_from is None else window_from)


def extends(scene, strain: float) -> bool:
    """Whether ``scene``'s run.strain lies past a finished run's ``strain``, so that a
    --resume extends the run instead of returning its result."""
    return float(scene.run.strain) > float(strain)


def _end_frame_off_grid(traj_path: Path, n_frames: int, k_frame: int, out_every: float) -> bool:
    """Whether the last of a finished run's ``n_frames`` frames is its end frame off
    the frame grid (written at run.strain after grid frame ``k_frame - 1``), from
    the trajectory (for a final checkpoint without ``end_frame_extra``)."""
    import h5py
    with h5py.File(traj_path, "r") as f:
        strain = f["frames/strain"][:n_frames]
        stage = f["frames/stage"][:n_frames]
    grid = (k_frame - 1) * out_every - 1e-9 * out_every
    return n_frames >= 2 and stage[-2] == STAGE_SHEAR and strain[-2] >= grid


def _begin_extension(s: System, meta: dict, traj_path: Path, scene) -> None:
    """Turn a finished run's final checkpoint (loaded into ``s`` and ``meta``) back
    into its shear stage, to go on to a longer run.strain as if it had been asked
    from the start: the run's end frame is dropped when it lies off the frame grid
    (a longer run has no frame there; the system state is the same, chunk ends
    never change it). The window records come back as on every resume
    (:func:`_restore_window`)."""
    meta["stage"] = STAGE_SHEAR
    extra = meta.get("end_frame_extra")
    if extra is None:
        extra = _end_frame_off_grid(traj_path, int(meta["n_frames"]), int(meta["k_frame"]),
                                    scene.run.output_every)
    if extra:
        meta["n_frames"] = int(meta["n_frames"]) - 1


def _restore_window(s: System, saved: dict) -> float | None:
    """The window records a shear checkpoint saved (``saved``: its WINDOW_META
    entries) back into ``s``; returns the strain they start from (the run's shear
    start or first resume without records), or None when the checkpoint has none
    (then the records start at the resume: frames whose window reaches back past
    it record no pairs). The list slots' marks are not saved: a pair seen again
    gets a new record, which leaves the set of pairs in every window unchanged."""
    if "window_i" not in saved or not math.isfinite(float(saved["window_from"])):
        return None
    wi, wj, ws = (np.asarray(saved[k]) for k in ("window_i", "window_j", "window_s"))
    k = len(wi)
    s.wcount[0] = 0
    if k > len(s.wpi):
        s.grow_window(k)
    s.wpi[:k], s.wpj[:k], s.wps[:k] = wi, wj, ws
    s.wcount[0] = k
    s.wmark[:] = 0
    return float(saved["window_from"])


def run(scene, out_dir: Path, options: RunOptions | None = None) -> EngineResult:
    """Run the scene's compression and shear; write ``out_dir/trajectory.h5``.

    Args:
        scene (xval.scene.Scene): the scene.
        out_dir (pathlib.Path): run directory (created if needed).
        options (RunOptions): resume / export_fclib / quiet.

    Returns:
        EngineResult: engine facts of the shear stage (solver statistics,
        overlaps in units of d over every shear step, versions).

    Raises:
        PhysicalFailure: NaN, runaway velocity or interpenetration (the
            trajectory is closed incomplete, the last checkpoint kept).
        KeyboardInterrupt: re-raised after closing the trajectory unfinished.
    """
    options = options or RunOptions()
    check(scene, options)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    traj_path = out_dir / "trajectory.h5"
    ckpt_path = out_dir / CHECKPOINT_NAME
    sample = make_sample(scene)
    s = build_system(scene, sample)
    versions = {**base_versions(), "engine": "nscd"}
    d = scene.d
    ns = scene.nscd
    prog = Progress(quiet=options.quiet)

    meta = {"stage": STAGE_COMPRESSION, "h0": math.nan, "wall_speed": 0.0, "k_frame": 0,
            "k_ckpt": 1, "shear_start_step": -1, "n_frames": 0, "n_series": 0, "n_solver_steps": 0,
            "compression_time_s": 0.0, "wall_time_s": 0.0, "compression_record": "{}"}
    resumed = bool(options.resume and ckpt_path.exists() and traj_path.exists())
    # the compression store: a stored compression of this key, or its lock until
    # this run has stored its own (released at the end of compression or on failure)
    store_lock = contextlib.ExitStack()
    store = entry = None
    comp: dict = {}
    if not resumed and options.compression_cache:
        from xval.compression_store import CompressionStore, StoreError, compression_key, key_inputs
        store = CompressionStore(options.compression_cache)
        key_in = key_inputs(scene, "nscd", compression_physics(scene, sample), _key_versions(versions))
        key = compression_key(key_in)
        t_look = time.perf_counter()
        try:
            entry, refused = store.get(key)
            if entry is None:
                store_lock.enter_context(store.lock(key))
                entry, again = store.get(key)      # stored by another run while this one waited
                refused = refused or again
                if entry is not None:
                    store_lock.close()
            comp = {"reused": entry is not None, "key": key, "store": str(store.root),
                    "refused": refused, "stored_time_s": None, "restore_time_s": None}
        except (OSError, StoreError) as e:      # an unusable store: run without it
            store_lock.close()
            store = entry = None
            comp = {"reused": False, "key": key, "store": options.compression_cache,
                    "store_error": f"{type(e).__name__}: {e}"}
            if not options.quiet:
                sys.stderr.write(f"nscd: compression store not used ({comp['store_error']})\n")
    extension = False   # an extension of a finished run (_begin_extension)
    window_from = None  # the strain the restored window records start from
    if resumed:
        state, m = _load_checkpoint(ckpt_path)
        win_saved = {k: m.pop(k) for k in WINDOW_META if k in m}
        meta.update({k: (v.item() if hasattr(v, "item") else v) for k, v in m.items()})
        s.load_state(state)
        comp = json.loads(str(meta.get("compression_record", "{}")))
        if meta["stage"] == STAGE_DONE:
            if not extends(scene, s.strain):  # finished; only the caller's summary was missing
                return _result(s, meta, scene, versions, comp)
            _begin_extension(s, meta, traj_path, scene)
            extension = True
        if meta["stage"] == STAGE_SHEAR:
            _set_shear(s, scene, float(meta["h0"]), meta["wall_speed"])
            window_from = _restore_window(s, win_saved)
        writer = TrajectoryWriter.reopen(traj_path, int(meta["n_frames"]), int(meta["n_series"]),
                                         tables={SOLVER_STEPS_TABLE: int(meta["n_solver_steps"])})
    elif entry is not None:
        writer = _restore_compression(entry, s, meta, scene, sample, versions, traj_path)
        comp["stored_time_s"] = float(meta["compression_time_s"])
        meta["compression_time_s"] = comp["restore_time_s"] = time.perf_counter() - t_look
    else:
        writer = TrajectoryWriter.create(traj_path, scene, sample, engine="nscd", versions=versions)
    meta["compression_record"] = json.dumps(comp)

    n_ckpt = [0]

    def checkpoint():
        meta["n_frames"] = writer.n_frames
        meta["n_series"] = writer.n_series
        meta["n_solver_steps"] = writer.table_rows(SOLVER_STEPS_TABLE)
        _save_checkpoint(ckpt_path, s, _with_window(meta, s, window_from))
        if meta["stage"] == STAGE_SHEAR:
            n_ckpt[0] += 1
            if _INTERRUPT_AFTER_CHECKPOINTS is not None and n_ckpt[0] >= _INTERRUPT_AFTER_CHECKPOINTS:
                raise KeyboardInterrupt("test interruption after a checkpoint")

    exports = sorted(set(int(k) for k in options.export_fclib))
    rate = [0, 0.0]  # steps and wall seconds of the last kernel call

    def advance(nsteps: int, **kw) -> solver.AdvanceResult:
        """One kernel call of at most nsteps steps sized by chunk_steps; its series
        rows and solver record written."""
        stage = STAGE_SHEAR if kw.get("stage") == K.STAGE_SHEAR else STAGE_COMPRESSION
        t = time.perf_counter()
        try:
            res = solver.advance(s, min(nsteps, chunk_steps(*rate)), **kw)
        except PhysicalFailure as e:  # keep the rows up to the failed step
            _write_series(writer, e.partial)
            _write_solver_steps(writer, e.partial, stage)
            raise
        rate[:] = [res.steps, time.perf_counter() - t]
        _write_series(writer, res)
        _write_solver_steps(writer, res, stage)
        raise_if_interrupted()  # a Ctrl-C whose KeyboardInterrupt was swallowed somewhere
        return res

    try:
        # ---- compression ------------------------------------------------
        if meta["stage"] == STAGE_COMPRESSION:
            if entry is None:            # compress (else: restored from the store)
                t0 = time.perf_counter() - float(meta["compression_time_s"])
                prog.reset()
                while True:
                    # checkpoints every COMPRESSION_CHECKPOINT_STEPS steps exactly
                    k_left = (COMPRESSION_CHECKPOINT_STEPS
                              - s.IS[K.IS_STAGE_STEPS] % COMPRESSION_CHECKPOINT_STEPS)
                    res = advance(int(k_left), stage=K.STAGE_COMPRESSION)
                    meta["compression_time_s"] = time.perf_counter() - t0
                    h = s.params.h_ref + s.wshift[1, 1] - s.wshift[0, 1]
                    prog.update("compress", s.FS[K.FS_STAGE_TIME], scene.compression_max_time,
                                s.step, f"h {h / d:.2f} d  vy {s.wvel[1, 1]:+.2e} m/s")
                    if res.code == K.RC_SETTLED:
                        break
                    if s.IS[K.IS_STAGE_STEPS] % COMPRESSION_CHECKPOINT_STEPS == 0:
                        checkpoint()
                prog.done()
            h0 = float(s.params.h_ref + s.wshift[1, 1] - s.wshift[0, 1])
            # the kernel ends the stage when settled or at compression.max_time
            settled = bool(s.IS[K.IS_SETTLE] >= s.params.settle_steps)
            meta["compression_settled"] = settled
            if store is not None and entry is None:
                why = _store_compression(store, comp["key"], key_in, s, meta, writer, out_dir, {
                    "steps": int(s.step), "time": float(s.FS[K.FS_STAGE_TIME]), "h0": h0,
                    "settled": settled, "compression_time_s": float(meta["compression_time_s"])})
                store_lock.close()
                if why is not None:
                    comp["store_error"] = why
                    if not options.quiet:
                        sys.stderr.write(f"nscd: compression not stored ({why})\n")
                meta["compression_record"] = json.dumps(comp)
            if not settled and scene.run.unsettled == "stop":
                ke = 0.5 * float(np.sum(s.v * s.v / s.inv_m[:, None]))
                raise PhysicalFailure(unsettled_message(
                    "nscd", scene, h0, abs(float(s.wvel[1, 1])) / h0,
                    ke / (s.params.settle_scale * h0 * h0), sample=sample,
                    elapsed=float(s.FS[K.FS_STAGE_TIME])))
            meta["h0"] = h0
            meta["wall_speed"] = _set_shear(s, scene, h0)
            meta["stage"] = STAGE_SHEAR
            meta["shear_start_step"] = s.step
            s.FS[K.FS_STRAIN] = 0.0
            s.FS[K.FS_STAGE_TIME] = 0.0
            s.IS[K.IS_STAGE_STEPS] = 0
            s.ACC[:] = 0.0
            s.FS[K.FS_W_PROJ] = 0.0   # the projection's work: the shear's (0 without it)
            if ns.stabilisation != "none":  # the walls move now: project for their velocities
                _project_now(s)
            writer.set_attrs(h0=h0, wall_speed=meta["wall_speed"], nscd_compression_steps=s.step,
                             compression_settled=settled)
            _write_frame(writer, s, STAGE_SHEAR)
            meta["k_frame"] = 1
            checkpoint()

        # ---- shear ----------------------------------------------------------
        total = scene.run.strain
        out_every = scene.run.output_every
        ck_every = ns.checkpoint_every
        eps = 1e-9 * out_every
        z_window = scene.run.z_window
        # the window records start here (shear start or resume; an extension keeps
        # its run's records and their start)
        observed_from = s.strain if window_from is None else window_from
        window_from = observed_from   # what the checkpoints save from here on
        every = scene.run.z_window_every

        def recorded(k: int) -> bool:
            """Whether frame k (target strain k output_every) gets a window record
            (every run.z_window_every-th frame of the grid, as in the MD protocol)."""
            return every <= 1 or k % every == 0

        def window_start(k: int) -> float:
            """The strain after which steps record, for the first recorded frame at or
            after frame k (the end frame at run.strain when it is recorded; inf when
            none is left) [-]."""
            kk = k if every <= 1 else -(-k // every) * every
            if kk * out_every <= total + eps:
                return kk * out_every - eps - z_window
            k_end = round(total / out_every)
            return total - eps - z_window if k >= k_end and recorded(k_end) else math.inf
        if extension:  # the records a run to this total would keep now
            s.keep_window_records(window_start(meta["k_frame"]))
        t0 = time.perf_counter() - float(meta["wall_time_s"])
        prog.reset()
        steps0 = s.IS[K.IS_STAGE_STEPS]
        meta["end_frame_extra"] = 0
        while s.strain < total:
            next_frame = meta["k_frame"] * out_every - eps
            # the steps of the next recorded frame's window record their force-carrying
            # pairs (a frame is written at the first step at or past min(k out_every,
            # total) - eps)
            track_from = window_start(meta["k_frame"])
            next_ckpt = meta["k_ckpt"] * ck_every - eps
            stop = min(next_frame, next_ckpt, total)
            nsteps = CHUNK_STEPS  # at most; advance() sizes the call
            k_stage = int(s.IS[K.IS_STAGE_STEPS])
            pending = [e for e in exports if e >= k_stage]
            if pending:
                if pending[0] == k_stage:
                    _export_fclib(s, out_dir, k_stage)
                nxt = [e for e in pending if e > k_stage]
                if nxt:
                    nsteps = min(nsteps, nxt[0] - k_stage)
            res = advance(nsteps, stage=K.STAGE_SHEAR, strain_stop=stop, track_from=track_from)
            meta["wall_time_s"] = time.perf_counter() - t0
            check_cap_fraction(s, ns)
            done_frame = False
            while s.strain >= meta["k_frame"] * out_every - eps:
                if not done_frame:
                    win = (window_pairs(s, s.strain, z_window, observed_from, eps)
                           if recorded(meta["k_frame"]) else None)
                    _write_frame(writer, s, STAGE_SHEAR, win)
                    done_frame = True
                meta["k_frame"] += 1
            if s.strain >= total and not done_frame:
                win = (window_pairs(s, s.strain, z_window, observed_from, eps)
                       if recorded(round(total / out_every)) else None)
                _write_frame(writer, s, STAGE_SHEAR, win)
                done_frame = True
                meta["end_frame_extra"] = 1   # off the frame grid (an extension drops it)
            if done_frame:  # keep only what the next recorded frame's window may need
                s.keep_window_records(window_start(meta["k_frame"]))
            ck = False
            while s.strain >= meta["k_ckpt"] * ck_every - eps:
                meta["k_ckpt"] += 1
                ck = True
            if ck and s.strain < total:
                checkpoint()
            st = SolverStats.from_system(s)
            el = meta["wall_time_s"]
            prog.update("shear", s.strain, total, int(s.IS[K.IS_STAGE_STEPS] - steps0),
                        f"sweeps {st.sweeps_mean:5.1f}  cap {100 * st.cap_fraction:4.1f}%  "
                        f"{el:6.0f}s")
        prog.done()
        meta["wall_time_s"] = time.perf_counter() - t0
        meta["n_frames"] = writer.n_frames
        meta["n_series"] = writer.n_series
        meta["n_solver_steps"] = writer.table_rows(SOLVER_STEPS_TABLE)
        writer.finish()
        # the final checkpoint lets --resume return this result if the caller's
        # summary step was interrupted, and extend the run to a longer strain (with
        # the window records and their start, which a run going on would keep)
        meta["stage"] = STAGE_DONE
        _save_checkpoint(ckpt_path, s, _with_window(meta, s, window_from))
    except (KeyboardInterrupt, PhysicalFailure):
        writer.close()
        raise
    finally:
        store_lock.close()
    return _result(s, meta, scene, versions, comp)


def _result(s: System, meta: dict, scene, versions: dict, compression: dict | None = None
            ) -> EngineResult:
    st = SolverStats.from_system(s)
    d = scene.d
    return EngineResult(
        steps=int(s.IS[K.IS_STAGE_STEPS]), strain=s.strain, wall_time_s=float(meta["wall_time_s"]),
        compression_time_s=float(meta["compression_time_s"]), h0=float(meta["h0"]),
        wall_speed=float(meta["wall_speed"]), max_overlap=st.max_overlap / d,
        mean_overlap=float(st.mean_overlap / d), overlap_sampling="every step",
        solver={**_solver_dict(st, scene, int(meta["shear_start_step"])), **_stabilisation(s, scene)},
        versions=versions,
        engine_physics=engine_physics(scene), not_honoured=not_honoured(scene),
        compression={**max_time_record(scene), **(compression or {})})


def _project_now(s: System) -> None:
    """The position projection of the end of a step, run once outside a step: at the
    start of the shear, whose wall velocities the last compression step's projection
    of the next mid-step configuration did not know (without it the first shear
    step's overlap was 0.005-0.01 d on the headline scene at dt 1e-3-2e-3 s, every
    later one below 0.0012 d)."""
    from .kernels.project import project_positions
    P, IP = s.params.to_arrays(K.STAGE_SHEAR)
    g, wl, cl, _, _ = s.kernel_state(P, IP)
    project_positions(g, wl, cl, s.nc, P, IP, s.FS, s.ACC)


def _stabilisation(s: System, scene) -> dict:
    """The position projection's record (summary solver keys; none without it): its
    work against the external forces in the shear [J/m] (the energy it put into
    the load's potential, which the balance of the velocities does not see), the
    same per unit of the walls' drive work, its sweeps per step and its largest
    displacement of a body [d]."""
    if scene.nscd.stabilisation == "none":
        return {}
    n = max(float(s.ACC[K.A_STEPS]), 1.0)
    return {"stabilisation": scene.nscd.stabilisation,
            "projection_work": float(s.FS[K.FS_W_PROJ]),
            "projection_sweeps_mean": float(s.ACC[K.A_PROJ_SWEEPS]) / n,
            "projection_max_displacement": float(s.ACC[K.A_PROJ_MAX]) / scene.d}


def engine_physics(scene) -> dict:
    """The physics this engine ran (summary.json ``engine_physics``, read by the
    comparison): rigid disks, disc inertia, the time scheme and its solver."""
    ns = scene.nscd
    return {
        "contact_model": "rigid (non-smooth): Signorini + Coulomb, impulsive",
        "stiffness": "infinite (no kappa)",
        "inertia": "disc", "inertia_factor": 0.5,          # I = 0.5 m r^2
        "dt": ns.dt, "theta": ns.theta,
        "friction": scene.particles.friction, "wall_friction": scene.wall_friction,
        "restitution": scene.particles.restitution,
        "restitution_model": "Newton, u_n + e min(u_n^-, 0) >= 0 on contacts closed at the "
                             "mid-step configuration (u_n^- at the start of the step)",
        "activation": ns.activation,
        "activation_rule": ("gap-aware: g_h > 0 gives u_n >= -g_h / (theta dt)" if ns.activation == "gap"
                            else "closed: only candidates with g_h <= 0 enter"),
        "top_wall": {"mass": scene.top_mass, "x": "imposed", "y": "unknown of the solve",
                     "rotation": "none"},
        "solver": "nonlinear Gauss-Seidel, exact 2x2 local solves",
        "tolerance": ns.tolerance, "iter_min": ns.iter_min, "iter_max": ns.iter_max,
        "relax": ns.relax, "extrapolate_every": ns.extrapolate_every, "threads": ns.threads,
        "warm_start": ns.warm_start,
        "list_rebuild": ns.list_rebuild, "verlet_distance_d": ns.verlet_distance,
        **({} if ns.acceleration == "aitken" and ns.contact_order == "list" else {
            "acceleration": ns.acceleration, "anderson_memory": ns.anderson_memory,
            "contact_order": ns.contact_order}),
        **({} if ns.stabilisation == "none" else {
            "stabilisation": ns.stabilisation,
            "stabilisation_rule": "positions projected after every step onto g >= 0 (normal "
                                  "Delassus blocks, no friction, velocities untouched) at "
                                  + ("the next mid-step configuration" if ns.stabilisation
                                     == "projection" else "x(t+dt)")}),
    }


def not_honoured(scene) -> list[dict]:
    """Scene keys this engine runs otherwise than asked (summary.json ``not_honoured``).

    With the gap-aware activation a contact that closes within a step loses the
    restitution of that impact (its approach is absorbed when the gap closes),
    so e > 0 is honoured only at contacts already closed at the mid-step
    configuration. Keys of other engines (``md.*``) are not this engine's.
    """
    e = scene.particles.restitution
    if e > 0.0 and scene.nscd.activation == "gap":
        return [{"key": "particles.restitution", "asked": e,
                 "used": f"{e} at contacts closed at the mid-step configuration, 0 at contacts "
                         "closing within a step (nscd.activation = \"gap\"; use \"closed\")"}]
    return []


def _solver_dict(st: SolverStats, scene, shear_start_step: int) -> dict:
    ns = scene.nscd
    d = {k: (float(v) if isinstance(v, (float, np.floating)) else int(v))
         for k, v in st.to_dict().items()}
    d["max_overlap"] = d["max_overlap"] / scene.d
    d["mean_overlap"] = d["mean_overlap"] / scene.d
    d.update({
        "overlap_unit": "d", "overlap_sampling": "every step (shear stage, mid-step configuration)",
        "criterion": "sqrt(sum|r_k - r_(k-1)|^2 / sum|r_k|^2) <= tolerance after >= iter_min sweeps",
        "residual": "natural-map Coulomb residual sqrt(sum W_nn^2 |r - P_K(r - u~/W_nn)|^2) / |q_F|, "
                    "u~ De Saxce's modified velocity, q the free local velocity (normal shifted), "
                    "q_F its part over the contacts with q_n < 0 or r_n > 0 (floored at 1e-6 |q|) "
                    "(nscd.local_problem.residual, also the FCLIB export's)",
        "tolerance": ns.tolerance, "iter_min": ns.iter_min, "iter_max": ns.iter_max,
        "dt": ns.dt, "theta": ns.theta, "activation": ns.activation,
        "list_rebuild": ns.list_rebuild, "compression_steps": shear_start_step,
        "relax": ns.relax, "extrapolate_every": ns.extrapolate_every, "threads": ns.threads,
        "warm_start": ns.warm_start,
    })
    return d


def _export_fclib(s: System, out_dir: Path, k_stage: int) -> None:
    """Write the local problem of shear step ``k_stage`` (about to run) as FCLIB."""
    from .export import export_step
    export_step(s, out_dir, k_stage)
