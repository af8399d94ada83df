"""The LIGGGHTS engine contract: :func:`check` and :func:`run` (the restitution
check, then the shared protocol with :class:`~md_reference.liggghts.adapter.LiggghtsEngine`)."""
from __future__ import annotations

from pathlib import Path

from xval.compression_store import max_time_record
from xval.engine_api import EngineResult, PhysicalFailure, RunOptions, base_versions
from xval.sample import make_sample
from xval.scene import SceneError

from ..common import CHECKPOINT_FILE, OVERLAP_SAMPLING, overlap_facts, resume_checkpoint
from ..mapping import check_top_wall_time_step, data_file_text, protocol_timings, soft_contact_parameters, solver_facts
from ..protocol import Protocol, State
from . import input as lin
from .adapter import LIGGGHTS_INERTIA_FACTOR, LiggghtsEngine
from .input import ENGINE
from .restitution import measure_restitution

__all__ = ["check", "run"]


def check(scene, options: RunOptions = RunOptions()) -> None:
    """Input checks before anything is written.

    Raises:
        SceneError: a scene this pipeline cannot run (e.g. md.model = "hertz"),
            or ``--mpi`` without ``mpirun``.
    """
    check_top_wall_time_step(scene, soft_contact_parameters(scene, ENGINE))
    if scene.compression.shared != "own":
        raise SceneError(f'compression.shared = "{scene.compression.shared}": not implemented for '
                         'LIGGGHTS (its restart reorders the atoms; only "own" runs here)')
    if options.mpi > 1:
        import shutil
        if shutil.which("mpirun") is None:
            raise SceneError("--mpi: LIGGGHTS needs mpirun for more than one rank (not found)")



def run(scene, out_dir, options: RunOptions = RunOptions()) -> EngineResult:
    """Run ``scene`` in LIGGGHTS into ``out_dir`` (module docstring).

    Args:
        scene (xval.scene.Scene): the scene.
        out_dir (Path): the run directory (created).
        options (xval.engine_api.RunOptions): resume, mpi, quiet.

    Returns:
        EngineResult: engine facts for summary.json.

    Raises:
        EngineError: LIGGGHTS failed (its ERROR line in the message); the
            trajectory is then left incomplete.
        PhysicalFailure: the run blew up.
    """
    check(scene, options)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    params = soft_contact_parameters(scene, ENGINE)
    timings = protocol_timings(scene, params)
    sample = make_sample(scene)
    tables = lin.contact_tables(scene, sample, params)
    resume = bool(options.resume) and resume_checkpoint(out, scene, ENGINE, "restart_file") is not None
    e_check = measure_restitution(scene, out / "restitution", params=params, tables=tables,
                                  sample=sample)
    if not resume:
        for pattern in ("restart*.liggghts", "window.*.txt"):
            for f in out.glob(pattern):
                f.unlink()
        for name in (CHECKPOINT_FILE, "in.liggghts"):
            (out / name).unlink(missing_ok=True)
        (out / "data.liggghts").write_text(data_file_text(
            scene, sample, params, types=lin.atom_types(tables, sample), n_types=tables.n_types))
    eng = LiggghtsEngine(out, scene, sample, params, timings, tables, mpi=options.mpi)
    versions = base_versions()
    proto = Protocol(eng, scene, sample, params, timings, out, resume=resume, versions=versions,
                     quiet=options.quiet)
    try:
        st = proto.run()
        eng.close()
    except BaseException as e:
        eng.kill()
        if proto.writer is not None:
            proto.writer.close()
        if isinstance(e, PhysicalFailure):
            raise PhysicalFailure(f"LIGGGHTS run blew up: {e}") from None
        raise
    # the series / overlap text and the frame dumps are in the trajectory now
    for pattern in ("series.*.txt", "overlaps.*.txt", "frame_*.dump", "frame_*.bin", "window.*.txt",
                    "restart_*.liggghts", CHECKPOINT_FILE):
        for f in out.glob(pattern):
            f.unlink()
    return _result(scene, params, timings, tables, st, proto.versions, e_check, ranks=eng.mpi,
                   chunk_max=eng.chunk_limit(timings))


