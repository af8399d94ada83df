"""compare.analysis.summarize on synthetic trajectories with known answers."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from compare.analysis import SUMMARY_KEYS, AnalysisSettings, ShearAnalysis, summarize
from compare.synthetic import write_square_shear_trajectory
from xval.engine_api import EngineResult
from xval.trajectory import open_trajectory

# d_w = d with two rows: the central band (gap minus 2 d each side) is a whole
# number of square-lattice rows, so phi there is exactly pi / 4
SETS = ["walls.roughness_ratio=1.0", "walls.rows=2", "geometry.height=16", "run.output_every=0.01",
        "run.strain=0.5"]


def _result(h0):
    return EngineResult(steps=500, strain=0.5, wall_time_s=2.0, compression_time_s=1.0, h0=h0,
                        wall_speed=0.05, max_overlap=0.0, mean_overlap=0.0,
                        overlap_sampling="every step", solver={"sweeps_mean": 3.0},
                        versions={"xval": "0.1.0", "engine": "synthetic"})


@pytest.fixture
def sheared(tmp_path, make_scene):
    scene = make_scene(*SETS)
    path = tmp_path / "trajectory.h5"
    truth = write_square_shear_trajectory(path, scene, n_col=10, n_row=6, n_frames=40,
                                          mu=0.3, shear_rate=2.0, noise=0.02,
                                          velocity_noise=1e-5, seed=1)
    return scene, path, truth


def test_summarize_keys_values_and_profiles(sheared):
    scene, path, truth = sheared
    s = summarize(path, scene, _result(truth["h"]), engine="synthetic")
    missing = [k for k in SUMMARY_KEYS if k not in s]
    assert not missing
    assert s["steady"] is True and s["steady_detected"] == "auto"
    assert s["n_frames_used"] >= 30
    # imposed friction, from the frames' stress and from the wall-force series
    assert abs(s["mu"] - truth["mu"]) < 4 * s["mu_err"] + 1e-12
    assert abs(s["mu_wall"] - truth["mu"]) < 4 * s["mu_wall_err"] + 1e-12
    assert 0 < s["mu_err"] < 0.01
    assert s["phi"] == pytest.approx(math.pi / 4, rel=1e-12)
    assert s["z"] == pytest.approx(4.0) and s["z_raw"] == pytest.approx(4.0)
    assert s["rattler_fraction"] == 0.0
    assert s["sigma_yy"] == pytest.approx(truth["sigma_yy"], rel=1e-6)
    # central band by exact branch clipping: the same uniform stress
    assert s["sigma_center_yy"] == pytest.approx(truth["sigma_yy"], rel=1e-6)
    assert s["mu_center"] == pytest.approx(s["mu"], rel=1e-6)
    assert s["gamma_dot_center_profile"] == pytest.approx(truth["shear_rate"], rel=1e-3)
    assert s["gamma_dot_center"] == pytest.approx(truth["shear_rate"], rel=1e-3)
    fac = scene.d * math.sqrt(scene.particles.density / scene.pressure)
    assert s["I_center"] == pytest.approx(s["gamma_dot_center"] * fac)
    assert s["h_mean"] == pytest.approx(truth["h"])
    assert s["solver"] == {"sweeps_mean": 3.0} and s["version"]["engine"] == "synthetic"
    # JSON-able the way the CLI writes it
    from xval.engine_api import json_text
    json.loads(json_text(s))
    with open_trajectory(path) as tr:
        p = tr.profiles()
    for k in ("y", "v_x", "phi", "z", "mu", "T"):
        assert k in p and len(p[k]) == len(p["y"])
    # spatio-temporal maps (10 sub-domains along x, one lattice column each)
    assert p["map_sigma_yy"].shape == (40, 10) and len(p["map_strain"]) == 40
    assert np.allclose(p["map_sigma_yy"], truth["sigma_yy"], rtol=1e-10)
    assert np.allclose(p["map_z"], 4.0)
    frame_mu = -p["map_sigma_xy"] / p["map_sigma_yy"]
    assert np.allclose(frame_mu, frame_mu[:, :1])  # uniform along x
    assert abs(frame_mu.mean() - truth["mu"]) < 0.01
    # each wall disk touches one grain, straight above / below it: G = diag(0, 1)
    assert p["wall_fabric_bottom"].shape == (10, 3)
    assert np.allclose(p["wall_fabric_bottom"], [0.0, 0.0, 1.0])
    assert np.allclose(p["wall_fabric_top"], [0.0, 0.0, 1.0])
    c = p["velocity_correlation"]
    d = np.diag(c)[np.isfinite(np.diag(c))]
    assert len(d) > 3 and np.allclose(d, 1.0)
    mid = (p["y"] > 0.3 * truth["h"]) & (p["y"] < 0.7 * truth["h"])
    assert np.allclose(p["mu"][mid], 0.3, atol=0.01)
    assert np.allclose(p["z"][mid], 4.0)


def test_summarize_user_steady_from(tmp_path, make_scene):
    scene = make_scene(*SETS, "run.steady_from=0.2")
    path = tmp_path / "t.h5"
    truth = write_square_shear_trajectory(path, scene, n_col=10, n_row=6, n_frames=40, seed=2)
    s = summarize(path, scene, _result(truth["h"]), engine="synthetic")
    assert s["steady_detected"] == "user" and s["steady_from"] == 0.2
    assert s["n_frames_used"] == 20  # strains 0.20 ... 0.39


@pytest.mark.parametrize("n_frames", [0, 3])
def test_summarize_too_short_is_not_steady(tmp_path, make_scene, n_frames):
    scene = make_scene(*SETS)
    path = tmp_path / "t.h5"
    truth = write_square_shear_trajectory(path, scene, n_col=10, n_row=6, n_frames=n_frames, seed=3)
    s = summarize(path, scene, _result(truth["h"]), engine="synthetic")
    assert s["steady"] is False
    assert all(math.isnan(s[k]) for k in ("mu", "mu_err", "phi", "z", "mu_wall", "gamma_dot_center"))
    assert all(k in s for k in SUMMARY_KEYS)
    if n_frames:  # plain second-half means are still there for smoke checks
        assert s["mu_last_half"] == pytest.approx(truth["mu"], rel=0.1)
        assert s["phi_last_half"] == pytest.approx(math.pi / 4)
    else:
        assert math.isnan(s["mu_last_half"])


def test_results_refuse_before_run(sheared):
    scene, path, _ = sheared
    with open_trajectory(path) as tr:
        an = ShearAnalysis(tr, scene, AnalysisSettings())
        with pytest.raises(RuntimeError):
            an.summary


def test_summarize_detects_transient(tmp_path, make_scene):
    scene = make_scene(*SETS, "run.strain=1.2")
    path = tmp_path / "t.h5"
    truth = write_square_shear_trajectory(path, scene, n_col=10, n_row=6, n_frames=120, seed=4,
                                          transient=1.0, transient_strain=0.05, noise=0.01)
    s = summarize(path, scene, _result(truth["h"]), engine="synthetic")
    assert s["steady"] and s["steady_detected"] == "auto"
    # the overshoot decays as exp(-strain / 0.05): below the noise after ~0.2
    assert 0.08 < s["steady_from"] < 0.5
    assert abs(s["mu"] - truth["mu"]) < 4 * s["mu_err"]
    assert abs(s["mu_wall"] - truth["mu"]) < 4 * s["mu_wall_err"]


def test_summarize_without_series_uses_frames(tmp_path, make_scene):
    scene = make_scene(*SETS)
    path = tmp_path / "t.h5"
    truth = write_square_shear_trajectory(path, scene, n_col=10, n_row=6, n_frames=30, seed=5,
                                          series_per_frame=0)
    s = summarize(path, scene, _result(truth["h"]), engine="synthetic")
    assert s["steady"] and s["mu_wall_source"] == "frames"
    assert abs(s["mu_wall"] - truth["mu"]) < 4 * s["mu_wall_err"]
    assert s["h_mean"] == pytest.approx(truth["h"])


def test_same_keys_steady_or_not(sheared, tmp_path):
    scene, path, truth = sheared
    full = summarize(path, scene, _result(truth["h"]), engine="synthetic")
    short = tmp_path / "short.h5"
    write_square_shear_trajectory(short, scene, n_col=10, n_row=6, n_frames=2, seed=6)
    s = summarize(short, scene, _result(truth["h"]), engine="synthetic")
    assert full["steady"] and not s["steady"]
    assert set(s) == set(full)


def test_summarize_profile_fits_and_common_coordinate(tmp_path, make_scene):
    """A sinh wall-perturbed velocity profile through the whole driver (layer sums ->
    fits): gammadot* within 2 %, xi_v within 10 %; z uniform -> xi_z NaN with a reason;
    scaled profiles with per-bin errors in /profiles; gamma_dot_measured = 2 v / <h>."""
    from compare.synthetic import wall_profile_truth
    scene = make_scene(*SETS)
    d = scene.d
    n_row = 29  # h = (n_row + 1) d = 30 d
    h = (n_row + 1) * d
    t = wall_profile_truth(h, d, 3.0 * d, gamma_star=2.0)

    def vprof(y):
        return t["c1"] * y + t["c2"] * t["xi_v"] * np.sinh(y / t["xi_v"])
    path = tmp_path / "t.h5"
    write_square_shear_trajectory(path, scene, n_col=4, n_row=n_row, n_frames=60, noise=0.02,
                                  velocity_noise=1e-4 * vprof(0.5 * h), seed=7, velocity_profile=vprof)
    v_wall = float(vprof(0.5 * h))
    res = EngineResult(steps=500, strain=0.5, wall_time_s=2.0, compression_time_s=1.0, h0=h,
                       wall_speed=v_wall, max_overlap=0.0, mean_overlap=0.0,
                       overlap_sampling="every step", solver={}, versions={"xval": "0.1.0"})
    s = summarize(path, scene, res, engine="synthetic")
    assert s["steady"]
    assert s["xi_v_status"] == "ok" and s["gamma_dot_star_sinh_status"] == "ok"
    assert s["gamma_dot_star_sinh"] == pytest.approx(t["gamma_star"], rel=0.02)
    assert s["xi_v"] == pytest.approx(t["xi_v"], rel=0.10)
    assert s["xi_v_err"] > 0 and s["xi_v_neff"] >= 5, (s["profile_fit_errors"], s["n_frames_used"])
    assert s["vx_profile_fit"]["n_blocks"] == s["xi_v_neff"]
    assert math.isnan(s["xi_z"]) and math.isnan(s["xi_z_err"])
    assert s["xi_z_status"].startswith("unidentifiable")
    assert s["gamma_dot_measured"] == pytest.approx(2 * v_wall / h, rel=1e-9)
    assert s["gamma_dot_star_ratio"] == pytest.approx(s["gamma_dot_star_sinh"] / s["gamma_dot_measured"])
    with open_trajectory(path) as tr:
        p = tr.profiles()
        attrs = {k: json.loads(v) for k, v in tr.f["profiles"].attrs.items()}
    assert attrs["v_wall"] == v_wall and attrs["y_center"] == pytest.approx(0.5 * h)
    assert "v_x_scaled" in attrs["datasets"]
    ok = np.isfinite(p["v_x_scaled"])
    assert ok.sum() >= n_row
    ys = p["y_scaled"][ok]
    # rows sit on bin edges: compare at the bins' mean heights
    ym = (p["layer_y_mean"][ok] - 0.5 * h) / d
    assert np.allclose(p["v_x_scaled"][ok], vprof(ym * d) / v_wall, atol=1e-3)
    assert np.all(np.abs(ys - ym) <= 0.25 + 1e-9)
    for k in ("layer_v_x_err", "layer_z_err", "layer_phi_err", "v_x_scaled_err"):
        assert len(p[k]) == len(p["layer_y"])
    e = p["v_x_scaled_err"][ok]
    fin = np.isfinite(e)  # NaN where a bin's series is too short for its tau (n < 20 tau)
    assert fin.sum() >= 0.7 * len(e) and np.all(e[fin] > 0)
    assert np.allclose(e[fin], p["layer_v_x_err"][ok][fin] / v_wall)


def test_every_error_has_its_effective_sample_count(sheared):
    """issue 11 §1: every *_err comes with *_neff; errors for the stresses, z_raw and the
    rattler fraction; the frames' stress agrees with the series within its errors."""
    scene, path, truth = sheared
    s = summarize(path, scene, _result(truth["h"]), engine="synthetic")
    errs = [k for k in s if k.endswith("_err")]
    assert len(errs) > 15
    for k in errs:
        assert k[:-4] + "_neff" in s, k
        if isinstance(s[k], float) and math.isfinite(s[k]) and s[k] > 0:
            assert s[k[:-4] + "_neff"] > 1, k
    for k in ("sigma_xx", "sigma_yy", "sigma_xy", "z_raw", "rattler_fraction",
              "sigma_yy_series", "sigma_xy_series"):
        assert k + "_err" in s and k + "_neff" in s, k
    assert "integrated autocorrelation" in s["error_method"]
    # 40 frames of iid noise are long enough (sigma_xx's tiny kinetic part, tau ~ 2, may not be)
    assert not {"mu", "mu_wall", "sigma_xy", "phi", "z"} & set(s["too_short"])
    # sigma_xy carries 2 % iid noise over 40 frames: err ~ 0.02 mu syy / sqrt(n)
    ref = 0.02 * truth["mu"] * truth["sigma_yy"] / math.sqrt(s["n_frames_used"])
    assert s["sigma_xy_err"] == pytest.approx(ref, rel=0.5)
    assert s["sigma_xy_neff"] == pytest.approx(s["n_frames_used"], rel=0.5)
    assert s["sigma_yy_err"] == pytest.approx(0.0, abs=1e-9 * truth["sigma_yy"])  # exact
    assert abs(s["sigma_xy_series"] + truth["mu"] * truth["sigma_yy"]) < 4 * s["sigma_xy_series_err"]
    chk = s["stress_series_check"]
    # (xx is not compared here: the synthetic writer's series xx column is sigma_yy)
    assert chk["yy"]["ok"] is True and chk["xy"]["ok"] is True
    for comp in ("xx", "yy", "xy"):
        assert {"frames", "series", "difference", "combined_err", "ratio", "ok"} <= set(chk[comp])
    assert chk["xy"]["combined_err"] == pytest.approx(
        math.hypot(s["sigma_xy_series_err"], chk["xy"]["frames_err"]))


