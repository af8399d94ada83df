"""One NLGS step of the headline scene solved by each method: sweeps to the criterion
and the distance of that answer from the converged step (issue 24 item 2).

Run on demand (not a test; about a minute on a quiet core)::

    .venv/bin/python benchmarks/study_nlgs_single_step.py

The start state is benchmarks/study_nlgs_accel.py's (headline scene sheared to strain
0.3, cached in /tmp), advanced 5 steps; the next step's local problem is built with the
engine's own stage kernels (prepare_contacts, free_velocities, split_candidates, warm
start) and swept with the engine's packed sweep (nscd/kernels/sweep.py) by: plain
Gauss--Seidel, Aitken every 4 sweeps (the default), Anderson (memory 5), Nesterov, and
a coarse correction prototyped here (the impulses of kx x ky blocks of contacts scaled
to minimise De Saxce's bipotential along them, every 2 sweeps). Each stops at the
Gauss--Seidel criterion (tol 1e-3 and 1e-4); its impulses, grain velocities and the
contact stress syy are compared with the same step swept to crit ~ 2e-6 (4000 plain
sweeps). Numbers of 2026-12-25: benchmarks/results/nlgs_accel_headline_20261225.json
("single_step_study").
"""
import json
import math
import sys
from pathlib import Path

import numpy as np
from numba import njit

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.study_nlgs_accel import start_state  # noqa: E402
from nscd import solver as S  # noqa: E402
from nscd.kernels import accel as AC  # noqa: E402
from nscd.kernels import layout as K  # noqa: E402
from nscd.kernels import step as ST  # noqa: E402
from nscd.kernels import sweep as SW  # noqa: E402
from nscd.kernels.local import local_velocity, world_impulse  # noqa: E402
from nscd.kernels.sweep import (B_II, B_IMX, B_IMY, B_RAD, B_VX, B_VY, B_W, CF_MU, CF_NX,  # noqa: E402
                                CF_NY, CF_RN, CF_RT, CF_SHIFT)
@njit(cache=True)
def assign_blocks(cf, cij, m, yc, xc, kx, ky, y0, y1, L, blk):
    for a in range(m):
        fy = (yc[a] - y0) / (y1 - y0)
        iy = min(max(int(fy * ky), 0), ky - 1)
        fx = xc[a] / L
        fx = fx - math.floor(fx)
        ix = min(max(int(fx * kx), 0), kx - 1)
        blk[a] = iy * kx + ix

@njit(cache=True)
def coarse_correct(cf, cij, body, m, blk, K, amin):
    nb = body.shape[0]
    Pm = np.zeros((nb, 3, K))
    b = np.zeros(K)
    for a in range(m):
        rn = cf[a, CF_RN]; rt = cf[a, CF_RT]
        if rn == 0.0 and rt == 0.0:
            continue
        k = blk[a]
        i = cij[a, 0]; j = cij[a, 1]
        nx = cf[a, CF_NX]; ny = cf[a, CF_NY]
        dvx = body[i, B_VX] - body[j, B_VX]
        dvy = body[i, B_VY] - body[j, B_VY]
        rot = body[i, B_RAD] * body[i, B_W] + body[j, B_RAD] * body[j, B_W]
        un, ut = local_velocity(dvx, dvy, rot, nx, ny)
        b[k] += rn * (un + cf[a, CF_SHIFT] + cf[a, CF_MU] * abs(ut)) + rt * ut
        px, py = world_impulse(rn, rt, nx, ny)
        Pm[i, 0, k] += px; Pm[i, 1, k] += py; Pm[i, 2, k] -= body[i, B_RAD] * rt
        Pm[j, 0, k] -= px; Pm[j, 1, k] -= py; Pm[j, 2, k] -= body[j, B_RAD] * rt
    G = np.zeros((K, K))
    for r in range(nb):
        ims = (body[r, B_IMX], body[r, B_IMY], body[r, B_II])
        for c in range(3):
            im = ims[c]
            if im == 0.0:
                continue
            for p in range(K):
                x = Pm[r, c, p]
                if x == 0.0:
                    continue
                for q in range(K):
                    G[p, q] += x * im * Pm[r, c, q]
    dmax = 0.0
    for p in range(K):
        dmax = max(dmax, G[p, p])
    for p in range(K):
        G[p, p] += 1e-12 * dmax + (1.0 if G[p, p] == 0.0 else 0.0)
    alpha = np.linalg.solve(G, -b)
    for p in range(K):
        if alpha[p] < amin:
            alpha[p] = amin
    for a in range(m):
        f = 1.0 + alpha[blk[a]]
        cf[a, CF_RN] *= f
        cf[a, CF_RT] *= f
    for r in range(nb):
        dx = 0.0; dy = 0.0; dw = 0.0
        for p in range(K):
            dx += alpha[p] * Pm[r, 0, p]; dy += alpha[p] * Pm[r, 1, p]; dw += alpha[p] * Pm[r, 2, p]
        body[r, B_VX] += body[r, B_IMX] * dx
        body[r, B_VY] += body[r, B_IMY] * dy
        body[r, B_W] += body[r, B_II] * dw
    return alpha


