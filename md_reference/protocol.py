"""The one MD protocol (LAMMPS and LIGGGHTS): compression, shear, frames, series,
checkpoints, resume, blow-up checks, the force-carried window — driving a thin
engine adapter that only does what differs between the engines.

The loop (:class:`Protocol`, read :meth:`Protocol.run` first) decides; the
adapter (a subclass of :class:`Engine`: :class:`md_reference.lammps.adapter.LammpsEngine`,
:class:`md_reference.liggghts.adapter.LiggghtsEngine`) issues commands, reads state
and writes restart files. What the loop decides is therefore the same for both
engines:

* Chunks: every ``run`` is at most :meth:`Engine.chunk_limit` steps (LAMMPS:
  ``timings.sample_every``, md.thermo_every rounded up to whole series rows, 100
  by default; LIGGGHTS: whole multiples of it, about 5e5 atom-steps), cut at
  each compression settle window's end and, in shear, at the series row that
  reaches the next frame's strain (:func:`md_reference.common.chunk_steps`).
  Each chunk end reads the new series rows, checks for a blow-up (overlap bound,
  KE runaway, NaN) and for Ctrl-C (:func:`xval.engine_api.raise_if_interrupted`),
  and may write a frame or a checkpoint. Both engines continue a chunk with
  ``run N pre no post no`` (no new setup) unless a command was issued since the
  last run. Why (measured on 552-658 atoms): a LIGGGHTS ``run`` with its full
  setup costs 1.4-3 ms more than one with ``pre no``; a ``pre no`` chunk costs
  1.5-2 ms on the Python side (the round trip through LIGGGHTS's stdin, reading
  the series and overlap rows), 14 % of a 100-step chunk, while LIGGGHTS samples
  the overlaps inside the run (``fix print`` every sample_every steps), so its
  chunks can be longer without changing what is checked; the LAMMPS chunk
  boundary is the overlap sample (``compute pdist`` from memory) and cannot
  move without changing its checkpoint steps, hence its bits (its chunk costs
  0.6 ms of bookkeeping and 0.4 ms of sampling). 100 steps is 1/38 of a frame
  interval at the default I_e = 0.01; a chunk is 10-100 ms of wall time between
  two Ctrl-C checks. A blow-up is named at the first overlap sample past the
  bound, inside the chunk too (:attr:`OverlapSample.per_sample`), also when the
  engine stopped on its own before the chunk ended (LIGGGHTS: "Lost atoms";
  :meth:`Protocol.post_mortem`). End to end: benchmarks/bench_md_native.py (docs/results/bench.md,
  "MD at its native speed").
* Compression: windows of ``settle_window`` steps; the settle rule
  (:func:`md_reference.common.settle_check` against
  :func:`xval.settle.settle_ke_scale`) at each window end; checkpoints
  every :data:`CHECKPOINT_COMPRESSION_STEPS`; at its end a frame (stage 0).
* Shear: frame at strain 0 (walls at their speeds), then at the first series
  row past each multiple of run.output_every; checkpoints at the first chunk
  end :data:`CHECKPOINT_STRAIN` past the last (:func:`shear_checkpoint_due`).
* The window record (issue 13 item 6): for every shear frame at strain s_f the
  distinct pairs that carried force (touching, normal force > 0, as the frames'
  ``active``) at some sampled step whose strain lies in (s_f - run.z_window,
  s_f]; sampled every :func:`window_every` steps from the engine's own pair
  data, only while a window is open (plus the frame's own contacts), and None
  for a window not observed whole (frame 0, a resume inside it). Its cost
  (bench_md_native.py, the same run): +31 % of the shear wall time in LAMMPS
  (a ``run`` break and a pair-list read every 12 steps while the windows, half
  of the shear at the defaults, are open), +126 % in LIGGGHTS (the text of a
  ``dump local`` of ~1000 pairs every 12 steps, formatted by LIGGGHTS and
  parsed here). XVAL_MD_WINDOW_EVERY=0 turns it off.
* The energy balance (:meth:`Protocol.row_works`, nothing added to the engines'
  step loop): the series' ``work_drive`` sums the walls' drive power
  -(F_top,x v_top + F_bottom,x v_bottom) of each row times its series_every
  steps, ``work_external`` the load's work F_load dh (exact: the load is constant
  within a stage and the top wall moves by dh) and the compression's speed cap
  (-gamma n_t v_y^2 per row); ``kinetic_energy_total`` = the grains' KE +
  1/2 M_w v_y^2;
  at every frame a row of :data:`xval.trajectory.ENERGY_TABLE` with the
  springs' elastic energy and the contacts' dissipation rate from the frame's
  own pair forces (:func:`md_reference.common.contact_energy`; the adapter's
  :meth:`Engine.energy_sample`). The dissipation is sampled, not summed per
  step: compare.energy closes the balance within the sampling error.
* Overlap statistics of the shear stage over every contact sample
  (:data:`md_reference.common.OVERLAP_SAMPLING`), blow-up in both stages.
* Checkpoint = the engine's restart file + ``checkpoint.json`` (the
  :class:`State`); ``--resume`` reopens the trajectory at the checkpoint's
  frame and series counts.
* The compression store (:mod:`xval.compression_store`; the plan of
  :func:`compression_plan`, made by the launching process): at the end of
  compression (after its frame) the run stores the engine's restart file, the
  :class:`State`, the adapter's step state (:meth:`Engine.step_state`: LAMMPS's
  forces and torques of the last step, which the shear's first frame reads)
  and the trajectory so far, then *reloads its engine from that entry*
  (:meth:`Engine.reload`) and starts the shear; a run whose plan finds the
  entry sets its engine up from it the same way and starts the shear at once.
  Both shears start from the same restart file through the same commands, so
  they are the same bit for bit. An adapter without :meth:`Engine.reload`
  (LIGGGHTS: its read_restart reorders the atoms, so only a reload in the fresh
  run too would give the same bits, not implemented) runs without the store.

Test hooks (environment variables, read when a :class:`Protocol` is made; the
LAMMPS driver subprocess inherits them): :data:`HOOK_CHECKPOINT_STRAIN`,
:data:`HOOK_CHECKPOINT_STEPS` (0: at every chunk end), :data:`HOOK_STOP_AT_STRAIN`
/ :data:`HOOK_STOP_AT_STEP` (stop as if interrupted right after the first
scheduled checkpoint past that shear strain / step, either stage),
:data:`HOOK_WINDOW_EVERY` (the window sampling interval in steps).

Rules also used on their own: :func:`runaway_ke_scale` / :data:`KE_RUNAWAY_FACTOR`
/ :func:`ke_runaway` (blow-up by kinetic energy), :func:`top_offset` (h is the
distance between the walls' first rows), :func:`shear_checkpoint_due`.
"""
from __future__ import annotations

