"""The LAMMPS engine contract: :func:`check` and :func:`run` (the driver in a
subprocess, then the restitution check), and the run's ``engine_physics``."""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

from xval.compression_store import max_time_record
from xval.engine_api import EngineError, EngineResult, PhysicalFailure, RunOptions, base_versions
from xval.sample import make_sample
from xval.scene import MD_MAX_DT_FRACTION, SceneError

from ..common import CHECKPOINT_FILE, OVERLAP_SAMPLING, resume_checkpoint
from ..mapping import (SoftContactParameters, check_top_wall_time_step, data_file_text,
                       protocol_timings, soft_contact_parameters, solver_facts)
from .input import (BOTTOM_MASS_FACTOR, DATA_FILE, ENGINE, ERROR_FILE, INPUT_FILE, JOB_FILE,
                    RESULT_FILE, input_script)
from .launch import available, lammps_version, mpiexec_path
from .restitution import measure_restitution

__all__ = ["check", "run", "engine_physics", "driver_command"]


def engine_physics(params: SoftContactParameters, e_check: list[dict]) -> dict:
    """What LAMMPS actually runs (``EngineResult.engine_physics``)."""
    e = [r["e_measured"] for r in e_check]
    return {"engine": ENGINE, "inertia": params.inertia, "inertia_factor": params.inertia_factor,
            "dt": params.dt, "t_c": params.t_c, "dt_fraction": params.dt_fraction,
            "kappa": params.kappa, "k_n": params.k_n, "k_t_ratio": params.k_t / params.k_n,
            "normal_damping": ("coeff_restitution (one zeta for every pair)"
                               if params.damping == "restitution" else "mass_velocity (eta_n0 m_eff)"),
            "tangential_damping_ratio": params.tangential_damping_ratio,
            "limit_damping": params.limit_damping,
            "e_target": params.restitution, "e_measured": e_check,
            "e_measured_min": min(e), "e_measured_max": max(e),
            "top_wall": f"fix rigid single, mass {params.top_mass!r} kg/m, v_x imposed, free in y",
            "bottom_wall": f"no integrator, {BOTTOM_MASS_FACTOR:g} x disk mass, imposed velocity"}



def check(scene, options: RunOptions) -> None:
    """Engine-specific input checks (before anything is written).

    Raises:
        SceneError: an unsupported md setting, or dt_fraction above the bound.
    """
    if scene.md.dt_fraction > MD_MAX_DT_FRACTION:
        raise SceneError(f"md.dt_fraction: {scene.md.dt_fraction} exceeds the stability bound "
                         f"{MD_MAX_DT_FRACTION} of t_c")
    if scene.loading.gravity != 0.0:
        raise SceneError("loading.gravity: the LAMMPS pipeline runs the shear cell without gravity")
    params = soft_contact_parameters(scene, ENGINE)  # raises for md.model = hertz
    if not math.isfinite(params.dt) or params.dt <= 0:
        raise SceneError("md.dt_fraction: gives no finite time step")
    check_top_wall_time_step(scene, params)
    if options.mpi < 1:
        raise SceneError("--mpi: must be >= 1")
    if options.mpi > 1:
        try:
            mpiexec_path()
        except EngineError as e:
            raise SceneError(f"--mpi: {e}") from None


def _engine_versions() -> dict:
    v = base_versions()
    v["engine"] = ENGINE
    v["engine_version"] = lammps_version()
    try:
        from importlib import metadata
        v["lammps_python"] = metadata.version("lammps")
        v["mpich"] = metadata.version("mpich")
    except Exception:  # noqa: BLE001
        pass
    return v


def driver_command(out_dir: Path, mpi: int) -> list[str]:
    """The subprocess command line of the driver (1 rank, or mpiexec -n N)."""
    cmd = [sys.executable, "-m", "md_reference.lammps.driver", str(out_dir)]
    if mpi > 1:
        cmd = [str(mpiexec_path()), "-n", str(mpi)] + cmd
    return cmd


def _remove_intermediates(out: Path) -> None:
    """After a complete run: drop the restart/checkpoint and the raw series files
    (their content is in trajectory.h5); data, input and log stay."""
    for pattern in ("restart_*.lmp", "series_*.txt", "invh_*.txt", "contacts.tmp", CHECKPOINT_FILE,
                    "compression_stored.json"):
        for p in out.glob(pattern):
            p.unlink(missing_ok=True)


