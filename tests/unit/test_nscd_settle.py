"""The compression settle rule of NSCD is the one of every engine (xval.settle):
the grains' translational kinetic energy against 1/2 M v(h)^2 at the present gap.

Free-flying grains (no contact, no wall, no gravity) keep their kinetic energy,
so whether a compression call settles depends on the rule alone. The former
rule (total KE over N Sigma_c d^2, 930 x the new scale on the default scene)
settled the translating case and not the spinning one: the opposite verdicts.
"""
import math

import numpy as np

from nscd import simulation as SIM
from nscd import solver as S
from nscd.kernels import layout as K
from tests.conftest import INPUTS
from xval.sample import make_sample
from xval.scene import load_scene
from xval.settle import settle_ke_scale


def _free_grains(ke_tr_ratio=0.0, ke_rot_ratio=0.0, h_factor=1.0):
    """The quick scene's grains and parameters, spread on a sparse grid (no
    contacts, no walls), with uniform velocities giving a translational KE of
    ``ke_tr_ratio`` x the settle scale at the gap h, and spins giving a rotational
    KE of ``ke_rot_ratio`` x it; h = h_factor x the sample's height."""
    sc = load_scene(INPUTS / "default_quick.toml")
    sample = make_sample(sc)
    rho = sc.particles.density
    p = SIM.scene_params(sc, sample)
    p.top_force_y = 0.0
    p.length = 10.0
    p.h_ref = h_factor * sample.height
    n = len(sample.radius)
    x = np.column_stack([np.arange(n) * 0.05, np.zeros(n)])
    s = S.make_system(x, sample.radius, rho, p)
    scale = settle_ke_scale(sc, sample, rho, p.h_ref)
    m = 1.0 / s.inv_m
    if ke_tr_ratio > 0.0:
        u = math.sqrt(2.0 * ke_tr_ratio * scale / m.sum())
        s.v[:, 0] = u
    if ke_rot_ratio > 0.0:
        I = 1.0 / s.inv_I
        s.w[:] = math.sqrt(2.0 * ke_rot_ratio * scale / I.sum())
    return sc, sample, s, p


def test_kernel_scale_is_the_shared_one_at_the_present_gap():
    sc, sample, s, p = _free_grains()
    rho = sc.particles.density
    for h in (0.05, 0.1, 0.3):
        assert math.isclose(p.settle_scale * h * h, settle_ke_scale(sc, sample, rho, h),
                            rel_tol=1e-12)
    # one function, used by the MD pipelines too
    from md_reference import protocol
    assert protocol.settle_ke_scale is settle_ke_scale


def test_translational_motion_above_the_tolerance_keeps_compression_going():
    tol = 1e-3
    _, _, s, p = _free_grains(ke_tr_ratio=10 * tol)
    assert p.settle_tol == tol
    res = S.advance(s, 3 * p.settle_steps, stage=K.STAGE_COMPRESSION)
    assert res.code == K.RC_NSTEPS and s.IS[K.IS_SETTLE] == 0


def test_quiet_translation_settles_after_the_window():
    _, _, s, p = _free_grains(ke_tr_ratio=0.3e-3)
    res = S.advance(s, 3 * p.settle_steps, stage=K.STAGE_COMPRESSION)
    assert res.code == K.RC_SETTLED and res.steps == p.settle_steps


def test_scale_follows_the_gap():
    # the same velocities: quiet at h, too fast at h / 2 (the scale goes as h^2)
    _, _, s, p = _free_grains(ke_tr_ratio=0.3e-3)
    v = s.v.copy()
    _, _, s2, p2 = _free_grains(h_factor=0.5)
    s2.v[:] = v
    res = S.advance(s2, 3 * p2.settle_steps, stage=K.STAGE_COMPRESSION)
    assert res.code == K.RC_NSTEPS


def test_spinning_rattlers_do_not_hold_compression():
    # rotational KE 1e3 x the scale (a rattler keeps its spin for ever): not counted
    _, _, s, p = _free_grains(ke_rot_ratio=1e3)
    res = S.advance(s, 3 * p.settle_steps, stage=K.STAGE_COMPRESSION)
    assert res.code == K.RC_SETTLED and res.steps == p.settle_steps
