"""The small NSCD probe scenes (:mod:`nscd.probes`) run in the real LAMMPS.

Two disks colliding, a disk pressed and slid on a fixed support (the regularised
Signorini and Coulomb graphs), a disk on two supports and a few-disk pile at rest
under gravity. The contact law is the project's (:mod:`md_reference.mapping`:
``k_n = kappa Sigma``, ``k_t = (k_t/k_n) k_n``, the integrator-calibrated
``damping coeff_restitution``, ``dt = dt_fraction t_c`` of two d_min disks), read
from a scene, so kappa and e follow the same mapping as the shear runs. The
LAMMPS input is this module's own short text (docs/spec/md_engines.md): ``units si``,
``dimension 2``, ``atom_style sphere``, disc masses (``set ... density/disc``),
``fix nve/sphere disc``, ``fix enforce2d``, ``pair_style granular``.

Bodies: atom ids 1.. in the order given; type 1 free grains (integrated), type 2
supports (not integrated, density x 1e9 so that they are effectively infinitely
massive for the dashpot, as the frozen bottom wall of the pipeline).
Coordinates: the probe geometry of :mod:`nscd.probes` shifted into a box.

Public API: :func:`probe_scene`, :func:`lammps_available`, :func:`collision`,
:func:`normal_law`, :func:`tangential_law`, :func:`resting` (grains on supports,
the geometry given as arrays: the NSCD probes' builders make it; md_reference
imports xval core only); results :class:`MDCollision`, :class:`LawCurve`,
:class:`MDResting` (the fields of :class:`nscd.probes.RestingResult`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .lammps.launch import available, open_lammps
from .mapping import SoftContactParameters, float_text, soft_contact_parameters

__all__ = ["probe_scene", "lammps_available", "MDCollision", "collision", "LawCurve", "normal_law",
           "tangential_law", "MDResting", "resting", "SUPPORT_MASS_FACTOR"]

#: support disks' density factor (effectively infinite mass)
SUPPORT_MASS_FACTOR = 1e9
_f = float_text


def probe_scene(*overrides: str):
    """The embedded default scene with ``KEY=VALUE`` overrides (md.stiffness, md.restitution,
    particles.friction, ...): the material and the MD mapping of the probes."""
    from xval.scene import DEFAULT_SCENE_PATH, load_scene
    return load_scene(DEFAULT_SCENE_PATH, list(overrides))


def lammps_available() -> bool:
    """True when the PyPI lammps module imports (:func:`md_reference.lammps.launch.available`)."""
    return available()


def _open():
    return open_lammps(None)


def _pair_text(p: SoftContactParameters, mu_grain: float, mu_support: float) -> str:
    def coeff(types, mu):
        return (f"pair_coeff {types} hooke {_f(p.k_n)} {_f(p.restitution_input)} tangential "
                f"linear_history {_f(p.k_t)} {_f(p.tangential_damping_ratio)} {_f(mu)} "
                "damping coeff_restitution")
    return "\n".join(["pair_style granular", coeff("* *", mu_grain), coeff("1 2", mu_support),
                      "neigh_modify exclude type 2 2"])


def _build(p: SoftContactParameters, bodies, *, mu_grain: float, mu_support: float,
           gravity: float = 0.0, integrate: bool = True):
    """A LAMMPS instance holding ``bodies`` = [(type, radius, x, y)] [m].

    Returns:
        (lmp, offset (2,)): the instance and the shift added to the coordinates [m].
    """
    xy = np.array([[b[2], b[3]] for b in bodies], float)
    rmax = max(b[1] for b in bodies)
    lo = xy.min(axis=0) - 20 * rmax
    hi = xy.max(axis=0) + 20 * rmax
    off = -lo
    span = hi - lo
    lmp = _open()
    cmds = ["units si", "dimension 2", "boundary p p p", "atom_style sphere",
            "atom_modify map array sort 0 0.0", "comm_modify vel yes",
            f"region box block 0 {_f(span[0])} 0 {_f(span[1])} {_f(-rmax)} {_f(rmax)}",
            "create_box 2 box"]
    for k, (t, r, x, y) in enumerate(bodies):
        cmds += [f"create_atoms {t} single {_f(x + off[0])} {_f(y + off[1])} 0.0 units box",
                 f"set atom {k + 1} diameter {_f(2 * r)}"]
    cmds += [f"set type 1 density/disc {_f(p.density)}",
             f"set type 2 density/disc {_f(p.density * SUPPORT_MASS_FACTOR)}",
             "group grains type 1", "group supports type 2",
             _pair_text(p, mu_grain, mu_support),
             f"neighbor {_f(0.5 * rmax)} bin", "neigh_modify delay 0 every 1 check yes",
             f"timestep {_f(p.dt)}"]
    if integrate:
        cmds.append("fix integ grains nve/sphere disc")
    if gravity:
        cmds.append(f"fix grav grains gravity {_f(gravity)} vector 0 -1 0")
    cmds += ["fix e2d all enforce2d",
             "compute pid all property/local patom1 patom2 cutoff radius",
             "compute pf all pair/local fx fy p1 p2 p10 p11 cutoff radius"]
    for c in cmds:
        for line in c.splitlines():
            lmp.command(line)
    return lmp, off


def _atoms(lmp, name, count):
    a = np.ctypeslib.as_array(lmp.gather_atoms(name, 1, count)).astype(float)
    return a.reshape(-1, count)


def _pairs(lmp) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Touching pairs now: ids (C, 2) (0-based), total force on the first (C, 2),
    tangential force (C, 2), branch x_1 - x_2 (C, 2)."""
    from lammps import LMP_STYLE_LOCAL, LMP_TYPE_ARRAY
    ids = lmp.numpy.extract_compute("pid", LMP_STYLE_LOCAL, LMP_TYPE_ARRAY)
    pf = lmp.numpy.extract_compute("pf", LMP_STYLE_LOCAL, LMP_TYPE_ARRAY)
    if ids is None or pf is None or len(np.atleast_2d(ids)) == 0:
        z = np.zeros((0, 2))
        return z.astype(int), z, z, z
    ids = np.atleast_2d(np.array(ids, float)).astype(int) - 1
    pf = np.atleast_2d(np.array(pf, float))
    return ids, pf[:, 0:2] + pf[:, 2:4], pf[:, 2:4].copy(), pf[:, 4:6].copy()


