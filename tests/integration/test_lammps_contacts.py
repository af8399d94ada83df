"""The contact law and 2D masses as the real LAMMPS runs them (PyPI lammps).

Every test builds its LAMMPS system with the pipeline's own commands
(:func:`md_reference.lammps.input.system_commands`, :func:`~md_reference.lammps.input.setup_script`)
from the scene mapping, so what is tested is what a run uses.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from md_reference.lammps import input as LI
from md_reference.lammps import launch
from md_reference.lammps.io import read_contacts
from md_reference.mapping import (TYPE_BOTTOM, TYPE_GRAIN, body_masses, data_file_text,
                                  protocol_timings, soft_contact_parameters)
from xval.sample import make_sample
from xval.scene import DEFAULT_SCENE_PATH, load_scene

pytestmark = [pytest.mark.needs_lammps,
              pytest.mark.skipif(not launch.available(), reason="PyPI lammps (with mpich) not importable")]


def _scene(*overrides):
    return load_scene(DEFAULT_SCENE_PATH, ["particles.n=40", "geometry.length=10",
                                           "geometry.height=10", *overrides])


def _data(atoms, box) -> str:
    """A minimal ``Atoms # sphere`` data file: atoms = [(id, type, diameter, x, y)]."""
    xlo, xhi, ylo, yhi = box
    lines = ["test", "", f"{len(atoms)} atoms", "3 atom types", "", f"{xlo!r} {xhi!r} xlo xhi",
             f"{ylo!r} {yhi!r} ylo yhi", "-0.02 0.02 zlo zhi", "", "Atoms # sphere", ""]
    for aid, t, d, x, y in atoms:
        lines.append(f"{aid} {t} {d!r} 2900.0 {x!r} {y!r} 0.0")
    return "\n".join(lines) + "\n"


def _system(tmp_path, scene, atoms, box):
    params = soft_contact_parameters(scene)
    (tmp_path / "d.data").write_text(_data(atoms, box))
    lmp = launch.open_lammps(tmp_path / "log.lammps")
    for line in LI.system_commands(scene, params, data_file=str(tmp_path / "d.data")).splitlines():
        lmp.command(line)
    lmp.command(LI.contact_computes().splitlines()[0])
    lmp.command(LI.contact_computes().splitlines()[1])
    lmp.command("fix e2d all enforce2d")
    return lmp, params


def _arr(lmp, name, count):
    a = np.ctypeslib.as_array(lmp.gather_atoms(name, 1, count)).astype(float)
    return a.reshape(-1, count) if count > 1 else a


def test_data_file_read_back_holds_the_scene(tmp_path):
    """ids, radii, positions (bit-exact), 2D masses rho pi r^2, top wall M_w / n_t."""
    s = _scene("walls.top_mass=3.0")
    smp = make_sample(s)
    p = soft_contact_parameters(s)
    t = protocol_timings(s, p)
    (tmp_path / "data.lammps").write_text(data_file_text(s, smp, p))
    lmp = launch.open_lammps(tmp_path / "log.lammps")
    try:
        for line in LI.setup_script(s, smp, p, t, data_file=str(tmp_path / "data.lammps"),
                                   series_file=str(tmp_path / "s.txt"),
                                   strain_file=str(tmp_path / "i.txt")).splitlines():
            lmp.command(line)
        nb, nt = len(smp.bottom_wall), len(smp.top_wall)
        assert lmp.get_natoms() == smp.n + nb + nt
        ids = np.ctypeslib.as_array(lmp.gather_atoms("id", 0, 1))
        assert np.array_equal(ids, np.arange(1, smp.n + nb + nt + 1))
        x = _arr(lmp, "x", 3)
        assert np.array_equal(x[:, :2], np.vstack([smp.position, smp.bottom_wall, smp.top_wall]))
        assert np.all(x[:, 2] == 0.0)
        r = _arr(lmp, "radius", 1)
        assert np.array_equal(r[: smp.n], smp.radius)
        assert np.all(r[smp.n:] == smp.wall_radius)
        m = _arr(lmp, "rmass", 1)
        m_ref, _ = body_masses(smp, p)
        assert np.allclose(m[: smp.n], s.particles.density * math.pi * smp.radius ** 2, rtol=1e-14)
        assert np.allclose(m[-nt:], m_ref[-nt:], rtol=1e-14)
        assert m[-nt:].sum() == pytest.approx(3.0, rel=1e-13)
        assert np.all(m[smp.n:smp.n + nb] > 1e8 * m_ref[smp.n:smp.n + nb])  # effectively infinite
        lmp.command("run 0")
        # h of the loose box, and the top wall's rigid-body mass
        assert lmp.extract_variable("h") == pytest.approx(smp.height, rel=1e-14)
        lmp.command("variable mtop equal mass(top)")
        assert lmp.extract_variable("mtop") == pytest.approx(3.0, rel=1e-13)
    finally:
        lmp.close()