def test_short_window_gives_nan_errors_and_the_too_short_list(tmp_path, make_scene):
    """12 frames in the window (>= min_frames, < 20 tau): means, NaN errors, listed."""
    scene = make_scene(*SETS, "run.steady_from=0.28")
    path = tmp_path / "t.h5"
    truth = write_square_shear_trajectory(path, scene, n_col=10, n_row=6, n_frames=40, seed=7)
    s = summarize(path, scene, _result(truth["h"]), engine="synthetic")
    assert s["steady"] and s["n_frames_used"] == 12
    assert math.isfinite(s["mu"]) and math.isnan(s["mu_err"]) and "mu" in s["too_short"]
    assert "sigma_xy" in s["too_short"] and math.isnan(s["sigma_xy_err"])
    assert "z" not in s["too_short"] and s["z_err"] == 0.0  # constant: exact, not short
    assert "mu_wall" not in s["too_short"]  # the dense series (5 rows a frame) is long enough


def test_stress_series_check_flags_a_difference():
    rng = np.random.default_rng(3)
    from compare import stats
    w = {"cxx": 1e4 + 50 * rng.standard_normal(200), "cyy": 1e4 + 50 * rng.standard_normal(200),
         "cxy": -3e3 + 50 * rng.standard_normal(200)}
    ser = {"xx": stats.mean_error(1e4 + 50 * rng.standard_normal(2000)),
           "yy": stats.mean_error(1.05e4 + 50 * rng.standard_normal(2000)),  # 5 % off
           "xy": stats.mean_error(-3e3 + 50 * rng.standard_normal(2000))}
    chk = ShearAnalysis._stress_series_check(w, ser)
    assert chk["ok"] is False and chk["differ"] == ["yy"]
    assert chk["yy"]["ratio"] > 50 and chk["xx"]["ok"] and chk["xy"]["ok"]
    assert chk["yy"]["difference"] == pytest.approx(-500, abs=30)
    # a too-short side (NaN error) gives no verdict, never ok
    ser["xx"] = stats.mean_error(np.linspace(0.0, 1.0, 100))
    chk = ShearAnalysis._stress_series_check(w, ser)
    assert chk["xx"]["ok"] is None and math.isnan(chk["xx"]["ratio"])
    assert chk["ok"] is False  # yy still differs


