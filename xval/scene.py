"""Scene model: TOML scene files -> frozen, validated dataclasses.

All quantities are SI per metre of thickness (docs/spec/method.md §0) except the keys
documented "in units of d", which use the nominal diameter
``d = (d_min + d_max) / 2``. Every derived quantity (nominal diameter, wall
geometry, roughness angle, shear rate / inertial number, wall speed, top-wall
mass) is computed here and nowhere else.

Bad input raises :class:`SceneError` whose message is one line naming the
dotted key and the reason.
"""
from __future__ import annotations

import dataclasses
import difflib
import hashlib
import json
import math
import re
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Mapping

from .units import disk_mass, shear_rate_from_inertial  # noqa: F401 (re-exported)

__all__ = [
    "SceneError", "Scene", "load_scene", "scene_from_dict", "scene_from_toml",
    "apply_overrides", "DEFAULT_SCENE_PATH", "PHYSICAL_SECTIONS", "did_you_mean", "toml_key_lines",
    "Plausible", "PLAUSIBLE", "implausible", "check_plausible", "locate_error", "sample_differences",
]


class SceneError(ValueError):
    """A scene that cannot be used; ``str(err)`` is one line naming the key."""


_MISSING = object()

#: sections that must be identical across engines (hashed into scene_hash)
PHYSICAL_SECTIONS = ("scene", "particles", "walls", "geometry", "compression", "loading", "run")
#: sections that define the physical system and its preparation (sample_hash, physics_hash):
#: no scene name, no [run] output or length settings
SAMPLE_SECTIONS = ("particles", "walls", "geometry", "compression", "loading")

DEFAULT_SCENE_PATH = Path(__file__).with_name("data") / "default.toml"


def _req(doc: str):
    return field(default=_MISSING, metadata={"doc": doc})


def _opt(default, doc: str):
    return field(default=default, metadata={"doc": doc})


# --------------------------------------------------------------------------
# sections
# --------------------------------------------------------------------------

@dataclass(frozen=True)
class SceneInfo:
    """``[scene]``.

    Attributes:
        name (str): scene name, used in outputs.
        seed (int): seed of the sample generator; fixes the run.
    """
    name: str = _opt("scene", "scene name")
    seed: int = _opt(0, "seed of the sample generator [-]")

    def validate(self):
        if self.seed < 0:
            raise SceneError("scene.seed: must be >= 0")


@dataclass(frozen=True)
class Particles:
    """``[particles]``: the free grains (disks).

    Attributes:
        n (int): number of disks [-].
        d_min (float): smallest diameter [m].
        d_max (float): largest diameter [m].
        density (float): material density rho_s [kg/m^3].
        friction (float): grain-grain Coulomb coefficient mu_s [-].
        restitution (float): normal restitution e (Newton, NSCD) [-].
    """
    n: int = _req("number of disks [-]")
    d_min: float = _req("smallest diameter [m]")
    d_max: float = _req("largest diameter [m]")
    density: float = _opt(2900.0, "density [kg/m^3]")
    friction: float = _opt(0.29, "Coulomb friction coefficient [-]")
    restitution: float = _opt(0.0, "normal restitution coefficient [-]")

    def validate(self):
        if self.n < 1:
            raise SceneError("particles.n: must be >= 1")
        if self.d_min <= 0:
            raise SceneError("particles.d_min: must be > 0")
        if self.d_min >= self.d_max:
            raise SceneError("particles.d_min: must be < particles.d_max")
        if self.density <= 0:
            raise SceneError("particles.density: must be > 0")
        if self.friction < 0:
            raise SceneError("particles.friction: must be >= 0")
        if not 0.0 <= self.restitution <= 1.0:
            raise SceneError("particles.restitution: must be in [0, 1]")


@dataclass(frozen=True)
class Walls:
    """``[walls]``: two rough walls, each a rigid row (or two) of glued disks.

    Attributes:
        roughness_ratio (float | None): R = d_w / d [-].
        roughness_angle (float | None): delta_w [rad]; needs spacing_factor.
        spacing_factor (float): k = l_w / d_w > 1 [-].
        rows (int): 1 or 2 rows per wall [-].
        friction (float | None): grain-wall Coulomb coefficient [-];
            default particles.friction.
        bottom (str): "fixed" (v_x = 0) or "counter" (v_x = -v).
        top_mass (float | None): mass of the top wall M_w [kg/m]; default the
            mass of its disks.
    """
    spacing_factor: float = _req("k = l_w / d_w [-]")
    roughness_ratio: float | None = _opt(None, "R = d_w / d [-]")
    roughness_angle: float | None = _opt(None, "roughness angle delta_w [rad]")
    rows: int = _opt(1, "rows of disks per wall [-]")
    friction: float | None = _opt(None, "grain-wall friction [-] (default particles.friction)")
    bottom: str = _opt("counter", '"fixed" or "counter"')
    top_mass: float | None = _opt(None, "top wall mass M_w [kg/m] (default: its disks' mass)")

    def validate(self):
        k = self.spacing_factor
        if k <= 1:
            raise SceneError("walls.spacing_factor: must be > 1")
        if self.roughness_ratio is not None and self.roughness_angle is not None:
            raise SceneError("walls.roughness_angle: give roughness_ratio or roughness_angle, not both")
        if self.roughness_ratio is None and self.roughness_angle is None:
            raise SceneError("walls.roughness_ratio: missing (give roughness_ratio or roughness_angle)")
        if self.roughness_ratio is not None and self.roughness_ratio <= 0:
            raise SceneError("walls.roughness_ratio: must be > 0")
        if self.roughness_angle is not None:
            s = math.sin(self.roughness_angle)
            if not (0 < self.roughness_angle < math.pi / 2) or s >= k:
                raise SceneError(
                    f"walls.roughness_angle: no valid R for delta_w={self.roughness_angle} at k={k} "
                    "(need 0 < delta_w < pi/2 and sin(delta_w) < k)")
        if self.rows not in (1, 2):
            raise SceneError("walls.rows: must be 1 or 2")
        if self.friction is not None and self.friction < 0:
            raise SceneError("walls.friction: must be >= 0")
        if self.bottom not in ("fixed", "counter"):
            raise SceneError(f'walls.bottom: must be "fixed" or "counter", got "{self.bottom}"')
        if self.top_mass is not None and self.top_mass <= 0:
            raise SceneError("walls.top_mass: must be > 0")


