"""The 2D local frictional contact problem on an assembled Delassus operator.

Given ``W`` (2C, 2C), ``q`` (2C,) and ``mu`` (C,), find the relative velocities
``u`` and impulses ``r`` (both (2C,), per contact alpha the normal component
first, ``[2 alpha]``, then the tangential one, ``[2 alpha + 1]``) such that::

    u = W r + q
    u_n >= 0,  r_n >= 0,  u_n r_n = 0                       (Signorini)
    |r_t| <= mu r_n;  |r_t| < mu r_n => u_t = 0;
    u_t != 0 => r_t = -mu r_n sign(u_t)                     (Coulomb)

This is the FCLIB "local" problem with ``spacedim = 2`` (docs/spec/method.md section 3;
see :mod:`nscd.fclib` for the file format). The engine's own NLGS never
assembles ``W``; this module works on an assembled ``W`` so that exported
problems (and problems from other codes) can be re-solved and checked, and it
provides the exact per-contact solve for the engine's non-diagonal wall
blocks (:func:`local_solve`) and the per-contact residual
(:func:`local_residual`).

Units: whatever the caller uses consistently; in the engine ``u`` [m/s],
``r`` [N s/m] (impulse per metre of thickness), ``W`` [m/kg] (an inverse
mass per metre of thickness), ``q`` [m/s].

The Coulomb-complementarity residual (the one number reported for a solution)
----------------------------------------------------------------------------
For one contact with ``u = (u_n, u_t)``, ``r = (r_n, r_t)`` and friction
coefficient ``mu`` define the De Saxce modified velocity
``u_hat = (u_n + mu |u_t|, u_t)``, the Coulomb cone
``K_mu = {(x_n, x_t): |x_t| <= mu x_n}`` and the Euclidean projection
``proj_K`` onto it. The natural-map residual of the contact, with the
contact's own scaling rho = 1 / W_nn (W_nn its diagonal block's normal entry),
in velocity units::

    e_alpha = W_nn || r - proj_K(r - u_hat / W_nn) ||_2   (kernels.local.scaled_residual2)

It is zero exactly when (u, r) satisfies Signorini + Coulomb at that contact
(:func:`local_residual` is the same map with rho = 1, used inside the local
solve). The residual of a whole solution is::

    residual = sqrt( sum_alpha e_alpha^2 + ||u - (W r + q)||_2^2 ) / ||q_F||_2

with ``q_F`` the components of q of the contacts that carry or can carry
force (``q_n < 0`` or ``r_n > 0``), floored at 1e-6 ``||q||_2`` and replaced
by 1 when 0. The second term
makes the number also check that the given ``u`` belongs to the given ``r``.
The engine reports the same number per step (its u is W r + q by
construction). Why this form: the natural map and De Saxce's modified velocity
follow FCLIB's merit function (``fclib_merit_local``, MERIT_1, fcmer.c;
implemented there for 3D only, rho = 1, normalised by ``1 + sqrt(||q||)``);
rho = 1 adds impulses to velocities, so its value depends on the unit system,
while rho = 1 / W_nn does not. Normalising by all of q would let the
activation shifts g / (theta dt) of open candidates (84-99 % of ||q||^2 in
plane shear) make the residual read about 4x small.

The NLGS
--------
Contacts are swept in index order; contact alpha sees the others held fixed:
``q_loc = q_alpha + sum_{beta != alpha} W_alpha_beta r_beta``, and its exact
2x2 problem ``u_alpha = W_alpha_alpha r_alpha + q_loc`` is solved by
:func:`local_solve` (the diagonal block is NOT assumed diagonal). Convergence
after sweep k: ``change = ||r^k - r^(k-1)||_2 / ||r^k||_2 <= tol`` (change = 0
when both are zero, i.e. every contact open), or ``max_sweeps`` reached.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numba import njit

from .kernels.local import project_cone  # the one cone projection (engine and FCLIB solver)
from .kernels.local import RES_FLOOR, force_bearing, scaled_residual2  # the one residual (engine and FCLIB)

__all__ = [
    "RESIDUAL_DEFINITION",
    "SolveInfo",
    "solve",
    "residual",
    "local_solve",
    "local_residual",
    "project_cone",
    "nlgs_csr",
    "diagonal_blocks",
]

#: the residual's definition, as recorded with solved problems (FCLIB info) and summaries
RESIDUAL_DEFINITION = (
    "sqrt(sum_a W_nn,a^2 ||r_a - proj_K(r_a - (u_a + mu_a |u_ta| e_n) / W_nn,a)||^2"
    " + ||u - W r - q||^2) / max(||q_F||, 1e-6 ||q||), q_F: q of the contacts with q_n < 0 or r_n > 0,"
    " K = {|r_t| <= mu r_n}, 2-norms (nscd.local_problem.residual)")

_REL_EPS = 1e-12  # relative slack of the branch-consistency checks (round-off level)


# --------------------------------------------------------------------------- kernels
@njit(cache=True)
def local_residual(u_n, u_t, r_n, r_t, mu):
    """Natural-map residual of one contact, ``||r - proj_K(r - u_hat)||_2`` (rho = 1).

    ``u_hat = (u_n + mu |u_t|, u_t)`` (De Saxce); zero iff the contact satisfies
    Signorini + Coulomb. Not normalised (see the module docstring for the
    normalised residual of a whole problem).

    Args:
        u_n (float): normal relative velocity [m/s].
        u_t (float): tangential relative velocity [m/s].
        r_n (float): normal impulse [N s/m].
        r_t (float): tangential impulse [N s/m].
        mu (float): friction coefficient [-].

    Returns:
        float: the residual (mixed units, rho = 1).
    """
    z_n = r_n - (u_n + mu * abs(u_t))
    z_t = r_t - u_t
    p_n, p_t = project_cone(z_n, z_t, mu)
    e_n = r_n - p_n
    e_t = r_t - p_t
    return np.sqrt(e_n * e_n + e_t * e_t)


@njit(cache=True)
def _slide_branch(w_nn, w_nt, w_tn, w_tt, q_n, q_t, mu, s):
    """Sliding branch with sign(u_t) = s: returns (ok, r_n, r_t)."""
    den = w_nn - s * mu * w_nt
    if not den > 0.0:
        return False, 0.0, 0.0
    r_n = -q_n / den
    r_t = -s * mu * r_n + 0.0
    u_t = (w_tn - s * mu * w_tt) * r_n + q_t
    tol_u = _REL_EPS * (abs(q_t) + abs(w_tn * r_n) + abs(w_tt * r_t))
    ok = r_n >= 0.0 and s * u_t >= -tol_u
    return ok, r_n, r_t


@njit(cache=True)
def local_solve(w_nn, w_nt, w_tn, w_tt, q_n, q_t, mu):
    """Exact solution of one contact's 2D problem ``u = w r + q`` (Signorini + Coulomb).

    The 2x2 block ``w = [[w_nn, w_nt], [w_tn, w_tt]]`` need not be diagonal
    (a wall that translates in y only gives ``w_nt != 0``). Branches, in order:

    1. open: ``q_n >= 0`` -> ``r = 0`` (then ``u = q``, ``u_n >= 0``);
    2. stick: ``u = 0``, ``r = -w^-1 q``, accepted if ``r_n >= 0`` and
       ``|r_t| <= mu r_n``;
    3. slide with ``sign(u_t) = s``: ``r_t = -s mu r_n``,
       ``u_n = (w_nn - s mu w_nt) r_n + q_n = 0``; accepted if ``r_n >= 0`` and
       ``s u_t >= 0``. The direction opposite to the stick impulse's excess is
       tried first (``s = -sign(r_t_stick)``), then the other one;
    4. if no branch is consistent (only possible when ``w_nn - mu |w_nt| <= 0``
       or the block is not positive definite), the candidate among the above
       with the smallest :func:`local_residual` is returned.

    Consistency checks allow a relative slack of 1e-12 (round-off).

    Args:
        w_nn (float): W block entry (n, n) [m/kg].
        w_nt (float): W block entry (n, t).
        w_tn (float): W block entry (t, n).
        w_tt (float): W block entry (t, t).
        q_n (float): local free normal velocity [m/s] (q plus the other
            contacts' contributions).
        q_t (float): local free tangential velocity [m/s].
        mu (float): friction coefficient [-], >= 0.

    Returns:
        tuple[float, float]: (r_n, r_t) [N s/m].
    """
    # 1. open
    if q_n >= 0.0:
        return 0.0, 0.0
    # 2. stick
    det = w_nn * w_tt - w_nt * w_tn
    have_stick = det != 0.0
    rs_n = 0.0
    rs_t = 0.0
    if have_stick:
        rs_n = (-q_n * w_tt + q_t * w_nt) / det
        rs_t = (-q_t * w_nn + q_n * w_tn) / det
        if rs_n >= 0.0 and abs(rs_t) <= mu * rs_n * (1.0 + _REL_EPS):
            lim = mu * rs_n
            if rs_t > lim:
                rs_t = lim
            elif rs_t < -lim:
                rs_t = -lim
            return rs_n, rs_t
    # 3. slide, preferred direction first
    if have_stick:
        s0 = -1.0 if rs_t > 0.0 else 1.0
    else:
        ut0 = q_t - w_tn * q_n / w_nn if w_nn != 0.0 else q_t
        s0 = 1.0 if ut0 >= 0.0 else -1.0
    ok1, a_n, a_t = _slide_branch(w_nn, w_nt, w_tn, w_tt, q_n, q_t, mu, s0)
    if ok1:
        return a_n, a_t
    ok2, b_n, b_t = _slide_branch(w_nn, w_nt, w_tn, w_tt, q_n, q_t, mu, -s0)
    if ok2:
        return b_n, b_t
    # 4. no consistent branch: least-residual candidate
    best_n = 0.0
    best_t = 0.0
    best = local_residual(q_n, q_t, 0.0, 0.0, mu)
    cand_n = np.empty(3)
    cand_t = np.empty(3)
    ncand = 0
    if have_stick:
        pn, pt = project_cone(rs_n, rs_t, mu)
        cand_n[ncand] = pn
        cand_t[ncand] = pt
        ncand += 1
    if w_nn - s0 * mu * w_nt > 0.0:
        cand_n[ncand] = a_n
        cand_t[ncand] = a_t
        ncand += 1
    if w_nn + s0 * mu * w_nt > 0.0:
        cand_n[ncand] = b_n
        cand_t[ncand] = b_t
        ncand += 1
    for k in range(ncand):
        rn = cand_n[k]
        rt = cand_t[k]
        e = local_residual(w_nn * rn + w_nt * rt + q_n, w_tn * rn + w_tt * rt + q_t, rn, rt, mu)
        if e < best:
            best = e
            best_n = rn
            best_t = rt
    return best_n, best_t


@njit(cache=True)
def diagonal_blocks(indptr, indices, data, out):
    """Extract the 2x2 diagonal blocks of a CSR matrix with 2 rows per contact.

    Args:
        indptr (np.ndarray): (2C + 1,) int CSR row pointers.
        indices (np.ndarray): (nnz,) int CSR column indices.
        data (np.ndarray): (nnz,) float64 CSR values.
        out (np.ndarray): (C, 4) float64, filled with (w_nn, w_nt, w_tn, w_tt)
            per contact (entries absent from the pattern are 0; duplicates add).
    """
    n_c = out.shape[0]
    for a in range(n_c):
        for b in range(4):
            out[a, b] = 0.0
        for row in range(2 * a, 2 * a + 2):
            for k in range(indptr[row], indptr[row + 1]):
                col = indices[k]
                if col == 2 * a or col == 2 * a + 1:
                    out[a, 2 * (row - 2 * a) + (col - 2 * a)] += data[k]


@njit(cache=True)
def nlgs_csr(indptr, indices, data, q, mu, diag, r, tol, max_sweeps):
    """Serial nonlinear Gauss-Seidel on an assembled W (CSR), updating r in place.

    Args:
        indptr (np.ndarray): (2C + 1,) int CSR row pointers of W.
        indices (np.ndarray): (nnz,) int CSR column indices of W.
        data (np.ndarray): (nnz,) float64 CSR values of W.
        q (np.ndarray): (2C,) float64 free velocity [m/s].
        mu (np.ndarray): (C,) float64 friction coefficients [-].
        diag (np.ndarray): (C, 4) float64 diagonal blocks from
            :func:`diagonal_blocks`.
        r (np.ndarray): (2C,) float64 impulses [N s/m]: start value in,
            solution out.
        tol (float): tolerance on the relative change of r per sweep [-].
        max_sweeps (int): sweep cap.

    Returns:
        tuple[int, float, bool]: (sweeps, change, converged), ``change`` the
        last sweep's ``||dr||_2 / ||r||_2``.
    """
    n_c = mu.shape[0]
    sweeps = 0
    change = np.inf
    while sweeps < max_sweeps:
        dr2 = 0.0
        r2 = 0.0
        for a in range(n_c):
            i_n = 2 * a
            i_t = i_n + 1
            u_n = q[i_n]
            for k in range(indptr[i_n], indptr[i_n + 1]):
                u_n += data[k] * r[indices[k]]
            u_t = q[i_t]
            for k in range(indptr[i_t], indptr[i_t + 1]):
                u_t += data[k] * r[indices[k]]
            rn_old = r[i_n]
            rt_old = r[i_t]
            w_nn = diag[a, 0]
            w_nt = diag[a, 1]
            w_tn = diag[a, 2]
            w_tt = diag[a, 3]
            qn_loc = u_n - w_nn * rn_old - w_nt * rt_old
            qt_loc = u_t - w_tn * rn_old - w_tt * rt_old
            rn, rt = local_solve(w_nn, w_nt, w_tn, w_tt, qn_loc, qt_loc, mu[a])
            r[i_n] = rn
            r[i_t] = rt
            dr2 += (rn - rn_old) ** 2 + (rt - rt_old) ** 2
            r2 += rn * rn + rt * rt
        sweeps += 1
        if r2 > 0.0:
            change = np.sqrt(dr2 / r2)
        elif dr2 == 0.0:
            change = 0.0
        else:
            change = np.inf
        if change <= tol:
            return sweeps, change, True
    return sweeps, change, False


@njit(cache=True)
def _scaled_natural_map_sq(u, r, mu, wnn):
    """Sum over contacts of scaled_residual2 (the engine's per-contact term)."""
    total = 0.0
    for a in range(mu.shape[0]):
        total += scaled_residual2(r[2 * a], r[2 * a + 1], u[2 * a], u[2 * a + 1], mu[a], wnn[a])
    return total


@njit(cache=True)
def _force_bearing_q2(q, r):
    """|q_F|^2: q over the contacts with q_n < 0 or r_n > 0 (force_bearing)."""
    total = 0.0
    for a in range(q.shape[0] // 2):
        if force_bearing(q[2 * a], r[2 * a]):
            total += q[2 * a] ** 2 + q[2 * a + 1] ** 2
    return total


# --------------------------------------------------------------------------- Python API
@dataclass(frozen=True)
class SolveInfo:
    """Statistics of one :func:`solve`.

    Attributes:
        sweeps (int): NLGS sweeps done.
        converged (bool): the relative change reached ``tol`` before the cap.
        change (float): last sweep's ``||r^k - r^(k-1)|| / ||r^k||`` [-].
        residual (float): :func:`residual` of the returned (u, r) [-].
    """

    sweeps: int
    converged: bool
    change: float
    residual: float


def _check(W, q, mu):
    """Validate and normalise (W, q, mu) -> (csr float64, q, mu)."""
    if not sp.issparse(W):
        W = sp.csr_matrix(np.asarray(W, dtype=np.float64))
    W = sp.csr_matrix(W, dtype=np.float64)
    W.sum_duplicates()
    W.sort_indices()
    q = np.ascontiguousarray(q, dtype=np.float64).ravel()
    mu = np.ascontiguousarray(mu, dtype=np.float64).ravel()
    n = q.shape[0]
    if n % 2 or W.shape != (n, n) or mu.shape[0] * 2 != n:
        raise ValueError(
            f"shapes do not match a 2D problem: W {W.shape}, q {q.shape}, mu {mu.shape} "
            "(need W (2C, 2C), q (2C,), mu (C,))"
        )
    if not (np.all(np.isfinite(W.data)) and np.all(np.isfinite(q)) and np.all(np.isfinite(mu))):
        raise ValueError("W, q and mu must be finite")
    if np.any(mu < 0):
        raise ValueError("friction coefficients must be >= 0")
    return W, q, mu


def residual(W, q, mu, u, r) -> float:
    """Normalised Coulomb-complementarity residual of a candidate solution: the
    one definition of the engine's per-step residual (nscd.kernels.step).

    ``sqrt(sum_alpha e_alpha^2 + ||u - (W r + q)||^2) / ||q_F||`` with
    ``e_alpha = W_nn,alpha || r_alpha - proj_K(r_alpha - u_hat_alpha / W_nn,alpha) ||``
    (natural map with rho = 1 / W_nn of the contact's diagonal block, De Saxce
    correction, in velocity units: :func:`nscd.kernels.local.scaled_residual2`)
    and ``q_F`` the components of q of the contacts that carry or can carry
    force, ``q_n < 0 or r_n > 0`` (:func:`nscd.kernels.local.force_bearing`;
    open candidates, whose q_n may hold a large activation shift, stay out),
    floored at ``RES_FLOOR ||q||`` (1e-6: a problem whose force-bearing contacts
    have q ~ 0 would divide round-off by round-off) and replaced by 1 when 0. Independent of the unit of mass
    (W -> W / k, r -> k r leaves it unchanged).

    Args:
        W: (2C, 2C) Delassus operator, scipy.sparse or dense [m/kg].
        q (np.ndarray): (2C,) free velocity [m/s].
        mu (np.ndarray): (C,) friction coefficients [-].
        u (np.ndarray): (2C,) relative velocities [m/s].
        r (np.ndarray): (2C,) impulses [N s/m].

    Returns:
        float: the residual [-] (the same in any consistent units).
    """
    W, q, mu = _check(W, q, mu)
    u = np.ascontiguousarray(u, dtype=np.float64).ravel()
    r = np.ascontiguousarray(r, dtype=np.float64).ravel()
    if u.shape != q.shape or r.shape != q.shape:
        raise ValueError(f"u {u.shape} and r {r.shape} must have the shape of q {q.shape}")
    mismatch = u - (W @ r + q)
    diag = np.zeros((mu.shape[0], 4))
    diagonal_blocks(W.indptr.astype(np.int64), W.indices.astype(np.int64), W.data, diag)
    total = _scaled_natural_map_sq(u, r, mu, diag[:, 0]) + float(mismatch @ mismatch)
    qn = max(np.sqrt(_force_bearing_q2(q, r)), RES_FLOOR * float(np.linalg.norm(q)))
    return float(np.sqrt(total) / (qn if qn > 0.0 else 1.0))


def solve(W, q, mu, tol=1e-10, max_sweeps=10000, r0=None):
    """Solve the 2D local frictional contact problem with the serial NLGS.

    Args:
        W: (2C, 2C) Delassus operator, scipy.sparse (any format) or dense;
            per contact the normal row/column first, then the tangential one
            [m/kg].
        q (np.ndarray): (2C,) free velocity [m/s].
        mu (np.ndarray): (C,) friction coefficients [-].
        tol (float): tolerance on the relative change of r per sweep [-].
        max_sweeps (int): sweep cap.
        r0 (np.ndarray | None): (2C,) start impulses [N s/m] (warm start);
            zeros if None. Not modified.

    Returns:
        tuple[np.ndarray, np.ndarray, SolveInfo]: ``u`` (2C,) = W r + q [m/s],
        ``r`` (2C,) [N s/m], and the statistics.
    """
    W, q, mu = _check(W, q, mu)
    n_c = mu.shape[0]
    if r0 is None:
        r = np.zeros(2 * n_c)
    else:
        r = np.array(r0, dtype=np.float64).ravel()
        if r.shape != q.shape:
            raise ValueError(f"r0 {r.shape} must have the shape of q {q.shape}")
    if max_sweeps < 1:
        raise ValueError("max_sweeps must be >= 1")
    indptr = W.indptr.astype(np.int64)
    indices = W.indices.astype(np.int64)
    diag = np.zeros((n_c, 4))
    diagonal_blocks(indptr, indices, W.data, diag)
    sweeps, change, converged = nlgs_csr(
        indptr, indices, W.data, q, mu, diag, r, float(tol), int(max_sweeps)
    )
    u = W @ r + q
    res = residual(W, q, mu, u, r)
    return u, r, SolveInfo(int(sweeps), bool(converged), float(change), res)
