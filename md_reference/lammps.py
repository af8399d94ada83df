"""The LAMMPS pipeline: the identical scene run with soft contacts in LAMMPS (PyPI ``lammps``).

Engine contract (``xval.engine_api``): :func:`run`, :func:`check`, :func:`available`.

How a run goes
--------------
1. :func:`run` builds the sample (``xval.sample.make_sample``), maps the scene
   (:func:`md_reference.mapping.soft_contact_parameters`), writes into DIR the
   data file ``data.lammps`` (:func:`md_reference.mapping.data_file_text`), the
   input script ``in.lammps`` (:func:`input_script`: every command the run
   issues, in order) and ``job.json``, then starts the driver
   (:mod:`md_reference.lammps_driver`) in a subprocess: ``python -m
   md_reference.lammps_driver DIR``, or under ``mpiexec -n N`` (the mpich
   package's) for ``--mpi N``. LAMMPS writes ``log.lammps`` into DIR.
2. The driver runs the shared MD protocol (:class:`md_reference.protocol.Protocol`)
   with the LAMMPS adapter (:class:`md_reference.lammps_driver.LammpsEngine`),
   which issues the commands through the LAMMPS Python module in chunks:
   compression (windows of ``settle_window`` steps, until |dh/dt| / h and the
   grains' translational KE / (1/2 M v(h)^2) stay below
   compression.settle_tolerance for two windows (:func:`md_reference.common.settle_check`),
   or compression.max_time), then shear at v = scene.wall_speed(h0) until
   run.strain. Time series come from two ``fix ave/time`` files (instantaneous
   values every series_every steps; the exact per-step mean of 1/h over each
   block, which gives the strain sum(f v dt / h) exactly); frames are written
   when the strain passes each multiple of run.output_every (at the first
   series_every boundary past it; the frame's own strain is recorded).
3. It writes ``DIR/trajectory.h5`` (rank 0) and ``DIR/result.json``; on a LAMMPS
   error, lost atoms or a blow-up it writes ``DIR/error.txt`` (one line) and
   exits non-zero; :func:`run` raises :class:`xval.engine_api.EngineError`
   (:class:`~xval.engine_api.PhysicalFailure` for blow-ups) with that line. The
   trajectory then stays marked incomplete.
4. Checkpoints: ``restart_<step>.lmp`` (LAMMPS ``write_restart``) plus
   ``checkpoint.json`` every :data:`CHECKPOINT_STRAIN` of shear strain and every
   :data:`CHECKPOINT_COMPRESSION_STEPS` compression steps (at the first chunk
   end past them: a schedule of the simulation, never of the wall clock — the
   run after a checkpoint does a full setup, which reorders the force sums, so a
   clock-driven schedule made a run depend on the machine's speed);
   ``--resume`` restarts from them (``read_restart``, the same fixes again,
   trajectory reopened at the checkpoint's frame and series counts).

LAMMPS recipe (facts from shared/spec/md_engines.md, verified by the tests)
----------------------------------------------------------------------------
* ``dimension 2``, ``atom_style sphere``, ``boundary p f p``; masses reset with
  ``set type T density/disc`` (read_data gives 3D sphere masses); grains
  ``fix nve/sphere disc`` (plain ``nve/sphere``, 2/5 m r^2, for md.inertia =
  "sphere").
* ``pair_style granular``: ``hooke k_n e_in tangential linear_history k_t 0.5 mu
  damping coeff_restitution`` with the integrator-calibrated e_in of
  :mod:`md_reference.mapping` (or ``hooke k_n eta_n0 ... damping
  mass_velocity``); no ``limit_damping`` (see the mapping: the attractive tail
  is kept, such pairs are written inactive and counted,
  ``solver.attractive_fraction``); grain-wall pairs get walls.friction.
* Top wall: ``fix rigid single force * off on off torque * off off off`` (v_x
  kept, free in y; rigid mass M_w = sum of its disks' masses) with ``fix
  addforce`` of -Sigma L / n_t per disk (its global vector: the grains' force
  on the wall). Compression speed cap: ``fix viscous`` on the top wall whose
  terminal speed under the compaction load is max_wall_speed (it vanishes at
  rest; removed for the shear). At the start of shear: ``velocity top set v
  NULL 0``.
* Bottom wall: no integrator and BOTTOM_MASS_FACTOR x its disk mass
  (effectively infinite), ``fix move linear -v 0 0`` when counter-moving. Its
  force array stays readable (``compute reduce``: the grains' force on it).
* Wall-wall pairs excluded (``neigh_modify exclude type``).
* Series: ``fix ave/time`` of h (rigid-body ycm), v_y, wall forces, KE
  (translational + rotational with the inertia used), and the contact stress:
  pair virial (``compute pressure NULL pair``) x area / (L h); its xy is
  LAMMPS's sum l_x f_y, turned into the trajectory's sum f_x l_y by adding the
  sum of all contact torques (sum_c (l x f)_z = -sum_bodies tau_z).
* Contacts per frame: ``compute property/local patom1 patom2`` + ``compute
  pair/local fx fy p1 p2 p10 p11 force`` (``cutoff radius``), written with
  ``write_dump local`` at full precision. pair/local recomputes the forces
  from the stored velocities; for the dump the owned atoms are set back to the
  half-step velocities the step used (the ghosts still hold them), so the
  frame's forces are the step's own and its contact stress equals the series'
  to rounding (1e-15 relative; before: 0.4-0.8 % of sigma_yy, periodic-image
  pairs' damping 15-25 % off). See ``lammps_driver.Driver.write_frame``.
* Overlaps: from LAMMPS's own pair list (``compute pid`` + ``compute pdist``)
  every ``sample_every`` steps (md.thermo_every rounded up to a multiple of
  series_every); statistics over the shear stage
  (:data:`md_reference.common.OVERLAP_SAMPLING`); a blow-up (overlap above
  ``overlap_bound``, KE above :data:`md_reference.protocol.KE_RUNAWAY_FACTOR` x
  its scale, NaN) stops the run in either stage.
* ``EngineResult.engine_physics``: the inertia, dt, kappa, damping actually run
  and the restitution measured on two-disk collisions with the run's commands
  (:func:`measure_restitution`); ``not_honoured`` is empty.
"""
from __future__ import annotations

