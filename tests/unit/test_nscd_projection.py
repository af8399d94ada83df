"""The position projection after a step (``nscd.stabilisation``, nscd/kernels/project.py).

What it must do: remove the overlaps the velocity solve lets through (a contact
closing at the mid-step configuration with its approach, the drift of an
unconverged solve) without touching the velocities, the impulses or the
forces; keep a loaded determinate column's forces exact and a packing at rest
at rest; put on the record the work it does against the external forces, so
that (gravity work along the actual displacements) - dKE + W_proj is the
contacts' dissipation, >= 0; and converge in dt like the scheme.

Mutants seen failing (each on a copy of the committed tree with a fresh numba
cache, editing nscd/kernels/project.py): the top-wall term left out of the work
record (``wproj -= ... * dwy`` removed): the loaded-column tests (2); the
correction applied with the wrong sign (``ddx[i] -= ...``): the collision, the
loaded-column and the crystal tests (5 of the 5 run); the correction applied to
the velocities as well (``v += dx / dt``): 8 of 10 (collision, column, crystal,
energy closure, oblique collision); no slop (PROJ_SLOP_D = 0, target g = 0): 6
of 10 (among them the crystal at rest, whose grains then gain speed from the
gap-aware shift of the gaps the projection opens).
"""
import numpy as np
import pytest

from nscd import solver as S
from nscd.kernels import layout as K
from xval.scene import SceneError, load_scene

RHO = 2000.0
G0 = 9.81


def head_on(stab, dt=1e-3, V=1.0, gap=5e-4, R=0.005):
    """Two equal disks approaching head-on at +-V, gap below (1 - theta) dt 2V:
    the contact is closed (overlapping) at the first mid-step configuration."""
    p = S.Params(dt=dt, dver=0.004, length=10.0, tol=1e-12, iter_max=1000,
                 series_every=10 ** 9, stabilisation=stab)
    s = S.make_system([[1.0, 0.0], [1.0 + 2 * R + gap, 0.0]], [R, R], RHO, p,
                      v=[[V, 0.0], [-V, 0.0]])
    return s


@pytest.mark.parametrize("stab", ["mid", "end"])
def test_plastic_collision_same_velocities_no_overlap_left(stab):
    """A plastic head-on collision with the overlap the step lets through: the
    projection separates the disks to touching (to its tolerance) and leaves
    their velocities those of the solve (both at rest, bit for bit as without
    it); without it the overlap stays."""
    R = 0.005
    ref = head_on("none")
    S.advance(ref, 20)
    s = head_on(stab)
    S.advance(s, 20)
    assert np.array_equal(s.v, ref.v) and np.all(s.v == 0.0)
    gap = lambda q: np.linalg.norm(q.x[1] - q.x[0]) - 2 * R  # noqa: E731
    assert gap(ref) < -4e-4                       # no projection: the overlap stays
    assert -1.5e-3 * 2 * R <= gap(s) <= -0.5e-3 * 2 * R  # projected: to the slop
    # the correction is symmetric (equal masses) and moves no centre of mass
    assert np.mean(s.x[:, 0]) == pytest.approx(np.mean(ref.x[:, 0]), abs=1e-15)
    assert s.FS[K.FS_W_PROJ] == 0.0               # no external force: no work
    assert s.ACC[K.A_PROJ_SWEEPS] >= 1


def column(stab, squeeze=0.0, steps=20, tol=1e-13):
    """A column of disks on a fixed wall disk under gravity and a loaded top
    wall (tests/unit/test_nscd_gravity.py), each contact overlapping by
    ``squeeze`` [m] at the start."""
    radii = np.array([0.01, 0.015, 0.008, 0.012])
    rb, rt = 0.01, 0.01
    y = [rb + radii[0] - squeeze]
    for k in range(1, len(radii)):
        y.append(y[-1] + radii[k - 1] + radii[k] - squeeze)
    ytop = y[-1] + radii[-1] + rt - squeeze
    F, M = 50.0, 0.3
    p = S.Params(dt=1e-4, dver=0.002, length=1.0, mu_gg=0.3, mu_gw=0.3, tol=tol,
                 iter_max=20000, gravity=(0.0, -G0), top_mass=M, top_force_y=-F,
                 stabilisation=stab)
    x = np.column_stack([np.full(len(radii), 0.5), y])
    s = S.make_system(x, radii, RHO, p, wall_centres=[[0.5, 0.0], [0.5, ytop]],
                      wall_radius=[rb, rt], wall_id=[0, 1])
    return s, radii, F, M


