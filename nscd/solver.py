"""The NSCD system (structure of arrays), its parameters, and the step driver.

:class:`System` holds every array the kernels touch; :class:`Params` is the
engine configuration, flattened to the kernel's P / IP arrays by
:meth:`Params.to_arrays`; :func:`advance` runs the multi-step kernel, growing
the contact-list capacity when needed and turning kernel failure codes into
:class:`xval.engine_api.PhysicalFailure`; :class:`SolverStats` summarises the
per-step statistics the kernel accumulates.

Convergence criterion, activation rule and residual: see
:mod:`nscd.kernels.step`.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numba
import numpy as np

from xval.engine_api import PhysicalFailure

from .kernels import layout as K
from .kernels import state as KS
from .kernels.step import advance as _advance_kernel

__all__ = ["Params", "System", "SolverStats", "make_system", "advance", "disk_mass"]


def disk_mass(radius: np.ndarray, density: float) -> tuple[np.ndarray, np.ndarray]:
    """Mass m = rho pi r^2 [kg/m] and inertia I = m r^2 / 2 [kg m] of the NSCD disks.

    Evaluated as ``(rho pi r) r``, not as :func:`xval.units.disk_mass` (``(rho pi) r^2``,
    the one every other module uses): the two differ in the last bit for about a
    third of the radii (30 of the 100 disks of inputs/default_quick.toml), and these
    masses enter every NSCD step, so the core's form would change every NSCD result.
    """
    r = np.asarray(radius, np.float64)
    m = density * np.pi * r * r
    return m, 0.5 * m * r * r


@dataclass
class Params:
    """Engine parameters (SI).

    Attributes:
        dt (float): time step [s].
        theta (float): theta of the scheme [-].
        tol (float): NLGS tolerance on the relative impulse change [-].
        iter_min (int): minimum sweeps [-].
        iter_max (int): maximum sweeps [-].
        dver (float): detection distance [m].
        mu_gg (float): grain-grain friction [-].
        mu_gw (float): grain-wall friction [-].
        e (float): Newton restitution [-].
        activation (str): "gap" or "closed".
        rebuild (str): "adaptive" or "fixed".
        n_ver (int): steps between rebuilds in fixed mode [-].
        n_super (int): fixed mode: steps between super-list builds (the list is
            then filtered from the super-list; built at the first list build at
            least n_super steps after the last); 0 builds every list from the
            cell grid [-].
        dsuper (float): super-list distance d_super (> dver) [m].
        top_mass (float): top-wall mass [kg/m]; inf makes it kinematic.
        top_force_y (float): external force on the top wall along y [N/m].
        vcap (float): cap on the top wall's downward free velocity [m/s].
        gravity (tuple[float, float]): gravity vector [m/s^2].
        length (float): period in x [m].
        h_ref (float): h at zero wall shifts [m].
        strain_factor (float): 2 (counter) or 1 (fixed bottom) [-].
        wall_speed (float): top-wall x speed used for the strain [m/s].
        overlap_limit (float): overlap that stops the run [m].
        vel_limit (float): speed that stops the run [m/s].
        settle_tol (float): compression settle tolerance [1/s, -].
        settle_scale (float): the settle rule's kinetic-energy scale over h^2,
            1/2 M (v(h) / h)^2 (:func:`xval.settle.settle_ke_scale` at h = 1 m);
            compression settles when the grains' translational KE over
            settle_scale h^2 and |dh/dt| / h stay below settle_tol [J/m^3].
        settle_steps (int): consecutive settled steps ending compression [-].
        max_time (float): longest compression [s].
        series_every (int): steps between series rows [-].
        relax (float): over-relaxation factor of the NLGS update, in (0, 2) [-].
        extrap_every (int): Aitken extrapolation of the NLGS iterates every k >= 2
            sweeps (kernels/accel.py); 0 off [-].
        sweep_order (int): 0 list order, 1 reversed, 2 alternating [-].
        threads (int): parts (x-slabs) and threads of the threaded block sweep when
            ``threaded``; 0 = numba's thread count [-].
        threaded_min_contacts (int): a step with fewer iterated contacts uses the
            serial sweep even when ``threaded`` (in the engine a fork/join per
            sweep cost more than it saved below about 4000 disks) [-].
        warm_start (bool): start each step's NLGS from the previous step's impulses
            (False: from zero, every step).
        stabilisation (str): position projection after each step (kernels/project.py):
            "none", "end" (x(t+dt)) or "mid" (the next step's mid-step configuration).
        accel (int): acceleration of the NLGS fixed point in place of the Aitken
            extrapolation (kernels/accel.py; serial sweep only): 0 none (Aitken when
            extrap_every > 0), 1 Anderson, 2 Nesterov momentum with restart [-].
        accel_mem (int): Anderson's memory (secant pairs kept), >= 1 [-].
        accel_every (int): Anderson / Nesterov move every k >= 1 sweeps [-].
        contact_order (int): the sweeps' contact order (layout.ORDER_*): 0 list order,
            1 by the warm-start normal impulse (largest first), 2 bottom-up, 3 top-down [-].
        threaded (bool): the threaded block sweep (x-slabs, one per numba thread)
            instead of the serial reference (not bitwise reproducible across
            thread counts).
    """
    dt: float = 1e-4
    theta: float = 0.5
    tol: float = 1e-3
    iter_min: int = 1
    iter_max: int = 200
    dver: float = 1e-3
    mu_gg: float = 0.0
    mu_gw: float = 0.0
    e: float = 0.0
    activation: str = "gap"
    rebuild: str = "adaptive"
    n_ver: int = 10
    n_super: int = 0
    dsuper: float = 0.0
    top_mass: float = math.inf
    top_force_y: float = 0.0
    vcap: float = math.inf
    gravity: tuple[float, float] = (0.0, 0.0)
    length: float = 1.0
    h_ref: float = 0.0
    strain_factor: float = 2.0
    wall_speed: float = 0.0
    overlap_limit: float = math.inf
    vel_limit: float = math.inf
    settle_tol: float = 1e-3
    settle_scale: float = 1.0
    settle_steps: int = 100
    max_time: float = math.inf
    series_every: int = 10
    relax: float = 1.0
    extrap_every: int = 0
    sweep_order: int = 0
    threaded: bool = False
    threads: int = 0
    threaded_min_contacts: int = 8000
    warm_start: bool = True
    stabilisation: str = "none"
    accel: int = 0
    accel_mem: int = 5
    accel_every: int = 1
    contact_order: int = 0

    def to_arrays(self, stage: int, strain_stop: float = math.inf,
                  track_from: float = math.inf) -> tuple[np.ndarray, np.ndarray]:
        """Flatten to the kernel's (P, IP) arrays for a stage (layout.STAGE_*); the
        shear steps whose strain exceeds ``track_from`` record their active pairs."""
        P = np.zeros(K.N_P)
        P[K.P_DT] = self.dt
        P[K.P_THETA] = self.theta
        P[K.P_TOL] = self.tol
        P[K.P_DVER] = self.dver
        P[K.P_MU_GG] = self.mu_gg
        P[K.P_MU_GW] = self.mu_gw
        P[K.P_E] = self.e
        P[K.P_TOP_INV_MASS] = 0.0 if not math.isfinite(self.top_mass) else 1.0 / self.top_mass
        P[K.P_TOP_FY] = self.top_force_y
        P[K.P_VCAP] = self.vcap
        P[K.P_GX], P[K.P_GY] = self.gravity
        P[K.P_L] = self.length
        P[K.P_H_REF] = self.h_ref
        P[K.P_STRAIN_FACTOR] = self.strain_factor
        P[K.P_VWALL] = self.wall_speed
        P[K.P_OVERLAP_LIMIT] = self.overlap_limit
        P[K.P_VEL_LIMIT] = self.vel_limit
        P[K.P_STRAIN_STOP] = strain_stop
        P[K.P_SETTLE_TOL] = self.settle_tol
        P[K.P_SETTLE_SCALE] = self.settle_scale
        P[K.P_MAX_TIME] = self.max_time
        P[K.P_RELAX] = self.relax
        P[K.P_DSUPER] = self.dsuper
        P[K.P_TRACK_FROM] = track_from
        IP = np.zeros(K.N_IP, np.int64)
        IP[K.IP_ITER_MIN] = self.iter_min
        IP[K.IP_ITER_MAX] = self.iter_max
        IP[K.IP_ACTIVATION] = {"gap": K.ACT_GAP, "closed": K.ACT_CLOSED}[self.activation]
        IP[K.IP_REBUILD] = {"adaptive": 0, "fixed": 1}[self.rebuild]
        IP[K.IP_N_VER] = self.n_ver
        IP[K.IP_N_SUPER] = self.n_super if self.rebuild == "fixed" else 0
        IP[K.IP_SERIES_EVERY] = self.series_every
        IP[K.IP_STAGE] = stage
        IP[K.IP_SETTLE_STEPS] = self.settle_steps
        IP[K.IP_SWEEP_ORDER] = self.sweep_order
        IP[K.IP_EXTRAP_EVERY] = self.extrap_every
        IP[K.IP_WARM_START] = 1 if self.warm_start else 0
        IP[K.IP_STABILISE] = {"none": 0, "end": 1, "mid": 2}[self.stabilisation]
        IP[K.IP_ACCEL] = self.accel
        IP[K.IP_ACCEL_MEM] = self.accel_mem
        IP[K.IP_ACCEL_EVERY] = self.accel_every
        IP[K.IP_CONTACT_ORDER] = self.contact_order
        # threaded: the number of parts of the block sweep (numba's thread count unless set)
        if self.threaded:
            use_threads(self.threads)
            IP[K.IP_PARALLEL] = self.threads if self.threads > 0 else max(1, numba.get_num_threads())
            IP[K.IP_PAR_MIN] = self.threaded_min_contacts
        else:
            IP[K.IP_PARALLEL] = 0
        return P, IP


def use_threads(k: int) -> None:
    """Prepare numba's threads for the threaded block sweep: prefer the OpenMP
    layer (measured at 16000 disks on 2 cores: block sweep 1.7-1.8x faster than
    serial with libgomp's default wait policy, 0.9x with tbb, 0.5x with
    workqueue, 0.7x with OMP_WAIT_POLICY=passive) unless the user chose a layer,
    and use min(k, NUMBA_NUM_THREADS) threads (k = 0: all). The layer is chosen
    when nscd.kernels is imported (:func:`nscd.kernels.prefer_omp_layer`): a
    cached parallel kernel starts the layer when it is loaded."""
    numba.set_num_threads(max(1, min(k, numba.config.NUMBA_NUM_THREADS)) if k > 0
                          else numba.config.NUMBA_NUM_THREADS)


#: arrays of a System that define its physical and solver state (checkpointed)
STATE_ARRAYS = ("x", "v", "w", "wshift", "wvel", "xref", "sref", "IS", "FS", "ACC")


@dataclass
class System:
    """Every array of a simulation (structure of arrays, float64 SI).

    Grains: x (N, 2) [m], v (N, 2) [m/s], w (N,) [rad/s], rad (N,) [m],
    inv_m (N,) [m/kg... 1/(kg/m)], inv_I (N,). Wall disks: wref (n_w, 2)
    centres at zero shift [m], wrad (n_w,) [m], wwall (n_w,) int64 (0 bottom,
    1 top). Walls: wshift (2, 2) [m], wvel (2, 2) [m/s] (rows bottom, top).
    Contacts (capacity C): ci, cj int64, rn, rt [N s/m] (warm start), plus
    the per-step geometry and blocks. Super-list of the fixed mode (capacity
    scap): si, sj int64. Counters IS, FS and per-stage accumulators ACC
    (layout). Window-pair records (shear steps past ``track_from`` of
    :func:`advance`; :meth:`window_records`): wpi, wpj int64, wps [-] (the
    latest strain at which the record's pair carried force), wcount (1,) int64
    the number of records, wmark (C,) int64 the record of each list slot + 1;
    not checkpointed (a resumed run starts them empty).
    """
    x: np.ndarray
    v: np.ndarray
    w: np.ndarray
    rad: np.ndarray
    inv_m: np.ndarray
    inv_I: np.ndarray
    wref: np.ndarray
    wrad: np.ndarray
    wwall: np.ndarray
    wshift: np.ndarray
    wvel: np.ndarray
    params: Params
    cap: int = 0
    scap: int = 0
    IS: np.ndarray = field(default_factory=lambda: np.zeros(K.N_IS, np.int64))
    FS: np.ndarray = field(default_factory=lambda: np.zeros(K.N_FS))
    ACC: np.ndarray = field(default_factory=lambda: np.zeros(K.N_ACC))

    def __post_init__(self):
        n = len(self.rad)
        self.xref = self.x.copy()
        self.sref = self.wshift.copy()
        self.wpos = np.zeros_like(self.wref)
        self.xh = np.zeros_like(self.x)
        self.st = np.zeros(K.N_ST)
        self.IS[K.IS_NEED_BUILD] = 1
        self.IS[K.IS_NEED_SUPER] = 1
        if self.cap <= 0:
            self.cap = max(64, 4 * n + 2 * len(self.wrad))
        self._alloc_contacts(self.cap)
        self.wcount = np.zeros(1, np.int64)
        self._alloc_window(0)
        if self.scap <= 0:
            self.scap = 2 * self.cap if self.params.n_super > 0 else 16
        self._alloc_super(self.scap)

    def _alloc_super(self, scap: int, keep: int = 0) -> None:
        old = (self.si[:keep].copy(), self.sj[:keep].copy()) if keep else None
        self.scap = scap
        self.si = np.zeros(scap, np.int64)
        self.sj = np.zeros(scap, np.int64)
        if old:
            self.si[:keep], self.sj[:keep] = old

    def grow_super(self, needed: int) -> None:
        """Grow the super-list capacity to at least ``needed`` (keeping the list)."""
        self._alloc_super(max(needed + needed // 4 + 16, 2 * self.scap),
                          keep=int(self.IS[K.IS_NS]))

    def _alloc_window(self, wcap: int) -> None:
        k = int(self.wcount[0])
        old = (self.wpi[:k].copy(), self.wpj[:k].copy(), self.wps[:k].copy()) if k else None
        self.wpi = np.zeros(wcap, np.int64)
        self.wpj = np.zeros(wcap, np.int64)
        self.wps = np.zeros(wcap)
        if old:
            self.wpi[:k], self.wpj[:k], self.wps[:k] = old

    def grow_window(self, needed: int) -> None:
        """Grow the window-pair buffer to at least ``needed`` records (keeping them)."""
        self._alloc_window(max(needed + needed // 2 + 16, 2 * len(self.wpi)))

    def window_records(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The window-pair records (i, j, latest strain at which the pair carried
        force) [-, -, -], copies; a pair may appear in more than one record."""
        k = int(self.wcount[0])
        return self.wpi[:k].copy(), self.wpj[:k].copy(), self.wps[:k].copy()

    def keep_window_records(self, after: float) -> None:
        """Drop the records whose strain is <= ``after`` (and forget the list slots'
        records, so a pair seen again gets a new one)."""
        k = int(self.wcount[0])
        keep = np.flatnonzero(self.wps[:k] > after)
        m = len(keep)
        self.wpi[:m] = self.wpi[keep]
        self.wpj[:m] = self.wpj[keep]
        self.wps[:m] = self.wps[keep]
        self.wcount[0] = m
        self.wmark[:] = 0

    def _alloc_contacts(self, cap: int, keep: int = 0) -> None:
        old = {k: getattr(self, k) for k in ("ci", "cj", "rn", "rt")} if keep else None
        self.cap = cap
        self.ci = np.zeros(cap, np.int64)
        self.cj = np.zeros(cap, np.int64)
        self.rn = np.zeros(cap)
        self.rt = np.zeros(cap)
        if old:
            for k, a in old.items():
                getattr(self, k)[:keep] = a[:keep]
        self.ci2 = np.zeros(cap, np.int64)
        self.cj2 = np.zeros(cap, np.int64)
        self.rn2 = np.zeros(cap)
        self.rt2 = np.zeros(cap)
        for k in ("cnx", "cny", "cdist", "cgap", "cwnn", "cwnt", "cwtt", "cinn", "citt", "cshift", "cmu"):
            setattr(self, k, np.zeros(cap))
        self.ctype = np.zeros(cap, np.int8)
        self.cflag = np.zeros(cap, np.int8)
        self.order = np.zeros(cap, np.int64)
        self.wmark = np.zeros(cap, np.int64)  # window records of the new slots: none

    def grow(self, needed: int) -> None:
        """Grow the contact capacity to at least ``needed`` (keeping the list)."""
        self._alloc_contacts(max(needed + needed // 4 + 16, 2 * self.cap // 1), keep=int(self.IS[K.IS_NC]))

    def kernel_state(self, P: np.ndarray, IP: np.ndarray) -> tuple:
        """The kernels' grouped views of this system's arrays (nscd/kernels/state.py):
        (Grains, Walls, ContactList, Geometry, Control) for parameters P, IP."""
        return (KS.Grains(self.x, self.v, self.w, self.rad, self.inv_m, self.inv_I),
                KS.Walls(self.wref, self.wrad, self.wwall, self.wshift, self.wvel, self.wpos),
                KS.ContactList(self.ci, self.cj, self.rn, self.rt, self.ci2, self.cj2, self.rn2,
                               self.rt2, self.xref, self.sref, self.si, self.sj),
                KS.Geometry(self.xh, self.cnx, self.cny, self.cdist, self.cgap, self.cwnn,
                            self.cwnt, self.cwtt, self.cinn, self.citt, self.cshift, self.cmu,
                            self.ctype, self.cflag, self.order),
                KS.Control(P, IP, self.IS, self.FS, self.ACC, self.st))

    def window_state(self) -> "KS.Window":
        """The window-pair records as the kernels' Window."""
        return KS.Window(self.wpi, self.wpj, self.wps, self.wmark, self.wcount)

    @property
    def n(self) -> int:
        return len(self.rad)

    @property
    def nc(self) -> int:
        """Candidates in the current list."""
        return int(self.IS[K.IS_NC])

    @property
    def step(self) -> int:
        return int(self.IS[K.IS_STEP])

    @property
    def time(self) -> float:
        return float(self.FS[K.FS_TIME])

    @property
    def strain(self) -> float:
        return float(self.FS[K.FS_STRAIN])

    def wall_positions(self) -> np.ndarray:
        """Wall-disk centres now [m]."""
        return self.wref + self.wshift[self.wwall]

    def contacts(self, active_only: bool = False) -> dict[str, np.ndarray]:
        """Contacts of the last step (global frame, ARCHITECTURE.md indices).

        Returns the candidates that carried an impulse or were closed at the
        mid-step configuration: i, j, impulse (C, 2) on i [N s/m], force =
        impulse / dt [N/m], branch = x_i - x_j [m], rn, rt [N s/m], gap [m],
        active (r_n > 0), type (0 grain, 1 bottom, 2 top).
        """
        nc = self.nc
        rn, rt = self.rn[:nc], self.rt[:nc]
        nx, ny = self.cnx[:nc], self.cny[:nc]
        gap = self.cgap[:nc]
        carried = (rn != 0.0) | (rt != 0.0)
        keep = (rn > 0.0) if active_only else (carried | (gap <= 0.0))
        imp = np.column_stack([rn * nx - rt * ny, rn * ny + rt * nx])[keep]
        dist = self.cdist[:nc][keep]
        branch = np.column_stack([dist * nx[keep], dist * ny[keep]])
        return {"i": self.ci[:nc][keep].copy(), "j": self.cj[:nc][keep].copy(),
                "impulse": imp, "force": imp / self.params.dt, "branch": branch,
                "rn": rn[keep].copy(), "rt": rt[keep].copy(), "gap": gap[keep].copy(),
                "active": rn[keep] > 0.0, "type": self.ctype[:nc][keep].copy()}

    def kinetic_energy(self) -> float:
        """Grains' kinetic energy [J/m]."""
        m = 1.0 / self.inv_m
        I = np.where(self.inv_I > 0, 1.0 / np.where(self.inv_I > 0, self.inv_I, 1.0), 0.0)
        return float(0.5 * np.sum(m * np.sum(self.v ** 2, axis=1)) + 0.5 * np.sum(I * self.w ** 2))

    def state(self) -> dict[str, np.ndarray]:
        """Copies of the arrays that define the state (for checkpoints and tests)."""
        d = {k: getattr(self, k).copy() for k in STATE_ARRAYS}
        nc = self.nc
        for k in ("ci", "cj", "rn", "rt"):
            d[k] = getattr(self, k)[:nc].copy()
        ns = int(self.IS[K.IS_NS])
        d["si"] = self.si[:ns].copy()
        d["sj"] = self.sj[:ns].copy()
        return d

    def load_state(self, d: dict[str, np.ndarray]) -> None:
        """Restore :meth:`state` (capacity grown as needed).

        A state saved before the counters grew (shorter IS / FS / ACC, no
        super-list) loads too: the later counters keep their initial values
        and the super-list is built at the next list build.
        """
        for k in STATE_ARRAYS:
            a = getattr(self, k)
            v = np.asarray(d[k])
            if a.ndim == 1 and v.shape[0] < a.shape[0]:
                a[:v.shape[0]] = v
            else:
                a[...] = v
        if "si" in d:
            ns = len(d["si"])
            if ns > self.scap:
                self._alloc_super(ns + ns // 4 + 16)
            self.si[:ns] = d["si"]
            self.sj[:ns] = d["sj"]
            self.IS[K.IS_NS] = ns
        else:
            self.IS[K.IS_NS] = 0
            self.IS[K.IS_NEED_SUPER] = 1
        nc = len(d["ci"])
        if nc > self.cap:
            self._alloc_contacts(nc + nc // 4 + 16)
        for k in ("ci", "cj", "rn", "rt"):
            getattr(self, k)[:nc] = d[k]


def make_system(x, rad, density: float, params: Params, *, v=None, w=None,
                wall_centres=None, wall_radius=None, wall_id=None, wshift=None,
                wvel=None, inv_m=None, inv_I=None) -> System:
    """Build a :class:`System` from grain and wall-disk geometry.

    Args:
        x ((N, 2) float64): grain centres [m].
        rad ((N,) float64): grain radii [m].
        density (float): grain density [kg/m^3] (mass rho pi r^2, inertia m r^2/2).
        params (Params): engine parameters.
        v, w: initial velocities [m/s], [rad/s] (default rest).
        wall_centres ((n_w, 2) float64): wall-disk centres at zero shift [m].
        wall_radius ((n_w,) float64 or float): wall-disk radii [m].
        wall_id ((n_w,) int): 0 bottom (kinematic), 1 top (y free if top_mass finite).
        wshift, wvel ((2, 2) float64): initial wall shifts [m] and velocities [m/s].
        inv_m, inv_I ((N,) float64): override the inverse masses (0 pins a grain).
    """
    x = np.array(x, np.float64).reshape(-1, 2)
    rad = np.array(rad, np.float64).reshape(-1)
    n = len(rad)
    m, I = disk_mass(rad, density)
    wref = np.zeros((0, 2)) if wall_centres is None else np.array(wall_centres, np.float64).reshape(-1, 2)
    nw = len(wref)
    wrad = np.broadcast_to(np.asarray(0.0 if wall_radius is None else wall_radius, np.float64),
                           (nw,)).copy()
    wwall = np.zeros(nw, np.int64) if wall_id is None else np.asarray(wall_id, np.int64).copy()
    return System(
        x=x.copy(), v=np.zeros((n, 2)) if v is None else np.array(v, np.float64).reshape(n, 2),
        w=np.zeros(n) if w is None else np.array(w, np.float64).reshape(n),
        rad=rad, inv_m=1.0 / m if inv_m is None else np.asarray(inv_m, np.float64).copy(),
        inv_I=1.0 / I if inv_I is None else np.asarray(inv_I, np.float64).copy(),
        wref=wref, wrad=wrad, wwall=wwall,
        wshift=np.zeros((2, 2)) if wshift is None else np.array(wshift, np.float64).reshape(2, 2),
        wvel=np.zeros((2, 2)) if wvel is None else np.array(wvel, np.float64).reshape(2, 2),
        params=params)


@dataclass
class SolverStats:
    """Solver statistics over the steps of one stage.

    Attributes:
        steps (int): steps accumulated [-].
        sweeps_mean (float): NLGS sweeps per step [-].
        sweeps_max (int): most sweeps in one step [-].
        cap_fraction (float): share of steps that ended at iter_max unconverged [-].
        criterion_mean (float): mean final relative impulse change [-].
        residual_mean (float): mean natural-map residual / |q| [-].
        residual_max (float): largest of it [-].
        contacts_mean (float): iterated contacts per step [-].
        active_mean (float): contacts with r_n > 0 per step [-].
        candidates_mean (float): list candidates per step [-].
        updates (float): local solves (contact updates) in total [-].
        max_overlap (float): largest overlap at the mid-step configuration [m].
        mean_overlap (float): mean overlap of overlapping pairs [m].
        rebuilds (int): list builds so far [-].
        super_builds (int): super-list builds so far (fixed mode) [-].
        extrapolations_mean (float): Aitken extrapolations of the NLGS iterates per
            step (kernels/accel.py) [-].
    """
    steps: int
    sweeps_mean: float
    sweeps_max: int
    cap_fraction: float
    criterion_mean: float
    residual_mean: float
    residual_max: float
    contacts_mean: float
    active_mean: float
    candidates_mean: float
    updates: float
    max_overlap: float
    mean_overlap: float
    rebuilds: int
    super_builds: int = 0
    extrapolations_mean: float = 0.0

    @classmethod
    def from_system(cls, s: System) -> "SolverStats":
        A = s.ACC
        n = max(A[K.A_STEPS], 1.0)
        return cls(steps=int(A[K.A_STEPS]), sweeps_mean=A[K.A_SWEEPS] / n,
                   sweeps_max=int(A[K.A_SWEEPS_MAX]), cap_fraction=A[K.A_CAP] / n,
                   criterion_mean=A[K.A_CRIT] / n,
                   residual_mean=A[K.A_RES] / n, residual_max=float(A[K.A_RES_MAX]),
                   contacts_mean=A[K.A_ITER] / n, active_mean=A[K.A_ACTIVE] / n,
                   candidates_mean=A[K.A_CAND] / n, updates=float(A[K.A_UPDATES]),
                   max_overlap=float(A[K.A_OV_MAX]),
                   mean_overlap=A[K.A_OV_SUM] / A[K.A_OV_COUNT] if A[K.A_OV_COUNT] else 0.0,
                   rebuilds=int(s.IS[K.IS_REBUILDS]),
                   super_builds=int(s.IS[K.IS_SUPER_BUILDS]),
                   extrapolations_mean=A[K.A_EXTRAP] / n)

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class AdvanceResult:
    """What one :func:`advance` call did.

    Attributes:
        code (int): layout.RC_* (RC_NSTEPS, RC_STOP or RC_SETTLED).
        steps (int): steps done [-].
        series_step ((S,) int64): global steps of the series rows.
        series ((S, N_S) float64): rows (layout S_* columns).
        solver_steps ((steps, N_SS) float64): the solver record of every step
            done, in order (layout SS_* columns; :func:`solver_step_columns`).
    """
    code: int
    steps: int
    series_step: np.ndarray
    series: np.ndarray
    solver_steps: np.ndarray = field(default_factory=lambda: np.zeros((0, K.N_SS)))


#: most steps of one kernel call inside :func:`advance` (bounds its record buffers)
MAX_CALL_STEPS = 100_000


def advance(s: System, nsteps: int, stage: int = K.STAGE_PLAIN,
            strain_stop: float = math.inf, track_from: float = math.inf) -> AdvanceResult:
    """Advance ``s`` by up to ``nsteps`` steps in one kernel call (or a few, on growth).

    In the shear stage every step whose strain exceeds ``track_from`` records the
    pairs of its contacts with r_n > 0 (:meth:`System.window_records`).

    Raises:
        PhysicalFailure: NaN, runaway speed or interpenetration beyond the limits;
            its ``partial`` attribute is the :class:`AdvanceResult` of the steps
            done (series rows and solver record up to the failed step).
    """
    P, IP = s.params.to_arrays(stage, strain_stop, track_from)
    every = max(1, s.params.series_every)
    rows_all, steps_all, rec_all = [], [], []
    done = 0
    code = K.RC_NSTEPS
    info = np.zeros(4, np.int64)
    finfo = np.zeros(1)
    while done < nsteps:
        # at most MAX_CALL_STEPS steps per kernel call: the record buffers are
        # sized by the call (advance(s, 10**9, strain_stop=...) is a common call)
        todo = min(nsteps - done, MAX_CALL_STEPS)
        nrow = todo // every + 2
        ser = np.zeros((nrow, K.N_S))
        ser_step = np.zeros(nrow, np.int64)
        sst = np.empty((todo, K.N_SS))
        code, k, nr = _advance_kernel(*s.kernel_state(P, IP),
                                      KS.Records(ser, ser_step, sst, info, finfo),
                                      s.window_state(), todo)
        done += k
        rows_all.append(ser[:nr])
        steps_all.append(ser_step[:nr])
        rec_all.append(sst[:k])
        if code == K.RC_GROW:
            s.grow(int(info[3]))
            continue
        if code == K.RC_GROW_SUPER:
            s.grow_super(int(info[3]))
            continue
        if code == K.RC_GROW_WINDOW:
            s.grow_window(int(info[3]))
            continue
        if code in (K.RC_NAN, K.RC_RUNAWAY, K.RC_OVERLAP, K.RC_NEIGHBOURS):
            err = PhysicalFailure(_failure_message(s, int(code), info, float(finfo[0])))
            # the steps done up to the failure (incl. the failed one's record)
            err.partial = _result(int(code), done, steps_all, rows_all, rec_all)
            raise err
        if code == K.RC_NSTEPS:
            continue
        break
    return _result(int(code), done, steps_all, rows_all, rec_all)


def _result(code, done, steps_all, rows_all, rec_all) -> AdvanceResult:
    return AdvanceResult(code=code, steps=done,
                         series_step=np.concatenate(steps_all) if steps_all else np.zeros(0, np.int64),
                         series=np.vstack(rows_all) if rows_all else np.zeros((0, K.N_S)),
                         solver_steps=np.vstack(rec_all) if rec_all else np.zeros((0, K.N_SS)))


#: per-step solver record: name -> (layout SS_* column, dtype, unit or None)
SOLVER_STEP_COLUMNS = {
    "sweeps": (K.SS_SWEEPS, np.int64, None),
    "converged": (K.SS_CONVERGED, np.int8, None),
    "criterion": (K.SS_CRIT, np.float64, None),
    "residual": (K.SS_RES, np.float64, None),
    "contacts": (K.SS_NITER, np.int64, None),
    "active": (K.SS_NACTIVE, np.int64, None),
    "candidates": (K.SS_CAND, np.int64, None),
    "max_overlap": (K.SS_OV_MAX, np.float64, "m"),
    "added": (K.SS_ADDED, np.int64, None),
    "extrapolations": (K.SS_EXTRAP, np.int64, None),
}


def solver_step_columns(rec: np.ndarray) -> dict[str, np.ndarray]:
    """The named columns of a per-step solver record ((k, N_SS), AdvanceResult.solver_steps):
    step (int64), time [s] and :data:`SOLVER_STEP_COLUMNS`, each (k,)."""
    out = {"step": rec[:, K.SS_STEP].astype(np.int64), "time": rec[:, K.SS_TIME].copy()}
    for name, (col, dtype, _) in SOLVER_STEP_COLUMNS.items():
        out[name] = rec[:, col].astype(dtype)
    return out


def _failure_message(s: System, code: int, info: np.ndarray, value: float) -> str:
    step = int(info[1])
    if code == K.RC_NAN:
        where = "the top wall" if info[2] == -2 else f"grain {int(info[2])}"
        return f"nscd: non-finite velocity or position of {where} at step {step}"
    if code == K.RC_RUNAWAY:
        i = int(info[2])
        return (f"nscd: runaway velocity {value:.4g} m/s of grain {i} at step {step} "
                f"(limit {s.params.vel_limit:.4g} m/s) at x = {s.x[i].tolist()}")
    if code == K.RC_OVERLAP:
        return (f"nscd: interpenetration {value:.4g} m between bodies {int(info[2])} and "
                f"{int(info[3])} at step {step} (limit {s.params.overlap_limit:.4g} m)")
    return f"nscd: a grain has more than the allowed detection candidates at step {step}"
