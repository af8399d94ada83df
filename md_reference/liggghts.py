"""The LIGGGHTS pipeline: ``xval run SCENE --engine liggghts --out DIR``.

LIGGGHTS-PUBLIC 3.8.0 (Debian ``liggghts``) runs the identical scene as the
LAMMPS pipeline: the sample of :func:`xval.sample.make_sample`, the parameters
of :func:`md_reference.mapping.soft_contact_parameters`, the protocol of
:func:`md_reference.mapping.protocol_timings`, the output conversion of
:mod:`md_reference.common`. LIGGGHTS-specific text is in
:mod:`md_reference.liggghts_input`, the process driver and file readers in
:mod:`md_reference.liggghts_io`.

Protocol: the shared one (:class:`md_reference.protocol.Protocol`: compression
windows with the settle rule, shear chunks, frames, series, checkpoints in both
stages, resume, blow-up checks, the window record) driving
:class:`LiggghtsEngine`, the adapter that issues LIGGGHTS commands through its
stdin: ``read_data`` of the mapping's data file (grain types = mass classes),
contact tables, walls (bottom without integrator and 1e9 x its mass, so its
torques stay readable for the series' xy; top a rigid body, ``fix rigid single
force * off on off torque * off off off``, loaded by ``fix addforce``); the
compression drag; at the switch to shear the drag removed, top ``v_x = v``,
bottom at rest or ``fix move`` at ``-v``, strain = sum over steps of
``scene.strain_increment(v, dt, h)`` (``fix ave/time`` over each series window
of ``v_dgam``). Chunks continue with ``run N pre no post no`` unless a command
came since the last run (the full setup of a plain ``run`` cost 1.5-3 ms per
chunk on 600 disks) and are whole overlap samples up to about 5e5 atom-steps
(:meth:`LiggghtsEngine.chunk_limit`). Series and overlaps come from ``fix print``
files, frames from a binary ``write_dump`` of the atoms (bit for bit, 0.1 ms to
read against 3 ms for the ``%.17g`` text) and a ``dump local`` of the pairs'
ids and forces (the branch vectors from the atoms' positions), the window
record's samples from a ``dump local`` every k steps while a window is open
(:func:`parse_window_dump`).
Resume: ``read_restart`` of ``restart_<step>.liggghts`` in a new LIGGGHTS
process (``log.<k>.liggghts``); bitwise for some 10^4 steps after the restart,
then the run drifts away at 1e-14 relative (a full-precision restart, but not
all of LIGGGHTS's state is kept: measured in tests/integration/test_liggghts_run.py).

Kept in DIR: ``data.liggghts``, ``in.liggghts`` (every command sent; replays the
run with ``liggghts -in``), ``log.liggghts`` (and ``log.<k>.liggghts`` after a
resume), ``restitution/`` (the two-disk check with the run's tables). The
``fix print`` series files, frame and window dumps, restart files and
``checkpoint.json`` are deleted once the run is complete.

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
  top wall keeps its end-of-step v there (LIGGGHTS's fix rigid setup
  overwrites it), and its pairs are corrected to the step's own forces
  afterwards (:func:`top_wall_step_forces`), so frames agree with the series to
  rounding on the 40-disk test scene and within 4.5e-5 sigma_yy on the default
  one (6e-4 and 3e-4 before the correction, which also lost the sliding
  dissipation of one grain-wall contact in ten: the energy balance closed
  +2.4 % +- 0.7 % instead of -0.3 % +- 0.7 %).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from xval.engine_api import EngineError, EngineResult, PhysicalFailure, RunOptions, base_versions
from xval.sample import make_sample
from xval.scene import SceneError
from xval.trajectory import STAGE_COMPRESSION, STAGE_SHEAR

from . import liggghts_input as lin
from .common import (CHECKPOINT_FILE, OVERLAP_SAMPLING, contacts_from_pairs, frame_from_atoms,
                     overlap_facts, reduced_overlap_samples, resume_checkpoint,
                     half_step_velocities, contact_energy, SLIDING_RTOL)
from .liggghts_io import (LiggghtsProcess, SeriesReader, liggghts_binary, liggghts_version,
                          read_atom_dump, read_local_dump)
from .mapping import (data_file_text, disk_mass, protocol_timings, soft_contact_parameters,
                      solver_facts, check_top_wall_time_step)
from .protocol import CHECKPOINT_STRAIN, Engine, OverlapSample, Protocol, SeriesRows, State

__all__ = ["ENGINE", "available", "check", "run", "measure_restitution", "CHECKPOINT_STRAIN",
           "LiggghtsEngine", "parse_window_dump"]

ENGINE = "liggghts"

#: phases of the step grid at first touch averaged in the restitution check [-]
RESTITUTION_PHASES = 8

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
    check_top_wall_time_step(scene, soft_contact_parameters(scene, ENGINE))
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
# the run: the shared protocol with the LIGGGHTS adapter
# --------------------------------------------------------------------------

#: columns of the ``fix print`` series rows (after the tag; liggghts_input._print_fixes)
_S_STEP, _S_H, _S_VY, _S_FT, _S_FB, _S_KE, _S_VIR, _S_DGAM, _S_KET = 0, 2, 3, 4, 6, 8, 9, 12, 13
#: I / (m r^2) LIGGGHTS integrates (nve/sphere: spheres whatever md.inertia asks)
LIGGGHTS_INERTIA_FACTOR = 0.4
#: a chunk's size [atom-steps]: the Python side costs 1.5-2 ms per chunk (the
#: stdin round trip, reading the series and overlap rows), 14 % of a 100-step chunk
#: of 552 atoms (benchmarks/bench_md_native.py); at 5e5 atom-steps (about 0.1 s of
#: LIGGGHTS) it is 2 %, and a Ctrl-C or a blow-up is seen within that
CHUNK_ATOM_STEPS = 500_000
#: most overlap samples per chunk (small scenes) [-]
MAX_CHUNK_SAMPLES = 20
#: the frame's files (liggghts_input.frame_dump_text): the atoms binary, the pairs text
FRAME_ATOMS, FRAME_PAIRS = "frame_atoms.bin", "frame_contacts.dump"
#: the window record's dump: id1 id2 x1 y1 x2 y2 fx fy of pair/gran/local
WINDOW_COLUMNS = ("id1", "id2", "x1", "y1", "x2", "y2", "fx", "fy")


class LiggghtsEngine(Engine):
    """The LIGGGHTS adapter of the MD protocol (a LIGGGHTS process fed through stdin).

    Args:
        out (Path): the run directory.
        scene, sample, params, timings: the scene, its sample, mapping and timings.
        tables (liggghts_input.ContactTables): the per-type contact tables.
        mpi (int): LIGGGHTS ranks.
    """
    name, key = "LIGGGHTS", ENGINE

    def __init__(self, out: Path, scene, sample, params, timings, tables, mpi: int = 1):
        self.out, self.scene, self.sample, self.params, self.t = out, scene, sample, params, timings
        self.tables, self.mpi = tables, mpi
        self.proc: LiggghtsProcess | None = None
        self.n = sample.n
        self.nbody = sample.n + len(sample.bottom_wall) + len(sample.top_wall)
        self.step = 0
        self.segment = 0
        self._pre = True
        self._h = scene.height0
        self._last_ov_step = -1
        self._win_file: Path | None = None
        self._win_offset = 0
        self._win_count = 0
        self._energy = None

    # ---- process ------------------------------------------------------
    def send(self, text: str) -> None:
        """Commands (then wait for them); the next run does its full setup."""
        self.proc.run(text)
        self._pre = True

    def _files(self, stage: int) -> dict[str, str]:
        """Series / overlap file names of this segment and stage (new readers)."""
        names = {"series_file": SERIES_FILE.format(seg=self.segment, stage=stage),
                 "overlap_file": OVERLAP_FILE.format(seg=self.segment, stage=stage)}
        for f in names.values():
            (self.out / f).unlink(missing_ok=True)
        self._series = SeriesReader(self.out / names["series_file"], "XS")
        self._ov = SeriesReader(self.out / names["overlap_file"], "XO")
        return names

    def _setup_text(self, source: str) -> str:
        return lin.setup_text(self.scene, self.params, self.t, self.tables, source=source,
                              sample=self.sample)

    # ---- the adapter --------------------------------------------------
    def setup(self, st: State, resumed: bool) -> None:
        sc, t = self.scene, self.t
        self.segment = st.launches
        log = self.out / ("log.liggghts" if self.segment == 0 else f"log.{self.segment}.liggghts")
        self.proc = LiggghtsProcess(self.out, self.out / "in.liggghts", log, mpi=self.mpi)
        if not resumed:
            text = self._setup_text("read_data data.liggghts") + lin.compression_text(
                sc, t, **self._files(STAGE_COMPRESSION))
        elif st.stage == STAGE_COMPRESSION:
            text = self._setup_text(f"read_restart {st.restart_file}") + lin.compression_text(
                sc, t, first=False, **self._files(STAGE_COMPRESSION))
        else:
            text = self._setup_text(f"read_restart {st.restart_file}") + lin.shear_text(
                sc, t, st.v, first=False, **self._files(STAGE_SHEAR))
        self.send(text)
        self.step = st.step
        self._last_ov_step = st.step

    def versions(self) -> dict:
        return {"engine": ENGINE, "engine_version": liggghts_version(self.proc.banner),
                "liggghts_binary": str(liggghts_binary())}

    def chunk_limit(self, timings) -> int:
        """Whole overlap samples (``fix print`` every sample_every steps inside
        the run) up to about :data:`CHUNK_ATOM_STEPS` atom-steps, at most
        :data:`MAX_CHUNK_SAMPLES` of them."""
        per = int(timings.sample_every)
        k = math.ceil(CHUNK_ATOM_STEPS / (self.nbody * per))
        return per * max(1, min(MAX_CHUNK_SAMPLES, k))

    def run(self, n: int) -> int:
        """``run n`` (``pre no post no`` unless a command came since the last run)."""
        self.proc.run(f"run {int(n)} post no" if self._pre else f"run {int(n)} pre no post no")
        self._pre = False
        self.step += int(n)
        return self.step

    def series(self, after_step: int, shear_start_step: int, v: float) -> SeriesRows | None:
        rows = self._series.read()
        if rows.size == 0:
            return None
        rows = rows[rows[:, _S_STEP] > after_step]
        if len(rows) == 0:
            return None
        step = rows[:, _S_STEP].astype(np.int64)
        h = rows[:, _S_H]
        self._h = float(h[-1])
        shear = (shear_start_step >= 0) & (step > shear_start_step)
        return SeriesRows(step=step, h=h, top_vy=rows[:, _S_VY],
                          wall_force_top=rows[:, _S_FT:_S_FT + 2],
                          wall_force_bottom=rows[:, _S_FB:_S_FB + 2],
                          kinetic_energy=rows[:, _S_KE],
                          stress_contact=rows[:, _S_VIR:_S_VIR + 3] / (self.scene.length * h)[:, None],
                          ke_translational=rows[:, _S_KET],
                          dstrain=np.where(shear, self.t.series_every * rows[:, _S_DGAM], 0.0))

    def overlaps(self) -> OverlapSample:
        """The ``fix print`` rows of pair/gran/local's delta reduced per sample
        (max, mean, sum) since the last call (LIGGGHTS's own pair data)."""
        ov = self._ov.read()
        if ov.size == 0:
            return OverlapSample()
        ov = ov[ov[:, 0] > self._last_ov_step]
        if len(ov) == 0:
            return OverlapSample()
        self._last_ov_step = int(ov[-1, 0])
        finite = np.all(np.isfinite(ov[:, 1:4]), axis=1)
        if not finite.all():
            return OverlapSample(finite=False, step=int(ov[np.argmin(finite), 0]))
        touching = (ov[:, 1] > -1e19) & (ov[:, 2] > 0)
        if not touching.any():
            return OverlapSample()
        mx, tot, cnt = reduced_overlap_samples(ov[touching, 1], ov[touching, 2], ov[touching, 3])
        return OverlapSample(max=mx, total=tot, count=cnt,
                             per_sample=(ov[touching, 0].astype(np.int64), ov[touching, 1]))

    def h(self) -> float:
        return self._h

    def start_shear(self, v: float) -> None:
        self.send(lin.shear_text(self.scene, self.t, v, **self._files(STAGE_SHEAR)))

    def frame(self):
        self.send(lin.frame_dump_text(FRAME_ATOMS, FRAME_PAIRS, self.params.dt))
        step, a = read_atom_dump(self.out / FRAME_ATOMS, lin.FRAME_ATOM_COLUMNS)
        if step != self.step:
            raise EngineError(f"LIGGGHTS: frame dump at step {step}, expected {self.step}")
        ids = a["id"].astype(np.int64)
        x = np.column_stack([a["x"], a["y"]])
        fr = frame_from_atoms(ids, x, np.column_stack([a["vx"], a["vy"]]), a["omegaz"],
                              a["ix"].astype(np.int64), self.sample)
        _, c = read_local_dump(self.out / FRAME_PAIRS, len(lin.FRAME_PAIR_COLUMNS))
        i1, i2 = c[:, 0].astype(np.int64), c[:, 1].astype(np.int64)
        order = np.argsort(ids)                   # ids are 1..nbody (frame_from_atoms checks)
        xs = x[order]
        L = self.scene.length
        br = xs[i1 - 1] - xs[i2 - 1]              # x_1 - x_2, the minimum image
        br[:, 0] -= L * np.round(br[:, 0] / L)
        contacts = contacts_from_pairs(i1, i2, c[:, 2:4], br, self.n)
        contacts, self._energy = self._step_contacts(a, order, contacts)
        return fr, contacts

    def _step_contacts(self, a: dict, order: np.ndarray, contacts: dict):
        """The frame's contacts with the step's own top-wall forces
        (:func:`top_wall_step_forces`), and their
        :func:`md_reference.common.contact_energy` with the velocities the step's
        forces saw (v - dt/2 f / m from the dump's forces; no tangential dashpot
        here, so eta_t = 0; the angular velocity with the sphere inertia LIGGGHTS
        integrates, not the mapping's disc). ``order`` sorts the dump's rows by id."""
        col = {k: np.asarray(a[k], np.float64)[order] for k in
               ("vx", "vy", "omegaz", "fx", "fy", "tqz", "mass", "radius")}
        p = self.params
        n, nb = self.n, len(self.sample.bottom_wall)
        v_end = np.column_stack([col["vx"], col["vy"]])
        vh, wh = half_step_velocities(v_end, col["omegaz"],
                                      np.column_stack([col["fx"], col["fy"]]), col["tqz"],
                                      col["mass"], col["radius"], LIGGGHTS_INERTIA_FACTOR, p.dt, n, nb,
                                      p.top_mass)
        pair_mass = col["mass"].copy()
        pair_mass[n + nb:] = p.top_mass            # the rigid top wall: M_w enters m_eff
        first_top = n + nb
        if len(contacts["i"]) and first_top < self.nbody:
            # the dashpot and friction of each pair as if it touched the top wall (the
            # only pairs top_wall_step_forces uses; i is a grain in every such pair)
            i, j = np.asarray(contacts["i"]), np.asarray(contacts["j"])
            ti = self.tables.grain_type[np.minimum(i, n - 1)] - 1
            mi, mj = pair_mass[i], pair_mass[j]
            eta = self.tables.gamman[ti, lin.LIG_TYPE_TOP - 1] * mi * mj / (mi + mj)
            contacts = top_wall_step_forces(contacts, v_end[first_top] - vh[first_top], eta,
                                            self.tables.friction[ti, lin.LIG_TYPE_TOP - 1],
                                            first_top)
        return contacts, contact_energy(contacts, vh, wh, col["radius"], pair_mass, p, n_grains=n,
                                        tangential_damping_ratio=(p.tangential_damping_ratio
                                                                  if lin.TANGENTIAL_DAMPING else 0.0))

    def energy_sample(self):
        return self._energy

    def write_restart(self, step: int) -> str:
        name = f"restart_{step}.liggghts"
        self.send(lin.restart_text(name))
        return name

    # ---- the window record --------------------------------------------
    def window_open(self, every: int) -> None:
        """``dump local`` of the touching pairs every ``every`` steps (ids, both
        positions, force on the first) into a new file."""
        self._win_count += 1
        self._win_file = self.out / f"window.{self.segment}.{self._win_count}.txt"
        self._win_file.unlink(missing_ok=True)
        self._win_offset = 0
        self.send(lin.window_dump_text(self._win_file.name, int(every)))

    def window_close(self) -> None:
        self.send("undump xwin\n")
        if self._win_file is not None:
            self._win_file.unlink(missing_ok=True)
        self._win_file = None

    def window_samples(self) -> list[tuple[int, np.ndarray]]:
        if self._win_file is None or not self._win_file.exists():
            return []
        with open(self._win_file, "rb") as fh:
            fh.seek(self._win_offset)
            text = fh.read()
        self._win_offset += len(text)
        return parse_window_dump(text.decode(), self.scene.length, self.nbody)

    def close(self) -> None:
        proc, self.proc = self.proc, None
        if proc is not None and proc.close() != 0:
            raise proc.failure()

    def kill(self) -> None:
        if self.proc is not None:
            self.proc.kill()


def top_wall_step_forces(contacts: dict, dv_top: np.ndarray, eta: np.ndarray, mu: np.ndarray,
                         first_top: int) -> dict:
    """The step's own forces of the grain / top-wall pairs of a LIGGGHTS frame.

    The frame's ``run 0`` recomputes every pair force from the stored state, with
    the grains' velocities set back to the step's half-step values; the rigid top
    wall cannot be set back (LIGGGHTS's ``fix rigid`` setup rewrites its disks'
    velocities with the body's end-of-step v), so its pairs' dashpots saw the
    wall's end-of-step velocity, ``dv_top`` = v_end - v_half faster. The normal
    force the step applied is F_n - eta (dv_top . n) (n from the wall disk to the
    grain); the tangential force is the spring k_t xi the step left (not
    recomputed: LIGGGHTS keeps xi), capped by the step's mu |F_n|: where the
    recomputation capped it at its own mu |F_n|, the step's cap replaces it. Without
    this about one grain-wall contact in ten that slid in the step looked stuck
    (|F_t| just under the recomputed cap) and its sliding dissipation was lost:
    the LIGGGHTS energy balance then closed 1.5-2.5 % high against LAMMPS's 0.3 %.

    Args:
        contacts (dict): the frame's contacts (``contacts_from_pairs``: a grain as i).
        dv_top ((2,) float64): the top wall's end-of-step minus half-step velocity [m/s].
        eta ((C,) float64): each pair's dashpot gamman m_eff [kg/(m s)].
        mu ((C,) float64): each pair's friction coefficient [-].
        first_top (int): the first top-wall body index [-].

    Returns:
        dict: the contacts with the grain / top-wall forces and active flags replaced.
    """
    j = np.asarray(contacts["j"], np.int64)
    top = j >= first_top
    if not top.any():
        return contacts
    f = np.array(contacts["force"], np.float64).reshape(-1, 2)
    b = np.asarray(contacts["branch"], np.float64).reshape(-1, 2)[top]
    nv = b / np.hypot(b[:, 0], b[:, 1])[:, None]
    ft = f[top]
    fn_rec = np.einsum("ck,ck->c", ft, nv)
    tang = ft - fn_rec[:, None] * nv
    fn = fn_rec - eta[top] * (nv @ np.asarray(dv_top, np.float64)[:2])
    tmag = np.hypot(tang[:, 0], tang[:, 1])
    capped = (tmag > 0) & (tmag >= mu[top] * np.abs(fn_rec) * (1.0 - SLIDING_RTOL))
    scale = np.where(capped, mu[top] * np.abs(fn) / np.where(tmag > 0, tmag, 1.0), 1.0)
    f[top] = fn[:, None] * nv + scale[:, None] * tang
    active = np.array(contacts["active"], np.int8)
    active[top] = (fn > 0).astype(np.int8)
    return {**contacts, "force": f, "active": active}


def parse_window_dump(text: str, length: float, nbody: int) -> list[tuple[int, np.ndarray]]:
    """Samples of the window dump (:func:`liggghts_input.window_dump_text`) ->
    [(step, keys)] of the force-carrying pairs: f . (x_1 - x_2) > 0 (minimum
    image in x), keys lo * nbody + hi of the body indices (atom id - 1)."""
    out = []
    ncol = len(WINDOW_COLUMNS)
    for block in text.split("ITEM: TIMESTEP\n")[1:]:
        head, _, body = block.partition("ITEM: ENTRIES")
        step = int(head.split("\n", 1)[0])
        body = body.split("\n", 1)[1] if "\n" in body else ""
        a = np.array(body.split(), dtype=np.float64)
        a = a.reshape(-1, ncol) if a.size else np.zeros((0, ncol))
        bx = a[:, 2] - a[:, 4]
        bx -= length * np.round(bx / length)
        fn = a[:, 6] * bx + a[:, 7] * (a[:, 3] - a[:, 5])
        sel = fn > 0
        i = a[sel, 0].astype(np.int64) - 1
        j = a[sel, 1].astype(np.int64) - 1
        out.append((step, np.minimum(i, j) * nbody + np.maximum(i, j)))
    return out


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
        not_honoured=not_honoured)
