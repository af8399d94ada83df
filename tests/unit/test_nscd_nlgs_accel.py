"""Anderson / Nesterov acceleration of the NLGS fixed point and the sweeps' contact
order (nscd/kernels/accel.py, nscd/kernels/sweep.py order_contacts; issue 24 item 2).

Each option keeps the exact local Coulomb solve and the Gauss--Seidel criterion;
these tests hold each to the physics the plain solver is held to: two-disk
collisions against the closed form, a loaded column's determinate forces, the
energy balance of a settling pile (dissipation >= 0, closure to rounding), and a
loaded packing's converged step equal to the plain (reference) solver's.
"""
import copy

import numpy as np
import pytest

from nscd import solver as S
from nscd.kernels import layout as K
from nscd.kernels.sweep import order_contacts
from tests.unit.test_nscd_collisions import RHO, closed_form
from tests.unit.test_nscd_solver import _packing

G0 = 9.81

#: the options under test (Params attributes); "reference" is the plain solver
OPTIONS = {
    "anderson": {"accel": K.ACCEL_ANDERSON, "accel_mem": 5, "extrap_every": 0},
    "anderson_m2_every2": {"accel": K.ACCEL_ANDERSON, "accel_mem": 2, "accel_every": 2},
    "nesterov": {"accel": K.ACCEL_NESTEROV, "extrap_every": 0},
    "order_impulse": {"contact_order": K.ORDER_IMPULSE},
    "order_bottom_up": {"contact_order": K.ORDER_BOTTOM_UP},
    "anderson_top_down": {"accel": K.ACCEL_ANDERSON, "contact_order": K.ORDER_TOP_DOWN},
}
NAMES = sorted(OPTIONS)


def _with(p, name):
    for k, v in OPTIONS[name].items():
        setattr(p, k, v)
    return p


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("bf,e,mu", [(0.0, 0.5, 0.0), (0.5, 0.5, 0.3), (0.6, 0.0, 0.05)])
def test_two_disk_collision_matches_closed_form(name, bf, e, mu):
    R1, R2, V, dt = 0.01, 0.012, 1.0, 1e-6
    p = _with(S.Params(dt=dt, dver=0.2 * R1, length=10.0, e=e, mu_gg=mu, activation="closed",
                       tol=1e-13, iter_max=1000, series_every=10 ** 9), name)
    x2 = np.array([5.0, 0.0])
    c = R1 + R2
    b = bf * c
    xt = x2 + np.array([-np.sqrt(c * c - b * b), b])
    gap0 = 0.01 * R1
    x1 = xt - np.array([V, 0.0]) * gap0
    s = S.make_system([x1, x2], [R1, R2], RHO, p, v=[[V, 0.0], [0.0, 0.0]])
    S.advance(s, int(3 * gap0 / V / dt) + 50)
    v1, v2, w1, w2, _ = closed_form(xt, x2, [V, 0.0], [0.0, 0.0], 0.0, 0.0, R1, R2, e, mu)
    tol = 3e-3 * V
    assert np.allclose(s.v[0], v1, atol=tol) and np.allclose(s.v[1], v2, atol=tol)
    assert abs(s.w[0] - w1) * R1 < tol and abs(s.w[1] - w2) * R2 < tol
    assert s.FS[K.FS_DISS] >= 0.0


@pytest.mark.parametrize("name", NAMES)
def test_loaded_column_carries_the_load_exactly(name):
    """A column on a fixed wall disk, gravity and a loaded top wall (as
    test_nscd_gravity): each pair's force is the load above it, to 1e-9."""
    radii = np.array([0.01, 0.015, 0.008, 0.012, 0.009, 0.011])
    rb, rt = 0.01, 0.01
    y = [rb + radii[0]]
    for k in range(1, len(radii)):
        y.append(y[-1] + radii[k - 1] + radii[k])
    ytop = y[-1] + radii[-1] + rt
    F, M = 50.0, 0.3
    p = _with(S.Params(dt=1e-4, dver=0.002, length=1.0, mu_gg=0.3, mu_gw=0.3, tol=1e-13,
                       iter_max=20000, gravity=(0.0, -G0), top_mass=M, top_force_y=-F), name)
    x = np.column_stack([np.full(len(radii), 0.5), y])
    s = S.make_system(x, radii, RHO, p, wall_centres=[[0.5, 0.0], [0.5, ytop]],
                      wall_radius=[rb, rt], wall_id=[0, 1])
    S.advance(s, 20)
    m = RHO * np.pi * radii ** 2
    c = s.contacts()
    n = len(radii)
    assert len(c["i"]) == n + 1
    for i, j, f in zip(c["i"], c["j"], c["force"]):
        if j == n + 1:
            assert f[1] == pytest.approx(-(F + M * G0), rel=1e-9)
        elif j == n:
            assert f[1] == pytest.approx(F + M * G0 + m.sum() * G0, rel=1e-9)
        else:
            assert f[1] == pytest.approx(-(F + M * G0 + m[j:].sum() * G0), rel=1e-9)
        assert abs(f[0]) < 1e-9 * abs(f[1])
    assert np.abs(s.v).max() < 1e-10 and abs(s.wvel[1, 1]) < 1e-10