@pytest.mark.parametrize("bottom,factor", [("counter", 2.0), ("fixed", 1.0)])
def test_gamma_dot_measured_bottom_wall(make_scene, bottom, factor):
    """gamma_e = 2 v / <h> (counter-moving bottom) or v / <h> (fixed), its error from h."""
    from compare.analysis import _measured_rate
    scene = make_scene(f'walls.bottom="{bottom}"')
    out = {"wall_speed": 0.1, "h_mean": 0.2, "h_mean_err": 0.002, "h_mean_neff": 40.0,
           "gamma_dot_star_sinh": 0.9, "gamma_dot_star_sinh_err": 0.09, "gamma_dot_star_sinh_neff": 8.0}
    r = _measured_rate(out, scene, math.nan, math.nan)
    g = factor * 0.1 / 0.2
    assert r["gamma_dot_measured"] == pytest.approx(g)
    assert r["gamma_dot_measured_err"] == pytest.approx(0.01 * g)
    assert r["gamma_dot_star_ratio"] == pytest.approx(0.9 / g)
    assert r["gamma_dot_star_ratio_err"] == pytest.approx(0.9 / g * math.hypot(0.1, 0.01))
    assert r["gamma_dot_star_ratio_neff"] == 8.0 and r["gamma_dot_measured_neff"] == 40.0
    # h_mean_err NaN (too short): the window's spread of h bounds it
    r = _measured_rate(dict(out, h_mean_err=math.nan), scene, math.nan, 0.004)
    assert r["gamma_dot_measured_err"] == pytest.approx(0.02 * g)
    # no wall speed in the result: the frames' top-wall speed
    r = _measured_rate(dict(out, wall_speed=math.nan), scene, 0.05, math.nan)
    assert r["gamma_dot_measured"] == pytest.approx(factor * 0.05 / 0.2)