@pytest.mark.parametrize("stab", ["mid", "end"])
def test_loaded_column_forces_exact_overlaps_removed_work_recorded(stab):
    """A determinate column started with every contact overlapping by 1e-4 m:
    the contact forces are the load + the weights above (as without the
    projection), the overlaps are gone after the first step, nothing moves
    afterwards, and the recorded work is the uplift against the load and the
    weights: (F + M g) dy_top + g sum m dy (all the displacement is the
    projection's: the velocities stay zero)."""
    sq = 1e-4
    s, radii, F, M = column(stab, squeeze=sq)
    x0, top0 = s.x.copy(), s.wshift[1, 1]
    S.advance(s, 20)
    n = len(radii)
    m = RHO * np.pi * radii ** 2
    c = s.contacts(active_only=True)
    assert len(c["i"]) == n + 1
    for i, j, f in zip(c["i"], c["j"], c["force"]):
        if j == n + 1:
            assert f[1] == pytest.approx(-(F + M * G0), rel=1e-9)
        elif j == n:
            assert f[1] == pytest.approx(F + M * G0 + m.sum() * G0, rel=1e-9)
        else:
            assert f[1] == pytest.approx(-(F + M * G0 + m[j:].sum() * G0), rel=1e-9)
    assert np.abs(s.v).max() < 1e-10 and abs(s.wvel[1, 1]) < 1e-10
    # overlaps removed: every pair touching to the projection's tolerance
    xb = np.array([0.5, 0.0])
    xt = np.array([0.5, 0.0]) + np.array([0.0, s.wref[1, 1] + s.wshift[1, 1]])
    centres = [xb] + list(s.x) + [xt]
    rr = [0.01] + list(radii) + [0.01]
    for k in range(len(centres) - 1):
        g = np.linalg.norm(centres[k + 1] - centres[k]) - rr[k] - rr[k + 1]
        assert -2e-5 <= g <= -1.2e-5, (k, g)   # at the slop, 1e-3 of 2 r_min
    dy = s.x[:, 1] - x0[:, 1]
    dtop = s.wshift[1, 1] - top0
    assert dtop == pytest.approx(5 * (sq - 1.6e-5), abs=5 * 4e-6)  # five contacts opened to the slop
    expected = (F + M * G0) * dtop + G0 * float(m @ dy)
    assert s.FS[K.FS_W_PROJ] == pytest.approx(expected, rel=1e-6)
    assert s.FS[K.FS_W_PROJ] > 0.0
    # a second run of steps: at rest, nothing more to project
    w1 = s.FS[K.FS_W_PROJ]
    x1 = s.x.copy()
    S.advance(s, 50)
    assert np.abs(s.x - x1).max() < 1e-12 and s.FS[K.FS_W_PROJ] == pytest.approx(w1, rel=1e-9)


def crystal(stab, tol, steps, rows=6, cols=8, iter_max=3):
    """A triangular crystal of equal touching disks resting in the pockets of a
    row of bottom wall disks (periodic), under gravity and a loaded top wall
    (its disks in the pockets of the last row), started at rest."""
    r = 0.005
    L = cols * 2 * r
    h = np.sqrt(3.0) * r
    xs = (np.arange(cols) + 0.5) * 2 * r
    wall = np.column_stack([xs, np.zeros(cols)])
    x = np.array([[xx + r * ((k + 1) % 2), h * (k + 1)] for k in range(rows) for xx in xs])
    top = np.column_stack([xs + r * ((rows + 1) % 2), np.full(cols, h * (rows + 1))])
    p = S.Params(dt=1e-3, dver=0.2 * r, length=L, mu_gg=0.3, mu_gw=0.3, tol=tol,
                 iter_max=iter_max, gravity=(0.0, -G0), top_mass=0.5, top_force_y=-200.0,
                 series_every=10 ** 9, stabilisation=stab)
    s = S.make_system(x, np.full(len(x), r), RHO, p, wall_centres=np.vstack([wall, top]),
                      wall_radius=r, wall_id=[0] * cols + [1] * cols)
    x0 = s.x.copy()
    S.advance(s, steps)
    return s, x0, r