import atexit
import ctypes
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

from xval.engine_api import EngineError, EngineResult, PhysicalFailure, RunOptions, base_versions
from xval.scene import SceneError

from .common import CHECKPOINT_FILE, OVERLAP_SAMPLING, resume_checkpoint
from .mapping import (TYPE_BOTTOM, TYPE_GRAIN, TYPE_TOP, ProtocolTimings, SoftContactParameters,
                      data_file_text, float_text, protocol_timings, soft_contact_parameters,
                      solver_facts, check_top_wall_time_step)

__all__ = ["available", "check", "run", "load_mpi_library", "open_lammps", "finalize_mpi",
           "lammps_version",
           "pair_commands", "system_commands", "setup_script", "contact_computes",
           "contact_dump_command", "read_local_dump", "read_contacts", "compression_script", "shear_script", "input_script",
           "mpiexec_path", "lmp_executable", "CHECKPOINT_STRAIN", "measure_restitution",
           "engine_physics",
           "CHECKPOINT_COMPRESSION_STEPS"]

ENGINE = "lammps"

#: bottom wall disks get this many times their disk mass: effectively infinite
#: (m_eff = grain mass to 1e-9), and, unlike ``fix freeze``, their force and
#: torque arrays stay readable (the grains' force on the bottom wall; the contact
#: torques that turn the pair virial's xy = sum l_x f_y into sum f_x l_y)
BOTTOM_MASS_FACTOR = 1e9

#: shear strain / compression steps between checkpoints (restart file +
#: checkpoint.json): the shared protocol's (md_reference.protocol)
from .protocol import CHECKPOINT_COMPRESSION_STEPS, CHECKPOINT_STRAIN  # noqa: E402

#: file names inside DIR
DATA_FILE, INPUT_FILE, LOG_FILE = "data.lammps", "in.lammps", "log.lammps"
JOB_FILE, RESULT_FILE, ERROR_FILE = "job.json", "result.json", "error.txt"
# CHECKPOINT_FILE (md_reference.common) names the current restart_<step>.lmp

_MPI_LOADED: ctypes.CDLL | None = None