def run(scene, out_dir, options: RunOptions = RunOptions()) -> EngineResult:
    """Run the scene in LAMMPS into ``out_dir`` (see the module docstring).

    Returns:
        EngineResult: the engine facts for summary.json.

    Raises:
        EngineError: LAMMPS error or lost atoms (the LAMMPS message).
        PhysicalFailure: a blow-up (overlap or kinetic energy runaway).
    """
    check(scene, options)
    if not available():
        raise EngineError("LAMMPS is not available (pip install lammps mpich)")
    out = Path(out_dir).resolve()
    out.mkdir(parents=True, exist_ok=True)
    for name in (RESULT_FILE, ERROR_FILE):
        (out / name).unlink(missing_ok=True)
    params = soft_contact_parameters(scene, ENGINE)
    timings = protocol_timings(scene, params)
    sample = make_sample(scene)
    # without a usable checkpoint a --resume starts over
    resume = bool(options.resume) and resume_checkpoint(
        out, scene, ENGINE, "restart_file", CHECKPOINT_FILE) is not None
    shared = None       # compression.shared = "nscd": start from NSCD's packing
    if scene.compression.shared == "nscd":
        from xval.compression_store import SHARED_FILE, load_shared_sample, shared_packing
        rec_path = out / (SHARED_FILE + ".json")
        if resume and (out / SHARED_FILE).exists() and rec_path.exists():
            shared = json.loads(rec_path.read_text())
        else:
            shared = shared_packing(scene, sample, options.compression_cache, out)
            rec_path.write_text(json.dumps(shared))
        sample = load_shared_sample(sample, out / SHARED_FILE)
    if not resume:
        (out / DATA_FILE).write_text(data_file_text(scene, sample, params))
        (out / INPUT_FILE).write_text(input_script(scene, sample, params, timings))
    versions = _engine_versions()
    from ..protocol import compression_plan
    job = {"scene_toml": scene.to_toml(), "resume": resume, "quiet": bool(options.quiet),
           "mpi": int(options.mpi), "versions": versions,
           "compression": compression_plan(scene, ENGINE, params, timings, options, versions,
                                           resume=resume, shared=shared)}
    if shared is not None:
        job["shared_start"] = SHARED_FILE
    (out / JOB_FILE).write_text(json.dumps(job, indent=1))
    cmd = driver_command(out, options.mpi)
    env = dict(os.environ)
    env.setdefault("OMP_NUM_THREADS", "1")
    src_root = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = src_root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(cmd, cwd=str(out), env=env, stdout=subprocess.PIPE,
                              stderr=None if not options.quiet else subprocess.DEVNULL)
    except KeyboardInterrupt:
        raise
    wall = time.perf_counter() - t0
    err_path = out / ERROR_FILE
    if proc.returncode != 0 or not (out / RESULT_FILE).exists():
        msg = err_path.read_text().strip() if err_path.exists() else ""
        if not msg:
            tail = proc.stdout.decode(errors="replace").strip().splitlines()[-3:] if proc.stdout else []
            msg = " | ".join(tail) or f"driver exited with code {proc.returncode}"
        msg = msg.splitlines()[0]
        if msg.startswith("physical:"):
            raise PhysicalFailure("LAMMPS run " + msg[len("physical:"):].strip())
        raise EngineError(f"LAMMPS: {msg}")
    res = json.loads((out / RESULT_FILE).read_text())
    _remove_intermediates(out)
    e_check = measure_restitution(scene, params)
    solver = {**solver_facts(params),
              "zeta": params.zeta, "e_input_coeff_restitution": params.restitution_input,
              "e_model_nominal_pair": params.pair_restitution(params.m_eff_nominal),
              "e_model_smallest_pair": params.pair_restitution(params.m_eff_min),
              "attractive_fraction": res.get("attractive_fraction"),
              "eta_n0": params.eta_n0 if params.damping == "mass_velocity" else None,
              "inertia": params.inertia, "limit_damping": params.limit_damping,
              "tangential_damping_ratio": params.tangential_damping_ratio,
              "mpi_ranks": int(options.mpi), "compression_steps": res["compression_steps"],
              "compression_settled": res["compression_settled"],
              "compression_settle_rate": res.get("settle_rate"),
              "compression_settle_ke": res.get("settle_ke"),
              "driver_wall_time_s": wall, "shear_lammps_run_time_s": res.get("lammps_run_time_s"),
              "window_samples": res.get("window_samples")}
    return EngineResult(steps=int(res["steps"]), strain=float(res["strain"]),
                        wall_time_s=float(res["wall_time_s"]),
                        compression_time_s=float(res["compression_time_s"]),
                        h0=float(res["h0"]), wall_speed=float(res["wall_speed"]),
                        max_overlap=float(res["max_overlap"]),
                        mean_overlap=float(res["mean_overlap"]),
                        overlap_sampling=OVERLAP_SAMPLING.format(every=timings.sample_every),
                        solver=solver, versions=versions,
                        engine_physics=engine_physics(params, e_check), not_honoured=[],
                        compression={**max_time_record(scene), **(res.get("compression") or {}),
                                     **({"shared": shared} if shared is not None else {})})
