"""The LIGGGHTS pipeline: ``xval run SCENE --engine liggghts --out DIR``.

LIGGGHTS-PUBLIC 3.8.0 (Debian ``liggghts``) runs the identical scene as the
LAMMPS pipeline: the sample of :func:`xval.sample.make_sample`, the parameters
of :func:`md_reference.mapping.soft_contact_parameters`, the protocol of
:func:`md_reference.mapping.protocol_timings`, the output conversion of
:mod:`md_reference.common`. LIGGGHTS-specific text is in
:mod:`md_reference.liggghts_input`, the process driver and file readers in
:mod:`md_reference.liggghts_io`.

Protocol (driven from Python through LIGGGHTS's stdin):

1. ``read_data`` of the mapping's data file (grain types = mass classes),
   contact tables, walls: bottom without integrator and 1e9 x its mass (its
   torques stay readable: the series' xy needs them), top a rigid body (``fix rigid single
   force * off on off torque * off off off``) loaded by ``fix addforce``.
2. Compression under ``scene.compression_pressure`` with the speed-capping drag,
   in windows of ``settle_window`` steps, until for two windows in a row
   ``|dh/dt| / h`` over the window and the window's largest translational
   ``KE / (1/2 M v(h)^2)`` stay below ``compression.settle_tolerance``
   (:func:`md_reference.common.settle_check`, the rule of both pipelines), or
   ``compression.max_time``; h0 = h of the last row.
3. Shear at ``v = scene.wall_speed(h0)``: drag removed, top ``v_x = v``, bottom
   at rest or ``fix move`` at ``-v``; strain = sum over steps of
   ``scene.strain_increment(v, dt, h)`` (exactly: ``fix ave/time`` over each
   series window of ``v_dgam``); a frame at strain 0 and at the first series
   row past each multiple of ``run.output_every`` (the last at >= run.strain);
   restart files every
   :data:`CHECKPOINT_STRAIN` for ``--resume``.

Kept in DIR: ``data.liggghts``, ``in.liggghts`` (every command sent; replays the
run with ``liggghts -in``), ``log.liggghts`` (and ``log.<k>.liggghts`` after a
resume), ``restitution/`` (the two-disk check with the run's tables),
``checkpoint.json`` and ``restart.*.liggghts``. The ``fix print`` series files
and frame dumps are deleted once their content is in ``trajectory.h5``.

Measured engine differences (see the README of the report / the tests):

* LIGGGHTS integrates sphere inertia (2/5 m r^2), not disc inertia;
  ``solver["inertia"]`` says "sphere" whatever ``md.inertia`` asked.
* No tangential dashpot (LIGGGHTS would add it uncapped while a contact
  sticks; see :mod:`md_reference.liggghts_input`): the tangential force is the
  spring capped at mu |f_n| (|f_n| also in the attractive tail of a collision).
* e per size pair comes from mass classes (liggghts_input), within
  CLASS_RESTITUTION_TOLERANCE of the mapping's law, instead of per pair.
* All three are listed in ``EngineResult.not_honoured`` ({key, asked, used});
  ``engine_physics`` holds what was run, with the measured e of six pairs.
* Frames: the grains' velocities are set back to the step's half-step values
  for the pair/gran/local recomputation (liggghts_input.frame_dump_text); the
  top wall keeps its end-of-step v (LIGGGHTS's fix rigid setup overwrites it),
  so frames agree with the series to 7e-5 sigma_yy (default scene; 6e-4 on
  the 40-disk test scene) rather than to rounding as in LAMMPS.
"""
from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from xval.engine_api import (EngineError, EngineResult, PhysicalFailure, Progress, RunOptions,
                             atomic_write_text, base_versions, raise_if_interrupted)
from xval.sample import make_sample
from xval.scene import SceneError
from xval.trajectory import STAGE_COMPRESSION, STAGE_SHEAR, TrajectoryWriter

from . import liggghts_input as lin
from .common import (CHECKPOINT_FILE, OVERLAP_SAMPLING, chunk_steps, reduced_overlap_samples, contacts_from_pairs, frame_from_atoms,
                     overlap_facts, resume_checkpoint, series_block, settle_check,
                     settle_ke_scale)
from .liggghts_io import (LiggghtsProcess, SeriesReader, liggghts_binary, liggghts_version,
                          read_atom_dump, read_local_dump)