# --------------------------------------------------------------------------
# the LAMMPS library
# --------------------------------------------------------------------------

def _mpi_library_candidates() -> list[Path]:
    """Where libmpi.so.12 of the PyPI mpich package may be."""
    cands: list[Path] = []
    try:
        from importlib import metadata
        files = metadata.files("mpich") or []
        for f in files:
            if f.name.startswith("libmpi.so.12"):
                cands.append(Path(f.locate()).resolve())
    except Exception:  # noqa: BLE001 - no mpich distribution metadata
        pass
    for prefix in {sys.prefix, sys.base_prefix, os.path.dirname(os.path.dirname(sys.executable))}:
        cands.append(Path(prefix) / "lib" / "libmpi.so.12")
    for d in os.environ.get("LD_LIBRARY_PATH", "").split(":"):
        if d:
            cands.append(Path(d) / "libmpi.so.12")
    seen, out = set(), []
    for c in cands:
        if c not in seen and c.exists():
            seen.add(c)
            out.append(c)
    return out


def load_mpi_library() -> None:
    """Load libmpi.so.12 (mpich package) with RTLD_GLOBAL so ``import lammps`` finds it.

    Idempotent. Falls back to the system loader (``libmpi.so.12`` by name).

    Raises:
        OSError: no loadable libmpi.so.12.
    """
    global _MPI_LOADED
    if _MPI_LOADED is not None:
        return
    errors = []
    for path in _mpi_library_candidates() + [Path("libmpi.so.12")]:
        try:
            _MPI_LOADED = ctypes.CDLL(str(path), mode=ctypes.RTLD_GLOBAL)
            return
        except OSError as e:
            errors.append(f"{path}: {e}")
    raise OSError("libmpi.so.12 not found (install the mpich package): " + "; ".join(errors))


def _import_lammps():
    load_mpi_library()
    import lammps  # noqa: F401
    return lammps


def available() -> bool:
    """True when the PyPI ``lammps`` module imports with its MPI library."""
    try:
        _import_lammps()
        return True
    except Exception:  # noqa: BLE001 - any import failure means not available
        return False


def open_lammps(log_file: str | Path | None = None, screen: bool = False):
    """A LAMMPS instance (this process, MPI_COMM_WORLD) with exceptions on errors.

    Args:
        log_file: LAMMPS log file, or None for no log.
        screen: echo LAMMPS output to stdout.
    """
    lmp_mod = _import_lammps()
    args = ["-nocite", "-log", str(log_file) if log_file else "none"]
    if not screen:
        args += ["-screen", "none"]
    lmp = lmp_mod.lammps(cmdargs=args)
    if not _FINALIZE and lmp.extract_setting("world_size") == 1:
        _FINALIZE.append(lmp.lib.lammps_mpi_finalize)
        atexit.register(finalize_mpi)
    return lmp


#: the MPI finalize this process calls at exit (one rank only: a singleton MPI
#: process that exits without MPI_Finalize leaves its 1 MB shared-memory segment
#: in /dev/shm, one per LAMMPS run; under mpiexec the launcher cleans up, and a
#: collective finalize on an error path could hang)
_FINALIZE: list = []


def finalize_mpi() -> None:
    """MPI_Finalize of a one-rank process that opened LAMMPS (at exit, or before
    an ``os._exit``); nothing otherwise, and nothing the second time."""
    while _FINALIZE:
        _FINALIZE.pop()()


def lammps_version() -> str:
    """The LAMMPS version string, e.g. '22 Jul 2025 - Update 4' ('' if unavailable)."""
    try:
        lmp = open_lammps()
        try:
            return str(lmp.version())
        finally:
            lmp.close()
    except Exception:  # noqa: BLE001
        return ""


def mpiexec_path() -> Path:
    """The mpiexec of the mpich package (next to this Python)."""
    for d in (Path(sys.executable).parent, Path(sys.prefix) / "bin"):
        p = d / "mpiexec"
        if p.exists():
            return p
    raise EngineError("mpiexec of the mpich package not found (pip install mpich)")


def lmp_executable() -> Path:
    """The ``lmp`` executable shipped in the lammps package folder."""
    lmp_mod = _import_lammps()
    return Path(lmp_mod.__file__).parent / "lmp"


