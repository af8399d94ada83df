"""Small NSCD scenes for teaching and checks: two disks, a disk on two supports, a pile.

The shear-cell pipeline (:mod:`nscd.simulation`) builds plane-shear samples only;
these builders put a few disks into the engine's own :class:`nscd.solver.System`
and step them with :func:`nscd.solver.advance` (the same kernels, no toy engine).
Each has a counterpart in the real LAMMPS, :mod:`md_reference.probes`, with the
same geometry, so the two methods can be set side by side.

Frames and conventions (docs/spec/method.md §0, §3): SI per metre of thickness; a contact's
normal n points from body 2 to body 1, t = (-n_y, n_x); impulses [N s/m], forces
[N/m] (NSCD: impulse / dt). Bodies: grains 0..N-1, support disks after (kinematic
wall disks, wall id 0, never move). The period in x is made large enough that no
body sees a periodic image.

Public API:

* :func:`disk_mass_inertia` (r, rho) -> (m, I) of a disk.
* :func:`closed_form_collision`: Newton restitution + Coulomb, impulsive (the
  answer an NSCD collision must give; docs/spec/method.md §3).
* :func:`collision`: two disks (or a disk on a fixed support disk), head-on or
  oblique, optional gravity -> :class:`CollisionResult`.
* :func:`two_supports_geometry`, :func:`disk_on_two_supports`: a disk resting on
  two fixed support disks under gravity, solved from a chosen warm start and
  sweep order -> :class:`RestingResult`.
* :func:`pile_geometry`, :func:`pile`: a few-disk hexagonal pile on a row of
  supports (hyperstatic) -> :class:`RestingResult`.
* :func:`signorini_graph`, :func:`coulomb_graph`: the non-smooth contact laws as
  graphs, from the engine's exact local solve (:func:`nscd.local_problem.local_solve`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from xval.units import disk_mass

from .local_problem import local_solve
from .solver import Params, advance, make_system

__all__ = ["disk_mass_inertia", "closed_form_collision", "CollisionResult", "collision",
           "RestingResult", "two_supports_geometry", "disk_on_two_supports", "pile_geometry",
           "pile", "signorini_graph", "coulomb_graph", "resting_contacts"]

G0 = 9.81  #: standard gravity [m/s^2]


def disk_mass_inertia(radius: float, density: float) -> tuple[float, float]:
    """Mass rho pi r^2 [kg/m] and inertia m r^2 / 2 [kg m] of a disk."""
    m = float(disk_mass(radius, density))
    return m, 0.5 * m * radius ** 2


def closed_form_collision(x1, x2, v1, v2, w1, w2, r1, r2, m1, m2, e, mu) -> dict:
    """Post-collision state of an impulsive two-disk collision (Newton + Coulomb).

    With n from disk 2 to disk 1 at impact, ``W_nn = 1/m1 + 1/m2`` and
    ``W_tt = W_nn + r1^2/I1 + r2^2/I2`` (``I = m r^2 / 2``; ``m2 = inf`` for a
    fixed support): ``P_n = -(1 + e) u_n^- / W_nn``; stick ``P_t = -u_t^- / W_tt``
    if ``|P_t| <= mu P_n``, else slide ``P_t = -mu P_n sign(u_t^-)``.

    Args:
        x1, x2 ((2,) float): centres at impact [m].
        v1, v2 ((2,) float): velocities before [m/s].
        w1, w2 (float): angular velocities before [rad/s].
        r1, r2 (float): radii [m].
        m1, m2 (float): masses [kg/m] (m2 may be inf).
        e (float): Newton restitution [-].
        mu (float): friction coefficient [-].

    Returns:
        dict: v1, v2 (2,) [m/s], w1, w2 [rad/s], impulse (2,) on disk 1 [N s/m],
        p_n, p_t [N s/m], stick (bool), n, t (2,).
    """
    d = np.asarray(x1, float) - np.asarray(x2, float)
    n = d / np.linalg.norm(d)
    t = np.array([-n[1], n[0]])
    inv1, inv2 = 1.0 / m1, (0.0 if math.isinf(m2) else 1.0 / m2)
    iI1 = 1.0 / (0.5 * m1 * r1 ** 2)
    iI2 = 0.0 if math.isinf(m2) else 1.0 / (0.5 * m2 * r2 ** 2)
    du = np.asarray(v1, float) - np.asarray(v2, float)
    un, ut = float(du @ n), float(du @ t) - (r1 * w1 + r2 * w2)
    wnn = inv1 + inv2
    wtt = wnn + r1 ** 2 * iI1 + r2 ** 2 * iI2
    pn = -(1.0 + e) * min(un, 0.0) / wnn
    pt = -ut / wtt
    stick = abs(pt) <= mu * pn
    if not stick:
        pt = -mu * pn * math.copysign(1.0, ut)
    P = pn * n + pt * t
    return {"v1": np.asarray(v1, float) + P * inv1, "v2": np.asarray(v2, float) - P * inv2,
            "w1": w1 - r1 * pt * iI1, "w2": w2 - r2 * pt * iI2, "impulse": P, "p_n": pn, "p_t": pt,
            "stick": bool(stick), "n": n, "t": t}


@dataclass(frozen=True)
class CollisionResult:
    """One NSCD collision.

    Attributes:
        time ((k,) float): end time of each step [s] (t = 0 at first touch).
        impulse ((k, 2) float): impulse of the step on disk 1 from the contact
            (momentum change minus gravity's) [N s/m].
        v1, v2 ((2,) float): velocities after [m/s] (v2 = 0 for a support).
        w1, w2 (float): angular velocities after [rad/s].
        total_impulse ((2,) float): sum of ``impulse`` [N s/m].
        exact (dict): :func:`closed_form_collision` at the touch configuration.
        dt (float): time step [s].
        n_impact ((2,) float): contact normal at first touch (from 2 to 1).
        max_overlap (float): largest overlap r1 + r2 - |x1 - x2| at the end of a step [m].
    """
    time: np.ndarray
    impulse: np.ndarray
    v1: np.ndarray
    v2: np.ndarray
    w1: float
    w2: float
    total_impulse: np.ndarray
    exact: dict
    dt: float
    n_impact: np.ndarray
    max_overlap: float = 0.0


def collision(r1: float, r2: float, density: float, speed: float, *, angle: float = 0.0,
              e: float = 0.0, mu: float = 0.0, support: bool = False, gravity: float = 0.0,
              dt: float = 1e-5, spin: float = 0.0, tol: float = 1e-12,
              activation: str | None = None, phase: float = 0.3) -> CollisionResult:
    """Disk 1 hits disk 2 (at rest, or a fixed support disk when ``support``).

    Disk 2 sits at the origin; disk 1 approaches it along -n_0 with
    n_0 = (sin angle, cos angle) (the normal at impact, from 2 to 1; angle 0:
    disk 1 falls vertically onto disk 2), its velocity (0, -speed), so ``angle``
    is the obliquity of the impact. It starts 5 + ``phase`` steps of travel before touch
    (the touch falls inside a step, as in any run). With ``gravity`` > 0 the
    free disks fall along -y at that acceleration [m/s^2]; the start velocity is
    then the one giving ``speed`` at touch.

    Activation: the source rule (``closed``) when e > 0, the gap rule
    otherwise (nscd/README.md: the gap rule absorbs an impact's approach).

    Args:
        r1, r2 (float): radii [m].
        density (float): disk density [kg/m^3].
        speed (float): approach speed at touch [m/s] (> 0).
        angle (float): obliquity [rad], |angle| < pi/2.
        e (float): Newton restitution [-].
        mu (float): friction [-] (grain-grain, or grain-support).
        support (bool): disk 2 is a fixed support disk.
        gravity (float): gravity magnitude [m/s^2].
        dt (float): time step [s].
        spin (float): initial angular velocity of disk 1 [rad/s].
        tol (float): NLGS tolerance [-].
        activation (str | None): "closed" or "gap" (default: as said above).
        phase (float): fraction of a step at which the touch falls, in (0, 1) [-].
    """
    if speed <= 0 or not abs(angle) < 0.5 * math.pi:
        raise ValueError("collision: speed must be > 0 and |angle| < pi/2")
    n0 = np.array([math.sin(angle), math.cos(angle)])
    x_touch = (r1 + r2) * n0
    vel = np.array([0.0, -speed])
    travel = (5.0 + phase) * speed * dt
    # distance along -y to the touch point so that the gap closes after `travel` of path
    x1 = x_touch + np.array([0.0, travel])
    v_start = np.array([0.0, -math.sqrt(max(speed ** 2 - 2.0 * gravity * travel, 0.0))]) \
        if gravity > 0 else vel
    L = 1000.0 * (r1 + r2)
    shift = np.array([0.5 * L, 0.0])
    p = Params(dt=dt, dver=0.5 * r1, length=L, e=e, mu_gg=mu, mu_gw=mu,
               activation=activation or ("closed" if e > 0 else "gap"), tol=tol, iter_max=10000,
               gravity=(0.0, -gravity), series_every=10 ** 9)
    if support:
        s = make_system([x1 + shift], [r1], density, p, v=[v_start], w=[spin],
                        wall_centres=[shift], wall_radius=r2, wall_id=[0])
    else:
        s = make_system([x1 + shift, shift], [r1, r2], density, p, v=[v_start, [0.0, 0.0]],
                        w=[spin, 0.0])
        if gravity > 0:  # disk 2 held in place (infinitely massive) would be a support:
            raise ValueError("collision: gravity needs support=True (a free disk 2 would fall)")
    m1 = 1.0 / s.inv_m[0]
    m2 = math.inf if support else 1.0 / s.inv_m[1]
    n_steps = int(math.ceil(travel / (speed * dt))) + 12
    times, imps = [], []
    ov = 0.0
    other = (s.wall_positions()[0] if support else None)
    for _ in range(n_steps):
        v0 = s.v[0].copy()
        advance(s, 1)
        x2 = other if support else s.x[1]
        ov = max(ov, r1 + r2 - float(np.linalg.norm(s.x[0] - x2)))
        imps.append(m1 * (s.v[0] - v0) - m1 * np.array([0.0, -gravity]) * dt)
        times.append(s.time)
    t_touch = travel / speed  # (with gravity: to O(g dt / speed))
    exact = closed_form_collision(x_touch, [0.0, 0.0], vel, [0.0, 0.0], spin, 0.0, r1, r2, m1, m2, e, mu)
    imp = np.array(imps)
    return CollisionResult(time=np.array(times) - t_touch, impulse=imp,
                           v1=s.v[0].copy(), v2=np.zeros(2) if support else s.v[1].copy(),
                           w1=float(s.w[0]), w2=0.0 if support else float(s.w[1]),
                           total_impulse=imp.sum(axis=0), exact=exact, dt=dt, n_impact=n0,
                           max_overlap=ov)


# --------------------------------------------------------------------------- resting scenes
@dataclass(frozen=True)
class RestingResult:
    """Contact forces of grains at rest under gravity (one NSCD step's solution).

    Attributes:
        i, j ((C,) int): bodies of each force-carrying contact (grains 0..N-1,
            supports N..).
        force ((C, 2) float): force on i [N/m] (impulse / dt).
        normal, tangential ((C,) float): its components in the contact frame
            (n from j to i) [N/m].
        n ((C, 2) float): normals.
        weight (float): total weight of the grains [N/m].
        support_force ((2,) float): total force of the supports on the grains [N/m].
        max_speed (float): largest grain speed after the step [m/s].
        sweeps (int): NLGS sweeps of the step.
        n_grains (int): grains.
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
    sweeps: int
    n_grains: int


def two_supports_geometry(radius: float, support_radius: float, half_angle: float,
                          asymmetry: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """A disk touching two support disks at angles +-half_angle from the vertical.

    Args:
        radius (float): disk radius [m].
        support_radius (float): support radius [m].
        half_angle (float): angle of each contact normal from the vertical [rad].
        asymmetry (float): the right support's normal at half_angle (1 + asymmetry) [-].

    Returns:
        (x (2,), supports (2, 2)): the disk centre and the support centres [m]
        (the disk at the origin).
    """
    c = radius + support_radius
    # normals from each support to the disk, n_k = (sin a_k, cos a_k); centres at -c n_k
    angles = (-half_angle, half_angle * (1.0 + asymmetry))
    sup = np.array([[-c * math.sin(a), -c * math.cos(a)] for a in angles])
    return np.zeros(2), sup


def pile_geometry(rows: int, radius: float, support_radius: float | None = None,
                  jitter: float = 0.0, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A triangular (hexagonal) pile of equal disks on a row of touching supports.

    Row k (from the bottom, k = 0..rows-1) holds rows - k disks; the bottom row
    rests in the hollows of rows + 1 support disks of the same radius (unless
    given). Every disk touches its neighbours (up to 6 contacts: hyperstatic
    even without friction). ``jitter`` shrinks radii at random by up to that
    fraction (removes exact touching, for MD-like settling).

    Returns:
        (x (N, 2), radii (N,), supports (rows + 1, 2)) [m].
    """
    rs = radius if support_radius is None else support_radius
    rng = np.random.default_rng(seed)
    d = 2.0 * radius
    sup = np.array([[k * (radius + rs), 0.0] for k in range(rows + 1)])
    # the first row: centres above the hollows at height sqrt((r + rs)^2 - ((r + rs)/2)^2)
    y0 = math.sqrt((radius + rs) ** 2 - (0.5 * (radius + rs)) ** 2)
    xs, ys = [], []
    for k in range(rows):
        for q in range(rows - k):
            xs.append(0.5 * (radius + rs) + q * d + k * radius)
            ys.append(y0 + k * d * math.sqrt(3.0) / 2.0)
    x = np.column_stack([xs, ys])
    rad = np.full(len(x), radius) * (1.0 - jitter * rng.uniform(0.0, 1.0, len(x)))
    return x, rad, sup


def _resting_system(x, rad, supports, support_radius, density, mu, gravity, dt, sweep_order, tol,
                    iter_max, theta=0.5):
    L = 1000.0 * float(np.ptp(np.vstack([x, supports])[:, 0]) + 10 * np.max(rad))
    shift = np.array([0.5 * L, 0.0])
    p = Params(dt=dt, dver=0.2 * float(np.min(rad)), length=L, mu_gg=mu, mu_gw=mu,
               gravity=(0.0, -gravity), tol=tol, iter_max=iter_max, series_every=10 ** 9,
               sweep_order=sweep_order, theta=theta)
    return make_system(np.asarray(x) + shift, rad, density, p,
                       wall_centres=np.asarray(supports) + shift, wall_radius=support_radius,
                       wall_id=np.zeros(len(supports), np.int64))


def resting_contacts(s, n_grains: int, weight: float, sweeps: int = 0) -> RestingResult:
    """The :class:`RestingResult` of a System's last step."""
    c = s.contacts(active_only=True)
    nn = np.column_stack([c["branch"][:, 0], c["branch"][:, 1]])
    nn = nn / np.linalg.norm(nn, axis=1)[:, None]
    t = np.column_stack([-nn[:, 1], nn[:, 0]])
    f = c["force"]
    on_sup = c["j"] >= n_grains
    return RestingResult(i=c["i"], j=c["j"], force=f, normal=np.sum(f * nn, axis=1),
                         tangential=np.sum(f * t, axis=1), n=nn, weight=weight,
                         support_force=f[on_sup].sum(axis=0), max_speed=float(np.abs(s.v).max()),
                         sweeps=sweeps, n_grains=n_grains)


def _solve_at_rest(s, n_grains, weight, warm_start, rng, steps):
    """Steps from rest; before the last one the warm start is replaced."""
    from .solver import solver_step_columns
    if steps > 1:
        advance(s, steps - 1)
    else:  # build the list: one step with zero warm start, then restore the rest state
        x0, v0, w0 = s.x.copy(), s.v.copy(), s.w.copy()
        advance(s, 1)
        s.x[...], s.v[...], s.w[...] = x0, v0, w0
    nc = s.nc
    if warm_start == "zero":
        s.rn[:nc] = 0.0
        s.rt[:nc] = 0.0
    elif warm_start == "random":  # inside the Coulomb cones, normal up to the weight's impulse
        mu = max(s.params.mu_gg, s.params.mu_gw)
        rn = rng.uniform(0.0, weight * s.params.dt, nc)
        s.rn[:nc] = rn
        s.rt[:nc] = rng.uniform(-1.0, 1.0, nc) * mu * rn
    elif warm_start != "keep":
        raise ValueError(f"warm_start: {warm_start!r} (zero | random | keep)")
    res = advance(s, 1)
    sweeps = int(solver_step_columns(res.solver_steps)["sweeps"][-1])
    return resting_contacts(s, n_grains, weight, sweeps)


def disk_on_two_supports(radius: float, support_radius: float, half_angle: float, density: float,
                         mu: float, *, gravity: float = G0, asymmetry: float = 0.0,
                         warm_start: str = "zero", seed: int = 0, sweep_order: int = 0,
                         dt: float = 1e-4, tol: float = 1e-12, steps: int = 1) -> RestingResult:
    """A disk placed touching two fixed support disks, at rest, under gravity.

    One NSCD step from rest (``steps`` > 1: that many; the warm start is set
    before the last): the impulses that keep it at rest. With friction the
    problem is hyperstatic (4 force components, 3 balance equations): any
    self-equilibrated pair of normal pushes and opposite tangential pulls inside
    the Coulomb cones can be added, and the NLGS returns the point of that set its
    start (``warm_start``: "zero", "random" (seeded), "keep") and sweep order
    (``sweep_order``: 0 list order, 1 reversed, 2 alternating) lead it to.

    Returns:
        RestingResult: forces of the two supports on the disk.
    """
    x, sup = two_supports_geometry(radius, support_radius, half_angle, asymmetry)
    s = _resting_system([x], [radius], sup, support_radius, density, mu, gravity, dt,
                        sweep_order, tol, 100000)
    m, _ = disk_mass_inertia(radius, density)
    return _solve_at_rest(s, 1, m * gravity, warm_start, np.random.default_rng(seed), steps)


def pile(rows: int, radius: float, density: float, mu: float, *, gravity: float = G0,
         support_radius: float | None = None, warm_start: str = "zero", seed: int = 0,
         sweep_order: int = 0, dt: float = 1e-4, tol: float = 1e-9, iter_max: int = 20000,
         steps: int = 1) -> RestingResult:
    """The :func:`pile_geometry` pile at rest under gravity (see :func:`disk_on_two_supports`).

    Hexagonal piles are hyperstatic even without friction, and the NLGS converges
    slowly on them (the self-stress directions cost it nothing): ``tol`` 1e-9 is
    reached in a few thousand sweeps for 3 rows."""
    x, rad, sup = pile_geometry(rows, radius, support_radius)
    rs = radius if support_radius is None else support_radius
    s = _resting_system(x, rad, sup, rs, density, mu, gravity, dt, sweep_order, tol, iter_max)
    m = disk_mass(rad, density)
    return _solve_at_rest(s, len(rad), float(m.sum() * gravity), warm_start,
                          np.random.default_rng(seed), steps)


# --------------------------------------------------------------------------- contact-law graphs
def signorini_graph(w_nn: float, q_n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The Signorini law (velocity form) traced by the engine's exact local solve.

    For one frictionless contact with Delassus entry ``w_nn`` [m/kg] and free
    normal velocities ``q_n`` [m/s], the solution ``(u_n, r_n)`` lies on the
    graph ``u_n >= 0, r_n >= 0, u_n r_n = 0`` (the two half-axes).

    Returns:
        (u_n [m/s], r_n [N s/m]), each shaped like q_n.
    """
    q = np.asarray(q_n, float).ravel()
    rn = np.array([local_solve(w_nn, 0.0, 0.0, w_nn, qq, 0.0, 0.0)[0] for qq in q])
    return w_nn * rn + q, rn


def coulomb_graph(w_tt: float, r_n: float, mu: float, q_t: np.ndarray,
                  w_nn: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The Coulomb law traced by the engine's exact local solve at a fixed normal impulse.

    A contact pressed so that its normal impulse is ``r_n`` (free normal
    velocity ``q_n = -w_nn r_n``) is driven with free tangential velocities
    ``q_t``; the solution ``(u_t, r_t)`` lies on the graph ``r_t in [-mu r_n,
    mu r_n]`` at ``u_t = 0`` (stick), ``r_t = -mu r_n sign(u_t)`` otherwise.

    Returns:
        (u_t [m/s], r_t [N s/m]), each shaped like q_t.
    """
    wnn = w_tt if w_nn is None else w_nn
    q = np.asarray(q_t, float).ravel()
    out = [local_solve(wnn, 0.0, 0.0, w_tt, -wnn * r_n, qq, mu) for qq in q]
    rt = np.array([o[1] for o in out])
    return w_tt * rt + q, rt
