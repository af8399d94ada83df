"""The LAMMPS run driver: ``python -m md_reference.lammps_driver DIR`` (under mpiexec for N ranks).

Started by :func:`md_reference.lammps.run`, which has written ``DIR/job.json``
(scene TOML, resume flag, versions) and ``DIR/data.lammps``. Every rank runs
this same code: the decisions (chunk lengths, stage changes, stop) use only
values every rank holds identically (the pair list, read from memory on one
rank and from a ``write_dump local`` file written by rank 0 on several; the
``fix ave/time`` files written by rank 0 and read after a collective call), so the ranks stay in
step; only rank 0 writes the trajectory, progress and the result files.

Exit status 0 and ``DIR/result.json`` on success. On a LAMMPS error (including
lost atoms) or a blow-up: ``DIR/error.txt`` holds one line (the LAMMPS message;
blow-ups start with ``physical:``), the trajectory stays marked incomplete,
and the exit status is 1.
"""
from __future__ import annotations

import json
import math
import os
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from xval.engine_api import Progress, install_interrupt_flag, raise_if_interrupted
from xval.sample import make_sample
from xval.scene import scene_from_toml
from xval.trajectory import STAGE_COMPRESSION, STAGE_SHEAR, TrajectoryWriter

from . import common
from .lammps import (CHECKPOINT_COMPRESSION_STEPS, CHECKPOINT_FILE, CHECKPOINT_STRAIN, ENGINE, ERROR_FILE, JOB_FILE, LOG_FILE,
                     RESULT_FILE, compression_script, contact_dump_command, open_lammps,
                     read_contacts, setup_script, shear_script)
from .mapping import protocol_timings, soft_contact_parameters

#: test hooks (environment): checkpoint intervals (shear strain, compression
#: steps; 0 = at every chunk end), and "stop like an interruption right after the
#: first checkpoint past this shear strain"
_CKPT_STRAIN = float(os.environ.get("XVAL_LAMMPS_CHECKPOINT_STRAIN", CHECKPOINT_STRAIN))
_CKPT_STEPS = int(os.environ.get("XVAL_LAMMPS_CHECKPOINT_STEPS", CHECKPOINT_COMPRESSION_STEPS))
_STOP_AT = os.environ.get("XVAL_LAMMPS_STOP_AT_STRAIN")

#: wall-clock seconds between writes of buffered series rows to the trajectory
SERIES_FLUSH_S = 5.0

from .protocol import KE_RUNAWAY_FACTOR, ke_runaway, runaway_ke_scale, shear_checkpoint_due  # noqa: E402


class BlowUp(RuntimeError):
    """A physically failed run (overlap or kinetic-energy runaway, NaN)."""


@dataclass
class State:
    """Everything a checkpoint must restore besides the LAMMPS restart file."""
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
    shear_lammps_s: float = 0.0   # of which inside LAMMPS ``run``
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
    n_frames: int = 0
    n_series: int = 0