@dataclass(frozen=True)
class Geometry:
    """``[geometry]``.

    Attributes:
        length (float): requested cell length L [d]; L is then rounded to
            n_w l_w exactly.
        height (float): height of the loose initial box (distance between the
            wall rows' centre lines before compression) [d].
    """
    length: float = _req("cell length L [d]")
    height: float = _req("loose box height [d]")

    def validate(self):
        if self.length <= 0:
            raise SceneError("geometry.length: must be > 0")
        if self.height <= 0:
            raise SceneError("geometry.height: must be > 0")


#: compression.shared: where an engine's shear starts from
SHARED_STARTS = ("own", "nscd")
#: the derived compression.max_time (Scene.compression_max_time): at least this [s]
#: (the former fixed default, so a scene that settled within it runs as before) ...
MAX_TIME_FLOOR = 5.0
#: ... else this many times the capped wall's travel time plus MAX_TIME_SLACK [s]
#: (measured compressions took 1.0-1.6 x the travel time: benchmarks/results/bench_compression_*.json)
MAX_TIME_MARGIN = 2.0
MAX_TIME_SLACK = 1.0
#: keys added after the hashes were fixed, left out of Scene.to_dict (hence of every
#: hash and scene TOML) at these defaults, so that an existing scene keeps its hashes
_OMITTED_AT_DEFAULT = {"compression": {"shared": "own"},
                       "nscd": {"stabilisation": "none", "acceleration": "aitken",
                                "anderson_memory": 5, "contact_order": "list"}}


@dataclass(frozen=True)
class Compression:
    """``[compression]``: uniaxial compaction before shear.

    Attributes:
        pressure (float | None): compaction stress [Pa]; default loading.pressure.
        max_wall_speed (float | None): cap on the top wall's approach speed
            [m/s]; default 0.05 sqrt(Sigma / rho_s).
        settle_tolerance (float): compression ends when |dh/dt| / h and the
            grains' translational kinetic energy over 1/2 M v(h)^2 (M the grains'
            mass, v(h) the shear stage's wall speed at the present gap h;
            :func:`xval.settle.settle_ke_scale`, every engine) both stay below
            it: MD over consecutive windows of steps, NSCD at every step of
            0.01 s [1/s, -].
        max_time (float | None): longest compression; default derived from the
            distance the wall must travel (Scene.compression_max_time: the larger
            of 5 s and twice the capped wall's travel time from the loose height
            to the expected packed height, plus 1 s; summary.json's compression
            block records the value used) [s].
        settle_inertial_number (float | None): the inertial number whose shear
            flow sets the settle rule's kinetic-energy scale, v(h) the wall speed
            at it (:func:`xval.settle.settle_speed_coefficient`); default the
            run's own I_e. Given, the compressed packing no longer depends on
            the run's I_e, so the inertial numbers of a sweep share one stored
            compression (xval.compression_store) [-].
        shared (str): ``"own"`` (default): every engine compresses the sample
            itself; ``"nscd"``: NSCD compresses it (the cheapest settled
            packing) and an MD engine starts from that packing, relaxed to its
            own contact law under the load by its ordinary compression stage
            (:func:`xval.compression_store.shared_packing`; LAMMPS only).
    """
    pressure: float | None = _opt(None, "compaction stress [Pa]")
    max_wall_speed: float | None = _opt(None, "cap on the top wall speed [m/s]")
    settle_tolerance: float = _opt(1e-3, "relative change of h per unit time [1/s] and translational KE / (M v(h)^2 / 2) [-]")
    max_time: float | None = _opt(None, "longest compression; default max(5 s, 2 x the capped wall's travel time to the packed height + 1 s) [s]")
    settle_inertial_number: float | None = _opt(None, "I of the settle rule's KE scale [-]; default the run's I_e")
    shared: str = _opt("own", '"own": each engine compresses the sample; "nscd": the MD engines start from NSCD\'s compressed packing, relaxed under the load')

    def validate(self):
        if self.pressure is not None and self.pressure <= 0:
            raise SceneError("compression.pressure: must be > 0")
        if self.max_wall_speed is not None and self.max_wall_speed <= 0:
            raise SceneError("compression.max_wall_speed: must be > 0")
        if self.settle_tolerance <= 0:
            raise SceneError("compression.settle_tolerance: must be > 0")
        if self.max_time is not None and self.max_time <= 0:
            raise SceneError("compression.max_time: must be > 0")
        if self.shared not in SHARED_STARTS:
            raise SceneError('compression.shared: must be "own" or "nscd"')
        if self.settle_inertial_number is not None and self.settle_inertial_number <= 0:
            raise SceneError("compression.settle_inertial_number: must be > 0")


@dataclass(frozen=True)
class Loading:
    """``[loading]``: the shear stage.

    Attributes:
        pressure (float): confining stress Sigma [Pa].
        shear_rate (float | None): nominal shear rate gamma_e [1/s].
        inertial_number (float | None): nominal I_e [-] (instead of shear_rate).
        gravity (float): gravity along -y [m/s^2] (0 for the shear cell).
    """
    pressure: float = _req("confining stress Sigma [Pa]")
    shear_rate: float | None = _opt(None, "nominal shear rate gamma_e [1/s]")
    inertial_number: float | None = _opt(None, "nominal inertial number I_e [-]")
    gravity: float = _opt(0.0, "gravity along -y [m/s^2]")

    def validate(self):
        if self.pressure <= 0:
            raise SceneError("loading.pressure: must be > 0")
        if self.shear_rate is not None and self.inertial_number is not None:
            raise SceneError("loading.inertial_number: give shear_rate or inertial_number, not both")
        if self.shear_rate is None and self.inertial_number is None:
            raise SceneError("loading.shear_rate: missing (give shear_rate or inertial_number)")
        if self.shear_rate is not None and self.shear_rate <= 0:
            raise SceneError("loading.shear_rate: must be > 0")
        if self.inertial_number is not None and self.inertial_number <= 0:
            raise SceneError("loading.inertial_number: must be > 0")
        if self.gravity < 0:
            raise SceneError("loading.gravity: must be >= 0 (it points along -y)")