N_PHASE = 8


def _collide(tmp_path, scene, d1, d2, wall=False, u=0.1, spin=0.0):
    """N_PHASE independent head-on collisions of two disks (or of a disk on a frozen
    wall disk), with the contact opening at N_PHASE phases of the time step.

    Returns:
        (v1, v2) before (2,), v_x after (N_PHASE, 2), v_y after, omega_z after, params.
    """
    p = soft_contact_parameters(scene)
    v2 = 0.0 if wall else -u
    closing = u - v2
    t2 = TYPE_BOTTOM if wall else TYPE_GRAIN
    atoms = []
    for k in range(N_PHASE):
        gap = (20.0 + k / N_PHASE) * closing * p.dt
        y = 0.05 + 0.05 * k
        atoms += [(2 * k + 1, TYPE_GRAIN, d1, 0.1, y), (2 * k + 2, t2, d2, 0.1 + 0.5 * (d1 + d2) + gap, y)]
    lmp, p = _system(tmp_path, scene, atoms, (0.0, 0.4, 0.0, 0.05 * N_PHASE + 0.1))
    try:
        lmp.command(f"velocity all set {u!r} 0.0 0.0 units box")
        lmp.command("group second id " + " ".join(str(2 * k + 2) for k in range(N_PHASE)))
        lmp.command(f"velocity second set {v2!r} 0.0 0.0 units box")
        if spin:
            lmp.command(f"set type {TYPE_GRAIN} omega 0.0 0.0 {spin!r}")
            if not wall:
                lmp.command("set group second omega 0.0 0.0 0.0")
        t_c = p.contact_time(p.m_eff_nominal)
        nsteps = int(21 + 5 * t_c / p.dt)
        lmp.command(f"run {nsteps}")
        v = _arr(lmp, "v", 3).reshape(N_PHASE, 2, 3)
        om = _arr(lmp, "omega", 3).reshape(N_PHASE, 2, 3)
        x = _arr(lmp, "x", 3).reshape(N_PHASE, 2, 3)
        assert np.all(x[:, 1, 0] - x[:, 0, 0] > 0.5 * (d1 + d2))  # separated
        return np.array([u, v2]), v[:, :, 0], v[:, :, 1], om[:, :, 2], p
    finally:
        lmp.close()


@pytest.mark.parametrize("pair", ["min-min", "min-max", "max-max", "max-wall"])
def test_restitution_is_the_scene_value_for_every_size_pair(tmp_path, pair):
    """Phase-averaged e within 5 % of the scene's e for three size pairs and a wall
    pair; single collisions within 10 % (the dt = 0.02 t_c phase scatter)."""
    s = _scene()
    dmin, dmax = s.particles.d_min, s.particles.d_max
    d1, d2, wall = {"min-min": (dmin, dmin, False), "min-max": (dmin, dmax, False),
                    "max-max": (dmax, dmax, False), "max-wall": (dmax, s.d_wall, True)}[pair]
    before, after, vy, _, p = _collide(tmp_path, s, d1, d2, wall=wall)
    e = -(after[:, 1] - after[:, 0]) / (before[1] - before[0])
    assert e.mean() == pytest.approx(p.restitution, rel=0.05), f"{pair}: e = {e}"
    assert np.all(np.abs(e / p.restitution - 1) < 0.10), f"{pair}: e = {e}"
    assert np.all(np.abs(vy) < 1e-12)
    m = s.particles.density * math.pi * np.array([d1, d2]) ** 2 / 4
    meff = m[0] if wall else m[0] * m[1] / (m[0] + m[1])
    assert e.mean() == pytest.approx(p.pair_restitution(meff), rel=0.01)  # the mapping's model
    if not wall:  # momentum conserved
        assert np.allclose(after @ m, before @ m, rtol=1e-10, atol=1e-12)


def test_mass_velocity_restitution_depends_on_size_as_predicted(tmp_path):
    s = _scene("md.damping=mass_velocity")
    dmin = s.particles.d_min
    es = {}
    for d in (dmin, s.d):
        sub = tmp_path / f"d{d:g}"
        sub.mkdir()
        before, after, _, _, p = _collide(sub, s, d, d)
        es[d] = np.mean(-(after[:, 1] - after[:, 0]) / (before[1] - before[0]))
        m = s.particles.density * math.pi * d ** 2 / 4
        assert es[d] == pytest.approx(p.pair_restitution(m / 2), rel=0.02)
    assert es[s.d] == pytest.approx(p.restitution, rel=0.05)   # calibrated on the nominal pair
    assert es[dmin] > 1.5 * es[s.d]  # the documented trap: e is size-dependent


