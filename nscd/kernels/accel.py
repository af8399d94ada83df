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

from numba import njit

from .local import project_cone
from .sweep import B_II, B_IMX, B_IMY, B_RAD, B_VX, B_VY, B_W, CF_MU, CF_NX, CF_NY, CF_RN, CF_RT

EXTRAP_COS = 0.95
EXTRAP_RHO = 0.995
EXTRAP_GAIN = 50.0


@njit(cache=True)
def snapshot(cf, m, out_n, out_t):
    """Copy the impulses of packed rows 0 .. m-1 into out_n / out_t."""
    for a in range(m):
        out_n[a] = cf[a, CF_RN]
        out_t[a] = cf[a, CF_RT]


@njit(cache=True)
def aitken_gain(cf, m, s0n, s0t, s1n, s1t):
    """Gain rho / (1 - rho) of the geometric tail from the corrections
    d0 = s1 - s0 and d1 = r - s1 (r: packed rows 0 .. m-1); 0 when they are not
    aligned or not contracting, capped at EXTRAP_GAIN."""
    d00 = 0.0
    d01 = 0.0
    d11 = 0.0
    for a in range(m):
        e0n = s1n[a] - s0n[a]
        e0t = s1t[a] - s0t[a]
        e1n = cf[a, CF_RN] - s1n[a]
        e1t = cf[a, CF_RT] - s1t[a]
        d00 += e0n * e0n + e0t * e0t
        d01 += e0n * e1n + e0t * e1t
        d11 += e1n * e1n + e1t * e1t
    if d00 <= 0.0 or d11 <= 0.0:
        return 0.0
    rho = d01 / d00
    cos = d01 / (math.sqrt(d00) * math.sqrt(d11))  # (d00 * d11 can underflow to 0)
    if cos <= EXTRAP_COS or rho <= 0.0 or rho >= EXTRAP_RHO:
        return 0.0
    g = rho / (1.0 - rho)
    return g if g < EXTRAP_GAIN else EXTRAP_GAIN


@njit(cache=True)
def extrapolate(cf, cij, m, s1n, s1t, gain, bfree, body):
    """r <- P_K(r + gain (r - s1)) on packed rows 0 .. m-1, then the body
    velocities rebuilt as v_free + M^-1 H r (bfree: the bodies packed from the
    free velocities; every row of body, wall rows included, is reset)."""
    for a in range(m):
        rn, rt = project_cone(cf[a, CF_RN] + gain * (cf[a, CF_RN] - s1n[a]),
                              cf[a, CF_RT] + gain * (cf[a, CF_RT] - s1t[a]), cf[a, CF_MU])
        cf[a, CF_RN] = rn
        cf[a, CF_RT] = rt
    for r in range(body.shape[0]):
        body[r, B_VX] = bfree[r, B_VX]
        body[r, B_VY] = bfree[r, B_VY]
        body[r, B_W] = bfree[r, B_W]
    for a in range(m):
        rn = cf[a, CF_RN]
        rt = cf[a, CF_RT]
        if rn == 0.0 and rt == 0.0:
            continue
        i = cij[a, 0]
        j = cij[a, 1]
        nx = cf[a, CF_NX]
        ny = cf[a, CF_NY]
        px = rn * nx - rt * ny
        py = rn * ny + rt * nx
        body[i, B_VX] += body[i, B_IMX] * px
        body[i, B_VY] += body[i, B_IMY] * py
        body[j, B_VX] -= body[j, B_IMX] * px
        body[j, B_VY] -= body[j, B_IMY] * py
        body[i, B_W] -= body[i, B_RAD] * rt * body[i, B_II]
        body[j, B_W] -= body[j, B_RAD] * rt * body[j, B_II]