@dataclass(frozen=True)
class RunSettings:
    """``[run]``.

    Attributes:
        strain (float): strain of the shear stage [-].
        steady_from (str | float): "auto" or the strain where averaging starts.
        output_every (float): strain between stored frames [-].
        series_every (int): steps between time-series samples [-].
        z_window (float): strain of the window over which each engine records, before
            every shear frame, the distinct pairs that carried force at some step
            (the coordination measured alike, ``/window_contacts``) [-]. The default
            0.005 is 0.5 inertial times d sqrt(rho/P) at I_e = 0.01, 25-40 times the
            default NSCD dt and the MD contact time at kappa = 1e4.
        z_window_every (int): the window is recorded before every z_window_every-th
            shear frame (frames k output_every with k a multiple of it; 1: every
            frame) [-]. The default 10 (every 0.1 strain with the default
            output_every) keeps the MD engines' pair sampling to 5 % of the shear
            (the record costs MD a run break and a pair-list read every t_c / 4).
        unsettled (str): what a compression that reaches compression.max_time without
            settling does: "stop" (the run fails, exit 1, naming the limit) or "shear"
            (it shears the unsettled packing; summary.json says compression_settled
            false).
    """
    strain: float = _req("strain of the shear stage [-]")
    steady_from: str | float = _opt("auto", '"auto" or a strain [-]')
    output_every: float = _opt(0.01, "strain between frames [-]")
    series_every: int = _opt(10, "steps between time-series samples [-]")
    z_window: float = _opt(0.005, "strain of the force-carried window before each frame [-]")
    z_window_every: int = _opt(10, "record the window before every n-th shear frame [-]")
    unsettled: str = _opt("stop", '"stop" or "shear" when compression.max_time ends it unsettled')

    def validate(self):
        if self.strain <= 0:
            raise SceneError("run.strain: must be > 0")
        if isinstance(self.steady_from, str):
            if self.steady_from != "auto":
                raise SceneError('run.steady_from: must be "auto" or a strain')
        elif not 0 <= self.steady_from < self.strain:
            raise SceneError("run.steady_from: must be in [0, run.strain)")
        if self.output_every <= 0:
            raise SceneError("run.output_every: must be > 0")
        if self.series_every < 1:
            raise SceneError("run.series_every: must be >= 1")
        if not 0 < self.z_window <= self.strain:
            raise SceneError("run.z_window: must be in (0, run.strain]")
        if self.z_window_every < 1:
            raise SceneError("run.z_window_every: must be >= 1")
        if self.unsettled not in ("stop", "shear"):
            raise SceneError('run.unsettled: must be "stop" or "shear"')


#: nscd.stabilisation values -> nscd.solver.Params.stabilisation
STABILISATIONS = {"none": "none", "projection": "mid", "projection_end": "end"}


#: nscd.acceleration values -> nscd.solver.Params.accel (nscd/kernels/accel.py)
ACCELERATIONS = {"aitken": 0, "anderson": 1, "nesterov": 2}
#: nscd.contact_order values -> nscd.solver.Params.contact_order (nscd.kernels.sweep.order_contacts)
CONTACT_ORDERS = {"list": 0, "impulse": 1, "bottom_up": 2, "top_down": 3}


