"""Detection lists: super-lists of the fixed-interval mode, the per-step solver
record, states saved before the counters grew."""
import copy

import numpy as np
import pytest

from nscd import solver as S
from nscd.kernels import layout as K
from nscd.kernels.detection import brute_force_list, build_list, filter_list
from xval.scene import SceneError, load_scene

from tests.conftest import INPUTS


def _sheared_pair_of_configurations(seed, dmax):
    """A dense random packing between two rows of wall disks (period L), and the
    same packing after a simple shear plus noise: no body moves more than dmax."""
    rng = np.random.default_rng(seed)
    d = 0.01
    L = 20 * d
    nx, ny = 20, 16
    gx, gy = np.meshgrid((np.arange(nx) + 0.5) * L / nx, (np.arange(ny) + 1.0) * d)
    x = np.column_stack([gx.ravel(), gy.ravel()]) + rng.uniform(-0.04, 0.04, (nx * ny, 2)) * d
    rad = rng.uniform(0.35, 0.5, nx * ny) * d
    wx = (np.arange(14) + 0.5) * L / 14
    wpos = np.vstack([np.column_stack([wx, np.full(14, 0.2 * d)]),
                      np.column_stack([wx, np.full(14, (ny + 0.8) * d)])])
    wrad = np.full(len(wpos), 0.5 * d)
    # displacement: simple shear about mid-height plus noise, scaled to |u| <= dmax
    u = np.column_stack([(x[:, 1] - x[:, 1].mean()) / np.ptp(x[:, 1]), np.zeros(len(x))])
    u += rng.uniform(-0.3, 0.3, u.shape)
    u *= dmax / np.hypot(u[:, 0], u[:, 1]).max()
    x2 = x + u
    x2[:, 0] -= L * np.floor(x2[:, 0] / L)
    w2 = wpos.copy()
    w2[14:, 0] += dmax  # top wall moves by dmax, bottom at rest
    return x, x2, rad, wpos, w2, wrad, L, d


def _lists(x, rad, wpos, wrad, L, dist, cap=40000):
    ci = np.zeros(cap, np.int64)
    cj = np.zeros(cap, np.int64)
    n = build_list(x, rad, wpos, wrad, L, dist, ci, cj)
    assert 0 < n <= cap
    return ci[:n].copy(), cj[:n].copy()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_list_from_the_super_list_equals_the_cell_grid_build(seed):
    """Within the bound |u| < (d_super - d_ver) / 2 the Verlet list filtered from
    a super-list built before the motion is the direct build (pairs and order)."""
    dver_d, dsup_d = 0.1, 0.5
    dmax = 0.999 * 0.5 * (dsup_d - dver_d) * 0.01
    x, x2, rad, wpos, w2, wrad, L, d = _sheared_pair_of_configurations(seed, dmax)
    si, sj = _lists(x, rad, wpos, wrad, L, dsup_d * d)
    ci = np.zeros(len(si), np.int64)
    cj = np.zeros(len(si), np.int64)
    n = filter_list(x2, rad, w2, wrad, L, dver_d * d, si, sj, len(si), ci, cj)
    ri, rj = _lists(x2, rad, w2, wrad, L, dver_d * d)
    assert n == len(ri) > 0.6 * len(x)
    assert np.array_equal(ci[:n], ri) and np.array_equal(cj[:n], rj)
    bf = brute_force_list(x2, rad, w2, wrad, L, dver_d * d)
    assert np.array_equal(bf[:, 0], ri) and np.array_equal(bf[:, 1], rj)
    # too small a capacity: the count is returned, nothing written past it
    small = np.zeros(5, np.int64), np.zeros(5, np.int64)
    assert filter_list(x2, rad, w2, wrad, L, dver_d * d, si, sj, len(si), *small) == n
    assert np.array_equal(small[0], ri[:5])


def test_a_super_list_older_than_its_bound_can_miss_pairs():
    """The control of the test above: far beyond the bound the filtered list
    loses pairs that the direct build finds (the bound is what makes it exact)."""
    x, x2, rad, wpos, w2, wrad, L, d = _sheared_pair_of_configurations(0, 2.0 * 0.01)
    si, sj = _lists(x, rad, wpos, wrad, L, 0.5 * d)
    ci = np.zeros(len(si), np.int64)
    cj = np.zeros(len(si), np.int64)
    n = filter_list(x2, rad, w2, wrad, L, 0.1 * d, si, sj, len(si), ci, cj)
    assert n < len(_lists(x2, rad, w2, wrad, L, 0.1 * d)[0])