import json
import math
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from xval.engine_api import (EngineError, PhysicalFailure, Progress, atomic_write_text,
                             raise_if_interrupted)
from xval.settle import settle_ke_scale
from xval.trajectory import ENERGY_TABLE, ENERGY_UNITS, STAGE_COMPRESSION, STAGE_SHEAR, TrajectoryWriter
from xval.units import disk_mass

__all__ = ["KE_RUNAWAY_FACTOR", "runaway_ke_scale", "ke_runaway", "top_offset",
           "CHECKPOINT_STRAIN", "CHECKPOINT_COMPRESSION_STEPS", "shear_checkpoint_due",
           "window_every", "BlowUp", "State", "SeriesRows", "OverlapSample", "Engine",
           "Hooks", "Protocol", "CHECKPOINT_FILE", "SERIES_FLUSH_S", "compression_plan"]

#: a run is stopped as blown up when the grains' KE exceeds this many runaway_ke_scale
KE_RUNAWAY_FACTOR = 100.0

#: shear strain between restart checkpoints [-]
CHECKPOINT_STRAIN = 0.1
#: compression steps between restart checkpoints [-]
CHECKPOINT_COMPRESSION_STEPS = 200_000

from .common import CHECKPOINT_FILE  # noqa: E402  (the checkpoint of both pipelines in DIR)
from .common import FINAL_CHECKPOINT_DIR  # noqa: E402  (a finished run's last checkpoint)

#: wall-clock seconds between writes of buffered series rows to the trajectory
SERIES_FLUSH_S = 5.0

#: the compression store entry's files (the restart file, State, step state,
#: the trajectory up to the end of compression) and the run directory's flag
#: telling every rank whether the entry was stored
STORE_RESTART, STORE_STATE = "restart", "state.json"
STORE_STEP_STATE, STORE_TRAJECTORY = "step_state.npz", "trajectory.h5"
STORE_FLAG = "compression_stored.json"

#: test hooks (environment variable names)
HOOK_CHECKPOINT_STRAIN = "XVAL_MD_CHECKPOINT_STRAIN"
HOOK_CHECKPOINT_STEPS = "XVAL_MD_CHECKPOINT_STEPS"
HOOK_STOP_AT_STRAIN = "XVAL_MD_STOP_AT_STRAIN"
HOOK_STOP_AT_STEP = "XVAL_MD_STOP_AT_STEP"
HOOK_WINDOW_EVERY = "XVAL_MD_WINDOW_EVERY"


def runaway_ke_scale(scene, sample, density: float) -> float:
    """The natural kinetic-energy scale of a run, N Sigma d^2 + 1/2 M v_max^2 [J/m]:
    the elastic energy scale kappa times over, plus the grains moving at the
    larger of the compression speed cap and the shear wall speed at the loose
    height (M the grains' mass)."""
    m = float(np.sum(disk_mass(sample.radius, density)))
    v = max(scene.max_wall_speed, scene.wall_speed(sample.height))
    return scene.particles.n * scene.pressure * scene.d ** 2 + 0.5 * m * v * v


def ke_runaway(ke_max: float, scale: float) -> bool:
    """True when ``ke_max`` [J/m] exceeds :data:`KE_RUNAWAY_FACTOR` x ``scale``
    (or is not finite)."""
    return not math.isfinite(ke_max) or ke_max > KE_RUNAWAY_FACTOR * scale


def top_offset(sample) -> float:
    """y of the top wall's centre of mass minus the y of its first row [m]
    (0 for one row): h = ycm(top) - top_offset."""
    return float(np.asarray(sample.top_wall, np.float64)[:, 1].mean() - sample.height)


def shear_checkpoint_due(strain: float, last_strain: float,
                         every: float = CHECKPOINT_STRAIN) -> bool:
    """A shear checkpoint is due at a chunk end once the strain has grown by
    ``every`` since the last one [-]."""
    return strain - last_strain >= every * (1 - 1e-9)


def window_every(params) -> int:
    """Steps between the window record's pair samples: max(1, floor(t_c / (4 dt)))
    with t_c the mapping's contact time (smallest pair) [-]: every contact, which
    lasts about t_c or longer, is seen at about 4 sampled steps or more."""
    return max(1, int(math.floor(params.t_c / (4.0 * params.dt) + 1e-9)))


class BlowUp(PhysicalFailure):
    """A physically failed run (overlap or kinetic-energy runaway, NaN)."""


@dataclass
class State:
    """Everything a checkpoint must restore besides the engine's restart file
    (``checkpoint.json``)."""
    stage: int = STAGE_COMPRESSION
    step: int = 0
    strain: float = 0.0
    last_series_step: int = -1
    shear_start_step: int = -1
    h0: float = math.nan
    v: float = math.nan
    next_frame_strain: float = 0.0
    last_frame_step: int = -1
    # compression settling
    window_h0: float = math.nan
    window_ke_max: float = 0.0
    settled_windows: int = 0
    compression_settled: bool = False
    settle_rate: float = math.nan   # the last window's |dh/dt| / h [1/s] and KE / scale [-]
    settle_ke: float = math.nan
    compression_steps: int = 0
    # timings [s]
    compression_time_s: float = 0.0
    shear_time_s: float = 0.0
    shear_lammps_s: float = 0.0   # of which inside the engine's ``run`` (name kept from LAMMPS)
    # overlap statistics of the shear stage [m]
    ov_max: float = 0.0
    ov_sum: float = 0.0
    ov_count: int = 0
    n_contacts: int = 0        # touching pairs in the shear frames
    n_attractive: int = 0      # of which with normal force <= 0
    launches: int = 0
    restart_file: str = ""
    last_ckpt_step: int = 0      # step and shear strain of the last checkpoint
    last_ckpt_strain: float = 0.0
    # the energy balance [J/m]: works up to last_series_step, the gap and the total
    # kinetic energy at that row; rows of the energy table written
    work_drive: float = 0.0
    work_external: float = 0.0
    h_last: float = math.nan
    ke_total_last: float = math.nan
    n_energy_rows: int = 0
    n_frames: int = 0
    n_series: int = 0
    # window record [s]: time spent sampling pairs (inside the engine runs too)
    window_samples: int = 0
    window_time_s: float = 0.0
    # the compression store's record of this run (Protocol.compression_record), kept
    # for a --resume
    compression_record: dict = field(default_factory=dict)
    # the open window at the checkpoint (inf: none): where its sampling began, the
    # (step, strain) of its series rows, its samples in ``window_file`` (root)
    win_begin_strain: float = math.inf
    win_strain_of: list = field(default_factory=list)
    window_file: str = ""


