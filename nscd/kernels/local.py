"""Exact local Coulomb solves of one 2D contact (normal first, then tangential).

Conventions: the contact's local velocity is ``u = u0 + W r`` with ``W`` the
2x2 Delassus block (symmetric positive definite), ``u0`` the velocity with
this contact's own impulse removed (others held fixed) and the normal
component shifted by the activation / restitution term (``u0_n = u_n + s``).
Signorini ``u0_n + (W r)_n >= 0, r_n >= 0`` complementary; Coulomb
``|r_t| <= mu r_n``, stick => ``u_t = 0``, slide => ``r_t = -mu r_n sign(u_t)``.
"""
from __future__ import annotations

from numba import njit


# ---- the two contact operations (one copy each; inlined in numba IR, scalars only) ----

@njit(cache=True, inline="always")
def local_velocity(dvx, dvy, rot, nx, ny):
    """Relative velocity at a contact in its local frame (n, t = (-n_y, n_x)):
    ``u_n = dv . n``, ``u_t = dv . t - rot`` from the bodies' velocity difference
    dv = v_1 - v_2 [m/s] and rot = R_1 w_1 + R_2 w_2 [m/s]. Returns (u_n, u_t).
    Every kernel that reads a contact's velocity (SoA and packed sweeps, the
    verification pass, the residual, restitution) goes through it."""
    return dvx * nx + dvy * ny, -dvx * ny + dvy * nx - rot


@njit(cache=True, inline="always")
def world_impulse(rn, rt, nx, ny):
    """The impulse r_n n + r_t t in the global frame (on body 1; -it on body 2)
    [N s/m]; every kernel that applies an impulse to its bodies (sweeps, warm
    start, extrapolation) or turns one into a force (series) goes through it.
    A body's angular velocity changes by ``-R r_t / I`` (either body)."""
    return rn * nx - rt * ny, rn * ny + rt * nx


@njit(cache=True)
def solve_diagonal(un0, ut0, wnn, wtt, mu):
    """Exact solve of a diagonal block (disk-disk, or a disk on a kinematic wall).

    With W diagonal the problem decouples: a projection on r_n >= 0, then a
    clamp of the sticking impulse on the Coulomb interval.

    Args:
        un0 (float): shifted normal free velocity [m/s].
        ut0 (float): tangential free velocity [m/s].
        wnn (float): W_nn [1/kg * m] (inverse mass per metre: m/kg).
        wtt (float): W_tt [m/kg].
        mu (float): friction coefficient [-].

    Returns:
        tuple[float, float]: (r_n, r_t) [N s/m].
    """
    if un0 >= 0.0:
        return 0.0, 0.0
    rn = -un0 / wnn
    if mu == 0.0:
        return rn, 0.0
    rt = -ut0 / wtt
    lim = mu * rn
    if rt > lim:
        rt = lim
    elif rt < -lim:
        rt = -lim
    return rn, rt


@njit(cache=True)
def solve_block(un0, ut0, wnn, wnt, wtt, mu):
    """Exact solve of a full (non-diagonal) 2x2 block: a disk on the top wall.

    Enumerates the cases of the 2D Coulomb law: open (r = 0) when u0_n >= 0;
    else stick (r = -W^-1 u0, accepted inside the cone); else slide with
    r_t = -sigma mu r_n for sigma = +1 then -1, accepted when the resulting
    u_t has the sign sigma. For SPD W with mu |W_nt| < W_nn (always true for a
    disk on a heavy wall) a consistent branch exists.

    Args:
        un0 (float): shifted normal free velocity [m/s].
        ut0 (float): tangential free velocity [m/s].
        wnn (float): W_nn [m/kg].
        wnt (float): W_nt [m/kg].
        wtt (float): W_tt [m/kg].
        mu (float): friction coefficient [-].

    Returns:
        tuple[float, float]: (r_n, r_t) [N s/m].
    """
    if un0 >= 0.0:
        return 0.0, 0.0
    if mu == 0.0:
        return -un0 / wnn, 0.0
    det = wnn * wtt - wnt * wnt
    rn = (-un0 * wtt + ut0 * wnt) / det
    rt = (-ut0 * wnn + un0 * wnt) / det
    if rn > 0.0 and abs(rt) <= mu * rn:
        return rn, rt
    best_rn = 0.0
    best_rt = 0.0
    found = False
    for k in range(2):
        sg = 1.0 if k == 0 else -1.0
        a = wnn - sg * mu * wnt
        if a <= 0.0:
            continue
        rn = -un0 / a
        rt = -sg * mu * rn
        ut = ut0 + wnt * rn + wtt * rt
        if sg * ut >= 0.0:
            return rn, rt
        if not found:
            best_rn, best_rt, found = rn, rt, True
    if found:  # round-off at the stick/slide boundary: the first admissible branch
        return best_rn, best_rt
    return -un0 / wnn, 0.0


@njit(cache=True)
def project_cone(rn, rt, mu):
    """Euclidean projection of (r_n, r_t) on the 2D Coulomb cone |r_t| <= mu r_n.

    Returns:
        tuple[float, float]: the projected pair.
    """
    a = abs(rt)
    if a <= mu * rn:
        return rn, rt
    if mu * a <= -rn:
        return 0.0, 0.0
    s = (rn + mu * a) / (1.0 + mu * mu)
    if rt >= 0.0:
        return s, mu * s
    return s, -mu * s


