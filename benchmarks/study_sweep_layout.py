"""Is the serial sweep's per-update cost set by N, or by the cache? (run on demand; JSON out)

The issue asks for the cost per sweep to be linear in N within 10 % from 500 to
16000 disks. On this machine it is not (about 20-30 %: results/nscd_tiled_*.json,
``interleaved_serial_sweep``). This study separates the causes on the tiled
dense states of bench_nscd.py (N = 500 k), all timings interleaved (each round
times every case in turn; min over rounds):

* ``engine``: the engine's packed sweep (kernels/sweep.py: 88-byte contact rows,
  8-byte body indices, 64-byte body rows);
* ``apart``: the same arithmetic with the impulses out of the contact rows and
  the body velocities apart from the body constants (only 16 + 32 bytes written
  back per contact / body instead of 88 + 64); bitwise the engine's (checked);
* ``float32``: ``apart`` with the contact geometry (normal, Delassus block and
  inverses, shift, mu) stored in float32: a 60-byte contact record; NOT bitwise
  (the largest relative impulse change after the sweeps is reported);
* ``prefix``: the engine's sweep over the first m rows of the largest state,
  m = each smaller N's contact count: the same code on the same arrays, only
  the working set differs.

Usage: .venv/bin/python benchmarks/study_sweep_layout.py [--k 1,4,16,32] [--rounds 15]
"""
from __future__ import annotations

import argparse
import json
import math
import platform
import sys
import time
from pathlib import Path

import numpy as np
from numba import njit

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_nscd as B  # noqa: E402  (tiled states, packing, cache sizes)

from nscd import solver as S  # noqa: E402
from nscd.kernels import layout as K  # noqa: E402
from nscd.kernels import sweep as SW  # noqa: E402
from nscd.kernels.local import contact_law  # noqa: E402
from nscd.kernels.step import F_ITERATED  # noqa: E402

# geometry columns of the apart layouts: the packed row's first 9 (CF_NX .. CF_MU)
_G = SW.CF_RN


@njit(cache=True)
def sweep_apart(g, cij, r, bs, bc, relax):
    """The packed sweep with impulses r (m, 2) and body state bs (v_x, v_y, omega)
    / constants bc (1/m_x, 1/m_y, R, 1/I) in separate arrays; g float64 or float32."""
    num = 0.0
    den = 0.0
    for a in range(g.shape[0]):
        i = cij[a, 0]
        j = cij[a, 1]
        nx = np.float64(g[a, SW.CF_NX])
        ny = np.float64(g[a, SW.CF_NY])
        dvx = bs[i, 0] - bs[j, 0]
        dvy = bs[i, 1] - bs[j, 1]
        rot = bc[i, 2] * bs[i, 2] + bc[j, 2] * bs[j, 2]
        un = dvx * nx + dvy * ny
        ut = -dvx * ny + dvy * nx - rot
        r0n = r[a, 0]
        r0t = r[a, 1]
        mu = np.float64(g[a, SW.CF_MU])
        r1n, r1t = contact_law(un, ut, r0n, r0t, np.float64(g[a, SW.CF_SHIFT]),
                               np.float64(g[a, SW.CF_WNN]), np.float64(g[a, SW.CF_WNT]),
                               np.float64(g[a, SW.CF_WTT]), np.float64(g[a, SW.CF_INN]),
                               np.float64(g[a, SW.CF_ITT]), mu, relax)
        drn = r1n - r0n
        drt = r1t - r0t
        px = drn * nx - drt * ny
        py = drn * ny + drt * nx
        bs[i, 0] += bc[i, 0] * px
        bs[i, 1] += bc[i, 1] * py
        bs[j, 0] -= bc[j, 0] * px
        bs[j, 1] -= bc[j, 1] * py
        if mu != 0.0:
            bs[i, 2] -= bc[i, 2] * drt * bc[i, 3]
            bs[j, 2] -= bc[j, 2] * drt * bc[j, 3]
        r[a, 0] = r1n
        r[a, 1] = r1t
        num += drn * drn + drt * drt
        den += r1n * r1n + r1t * r1t
    return num, den


def states(ks):
    """{N: (cf, cij, body)} of the engine's packed sweep data on each tiled state."""
    out = {}
    for k in ks:
        _, s, _ = B.tiled_system(500, k)
        S.advance(s, 300, stage=K.STAGE_SHEAR)
        idx = np.nonzero(s.cflag[:s.nc] == F_ITERATED)[0].astype(np.int64)
        out[s.n] = B.packed_state(s, idx)[:3]
        print(f"N = {s.n}: {len(idx)} iterated contacts", flush=True)
    return out


