"""Scene model: loading, derived quantities, hashes, and every bad input."""
from __future__ import annotations

import math
import subprocess
import sys

import pytest

from xval import cli
from xval.scene import SceneError, load_scene, parameter_docs, scene_from_toml
from tests.conftest import BASE_SCENE, INPUTS


def test_all_inputs_load_and_default_is_embedded():
    files = sorted(INPUTS.glob("*.toml"))
    assert len(files) >= 14
    for f in files:
        s = load_scene(f)
        assert s.particles.n >= 1
    from xval.scene import DEFAULT_SCENE_PATH
    assert load_scene(DEFAULT_SCENE_PATH).particles.n == 300


def test_derived_quantities(make_scene):
    s = make_scene()
    assert s.d == pytest.approx(0.015)
    # L = n_w l_w exactly, l_w = k d_w, d_w = R d
    assert s.d_wall == pytest.approx(0.5 * 0.015)
    assert s.wall_spacing == pytest.approx(1.7 * s.d_wall)
    assert s.length == s.n_wall * s.wall_spacing
    assert s.n_wall == round(12 * 0.015 / s.wall_spacing)
    # roughness angle (erratum applied): sin = k R / (1 + R)
    assert math.sin(s.roughness_angle) == pytest.approx(1.7 * 0.5 / 1.5)
    # I_e = gamma_e d sqrt(rho / Sigma)
    assert s.inertial_number == pytest.approx(0.01)
    assert s.shear_rate == pytest.approx(0.01 / (0.015 * math.sqrt(2900 / 1e4)))
    assert s.wall_speed(0.2) == pytest.approx(0.5 * s.shear_rate * 0.2)  # counter
    sf = make_scene('walls.bottom="fixed"')
    assert sf.wall_speed(0.2) == pytest.approx(sf.shear_rate * 0.2)
    assert s.strain_increment(1.0, 1e-4, 0.2) == pytest.approx(2 * 1e-4 / 0.2)
    assert sf.strain_increment(1.0, 1e-4, 0.2) == pytest.approx(1e-4 / 0.2)
    # default top-wall mass: its disks' mass
    assert s.top_mass == pytest.approx(s.n_wall * 2900 * math.pi * s.d_wall ** 2 / 4)
    assert make_scene("walls.top_mass=2.5").top_mass == 2.5


def test_source_numbers_for_roughness_angle(make_scene):
    # docs/spec/method.md §2: delta_w from 0.35 to 0.73 rad for R in [0.25, 0.65] at k = 1.7
    lo = make_scene("walls.roughness_ratio=0.25").roughness_angle
    hi = make_scene("walls.roughness_ratio=0.65").roughness_angle
    assert lo == pytest.approx(0.35, abs=0.01)
    assert hi == pytest.approx(0.73, abs=0.01)


def test_roughness_angle_inverse(make_scene):
    s = make_scene("walls.roughness_angle=0.4")
    assert s.roughness_ratio == pytest.approx(0.30, abs=0.005)  # docs/spec/method.md §7
    assert s.roughness_angle == pytest.approx(0.4, rel=1e-12)
    assert make_scene("walls.roughness_angle=0.44").roughness_ratio == pytest.approx(0.33, abs=0.005)


def test_inertial_number_and_shear_rate_are_exchangeable(make_scene):
    a = make_scene("loading.shear_rate=3.0", "loading.pressure=6e4")
    assert a.inertial_number == pytest.approx(0.0081 * 3 * math.sqrt(1e4 / 6e4), rel=0.01)
    b = make_scene(f"loading.inertial_number={a.inertial_number!r}", "loading.pressure=6e4")
    assert b.shear_rate == pytest.approx(3.0, rel=1e-12)


def test_hashes(make_scene):
    s = make_scene()
    assert s.scene_hash() == make_scene().scene_hash()
    # engine settings do not change the physical scene hash
    t = make_scene("nscd.dt=2e-4", "md.stiffness=1e3")
    assert t.scene_hash() == s.scene_hash()
    assert t.engine_hash("nscd") != s.engine_hash("nscd")
    assert t.engine_hash("lammps") != s.engine_hash("lammps")
    assert s.engine_hash("lammps") != s.engine_hash("liggghts")
    assert make_scene("loading.pressure=2e4").scene_hash() != s.scene_hash()