@njit(cache=True)
def natural_map_residual2(rn, rt, un, ut, mu, rho):
    """Squared natural-map residual of one contact (De Saxce's modified velocity).

    ``R = r - P_K(r - rho (u_n + mu |u_t|, u_t))``, K the Coulomb cone. Zero
    exactly when (u, r) satisfies Signorini-Coulomb.

    Args:
        rn, rt (float): impulse [N s/m].
        un, ut (float): shifted normal and tangential velocity [m/s].
        mu (float): friction coefficient [-].
        rho (float): scaling [kg/m] (1 / W_nn makes R an impulse).

    Returns:
        float: |R|^2 [(N s/m)^2].
    """
    pn, pt = project_cone(rn - rho * (un + mu * abs(ut)), rt - rho * ut, mu)
    dn = rn - pn
    dtt = rt - pt
    return dn * dn + dtt * dtt


#: floor of the residual's normalisation, relative to |q| over every contact of the
#: problem: |q_F| >= RES_FLOOR |q| (a step whose force-bearing contacts have q ~ 0,
#: e.g. a grain riding the top wall at its speed cap, would divide round-off by round-off)
RES_FLOOR = 1e-6


@njit(cache=True)
def scaled_residual2(rn, rt, un, ut, mu, wnn):
    """Squared natural-map residual of one contact in velocity units, the term of
    the reported residual (engine and FCLIB export alike):
    ``e^2 = W_nn^2 |r - P_K(r - (u_n + mu |u_t|, u_t) / W_nn)|^2``, i.e.
    :func:`natural_map_residual2` with rho = 1 / W_nn, times W_nn^2 (the cone
    projection is positively homogeneous, so e = |W_nn r - P_K(W_nn r - u~)|):
    independent of the unit of mass. A block with W_nn <= 0 (degenerate) uses
    rho = 1.

    Args:
        rn, rt (float): impulse [N s/m].
        un, ut (float): shifted normal and tangential velocity [m/s].
        mu (float): friction coefficient [-].
        wnn (float): the contact's W_nn [m/kg].

    Returns:
        float: e^2 [(m/s)^2].
    """
    if wnn > 0.0:
        return wnn * wnn * natural_map_residual2(rn, rt, un, ut, mu, 1.0 / wnn)
    return natural_map_residual2(rn, rt, un, ut, mu, 1.0)


@njit(cache=True)
def force_bearing(qn, rn):
    """Whether a contact enters the residual's normalisation |q_F|: it carries
    force (r_n > 0) or can carry it (its shifted free normal velocity q_n < 0
    would violate Signorini without an impulse). Open candidates iterated only
    because they might close (their q_n includes the shift g / (theta dt) > 0)
    do not.

    Args:
        qn (float): shifted free normal velocity [m/s].
        rn (float): normal impulse [N s/m].

    Returns:
        bool
    """
    return qn < 0.0 or rn > 0.0


@njit(cache=True, inline="always")
def contact_law(un, ut, r0n, r0t, shift, wnn, wnt, wtt, inn, itt, mu, relax):
    """The NLGS update of one contact: exact local solve with its diagonal block,
    then the over-relaxation; shared by every sweep kernel (inlined in numba IR,
    so no call per contact).

    ``u0 = u + s - W r_old`` (this contact's impulse removed, the normal shifted);
    a diagonal block (W_nt = 0) is a projection and a clamp, written without
    data-dependent branches on the open / closed state; a top-wall block goes
    to :func:`solve_block`. With ``relax != 1`` the result is
    ``P(r_old + relax (r_exact - r_old))``: r_n clipped at 0, r_t clamped on
    [-mu r_n, mu r_n] (projected SOR).

    Args:
        un, ut (float): current local velocity, unshifted [m/s].
        r0n, r0t (float): the contact's current impulse [N s/m].
        shift (float): activation / restitution shift of u_n [m/s].
        wnn, wnt, wtt (float): Delassus block [m/kg].
        inn, itt (float): 1 / W_nn, 1 / W_tt [kg/m].
        mu (float): friction coefficient [-].
        relax (float): over-relaxation factor [-].

    Returns:
        tuple[float, float]: the new (r_n, r_t) [N s/m].
    """
    un0 = un + shift - (wnn * r0n + wnt * r0t)
    if mu == 0.0:
        r1t = 0.0
        r1n = -un0 * inn if un0 < 0.0 else 0.0
    elif wnt == 0.0:
        ut0 = ut - wtt * r0t
        r1n = -un0 * inn
        r1t = -ut0 * itt
        lim = mu * r1n
        r1t = lim if r1t > lim else r1t
        r1t = -lim if r1t < -lim else r1t
        if un0 >= 0.0:
            r1n = 0.0
            r1t = 0.0
    else:
        ut0 = ut - (wnt * r0n + wtt * r0t)
        r1n, r1t = solve_block(un0, ut0, wnn, wnt, wtt, mu)
    if relax != 1.0:
        r1n = r0n + relax * (r1n - r0n)
        r1n = 0.0 if r1n < 0.0 else r1n
        r1t = r0t + relax * (r1t - r0t)
        lim = mu * r1n
        r1t = lim if r1t > lim else r1t
        r1t = -lim if r1t < -lim else r1t
    return r1n, r1t