def main() -> int:
    sc, s, st0, p0 = start_state("headline", 0.3, None)
    s.load_state(st0)
    s.params.__dict__.update(p0)
    S.advance(s, 5, stage=K.STAGE_SHEAR)
    P, IP = s.params.to_arrays(K.STAGE_SHEAR)
    g, wl, cl, geo, ctl = s.kernel_state(P, IP)
    ST.update_list(g, wl, cl, s.window_state(), ctl, np.zeros(4, np.int64))
    nc = s.IS[K.IS_NC]
    g, wl, cl, geo, ctl = s.kernel_state(P, IP)
    ST.prepare_contacts(g, wl, cl, geo, nc, P, IP)
    ST.free_velocities(g, wl, P)
    skip = np.empty(nc, np.int64)
    niter, _ = ST.split_candidates(geo.flag, nc, geo.order, skip)
    vf, wf, wvf = s.v.copy(), s.w.copy(), s.wvel.copy()
    rn0, rt0 = s.rn.copy(), s.rt.copy()
    order = geo.order[:niter].copy()
    n = s.n
    top_inv = 1.0 / s.params.top_mass

    def setup():
        v, w, wv = vf.copy(), wf.copy(), wvf.copy()
        rn, rt = rn0.copy(), rt0.copy()
        ST.apply_impulses(order, niter, rn, rt, s.ci, s.cj, s.ctype, s.cnx, s.cny, s.rad, s.inv_m,
                          s.inv_I, v, w, wv, top_inv)
        cf = np.empty((niter, SW.NCF))
        cij = np.empty((niter, 2), np.uint32)
        body = np.empty((n + 2, SW.NB))
        SW.pack_bodies(v, w, s.rad, s.inv_m, s.inv_I, wv, top_inv, 0, body)
        SW.pack_contacts(order, niter, s.ci, s.cj, s.ctype, s.cnx, s.cny, s.cwnn, s.cwnt, s.cwtt,
                         s.cinn, s.citt, s.cshift, s.cmu, rn, rt, n, n, cf, cij, 0)
        bfree = np.empty((n + 2, SW.NB))
        SW.pack_bodies(vf, wf, s.rad, s.inv_m, s.inv_I, wvf, top_inv, 0, bfree)
        return cf, cij, body, bfree

    dn = np.empty(niter)
    dt = np.empty(niter)
    cf, cij, body, bfree = setup()
    for _ in range(4000):
        num, den, _ = SW.sweep_serial_record(cf, cij, body, niter, False, 1.0, 1, dn, dt)
    ref_crit = math.sqrt(num / den)
    rs, ts, vs = cf[:, CF_RN].copy(), cf[:, CF_RT].copy(), body[:n, :2].copy()
    dist = s.cdist[order]
    yc = s.xh[s.ci[order], 1] - s.rad[s.ci[order]] * s.cny[order]
    xc = s.xh[s.ci[order], 0]
    nx, ny = cf[:, CF_NX], cf[:, CF_NY]

    def syy(rn, rt):
        return ((rn * ny + rt * nx) * dist * ny).sum()

    def errs(cf, body):
        e_r = math.sqrt(((cf[:, CF_RN] - rs) ** 2 + (cf[:, CF_RT] - ts) ** 2).sum()
                        / (rs ** 2 + ts ** 2).sum())
        e_v = math.sqrt(((body[:n, :2] - vs) ** 2).sum() / (vs ** 2).sum())
        return {"err_r": e_r, "err_v": e_v, "syy": syy(cf[:, CF_RN], cf[:, CF_RT]) / syy(rs, ts) - 1}

    def run(method, tol, coarse=None, cev=2, mem=5, kmax=3000):
        cf, cij, body, bfree = setup()
        if coarse:
            blk = np.empty(niter, np.int64)
            assign_blocks(cf, cij, niter, yc, xc, coarse[0], coarse[1], yc.min(), yc.max(),
                          s.params.length, blk)
        G = np.empty((mem + 1, 2 * niter))
        F = np.empty((mem + 1, 2 * niter))
        u = np.empty(2 * niter)
        ast = np.zeros(3, np.int64)
        afs = np.zeros(2 + (mem + 1) ** 2)
        AC.accel_reset(ast, afs)
        d00 = 0.0
        for k in range(kmax):
            mode = 1 if method in ("anderson", "nesterov") else 0
            if method == "aitken":
                mode = 1 if k % 4 == 2 else (2 if k % 4 == 3 else 0)
            num, den, d01 = SW.sweep_serial_record(cf, cij, body, niter, False, 1.0, mode, dn, dt)
            if math.sqrt(num / den) <= tol:
                return dict(sweeps=k + 1, **errs(cf, body))
            if method == "aitken":
                if mode == 1:
                    d00 = num
                elif mode == 2:
                    gain = AC.aitken_gain(d00, d01, num)
                    if gain > 0:
                        AC.extrapolate(cf, cij, niter, dn, dt, gain, bfree, body)
            elif method in ("anderson", "nesterov"):
                AC.accel_after_sweep(1 if method == "anderson" else 2, mem, 1, cf, cij, niter, dn,
                                     dt, num, G, F, u, ast, afs, body)
            if coarse and (k + 1) % cev == 0:
                coarse_correct(cf, cij, body, niter, blk, coarse[0] * coarse[1], -0.9)
        return dict(sweeps=None, **errs(cf, body))

    out = {"iterated_contacts": int(niter), "reference_crit": ref_crit}
    for tol in (1e-3, 1e-4):
        out[f"tol_{tol:g}"] = {m: run(m, tol) for m in ("plain", "aitken", "anderson", "nesterov")}
        out[f"tol_{tol:g}"]["coarse_4x8_every2"] = run("plain", tol, coarse=(4, 8))
        print(json.dumps({f"tol_{tol:g}": out[f"tol_{tol:g}"]}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
