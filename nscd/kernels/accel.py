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