@dataclass(frozen=True)
class NSCDSettings:
    """``[nscd]``: contact-dynamics engine settings.

    Attributes:
        dt (float): time step [s].
        tolerance (float): NLGS convergence threshold on the relative impulse change [-].
        iter_min (int): minimum sweeps per step [-].
        iter_max (int): maximum sweeps per step [-].
        theta (float): theta of the Moreau-Jean scheme, in [1/2, 1] [-].
        verlet_distance (float): detection distance d_ver [d].
        activation (str): "gap" (gap-aware, default) or "closed" (source rule).
        list_rebuild (str): "adaptive" or "fixed" (every n_ver steps).
        n_ver (int): steps between list rebuilds in "fixed" mode [-].
        n_super (int): "fixed" mode: steps between super-list builds (gap <
            super_distance, from the cell grid; each list is filtered from it);
            >= n_ver, rounded up to a multiple of n_ver [-].
        super_distance (float): super-list distance d_super, > verlet_distance [d].
        checkpoint_every (float): strain between checkpoints [-].
        relax (float): over-relaxation of the NLGS update (projected SOR), in (0, 2) [-];
            1 (default) is plain Gauss-Seidel, the source's solver and criterion.
        extrapolate_every (int): Aitken extrapolation of the NLGS iterates every k
            sweeps (0: off) [-]; the criterion stays that of a Gauss-Seidel sweep.
            Default 4: on the 600-disk benchmark scene (I_e = 0.01, tol 1e-3) 52
            sweeps per step and 0.2 % of the steps at the cap, against 149 / 31 %
            for plain Gauss-Seidel and 122 / 10 % for SOR with relax = 1.7.
        threads (int): 1 (default) the serial sweep, the reference (bitwise
            reproducible); k >= 2 the threaded block sweep: k x-slabs swept
            concurrently by k threads (numba's OpenMP layer preferred), then the
            contacts spanning two slabs and the top wall's serially. Pays from
            about 16000 disks (1.7-1.8x on 2 idle cores); deterministic for a given k.
        warm_start (bool): true (default): each step's NLGS starts from the
            previous step's impulses of the contacts still in the list (carried
            over list rebuilds); false: every contact's impulse starts at zero
            each step (the same converged law, more sweeps).
        cap_fraction_limit (float): the share of shear steps that may end at
            iter_max unconverged, in (0, 1] [-]; beyond it (checked from 500
            shear steps on) the run stops, exit 1, naming the limit. Default
            0.25: runs at the defaults end 0-2 % of their steps at the cap; a
            cap of 1-5 sweeps ends every step there (mu 0.21-0.23 against 0.28
            converged on the stress scene). 1 shears on whatever the cap does.
        acceleration (str): acceleration of the NLGS fixed point (the criterion and
            the exact local solves unchanged): "aitken" (default: the Aitken
            extrapolation every extrapolate_every sweeps, none at 0), "anderson"
            (Anderson mixing of the last anderson_memory sweeps after every sweep;
            extrapolate_every ignored) or "nesterov" (momentum with restart);
            the last two need threads = 1. On the 600-disk headline scene at tol
            1e-3: 52 sweeps per step (aitken), 42 (anderson), 44 (nesterov); at tol
            1e-4: 171 with 41 % of the steps at the cap of 200 (aitken), 105 and
            1.5 % (anderson); benchmarks/results/nlgs_accel_headline_20261225.json.
        anderson_memory (int): Anderson's memory (secant pairs kept), >= 1 [-].
        contact_order (str): the sweeps' contact order: "list" (default, the
            candidate list's), "impulse" (by the warm-start normal impulse,
            largest first), "bottom_up" or "top_down" (by the contact point's
            height); measured within 10 % of "list" in sweeps per step.
        stabilisation (str): a position projection after every step
            (nscd/kernels/project.py; the velocities and impulses are the solve's):
            "none" (default); "projection": the next step's mid-step
            configuration made free of overlap; "projection_end": x(t+dt) made free
            of overlap (Cline & Pai). Its work against the load is reported
            (summary solver.projection_work).
    """
    dt: float = _opt(1e-4, "time step [s]")
    tolerance: float = _opt(1e-3, "relative impulse change [-]")
    iter_min: int = _opt(1, "minimum sweeps [-]")
    iter_max: int = _opt(200, "maximum sweeps [-]")
    theta: float = _opt(0.5, "theta of the scheme [-]")
    verlet_distance: float = _opt(0.1, "detection distance d_ver [d]")
    activation: str = _opt("gap", '"gap" or "closed"')
    list_rebuild: str = _opt("adaptive", '"adaptive" or "fixed"')
    n_ver: int = _opt(10, "steps between rebuilds, fixed mode [-]")
    n_super: int = _opt(20, "steps between super-list builds, fixed mode (>= n_ver) [-]")
    super_distance: float = _opt(0.5, "super-list distance d_super, fixed mode (> verlet_distance) [d]")
    checkpoint_every: float = _opt(0.1, "strain between checkpoints [-]")
    relax: float = _opt(1.0, "NLGS over-relaxation, in (0, 2) [-]")
    extrapolate_every: int = _opt(4, "Aitken extrapolation of the NLGS iterates every k sweeps, 0 off [-]")
    threads: int = _opt(1, "1: the serial sweep (reference); k >= 2: the threaded block sweep in k x-slabs [-]")
    warm_start: bool = _opt(True, "start each step's NLGS from the last step's impulses (false: from zero)")
    cap_fraction_limit: float = _opt(0.25, "share of shear steps that may end at iter_max unconverged, in (0, 1] [-]")
    acceleration: str = _opt("aitken", '"aitken" (every extrapolate_every sweeps), "anderson" or "nesterov"')
    anderson_memory: int = _opt(5, "Anderson acceleration: secant pairs kept (>= 1) [-]")
    contact_order: str = _opt("list", '"list", "impulse" (largest first), "bottom_up" or "top_down"')
    stabilisation: str = _opt("none", '"none", "projection" (mid-step configuration) or "projection_end" (x(t+dt))')

    def validate(self):
        if self.stabilisation not in STABILISATIONS:
            raise SceneError('nscd.stabilisation: must be "none", "projection" or "projection_end"')
        if self.acceleration not in ACCELERATIONS:
            raise SceneError('nscd.acceleration: must be "aitken", "anderson" or "nesterov"'
                             + did_you_mean(str(self.acceleration), ACCELERATIONS))
        if self.acceleration != "aitken" and self.threads != 1:
            raise SceneError(f"nscd.acceleration: {self.acceleration} needs nscd.threads = 1")
        if isinstance(self.anderson_memory, bool) or not isinstance(self.anderson_memory, int) \
                or self.anderson_memory < 1:
            raise SceneError("nscd.anderson_memory: must be an integer >= 1")
        if self.contact_order not in CONTACT_ORDERS:
            raise SceneError('nscd.contact_order: must be "list", "impulse", "bottom_up" or "top_down"'
                             + did_you_mean(str(self.contact_order), CONTACT_ORDERS))
        if not 0.0 < self.cap_fraction_limit <= 1.0:
            raise SceneError("nscd.cap_fraction_limit: must be in (0, 1]")
        if not isinstance(self.warm_start, bool):
            raise SceneError("nscd.warm_start: must be true or false")
        if self.threads < 1:
            raise SceneError("nscd.threads: must be >= 1")
        if self.extrapolate_every != 0 and self.extrapolate_every < 2:
            raise SceneError("nscd.extrapolate_every: must be 0 (off) or >= 2")
        if not 0.0 < self.relax < 2.0:
            raise SceneError("nscd.relax: must be in (0, 2)")
        if self.dt <= 0:
            raise SceneError("nscd.dt: must be > 0")
        if self.tolerance <= 0:
            raise SceneError("nscd.tolerance: must be > 0")
        if self.iter_min < 1:
            raise SceneError("nscd.iter_min: must be >= 1")
        if self.iter_max < self.iter_min:
            raise SceneError("nscd.iter_max: must be >= nscd.iter_min")
        if not 0.5 <= self.theta <= 1.0:
            raise SceneError("nscd.theta: must be in [0.5, 1]")
        if self.verlet_distance <= 0:
            raise SceneError("nscd.verlet_distance: must be > 0")
        if self.activation not in ("gap", "closed"):
            raise SceneError('nscd.activation: must be "gap" or "closed"')
        if self.list_rebuild not in ("adaptive", "fixed"):
            raise SceneError('nscd.list_rebuild: must be "adaptive" or "fixed"')
        if self.n_ver < 1:
            raise SceneError("nscd.n_ver: must be >= 1")
        if self.n_super < 1:
            raise SceneError("nscd.n_super: must be >= 1")
        if self.super_distance <= 0:
            raise SceneError("nscd.super_distance: must be > 0")
        if self.list_rebuild == "fixed" and self.n_super < self.n_ver:
            raise SceneError(f"nscd.n_super: must be >= nscd.n_ver = {self.n_ver} in fixed mode")
        if self.list_rebuild == "fixed" and self.super_distance <= self.verlet_distance:
            raise SceneError(f"nscd.super_distance: must be > nscd.verlet_distance = "
                             f"{self.verlet_distance} d in fixed mode")
        if self.checkpoint_every <= 0:
            raise SceneError("nscd.checkpoint_every: must be > 0")


#: largest dt / t_c accepted for MD (explicit Velocity-Verlet on a linear spring)
MD_MAX_DT_FRACTION = 0.1


@dataclass(frozen=True)
class MDSettings:
    """``[md]``: soft-contact MD settings (LAMMPS and LIGGGHTS).

    Attributes:
        stiffness (float): kappa = k_n / Sigma [-].
        restitution (float | None): target restitution [-]; default
            particles.restitution if > 0, else 0.1.
        dt_fraction (float): dt / t_c of the smallest pair [-].
        tangential_stiffness_ratio (float): k_t / k_n [-].
        inertia (str): "disc" (m r^2/2) or "sphere" (2/5 m r^2, LIGGGHTS-like).
        damping (str): "restitution" (size-independent e) or "mass_velocity".
        model (str): "hooke" (linear, default) or "hertz".
        thermo_every (int): steps between thermo / overlap samples [-].
    """
    stiffness: float = _opt(1e4, "kappa = k_n / Sigma [-]")
    restitution: float | None = _opt(None, "target restitution [-]")
    dt_fraction: float = _opt(0.02, "dt / t_c [-]")
    tangential_stiffness_ratio: float = _opt(0.5, "k_t / k_n [-]")
    inertia: str = _opt("disc", '"disc" or "sphere"')
    damping: str = _opt("restitution", '"restitution" or "mass_velocity"')
    model: str = _opt("hooke", '"hooke" or "hertz"')
    thermo_every: int = _opt(100, "steps between thermo samples [-]")

    def validate(self):
        if self.stiffness <= 0:
            raise SceneError("md.stiffness: must be > 0")
        if self.restitution is not None and not 0.0 < self.restitution <= 1.0:
            raise SceneError("md.restitution: must be in (0, 1] (MD needs e > 0)")
        if self.dt_fraction <= 0:
            raise SceneError("md.dt_fraction: must be > 0")
        if self.dt_fraction > MD_MAX_DT_FRACTION:
            raise SceneError(f"md.dt_fraction: {self.dt_fraction} exceeds the stability bound "
                             f"{MD_MAX_DT_FRACTION} of t_c")
        if self.tangential_stiffness_ratio < 0:
            raise SceneError("md.tangential_stiffness_ratio: must be >= 0")
        if self.inertia not in ("disc", "sphere"):
            raise SceneError('md.inertia: must be "disc" or "sphere"')
        if self.damping not in ("restitution", "mass_velocity"):
            raise SceneError('md.damping: must be "restitution" or "mass_velocity"')
        if self.model not in ("hooke", "hertz"):
            raise SceneError('md.model: must be "hooke" or "hertz"')
        if self.thermo_every < 1:
            raise SceneError("md.thermo_every: must be >= 1")


