"""NSCD kernels: exact local Coulomb solves and cell-grid detection."""
import numpy as np
import pytest

from nscd.kernels.detection import brute_force_list, build_list, transfer_impulses
from nscd.kernels.local import natural_map_residual2, project_cone, solve_block, solve_diagonal


def _check_coulomb(un0, ut0, W, mu, rn, rt, tol=1e-10):
    """Signorini-Coulomb conditions of (u, r), u = u0 + W r."""
    un = un0 + W[0, 0] * rn + W[0, 1] * rt
    ut = ut0 + W[1, 0] * rn + W[1, 1] * rt
    scale = max(abs(un0), abs(ut0), 1e-300)
    assert rn >= 0.0
    assert un >= -tol * scale
    assert abs(rn * un) <= tol * scale * max(rn, 1e-300)
    assert abs(rt) <= mu * rn * (1 + 1e-12) + 1e-300
    if rn > 0 and abs(rt) < mu * rn * (1 - 1e-9):
        assert abs(ut) <= tol * scale          # stick
    elif rn > 0:
        assert rt * ut <= tol * scale * abs(rt)  # slide opposes u_t
    return un, ut


def test_local_block_solve_satisfies_coulomb_law_on_random_wall_blocks():
    rng = np.random.default_rng(3)
    n_stick = n_slide = n_open = 0
    for _ in range(3000):
        m, M, R = rng.uniform(0.1, 2), rng.uniform(0.5, 50), rng.uniform(0.005, 0.02)
        I = 0.5 * m * R * R
        phi = rng.uniform(0, 2 * np.pi)
        nx, ny = np.cos(phi), np.sin(phi)
        W = np.array([[1 / m + ny * ny / M, ny * nx / M], [ny * nx / M, 1 / m + R * R / I + nx * nx / M]])
        mu = rng.choice([0.0, 0.1, 0.29, 1.0])
        un0, ut0 = rng.normal(size=2)
        rn, rt = solve_block(un0, ut0, W[0, 0], W[0, 1], W[1, 1], mu)
        _check_coulomb(un0, ut0, W, mu, rn, rt)
        res = natural_map_residual2(rn, rt, un0 + W[0, 0] * rn + W[0, 1] * rt,
                                    ut0 + W[1, 0] * rn + W[1, 1] * rt, mu, 1 / W[0, 0])
        assert res <= 1e-20 * max(1.0, rn * rn)
        if rn == 0:
            n_open += 1
        elif abs(rt) < mu * rn * (1 - 1e-9):
            n_stick += 1
        else:
            n_slide += 1
    assert n_open > 100 and n_stick > 100 and n_slide > 100  # every branch exercised


def test_diagonal_solve_equals_block_solve_when_wnt_is_zero():
    rng = np.random.default_rng(4)
    for _ in range(500):
        wnn, wtt = rng.uniform(0.5, 2, 2)
        un0, ut0 = rng.normal(size=2)
        mu = rng.uniform(0, 1)
        a = solve_diagonal(un0, ut0, wnn, wtt, mu)
        b = solve_block(un0, ut0, wnn, 0.0, wtt, mu)
        assert np.allclose(a, b, rtol=1e-13, atol=1e-15)
        _check_coulomb(un0, ut0, np.diag([wnn, wtt]), mu, *a)


def test_cone_projection_is_a_projection():
    rng = np.random.default_rng(5)
    for _ in range(500):
        r = rng.normal(size=2)
        mu = rng.uniform(0.05, 2)
        p = np.array(project_cone(r[0], r[1], mu))
        assert abs(p[1]) <= mu * p[0] + 1e-14
        assert np.allclose(project_cone(p[0], p[1], mu), p)
        # optimality: (r - p) . (k - p) <= 0 for cone points k
        for _ in range(5):
            kn = rng.uniform(0, 3)
            k = np.array([kn, rng.uniform(-mu * kn, mu * kn)])
            assert np.dot(r - p, k - p) <= 1e-12


def test_false_residual_is_positive():
    # a sticking impulse with a sliding velocity is not a solution
    assert natural_map_residual2(1.0, 0.0, 0.0, 0.5, 0.3, 1.0) > 1e-3


