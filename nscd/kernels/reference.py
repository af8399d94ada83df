"""Reference sweeps on the structure-of-arrays state: tests and the benchmark only.

The engine sweeps packed copies of the iterated contacts
(:func:`nscd.kernels.sweep.sweep_serial`, :func:`nscd.kernels.sweep.sweep_packed_blocks`,
called by :func:`nscd.kernels.step.nlgs_solve`); these kernels sweep the
contact list in place and are what the packed ones are checked against, bit
for bit (tests/unit/test_nscd_sweep.py, tests/unit/test_nscd_solver.py):

* :func:`gs_sweep`: one serial Gauss--Seidel sweep in list order;
* :func:`gs_sweep_blocks`: the threaded block sweep over the x-slabs of
  :func:`nscd.kernels.step.partition_contacts`;
* :func:`colour_contacts` and :func:`gs_sweep_coloured`: a greedy colouring and
  the sweep with one fork/join per colour (benchmarks/bench_nscd.py compares it
  with the block sweep);
* :func:`bare_loop_packed`: the packed sweep's gathers and scatters without the
  contact law, the benchmark's ceiling.

Conventions (frames, contact types, impulses) are those of :mod:`nscd.kernels.step`.
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange

from .local import contact_law, local_velocity, world_impulse
from .step import T_GRAIN, T_TOP
from .sweep import B_VX, B_VY, B_W, CF_NX, CF_NY, CF_RN

__all__ = ["gs_sweep", "gs_sweep_blocks", "colour_contacts", "gs_sweep_coloured", "COLOUR_CHUNKS",
           "bare_loop_packed"]


@njit(cache=True)
def gs_sweep(order, niter, ci, cj, ctype, cnx, cny, cwnn, cwnt, cwtt, cinn, citt, cshift, cmu,
             rad, inv_m, inv_I, v, w, wvel, top_inv_m, rn, rt, backward, relax):
    """One serial Gauss--Seidel sweep over the iterated contacts (the reference).

    Each contact: local velocity from the current body velocities, exact local
    solve with its diagonal block (closed form for a diagonal block; the
    branch enumeration of :func:`nscd.kernels.local.solve_block` for a top-wall block), velocity
    update of its bodies. ``backward`` runs the list in reverse. ``relax``
    over-relaxes the update, ``r <- P_K(r_old + relax (r_exact - r_old))``
    (projected SOR; 1 is plain Gauss--Seidel).

    Returns:
        tuple[float, float]: (sum |dr|^2, sum |r|^2) of the sweep [(N s/m)^2].
    """
    num = 0.0
    den = 0.0
    for a0 in range(niter):
        a = niter - 1 - a0 if backward else a0
        c = order[a]
        i = ci[c]
        nx = cnx[c]
        ny = cny[c]
        typ = ctype[c]
        j = cj[c]
        if typ == T_GRAIN:
            dvx = v[i, 0] - v[j, 0]
            dvy = v[i, 1] - v[j, 1]
            rot = rad[i] * w[i] + rad[j] * w[j]
        else:
            k = typ - 1
            dvx = v[i, 0] - wvel[k, 0]
            dvy = v[i, 1] - wvel[k, 1]
            rot = rad[i] * w[i]
        un, ut = local_velocity(dvx, dvy, rot, nx, ny)
        r0n = rn[c]
        r0t = rt[c]
        mu = cmu[c]
        r1n, r1t = contact_law(un, ut, r0n, r0t, cshift[c], cwnn[c], cwnt[c], cwtt[c], cinn[c],
                               citt[c], mu, relax)
        drn = r1n - r0n
        drt = r1t - r0t
        px, py = world_impulse(drn, drt, nx, ny)
        mi = inv_m[i]
        v[i, 0] += mi * px
        v[i, 1] += mi * py
        if typ == T_GRAIN:
            mj = inv_m[j]
            v[j, 0] -= mj * px
            v[j, 1] -= mj * py
            if mu != 0.0:
                w[i] -= rad[i] * drt * inv_I[i]
                w[j] -= rad[j] * drt * inv_I[j]
        else:
            if mu != 0.0:
                w[i] -= rad[i] * drt * inv_I[i]
            if typ == T_TOP:
                wvel[1, 1] -= top_inv_m * py
        rn[c] = r1n
        rt[c] = r1t
        num += drn * drn + drt * drt
        den += r1n * r1n + r1t * r1t
    return num, den


@njit(cache=True)
def colour_contacts(order, niter, ci, cj, ctype, n, corder, coff, sorder):
    """Greedy colouring of the iterated contacts: no two contacts of a colour
    share a grain. Top-wall contacts (they all share the wall's y velocity)
    stay out of the colouring and go to the serial list ``sorder``, as do the
    contacts of a grain that would need more than 62 colours.

    Fills corder (contacts grouped by colour, list order within a colour) and
    coff (colour k is corder[coff[k]:coff[k+1]]).

    Returns:
        tuple[int, int]: (number of colours, length of the serial list).
    """
    used = np.zeros(n, np.int64)
    col = np.empty(niter, np.int64)
    ncol = 0
    ns = 0
    for a in range(niter):
        c = order[a]
        typ = ctype[c]
        if typ == T_TOP:
            col[a] = -1
            sorder[ns] = c
            ns += 1
            continue
        i = ci[c]
        m = used[i]
        if typ == T_GRAIN:
            m |= used[cj[c]]
        k = 0
        while k < 62 and (m >> k) & 1:
            k += 1
        if k == 62:
            col[a] = -1
            sorder[ns] = c
            ns += 1
            continue
        col[a] = k
        bit = np.int64(1) << k
        used[i] |= bit
        if typ == T_GRAIN:
            used[cj[c]] |= bit
        if k + 1 > ncol:
            ncol = k + 1
    for k in range(ncol + 1):
        coff[k] = 0
    for a in range(niter):
        if col[a] >= 0:
            coff[col[a] + 1] += 1
    for k in range(ncol):
        coff[k + 1] += coff[k]
    fill = coff[:ncol].copy()
    for a in range(niter):
        k = col[a]
        if k >= 0:
            corder[fill[k]] = order[a]
            fill[k] += 1
    return ncol, ns


#: chunks per colour of the coloured sweep (a compile-time constant: numba's
#: get_num_threads inside the kernel would make it uncacheable)
COLOUR_CHUNKS = 16


@njit(cache=True, parallel=True)
def gs_sweep_coloured(corder, coff, ncol, sorder, ns, ci, cj, ctype, cnx, cny, cwnn, cwnt, cwtt,
                      cinn, citt, cshift, cmu, rad, inv_m, inv_I, v, w, wvel, top_inv_m, rn, rt,
                      relax):
    """Threaded sweep: the colours one after the other, each colour's contacts
    split into ``COLOUR_CHUNKS`` contiguous chunks, the chunks swept concurrently by
    :func:`gs_sweep` (a colour's contacts share no grain, so this is a
    Gauss--Seidel sweep in colour order), then the top-wall contacts serially.
    Agrees with the serial sweep at convergence, not bit for bit (another order,
    parallel sums)."""
    nt = COLOUR_CHUNKS
    nums = np.zeros(nt)
    dens = np.zeros(nt)
    for k in range(ncol):
        lo = coff[k]
        size = coff[k + 1] - lo
        for t in prange(nt):
            a = lo + (size * t) // nt
            b = lo + (size * (t + 1)) // nt
            x, y = gs_sweep(corder[a:], b - a, ci, cj, ctype, cnx, cny, cwnn, cwnt, cwtt, cinn,
                            citt, cshift, cmu, rad, inv_m, inv_I, v, w, wvel, top_inv_m, rn, rt,
                            False, relax)
            nums[t] += x
            dens[t] += y
    x, y = gs_sweep(sorder, ns, ci, cj, ctype, cnx, cny, cwnn, cwnt, cwtt, cinn, citt, cshift,
                    cmu, rad, inv_m, inv_I, v, w, wvel, top_inv_m, rn, rt, False, relax)
    return nums.sum() + x, dens.sum() + y



@njit(cache=True, parallel=True)
def gs_sweep_blocks(porder, poff, nparts, sorder, ns, ci, cj, ctype, cnx, cny, cwnn, cwnt, cwtt,
                    cinn, citt, cshift, cmu, rad, inv_m, inv_I, v, w, wvel, top_inv_m, rn, rt,
                    relax):
    """Threaded sweep over the parts of :func:`nscd.kernels.step.partition_contacts`: each part swept
    serially (list order) by one thread, the parts concurrently (they share no
    grain and touch no top-wall velocity), then the serial list. A block
    Gauss--Seidel sweep: agrees with the serial sweep at convergence, not bit
    for bit (another order)."""
    nums = np.zeros(nparts)
    dens = np.zeros(nparts)
    for t in prange(nparts):
        lo = poff[t]
        x, y = gs_sweep(porder[lo:], poff[t + 1] - lo, ci, cj, ctype, cnx, cny, cwnn, cwnt, cwtt,
                        cinn, citt, cshift, cmu, rad, inv_m, inv_I, v, w, wvel, top_inv_m, rn, rt,
                        False, relax)
        nums[t] = x
        dens[t] = y
    x, y = gs_sweep(sorder, ns, ci, cj, ctype, cnx, cny, cwnn, cwnt, cwtt, cinn, citt, cshift,
                    cmu, rad, inv_m, inv_I, v, w, wvel, top_inv_m, rn, rt, False, relax)
    return nums.sum() + x, dens.sum() + y


@njit(cache=True)
def bare_loop_packed(cf, cij, body, m, sweeps):
    """Ceiling: the packed sweep's gathers and scatters, no contact law."""
    acc = 0.0
    for _ in range(sweeps):
        for a in range(m):
            i = cij[a, 0]
            j = cij[a, 1]
            nx = cf[a, CF_NX]
            ny = cf[a, CF_NY]
            un = (body[i, B_VX] - body[j, B_VX]) * nx + (body[i, B_VY] - body[j, B_VY]) * ny
            d = 1e-30 * un
            body[i, B_VX] += d
            body[i, B_VY] += d
            body[i, B_W] += d
            body[j, B_VX] -= d
            body[j, B_VY] -= d
            cf[a, CF_RN] += d
            acc += un
    return acc
