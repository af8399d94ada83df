"""Solver control: failure diagnostics, convergence in the tolerance, list rebuilds."""
import numpy as np
import pytest

from nscd import solver as S
from xval.engine_api import PhysicalFailure

RHO = 1000.0


def two_disks(V=1.0, **kw):
    p = S.Params(dt=1e-3, dver=0.002, length=10.0, **kw)
    return S.make_system([[1.0, 0.0], [1.03, 0.0]], [0.01, 0.01], RHO, p,
                         v=[[V, 0.0], [-V, 0.0]])


def test_interpenetration_beyond_the_bound_stops_with_a_diagnostic():
    s = two_disks(V=5.0, activation="closed", overlap_limit=1e-4)
    with pytest.raises(PhysicalFailure, match=r"interpenetration .* bodies 0 and 1 at step \d+"):
        S.advance(s, 100)


def test_runaway_velocity_stops_with_a_diagnostic():
    s = two_disks(V=5.0, vel_limit=1.0)
    with pytest.raises(PhysicalFailure, match=r"runaway velocity 5 m/s of grain 0 at step 1"):
        S.advance(s, 10)


def test_nan_stops_with_a_diagnostic():
    s = two_disks()
    s.v[1, 0] = np.nan
    with pytest.raises(PhysicalFailure, match=r"non-finite .* grain 1 at step 1"):
        S.advance(s, 10)


def test_nan_of_the_top_wall_is_named_in_the_diagnostic():
    p = S.Params(dt=1e-3, dver=0.002, length=10.0, top_mass=1.0, top_force_y=-1.0)
    s = S.make_system([[1.0, 0.5]], [0.01], RHO, p, wall_centres=[[1.0, 0.7]],
                      wall_radius=0.01, wall_id=[1])
    s.wvel[1, 1] = np.nan
    with pytest.raises(PhysicalFailure, match=r"non-finite .* of the top wall at step 1"):
        S.advance(s, 10)


def _packing(seed=0):
    """A loaded frictional packing between rough walls (a few hundred steps of
    compression of a small random sample)."""
    from nscd.simulation import build_system
    from xval.scene import load_scene
    from tests.conftest import INPUTS
    sc = load_scene(INPUTS / "default_quick.toml", ["particles.n=60", "geometry.height=10"])
    s = build_system(sc)
    from nscd.kernels import layout as K
    S.advance(s, 20000, stage=K.STAGE_COMPRESSION)  # until settled
    return s


def test_solution_converges_as_the_tolerance_shrinks():
    """One step of a settled, loaded packing, cold-started, at decreasing tolerance:
    the natural-map residual falls about linearly with the tolerance, and so does
    the error of the top wall's end-of-step velocity (a determinate quantity; the
    individual frictional impulses of a jammed packing are not unique, so they
    are not compared)."""
    import copy
    from nscd.kernels import layout as K
    s0 = _packing()
    assert s0.st[K.ST_NACTIVE] > 40  # 60 grains, loaded

    def solve(tol):
        s = copy.deepcopy(s0)
        s.params = copy.copy(s0.params)
        s.params.tol, s.params.iter_max, s.params.iter_min = tol, 10 ** 6, 1
        s.rn[:] = 0.0
        s.rt[:] = 0.0
        S.advance(s, 1)
        return s.st[K.ST_RES], s.st[K.ST_SWEEPS], s.wvel[1, 1], s.v.copy()

    res_ref, _, vy_ref, v_ref = solve(1e-9)
    tols = [1e-2, 1e-3, 1e-4, 1e-5]
    out = [solve(t) for t in tols]
    res = [o[0] for o in out]
    sweeps = [o[1] for o in out]
    assert all(b < a for a, b in zip(res, res[1:])), res
    slope = np.polyfit(np.log(tols), np.log(res), 1)[0]
    assert 0.7 < slope < 1.5, (res, slope)
    assert res_ref < 1e-7 and res[-1] < 1e-4
    assert sweeps == sorted(sweeps)
    verr = [np.abs(o[3] - v_ref).max() for o in out]
    assert verr[-1] < 0.1 * verr[0], verr


def test_fixed_and_adaptive_rebuilds_agree_on_a_packing():
    """The list rebuild mode changes cost, not physics, when d_ver is not crossed."""
    import copy
    s0 = _packing()
    a = copy.deepcopy(s0)
    b = copy.deepcopy(s0)
    b.params = copy.copy(s0.params)
    b.params.rebuild, b.params.n_ver = "fixed", 5
    S.advance(a, 200)
    S.advance(b, 200)
    assert b.IS[3] > a.IS[3]  # more rebuilds in fixed mode
    assert np.allclose(a.x, b.x, rtol=0, atol=1e-9) and np.allclose(a.v, b.v, rtol=0, atol=1e-6)


def test_threaded_coloured_sweep_agrees_with_the_serial_sweep():
    """Same step of a settled frictional pile, solved tightly by the serial
    reference and by the graph-coloured threaded sweep: the same end-of-step
    velocities (the colouring reorders the sweep, so not bit for bit)."""
    import copy
    from nscd.kernels import layout as K
    from tests.unit.test_nscd_gravity import _pile
    s0 = _pile(n=30, seed=4)
    S.advance(s0, 1500)
    s0.v[:, 0] += 0.01  # a perturbation for the step to resolve

    def solve(threaded):
        s = copy.deepcopy(s0)
        s.params = copy.copy(s0.params)
        s.params.tol, s.params.iter_max, s.params.threaded = 1e-11, 10 ** 5, threaded
        s.params.threaded_min_contacts = 0  # the threaded kernel even on a small pile
        S.advance(s, 1)
        return s

    a, b = solve(False), solve(True)
    assert a.st[K.ST_CONVERGED] == 1.0 and b.st[K.ST_CONVERGED] == 1.0
    assert a.st[K.ST_NACTIVE] > 15
    assert b.st[K.ST_RES] < 1e-9
    vs = 0.01
    assert np.allclose(a.v, b.v, rtol=0, atol=1e-7 * vs)
    assert np.allclose(a.w * a.rad, b.w * b.rad, rtol=0, atol=1e-7 * vs)