@pytest.mark.parametrize("seed", [0, 1])
def test_cell_list_matches_brute_force(seed):
    rng = np.random.default_rng(seed)
    L = 0.31
    n = 300
    x = np.column_stack([rng.uniform(-0.5, 1.5, n) * L, rng.uniform(0.0, 0.3, n)])
    rad = rng.uniform(0.005, 0.01, n)
    nw = 20
    wpos = np.column_stack([np.arange(nw) * L / nw + 7 * L, np.zeros(nw)])  # x outside [0, L)
    wrad = np.full(nw, 0.004)
    dver = 0.0015
    ref = brute_force_list(x, rad, wpos, wrad, L, dver)
    ci = np.zeros(10, np.int64)
    cj = np.zeros(10, np.int64)
    cnt = build_list(x, rad, wpos, wrad, L, dver, ci, cj)
    assert cnt == len(ref) and cnt > 10
    ci = np.zeros(cnt, np.int64)
    cj = np.zeros(cnt, np.int64)
    assert build_list(x, rad, wpos, wrad, L, dver, ci, cj) == cnt
    assert np.array_equal(np.column_stack([ci, cj]), ref)
    assert np.any(cj >= n)  # wall candidates present


def test_small_period_uses_minimum_image_without_duplicates():
    L = 0.05  # fewer than 3 cells: one column, minimum image
    x = np.array([[0.001, 0.0], [0.049, 0.0], [0.025, 0.0]])
    rad = np.full(3, 0.0009)
    ref = brute_force_list(x, rad, np.zeros((0, 2)), np.zeros(0), L, 0.001)
    ci = np.zeros(8, np.int64)
    cj = np.zeros(8, np.int64)
    cnt = build_list(x, rad, np.zeros((0, 2)), np.zeros(0), L, 0.001, ci, cj)
    assert cnt == 1 and np.array_equal(ref, [[0, 1]]) and (ci[0], cj[0]) == (0, 1)


def test_transfer_keeps_impulses_of_surviving_pairs():
    ci_old = np.array([0, 0, 1, 2], np.int64)
    cj_old = np.array([1, 3, 2, 3], np.int64)
    rn_old = np.array([1.0, 2.0, 3.0, 4.0])
    rt_old = -rn_old
    ci = np.array([0, 1, 1, 2], np.int64)
    cj = np.array([3, 2, 3, 3], np.int64)
    rn = np.full(4, 9.0)
    rt = np.full(4, 9.0)
    assert transfer_impulses(ci_old, cj_old, rn_old, rt_old, 4, ci, cj, rn, rt, 4) == 3
    assert np.array_equal(rn, [2.0, 3.0, 0.0, 4.0]) and np.array_equal(rt, [-2.0, -3.0, 0.0, -4.0])


def test_numba_cache_is_versioned_by_the_kernel_sources(tmp_path, monkeypatch):
    """numba keys its cache on a function's own file only: a change in a callee
    module must never let an old kernel load. kernels.use_versioned_cache points
    the cache at a directory per version of the sources (and leaves a cache under
    NUMBA_CACHE_DIR alone, so that is unset here)."""
    import numba

    from nscd.kernels import use_versioned_cache
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setattr(numba.config, "CACHE_DIR", numba.config.CACHE_DIR)
    src = [tmp_path / "a.py", tmp_path / "b.py"]
    for f in src:
        f.write_text("x = 1\n")
    root = tmp_path / "__pycache__"
    root.mkdir()
    (root / "a.f-3.py311.nbi").write_text("i")                 # the former flat cache
    (root / "a.cpython-311.pyc").write_text("p")
    d1 = use_versioned_cache(src, root, (root,))
    assert d1.parent == root and d1.name.startswith("numba-") and numba.config.CACHE_DIR == str(d1)
    assert sorted(p.name for p in root.iterdir()) == ["a.cpython-311.pyc", d1.name]
    (d1 / "a.f-3.py311.nbi").write_text("i")
    assert use_versioned_cache(src, root, (root,)) == d1          # unchanged sources: kept
    assert (d1 / "a.f-3.py311.nbi").exists()
    src[1].write_text("x = 2\n")                                 # the callee changed
    d2 = use_versioned_cache(src, root, (root,))
    assert d2 != d1 and not d1.exists() and numba.config.CACHE_DIR == str(d2)
    assert (root / "a.cpython-311.pyc").exists()
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "mine"))
    assert use_versioned_cache(src, root, (root,)) is None


def test_importing_the_kernels_starts_the_threading_layer():
    """A cached serial kernel that calls a parallel one (advance -> the block
    sweep) links against the threading layer's symbols when it is loaded, and
    loading it does not start the layer: one-core sweep jobs (nscd.threads = 1,
    never asking for the thread count) died loading the cached engine ("Symbol
    not found: allocate_sched" / SIGSEGV). Importing nscd.kernels starts it, in
    a fresh process (this one may have started it already)."""
    import subprocess
    import sys
    code = ("import nscd.kernels\n"
            "from numba.np.ufunc import parallel as par\n"
            "print(par._is_initialized)\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == "True"