@pytest.fixture(scope="module")
def sheared_packing():
    """A settled 60-disk packing switched to shear (walls moving)."""
    from nscd.simulation import _set_shear
    from tests.unit.test_nscd_solver import _packing
    sc = load_scene(INPUTS / "default_quick.toml", ["particles.n=60", "geometry.height=10"])
    s = _packing()
    h0 = s.params.h_ref + s.wshift[1, 1] - s.wshift[0, 1]
    _set_shear(s, sc, h0)
    s.params.rebuild, s.params.n_ver = "fixed", 10
    s.params.dsuper = 0.5 * sc.d
    return s, sc


def _copy(s0, **params):
    s = copy.deepcopy(s0)
    s.params = copy.copy(s0.params)
    for k, v in params.items():
        setattr(s.params, k, v)
    return s


def test_fixed_mode_with_super_lists_is_bitwise_the_direct_fixed_mode(sheared_packing):
    """Same candidates => same physics: 400 shear steps with super-lists every 20
    steps give the same bits as rebuilding every list from the cell grid."""
    s0, sc = sheared_packing
    a = _copy(s0, n_super=0)
    b = _copy(s0, n_super=20)
    assert b.IS[K.IS_NEED_SUPER] == 1 and b.IS[K.IS_NS] == 0  # compressed in adaptive mode
    b._alloc_super(8)  # too small: the first build grows it (RC_GROW_SUPER)
    ra = S.advance(a, 400, stage=K.STAGE_SHEAR)
    rb = S.advance(b, 400, stage=K.STAGE_SHEAR)
    assert b.IS[K.IS_SUPER_BUILDS] == 20 and a.IS[K.IS_SUPER_BUILDS] == 0
    assert b.IS[K.IS_REBUILDS] - s0.IS[K.IS_REBUILDS] == 40 == a.IS[K.IS_REBUILDS] - s0.IS[K.IS_REBUILDS]
    assert b.IS[K.IS_NS] > 1.2 * b.nc and b.scap >= b.IS[K.IS_NS] > 8
    assert s0.strain < a.strain
    for k in ("x", "v", "w", "wshift", "wvel", "FS", "ACC"):
        assert np.array_equal(getattr(a, k), getattr(b, k)), k
    sa, sb = a.state(), b.state()
    for k in ("ci", "cj", "rn", "rt"):
        assert np.array_equal(sa[k], sb[k]), k
    assert np.array_equal(ra.solver_steps, rb.solver_steps)
    assert np.array_equal(ra.series, rb.series)
    # the grains moved: the lists did change over the run
    assert not np.array_equal(sa["ci"], s0.state()["ci"]) or not np.array_equal(sa["cj"], s0.state()["cj"])


def test_adaptive_mode_ignores_the_super_list_settings(sheared_packing):
    s0, _ = sheared_packing
    a = _copy(s0, rebuild="adaptive", n_super=0)
    b = _copy(s0, rebuild="adaptive", n_super=20)
    S.advance(a, 100, stage=K.STAGE_SHEAR)
    S.advance(b, 100, stage=K.STAGE_SHEAR)
    assert b.IS[K.IS_SUPER_BUILDS] == 0
    assert np.array_equal(a.x, b.x) and np.array_equal(a.v, b.v)


def test_a_state_with_its_super_list_resumes_bitwise(sheared_packing):
    """state() / load_state() in the middle of a super-list interval."""
    s0, _ = sheared_packing
    ref = _copy(s0, n_super=20)
    S.advance(ref, 135, stage=K.STAGE_SHEAR)
    a = _copy(s0, n_super=20)
    S.advance(a, 75, stage=K.STAGE_SHEAR)
    st = a.state()
    assert len(st["si"]) == a.IS[K.IS_NS] > 0
    b = _copy(s0, n_super=20)  # another system, loaded from the state
    b.load_state(st)
    S.advance(b, 60, stage=K.STAGE_SHEAR)
    assert np.array_equal(b.x, ref.x) and np.array_equal(b.v, ref.v)
    assert b.IS[K.IS_SUPER_BUILDS] == ref.IS[K.IS_SUPER_BUILDS]