# --------------------------------------------------------------------------
# pure functions: scene -> input text
# --------------------------------------------------------------------------

_f = float_text


def pair_commands(params: SoftContactParameters) -> str:
    """``pair_style granular`` and the per-type ``pair_coeff`` lines (grain-grain,
    grain-wall with wall friction; wall-wall pairs carry the grain law but are
    excluded from the neighbour list)."""
    if params.damping == "restitution":
        damp_arg, damp_kw = params.restitution_input, "coeff_restitution"
    else:
        damp_arg, damp_kw = params.eta_n0, "mass_velocity"
    lim = " limit_damping" if params.limit_damping else ""

    def coeff(types: str, mu: float) -> str:
        return (f"pair_coeff {types} hooke {_f(params.k_n)} {_f(damp_arg)} "
                f"tangential linear_history {_f(params.k_t)} {_f(params.tangential_damping_ratio)} "
                f"{_f(mu)} damping {damp_kw}{lim}")

    return "\n".join([
        "pair_style granular",
        coeff("* *", params.friction),
        coeff(f"{TYPE_GRAIN} {TYPE_BOTTOM}", params.wall_friction),
        coeff(f"{TYPE_GRAIN} {TYPE_TOP}", params.wall_friction),
        f"neigh_modify exclude type {TYPE_BOTTOM} {TYPE_BOTTOM} exclude type {TYPE_TOP} {TYPE_TOP} "
        f"exclude type {TYPE_BOTTOM} {TYPE_TOP}",
    ])


def _top_offset(sample) -> float:
    """ycm of the top wall minus the y of its first row [m] (:func:`md_reference.protocol.top_offset`)."""
    from .protocol import top_offset
    return top_offset(sample)


def system_commands(scene, params: SoftContactParameters, *, data_file: str = DATA_FILE,
                    restart_file: str | None = None) -> str:
    """The system without walls' fixes: units, 2D box and atoms (from the data file,
    or a restart file), groups grains / bottom / top, 2D masses, the contact law,
    the neighbour settings, the time step and the grains' integrator
    (``fix integ grains nve/sphere [disc]``)."""
    lines = [
        "units si", "dimension 2", "boundary p f p", "atom_style sphere",
        "atom_modify map array", "comm_modify vel yes",
    ]
    if restart_file:
        lines.append(f"read_restart {restart_file}")
    else:
        lines.append(f"read_data {data_file}")
    lines += [
        f"group grains type {TYPE_GRAIN}", f"group bottom type {TYPE_BOTTOM}",
        f"group top type {TYPE_TOP}",
        f"set type {TYPE_GRAIN} density/disc {_f(params.density)}",
        f"set type {TYPE_BOTTOM} density/disc {_f(params.density * BOTTOM_MASS_FACTOR)}",
        f"set type {TYPE_TOP} density/disc {_f(params.top_density)}",
        pair_commands(params),
        f"neighbor {_f(0.2 * scene.particles.d_min)} bin",
        "neigh_modify delay 0 every 1 check yes",
        f"timestep {_f(params.dt)}",
        "fix integ grains nve/sphere" + (" disc" if params.inertia == "disc" else ""),
    ]
    return "\n".join(lines) + "\n"