class Driver:
    def __init__(self, out: Path, job: dict):
        self.out = out
        self.job = job
        self.scene = scene_from_toml(job["scene_toml"])
        self.sample = make_sample(self.scene)
        self.params = soft_contact_parameters(self.scene, ENGINE)
        self.t = protocol_timings(self.scene, self.params)
        self.resume = bool(job.get("resume"))
        self.lmp = open_lammps(None)
        self.rank = int(self.lmp.extract_setting("world_rank"))
        self.nranks = int(self.lmp.extract_setting("world_size"))
        self.root = self.rank == 0
        self.progress = Progress(quiet=bool(job.get("quiet")) or not self.root)
        self.writer: TrajectoryWriter | None = None
        self.state = State()
        self.n = self.sample.n
        self.nb = len(self.sample.bottom_wall)
        self.nbody = self.n + self.nb + len(self.sample.top_wall)
        self._pre = True
        self._t_stage = time.perf_counter()
        sc = self.scene
        self.ke_scale = runaway_ke_scale(sc, self.sample, self.params.density)
        self.is_wall = np.arange(self.nbody) >= self.n
        self._series_buffer: list = []
        self._t_flush = time.perf_counter()

    # ---- LAMMPS helpers -----------------------------------------------
    def cmd(self, text: str) -> None:
        for line in text.splitlines():
            line = line.strip()
            if line and not line.startswith("#"):
                self.lmp.command(line)
                self._pre = True

    def run_steps(self, n: int) -> None:
        raise_if_interrupted()  # a Ctrl-C whose KeyboardInterrupt was swallowed somewhere
        t0 = time.perf_counter()
        self.lmp.command(f"run {int(n)} post no" if self._pre else f"run {int(n)} pre no post no")
        if self.state.stage == STAGE_SHEAR:
            self.state.shear_lammps_s += time.perf_counter() - t0
        self._pre = False
        self.state.step = int(self.lmp.extract_global("ntimestep"))

    def gather(self, name: str, count: int, dtype: int = 1, compute: bool = False) -> np.ndarray:
        data = (self.lmp.gather(name, dtype, count) if compute
                else self.lmp.gather_atoms(name, dtype, count))
        a = np.ctypeslib.as_array(data).astype(np.float64)
        return a.reshape(-1, count) if count > 1 else a

    @property
    def radius(self) -> np.ndarray:
        """The engine's radii, body-index order (the pair data's ids index them) [m];
        gathered once (a collective call: every rank reaches it at the same point)."""
        if getattr(self, "_radius", None) is None:
            self._radius = self.gather("radius", 1)
        return self._radius

    @property
    def mass(self) -> np.ndarray:
        """The engine's masses, body-index order [kg/m] (gathered once)."""
        if getattr(self, "_mass", None) is None:
            self._mass = self.gather("rmass", 1)
        return self._mass

    # ---- setup ------------------------------------------------------------
    def start(self) -> None:
        st = self.state
        out = self.out
        if self.resume:
            ck = json.loads((out / CHECKPOINT_FILE).read_text())
            self.state = st = State(**ck)
            st.launches += 1
            self.lmp.command(f"log {LOG_FILE} append")
            self.cmd(setup_script(self.scene, self.sample, self.params, self.t,
                                  restart_file=st.restart_file,
                                  series_file=f"series_{st.launches}.txt",
                                  strain_file=f"invh_{st.launches}.txt"))
            if st.stage == STAGE_COMPRESSION:
                self.cmd(compression_script(self.t))
            else:
                self.cmd(shear_script(self.scene, st.v, self.t, resumed=True))
            if self.root:
                self.writer = TrajectoryWriter.reopen(out / "trajectory.h5", st.n_frames, st.n_series)
        else:
            st.launches = 0
            self.lmp.command(f"log {LOG_FILE}")
            self.cmd(setup_script(self.scene, self.sample, self.params, self.t,
                                  series_file="series_0.txt", strain_file="invh_0.txt"))
            self.cmd(compression_script(self.t))
            if self.root:
                self.writer = TrajectoryWriter.create(out / "trajectory.h5", self.scene, self.sample,
                                                      engine=ENGINE, versions=self.job.get("versions", {}))
        self.series = common.SeriesReader(out / f"series_{st.launches}.txt", engine="LAMMPS")
        self.invh = common.SeriesReader(out / f"invh_{st.launches}.txt", engine="LAMMPS")
        self._invh_pending: dict[int, float] = {}
        self._ser_pending = np.zeros((0, 12))

    # ---- per-chunk bookkeeping -------------------------------------------
    def sample_overlaps(self) -> np.ndarray:
        """Overlaps of every touching pair from LAMMPS's own pair list [m]
        (``compute pid`` ids and ``compute pdist`` centre distances, ``cutoff
        radius``; wall-wall pairs are excluded from the neighbour list).

        One rank: read from memory. Several ranks: ``write_dump local`` (rank 0
        writes every rank's pairs) and a collective gather before the file is
        read, which also orders the series-file reads after rank 0's writes.
        Every rank then takes the same decision (blow-up or not).
        """
        from lammps import LMP_STYLE_LOCAL, LMP_TYPE_ARRAY, LMP_TYPE_VECTOR
        if self.nranks == 1:
            ids = self.lmp.numpy.extract_compute("pid", LMP_STYLE_LOCAL, LMP_TYPE_ARRAY)
            dist = self.lmp.numpy.extract_compute("pdist", LMP_STYLE_LOCAL, LMP_TYPE_VECTOR)
            ids = np.zeros((0, 2)) if ids is None else np.asarray(ids).reshape(-1, 2)
            dist = np.zeros(0) if dist is None else np.asarray(dist).reshape(-1)
        else:
            tmp = self.out / "pairs.tmp"
            self.lmp.command(f"write_dump all local {tmp.name} c_pid[1] c_pid[2] c_pdist "
                             "modify format float %.17g")
            self.gather("radius", 1)   # collective: rank 0 has closed the file
            c = common.read_dump(tmp)[2]
            ids, dist = c[:, :2], c[:, 2]
        if not np.all(np.isfinite(dist)):
            raise BlowUp(f"non-finite pair distances at step {self.state.step}")
        ov = common.pair_overlaps(ids[:, 0], ids[:, 1], dist, self.radius)
        if len(ov) and ov.max() > self.t.overlap_bound:
            raise BlowUp(f"overlap {ov.max() / self.scene.d:.3g} d exceeds the bound "
                         f"{self.t.overlap_bound / self.scene.d:.3g} d at step {self.state.step}")
        return ov

    def consume_series(self) -> dict | None:
        """New rows of the two series files -> a series block (written on rank 0)."""
        st = self.state
        ser = self.series.read()
        inv = self.invh.read()
        for row in inv:
            self._invh_pending[int(row[0])] = float(row[1])
        if ser.size:
            self._ser_pending = np.vstack([self._ser_pending, ser]) if self._ser_pending.size else ser
        rows = []
        keep = []
        f_incr = self.scene.strain_increment(1.0, self.params.dt, 1.0)  # f dt (v = h = 1)
        s = self.t.series_every
        for row in self._ser_pending:
            step = int(row[0])
            if step <= st.last_series_step:
                continue
            shear = st.shear_start_step >= 0 and step > st.shear_start_step
            if shear:
                if step not in self._invh_pending:
                    keep.append(row)
                    continue
                st.strain += s * f_incr * st.v * self._invh_pending.pop(step)
            rows.append((step, STAGE_SHEAR if shear else STAGE_COMPRESSION, st.strain, row))
            st.last_series_step = step
        self._ser_pending = np.array(keep) if keep else np.zeros((0, 12))
        for k in [k for k in self._invh_pending if k <= st.last_series_step]:
            self._invh_pending.pop(k)
        if not rows:
            return None
        a = np.array([r[3] for r in rows])
        h = a[:, 1]
        ke = a[:, 7]
        if not np.all(np.isfinite(a)):
            raise BlowUp(f"non-finite series values near step {rows[-1][0]}")
        if ke_runaway(float(ke.max()), self.ke_scale):
            raise BlowUp(f"kinetic energy runaway ({ke.max():.3g} J/m > {KE_RUNAWAY_FACTOR:g} x "
                         f"{self.ke_scale:.3g}) at step {rows[-1][0]}")
        dt = self.params.dt
        block = common.series_block(
            stage=[r[1] for r in rows], strain=[r[2] for r in rows], h=h, top_y=h, top_vy=a[:, 2],
            wall_force_top=a[:, 3:5], wall_force_bottom=a[:, 5:7], kinetic_energy=ke,
            stress_contact=a[:, 8:11])
        steps = np.array([r[0] for r in rows], np.int64)
        if self.root:
            self._series_buffer.append((steps, block))
            if time.perf_counter() - self._t_flush > SERIES_FLUSH_S:
                self.flush_series()
        return {"step": steps, "ke_translational": a[:, 11], **block}

    def flush_series(self) -> None:
        """Write the buffered series rows to the trajectory (rank 0)."""
        if self.root and self._series_buffer:
            steps = np.concatenate([b[0] for b in self._series_buffer])
            cols = {k: np.concatenate([b[1][k] for b in self._series_buffer])
                    for k in self._series_buffer[0][1]}
            self.writer.write_series(steps, steps * self.params.dt, **cols)
            self._series_buffer = []
        self._t_flush = time.perf_counter()

    def write_frame(self, stage: int) -> None:
        """One frame: the end-of-step state and the step's own contact forces.

        ``compute pair/local`` recomputes the pair forces from the stored
        velocities. At the end of a step the owned atoms hold v(t + dt) while
        the ghosts (periodic images, other ranks' atoms) still hold the
        half-step v(t + dt/2) they were sent for the force computation, so a
        plain recomputation mixes the two in image / inter-rank pairs and
        differs from the step's forces in every pair's damping. Here the owned
        atoms' velocities are set back to v(t + dt/2)
        (:func:`md_reference.common.half_step_velocities`) for the dump and
        restored bit for bit after it: the frame's forces are the step's
        forces, and its contact stress the series' value.
        """
        st = self.state
        if st.last_frame_step == st.step and stage == STAGE_COMPRESSION:
            return
        v_raw = self.lmp.gather_atoms("v", 1, 3)
        om_raw = self.lmp.gather_atoms("omega", 1, 3)
        x = self.gather("x", 3)
        v = np.ctypeslib.as_array(v_raw).astype(np.float64).reshape(-1, 3)
        om3 = np.ctypeslib.as_array(om_raw).astype(np.float64).reshape(-1, 3)
        img = self.gather("c_img", 1, compute=True)
        f = self.gather("f", 3)
        tq = self.gather("torque", 3)
        vh, wh = common.half_step_velocities(
            v, om3[:, 2], f, tq[:, 2], self.mass, self.radius, self.params.inertia_factor,
            self.params.dt, self.n, self.nb, self.params.top_mass)
        omh = om3.copy()
        omh[:, 2] = wh
        tmp = self.out / "contacts.tmp"
        self.lmp.scatter_atoms("v", 1, 3, np.ctypeslib.as_ctypes(np.ascontiguousarray(vh).reshape(-1)))
        self.lmp.scatter_atoms("omega", 1, 3, np.ctypeslib.as_ctypes(np.ascontiguousarray(omh).reshape(-1)))
        try:
            self.lmp.command(contact_dump_command(tmp.name))
        finally:
            self.lmp.scatter_atoms("v", 1, 3, v_raw)
            self.lmp.scatter_atoms("omega", 1, 3, om_raw)
        self.flush_series()
        if self.root:
            fr = common.frame_from_atoms(np.arange(1, self.nbody + 1), x, v, om3[:, 2], img,
                                         self.sample)
            contacts = read_contacts(tmp, self.n)
            if stage == STAGE_SHEAR:
                st.n_contacts += len(contacts["i"])
                st.n_attractive += int(np.sum(contacts["active"] == 0))
            self.writer.write_frame(step=st.step, time=st.step * self.params.dt, strain=st.strain,
                                    stage=stage, contacts=contacts, **fr)
        st.last_frame_step = st.step
        st.n_frames += 1

    def checkpoint(self, force: bool = False) -> None:
        """A checkpoint when forced or due by the simulation's own schedule (steps
        in compression, strain in shear): every rank decides alike."""
        st = self.state
        if st.stage == STAGE_SHEAR:
            due = shear_checkpoint_due(st.strain, st.last_ckpt_strain, _CKPT_STRAIN)
        else:
            due = st.step - st.last_ckpt_step >= _CKPT_STEPS
        if not (force or due):
            return
        st.last_ckpt_step, st.last_ckpt_strain = st.step, st.strain
        self._accumulate_time()
        self.flush_series()
        old = st.restart_file
        st.restart_file = f"restart_{st.step}.lmp"
        self.lmp.command(f"write_restart {st.restart_file}")
        # write_restart migrates atoms and rebuilds ghosts without a new neighbour
        # list: the next run must do its full setup ("pre no" would use a stale list)
        self._pre = True
        st.n_series = self.writer.n_series if self.root else st.n_series
        if self.root:
            from xval.engine_api import atomic_write_text
            atomic_write_text(self.out / CHECKPOINT_FILE, json.dumps(asdict(st)))
            if old and old != st.restart_file:
                (self.out / old).unlink(missing_ok=True)
        if (_STOP_AT is not None and st.stage == STAGE_SHEAR and st.strain >= float(_STOP_AT)
                and not force):
            raise KeyboardInterrupt

    def _accumulate_time(self) -> None:
        now = time.perf_counter()
        if self.state.stage == STAGE_COMPRESSION:
            self.state.compression_time_s += now - self._t_stage
        else:
            self.state.shear_time_s += now - self._t_stage
        self._t_stage = now

    # ---- stages -----------------------------------------------------------
    def compress(self) -> None:
        st, t, sc = self.state, self.t, self.scene
        W = t.settle_window
        chunk = min(t.sample_every, W)
        while st.stage == STAGE_COMPRESSION:
            n = min(chunk, W - (st.step % W))
            self.run_steps(n)
            self.sample_overlaps()
            block = self.consume_series()
            if block is not None:
                # translational: spinning rattlers keep their rotation for ever
                st.window_ke_max = max(st.window_ke_max, float(block["ke_translational"].max()))
                h_now = float(block["h"][-1])
                if not math.isfinite(st.window_h0):
                    st.window_h0 = float(block["h"][0])
            else:
                h_now = float(self.lmp.extract_variable("h"))
            if st.step % W == 0:
                ke_scale = common.settle_ke_scale(sc, self.sample, self.params.density, h_now)
                chk = common.settle_check(st.window_h0, h_now, W, self.params.dt, st.window_ke_max,
                                          ke_scale, t.settle_tolerance, st.settled_windows)
                st.settle_rate, st.settle_ke = chk.rate, chk.ke
                st.settled_windows = chk.ok_windows
                st.window_h0, st.window_ke_max = h_now, 0.0
                self.progress.update("compression", st.step * self.params.dt, sc.compression.max_time,
                                     st.step, extra=f"h = {h_now / sc.d:.4g} d, "
                                     f"dh/dt/h = {chk.rate:.2e}/s, KE* = {chk.ke:.2e}")
                done = chk.settled
                if done or st.step >= t.compression_max_steps:
                    st.compression_settled = done
                    self.start_shear(h_now)
                    return
            self.checkpoint()

    def start_shear(self, h0: float) -> None:
        st = self.state
        self.write_frame(STAGE_COMPRESSION)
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
        self.cmd(shear_script(self.scene, st.v, self.t))
        self.write_frame(STAGE_SHEAR)
        st.next_frame_strain = self.scene.run.output_every
        self.progress.done()
        self.progress.reset()
        self.checkpoint(force=True)

    def shear(self) -> None:
        st, t, sc = self.state, self.t, self.scene
        target = sc.run.strain
        s = t.series_every
        h = st.h0
        eps = 1e-12
        while st.strain < target * (1 - eps):
            goal = min(st.next_frame_strain, target)
            n = common.chunk_steps(st.strain, goal, sc.strain_increment(st.v, self.params.dt, h),
                                   s, t.sample_every)
            self.run_steps(n)
            ov = self.sample_overlaps()
            if len(ov):   # common.OVERLAP_SAMPLING (every contact sample), kept in the checkpoint
                st.ov_max = max(st.ov_max, float(ov.max()))
                st.ov_sum += float(ov.sum())
                st.ov_count += len(ov)
            block = self.consume_series()
            if block is not None:
                h = float(block["h"][-1])
            if st.strain >= st.next_frame_strain * (1 - eps) or st.strain >= target * (1 - eps):
                self.write_frame(STAGE_SHEAR)
                while st.next_frame_strain <= st.strain * (1 + eps):
                    st.next_frame_strain += sc.run.output_every
            self.progress.update("shear", st.strain, target, st.step - st.shear_start_step,
                                 extra=f"h = {h / sc.d:.4g} d")
            self.checkpoint()
        self._accumulate_time()
        self.progress.done()

    def finish(self) -> dict:
        st = self.state
        d = self.scene.d
        res = {"steps": st.step - st.shear_start_step, "strain": st.strain,
               "wall_time_s": st.shear_time_s, "lammps_run_time_s": st.shear_lammps_s,
               "compression_time_s": st.compression_time_s,
               "h0": st.h0, "wall_speed": st.v,
               **common.overlap_facts(st.ov_max, st.ov_sum, st.ov_count, d),
               "compression_steps": st.compression_steps,
               "compression_settled": st.compression_settled,
               "settle_rate": st.settle_rate, "settle_ke": st.settle_ke,
               "attractive_fraction": (st.n_attractive / st.n_contacts) if st.n_contacts else 0.0,
               "n_atoms": self.nbody, "ranks": int(self.lmp.extract_setting("world_size"))}
        self.flush_series()
        if self.root:
            self.writer.finish()
            from xval.engine_api import atomic_write_text
            atomic_write_text(self.out / RESULT_FILE, json.dumps(res))
        return res