def test_crystal_at_rest_stays_at_rest_without_drift():
    """Unconverged solves (3 sweeps per step) let a loaded crystal sink into
    itself (0.016 d within 200 steps); with the projection it settles by the
    slop of its seven contacts per column at most and then stays where it is
    (no drift: the same positions after 200 more steps), the top wall with it,
    and the grains' velocities as small as the solve's."""
    L = 8 * 2 * 0.005

    def drift(q, x0):
        dx = q.x - x0
        dx[:, 0] -= L * np.round(dx[:, 0] / L)
        return np.abs(dx).max()
    out = {}
    for stab in ("none", "mid"):
        s, x0, r = crystal(stab, 1e-2, 200)
        d1, top1 = drift(s, x0), s.wshift[1, 1]
        S.advance(s, 200)
        out[stab] = (d1, drift(s, x0), top1, s.wshift[1, 1], s)
    slop = 1e-3 * 2 * r
    d1, d2, top1, top2, s = out["mid"]
    assert d2 <= 7 * 1.3 * slop and abs(top2) <= 7 * 1.3 * slop
    assert abs(d2 - d1) < 0.05 * slop and abs(top2 - top1) < 0.05 * slop
    assert s.ACC[K.A_OV_MAX] < 1.5 * slop
    assert np.abs(s.v).max() < 1e-6
    n1, n2, ntop1, ntop2, ref = out["none"]
    assert n2 > 3 * d2 and -ntop2 > 3 * abs(top2)     # without it: it sinks 3x as far
    assert ref.ACC[K.A_OV_MAX] > 5 * s.ACC[K.A_OV_MAX]