def setup_script(scene, sample, params: SoftContactParameters, timings: ProtocolTimings, *,
                 data_file: str = DATA_FILE, restart_file: str | None = None,
                 series_file: str = "series.txt", strain_file: str = "invh.txt") -> str:
    """Commands that build the system (:func:`system_commands`) and its walls and outputs.

    Defines the wall fixes (``wall`` rigid top, ``load`` addforce; bottom force
    sum ``fb``), the variables h, vy, ke, sxx, syy, sxy and the two ``fix
    ave/time`` series files.
    """
    g = params.inertia_factor
    lines = [
        system_commands(scene, params, data_file=data_file, restart_file=restart_file).rstrip("\n"),
        "fix wall top rigid single force * off on off torque * off off off",
        f"variable fload equal {_f(-timings.compression_force_per_atom)}",
        "fix load top addforce 0.0 v_fload 0.0",
        "compute fb bottom reduce sum fx fy",
        "compute tq all property/atom tqz",
        "compute tqs all reduce sum c_tq",
        f"variable h equal f_wall[1][2]-{_f(_top_offset(sample))}",
        "variable vy equal f_wall[1][5]",
        "compute ket grains ke",
        "compute om grains property/atom omegaz",
        f"variable erot_a atom {_f(0.5 * g)}*mass*radius*radius*c_om*c_om",
        "compute erot grains reduce sum v_erot_a",
        "variable ke equal c_ket+c_erot",
        "compute pv all pressure NULL pair",
        "variable sxx equal c_pv[1]*vol/(lx*v_h)",
        "variable syy equal c_pv[2]*vol/(lx*v_h)",
        "variable sxy equal (c_pv[4]*vol+c_tqs)/(lx*v_h)",
        "variable invh equal 1.0/v_h",
        contact_computes().rstrip("\n"),
        "compute img all property/atom ix",
    ]
    s = timings.series_every
    lines += [
        f"fix ser all ave/time {s} 1 {s} v_h v_vy f_load[1] f_load[2] c_fb[1] c_fb[2] v_ke "
        f"v_sxx v_syy v_sxy c_ket format \" %.17g\" file {series_file}",
        f"fix inv all ave/time 1 {s} {s} v_invh format \" %.17g\" file {strain_file}",
        "thermo_style custom step atoms ke v_h v_syy",
        f"thermo {max(timings.sample_every, 1000)}",
        # after thermo_style, which resets every thermo_modify setting
        "thermo_modify norm no flush yes lost error",
    ]
    return "\n".join(lines) + "\n"


def contact_computes() -> str:
    """Per-contact computes (touching pairs only, ``cutoff radius``): ``pid``
    (atom ids), ``pf`` (normal force on atom 1 (fx, fy), tangential force on
    atom 1 (p1, p2), branch x_1 - x_2 (p10, p11), normal force magnitude),
    ``pdist`` (centre distance, for the overlaps; no pair recomputation) and
    ``pfn`` (the normal force alone, for the window record's samples)."""
    return ("compute pid all property/local patom1 patom2 cutoff radius\n"
            "compute pf all pair/local fx fy p1 p2 p10 p11 force cutoff radius\n"
            "compute pdist all pair/local dist cutoff radius\n"
            "compute pfn all pair/local force cutoff radius\n")


def contact_dump_command(path: str) -> str:
    """``write_dump`` of the contact computes, full precision (see :func:`read_contacts`)."""
    return (f"write_dump all local {path} c_pid[1] c_pid[2] c_pf[1] c_pf[2] c_pf[3] c_pf[4] "
            "c_pf[5] c_pf[6] c_pf[7] modify format float %.17g")


def read_local_dump(path) -> "np.ndarray":
    """Entries of a ``dump local`` / ``write_dump local`` file, (C, ncol) float64
    (:func:`md_reference.common.read_dump`)."""
    from .common import read_dump
    return read_dump(path)[2]


def read_contacts(path, n_grains: int) -> dict:
    """A :func:`contact_dump_command` file -> the trajectory's ``contacts`` dict
    (i, j body indices, total force on i, branch x_i - x_j, active = f_n > 0)."""
    return contacts_from_columns(read_local_dump(path), n_grains)


def contacts_from_columns(c: "np.ndarray", n_grains: int) -> dict:
    """Rows of :func:`contact_dump_command`'s columns (from the file or from the
    computes in memory) -> the trajectory's ``contacts`` dict."""
    from .common import contacts_from_pairs
    return contacts_from_pairs(c[:, 0], c[:, 1], c[:, 2:4] + c[:, 4:6], c[:, 6:8], n_grains,
                               normal_force=c[:, 8])


def compression_script(timings: ProtocolTimings) -> str:
    """Commands of the compression stage: the viscous speed cap on the top wall,
    then 2D enforcement (last, after the rigid fix)."""
    return (f"fix drag top viscous {_f(timings.top_drag_per_atom)}\n"
            "fix e2d all enforce2d\n")