def test_a_state_saved_before_the_super_lists_loads(sheared_packing):
    """An older checkpoint (shorter IS, no si / sj) loads; the super-list is then
    built at the next list build."""
    s0, _ = sheared_packing
    st = s0.state()
    st["IS"] = st["IS"][:7]
    del st["si"], st["sj"]
    b = _copy(s0, n_super=20)
    b.IS[K.IS_NEED_SUPER] = 0
    b.load_state(st)
    assert b.IS[K.IS_NEED_SUPER] == 1 and b.IS[K.IS_NS] == 0
    assert np.array_equal(b.IS[:7], s0.IS[:7])
    S.advance(b, 30, stage=K.STAGE_SHEAR)
    assert b.IS[K.IS_SUPER_BUILDS] >= 1 and b.IS[K.IS_NS] > 0


def test_the_per_step_record_sums_to_the_accumulators(sheared_packing):
    """One row per step done, across calls and capacity growth; sums and maxima
    are the ACC accumulators behind SolverStats."""
    s0, _ = sheared_packing
    s = _copy(s0, n_super=20)
    s.ACC[:] = 0.0
    step0 = s.step
    recs = [S.advance(s, k, stage=K.STAGE_SHEAR).solver_steps for k in (1, 57, 142)]
    rec = np.vstack(recs)
    assert [len(r) for r in recs] == [1, 57, 142]
    cols = S.solver_step_columns(rec)
    assert np.array_equal(cols["step"], np.arange(step0 + 1, step0 + 201))
    assert cols["time"][-1] == s.time
    st = S.SolverStats.from_system(s)
    assert st.steps == 200
    assert cols["sweeps"].mean() == pytest.approx(st.sweeps_mean, rel=1e-12)
    assert cols["sweeps"].max() == st.sweeps_max
    assert 1.0 - cols["converged"].mean() == pytest.approx(st.cap_fraction, abs=1e-12)
    assert cols["residual"].mean() == pytest.approx(st.residual_mean, rel=1e-12)
    assert cols["residual"].max() == st.residual_max
    assert cols["criterion"].mean() == pytest.approx(st.criterion_mean, rel=1e-12)
    assert cols["contacts"].mean() == pytest.approx(st.contacts_mean, rel=1e-12)
    assert cols["active"].mean() == pytest.approx(st.active_mean, rel=1e-12)
    assert cols["candidates"].mean() == pytest.approx(st.candidates_mean, rel=1e-12)
    assert cols["max_overlap"].max() == st.max_overlap
    assert np.sum(cols["sweeps"] * cols["contacts"]) == st.updates
    assert cols["active"].min() > 30 and np.all(cols["candidates"] >= cols["contacts"])


def _scene(*o):
    return load_scene(INPUTS / "default_quick.toml", list(o))


def test_super_list_keys_are_validated_and_documented():
    from xval.scene import parameter_docs
    sc = _scene()
    assert sc.nscd.n_super == 20 and sc.nscd.super_distance == 0.5
    docs = parameter_docs()
    assert "[d]" in docs["nscd.super_distance"] and "[-]" in docs["nscd.n_super"]
    fixed = 'nscd.list_rebuild="fixed"'
    for over, key in ((["nscd.n_super=0"], "nscd.n_super"),
                      (["nscd.super_distance=0"], "nscd.super_distance"),
                      ([fixed, "nscd.n_super=5"], "nscd.n_super"),
                      ([fixed, "nscd.super_distance=0.1"], "nscd.super_distance")):
        with pytest.raises(SceneError, match=key) as e:
            _scene(*over)
        assert "\n" not in str(e.value)
    _scene("nscd.n_super=5", "nscd.super_distance=0.05")  # adaptive mode: unused, accepted
    _scene(fixed, "nscd.n_super=30", "nscd.super_distance=0.3")


def test_super_list_parameters_reach_the_kernel():
    from nscd.simulation import check, scene_params
    from xval.engine_api import RunOptions
    from xval.sample import make_sample
    sc = _scene('nscd.list_rebuild="fixed"', "nscd.n_super=30", "nscd.super_distance=0.4")
    p = scene_params(sc, make_sample(sc))
    P, IP = p.to_arrays(K.STAGE_SHEAR)
    assert IP[K.IP_N_SUPER] == 30 and P[K.P_DSUPER] == pytest.approx(0.4 * sc.d)
    assert p.to_arrays(K.STAGE_SHEAR)[1][K.IP_N_VER] == 10
    P, IP = scene_params(_scene(), make_sample(sc)).to_arrays(K.STAGE_SHEAR)
    assert IP[K.IP_N_SUPER] == 0  # adaptive: no super-lists
    check(sc, RunOptions())
    with pytest.raises(SceneError, match="nscd.n_super"):
        check(_scene('nscd.list_rebuild="fixed"', "nscd.n_super=200000",
                     "nscd.super_distance=0.4"), RunOptions())