def _lammps_message(e: BaseException) -> str:
    msg = str(e).strip().strip("'\"")
    return " ".join(msg.split()) or type(e).__name__


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    install_interrupt_flag()
    out = Path(argv[0]).resolve()
    os.chdir(out)
    job = json.loads((out / JOB_FILE).read_text())
    drv = None
    rank = 0
    try:
        drv = Driver(out, job)
        rank = drv.rank
        drv.start()
        if drv.state.stage == STAGE_COMPRESSION:
            drv.compress()
        drv.shear()
        drv.finish()
        # a collective call: no rank may exit (and have mpiexec stop the others)
        # before rank 0 has written the trajectory's end and result.json
        drv.gather("x", 3)
        drv.lmp.close()
        return 0
    except BaseException as e:  # noqa: BLE001 - every failure becomes one line
        if isinstance(e, BlowUp):
            msg = "physical: " + str(e)
        elif isinstance(e, KeyboardInterrupt):
            msg = "interrupted"
        else:
            msg = _lammps_message(e)
        if rank == 0:
            try:
                (out / ERROR_FILE).write_text(msg + "\n")
            except OSError:
                pass
            if drv is not None and drv.writer is not None:
                drv.writer.close()
        sys.stderr.write(f"\nlammps driver (rank {rank}): {msg}\n")
        sys.stderr.flush()
        os._exit(130 if isinstance(e, KeyboardInterrupt) else 1)


if __name__ == "__main__":
    sys.exit(main())
