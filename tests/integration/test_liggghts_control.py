"""LIGGGHTS against LAMMPS: the standing control comparison (issue 5, items 3-4).

Both engines run the same scene through ``xval.runner.run_scene`` (so mu, phi, z
come from the shared ``compare`` code): LIGGGHTS with ``md.damping =
"mass_velocity"`` (its native dashpot, gamman = eta_n0 for every pair; sphere
inertia is all it has) against LAMMPS in the LIGGGHTS-like mode
(``md.inertia = "sphere"``, ``md.damping = "mass_velocity"``, the same k_n).

Scene: the default 300-disk cell at kappa = 1e3 and I_e = 0.1 (cheap steps,
fast decorrelation), 20 strain.

Equivalence (TOST at 5 %): |diff| + 1.645 SE_diff < margin, SE_diff the two
block-averaging errors in quadrature. Margins, a third of what one decade of
I_e changes in the steady state (docs/spec/md_engines.md: mu rises by about 0.1 and phi
falls by about 0.02 from I_e = 0.01 to 0.1) -- an engine difference that large
would move a state point by a third of a decade:

* mu: 0.033; phi: 0.007; z: 0.1 (z changes by about 0.3 over that decade here).

The two engines still differ in small, documented ways: LIGGGHTS runs without
a tangential dashpot (``md_reference.liggghts.input.TANGENTIAL_DAMPING = False``: LIGGGHTS
adds it outside the Coulomb cap, LAMMPS caps the sum), the top wall mass enters
m_eff identically, the bottom wall is frozen in LIGGGHTS and very massive in
LAMMPS.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from md_reference import liggghts as G
from xval.engine_api import RunOptions
from xval.scene import DEFAULT_SCENE_PATH, load_scene

pytestmark = [pytest.mark.slow, pytest.mark.needs_liggghts, pytest.mark.needs_lammps,
              pytest.mark.skipif(not G.available(), reason="liggghts executable not found")]

CONTROL = ["md.stiffness=1e3", "loading.inertial_number=0.1", "run.strain=20",
           "run.output_every=0.05"]
MARGINS = {"mu": 0.033, "phi": 0.007, "z": 0.1}
Z_TOST = 1.645


def _run(tmp_path, engine, *overrides):
    from xval.runner import run_scene
    scene = load_scene(DEFAULT_SCENE_PATH, CONTROL + list(overrides))
    out = tmp_path / engine
    run_scene(scene, engine, out, RunOptions(quiet=True))
    return json.loads((out / "summary.json").read_text())


def equivalent(a: dict, b: dict, key: str, margin: float) -> tuple[bool, float, float]:
    """TOST: (equivalent?, difference, SE of the difference)."""
    d = a[key] - b[key]
    se = math.hypot(a.get(f"{key}_err") or 0.0, b.get(f"{key}_err") or 0.0)
    return abs(d) + Z_TOST * se < margin, d, se


def test_liggghts_matches_lammps_in_liggghts_like_mode(tmp_path):
    pytest.importorskip("compare.analysis")
    from md_reference import lammps
    if not lammps.available():
        pytest.skip("PyPI lammps not available")
    lig = _run(tmp_path, "liggghts", "md.damping=mass_velocity")
    lmp = _run(tmp_path, "lammps", "md.damping=mass_velocity", "md.inertia=sphere")
    report = {}
    for key, margin in MARGINS.items():
        ok, d, se = equivalent(lig, lmp, key, margin)
        report[key] = (lig[key], lmp[key], d, se, ok)
    print(json.dumps(report, indent=1))
    for key, (a, b, d, se, ok) in report.items():
        # power: the test can only conclude equivalence if SE_diff is small
        assert Z_TOST * se < 0.5 * MARGINS[key], f"{key}: too little power (SE {se:.3g})"
        assert ok, f"{key}: LIGGGHTS {a:.4g} vs LAMMPS {b:.4g}, diff {d:.3g} +- {se:.2g}"


def _profile(out, key="v_x"):
    import h5py
    with h5py.File(out / "trajectory.h5", "r") as f:
        return f["profiles/y"][:], f["profiles"][key][:]


def test_sphere_inertia_effect(tmp_path):
    """Item 3: what LIGGGHTS's sphere inertia alone does, measured with LAMMPS run
    twice on the control scene (md.inertia = "disc" vs "sphere", restitution
    damping). Reports the differences of mu, phi, z, gammadot* and the rms
    difference of v_x / v over y / h; asserts the runs can resolve them and that
    the effect stays below what a decade of I_e does (|dmu| < 0.1, |dphi| < 0.02)."""
    pytest.importorskip("compare.analysis")
    from md_reference import lammps
    if not lammps.available():
        pytest.skip("PyPI lammps not available")
    disc = _run(tmp_path / "disc", "lammps", "md.inertia=disc")
    sphere = _run(tmp_path / "sphere", "lammps", "md.inertia=sphere")
    report = {}
    for key in ("mu", "phi", "z", "gamma_dot_center"):
        d = sphere[key] - disc[key]
        se = math.hypot(sphere.get(f"{key}_err") or 0.0, disc.get(f"{key}_err") or 0.0)
        report[key] = {"disc": disc[key], "sphere": sphere[key], "diff": d, "se": se}
    y1, v1 = _profile(tmp_path / "disc" / "lammps")
    y2, v2 = _profile(tmp_path / "sphere" / "lammps")
    u1 = np.interp(np.linspace(0.1, 0.9, 41), y1 / y1.max(), v1 / disc["wall_speed"])
    u2 = np.interp(np.linspace(0.1, 0.9, 41), y2 / y2.max(), v2 / sphere["wall_speed"])
    report["v_x_profile_rms"] = float(np.sqrt(np.mean((u2 - u1) ** 2)))
    print(json.dumps(report, indent=1))
    for key, margin in MARGINS.items():
        assert Z_TOST * report[key]["se"] < 0.5 * margin, f"{key}: too little power"
    assert abs(report["mu"]["diff"]) < 0.1 and abs(report["phi"]["diff"]) < 0.02
