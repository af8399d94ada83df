"""The LAMMPS adapter of the MD protocol (:class:`LammpsEngine`: commands through
the LAMMPS Python module, in the driver's process, on every MPI rank)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from xval.trajectory import STAGE_COMPRESSION
from xval.units import minimum_image

from .. import common
from ..protocol import Engine, OverlapSample, SeriesRows, State
from .input import ENGINE, LOG_FILE, compression_script, contact_dump_command, setup_script, shear_script
from .io import contacts_from_columns, read_contacts
from .launch import open_lammps

__all__ = ["LammpsEngine", "force_carrying"]

#: columns of the ``fix ave/time`` series file (after the step column)
_SERIES_NCOL = 12


class LammpsEngine(Engine):
    """The LAMMPS adapter of the MD protocol (this process, every MPI rank).

    Args:
        out (Path): the run directory (the working directory).
        scene, sample, params, timings: the scene, its sample, mapping and timings.
    """
    name, key = "LAMMPS", ENGINE

    def __init__(self, out: Path, scene, sample, params, timings):
        self.out, self.scene, self.sample, self.params, self.t = out, scene, sample, params, timings
        self.lmp = open_lammps(None)
        self.rank = int(self.lmp.extract_setting("world_rank"))
        self.nranks = int(self.lmp.extract_setting("world_size"))
        self.root = self.rank == 0
        self.n = sample.n
        self.nb = len(sample.bottom_wall)
        self.nbody = self.n + self.nb + len(sample.top_wall)
        self.step = 0
        self._pre = True
        self._radius = None
        self._mass = None
        self._win_every = 0
        self._win: list = []
        self._energy = None
        self._pf_step = -1

    # ---- LAMMPS helpers -----------------------------------------------
    def cmd(self, text: str) -> None:
        """Issue commands (one per line); the next run does its full setup."""
        for line in text.splitlines():
            line = line.strip()
            if line and not line.startswith("#"):
                self.lmp.command(line)
                self._pre = True

    def gather(self, name: str, count: int, dtype: int = 1, compute: bool = False) -> np.ndarray:
        data = (self.lmp.gather(name, dtype, count) if compute
                else self.lmp.gather_atoms(name, dtype, count))
        a = np.ctypeslib.as_array(data).astype(np.float64)
        return a.reshape(-1, count) if count > 1 else a

    @property
    def radius(self) -> np.ndarray:
        """The engine's radii, body-index order (the pair data's ids index them) [m];
        gathered once (a collective call: every rank reaches it at the same point)."""
        if self._radius is None:
            self._radius = self.gather("radius", 1)
        return self._radius

    @property
    def mass(self) -> np.ndarray:
        """The engine's masses, body-index order [kg/m] (gathered once)."""
        if self._mass is None:
            self._mass = self.gather("rmass", 1)
        return self._mass

    def sync(self) -> None:
        self.gather("radius", 1)   # collective: every rank waits for the others

    # ---- the adapter --------------------------------------------------
    def setup(self, st: State, resumed: bool) -> None:
        sc, smp, p, t = self.scene, self.sample, self.params, self.t
        k = st.launches
        if resumed:
            self.lmp.command(f"log {LOG_FILE} append")
            self.cmd(setup_script(sc, smp, p, t, restart_file=st.restart_file,
                                  series_file=f"series_{k}.txt", strain_file=f"invh_{k}.txt"))
            if st.stage == STAGE_COMPRESSION:
                self.cmd(compression_script(t))
            else:
                self.cmd(shear_script(sc, st.v, t, resumed=True))
        else:
            self.lmp.command(f"log {LOG_FILE}")
            self.cmd(setup_script(sc, smp, p, t, series_file="series_0.txt", strain_file="invh_0.txt"))
            self.cmd(compression_script(t))
        self.step = int(self.lmp.extract_global("ntimestep"))
        self._series = common.SeriesReader(self.out / f"series_{k}.txt", engine="LAMMPS")
        self._invh = common.SeriesReader(self.out / f"invh_{k}.txt", engine="LAMMPS")
        self._invh_pending: dict[int, float] = {}
        self._ser_pending = np.zeros((0, _SERIES_NCOL))

    def step_state(self) -> dict:
        """Forces and torques of the last step (the restart file lacks them; the
        next frame's half-step velocities read them), every atom by id (collective)."""
        return {"f": self.gather("f", 3), "torque": self.gather("torque", 3)}

    def reload(self, st: State, step_state: dict) -> None:
        """``clear`` (when set up) and set up again from ``st.restart_file``, ``run 0``
        (computes and ghosts exist after a setup only), the step's forces and torques
        scattered back; the shear start's frame then takes its pairs from a fresh
        dump, as after the compression's frame."""
        if getattr(self, "_series", None) is not None:
            self.lmp.command("clear")
        self.setup(st, resumed=True)
        # computes and ghosts exist only after a run's setup; its forces (from the
        # full-step velocities) are then replaced by the step's own
        self.lmp.command("run 0 post no")
        self._pre = True
        for name in ("f", "torque"):
            a = np.ascontiguousarray(step_state[name], np.float64).reshape(-1)
            self.lmp.scatter_atoms(name, 1, 3, np.ctypeslib.as_ctypes(a))
        self._pf_step = self.step

    def _run(self, n: int) -> None:
        self.lmp.command(f"run {int(n)} post no" if self._pre else f"run {int(n)} pre no post no")
        self._pre = False
        self.step = int(self.lmp.extract_global("ntimestep"))

    def run(self, n: int) -> int:
        """``run n`` (``pre no`` unless a command came since the last run); while a
        window is open, in pieces ending on the sampled steps (``pre no`` pieces:
        the same dynamics, bit for bit)."""
        k = self._win_every
        if k <= 0:
            self._run(n)
            return self.step
        left = int(n)
        while left > 0:
            m = min(k - self.step % k, left)
            self._run(m)
            left -= m
            if self.step % k == 0:
                self._sample_window()
        return self.step

    def series(self, after_step: int, shear_start_step: int, v: float) -> SeriesRows | None:
        """Rows of the two ``fix ave/time`` files: instantaneous values, and the
        block mean of 1/h that gives each row's strain exactly (a shear row waits
        for it)."""
        ser = self._series.read()
        for row in self._invh.read():
            self._invh_pending[int(row[0])] = float(row[1])
        if ser.size:
            self._ser_pending = np.vstack([self._ser_pending, ser]) if self._ser_pending.size else ser
        f_incr = self.scene.strain_increment(1.0, self.params.dt, 1.0)  # f dt (v = h = 1)
        s = self.t.series_every
        rows, dstrain, keep = [], [], []
        last = after_step
        for row in self._ser_pending:
            step = int(row[0])
            if step <= last:
                continue
            d = 0.0
            if shear_start_step >= 0 and step > shear_start_step:
                if step not in self._invh_pending:
                    keep.append(row)
                    continue
                d = s * f_incr * v * self._invh_pending.pop(step)
            rows.append(row)
            dstrain.append(d)
            last = step
        self._ser_pending = np.array(keep) if keep else np.zeros((0, _SERIES_NCOL))
        for k in [k for k in self._invh_pending if k <= last]:
            self._invh_pending.pop(k)
        if not rows:
            return None
        a = np.array(rows)
        return SeriesRows(step=a[:, 0].astype(np.int64), h=a[:, 1], top_vy=a[:, 2],
                          wall_force_top=a[:, 3:5], wall_force_bottom=a[:, 5:7],
                          kinetic_energy=a[:, 7], stress_contact=a[:, 8:11],
                          ke_translational=a[:, 11], dstrain=np.array(dstrain))

    def _local(self, name: str, array: bool):
        from lammps import LMP_STYLE_LOCAL, LMP_TYPE_ARRAY, LMP_TYPE_VECTOR
        a = self.lmp.numpy.extract_compute(name, LMP_STYLE_LOCAL,
                                           LMP_TYPE_ARRAY if array else LMP_TYPE_VECTOR)
        if a is None:
            return np.zeros((0, 2)) if array else np.zeros(0)
        return np.asarray(a).reshape(-1, 2) if array else np.asarray(a).reshape(-1)

    def overlaps(self) -> OverlapSample:
        """Overlaps of every touching pair from LAMMPS's own pair list (``compute
        pid`` ids and ``compute pdist`` centre distances, ``cutoff radius``;
        wall-wall pairs are excluded from the neighbour list).

        One rank: read from memory. Several ranks: ``write_dump local`` (rank 0
        writes every rank's pairs) and a collective gather before the file is
        read, which also orders the series-file reads after rank 0's writes.
        Every rank then takes the same decision (blow-up or not).
        """
        if self.nranks == 1:
            ids, dist = self._local("pid", True), self._local("pdist", False)
        else:
            tmp = self.out / "pairs.tmp"
            self.lmp.command(f"write_dump all local {tmp.name} c_pid[1] c_pid[2] c_pdist "
                             "modify format float %.17g")
            self.gather("radius", 1)   # collective: rank 0 has closed the file
            c = common.read_dump(tmp)[2]
            ids, dist = c[:, :2], c[:, 2]
        if not np.all(np.isfinite(dist)):
            return OverlapSample(finite=False)
        ov = common.pair_overlaps(ids[:, 0], ids[:, 1], dist, self.radius)
        if not len(ov):
            return OverlapSample()
        return OverlapSample(max=float(ov.max()), total=float(ov.sum()), count=len(ov))

    def h(self) -> float:
        return float(self.lmp.extract_variable("h"))

    def start_shear(self, v: float) -> None:
        self.cmd(shear_script(self.scene, v, self.t))

    def frame(self):
        """The end-of-step state and the step's own contact forces.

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
        # one rank, first frame of this step: the pair data from memory (the
        # library invokes compute pf once per step: a second frame at the same
        # step, the shear start's, needs the dump's fresh invocation)
        memory = self.nranks == 1 and self._pf_step != self.step
        self.lmp.scatter_atoms("v", 1, 3, np.ctypeslib.as_ctypes(np.ascontiguousarray(vh).reshape(-1)))
        self.lmp.scatter_atoms("omega", 1, 3, np.ctypeslib.as_ctypes(np.ascontiguousarray(omh).reshape(-1)))
        try:
            if memory:
                pairs = self._pairs_from_memory()
                self._pf_step = self.step
            else:
                self.lmp.command(contact_dump_command(tmp.name))
        finally:
            self.lmp.scatter_atoms("v", 1, 3, v_raw)
            self.lmp.scatter_atoms("omega", 1, 3, om_raw)
        if not self.root:
            return None, None
        fr = common.frame_from_atoms(np.arange(1, self.nbody + 1), x, v, om3[:, 2], img, self.sample)
        contacts = contacts_from_columns(pairs, self.n) if memory else read_contacts(tmp, self.n)
        # the springs' energy and the dissipation rate with the velocities the forces saw
        self._energy = common.contact_energy(
            contacts, vh, wh, self.radius, self._pair_mass, self.params, n_grains=self.n,
            tangential_damping_ratio=self.params.tangential_damping_ratio)
        return fr, contacts

    def _pairs_from_memory(self) -> np.ndarray:
        """The columns of :func:`md_reference.lammps.input.contact_dump_command` (ids,
        normal and tangential force on atom 1, branch, normal force) from the
        computes in memory (one rank; copies, LAMMPS owns the arrays)."""
        from lammps import LMP_STYLE_LOCAL, LMP_TYPE_ARRAY
        ids = self._local("pid", True)
        pf = self.lmp.numpy.extract_compute("pf", LMP_STYLE_LOCAL, LMP_TYPE_ARRAY)
        pf = np.zeros((0, 7)) if pf is None else np.asarray(pf, np.float64).reshape(-1, 7)
        if len(pf) != len(ids):
            raise RuntimeError(f"LAMMPS: compute pf has {len(pf)} pairs, compute pid {len(ids)}")
        return np.column_stack([ids.astype(np.float64), pf]).copy()

    def energy_sample(self):
        return self._energy

    def write_restart(self, step: int) -> str:
        name = f"restart_{step}.lmp"
        self.lmp.command(f"write_restart {name}")
        # write_restart migrates atoms and rebuilds ghosts without a new neighbour
        # list: the next run must do its full setup ("pre no" would use a stale list)
        self._pre = True
        return name

    # ---- the window record --------------------------------------------
    def window_open(self, every: int) -> None:
        self._win_every = int(every)

    def window_close(self) -> None:
        self._win_every = 0

    def _sample_window(self) -> None:
        """This rank's force-carrying pairs now (:func:`force_carrying` on LAMMPS's
        own pair list, ``compute pid`` ids of the touching pairs, with the atoms'
        positions and velocities from memory, ghosts included).

        Not from ``compute pair/local force``: its recomputation (the granular
        pair style's ``single``) changes the run (measured: invoked every step of
        a window, the series left the uninterrupted run's bits within 10 steps;
        ``pid`` / ``pdist`` alone leave them unchanged)."""
        lmp = self.lmp
        ids = self._local("pid", True)
        nall = int(lmp.extract_setting("nlocal")) + int(lmp.extract_setting("nghost"))
        nloc = int(lmp.extract_setting("nlocal"))
        tag = np.asarray(lmp.numpy.extract_atom("id", nelem=nall)).reshape(-1).astype(np.int64)
        x = np.asarray(lmp.numpy.extract_atom("x", nelem=nall, dim=3))[:, :2]
        v = np.asarray(lmp.numpy.extract_atom("v", nelem=nall, dim=3))[:, :2]
        where = np.full(self.nbody + 1, -1, np.int64)
        where[tag[nloc:]] = np.arange(nloc, nall)
        where[tag[:nloc]] = np.arange(nloc)          # owned copies first
        a = ids[:, 0].astype(np.int64)
        b = ids[:, 1].astype(np.int64)
        ia, ib = where[a], where[b]
        if np.any(ia < 0) or np.any(ib < 0):
            raise RuntimeError("LAMMPS: a pair atom is neither owned nor a ghost on its rank")
        ok = force_carrying(x[ia], x[ib], v[ia], v[ib], None, a - 1, b - 1, self.radius,
                            self._pair_mass, self.params, self.scene.length)
        a, b = a[ok] - 1, b[ok] - 1
        self._win.append((self.step, np.minimum(a, b) * self.nbody + np.maximum(a, b)))

    @property
    def _pair_mass(self) -> np.ndarray:
        """The mass each body has in a pair's m_eff [kg/m]: its own, the rigid top
        wall's M_w for a top-wall disk (LAMMPS takes the body's mass)."""
        if getattr(self, "_pm", None) is None:
            m = self.mass.copy()
            m[self.n + self.nb:] = self.params.top_mass
            self._pm = m
        return self._pm

    def window_samples(self) -> list[tuple[int, np.ndarray]]:
        out, self._win = self._win, []
        if self.nranks == 1:
            return out
        path = self.out / f"window_{self.rank}.npz"
        steps = np.array([s for s, _ in out], np.int64)
        sizes = np.array([len(k) for _, k in out], np.int64)
        keys = np.concatenate([k for _, k in out]) if out else np.zeros(0, np.int64)
        np.savez(path, steps=steps, sizes=sizes, keys=keys)
        self.sync()
        if not self.root:
            self.sync()
            return [(int(s), np.zeros(0, np.int64)) for s in steps]
        merged = [[k] for _, k in out]
        for r in range(1, self.nranks):
            p = self.out / f"window_{r}.npz"
            with np.load(p) as z:
                parts = np.split(z["keys"], np.cumsum(z["sizes"])[:-1]) if len(z["sizes"]) else []
                if not np.array_equal(z["steps"], steps):
                    raise RuntimeError("LAMMPS ranks sampled the window at different steps")
            for m, k in zip(merged, parts):
                m.append(k)
        self.sync()   # the other ranks may overwrite their files only now
        return [(int(s), np.concatenate(m)) for s, m in zip(steps, merged)]

    def close(self) -> None:
        self.sync()
        self.lmp.close()


def force_carrying(xa, xb, va, vb, dist, ia, ib, radius, mass, params, length: float) -> np.ndarray:
    """Which touching pairs carry force: f_n = k_n delta - eta(m_eff) v_n > 0, the
    mapping's linear spring-dashpot (LAMMPS ``hooke`` with ``damping
    coeff_restitution`` or ``mass_velocity``: eta =
    ``params.damping_coefficient(m_eff)``), v_n = (v_a - v_b) . n the separation
    rate along n = (x_a - x_b) / |x_a - x_b| (minimum image in x) — the frames'
    ``active`` (there from LAMMPS's own f_n).

    Args:
        xa, xb, va, vb ((C, 2) float64): positions [m], velocities [m/s] of both atoms.
        dist ((C,) float64 | None): the engine's centre distances [m]; None: from
            the positions.
        ia, ib ((C,) int): body indices.
        radius, mass ((n_bodies,) float64): radii [m], pair masses [kg/m].
        params (md_reference.mapping.SoftContactParameters): the mapping.
        length (float): periodic length L [m].

    Returns:
        (C,) bool.
    """
    d = np.asarray(xa, np.float64) - np.asarray(xb, np.float64)
    dx = minimum_image(d[:, 0], length)
    dy = d[:, 1]
    r = np.sqrt(dx * dx + dy * dy)
    dv = np.asarray(va, np.float64) - np.asarray(vb, np.float64)
    vn = (dv[:, 0] * dx + dv[:, 1] * dy) / np.where(r > 0, r, 1.0)
    delta = radius[ia] + radius[ib] - (r if dist is None else np.asarray(dist, np.float64))
    mi, mj = mass[ia], mass[ib]
    meff = mi * mj / (mi + mj)
    if params.damping == "restitution":
        eta = params.damping_factor * np.sqrt(meff * params.k_n)
    else:
        eta = params.eta_n0 * meff
    return (delta > 0) & (params.k_n * delta > eta * vn)

