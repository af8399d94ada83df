"""The LIGGGHTS adapter of the MD protocol (:class:`LiggghtsEngine`: a LIGGGHTS
process fed through stdin) and the step's own top-wall forces of a frame."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from xval.engine_api import EngineError
from xval.trajectory import STAGE_COMPRESSION, STAGE_SHEAR
from xval.units import minimum_image

from ..common import (contact_energy, contacts_from_pairs, frame_from_atoms, half_step_velocities,
                      reduced_overlap_samples, SLIDING_RTOL)
from ..protocol import Engine, OverlapSample, SeriesRows, State
from . import input as lin
from .input import ENGINE
from .io import SeriesReader, parse_window_dump, read_atom_dump, read_local_dump
from .launch import LiggghtsProcess, liggghts_binary, liggghts_version

__all__ = ["LiggghtsEngine", "top_wall_step_forces", "CHUNK_ATOM_STEPS", "LIGGGHTS_INERTIA_FACTOR"]

SERIES_FILE = "series.{seg}.{stage}.txt"
OVERLAP_FILE = "overlaps.{seg}.{stage}.txt"


#: columns of the ``fix print`` series rows (after the tag; md_reference.liggghts.input._print_fixes)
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
#: the frame's files (md_reference.liggghts.input.frame_dump_text): the atoms binary, the pairs text
FRAME_ATOMS, FRAME_PAIRS = "frame_atoms.bin", "frame_contacts.dump"


class LiggghtsEngine(Engine):
    """The LIGGGHTS adapter of the MD protocol (a LIGGGHTS process fed through stdin).

    Args:
        out (Path): the run directory.
        scene, sample, params, timings: the scene, its sample, mapping and timings.
        tables (md_reference.liggghts.input.ContactTables): the per-type contact tables.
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
        br[:, 0] = minimum_image(br[:, 0], L)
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
    this, about one grain-wall contact in ten that slides in the step looks stuck
    (|F_t| just under the recomputed cap) and its sliding dissipation is lost: the
    LIGGGHTS energy balance then closes 1.5-2.5 % high against LAMMPS's 0.3 % (measured).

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

