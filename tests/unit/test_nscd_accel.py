"""Aitken extrapolation of the NLGS iterates (nscd/kernels/accel.py)."""
import copy

import numpy as np
import pytest

from nscd import solver as S
from nscd.kernels import layout as K
from nscd.kernels.accel import EXTRAP_GAIN, aitken_gain, extrapolate
from nscd.kernels.sweep import B_II, B_IMX, B_IMY, B_RAD, B_VX, B_VY, B_W, CF_MU, CF_NX, CF_NY, CF_RN, CF_RT, NB, NCF
from tests.unit.test_nscd_solver import _packing


def _rows(rn, rt, mu, nx=None, ny=None):
    m = len(rn)
    cf = np.zeros((m, NCF))
    cf[:, CF_RN], cf[:, CF_RT], cf[:, CF_MU] = rn, rt, mu
    cf[:, CF_NX] = 1.0 if nx is None else nx
    cf[:, CF_NY] = 0.0 if ny is None else ny
    return cf


def _geometric(rho, m=50, seed=0, mu=10.0):
    """Iterates r^k = r* + rho^k e of m contacts (normal impulses well inside a wide cone)."""
    g = np.random.default_rng(seed)
    star_n = 1.0 + g.random(m)
    star_t = 0.1 * g.standard_normal(m)
    en, et = g.standard_normal(m), g.standard_normal(m)
    it = [(star_n + rho ** k * 0.1 * en, star_t + rho ** k * 0.1 * et) for k in range(3)]
    return star_n, star_t, it, np.full(m, mu)


def _no_bodies(m):
    """Contacts between two massless rows (the impulse part of the test only)."""
    cij = np.zeros((m, 2), np.uint32)
    cij[:, 1] = 1
    return cij, np.zeros((2, NB)), np.zeros((2, NB))


def _dots(r0, r1, r2):
    """(d00, d01, d11) of the corrections d0 = r1 - r0, d1 = r2 - r1 (n and t stacked)."""
    d0 = np.concatenate([r1[0] - r0[0], r1[1] - r0[1]])
    d1 = np.concatenate([r2[0] - r1[0], r2[1] - r1[1]])
    return d0 @ d0, d0 @ d1, d1 @ d1


def test_aitken_gain_sums_the_geometric_tail_exactly():
    for rho in (0.5, 0.9, 0.97):
        star_n, star_t, (r0, r1, r2), mu = _geometric(rho)
        g = aitken_gain(*_dots(r0, r1, r2))
        assert abs(g - rho / (1 - rho)) < 1e-9 * (1 + g)
        cf = _rows(r2[0], r2[1], mu)
        cij, bfree, body = _no_bodies(50)
        extrapolate(cf, cij, 50, r2[0] - r1[0], r2[1] - r1[1], g, bfree, body)
        assert np.allclose(cf[:, CF_RN], star_n, atol=1e-12)
        assert np.allclose(cf[:, CF_RT], star_t, atol=1e-12)


def test_aitken_gain_refuses_diverging_oscillating_or_unaligned_corrections():
    for rho in (1.2, -0.8):
        _, _, (r0, r1, r2), _ = _geometric(rho)
        assert aitken_gain(*_dots(r0, r1, r2)) == 0.0
    g = np.random.default_rng(3)
    a, b, c = (1 + g.random((2, 50)) for _ in range(3))   # unrelated corrections
    assert aitken_gain(*_dots(a, b, c)) == 0.0
    # corrections so small that d00 * d11 underflows to 0 (seen in a compression
    # run: a ZeroDivisionError in the kernel): still the exact gain of rho = 1/2
    assert aitken_gain(4e-320, 2e-320, 1e-320) == 1.0
    # a contraction so slow that the tail is capped
    _, _, (r0, r1, r2), _ = _geometric(0.99)
    assert aitken_gain(*_dots(r0, r1, r2)) == EXTRAP_GAIN


def test_recording_sweep_is_the_plain_sweep_plus_the_correction_dots():
    """sweep_record in modes 1 and 2 updates exactly as the plain sweep and
    returns the dot product of the two sweeps' corrections."""
    from nscd.kernels.sweep import sweep_packed, sweep_record
    from tests.unit.test_nscd_sweep import _iterated, _packed
    s = _packing(seed=2)
    s.v[:, 0] += 0.01  # something for the sweeps to resolve
    cf, cij, body = _packed(s, _iterated(s))
    m = len(cf)
    ref_cf, ref_body = cf.copy(), body.copy()
    n1, _ = sweep_packed(ref_cf, cij, ref_body, 1.0)
    r1 = ref_cf[:, [CF_RN, CF_RT]].copy()
    n2, _ = sweep_packed(ref_cf, cij, ref_body, 1.0)
    dn, dt = np.empty(m), np.empty(m)
    a, _, _ = sweep_record(cf, cij, body, 1.0, 1, dn, dt)
    d0 = np.column_stack([dn, dt]).copy()
    b, _, d01 = sweep_record(cf, cij, body, 1.0, 2, dn, dt)
    assert np.array_equal(cf, ref_cf) and np.array_equal(body, ref_body)
    assert a == n1 and b == n2
    d1 = ref_cf[:, [CF_RN, CF_RT]] - r1
    assert np.array_equal(np.column_stack([dn, dt]), d1)
    assert d01 == pytest.approx(float(np.sum(d0 * d1)), rel=1e-12)