def test_sample_and_physics_hashes(make_scene):
    s = make_scene()
    # the name, run length and output settings are not the sample; engine settings neither
    same = make_scene('scene.name="renamed"', "run.strain=7.0", "run.output_every=0.05",
                      "nscd.dt=2e-4", "md.stiffness=1e3")
    assert same.sample_hash() == s.sample_hash() and same.physics_hash() == s.physics_hash()
    assert same.scene_hash() != s.scene_hash()  # scene_hash kept as it was
    # another seed: another sample, the same physics (a replica)
    rep = make_scene("scene.seed=12345")
    assert rep.sample_hash() != s.sample_hash() and rep.physics_hash() == s.physics_hash()
    # any physical key changes both
    for key in ("loading.pressure=2e4", "particles.friction=0.5", "walls.roughness_ratio=0.4",
                "particles.n=50", "compression.pressure=2e4"):
        o = make_scene(key)
        assert o.sample_hash() != s.sample_hash() and o.physics_hash() != s.physics_hash(), key


def test_toml_round_trip(make_scene):
    s = make_scene("walls.roughness_angle=0.44", "md.inertia=\"sphere\"")
    again = scene_from_toml(s.to_toml())
    assert again == s
    assert again.scene_hash() == s.scene_hash()


def test_every_key_documented():
    docs = parameter_docs()
    assert "loading.pressure" in docs and "[Pa]" in docs["loading.pressure"]
    assert all(docs.values())


def test_override_types(make_scene):
    s = make_scene("particles.n=50", "scene.name=abc", "run.steady_from=0.1")
    assert s.particles.n == 50 and s.scene.name == "abc" and s.run.steady_from == 0.1


# ---------------------------------------------------------------------------
# bad input: one line naming the key, exit code 2, nothing written
# ---------------------------------------------------------------------------

BAD = [
    ("particles.colour=1", "particles.colour: unknown key"),
    ("particles.n=\"many\"", "particles.n: expected an integer"),
    ("particles.d_min=0", "particles.d_min: must be > 0"),
    ("particles.d_min=-0.01", "particles.d_min: must be > 0"),
    ("particles.d_min=0.02", "particles.d_min: must be < particles.d_max"),
    ("particles.d_min=0.03", "particles.d_min: must be < particles.d_max"),
    ("particles.n=0", "particles.n: must be >= 1"),
    ("particles.density=0", "particles.density: must be > 0"),
    ("particles.density=-5", "particles.density: must be > 0"),
    ("loading.pressure=0", "loading.pressure: must be > 0"),
    ("loading.shear_rate=-1", "loading.shear_rate: must be > 0"),
    ("loading.inertial_number=0", "loading.inertial_number: must be > 0"),
    ("particles.friction=-0.1", "particles.friction: must be >= 0"),
    ("walls.friction=-0.1", "walls.friction: must be >= 0"),
    ("particles.restitution=1.5", "particles.restitution: must be in [0, 1]"),
    ("particles.restitution=-0.1", "particles.restitution: must be in [0, 1]"),
    ("walls.spacing_factor=1.0", "walls.spacing_factor: must be > 1"),
    ("walls.spacing_factor=0.5", "walls.spacing_factor: must be > 1"),
    ("walls.roughness_angle=1.6", "walls.roughness_angle: no valid R"),
    ("walls.spacing_factor=3.5", "single-row wall gap"),
    ("walls.bottom=\"sliding\"", "walls.bottom: must be"),
    ("particles.n=5000", "geometry.height: the loose box holds"),
    ("bogus.key=1", "unknown section"),
    ("run.strain=0", "run.strain: must be > 0"),
    ("nscd.theta=0.3", "nscd.theta: must be in [0.5, 1]"),
    ("nscd.threads=0", "nscd.threads: must be >= 1"),
    ("nscd.extrapolate_every=1", "nscd.extrapolate_every: must be 0 (off) or >= 2"),
    ("md.dt_fraction=0.5", "md.dt_fraction"),
    ("md.restitution=0", "md.restitution"),
    ("md.inertia=\"cube\"", "md.inertia"),
]