def _pile(stab, dt, n=12, mu=0.5, tol=1e-10, seed=5):
    """Grains dropped on a rough bottom wall (periodic) under gravity."""
    rng = np.random.default_rng(seed)
    L, rw = 0.1, 0.005
    nw = 10
    wall = np.column_stack([(np.arange(nw) + 0.5) * L / nw, np.zeros(nw)])
    rad = rng.uniform(0.005, 0.008, n)
    cols = 5
    x = np.column_stack([(np.arange(n) % cols + 0.5) * L / cols + rng.uniform(-1e-3, 1e-3, n),
                         0.02 + 0.018 * (np.arange(n) // cols)])
    p = S.Params(dt=dt, dver=0.002, length=L, mu_gg=mu, mu_gw=mu, tol=tol, iter_max=5000,
                 gravity=(0.0, -G0), series_every=10 ** 9, h_ref=1.0, stabilisation=stab)
    return S.make_system(x, rad, RHO, p, wall_centres=wall, wall_radius=rw, wall_id=np.zeros(nw))


@pytest.mark.parametrize("stab", ["mid", "end"])
def test_energy_closure_with_the_projection_and_dissipation_nonnegative(stab):
    """A pile falling at a large step (dt 1e-3 s, overlaps up to the approach in
    half a step): the kernel's cumulative dissipation stays >= 0, and the
    gravity work along the actual displacements minus the change of KE plus
    the projection's recorded work is the recorded dissipation, to rounding;
    the projection did work (it lifted grains against gravity)."""
    s = _pile(stab, 1e-3)
    m = 1 / s.inv_m
    L = s.params.length
    g = np.array(s.params.gravity)
    scale = (m * G0).sum() * 0.05
    wg = 0.0
    ke_start = s.kinetic_energy()
    for step in range(400):
        x0 = s.x.copy()
        d0 = s.FS[K.FS_DISS]
        S.advance(s, 1)
        assert s.FS[K.FS_DISS] >= 0.0, step
        dx = s.x - x0
        dx[:, 0] -= L * np.round(dx[:, 0] / L)
        wg += float((m[:, None] * g[None, :] * dx).sum())
    dke = s.kinetic_energy() - ke_start
    closure = wg - dke + s.FS[K.FS_W_PROJ] - s.FS[K.FS_DISS]
    assert abs(closure) < 1e-9 * scale, closure
    assert s.FS[K.FS_DISS] > 1e-3 * scale
    assert s.FS[K.FS_W_PROJ] > 0.0


def oblique(stab, dt, R1=0.01, R2=0.012, V=1.0, e=0.5, mu=0.3):
    """Disk 1 at (V, 0) hits disk 2 at rest with impact parameter (R1 + R2) / 2,
    the impact 0.9 of a step after a step's start: the closed rule lets the
    overlap 0.6 dt V through (along the line of motion) at the first mid-step
    configuration past the impact."""
    p = S.Params(dt=dt, dver=0.5 * R1, length=10.0, e=e, mu_gg=mu, activation="closed",
                 tol=1e-13, iter_max=1000, series_every=10 ** 9, stabilisation=stab)
    x2 = np.array([5.0, 0.0])
    c = R1 + R2
    b = 0.5 * c
    xt = x2 + np.array([-np.sqrt(c * c - b * b), b])
    x1 = xt - np.array([10.9 * V * dt, 0.0])
    s = S.make_system([x1, x2], [R1, R2], RHO, p, v=[[V, 0.0], [0.0, 0.0]])
    S.advance(s, 40)
    return s, xt, x2


def test_oblique_collision_converges_in_dt_and_ends_apart():
    """The post-collision velocity error shrinks ~ dt with the projection (as
    without it: the impact's mid-step frame), the disks end the impact step
    apart (to the projection's tolerance), and the projection changes no
    velocity of this isolated collision (to 1e-6 m/s)."""
    from .test_nscd_collisions import closed_form
    R1, R2 = 0.01, 0.012
    errs = []
    dts = [4e-4, 2e-4, 1e-4]
    for dt in dts:
        s, xt, x2 = oblique("mid", dt)
        ref, _, _ = oblique("none", dt)
        # the velocities are the solve's: the same as without (the later steps of
        # the contact see the projected frame, so not bit for bit)
        assert np.allclose(s.v, ref.v, rtol=0, atol=1e-6) and np.allclose(s.w, ref.w, atol=1e-4)
        v1, *_ = closed_form(xt, x2, [1.0, 0], [0, 0], 0, 0, R1, R2, 0.5, 0.3)
        errs.append(np.linalg.norm(s.v[0] - v1))
        assert s.ACC[K.A_PROJ_SWEEPS] >= 1      # there was an overlap to remove
        assert np.linalg.norm(s.x[0] - s.x[1]) >= R1 + R2 - 1.5e-3 * 2 * R1
    order = np.polyfit(np.log(dts), np.log(errs), 1)[0]
    assert 0.6 < order < 1.6, (errs, order)
    assert errs[-1] < 2e-2


def test_rest_height_is_the_touching_height_for_every_dt():
    """A disk dropped (plastic) on a wall disk comes to rest touching it (to the
    projection's slop, 1e-3 of its diameter) whatever dt; without the projection it rests
    overlapping by what the impact step let through."""
    r, rw = 0.01, 0.01
    for dt in (4e-3, 2e-3, 1e-3, 5e-4):
        rest = {}
        for stab in ("none", "mid", "end"):
            p = S.Params(dt=dt, dver=0.02, length=1.0, tol=1e-12, iter_max=100,
                         gravity=(0.0, -G0), stabilisation=stab)
            s = S.make_system([[0.5, rw + r + 0.05]], [r], RHO, p, wall_centres=[[0.5, 0.0]],
                              wall_radius=rw, wall_id=[0])
            S.advance(s, int(round(0.3 / dt)))
            rest[stab] = s.x[0, 1] - (rw + r)
            assert abs(s.v[0, 1]) < 1e-12
        assert -1.5e-3 * 2 * r <= rest["mid"] <= 0 and -1.5e-3 * 2 * r <= rest["end"] <= 0
        if dt >= 1e-3:
            assert rest["none"] < -1e-3 * 2 * r


def test_scene_key_is_validated():
    from pathlib import Path
    scene = Path(__file__).resolve().parents[2] / "inputs" / "default_quick.toml"
    for ok in ("none", "projection", "projection_end"):
        sc = load_scene(scene, [f"nscd.stabilisation={ok}"])
        assert sc.nscd.stabilisation == ok
    with pytest.raises(SceneError, match="nscd.stabilisation"):
        load_scene(scene, ["nscd.stabilisation=bogus"])