_SECTIONS: dict[str, type] = {
    "scene": SceneInfo,
    "particles": Particles,
    "walls": Walls,
    "geometry": Geometry,
    "compression": Compression,
    "loading": Loading,
    "run": RunSettings,
    "nscd": NSCDSettings,
    "md": MDSettings,
}


# --------------------------------------------------------------------------
# the scene
# --------------------------------------------------------------------------

@dataclass(frozen=True)
class Scene:
    """A resolved, validated scene. Derived quantities are properties."""
    scene: SceneInfo
    particles: Particles
    walls: Walls
    geometry: Geometry
    compression: Compression
    loading: Loading
    run: RunSettings
    nscd: NSCDSettings
    md: MDSettings

    # ---- grains -------------------------------------------------------
    @property
    def d(self) -> float:
        """Nominal diameter d = (d_min + d_max) / 2 [m]."""
        return 0.5 * (self.particles.d_min + self.particles.d_max)

    @property
    def name(self) -> str:
        return self.scene.name

    # ---- walls --------------------------------------------------------
    @property
    def roughness_ratio(self) -> float:
        """R = d_w / d [-] (from roughness_angle if that was given)."""
        w = self.walls
        if w.roughness_ratio is not None:
            return float(w.roughness_ratio)
        s = math.sin(w.roughness_angle)
        return s / (w.spacing_factor - s)

    @property
    def roughness_angle(self) -> float:
        """delta_w [rad]: sin(delta_w) = k R / (1 + R) (docs/spec/method.md §2, erratum applied).

        NaN when k R / (1 + R) > 1 (grains cannot rest on two wall disks).
        """
        R = self.roughness_ratio
        s = self.walls.spacing_factor * R / (1.0 + R)
        return math.asin(s) if s <= 1.0 else math.nan

    @property
    def d_wall(self) -> float:
        """Wall-disk diameter d_w = R d [m]."""
        return self.roughness_ratio * self.d

    @property
    def n_wall(self) -> int:
        """Wall disks per row n_w = round(L_requested / l_w) [-]."""
        lw = self.walls.spacing_factor * self.d_wall
        return max(1, int(round(self.geometry.length * self.d / lw)))

    @property
    def wall_spacing(self) -> float:
        """Centre spacing of wall disks l_w = k d_w [m]."""
        return self.walls.spacing_factor * self.d_wall

    @property
    def length(self) -> float:
        """Periodic cell length L = n_w l_w [m] (exactly)."""
        return self.n_wall * self.wall_spacing

    @property
    def height0(self) -> float:
        """Loose initial box height (wall rows' centre lines) [m]."""
        return self.geometry.height * self.d

    @property
    def wall_friction(self) -> float:
        f = self.walls.friction
        return self.particles.friction if f is None else float(f)

    @property
    def wall_disk_mass(self) -> float:
        return float(disk_mass(0.5 * self.d_wall, self.particles.density))

    @property
    def top_mass(self) -> float:
        """Top-wall mass M_w [kg/m]; default: all its disks' mass."""
        if self.walls.top_mass is not None:
            return float(self.walls.top_mass)
        return self.n_wall * self.walls.rows * self.wall_disk_mass

    # ---- loading ------------------------------------------------------
    @property
    def pressure(self) -> float:
        return self.loading.pressure

    @property
    def compression_pressure(self) -> float:
        p = self.compression.pressure
        return self.loading.pressure if p is None else float(p)

    @property
    def max_wall_speed(self) -> float:
        """Cap on the top wall's approach speed in compression [m/s]."""
        v = self.compression.max_wall_speed
        if v is not None:
            return float(v)
        return 0.05 * math.sqrt(self.compression_pressure / self.particles.density)

    def compression_travel_time(self) -> float:
        """Time [s] the capped wall needs to close the gap from the loose height to
        the expected packed height: (H - h_p) / max_wall_speed, h_p = A / (phi_j L)
        + d_w with A = N pi d_min d_max / 4 the grains' expected area (E[d^2] =
        d_min d_max for sizes uniform by area) and phi_j
        :data:`xval.settle.JAMMED_PACKING_FRACTION` (0 when the box is packed)."""
        from .settle import JAMMED_PACKING_FRACTION
        p = self.particles
        area = p.n * math.pi * p.d_min * p.d_max / 4.0
        h_p = area / (JAMMED_PACKING_FRACTION * self.length) + self.d_wall
        return max(0.0, self.height0 - h_p) / self.max_wall_speed

    @property
    def compression_max_time(self) -> float:
        """Longest compression [s]: compression.max_time, else max(5 s, 2 x the travel time + 1 s).

        Derived when not given: max(MAX_TIME_FLOOR, MAX_TIME_MARGIN x
        :meth:`compression_travel_time` + MAX_TIME_SLACK)."""
        if self.compression.max_time is not None:
            return float(self.compression.max_time)
        return max(MAX_TIME_FLOOR, MAX_TIME_MARGIN * self.compression_travel_time() + MAX_TIME_SLACK)

    @property
    def shear_rate(self) -> float:
        """Nominal shear rate gamma_e [1/s]."""
        if self.loading.shear_rate is not None:
            return float(self.loading.shear_rate)
        return shear_rate_from_inertial(self.loading.inertial_number, self.d,
                                        self.particles.density, self.pressure)

    @property
    def inertial_number(self) -> float:
        """Nominal inertial number I_e = gamma_e d sqrt(rho_s / Sigma) [-]."""
        return inertial_number(self.shear_rate, self.d, self.particles.density, self.pressure)

    def wall_speed(self, h0: float) -> float:
        """Top-wall speed v [m/s] from the height h0 at the end of compression.

        v = gamma_e h0 / 2 (counter-moving bottom) or gamma_e h0 (fixed bottom).
        """
        if self.walls.bottom == "counter":
            return 0.5 * self.shear_rate * h0
        return self.shear_rate * h0

    def strain_increment(self, v: float, dt: float, h: float) -> float:
        """Strain added in one step: 2 v dt / h (counter) or v dt / h (fixed)."""
        f = 2.0 if self.walls.bottom == "counter" else 1.0
        return f * v * dt / h

    # ---- serialisation ------------------------------------------------
    def to_dict(self) -> dict[str, dict[str, Any]]:
        """Every key, defaults resolved as given (None where a default is derived),
        except: compression.max_time is the value the run uses (derived when not
        given, :attr:`compression_max_time`: a scene states its limit, and one
        whose derived limit is the former default 5 s keeps its hashes), and the
        keys of ``_OMITTED_AT_DEFAULT`` (added after the hashes were fixed) are
        left out at their default."""
        d = self._raw_dict(omit_defaults=True)
        d["compression"]["max_time"] = self.compression_max_time
        return d

    def _raw_dict(self, omit_defaults: bool = False) -> dict[str, dict[str, Any]]:
        """Every key as given (None where a default is derived); with
        ``omit_defaults`` without the keys of ``_OMITTED_AT_DEFAULT`` at their default."""
        d = {name: dataclasses.asdict(getattr(self, name)) for name in _SECTIONS}
        if omit_defaults:
            for sec, keys in _OMITTED_AT_DEFAULT.items():
                for k, default in keys.items():
                    if k in d[sec] and d[sec][k] == default and type(d[sec][k]) is type(default):
                        del d[sec][k]
        return d

    def to_toml(self) -> str:
        """The scene as TOML text (None-valued keys omitted: a derived default,
        compression.max_time included, stays derived; the keys of
        ``_OMITTED_AT_DEFAULT`` left out at their default); round-trips."""
        lines = []
        for sec, values in self._raw_dict(omit_defaults=True).items():
            lines.append(f"[{sec}]")
            for k, v in values.items():
                if v is None:
                    continue
                lines.append(f"{k} = {_toml_value(v)}")
            lines.append("")
        return "\n".join(lines)

    def derived(self) -> dict[str, float]:
        """Derived quantities, for outputs and logs."""
        return {
            "d_nominal": self.d, "roughness_ratio": self.roughness_ratio,
            "roughness_angle": self.roughness_angle, "d_wall": self.d_wall,
            "wall_spacing": self.wall_spacing, "n_wall": self.n_wall,
            "length": self.length, "height0": self.height0,
            "top_mass": self.top_mass, "shear_rate": self.shear_rate,
            "inertial_number": self.inertial_number,
            "wall_friction": self.wall_friction,
        }

    def scene_hash(self) -> str:
        """Hash of the physical scene (identical across engines)."""
        d = self.to_dict()
        return _hash({k: d[k] for k in PHYSICAL_SECTIONS})

    def sample_hash(self) -> str:
        """Hash of the identical sample: particles, walls, geometry, compression, loading and
        the seed. Two runs with equal sample_hash shear the same packing under the same
        physics, whatever their scene name, run length or output settings; engine settings
        ([nscd], [md]) are not part of it."""
        d = self.to_dict()
        return _hash({"seed": d["scene"]["seed"], **{k: d[k] for k in SAMPLE_SECTIONS}})

    def physics_hash(self) -> str:
        """:meth:`sample_hash` without the seed: equal for replicas of one physical system."""
        d = self.to_dict()
        return _hash({k: d[k] for k in SAMPLE_SECTIONS})

    def engine_hash(self, engine: str) -> str:
        """Hash of the engine settings ([nscd] for nscd, [md] + engine name for MD)."""
        d = self.to_dict()
        section = "nscd" if engine == "nscd" else "md"
        return _hash({"engine": engine, section: d[section]})

    def replace(self, **overrides: Any) -> "Scene":
        """A copy with dotted-key overrides applied (validated)."""
        return apply_overrides(self, [f"{k}={_toml_value(v)}" for k, v in overrides.items()])