@pytest.mark.parametrize("inertia,factor", [("disc", 0.5), ("sphere", 0.4)])
def test_disc_inertia_from_a_spinning_impact(tmp_path, inertia, factor):
    """The tangential impulse J changes m v_t by J and I omega by -r_c J, so
    |dv_t / (r domega)| = I / (m r r_c) ~ I / (m r^2) whatever the friction law."""
    s = _scene(f"md.inertia={inertia}")
    d = s.particles.d_max
    before, after, vy, om, p = _collide(tmp_path, s, d, s.d_wall, wall=True, u=0.05, spin=50.0)
    dvt = vy[:, 0]
    dom = om[:, 0] - 50.0
    assert np.all(np.abs(dvt) > 1e-3)  # friction acted
    ratio = np.abs(dvt / (0.5 * d * dom))
    assert np.allclose(ratio, factor, rtol=0.01)


def _column(tmp_path, scene, g=1000.0):
    """A vertical column of 4 disks resting on a frozen wall disk under gravity g."""
    p_ = scene.particles
    ds = [p_.d_max, p_.d_min, scene.d, p_.d_max]
    x0 = 0.1
    dw = scene.d_wall
    atoms = [(1, TYPE_BOTTOM, dw, x0, 0.05)]
    y = 0.05 + 0.5 * dw
    for k, d in enumerate(ds):
        y += 0.5 * d
        atoms.append((k + 2, TYPE_GRAIN, d, x0, y))
        y += 0.5 * d
    lmp, params = _system(tmp_path, scene, atoms, (0.0, 0.2, 0.0, 0.3))
    try:
        lmp.command(f"fix grav grains gravity {g!r} vector 0 -1 0")
        nsteps = int(400 * params.t_c / params.dt)
        lmp.command(f"run {nsteps}")
        lmp.command(LI.contact_dump_command(str(tmp_path / "c.txt")))
        c = read_contacts(tmp_path / "c.txt", n_grains=10)
        x = _arr(lmp, "x", 3)[:, :2]
        v = _arr(lmp, "v", 3)
        return ds, c, x, v, params
    finally:
        lmp.close()


def test_static_column_carries_the_weight_above(tmp_path):
    s = _scene()
    g = 1000.0
    ds, c, x, v, p = _column(tmp_path, s, g)
    assert np.abs(v).max() < 1e-6  # at rest
    m = s.particles.density * math.pi * np.array(ds) ** 2 / 4
    # contact k (between body k+1 above and k below; bodies are ids - 1) carries the weight above
    fn = {}
    for i, j, f, b in zip(c["i"], c["j"], c["force"], c["branch"]):
        lo, hi = sorted((i, j))
        sign = 1.0 if b[1] > 0 else -1.0  # f on the upper body points up
        fn[(lo, hi)] = sign * f[1] if i == hi else -sign * f[1]
        assert abs(f[0]) < 1e-9 * abs(f[1])
    assert len(fn) == 4 and all(c["active"] == 1)
    for k in range(4):
        pair = (k, k + 1)  # body k (wall disk for k = 0... ids: 1 wall, 2..5 grains)
        weight = g * m[k:].sum()
        assert abs(fn[pair]) == pytest.approx(weight, rel=1e-6)
        # overlap = F / k_n (linear spring, no damping at rest)
        rsum = 0.5 * ((s.d_wall if k == 0 else ds[k - 1]) + ds[k])
        ov = rsum - abs(x[k + 1, 1] - x[k, 1])
        assert ov == pytest.approx(weight / p.k_n, rel=1e-4)


def test_overlap_scales_as_one_over_kappa(tmp_path):
    ovs = []
    for kappa in (1e3, 1e4):
        s = _scene(f"md.stiffness={kappa}")
        sub = tmp_path / f"k{kappa:g}"
        sub.mkdir()
        ds, c, x, v, p = _column(sub, s, 1000.0)
        ovs.append(0.5 * (s.d_wall + ds[0]) - (x[1, 1] - x[0, 1]))
    assert ovs[0] / ovs[1] == pytest.approx(10.0, rel=1e-3)


