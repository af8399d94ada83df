"""One Moreau--Jean theta step with NLGS, and a driver advancing many steps.

The state comes grouped (nscd/kernels/state.py: Grains, Walls, ContactList,
Geometry, Control, Records, Window, named tuples of arrays); the step is split
into the stages of docs/spec/method.md §3, one kernel each: detection / list update
(:func:`update_list`), the local problem at the mid-step configuration
(:func:`prepare_contacts`: frames, Delassus blocks, activation), prediction
(:func:`free_velocities`), the iterated / skipped sets, free local velocities
and warm start, the NLGS solve with its verification pass
(:func:`nlgs_solve`), the step's record (:func:`step_statistics`) and
integration (:func:`integrate_positions`); :func:`theta_step` runs them and
:func:`advance` loops over steps (:func:`record_step`, :func:`check_failures`,
series, stage end).

Frames and conventions (docs/spec/method.md §3): a contact alpha joins grain i (body 1)
and body j (a grain or a wall disk, body 2); n = (x_i - x_j) / |x_i - x_j|
(minimum image), t = (-n_y, n_x); the impulse r = r_n n + r_t t acts on i and
-r on j. Relative velocity at the contact point:
``u = v_i - v_j - (R_i w_i + R_j w_j) t`` (for a wall disk: v_j = wall
velocity, no rotation). A disk's angular velocity changes by
``-R r_t / I`` for either body.

Walls: wall 0 (bottom) is kinematic; wall 1 (top) has its x velocity imposed
and a y velocity that is an unknown of the solve, with inverse mass
``P_TOP_INV_MASS`` (0 makes it kinematic) and external force ``P_TOP_FY``.
Its blocks are not diagonal: W_nt = n_y t_y / M_w.

Activation (``IP_ACTIVATION``):

* gap-aware (0, default): a candidate whose gap at the mid-step configuration
  g_h is <= 0 obeys ``u_n + e min(u_n^-, 0) >= 0``; one with g_h > 0 obeys
  ``u_n >= -g_h / (theta dt)`` (it may close during the step, never
  penetrate at the end of it). Candidates that cannot close this step (g_h
  above theta dt times a bound on the approach speed) are not iterated; a
  verification pass after the sweeps adds any that would violate the law
  and sweeps again (as many rounds as it takes: a round that adds nothing
  ends the step), so the bound affects cost only, never the result's law.
  With e > 0 a contact that closes inside a step loses the restitution of
  that impact (the approach is absorbed when the gap closes): use the closed
  rule for elastic collisions.
* closed (1, the source's rule): only candidates with g_h <= 0 enter, with
  ``u_n + e min(u_n^-, 0) >= 0``; u_n^- is the normal relative velocity of
  the start of the step in the mid-step frame (Newton restitution).

Convergence: after sweep k the criterion is
``crit = sqrt(sum |r^k - r^(k-1)|^2 / sum |r^k|^2)`` over the iterated
contacts (0 when both sums vanish); the step has converged when
``k >= iter_min`` and ``crit <= tol``; at ``k = iter_max`` it stops
unconverged.

Sweeps: the serial sweep (list order) or the threaded block sweep
(``IP_PARALLEL`` x-slabs of :func:`partition_contacts`, one per thread, swept
concurrently, then the contacts spanning two slabs and the top-wall contacts
serially; one fork/join per sweep); either may over-relax the update by
``P_RELAX`` (projected SOR, 1 = plain Gauss--Seidel; the exact local solve and
the criterion are unchanged). :func:`nlgs_solve` runs them on packed copies
(kernels/sweep.py: the iterated contacts gathered once per round into rows in
sweep order, one row per body, walls included):
:func:`nscd.kernels.sweep.sweep_serial` and
:func:`nscd.kernels.sweep.sweep_packed_blocks`, bitwise the results of the
structure-of-arrays reference sweeps of :mod:`nscd.kernels.reference`
(tests/unit/test_nscd_sweep.py).

Residual (a Coulomb-complementarity measure comparable across solvers; the
one definition of :func:`nscd.local_problem.residual`, which the FCLIB export
uses): ``res = sqrt(sum_a e_a^2) / |q_F|`` with
``e_a = W_nn,a |r_a - P_K(r_a - (u_n + mu |u_t|, u_t) / W_nn,a)|``
(:func:`nscd.kernels.local.scaled_residual2`, velocity units) summed over the
iterated contacts, u the shifted end-of-step local velocity, q the shifted
free local velocity (u before any impulse), and |q_F| the norm of q over the
contacts that carry or can carry force, ``q_n < 0 or r_n > 0``
(:func:`nscd.kernels.local.force_bearing`): the open candidates' activation
shifts g / (theta dt), most of |q|^2 over all candidates, stay out of it;
|q_F| is floored at RES_FLOOR |q| (1e-6; a step whose force-bearing contacts
have q ~ 0, a grain riding the top wall at its speed cap, would otherwise
divide round-off by round-off). Dimensionless and independent of the unit system.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .detection import build_list, min_image, transfer_impulses
from .layout import (
    A_ACTIVE, A_CAND, A_CAP, A_CRIT, A_ITER, A_OV_COUNT, A_OV_MAX, A_OV_SUM, A_RES, A_RES_MAX,
    A_STEPS, A_SWEEPS, A_SWEEPS_MAX, A_UPDATES, ACT_CLOSED, FS_STAGE_TIME, FS_STRAIN, FS_TIME,
    IP_ACTIVATION, IP_ITER_MAX, IP_ITER_MIN, IP_N_VER, IP_REBUILD, IP_SERIES_EVERY,
    IP_SETTLE_STEPS, IP_STAGE, IP_SWEEP_ORDER, IP_PARALLEL, P_RELAX, IS_NC, IS_NEED_BUILD, IS_REBUILDS, IS_SETTLE, IS_SINCE,
    IS_STAGE_STEPS, IS_STEP, P_DT, P_DVER, P_E, P_GX, P_GY, P_H_REF, P_L,
    P_MAX_TIME, P_MU_GG, P_MU_GW, P_OVERLAP_LIMIT, P_SETTLE_SCALE, P_SETTLE_TOL, P_STRAIN_FACTOR,
    P_STRAIN_STOP, P_THETA, P_TOL, P_TOP_FY, P_TOP_INV_MASS, P_VCAP, P_VEL_LIMIT, P_VWALL,
    RC_GROW, RC_NAN, RC_NEIGHBOURS, RC_NSTEPS, RC_OVERLAP, RC_RUNAWAY, RC_SETTLED, RC_STOP,
    S_H, S_KE, S_STAGE, S_STRAIN, S_SXX, S_SXY, S_SYY, S_TIME, S_TOP_VY, S_TOP_Y, S_WFB_X,
    S_WFB_Y, S_WFT_X, S_WFT_Y, ST_ADDED, ST_CONVERGED, ST_CRIT, ST_NACTIVE, ST_NITER,
    ST_OV_COUNT, ST_OV_MAX, ST_OV_SUM, ST_QNORM, ST_RES, ST_SWEEPS, STAGE_COMPRESSION,
    STAGE_SHEAR,
)
from .local import RES_FLOOR, force_bearing, local_velocity, scaled_residual2, world_impulse
from .sweep import (NB, NCF, pack_bodies, pack_contacts, sweep_packed_blocks, sweep_serial,
                    unpack_bodies, unpack_impulses)
# advance: super-lists of the fixed-interval mode, the per-step solver record
from .accel import aitken_gain, extrapolate, extrapolate_blocks
from .sweep import sweep_blocks_record, sweep_serial_record
from .detection import filter_list
from .layout import A_EXTRAP, IP_EXTRAP_EVERY, IP_PAR_MIN, IP_WARM_START, SS_EXTRAP, ST_EXTRAP
from .layout import P_TRACK_FROM, RC_GROW_WINDOW
# NLGS acceleration (Anderson, Nesterov) and the contact order of the sweeps (issue 24 item 2)
from .accel import accel_after_sweep, accel_reset
from .layout import IP_ACCEL, IP_ACCEL_EVERY, IP_ACCEL_MEM, IP_CONTACT_ORDER
from .sweep import order_contacts
from .layout import FS_DISS, FS_W_DRIVE, FS_W_EXT, S_DISS, S_KE_TOT, S_W_DRIVE, S_W_EXT
from .layout import (
    IP_N_SUPER, IS_NEED_SUPER, IS_NS, IS_SINCE_SUPER, IS_SUPER_BUILDS, P_DSUPER, RC_GROW_SUPER,
    SS_ADDED, SS_CAND, SS_CONVERGED, SS_CRIT, SS_NACTIVE, SS_NITER, SS_OV_MAX, SS_RES, SS_STEP,
    SS_SWEEPS, SS_TIME,
)
# position-level post-stabilisation after the step (nscd.stabilisation, issue 24 item 1)
from .layout import IP_STABILISE
from .project import project_positions

# contact types (ctype)
T_GRAIN, T_BOTTOM, T_TOP = 0, 1, 2
# contact flags (cflag)
F_EXCLUDED, F_SKIPPED, F_ITERATED = 0, 1, 2


@njit(cache=True)
def relative_velocity(c, ci, cj, ctype, cnx, cny, rad, v, w, wvel):
    """(u_n, u_t) of contact c from the current body velocities [m/s] (unshifted)."""
    i = ci[c]
    nx = cnx[c]
    ny = cny[c]
    typ = ctype[c]
    if typ == T_GRAIN:
        j = cj[c]
        dvx = v[i, 0] - v[j, 0]
        dvy = v[i, 1] - v[j, 1]
        rot = rad[i] * w[i] + rad[j] * w[j]
    else:
        k = typ - 1
        dvx = v[i, 0] - wvel[k, 0]
        dvy = v[i, 1] - wvel[k, 1]
        rot = rad[i] * w[i]
    return local_velocity(dvx, dvy, rot, nx, ny)


@njit(cache=True)
def local_velocities(idx, m, ci, cj, ctype, cnx, cny, rad, v, w, wvel, un_out, ut_out):
    """(u_n, u_t) of the contacts idx[:m] from the current body velocities [m/s]
    (unshifted), into un_out[:m], ut_out[:m] (one call per step, not per contact;
    the call to relative_velocity measured as fast as the loop written out)."""
    for a in range(m):
        un_out[a], ut_out[a] = relative_velocity(idx[a], ci, cj, ctype, cnx, cny, rad, v, w, wvel)


@njit(cache=True)
def apply_impulses(idx, m, rn, rt, ci, cj, ctype, cnx, cny, rad, inv_m, inv_I, v, w, wvel,
                   top_inv_m):
    """Add M^-1 H_c (r_n, r_t) to the bodies of each contact idx[:m] (warm start)."""
    for a in range(m):
        c = idx[a]
        drn = rn[c]
        drt = rt[c]
        if drn == 0.0 and drt == 0.0:
            continue
        i = ci[c]
        px, py = world_impulse(drn, drt, cnx[c], cny[c])
        v[i, 0] += inv_m[i] * px
        v[i, 1] += inv_m[i] * py
        w[i] -= rad[i] * drt * inv_I[i]
        typ = ctype[c]
        if typ == T_GRAIN:
            j = cj[c]
            v[j, 0] -= inv_m[j] * px
            v[j, 1] -= inv_m[j] * py
            w[j] -= rad[j] * drt * inv_I[j]
        elif typ == T_TOP:
            wvel[1, 1] -= top_inv_m * py


# One copy of each contact operation: the relative velocity (local.local_velocity),
# the impulse in the global frame (local.world_impulse) and the local solve with the
# over-relaxation (local.contact_law) are scalar functions inlined in numba IR and
# shared by every kernel. What stays written out per kernel is the gather of the two
# bodies' velocities and the scatter of the velocity change, because the layouts
# differ (structure of arrays here and in apply_impulses, packed rows in
# kernels/sweep.py and kernels/accel.py) and because a helper taking the arrays costs
# reference counting per call (measured 5-25x slower per update; an inline='always'
# function with array arguments measured 2x slower, 12/2026). The structure-of-arrays
# reference sweeps (tests, benchmark) are in kernels/reference.py; the engine sweeps
# on packed rows (kernels/sweep.py), bitwise equal to them.
@njit(cache=True)
def partition_contacts(order, niter, ci, cj, ctype, xh, L, nparts, porder, poff, sorder):
    """Split the iterated contacts into ``nparts`` x-slabs of the period for the
    threaded sweep: a contact whose grain(s) lie in slab t (grain x at the
    mid-step configuration, wrapped into [0, L)) goes to part t; contacts
    spanning two slabs and every top-wall contact (they all share the wall's y
    velocity) go to the serial list ``sorder``. Parts share no grain, so they
    can be swept concurrently, each in list order. One fork/join per sweep
    instead of one per colour (the colouring's cost under a loaded machine).

    Fills porder (contacts grouped by part, list order within a part) and poff
    (part t is porder[poff[t]:poff[t+1]]).

    Returns:
        int: length of the serial list.
    """
    part = np.empty(niter, np.int64)
    ns = 0
    for t in range(nparts + 1):
        poff[t] = 0
    for a in range(niter):
        c = order[a]
        typ = ctype[c]
        if typ == T_TOP:
            part[a] = -1
            sorder[ns] = c
            ns += 1
            continue
        xi = xh[ci[c], 0]
        ti = int((xi - L * math.floor(xi / L)) * nparts / L)
        if ti >= nparts:
            ti = nparts - 1
        if typ == T_GRAIN:
            xj = xh[cj[c], 0]
            tj = int((xj - L * math.floor(xj / L)) * nparts / L)
            if tj >= nparts:
                tj = nparts - 1
            if tj != ti:
                part[a] = -1
                sorder[ns] = c
                ns += 1
                continue
        part[a] = ti
        poff[ti + 1] += 1
    for t in range(nparts):
        poff[t + 1] += poff[t]
    fill = poff[:nparts].copy()
    for a in range(niter):
        t = part[a]
        if t >= 0:
            porder[fill[t]] = order[a]
            fill[t] += 1
    return ns




# --------------------------------------------------------------------------
# the stages of one step (docs/spec/method.md §3), each a kernel on the grouped state
# (nscd/kernels/state.py); theta_step runs them in order
# --------------------------------------------------------------------------

@njit(cache=True)
def prepare_contacts(g, wl, cl, geo, nc, P, IP):
    """Local problem of the step: mid-step geometry, Delassus blocks and
    activation of every candidate (the stage after the list update).

    Must run before the external forces update v (restitution uses v(t)).
    Fills geo.xh (mid-step grain centres) and the per-contact arrays; the impulses
    of candidates that are not iterated are set to zero.
    """
    x, v, w, rad, inv_m, inv_I = g.x, g.v, g.w, g.rad, g.inv_m, g.inv_I
    wref, wrad, wwall, wshift, wvel = wl.ref, wl.rad, wl.wall, wl.shift, wl.vel
    ci, cj, rn, rt = cl.ci, cl.cj, cl.rn, cl.rt
    xh, cnx, cny, cdist, cgap = geo.xh, geo.nx, geo.ny, geo.dist, geo.gap
    cwnn, cwnt, cwtt, cinn, citt = geo.wnn, geo.wnt, geo.wtt, geo.inn, geo.itt
    cshift, cmu, ctype, cflag = geo.shift, geo.mu, geo.type, geo.flag
    n = x.shape[0]
    dt = P[P_DT]
    th = P[P_THETA]
    L = P[P_L]
    e = P[P_E]
    top_inv = P[P_TOP_INV_MASS]
    a = (1.0 - th) * dt
    vmax = 0.0
    for i in range(n):
        xh[i, 0] = x[i, 0] + a * v[i, 0]
        xh[i, 1] = x[i, 1] + a * v[i, 1]
        s = v[i, 0] * v[i, 0] + v[i, 1] * v[i, 1]
        if s > vmax:
            vmax = s
    vmax = math.sqrt(vmax)
    vw = 0.0
    for k in range(2):
        vw = max(vw, math.sqrt(wvel[k, 0] ** 2 + wvel[k, 1] ** 2))
    gmag = math.sqrt(P[P_GX] ** 2 + P[P_GY] ** 2)
    # bound on the relative approach speed within the step (x2 safety; verified after)
    vbound = 2.0 * (2.0 * vmax + vw + 2.0 * gmag * dt + abs(P[P_TOP_FY]) * top_inv * dt) + 1e-300
    reach = th * dt * vbound
    closed_rule = IP[IP_ACTIVATION] == ACT_CLOSED
    sh00 = wshift[0, 0] + a * wvel[0, 0]
    sh01 = wshift[0, 1] + a * wvel[0, 1]
    sh10 = wshift[1, 0] + a * wvel[1, 0]
    sh11 = wshift[1, 1] + a * wvel[1, 1]
    for c in range(nc):
        i = ci[c]
        j = cj[c]
        ri = rad[i]
        if j < n:
            dx = xh[i, 0] - xh[j, 0]
            dy = xh[i, 1] - xh[j, 1]
            rj = rad[j]
            typ = T_GRAIN
        else:
            k = j - n
            if wwall[k] == 0:
                dx = xh[i, 0] - (wref[k, 0] + sh00)
                dy = xh[i, 1] - (wref[k, 1] + sh01)
                typ = T_BOTTOM
            else:
                dx = xh[i, 0] - (wref[k, 0] + sh10)
                dy = xh[i, 1] - (wref[k, 1] + sh11)
                typ = T_TOP
            rj = wrad[k]
        dx = min_image(dx, L)
        dist = math.sqrt(dx * dx + dy * dy)
        nx = dx / dist
        ny = dy / dist
        gap = dist - ri - rj
        cnx[c] = nx
        cny[c] = ny
        cdist[c] = dist
        cgap[c] = gap
        ctype[c] = typ
        wnn = inv_m[i]
        wtt = inv_m[i] + ri * ri * inv_I[i]
        wnt = 0.0
        if typ == T_GRAIN:
            cmu[c] = P[P_MU_GG]
            wnn += inv_m[j]
            wtt += inv_m[j] + rj * rj * inv_I[j]
        else:
            cmu[c] = P[P_MU_GW]
            if typ == T_TOP and top_inv > 0.0:
                # t_y = n_x
                wnn += top_inv * ny * ny
                wnt = top_inv * ny * nx
                wtt += top_inv * nx * nx
        cwnn[c] = wnn
        cwnt[c] = wnt
        cwtt[c] = wtt
        cinn[c] = 1.0 / wnn
        citt[c] = 1.0 / wtt
        if gap > 0.0:
            if closed_rule:
                cflag[c] = F_EXCLUDED
            elif gap <= reach:
                cflag[c] = F_ITERATED
            else:
                cflag[c] = F_SKIPPED
            cshift[c] = gap / (th * dt)
        else:
            cflag[c] = F_ITERATED
            s = 0.0
            if e > 0.0:
                um, _ = relative_velocity(c, ci, cj, ctype, cnx, cny, rad, v, w, wvel)
                if um < 0.0:
                    s = e * um
            cshift[c] = s
        if cflag[c] != F_ITERATED:
            rn[c] = 0.0
            rt[c] = 0.0




@njit(cache=True)
def free_velocities(g, wl, P):
    """Prediction of the velocities: v_free = v + dt M^-1 F_ext (gravity; the top
    wall's load, its downward free speed capped at P_VCAP). Returns the walls'
    mid-step shifts sh (2, 2) [m] (from the velocities of the start of the step)."""
    v, wshift, wvel = g.v, wl.shift, wl.vel
    n = v.shape[0]
    dt = P[P_DT]
    th = P[P_THETA]
    top_inv = P[P_TOP_INV_MASS]
    a = (1.0 - th) * dt
    sh = np.empty((2, 2))
    for k in range(2):
        sh[k, 0] = wshift[k, 0] + a * wvel[k, 0]
        sh[k, 1] = wshift[k, 1] + a * wvel[k, 1]
    gx = P[P_GX]
    gy = P[P_GY]
    if gx != 0.0 or gy != 0.0:
        for i in range(n):
            v[i, 0] += dt * gx
            v[i, 1] += dt * gy
    if top_inv > 0.0:
        wvel[1, 1] += dt * (gy + P[P_TOP_FY] * top_inv)
        if wvel[1, 1] < -P[P_VCAP]:
            wvel[1, 1] = -P[P_VCAP]
    return sh


@njit(cache=True)
def split_candidates(cflag, nc, order, skip):
    """The iterated candidates into order[:niter], the skipped gap-rule ones into
    skip[:nskip], in list order. Returns (niter, nskip)."""
    niter = 0
    nskip = 0
    for c in range(nc):
        if cflag[c] == F_ITERATED:
            order[niter] = c
            niter += 1
        elif cflag[c] == F_SKIPPED:
            skip[nskip] = c
            nskip += 1
    return niter, nskip


@njit(cache=True)
def free_local_velocities(g, wl, cl, geo, idx, m, ubn, ubt, qn, qt):
    """q = the local velocity before any impulse, normal shifted, of the contacts
    idx[:m], into qn[c], qt[c] (the residual's normalisation) [m/s]."""
    cshift = geo.shift
    local_velocities(idx, m, cl.ci, cl.cj, geo.type, geo.nx, geo.ny, g.rad, g.v, g.w, wl.vel,
                     ubn, ubt)
    for a_ in range(m):
        c = idx[a_]
        qn[c] = ubn[a_] + cshift[c]
        qt[c] = ubt[a_]


@njit(cache=True)
def warm_start(g, wl, cl, geo, nc, niter, P, IP):
    """The iterated contacts' impulses from the last step applied to the bodies
    (or every impulse set to zero, IP_WARM_START = 0: a cold start)."""
    rn, rt = cl.rn, cl.rt
    if IP[IP_WARM_START] == 0:  # cold start: every impulse from zero
        for c in range(nc):
            rn[c] = 0.0
            rt[c] = 0.0
    apply_impulses(geo.order, niter, rn, rt, cl.ci, cl.cj, geo.type, geo.nx, geo.ny, g.rad,
                   g.inv_m, g.inv_I, g.v, g.w, wl.vel, P[P_TOP_INV_MASS])


@njit(cache=True)
def nlgs_solve(g, wl, cl, geo, nc, niter, skip, nskip, vf, wf, wvf, ubn, ubt, P, IP):
    """NLGS with the verification pass: rounds of sweeps (serial or threaded block
    sweep on packed copies, Aitken extrapolation every IP_EXTRAP_EVERY sweeps)
    until the criterion holds or IP_ITER_MAX; after each round the skipped gap-rule
    candidates that would violate their law join the iterated ones (geo.order)
    and the next round sweeps them too; the rounds end when one adds none.

    vf, wf, wvf: the free velocities (for the extrapolation's rebuild).

    Returns:
        tuple: (sweeps, converged, criterion, added, extrapolations, niter).
    """
    x, v, w, rad, inv_m, inv_I = g.x, g.v, g.w, g.rad, g.inv_m, g.inv_I
    wvel = wl.vel
    ci, cj, rn, rt = cl.ci, cl.cj, cl.rn, cl.rt
    xh, cnx, cny = geo.xh, geo.nx, geo.ny
    cwnn, cwnt, cwtt, cinn, citt = geo.wnn, geo.wnt, geo.wtt, geo.inn, geo.itt
    cshift, cmu, ctype, cflag, order = geo.shift, geo.mu, geo.type, geo.flag, geo.order
    n = x.shape[0]
    L = P[P_L]
    top_inv = P[P_TOP_INV_MASS]
    it_min = IP[IP_ITER_MIN]
    it_max = IP[IP_ITER_MAX]
    sweeps = 0
    converged = False
    crit = 0.0
    added = 0
    # the threaded block sweep only for steps with at least IP_PAR_MIN iterated
    # contacts (below, a fork/join per sweep costs more than it saves)
    threaded = IP[IP_PARALLEL] >= 1 and niter >= IP[IP_PAR_MIN]
    nparts = IP[IP_PARALLEL] if threaded else 0  # the thread count (Params.to_arrays)
    if threaded:
        porder = np.empty(order.shape[0], np.int64)
        sorder = np.empty(order.shape[0], np.int64)
        poff = np.zeros(nparts + 1, np.int64)
    # the sweeps run on packed copies (kernels/sweep.py), gathered once per round
    cf = np.empty((max(nc, 1), NCF))
    cij = np.empty((max(nc, 1), 2), np.uint32)
    body = np.empty((n + 2 + nparts, NB))
    # Aitken extrapolation (kernels/accel.py): the corrections of the last sweep
    # (recorded by the sweep itself) and the bodies at their free velocities
    m_ex = IP[IP_EXTRAP_EVERY]
    n_extrap = 0
    # Anderson / Nesterov (kernels/accel.py; serial sweep only): every sweep records its
    # corrections, the history rings G, F hold the last pairs (impulses, corrections)
    accel = IP[IP_ACCEL] if not threaded else 0
    if IP[IP_CONTACT_ORDER] != 0:
        order_contacts(order, niter, IP[IP_CONTACT_ORDER], ci, rad, xh, cny, rn)
    ne = max(nc, 1) if m_ex > 0 or accel > 0 else 1
    dn = np.empty(ne)
    dt_ = np.empty(ne)
    d00 = 0.0
    bfree = np.empty((n + 2 + nparts, NB) if m_ex > 0 else (1, NB))
    amem = IP[IP_ACCEL_MEM] if accel == 1 else 1
    ha = (amem + 1, 2 * max(nc, 1)) if accel > 0 else (1, 1)
    hG = np.empty(ha)
    hF = np.empty(ha)
    hu = np.empty(ha[1])
    ast = np.zeros(3, np.int64)
    afs = np.zeros(2 + (amem + 1) ** 2)
    # rounds of sweeps: after each, the verification pass adds the skipped candidates
    # that would violate their law, and the next round sweeps them with the others;
    # the rounds end when it adds none (so every contact of the list obeys its law
    # at the end). Each round adds at least one candidate, so there are at most
    # (skipped candidates + 1) rounds.
    rounds = 0
    while True:
        k = 0
        converged = False
        pack_bodies(v, w, rad, inv_m, inv_I, wvel, top_inv, nparts, body)
        if accel > 0:
            accel_reset(ast, afs)
        if m_ex > 0 and rounds == 0:
            pack_bodies(vf, wf, rad, inv_m, inv_I, wvf, top_inv, nparts, bfree)
        if threaded:
            ns = partition_contacts(order, niter, ci, cj, ctype, xh, L, nparts, porder, poff,
                                    sorder)
            seq = porder
            for t in range(nparts):
                pack_contacts(porder[poff[t]:], poff[t + 1] - poff[t], ci, cj, ctype, cnx, cny,
                              cwnn, cwnt, cwtt, cinn, citt, cshift, cmu, rn, rt, n, n + 2 + t,
                              cf, cij, poff[t])
            for a_ in range(ns):
                porder[poff[nparts] + a_] = sorder[a_]
            pack_contacts(sorder, ns, ci, cj, ctype, cnx, cny, cwnn, cwnt, cwtt, cinn, citt,
                          cshift, cmu, rn, rt, n, n, cf, cij, poff[nparts])
        else:
            seq = order
            pack_contacts(order, niter, ci, cj, ctype, cnx, cny, cwnn, cwnt, cwtt, cinn, citt,
                          cshift, cmu, rn, rt, n, n, cf, cij, 0)
        while k < it_max:
            # recording sweeps: the last two before an extrapolation
            mode = 1 if accel > 0 else 0
            if m_ex > 0 and accel == 0:
                if k % m_ex == m_ex - 2:
                    mode = 1
                elif k % m_ex == m_ex - 1:
                    mode = 2
            d01 = 0.0
            if threaded:
                if mode == 0:
                    num, den = sweep_packed_blocks(poff, nparts, niter, cf, cij, body, P[P_RELAX])
                else:
                    num, den, d01 = sweep_blocks_record(poff, nparts, niter, cf, cij, body,
                                                        P[P_RELAX], mode, dn, dt_)
            else:
                backward = IP[IP_SWEEP_ORDER] == 1 or (IP[IP_SWEEP_ORDER] == 2 and sweeps % 2 == 1)
                if mode == 0:
                    num, den = sweep_serial(cf, cij, body, niter, backward, P[P_RELAX])
                else:
                    num, den, d01 = sweep_serial_record(cf, cij, body, niter, backward, P[P_RELAX],
                                                        mode, dn, dt_)
            k += 1
            sweeps += 1
            if den > 0.0:
                crit = math.sqrt(num / den)
            else:
                crit = 0.0 if num == 0.0 else math.inf
            if k >= it_min and crit <= P[P_TOL]:
                converged = True
                break
            if accel > 0:
                if k < it_max:
                    n_extrap += accel_after_sweep(accel, amem, IP[IP_ACCEL_EVERY], cf, cij, niter,
                                                  dn, dt_, num, hG, hF, hu, ast, afs, body)
            elif mode == 1:
                d00 = num
            elif mode == 2 and k < it_max:
                g = aitken_gain(d00, d01, num)
                if g > 0.0:
                    if threaded:
                        extrapolate_blocks(poff, nparts, niter, cf, cij, dn, dt_, g, bfree, body)
                    else:
                        extrapolate(cf, cij, niter, dn, dt_, g, bfree, body)
                    n_extrap += 1
        unpack_bodies(body, v, w, wvel, top_inv)
        unpack_impulses(seq, niter, cf, 0, rn, rt)
        # verification of the skipped gap-rule candidates
        new = 0
        local_velocities(skip, nskip, ci, cj, ctype, cnx, cny, rad, v, w, wvel, ubn, ubt)
        keep = 0
        for a_ in range(nskip):
            c = skip[a_]
            if ubn[a_] + cshift[c] < 0.0:
                cflag[c] = F_ITERATED
                order[niter] = c
                niter += 1
                new += 1
            else:
                skip[keep] = c
                keep += 1
        nskip = keep
        added += new
        rounds += 1
        if new == 0:
            break
    return sweeps, converged, crit, added, n_extrap, niter


@njit(cache=True)
def step_statistics(g, wl, cl, geo, nc, niter, qn, qt, ubn, ubt, st):
    """The step's record (ST_*) but the solve's own counts: the natural-map
    residual over |q_F|, force-carrying contacts, overlaps at the mid-step
    configuration."""
    rn, rt = cl.rn, cl.rt
    cgap, cshift, cmu, cwnn, order = geo.gap, geo.shift, geo.mu, geo.wnn, geo.order
    # residual and counts
    res2 = 0.0
    q2 = 0.0
    q2all = 0.0
    nact = 0
    local_velocities(order, niter, cl.ci, cl.cj, geo.type, geo.nx, geo.ny, g.rad, g.v, g.w,
                     wl.vel, ubn, ubt)
    for a_ in range(niter):
        c = order[a_]
        res2 += scaled_residual2(rn[c], rt[c], ubn[a_] + cshift[c], ubt[a_], cmu[c], cwnn[c])
        qq = qn[c] * qn[c] + qt[c] * qt[c]
        q2all += qq
        if force_bearing(qn[c], rn[c]):
            q2 += qq
        if rn[c] > 0.0:
            nact += 1
    ovmax = 0.0
    ovsum = 0.0
    ovcount = 0
    for c in range(nc):
        gc = cgap[c]
        if gc < 0.0:
            ovsum -= gc
            ovcount += 1
            if -gc > ovmax:
                ovmax = -gc
    st[ST_QNORM] = math.sqrt(q2)
    q2 = max(q2, RES_FLOOR * RES_FLOOR * q2all)
    st[ST_RES] = math.sqrt(res2 / q2) if q2 > 0.0 else math.sqrt(res2)
    st[ST_NITER] = niter
    st[ST_NACTIVE] = nact
    st[ST_OV_MAX] = ovmax
    st[ST_OV_SUM] = ovsum
    st[ST_OV_COUNT] = ovcount


@njit(cache=True)
def integrate_positions(g, wl, xh, sh, P):
    """x(t+dt) = x_h + theta dt v(t+dt) (grain x wrapped into [0, L)); the walls'
    shifts alike from their mid-step shifts sh."""
    x, v, wshift, wvel = g.x, g.v, wl.shift, wl.vel
    n = x.shape[0]
    dt = P[P_DT]
    th = P[P_THETA]
    L = P[P_L]
    b = th * dt
    for i in range(n):
        xi = xh[i, 0] + b * v[i, 0]
        x[i, 0] = xi - L * math.floor(xi / L)
        if x[i, 0] >= L:
            x[i, 0] = 0.0
        x[i, 1] = xh[i, 1] + b * v[i, 1]
    for k in range(2):
        wshift[k, 0] = sh[k, 0] + b * wvel[k, 0]
        wshift[k, 1] = sh[k, 1] + b * wvel[k, 1]


@njit(cache=True)
def energy_balance(g, wl, cl, geo, nc, v0, w0, wv0, vy_free, P, FS):
    """Add the step's work and dissipation to FS (FS_W_DRIVE, FS_W_EXT, FS_DISS) [J/m].

    With v(t+dt) = v_free + M^-1 H r and the mean velocities vbar = (v(t) +
    v(t+dt)) / 2 of every body (grains, the top wall in y), the change of the
    kinetic energy is exactly  W_ext + W_drive - D:
      W_ext   = sum M (v_free - v(t)) . vbar  (gravity, the load on the top wall
                and, in compression, the cap on its free speed);
      W_drive = sum over wall contacts of the impulse on the grain . the wall's
                imposed velocity (x; and y where the wall does not move in y freely);
      D       = - sum_c r_c . (u_c(t) + u_c(t+dt)) / 2,  u the contact's relative
                velocity (unshifted), >= 0 for the contact laws of docs/spec/method.md §3.
    D is summed from the contacts, the kinetic energy from the bodies: a scatter
    inconsistent with the local velocities (a wrong lever arm, sign or wall term)
    breaks the balance, which compare checks (compare.energy)."""
    v, w, wvel, inv_m = g.v, g.w, wl.vel, g.inv_m
    rn, rt, ci, cj, ctype, cnx, cny, rad = cl.rn, cl.rt, cl.ci, cl.cj, geo.type, geo.nx, geo.ny, g.rad
    dt = P[P_DT]
    gx = P[P_GX]
    gy = P[P_GY]
    top_inv = P[P_TOP_INV_MASS]
    wext = 0.0
    if gx != 0.0 or gy != 0.0:
        for i in range(v.shape[0]):
            wext += dt * (gx * (v0[i, 0] + v[i, 0]) + gy * (v0[i, 1] + v[i, 1])) / (2.0 * inv_m[i])
    if top_inv > 0.0:
        wext += (vy_free - wv0[1, 1]) * (wv0[1, 1] + wvel[1, 1]) / (2.0 * top_inv)
    diss = 0.0
    wdrive = 0.0
    for c in range(nc):
        r_n = rn[c]
        r_t = rt[c]
        if r_n == 0.0 and r_t == 0.0:
            continue
        un1, ut1 = relative_velocity(c, ci, cj, ctype, cnx, cny, rad, v, w, wvel)
        un0, ut0 = relative_velocity(c, ci, cj, ctype, cnx, cny, rad, v0, w0, wv0)
        diss -= 0.5 * (r_n * (un0 + un1) + r_t * (ut0 + ut1))
        typ = ctype[c]
        if typ != T_GRAIN:
            k = typ - 1
            px, py = world_impulse(r_n, r_t, cnx[c], cny[c])
            wdrive += px * wvel[k, 0]
            if typ == T_BOTTOM or top_inv == 0.0:
                wdrive += py * wvel[k, 1]
    FS[FS_W_DRIVE] += wdrive
    FS[FS_W_EXT] += wext
    FS[FS_DISS] += diss


@njit(cache=True)
def theta_step(g, wl, cl, geo, ctl, nc):
    """One Moreau--Jean step (docs/spec/method.md §3) solved by NLGS; fills ctl.st (ST_*).

    x_h = x + (1 - theta) dt v;  v_free = v + dt M^-1 F_ext;  solve at x_h;
    v(t+dt) = v_free + M^-1 H r;  x(t+dt) = x_h + theta dt v(t+dt)
    (= x + dt [(1 - theta) v(t) + theta v(t+dt)]). Grain x is wrapped into [0, L).

    Stages: local problem at x_h (:func:`prepare_contacts`; before the free
    velocities, restitution reads v(t)), prediction (:func:`free_velocities`),
    iterated / skipped sets and the free local velocities q, warm start, the NLGS
    solve with its verification pass (:func:`nlgs_solve`), the step's record
    (:func:`step_statistics`), integration (:func:`integrate_positions`).
    """
    P, IP, st = ctl.P, ctl.IP, ctl.st
    v, w, wvel = g.v, g.w, wl.vel
    prepare_contacts(g, wl, cl, geo, nc, P, IP)
    v0 = v.copy()      # v(t), for the step's energy balance
    w0 = w.copy()
    wv0 = wvel.copy()
    sh = free_velocities(g, wl, P)
    vy_free = wvel[1, 1]
    skip = np.empty(nc, np.int64)
    ubn = np.empty(nc)
    ubt = np.empty(nc)
    niter, nskip = split_candidates(geo.flag, nc, geo.order, skip)
    qn = np.empty(nc)
    qt = np.empty(nc)
    free_local_velocities(g, wl, cl, geo, geo.order, niter, ubn, ubt, qn, qt)
    free_local_velocities(g, wl, cl, geo, skip, nskip, ubn, ubt, qn, qt)
    if IP[IP_EXTRAP_EVERY] > 0:  # the free velocities, for the extrapolation's rebuild
        vf = v.copy()
        wf = w.copy()
        wvf = wvel.copy()
    else:
        vf = v[:1]
        wf = w[:1]
        wvf = wvel
    warm_start(g, wl, cl, geo, nc, niter, P, IP)
    sweeps, converged, crit, added, n_extrap, niter = nlgs_solve(
        g, wl, cl, geo, nc, niter, skip, nskip, vf, wf, wvf, ubn, ubt, P, IP)
    step_statistics(g, wl, cl, geo, nc, niter, qn, qt, ubn, ubt, st)
    energy_balance(g, wl, cl, geo, nc, v0, w0, wv0, vy_free, P, ctl.FS)
    integrate_positions(g, wl, geo.xh, sh, P)
    if IP[IP_STABILISE] != 0:  # the positions projected (kernels/project.py); v untouched
        project_positions(g, wl, cl, nc, P, IP, ctl.FS, ctl.ACC)
    st[ST_SWEEPS] = sweeps
    st[ST_CONVERGED] = 1.0 if converged else 0.0
    st[ST_CRIT] = crit
    st[ST_ADDED] = added
    st[ST_EXTRAP] = n_extrap


@njit(cache=True)
def kinetic_energy(v, w, inv_m, inv_I):
    """Kinetic energy of the grains, translation + rotation [J/m]."""
    ke = 0.0
    for i in range(v.shape[0]):
        ke += 0.5 * (v[i, 0] ** 2 + v[i, 1] ** 2) / inv_m[i]
        if w[i] != 0.0:
            ke += 0.5 * w[i] * w[i] / inv_I[i]
    return ke


@njit(cache=True)
def translational_kinetic_energy(v, inv_m):
    """Translational kinetic energy of the grains, sum m |v|^2 / 2 [J/m] (the
    settle rule's, :mod:`xval.settle`)."""
    ke = 0.0
    for i in range(v.shape[0]):
        ke += 0.5 * (v[i, 0] ** 2 + v[i, 1] ** 2) / inv_m[i]
    return ke


@njit(cache=True)
def series_row(g, wl, cl, geo, nc, P, row):
    """One time-series row from the last step's impulses (layout S_* columns).

    Forces are impulse / dt; the contact stress is ``(1 / (L h)) sum f (x) l``
    with f on grain i and l = x_i - x_j at the mid-step configuration
    (compression-positive), xy = the symmetric part (f_x l_y + f_y l_x) / 2.
    """
    v, w, inv_m, inv_I, wshift, wvel = g.v, g.w, g.inv_m, g.inv_I, wl.shift, wl.vel
    rn, rt, ctype, cnx, cny, cdist = cl.rn, cl.rt, geo.type, geo.nx, geo.ny, geo.dist
    dt = P[P_DT]
    L = P[P_L]
    h = P[P_H_REF] + wshift[1, 1] - wshift[0, 1]
    sxx = 0.0
    syy = 0.0
    sxy = 0.0
    ftx = 0.0
    fty = 0.0
    fbx = 0.0
    fby = 0.0
    for c in range(nc):
        r_n = rn[c]
        r_t = rt[c]
        if r_n == 0.0 and r_t == 0.0:
            continue
        nx = cnx[c]
        ny = cny[c]
        px, py = world_impulse(r_n, r_t, nx, ny)
        fx = px / dt
        fy = py / dt
        lx = cdist[c] * nx
        ly = cdist[c] * ny
        sxx += fx * lx
        syy += fy * ly
        sxy += 0.5 * (fx * ly + fy * lx)
        if ctype[c] == T_TOP:
            ftx -= fx
            fty -= fy
        elif ctype[c] == T_BOTTOM:
            fbx -= fx
            fby -= fy
    V = L * h
    if V == 0.0:  # no walls (tests): the stress sums themselves
        V = 1.0
    row[S_H] = h
    row[S_TOP_Y] = P[P_H_REF] + wshift[1, 1]
    row[S_TOP_VY] = wvel[1, 1]
    row[S_WFT_X] = ftx
    row[S_WFT_Y] = fty
    row[S_WFB_X] = fbx
    row[S_WFB_Y] = fby
    row[S_KE] = kinetic_energy(v, w, inv_m, inv_I)
    top_inv = P[P_TOP_INV_MASS]
    row[S_KE_TOT] = row[S_KE] + (0.5 * wvel[1, 1] ** 2 / top_inv if top_inv > 0.0 else 0.0)
    row[S_SXX] = sxx / V
    row[S_SYY] = syy / V
    row[S_SXY] = sxy / V


@njit(cache=True)
def record_window_pairs(nc, ci, cj, rn, strain, win):
    """Record the pairs of the contacts with r_n > 0 of the step just done (strain
    after it [-]): a new record per contact slot, the strain updated when the
    slot already has one (see :func:`advance`)."""
    wpi, wpj, wps, wmark, wcount = win.i, win.j, win.strain, win.mark, win.count
    k = wcount[0]
    for c in range(nc):
        if rn[c] > 0.0:
            m = wmark[c]
            if m > 0:
                wps[m - 1] = strain
            else:
                wpi[k] = ci[c]
                wpj[k] = cj[c]
                wps[k] = strain
                k += 1
                wmark[c] = k
    wcount[0] = k


@njit(cache=True)
def needs_rebuild(x, v, xref, wshift, wvel, sref, P, IP, since):
    """Adaptive rule: rebuild when the displacements since the last build
    (plus a two-step reach) could close a gap of d_ver; fixed rule: every n_ver steps."""
    if IP[IP_REBUILD] == 1:
        return since >= IP[IP_N_VER]
    L = P[P_L]
    dt = P[P_DT]
    d2 = 0.0
    v2 = 0.0
    for i in range(x.shape[0]):
        dx = min_image(x[i, 0] - xref[i, 0], L)
        dy = x[i, 1] - xref[i, 1]
        s = dx * dx + dy * dy
        if s > d2:
            d2 = s
        s = v[i, 0] * v[i, 0] + v[i, 1] * v[i, 1]
        if s > v2:
            v2 = s
    dmax = math.sqrt(d2)
    wd = 0.0
    vw = 0.0
    for k in range(2):
        wd = max(wd, math.sqrt((wshift[k, 0] - sref[k, 0]) ** 2 + (wshift[k, 1] - sref[k, 1]) ** 2))
        vw = max(vw, math.sqrt(wvel[k, 0] ** 2 + wvel[k, 1] ** 2))
    g = math.sqrt(P[P_GX] ** 2 + P[P_GY] ** 2)
    reach = 2.0 * dt * (2.0 * math.sqrt(v2) + vw + 2.0 * g * dt)
    return max(2.0 * dmax, dmax + wd) + reach >= P[P_DVER]


@njit(cache=True)
def update_list(g, wl, cl, win, ctl, info):
    """Detection stage: rebuild the candidate list when due (adaptive or every
    IP_N_VER steps, :func:`needs_rebuild`; in the fixed mode with IP_N_SUPER > 0
    the list is filtered from the super-list, itself rebuilt from the cell grid
    every IP_N_SUPER steps), carrying the warm-start impulses over.

    Returns:
        int: 0, or the return code of :func:`advance` that ends the call before the
        step (RC_NEIGHBOURS, RC_GROW, RC_GROW_SUPER; info filled).
    """
    x, v, rad = g.x, g.v, g.rad
    wref, wrad, wwall, wshift, wvel, wpos = wl.ref, wl.rad, wl.wall, wl.shift, wl.vel, wl.pos
    ci, cj, rn, rt, ci2, cj2, rn2, rt2 = cl.ci, cl.cj, cl.rn, cl.rt, cl.ci2, cl.cj2, cl.rn2, cl.rt2
    xref, sref, si, sj = cl.xref, cl.sref, cl.si, cl.sj
    P, IP, IS = ctl.P, ctl.IP, ctl.IS
    wmark = win.mark
    n = x.shape[0]
    nw = wref.shape[0]
    cap = ci.shape[0]
    if not (IS[IS_NEED_BUILD] == 1 or needs_rebuild(x, v, xref, wshift, wvel, sref, P, IP,
                                                     IS[IS_SINCE])):
        return 0
    for k in range(nw):
        q = wwall[k]
        wpos[k, 0] = wref[k, 0] + wshift[q, 0]
        wpos[k, 1] = wref[k, 1] + wshift[q, 1]
    if IP[IP_REBUILD] == 1 and IP[IP_N_SUPER] > 0:
        if IS[IS_NEED_SUPER] == 1 or IS[IS_SINCE_SUPER] >= IP[IP_N_SUPER]:
            cnt = build_list(x, rad, wpos, wrad, P[P_L], P[P_DSUPER], si, sj)
            if cnt < 0:
                info[0] = RC_NEIGHBOURS
                info[1] = IS[IS_STEP]
                return RC_NEIGHBOURS
            if cnt > si.shape[0]:
                IS[IS_NEED_SUPER] = 1  # (si, sj) were overwritten
                info[3] = cnt
                return RC_GROW_SUPER
            IS[IS_NS] = cnt
            IS[IS_SINCE_SUPER] = 0
            IS[IS_NEED_SUPER] = 0
            IS[IS_SUPER_BUILDS] += 1
        cnt = filter_list(x, rad, wpos, wrad, P[P_L], P[P_DVER], si, sj, IS[IS_NS], ci2, cj2)
    else:
        cnt = build_list(x, rad, wpos, wrad, P[P_L], P[P_DVER], ci2, cj2)
    if cnt < 0:
        info[0] = RC_NEIGHBOURS
        info[1] = IS[IS_STEP]
        return RC_NEIGHBOURS
    if cnt > cap:
        info[3] = cnt
        return RC_GROW
    nc_old = IS[IS_NC]
    transfer_impulses(ci, cj, rn, rt, nc_old, ci2, cj2, rn2, rt2, cnt)
    for c in range(cnt):
        ci[c] = ci2[c]
        cj[c] = cj2[c]
        rn[c] = rn2[c]
        rt[c] = rt2[c]
        wmark[c] = 0
    IS[IS_NC] = cnt
    for i in range(n):
        xref[i, 0] = x[i, 0]
        xref[i, 1] = x[i, 1]
    for k in range(2):
        sref[k, 0] = wshift[k, 0]
        sref[k, 1] = wshift[k, 1]
    IS[IS_SINCE] = 0
    IS[IS_REBUILDS] += 1
    IS[IS_NEED_BUILD] = 0
    return 0


@njit(cache=True)
def record_step(ctl, nc, rec):
    """Output stage: the step's statistics into the stage accumulators (ACC) and
    its row of the per-step solver record (rec, layout SS_*)."""
    IS, FS, ACC, st = ctl.IS, ctl.FS, ctl.ACC, ctl.st
    ACC[A_STEPS] += 1.0
    ACC[A_SWEEPS] += st[ST_SWEEPS]
    ACC[A_SWEEPS_MAX] = max(ACC[A_SWEEPS_MAX], st[ST_SWEEPS])
    if st[ST_CONVERGED] == 0.0:
        ACC[A_CAP] += 1.0
    ACC[A_RES] += st[ST_RES]
    ACC[A_RES_MAX] = max(ACC[A_RES_MAX], st[ST_RES])
    ACC[A_ITER] += st[ST_NITER]
    ACC[A_ACTIVE] += st[ST_NACTIVE]
    ACC[A_OV_MAX] = max(ACC[A_OV_MAX], st[ST_OV_MAX])
    ACC[A_OV_SUM] += st[ST_OV_SUM]
    ACC[A_OV_COUNT] += st[ST_OV_COUNT]
    ACC[A_CAND] += nc
    ACC[A_UPDATES] += st[ST_SWEEPS] * st[ST_NITER]
    ACC[A_CRIT] += st[ST_CRIT]
    ACC[A_EXTRAP] += st[ST_EXTRAP]
    rec[SS_STEP] = IS[IS_STEP]
    rec[SS_TIME] = FS[FS_TIME]
    rec[SS_SWEEPS] = st[ST_SWEEPS]
    rec[SS_CONVERGED] = st[ST_CONVERGED]
    rec[SS_CRIT] = st[ST_CRIT]
    rec[SS_RES] = st[ST_RES]
    rec[SS_NITER] = st[ST_NITER]
    rec[SS_NACTIVE] = st[ST_NACTIVE]
    rec[SS_CAND] = nc
    rec[SS_OV_MAX] = st[ST_OV_MAX]
    rec[SS_ADDED] = st[ST_ADDED]
    rec[SS_EXTRAP] = st[ST_EXTRAP]


@njit(cache=True)
def check_failures(g, wl, cl, geo, ctl, nc, info, finfo):
    """A NaN, a runaway speed or an interpenetration beyond the limits after the
    step: the return code (RC_NAN, RC_RUNAWAY, RC_OVERLAP; info = [code, step,
    body_i, body_j], finfo[0] the offending value), else 0."""
    x, v, w, wshift, wvel = g.x, g.v, g.w, wl.shift, wl.vel
    P, IS, st = ctl.P, ctl.IS, ctl.st
    cgap = geo.gap
    n = x.shape[0]
    vlim2 = P[P_VEL_LIMIT] * P[P_VEL_LIMIT]
    for i in range(n):
        s2 = v[i, 0] * v[i, 0] + v[i, 1] * v[i, 1]
        if not (math.isfinite(s2) and math.isfinite(w[i]) and math.isfinite(x[i, 0])
                and math.isfinite(x[i, 1])):
            info[0] = RC_NAN
            info[1] = IS[IS_STEP]
            info[2] = i
            finfo[0] = s2
            return RC_NAN
        if s2 > vlim2:
            info[0] = RC_RUNAWAY
            info[1] = IS[IS_STEP]
            info[2] = i
            finfo[0] = math.sqrt(s2)
            return RC_RUNAWAY
    if not (math.isfinite(wvel[1, 1]) and math.isfinite(wshift[1, 1])):
        info[0] = RC_NAN
        info[1] = IS[IS_STEP]
        info[2] = -2
        finfo[0] = wvel[1, 1]
        return RC_NAN
    if st[ST_OV_MAX] > P[P_OVERLAP_LIMIT]:
        worst = 0
        for c in range(nc):
            if cgap[c] < cgap[worst]:
                worst = c
        info[0] = RC_OVERLAP
        info[1] = IS[IS_STEP]
        info[2] = cl.ci[worst]
        info[3] = cl.cj[worst]
        finfo[0] = -cgap[worst]
        return RC_OVERLAP
    return 0


@njit(cache=True)
def advance(g, wl, cl, geo, ctl, rec, win, nsteps):
    """Advance up to nsteps steps; the hot path of a run (no Python per step).

    Each step: the list update (:func:`update_list`), the theta step
    (:func:`theta_step`), the clocks and strain, the window pairs, the step's
    record (:func:`record_step`), the failure checks (:func:`check_failures`),
    a series row when due, and the stage's end (strain stop, settled compression).

    Returns when the steps are done (RC_NSTEPS), the strain reaches
    P_STRAIN_STOP in stage 1 (RC_STOP), stage 0 settles or reaches P_MAX_TIME
    (RC_SETTLED), the list outgrows its capacity (RC_GROW: nothing of the
    step was done; grow to info[3] and call again) or on a failure (RC_NAN,
    RC_RUNAWAY, RC_OVERLAP, RC_NEIGHBOURS; info = [code, step, body_i, body_j],
    finfo[0] = the offending value). Time-series rows (every IP_SERIES_EVERY
    global steps) go to rec.ser / rec.ser_step; every step done writes its row of
    rec.sst ((>= nsteps, N_SS), layout SS_*: the solver record of that step).

    Lists: adaptive or every IP_N_VER steps (:func:`needs_rebuild`); in the
    fixed mode with IP_N_SUPER > 0 the super-list (si, sj)[:IS_NS] of gap <
    P_DSUPER is built from the cell grid at the first list build at least
    IP_N_SUPER steps after the last one, and every list from it alone
    (:func:`filter_list`); RC_GROW_SUPER: the super-list needs capacity
    info[3] (nothing of the step was done).

    Window pairs (stage 1): after every step whose strain exceeds P_TRACK_FROM,
    the pairs (ci, cj) of the contacts with r_n > 0 (the frames' ``active``) go
    to (win.i, win.j)[:win.count[0]] with the strain of the step in win.strain; a
    pair seen again while its contact keeps its list slot (win.mark[c] = record
    + 1, reset at every list build) only updates that strain, so win.strain holds
    the latest strain at which the record's pair carried force (a pair in two
    records after a rebuild: the caller merges). RC_GROW_WINDOW: the buffer needs
    capacity info[3] (checked before the step: nothing of it was done).

    Returns:
        tuple[int, int, int]: (return code, steps done, series rows written).
    """
    P, IP, IS, FS = ctl.P, ctl.IP, ctl.IS, ctl.FS
    info, finfo = rec.info, rec.finfo
    cap = cl.ci.shape[0]
    dt = P[P_DT]
    stage = IP[IP_STAGE]
    every = IP[IP_SERIES_EVERY]
    nrows = 0
    track_from = P[P_TRACK_FROM]
    for s in range(nsteps):
        if stage == STAGE_SHEAR and win.count[0] + cap > win.i.shape[0]:
            info[3] = win.count[0] + cap
            return RC_GROW_WINDOW, s, nrows
        code = update_list(g, wl, cl, win, ctl, info)
        if code != 0:
            return code, s, nrows
        nc = IS[IS_NC]
        theta_step(g, wl, cl, geo, ctl, nc)
        IS[IS_STEP] += 1
        IS[IS_SINCE] += 1
        IS[IS_SINCE_SUPER] += 1
        IS[IS_STAGE_STEPS] += 1
        FS[FS_TIME] += dt
        FS[FS_STAGE_TIME] += dt
        h = P[P_H_REF] + wl.shift[1, 1] - wl.shift[0, 1]
        if stage == STAGE_SHEAR:
            FS[FS_STRAIN] += P[P_STRAIN_FACTOR] * P[P_VWALL] * dt / h
            if FS[FS_STRAIN] > track_from:
                record_window_pairs(nc, cl.ci, cl.cj, cl.rn, FS[FS_STRAIN], win)
        record_step(ctl, nc, rec.sst[s])
        code = check_failures(g, wl, cl, geo, ctl, nc, info, finfo)
        if code != 0:
            return code, s + 1, nrows
        # series
        if IS[IS_STEP] % every == 0:
            row = rec.ser[nrows]
            series_row(g, wl, cl, geo, nc, P, row)
            row[S_STAGE] = stage
            row[S_STRAIN] = FS[FS_STRAIN]
            row[S_TIME] = FS[FS_TIME]
            row[S_W_DRIVE] = FS[FS_W_DRIVE]
            row[S_W_EXT] = FS[FS_W_EXT]
            row[S_DISS] = FS[FS_DISS]
            rec.ser_step[nrows] = IS[IS_STEP]
            nrows += 1
        if stage == STAGE_SHEAR:
            if FS[FS_STRAIN] >= P[P_STRAIN_STOP]:
                return RC_STOP, s + 1, nrows
        elif stage == STAGE_COMPRESSION:
            # the settle rule of every engine (xval.settle): the grains' translational
            # KE against 1/2 M v(h)^2 = P_SETTLE_SCALE h^2 (v proportional to h)
            rate = abs(wl.vel[1, 1] - wl.vel[0, 1]) / h
            ke = translational_kinetic_energy(g.v, g.inv_m) / (P[P_SETTLE_SCALE] * h * h)
            if rate < P[P_SETTLE_TOL] and ke < P[P_SETTLE_TOL]:
                IS[IS_SETTLE] += 1
            else:
                IS[IS_SETTLE] = 0
            if IS[IS_SETTLE] >= IP[IP_SETTLE_STEPS] or FS[FS_STAGE_TIME] >= P[P_MAX_TIME]:
                return RC_SETTLED, s + 1, nrows
    return RC_NSTEPS, nsteps, nrows