def test_extrapolated_impulses_stay_in_the_cone_and_velocities_follow_them():
    """After the jump every impulse is in its Coulomb cone, and the body
    velocities equal the free velocities plus M^-1 H r of the new impulses."""
    rn = np.array([1.0, 1.0, 0.1, 1.0])
    rt = np.array([0.2, -0.25, 0.0, 0.0])
    s1n = np.array([1.0, 1.0, 0.5, 1.0])
    s1t = np.zeros(4)
    ang = np.array([0.3, 1.2, -0.7, 2.0])
    cf = _rows(rn, rt, 0.3, np.cos(ang), np.sin(ang))
    cij = np.array([[0, 1], [1, 2], [0, 2], [2, 3]], np.uint32)   # row 3: a kinematic wall
    g = np.random.default_rng(5)
    bfree = np.zeros((4, NB))
    bfree[:, [B_VX, B_VY, B_W]] = g.standard_normal((4, 3))
    bfree[:3, B_IMX] = bfree[:3, B_IMY] = [1.0, 2.0, 0.5]
    bfree[:3, B_RAD] = [0.01, 0.02, 0.015]
    bfree[:3, B_II] = 2.0 / (bfree[:3, B_RAD] ** 2 / bfree[:3, B_IMX])
    body = bfree.copy()
    body[:, [B_VX, B_VY, B_W]] += 1.0          # stale velocities: must be rebuilt
    extrapolate(cf, cij, 4, s1n, s1t, 10.0, bfree, body)
    rn, rt = cf[:, CF_RN], cf[:, CF_RT]
    assert np.all(rn >= 0.0) and np.all(np.abs(rt) <= 0.3 * rn + 1e-15)
    exp = bfree[:, [B_VX, B_VY, B_W]].copy()
    for a, (i, j) in enumerate(cij):
        n = np.array([np.cos(ang[a]), np.sin(ang[a])])
        t = np.array([-n[1], n[0]])
        p = rn[a] * n + rt[a] * t
        for b, sgn in ((i, 1.0), (j, -1.0)):
            exp[b, 0] += sgn * bfree[b, B_IMX] * p[0]
            exp[b, 1] += sgn * bfree[b, B_IMY] * p[1]
            exp[b, 2] -= bfree[b, B_RAD] * rt[a] * bfree[b, B_II]
    assert np.allclose(body[:, [B_VX, B_VY, B_W]], exp, rtol=0, atol=1e-12)


def _step(s0, tol, every, iter_max=10 ** 5):
    s = copy.deepcopy(s0)
    s.params = copy.copy(s0.params)
    s.params.tol, s.params.iter_max, s.params.iter_min = tol, iter_max, 1
    s.params.relax, s.params.extrap_every = 1.0, every
    s.rn[:] = 0.0
    s.rt[:] = 0.0
    S.advance(s, 1)
    return s


def test_extrapolation_shortens_the_solve_and_reaches_the_same_solution():
    """One cold-started step of a loaded frictional packing: with extrapolation
    every 4 sweeps the solve needs far fewer sweeps to the same criterion, ends
    with a residual of the same size, and converges tightly to the same
    determinate quantities (top-wall velocity, grain velocities) as plain
    Gauss-Seidel."""
    s0 = _packing()
    plain, fast = _step(s0, 1e-3, 0), _step(s0, 1e-3, 4)
    assert fast.st[K.ST_CONVERGED] == 1.0
    assert fast.st[K.ST_SWEEPS] < 0.6 * plain.st[K.ST_SWEEPS], (fast.st[K.ST_SWEEPS],
                                                                plain.st[K.ST_SWEEPS])
    assert fast.st[K.ST_RES] < 3.0 * plain.st[K.ST_RES]
    a, b = _step(s0, 1e-9, 0), _step(s0, 1e-9, 4)
    vscale = np.abs(a.v).max()
    assert np.abs(a.v - b.v).max() < 1e-5 * vscale
    assert abs(a.wvel[1, 1] - b.wvel[1, 1]) < 1e-5 * vscale
    assert b.st[K.ST_RES] < 1e-7


def test_shear_steps_converge_under_the_criterion_with_extrapolation():
    """A few hundred shear steps with the extrapolation solve the contact law as
    well as plain Gauss-Seidel at the same tolerance: the natural-map residual
    of the steps (not the criterion they stop on) is no larger, the share of
    steps at the cap stays small, and the sweeps are far fewer."""
    def run(every):
        s = copy.deepcopy(_packing())
        s.params.relax, s.params.extrap_every, s.params.iter_max = 1.0, every, 200
        s.params.wall_speed = 0.05
        s.wvel[1, 0], s.wvel[0, 0] = 0.05, -0.05
        s.ACC[:] = 0.0
        rec = S.advance(s, 200, stage=K.STAGE_SHEAR).solver_steps
        return rec, S.SolverStats.from_system(s)

    (fast, st), (plain, st0) = run(4), run(0)
    ok = fast[:, K.SS_CONVERGED] == 1.0
    assert ok.sum() >= 190 and st.cap_fraction < 0.05
    assert np.median(fast[ok, K.SS_RES]) < 1.5 * np.median(plain[:, K.SS_RES])
    assert fast[ok, K.SS_RES].max() < 3.0 * plain[:, K.SS_RES].max()
    assert np.median(fast[ok, K.SS_RES]) < 5 * s_tol() and st.sweeps_mean < 0.7 * st0.sweeps_mean


def s_tol():
    return S.Params().tol
