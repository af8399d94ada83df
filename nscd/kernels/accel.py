"""Aitken extrapolation of the NLGS iterates (the slow mode of a sweep sequence).

Late in a step the NLGS corrections d_k = r^k - r^(k-1) of the iterated
contacts are nearly parallel and shrink by a factor rho close to 1 per sweep
(one slow mode dominates: in plane shear a long-wavelength modulation of the
force network along x that the rigid walls cannot absorb). Summing the
geometric tail gives r* ~ r^k + rho / (1 - rho) d_k. Every ``IP_EXTRAP_EVERY``
sweeps, if the last two corrections are aligned (cosine > EXTRAP_COS) and
contracting (0 < rho < EXTRAP_RHO), the impulses jump to that estimate (gain
capped at EXTRAP_GAIN), projected on each contact's Coulomb cone, and the
body velocities are rebuilt from the free velocities; the sweeps continue
from there. The functions work on the packed rows of :mod:`nscd.kernels.sweep`
(impulses in sweep order, bodies one row each). The convergence criterion is always that of a Gauss--Seidel
sweep, so a step converges to the same tolerance; the extrapolation only
shortens the way.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .local import project_cone, world_impulse
from .sweep import B_II, B_IMX, B_IMY, B_RAD, B_VX, B_VY, B_W, CF_MU, CF_NX, CF_NY, CF_RN, CF_RT

EXTRAP_COS = 0.95
EXTRAP_RHO = 0.995
EXTRAP_GAIN = 50.0


@njit(cache=True)
def aitken_gain(d00, d01, d11):
    """Gain rho / (1 - rho) of the geometric tail from the last two corrections
    d0, d1 (d00 = |d0|^2, d01 = d0 . d1, d11 = |d1|^2, summed over the rows by
    the recording sweeps, :func:`nscd.kernels.sweep.sweep_record`); 0 when they
    are not aligned or not contracting, capped at EXTRAP_GAIN."""
    if d00 <= 0.0 or d11 <= 0.0:
        return 0.0
    rho = d01 / d00
    cos = d01 / (math.sqrt(d00) * math.sqrt(d11))  # (d00 * d11 can underflow to 0)
    if cos <= EXTRAP_COS or rho <= 0.0 or rho >= EXTRAP_RHO:
        return 0.0
    g = rho / (1.0 - rho)
    return g if g < EXTRAP_GAIN else EXTRAP_GAIN


@njit(cache=True)
def _jump_rows(cf, cij, lo, hi, dn, dt, gain, body):
    """Rows lo .. hi-1: r <- P_K(r + gain d), and M^-1 H r added to their bodies."""
    for a in range(lo, hi):
        rn, rt = project_cone(cf[a, CF_RN] + gain * dn[a], cf[a, CF_RT] + gain * dt[a],
                              cf[a, CF_MU])
        cf[a, CF_RN] = rn
        cf[a, CF_RT] = rt
        if rn == 0.0 and rt == 0.0:
            continue
        i = cij[a, 0]
        j = cij[a, 1]
        px, py = world_impulse(rn, rt, cf[a, CF_NX], cf[a, CF_NY])
        body[i, B_VX] += body[i, B_IMX] * px
        body[i, B_VY] += body[i, B_IMY] * py
        body[j, B_VX] -= body[j, B_IMX] * px
        body[j, B_VY] -= body[j, B_IMY] * py
        body[i, B_W] -= body[i, B_RAD] * rt * body[i, B_II]
        body[j, B_W] -= body[j, B_RAD] * rt * body[j, B_II]


@njit(cache=True)
def _free_rows(bfree, body, lo, hi):
    for r in range(lo, hi):
        body[r, B_VX] = bfree[r, B_VX]
        body[r, B_VY] = bfree[r, B_VY]
        body[r, B_W] = bfree[r, B_W]


@njit(cache=True)
def extrapolate(cf, cij, m, dn, dt, gain, bfree, body):
    """r <- P_K(r + gain d) on packed rows 0 .. m-1 (d = (dn, dt): the last
    sweep's corrections), and the body velocities rebuilt as v_free + M^-1 H r
    (bfree: the bodies packed from the free velocities; every row of body, wall
    rows included, is reset), in one pass over the rows."""
    _free_rows(bfree, body, 0, body.shape[0])
    _jump_rows(cf, cij, 0, m, dn, dt, gain, body)


@njit(cache=True, parallel=True)
def extrapolate_blocks(poff, nparts, m, cf, cij, dn, dt, gain, bfree, body):
    """:func:`extrapolate` for the threaded block sweep's rows: the parts (they
    share no body) concurrently, then the serial rows poff[nparts] .. m-1."""
    nb = body.shape[0]
    for t in prange(nparts):
        _free_rows(bfree, body, t * nb // nparts, (t + 1) * nb // nparts)
    for t in prange(nparts):
        _jump_rows(cf, cij, poff[t], poff[t + 1], dn, dt, gain, body)
    _jump_rows(cf, cij, poff[nparts], m, dn, dt, gain, body)


# --------------------------------------------------------------------------
# Anderson acceleration and Nesterov momentum of the NLGS fixed point (issue 24 item 2)
# --------------------------------------------------------------------------
#
# One Gauss--Seidel sweep is a map r -> G(r) of the iterated contacts' impulses (the
# bodies' velocities follow from r: v = v_free + M^-1 H r). The sweep records its
# corrections f = G(u) - u (kernels/sweep.py, mode 1), so after sweep k the pair
# (g_k = G(u_k), f_k) is known without another pass. Anderson (type II, memory m):
# gamma = argmin |f_k - dF gamma| over the differences of the last m + 1 corrections,
# u_{k+1} = g_k - dG gamma; Nesterov: u_{k+1} = g_k + beta_k (g_k - g_{k-1}),
# beta_k = (t_k - 1) / t_{k+1}. Either is projected on each contact's Coulomb cone
# and the bodies rebuilt from the free velocities (one pass, :func:`extrapolate`'s);
# the history restarts when a sweep's correction grows (|f_k| > |f_{k-1}|). The
# convergence criterion stays that of the Gauss--Seidel sweep (the exact local
# solves are untouched), so a converged step obeys the same law at the same tolerance.

#: Tikhonov regularisation of Anderson's normal equations, relative to their largest diagonal
ANDERSON_REG = 1e-10
#: slots of the small integer / float state of the acceleration (kept in arrays for numba)
AS_COUNT, AS_HEAD, AS_SINCE = 0, 1, 2
#: restart the history when a sweep's |f|^2 exceeds this factor times the last one's
ACCEL_RESTART = 1.0
AF_T, AF_FPREV = 0, 1


@njit(cache=True)
def accel_reset(ast, afs):
    """Forget the history (a new round of sweeps, or a restart)."""
    ast[AS_COUNT] = 0
    ast[AS_HEAD] = -1
    ast[AS_SINCE] = 0
    afs[AF_T] = 1.0
    afs[AF_FPREV] = math.inf


@njit(cache=True)
def _store_pair(cf, m, dn, dt, G, F, slot):
    for a in range(m):
        G[slot, 2 * a] = cf[a, CF_RN]
        G[slot, 2 * a + 1] = cf[a, CF_RT]
        F[slot, 2 * a] = dn[a]
        F[slot, 2 * a + 1] = dt[a]


@njit(cache=True)
def _set_rows(cf, cij, m, u, body):
    """r <- P_K(u) on packed rows 0 .. m-1, the change M^-1 H (r_new - r_old) added to
    the bodies (one pass over the rows)."""
    for a in range(m):
        r0n = cf[a, CF_RN]
        r0t = cf[a, CF_RT]
        rn, rt = project_cone(u[2 * a], u[2 * a + 1], cf[a, CF_MU])
        cf[a, CF_RN] = rn
        cf[a, CF_RT] = rt
        drn = rn - r0n
        drt = rt - r0t
        if drn == 0.0 and drt == 0.0:
            continue
        i = cij[a, 0]
        j = cij[a, 1]
        px, py = world_impulse(drn, drt, cf[a, CF_NX], cf[a, CF_NY])
        body[i, B_VX] += body[i, B_IMX] * px
        body[i, B_VY] += body[i, B_IMY] * py
        body[j, B_VX] -= body[j, B_IMX] * px
        body[j, B_VY] -= body[j, B_IMY] * py
        body[i, B_W] -= body[i, B_RAD] * drt * body[i, B_II]
        body[j, B_W] -= body[j, B_RAD] * drt * body[j, B_II]


@njit(cache=True)
def _solve_small(A, b, k):
    """Solve A[:k, :k] x = b[:k] (Gaussian elimination, partial pivoting; A, b overwritten)."""
    for c in range(k):
        p = c
        for r in range(c + 1, k):
            if abs(A[r, c]) > abs(A[p, c]):
                p = r
        if p != c:
            for q in range(k):
                A[c, q], A[p, q] = A[p, q], A[c, q]
            b[c], b[p] = b[p], b[c]
        piv = A[c, c]
        if piv == 0.0:
            return False
        for r in range(c + 1, k):
            f = A[r, c] / piv
            if f != 0.0:
                for q in range(c, k):
                    A[r, q] -= f * A[c, q]
                b[r] -= f * b[c]
    for c in range(k - 1, -1, -1):
        s = b[c]
        for q in range(c + 1, k):
            s -= A[c, q] * b[q]
        b[c] = s / A[c, c]
    return True


@njit(cache=True)
def accel_after_sweep(method, mem, every, cf, cij, m, dn, dt, fnorm2, G, F, u, ast, afs, body):
    """After a recording sweep (mode 1: its corrections in dn, dt; |f|^2 = fnorm2):
    store the pair (g, f) and, every ``every`` sweeps, move the impulses to the
    Anderson (method 1, memory ``mem``) or Nesterov (method 2) point, projected on the
    cones, the change of impulse applied to the bodies. G, F: ((mem + 1), >= 2m)
    history rings; u (>= 2m,) scratch; afs (2 + (mem + 1)^2,) holds the ring's Gram
    matrix F_p . F_q, updated with one dot product per stored pair. Returns 1 when the
    impulses were moved, else 0."""
    if m == 0:
        return 0
    nslot = G.shape[0]
    if not math.isfinite(fnorm2):  # a diverged sweep: no move (the step ends on its own checks)
        accel_reset(ast, afs)
        return 0
    if fnorm2 > ACCEL_RESTART * afs[AF_FPREV]:  # the correction grew: restart (keep this pair)
        ast[AS_COUNT] = 0
        afs[AF_T] = 1.0
    afs[AF_FPREV] = fnorm2
    head = (ast[AS_HEAD] + 1) % nslot
    _store_pair(cf, m, dn, dt, G, F, head)
    ast[AS_HEAD] = head
    cnt = min(ast[AS_COUNT] + 1, nslot)
    ast[AS_COUNT] = cnt
    n2 = 2 * m
    if method == 1:  # the Gram matrix row of the new pair (FF[p, q] at afs[2 + p nslot + q])
        for j in range(cnt):
            sj = (head - j + nslot) % nslot
            acc = 0.0
            for c in range(n2):
                acc += F[head, c] * F[sj, c]
            afs[2 + head * nslot + sj] = acc
            afs[2 + sj * nslot + head] = acc
    ast[AS_SINCE] += 1
    if ast[AS_SINCE] < every or cnt < 2:
        return 0
    ast[AS_SINCE] = 0
    if method == 2:  # Nesterov: u = g_k + beta (g_k - g_{k-1})
        t0 = afs[AF_T]
        t1 = 0.5 * (1.0 + math.sqrt(1.0 + 4.0 * t0 * t0))
        beta = (t0 - 1.0) / t1
        afs[AF_T] = t1
        if beta <= 0.0:
            return 0
        prev = (head - 1 + nslot) % nslot
        for q in range(n2):
            u[q] = G[head, q] + beta * (G[head, q] - G[prev, q])
        _set_rows(cf, cij, m, u, body)
        return 1
    # Anderson: columns p = 0 .. k-1 the differences of consecutive stored pairs
    k = cnt - 1
    A = np.empty((k, k))
    b = np.empty(k)
    sl = np.empty(cnt, np.int64)
    for j in range(cnt):  # oldest .. newest
        sl[j] = (head - (cnt - 1) + j + nslot) % nslot
    for p in range(k):
        s0 = sl[p]
        s1 = sl[p + 1]
        for q in range(p, k):
            r0 = sl[q]
            r1 = sl[q + 1]
            acc = (afs[2 + s1 * nslot + r1] - afs[2 + s1 * nslot + r0]
                   - afs[2 + s0 * nslot + r1] + afs[2 + s0 * nslot + r0])
            A[p, q] = acc
            A[q, p] = acc
        b[p] = afs[2 + s1 * nslot + head] - afs[2 + s0 * nslot + head]
    dmax = 0.0
    for p in range(k):
        dmax = max(dmax, A[p, p])
    if dmax <= 0.0:
        return 0
    for p in range(k):
        A[p, p] += ANDERSON_REG * dmax
    if not _solve_small(A, b, k):
        return 0
    for p in range(k):
        if not math.isfinite(b[p]):
            return 0
    # u = g_head - sum_p gamma_p (G[s_{p+1}] - G[s_p]) = sum_j c_j G[s_j]
    cw = np.zeros(cnt)
    cw[cnt - 1] = 1.0
    for p in range(k):
        cw[p + 1] -= b[p]
        cw[p] += b[p]
    for q in range(n2):
        u[q] = 0.0
    for j in range(cnt):
        c = cw[j]
        sj = sl[j]
        for q in range(n2):
            u[q] += c * G[sj, q]
    _set_rows(cf, cij, m, u, body)
    return 1