def _pile(name, n=15, mu=0.5, tol=1e-8, seed=2):
    rng = np.random.default_rng(seed)
    L, rw, nw = 0.1, 0.005, 10
    wall = np.column_stack([(np.arange(nw) + 0.5) * L / nw, np.zeros(nw)])
    rad = rng.uniform(0.005, 0.008, n)
    cols = 5
    x = np.column_stack([(np.arange(n) % cols + 0.5) * L / cols + rng.uniform(-1e-3, 1e-3, n),
                         0.02 + 0.018 * (np.arange(n) // cols)])
    p = S.Params(dt=1e-4, dver=0.002, length=L, mu_gg=mu, mu_gw=mu, tol=tol, iter_max=5000,
                 gravity=(0.0, -G0), series_every=10 ** 9, h_ref=1.0)
    if name is not None:
        _with(p, name)
    return S.make_system(x, rad, RHO, p, wall_centres=wall, wall_radius=rw, wall_id=np.zeros(nw))


@pytest.mark.parametrize("name", NAMES)
def test_energy_closure_and_dissipation_nonnegative(name):
    """A pile falling onto a rough wall and settling: the cumulative dissipation
    (summed from the contacts) stays >= 0 (single steps of a gap closing inside the
    step can give -1e-7 of the scale, the reference solver's too) and the gravity work along the actual
    displacements minus the change of KE is the recorded dissipation, to rounding
    (velocities inconsistent with the impulses, e.g. a move of the impulses not
    applied to the bodies, break it)."""
    s = _pile(name)
    m = 1 / s.inv_m
    L = s.params.length
    g = np.array(s.params.gravity)
    scale = (m * G0).sum() * 0.05
    wg = 0.0
    ke0 = s.kinetic_energy()
    for step in range(700):
        x0 = s.x.copy()
        S.advance(s, 1)
        assert s.FS[K.FS_DISS] >= 0.0, step
        dx = s.x - x0
        dx[:, 0] -= L * np.round(dx[:, 0] / L)
        wg += float((m[:, None] * g[None, :] * dx).sum())
    closure = wg - (s.kinetic_energy() - ke0) - s.FS[K.FS_DISS]
    assert abs(closure) < 1e-9 * scale, closure
    assert s.FS[K.FS_DISS] > 1e-3 * scale


def _cold_step(s0, tol, name=None, iter_max=10 ** 5):
    s = copy.deepcopy(s0)
    s.params = copy.copy(s0.params)
    s.params.tol, s.params.iter_max, s.params.iter_min = tol, iter_max, 1
    s.params.relax, s.params.extrap_every = 1.0, 0
    if name is not None:
        _with(s.params, name)
    s.rn[:] = 0.0
    s.rt[:] = 0.0
    S.advance(s, 1)
    return s


@pytest.fixture(scope="module")
def packing():
    return _packing()


@pytest.mark.parametrize("name", NAMES)
def test_converged_step_equals_the_reference_solvers(packing, name):
    """One cold-started step of a loaded frictional packing solved tightly (tol 1e-9)
    with the option and with plain Gauss--Seidel: the determinate quantities (grain
    velocities, the top wall's velocity) agree, the residual is tiny; at tol 1e-3 the
    option's step converges with a residual of the plain solver's size."""
    a, b = _cold_step(packing, 1e-9), _cold_step(packing, 1e-9, name)
    vscale = np.abs(a.v).max()
    assert b.st[K.ST_CONVERGED] == 1.0 and b.st[K.ST_RES] < 1e-7
    assert np.abs(a.v - b.v).max() < 1e-5 * vscale
    assert abs(a.wvel[1, 1] - b.wvel[1, 1]) < 1e-5 * vscale
    p3, q3 = _cold_step(packing, 1e-3), _cold_step(packing, 1e-3, name)
    assert q3.st[K.ST_CONVERGED] == 1.0
    assert q3.st[K.ST_RES] < 3.0 * p3.st[K.ST_RES], (q3.st[K.ST_RES], p3.st[K.ST_RES])


@pytest.mark.parametrize("name", ["anderson", "nesterov"])
def test_acceleration_shortens_the_cold_solve(packing, name):
    """Anderson and Nesterov reach the tight criterion in far fewer sweeps than
    plain Gauss--Seidel on the loaded packing (a broken mixing does not)."""
    plain, fast = _cold_step(packing, 1e-6), _cold_step(packing, 1e-6, name)
    assert fast.st[K.ST_CONVERGED] == 1.0
    assert fast.st[K.ST_SWEEPS] < 0.6 * plain.st[K.ST_SWEEPS], (fast.st[K.ST_SWEEPS],
                                                                plain.st[K.ST_SWEEPS])


def test_order_contacts_permutes_by_the_key():
    ci = np.array([0, 1, 2, 3])
    rad = np.full(4, 0.5)
    xh = np.array([[0.0, 3.0], [0.0, 1.0], [0.0, 2.0], [0.0, 0.0]])
    cny = np.zeros(4)
    rn = np.array([0.2, 0.9, 0.0, 0.5])
    for key, want in [(K.ORDER_LIST, [0, 1, 2, 3]), (K.ORDER_IMPULSE, [1, 3, 0, 2]),
                      (K.ORDER_BOTTOM_UP, [3, 1, 2, 0]), (K.ORDER_TOP_DOWN, [0, 2, 1, 3])]:
        order = np.array([0, 1, 2, 3, 7])
        order_contacts(order, 4, key, ci, rad, xh, cny, rn)
        assert order.tolist() == want + [7], key


# ---- the scene keys: nscd.acceleration, nscd.anderson_memory, nscd.contact_order ----

@pytest.mark.parametrize("override,message", [
    ('nscd.acceleration="andersen"', 'nscd.acceleration: must be "aitken", "anderson" or "nesterov"; '
                                     'did you mean anderson?'),
    ('nscd.acceleration="cg"', 'nscd.acceleration: must be "aitken", "anderson" or "nesterov"'),
    ("nscd.anderson_memory=0", "nscd.anderson_memory: must be an integer >= 1"),
    ('nscd.contact_order="bottomup"', "did you mean bottom_up?"),
])
def test_bad_value_is_one_line_exit_2(tmp_path, capsys, override, message):
    from tests.conftest import BASE_SCENE
    from xval import cli
    scene = tmp_path / "s.toml"
    scene.write_text(BASE_SCENE)
    out = tmp_path / "out"
    rc = cli.main(["run", str(scene), "--engine", "nscd", "--out", str(out), "--set", override])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and message in err, err
    assert not out.exists()


def test_threaded_sweep_refuses_anderson():
    from xval.scene import SceneError, load_scene
    from tests.conftest import INPUTS
    with pytest.raises(SceneError, match="nscd.acceleration: anderson needs nscd.threads = 1"):
        load_scene(INPUTS / "default_quick.toml", ['nscd.acceleration="anderson"', "nscd.threads=2"])


def test_scene_keys_reach_the_engine_parameters():
    from nscd.simulation import scene_params
    from xval.sample import make_sample
    from xval.scene import load_scene
    from tests.conftest import INPUTS
    base = load_scene(INPUTS / "default_quick.toml")
    p0 = scene_params(base, make_sample(base))
    assert (p0.accel, p0.contact_order) == (0, 0)  # the defaults: Aitken, list order
    sc = load_scene(INPUTS / "default_quick.toml", ['nscd.acceleration="anderson"',
                                                    "nscd.anderson_memory=7",
                                                    'nscd.contact_order="top_down"'])
    p = scene_params(sc, make_sample(sc))
    assert (p.accel, p.accel_mem, p.contact_order) == (K.ACCEL_ANDERSON, 7, K.ORDER_TOP_DOWN)
    sc = load_scene(INPUTS / "default_quick.toml", ['nscd.acceleration="nesterov"'])
    assert scene_params(sc, make_sample(sc)).accel == K.ACCEL_NESTEROV
