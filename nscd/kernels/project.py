"""Position-level post-stabilisation of a Moreau--Jean step (``nscd.stabilisation``).

After the velocity solve and the position update of a step, the overlaps the
frozen mid-step geometry let through (the drift of a velocity-level Signorini
law: an unconverged solve, normals that turn within the step, a contact that
closed with an approach speed) are removed by a projection of the positions,
as in the post-stabilisation of Cline & Pai (2003) and the projection of
Anitescu & Hart (2004): find normal "position impulses" p_c >= 0 with

    g_c + sum_b G_cb p_b >= 0,   p_c >= 0,   p_c (g_c + sum_b G_cb p_b) = 0,

G = H_n^T M^-1 H_n the normal part of the Delassus operator at the configuration
projected, and move every body by M^-1 H_n p (grains and the top wall in y; the
bottom wall and every imposed component do not move). Normal only, no
friction, no rotation (a normal through a disk's centre exerts no torque), and
**the velocities are not touched**: the step's impulses, the contact law they
obey, the stress (impulse / dt with the mid-step branch vectors) and the
kinetic-energy balance of the step are those of the velocity solve.

What it changes: the positions. Moving a body against an external force
(the load on the top wall, gravity) changes the potential of that force
without any work being paid for; the projection's work against the external
forces, ``W_proj = -sum F_ext . dx`` (> 0: energy put into the load's
potential, which the load gives back to the grains as ordinary work
afterwards), is added to FS_W_PROJ [J/m], so the energy it injects is on the
record beside the balance (KE change = W_ext + W_drive - D), which it leaves
exact.

Which configuration is projected (``IP_STABILISE``):

* ``STAB_END`` (1): x(t+dt), the end of the step (Cline & Pai).
* ``STAB_MID`` (2): the next step's mid-step configuration, which is known
  at the end of the step, ``x(t+dt) + (1 - theta) dt v(t+dt)`` (the walls
  alike): the configuration at which the next step evaluates its gaps and its
  contact law. The correction dx is applied to x(t+dt), so the next step's
  x_h is the projected configuration. A pair approaching at u_n < 0 whose end
  gap is below (1 - theta) dt |u_n| is pushed apart by up to that much
  (theta = 1 makes the two modes one).

Solve: projected Gauss--Seidel on the candidates with a linearised gap below
the largest overlap (the others join when the verification pass finds their
linearised gap negative), gaps linearised about the configuration projected,
exact per contact (``p <- max(0, p - (g_lin + slop) / G_cc)``): overlaps
beyond ``PROJ_SLOP_D`` (of the smallest grain diameter) are brought back to
it, until every contact with p > 0 is within ``PROJ_TOL_D`` of that target
and no other overlaps beyond it by more, or ``PROJ_SWEEPS_MAX`` sweeps. The
remaining (nonlinear) error is second order in the correction.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .detection import min_image
from .layout import (A_PROJ_MAX, A_PROJ_SWEEPS, FS_W_PROJ, IP_STABILISE, P_DT, P_GX, P_GY, P_L,
                     P_THETA, P_TOP_FY, P_TOP_INV_MASS)

#: the stabilisation modes (IP_STABILISE)
STAB_NONE, STAB_END, STAB_MID = 0, 1, 2
#: the overlap the projection leaves, and corrects down to [smallest grain diameter]:
#: a contact that carries load stays closed (g < 0, the closed contact's law
#: u_n >= 0) instead of opening by the solve's round-off to a gap g > 0, whose
#: gap-aware shift g / (theta dt) would let it approach at that speed (seen: a
#: loaded crystal at rest gaining 4e-3 m/s with a target of g = 0)
PROJ_SLOP_D = 1e-3
#: convergence of the projection: |g_lin + slop| of every contact with p > 0, and
#: the overlap beyond the slop of every other, below this [smallest grain diameter]
PROJ_TOL_D = 2.5e-4
#: most projected Gauss-Seidel sweeps per verification round
PROJ_SWEEPS_MAX = 200


@njit(cache=True)
def project_positions(g, wl, cl, nc, P, IP, FS, ACC):
    """The projection of the positions after a step (module docstring); the
    configuration of IP[IP_STABILISE] (STAB_END or STAB_MID). Moves g.x (x
    wrapped into [0, L)) and the top wall's y shift wl.shift[1, 1]; adds the
    projection's work against the external forces to FS[FS_W_PROJ] and its
    sweeps and largest displacement to ACC.

    Returns:
        int: projected Gauss-Seidel sweeps done.
    """
    x, v, rad, inv_m = g.x, g.v, g.rad, g.inv_m
    wref, wrad, wwall, wshift, wvel = wl.ref, wl.rad, wl.wall, wl.shift, wl.vel
    ci, cj = cl.ci, cl.cj
    n = x.shape[0]
    mode = IP[IP_STABILISE]
    dt = P[P_DT]
    L = P[P_L]
    top_inv = P[P_TOP_INV_MASS]
    a = (1.0 - P[P_THETA]) * dt if mode == STAB_MID else 0.0
    # the configuration projected
    xp = np.empty((n, 2))
    rmin = math.inf
    for i in range(n):
        xp[i, 0] = x[i, 0] + a * v[i, 0]
        xp[i, 1] = x[i, 1] + a * v[i, 1]
        if rad[i] < rmin:
            rmin = rad[i]
    tol = PROJ_TOL_D * 2.0 * rmin
    slop = PROJ_SLOP_D * 2.0 * rmin
    s00 = wshift[0, 0] + a * wvel[0, 0]
    s01 = wshift[0, 1] + a * wvel[0, 1]
    s10 = wshift[1, 0] + a * wvel[1, 0]
    s11 = wshift[1, 1] + a * wvel[1, 1]
    m = max(nc, 1)
    g0 = np.empty(m)
    cnx = np.empty(m)
    cny = np.empty(m)
    ginv = np.empty(m)
    top = np.zeros(m, np.bool_)
    pn = np.zeros(m)
    inset = np.zeros(m, np.bool_)
    ovmax = 0.0
    for c in range(nc):
        i = ci[c]
        j = cj[c]
        if j < n:
            dx = xp[i, 0] - xp[j, 0]
            dy = xp[i, 1] - xp[j, 1]
            rj = rad[j]
            gnn = inv_m[i] + inv_m[j]
        else:
            k = j - n
            if wwall[k] == 0:
                dx = xp[i, 0] - (wref[k, 0] + s00)
                dy = xp[i, 1] - (wref[k, 1] + s01)
            else:
                dx = xp[i, 0] - (wref[k, 0] + s10)
                dy = xp[i, 1] - (wref[k, 1] + s11)
                top[c] = True
            rj = wrad[k]
            gnn = inv_m[i]
        dx = min_image(dx, L)
        dist = math.sqrt(dx * dx + dy * dy)
        nx = dx / dist
        ny = dy / dist
        if top[c]:
            gnn += top_inv * ny * ny
        cnx[c] = nx
        cny[c] = ny
        g0[c] = dist - rad[i] - rj
        ginv[c] = 1.0 / gnn if gnn > 0.0 else 0.0
        if -g0[c] > ovmax:
            ovmax = -g0[c]
    if ovmax <= slop + tol:
        return 0
    # the candidates swept: a linearised gap below the largest overlap
    idx = np.empty(m, np.int64)
    ns = 0
    for c in range(nc):
        if g0[c] < ovmax and ginv[c] > 0.0:
            idx[ns] = c
            ns += 1
            inset[c] = True
    ddx = np.zeros((n, 2))
    dwy = 0.0
    sweeps = 0
    while True:
        for k_ in range(PROJ_SWEEPS_MAX):
            viol = 0.0
            for a_ in range(ns):
                c = idx[a_]
                i = ci[c]
                j = cj[c]
                nx = cnx[c]
                ny = cny[c]
                ex = ddx[i, 0]
                ey = ddx[i, 1]
                if j < n:
                    ex -= ddx[j, 0]
                    ey -= ddx[j, 1]
                elif top[c]:
                    ey -= dwy
                gl = g0[c] + nx * ex + ny * ey + slop   # the target: g = -slop
                if -gl > viol:
                    viol = -gl
                elif pn[c] > 0.0 and gl > viol:
                    viol = gl
                p1 = pn[c] - gl * ginv[c]
                if p1 < 0.0:
                    p1 = 0.0
                dp = p1 - pn[c]
                if dp == 0.0:
                    continue
                pn[c] = p1
                ddx[i, 0] += inv_m[i] * dp * nx
                ddx[i, 1] += inv_m[i] * dp * ny
                if j < n:
                    ddx[j, 0] -= inv_m[j] * dp * nx
                    ddx[j, 1] -= inv_m[j] * dp * ny
                elif top[c]:
                    dwy -= top_inv * dp * ny
            sweeps += 1
            if viol <= tol:
                break
        # verification: candidates left out whose linearised gap is now negative
        new = 0
        for c in range(nc):
            if inset[c] or ginv[c] == 0.0:
                continue
            i = ci[c]
            j = cj[c]
            ex = ddx[i, 0]
            ey = ddx[i, 1]
            if j < n:
                ex -= ddx[j, 0]
                ey -= ddx[j, 1]
            elif top[c]:
                ey -= dwy
            if g0[c] + cnx[c] * ex + cny[c] * ey < -slop - tol:
                idx[ns] = c
                ns += 1
                inset[c] = True
                new += 1
        if new == 0:
            break
    # apply the correction to x(t+dt) and the top wall; the work against F_ext
    gx = P[P_GX]
    gy = P[P_GY]
    wproj = 0.0
    dmax2 = 0.0
    for i in range(n):
        ex = ddx[i, 0]
        ey = ddx[i, 1]
        if ex == 0.0 and ey == 0.0:
            continue
        xi = x[i, 0] + ex
        x[i, 0] = xi - L * math.floor(xi / L)
        if x[i, 0] >= L:
            x[i, 0] = 0.0
        x[i, 1] += ey
        if inv_m[i] > 0.0:
            wproj -= (gx * ex + gy * ey) / inv_m[i]
        s = ex * ex + ey * ey
        if s > dmax2:
            dmax2 = s
    if top_inv > 0.0 and dwy != 0.0:
        wshift[1, 1] += dwy
        wproj -= (P[P_TOP_FY] + gy / top_inv) * dwy
        if dwy * dwy > dmax2:
            dmax2 = dwy * dwy
    FS[FS_W_PROJ] += wproj
    ACC[A_PROJ_SWEEPS] += sweeps
    ACC[A_PROJ_MAX] = max(ACC[A_PROJ_MAX], math.sqrt(dmax2))
    return sweeps