def inertial_number(gamma_dot: float, d: float, rho: float, pressure: float) -> float:
    """I = gamma_dot d sqrt(rho / P) [-]."""
    return gamma_dot * d * math.sqrt(rho / pressure)


def _hash(obj: Any) -> str:
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), default=repr)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    raise TypeError(f"cannot write {v!r} as TOML")


# --------------------------------------------------------------------------
# construction and validation
# --------------------------------------------------------------------------

def _coerce(key: str, tp: Any, value: Any) -> Any:
    """Check the TOML value against the field's annotated type."""
    t = str(tp)
    allow_none = "None" in t
    if value is None and allow_none:
        return None
    if "str | float" in t:
        if isinstance(value, bool) or not isinstance(value, (str, int, float)):
            raise SceneError(f"{key}: expected a string or a number, got {type(value).__name__}")
        return float(value) if isinstance(value, int) else value
    if t.startswith("bool"):
        if not isinstance(value, bool):
            raise SceneError(f"{key}: expected true or false, got {type(value).__name__} {value!r}")
        return value
    if t.startswith("float"):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SceneError(f"{key}: expected a number, got {type(value).__name__} {value!r}")
        v = float(value)
        if not math.isfinite(v):
            raise SceneError(f"{key}: must be finite, got {value!r}")
        return v
    if t.startswith("int"):
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise SceneError(f"{key}: expected an integer, got {type(value).__name__} {value!r}")
        return value
    if t.startswith("str"):
        if not isinstance(value, str):
            raise SceneError(f"{key}: expected a string, got {type(value).__name__} {value!r}")
        return value
    raise AssertionError(t)


