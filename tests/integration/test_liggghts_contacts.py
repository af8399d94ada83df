"""The LIGGGHTS contact law and geometry as the real LIGGGHTS 3.8.0 runs them.

Every test drives ``/usr/bin/liggghts`` with the pipeline's own text
(:mod:`md_reference.liggghts.input`) built from the scene mapping, so what is
tested is what a run uses. Nothing is mocked.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from md_reference import liggghts as G
from md_reference.liggghts import input as lin
from md_reference.liggghts.input import LIG_TYPE_BOTTOM, LIG_TYPE_TOP
from md_reference.liggghts.io import read_atom_dump
from md_reference.liggghts.launch import LiggghtsProcess
from md_reference.liggghts.restitution import measure_restitution
from md_reference.mapping import body_masses, data_file_text, protocol_timings, soft_contact_parameters
from xval.sample import make_sample
from xval.scene import DEFAULT_SCENE_PATH, load_scene

pytestmark = [pytest.mark.needs_liggghts,
              pytest.mark.skipif(not G.available(), reason="liggghts executable not found")]


def _scene(*overrides):
    return load_scene(DEFAULT_SCENE_PATH, ["particles.n=40", "geometry.length=10",
                                           "geometry.height=10", *overrides])


def test_data_file_read_back_holds_the_scene(tmp_path):
    """ids, types, radii and positions (bit-exact), 2D masses rho pi r^2, top wall M_w / n_t,
    bottom wall BOTTOM_MASS_FACTOR x its disk mass."""
    s = _scene("walls.top_mass=3.0")
    smp = make_sample(s)
    p = soft_contact_parameters(s, "liggghts")
    t = protocol_timings(s, p)
    tb = lin.contact_tables(s, smp, p)
    text = data_file_text(s, smp, p, types=lin.atom_types(tb, smp), n_types=tb.n_types)
    (tmp_path / "data.liggghts").write_text(text)
    with LiggghtsProcess(tmp_path, tmp_path / "in.liggghts", tmp_path / "log.liggghts") as proc:
        proc.run(lin.setup_text(s, p, t, tb, source="read_data data.liggghts")
                 + lin.compression_text(s, t, series_file="s.txt", overlap_file="o.txt")
                 + "run 0\n"
                 + 'write_dump all custom atoms.dump id type radius mass x y z '
                   'modify format "%d %d %.17g %.17g %.17g %.17g %.17g"\n'
                 + "write_dump all custom atoms.bin id type radius mass x y z\n")
    _, a = read_atom_dump(tmp_path / "atoms.dump")
    # the frames' binary dump (md_reference.liggghts.io.read_binary_dump): the same bits
    _, b = read_atom_dump(tmp_path / "atoms.bin", ("id", "type", "radius", "mass", "x", "y", "z"))
    assert all(np.array_equal(a[k], b[k]) for k in a)
    order = np.argsort(a["id"])
    nb, nt = len(smp.bottom_wall), len(smp.top_wall)
    n_all = smp.n + nb + nt
    assert np.array_equal(a["id"][order], np.arange(1, n_all + 1))
    x = np.column_stack([a["x"], a["y"]])[order]
    assert np.array_equal(x, np.vstack([smp.position, smp.bottom_wall, smp.top_wall]))
    assert np.all(a["z"] == 0.0)
    r = a["radius"][order]
    assert np.array_equal(r[: smp.n], smp.radius)
    assert np.all(r[smp.n:] == smp.wall_radius)
    types = a["type"][order].astype(int)
    assert np.array_equal(types[: smp.n], tb.grain_type)
    assert np.all(types[smp.n: smp.n + nb] == LIG_TYPE_BOTTOM) and np.all(types[smp.n + nb:] == LIG_TYPE_TOP)
    m_ref, _ = body_masses(smp, p)
    m_ref[smp.n:smp.n + nb] *= lin.BOTTOM_MASS_FACTOR   # the bottom wall: effectively infinite
    np.testing.assert_allclose(a["mass"][order], m_ref, rtol=1e-13)
    assert math.isclose(a["mass"][order][smp.n + nb:].sum(), 3.0, rel_tol=1e-12)
    # a 3D sphere mass would be (4/3) r rho pi r^2: off by a factor 2/3 d / 1 m
    assert not np.allclose(a["mass"][order][: smp.n],
                           4.0 / 3.0 * np.pi * smp.radius ** 3 * p.density)


def test_contact_tables_bound_the_restitution_spread():
    """k_n = kappa Sigma in every entry; the mass classes keep the analytic e of
    every grain pair within the stated bound of the target."""
    s = load_scene(DEFAULT_SCENE_PATH)
    smp = make_sample(s)
    p = soft_contact_parameters(s, "liggghts")
    tb = lin.contact_tables(s, smp, p)
    assert np.all(tb.k_n == s.md.stiffness * s.pressure)
    assert np.all(tb.k_t == s.md.tangential_stiffness_ratio * tb.k_n)
    assert 1 < tb.n_classes <= lin.MAX_GRAIN_CLASSES
    assert tb.e_bound <= lin.CLASS_RESTITUTION_TOLERANCE
    m = np.pi * smp.radius ** 2 * p.density
    rng = np.random.default_rng(0)
    i, j = rng.integers(0, smp.n, 400), rng.integers(0, smp.n, 400)
    meff = m[i] * m[j] / (m[i] + m[j])
    gam = tb.gamman[tb.grain_type[i] - 1, tb.grain_type[j] - 1]
    zeta = gam * meff / (2.0 * np.sqrt(p.k_n * meff))
    e = lin.linear_restitution(zeta)
    e_law = lin.linear_restitution(p.damping_factor / 2)  # the mapping's zeta, every pair
    assert np.max(np.abs(e / e_law - 1.0)) <= tb.e_bound + 1e-12


@pytest.mark.parametrize("damping", ["restitution", "mass_velocity"])
def test_two_disk_restitution(tmp_path, damping):
    """Head-on collisions in LIGGGHTS with the run's tables (e averaged over 8
    phases of the step grid at first touch).

    restitution: e within 5 % of the target for d_min-d_min, d-d, d_max-d_max,
    d_min-d_max and both walls (measured 0.099 ... 0.103 for 0.1).
    mass_velocity (LIGGGHTS-native): e follows the mapping's size dependence
    within 3 % (0.26 for d_min pairs ... 0.008 against the bottom wall) and is
    the target for the nominal pair.
    """
    s = _scene(f"md.damping={damping}")
    p = soft_contact_parameters(s, "liggghts")
    res = measure_restitution(s, tmp_path)
    e = np.array([r["e_measured"] for r in res])
    assert len(res) == 6
    if damping == "restitution" and not p.limit_damping:
        np.testing.assert_allclose(e, p.restitution, rtol=0.05)
    elif damping == "restitution":
        pytest.fail("mapping clips the normal force: e cannot reach the target (see report)")
    else:
        nominal = [r for r in res if r["kind"] == "grain" and r["d1"] == r["d2"] == s.d][0]
        assert math.isclose(nominal["e_measured"], p.restitution, rel_tol=0.05)
        assert e.max() / e.min() > 5.0
        for r in res:  # the mapping's phase-averaged velocity-Verlet prediction
            assert math.isclose(r["e_measured"], r["e_analytic"], rel_tol=0.03), r


def test_restitution_with_clipped_force_is_higher(tmp_path):
    """With the normal force clipped at 0 (limitForce on) the same dashpot gives
    e well above 0.1 (about 0.26): the clip is not a small correction at e = 0.1."""
    s = _scene()
    p = dataclasses.replace(soft_contact_parameters(s, "liggghts"), limit_damping=True)
    res = measure_restitution(s, tmp_path, params=p,
                                which=[("grain", s.d, s.d), ("grain", s.particles.d_min, s.particles.d_max)])
    for r in res:
        assert 0.2 < r["e_measured"] < 0.3, r


def test_lost_atoms_are_an_error(tmp_path):
    """A grain moved beyond the fixed y boundary stops LIGGGHTS with 'Lost atoms'
    (``thermo_modify lost error`` after ``thermo_style``); the LIGGGHTS log goes
    to the given file, nothing is written into the caller's working directory."""
    from xval.engine_api import EngineError
    import os
    s = _scene()
    smp = make_sample(s)
    p = soft_contact_parameters(s, "liggghts")
    t = protocol_timings(s, p)
    tb = lin.contact_tables(s, smp, p)
    (tmp_path / "data.liggghts").write_text(
        data_file_text(s, smp, p, types=lin.atom_types(tb, smp), n_types=tb.n_types))
    caller = tmp_path / "caller"
    caller.mkdir()
    cwd = os.getcwd()
    os.chdir(caller)
    try:
        with pytest.raises(EngineError, match="[Ll]ost atoms"):
            with LiggghtsProcess(tmp_path, tmp_path / "in.liggghts", tmp_path / "log.liggghts") as proc:
                proc.run(lin.setup_text(s, p, t, tb, source="read_data data.liggghts")
                         + lin.compression_text(s, t, series_file="s.txt", overlap_file="o.txt")
                         + f"run 1\ngroup lostone id 1\nvelocity lostone set 0.0 {-1e3 / p.dt!r} 0.0 units box\n"
                         "thermo 1\nrun 2\n")
    finally:
        os.chdir(cwd)
    assert not (caller / "log.liggghts").exists() and (tmp_path / "log.liggghts").exists()