def shear_script(scene, v: float, timings: ProtocolTimings, resumed: bool = False) -> str:
    """Commands that start the shear stage at wall speed v [m/s]: drop the speed
    cap, load with Sigma, set the top wall's v_x = +v (fix rigid keeps it), and
    move the bottom wall at -v (counter) or keep it fixed."""
    lines = []
    if not resumed:
        lines += ["unfix drag", "unfix e2d"]
    lines.append(f"variable fload equal {_f(-timings.shear_force_per_atom)}")
    if not resumed:
        lines.append(f"velocity top set {_f(v)} NULL 0.0 units box")
    if scene.walls.bottom == "counter":
        if not resumed:
            lines.append(f"velocity bottom set {_f(-v)} 0.0 0.0 units box")
        lines.append(f"fix mv bottom move linear {_f(-v)} 0.0 0.0")
    lines.append("fix e2d all enforce2d")
    return "\n".join(lines) + "\n"


def input_script(scene, sample, params: SoftContactParameters, timings: ProtocolTimings,
                 v_placeholder: str = "${v}") -> str:
    """The whole run as one readable script (kept in DIR as in.lammps): setup,
    compression, shear. The driver issues the same commands in chunks; the
    run lengths and v are decided at run time (shown as comments/placeholders)."""
    sentinel = 1234567.25  # stands for v in the text; replaced by the placeholder
    shear = shear_script(scene, sentinel, timings).replace(_f(-sentinel), "-" + v_placeholder).replace(
        _f(sentinel), v_placeholder)
    return ("# xval LAMMPS pipeline: commands issued by md_reference.lammps_driver, in order\n"
            f"# scene {scene.name} scene_hash {scene.scene_hash()} engine_hash {scene.engine_hash(ENGINE)}\n"
            + setup_script(scene, sample, params, timings, series_file="series_0.txt",
                           strain_file="invh_0.txt")
            + "# ---- compression: run in windows of "
            f"{timings.settle_window} steps until h and KE settle\n"
            + compression_script(timings)
            + "# run <window> ... (repeated)\n"
            + "# ---- shear: v = wall_speed(h0)\n"
            + shear
            + "# run <chunk> ... until run.strain; write_dump local per frame\n")


# --------------------------------------------------------------------------
# measured restitution (two-disk collisions with the run's own contact law)
# --------------------------------------------------------------------------

#: phases of the step grid at first touch averaged per pair in measure_restitution
RESTITUTION_PHASES = 8