def _run_cli(capsys, argv):
    rc = cli.main(argv)
    err = capsys.readouterr().err.strip()
    return rc, err


@pytest.mark.parametrize("override,message", BAD)
def test_bad_override_exit_2(tmp_path, capsys, override, message):
    scene = tmp_path / "s.toml"
    scene.write_text(BASE_SCENE)
    out = tmp_path / "out"
    rc, err = _run_cli(capsys, ["run", str(scene), "--engine", "nscd", "--out", str(out),
                                "--set", override])
    assert rc == 2
    assert len(err.splitlines()) == 1, err
    assert message in err
    assert not out.exists()


def _scene_without(key_line: str) -> str:
    return "\n".join(l for l in BASE_SCENE.splitlines() if l.strip() != key_line)


@pytest.mark.parametrize("text,message", [
    (_scene_without("n = 60"), "particles.n: missing required key"),
    (_scene_without("pressure = 1e4"), "loading.pressure: missing required key"),
    (_scene_without("spacing_factor = 1.7").replace("roughness_ratio = 0.5", "roughness_angle = 0.4"),
     "walls.spacing_factor: missing required key"),
    (_scene_without("roughness_ratio = 0.5"), "walls.roughness_ratio: missing"),
    (_scene_without("inertial_number = 0.01"), "loading.shear_rate: missing"),
    (BASE_SCENE.replace("length = 12", "length = \"long\""), "geometry.length: expected a number"),
    (BASE_SCENE.replace("n = 60", "n = 60.5"), "particles.n: expected an integer"),
    (BASE_SCENE.replace("seed = 3", "seed = 3\nseed = 4"), "malformed TOML"),
    (BASE_SCENE.replace("[walls]", "[walls"), "line"),
    (BASE_SCENE.replace("[walls]", "[walls]\nrows = 2\nrows2 = 1"), "walls.rows2: unknown key"),
    (BASE_SCENE + "\n[walls.extra]\na = 1\n", "walls.extra: unknown key"),
])
def test_bad_file_exit_2(tmp_path, capsys, text, message):
    scene = tmp_path / "s.toml"
    scene.write_text(text)
    out = tmp_path / "out"
    rc, err = _run_cli(capsys, ["run", str(scene), "--engine", "nscd", "--out", str(out)])
    assert rc == 2
    assert len(err.splitlines()) == 1, err
    assert message in err
    assert not out.exists()


def test_malformed_toml_names_the_line(tmp_path):
    scene = tmp_path / "s.toml"
    scene.write_text(BASE_SCENE.replace("[walls]", "[walls"))
    with pytest.raises(SceneError, match=r"line 9"):
        load_scene(scene)


def test_missing_file_unknown_engine_existing_dir(tmp_path, capsys):
    out = tmp_path / "out"
    rc, err = _run_cli(capsys, ["run", str(tmp_path / "nope.toml"), "--engine", "nscd", "--out", str(out)])
    assert rc == 2 and "not found" in err and len(err.splitlines()) == 1
    scene = tmp_path / "s.toml"
    scene.write_text(BASE_SCENE)
    rc, err = _run_cli(capsys, ["run", str(scene), "--engine", "gromacs", "--out", str(out)])
    assert rc == 2 and "unknown engine" in err and len(err.splitlines()) == 1
    assert not out.exists()
    out.mkdir()
    (out / "keep").write_text("x")
    rc, err = _run_cli(capsys, ["run", str(scene), "--engine", "nscd", "--out", str(out)])
    assert rc == 2 and "--resume" in err and "--force" in err and len(err.splitlines()) == 1
    assert sorted(p.name for p in out.iterdir()) == ["keep"]
    rc, err = _run_cli(capsys, ["run", str(scene), "--engine", "nscd", "--out", str(tmp_path / "new"),
                                "--resume"])
    assert rc == 2 and "nothing to resume" in err
    rc, err = _run_cli(capsys, ["run", str(scene), "--engine", "nscd", "--out", str(out),
                                "--set", "noequals"])
    assert rc == 2 and "KEY=VALUE" in err


