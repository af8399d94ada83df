"""md_reference.mapping: exact expectations for what mutation testing found unpinned.

Each test pins a value the scene -> soft-contact MD mapping documents (box,
protocol timings, masses, the data-file columns, the pair damping, the
phase-averaged velocity-Verlet restitution), so a sign flip, a dropped term
or a scaled constant in ``mapping.py`` fails here (scripts/mutate_py.py).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from md_reference.mapping import (TYPE_BOTTOM, TYPE_GRAIN, TYPE_TOP, body_masses, box_bounds,
                                  data_file_text, discrete_restitution, float_text,
                                  protocol_timings, restitution_of_zeta, soft_contact_parameters,
                                  solver_facts)
from xval.sample import make_sample
from xval.scene import DEFAULT_SCENE_PATH, SceneError, load_scene


def _scene(*overrides):
    return load_scene(DEFAULT_SCENE_PATH, ["particles.n=40", "geometry.length=10",
                                           "geometry.height=10", *overrides])


def _verlet_e(zeta: float, dt_over_tc: float, phase: float) -> float:
    """Scalar velocity Verlet of one collision (reduced units m_eff = k_n = 1, approach speed
    1), the force from the half-step velocity; the contact starts ``phase`` of a step before
    the first step's end. Returns the rebound speed when the overlap ends."""
    dt = dt_over_tc * math.pi / math.sqrt(1.0 - zeta * zeta)
    overlap, v, acc, touched = (phase - 1.0) * dt, -1.0, 0.0, False
    for _ in range(100000):
        v_half = v + 0.5 * dt * acc
        overlap -= dt * v_half
        if touched and overlap <= 0.0:
            return v_half
        touched = touched or overlap > 0.0
        acc = overlap - 2.0 * zeta * v_half if overlap > 0.0 else 0.0
        v = v_half + 0.5 * dt * acc
    return 0.0


def test_discrete_restitution_is_the_phase_average_of_verlet_collisions():
    for zeta, x in ((0.59, 0.02), (0.2, 0.05), (0.05, 0.01)):
        phases = (np.arange(32) + 0.5) / 32
        each = np.array([_verlet_e(zeta, x, ph) for ph in phases])
        assert discrete_restitution(zeta, x) == pytest.approx(each.mean(), rel=1e-12)
    # the module docstring's numbers: 0.087 ... 0.096 over the phases for a nominal 0.1
    z = -math.log(0.1) / math.hypot(math.pi, math.log(0.1))
    assert restitution_of_zeta(z) == pytest.approx(0.1, rel=1e-12)
    each = np.array([_verlet_e(z, 0.02, ph) for ph in (np.arange(32) + 0.5) / 32])
    assert 0.086 < each.min() < each.max() < 0.097
    # more damping, less rebound; dt <= 0 is the continuous-time value
    assert discrete_restitution(0.3, 0.02) < discrete_restitution(0.2, 0.02)
    assert discrete_restitution(0.3, 0.0) == restitution_of_zeta(0.3)


def test_restitution_of_zeta_values():
    assert restitution_of_zeta(0.0) == 1.0
    assert restitution_of_zeta(0.5) == pytest.approx(math.exp(-math.pi * 0.5 / math.sqrt(0.75)),
                                                     rel=1e-15)
    assert restitution_of_zeta(1.0) == 0.0 and restitution_of_zeta(1.5) == 0.0


