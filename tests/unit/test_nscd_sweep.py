"""The packed sweeps (nscd/kernels/sweep.py, the engine's path) against the
structure-of-arrays reference sweep: the same contact visits and floating-point
operations, so the same bits."""
import numpy as np
import pytest

from nscd.kernels import reference as REF
from nscd.kernels import step as ST
from nscd.kernels import sweep as SW
from nscd.kernels.local import contact_law, solve_block, solve_diagonal
from tests.unit.test_nscd_solver import _packing


@pytest.fixture(scope="module")
def packing():
    s = _packing(seed=2)
    s.v[:, 0] += 0.01  # something for the sweeps to resolve
    return s


def _iterated(s):
    return np.nonzero(s.cflag[:s.nc] == ST.F_ITERATED)[0].astype(np.int64)


def _packed(s, seq, nparts=0, bottom_rows=None):
    n, m = s.n, len(seq)
    top_inv = 1.0 / s.params.top_mass
    body = np.empty((n + 2 + nparts, SW.NB))
    cf = np.empty((m, SW.NCF))
    cij = np.empty((m, 2), np.uint32)
    SW.pack_bodies(s.v, s.w, s.rad, s.inv_m, s.inv_I, s.wvel, top_inv, nparts, body)
    SW.pack_contacts(seq, m, s.ci, s.cj, s.ctype, s.cnx, s.cny, s.cwnn, s.cwnt, s.cwtt, s.cinn,
                     s.citt, s.cshift, s.cmu, s.rn, s.rt, n, n, cf, cij, 0)
    return cf, cij, body


def _soa(s):
    v, w, wv, rn, rt = s.v.copy(), s.w.copy(), s.wvel.copy(), s.rn.copy(), s.rt.copy()
    common = (s.ci, s.cj, s.ctype, s.cnx, s.cny, s.cwnn, s.cwnt, s.cwtt, s.cinn, s.citt,
              s.cshift, s.cmu, s.rad, s.inv_m, s.inv_I, v, w, wv, 1.0 / s.params.top_mass, rn, rt)
    return common, (v, w, wv, rn, rt)


def _unpack(s, seq, cf, body):
    v, w, wv = np.empty_like(s.v), np.empty_like(s.w), s.wvel.copy()
    rn, rt = s.rn.copy(), s.rt.copy()
    SW.unpack_bodies(body, v, w, wv, 1.0 / s.params.top_mass)
    SW.unpack_impulses(seq, len(seq), cf, 0, rn, rt)
    return v, w, wv, rn, rt


def test_contact_type_codes_match_the_step_module():
    assert (SW._T_GRAIN, SW._T_TOP) == (ST.T_GRAIN, ST.T_TOP)


@pytest.mark.parametrize("relax", [1.0, 1.7])
@pytest.mark.parametrize("order_mode", ["forward", "backward", "alternating"])
def test_packed_serial_sweep_is_bitwise_the_reference_sweep(packing, relax, order_mode):
    s = packing
    seq = _iterated(s)
    m = len(seq)
    assert np.sum(s.ctype[seq] == ST.T_TOP) > 3 and s.params.top_mass < np.inf
    cf, cij, body = _packed(s, seq)
    common, ref = _soa(s)
    for k in range(30):
        back = order_mode == "backward" or (order_mode == "alternating" and k % 2 == 1)
        r_old = cf[:, [SW.CF_RN, SW.CF_RT]].copy()
        a = REF.gs_sweep(seq, m, *common, back, relax)
        b = SW.sweep_serial(cf, cij, body, m, back, relax)
        assert a == b  # the convergence sums too
        # which are sum |r_new - r_old|^2 and sum |r_new|^2, normal and tangential
        r_new = cf[:, [SW.CF_RN, SW.CF_RT]]
        assert b[0] == pytest.approx(np.sum((r_new - r_old) ** 2), rel=1e-9, abs=1e-300)
        assert b[1] == pytest.approx(np.sum(r_new ** 2), rel=1e-9)
    got = _unpack(s, seq, cf, body)
    for x, y in zip(ref, got):
        assert np.array_equal(x, y)
    assert np.sum(ref[3][seq] > 0) > 20  # a loaded network