def test_lost_atoms_are_an_error(tmp_path):
    """A grain that leaves the box (here: moved beyond the fixed y boundary) stops
    the run with LAMMPS's 'Lost atoms' error: ``thermo_modify lost error`` comes
    after the ``thermo_style`` that would reset it (seen failing with ``lost
    ignore`` in the setup script)."""
    s = _scene()
    smp = make_sample(s)
    p = soft_contact_parameters(s)
    t = protocol_timings(s, p)
    (tmp_path / "data.lammps").write_text(data_file_text(s, smp, p))
    lmp = launch.open_lammps(tmp_path / "log.lammps")
    try:
        for line in LI.setup_script(s, smp, p, t, data_file=str(tmp_path / "data.lammps"),
                                   series_file=str(tmp_path / "s.txt"),
                                   strain_file=str(tmp_path / "i.txt")).splitlines():
            lmp.command(line)
        lmp.command("run 1")
        # one step carries grain 1 far below the bottom wall and out of the box
        lmp.command("group lostone id 1")
        lmp.command(f"velocity lostone set 0.0 {-1e3 / p.dt!r} 0.0 units box")
        lmp.command("thermo 1")
        with pytest.raises(Exception, match="[Ll]ost atoms"):
            lmp.command("run 2")
    finally:
        lmp.close()


def test_pair_list_overlaps_are_the_geometric_ones(tmp_path):
    """The run's overlap statistics come from LAMMPS's own pair list (``pid`` ids,
    ``pdist`` distances): the same overlaps as from the positions (KD-tree)."""
    from lammps import LMP_STYLE_LOCAL, LMP_TYPE_ARRAY, LMP_TYPE_VECTOR
    from md_reference import common
    s = _scene()
    p_ = s.particles
    ds = [p_.d_max, p_.d_min, s.d, p_.d_max]
    atoms = [(1, TYPE_BOTTOM, s.d_wall, 0.1, 0.05)]
    y = 0.05 + 0.5 * s.d_wall
    for k, d in enumerate(ds):
        y += 0.5 * d - 1e-4          # overlapping column
        atoms.append((k + 2, TYPE_GRAIN, d, 0.1, y))
        y += 0.5 * d
    lmp, params = _system(tmp_path, s, atoms, (0.0, 0.2, 0.0, 0.3))
    try:
        lmp.command("compute pdist all pair/local dist cutoff radius")
        lmp.command("run 0")
        ids = np.array(lmp.numpy.extract_compute("pid", LMP_STYLE_LOCAL, LMP_TYPE_ARRAY))
        dist = np.array(lmp.numpy.extract_compute("pdist", LMP_STYLE_LOCAL, LMP_TYPE_VECTOR))
        r = _arr(lmp, "radius", 1)
        x = _arr(lmp, "x", 3)[:, :2]
    finally:
        lmp.close()
    ov = np.sort(common.pair_overlaps(ids[:, 0], ids[:, 1], dist, r))
    ref = np.sort(common.overlaps(x, r, 0.2))
    assert len(ov) == 4
    np.testing.assert_allclose(ov, ref, rtol=1e-9)


def test_top_wall_mass_in_a_wall_collision(tmp_path):
    """The rigid top wall (the pipeline's own fix rigid, load off) hit from below by
    one grain: momentum m u = m v' + M v_wall' gives back M = walls.top_mass (3.0,
    not the n_t disks' own mass, nor one disk's M / n_t)."""
    s = _scene("walls.top_mass=3.0")
    smp = make_sample(s)
    p = soft_contact_parameters(s)
    t = protocol_timings(s, p)
    (tmp_path / "data.lammps").write_text(data_file_text(s, smp, p))
    lmp = launch.open_lammps(tmp_path / "log.lammps")
    try:
        for line in LI.setup_script(s, smp, p, t, data_file=str(tmp_path / "data.lammps"),
                                   series_file=str(tmp_path / "s.txt"),
                                   strain_file=str(tmp_path / "i.txt")).splitlines():
            lmp.command(line)
        lmp.command("variable fload equal 0.0")
        lmp.command("fix e2d all enforce2d")
        x = _arr(lmp, "x", 3)
        top_y = smp.top_wall[:, 1].min()
        k = int(np.argmax(x[: smp.n, 1]))                    # the highest grain
        gap = top_y - smp.wall_radius - (x[k, 1] + smp.radius[k])
        u = 0.05
        lmp.command(f"group one id {k + 1}")
        lmp.command(f"velocity one set 0.0 {u!r} 0.0 units box")
        t_c = p.contact_time(p.m_eff_nominal)
        lmp.command(f"run {int((1.5 * gap / u + 20 * t_c) / p.dt)}")   # (a gap between wall disks: it rises further)
        v = _arr(lmp, "v", 3)
        vw = lmp.extract_variable("vy")
    finally:
        lmp.close()
    m = s.particles.density * math.pi * smp.radius[k] ** 2
    assert abs(v[k, 1]) < u and vw > 0       # it bounced, the wall moved up
    others = np.delete(np.arange(smp.n), k)
    assert np.abs(v[others]).max() == 0.0                    # nothing else was touched
    M = m * (u - v[k, 1]) / vw
    assert M == pytest.approx(3.0, rel=1e-9)