def test_console_script_help_lists_subcommands():
    exe = [sys.executable, "-m", "xval.cli", "--help"]
    out = subprocess.run(exe, capture_output=True, text=True, check=True).stdout
    for sub in ("run", "sweep", "compare", "bench", "study", "demo"):
        assert sub in out


def test_every_shipped_scene_passes_every_engine_input_check():
    # a shipped scene that an engine refuses at input is a defect of the scene file
    # (the full-size studies once moved the walls 0.03-0.06 d per step with d_ver = 0.1 d)
    from md_reference import lammps, liggghts
    from nscd import simulation
    from xval.engine_api import RunOptions
    for f in sorted(INPUTS.glob("*.toml")):
        s = load_scene(f)
        simulation.check(s, RunOptions())
        lammps.check(s, RunOptions())
        liggghts.check(s, RunOptions())


# --------------------------------------------------------------------------
# messages a person can act on
# --------------------------------------------------------------------------

@pytest.mark.parametrize("override,message", [
    ("partcles.n=60", "--set partcles.n: unknown section partcles; did you mean particles?"),
    ("particles.frction=0.3", "particles.frction: unknown key; did you mean particles.friction?"),
    ("loading.inertial=0.01", "did you mean loading.inertial_number?"),
    ("walls.xyz=1", "walls.xyz: unknown key (keys of [walls]: "),  # nothing near: the section's keys
])
def test_unknown_names_get_the_nearest_known_one(tmp_path, capsys, override, message):
    scene = tmp_path / "s.toml"
    scene.write_text(BASE_SCENE)
    rc, err = _run_cli(capsys, ["run", str(scene), "--engine", "nscd", "--out", str(tmp_path / "o"),
                                "--set", override])
    assert rc == 2 and len(err.splitlines()) == 1 and message in err, err


def test_an_unknown_section_in_a_file_is_named_at_its_line():
    with pytest.raises(SceneError) as e:
        load_scene_text(BASE_SCENE.replace("[particles]", "[partcles]"))
    assert "s.toml:5: partcles: unknown section; did you mean particles?" in str(e.value)


def load_scene_text(text: str, overrides=()):
    import tempfile
    from pathlib import Path
    d = Path(tempfile.mkdtemp())
    (d / "s.toml").write_text(text)
    return load_scene(d / "s.toml", list(overrides))


@pytest.mark.parametrize("text,where", [
    (BASE_SCENE.replace("n = 60", "n = 0"), "s.toml:6: particles.n: must be >= 1"),
    (BASE_SCENE.replace("length = 12", 'length = "long"'), "s.toml:14: geometry.length: expected a number"),
    (BASE_SCENE.replace("[walls]", "[walls"), "s.toml:9: malformed TOML"),
    (BASE_SCENE.replace("n = 60\n", ""), "s.toml:5: particles.n: missing required key"),  # its table's line
    (BASE_SCENE.replace("[walls]\nroughness_ratio = 0.5\nspacing_factor = 1.7\nbottom = \"counter\"\n", ""),
     "s.toml: walls.spacing_factor: missing"),  # neither key nor table in the file: the file
    (BASE_SCENE.replace("[run]", "[run]\nstrain2 = 1"), "s.toml:20: run.strain2: unknown key; did you mean run.strain?"),
])
def test_errors_in_a_scene_file_name_the_file_and_line(text, where):
    with pytest.raises(SceneError) as e:
        load_scene_text(text)
    assert where in str(e.value)


def test_an_error_of_an_override_is_not_put_on_a_file_line():
    with pytest.raises(SceneError) as e:
        load_scene_text(BASE_SCENE, ["particles.n=0"])
    assert str(e.value) == "particles.n: must be >= 1"


def test_a_sweep_file_given_as_a_scene_says_so():
    with pytest.raises(SceneError, match="a sweep file, not a scene file: run it with xval sweep"):
        load_scene_text('[sweep]\nengines = ["nscd"]\n')