from .protocol import (CHECKPOINT_STRAIN, KE_RUNAWAY_FACTOR, ke_runaway, runaway_ke_scale,
                       shear_checkpoint_due)
from .mapping import (data_file_text, disk_mass, protocol_timings, soft_contact_parameters,
                      solver_facts)

__all__ = ["ENGINE", "available", "check", "run", "measure_restitution", "CHECKPOINT_STRAIN"]

ENGINE = "liggghts"
#: the shear stage is run in chunks of at most this many steps (progress, Ctrl-C)
MAX_CHUNK = 20000

#: phases of the step grid at first touch averaged in the restitution check [-]
RESTITUTION_PHASES = 8

#: test hook: interrupt (KeyboardInterrupt) after the first checkpoint at or past this strain
_STOP_AT_STRAIN: float | None = None

SERIES_FILE = "series.{seg}.{stage}.txt"
OVERLAP_FILE = "overlaps.{seg}.{stage}.txt"


def available() -> bool:
    """True when the LIGGGHTS executable is found."""
    return liggghts_binary() is not None


def check(scene, options: RunOptions = RunOptions()) -> None:
    """Input checks before anything is written.

    Raises:
        SceneError: a scene this pipeline cannot run (e.g. md.model = "hertz"),
            or ``--mpi`` without ``mpirun``.
    """
    soft_contact_parameters(scene, ENGINE)
    if options.mpi > 1:
        import shutil
        if shutil.which("mpirun") is None:
            raise SceneError("--mpi: LIGGGHTS needs mpirun for more than one rank (not found)")


# --------------------------------------------------------------------------
# restitution check (two-disk collisions with the run's own tables)
# --------------------------------------------------------------------------

def _restitution_pairs(scene, sample, params, tables, which=None) -> list[dict]:
    p = scene.particles
    rw = sample.wall_radius
    if which is None:
        which = [("grain", p.d_min, p.d_min), ("grain", scene.d, scene.d),
                 ("grain", p.d_max, p.d_max), ("grain", p.d_min, p.d_max),
                 ("bottom", scene.d, None), ("top", scene.d, None)]
    pairs = []
    for kind, d1, d2 in which:
        r1 = 0.5 * d1
        m1 = float(disk_mass(r1, params.density))
        t1 = int(lin.type_of_mass(tables, m1))
        if kind == "grain":
            r2 = 0.5 * d2
            m2 = float(disk_mass(r2, params.density))
            t2, rho2, frozen, meff = int(lin.type_of_mass(tables, m2)), params.density, False, m1 * m2 / (m1 + m2)
        elif kind == "bottom":
            r2, t2, rho2, frozen, meff = rw, lin.LIG_TYPE_BOTTOM, params.density, True, m1
        else:  # the rigid top wall: one free disk carrying its mass M_w
            M = params.top_mass
            r2, t2, rho2, frozen = rw, lin.LIG_TYPE_TOP, M / (math.pi * rw ** 2), False
            meff = m1 * M / (m1 + M)
        pairs.append({"kind": kind, "r1": r1, "r2": r2, "type1": t1, "type2": t2,
                      "rho1": params.density, "rho2": rho2, "frozen": frozen, "m_eff": meff,
                      "v0": 0.05 * math.sqrt(scene.pressure / params.density)})
    return pairs