def apart(cf, cij, body, dtype=np.float64):
    return (np.ascontiguousarray(cf[:, :_G], dtype=dtype), cij.copy(),
            np.ascontiguousarray(cf[:, _G:]), np.ascontiguousarray(body[:, :4]),
            np.ascontiguousarray(body[:, 4:]))


def check(cf, cij, body, sweeps=20):
    """(apart bitwise equal to the engine?, float32's largest relative impulse change)."""
    e = [cf.copy(), cij, body.copy()]
    a = apart(cf, cij, body)
    f = apart(cf, cij, body, np.float32)
    for _ in range(sweeps):
        SW.sweep_serial(e[0], e[1], e[2], len(cf), False, 1.0)
        sweep_apart(*a, 1.0)
        sweep_apart(*f, 1.0)
    r = e[0][:, _G:]
    same = bool(np.array_equal(r, a[2]) and np.array_equal(e[2][:, :3], a[3][:, :3]))
    scale = np.abs(r).max()
    return same, float(np.abs(f[2] - r).max() / scale)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--k", default="1,4,16,32", help="tiling factors (N = 500 k)")
    ap.add_argument("--rounds", type=int, default=15)
    ap.add_argument("--sweeps", type=int, default=20, help="sweeps per timing")
    a = ap.parse_args(argv)
    data = states([int(x) for x in a.k.split(",")])
    ns = sorted(data)
    big = ns[-1]
    cases = {}
    for n in ns:
        cf, cij, body = data[n]
        m = len(cf)
        cases[("engine", n)] = (m, lambda D=(cf, cij, body, m): SW.sweep_serial(*D, False, 1.0))
        A = apart(cf, cij, body)
        cases[("apart", n)] = (m, lambda A=A: sweep_apart(*A, 1.0))
        F = apart(cf, cij, body, np.float32)
        cases[("float32", n)] = (m, lambda F=F: sweep_apart(*F, 1.0))
        if n != big:  # the first m rows of the largest state
            D = (data[big][0][:m], data[big][1][:m], data[big][2], m)
            cases[("prefix", n)] = (m, lambda D=D: SW.sweep_serial(*D, False, 1.0))
    for _, f in cases.values():
        f()
    best = {key: math.inf for key in cases}
    for _ in range(a.rounds):
        for key, (m, f) in cases.items():
            f()  # warm: the previous case evicted this one's rows from L1 / L2
            t = time.perf_counter()
            for _ in range(a.sweeps):
                f()
            best[key] = min(best[key], (time.perf_counter() - t) / a.sweeps / m)
    checks = {str(n): dict(zip(("apart_bitwise", "float32_max_rel_impulse_change"),
                               check(*data[n]))) for n in ns}
    res = {}
    for variant in ("engine", "apart", "float32", "prefix"):
        per = {n: best[(variant, n)] for n in ns if (variant, n) in best}
        if variant == "prefix":
            per[big] = best[("engine", big)]
        v = np.array(list(per.values()))
        res[variant] = {"s_per_update": {str(n): per[n] for n in per},
                        "spread": float(v.max() / v.min() - 1.0)}
    wset = {str(n): int(sum(x.nbytes for x in data[n])) for n in ns}
    out = {"benchmark": "nscd_sweep_layout", "rounds": a.rounds, "sweeps_per_timing": a.sweeps,
           "machine": {"platform": platform.platform(), "cpu_count": __import__("os").cpu_count(),
                       "l2_bytes_per_core": B._cache_bytes(2), "l3_bytes": B._cache_bytes(3)},
           "contacts": {str(n): len(data[n][0]) for n in ns}, "engine_working_set_bytes": wset,
           "variants": res, "checks": checks}
    for variant, r in res.items():
        print(variant, " ".join(f"{n}: {1e9 * t:.2f} ns" for n, t in r["s_per_update"].items()),
              f"spread {100 * r['spread']:.0f} %", flush=True)
    B.RESULTS.mkdir(parents=True, exist_ok=True)
    path = B.RESULTS / f"nscd_sweep_layout_{time.strftime('%Y%m%dT%H%M%S')}.json"
    path.write_text(json.dumps(out, indent=2) + "\n")
    print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