@pytest.mark.parametrize("damping", ["restitution", "mass_velocity"])
def test_pair_damping_and_contact_times(damping):
    s = _scene(f"md.damping={damping}", "md.restitution=0.2")
    p = soft_contact_parameters(s)
    m_min = s.particles.density * math.pi * (0.5 * s.particles.d_min) ** 2
    m_nom = s.particles.density * math.pi * (0.5 * s.d) ** 2
    assert p.m_eff_min == pytest.approx(0.5 * m_min, rel=1e-15)
    assert p.m_eff_nominal == pytest.approx(0.5 * m_nom, rel=1e-15)
    # eta_n0 and damping_factor describe the same nominal dashpot 2 zeta sqrt(m k)
    eta_nom = 2.0 * p.zeta * math.sqrt(p.m_eff_nominal * p.k_n)
    assert p.eta_n0 * p.m_eff_nominal == pytest.approx(eta_nom, rel=1e-14)
    assert p.damping_factor == pytest.approx(2.0 * p.zeta, rel=1e-15)
    assert p.damping_coefficient(p.m_eff_nominal) == pytest.approx(eta_nom, rel=1e-14)
    assert p.pair_zeta(p.m_eff_nominal) == pytest.approx(p.zeta, rel=1e-14)
    for m in (p.m_eff_min, 3.0 * p.m_eff_nominal):
        eta = p.damping_coefficient(m)
        tc = math.pi / math.sqrt(p.k_n / m - (eta / (2.0 * m)) ** 2)
        assert p.contact_time(m) == pytest.approx(tc, rel=1e-14)
        zeta_m = p.zeta if damping == "restitution" else p.zeta * math.sqrt(m / p.m_eff_nominal)
        assert p.pair_zeta(m) == pytest.approx(zeta_m, rel=1e-13)
    assert p.t_c == pytest.approx(p.contact_time(p.m_eff_min), rel=1e-15)
    assert p.dt == pytest.approx(p.dt_fraction * p.t_c, rel=1e-15)
    # the calibration: the nominal pair at its own dt / t_c gives the target e. In
    # mass_velocity mode dt / t_c(nominal) moves with zeta, and the 32-phase average jumps
    # where a phase's step count in contact changes (here 0.20014 -> 0.19989 within
    # 5e-7 of zeta): the bisection lands on a jump, 7e-4 off (exact at e = 0.1 and 0.5)
    rel = 1e-9 if damping == "restitution" else 2e-3
    assert p.pair_restitution(p.m_eff_nominal) == pytest.approx(0.2, rel=rel)
    assert discrete_restitution(p.zeta, p.dt / p.contact_time(p.m_eff_nominal)) == pytest.approx(
        0.2, rel=rel)
    if damping == "restitution":
        assert p.dt / p.contact_time(p.m_eff_nominal) == pytest.approx(
            p.dt_fraction * math.sqrt(m_min / m_nom), rel=1e-12)
    assert p.restitution_input == pytest.approx(restitution_of_zeta(p.zeta), rel=1e-15)
    assert (p.tangential_damping_ratio, p.limit_damping, p.model) == (0.5, False, "hooke")


def test_overdamped_contact_time_is_infinite():
    p = soft_contact_parameters(_scene("md.damping=mass_velocity", "md.restitution=0.2"))
    heavy = 1e4 * p.m_eff_nominal  # zeta grows as sqrt(m): far past critical
    assert p.pair_zeta(heavy) > 1.0 and p.contact_time(heavy) == math.inf


def test_unreachable_restitution_is_refused():
    with pytest.raises(SceneError, match="below what an underdamped contact gives"):
        soft_contact_parameters(_scene("md.restitution=0.0001"))


def test_friction_and_wall_masses_mapped():
    s = _scene("walls.friction=0.4", "walls.top_mass=3.0", "walls.rows=2",
               "md.tangential_stiffness_ratio=0.3")
    p = soft_contact_parameters(s)
    assert (p.friction, p.wall_friction) == (s.particles.friction, 0.4)
    assert p.k_t == pytest.approx(0.3 * p.k_n, rel=1e-15)
    n_top = s.n_wall * 2
    assert p.top_atom_mass == pytest.approx(3.0 / n_top, rel=1e-15)
    assert p.top_density == pytest.approx(3.0 / n_top / (math.pi * (0.5 * s.d_wall) ** 2), rel=1e-14)
    smp = make_sample(s)
    m, inertia = body_masses(smp, p)
    n, nb = smp.n, len(smp.bottom_wall)
    np.testing.assert_allclose(m[n:n + nb], s.particles.density * math.pi * smp.wall_radius ** 2,
                               rtol=1e-15)
    np.testing.assert_allclose(m[n + nb:], 3.0 / n_top, rtol=1e-15)
    r = np.concatenate([smp.radius, np.full(len(m) - n, smp.wall_radius)])
    np.testing.assert_allclose(inertia, 0.5 * m * r ** 2, rtol=1e-15)
    ps = soft_contact_parameters(_scene("md.inertia=sphere"))
    ms, isph = body_masses(smp, ps)
    np.testing.assert_allclose(isph[:n], 0.4 * ms[:n] * smp.radius ** 2, rtol=1e-15)


def test_box_bounds_margins():
    for h in ("10", "40"):  # margin 2 d, or 0.1 of the loose height when that is larger
        s = _scene(f"geometry.height={h}")
        smp = make_sample(s)
        rw = smp.wall_radius
        margin = max(2.0 * s.d, 0.1 * smp.height)
        xlo, xhi, ylo, yhi, zlo, zhi = box_bounds(s, smp)
        assert (xlo, xhi) == (0.0, smp.length)
        assert ylo == pytest.approx(smp.bottom_wall[:, 1].min() - rw - margin, rel=1e-14)
        assert yhi == pytest.approx(smp.top_wall[:, 1].max() + rw + margin, rel=1e-14)
        assert (zlo, zhi) == (-s.particles.d_max, s.particles.d_max)