def scene_from_dict(data: Mapping[str, Any]) -> Scene:
    """Build and validate a scene from a nested dict (as read from TOML)."""
    if not isinstance(data, Mapping):
        raise SceneError("scene: expected a table")
    if "sweep" in data and "particles" not in data:
        raise SceneError("sweep: a sweep file, not a scene file: run it with xval sweep")
    for sec in data:
        if sec not in _SECTIONS:
            raise SceneError(f"{sec}: unknown section{did_you_mean(sec, _SECTIONS)} "
                             f"(known: {', '.join(_SECTIONS)})")
    built = {}
    for sec, cls in _SECTIONS.items():
        raw = data.get(sec, {})
        if not isinstance(raw, Mapping):
            raise SceneError(f"{sec}: expected a table, got {type(raw).__name__}")
        names = {f.name: f for f in fields(cls)}
        for k in raw:
            if k not in names:
                hint = did_you_mean(k, names, prefix=f"{sec}.")
                raise SceneError(f"{sec}.{k}: unknown key" + (hint or f" (keys of [{sec}]: {', '.join(names)})"))
        kwargs = {}
        for name, f in names.items():
            key = f"{sec}.{name}"
            if name in raw:
                kwargs[name] = _coerce(key, f.type, raw[name])
            elif f.default is _MISSING:
                raise SceneError(f"{key}: missing required key")
        obj = cls(**kwargs)
        obj.validate()
        built[sec] = obj
    scene = Scene(**built)
    _validate_cross(scene)
    return scene


def _validate_cross(s: Scene) -> None:
    """Checks that need several sections."""
    p = s.particles
    gap = s.wall_spacing - s.d_wall
    if s.walls.rows == 1 and gap >= p.d_min:
        raise SceneError(
            f"walls.spacing_factor: single-row wall gap l_w - d_w = {gap / s.d:.4g} d lets the "
            f"smallest disk (d_min = {p.d_min / s.d:.4g} d) through; use rows = 2 or a smaller k")
    if isinstance(s.run.steady_from, float) and s.run.steady_from >= s.run.strain:
        raise SceneError("run.steady_from: must be below run.strain")
    # placement-grid capacity (sample.py defines the grid)
    from .sample import grid_capacity
    cap, ncol, nrow = grid_capacity(s)
    if p.n > cap:
        raise SceneError(
            f"geometry.height: the loose box holds {cap} disks on the placement grid "
            f"({ncol} x {nrow}), fewer than particles.n = {p.n}; raise geometry.height or geometry.length")


def read_toml_file(path: Path, what: str = "scene file",
                   error: type[SceneError] = SceneError) -> tuple[str, dict]:
    """(text, parsed dict) of a TOML file; a missing, unreadable or malformed file raises
    ``error`` with one line naming the path (exit 2 at the command line)."""
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise error(f"{path}: {what} not found") from None
    except IsADirectoryError:
        raise error(f"{path}: is a directory, not a {what}") from None
    except OSError as e:
        raise error(f"{path}: cannot read ({e.strerror})") from None
    except UnicodeDecodeError:
        raise error(f"{path}: not a text (UTF-8) {what}") from None
    try:
        return text, tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        m = re.search(r"\(at line (\d+), column \d+\)", str(e))
        raise error(f"{path}{':' + m.group(1) if m else ''}: malformed TOML: {e}") from None


def _read_toml(path: Path) -> dict:
    return read_toml_file(path)[1]


def _parse_override(item: str) -> tuple[list[str], Any]:
    if "=" not in item:
        raise SceneError(f"--set {item}: expected KEY=VALUE")
    key, raw = item.split("=", 1)
    key = key.strip()
    parts = key.split(".")
    if len(parts) != 2 or not all(parts):
        raise SceneError(f"--set {key}: expected a dotted key section.name")
    raw = raw.strip()
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw  # bare word: a string
    return parts, value


def _merge_overrides(data: dict, overrides: list[str]) -> dict:
    data = {k: dict(v) if isinstance(v, Mapping) else v for k, v in data.items()}
    for item in overrides:
        (sec, name), value = _parse_override(item)
        if sec not in _SECTIONS:
            raise SceneError(f"--set {sec}.{name}: unknown section {sec}{did_you_mean(sec, _SECTIONS)}")
        data.setdefault(sec, {})
        if not isinstance(data[sec], dict):
            raise SceneError(f"{sec}: expected a table")
        data[sec][name] = value
        # keep the either/or pairs consistent: setting one clears the other
        for a, b in (("roughness_ratio", "roughness_angle"), ("shear_rate", "inertial_number")):
            if name == a:
                data[sec].pop(b, None)
            elif name == b:
                data[sec].pop(a, None)
    return data


def scene_from_toml(text: str, overrides: list[str] = ()) -> Scene:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SceneError(f"scene: malformed TOML: {e}") from None
    return scene_from_dict(_merge_overrides(data, list(overrides)))


def load_scene(path: str | Path, overrides: list[str] = ()) -> Scene:
    """Read a scene file, apply ``--set`` overrides, validate.

    An error of a key written in the file names the file and the key's line
    (``path:line: section.key: reason``); one of a key given by an override is
    left as it is (the override names it).
    """
    path = Path(path)
    text, data = read_toml_file(path)
    try:
        return scene_from_dict(_merge_overrides(data, list(overrides)))
    except SceneError as e:
        raise SceneError(locate_error(str(e), path, text, overrides)) from None


def locate_error(msg: str, path: Path, text: str, overrides=()) -> str:
    """``msg`` (``"section.key: reason"``) prefixed with ``path:line`` of that key in ``text``,
    else of its table (a missing key), else ``path`` alone; unchanged when the key came from an
    override (``--set``, a sweep's ``set`` or axis)."""
    key = msg.split(":", 1)[0].strip()
    if key.startswith("--set") or not re.fullmatch(r"[A-Za-z0-9_]+(\.[A-Za-z0-9_]+)?", key):
        return msg
    set_keys = {o.split("=", 1)[0].strip() for o in overrides}
    if key in set_keys:
        return msg
    lines = toml_key_lines(text)
    line = lines.get(key) or lines.get(key.split(".")[0])
    return f"{path}:{line}: {msg}" if line else f"{path}: {msg}"


def apply_overrides(scene: Scene, overrides: list[str]) -> Scene:
    data = {sec: {k: v for k, v in vals.items() if v is not None}
            for sec, vals in scene._raw_dict().items()}    # a derived default stays derived
    return scene_from_dict(_merge_overrides(data, list(overrides)))


def parameter_docs() -> dict[str, str]:
    """``{"section.key": "description [unit]"}`` for every scene key."""
    return {f"{sec}.{f.name}": f.metadata.get("doc", "")
            for sec, cls in _SECTIONS.items() for f in fields(cls)}


# --------------------------------------------------------------------------
# messages a person can act on: near names, file lines, implausible values
# --------------------------------------------------------------------------

def did_you_mean(name: str, choices, prefix: str = "") -> str:
    """``"; did you mean <prefix><choice>?"`` for the closest of ``choices`` (difflib), else ""."""
    best = difflib.get_close_matches(name, list(choices), n=1, cutoff=0.6)
    return f"; did you mean {prefix}{best[0]}?" if best else ""