def measure_restitution(scene, params: SoftContactParameters | None = None,
                        n_phase: int = RESTITUTION_PHASES) -> list[dict]:
    """Head-on two-disk collisions in LAMMPS with the run's commands
    (:func:`system_commands`): d_min-d_min, d-d, d_max-d_max, d_min-d_max, a d
    disk on the bottom wall (a wall disk of BOTTOM_MASS_FACTOR x its mass, no
    integrator) and on a free wall disk of the top wall's mass M_w.

    Returns:
        list[dict]: per pair kind, d1, d2 [m], m_eff [kg/m], e_target,
        e_model (the mapping's phase-averaged prediction), e_measured (mean
        over ``n_phase`` phases of the step grid at first touch), e_phase_min,
        e_phase_max [-].
    """
    import tempfile
    import numpy as np
    params = params or soft_contact_parameters(scene, ENGINE)
    p = scene.particles
    dw = scene.d_wall
    cases = [("grain", p.d_min, p.d_min), ("grain", scene.d, scene.d), ("grain", p.d_max, p.d_max),
             ("grain", p.d_min, p.d_max), ("bottom", scene.d, dw), ("top", scene.d, dw)]
    u = 0.05 * math.sqrt(scene.pressure / params.density)
    rho = params.density
    dmax = max(p.d_max, dw)
    atoms, meffs = [], []
    for c, (kind, d1, d2) in enumerate(cases):
        m1 = rho * math.pi * d1 * d1 / 4
        m2 = {"grain": rho * math.pi * d2 * d2 / 4, "bottom": math.inf, "top": params.top_mass}[kind]
        meffs.append(m1 if kind == "bottom" else m1 * m2 / (m1 + m2))
        closing = u if kind == "bottom" else 2 * u
        t2 = {"grain": TYPE_GRAIN, "bottom": TYPE_BOTTOM, "top": TYPE_TOP}[kind]
        for k in range(n_phase):
            y = (2.5 * (c * n_phase + k) + 1.5) * dmax
            gap = (20.0 + (k + 0.5) / n_phase) * closing * params.dt
            x1 = 2.0 * dmax
            atoms.append((TYPE_GRAIN, d1, x1, y, u))
            atoms.append((t2, d2, x1 + 0.5 * (d1 + d2) + gap, y, 0.0 if kind == "bottom" else -u))
    ylen = (2.5 * len(cases) * n_phase + 3.0) * dmax
    lines = ["xval two-disk restitution check", "", f"{len(atoms)} atoms", "3 atom types", "",
             f"0.0 {_f(8.0 * dmax)} xlo xhi", f"0.0 {_f(ylen)} ylo yhi",
             f"{_f(-dmax)} {_f(dmax)} zlo zhi", "", "Atoms # sphere", ""]
    vel = ["", "Velocities", ""]
    for a, (t, d, x, y, v) in enumerate(atoms, start=1):
        lines.append(f"{a} {t} {_f(d)} {_f(rho)} {_f(x)} {_f(y)} 0.0")
        vel.append(f"{a} {_f(v)} 0.0 0.0 0.0 0.0 0.0")
    steps = int(math.ceil(3.0 * max(params.contact_time(m) for m in meffs) / params.dt)) + 30
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "two_disk.data"
        data.write_text("\n".join(lines + vel) + "\n")
        lmp = open_lammps(None)
        try:
            for line in system_commands(scene, params, data_file=str(data)).splitlines():
                lmp.command(line)
            lmp.command(f"set type {TYPE_TOP} mass {_f(params.top_mass)}")
            lmp.command(f"fix integ_top top nve/sphere")
            lmp.command("fix e2d all enforce2d")
            lmp.command(f"run {steps}")
            v = np.ctypeslib.as_array(lmp.gather_atoms("v", 1, 3)).reshape(-1, 3)[:, 0].copy()
        finally:
            lmp.close()
    out = []
    for c, (kind, d1, d2) in enumerate(cases):
        closing = u if kind == "bottom" else 2 * u
        e = [float((v[2 * q + 1] - v[2 * q]) / closing)
             for q in range(c * n_phase, (c + 1) * n_phase)]
        out.append({"kind": kind, "d1": d1, "d2": d2, "m_eff": meffs[c],
                    "e_target": params.restitution, "e_model": params.pair_restitution(meffs[c]),
                    "e_measured": float(np.mean(e)), "e_phase_min": min(e), "e_phase_max": max(e)})
    return out


def engine_physics(scene, params: SoftContactParameters, e_check: list[dict]) -> dict:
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


# --------------------------------------------------------------------------
# engine contract
# --------------------------------------------------------------------------

def check(scene, options: RunOptions) -> None:
    """Engine-specific input checks (before anything is written).

    Raises:
        SceneError: an unsupported md setting, or dt_fraction above the bound.
    """
    from xval.scene import MD_MAX_DT_FRACTION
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
    cmd = [sys.executable, "-m", "md_reference.lammps_driver", str(out_dir)]
    if mpi > 1:
        cmd = [str(mpiexec_path()), "-n", str(mpi)] + cmd
    return cmd


def _remove_intermediates(out: Path) -> None:
    """After a complete run: drop the restart/checkpoint and the raw series files
    (their content is in trajectory.h5); data, input and log stay."""
    for pattern in ("restart_*.lmp", "series_*.txt", "invh_*.txt", "contacts.tmp", CHECKPOINT_FILE):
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
    from xval.sample import make_sample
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
    if not resume:
        (out / DATA_FILE).write_text(data_file_text(scene, sample, params))
        (out / INPUT_FILE).write_text(input_script(scene, sample, params, timings))
    versions = _engine_versions()
    job = {"scene_toml": scene.to_toml(), "resume": resume, "quiet": bool(options.quiet),
           "mpi": int(options.mpi), "versions": versions}
    (out / JOB_FILE).write_text(json.dumps(job, indent=1))
    cmd = driver_command(out, options.mpi)
    env = dict(os.environ)
    env.setdefault("OMP_NUM_THREADS", "1")
    src_root = str(Path(__file__).resolve().parent.parent)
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
                        engine_physics=engine_physics(scene, params, e_check), not_honoured=[])