def test_packed_block_sweep_is_bitwise_the_soa_block_sweep(packing):
    s = packing
    seq = _iterated(s)
    m = len(seq)
    nparts = 2
    porder = np.empty(m, np.int64)
    sorder = np.empty(m, np.int64)
    poff = np.zeros(nparts + 1, np.int64)
    ns = ST.partition_contacts(seq, m, s.ci, s.cj, s.ctype, s.xh, s.params.length, nparts, porder,
                               poff, sorder)
    assert min(np.diff(poff)) > 10 and ns > 0
    full = np.concatenate([porder[:poff[nparts]], sorder[:ns]])
    cf, cij, body = _packed(s, full, nparts)
    top_inv = 1.0 / s.params.top_mass
    SW.pack_bodies(s.v, s.w, s.rad, s.inv_m, s.inv_I, s.wvel, top_inv, nparts, body)
    for t in range(nparts):  # bottom-wall contacts of part t on the part's wall row
        SW.pack_contacts(porder[poff[t]:], poff[t + 1] - poff[t], s.ci, s.cj, s.ctype, s.cnx,
                         s.cny, s.cwnn, s.cwnt, s.cwtt, s.cinn, s.citt, s.cshift, s.cmu, s.rn,
                         s.rt, s.n, s.n + 2 + t, cf, cij, poff[t])
    common, ref = _soa(s)
    for _ in range(20):
        a = REF.gs_sweep_blocks(porder, poff, nparts, sorder, ns, *common, 1.7)
        b = SW.sweep_packed_blocks(poff, nparts, m, cf, cij, body, 1.7)
        assert a == b
    got = _unpack(s, full, cf, body)
    for x, y in zip(ref, got):
        assert np.array_equal(x, y)


def test_contact_law_is_the_exact_local_solve_at_relax_one():
    rng = np.random.default_rng(5)
    for _ in range(2000):
        wnn, wtt = rng.uniform(0.5, 2.0, 2)
        wnt = 0.0 if rng.random() < 0.5 else rng.uniform(-0.1, 0.1)
        mu = rng.choice([0.0, 0.3, 1.0])
        un, ut, shift = rng.normal(size=3)
        r0n, r0t = abs(rng.normal()), rng.normal() * 0.1
        un0 = un + shift - (wnn * r0n + wnt * r0t)
        got = contact_law(un, ut, r0n, r0t, shift, wnn, wnt, wtt, 1.0 / wnn, 1.0 / wtt, mu, 1.0)
        if wnt == 0.0:
            want = solve_diagonal(un0, ut - wtt * r0t, wnn, wtt, mu)
            assert np.allclose(got, want, rtol=1e-14, atol=0)
        else:
            want = solve_block(un0, ut - (wnt * r0n + wtt * r0t), wnn, wnt, wtt, mu)
            assert np.allclose(got, want, rtol=1e-14, atol=0)  # mu = 0: -u0_n (1/W_nn)
        rn, rt = contact_law(un, ut, r0n, r0t, shift, wnn, wnt, wtt, 1.0 / wnn, 1.0 / wtt, mu, 1.7)
        assert rn >= 0.0 and abs(rt) <= mu * rn


@pytest.mark.parametrize("mode", [1, 2])
def test_backward_recording_sweep_stays_within_its_rows(packing, mode):
    """The recording sweep run backward (sweep order reversed / alternating with the
    extrapolation) visits rows m-1 .. 0 only, as the plain backward sweep: rows
    past m (the engine's buffers hold stale rows there) are never touched."""
    s = packing
    seq = _iterated(s)
    m = len(seq)
    cf, cij, body = _packed(s, seq)
    extra = 3  # stale rows past m
    cf2 = np.vstack([cf, np.full((extra, SW.NCF), 7.0)])
    cij2 = np.vstack([cij, np.zeros((extra, 2), np.uint32)])
    body2 = body.copy()
    dn, dt = np.zeros(m + extra), np.zeros(m + extra)
    ref = SW.sweep_serial(cf, cij, body, m, True, 1.0)
    got = SW.sweep_serial_record(cf2, cij2, body2, m, True, 1.0, mode, dn, dt)
    assert got[:2] == ref
    assert np.array_equal(cf2[:m], cf) and np.array_equal(body2, body)
    assert np.all(cf2[m:] == 7.0) and np.all(dn[m:] == 0.0)