def test_colouring_separates_contacts_sharing_a_grain():
    from nscd.kernels.reference import colour_contacts
    from nscd.kernels.step import T_TOP
    s = _packing()
    nc = s.nc
    order = np.arange(nc, dtype=np.int64)
    corder = np.empty(nc, np.int64)
    sorder = np.empty(nc, np.int64)
    coff = np.zeros(64, np.int64)
    ncol, ns = colour_contacts(order, nc, s.ci, s.cj, s.ctype, s.n, corder, coff, sorder)
    assert 2 < ncol < 20
    assert coff[ncol] + ns == nc
    assert set(sorder[:ns]) == set(np.nonzero(s.ctype[:nc] == T_TOP)[0])
    for k in range(ncol):
        cs = corder[coff[k]:coff[k + 1]]
        bodies = np.concatenate([s.ci[cs], s.cj[cs][s.cj[cs] < s.n]])
        assert len(bodies) == len(set(bodies))  # no grain twice in a colour


def test_coloured_sweep_converges_to_the_serial_solution():
    """The graph-coloured threaded sweep (kept for the benchmark) solves the same
    local problem: swept to convergence from the same start, the body velocities
    agree with the serial reference sweep's."""
    from nscd.kernels.reference import colour_contacts, gs_sweep, gs_sweep_coloured
    s = _packing(seed=1)
    nc = s.nc
    order = np.arange(nc, dtype=np.int64)
    corder = np.empty(nc, np.int64)
    sorder = np.empty(nc, np.int64)
    coff = np.zeros(64, np.int64)
    ncol, ns = colour_contacts(order, nc, s.ci, s.cj, s.ctype, s.n, corder, coff, sorder)
    top_inv = 1.0 / s.params.top_mass

    def solve(coloured):
        v, w, wv = s.v.copy(), s.w.copy(), s.wvel.copy()
        rn, rt = np.zeros_like(s.rn), np.zeros_like(s.rt)
        common = (s.ci, s.cj, s.ctype, s.cnx, s.cny, s.cwnn, s.cwnt, s.cwtt, s.cinn, s.citt,
                  s.cshift, s.cmu, s.rad, s.inv_m, s.inv_I, v, w, wv, top_inv, rn, rt)
        for sweep in range(20000):
            if coloured:
                num, den = gs_sweep_coloured(corder, coff, ncol, sorder, ns, *common, 1.0)
            else:
                num, den = gs_sweep(order, nc, *common, False, 1.0)
            if sweep > 2 and num <= 1e-24 * max(den, 1e-300):
                return v, w, wv, rn
        raise AssertionError("no convergence")

    a, b = solve(False), solve(True)
    assert np.sum(a[3] > 0) > 20  # a loaded network, not a trivial problem
    scale = np.max(np.abs(s.v)) + 1e-3
    assert np.allclose(a[0], b[0], rtol=0, atol=1e-7 * scale)
    assert np.allclose(a[2], b[2], rtol=0, atol=1e-7 * scale)


def test_threaded_block_sweep_is_deterministic_and_resumes_bitwise():
    """The threaded block sweep (nscd.threads >= 2): x-slabs share no grain and
    each is swept serially by one thread, so a run is the same whatever the
    thread timing, and a state saved mid-run resumes bit for bit (like the
    serial reference). The scene key reaches the kernel; below
    threaded_min_contacts a step falls back to the serial sweep."""
    import copy
    from nscd.kernels import layout as K
    from nscd.simulation import build_system
    from tests.conftest import INPUTS
    from xval.scene import load_scene
    sc = load_scene(INPUTS / "default_quick.toml", ["nscd.threads=2"])
    p = build_system(sc).params
    assert p.threaded and p.threads == 2 and p.to_arrays(K.STAGE_SHEAR)[1][K.IP_PARALLEL] == 2
    s0 = _packing()
    s0.params.wall_speed = 0.05
    s0.wvel[1, 0], s0.wvel[0, 0] = 0.05, -0.05
    s0.params.threaded, s0.params.threads, s0.params.threaded_min_contacts = True, 2, 0

    def fresh():
        s = copy.deepcopy(s0)
        s.params = copy.copy(s0.params)
        return s

    a = fresh()
    S.advance(a, 300, stage=K.STAGE_SHEAR)
    b = fresh()
    S.advance(b, 150, stage=K.STAGE_SHEAR)
    state = copy.deepcopy(b.state())
    c = fresh()
    c.load_state(state)
    S.advance(c, 150, stage=K.STAGE_SHEAR)
    for name in ("x", "v", "w", "wshift", "wvel", "ACC"):
        assert np.array_equal(getattr(a, name), getattr(c, name)), name
    assert np.array_equal(a.rn[:a.nc], c.rn[:c.nc]) and np.array_equal(a.rt[:a.nc], c.rt[:c.nc])
    # another solver than the serial sweep (other visiting order), same law
    d = fresh()
    d.params.threaded = False
    S.advance(d, 300, stage=K.STAGE_SHEAR)
    assert not np.array_equal(a.x, d.x)
    assert a.st[K.ST_RES] < 1e-2 and d.st[K.ST_RES] < 1e-2
    # the fallback: a small step with the default threshold is the serial sweep
    e = fresh()
    e.params.threaded_min_contacts = 8000
    S.advance(e, 300, stage=K.STAGE_SHEAR)
    assert np.array_equal(e.x, d.x)