def test_toml_key_lines_tables_arrays_of_tables_and_dotted_keys():
    from xval.scene import toml_key_lines
    text = ('[sweep]\nengines = ["nscd"]\nset = [\n  "run.strain=1",\n]\n'
            '[[axis]]\nkey = "a.b"\n[[axis]]\nkey = "c.d"\nvalues = [1]\n[base.particles]\nn = 3\nx.y = 1\n')
    lines = toml_key_lines(text)
    assert lines["sweep"] == 1 and lines["sweep.engines"] == 2 and lines["sweep.set"] == 3
    assert lines["axis.0.key"] == 7 and lines["axis.1"] == 8 and lines["axis.1.values"] == 10
    assert lines["base.particles.n"] == 12 and lines["base.particles.x.y"] == 13
    assert '"run' not in " ".join(lines)  # a string in a multi-line array is not a key


def test_plausibility_bounds_are_scene_keys_with_a_reason():
    from xval.scene import PLAUSIBLE
    docs = parameter_docs()
    for p in PLAUSIBLE:
        assert p.key in docs and (p.low is not None or p.high is not None) and len(p.why) > 40


@pytest.mark.parametrize("override,refused,warned", [
    ("particles.friction=50", "particles.friction: 50 is above 10, refused", None),
    ("particles.friction=5", None, "particles.friction: 5 is above 2, accepted"),
    ("particles.friction=2", None, None),                 # the bound itself is plausible
    ("walls.friction=20", "walls.friction: 20 is above 10, refused", None),
    ("particles.n=5", "particles.n: 5 is below 10, refused", None),
    ("particles.restitution=0.97", None, "particles.restitution: 0.97 is above 0.95, accepted"),
    ("md.restitution=0.99", None, "md.restitution: 0.99 is above 0.95, accepted"),
    ("loading.inertial_number=0.5", None, "loading.inertial_number: 0.5 is above 0.3, accepted"),
    ("loading.inertial_number=0.1", None, None),
])
def test_implausible_values_are_refused_or_warned_with_the_bound(make_scene, override, refused, warned):
    from xval.scene import implausible
    refusals, warnings = implausible(make_scene(override))
    assert len(refusals) == (1 if refused else 0) and all(refused in r for r in refusals), refusals
    assert len(warnings) == (1 if warned else 0) and all(warned in w for w in warnings), warnings
    assert implausible(make_scene()) == ([], [])  # the test scene is plausible


def test_an_implausible_value_is_refused_at_its_line_and_nothing_is_written(tmp_path, capsys):
    scene = tmp_path / "s.toml"
    scene.write_text(BASE_SCENE.replace("d_max = 0.020", "d_max = 0.020\nfriction = 50"))
    out = tmp_path / "out"
    rc, err = _run_cli(capsys, ["run", str(scene), "--engine", "nscd", "--out", str(out)])
    assert rc == 2 and len(err.splitlines()) == 1, err
    assert f"{scene}:9: particles.friction: 50 is above 10, refused" in err and "typo" in err
    assert not out.exists()


def test_a_warning_is_one_line_on_stderr_and_the_scene_is_accepted(tmp_path):
    from xval.scene import check_plausible
    scene = tmp_path / "s.toml"
    scene.write_text(BASE_SCENE.replace("d_max = 0.020", "d_max = 0.020\nrestitution = 0.97"))
    w = check_plausible(load_scene(scene), scene)
    assert len(w) == 1 and w[0].startswith(f"{scene}:9: particles.restitution: 0.97 is above 0.95, accepted")


def test_sample_differences_names_the_keys_of_the_sample_hash(make_scene):
    from xval.scene import sample_differences
    a = make_scene()
    assert sample_differences(a, make_scene("run.strain=0.5", "nscd.dt=1e-4")) == []  # not the sample's
    b = make_scene("scene.seed=4", "particles.friction=0.4")
    assert sample_differences(a, b) == [("scene.seed", 3, 4), ("particles.friction", 0.29, 0.4)]
    assert (a.sample_hash() == b.sample_hash()) == (sample_differences(a, b) == [])
    assert sample_differences(a.to_dict(), {"scene": {"seed": 3}}) != []  # a table that does not validate