_HEADER = re.compile(r"^\s*(\[\[?)\s*([A-Za-z0-9_.\- ]+?)\s*\]\]?\s*(#.*)?$")
_KEYLINE = re.compile(r"^\s*([A-Za-z0-9_\-]+(?:\s*\.\s*[A-Za-z0-9_\-]+)*)\s*=")


def toml_key_lines(text: str) -> dict[str, int]:
    """``{"dotted.key": first line (1-based)}`` of the keys and tables written in a TOML text.

    Tables are ``"section"``; the k-th ``[[name]]`` table is ``"name.k"`` (k from 0), its keys
    ``"name.k.key"``. A best-effort scan for error messages (lines inside multi-line strings
    or arrays that look like ``key =`` are not told apart).
    """
    out: dict[str, int] = {}
    table: list[str] = []
    counts: dict[str, int] = {}
    for i, line in enumerate(text.splitlines(), 1):
        m = _HEADER.match(line)
        if m:
            name = ".".join(p.strip() for p in m.group(2).split("."))
            if m.group(1) == "[[":
                k = counts.get(name, 0)
                counts[name] = k + 1
                table = name.split(".") + [str(k)]
            else:
                table = name.split(".")
            for j in range(1, len(table) + 1):
                out.setdefault(".".join(table[:j]), i)
            continue
        m = _KEYLINE.match(line)
        if m:
            key = table + [p.strip() for p in m.group(1).split(".")]
            for j in range(1, len(key) + 1):
                out.setdefault(".".join(key[:j]), i)
    return out


@dataclass(frozen=True)
class Plausible:
    """A legal value outside what the comparisons are made for: refused or warned about.

    ``low`` / ``high``: the value is implausible below ``low`` or above ``high`` (None: no
    bound); ``refuse``: exit 2 (else a one-line warning, and the run goes on).
    """
    key: str
    low: float | None
    high: float | None
    refuse: bool
    why: str


_FRICTION_SATURATES = ("the macroscopic friction of a dense flow stops growing with the contact "
                       "friction near 1, where hardly any contact slides")
#: the bounds ``xval run`` and ``xval sweep`` apply (the library functions do not): each
#: with why a value beyond it is most likely a mistake, or gives a result outside the tool's aim
PLAUSIBLE: tuple[Plausible, ...] = (
    Plausible("particles.n", 10, None, True,
              "so few disks leave no bulk between the walls: mu, phi and z would describe "
              "single contacts and their errors nothing (the test scenes have 60)"),
    Plausible("particles.friction", None, 10.0, True,
              _FRICTION_SATURATES + ", so 10 already gives the no-sliding limit; a larger value "
              "is most likely a typo (0.5 written 50?)"),
    Plausible("particles.friction", None, 2.0, False,
              "it is above the contact friction of grain materials (glass 0.1-0.3, sand 0.5-1); "
              + _FRICTION_SATURATES),
    Plausible("walls.friction", None, 10.0, True,
              _FRICTION_SATURATES + ", so 10 already gives the no-sliding limit; a larger value "
              "is most likely a typo"),
    Plausible("walls.friction", None, 2.0, False, "it is above the contact friction of grain materials; "
              + _FRICTION_SATURATES),
    Plausible("particles.restitution", None, 0.95, False,
              "grains this elastic lose less than 10 % of the normal energy per collision "
              "(1 - e^2): the sheared packing heats up, dilates and takes long strains to settle"),
    Plausible("md.restitution", None, 0.95, False,
              "the MD dashpot is then nearly off (less than 10 % of the normal energy lost per "
              "collision): the sheared packing heats up, dilates and takes long strains to settle"),
    Plausible("loading.inertial_number", None, 0.3, False,
              "the flow leaves the dense regime (I below about 0.3, where mu(I) and phi(I) hold) and "
              "turns collisional and dilute, outside what the tolerances were set for"),
)


def implausible(scene: Scene) -> tuple[list[str], list[str]]:
    """(refusals, warnings): one line each, ``"section.key: v is above B, refused: why"``.

    A value beyond a refusal bound is not warned about as well.
    """
    refusals: list[str] = []
    warnings: list[str] = []
    for p in PLAUSIBLE:
        sec, name = p.key.split(".")
        if p.key == "loading.inertial_number":
            v: Any = scene.inertial_number
        else:
            v = getattr(getattr(scene, sec), name)
        if v is None or any(x.startswith(p.key + ":") for x in refusals):
            continue
        side = ("below", p.low) if p.low is not None and v < p.low else \
            ("above", p.high) if p.high is not None and v > p.high else None
        if side is None:
            continue
        if p.refuse:
            refusals.append(f"{p.key}: {v:g} is {side[0]} {side[1]:g}, refused: {p.why}")
        else:
            warnings.append(f"{p.key}: {v:g} is {side[0]} {side[1]:g}, accepted, but {p.why}")
    return refusals, warnings


def check_plausible(scene: Scene, path: str | Path | None = None, overrides=()) -> list[str]:
    """Refuse the first value beyond a refusal bound of :data:`PLAUSIBLE` (SceneError, naming
    ``path:line`` when the key is written in the scene file ``path``); return the warnings."""
    refusals, warnings = implausible(scene)
    if path is None:
        if refusals:
            raise SceneError(refusals[0])
        return warnings
    path = Path(path)
    try:
        text = path.read_text()
    except OSError:
        text = ""
    if refusals:
        raise SceneError(locate_error(refusals[0], path, text, overrides))
    return [locate_error(w, path, text, overrides) for w in warnings]


def sample_differences(a: "Scene | Mapping", b: "Scene | Mapping") -> list[tuple[str, Any, Any]]:
    """The keys that enter :meth:`Scene.sample_hash` (the seed and the sample sections) on which
    two scenes differ: ``[(dotted key, a's value, b's value)]``, in section order.

    ``a`` and ``b`` are Scenes or scene tables (as read from a run's ``scene.toml``; a table that
    does not validate is compared as written, a key it lacks as None).
    """
    def flat(x) -> dict[str, Any]:
        if not isinstance(x, Scene):
            try:
                x = scene_from_dict(x)
            except SceneError:
                return {f"{sec}.{k}": v for sec in ("scene",) + SAMPLE_SECTIONS
                        for k, v in (x.get(sec) or {}).items() if sec != "scene" or k == "seed"}
        d = x.to_dict()
        out = {"scene.seed": d["scene"]["seed"]}
        out.update({f"{sec}.{k}": v for sec in SAMPLE_SECTIONS for k, v in d[sec].items()})
        return out
    fa, fb = flat(a), flat(b)
    keys = list(dict.fromkeys([*fa, *fb]))
    return [(k, fa.get(k), fb.get(k)) for k in keys if fa.get(k) != fb.get(k)]