# --------------------------------------------------------------------------- collision
@dataclass(frozen=True)
class MDCollision:
    """One LAMMPS collision.

    Attributes:
        time ((k,) float): time of each sample, 0 at geometric touch [s].
        force ((k, 2) float): contact force on disk 1 [N/m].
        impulse ((2,) float): integral of ``force`` over the run [N s/m].
        contact_time (float): duration of the contact (steps with a force) [s].
        v1, v2 ((2,) float): velocities at the first step after separation [m/s];
            w1 (float) [rad/s].
        restitution (float): -u_n after / u_n before along the impact normal [-].
        params (SoftContactParameters): the mapping used.
        max_overlap (float): largest overlap [m].
    """
    time: np.ndarray
    force: np.ndarray
    impulse: np.ndarray
    contact_time: float
    v1: np.ndarray
    v2: np.ndarray
    w1: float
    restitution: float
    params: SoftContactParameters
    max_overlap: float


def collision(scene, r1: float, r2: float, speed: float, *, angle: float = 0.0,
              support: bool = False, gravity: float = 0.0, phase: float = 0.3,
              spin: float = 0.0, dt_over_tc: float | None = None) -> MDCollision:
    """Disk 1 hits disk 2 (at rest, or a support) in LAMMPS; geometry of
    :func:`nscd.probes.collision` (disk 1 falls along -y, impact normal
    (sin angle, cos angle)); the touch falls ``phase`` of a step after a whole
    number of steps. Friction: particles.friction (walls.friction on a support).

    ``dt_over_tc`` replaces the time step by that fraction of t_c (of two d_min
    disks) keeping the mapping's dashpot (calibrated at the scene's md.dt_fraction):
    a probe past the scene's stability bound (md.dt_fraction <= 0.1 is enforced
    for runs), to show what the bound protects against."""
    p = soft_contact_parameters(scene)
    if dt_over_tc is not None:
        import dataclasses
        p = dataclasses.replace(p, dt=float(dt_over_tc) * p.t_c, dt_fraction=float(dt_over_tc))
    c = r1 + r2
    n0 = np.array([math.sin(angle), math.cos(angle)])
    x_touch = c * n0
    travel = (20.0 + phase) * speed * p.dt
    v0 = math.sqrt(max(speed ** 2 - 2.0 * gravity * travel, 0.0))
    x1 = x_touch + np.array([0.0, travel])
    bodies = [(1, r1, x1[0], x1[1]), (2 if support else 1, r2, 0.0, 0.0)]
    lmp, off = _build(p, bodies, mu_grain=scene.particles.friction, mu_support=scene.wall_friction,
                      gravity=gravity)
    try:
        if gravity and not support:
            raise ValueError("collision: gravity needs support=True (a free disk 2 would fall)")
        lmp.command("velocity grains set 0.0 0.0 0.0 units box")
        lmp.command(f"set atom 1 vx 0.0 vy {_f(-v0)}")
        if spin:
            lmp.command(f"set atom 1 omega 0.0 0.0 {_f(spin)}")
        m = _atoms(lmp, "rmass", 1)[:, 0]
        meff = m[0] if support else m[0] * m[1] / (m[0] + m[1])
        tc = p.contact_time(meff)
        n_steps = int((travel / max(v0, 1e-12) + 4.0 * tc) / p.dt) + 40
        t0 = travel / speed
        times, forces, ov = [], [], 0.0
        v_sep = om_sep = None
        touched = False
        lmp.command("run 0")
        for k in range(n_steps):
            lmp.command("run 1 pre no post no")
            ids, ftot, _, br = _pairs(lmp)
            f = np.zeros(2)
            for (a, b), ff, bb in zip(ids, ftot, br):
                f += ff if a == 0 else (-ff if b == 0 else 0.0)
                ov = max(ov, c - float(np.hypot(*bb)))
            times.append((k + 1) * p.dt - t0)
            forces.append(f)
            if len(ids):
                touched = True
            elif touched and v_sep is None:  # the first step after separation
                v_sep = _atoms(lmp, "v", 3)[:, :2]
                om_sep = _atoms(lmp, "omega", 3)[:, 2]
        if v_sep is None:
            raise RuntimeError("collision: the disks did not separate within the run")
        v, om = v_sep, om_sep
    finally:
        lmp.close()
    F = np.array(forces)
    on = np.any(F != 0.0, axis=1)
    J = F.sum(axis=0) * p.dt
    du_after = (v[0] - (np.zeros(2) if support else v[1])) @ n0
    e = du_after / speed  # u_n before = -speed
    return MDCollision(time=np.array(times), force=F, impulse=J, contact_time=float(on.sum() * p.dt),
                       v1=v[0].copy(), v2=np.zeros(2) if support else v[1].copy(), w1=float(om[0]),
                       restitution=float(e), params=p, max_overlap=ov)


