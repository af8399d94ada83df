"""Packed NLGS sweeps: the engine's sweep path (docs/spec/method.md §3, "never assemble W").

Once per step (and per verification round) the iterated contacts are gathered,
in sweep order, into contiguous rows and the bodies into one row each; the
sweeps run on these packed arrays, then the impulses and velocities go back to
the structure-of-arrays state. Same contact visits, same local solve
(:func:`nscd.kernels.local.contact_law`), same floating-point operations in
the same order as the reference sweep on the SoA arrays
(:func:`nscd.kernels.reference.gs_sweep`): the results are bitwise identical (up to
the sign of zero).

Layout:

* ``cf`` (m, NCF) float64, one row per contact in sweep order: the columns
  ``CF_*`` (frame, Delassus block, inverses, activation shift, mu, impulse);
* ``cij`` (m, 2) uint32: body rows of the contact's two bodies;
* ``body`` (n + 2 + nparts, NB) float64, one 64-byte row per body: the state
  ``(v_x, v_y, omega)`` and the constants ``(1/m_x, 1/m_y, R, 1/I)``. Grains
  are rows 0 .. n-1; row n is the bottom wall (all zero: kinematic, its
  velocity in the state columns); row n+1 the top wall (1/m_x = 0, 1/m_y the
  wall's inverse mass, no rotation); rows n+2+t are copies of the bottom wall
  for part t of the threaded block sweep (no two threads write one row).
  A wall row enters the same arithmetic as a grain row: its zero constants
  make the updates of the imposed components add exact zeros.

Why: the reference sweep gathers ~12 contact arrays through ``order`` and up
to 5 body arrays per body, and branches on the contact type; the packed
sweep reads one contact row and two body rows (one cache line each).
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange

from .local import contact_law, local_velocity, world_impulse

# contact types as in nscd.kernels.step (T_GRAIN, T_BOTTOM, T_TOP; tested equal)
_T_GRAIN, _T_TOP = 0, 2

# packed contact row
CF_NX, CF_NY, CF_WNN, CF_WNT, CF_WTT, CF_INN, CF_ITT, CF_SHIFT, CF_MU, CF_RN, CF_RT = range(11)
NCF = 11
# packed body row
B_VX, B_VY, B_W, B_IMX, B_IMY, B_RAD, B_II = 0, 1, 2, 4, 5, 6, 7
NB = 8


@njit(cache=True)
def pack_bodies(v, w, rad, inv_m, inv_I, wvel, top_inv_m, nparts, body):
    """Fill body[: n + 2 + nparts] (layout above) from the SoA body state."""
    n = v.shape[0]
    for i in range(n):
        body[i, B_VX] = v[i, 0]
        body[i, B_VY] = v[i, 1]
        body[i, B_W] = w[i]
        body[i, 3] = 0.0
        body[i, B_IMX] = inv_m[i]
        body[i, B_IMY] = inv_m[i]
        body[i, B_RAD] = rad[i]
        body[i, B_II] = inv_I[i]
    for r in range(n, n + 2 + nparts):
        k = 1 if r == n + 1 else 0
        body[r, B_VX] = wvel[k, 0]
        body[r, B_VY] = wvel[k, 1]
        for q in range(2, NB):
            body[r, q] = 0.0
    body[n + 1, B_IMY] = top_inv_m


@njit(cache=True)
def unpack_bodies(body, v, w, wvel, top_inv_m):
    """Copy the grains' velocities and the top wall's y velocity (the only wall
    unknown; untouched when the wall is kinematic) back from body."""
    n = v.shape[0]
    for i in range(n):
        v[i, 0] = body[i, B_VX]
        v[i, 1] = body[i, B_VY]
        w[i] = body[i, B_W]
    if top_inv_m > 0.0:
        wvel[1, 1] = body[n + 1, B_VY]


@njit(cache=True)
def pack_contacts(seq, m, ci, cj, ctype, cnx, cny, cwnn, cwnt, cwtt, cinn, citt, cshift, cmu,
                  rn, rt, n, bottom_row, cf, cij, lo):
    """Gather contacts seq[:m] into rows lo .. lo+m-1 of cf / cij; bottom-wall
    contacts get body row ``bottom_row`` (n, or the part's copy), top-wall ones n+1."""
    for a in range(m):
        c = seq[a]
        p = lo + a
        cf[p, CF_NX] = cnx[c]
        cf[p, CF_NY] = cny[c]
        cf[p, CF_WNN] = cwnn[c]
        cf[p, CF_WNT] = cwnt[c]
        cf[p, CF_WTT] = cwtt[c]
        cf[p, CF_INN] = cinn[c]
        cf[p, CF_ITT] = citt[c]
        cf[p, CF_SHIFT] = cshift[c]
        cf[p, CF_MU] = cmu[c]
        cf[p, CF_RN] = rn[c]
        cf[p, CF_RT] = rt[c]
        cij[p, 0] = ci[c]
        typ = ctype[c]
        if typ == _T_GRAIN:
            cij[p, 1] = cj[c]
        elif typ == _T_TOP:
            cij[p, 1] = n + 1
        else:
            cij[p, 1] = bottom_row


@njit(cache=True)
def unpack_impulses(seq, m, cf, lo, rn, rt):
    """Scatter the impulses of rows lo .. lo+m-1 back to rn[seq[a]], rt[seq[a]]."""
    for a in range(m):
        c = seq[a]
        rn[c] = cf[lo + a, CF_RN]
        rt[c] = cf[lo + a, CF_RT]


@njit(cache=True)
def sweep_record(cf, cij, body, relax, mode, dn, dt):
    """One Gauss--Seidel sweep over the packed rows cf / cij, first to last: the
    reference sweep's update on the packed layout. Pass row slices (a part of
    the block sweep) or reversed views ``cf[m-1::-1]`` (a backward sweep, the
    same code: the loop runs forward over a view, which keeps the row index
    non-negative for the compiler; an explicit reversed index or a
    ``backward`` select in the loop measured 8-10 % slower).

    ``mode`` records the corrections for the Aitken extrapolation
    (:mod:`nscd.kernels.accel`) without another pass over the rows: 1 stores
    each row's correction dr in (dn, dt); 2 also accumulates sum dr_prev . dr
    against the stored ones, then stores the new ones; 0 records nothing
    (dn, dt unused). The update itself is the same in every mode.

    Returns:
        tuple[float, float, float]: (sum |dr|^2, sum |r|^2, sum dr_prev . dr)
        of the sweep [(N s/m)^2].
    """
    num = 0.0
    den = 0.0
    d01 = 0.0
    for a in range(cf.shape[0]):
        i = cij[a, 0]
        j = cij[a, 1]
        nx = cf[a, CF_NX]
        ny = cf[a, CF_NY]
        dvx = body[i, B_VX] - body[j, B_VX]
        dvy = body[i, B_VY] - body[j, B_VY]
        rot = body[i, B_RAD] * body[i, B_W] + body[j, B_RAD] * body[j, B_W]
        un, ut = local_velocity(dvx, dvy, rot, nx, ny)
        r0n = cf[a, CF_RN]
        r0t = cf[a, CF_RT]
        mu = cf[a, CF_MU]
        r1n, r1t = contact_law(un, ut, r0n, r0t, cf[a, CF_SHIFT], cf[a, CF_WNN], cf[a, CF_WNT],
                               cf[a, CF_WTT], cf[a, CF_INN], cf[a, CF_ITT], mu, relax)
        drn = r1n - r0n
        drt = r1t - r0t
        px, py = world_impulse(drn, drt, nx, ny)
        body[i, B_VX] += body[i, B_IMX] * px
        body[i, B_VY] += body[i, B_IMY] * py
        body[j, B_VX] -= body[j, B_IMX] * px
        body[j, B_VY] -= body[j, B_IMY] * py
        if mu != 0.0:
            body[i, B_W] -= body[i, B_RAD] * drt * body[i, B_II]
            body[j, B_W] -= body[j, B_RAD] * drt * body[j, B_II]
        cf[a, CF_RN] = r1n
        cf[a, CF_RT] = r1t
        num += drn * drn + drt * drt
        den += r1n * r1n + r1t * r1t
        if mode != 0:
            if mode == 2:
                d01 += dn[a] * drn + dt[a] * drt
            dn[a] = drn
            dt[a] = drt
    return num, den, d01


@njit(cache=True)
def sweep_serial_record(cf, cij, body, m, backward, relax, mode, dn, dt):
    """:func:`sweep_serial` recording the corrections (``mode``, see
    :func:`sweep_record`; dn / dt rows aligned with cf's)."""
    if m == 0:
        return 0.0, 0.0, 0.0
    if backward:
        return sweep_record(cf[m - 1::-1], cij[m - 1::-1], body, relax, mode, dn[m - 1::-1],
                            dt[m - 1::-1])
    return sweep_record(cf[:m], cij[:m], body, relax, mode, dn[:m], dt[:m])


@njit(cache=True, parallel=True)
def sweep_blocks_record(poff, nparts, m, cf, cij, body, relax, mode, dn, dt):
    """:func:`sweep_packed_blocks` recording the corrections (``mode``, see
    :func:`sweep_record`); the sum dr_prev . dr is summed per part, then the
    serial rows."""
    nums = np.zeros(nparts)
    dens = np.zeros(nparts)
    dots = np.zeros(nparts)
    for t in prange(nparts):
        lo = poff[t]
        hi = poff[t + 1]
        x, y, z = sweep_record(cf[lo:hi], cij[lo:hi], body, relax, mode, dn[lo:hi], dt[lo:hi])
        nums[t] = x
        dens[t] = y
        dots[t] = z
    lo = poff[nparts]
    x, y, z = sweep_record(cf[lo:m], cij[lo:m], body, relax, mode, dn[lo:m], dt[lo:m])
    return nums.sum() + x, dens.sum() + y, dots.sum() + z


@njit(cache=True)
def sweep_serial(cf, cij, body, m, backward, relax):
    """The engine's serial sweep over packed rows 0 .. m-1 (reversed when
    ``backward``); see :func:`sweep_packed`."""
    if backward:
        return sweep_packed(cf[m - 1::-1], cij[m - 1::-1], body, relax) if m > 0 else (0.0, 0.0)
    return sweep_packed(cf[:m], cij[:m], body, relax)


@njit(cache=True)
def sweep_packed(cf, cij, body, relax):
    """One Gauss--Seidel sweep over the packed rows cf / cij, first to last (see
    :func:`sweep_record`, which it runs without recording).

    Returns:
        tuple[float, float]: (sum |dr|^2, sum |r|^2) of the sweep [(N s/m)^2].
    """
    none = np.empty(0)
    num, den, _ = sweep_record(cf, cij, body, relax, 0, none, none)
    return num, den


@njit(cache=True, parallel=True)
def sweep_packed_blocks(poff, nparts, m, cf, cij, body, relax):
    """Threaded block sweep on the packed layout: rows poff[t] .. poff[t+1]-1
    (part t, see :func:`nscd.kernels.step.partition_contacts`) swept by one
    thread each, concurrently, then the serial rows poff[nparts] .. m-1."""
    nums = np.zeros(nparts)
    dens = np.zeros(nparts)
    for t in prange(nparts):
        lo = poff[t]
        hi = poff[t + 1]
        x, y = sweep_packed(cf[lo:hi], cij[lo:hi], body, relax)
        nums[t] = x
        dens[t] = y
    lo = poff[nparts]
    x, y = sweep_packed(cf[lo:m], cij[lo:m], body, relax)
    return nums.sum() + x, dens.sum() + y


@njit(cache=True)
def order_contacts(order, niter, key, ci, rad, xh, cny, rn):
    """Reorder the iterated contacts order[:niter] for the sweeps (issue 24 item 2;
    layout.ORDER_*): 1 by the warm-start normal impulse, largest first (the force
    network before the rattlers); 2 bottom-up and 3 top-down by the y of the contact
    point at the mid-step configuration (grain i's centre minus R_i n_y, n from body
    2 to body 1). Stable sorts (ties keep list order); 0 leaves the list order."""
    if key == 0 or niter < 2:
        return
    kv = np.empty(niter)
    for a in range(niter):
        c = order[a]
        if key == 1:
            kv[a] = -rn[c]
        else:
            y = xh[ci[c], 1] - rad[ci[c]] * cny[c]
            kv[a] = y if key == 2 else -y
    p = np.argsort(kv, kind="mergesort")
    tmp = order[:niter].copy()
    for a in range(niter):
        order[a] = tmp[p[a]]
