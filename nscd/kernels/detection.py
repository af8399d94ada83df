"""Contact detection: a cell grid (periodic in x) building Verlet candidate lists.

A candidate is a grain-grain pair (i < j) or a grain-wall-disk pair whose gap
``|x_i - x_j| - R_i - R_j`` (minimum image in x) is below the detection
distance d_ver. Wall disks never pair with each other. Body indices follow
ARCHITECTURE.md: grains 0..N-1, then wall disks (N + k).

In the fixed-interval mode a super-list (gap < d_super, the same build) is made
every n_super steps and the Verlet list every n_ver steps by
:func:`filter_list` from it alone (the source's scheme).

The list is sorted by (i, j), so warm-start impulses carry over between
rebuilds by a merge walk (:func:`transfer_impulses`) and results do not depend
on the cell layout.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

MAX_NEIGHBOURS = 512  # per grain, within d_ver (far above any disk packing)


@njit(cache=True)
def min_image(dx, L):
    """Minimum-image x separation on a period L [m]."""
    return dx - L * math.floor(dx / L + 0.5)


@njit(cache=True)
def wrapped_bodies(x, rad, wpos, wrad, L):
    """Every body's centre with x wrapped into [0, L), and its radius.

    Returns:
        tuple: px, py, pr ((N + n_w,) float64), the largest grain radius and the
        largest wall-disk radius [m].
    """
    n = x.shape[0]
    nw = wpos.shape[0]
    nb = n + nw
    px = np.empty(nb)
    py = np.empty(nb)
    pr = np.empty(nb)
    rg = 0.0
    rw = 0.0
    for b in range(n):
        px[b] = x[b, 0] - L * math.floor(x[b, 0] / L)
        py[b] = x[b, 1]
        pr[b] = rad[b]
        if rad[b] > rg:
            rg = rad[b]
    for k in range(nw):
        b = n + k
        px[b] = wpos[k, 0] - L * math.floor(wpos[k, 0] / L)
        py[b] = wpos[k, 1]
        pr[b] = wrad[k]
        if wrad[k] > rw:
            rw = wrad[k]
    for b in range(nb):
        if px[b] >= L:  # round-off of the wrap
            px[b] = 0.0
    return px, py, pr, rg, rw


@njit(cache=True)
def pair_within(px, py, pr, i, b, L, dist):
    """Whether bodies i and b (wrapped coordinates) have a gap below dist (the
    one test of every list build, so that lists built different ways agree bit
    for bit)."""
    dx = min_image(px[i] - px[b], L)
    dy = py[i] - py[b]
    lim = pr[i] + pr[b] + dist
    if dx * dx + dy * dy < lim * lim:
        return math.sqrt(dx * dx + dy * dy) - pr[i] - pr[b] < dist
    return False


@njit(cache=True)
def build_list(x, rad, wpos, wrad, L, dver, ci, cj):
    """Candidate pairs with gap < dver, sorted by (i, j).

    Args:
        x ((N, 2) float64): grain centres [m], x in any period.
        rad ((N,) float64): grain radii [m].
        wpos ((n_w, 2) float64): wall-disk centres [m].
        wrad ((n_w,) float64): wall-disk radii [m].
        L (float): period in x [m].
        dver (float): detection distance [m].
        ci, cj ((cap,) int64): output pair indices (filled up to min(count, cap)).

    Returns:
        int: number of candidates found (may exceed cap: then grow and call again;
        -1 when a grain has more than MAX_NEIGHBOURS candidates).
    """
    n = x.shape[0]
    nw = wpos.shape[0]
    nb = n + nw
    cap = ci.shape[0]
    px, py, pr, rg, rw = wrapped_bodies(x, rad, wpos, wrad, L)
    cs = max(2.0 * rg, rg + rw) + dver
    ymin = py[0]
    ymax = py[0]
    for b in range(nb):
        ymin = min(ymin, py[b])
        ymax = max(ymax, py[b])
    ncx = int(L // cs)
    if ncx < 3:
        ncx = 1
    hx = L / ncx
    span = ymax - ymin
    ncy = max(1, int(span // cs))
    hy = span / ncy if span > 0.0 else 1.0
    head = np.full(ncx * ncy, -1, np.int64)
    nxt = np.empty(nb, np.int64)
    cell = np.empty(nb, np.int64)
    for b in range(nb - 1, -1, -1):
        cx = min(int(px[b] / hx), ncx - 1)
        cy = min(int((py[b] - ymin) / hy), ncy - 1)
        c = cy * ncx + cx
        cell[b] = c
        nxt[b] = head[c]
        head[c] = b
    dxs = 1 if ncx >= 3 else 0
    buf = np.empty(MAX_NEIGHBOURS, np.int64)
    count = 0
    for i in range(n):
        ci_x = cell[i] % ncx
        ci_y = cell[i] // ncx
        m = 0
        for oy in range(-1, 2):
            cy = ci_y + oy
            if cy < 0 or cy >= ncy:
                continue
            for ox in range(-dxs, dxs + 1):
                cx = (ci_x + ox) % ncx
                b = head[cy * ncx + cx]
                while b >= 0:
                    if b > i and pair_within(px, py, pr, i, b, L, dver):
                        if m >= MAX_NEIGHBOURS:
                            return -1
                        buf[m] = b
                        m += 1
                    b = nxt[b]
        # insertion sort of this grain's partners
        for a in range(1, m):
            key = buf[a]
            q = a - 1
            while q >= 0 and buf[q] > key:
                buf[q + 1] = buf[q]
                q -= 1
            buf[q + 1] = key
        for a in range(m):
            if count < cap:
                ci[count] = i
                cj[count] = buf[a]
            count += 1
    return count


@njit(cache=True)
def filter_list(x, rad, wpos, wrad, L, dver, si, sj, ns, ci, cj):
    """The pairs of a super-list (si, sj)[:ns] whose gap is now below dver.

    The super-list is a :func:`build_list` of a larger distance d_super built
    earlier; the result keeps its (i, j) order and equals ``build_list(...,
    dver, ...)`` of the present configuration (same pairs, same order) as long
    as no pair's gap has shrunk by more than d_super - dver since the
    super-list was built (e.g. every body moved less than (d_super - dver) / 2).

    Returns:
        int: number of candidates (may exceed cap = len(ci): grow and call again).
    """
    cap = ci.shape[0]
    px, py, pr, rg, rw = wrapped_bodies(x, rad, wpos, wrad, L)
    count = 0
    for a in range(ns):
        i = si[a]
        b = sj[a]
        if pair_within(px, py, pr, i, b, L, dver):
            if count < cap:
                ci[count] = i
                cj[count] = b
            count += 1
    return count


@njit(cache=True)
def transfer_impulses(ci_old, cj_old, rn_old, rt_old, n_old, ci, cj, rn, rt, n_new):
    """Copy warm-start impulses of pairs present in both (i, j)-sorted lists.

    Pairs new to the list start at zero impulse.

    Returns:
        int: number of pairs carried over.
    """
    a = 0
    carried = 0
    for b in range(n_new):
        key_i = ci[b]
        key_j = cj[b]
        while a < n_old and (ci_old[a] < key_i or (ci_old[a] == key_i and cj_old[a] < key_j)):
            a += 1
        if a < n_old and ci_old[a] == key_i and cj_old[a] == key_j:
            rn[b] = rn_old[a]
            rt[b] = rt_old[a]
            carried += 1
        else:
            rn[b] = 0.0
            rt[b] = 0.0
    return carried


@njit(cache=True)
def brute_force_list(x, rad, wpos, wrad, L, dver):
    """Reference O(N^2) candidate list (tests): (C, 2) int64 pairs sorted by (i, j)."""
    n = x.shape[0]
    nw = wpos.shape[0]
    out = np.empty((n * (n + nw), 2), np.int64)
    c = 0
    for i in range(n):
        for b in range(i + 1, n + nw):
            if b < n:
                xb0, xb1, rb = x[b, 0], x[b, 1], rad[b]
            else:
                xb0, xb1, rb = wpos[b - n, 0], wpos[b - n, 1], wrad[b - n]
            dx = min_image(x[i, 0] - xb0, L)
            dy = x[i, 1] - xb1
            if math.sqrt(dx * dx + dy * dy) - rad[i] - rb < dver:
                out[c, 0] = i
                out[c, 1] = b
                c += 1
    return out[:c].copy()