# --------------------------------------------------------------------------- contact-law graphs
@dataclass(frozen=True)
class LawCurve:
    """A measured contact law: abscissa and force samples.

    Attributes:
        x ((k,) float): gap [m] (normal law; negative = overlap) or tangential
            displacement of the contact points [m] (tangential law).
        force ((k,) float): normal force (repulsive > 0) or tangential force on
            disk 1 along the slip direction [N/m].
        normal_force ((k,) float): the normal force at each sample [N/m].
        params (SoftContactParameters): the mapping used.
    """
    x: np.ndarray
    force: np.ndarray
    normal_force: np.ndarray
    params: SoftContactParameters


def normal_law(scene, radius: float, max_overlap: float, *, n_samples: int = 60,
               speed_factor: float = 1e-3) -> LawCurve:
    """Disk 1 driven (fix move) slowly into a support disk and back out: f_n against gap.

    The approach speed is ``speed_factor * max_overlap / t_c`` so that the dashpot
    adds ~speed_factor of the spring force. Returns the loading then unloading branch."""
    p = soft_contact_parameters(scene)
    c = 2 * radius
    g0 = 0.5 * max_overlap
    lmp, off = _build(p, [(1, radius, 0.0, c + g0), (2, radius, 0.0, 0.0)],
                      mu_grain=scene.particles.friction, mu_support=scene.wall_friction, integrate=False)
    try:
        m = _atoms(lmp, "rmass", 1)[0, 0]
        tc = p.contact_time(m)
        v = speed_factor * max_overlap / tc
        travel = g0 + max_overlap
        steps_total = int(math.ceil(travel / (v * p.dt)))
        every = max(1, steps_total // n_samples)
        xs, fs = [], []
        for direction in (-1.0, 1.0):
            lmp.command(f"fix mv grains move linear 0.0 {_f(direction * v)} 0.0")
            done = 0
            while done < steps_total:
                lmp.command(f"run {every} pre no post no")
                done += every
                y = _atoms(lmp, "x", 3)[:, 1]
                ids, ftot, _, br = _pairs(lmp)
                gap = (y[0] - y[1]) - c
                fn = 0.0
                if len(ids):
                    fn = float(ftot[0, 1] if ids[0, 0] == 0 else -ftot[0, 1])
                xs.append(gap)
                fs.append(fn)
            lmp.command("unfix mv")
    finally:
        lmp.close()
    f = np.array(fs)
    return LawCurve(x=np.array(xs), force=f, normal_force=f, params=p)


def tangential_law(scene, radius: float, overlap: float, max_slip: float, *,
                   n_samples: int = 80, speed_factor: float = 1e-3, cycles: int = 1) -> LawCurve:
    """Disk 1 held at a fixed overlap on a support and carried round it (fix move rotate
    about the support's centre): tangential force against the contact points' tangential
    displacement: out to ``max_slip``, then ``cycles`` loops to ``-max_slip`` and back,
    then to 0. The normal force stays k_n * overlap."""
    p = soft_contact_parameters(scene)
    c = 2 * radius - overlap
    lmp, off = _build(p, [(1, radius, 0.0, c), (2, radius, 0.0, 0.0)],
                      mu_grain=scene.particles.friction, mu_support=scene.wall_friction, integrate=False)
    try:
        m = _atoms(lmp, "rmass", 1)[0, 0]
        tc = p.contact_time(m)
        arm = c - radius  # contact point of disk 1 moves at omega (c - r1) relative to the support
        vt = speed_factor * max_slip / tc
        omega = vt / arm
        period = 2 * math.pi / omega
        legs = [max_slip] + [-2 * max_slip, 2 * max_slip] * cycles + [-max_slip]
        xs, fs, fns = [], [], []
        slip = 0.0
        total = sum(abs(L) for L in legs)
        every = max(1, int(total / (vt * p.dt) / n_samples))
        for leg in legs:
            sgn = 1.0 if leg > 0 else -1.0
            # fix move rotate: anticlockwise about +z moves disk 1 (above) to -x; slip along -x
            lmp.command(f"fix mv grains move rotate {_f(off[0])} {_f(off[1])} 0.0 0.0 0.0 "
                        f"{_f(-sgn)} {_f(period)}")
            steps = int(round(abs(leg) / (vt * p.dt)))
            done = 0
            while done < steps:
                k = min(every, steps - done)
                lmp.command(f"run {k} pre no post no")
                done += k
                slip += sgn * k * vt * p.dt
                ids, ftot, ft, br = _pairs(lmp)
                if not len(ids):
                    raise RuntimeError("tangential_law: the disks separated")
                b = br[0] if ids[0, 0] == 0 else -br[0]
                n = b / np.linalg.norm(b)
                t = np.array([-n[1], n[0]])
                f1 = ftot[0] if ids[0, 0] == 0 else -ftot[0]
                xs.append(slip)
                # slip along +x of the contact frame here is along -t (t = (-n_y, n_x) = (-1, 0))
                fs.append(-float(f1 @ t))
                fns.append(float(f1 @ n))
            lmp.command("unfix mv")
    finally:
        lmp.close()
    return LawCurve(x=np.array(xs), force=np.array(fs), normal_force=np.array(fns), params=p)


# --------------------------------------------------------------------------- resting scenes
@dataclass(frozen=True)
class MDResting:
    """Contact forces of grains settled at rest under gravity in LAMMPS.

    Attributes (as :class:`nscd.probes.RestingResult`): i, j, force (on i),
    normal, tangential, n, weight, support_force, max_speed, n_grains; plus
    params and the settling time [s].
    """
    i: np.ndarray
    j: np.ndarray
    force: np.ndarray
    normal: np.ndarray
    tangential: np.ndarray
    n: np.ndarray
    weight: float
    support_force: np.ndarray
    max_speed: float
    n_grains: int
    params: SoftContactParameters
    settle_time: float
    max_overlap: float


def _settle(scene, grains, radii, supports, support_radius, gravity, settle_tc, n_grains):
    p = soft_contact_parameters(scene)
    bodies = [(1, r, x, y) for (x, y), r in zip(grains, radii)]
    bodies += [(2, support_radius, x, y) for x, y in supports]
    lmp, off = _build(p, bodies, mu_grain=scene.particles.friction, mu_support=scene.wall_friction,
                      gravity=gravity)
    try:
        m = _atoms(lmp, "rmass", 1)[:n_grains, 0]
        tc = p.contact_time(float(m.min()) / 2)
        n = int(settle_tc * tc / p.dt)
        lmp.command(f"run {n}")
        ids, ftot, _, br = _pairs(lmp)
        v = _atoms(lmp, "v", 3)[:n_grains, :2]
        rad = _atoms(lmp, "radius", 1)[:, 0]
    finally:
        lmp.close()
    # orient every pair as (lower index first = grain), force on it, normal from j to i
    i, j = ids[:, 0].copy(), ids[:, 1].copy()
    f, b = ftot.copy(), br.copy()
    swap = i > j
    i[swap], j[swap] = j[swap], i[swap]
    f[swap] *= -1
    b[swap] *= -1
    dist = np.linalg.norm(b, axis=1)
    nn = b / dist[:, None]
    t = np.column_stack([-nn[:, 1], nn[:, 0]])
    ov = float(np.max(rad[i] + rad[j] - dist)) if len(i) else 0.0
    sup = j >= n_grains
    return MDResting(i=i, j=j, force=f, normal=np.sum(f * nn, axis=1), tangential=np.sum(f * t, axis=1),
                     n=nn, weight=float(m.sum() * gravity), support_force=f[sup].sum(axis=0),
                     max_speed=float(np.abs(v).max()), n_grains=n_grains, params=p,
                     settle_time=n * p.dt, max_overlap=ov)


def resting(scene, grains, radii, supports, support_radius: float, *, gravity: float = 9.81,
            settle_tc: float = 3000.0) -> MDResting:
    """Grains released at rest (touching as placed) on fixed supports, settled for
    ``settle_tc`` contact times (of two of the smallest grains) under gravity.

    The geometry is the caller's: the same arrays as the NSCD probe
    (:func:`nscd.probes.two_supports_geometry`, :func:`nscd.probes.pile_geometry`;
    md_reference does not import nscd).

    Args:
        scene: the material and MD mapping (:func:`probe_scene`).
        grains ((N, 2) float): grain centres [m]; radii ((N,) float) [m].
        supports ((S, 2) float): support centres [m]; support_radius (float) [m].
        gravity (float): [m/s^2].
        settle_tc (float): settling time in contact times [-].
    """
    grains = np.asarray(grains, float).reshape(-1, 2)
    return _settle(scene, grains, np.asarray(radii, float).reshape(-1), np.asarray(supports, float),
                   support_radius, gravity, settle_tc, len(grains))
