"""The scene -> soft-contact MD mapping and the engine-neutral converters (no engine needed)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from md_reference import common
from md_reference.mapping import (TYPE_BOTTOM, TYPE_GRAIN, TYPE_TOP, body_masses, box_bounds,
                                  data_file_text, protocol_timings, soft_contact_parameters,
                                  target_restitution)
from xval.sample import make_sample
from xval.scene import DEFAULT_SCENE_PATH, SceneError, load_scene


@pytest.fixture
def scene_factory():
    def make(*overrides):
        return load_scene(DEFAULT_SCENE_PATH, ["particles.n=40", "geometry.length=10",
                                               "geometry.height=10", *overrides])
    return make


def test_stiffness_and_time_step(scene_factory):
    s = scene_factory("md.stiffness=2500.0", "loading.pressure=20000.0", "md.dt_fraction=0.05")
    p = soft_contact_parameters(s)
    assert p.k_n == pytest.approx(2500.0 * 20000.0, rel=1e-15)
    assert p.k_t == pytest.approx(0.5 * p.k_n, rel=1e-15)
    m = s.particles.density * math.pi * (s.particles.d_min / 2) ** 2
    assert p.m_eff_min == pytest.approx(m / 2, rel=1e-14)
    # t_c = pi / sqrt(k/m - (eta/2m)^2) of the smallest pair, eta = 2 zeta sqrt(m k)
    assert p.t_c == pytest.approx(math.pi * math.sqrt(p.m_eff_min / p.k_n) / math.sqrt(1 - p.zeta ** 2),
                                  rel=1e-12)
    assert p.dt == pytest.approx(0.05 * p.t_c, rel=1e-15)


def test_restitution_default_rules(scene_factory):
    assert target_restitution(scene_factory()) == 0.1            # particles.restitution = 0.1 in default.toml
    s = load_scene(DEFAULT_SCENE_PATH, ["particles.restitution=0.3", "md.restitution=0.1"])
    assert target_restitution(s) == 0.1                          # md.restitution wins
    assert target_restitution(load_scene(DEFAULT_SCENE_PATH, ["particles.restitution=0.3"])) == 0.3
    data = {k: dict(v) for k, v in s.to_dict().items()}
    from xval.scene import scene_from_dict
    data["md"] = {k: v for k, v in data["md"].items() if k != "restitution" and v is not None}
    data = {sec: {k: v for k, v in vals.items() if v is not None} for sec, vals in data.items()}
    assert target_restitution(scene_from_dict(data)) == 0.3      # falls back to particles.restitution
    data["particles"]["restitution"] = 0.0
    assert target_restitution(scene_from_dict(data)) == 0.1      # e = 0 (NSCD) -> 0.1


def test_restitution_damping_is_size_independent(scene_factory):
    s = scene_factory("md.restitution=0.3")
    p = soft_contact_parameters(s)
    # calibrated on the integrator for the nominal pair ...
    assert p.pair_restitution(p.m_eff_nominal) == pytest.approx(0.3, rel=1e-9)
    # ... one zeta for every pair: the continuous-time e is the same for all
    e0 = p.pair_restitution(p.m_eff_nominal, continuous=True)
    for meff in (0.01, p.m_eff_min, 10.0):
        assert p.pair_restitution(meff, continuous=True) == pytest.approx(e0, rel=1e-12)
        assert p.pair_restitution(meff) == pytest.approx(0.3, rel=0.05)
    # the value LAMMPS coeff_restitution gets reproduces zeta
    le = math.log(p.restitution_input)
    assert -2 * le / math.hypot(math.pi, le) == pytest.approx(2 * p.zeta, rel=1e-12)


def test_discrete_restitution_converges_to_the_continuous_one():
    from md_reference.mapping import discrete_restitution, restitution_of_zeta
    z = 0.59
    e0 = restitution_of_zeta(z)
    errs = [abs(discrete_restitution(z, x) - e0) for x in (0.04, 0.02, 0.01, 0.001)]
    assert errs[0] > errs[1] > errs[2] > errs[3]
    assert errs[3] < 0.01 * e0


def test_mass_velocity_damping_is_size_dependent(scene_factory):
    s = scene_factory("md.damping=mass_velocity")
    p = soft_contact_parameters(s)
    assert p.pair_restitution(p.m_eff_nominal) == pytest.approx(p.restitution, rel=1e-9)
    m_max = s.particles.density * math.pi * (s.particles.d_max / 2) ** 2
    # the small pair is less damped than the nominal one, the large pair more
    assert p.pair_restitution(p.m_eff_min) > 1.5 * p.restitution
    assert p.pair_restitution(m_max / 2) < 0.8 * p.restitution
    assert p.dt == pytest.approx(p.dt_fraction * p.contact_time(p.m_eff_min), rel=1e-15)


def test_hertz_is_refused(scene_factory):
    with pytest.raises(SceneError, match="md.model"):
        soft_contact_parameters(scene_factory("md.model=hertz"))


def test_top_wall_mass_and_masses(scene_factory):
    s = scene_factory("walls.top_mass=2.5")
    smp = make_sample(s)
    p = soft_contact_parameters(s)
    m, inertia = body_masses(smp, p)
    nb, nt = len(smp.bottom_wall), len(smp.top_wall)
    assert m[-nt:].sum() == pytest.approx(2.5, rel=1e-14)
    assert p.top_density * math.pi * smp.wall_radius ** 2 == pytest.approx(2.5 / nt, rel=1e-14)
    assert np.allclose(m[: smp.n], s.particles.density * math.pi * smp.radius ** 2, rtol=1e-15)
    assert np.allclose(inertia[: smp.n], 0.5 * m[: smp.n] * smp.radius ** 2, rtol=1e-15)
    sph = soft_contact_parameters(scene_factory("md.inertia=sphere"))
    assert sph.inertia_factor == 0.4


def test_data_file_round_trips_the_sample(scene_factory):
    s = scene_factory()
    smp = make_sample(s)
    p = soft_contact_parameters(s)
    text = data_file_text(s, smp, p)
    lines = text.splitlines()
    start = lines.index("Atoms # sphere") + 2
    rows = [ln.split() for ln in lines[start:] if ln.strip()]
    nb, nt = len(smp.bottom_wall), len(smp.top_wall)
    assert len(rows) == smp.n + nb + nt
    assert f"{smp.n + nb + nt} atoms" in text
    ids = np.array([int(r[0]) for r in rows])
    types = np.array([int(r[1]) for r in rows])
    diam = np.array([float(r[2]) for r in rows])
    xy = np.array([[float(r[4]), float(r[5])] for r in rows])
    assert np.array_equal(ids, np.arange(1, smp.n + nb + nt + 1))
    assert np.array_equal(types, [TYPE_GRAIN] * smp.n + [TYPE_BOTTOM] * nb + [TYPE_TOP] * nt)
    # bit-exact float64 round trip
    assert np.array_equal(diam[: smp.n], 2.0 * smp.radius)
    assert np.array_equal(xy, np.vstack([smp.position, smp.bottom_wall, smp.top_wall]))
    xlo, xhi, ylo, yhi, _, _ = box_bounds(s, smp)
    assert xlo == 0.0 and xhi == smp.length
    assert ylo < smp.bottom_wall[:, 1].min() - smp.wall_radius
    assert yhi > smp.top_wall[:, 1].max() + smp.wall_radius


def test_protocol_timings(scene_factory):
    s = scene_factory("run.series_every=7", "md.thermo_every=100")
    p = soft_contact_parameters(s)
    t = protocol_timings(s, p)
    assert t.sample_every == 105 and t.settle_window % 7 == 0
    # the drag's terminal speed under the compaction load is the speed cap
    assert t.compression_force_per_atom / t.top_drag_per_atom == pytest.approx(s.max_wall_speed)
    assert t.compression_force_per_atom * len(make_sample(s).top_wall) == pytest.approx(
        s.compression_pressure * s.length)
    h0 = 8 * s.d
    n = t.shear_steps_estimate(s, h0)
    assert n * s.strain_increment(s.wall_speed(h0), t.dt, h0) == pytest.approx(s.run.strain, rel=1e-4)


# ---- common ---------------------------------------------------------------

def test_contacts_from_pairs_puts_the_grain_first():
    n = 3
    c = common.contacts_from_pairs([5, 1], [2, 2], [[1.0, 2.0], [3.0, -4.0]],
                                   [[0.1, 0.2], [0.3, 0.0]], n)
    # pair (5, 2): body 4 is a wall disk -> swapped, force and branch negated
    assert list(c["i"]) == [1, 0] and list(c["j"]) == [4, 1]
    assert np.allclose(c["force"][0], [-1.0, -2.0]) and np.allclose(c["branch"][0], [-0.1, -0.2])
    assert list(c["active"]) == [1, 1]


def test_contact_stress_of_a_compressed_pair():
    # two disks pushed together along y with force F: sigma_yy = F l / (L h) > 0
    F, l, L, h = 10.0, 0.02, 0.5, 0.4
    c = {"force": np.array([[0.0, F]]), "branch": np.array([[0.0, l]])}
    s = common.contact_stress(c, L, h)
    assert s == pytest.approx([0.0, F * l / (L * h), 0.0])


def test_overlaps_match_brute_force():
    rng = np.random.default_rng(4)
    L = 1.0
    x = np.column_stack([rng.uniform(0, L, 200), rng.uniform(0, 0.5, 200)])
    r = rng.uniform(0.01, 0.03, 200)
    ov = np.sort(common.overlaps(x, r, L))
    brute = []
    for i in range(200):
        for j in range(i + 1, 200):
            d = x[i] - x[j]
            d[0] -= L * round(d[0] / L)
            o = r[i] + r[j] - math.hypot(*d)
            if o > 0:
                brute.append(o)
    assert len(ov) == len(brute) > 10
    assert np.allclose(ov, np.sort(brute), rtol=1e-12)


def test_frame_from_atoms_wraps_and_shifts(scene_factory):
    s = scene_factory()
    smp = make_sample(s)
    nb, nt = len(smp.bottom_wall), len(smp.top_wall)
    nbody = smp.n + nb + nt
    L = smp.length
    x = np.vstack([smp.position, smp.bottom_wall, smp.top_wall + [0.0, -0.01]])
    img = np.zeros(nbody)
    x[-nt:, 0] += 0.25 * L       # top wall moved by a quarter box: wrap some disks
    wrapped = x[-nt:, 0] >= L
    x[-nt:, 0][wrapped] -= L
    img[-nt:][wrapped] = 1
    v = np.zeros((nbody, 2))
    v[-nt:, 0] = 0.3
    perm = np.random.default_rng(0).permutation(nbody)
    fr = common.frame_from_atoms(perm + 1, x[perm], v[perm], np.zeros(nbody), img[perm], smp)
    assert np.array_equal(fr["position"], smp.position)
    assert fr["top_shift"] == pytest.approx([0.25 * L, -0.01], abs=1e-14)
    assert fr["bottom_shift"] == pytest.approx([0.0, 0.0])
    assert fr["top_velocity"] == pytest.approx([0.3, 0.0])


def test_series_block_needs_every_column():
    from xval.trajectory import SERIES_COLUMNS
    cols = {k: np.zeros((2, *tail)) for k, tail in SERIES_COLUMNS.items()}
    assert set(common.series_block(**cols)) == set(SERIES_COLUMNS)
    cols.pop("h")
    with pytest.raises(ValueError, match="missing"):
        common.series_block(**cols)


# ---- LAMMPS input text (pure functions; no engine needed) -------------------

def test_lammps_pair_commands_carry_the_mapping(scene_factory):
    from md_reference.lammps.input import pair_commands, setup_script, shear_script
    s = scene_factory("walls.friction=0.5", "md.tangential_stiffness_ratio=0.25")
    p = soft_contact_parameters(s)
    text = pair_commands(p)
    lines = text.splitlines()
    assert lines[0] == "pair_style granular"
    assert lines[1].startswith(f"pair_coeff * * hooke {p.k_n!r} {p.restitution_input!r} "
                               f"tangential linear_history {p.k_t!r} 0.5 {s.particles.friction!r}")
    assert "damping coeff_restitution" in lines[1] and "limit_damping" not in text
    assert lines[2].startswith("pair_coeff 1 2 ") and lines[2].split()[10] == "0.5"
    assert lines[3].startswith("pair_coeff 1 3 ") and lines[3].split()[10] == "0.5"
    assert "exclude type 2 2" in lines[4] and "exclude type 2 3" in lines[4]
    mv = pair_commands(soft_contact_parameters(scene_factory("md.damping=mass_velocity")))
    assert "damping mass_velocity" in mv
    smp = make_sample(s)
    t = protocol_timings(s, p)
    setup = setup_script(s, smp, p, t)
    assert f"set type 1 density/disc {s.particles.density!r}" in setup
    assert "fix integ grains nve/sphere disc" in setup
    assert f"timestep {p.dt!r}" in setup
    assert "fix wall top rigid single force * off on off torque * off off off" in setup
    sh = shear_script(s, 0.125, t)
    assert "velocity top set 0.125 NULL 0.0 units box" in sh
    assert "fix mv bottom move linear -0.125 0.0 0.0" in sh
    fixed = shear_script(scene_factory("walls.bottom=fixed"), 0.125, t)
    assert "move" not in fixed


# ---- what the two pipelines share (md_reference.common, data_file_text types=) ----

def test_data_file_with_engine_types(scene_factory):
    """types= changes only the type column and the type count (LIGGGHTS's mass classes)."""
    s = scene_factory()
    smp = make_sample(s)
    p = soft_contact_parameters(s)
    nb, nt = len(smp.bottom_wall), len(smp.top_wall)
    default = [TYPE_GRAIN] * smp.n + [TYPE_BOTTOM] * nb + [TYPE_TOP] * nt
    assert data_file_text(s, smp, p, types=default) == data_file_text(s, smp, p)
    other = np.array([5] * smp.n + [1] * nb + [2] * nt)
    a = data_file_text(s, smp, p).splitlines()
    b = data_file_text(s, smp, p, types=other, n_types=7).splitlines()
    assert "7 atom types" in b and len(a) == len(b)
    start = a.index("Atoms # sphere") + 2
    for la, lb, t in zip(a[start:], b[start:], other):
        ra, rb = la.split(), lb.split()
        assert rb[1] == str(t) and ra[:1] + ra[2:] == rb[:1] + rb[2:]
    with pytest.raises(ValueError):
        data_file_text(s, smp, p, types=other[:-1])


def test_settle_rule():
    """|dh/dt| / h and KE / scale below the tolerance, SETTLE_WINDOWS windows in a row."""
    ok = common.settle_check(1.0, 1.0 + 1e-9, 100, 1e-3, 0.5, 1e3, 1e-3, 0)
    assert ok.ok_windows == 1 and not ok.settled and ok.ke == pytest.approx(5e-4)
    assert ok.rate == pytest.approx(1e-9 / (1.0 + 1e-9) / 0.1)
    again = common.settle_check(1.0, 1.0, 100, 1e-3, 0.5, 1e3, 1e-3, ok.ok_windows)
    assert again.settled and common.SETTLE_WINDOWS == 2
    assert common.settle_check(1.0, 1.01, 100, 1e-3, 0.5, 1e3, 1e-3, 1).ok_windows == 0  # h moves
    assert common.settle_check(1.0, 1.0, 100, 1e-3, 2.0, 1e3, 1e-3, 1).ok_windows == 0   # KE high


def test_settle_ke_scale_decides(scene_factory):
    """The KE scale is the grains' kinetic energy at the shear wall speed,
    1/2 M v(h)^2: a KE the former scale N Sigma_c d^2 (kappa x the elastic
    energy, ~1e4 x larger here) let through keeps the compression going; a
    quieter one ends it."""
    s = scene_factory()
    smp = make_sample(s)
    rho = s.particles.density
    h = 8 * s.d
    M = rho * math.pi * np.sum(smp.radius ** 2)
    from xval.settle import settle_ke_scale
    scale = settle_ke_scale(s, smp, rho, h)
    assert scale == pytest.approx(0.5 * M * s.wall_speed(h) ** 2, rel=1e-12)
    old = s.particles.n * s.compression_pressure * s.d ** 2
    assert old > 100 * scale          # the old scale could not decide anything
    tol = s.compression.settle_tolerance
    ke = 10 * tol * scale             # far below tol x old, ten times above tol x new
    assert ke < tol * old
    busy = common.settle_check(h, h, 100, 1e-4, ke, scale, tol, 1)
    assert busy.ok_windows == 0 and not busy.settled      # keeps the compression going
    quiet = common.settle_check(h, h, 100, 1e-4, 0.1 * tol * scale, scale, tol, 1)
    assert quiet.settled                                  # ends it


def test_chunk_steps():
    """Whole series rows up to the goal, at least one, capped."""
    assert common.chunk_steps(0.0, 0.05, 1e-4, 10, 10000) == 500
    assert common.chunk_steps(0.0, 0.0501, 1e-4, 10, 10000) == 510
    assert common.chunk_steps(0.06, 0.05, 1e-4, 10, 10000) == 10
    assert common.chunk_steps(0.0, 5.0, 1e-4, 10, 1000) == 1000


def test_series_reader_reads_complete_rows_once(tmp_path):
    f = tmp_path / "s.txt"
    plain = common.SeriesReader(f)
    tagged = common.SeriesReader(f, tag="XS")
    assert plain.read().shape == (0, 0)
    f.write_text("# header\n1 2.5\n2 3.5\n3 4")          # last line incomplete
    assert np.array_equal(plain.read(), [[1, 2.5], [2, 3.5]])
    with open(f, "a") as fh:
        fh.write(".5\n")
    assert np.array_equal(plain.read(), [[3, 4.5]]) and plain.read().shape == (0, 0)
    f.write_text("XS 1 2\nother line\nXS 3 4\n")
    assert np.array_equal(tagged.read(), [[1, 2], [3, 4]])
    bad = tmp_path / "b.txt"
    bad.write_text("XS 1 x\n")
    with pytest.raises(Exception, match="unreadable row"):
        common.SeriesReader(bad, tag="XS", engine="LIGGGHTS").read()


def _binary_dump(step, rows, chunks=1, box=(0.0, 1.0, -0.1, 1.1, -0.02, 0.02)) -> bytes:
    """A binary ``dump custom`` as LIGGGHTS 3 writes it (its header, then chunks)."""
    import struct
    rows = np.asarray(rows, np.float64)
    n, size_one = rows.shape
    head = struct.pack("<qqi6i6dii", step, n, 0, 0, 0, 1, 1, 0, 0, *box, size_one, chunks)
    parts = np.array_split(rows, chunks)
    return head + b"".join(struct.pack("<i", p.size) + p.tobytes() for p in parts)


def test_binary_dump_reader_reads_every_chunk_bit_for_bit(tmp_path):
    from md_reference.liggghts.io import read_atom_dump, read_binary_dump
    rng = np.random.default_rng(3)
    rows = np.column_stack([np.arange(1, 8), rng.normal(size=(7, 3)) * 1e-3 + np.pi])
    f = tmp_path / "a.bin"
    f.write_bytes(_binary_dump(120, rows, chunks=3))          # three ranks' chunks
    step, a = read_binary_dump(f)
    assert step == 120 and a.shape == (7, 4) and np.array_equal(a, rows)
    step, cols = read_atom_dump(f, ("id", "x", "y", "vx"))
    assert np.array_equal(cols["vx"], rows[:, 3])
    with pytest.raises(ValueError, match="column names"):
        read_atom_dump(f)
    with pytest.raises(Exception, match="columns, expected"):
        read_atom_dump(f, ("id", "x"))
    f.write_bytes(_binary_dump(120, rows)[:-8])                # a half-written file
    with pytest.raises(Exception, match="do not match"):
        read_binary_dump(f)
    f.write_bytes(b"\0" * 10)
    with pytest.raises(Exception, match="shorter than its header"):
        read_binary_dump(f)


def test_liggghts_class_cap_is_not_silent(scene_factory):
    """When the mass-class cap stops the binning before the restitution bound is
    met, contact_tables warns (the bound is then reported in not_honoured)."""
    import warnings
    from md_reference.liggghts import input as lin
    s = scene_factory()
    smp = make_sample(s)
    p = soft_contact_parameters(s, "liggghts")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        tb = lin.contact_tables(s, smp, p)        # the default cap suffices: no warning
    assert tb.e_bound <= lin.CLASS_RESTITUTION_TOLERANCE
    with pytest.warns(RuntimeWarning, match="cap"):
        capped = lin.contact_tables(s, smp, p, max_classes=2)
    assert capped.n_classes == 2 and capped.e_bound > lin.CLASS_RESTITUTION_TOLERANCE


def test_shared_protocol_rules(scene_factory):
    """One rule per decision for both MD pipelines (md_reference.protocol): the h
    offset of the top wall, the KE runaway limit, the shear checkpoint schedule."""
    from md_reference.liggghts import input as lin
    from md_reference import protocol
    for rows in (1, 2):
        s = scene_factory(f"walls.rows={rows}")
        smp = make_sample(s)
        off = protocol.top_offset(smp)
        assert off == pytest.approx(smp.top_wall[:, 1].mean() - smp.height, abs=1e-15)
        assert (off > 0) == (rows == 2)
        assert protocol.top_offset(smp) == off
        p = soft_contact_parameters(s, "liggghts")
        text = lin.setup_text(s, p, protocol_timings(s, p), lin.contact_tables(s, smp, p),
                              source="read_data x", sample=smp)
        assert f"variable h equal xcm(top,y)-{off!r}" in text
    s = scene_factory()
    smp = make_sample(s)
    scale = protocol.runaway_ke_scale(s, smp, s.particles.density)
    assert scale > s.particles.n * s.pressure * s.d ** 2
    assert not protocol.ke_runaway(0.99 * protocol.KE_RUNAWAY_FACTOR * scale, scale)
    assert protocol.ke_runaway(1.01 * protocol.KE_RUNAWAY_FACTOR * scale, scale)
    assert protocol.ke_runaway(float("nan"), scale)
    assert protocol.shear_checkpoint_due(0.30, 0.20) and not protocol.shear_checkpoint_due(0.29, 0.2)


def test_overlap_mean_is_over_every_contact():
    """Per-sample reductions (max, mean, sum) -> one mean over all contact samples:
    10 contacts of mean 1 and 2 of mean 4 give 18 / 12 = 1.5, not (1 + 4) / 2;
    empty samples are skipped."""
    mx, tot, n = common.reduced_overlap_samples([2.0, 5.0, -1e20], [1.0, 4.0, 0.0], [10.0, 8.0, 0.0])
    assert (mx, n) == (5.0, 12) and tot / n == pytest.approx(1.5)
    assert common.overlap_facts(mx, tot, n, 1.0)["mean_overlap"] == pytest.approx(1.5)
    assert common.reduced_overlap_samples([], [], []) == (0.0, 0.0, 0)


def test_top_wall_period_bounds_the_time_step():
    # t_w = pi sqrt(M_w / (n_t k_n)): the default wall is 0.023 t_w per step, far inside
    # the bound; a wall 100x lighter is 0.23 t_w and is refused naming walls.top_mass
    import math

    from md_reference.mapping import check_top_wall_time_step, top_wall_period
    from xval.sample import make_sample
    from xval.scene import DEFAULT_SCENE_PATH, SceneError, load_scene
    s = load_scene(DEFAULT_SCENE_PATH)
    p = soft_contact_parameters(s)
    n_t = len(make_sample(s).top_wall)
    assert top_wall_period(s, p) == pytest.approx(math.pi * math.sqrt(s.top_mass / (n_t * p.k_n)))
    assert p.dt / top_wall_period(s, p) == pytest.approx(0.0232, rel=0.01)
    check_top_wall_time_step(s, p)
    light = s.replace(**{"walls.top_mass": s.top_mass / 100})
    with pytest.raises(SceneError, match=r"walls\.top_mass.*0\.23 t_w"):
        check_top_wall_time_step(light, soft_contact_parameters(light))
