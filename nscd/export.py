"""The local frictional contact problem of one step, assembled: W, q, mu, (u, r).

Used by ``--export-fclib`` (FCLIB files via :mod:`nscd.fclib`) and by tests.
The engine never assembles W on its hot path; this module does it once, from
the per-contact arrays the step kernel leaves behind:

* unknowns V = (v_x, v_y, w) of every grain, then the top wall's v_y when it
  is free (the walls' x velocities and the bottom wall are imposed);
* per iterated contact (list order) the rows ``u_n = n . (v_i - v_j)``,
  ``u_t = t . (v_i - v_j) - R_i w_i - R_j w_j`` of H^T (docs/spec/method.md §3);
* ``W = H^T M^-1 H`` (scipy.sparse CSR, 2 per contact, normal first),
  ``q = H^T V_free + (imposed wall velocities) + (s, 0)`` with s the
  activation / restitution shift of the normal law, so the problem is the
  FCLIB one: ``u = W r + q``, ``0 <= u_n _|_ r_n >= 0``, Coulomb on (u_t, r_t).
"""
from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from .kernels import layout as K
from .kernels.step import F_ITERATED, T_BOTTOM, T_GRAIN, T_TOP
from .solver import System, advance

__all__ = ["solve_step_tightly", "assemble", "export_step"]

#: tolerance and cap of the re-solve of an exported step
EXPORT_TOL = 1e-12
EXPORT_ITER_MAX = 200000


def free_velocities(s: System) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(v, w, wall velocities) after the external forces of a step, before contacts."""
    p = s.params
    v = s.v + p.dt * np.asarray(p.gravity)[None, :]
    wv = s.wvel.copy()
    if math.isfinite(p.top_mass):
        wv[1, 1] += p.dt * (p.gravity[1] + p.top_force_y / p.top_mass)
        wv[1, 1] = max(wv[1, 1], -p.vcap)
    return v, s.w.copy(), wv


def solve_step_tightly(s: System, tol: float = EXPORT_TOL,
                       iter_max: int = EXPORT_ITER_MAX) -> tuple[System, tuple]:
    """Run the next step of a copy of ``s`` to a tight tolerance.

    Returns:
        tuple[System, tuple]: the stepped copy (its contact arrays hold the
        step) and the free velocities (v, w, wall velocities) of the step.
    """
    c = copy.deepcopy(s)
    c.params = copy.copy(s.params)
    c.params.tol = tol
    c.params.iter_max = iter_max
    c.params.iter_min = 1
    free = free_velocities(c)
    advance(c, 1, stage=K.STAGE_PLAIN)
    return c, free


def assemble(c: System, free) -> dict:
    """W, q, mu, r, u of the last step of ``c`` (see the module docstring).

    Returns:
        dict: W (2C, 2C) csr [m/kg], q (2C,) [m/s], mu (C,), r (2C,) [N s/m],
        u = W r + q (2C,) [m/s], u_engine (2C,) the engine's end-of-step
        shifted velocities (equal to u up to round-off), contacts (C,) list indices.
    """
    n = c.n
    nc = c.nc
    idx = np.nonzero(c.cflag[:nc] == F_ITERATED)[0]
    C = len(idx)
    top_free = math.isfinite(c.params.top_mass)
    ndof = 3 * n + (1 if top_free else 0)
    inv_mass = np.concatenate([np.repeat(c.inv_m, 2).reshape(n, 2), c.inv_I[:, None]], axis=1).ravel()
    if top_free:
        inv_mass = np.append(inv_mass, 1.0 / c.params.top_mass)
    rows, cols, vals = [], [], []
    qk = np.zeros(2 * C)

    def add(r, col, val):
        rows.append(r)
        cols.append(col)
        vals.append(val)

    for a, cc in enumerate(idx):
        i, j = int(c.ci[cc]), int(c.cj[cc])
        nx, ny = c.cnx[cc], c.cny[cc]
        tx, ty = -ny, nx
        typ = c.ctype[cc]
        rn_, rt_ = 2 * a, 2 * a + 1
        add(rn_, 3 * i, nx), add(rn_, 3 * i + 1, ny)
        add(rt_, 3 * i, tx), add(rt_, 3 * i + 1, ty), add(rt_, 3 * i + 2, -c.rad[i])
        if typ == T_GRAIN:
            add(rn_, 3 * j, -nx), add(rn_, 3 * j + 1, -ny)
            add(rt_, 3 * j, -tx), add(rt_, 3 * j + 1, -ty), add(rt_, 3 * j + 2, -c.rad[j])
        else:
            wk = 0 if typ == T_BOTTOM else 1
            V = free[2][wk]
            if typ == T_TOP and top_free:
                add(rn_, 3 * n, -ny), add(rt_, 3 * n, -ty)
                qk[rn_] -= V[0] * nx
                qk[rt_] -= V[0] * tx
            else:
                qk[rn_] -= V[0] * nx + V[1] * ny
                qk[rt_] -= V[0] * tx + V[1] * ty
        qk[rn_] += c.cshift[cc]
    Ht = sp.csr_matrix((vals, (rows, cols)), shape=(2 * C, ndof))
    W = (Ht @ sp.diags(inv_mass) @ Ht.T).tocsr()
    Vf = np.concatenate([np.column_stack([free[0], free[1]]).ravel(),
                         [free[2][1, 1]] if top_free else []])
    q = Ht @ Vf + qk
    r = np.column_stack([c.rn[idx], c.rt[idx]]).ravel()
    Ve = np.concatenate([np.column_stack([c.v, c.w]).ravel(), [c.wvel[1, 1]] if top_free else []])
    kin_end = qk.copy()  # imposed velocities do not change within a step
    u_engine = Ht @ Ve + kin_end
    mu = c.cmu[idx].copy()
    return {"W": W, "q": q, "mu": mu, "r": r, "u": W @ r + q, "u_engine": u_engine,
            "contacts": idx}


def export_step(s: System, out_dir: Path, k_stage: int) -> Path:
    """Write the local problem of the next step (shear-stage step ``k_stage``) to
    ``out_dir/fclib/step_XXXXXXXX.hdf5`` with the tightly re-solved (u, r).

    The run itself is untouched (the re-solve works on a copy).
    """
    from . import fclib
    from .local_problem import RESIDUAL_DEFINITION, residual

    c, free = solve_step_tightly(s)
    prob = assemble(c, free)
    path = Path(out_dir) / "fclib" / f"step_{k_stage:08d}.hdf5"
    path.parent.mkdir(parents=True, exist_ok=True)
    res = residual(prob["W"], prob["q"], prob["mu"], prob["u"], prob["r"])
    fclib.write_problem(path, prob["W"], prob["q"], prob["mu"], u=prob["u"], r=prob["r"], info={
        "title": "xval nscd plane-shear step",
        "description": f"shear-stage step {k_stage} (global step {s.step}), time {s.time!r} s",
        "math_info": "u = W r + q; W = H^T M^-1 H; per contact (n, t); q includes the "
                     "activation/restitution shift of u_n",
        "step": int(k_stage), "global_step": int(s.step), "dt": float(s.params.dt),
        "solver": "nscd serial NLGS (engine kernels), exact 2x2 local solves",
        "tolerance": float(EXPORT_TOL), "sweeps": int(c.st[K.ST_SWEEPS]),
        "converged": bool(c.st[K.ST_CONVERGED] > 0), "residual": float(res),
        "residual_bound": 1e-8,
        "residual_definition": RESIDUAL_DEFINITION,
    })
    return path
