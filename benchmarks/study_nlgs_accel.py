"""NLGS sweeps per step at a fixed tolerance for the solver options (issue 24 item 2).

Run on demand (not a test)::

    .venv/bin/python benchmarks/study_nlgs_accel.py [--scene headline|quick] [--steps 1500]
        [--configs base,noextrap,...] [--out benchmarks/results/nlgs_accel_<scene>_20261225.json]

The scene is compressed once with the defaults (cached in /tmp), sheared with the
defaults to ``--pre`` strain (cached: the common start state), then each config
(a set of :class:`nscd.solver.Params` attributes over the scene's own) shears the
same start state for ``--steps`` steps. Reported per config: sweeps per step (mean,
median, 90th percentile), the share of steps at the cap, the mean natural-map
residual, contact updates per step, and the wall time per step with the load
(unreliable on the shared machine: the counts are the measure). Counts do not
depend on the load.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import pickle
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from nscd import solver as S  # noqa: E402
from nscd.kernels import layout as K  # noqa: E402
from nscd.simulation import _set_shear, build_system  # noqa: E402
from xval.scene import load_scene  # noqa: E402

#: blocks of the series for the standard errors of mu and phi
BLOCKS = 8

SCENES = {"headline": ROOT / "inputs" / "bench" / "headline.toml",
          "quick": ROOT / "inputs" / "default_quick.toml"}

#: configs: Params attributes over the scene's own (the scene defaults: extrap_every 4)
CONFIGS = {
    "base": {},
    "plain": {"extrap_every": 0},
    "sor1.3": {"relax": 1.3},
    "sor1.5": {"relax": 1.5},
    "rev": {"sweep_order": 1},
    "alt": {"sweep_order": 2},
    "cold": {"warm_start": False},
    "tol1e-4": {"tol": 1e-4},
    "aa5": {"accel": 1, "accel_mem": 5},
    "aa10": {"accel": 1, "accel_mem": 10},
    "aa5e2": {"accel": 1, "accel_mem": 5, "accel_every": 2},
    "nest": {"accel": 2},
    "ord_imp": {"contact_order": 1},
    "ord_up": {"contact_order": 2},
    "ord_down": {"contact_order": 3},
}


def start_state(name: str, pre: float, dt: float | None):
    sc = load_scene(SCENES[name])
    s = build_system(sc)
    if dt is not None:
        s.params.dt = dt
    tag = f"{name}_{sc.scene_hash()[:12]}_{pre}_{dt}_{K.N_IS}_{K.N_FS}_{K.N_ACC}"  # the state layout
    cache = Path(f"/tmp/xval_h2_nlgs_{tag}.pkl")
    if cache.exists():
        d = pickle.loads(cache.read_bytes())
        s.load_state(d["state"])
        s.params.__dict__.update(d["params"])
        return sc, s, d["state"], d["params"]
    while S.advance(s, 2000, stage=K.STAGE_COMPRESSION).code != K.RC_SETTLED:
        pass
    h0 = s.params.h_ref + s.wshift[1, 1] - s.wshift[0, 1]
    _set_shear(s, sc, h0)
    s.FS[K.FS_STRAIN] = 0.0
    S.advance(s, 10 ** 9, stage=K.STAGE_SHEAR, strain_stop=pre)
    st = s.state()
    params = dict(s.params.__dict__)
    cache.write_bytes(pickle.dumps({"state": st, "params": params}))
    return sc, s, st, params


def run_config(sc, s, st0, p0, cfg: dict, steps: int) -> dict:
    s.load_state(st0)
    s.params.__dict__.update(p0)
    for k, v in cfg.items():
        setattr(s.params, k, v)
    s.params.series_every = 10
    s.ACC[:] = 0.0
    load0 = os.getloadavg()[0]
    strain0 = s.strain
    t0 = time.perf_counter()
    r = S.advance(s, steps, stage=K.STAGE_SHEAR)
    el = time.perf_counter() - t0
    cols = S.solver_step_columns(r.solver_steps)
    st = S.SolverStats.from_system(s)
    ser = r.series
    sxy, syy = ser[:, K.S_SXY], ser[:, K.S_SYY]
    out = {"config": cfg, "steps": steps, "sweeps_mean": st.sweeps_mean,
           "cap_fraction": st.cap_fraction, "residual_mean": st.residual_mean,
           "updates_per_step": float(s.ACC[K.A_UPDATES] / max(1.0, s.ACC[K.A_STEPS])),
           "iterated_per_step": float(s.ACC[K.A_ITER] / max(1.0, s.ACC[K.A_STEPS])),
           "wall_s_per_step": el / steps, "load_average": [load0, os.getloadavg()[0]],
           "mu": float(-sxy.mean() / syy.mean()),
           "h_over_d": float(ser[:, K.S_H].mean() / sc.d),
           "strain_span": float(s.strain - strain0)}
    # block means and standard errors (BLOCKS blocks of the series rows)
    mus = np.array([-a.mean() / b.mean() for a, b in zip(np.array_split(sxy, BLOCKS),
                                                            np.array_split(syy, BLOCKS))])
    phi = float(np.sum(np.pi * s.rad ** 2)) / (s.params.length * ser[:, K.S_H])
    phis = np.array([c.mean() for c in np.array_split(phi, BLOCKS)])
    out["mu_err"] = float(mus.std(ddof=1) / np.sqrt(BLOCKS))
    out["phi"] = float(phi.mean())
    out["phi_err"] = float(phis.std(ddof=1) / np.sqrt(BLOCKS))
    out["syy_over_sigma"] = float(syy.mean() / sc.pressure)
    x = cols["sweeps"].astype(float)
    out["sweeps_median"] = float(np.median(x))
    out["sweeps_p90"] = float(np.percentile(x, 90))
    out["max_overlap_d"] = float(cols["max_overlap"].max() / sc.d)
    out["updates_per_s"] = out["updates_per_step"] / out["wall_s_per_step"]
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="headline", choices=sorted(SCENES))
    ap.add_argument("--steps", type=int, default=1500)
    ap.add_argument("--pre", type=float, default=0.3, help="shear strain of the start state")
    ap.add_argument("--dt", type=float, default=None, help="override nscd.dt [s]")
    ap.add_argument("--configs", default=",".join(CONFIGS))
    ap.add_argument("--set", action="append", default=[],
                    help="extra config NAME:attr=val;attr=val (Params attributes)")
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    configs = {k: CONFIGS[k] for k in a.configs.split(",") if k}
    for spec in a.set:
        nm, body = spec.split(":", 1)
        cfg = {}
        for kv in body.split(";"):
            k, v = kv.split("=")
            cfg[k] = (v == "true") if v in ("true", "false") else (int(v) if v.lstrip("-").isdigit() else float(v))
        configs[nm] = cfg
    sc, s, st0, p0 = start_state(a.scene, a.pre, a.dt)
    rows = {}
    for nm, cfg in configs.items():
        rows[nm] = run_config(sc, s, st0, p0, cfg, a.steps)
        print(nm, json.dumps({k: (round(v, 4) if isinstance(v, float) else v)
                              for k, v in rows[nm].items()}), flush=True)
    rec = {"study": "nlgs_accel", "scene": a.scene, "steps": a.steps, "pre_strain": a.pre,
           "dt": s.params.dt, "n": s.n, "configs": rows,
           "machine": {"cpus": os.cpu_count()}}
    if a.out:
        Path(a.out).write_text(json.dumps(rec, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
