"""FCLIB "local" frictional contact problems: write, read, export solved steps.

A local problem is ``u = W r + q`` with Signorini + Coulomb per contact (see
:mod:`nscd.local_problem`); here 2D (``spacedim = 2``), per contact the normal
component first, then the tangential one.

Layout (established from the FCLIB sources, and the Siconos reader)
-------------------------------------------------------------------
Sources read:

- FrictionalContactLibrary/fclib ``src/fclib.h`` (header-only implementation,
  commit b8845f7) and ``src/fclib.c`` (commit 8d03864): ``write_matrix``,
  ``read_matrix``, ``write_local_vectors``, ``read_local_vectors``,
  ``write_problem_info``, ``write_solution``, ``read_nvnunrnl``,
  ``fclib_write_local``, ``fclib_read_local``, ``fclib_write_solution``,
  ``fclib_create_int_attributes_in_info``; struct docs of ``fclib_matrix``,
  ``fclib_local``, ``fclib_info``, ``fclib_solution``.
- siconos/siconos ``numerics/src/FrictionContact/fclib_interface.c``
  (``frictionContact_fclib_read`` -> ``from_fclib_local``: W goes through
  ``SBM_from_csparse`` with block size ``spacedim``; ``numberOfContacts =
  W->m / spacedim``) and ``numerics/src/tools/SparseBlockMatrix.c``
  (``sparseMatrixBegin`` / ``sparseMatrixNext``: the csc / csr / triplet
  iterators).

Every integer is written by ``H5LTmake_dataset_int`` (H5T_NATIVE_INT: int32,
little-endian here) and every real by ``H5LTmake_dataset_double``
(H5T_NATIVE_DOUBLE: float64), as contiguous rank-1 datasets; "scalars" are
rank-1 datasets of shape (1,). Strings are ``H5LTmake_dataset_string``:
scalar datasets of a fixed-length C string type of size ``strlen + 1``,
NULLTERM, ASCII. Names are relative to their group::

    /fclib_local/spacedim           int32 (1,)       2
    /fclib_local/W/                 the Delassus operator, an fclib_matrix:
        nzmax                       int32 (1,)       number of stored entries
        m, n                        int32 (1,)       rows, columns (2C, 2C)
        nz                          int32 (1,)       -1: compressed columns (CSC),
                                                     -2: compressed rows (CSR),
                                                     >= 0: triplet with nz entries
        p                           int32 (n+1,) CSC column pointers | (m+1,) CSR
                                                     row pointers | (nz,) triplet
        i                           int32 (nzmax,)   CSC row indices | CSR column
                                                     indices | (nz,) triplet
        x                           float64 (nzmax,) values ((nz,) for triplet)
        [comment (string), conditioning float64 (1,), determinant float64 (1,),
         rank int32 (1,)]           optional fclib_matrix_info (not written here)
    /fclib_local/vectors/q          float64 (m,)     free velocity
    /fclib_local/vectors/mu         float64 (m / spacedim,)  friction coefficients
    [/fclib_local/V, /fclib_local/R, /fclib_local/vectors/s]  mixed problems only
    /fclib_local/info/              optional fclib_info
        title, description, math_info   strings (each optional)
        attributes                  free; Siconos adds ``numberOfDegreeOfFreedom``
                                    as an int32 (1,) attribute of this group
    /solution/u, /solution/r        float64 (W->n,)  optional (fclib_write_solution;
                                    ``v``, ``l`` only for global / mixed problems)
    [/guesses/number_of_guesses int32 (1,), /guesses/<k>/{u,r}]  not used here

There is no "number of contacts" dataset: readers take ``W->m / spacedim``.

What this module writes: ``nz = -1`` (CSC, CSparse's compressed-column form:
``p`` column pointers, ``i`` row indices), with ``nzmax`` equal to the number
of stored entries (``p[n] == nzmax``) and every diagonal entry stored, even
when zero. Reasons: CSC is the one form that fclib.h, CSparse and the Siconos
iterator read the same way; for triplets fclib.h's comment calls ``p`` the row
indices while Siconos (like CSparse) reads ``i`` as rows and ``p`` as columns.
Siconos' CSC iterator reads the entry at ``p[col]`` when it enters a column,
so an empty column would misplace an entry; a stored diagonal rules that out
(zero values are skipped when Siconos builds its blocks). Like
``fclib_write_local`` the file holds one problem; unlike it, an existing file
at ``path`` is replaced (atomically, via a temporary file).

:func:`read_problem` accepts all three matrix forms (triplets read the CSparse
/ Siconos way: row = ``i``, column = ``p``, duplicates summed), ``spacedim``
2 only, and no mixed (V, R) problems.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np
import scipy.sparse as sp

from nscd.local_problem import RESIDUAL_DEFINITION, SolveInfo, residual, solve

__all__ = [
    "LocalProblem",
    "write_problem",
    "read_problem",
    "export_solved",
    "check_residual",
    "INFO_STRINGS",
]

#: The fclib_info fields stored as string datasets in ``/fclib_local/info``.
INFO_STRINGS = ("title", "description", "math_info")

_INT = np.dtype("<i4")  # H5T_NATIVE_INT on this (little-endian) platform
_REAL = np.dtype("<f8")  # H5T_NATIVE_DOUBLE


@dataclass(frozen=True, eq=False)
class LocalProblem:
    """A 2D FCLIB local problem as read from a file.

    Attributes:
        W (scipy.sparse.csr_matrix): (2C, 2C) Delassus operator [m/kg].
        q (np.ndarray): (2C,) float64 free velocity [m/s].
        mu (np.ndarray): (C,) float64 friction coefficients [-].
        u (np.ndarray | None): (2C,) stored solution velocities [m/s].
        r (np.ndarray | None): (2C,) stored solution impulses [N s/m].
        info (dict): ``title`` / ``description`` / ``math_info`` (str) when
            present, plus the attributes of ``/fclib_local/info`` (numbers as
            Python scalars, strings as str).
    """

    W: sp.csr_matrix
    q: np.ndarray
    mu: np.ndarray
    u: np.ndarray | None = None
    r: np.ndarray | None = None
    info: dict = field(default_factory=dict)

    @property
    def n_contacts(self) -> int:
        """int: number of contacts, ``W.shape[0] / spacedim``."""
        return self.W.shape[0] // 2


# --------------------------------------------------------------------------- helpers
def _write_int(group, name, values):
    group.create_dataset(name, data=np.atleast_1d(np.asarray(values, dtype=_INT)))


def _write_real(group, name, values):
    group.create_dataset(name, data=np.atleast_1d(np.asarray(values, dtype=_REAL)))


def _write_string(group, name, text):
    """A scalar NULLTERM fixed-length ASCII string dataset, as H5LTmake_dataset_string."""
    raw = str(text).encode("ascii", errors="replace")
    tid = h5py.h5t.C_S1.copy()
    tid.set_size(len(raw) + 1)
    tid.set_strpad(h5py.h5t.STR_NULLTERM)
    sid = h5py.h5s.create(h5py.h5s.SCALAR)
    dsid = h5py.h5d.create(group.id, name.encode("ascii"), tid, sid)
    buf = np.array(raw + b"\0", dtype=f"S{len(raw) + 1}")
    dsid.write(h5py.h5s.ALL, h5py.h5s.ALL, buf, mtype=tid)
    dsid.close()


def _read_string(ds) -> str:
    value = ds[()]
    if isinstance(value, np.ndarray):
        value = value.reshape(-1)[0]
    if isinstance(value, bytes):
        return value.split(b"\0", 1)[0].decode("ascii", errors="replace")
    return str(value)


def _write_attr(group, key, value):
    if isinstance(value, (bool, np.bool_)):
        group.attrs.create(key, np.array([int(value)], dtype=_INT))
    elif isinstance(value, (int, np.integer)):
        v = int(value)
        dt = _INT if -(2**31) <= v < 2**31 else np.dtype("<i8")
        group.attrs.create(key, np.array([v], dtype=dt))
    elif isinstance(value, (float, np.floating)):
        group.attrs.create(key, np.array([float(value)], dtype=_REAL))
    elif isinstance(value, str):
        group.attrs[key] = value
    else:
        raise TypeError(f"info[{key!r}]: only str, int, float, bool are stored, got {type(value)}")


def _read_attr(value):
    if isinstance(value, bytes):
        return value.decode("utf-8", errors="replace")
    if isinstance(value, np.ndarray):
        if value.size == 1:
            value = value.reshape(-1)[0]
        else:
            return value.tolist()
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return float(value)
    if isinstance(value, bytes):  # a one-element fixed-length string array
        return value.decode("utf-8", errors="replace")
    return value


def _csc_with_diagonal(W) -> sp.csc_matrix:
    """W as CSC float64, duplicates summed, indices sorted, every diagonal entry stored."""
    coo = sp.coo_matrix(W, dtype=np.float64)
    n = coo.shape[0]
    ar = np.arange(n)
    rows = np.concatenate([coo.row.astype(np.int64), ar])
    cols = np.concatenate([coo.col.astype(np.int64), ar])
    vals = np.concatenate([coo.data, np.zeros(n)])
    csc = sp.csc_matrix((vals, (rows, cols)), shape=coo.shape)  # sums duplicates, keeps zeros
    csc.sort_indices()
    return csc


def _vec(x, n, name):
    a = np.ascontiguousarray(x, dtype=np.float64).ravel()
    if a.shape != (n,):
        raise ValueError(f"{name} has shape {a.shape}, expected ({n},)")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite")
    return a


# --------------------------------------------------------------------------- API
def write_problem(path, W, q, mu, u=None, r=None, info: dict | None = None) -> Path:
    """Write a 2D local problem (and optionally its solution) in the FCLIB layout.

    Args:
        path (str | Path): the file to create (replaced if it exists).
        W: (2C, 2C) Delassus operator, scipy.sparse (any format) or dense;
            per contact the normal row/column first, then the tangential one
            [m/kg]. Stored as CSC (``nz = -1``), see the module docstring.
        q (np.ndarray): (2C,) free velocity [m/s].
        mu (np.ndarray): (C,) friction coefficients [-].
        u (np.ndarray | None): (2C,) solution velocities [m/s]; with ``r``.
        r (np.ndarray | None): (2C,) solution impulses [N s/m]; with ``u``.
        info (dict | None): ``title``, ``description``, ``math_info`` become
            the fclib_info string datasets; any other key becomes an attribute
            of ``/fclib_local/info`` (bool and int as int32 (1,), float as
            float64 (1,), str as a string attribute).

    Returns:
        Path: the path written.

    Raises:
        ValueError: inconsistent shapes, non-finite values, negative mu, or
            only one of u and r given.
        TypeError: an info value of another type.
    """
    path = Path(path)
    if not sp.issparse(W):
        W = sp.csr_matrix(np.asarray(W, dtype=np.float64))
    m, n = W.shape
    if m != n or m % 2:
        raise ValueError(f"W must be square with 2 rows per contact, got {W.shape}")
    n_c = m // 2
    q = _vec(q, m, "q")
    mu = _vec(mu, n_c, "mu")
    if np.any(mu < 0):
        raise ValueError("friction coefficients must be >= 0")
    if (u is None) != (r is None):
        raise ValueError("give both u and r, or neither")
    if u is not None:
        u = _vec(u, m, "u")
        r = _vec(r, m, "r")
    csc = _csc_with_diagonal(W)
    if not np.all(np.isfinite(csc.data)):
        raise ValueError("W must be finite")
    nnz = int(csc.indptr[-1])
    if nnz >= 2**31 or m >= 2**31:
        raise ValueError("W too large for FCLIB's int32 indices")
    info = dict(info or {})

    tmp = path.with_name(path.name + ".part")
    try:
        with h5py.File(tmp, "w") as f:
            g = f.create_group("fclib_local")
            _write_int(g, "spacedim", 2)
            gw = g.create_group("W")
            _write_int(gw, "nzmax", nnz)
            _write_int(gw, "m", m)
            _write_int(gw, "n", n)
            _write_int(gw, "nz", -1)
            _write_int(gw, "p", csc.indptr)
            _write_int(gw, "i", csc.indices[:nnz])
            _write_real(gw, "x", csc.data[:nnz])
            gv = g.create_group("vectors")
            _write_real(gv, "q", q)
            _write_real(gv, "mu", mu)
            if info:
                gi = g.create_group("info")
                for key in INFO_STRINGS:
                    if key in info and info[key] is not None:
                        _write_string(gi, key, info[key])
                for key, value in info.items():
                    if key not in INFO_STRINGS:
                        _write_attr(gi, key, value)
            if u is not None:
                gs = f.create_group("solution")
                _write_real(gs, "u", u)
                _write_real(gs, "r", r)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def _read_matrix(g) -> sp.csr_matrix:
    nzmax = int(g["nzmax"][0])
    m = int(g["m"][0])
    n = int(g["n"][0])
    nz = int(g["nz"][0])
    p = np.asarray(g["p"][()], dtype=np.int64)
    i = np.asarray(g["i"][()], dtype=np.int64)
    x = np.asarray(g["x"][()], dtype=np.float64)
    if nz == -1:
        k = int(p[n])
        if k > nzmax or p.shape[0] != n + 1:
            raise ValueError(f"inconsistent CSC matrix: p[n] = {k}, nzmax = {nzmax}")
        mat = sp.csc_matrix((x[:k], i[:k], p), shape=(m, n))
    elif nz == -2:
        k = int(p[m])
        if k > nzmax or p.shape[0] != m + 1:
            raise ValueError(f"inconsistent CSR matrix: p[m] = {k}, nzmax = {nzmax}")
        mat = sp.csr_matrix((x[:k], i[:k], p), shape=(m, n))
    elif nz >= 0:
        mat = sp.coo_matrix((x[:nz], (i[:nz], p[:nz])), shape=(m, n))
    else:
        raise ValueError(f"unknown fclib_matrix form nz = {nz}")
    out = sp.csr_matrix(mat, dtype=np.float64)
    out.sum_duplicates()
    out.sort_indices()
    return out


def read_problem(path) -> LocalProblem:
    """Read a 2D FCLIB local problem (and its solution, if stored).

    Args:
        path (str | Path): an FCLIB HDF5 file with a ``/fclib_local`` group.

    Returns:
        LocalProblem: W as CSR, q, mu, u and r (None when there is no
        ``/solution``), and the info dict.

    Raises:
        ValueError: no local problem, ``spacedim != 2``, a mixed (V, R)
            problem, or inconsistent sizes.
    """
    with h5py.File(path, "r") as f:
        if "fclib_local" not in f:
            raise ValueError(f"{path}: no /fclib_local group (not an FCLIB local problem)")
        g = f["fclib_local"]
        spacedim = int(g["spacedim"][0])
        if spacedim != 2:
            raise ValueError(f"{path}: spacedim = {spacedim}; only 2D problems are supported")
        if "V" in g or "R" in g:
            raise ValueError(f"{path}: mixed local problems (V, R) are not supported")
        W = _read_matrix(g["W"])
        m, n = W.shape
        if m != n or m % spacedim:
            raise ValueError(f"{path}: W is {W.shape}, not square with {spacedim} rows per contact")
        q = np.asarray(g["vectors/q"][()], dtype=np.float64)
        mu = np.asarray(g["vectors/mu"][()], dtype=np.float64)
        if q.shape != (m,) or mu.shape != (m // spacedim,):
            raise ValueError(f"{path}: q {q.shape} / mu {mu.shape} do not match W {W.shape}")
        info: dict = {}
        if "info" in g:
            gi = g["info"]
            for key in INFO_STRINGS:
                if key in gi:
                    info[key] = _read_string(gi[key])
            for key, value in gi.attrs.items():
                info[key] = _read_attr(value)
        u = r = None
        if "solution" in f and "u" in f["solution"] and "r" in f["solution"]:
            u = np.asarray(f["solution/u"][()], dtype=np.float64)
            r = np.asarray(f["solution/r"][()], dtype=np.float64)
            if u.shape != (n,) or r.shape != (n,):
                raise ValueError(f"{path}: solution u {u.shape} / r {r.shape} do not match W")
    return LocalProblem(W=W, q=q, mu=mu, u=u, r=r, info=info)


def export_solved(
    path,
    W,
    q,
    mu,
    r0=None,
    tol: float = 1e-12,
    max_sweeps: int = 100000,
    residual_bound: float = 1e-8,
    info: dict | None = None,
) -> SolveInfo:
    """Re-solve a step's local problem tightly, then write it with its solution.

    The attributes of ``/fclib_local/info`` record how: ``solver``,
    ``tolerance``, ``sweeps``, ``converged``, ``change``, ``residual`` (see
    :func:`nscd.local_problem.residual`), ``residual_bound`` (the bound the
    stored solution claims) and ``residual_definition``; caller's ``info``
    entries are added (and override the default title / description).

    Args:
        path (str | Path): the file to create (replaced if it exists).
        W: (2C, 2C) Delassus operator [m/kg].
        q (np.ndarray): (2C,) free velocity [m/s].
        mu (np.ndarray): (C,) friction coefficients [-].
        r0 (np.ndarray | None): (2C,) warm start, e.g. the step's impulses [N s/m].
        tol (float): NLGS relative-change tolerance [-].
        max_sweeps (int): NLGS sweep cap.
        residual_bound (float): the stated bound on the stored solution's
            residual [-].
        info (dict | None): extra info entries (see :func:`write_problem`).

    Returns:
        SolveInfo: the statistics of the re-solve. ``residual <= residual_bound``
        is not enforced; it is recorded (``bound_met``) and the caller decides.
    """
    u, r, stats = solve(W, q, mu, tol=tol, max_sweeps=max_sweeps, r0=r0)
    record = {
        "title": "xval nscd local problem",
        "description": "2D rigid-disk plane shear, Moreau-Jean step, components per contact (n, t)",
        "math_info": "W = H^T M^-1 H symmetric positive semi-definite",
        "solver": "nscd.local_problem.solve (serial NLGS, exact 2x2 local solves)",
        "tolerance": float(tol),
        "sweeps": stats.sweeps,
        "converged": stats.converged,
        "change": stats.change,
        "residual": stats.residual,
        "residual_bound": float(residual_bound),
        "bound_met": bool(stats.residual <= residual_bound),
        "residual_definition": (
            RESIDUAL_DEFINITION
        ),
    }
    record.update(info or {})
    write_problem(path, W, q, mu, u=u, r=r, info=record)
    return stats


def check_residual(problem: LocalProblem) -> float:
    """Residual of a read problem's stored solution (u, r).

    Args:
        problem (LocalProblem): from :func:`read_problem`, with a solution.

    Returns:
        float: :func:`nscd.local_problem.residual` of the stored (u, r) [-].

    Raises:
        ValueError: the file has no solution.
    """
    if problem.u is None or problem.r is None:
        raise ValueError("the problem has no stored solution")
    return residual(problem.W, problem.q, problem.mu, problem.u, problem.r)