@dataclass
class SeriesRows:
    """New complete series rows of an engine (one per series_every steps).

    Attributes:
        step ((R,) int64): step of each row.
        h, top_vy ((R,) float64): gap [m], top wall v_y [m/s].
        wall_force_top, wall_force_bottom ((R, 2) float64): grains' force on the walls [N/m].
        kinetic_energy ((R,) float64): grains' KE, translation + rotation [J/m].
        ke_translational ((R,) float64): its translational part [J/m].
        stress_contact ((R, 3) float64): (xx, yy, xy) over L h [Pa].
        dstrain ((R,) float64): shear strain of each row's block (0 in compression) [-].
    """
    step: np.ndarray
    h: np.ndarray
    top_vy: np.ndarray
    wall_force_top: np.ndarray
    wall_force_bottom: np.ndarray
    kinetic_energy: np.ndarray
    ke_translational: np.ndarray
    stress_contact: np.ndarray
    dstrain: np.ndarray

    def __len__(self) -> int:
        return len(self.step)


@dataclass(frozen=True)
class OverlapSample:
    """Overlap samples an engine took since the last call (its own pair data).

    Attributes:
        max (float): largest overlap [m] (0 without touching pairs).
        total (float): sum of the overlaps of every touching pair of every sample [m].
        count (int): contact samples in ``total`` [-].
        finite (bool): False when a pair distance was not finite.
        step (int): the step of the first non-finite sample; -1: the chunk's end
            (LAMMPS samples there).
        per_sample (tuple | None): (steps, largest overlap of each) of the samples
            taken inside the chunk (LIGGGHTS), so that a blow-up is named at the
            first sample that crossed the bound.
    """
    max: float = 0.0
    total: float = 0.0
    count: int = 0
    finite: bool = True
    step: int = -1
    per_sample: tuple | None = None


class Engine:
    """The engine adapter the :class:`Protocol` drives (what differs between engines).

    Attributes:
        name (str): "LAMMPS" / "LIGGGHTS" (messages).
        key (str): "lammps" / "liggghts" (trajectory engine name).
        root (bool): this process writes the trajectory and files (MPI rank 0).
    """
    name = "MD"
    key = "md"
    root = True

    def chunk_limit(self, timings) -> int:
        """The longest ``run`` [steps]: ``timings.sample_every`` (LAMMPS: its
        overlap sample is the chunk end); a multiple of it where the engine
        samples inside the run (LIGGGHTS)."""
        return int(timings.sample_every)

    def setup(self, state: State, resumed: bool) -> None:
        """Build the system: fresh from the data file with the compression fixes,
        or from ``state.restart_file`` with the fixes of ``state.stage``."""
        raise NotImplementedError

    def run(self, n: int) -> int:
        """Advance ``n`` steps (window samples every ``window_every`` steps while
        a window is open); returns the step reached."""
        raise NotImplementedError

    def series(self, after_step: int, shear_start_step: int, v: float) -> SeriesRows | None:
        """The complete series rows with step > ``after_step`` (None if none)."""
        raise NotImplementedError

    def overlaps(self) -> OverlapSample:
        """Overlap samples since the last call."""
        raise NotImplementedError

    def h(self) -> float:
        """The gap h now [m] (when no series row came with the chunk)."""
        raise NotImplementedError

    def start_shear(self, v: float) -> None:
        """Switch the fixes from compression to shear at wall speed v [m/s]."""
        raise NotImplementedError

    def frame(self) -> tuple[dict | None, dict | None]:
        """(frame arrays, contacts) at the present step (None, None off the root)."""
        raise NotImplementedError

    def energy_sample(self):
        """The last frame's :class:`md_reference.common.ContactEnergy` (root; None
        where the adapter measures none)."""
        return None

    def write_restart(self, step: int) -> str:
        """Write the engine's restart file; returns its name (in the run directory)."""
        raise NotImplementedError

    def window_open(self, every: int) -> None:
        """Start sampling force-carrying pairs every ``every`` steps (step % every == 0)."""
        raise NotImplementedError

    def window_close(self) -> None:
        """Stop sampling (the samples taken stay readable)."""
        raise NotImplementedError

    def window_samples(self) -> list[tuple[int, np.ndarray]]:
        """The samples taken since the last call [(step, pair keys)], keys = lo *
        n_bodies + hi of the force-carrying pairs (body indices), in step order
        (root: every rank's pairs; other ranks: [(step, empty)]). Collective."""
        raise NotImplementedError

    def sync(self) -> None:
        """A point every rank reaches together (MPI engines; no-op otherwise)."""

    def step_state(self) -> dict[str, np.ndarray]:
        """Arrays of the present step that the restart file lacks and the next
        frame reads (collective; every rank gets them). LAMMPS: forces and torques."""
        return {}

    def reload(self, state: State, step_state: dict[str, np.ndarray]) -> None:
        """Drop the present system and set it up again from ``state.restart_file``
        (``state.stage`` compression), as :meth:`setup` with ``resumed=True`` does,
        restoring ``step_state``. Called on a set-up engine (the fresh run after
        storing its compression) or a new one (a run starting from the store).
        Adapters that do not implement it run without the compression store."""
        raise NotImplementedError

    def versions(self) -> dict:
        return {}


@dataclass(frozen=True)
class Hooks:
    """The test hooks (environment variables, module docstring)."""
    checkpoint_strain: float = CHECKPOINT_STRAIN
    checkpoint_steps: int = CHECKPOINT_COMPRESSION_STEPS
    stop_at_strain: float | None = None
    stop_at_step: int | None = None
    window_every: int | None = None

    @classmethod
    def from_env(cls) -> "Hooks":
        e = os.environ
        stop = e.get(HOOK_STOP_AT_STRAIN)
        stop_step = e.get(HOOK_STOP_AT_STEP)
        every = e.get(HOOK_WINDOW_EVERY)
        return cls(checkpoint_strain=float(e.get(HOOK_CHECKPOINT_STRAIN, CHECKPOINT_STRAIN)),
                   checkpoint_steps=int(e.get(HOOK_CHECKPOINT_STEPS, CHECKPOINT_COMPRESSION_STEPS)),
                   stop_at_strain=float(stop) if stop else None,
                   stop_at_step=int(stop_step) if stop_step else None,
                   window_every=int(every) if every else None)


@dataclass
class _Window:
    """Pair samples of the open window(s): (step, keys) in step order."""
    begin_strain: float = math.inf     # strain at which sampling began (inf: not sampling)
    samples: list = field(default_factory=list)
    strain_of: list = field(default_factory=list)   # (step, strain) of series rows, shear


