"""Scene -> LIGGGHTS-PUBLIC 3.8.0 input text (pure functions returning text).

Everything LIGGGHTS-specific that is not a process or a file reader lives here;
the physics comes from :mod:`md_reference.mapping` (the one scene -> soft-contact
mapping shared with LAMMPS). What differs from LAMMPS, and why:

* **Contact law.** ``pair_style gran model hooke/stiffness tangential history
  limitForce off tangential_damping off``: ``k_n`` and ``k_t`` are given
  directly (the same for every pair, ``k_n = kappa Sigma``), the normal
  dashpot is ``gamman m_eff v_n`` with ``gamman`` per *atom-type pair* (``fix
  property/global gamman peratomtypepair``); ``limitForce`` follows the
  mapping's ``limit_damping``.
* **No tangential dashpot** (:data:`TANGENTIAL_DAMPING` = False; the mapping
  asks for ``gamma_t = gamma_n / 2``). LIGGGHTS caps only the tangential
  *spring* at ``mu |f_n|`` and adds the dashpot on top while a contact sticks,
  so with it on ``|f_t| > mu |f_n|`` in 17-22 % of the contacts (measured on
  the default scene and at I_e = 0.1), and -- the dashpot being stiff -- the
  contact forces LIGGGHTS reports after a step (full-step velocities) are not
  the ones the step used (half-step velocities): on the control scene (300
  disks, kappa 1e3, I_e 0.1, 20 strain) mu from the frames' contacts was
  0.402 +- 0.004 against 0.347 +- 0.007 from the wall forces. Without the
  dashpot the tangential force is the Coulomb-capped spring, the frames agree
  with the walls (0.338 vs 0.337) and with LAMMPS in the LIGGGHTS-like mode
  (0.347 +- 0.003, which caps spring + dashpot). ``gammat`` is still tabulated
  (``TANGENTIAL_DAMPING_RATIO gamman``) for the switch.
* **Size-independent restitution** (``md.damping = "restitution"``). LIGGGHTS
  has no per-pair restitution dashpot for a fixed ``k_n`` (its material
  ``model hooke`` keeps ``e`` but makes ``k_n`` depend on the pair). Here the
  grains are binned into mass classes, one atom type per class, and each
  class pair gets the ``gamman`` that gives the mapping's dashpot
  ``eta = damping_factor sqrt(m_eff k_n)`` at the class-representative
  ``m_eff``. ``k_n`` is then exact and ``e`` deviates from the target only by
  the spread of ``m_eff`` inside a class pair; the class count is the smallest
  that bounds that deviation by :data:`CLASS_RESTITUTION_TOLERANCE` (relative),
  at most :data:`MAX_GRAIN_CLASSES`. ``md.damping = "mass_velocity"`` is the
  LIGGGHTS-native law: one class, ``gamman = eta_n0`` for every pair.
* **Atom types.** LIGGGHTS refuses a system whose lowest atom type present is
  not 1, and a mass class may be empty in a sample, so the LIGGGHTS types are:
  bottom wall :data:`LIG_TYPE_BOTTOM` = 1 (always present), top wall
  :data:`LIG_TYPE_TOP` = 2, grain class c (0-based) type ``c + 3``
  (:func:`grain_type_of_class`); :func:`atom_types` gives them per body for
  the mapping's data file (``data_file_text(..., types=...)``).
* **Inertia.** LIGGGHTS integrates spheres' rotation (``2/5 m r^2``) whatever
  ``md.inertia`` says; masses are disk masses (2D ``read_data``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from xval.units import disk_mass

from ..protocol import top_offset

ENGINE = "liggghts"

#: LIGGGHTS atom types of the walls (grain classes follow, from 3)
LIG_TYPE_BOTTOM, LIG_TYPE_TOP = 1, 2
TYPE_BOTTOM, TYPE_TOP = LIG_TYPE_BOTTOM, LIG_TYPE_TOP

__all__ = [
    "ENGINE", "WINDOW_COLUMNS",
    "LIG_TYPE_BOTTOM", "LIG_TYPE_TOP",
    "CLASS_RESTITUTION_TOLERANCE", "MAX_GRAIN_CLASSES", "CONTACT_MODEL", "contact_model", "ContactTables",
    "grain_type_of_class", "contact_tables", "linear_restitution", "atom_types",
    "setup_text", "compression_text", "shear_text", "frame_dump_text", "FRAME_ATOM_COLUMNS",
    "FRAME_PAIR_COLUMNS", "restart_text",
    "window_dump_text",
    "type_of_mass", "two_disk_data_text", "two_disk_text",
    "PAIR_LOCAL_COLUMNS",
]

#: largest relative deviation of e from the target allowed by the mass binning [-]
CLASS_RESTITUTION_TOLERANCE = 0.02  # relative to the e of the class value
#: most grain mass classes (atom types) used [-]
MAX_GRAIN_CLASSES = 64
#: the LIGGGHTS contact model line (``limitForce`` follows the mapping's limit_damping)
CONTACT_MODEL = ("gran model hooke/stiffness tangential history limitForce {limit} "
                 "tangential_damping {tdamp}")
#: LIGGGHTS's tangential dashpot (see the module docstring for why it is off)
TANGENTIAL_DAMPING = False
#: the bottom wall disks get this many times their disk mass (effectively
#: infinite, as in the LAMMPS pipeline; see :func:`setup_text`)
BOTTOM_MASS_FACTOR = 1e9


def contact_model(params) -> str:
    """The ``pair_style`` arguments for the mapping ``params``."""
    return CONTACT_MODEL.format(limit="on" if params.limit_damping else "off",
                                tdamp="on" if TANGENTIAL_DAMPING else "off")

#: columns of ``compute pair/gran/local pos id force delta`` (1-based in LIGGGHTS)
PAIR_LOCAL_COLUMNS = {"x1": 1, "y1": 2, "x2": 4, "y2": 5, "id1": 7, "id2": 8,
                      "fx": 10, "fy": 11, "delta": 13}


def grain_type_of_class(c):
    """LIGGGHTS atom type of grain mass class ``c`` (0-based): c + 3 [-]."""
    return np.asarray(c, np.int64) + 3


def linear_restitution(zeta):
    """Restitution of the linear spring-dashpot at damping ratio zeta < 1 [-]
    (no force clip): exp(-pi zeta / sqrt(1 - zeta^2))."""
    zeta = np.asarray(zeta, np.float64)
    return np.exp(-math.pi * zeta / np.sqrt(1.0 - zeta ** 2))


@dataclass(frozen=True)
class ContactTables:
    """Per-atom-type-pair contact tables of one scene.

    Attributes:
        n_types (int): atom types [-].
        n_classes (int): grain mass classes [-].
        grain_type ((N,) int64): atom type of every grain [-].
        class_edges ((n_classes + 1,) float64): class bounds in grain mass [kg/m].
        class_mass ((n_classes,) float64): representative (geometric-mean) mass
            of each class [kg/m].
        k_n ((T, T) float64): normal stiffness [Pa].
        k_t ((T, T) float64): tangential stiffness [Pa].
        gamman ((T, T) float64): normal damping per unit m_eff [1/s].
        gammat ((T, T) float64): tangential damping per unit m_eff [1/s].
        friction ((T, T) float64): Coulomb coefficients [-].
        e_bound (float): bound on |e / e_law - 1| from the binning, e_law the
            mapping's (size-independent) e ("restitution" mode; NaN for
            "mass_velocity", where e varies by design) [-].
    """
    n_types: int
    n_classes: int
    grain_type: np.ndarray
    class_edges: np.ndarray
    class_mass: np.ndarray
    k_n: np.ndarray
    k_t: np.ndarray
    gamman: np.ndarray
    gammat: np.ndarray
    friction: np.ndarray
    e_bound: float


def _binning_bound(q: float, damping_factor: float) -> float:
    """Worst |e/e_c - 1| when m_eff is off its class value by a factor q^{+-1/2};
    e_c = the (continuous-time) restitution at the class value."""
    zeta_c = 0.5 * damping_factor  # eta = 2 zeta sqrt(m k)  ->  zeta = damping_factor / 2
    e_c = float(linear_restitution(zeta_c))
    worst = 0.0
    for s in (q ** 0.25, q ** -0.25):  # zeta scales as sqrt(m_eff)
        z = min(zeta_c * s, 0.999999)
        worst = max(worst, abs(float(linear_restitution(z)) / e_c - 1.0))
    return worst


def contact_tables(scene, sample, params, tolerance: float = CLASS_RESTITUTION_TOLERANCE,
                   max_classes: int = MAX_GRAIN_CLASSES) -> ContactTables:
    """The LIGGGHTS per-type-pair tables for a scene (see the module docstring).

    Args:
        scene (xval.scene.Scene): the scene.
        sample (xval.sample.Sample): its sample (its grains get their class types).
        params (md_reference.mapping.SoftContactParameters): the mapping.
        tolerance (float): allowed relative deviation of e from the binning [-].
        max_classes (int): cap on the class count [-].

    Returns:
        ContactTables: the tables.
    """
    m = disk_mass(sample.radius, params.density)
    # classes span the size law's support [d_min, d_max], not just this sample's draw
    m_lo = float(min(disk_mass(0.5 * scene.particles.d_min, params.density), m.min()))
    m_hi = float(max(disk_mass(0.5 * scene.particles.d_max, params.density), m.max()))
    if params.damping == "mass_velocity" or m_hi <= m_lo * (1 + 1e-12):
        nc = 1
    else:
        nc = 1
        while nc < max_classes and _binning_bound((m_hi / m_lo) ** (1.0 / nc),
                                                  params.damping_factor) > tolerance:
            nc += 1
    if params.damping != "mass_velocity" and m_hi > m_lo * (1 + 1e-12):
        reached = _binning_bound((m_hi / m_lo) ** (1.0 / nc), params.damping_factor)
        if reached > tolerance:
            import warnings
            warnings.warn(f"LIGGGHTS mass classes: {nc} classes (the cap) bound the restitution "
                          f"spread to {reached:.3g}, above the tolerance {tolerance:g}; "
                          "reported in not_honoured", RuntimeWarning, stacklevel=2)
    edges = m_lo * (m_hi / m_lo) ** (np.arange(nc + 1) / nc) if nc > 1 else np.array([m_lo, m_hi])
    cls = np.clip(np.searchsorted(edges, m, side="right") - 1, 0, nc - 1)
    class_mass = np.sqrt(edges[:-1] * edges[1:])
    grain_type = grain_type_of_class(cls)
    T = nc + 2
    kn = np.full((T, T), params.k_n)
    kt = np.full((T, T), params.k_t)
    mu = np.full((T, T), params.friction)
    gn = np.zeros((T, T))
    types = grain_type_of_class(np.arange(nc)) - 1  # 0-based table index of each class
    b, t = TYPE_BOTTOM - 1, TYPE_TOP - 1
    M_w = params.top_mass

    def g(meff: float) -> float:
        if params.damping == "mass_velocity":
            return params.eta_n0
        return params.damping_coefficient(meff) / meff

    for a, ma in zip(types, class_mass):
        for c, mc in zip(types, class_mass):
            gn[a, c] = g(ma * mc / (ma + mc))
        gn[a, b] = gn[b, a] = g(ma)                       # frozen bottom wall: m_eff = m
        gn[a, t] = gn[t, a] = g(ma * M_w / (ma + M_w))     # rigid top wall: M_w enters
        mu[a, b] = mu[b, a] = mu[a, t] = mu[t, a] = params.wall_friction
    # wall-wall pairs are excluded from the neighbour lists; give them a finite value
    for a in (b, t):
        for c in (b, t):
            gn[a, c] = gn[types[0], types[0]]
    gt = params.tangential_damping_ratio * gn
    if params.damping == "mass_velocity":
        bound = math.nan
    else:
        bound = _binning_bound((m_hi / m_lo) ** (1.0 / nc), params.damping_factor) \
            if m_hi > m_lo else 0.0
    return ContactTables(n_types=T, n_classes=nc, grain_type=grain_type.astype(np.int64),
                         class_edges=edges, class_mass=class_mass, k_n=kn, k_t=kt, gamman=gn, gammat=gt,
                         friction=mu, e_bound=float(bound))


def atom_types(tables: ContactTables, sample) -> np.ndarray:
    """LIGGGHTS atom type of every body, body-index order: grains their class
    types, bottom wall :data:`LIG_TYPE_BOTTOM`, top wall :data:`LIG_TYPE_TOP`
    (the ``types`` of :func:`md_reference.mapping.data_file_text`) [-]."""
    return np.concatenate([np.asarray(tables.grain_type, np.int64),
                           np.full(len(sample.bottom_wall), LIG_TYPE_BOTTOM, np.int64),
                           np.full(len(sample.top_wall), LIG_TYPE_TOP, np.int64)])


def _table(name: str, a: np.ndarray) -> str:
    T = a.shape[0]
    vals = " ".join(repr(float(v)) for v in a.reshape(-1))
    return f"fix m_{name} all property/global {name} peratomtypepair {T} {vals}"


def setup_text(scene, params, timings, tables: ContactTables, *, source: str,
               skin: float | None = None, sample=None) -> str:
    """Everything up to the stage-specific wall fixes.

    Args:
        scene, params, timings: the scene, its mapping and protocol timings.
        tables (ContactTables): the per-type tables.
        source (str): ``read_data FILE`` or ``read_restart FILE`` line.
        skin (float | None): neighbour skin [m]; default 0.1 d.
        sample (xval.sample.Sample | None): the sample (top-wall offset of h);
            default ``make_sample(scene)``.
    """
    skin = 0.1 * scene.d if skin is None else skin
    B, Tt = TYPE_BOTTOM, TYPE_TOP
    rw = 0.5 * scene.d_wall
    if sample is None:
        from xval.sample import make_sample
        sample = make_sample(scene)
    y_off = top_offset(sample)  # top rows' mean y minus first row y (shared protocol)
    s = timings.series_every
    L = [
        "# xval LIGGGHTS pipeline: " + scene.name + " scene_hash " + scene.scene_hash(),
        # after a resume the transcript continues here: 'clear' keeps it replayable
        *(["clear"] if source.startswith("read_restart") else []),
        "units si", "dimension 2", "atom_style granular", "atom_modify map array",
        "boundary p f p", "newton off", "communicate single vel yes", "processors * * 1",
        source,
        f"neighbor {skin!r} bin",
        f"neigh_modify delay 0 exclude type {B} {B} exclude type {Tt} {Tt} exclude type {B} {Tt}",
        _table("kn", tables.k_n), _table("kt", tables.k_t), _table("gamman", tables.gamman),
        _table("gammat", tables.gammat), _table("coefficientFriction", tables.friction),
        f"pair_style {contact_model(params)}", "pair_coeff * *",
        f"timestep {params.dt!r}",
        f"group bottom type {B}", f"group top type {Tt}", "group walls union bottom top",
        "group grains subtract all walls",
        "fix integr grains nve/sphere",
        # the bottom wall: no integrator (fix move in the counter-moving shear) and
        # BOTTOM_MASS_FACTOR x its disk mass (m_eff = the grain's to 1e-9), not
        # ``fix freeze``: freeze zeroes the wall disks' torques, which the series'
        # shear stress needs (sum f_x l_y = sum l_x f_y + sum of all torques)
        f"set type {B} mass {BOTTOM_MASS_FACTOR * float(disk_mass(rw, params.density))!r}",
    ]
    if scene.loading.gravity > 0:
        L.append(f"fix grav grains gravity {scene.loading.gravity!r} vector 0 -1 0")
    L += [
        "compute cpl all pair/gran/local pos id force delta",
        "compute ovmax all reduce max c_cpl[13]", "compute ovave all reduce ave c_cpl[13]",
        "compute ovsum all reduce sum c_cpl[13]",
        "compute fb bottom reduce sum fx fy",
        "compute tq all property/atom tqz", "compute tqs all reduce sum c_tq",
        "compute ke grains ke", "compute erot grains erotate/sphere",
        "compute tt all temp", "compute pv all pressure tt pair",
        f"variable h equal xcm(top,y)-{y_off!r}", "variable topvy equal vcm(top,y)",
        "variable ekin equal c_ke+c_erot",
        "variable stage equal 0", "variable dgam equal 0",
        f"fix sgam all ave/time 1 {s} {s} v_dgam",
        f"thermo {int(scene.md.thermo_every)}",
        "thermo_style custom step atoms ke v_h v_topvy",
        "thermo_modify lost error norm no",
    ]
    return "\n".join(L) + "\n"


def _wall_fixes(timings, *, compression: bool) -> list[str]:
    F = timings.compression_force_per_atom if compression else timings.shear_force_per_atom
    L = ["fix twall top rigid single force * off on off torque * off off off",
         f"fix load top addforce 0.0 {-F!r} 0.0"]
    if compression:
        L.append(f"fix drag top viscous {timings.top_drag_per_atom!r}")
    L.append("fix e2d all enforce2d")
    return L


def _print_fixes(timings, series_file: str, overlap_file: str) -> list[str]:
    s = timings.series_every
    # the pair virial's xy is sum l_x f_y; + the sum of every body's torque
    # (-sum_c (l x f)_z, contact points at r - delta/2 on both sides) gives the
    # trajectory's sum f_x l_y
    row = ("XS $(step) $(v_stage) $(v_h) $(v_topvy) $(f_load[1]) $(f_load[2]) $(c_fb[1]) "
           "$(c_fb[2]) $(v_ekin) $(c_pv[1]*vol) $(c_pv[2]*vol) $(c_pv[4]*vol+c_tqs) $(f_sgam) "
           "$(c_ke)")
    ov = "XO $(step) $(c_ovmax) $(c_ovave) $(c_ovsum)"
    return [f'fix pseries all print {s} "{row}" file {series_file} screen no title none',
            f'fix poverlap all print {timings.sample_every} "{ov}" file {overlap_file} screen no title none']


def compression_text(scene, timings, *, series_file: str, overlap_file: str,
                     first: bool = True) -> str:
    """Compression stage: top wall under -Sigma_c L with the speed-capping drag,
    bottom at rest, vx of the top wall 0.

    Args:
        first (bool): True at the start (the top wall starts at rest); False
            after a restart (its velocity is kept).
    """
    L = (["velocity top set 0.0 0.0 0.0"] if first else []) + [
        "variable stage equal 0", "variable dgam equal 0"]
    L += _wall_fixes(timings, compression=True)
    L += _print_fixes(timings, series_file, overlap_file)
    return "\n".join(L) + "\n"


def shear_text(scene, timings, v: float, *, series_file: str, overlap_file: str,
               first: bool = True) -> str:
    """Shear stage: drag off, top wall vx = v (kept by fix rigid), bottom still or
    at -v, strain increments f v dt / h averaged per series row.

    Args:
        first (bool): True at the switch from compression (removes its fixes);
            False after a restart (nothing to remove).
    """
    L = []
    if first:
        L += ["unfix pseries", "unfix poverlap", "unfix e2d", "unfix drag", "unfix load",
              "unfix twall"]
    L.append(f"velocity top set {v!r} NULL 0.0")
    if scene.walls.bottom == "counter":
        if first:   # the bottom's v from the start (frame 0 as in LAMMPS), not at the next step
            L.append(f"velocity bottom set {-v!r} 0.0 NULL units box")
        L.append(f"fix bmove bottom move linear {-v!r} 0.0 0.0")
    # the scene's strain rule, f v dt / h: its f v dt as the h = 1 increment
    L += ["variable stage equal 1",
          f"variable dgam equal {scene.strain_increment(v, timings.dt, 1.0)!r}/v_h"]
    L += _wall_fixes(timings, compression=False)
    L += _print_fixes(timings, series_file, overlap_file)
    return "\n".join(L) + "\n"


#: the frame's atom columns (a binary ``write_dump``: md_reference.liggghts.io.read_binary_dump):
#: positions, velocities, image, and the step's forces, torques, masses and radii for
#: the energy sample's half-step velocities (md_reference.common.contact_energy)
FRAME_ATOM_COLUMNS = ("id", "x", "y", "vx", "vy", "omegaz", "ix", "fx", "fy", "tqz", "mass",
                      "radius")
#: the frame's pair columns (``dump local`` of pair/gran/local): the branch vectors
#: come from the atoms' positions, the same step
FRAME_PAIR_COLUMNS = ("id1", "id2", "fx", "fy")


def frame_dump_text(atoms_file: str, contacts_file: str, dt: float | None = None) -> str:
    """Write one frame: every atom (:data:`FRAME_ATOM_COLUMNS`, binary when
    ``atoms_file`` ends ``.bin``, else text at full precision) and every touching
    pair (:data:`FRAME_PAIR_COLUMNS`, text at full precision: ``dump local`` has
    no binary form here).

    The pairs come from ``compute pair/gran/local``, which recomputes the
    contact forces from the stored velocities in a ``run 0`` (whose setup also
    re-sends the ghosts). With ``dt`` the grains' velocities are first set back
    to the half-step values the last step's forces were computed with (v -
    dt/2 f / m) and restored bit for bit afterwards (``fix store/state``), so
    grain-grain and grain-bottom forces are the step's own (bottom wall:
    imposed velocity). The top wall cannot be set back: LIGGGHTS's ``fix
    rigid`` setup overwrites its disks' velocities with the body's internal
    (end-of-step) v, so grain-top contacts come out with the damping of the
    wall's end-of-step v_y (off by dt/2 F_y / M_w; up to 6e-4 sigma_yy in the
    frames' contact stress) and are corrected afterwards
    (md_reference.liggghts.adapter.top_wall_step_forces). (Only the normal dashpot
    depends on the velocities here: without the tangential dashpot the angular
    velocities do not enter.)
    """
    c = PAIR_LOCAL_COLUMNS
    cols = " ".join(f"c_cpl[{c[k]}]" for k in FRAME_PAIR_COLUMNS)
    fmt = " ".join(["%.17g"] * len(FRAME_PAIR_COLUMNS))     # doubles, the ids too
    L = [f"write_dump all custom {atoms_file} {' '.join(FRAME_ATOM_COLUMNS)}"]
    if not atoms_file.endswith(".bin"):
        L[0] += ' modify format "%d %.17g %.17g %.17g %.17g %.17g %d %.17g %.17g %.17g %.17g %.17g"'
    if dt is not None:
        h = repr(0.5 * float(dt))
        L += ["fix xv_keep all store/state 0 vx vy",
              f"variable xv_gx atom vx-{h}*fx/mass", f"variable xv_gy atom vy-{h}*fy/mass",
              "velocity grains set v_xv_gx v_xv_gy NULL units box"]
    L += [f"dump dcon all local 1 {contacts_file} {cols}",
          f'dump_modify dcon format "{fmt}"', "run 0 post no", "undump dcon"]
    if dt is not None:
        L += ["variable xv_rx atom f_xv_keep[1]", "variable xv_ry atom f_xv_keep[2]",
              "velocity all set v_xv_rx v_xv_ry NULL units box", "unfix xv_keep"]
    return "\n".join(L) + "\n"


def restart_text(path: str) -> str:
    return f"write_restart {path}\n"


#: the window record's dump: id1 id2 x1 y1 x2 y2 fx fy of pair/gran/local
WINDOW_COLUMNS = ("id1", "id2", "x1", "y1", "x2", "y2", "fx", "fy")


def window_dump_text(path: str, every: int) -> str:
    """The window record's samples: every ``every`` steps a ``dump local`` (id
    ``xwin``) of the touching pairs' ids, both positions and the force on the
    first (columns of :data:`WINDOW_COLUMNS`), from which
    f . (x_1 - x_2) > 0 (force-carrying) is decided. Positions with 7
    significant digits (branch vectors to 1e-5 d), forces with 3 (the sign of
    f . l is wrong only for |f_n| below ~1e-3 |f|, pairs at the edge of the
    criterion): the text volume is what this record costs in LIGGGHTS."""
    c = PAIR_LOCAL_COLUMNS
    cols = " ".join(f"c_cpl[{c[k]}]" for k in ("id1", "id2", "x1", "y1", "x2", "y2", "fx", "fy"))
    fmt = "%.10g %.10g " + " ".join(["%.7g"] * 4 + ["%.3g"] * 2)   # ids are doubles here
    return (f"dump xwin all local {int(every)} {path} {cols}\n"
            f'dump_modify xwin format "{fmt}"\n')




def type_of_mass(tables: ContactTables, m) -> np.ndarray:
    """Atom type a grain of mass ``m`` [kg/m] gets (masses outside the sample's
    range go to the end classes)."""
    c = np.clip(np.searchsorted(tables.class_edges, np.asarray(m, np.float64), side="right") - 1,
                0, tables.n_classes - 1)
    return grain_type_of_class(c)


def two_disk_data_text(pairs, box: float, n_types: int) -> str:
    """Data file of several two-disk collisions, side by side in y.

    Args:
        pairs (list[dict]): each with r1, r2 [m], type1, type2, rho1, rho2 [kg/m^3],
            v0 [m/s] (disk 1 moves at +v0, disk 2 at -v0, or 0 when frozen), frozen
            (bool), optionally gap [m] (initial surface gap; sets the phase of the
            step grid at first touch).
        box (float): half-width of the (square) box [m].
        n_types (int): atom types of the contact tables [-].
    """
    L = ["xval two-disk restitution check", "", f"{2 * len(pairs)} atoms",
         f"{int(n_types)} atom types", "",
         f"{-box!r} {box!r} xlo xhi", f"{-box!r} {box!r} ylo yhi", "-0.5 0.5 zlo zhi", "",
         "Atoms", ""]
    V = ["Velocities", ""]
    rmax = max(max(p["r1"], p["r2"]) for p in pairs)
    for k, p in enumerate(pairs):
        y = -box + (2 * k + 1) * 2.5 * rmax
        gap = p.get("gap", 1e-9 * rmax)
        L.append(f"{2 * k + 1} {p['type1']} {2 * p['r1']!r} {p['rho1']!r} {-(p['r1'] + gap)!r} {y!r} 0.0")
        L.append(f"{2 * k + 2} {p['type2']} {2 * p['r2']!r} {p['rho2']!r} {p['r2'] + gap!r} {y!r} 0.0")
        v2 = 0.0 if p["frozen"] else -p["v0"]
        V.append(f"{2 * k + 1} {p['v0']!r} 0 0 0 0 0")
        V.append(f"{2 * k + 2} {v2!r} 0 0 0 0 0")
    return "\n".join(L + [""] + V) + "\n"


def two_disk_text(params, tables: ContactTables, pairs, data_file: str, steps: int,
                  out_file: str) -> str:
    """Input running the two-disk collisions of :func:`two_disk_data_text` with the
    scene's contact tables; writes the final velocities to ``out_file``."""
    frozen = [2 * k + 2 for k, p in enumerate(pairs) if p["frozen"]]
    L = ["units si", "dimension 2", "atom_style granular", "atom_modify map array",
         "boundary f f p", "newton off", "communicate single vel yes", f"read_data {data_file}",
         f"neighbor {0.1 * min(min(p['r1'], p['r2']) for p in pairs)!r} bin",
         "neigh_modify delay 0",
         _table("kn", tables.k_n), _table("kt", tables.k_t), _table("gamman", tables.gamman),
         _table("gammat", tables.gammat), _table("coefficientFriction", tables.friction),
         f"pair_style {contact_model(params)}", "pair_coeff * *", f"timestep {params.dt!r}"]
    if frozen:
        L += [f"group wall id {' '.join(str(i) for i in frozen)}", "group free subtract all wall",
              "fix integr free nve/sphere", "fix fr wall freeze"]
    else:
        L.append("fix integr all nve/sphere")
    L += ["fix e2d all enforce2d", "thermo 0", f"run {int(steps)}",
          f'write_dump all custom {out_file} id vx vy modify format "%d %.17g %.17g"']
    return "\n".join(L) + "\n"