def measure_restitution(scene, workdir: Path, which=None, params=None, tables=None,
                        sample=None) -> list[dict]:
    """Run head-on two-disk collisions in LIGGGHTS with the scene's contact tables.

    Args:
        scene (xval.scene.Scene): the scene.
        workdir (Path): where the data, input and log are written (kept).
        which (list[tuple] | None): pairs as ("grain", d1, d2), ("bottom", d1, None)
            or ("top", d1, None) [m]; default d_min-d_min, d-d, d_max-d_max,
            d_min-d_max, d-bottom wall, d-top wall.

    Returns:
        list[dict]: per pair kind, d1, d2 [m], m_eff [kg/m], e_target, e_analytic
        (the mapping's phase-averaged prediction), e_measured (mean over
        :data:`RESTITUTION_PHASES` phases of the step grid at first touch),
        e_phase_min, e_phase_max [-].

    Raises:
        EngineError: LIGGGHTS failed.
    """
    params = params or soft_contact_parameters(scene, ENGINE)
    sample = sample or make_sample(scene)
    tables = tables or lin.contact_tables(scene, sample, params)
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    base = _restitution_pairs(scene, sample, params, tables, which)
    n_report = len(base)
    if not any(p["kind"] == "bottom" for p in base):  # LIGGGHTS needs atom type 1 present
        base += _restitution_pairs(scene, sample, params, tables, [("bottom", scene.d, None)])
    # every pair at RESTITUTION_PHASES phases of the step grid at first touch
    pairs = []
    for p in base:
        u0 = p["v0"] * (1.0 if p["frozen"] else 2.0)
        for k in range(RESTITUTION_PHASES):
            pairs.append(dict(p, gap=(k + 0.5) / RESTITUTION_PHASES * u0 * params.dt))
    tc = max(params.contact_time(p["m_eff"]) for p in pairs)
    steps = int(math.ceil(2.0 * tc / params.dt)) + 12
    rmax = max(max(p["r1"], p["r2"]) for p in pairs)
    box = (2 * len(pairs) + 2) * 2.5 * rmax
    (workdir / "two_disk.data").write_text(lin.two_disk_data_text(pairs, box, tables.n_types))
    (workdir / "in.two_disk").write_text(
        lin.two_disk_text(params, tables, pairs, "two_disk.data", steps, "final.dump"))
    with LiggghtsProcess(workdir, workdir / "transcript.liggghts", workdir / "log.liggghts") as proc:
        proc.run("include in.two_disk")
    _, a = read_atom_dump(workdir / "final.dump")
    order = np.argsort(a["id"])
    vx = a["vx"][order]
    out = []
    for b in range(n_report):
        p = base[b]
        u0 = p["v0"] * (1.0 if p["frozen"] else 2.0)
        e = []
        for k in range(b * RESTITUTION_PHASES, (b + 1) * RESTITUTION_PHASES):
            e.append(float((vx[2 * k + 1] - vx[2 * k]) / u0))
        out.append({"kind": p["kind"], "d1": 2 * p["r1"], "d2": 2 * p["r2"], "m_eff": p["m_eff"],
                    "e_target": params.restitution, "e_analytic": params.pair_restitution(p["m_eff"]),
                    "e_measured": float(np.mean(e)), "e_phase_min": min(e), "e_phase_max": max(e)})
    return out


# --------------------------------------------------------------------------
# the run
# --------------------------------------------------------------------------