class Protocol:
    """The one MD run loop (module docstring).

    Args:
        engine (Engine): the adapter.
        scene, sample, params, timings: the scene, its sample, mapping and timings.
        out (Path): the run directory.
        resume (bool): continue from ``out/checkpoint.json``.
        versions (dict): for a new trajectory.
        quiet (bool): no progress line.
    """

    def __init__(self, engine: Engine, scene, sample, params, timings, out: Path, *,
                 resume: bool, versions: dict, quiet: bool, compression: dict | None = None):
        self.engine = engine
        #: the compression store plan (:func:`compression_plan`), None: no store
        self.plan = compression if (compression and not resume
                                    and type(engine).reload is not Engine.reload) else None
        #: what summary.json records of it (EngineResult.compression)
        self.compression_record: dict = ({"reused": False, "key": compression["key"],
                                          "store": compression["store"],
                                          "refused": compression.get("refused"),
                                          "stored_time_s": None, "restore_time_s": None}
                                         if self.plan else {})
        self._store_lock = None
        self.scene, self.sample, self.params, self.t = scene, sample, params, timings
        self.out = Path(out)
        self.resume = resume
        self.versions = versions
        self.root = engine.root
        self.hooks = Hooks.from_env()
        self.progress = Progress(quiet=quiet or not self.root)
        self.writer: TrajectoryWriter | None = None
        self.state = State()
        self.n = sample.n
        self.nbody = sample.n + len(sample.bottom_wall) + len(sample.top_wall)
        self.ke_scale = runaway_ke_scale(scene, sample, params.density)
        self.every = (window_every(params) if self.hooks.window_every is None
                      else self.hooks.window_every)   # 0: no window record
        self.zw = float(scene.run.z_window)
        self.win = _Window()
        self._series_buffer: list = []
        self._energy_buffer: list[dict] = []
        self._t_flush = time.perf_counter()
        self._t_stage = time.perf_counter()

    # ---- the run ------------------------------------------------------
    def run(self) -> State:
        """Compression (unless resumed past it or taken from the store), shear,
        finish; returns the state."""
        try:
            if not (self.plan and self.plan.get("reuse") and self.begin_from_store()):
                self.begin()
                if self.plan and self.root:     # hold the key while compressing it
                    from xval.compression_store import CompressionStore
                    self._store_lock = CompressionStore(self.plan["store"]).lock(self.plan["key"])
                    self._store_lock.__enter__()
            if self.state.stage == STAGE_COMPRESSION:
                self.compress()
        finally:
            self._release_store()
        self.shear()
        self.finish()
        return self.state

    def _release_store(self) -> None:
        if self._store_lock is not None:
            self._store_lock.__exit__(None, None, None)
            self._store_lock = None

    # ---- the compression store --------------------------------------------
    def _entry(self):
        """The plan's verified store entry, or None (the reason in the record)."""
        from xval.compression_store import CompressionStore, StoreError
        try:
            return CompressionStore(self.plan["store"]).verify(self.plan["key"])
        except (FileNotFoundError, StoreError) as e:
            self.compression_record["refused"] = f"{type(e).__name__}: {e}"
            return None

    def _restore(self, entry) -> float:
        """Set the engine up from a store entry (the State and step state it holds,
        the restart file read in place) and start the shear; returns h0."""
        st = State(**json.loads(entry.file(STORE_STATE).read_text()))
        with np.load(entry.file(STORE_STEP_STATE)) as z:
            step_state = {k: z[k] for k in z.files}
        st.restart_file = str(entry.file(STORE_RESTART))
        st.launches = 1
        self.engine.reload(st, step_state)
        st.restart_file = ""            # never a file of this run's (checkpoint() unlinks the old one)
        self.state = st
        return float(entry.facts["h0"])

    def begin_from_store(self) -> bool:
        """Start from the plan's stored compression: engine, state and trajectory
        (the stored one, with this run's header); False when the entry is gone or
        refused (the run compresses)."""
        t0 = time.perf_counter()
        entry = self._entry()
        if entry is None:
            self.compression_record["reused"] = False
            return False
        out = self.out
        h0 = self._restore(entry)
        st = self.state
        if not st.compression_settled and self.scene.run.unsettled == "stop":
            from xval.settle import unsettled_message
            raise PhysicalFailure(unsettled_message(
                self.engine.name, self.scene, h0, st.settle_rate, st.settle_ke,
                sample=self.sample, elapsed=st.step * self.params.dt))
        self.versions.update(self.engine.versions())
        if self.root:
            from xval.compression_store import restamp_trajectory
            import shutil
            shutil.rmtree(out / FINAL_CHECKPOINT_DIR, ignore_errors=True)   # as begin() does
            tmp = out / "trajectory.h5.tmp"
            shutil.copyfile(entry.file(STORE_TRAJECTORY), tmp)
            restamp_trajectory(tmp, self.scene, self.sample, self.engine.key, self.versions)
            os.replace(tmp, out / "trajectory.h5")
            self.writer = TrajectoryWriter.reopen(out / "trajectory.h5", st.n_frames, st.n_series,
                                                  tables={ENERGY_TABLE: st.n_energy_rows})
        self.compression_record["reused"] = True
        self.compression_record["stored_time_s"] = float(st.compression_time_s)
        st.compression_time_s = time.perf_counter() - t0
        self.compression_record["restore_time_s"] = st.compression_time_s
        self._t_stage = time.perf_counter()
        st.compression_record = self.compression_record
        self.start_shear(h0, stored=True)
        return True

    def store_compression(self, h0: float) -> None:
        """At the end of compression (after its frame): store the restart file,
        State, step state and trajectory, then reload the engine from the entry
        (so that this run's shear is that of every run reusing it)."""
        from xval.compression_store import CompressionStore, StoreError
        st, out = self.state, self.out
        self._accumulate_time()
        self.flush_series()
        name = self.engine.write_restart(st.step)
        step_state = self.engine.step_state()
        ok = True
        if self.root:
            st.n_series = self.writer.n_series
            st.n_energy_rows = self.writer.table_rows(ENERGY_TABLE)
            self.writer.f.flush()
            tmp_state, tmp_step = out / "compression_state.json.tmp", out / "compression_step.npz"
            try:
                tmp_state.write_text(json.dumps(asdict(st)))
                np.savez(tmp_step, **step_state)
                CompressionStore(self.plan["store"]).put(
                    self.plan["key"], self.plan["inputs"], self.engine.key,
                    {STORE_RESTART: out / name, STORE_STATE: tmp_state,
                     STORE_STEP_STATE: tmp_step, STORE_TRAJECTORY: out / "trajectory.h5"},
                    {"steps": st.step, "h0": h0, "settled": st.compression_settled,
                     "compression_time_s": st.compression_time_s,
                     "time": st.step * self.params.dt})
            except (OSError, StoreError) as e:
                ok = False
                self.compression_record["store_error"] = f"{type(e).__name__}: {e}"
            finally:
                tmp_state.unlink(missing_ok=True)
                tmp_step.unlink(missing_ok=True)
            atomic_write_text(out / STORE_FLAG, json.dumps({"stored": ok}))
        self._release_store()
        self.engine.sync()              # the entry is complete (or failed) on every rank
        ok = json.loads((out / STORE_FLAG).read_text())["stored"]
        (out / name).unlink(missing_ok=True) if self.root else None
        if not ok:
            return                      # the shear goes on in memory (no reuse possible)
        entry = self._entry()
        if entry is None:
            raise EngineError(f"compression store: the entry just stored was refused "
                              f"({self.compression_record.get('refused')})")
        comp_s = st.compression_time_s
        self._restore(entry)
        self.state.compression_time_s = comp_s
        self.state.compression_record = self.compression_record
        self._t_stage = time.perf_counter()

    def begin(self) -> None:
        out, eng = self.out, self.engine
        if self.resume:
            self.state = st = State(**json.loads((out / CHECKPOINT_FILE).read_text()))
            self.compression_record = dict(st.compression_record)
            st.launches += 1
            eng.setup(st, resumed=True)
            self.versions.update(eng.versions())  # as a fresh run records them (the summary's)
            self.restore_window()
            if self.root:
                self.writer = TrajectoryWriter.reopen(out / "trajectory.h5", st.n_frames, st.n_series,
                                                      tables={ENERGY_TABLE: st.n_energy_rows})
        else:
            if self.root:      # a final checkpoint of an earlier run in this directory
                import shutil
                shutil.rmtree(out / FINAL_CHECKPOINT_DIR, ignore_errors=True)
            self.state.launches = 0
            eng.setup(self.state, resumed=False)
            self.versions.update(eng.versions())
            if self.root:
                self.writer = TrajectoryWriter.create(out / "trajectory.h5", self.scene, self.sample,
                                                      engine=eng.key, versions=self.versions)
        self._t_stage = time.perf_counter()

    def run_chunk(self, n: int) -> None:
        raise_if_interrupted()  # a Ctrl-C whose KeyboardInterrupt was swallowed somewhere
        t0 = time.perf_counter()
        try:
            self.state.step = self.engine.run(int(n))
        except EngineError:
            # the engine stopped inside the chunk (LIGGGHTS: "Lost atoms" some samples
            # after a blow-up): the overlap samples it took before name the cause
            self.post_mortem()
            raise
        if self.state.stage == STAGE_SHEAR:
            self.state.shear_lammps_s += time.perf_counter() - t0

    def compress(self) -> None:
        st, t, sc = self.state, self.t, self.scene
        from .common import settle_check
        W = t.settle_window
        chunk = min(self.engine.chunk_limit(t), W)
        while st.stage == STAGE_COMPRESSION:
            self.run_chunk(min(chunk, W - (st.step % W)))
            self.check_overlaps()
            rows = self.consume_series()
            if rows is not None:
                # translational: spinning rattlers keep their rotation for ever
                st.window_ke_max = max(st.window_ke_max, float(rows.ke_translational.max()))
                h_now = float(rows.h[-1])
                if not math.isfinite(st.window_h0):
                    st.window_h0 = float(rows.h[0])
            else:
                h_now = float(self.engine.h())
            if st.step % W == 0:
                ke_scale = settle_ke_scale(sc, self.sample, self.params.density, h_now)
                chk = settle_check(st.window_h0, h_now, W, self.params.dt, st.window_ke_max,
                                   ke_scale, t.settle_tolerance, st.settled_windows)
                st.settle_rate, st.settle_ke = chk.rate, chk.ke
                st.settled_windows = chk.ok_windows
                st.window_h0, st.window_ke_max = h_now, 0.0
                self.progress.update("compression", st.step * self.params.dt, sc.compression_max_time,
                                     st.step, extra=f"h = {h_now / sc.d:.4g} d, "
                                     f"dh/dt/h = {chk.rate:.2e}/s, KE* = {chk.ke:.2e}")
                if chk.settled or st.step >= t.compression_max_steps:
                    st.compression_settled = chk.settled
                    if not chk.settled and sc.run.unsettled == "stop":
                        from xval.settle import unsettled_message
                        raise PhysicalFailure(unsettled_message(
                            self.engine.name, sc, h_now, chk.rate, chk.ke, sample=self.sample,
                            elapsed=st.step * self.params.dt))
                    self.start_shear(h_now)
                    return
            self.checkpoint()

    def start_shear(self, h0: float, stored: bool = False) -> None:
        """Switch to the shear stage at gap h0 (``stored``: the compression and its
        frame came from the store)."""
        if not stored:
            self.write_frame(STAGE_COMPRESSION)
            if self.plan is not None:
                self.store_compression(h0)
        st = self.state
        self._accumulate_time()
        st.compression_steps = st.step
        st.h0 = h0
        st.v = self.scene.wall_speed(h0)
        st.stage = STAGE_SHEAR
        st.shear_start_step = st.step
        st.strain = 0.0
        if self.root:
            self.writer.set_attrs(h0=h0, wall_speed=st.v, compression_steps=st.step,
                                  compression_settled=st.compression_settled)
        self.engine.start_shear(st.v)
        self.write_frame(STAGE_SHEAR)
        st.next_frame_strain = self.scene.run.output_every
        self.progress.done()
        self.progress.reset()
        self.checkpoint(force=True)

    def shear(self) -> None:
        st, t, sc = self.state, self.t, self.scene
        from .common import chunk_steps
        target = sc.run.strain
        s = t.series_every
        h = st.h0
        eps = 1e-12
        while st.strain < target * (1 - eps):
            goal = min(st.next_frame_strain, target)
            incr = sc.strain_increment(st.v, self.params.dt, h)
            n = self.window_cut(chunk_steps(st.strain, goal, incr, s, self.engine.chunk_limit(t)),
                                incr)
            self.window_schedule(st.strain + n * incr)
            self.run_chunk(n)
            self.check_overlaps()
            rows = self.consume_series()
            if rows is not None:
                h = float(rows.h[-1])
            if st.strain >= st.next_frame_strain * (1 - eps) or st.strain >= target * (1 - eps):
                self.write_frame(STAGE_SHEAR)
                while st.next_frame_strain <= st.strain * (1 + eps):
                    st.next_frame_strain += sc.run.output_every
            self.progress.update("shear", st.strain, target, st.step - st.shear_start_step,
                                 extra=f"h = {h / sc.d:.4g} d")
            self.checkpoint()
        self._accumulate_time()
        self.progress.done()

    def finish(self) -> None:
        self.flush_series()
        if self.root:
            self.writer.finish()
            self.keep_final_checkpoint()

    def keep_final_checkpoint(self) -> None:
        """Move the last checkpoint (checkpoint.json, the restart file and window
        samples it names) into ``FINAL_CHECKPOINT_DIR``, out of reach of the
        pipelines' clean-up: a ``--resume`` with a longer run.strain continues from
        it (:func:`md_reference.common.resume_checkpoint` moves it back), re-running
        the shear since it, bit for bit as the run going on would (the checkpoint
        schedule is the run's own). Nothing when the run has no checkpoint of its own."""
        import shutil
        out = self.out
        ck = out / CHECKPOINT_FILE
        if not ck.exists():
            return
        data = json.loads(ck.read_text())
        names = [data.get(k) for k in ("restart_file", "window_file")]
        if not names[0] or Path(names[0]).is_absolute() or not (out / names[0]).exists():
            return
        dest = out / FINAL_CHECKPOINT_DIR
        shutil.rmtree(dest, ignore_errors=True)
        dest.mkdir()
        for name in [n for n in names if n] + [CHECKPOINT_FILE]:   # the checkpoint last
            if (out / name).exists():
                os.replace(out / name, dest / name)

    # ---- chunk-end bookkeeping ------------------------------------------
    def post_mortem(self) -> None:
        """After the engine failed inside a chunk: a :class:`BlowUp` when its
        overlap samples crossed the bound (or went non-finite) before it stopped;
        nothing when they did not or cannot be read (the engine's error stands)."""
        try:
            self.check_overlaps()
        except BlowUp:
            raise
        except Exception:  # noqa: BLE001 - a dead engine may not answer: its error stands
            pass

    def check_overlaps(self) -> None:
        """Blow-up by overlap / NaN (both stages); shear statistics."""
        st = self.state
        ov = self.engine.overlaps()
        at = ov.step if ov.step >= 0 else st.step      # samples inside a long chunk
        if not ov.finite:
            raise BlowUp(f"non-finite pair distances at step {at}")
        bound = self.t.overlap_bound
        if ov.count and ov.max > bound:
            mx = ov.max
            if ov.per_sample is not None:               # the first sample past the bound
                steps, per = ov.per_sample
                k = int(np.argmax(np.asarray(per) > bound))
                at, mx = int(steps[k]), float(per[k])
            d = self.scene.d
            raise BlowUp(f"overlap {mx / d:.3g} d exceeds the bound {bound / d:.3g} d at step {at}")
        if st.stage == STAGE_SHEAR and ov.count:   # common.OVERLAP_SAMPLING
            st.ov_max = max(st.ov_max, ov.max)
            st.ov_sum += ov.total
            st.ov_count += ov.count

    def consume_series(self) -> SeriesRows | None:
        """New series rows -> strain, blow-up check, trajectory (buffered)."""
        from .common import series_block
        st = self.state
        rows = self.engine.series(st.last_series_step, st.shear_start_step, st.v)
        if rows is None or len(rows) == 0:
            return None
        keep = rows.step > st.last_series_step
        if not keep.all():
            rows = SeriesRows(**{k: v[keep] for k, v in rows.__dict__.items()})
            if len(rows) == 0:
                return None
        stage = np.empty(len(rows))
        strain = np.empty(len(rows))
        for k in range(len(rows)):
            step = int(rows.step[k])
            shear = st.shear_start_step >= 0 and step > st.shear_start_step
            if shear:
                st.strain += float(rows.dstrain[k])
                self.win.strain_of.append((step, st.strain))
            stage[k] = STAGE_SHEAR if shear else STAGE_COMPRESSION
            strain[k] = st.strain
            st.last_series_step = step
        w_drive, w_ext = self.row_works(rows, stage)
        ke_tot = rows.kinetic_energy + 0.5 * self.params.top_mass * rows.top_vy ** 2
        st.ke_total_last = float(ke_tot[-1])
        a = np.column_stack([rows.h, rows.top_vy, rows.wall_force_top, rows.wall_force_bottom,
                             rows.kinetic_energy, rows.stress_contact])
        if not np.all(np.isfinite(a)):
            raise BlowUp(f"non-finite series values near step {int(rows.step[-1])}")
        ke = float(rows.kinetic_energy.max())
        if ke_runaway(ke, self.ke_scale):
            raise BlowUp(f"kinetic energy runaway ({ke:.3g} J/m > {KE_RUNAWAY_FACTOR:g} x "
                         f"{self.ke_scale:.3g}) at step {int(rows.step[-1])}")
        block = series_block(stage=stage, strain=strain, h=rows.h, top_y=rows.h, top_vy=rows.top_vy,
                             wall_force_top=rows.wall_force_top,
                             wall_force_bottom=rows.wall_force_bottom,
                             kinetic_energy=rows.kinetic_energy, stress_contact=rows.stress_contact,
                             work_drive=w_drive, work_external=w_ext, kinetic_energy_total=ke_tot)
        if self.root:
            self._series_buffer.append((np.asarray(rows.step, np.int64), block))
            if time.perf_counter() - self._t_flush > SERIES_FLUSH_S:
                self.flush_series()
        return rows

    def row_works(self, rows: SeriesRows, stage: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Cumulative drive and external works at each new row [J/m] (advances the state).

        Drive: the row's instantaneous power -(F_top,x v_top + F_bottom,x v_bottom)
        times its series_every steps (the walls move in x only in shear). Load:
        F_load (y_top,k - y_top,k-1) = F_load dh, exact for a load constant within
        the stage. Compression speed cap: -gamma n_t v_y^2 of the row times its
        steps. Gravity on the grains (LIGGGHTS scenes with loading.gravity) is not
        tallied: ``work_external`` is NaN then.
        """
        st, t, p = self.state, self.t, self.params
        blk = t.series_every * p.dt
        n_top = len(self.sample.top_wall)
        shear = stage == STAGE_SHEAR
        v_top = np.where(shear, st.v, 0.0)
        v_bot = np.where(shear & (self.scene.walls.bottom == "counter"), -st.v, 0.0)
        p_drive = -(rows.wall_force_top[:, 0] * v_top + rows.wall_force_bottom[:, 0] * v_bot)
        f_load = -n_top * np.where(shear, t.shear_force_per_atom, t.compression_force_per_atom)
        h = np.asarray(rows.h, np.float64)
        h_prev = np.concatenate([[st.h_last if math.isfinite(st.h_last) else h[0]], h[:-1]])
        d_ext = f_load * (h - h_prev) + np.where(
            shear, 0.0, -t.top_drag_per_atom * n_top * rows.top_vy ** 2 * blk)
        if self.scene.loading.gravity != 0.0:
            d_ext = np.full(len(h), math.nan)
        w_drive = st.work_drive + np.cumsum(p_drive * blk)
        w_ext = st.work_external + np.cumsum(d_ext)
        st.work_drive, st.work_external = float(w_drive[-1]), float(w_ext[-1])
        st.h_last = float(h[-1])
        return w_drive, w_ext

    def flush_series(self) -> None:
        """Write the buffered series rows and energy samples to the trajectory (root;
        every SERIES_FLUSH_S, at checkpoints and at the end: one HDF5 flush)."""
        if self.root and self._series_buffer:
            steps = np.concatenate([b[0] for b in self._series_buffer])
            cols = {k: np.concatenate([b[1][k] for b in self._series_buffer])
                    for k in self._series_buffer[0][1]}
            self.writer.write_series(steps, steps * self.params.dt, flush=not self._energy_buffer,
                                     **cols)
            self._series_buffer = []
        if self.root and self._energy_buffer:
            rows = self._energy_buffer
            cols = {k: np.array([r[k] for r in rows]) for k in rows[0]}
            step = cols.pop("step")
            cols["stage"] = cols["stage"].astype(np.int8)
            cols["sliding"] = cols["sliding"].astype(np.int64)
            self.writer.write_table(ENERGY_TABLE, step, step * self.params.dt, units=ENERGY_UNITS,
                                    **cols)
            self._energy_buffer = []
        self._t_flush = time.perf_counter()

    # ---- the force-carried window -----------------------------------------
    def window_cut(self, n: int, incr: float) -> int:
        """A chunk of more than one overlap sample (LIGGGHTS) that would pass the
        next window's start ends two series rows before it instead, so that the
        sampling opens at most a chunk of that length early (not a whole long
        chunk: LIGGGHTS's window samples are its costliest output); ``n``
        otherwise [steps]."""
        st, s = self.state, self.t.series_every
        if n <= self.t.sample_every or math.isfinite(self.win.begin_strain) or self.every <= 0:
            return n
        start = self._recorded_from(st.next_frame_strain) - self.zw
        if not st.strain + n * incr >= start * (1 - 1e-9):
            return n
        rows = int(math.floor((start - st.strain) / (incr * s))) - 2
        return n if rows < 1 else min(n, rows * s)

    def window_schedule(self, strain_next: float) -> None:
        """Open sampling before the chunk that may reach the next window's start
        (next frame strain - z_window); ``strain_next`` is the chunk's predicted end."""
        st = self.state
        if math.isfinite(self.win.begin_strain) or self.every <= 0:
            return
        start = self._recorded_from(st.next_frame_strain) - self.zw
        if strain_next >= start * (1 - 1e-9):
            self.win.begin_strain = st.strain
            self.win.samples = []
            self.win.strain_of = [(st.step, st.strain)]
            self.engine.window_open(self.every)

    def window_pairs(self, contacts: dict | None) -> tuple[np.ndarray, np.ndarray] | None:
        """The frame's window pairs (i, j), or None when the window was not observed
        whole; then closes the sampling, or trims it when the next frame's window
        has begun already (run.z_window > run.output_every)."""
        st, win = self.state, self.win
        if not math.isfinite(win.begin_strain):
            return None
        if not self._recorded(min(st.next_frame_strain, self.scene.run.strain)):
            return None          # not a recorded frame: a later frame's window may be open
        t0 = time.perf_counter()
        lo = st.strain - self.zw
        whole = win.begin_strain <= lo + 1e-12 * max(1.0, abs(lo))
        win.samples += self.engine.window_samples()
        ss, sv = np.array(win.strain_of, np.float64).reshape(-1, 2).T
        steps = np.array([s for s, _ in win.samples], np.int64)
        strain_at = np.interp(steps, ss, sv) if len(steps) else np.zeros(0)
        pairs = None
        if whole and self.root:
            sel = (strain_at > lo) & (steps <= st.step)
            keys = [k for (_, k), m in zip(win.samples, sel) if m]
            if contacts is not None and len(contacts["i"]):
                act = np.asarray(contacts["active"]).astype(bool)
                i, j = np.asarray(contacts["i"])[act], np.asarray(contacts["j"])[act]
                keys.append(np.minimum(i, j) * self.nbody + np.maximum(i, j))
            u = np.unique(np.concatenate(keys)) if keys else np.zeros(0, np.int64)
            pairs = (u // self.nbody, u % self.nbody)
            st.window_samples += int(sel.sum())
        # the next window as a longer run has it (past run.strain too: the run's last
        # checkpoint then holds it, so that an extension records it whole)
        nxt = self._recorded_from(self._next_goal(), past_end=True) - self.zw
        if st.strain >= nxt * (1 - 1e-9):     # the next window is open already: trim
            win.samples = [x for x, s in zip(win.samples, strain_at) if s > nxt]
            first = max(0, int(np.searchsorted(sv, nxt, side="right")) - 1)
            win.strain_of = win.strain_of[first:]
        else:
            self.engine.window_close()
            self.win = _Window()
        st.window_time_s += time.perf_counter() - t0
        return pairs if whole else None

    def _recorded(self, g: float) -> bool:
        """Whether the frame of target strain ``g`` gets a window record: every
        ``run.z_window_every``-th frame of the output grid (k output_every, k a
        multiple of it)."""
        m, oe = self.scene.run.z_window_every, self.scene.run.output_every
        return m <= 1 or round(g / oe) % m == 0

    def _recorded_from(self, g: float, past_end: bool = False) -> float:
        """The target strain of the first recorded frame at or after target ``g``
        (inf when none is left in the run; with ``past_end``, the grid frame a
        longer run would record instead) [-]."""
        run = self.scene.run
        m, oe = run.z_window_every, run.output_every
        k = round(g / oe)
        k = -(-k // m) * m if m > 1 else k
        gk = k * oe
        if gk <= run.strain * (1 + 1e-9):
            return gk
        if self._recorded(run.strain) and g <= run.strain * (1 + 1e-9):
            return run.strain
        return gk if past_end else math.inf

    def _next_goal(self) -> float:
        """The strain of the frame after the one being written [-]."""
        st, oe = self.state, self.scene.run.output_every
        g = st.next_frame_strain
        while g <= st.strain * (1 + 1e-12):
            g += oe
        return g

    # ---- frames and checkpoints -------------------------------------------
    def write_frame(self, stage: int) -> None:
        """One frame at the present step (the adapter gives the step's own forces)."""
        st = self.state
        if st.last_frame_step == st.step and stage == STAGE_COMPRESSION:
            return
        fr, contacts = self.engine.frame()
        window = self.window_pairs(contacts) if stage == STAGE_SHEAR else None
        if self.root:
            if stage == STAGE_SHEAR:
                st.n_contacts += len(contacts["i"])
                st.n_attractive += int(np.sum(contacts["active"] == 0))
            self.writer.write_frame(step=st.step, time=st.step * self.params.dt, strain=st.strain,
                                    stage=stage, contacts=contacts, window_pairs=window, **fr)
            self.write_energy_sample(stage)
        st.last_frame_step = st.step
        st.n_frames += 1

    def write_energy_sample(self, stage: int) -> None:
        """The frame's row of the energy table (root): works and total KE at this
        step (NaN if no series row ends here), the springs' energy and the
        dissipation rate (NaN at the shear start: the walls' velocities were just
        set, the pair forces are the last compression step's)."""
        e = self.engine.energy_sample()
        if e is None:
            return
        st = self.state
        at_row = st.last_series_step == st.step
        start = st.step == st.shear_start_step
        nan = math.nan
        self._energy_buffer.append(dict(
            step=st.step, stage=stage,
            work_drive=st.work_drive if at_row else nan,
            work_external=st.work_external if at_row else nan,
            kinetic_energy_total=st.ke_total_last if at_row else nan,
            energy_elastic=e.elastic,
            dissipation_rate=nan if start else e.dissipation_rate,
            dissipation_normal=nan if start else e.normal_rate,
            dissipation_tangential=nan if start else e.tangential_rate,
            sliding=e.sliding))

    def checkpoint(self, force: bool = False) -> None:
        """A checkpoint when forced or due by the simulation's own schedule (steps
        in compression, strain in shear): every rank decides alike."""
        st = self.state
        if st.stage == STAGE_SHEAR:
            due = shear_checkpoint_due(st.strain, st.last_ckpt_strain, self.hooks.checkpoint_strain)
        else:
            due = st.step - st.last_ckpt_step >= self.hooks.checkpoint_steps
        if not (force or due):
            return
        st.last_ckpt_step, st.last_ckpt_strain = st.step, st.strain
        self._accumulate_time()
        self.flush_series()
        old = st.restart_file
        old_window = self.save_window()
        st.restart_file = self.engine.write_restart(st.step)
        st.n_series = self.writer.n_series if self.root else st.n_series
        if self.root:
            st.n_energy_rows = self.writer.table_rows(ENERGY_TABLE)
            st.compression_record = self.compression_record
            atomic_write_text(self.out / CHECKPOINT_FILE, json.dumps(asdict(st)))
            if old and old != st.restart_file:
                (self.out / old).unlink(missing_ok=True)
            if old_window and old_window != st.window_file:
                (self.out / old_window).unlink(missing_ok=True)
        h = self.hooks
        if not force and ((h.stop_at_strain is not None and st.stage == STAGE_SHEAR
                           and st.strain >= h.stop_at_strain)
                          or (h.stop_at_step is not None and st.step >= h.stop_at_step)):
            raise KeyboardInterrupt

    def save_window(self) -> str:
        """The open window into the checkpoint's state (its samples so far, taken
        from the engine, in ``window_file`` on the root), so that a resume or an
        extension records that window whole, as the run going on does; returns
        the previous ``window_file``. Collective."""
        st, win = self.state, self.win
        old = st.window_file
        st.window_file = ""
        st.win_begin_strain = win.begin_strain
        st.win_strain_of = [[int(a), float(b)] for a, b in win.strain_of]
        if not math.isfinite(win.begin_strain):
            st.win_strain_of = []
            return old
        win.samples += self.engine.window_samples()
        if self.root:
            name = f"checkpoint_window_{st.step}.npz"
            steps = np.array([s for s, _ in win.samples], np.int64)
            sizes = np.array([len(k) for _, k in win.samples], np.int64)
            keys = (np.concatenate([k for _, k in win.samples]).astype(np.int64)
                    if win.samples else np.zeros(0, np.int64))
            tmp = self.out / (name + ".tmp.npz")
            np.savez(tmp, steps=steps, sizes=sizes, keys=keys)
            os.replace(tmp, self.out / name)
            st.window_file = name
        return old

    def restore_window(self) -> None:
        """Reopen the window a checkpoint saved (:meth:`save_window`): its samples
        (root; the other ranks' samples are empty), its series rows' strains, and
        the engine's sampling."""
        st = self.state
        if not math.isfinite(st.win_begin_strain) or self.every <= 0:
            return
        samples = []
        path = self.out / st.window_file if st.window_file else None
        if self.root:
            if path is None or not path.exists():
                return            # samples lost: the window stays unobserved (as before)
            with np.load(path) as z:
                keys = np.split(z["keys"], np.cumsum(z["sizes"])[:-1]) if len(z["sizes"]) else []
                samples = [(int(s), k) for s, k in zip(z["steps"], keys)]
        self.win = _Window(begin_strain=st.win_begin_strain, samples=samples,
                           strain_of=[(int(a), float(b)) for a, b in st.win_strain_of])
        self.engine.window_open(self.every)

    def _accumulate_time(self) -> None:
        now = time.perf_counter()
        if self.state.stage == STAGE_COMPRESSION:
            self.state.compression_time_s += now - self._t_stage
        else:
            self.state.shear_time_s += now - self._t_stage
        self._t_stage = now


def compression_plan(scene, engine: str, params, timings, options, versions: dict,
                     resume: bool = False, shared: dict | None = None) -> dict | None:
    """The compression store plan of an MD run (made by the launching process,
    passed to :class:`Protocol`): None without a store (``options.compression_cache``
    unset), for a resumed run, or when a test hook stops the compression; else
    ``{store, key, inputs, reuse, refused}``. The key's physics: the contact
    mapping (kappa, restitution and damping, inertia, dt), the protocol timings,
    the MPI ranks and the compression checkpoint interval (a checkpoint's full
    setup reorders LAMMPS's force sums); ``versions`` those of the engine;
    with a shared start (compression.shared, ``shared``: its record) the digest
    of the packing it starts from. A run of this key compressing elsewhere is
    waited for (its lock).
    """
    from xval.compression_store import CompressionStore, compression_key, key_inputs
    hooks = Hooks.from_env()
    if resume or not getattr(options, "compression_cache", None) or hooks.stop_at_step is not None:
        return None
    physics = {"params": asdict(params), "timings": asdict(timings), "ranks": int(options.mpi),
               "checkpoint_steps": hooks.checkpoint_steps}
    if shared is not None:
        physics["shared_start"] = shared["digest"]
    keep = {k: versions.get(k) for k in sorted(versions) if k not in ("platform", "h5py")}
    inputs = key_inputs(scene, engine, physics, keep)
    key = compression_key(inputs)
    from xval.compression_store import StoreError
    store = CompressionStore(options.compression_cache)
    try:
        entry, refused = store.get(key)
        if entry is None:
            with store.lock(key):        # a run compressing this key: wait for its entry
                entry, again = store.get(key)
            refused = refused or again
    except (OSError, StoreError) as e:   # an unusable store: run without it
        import sys
        if not getattr(options, "quiet", False):
            sys.stderr.write(f"{engine}: compression store not used ({type(e).__name__}: {e})\n")
        return None
    return {"store": str(store.root), "key": key, "inputs": inputs, "reuse": entry is not None,
            "refused": refused}
