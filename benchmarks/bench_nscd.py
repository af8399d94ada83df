"""NSCD engine throughput on plane shear (run on demand; JSON to benchmarks/results/).

Measures, per N: compression to a settled packing, then a short shear run at
I_e = 0.01, Sigma = 1e4 Pa, counter-moving walls (R = 0.5, k = 1.7),
dt = 1e-4 s, tolerance 1e-3 (the scene's [nscd] settings):

* steps per second, wall time per unit strain (extrapolated from the run);
* sweeps per step, share of steps at the cap, residual;
* NLGS throughput: contact updates per second inside the solve (one update =
  one contact's exact local solve + its bodies' velocity update), counting
  the iterated candidates (force-carrying and open reported separately);
* the ceiling: a bare gather/scatter loop over the same contacts (same
  memory traffic, trivial arithmetic) and the ratio; both on the engine's packed
  sweep rows (kernels/sweep.py), the per-step gather timed separately, the
  structure-of-arrays reference kernel (gs_sweep) timed alongside;
* memory per disk outside outputs (the System's arrays).

Usage: .venv/bin/python benchmarks/bench_nscd.py [--quick] [--n 600,2000] [--strain 0.2]
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time

# Threads: the OpenMP layer (as the engine's nscd.solver.use_threads prefers) with
# libgomp's default wait policy (spin a while, then sleep) unless the caller chose
# otherwise. Packed block sweep vs serial on the quiet machine, 16000 disks (04:30,
# /tmp/exp/thr.py): omp default 1.72x, omp active 1.84x, omp passive 0.74x, tbb 0.88x,
# workqueue 0.52x. Earlier, on the loaded machine, tbb degraded within a process
# (block sweep 52 us fresh, 176 us later at 1000 disks). Spinning only pays while
# the second core is free; passive waiting costs a wake-up per sweep.
os.environ.setdefault("NUMBA_THREADING_LAYER", "omp")
from pathlib import Path

import numpy as np
from numba import njit, prange

from nscd import solver as S
from nscd.kernels import layout as K
from nscd.kernels import sweep as SW
from nscd.kernels.reference import (bare_loop_packed, colour_contacts, gs_sweep, gs_sweep_blocks,
                                    gs_sweep_coloured)
from nscd.kernels.step import F_ITERATED, partition_contacts
from nscd.simulation import _set_shear, build_system
from xval.scene import load_scene

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"


def scene_for(n: int):
    """The default plane-shear scene (300 disks, L = 25 d) scaled to n disks:
    L = 25 d sqrt(n / 600), the loose height just holding the placement grid."""
    base = load_scene(ROOT / "inputs" / "default.toml")
    L = 25.0 * math.sqrt(n / 600.0)
    p = 1.05 * base.particles.d_max / base.d          # grid pitch [d]
    lw = base.wall_spacing
    Lr = max(1, int(round(L * base.d / lw))) * lw / base.d  # as Scene.length rounds it
    ncol = int(Lr // p)
    nrow = -(-n // ncol)
    H = base.roughness_ratio + nrow * p + 0.5
    return base.replace(**{"particles.n": n, "geometry.length": L, "geometry.height": H,
                           "run.series_every": 100})


@njit(cache=True)
def bare_loop(order, niter, ci, cj, ctype, cnx, cny, v, w, sweeps):
    """Ceiling: the same gathers and scatters as a sweep, no contact law."""
    acc = 0.0
    for _ in range(sweeps):
        for a in range(niter):
            c = order[a]
            i = ci[c]
            j = cj[c]
            nx = cnx[c]
            ny = cny[c]
            if ctype[c] == 0:
                un = (v[i, 0] - v[j, 0]) * nx + (v[i, 1] - v[j, 1]) * ny
                d = 1e-30 * un
                v[j, 0] -= d
                v[j, 1] -= d
            else:
                un = v[i, 0] * nx + v[i, 1] * ny
                d = 1e-30 * un
            v[i, 0] += d
            v[i, 1] += d
            w[i] += d
            acc += un
    return acc


def memory_per_disk(s: S.System) -> float:
    tot = 0
    for k, a in vars(s).items():
        if isinstance(a, np.ndarray):
            tot += a.nbytes
    return tot / s.n


def bench(n: int, strain: float) -> dict:
    t0 = time.perf_counter()
    sc, s = compressed(n)
    t_comp = time.perf_counter() - t0  # 0 when the compressed state was cached
    comp_steps = s.step
    h0 = s.params.h_ref + s.wshift[1, 1] - s.wshift[0, 1]
    v = _set_shear(s, sc, h0)
    s.FS[K.FS_STRAIN] = 0.0
    # transient: shear 0.05 unmeasured
    S.advance(s, 10 ** 9, stage=K.STAGE_SHEAR, strain_stop=0.05)
    s.ACC[:] = 0.0
    st0 = s.strain
    t0 = time.perf_counter()
    S.advance(s, 10 ** 9, stage=K.STAGE_SHEAR, strain_stop=0.05 + strain)
    t_shear = time.perf_counter() - t0
    st = S.SolverStats.from_system(s)
    dstrain = s.strain - st0
    rates = sweep_rate_rep(s)
    return {
        "n": n, "length_d": sc.geometry.length, "h0_d": h0 / sc.d, "wall_speed": v,
        "inertial_number": sc.inertial_number, "pressure": sc.pressure, "dt": sc.nscd.dt,
        "tolerance": sc.nscd.tolerance, "iter_max": sc.nscd.iter_max,
        "compression_steps": comp_steps, "compression_s": t_comp,
        "shear_strain": dstrain, "shear_steps": st.steps, "shear_s": t_shear,
        "steps_per_s": st.steps / t_shear, "ms_per_step": 1e3 * t_shear / st.steps,
        "wall_s_per_unit_strain": t_shear / dstrain,
        "sweeps_mean": st.sweeps_mean, "sweeps_max": st.sweeps_max,
        "cap_fraction": st.cap_fraction, "residual_mean": st.residual_mean,
        "contacts_iterated_mean": st.contacts_mean, "contacts_active_mean": st.active_mean,
        "candidates_mean": st.candidates_mean,
        "updates_per_s_in_run": st.updates / t_shear,
        # local solves per force-bearing contact (r_n > 0) and step: sweeps x iterated / active
        "updates_per_force_bearing_contact": st.updates / (st.steps * st.active_mean),
        "load_average": _load(),
        "sweep_s_per_disk": rates["sweep_s"] / n,
        "sweep": rates, "memory_bytes_per_disk": memory_per_disk(s),
    }


def window_overhead(n: int, strain: float, reps: int = 3, out_every: float = 0.01) -> dict:
    """Cost of the window-pair records (the coordination measured alike): the same
    sheared packing advanced by ``strain`` with every step recorded (track_from =
    -inf, the records cut back after every ``out_every`` strain as the run loop
    does after a frame) and with none (track_from = inf), alternately, ``reps``
    times each. In a run only the steps of the windows record (z_window /
    output_every of the shear steps, 0.5 at the defaults), so its overhead is that
    fraction of the one measured here."""
    import copy
    sc, s = compressed(n)
    h0 = s.params.h_ref + s.wshift[1, 1] - s.wshift[0, 1]
    _set_shear(s, sc, h0)
    s.FS[K.FS_STRAIN] = 0.0
    S.advance(s, 10 ** 9, stage=K.STAGE_SHEAR, strain_stop=0.05)
    times = {"on": [], "off": []}
    records = 0
    for _ in range(reps):
        for mode in ("on", "off"):
            t = copy.deepcopy(s)
            track = -math.inf if mode == "on" else math.inf
            target = t.strain
            t0 = time.perf_counter()
            while t.strain < 0.05 + strain:
                target = min(target + out_every, 0.05 + strain)
                S.advance(t, 10 ** 9, stage=K.STAGE_SHEAR, strain_stop=target, track_from=track)
                if mode == "on":
                    records = max(records, int(t.wcount[0]))
                    t.window_records()
                    t.keep_window_records(math.inf)
            times[mode].append(time.perf_counter() - t0)
    on, off = np.median(times["on"]), np.median(times["off"])
    return {"n": n, "strain": strain, "reps": reps, "seconds_on": times["on"],
            "seconds_off": times["off"], "median_ratio_all_steps": float(on / off),
            "overhead_all_steps": float(on / off - 1.0),
            "overhead_default_run": float(0.5 * (on / off - 1.0)),
            "records_per_window_of_out_every_max": records, "load_average": _load()}


def compressed(n: int):
    """(scene, system) of n disks compressed to the settled state (cached in /tmp)."""
    import pickle
    sc = scene_for(n)
    s = build_system(sc)
    cache = Path(f"/tmp/xval_bench_nscd_state_{n}_{sc.scene_hash()}.pkl")
    if cache.exists():
        s.load_state(pickle.loads(cache.read_bytes()))
    else:
        while S.advance(s, 2000, stage=K.STAGE_COMPRESSION).code != K.RC_SETTLED:
            pass
        cache.write_bytes(pickle.dumps(s.state()))
    return sc, s


def _blocks(x: np.ndarray, nb: int) -> tuple[float, float]:
    b = np.array([c.mean() for c in np.array_split(x, nb)])
    return float(b.mean()), float(b.std(ddof=1) / np.sqrt(nb))


def tolerance_study(n: int, strain: float, configs, steady_from: float = 0.5,
                    blocks: int = 4) -> list[dict]:
    """Same compressed packing sheared with each (tol, relax): cost and mu, phi, z.

    mu = -<s_xy>/<s_yy> of the contact stress (series every 10 steps), phi the
    grains' area over L h, z_raw the force-bearing contacts (r_n > 0) per grain
    (walls included) sampled every 0.01 strain; means over strain >= steady_from
    with block standard errors (``blocks`` blocks).
    """
    rows = []
    for cfg in configs:
        # (tolerance, relax) or a dict of Params attributes
        cfg = dict(cfg) if isinstance(cfg, dict) else {"tol": cfg[0], "relax": cfg[1]}
        sc, s = compressed(n)
        for k, val in cfg.items():
            setattr(s.params, k, val)
        tol, relax = s.params.tol, s.params.relax
        s.params.series_every = 10
        h0 = s.params.h_ref + s.wshift[1, 1] - s.wshift[0, 1]
        _set_shear(s, sc, h0)
        s.FS[K.FS_STRAIN] = 0.0
        S.advance(s, 10 ** 9, stage=K.STAGE_SHEAR, strain_stop=steady_from)
        s.ACC[:] = 0.0
        area = float(np.sum(np.pi * s.rad ** 2))
        ser, zs = [], []
        t0 = time.perf_counter()
        st0 = s.strain
        target = steady_from
        while s.strain < strain:
            target = min(target + 0.01, strain)
            r = S.advance(s, 10 ** 9, stage=K.STAGE_SHEAR, strain_stop=target)
            ser.append(r.series)
            c = s.contacts(active_only=True)
            zs.append((2.0 * np.sum(c["j"] < s.n) + np.sum(c["j"] >= s.n)) / s.n)
        el = time.perf_counter() - t0
        ser = np.vstack(ser)
        sxy, syy = ser[:, K.S_SXY], ser[:, K.S_SYY]
        mus = np.array([-a.mean() / b.mean() for a, b in zip(np.array_split(sxy, blocks),
                                                                np.array_split(syy, blocks))])
        phi = area / (s.params.length * ser[:, K.S_H])
        st = S.SolverStats.from_system(s)
        rows.append({"n": n, "config": cfg, "tolerance": tol, "relax": relax,
                     "iter_min": s.params.iter_min, "extrap_every": s.params.extrap_every,
                     "strain": [steady_from, strain], "load_average": _load(),
                     "wall_s_per_unit_strain": el / (s.strain - st0),
                     "sweeps_mean": st.sweeps_mean, "cap_fraction": st.cap_fraction,
                     "residual_mean": st.residual_mean,
                     "mu": float(mus.mean()), "mu_err": float(mus.std(ddof=1) / np.sqrt(blocks)),
                     "phi": _blocks(phi, blocks)[0], "phi_err": _blocks(phi, blocks)[1],
                     "z_raw": _blocks(np.array(zs), blocks)[0],
                     "z_raw_err": _blocks(np.array(zs), blocks)[1],
                     "h_over_d": float(ser[:, K.S_H].mean() / sc.d)})
        print(json.dumps(rows[-1]), flush=True)
    return rows


# --------------------------------------------------------------------------
# large N from a dense start: a sheared 500-disk state tiled k times in x
# --------------------------------------------------------------------------

def _load() -> list[float]:
    return [round(x, 2) for x in __import__("os").getloadavg()]


@njit(cache=True, parallel=True)
def _launch_probe(coff, ncol, a):
    """ncol prange launches over tiny ranges (the per-colour fork/join cost)."""
    acc = 0.0
    for k in range(ncol):
        for b in prange(coff[k], coff[k + 1]):
            acc += a[b]
    return acc


def tiled_system(base_n: int = 500, k: int = 8, pre_strain: float = 0.02):
    """A System of k * base_n disks: the base system compressed by the normal
    protocol, sheared to ``pre_strain``, then tiled k times in x (L -> k L; grains
    and wall disks replicated and shifted by multiples of L; velocities, wall
    shifts and wall velocities copied; top-wall mass and load scaled by k;
    warm-start impulses zero, list rebuilt on the first step)."""
    sc, b = compressed(base_n)
    h0 = b.params.h_ref + b.wshift[1, 1] - b.wshift[0, 1]
    _set_shear(b, sc, h0)
    b.FS[K.FS_STRAIN] = 0.0
    S.advance(b, 10 ** 9, stage=K.STAGE_SHEAR, strain_stop=pre_strain)
    L = b.params.length
    off = (np.arange(k) * L)[:, None]
    xg = np.mod(b.x[:, 0], L)
    x = np.column_stack([(xg[None, :] + off).ravel(), np.tile(b.x[:, 1], k)])
    wr = np.mod(b.wref[:, 0], L)
    # keep ARCHITECTURE order: bottom wall disks first, then top
    wref_all, wrad_all, wid_all = [], [], []
    for wall in (0, 1):
        m = b.wwall == wall
        wref_all.append(np.column_stack([(wr[m][None, :] + off).ravel(), np.tile(b.wref[m, 1], k)]))
        wrad_all.append(np.tile(b.wrad[m], k))
        wid_all.append(np.full(m.sum() * k, wall, np.int64))
    p = S.Params(**{f: getattr(b.params, f) for f in b.params.__dataclass_fields__})
    p.length = k * L
    p.top_force_y = k * b.params.top_force_y
    p.top_mass = k * b.params.top_mass
    p.settle_scale = k * b.params.settle_scale
    s = S.System(x=x, v=np.tile(b.v, (k, 1)), w=np.tile(b.w, k), rad=np.tile(b.rad, k),
                 inv_m=np.tile(b.inv_m, k), inv_I=np.tile(b.inv_I, k),
                 wref=np.vstack(wref_all), wrad=np.concatenate(wrad_all),
                 wwall=np.concatenate(wid_all), wshift=b.wshift.copy(), wvel=b.wvel.copy(), params=p)
    return sc, s, h0


def packed_state(s: S.System, order: np.ndarray, nparts: int = 0):
    """The engine's sweep data for the contacts ``order`` (theta_step's per-round
    gather, kernels/sweep.py): (cf, cij, body, gather) with gather() redoing it
    (bodies + contacts, what a step pays once per verification round)."""
    n, m = s.n, len(order)
    top_inv = 1.0 / s.params.top_mass
    v, w, wv = s.v.copy(), s.w.copy(), s.wvel.copy()
    cf = np.empty((max(m, 1), SW.NCF))
    cij = np.empty((max(m, 1), 2), np.uint32)
    body = np.empty((n + 2 + nparts, SW.NB))

    def gather():
        SW.pack_bodies(v, w, s.rad, s.inv_m, s.inv_I, wv, top_inv, nparts, body)
        SW.pack_contacts(order, m, s.ci, s.cj, s.ctype, s.cnx, s.cny, s.cwnn, s.cwnt, s.cwtt,
                         s.cinn, s.citt, s.cshift, s.cmu, s.rn, s.rt, n, n, cf, cij, 0)

    rn, rt = s.rn.copy(), s.rt.copy()

    def scatter():
        SW.unpack_bodies(body, v, w, wv, top_inv)
        SW.unpack_impulses(order, m, cf, 0, rn, rt)

    gather()
    return cf, cij, body, gather, scatter


#: include the graph-coloured sweep and the prange-launch probe in sweep_rate_rep
#: (--coloured). Off by default: their many tiny parallel regions leave libgomp's
#: threads slow for the rest of the process (16000 disks, 05:05: block sweep vs
#: serial 1.36-1.68x paired in a fresh process, 0.95x after 300 coloured sweeps),
#: which spoiled every later threaded figure of a benchmark run.
COLOURED = False


def sweep_rate_rep(s: S.System, sweeps: int = 50, repeats: int = 5) -> dict:
    """sweep_rate's timings repeated (minimum kept, load average recorded) plus the
    threading diagnostics: contacts per colour, the serial remainder, the coloured
    sweep on 1 thread, and the fork/join cost of one prange launch."""
    import numba
    nc = s.nc
    idx = np.nonzero(s.cflag[:nc] == F_ITERATED)[0].astype(np.int64)
    niter = len(idx)
    order = idx.copy()
    v, w, wv = s.v.copy(), s.w.copy(), s.wvel.copy()
    rn, rt = s.rn.copy(), s.rt.copy()
    top_inv = 1.0 / s.params.top_mass
    args = (order, niter, s.ci, s.cj, s.ctype, s.cnx, s.cny, s.cwnn, s.cwnt, s.cwtt, s.cinn, s.citt, s.cshift,
            s.cmu, s.rad, s.inv_m, s.inv_I, v, w, wv, top_inv, rn, rt, False, s.params.relax)
    corder = np.empty(niter, np.int64)
    sorder = np.empty(niter, np.int64)
    coff = np.zeros(64, np.int64)
    t = time.perf_counter()
    ncol, ns = colour_contacts(order, niter, s.ci, s.cj, s.ctype, s.n, corder, coff, sorder)
    t_colour = time.perf_counter() - t
    cargs = (corder, coff, ncol, sorder, ns) + args[2:-2] + (s.params.relax,)

    def timed(fn, a, nthreads=None):
        fn(*a)
        best, loads = math.inf, []
        for _ in range(repeats):
            t = time.perf_counter()
            for _ in range(sweeps):
                fn(*a)
            best = min(best, (time.perf_counter() - t) / sweeps)
            loads.append(_load()[0])
        return best, loads

    nthr = numba.config.NUMBA_NUM_THREADS
    # the engine's path (theta_step): the per-round gather to packed rows, then the
    # packed serial sweep; the ceiling is the bare loop on the same packed data
    cf, cij, body, gather, scatter = packed_state(s, order)
    t_gather, _ = timed(lambda: gather(), ())
    t_scatter, _ = timed(lambda: scatter(), ())
    gather()
    t_gs, l_gs = timed(SW.sweep_serial, (cf, cij, body, niter, False, s.params.relax))
    t_bare, _ = timed(bare_loop_packed, (cf, cij, body, niter, 1))
    # the structure-of-arrays reference kernel (the engine's sweep until 12/2026)
    t_soa, l_soa = timed(gs_sweep, args)
    t_bare_soa, _ = timed(bare_loop, (order, niter, s.ci, s.cj, s.ctype, s.cnx, s.cny, v, w, 1))
    t_col, l_col = timed(gs_sweep_coloured, cargs, nthr) if COLOURED else (math.nan, [])
    # (no 1-thread run here: numba.set_num_threads(1) and back to 2 leaves every later
    # parallel call of the process ~10x slower under the tbb layer, measured 03:20 on
    # the 1000-disk state: block sweep 73 us fresh, 688 us after the toggle)
    t_col1 = math.nan
    probe = np.zeros(2 * 64)
    pcoff = np.arange(64, dtype=np.int64) * 2         # 2 items per "colour"
    t_launch, _ = timed(_launch_probe, (pcoff, 60, probe), nthr) if COLOURED else (math.nan, [])
    t_serial_rem, _ = timed(gs_sweep, (sorder, ns) + args[2:])
    # the block sweep of the engine's threaded path: one x-slab per thread
    porder = np.empty(niter, np.int64)
    psorder = np.empty(niter, np.int64)
    poff = np.zeros(nthr + 1, np.int64)
    pns = partition_contacts(order, niter, s.ci, s.cj, s.ctype, s.xh, s.params.length, nthr,
                             porder, poff, psorder)
    # packed as theta_step packs it: the parts in turn, then the serial list
    seq = np.concatenate([porder[:poff[nthr]], psorder[:pns]])
    bcf, bcij, bbody, _, _ = packed_state(s, seq, nthr)
    for t in range(nthr):
        SW.pack_contacts(porder[poff[t]:], poff[t + 1] - poff[t], s.ci, s.cj, s.ctype, s.cnx,
                         s.cny, s.cwnn, s.cwnt, s.cwtt, s.cinn, s.citt, s.cshift, s.cmu, s.rn,
                         s.rt, s.n, s.n + 2 + t, bcf, bcij, poff[t])
    t_blk, l_blk = timed(SW.sweep_packed_blocks, (poff, nthr, niter, bcf, bcij, bbody,
                                                  s.params.relax), nthr)
    # paired, interleaved: serial and block sweep alternately, 20 sweeps each, 15
    # pairs (this VM's second core comes and goes: separate minima drift apart)
    ratios = []
    for _ in range(15):
        t = time.perf_counter()
        for _ in range(20):
            SW.sweep_serial(cf, cij, body, niter, False, s.params.relax)
        a_ = time.perf_counter() - t
        t = time.perf_counter()
        for _ in range(20):
            SW.sweep_packed_blocks(poff, nthr, niter, bcf, bcij, bbody, s.params.relax)
        ratios.append(a_ / (time.perf_counter() - t))
    lo = int(poff[nthr])
    t_blk_rem, _ = timed(SW.sweep_packed, (bcf[lo:niter], bcij[lo:niter], bbody, s.params.relax))
    bargs = (porder, poff, nthr, psorder, pns) + args[2:-2] + (s.params.relax,)
    t_blk_soa, _ = timed(gs_sweep_blocks, bargs, nthr)
    active = int(np.sum(s.rn[idx] > 0))
    per_colour = np.diff(coff[:ncol + 1]).tolist()
    return {"colours": int(ncol), "contacts_per_colour": per_colour,
            "serial_in_coloured": int(ns), "serial_remainder_s": t_serial_rem,
            "colouring_s": t_colour, "threads": nthr, "threading_layer": numba.threading_layer(),
            "prange_launch_s": t_launch / 60,
            "block_sweep_s": t_blk, "block_speedup": t_gs / t_blk,
            "block_speedup_paired": {"median": float(np.median(ratios)), "min": float(min(ratios)),
                                     "max": float(max(ratios)), "pairs": len(ratios)},
            "block_updates_per_s": niter / t_blk, "block_parts": np.diff(poff).tolist(),
            "block_serial": int(pns), "block_serial_s": t_blk_rem, "load_during_block": l_blk,
            "threaded_sweep_s": t_col, "threaded_1thread_sweep_s": t_col1,
            "threaded_speedup": t_gs / t_col, "load_during_serial": l_gs, "load_during_threaded": l_col,
            "iterated": niter, "force_carrying": active, "open_iterated": niter - active,
            "candidates": nc, "sweep_s": t_gs, "updates_per_s": niter / t_gs,
            "sweep_kernel": "kernels/sweep.py sweep_serial (packed rows, the engine's path)",
            "gather_s": t_gather, "scatter_s": t_scatter,
            "gather_in_sweeps": t_gather / t_gs,
            "soa_sweep_s": t_soa, "soa_updates_per_s": niter / t_soa,
            "soa_bare_updates_per_s": niter / t_bare_soa, "soa_ratio_to_bare": t_bare_soa / t_soa,
            "load_during_soa": l_soa, "soa_block_sweep_s": t_blk_soa,
            "threaded_updates_per_s": niter / t_col,
            "bare_updates_per_s": niter / t_bare, "ratio_to_bare": t_bare / t_gs,
            "timing": f"min of {repeats} x {sweeps} sweeps"}


def bench_tiled(k: int, warm_steps: int = 300, steps: int = 300, base_n: int = 500,
                threaded_steps: int = 0) -> dict:
    """bench() for k * base_n disks started from the tiled dense state."""
    load0 = _load()
    sc, s, h0 = tiled_system(base_n, k)
    n = s.n
    S.advance(s, warm_steps, stage=K.STAGE_SHEAR)        # warm start, lists
    s.ACC[:] = 0.0
    st0 = s.strain
    load1 = _load()
    t0 = time.perf_counter()
    S.advance(s, steps, stage=K.STAGE_SHEAR)
    t_run = time.perf_counter() - t0
    st = S.SolverStats.from_system(s)
    dstrain = s.strain - st0
    load2 = _load()
    h = s.params.h_ref + s.wshift[1, 1] - s.wshift[0, 1]
    row = {
        "n": n, "start": f"tiled x{k} from the {base_n}-disk compressed state sheared to strain 0.02, "
                         f"{warm_steps} shear steps unmeasured",
        "length_d": s.params.length / sc.d, "h_d": h / sc.d, "h0_base_d": h0 / sc.d,
        "wall_speed": s.params.wall_speed, "dt": s.params.dt, "tolerance": s.params.tol,
        "iter_max": s.params.iter_max, "relax": s.params.relax,
        "shear_steps": st.steps, "shear_strain": dstrain, "shear_s": t_run,
        "steps_per_s": st.steps / t_run, "ms_per_step": 1e3 * t_run / st.steps,
        "wall_s_per_unit_strain": t_run / dstrain,
        "sweeps_mean": st.sweeps_mean, "sweeps_max": st.sweeps_max,
        "cap_fraction": st.cap_fraction, "residual_mean": st.residual_mean,
        "contacts_iterated_mean": st.contacts_mean, "contacts_active_mean": st.active_mean,
        "candidates_mean": st.candidates_mean, "max_overlap_d": st.max_overlap / sc.d,
        "updates_per_s_in_run": st.updates / t_run,
        "s_per_update_in_run": t_run / st.updates,
        "load_before_after": [load0, load1, load2],
    }
    idx = np.nonzero(s.cflag[:s.nc] == F_ITERATED)[0].astype(np.int64)
    _PACKED[s.n] = packed_state(s, idx)[:3]
    rates = sweep_rate_rep(s)
    row["sweep"] = rates
    row["sweep_s_per_disk"] = rates["sweep_s"] / n
    row["threaded_sweep_s_per_disk"] = rates["threaded_sweep_s"] / n
    row["block_sweep_s_per_disk"] = rates["block_sweep_s"] / n
    row["memory_bytes_per_disk"] = memory_per_disk(s)
    if threaded_steps:
        s.params.threaded = True
        s.params.threaded_min_contacts = 0   # the threaded kernel at every N (the engine
        # falls back to the serial sweep below 8000 iterated contacts)
        s.ACC[:] = 0.0
        st0 = s.strain
        t0 = time.perf_counter()
        S.advance(s, threaded_steps, stage=K.STAGE_SHEAR)
        t_thr = time.perf_counter() - t0
        stt = S.SolverStats.from_system(s)
        row["threaded_run"] = {"kernel": "gs_sweep_blocks (x-slabs)", "threads": __import__("numba").get_num_threads(),
                               "steps": stt.steps, "steps_per_s": stt.steps / t_thr,
                               "wall_s_per_unit_strain": t_thr / (s.strain - st0),
                               "sweeps_mean": stt.sweeps_mean, "cap_fraction": stt.cap_fraction,
                               "load": _load()}
        s.params.threaded = False
    return row


def _rss_bytes() -> int:
    """This process's resident set now (/proc/self/statm)."""
    return int(Path("/proc/self/statm").read_text().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def threaded_probe(k: int, warm_steps: int = 300, steps: int = 30, pairs: int = 3,
                   base_n: int = 500) -> dict:
    """Whole engine steps, serial vs threaded (nscd.threads = 2), alternately on
    copies of one tiled state, in a fresh process: within a benchmark process
    that had timed other kernels the threaded figures came out 0.8-0.9x while a
    fresh process gave 1.3-1.65x at 16000 disks (05:10), so run_tiled calls this
    through a subprocess. Returns ms per step of each and the paired ratios."""
    import copy
    rss0 = _rss_bytes()
    sc, s, _ = tiled_system(base_n, k)
    S.advance(s, warm_steps, stage=K.STAGE_SHEAR)
    # one system with its contact lists, after the warm steps, in a fresh process
    # (the compressed base state and numba's compiled code are in rss0)
    rss1 = _rss_bytes()
    out = {"n": s.n, "serial_ms": [], "threaded_ms": [], "ratio": [],
           "rss_before_bytes": rss0, "rss_system_bytes": rss1 - rss0,
           "rss_bytes_per_disk": (rss1 - rss0) / s.n,
           "array_bytes_per_disk": memory_per_disk(s)}
    for _ in range(pairs):
        ms = []
        for threaded in (False, True):
            t = copy.deepcopy(s)
            t.params = copy.copy(s.params)
            t.params.threaded, t.params.threads = threaded, 2
            t0 = time.perf_counter()
            S.advance(t, steps, stage=K.STAGE_SHEAR)
            ms.append(1e3 * (time.perf_counter() - t0) / steps)
        out["serial_ms"].append(ms[0])
        out["threaded_ms"].append(ms[1])
        out["ratio"].append(ms[0] / ms[1])
    import numba
    out.update(threading_layer=numba.threading_layer(), threads=numba.get_num_threads(),
               median_ratio=float(np.median(out["ratio"])), steps_each=steps,
               threaded_min_contacts=S.Params().threaded_min_contacts, load=_load())
    return out


def _threaded_probe_subprocess(k: int, base_n: int = 500) -> dict:
    import subprocess
    import sys
    p = subprocess.run([sys.executable, __file__, "--threaded-probe", str(k), "--base-n", str(base_n)],
                       capture_output=True, text=True, check=True)
    return json.loads(p.stdout.strip().splitlines()[-1])


def _cache_bytes(level: int) -> int | None:
    """Size of this core's level-``level`` data/unified cache (sysfs), or None."""
    base = Path("/sys/devices/system/cpu/cpu0/cache")
    for d in sorted(base.glob("index*")):
        try:
            if int((d / "level").read_text()) == level and (d / "type").read_text().strip() != "Instruction":
                t = (d / "size").read_text().strip()
                return int(t[:-1]) * {"K": 1024, "M": 1024 ** 2}[t[-1]] if t[-1] in "KM" else int(t)
        except (OSError, ValueError, KeyError):
            continue
    return None


#: packed sweep data of each N of a --tiled run, for the interleaved timing
_PACKED: dict = {}


def interleaved_sweep_times(rounds: int = 15, sweeps: int = 20) -> dict:
    """Serial sweep time per N, the sizes taken in turn round after round (min per
    N): each N's figure sees the same machine conditions, unlike the per-N
    timings taken minutes apart (this VM's speed drifts by +-20 %)."""
    best = {n: math.inf for n in _PACKED}
    for _ in range(rounds):
        for n, (cf, cij, body) in _PACKED.items():
            m = len(cf)
            SW.sweep_serial(cf, cij, body, m, False, 1.0)  # warm (the last N evicted it)
            t = time.perf_counter()
            for _ in range(sweeps):
                SW.sweep_serial(cf, cij, body, m, False, 1.0)
            best[n] = min(best[n], (time.perf_counter() - t) / sweeps)
    per_disk = {n: best[n] / n for n in best}
    per_update = {n: best[n] / len(_PACKED[n][0]) for n in best}
    # bytes one sweep streams: the contact rows, their body indices, the body rows
    wset = {n: int(sum(a.nbytes for a in _PACKED[n])) for n in best}
    v = np.array(list(per_disk.values()))
    u = np.array(list(per_update.values()))
    nn = np.array(list(per_disk), float)
    return {"sweep_s": {str(n): best[n] for n in best},
            "sweep_s_per_disk": {str(n): per_disk[n] for n in per_disk},
            "sweep_s_per_update": {str(n): per_update[n] for n in per_update},
            "working_set_bytes": {str(n): wset[n] for n in wset},
            "l2_bytes_per_core": _cache_bytes(2),
            "spread": float(v.max() / v.min() - 1.0),
            "spread_per_update": float(u.max() / u.min() - 1.0),
            "exponent": float(np.polyfit(np.log(nn), np.log(np.array(list(best.values()))), 1)[0])
            if len(nn) >= 2 else math.nan,
            "rounds": rounds, "sweeps_per_timing": sweeps}


def main_tiled(ks, warm_steps, steps, threaded_steps, out_path=None, base_n: int = 500,
               note: str = "2 cores, other jobs beside it") -> Path:
    rows = []
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = out_path or RESULTS / f"nscd_tiled_{time.strftime('%Y%m%dT%H%M%S')}.json"
    for k in ks:
        r = bench_tiled(k, warm_steps, steps, base_n=base_n, threaded_steps=threaded_steps)
        r["wall_s_per_disk_strain"] = r["wall_s_per_unit_strain"] / r["n"]
        if "threaded_run" in r:
            r["threaded_run"]["wall_s_per_disk_strain"] = r["threaded_run"]["wall_s_per_unit_strain"] / r["n"]
        if threaded_steps:
            r["threaded_probe"] = _threaded_probe_subprocess(k, base_n)
        rows.append(r)
        print(json.dumps({x: r[x] for x in ("n", "steps_per_s", "wall_s_per_unit_strain",
                                            "wall_s_per_disk_strain", "sweeps_mean",
                                            "cap_fraction", "sweep_s_per_disk",
                                            "threaded_sweep_s_per_disk", "block_sweep_s_per_disk",
                                            "memory_bytes_per_disk")}),
              flush=True)
        out = {"benchmark": "nscd_tiled",
               "start_method": f"dense start: the {base_n}-disk scene_for({base_n}) state compressed by the normal "
                               "protocol (cached), sheared to strain 0.02, tiled k times in x "
                               "(L -> kL, grains and wall disks shifted by multiples of L, velocities "
                               "copied, top-wall mass and load x k, warm start zero), then "
                               f"{warm_steps} unmeasured shear steps, {steps} timed steps",
               "machine": {"platform": platform.platform(), "cpu_count": __import__("os").cpu_count(),
                           "threading_env": {k: os.environ.get(k) for k in ("NUMBA_THREADING_LAYER",
                                                                            "OMP_WAIT_POLICY")},
                           "note": note + "; load averages recorded with each timing; sweep timings are minima"},
               "results": rows}
        if len(rows) >= 2:
            nn = np.array([r["n"] for r in rows], float)
            sw = np.array([r["sweep"]["sweep_s"] for r in rows])
            cost = np.array([r["wall_s_per_unit_strain"] for r in rows])
            out["sweep_cost_exponent"] = float(np.polyfit(np.log(nn), np.log(sw), 1)[0])
            out["cost_per_strain_exponent"] = float(np.polyfit(np.log(nn), np.log(cost), 1)[0])
            spd = sw / nn
            out["sweep_s_per_disk_spread"] = float(spd.max() / spd.min() - 1.0)
        path.write_text(json.dumps(out, indent=2) + "\n")
    out["interleaved_serial_sweep"] = interleaved_sweep_times()
    print(json.dumps({"interleaved_serial_sweep": out["interleaved_serial_sweep"]}), flush=True)
    path.write_text(json.dumps(out, indent=2) + "\n")
    print(path)
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--n", default=None, help="comma-separated disk counts")
    ap.add_argument("--strain", type=float, default=None)
    ap.add_argument("--tolerance-study", action="store_true",
                    help="cost and mu, phi, z against (tolerance, relax) on the 600-disk scene")
    ap.add_argument("--iter-min-study", default=None,
                    help="comma-separated iter_min values: cost and mu, phi, z on the 600-disk scene")
    ap.add_argument("--tiled", default=None,
                    help="comma-separated tiling factors k: N = 500 k from a dense tiled start")
    ap.add_argument("--steps", type=int, default=300, help="timed steps (--tiled)")
    ap.add_argument("--warm-steps", type=int, default=300, help="unmeasured steps (--tiled)")
    ap.add_argument("--note", default="2 cores, other jobs beside it",
                    help="what else ran on the machine (written with the results)")
    ap.add_argument("--base-n", type=int, default=500,
                    help="disks of the tiled base state (--tiled, --threaded-probe)")
    ap.add_argument("--threaded-probe", type=int, default=None,
                    help="internal: serial vs threaded engine steps on the tiled state k (JSON line)")
    ap.add_argument("--coloured", action="store_true",
                    help="also time the graph-coloured sweep (--tiled; spoils later threaded timings)")
    ap.add_argument("--threaded-steps", type=int, default=0,
                    help="also time this many full threaded steps (--tiled)")
    ap.add_argument("--window-overhead", action="store_true",
                    help="cost of the window-pair records (every step recorded vs none)")
    a = ap.parse_args(argv)
    if a.window_overhead:
        r = window_overhead(int(a.n or 600), a.strain if a.strain is not None else 0.2)
        RESULTS.mkdir(parents=True, exist_ok=True)
        path = RESULTS / f"nscd_window_overhead_{time.strftime('%Y%m%dT%H%M%S')}.json"
        path.write_text(json.dumps({"benchmark": "nscd_window_overhead", "results": r},
                                   indent=2) + "\n")
        print(json.dumps(r))
        print(path)
        return 0
    if a.threaded_probe is not None:
        print(json.dumps(threaded_probe(a.threaded_probe, base_n=a.base_n)))
        return 0
    if a.tiled:
        global COLOURED
        COLOURED = a.coloured
        main_tiled([int(x) for x in a.tiled.split(",")], a.warm_steps, a.steps, a.threaded_steps,
                   base_n=a.base_n, note=a.note)
        return 0
    if a.iter_min_study:
        # the source used 40 sweeps at least per step; the default is 1 (docs/spec/method.md §3)
        strain = a.strain if a.strain is not None else 3.0
        base = {"tol": 1e-3, "relax": 1.0, "extrap_every": 4}
        configs = [{**base, "iter_min": int(k)} for k in a.iter_min_study.split(",")]
        rows = tolerance_study(600, strain, configs)
        RESULTS.mkdir(parents=True, exist_ok=True)
        path = RESULTS / f"nscd_iter_min_{time.strftime('%Y%m%dT%H%M%S')}.json"
        path.write_text(json.dumps({"benchmark": "nscd_iter_min", "note":
                                    "same compressed 600-disk packing, shear strain "
                                    f"0.5-{strain}, means over blocks of the strain window; "
                                    "timings on 2 shared cores",
                                    "results": rows}, indent=2) + "\n")
        print(path)
        return 0
    if a.tolerance_study:
        strain = a.strain if a.strain is not None else 2.5
        configs = [(1e-3, 1.0), (1e-3, 1.7), (3e-3, 1.7), (1e-2, 1.7), (1e-4, 1.7)]
        rows = tolerance_study(600, strain, configs)
        RESULTS.mkdir(parents=True, exist_ok=True)
        path = RESULTS / f"nscd_tolerance_{time.strftime('%Y%m%dT%H%M%S')}.json"
        path.write_text(json.dumps({"benchmark": "nscd_tolerance", "results": rows}, indent=2) + "\n")
        print(path)
        return 0
    ns = [int(x) for x in a.n.split(",")] if a.n else ([600] if a.quick else
                                                        [500, 1000, 2000, 4000, 8000, 16000])
    strain = a.strain if a.strain is not None else (0.05 if a.quick else 0.2)
    rows = []
    for n in ns:
        r = bench(n, strain)
        rows.append(r)
        print(json.dumps({k: r[k] for k in ("n", "steps_per_s", "wall_s_per_unit_strain",
                                            "sweeps_mean", "cap_fraction",
                                            "updates_per_s_in_run", "sweep_s_per_disk")}),
              flush=True)
    out = {"benchmark": "nscd", "machine": {"platform": platform.platform(),
                                            "cpu_count": __import__("os").cpu_count(),
                                            "note": "2 cores shared with other jobs"},
           "results": rows}
    if len(rows) >= 2:
        nn = np.array([r["n"] for r in rows], float)
        cost = np.array([r["wall_s_per_unit_strain"] for r in rows])
        sw = np.array([r["sweep"]["sweep_s"] for r in rows])
        out["cost_per_strain_exponent"] = float(np.polyfit(np.log(nn), np.log(cost), 1)[0])
        out["sweep_cost_exponent"] = float(np.polyfit(np.log(nn), np.log(sw), 1)[0])
    RESULTS.mkdir(parents=True, exist_ok=True)
    stamp = time.strftime("%Y%m%dT%H%M%S")
    path = RESULTS / f"nscd_{stamp}.json"
    path.write_text(json.dumps(out, indent=2) + "\n")
    print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