def _result(sc, p, timings, tb, st: State, versions: dict, e_check: list[dict], ranks: int = 1,
            chunk_max: int | None = None) -> EngineResult:
    """The EngineResult of a finished run (its protocol state ``st``; ``ranks``
    LIGGGHTS processes, ``chunk_max`` its longest ``run`` [steps]: both decide the
    run's bits)."""
    e_meas = [r["e_measured"] for r in e_check]
    solver = {
        **solver_facts(p), "friction": p.friction, "wall_friction": p.wall_friction,
        "contact_model": f"pair_style {lin.contact_model(p)}",
        "damping_model": ("gamman per mass-class pair = damping_factor sqrt(k_n / m_eff)"
                          if p.damping == "restitution" else "gamman = eta_n0 for every pair"),
        "grain_classes": tb.n_classes, "e_binning_bound": tb.e_bound,
        "e_measured": e_check,
        "e_measured_min": min(e_meas), "e_measured_max": max(e_meas),
        "tangential_damping": bool(lin.TANGENTIAL_DAMPING),
        "tangential_damping_ratio": p.tangential_damping_ratio if lin.TANGENTIAL_DAMPING else 0.0,
        "limit_force": bool(p.limit_damping), "inertia": "sphere", "inertia_requested": sc.md.inertia,
        "compression_settled": bool(st.compression_settled),
        "compression_steps": int(st.compression_steps),
        "compression_settle_rate": st.settle_rate,
        "compression_settle_ke": st.settle_ke,
        "series_every": timings.series_every, "overlap_sample_every": timings.sample_every,
        "ranks": int(ranks), "chunk_steps_max": chunk_max,
        "attractive_fraction": (st.n_attractive / st.n_contacts) if st.n_contacts else 0.0,
        "window_samples": st.window_samples,
        "shear_engine_run_time_s": st.shear_lammps_s,
    }
    physics = {
        "engine": ENGINE, "inertia": "sphere", "inertia_factor": LIGGGHTS_INERTIA_FACTOR,
        "dt": p.dt, "t_c": p.t_c, "dt_fraction": p.dt_fraction, "kappa": p.kappa,
        "k_n": p.k_n, "k_t_ratio": p.k_t / p.k_n,
        "normal_damping": solver["damping_model"],
        "tangential_damping_ratio": solver["tangential_damping_ratio"],
        "limit_damping": p.limit_damping, "e_target": p.restitution,
        "e_measured": e_check, "e_measured_min": min(e_meas), "e_measured_max": max(e_meas),
        "e_binning_bound": tb.e_bound, "grain_classes": tb.n_classes,
        "top_wall": f"fix rigid single, mass {p.top_mass!r} kg/m, v_x imposed, free in y",
        "bottom_wall": (f"no integrator, {lin.BOTTOM_MASS_FACTOR:g} x disk mass, "
                        "imposed velocity"),
    }
    not_honoured = []
    if sc.md.inertia != "sphere":
        not_honoured.append({"key": "md.inertia", "asked": sc.md.inertia, "used": "sphere"})
    if not lin.TANGENTIAL_DAMPING and p.tangential_damping_ratio > 0:
        not_honoured.append({"key": "tangential_damping_ratio (mapping)",
                             "asked": p.tangential_damping_ratio, "used": 0.0})
    if p.damping == "restitution" and tb.e_bound > lin.CLASS_RESTITUTION_TOLERANCE:
        not_honoured.append({"key": "md.restitution", "asked": p.restitution,
                             "used": f"per mass class, within {tb.e_bound:.3g} relative"})
    return EngineResult(
        steps=st.step - st.shear_start_step, strain=st.strain, wall_time_s=st.shear_time_s,
        compression_time_s=st.compression_time_s, h0=float(st.h0), wall_speed=float(st.v),
        **overlap_facts(st.ov_max, st.ov_sum, st.ov_count, sc.d),
        overlap_sampling=OVERLAP_SAMPLING.format(every=timings.sample_every),
        solver=solver, versions=versions, engine_physics=physics,
        not_honoured=not_honoured, compression=max_time_record(sc))