def test_protocol_timings_values():
    s = _scene("run.series_every=7", "md.thermo_every=100")
    p = soft_contact_parameters(s)
    t = protocol_timings(s, p)
    n_top = len(make_sample(s).top_wall)
    assert t.dt == p.dt and t.series_every == 7
    assert t.settle_window == 7 * max(1, round(100.0 * p.t_c / p.dt / 7))
    assert t.compression_max_steps == math.ceil(s.compression_max_time / p.dt)
    assert t.shear_force_per_atom * n_top == pytest.approx(s.pressure * s.length, rel=1e-14)
    assert t.compression_force_per_atom * n_top == pytest.approx(s.compression_pressure * s.length,
                                                                 rel=1e-14)
    assert t.max_wall_speed == s.max_wall_speed
    assert t.settle_tolerance == s.compression.settle_tolerance
    assert t.overlap_bound == pytest.approx(max(0.1 * s.d, 50.0 * s.d / p.kappa), rel=1e-15)
    soft = soft_contact_parameters(_scene("md.stiffness=100.0"))
    assert protocol_timings(_scene("md.stiffness=100.0"), soft).overlap_bound == pytest.approx(
        0.5 * s.d, rel=1e-14)
    stiff = _scene("md.stiffness=10000.0")
    assert protocol_timings(stiff, soft_contact_parameters(stiff)).overlap_bound == pytest.approx(
        0.1 * s.d, rel=1e-14)
    h = 8 * s.d
    inc = s.strain_increment(s.wall_speed(h), t.dt, h)
    assert t.steps_per_frame(s, h) == max(1, round(s.run.output_every / inc))
    assert t.steps_per_frame(s, h) > 1
    assert t.shear_steps_estimate(s, h) == math.ceil(s.run.strain / inc)


def test_data_file_columns_exact():
    s = _scene("walls.top_mass=2.0")
    smp = make_sample(s)
    p = soft_contact_parameters(s)
    lines = data_file_text(s, smp, p).splitlines()
    assert lines[0] == f"xval {s.name} scene_hash {s.scene_hash()} (2D disks, SI per metre)"
    n, nb, nt = smp.n, len(smp.bottom_wall), len(smp.top_wall)
    assert f"{n + nb + nt} atoms" in lines and "3 atom types" in lines
    xlo, xhi, ylo, yhi, zlo, zhi = box_bounds(s, smp)
    for lo, hi, ax in ((xlo, xhi, "x"), (ylo, yhi, "y"), (zlo, zhi, "z")):
        assert f"{float_text(lo)} {float_text(hi)} {ax}lo {ax}hi" in lines
    start = lines.index("Atoms # sphere") + 2
    rows = [ln.split() for ln in lines[start:] if ln.strip()]
    pos = np.vstack([smp.position, smp.bottom_wall, smp.top_wall])
    diam = np.r_[2.0 * smp.radius, np.full(nb + nt, 2.0 * smp.wall_radius)]
    rho = np.r_[np.full(n + nb, s.particles.density), np.full(nt, p.top_density)]
    types = [TYPE_GRAIN] * n + [TYPE_BOTTOM] * nb + [TYPE_TOP] * nt
    for k, r in enumerate(rows):
        assert r == [str(k + 1), str(types[k]), float_text(diam[k]), float_text(rho[k]),
                     float_text(pos[k, 0]), float_text(pos[k, 1]), "0.0"]
    assert len(rows) == n + nb + nt


def test_solver_facts_exact():
    p = soft_contact_parameters(_scene())
    assert solver_facts(p) == {"dt": p.dt, "t_c": p.t_c, "dt_fraction": p.dt_fraction,
                               "kappa": p.kappa, "k_n": p.k_n, "k_t": p.k_t,
                               "e_target": p.restitution, "damping": p.damping}


def test_steps_per_frame_is_at_least_one():
    # a frame interval below half a step's strain still writes a frame every step
    s = _scene("run.output_every=1e-9")
    t = protocol_timings(s, soft_contact_parameters(s))
    h = 8 * s.d
    assert s.run.output_every < 0.5 * s.strain_increment(s.wall_speed(h), t.dt, h)
    assert t.steps_per_frame(s, h) == 1


def test_sampling_and_settle_window_floors():
    # thermo_every below series_every: sample every series row; a settle window shorter than
    # half a series interval: one series interval
    s = _scene("run.series_every=20000", "md.thermo_every=100")
    p = soft_contact_parameters(s)
    t = protocol_timings(s, p)
    assert 100.0 * p.t_c / p.dt < 0.5 * 20000
    assert t.sample_every == 20000 and t.settle_window == 20000
