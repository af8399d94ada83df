"""The one documented mapping from a scene to soft-contact MD (LAMMPS and LIGGGHTS).

Everything an MD pipeline needs to turn an :class:`xval.scene.Scene` into an
engine run is derived here, so "identical scene" can be audited in one place.
Both pipelines (``md_reference.lammps``, ``md_reference.liggghts``) import it.

Public API (stable):

* :func:`soft_contact_parameters` ``(scene, engine) -> SoftContactParameters``:
  the contact law (k_n, k_t, damping, friction), dt, t_c, inertia.
* :func:`data_file_text` ``(scene, sample, params, types=None, n_types=None) -> str``:
  the ``Atoms # sphere`` data file (full float64 precision, ``repr``), atom types
  :data:`TYPE_GRAIN` / :data:`TYPE_BOTTOM` / :data:`TYPE_TOP` unless ``types``
  gives the engine's own, atom id = body index + 1 (ARCHITECTURE.md).
* :func:`float_text` ``(x) -> str``: a float as round-trip input text.
* :func:`box_bounds` ``(scene, sample) -> (xlo, xhi, ylo, yhi, zlo, zhi)``.
* :func:`protocol_timings` ``(scene, params) -> ProtocolTimings``: step counts
  and sampling intervals of the compression and shear stages.
* :func:`body_masses` ``(scene, sample, params) -> (mass, inertia)``: the masses
  and moments of inertia every body must have in the engine (for tests).
* :func:`solver_facts` ``(params) -> dict``: the mapping's values every MD
  pipeline reports in ``summary.json["solver"]``.

The mapping (docs/spec/method.md §4; 2D, per metre of thickness)
--------------------------------------------------------
* Linear (Hooke) normal spring ``k_n = kappa * Sigma`` [Pa = N/m per m], the
  same for every pair; tangential spring ``k_t = (k_t/k_n) * k_n`` with a
  Coulomb cap ``|f_t| <= mu f_n`` (``mu`` = particles.friction grain-grain,
  walls.friction grain-wall).
* Damping ``md.damping``:

  - ``"restitution"`` (default): a dashpot ``eta = 2 zeta sqrt(m_eff k_n)``
    per pair, one damping ratio zeta for every pair, i.e. a size-independent
    restitution (LAMMPS ``damping coeff_restitution`` with the input value
    :attr:`SoftContactParameters.restitution_input` = exp(-pi zeta / sqrt(1 - zeta^2)));
  - ``"mass_velocity"`` (LIGGGHTS-like): ``f_damp = eta_n0 m_eff v_n`` with one
    ``eta_n0`` [1/s] calibrated on the *nominal* pair (two disks of diameter d);
    zeta then grows as sqrt(m_eff) and e depends on the pair (the documented
    trap; measured in the tests).

  The target ``e`` is ``md.restitution``, default particles.restitution if > 0
  else 0.1 (:func:`target_restitution`).

  **Calibration on the integrator.** With dt = 0.02 t_c a collision lasts only
  ~50 steps and the velocity-Verlet scheme (force from the half-step velocity)
  lowers e by several per cent, by an amount that also depends on the phase at
  which the contact opens (0.087 ... 0.096 for a nominal 0.1 at dt = 0.02 t_c).
  zeta is therefore chosen so that the *phase-averaged* e of that scheme
  (:func:`discrete_restitution`) equals the target for the nominal pair at its
  own dt / t_c; the other pairs differ by the residual dt / t_c dependence
  (within a few per cent; :meth:`SoftContactParameters.pair_restitution`
  predicts it, the tests measure it in LAMMPS).
  Tangential damping: a fraction :data:`TANGENTIAL_DAMPING_RATIO` of the
  normal one (LAMMPS's own default for gran styles, gamma_t = gamma_n / 2).
* Attractive normal forces: the linear spring-dashpot's attractive tail at the
  end of a collision is kept (``limit_damping`` off: clipping it would raise
  e = 0.1 to about 0.25, and no underdamped zeta gives e < 0.14 with the clip).
  Pairs whose total normal force is <= 0 are written with ``active = 0`` (not
  force-bearing); their force still enters the stress. The LAMMPS pipeline
  reports their share (``solver.attractive_fraction``).
* m_eff = m_i m_j / (m_i + m_j); against the frozen bottom wall m_eff = m_i;
  against the top wall the rigid body's mass M_w enters (engines do this).
* Contact time ``t_c = pi / sqrt(k_n / m_eff - (eta / 2 m_eff)^2)`` of the
  stiffest pair, two d_min disks; ``dt = md.dt_fraction * t_c``.
* Disk masses ``m = rho_s pi r^2``; inertia ``m r^2 / 2`` (``md.inertia =
  "disc"``) or ``2/5 m r^2`` (``"sphere"``, what LIGGGHTS does).
* Top wall: a rigid body of total mass M_w = ``scene.top_mass`` (the NSCD
  value): every top wall disk gets mass M_w / n_t (density column
  :attr:`SoftContactParameters.top_density`, 2D). Loaded by ``-Sigma L``
  spread evenly over its disks (:attr:`ProtocolTimings`), v_x imposed, free in y.
* Bottom wall: frozen (infinitely massive), v_x = 0 or -v.
* Compression speed cap: a viscous drag on the top wall whose terminal speed
  under the compaction load is ``scene.max_wall_speed``
  (:attr:`ProtocolTimings.top_drag_per_atom`, force = -gamma v per wall disk);
  the drag vanishes at rest, so the settled packing carries Sigma exactly. It is
  removed at the start of shear.
* ``md.model = "hertz"`` is not mapped (raises SceneError).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from xval.scene import SceneError
from xval.units import disk_mass

__all__ = [
    "TYPE_GRAIN", "TYPE_BOTTOM", "TYPE_TOP", "TANGENTIAL_DAMPING_RATIO",
    "SoftContactParameters", "ProtocolTimings", "soft_contact_parameters",
    "target_restitution", "protocol_timings", "data_file_text", "box_bounds",
    "body_masses", "discrete_restitution", "restitution_of_zeta", "float_text",
    "solver_facts",
]

#: LAMMPS / LIGGGHTS atom types
TYPE_GRAIN, TYPE_BOTTOM, TYPE_TOP = 1, 2, 3

#: tangential damping coefficient / normal damping coefficient [-]
TANGENTIAL_DAMPING_RATIO = 0.5

#: compression is checked for settling over windows of this many t_c [-]
SETTLE_WINDOW_TC = 100.0


def target_restitution(scene) -> float:
    """The MD restitution target: md.restitution, else particles.restitution if > 0, else 0.1."""
    if scene.md.restitution is not None:
        return float(scene.md.restitution)
    e = scene.particles.restitution
    return float(e) if e > 0 else 0.1


def restitution_of_zeta(zeta: float) -> float:
    """Continuous-time restitution of a linear spring-dashpot, exp(-pi zeta / sqrt(1 - zeta^2)) [-]."""
    if zeta >= 1.0:
        return 0.0
    return math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta * zeta))


def discrete_restitution(zeta: float, dt_over_tc: float, n_phase: int = 32) -> float:
    """Phase-averaged restitution of one linear spring-dashpot collision integrated
    by velocity Verlet with the force from the half-step velocity (LAMMPS and
    LIGGGHTS ``nve/sphere``), without a clip of attractive forces.

    Args:
        zeta (float): damping ratio eta / (2 sqrt(m_eff k_n)), < 1 [-].
        dt_over_tc (float): dt / t_c of the pair, t_c = pi / (omega0 sqrt(1 - zeta^2)) [-].
        n_phase (int): contact-opening phases averaged over [-].
    """
    if dt_over_tc <= 0:
        return restitution_of_zeta(zeta)
    # reduced units: m_eff = k = 1, approach speed 1
    dt = dt_over_tc * math.pi / math.sqrt(1.0 - zeta * zeta)
    phase = (np.arange(n_phase) + 0.5) / n_phase
    d = (phase - 1.0) * dt          # overlap before the first step of the contact (< 0)
    v = np.full(n_phase, -1.0)      # normal relative velocity (approach < 0)
    a = np.zeros(n_phase)
    done = np.zeros(n_phase, bool)
    touched = np.zeros(n_phase, bool)
    e = np.zeros(n_phase)
    for _ in range(int(50.0 / dt_over_tc) + 100):
        vh = v + 0.5 * dt * a
        d = d - dt * vh
        ended = touched & (d <= 0) & ~done
        e[ended] = vh[ended]
        done |= ended
        if done.all():
            return float(e.mean())
        touched |= d > 0
        a = np.where(d > 0, d - 2.0 * zeta * vh, 0.0)
        v = vh + 0.5 * dt * a
    return float(e.mean())  # pairs still together: captured by the attractive tail (e = 0)


def _solve_zeta(target: float, f) -> float:
    """zeta in (0, 0.9) with f(zeta) = target (f decreasing), by bisection."""
    lo, hi = 1e-9, 0.9
    if f(hi) > target:
        raise SceneError(f"md.restitution: e = {target} is below what an underdamped contact gives "
                         f"at this dt ({f(hi):.3g})")
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if f(mid) > target:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


@dataclass(frozen=True)
class SoftContactParameters:
    """Soft-contact parameters of one scene (SI, 2D per metre of thickness).

    Attributes:
        engine (str): "lammps" or "liggghts".
        model (str): "hooke" [-].
        kappa (float): k_n / Sigma [-].
        k_n (float): normal stiffness [Pa] (= N/m per m of thickness).
        k_t (float): tangential stiffness [Pa].
        restitution (float): target restitution e [-].
        restitution_input (float): the value given to LAMMPS ``damping
            coeff_restitution``: exp(-pi zeta / sqrt(1 - zeta^2)) of the
            calibrated zeta [-].
        zeta (float): damping ratio of the nominal pair (every pair in
            "restitution" mode) [-].
        damping (str): "restitution" or "mass_velocity".
        eta_n0 (float): mass_velocity coefficient, f = eta_n0 m_eff v_n [1/s]
            (calibrated on the nominal pair; also given for "restitution" mode,
            where it is the value the nominal pair would need).
        damping_factor (float): 2 zeta: restitution-mode dashpot
            eta = damping_factor sqrt(m_eff k_n) [-].
        tangential_damping_ratio (float): gamma_t / gamma_n [-].
        friction (float): grain-grain Coulomb coefficient [-].
        wall_friction (float): grain-wall Coulomb coefficient [-].
        limit_damping (bool): clip attractive normal forces to 0 (False: see
            the module docstring).
        m_eff_min (float): m_eff of two d_min disks [kg/m].
        m_eff_nominal (float): m_eff of two d disks [kg/m].
        t_c (float): contact time of the smallest pair [s].
        dt_fraction (float): dt / t_c [-].
        dt (float): time step [s].
        inertia (str): "disc" or "sphere".
        inertia_factor (float): I / (m r^2): 0.5 (disc) or 0.4 (sphere) [-].
        density (float): grain (and bottom wall disk) density rho_s [kg/m^3].
        top_mass (float): top wall mass M_w [kg/m].
        top_atom_mass (float): mass of one top wall disk, M_w / n_t [kg/m].
        top_density (float): 2D density giving top_atom_mass [kg/m^3].
    """
    engine: str
    model: str
    kappa: float
    k_n: float
    k_t: float
    restitution: float
    restitution_input: float
    zeta: float
    damping: str
    eta_n0: float
    damping_factor: float
    tangential_damping_ratio: float
    friction: float
    wall_friction: float
    limit_damping: bool
    m_eff_min: float
    m_eff_nominal: float
    t_c: float
    dt_fraction: float
    dt: float
    inertia: str
    inertia_factor: float
    density: float
    top_mass: float
    top_atom_mass: float
    top_density: float

    # ---- pair formulas (also used by the tests) -------------------------
    def damping_coefficient(self, m_eff: float) -> float:
        """Normal dashpot eta of a pair, f_damp = -eta v_n [kg/(m s)]."""
        if self.damping == "restitution":
            return self.damping_factor * math.sqrt(m_eff * self.k_n)
        return self.eta_n0 * m_eff

    def contact_time(self, m_eff: float) -> float:
        """Duration of a binary collision of the linear spring-dashpot [s] (inf if overdamped)."""
        eta = self.damping_coefficient(m_eff)
        w2 = self.k_n / m_eff - (eta / (2.0 * m_eff)) ** 2
        return math.pi / math.sqrt(w2) if w2 > 0 else math.inf

    def pair_zeta(self, m_eff: float) -> float:
        """Damping ratio eta / (2 sqrt(m_eff k_n)) of a pair [-]."""
        return self.damping_coefficient(m_eff) / (2.0 * math.sqrt(m_eff * self.k_n))

    def pair_restitution(self, m_eff: float, continuous: bool = False) -> float:
        """Restitution of a pair: phase-averaged for the time step dt
        (:func:`discrete_restitution`), or in continuous time [-]."""
        z = self.pair_zeta(m_eff)
        if continuous or not math.isfinite(self.dt):
            return restitution_of_zeta(z)
        return discrete_restitution(z, self.dt / self.contact_time(m_eff))

    def to_dict(self) -> dict:
        import dataclasses
        return dataclasses.asdict(self)


def soft_contact_parameters(scene, engine: str = "lammps") -> SoftContactParameters:
    """Map a scene to its soft-contact parameters (see the module docstring).

    Args:
        scene (xval.scene.Scene): the validated scene.
        engine (str): "lammps" or "liggghts" (recorded; the mapping is the same).

    Returns:
        SoftContactParameters: frozen, SI.

    Raises:
        SceneError: a setting this mapping cannot honour (md.model = "hertz").
    """
    md = scene.md
    if md.model != "hooke":
        raise SceneError(f'md.model: "{md.model}" is not mapped for MD here (only "hooke")')
    p = scene.particles
    e = target_restitution(scene)
    kn = md.stiffness * scene.pressure
    kt = md.tangential_stiffness_ratio * kn
    m_min = float(disk_mass(0.5 * p.d_min, p.density))
    m_nom = float(disk_mass(0.5 * scene.d, p.density))
    meff_min, meff_nom = 0.5 * m_min, 0.5 * m_nom
    f, ratio = float(md.dt_fraction), math.sqrt(meff_min / meff_nom)
    if md.damping == "restitution":
        # one zeta for all pairs; dt / t_c(nominal) = f sqrt(m_min / m_nom)
        zeta = _solve_zeta(e, lambda z: discrete_restitution(z, f * ratio))
    else:
        # zeta(m) = zeta_nom sqrt(m / m_nom); dt = f t_c(min pair)
        def x_nom(z):
            zmin = z * ratio
            return f * ratio * math.sqrt(1 - z * z) / math.sqrt(1 - zmin * zmin)
        zeta = _solve_zeta(e, lambda z: discrete_restitution(z, x_nom(z)))
    damping_factor = 2.0 * zeta
    eta_n0 = 2.0 * zeta * math.sqrt(kn / meff_nom)
    n_top = scene.n_wall * scene.walls.rows
    top_atom_mass = scene.top_mass / n_top
    r_w = 0.5 * scene.d_wall
    params = SoftContactParameters(
        engine=engine, model="hooke", kappa=float(md.stiffness), k_n=kn, k_t=kt,
        restitution=e, restitution_input=restitution_of_zeta(zeta), zeta=zeta, damping=md.damping, eta_n0=eta_n0, damping_factor=damping_factor,
        tangential_damping_ratio=TANGENTIAL_DAMPING_RATIO,
        friction=float(p.friction), wall_friction=float(scene.wall_friction),
        limit_damping=False, m_eff_min=meff_min, m_eff_nominal=meff_nom,
        t_c=math.nan, dt_fraction=float(md.dt_fraction), dt=math.nan,
        inertia=md.inertia, inertia_factor=0.5 if md.inertia == "disc" else 0.4,
        density=float(p.density), top_mass=float(scene.top_mass),
        top_atom_mass=top_atom_mass, top_density=top_atom_mass / (math.pi * r_w ** 2))
    tc = params.contact_time(meff_min)
    if not math.isfinite(tc):
        raise SceneError("md.restitution: the smallest pair is overdamped with this damping")
    import dataclasses
    return dataclasses.replace(params, t_c=tc, dt=md.dt_fraction * tc)


@dataclass(frozen=True)
class ProtocolTimings:
    """Step counts and sampling of the compression-then-shear protocol.

    Attributes:
        dt (float): time step [s].
        series_every (int): steps between time-series rows (run.series_every) [-].
        sample_every (int): steps between overlap / blow-up checks: md.thermo_every
            rounded up to a multiple of series_every [-].
        settle_window (int): steps of one compression settling window (a
            multiple of series_every, about SETTLE_WINDOW_TC contact times) [-].
        compression_max_steps (int): ceil(scene.compression_max_time / dt) [-].
        compression_force_per_atom (float): -y load on each top wall disk in
            compression, compression_pressure L / n_t [N/m].
        shear_force_per_atom (float): the same with Sigma [N/m].
        top_drag_per_atom (float): viscous coefficient per top disk whose
            terminal speed under the compaction load is max_wall_speed [kg/(m s)].
        max_wall_speed (float): cap on the approach speed [m/s].
        overlap_bound (float): largest tolerated overlap before a run is stopped
            as blown up [m] (0.1 d, or 50 d / kappa if larger).
        settle_tolerance (float): compression.settle_tolerance [1/s and -]
            (the KE scale, which depends on h, is
            :func:`xval.settle.settle_ke_scale`).
    """
    dt: float
    series_every: int
    sample_every: int
    settle_window: int
    compression_max_steps: int
    compression_force_per_atom: float
    shear_force_per_atom: float
    top_drag_per_atom: float
    max_wall_speed: float
    overlap_bound: float
    settle_tolerance: float

    def shear_steps_estimate(self, scene, h0: float) -> int:
        """Steps the shear stage needs at constant h = h0 [-]."""
        v = scene.wall_speed(h0)
        return int(math.ceil(scene.run.strain / scene.strain_increment(v, self.dt, h0)))

    def steps_per_frame(self, scene, h: float) -> int:
        """Steps per run.output_every of strain at height h [-] (>= 1)."""
        v = scene.wall_speed(h)
        return max(1, int(round(scene.run.output_every / scene.strain_increment(v, self.dt, h))))


def protocol_timings(scene, params: SoftContactParameters) -> ProtocolTimings:
    """Timings of the compression and shear stages (see :class:`ProtocolTimings`)."""
    s = int(scene.run.series_every)
    sample = s * max(1, int(math.ceil(scene.md.thermo_every / s)))
    win = s * max(1, int(round(SETTLE_WINDOW_TC * params.t_c / params.dt / s)))
    n_top = scene.n_wall * scene.walls.rows
    Fc = scene.compression_pressure * scene.length / n_top
    Fs = scene.pressure * scene.length / n_top
    return ProtocolTimings(
        dt=params.dt, series_every=s, sample_every=sample, settle_window=win,
        compression_max_steps=int(math.ceil(scene.compression_max_time / params.dt)),
        compression_force_per_atom=Fc, shear_force_per_atom=Fs,
        top_drag_per_atom=Fc / scene.max_wall_speed, max_wall_speed=scene.max_wall_speed,
        overlap_bound=max(0.1 * scene.d, 50.0 * scene.d / params.kappa),
        settle_tolerance=float(scene.compression.settle_tolerance))


def box_bounds(scene, sample) -> tuple[float, float, float, float, float, float]:
    """Simulation box (xlo, xhi, ylo, yhi, zlo, zhi) [m]: x periodic [0, L);
    y from below the bottom wall to well above the loose top wall; z thin (2D)."""
    rw = sample.wall_radius
    walls_y = np.concatenate([sample.bottom_wall[:, 1], sample.top_wall[:, 1]])
    margin = max(2.0 * scene.d, 0.1 * sample.height)
    ylo = float(walls_y.min() - rw - margin)
    yhi = float(walls_y.max() + rw + margin)
    dz = scene.particles.d_max
    return 0.0, float(sample.length), ylo, yhi, -dz, dz


def float_text(x: float) -> str:
    """A float as input-file text that reads back to the same float64 (``repr``)."""
    return repr(float(x))


_f = float_text


def data_file_text(scene, sample, params: SoftContactParameters, types=None,
                   n_types: int | None = None) -> str:
    """The ``Atoms # sphere`` data file: ``id type diameter density x y z``.

    Atom id = body index + 1: grains 1..N, bottom wall disks N+1..N+n_b, top
    wall disks after. Floats are written with ``repr`` (round-trip float64).
    The density column is the 2D density (rho_s; top wall: params.top_density);
    engines that compute 3D sphere masses from it must reset masses with a 2D
    rule (LAMMPS: ``set type T density/disc RHO``).

    Args:
        scene, sample, params: the scene, its sample and its mapping.
        types ((N + n_b + n_t,) int | None): the atom type of every body
            (body-index order), for an engine with other types (LIGGGHTS: walls
            1 and 2, grains by mass class); default :data:`TYPE_GRAIN`,
            :data:`TYPE_BOTTOM`, :data:`TYPE_TOP`.
        n_types (int | None): the ``atom types`` count; default 3, or the
            largest of ``types``.
    """
    n, nb, nt = sample.n, len(sample.bottom_wall), len(sample.top_wall)
    if types is None:
        types = [TYPE_GRAIN] * n + [TYPE_BOTTOM] * nb + [TYPE_TOP] * nt
        n_types = 3 if n_types is None else n_types
    types = [int(t) for t in np.asarray(types).reshape(-1)]
    if len(types) != n + nb + nt:
        raise ValueError(f"data_file_text: {len(types)} types for {n + nb + nt} bodies")
    n_types = max(types) if n_types is None else int(n_types)
    xlo, xhi, ylo, yhi, zlo, zhi = box_bounds(scene, sample)
    lines = [f"xval {scene.name} scene_hash {scene.scene_hash()} (2D disks, SI per metre)", "",
             f"{n + nb + nt} atoms", f"{n_types} atom types", "",
             f"{_f(xlo)} {_f(xhi)} xlo xhi", f"{_f(ylo)} {_f(yhi)} ylo yhi",
             f"{_f(zlo)} {_f(zhi)} zlo zhi", "", "Atoms # sphere", ""]
    rho, rho_top = params.density, params.top_density
    dw = 2.0 * sample.wall_radius
    aid = 1
    for k in range(n):
        x, y = sample.position[k]
        lines.append(f"{aid} {types[aid - 1]} {_f(2.0 * sample.radius[k])} {_f(rho)} {_f(x)} {_f(y)} 0.0")
        aid += 1
    for x, y in sample.bottom_wall:
        lines.append(f"{aid} {types[aid - 1]} {_f(dw)} {_f(rho)} {_f(x)} {_f(y)} 0.0")
        aid += 1
    for x, y in sample.top_wall:
        lines.append(f"{aid} {types[aid - 1]} {_f(dw)} {_f(rho_top)} {_f(x)} {_f(y)} 0.0")
        aid += 1
    lines.append("")
    return "\n".join(lines)


def body_masses(sample, params: SoftContactParameters) -> tuple[np.ndarray, np.ndarray]:
    """Masses [kg/m] and moments of inertia [kg m] of every body (body-index order)
    as the engine must hold them: grains rho pi r^2 and inertia_factor m r^2,
    bottom wall disks rho pi r_w^2, top wall disks M_w / n_t."""
    nb, nt = len(sample.bottom_wall), len(sample.top_wall)
    r = np.concatenate([sample.radius, np.full(nb + nt, sample.wall_radius)])
    m = np.concatenate([disk_mass(sample.radius, params.density),
                        disk_mass(np.full(nb, sample.wall_radius), params.density),
                        np.full(nt, params.top_atom_mass)])
    return m, params.inertia_factor * m * r ** 2


def solver_facts(params: SoftContactParameters) -> dict:
    """The mapping's values both MD pipelines put into ``EngineResult.solver``:
    dt [s], t_c [s], dt_fraction, kappa, k_n [Pa], k_t [Pa], e_target, damping."""
    return {"dt": params.dt, "t_c": params.t_c, "dt_fraction": params.dt_fraction,
            "kappa": params.kappa, "k_n": params.k_n, "k_t": params.k_t,
            "e_target": params.restitution, "damping": params.damping}



def top_wall_period(scene, params: SoftContactParameters) -> float:
    """Half-period of the top wall bouncing on its contacts, t_w = pi sqrt(M_w / (n_t k_n)),
    with every top wall disk on one grain spring in parallel (the stiffest case) [s].

    The time step is set from the stiffest grain pair (``params.t_c``); a light top
    wall on many springs oscillates faster than a grain pair collides, and the
    explicit integrator then loses it (LAMMPS: "Lost atoms", naming no cause).
    """
    from xval.sample import make_sample
    n_t = max(1, len(make_sample(scene).top_wall))
    return math.pi * math.sqrt(scene.top_mass / (n_t * params.k_n))


def check_top_wall_time_step(scene, params: SoftContactParameters) -> None:
    """Refuse a top wall too light for the time step: dt / t_w above the bound
    MD_MAX_DT_FRACTION of a contact time (:func:`top_wall_period`).

    Raises:
        SceneError: naming walls.top_mass, t_w, dt / t_w and the limit.
    """
    from xval.scene import MD_MAX_DT_FRACTION
    t_w = top_wall_period(scene, params)
    if params.dt / t_w > MD_MAX_DT_FRACTION:
        raise SceneError(
            f"walls.top_mass: {scene.top_mass:.3g} kg/m on its wall contacts oscillates with "
            f"t_w = {t_w:.3g} s; dt = {params.dt:.3g} s is {params.dt / t_w:.2g} t_w, above the "
            f"stability bound {MD_MAX_DT_FRACTION}: raise walls.top_mass (at least "
            f"{scene.top_mass * (params.dt / t_w / MD_MAX_DT_FRACTION) ** 2:.3g} kg/m) or lower "
            f"md.dt_fraction")