class _Run:
    """State of one run (the loop reads like the protocol)."""

    def __init__(self, scene, out: Path, options: RunOptions):
        self.scene, self.out, self.options = scene, Path(out), options
        self.params = soft_contact_parameters(scene, ENGINE)
        self.timings = protocol_timings(scene, self.params)
        self.sample = make_sample(scene)
        self.tables = lin.contact_tables(scene, self.sample, self.params)
        self.progress = Progress(quiet=options.quiet)
        self.S = self.timings.series_every
        self.n_grains = scene.particles.n
        self.ke_scale = runaway_ke_scale(scene, self.sample, self.params.density)
        self.step = 0
        self.strain = 0.0
        self.h = scene.height0
        self.ov_max = 0.0
        self.ov_sum = 0.0
        self.ov_n = 0
        self.segment = 0
        self.writer: TrajectoryWriter | None = None
        self.proc: LiggghtsProcess | None = None
        self.versions = base_versions()
        self.state: dict = {}
        self._t_shear: float | None = None
        self._shear_base = 0.0

    # ---- files --------------------------------------------------------
    def _start_process(self) -> None:
        log = self.out / ("log.liggghts" if self.segment == 0 else f"log.{self.segment}.liggghts")
        self.proc = LiggghtsProcess(self.out, self.out / "in.liggghts", log, mpi=self.options.mpi)

    def _files(self, stage: int) -> dict[str, str]:
        """Series / overlap file names of this segment and stage (new readers)."""
        names = {"series_file": SERIES_FILE.format(seg=self.segment, stage=stage),
                 "overlap_file": OVERLAP_FILE.format(seg=self.segment, stage=stage)}
        for f in names.values():
            (self.out / f).unlink(missing_ok=True)
        self.series = SeriesReader(self.out / names["series_file"], "XS")
        self.overlaps = SeriesReader(self.out / names["overlap_file"], "XO")
        return names

    def _setup(self, source: str) -> str:
        return lin.setup_text(self.scene, self.params, self.timings, self.tables, source=source,
                              sample=self.sample)

    # ---- reading series -----------------------------------------------
    def _consume(self, stage: int, v: float = 0.0) -> dict | None:
        """Read new series and overlap rows, write them, check for blow-ups."""
        rows = self.series.read()
        ov = self.overlaps.read()
        if ov.size:
            ov = ov[ov[:, 0] > self.state.get("last_ov_step", -1)]
            if len(ov):
                self.state["last_ov_step"] = int(ov[-1, 0])
                touching = (ov[:, 1] > -1e19) & (ov[:, 2] > 0)
                if touching.any():
                    mx = float(ov[touching, 1].max())
                    if not math.isfinite(mx) or mx > self.timings.overlap_bound:
                        raise PhysicalFailure(
                            f"LIGGGHTS run blew up: overlap {mx / self.scene.d:.3g} d at step "
                            f"{int(ov[-1, 0])} exceeds {self.timings.overlap_bound / self.scene.d:.3g} d")
                    if stage == STAGE_SHEAR:   # common.OVERLAP_SAMPLING: shear, every contact
                        t = ov[touching]
                        smax, ssum, scount = reduced_overlap_samples(t[:, 1], t[:, 2], t[:, 3])
                        self.ov_max = max(self.ov_max, smax)
                        self.ov_sum += ssum
                        self.ov_n += scount
        if rows.size == 0:
            return None
        rows = rows[rows[:, 0] > self.step]
        if len(rows) == 0:
            return None
        if not np.all(np.isfinite(rows)):
            raise PhysicalFailure(f"LIGGGHTS run blew up: non-finite values near step {int(rows[-1, 0])}")
        step = rows[:, 0].astype(np.int64)
        h = rows[:, 2]
        if stage == STAGE_SHEAR:
            strain = self.strain + np.cumsum(self.S * rows[:, 12])
        else:
            strain = np.zeros(len(rows))
        V = self.scene.length * h
        cols = series_block(
            stage=np.full(len(rows), stage), strain=strain, h=h, top_y=h, top_vy=rows[:, 3],
            wall_force_top=rows[:, 4:6], wall_force_bottom=rows[:, 6:8], kinetic_energy=rows[:, 8],
            stress_contact=rows[:, 9:12] / V[:, None])
        self.writer.write_series(step, step * self.params.dt, **cols)
        ke = rows[:, 8] / self.ke_scale
        if ke_runaway(float(rows[:, 8].max()), self.ke_scale):
            raise PhysicalFailure(f"LIGGGHTS run blew up: kinetic energy {ke.max():.3g} x its "
                                  f"scale (limit {KE_RUNAWAY_FACTOR:g}) at step {int(step[ke.argmax()])}")
        self.step = int(step[-1])
        self.strain = float(strain[-1])
        self.h = float(h[-1])
        return {"vy": rows[:, 3], "h": h, "ke": ke, "ke_raw": rows[:, 8],
                "ke_translational": rows[:, 13]}

    # ---- frames -------------------------------------------------------
    def _frame(self) -> None:
        self.proc.run(lin.frame_dump_text("frame_atoms.dump", "frame_contacts.dump", self.params.dt))
        step, a = read_atom_dump(self.out / "frame_atoms.dump")
        if step != self.step:
            raise EngineError(f"LIGGGHTS: frame dump at step {step}, expected {self.step}")
        fr = frame_from_atoms(a["id"].astype(np.int64), np.column_stack([a["x"], a["y"]]),
                              np.column_stack([a["vx"], a["vy"]]), a["omegaz"],
                              a["ix"].astype(np.int64), self.sample)
        _, c = read_local_dump(self.out / "frame_contacts.dump", 9)
        L = self.scene.length
        br = np.column_stack([c[:, 2] - c[:, 4], c[:, 3] - c[:, 5]])
        br[:, 0] -= L * np.round(br[:, 0] / L)
        contacts = contacts_from_pairs(c[:, 0].astype(np.int64), c[:, 1].astype(np.int64),
                                       c[:, 6:8], br, self.n_grains)
        self.writer.write_frame(step=self.step, time=self.step * self.params.dt, strain=self.strain,
                                stage=STAGE_SHEAR, contacts=contacts, **fr)

    # ---- checkpoints --------------------------------------------------
    def _checkpoint(self) -> None:
        k = int(self.state.get("restart_index", 0)) + 1
        name = f"restart.{k % 2}.liggghts"
        self.proc.run(lin.restart_text(name))
        if getattr(self, "_t_shear", None) is not None:
            self.state["shear_wall_time_s"] = self._shear_base + time.perf_counter() - self._t_shear
        self.state.update(restart_index=k, restart=name, step=self.step, strain=self.strain,
                          ckpt_strain=self.strain,
                          h=self.h, n_frames=self.writer.n_frames, n_series=self.writer.n_series,
                          ov_max=self.ov_max, ov_sum=self.ov_sum, ov_n=self.ov_n,
                          segment=self.segment, scene_hash=self.scene.scene_hash(),
                          engine_hash=self.scene.engine_hash(ENGINE))
        atomic_write_text(self.out / CHECKPOINT_FILE, json.dumps(self.state, indent=1))

    def _load_checkpoint(self) -> bool:
        st = resume_checkpoint(self.out, self.scene, ENGINE, "restart") if self.options.resume else None
        if st is None:
            return False
        self.state = st
        self.step, self.strain, self.h = int(st["step"]), float(st["strain"]), float(st["h"])
        self.ov_max, self.ov_sum, self.ov_n = st["ov_max"], st["ov_sum"], int(st["ov_n"])
        self.segment = int(st["segment"]) + 1
        self.writer = TrajectoryWriter.reopen(self.out / "trajectory.h5", int(st["n_frames"]),
                                              int(st["n_series"]))
        return True

    # ---- stages -------------------------------------------------------
    def compress(self) -> None:
        sc, tm = self.scene, self.timings
        self.proc.run(self._setup("read_data data.liggghts") + lin.compression_text(
            sc, tm, **self._files(STAGE_COMPRESSION)))
        settled, ok_windows = False, 0
        h_prev = self.h
        while self.step < tm.compression_max_steps:
            n = min(tm.settle_window, self.S * math.ceil((tm.compression_max_steps - self.step) / self.S))
            self.proc.run(f"run {n}")
            raise_if_interrupted()
            r = self._consume(STAGE_COMPRESSION)
            if r is None:
                raise EngineError("LIGGGHTS: no series rows written in compression")
            # translational KE: spinning rattlers keep their rotation for ever
            chk = settle_check(h_prev, self.h, n, tm.dt, float(r["ke_translational"].max()),
                               settle_ke_scale(sc, self.sample, self.params.density, self.h),
                               tm.settle_tolerance, ok_windows)
            self.state.update(settle_rate=chk.rate, settle_ke=chk.ke)
            h_prev, ok_windows = self.h, chk.ok_windows
            self.progress.update("compression", self.step * tm.dt, sc.compression.max_time, self.step,
                                 extra=f"h = {self.h / sc.d:.4g} d, dh/dt/h = {chk.rate:.2e}/s, "
                                 f"KE* = {chk.ke:.2e}")
            if chk.settled:
                settled = True
                break
        self.state.update(h0=self.h, settled=settled, compression_steps=self.step,
                          shear_start_step=self.step, wall_speed=sc.wall_speed(self.h))

    def shear(self) -> None:
        """Shear to run.strain; a frame at the first series row past each multiple
        of run.output_every (frame 0, at strain 0, is written before)."""
        sc, tm = self.scene, self.timings
        v = float(self.state["wall_speed"])
        s0 = int(self.state["shear_start_step"])
        S, oe, target = self.S, sc.run.output_every, sc.run.strain
        tiny = 1e-12 * target
        while self.strain < target - tiny:
            k = self.writer.n_frames  # frame k is due at strain k * output_every
            goal = min(k * oe, target)
            n = chunk_steps(self.strain, goal, sc.strain_increment(v, tm.dt, self.h), S,
                            S * max(1, MAX_CHUNK // S))
            self.proc.run(f"run {n}")
            raise_if_interrupted()
            if self._consume(STAGE_SHEAR, v) is None:
                raise EngineError("LIGGGHTS: no series rows written in shear")
            if self.strain >= goal - tiny:
                self._frame()
            if (shear_checkpoint_due(self.strain, float(self.state.get("ckpt_strain", 0.0)))
                    and self.strain < target - tiny):
                self._checkpoint()
                if _STOP_AT_STRAIN is not None and self.strain >= _STOP_AT_STRAIN:
                    raise KeyboardInterrupt
            self.progress.update("shear", self.strain, target, self.step - s0,
                                 extra=f"h = {self.h / sc.d:.4f} d")

    # ---- driver -------------------------------------------------------
    def execute(self) -> EngineResult:
        sc, out = self.scene, self.out
        out.mkdir(parents=True, exist_ok=True)
        resumed = self._load_checkpoint()
        e_check = measure_restitution(sc, out / "restitution", params=self.params,
                                      tables=self.tables, sample=self.sample)
        t0 = time.perf_counter()
        try:
            if not resumed:
                for f in out.glob("restart.*.liggghts"):
                    f.unlink()
                for name in (CHECKPOINT_FILE, "in.liggghts"):
                    (out / name).unlink(missing_ok=True)
                data = data_file_text(sc, self.sample, self.params,
                                      types=lin.atom_types(self.tables, self.sample),
                                      n_types=self.tables.n_types)
                (out / "data.liggghts").write_text(data)
                self.writer = TrajectoryWriter.create(out / "trajectory.h5", sc, self.sample,
                                                      engine=ENGINE, versions=self.versions)
                self._start_process()
                self.compress()
                self.state["compression_time_s"] = time.perf_counter() - t0
                self.proc.run(lin.shear_text(sc, self.timings, self.state["wall_speed"],
                                             **self._files(STAGE_SHEAR)))
                self._frame()  # the state at the start of shear (strain 0)
                self._checkpoint()
            else:
                self._start_process()
                self.proc.run(self._setup(f"read_restart {self.state['restart']}") + lin.shear_text(
                    sc, self.timings, self.state["wall_speed"], first=False,
                    **self._files(STAGE_SHEAR)))
            self.versions.update(engine=ENGINE, engine_version=liggghts_version(self.proc.banner),
                                 liggghts_binary=str(liggghts_binary()))
            self.progress.done()
            self.progress.reset()
            self._shear_base = float(self.state.get("shear_wall_time_s", 0.0))
            self._t_shear = time.perf_counter()
            self.shear()
            shear_time = self._shear_base + time.perf_counter() - self._t_shear
            proc, self.proc = self.proc, None
            if proc.close() != 0:
                raise proc.failure()
        except BaseException:
            if self.proc is not None:
                self.proc.kill()
            if self.writer is not None:
                self.writer.close()
            raise
        finally:
            self.progress.done()
        w = self.writer
        w.set_attrs(h0=self.state["h0"], wall_speed=self.state["wall_speed"],
                    compression_settled=bool(self.state["settled"]), engine_versions=self.versions)
        w.finish()
        # the series / overlap text and the frame dumps are in the trajectory now
        for pattern in ("series.*.txt", "overlaps.*.txt", "frame_*.dump"):
            for f in out.glob(pattern):
                f.unlink()
        return self._result(shear_time, e_check)

    def _result(self, shear_time: float, e_check: list[dict]) -> EngineResult:
        sc, p, tb = self.scene, self.params, self.tables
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
            "compression_settled": bool(self.state["settled"]),
            "compression_steps": int(self.state["compression_steps"]),
            "compression_settle_rate": self.state.get("settle_rate"),
            "compression_settle_ke": self.state.get("settle_ke"),
            "series_every": self.S, "overlap_sample_every": self.timings.sample_every,
        }
        s0 = int(self.state["shear_start_step"])
        physics = {
            "engine": ENGINE, "inertia": "sphere", "inertia_factor": 0.4,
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
            steps=self.step - s0, strain=self.strain, wall_time_s=shear_time,
            compression_time_s=float(self.state.get("compression_time_s", math.nan)),
            h0=float(self.state["h0"]), wall_speed=float(self.state["wall_speed"]),
            **overlap_facts(self.ov_max, self.ov_sum, self.ov_n, sc.d),
            overlap_sampling=OVERLAP_SAMPLING.format(every=self.timings.sample_every),
            solver=solver, versions=self.versions, engine_physics=physics,
            not_honoured=not_honoured)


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
    return _Run(scene, Path(out_dir), options).execute()
