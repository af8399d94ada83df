"""compare.fits: the wall-perturbation fits of layer-binned profiles and the least-squares helper, on
synthetic data with known answers (the constitutive curves are tests/unit/test_compare_curves.py's)."""
from __future__ import annotations

import numpy as np
import pytest

from compare import fits


def _check(res, truth, k=3.0):
    for name, val in truth.items():
        err = res.error(name)
        assert np.isfinite(err) and err > 0
        assert abs(res[name] - val) < k * err, (name, res[name], val, err)


def test_weighted_fit_recovers_the_parameters():
    rng = np.random.default_rng(3)
    z = np.linspace(3.0, 3.9, 30)
    s = np.full(len(z), 0.05)
    eta = fits.local_viscosity(z, 2.0, 4.0, 3.5) * (1 + s * rng.standard_normal(len(z)))
    r = fits.fit(lambda zz, es, z0: fits.local_viscosity(zz, es, z0, 3.5), z, eta, (1.0, 4.5),
                 ("eta_star", "z0"), sigma=s * eta)
    _check(r, {"eta_star": 2.0, "z0": 4.0})
    assert r.dof == 28 and r.chi2 / r.dof < 2.0
    d = r.to_dict()
    assert d["z0"] == r["z0"] and d["z0_err"] == r.error("z0") and len(d["cov"]) == 2


def test_unweighted_fit_scales_covariance():
    rng = np.random.default_rng(4)
    I = np.linspace(0.0, 0.1, 200)
    phi = 0.8 - 0.5 * I + 0.003 * rng.standard_normal(len(I))
    r = fits.fit(lambda x, c0, a: c0 - a * x, I, phi, (0.7, 0.0), ("phi_max", "a"))
    _check(r, {"phi_max": 0.8, "a": 0.5})
    assert r.error("phi_max") < 0.003  # from the residuals, not a unit sigma


def test_too_few_points_gives_nan():
    r = fits.fit(lambda x, a, b, c: a + b * x + c * x ** 2, [0.0, 0.1], [3.0, 2.9], (3.0, 0.0, 0.0),
                 ("a", "b", "c"))
    assert np.all(np.isnan(r.params)) and r.dof == -1


def test_local_viscosity():
    assert fits.local_viscosity(3.5, 2.0, 4.0, 3.5) == pytest.approx(2.0)
    eta = fits.local_viscosity(np.array([3.0, 3.5, 3.9]), 2.0, 4.0, 3.5)
    assert np.all(np.diff(eta) > 0)  # diverges as z -> z_0
    assert eta[2] == pytest.approx(2.0 * 0.5 / 0.1)


# --------------------------------------------------------------------------
# wall-perturbation fits of layer-binned profiles
# --------------------------------------------------------------------------

D = 0.015  # grain diameter [m]
# (h, xi_v) in d over h = 30-60 d, xi = 2-8 d; xi_z = 10 d - xi_v, so the two fits cannot be swapped
WALL_GRID = [(h, xi) for h in (30, 45, 60) for xi in (2, 3, 5, 8)]


def _wall_fit(truth, **kw):
    from compare import synthetic as syn
    fr = syn.wall_profile_frames(truth, **kw)
    return fits.wall_profile_fits(fr["y"], fr["frames"], 0.5 * truth["h"], 1.0 * D, 0.5 * D)


@pytest.mark.parametrize("h_d,xi_d", WALL_GRID)
def test_wall_fits_recover_exact_profiles(h_d, xi_d):
    """Exact layer data -> gammadot* within 2 %, xi (sinh and cosh) within 10 %."""
    from compare import synthetic as syn
    t = syn.wall_profile_truth(h_d * D, D, xi_d * D, (10 - xi_d) * D)
    r = _wall_fit(t, n_frames=30)  # 6 blocks of 5 frames for the jackknife
    v, z = r["v"], r["z"]
    assert v["status"] == "ok" and z["status"] == "ok", (v["status"], z["status"])
    assert v["gamma_dot_star"] == pytest.approx(t["gamma_star"], rel=0.02)
    assert v["xi"] == pytest.approx(t["xi_v"], rel=0.10)
    assert z["xi"] == pytest.approx(t["xi_z"], rel=0.10)
    assert z["z_star"] == pytest.approx(t["z_star"], rel=0.01)
    assert v["c1"] + v["c2"] == pytest.approx(v["gamma_dot_star"])


def test_a_fit_of_the_smoothed_profile_misses_xi():
    """Why the wall fits use the layer bins (compare/README.md's table): a least-squares fit
    of the same forms to the Gaussian-smoothed profile (l = 1.5 d, truncated at the walls,
    1 d margin) misses xi by more than 10 % on exact profiles."""
    from compare import coarse, synthetic as syn
    cosh = lambda y, zs, A, xi: zs - 2.0 * A * (np.cosh(y / xi) - 1.0)  # noqa: E731
    sinh = lambda y, c1, c2, xi: c1 * y + c2 * xi * np.sinh(y / xi)  # noqa: E731
    pos = ([-np.inf, -np.inf, 1e-12], [np.inf, np.inf, np.inf])
    bad = 0
    for h_d, xi_d in ((30, 3), (50, 5), (60, 8)):
        t = syn.wall_profile_truth(h_d * D, D, xi_d * D)
        grid = coarse.profile_grid(-0.5 * t["h"], 0.5 * t["h"], 1.5 * D, 4)
        p = syn.cg_wall_profile(t, grid, 1.5 * D, n_points=4000)
        sel = np.abs(grid) <= 0.5 * t["h"] - D
        y = grid[sel]
        v = p["v_x"][sel] - np.interp(0.0, grid, p["v_x"])
        slope = float(np.polyfit(y, v, 1)[0])
        with np.errstate(over="ignore"):
            rv = fits.fit(sinh, y, v, (slope, 0.1 * slope, 0.25 * np.max(np.abs(y))), ("c1", "c2", "xi"),
                          bounds=pos)
            rz = fits.fit(cosh, y, p["z"][sel], (np.max(p["z"][sel]), 0.01, 0.25 * np.max(np.abs(y))),
                          ("z_star", "A", "xi"), bounds=pos)
        bad += abs(rv["xi"] / t["xi_v"] - 1) > 0.1
        bad += abs(rz["xi"] / t["xi_z"] - 1) > 0.1
    assert bad == 6


def test_wall_fit_errors_cover_the_truth_noisy():
    """Time-correlated noise (tau = 5 frames, per bin and a common slope fluctuation): the
    block-jackknife errors cover the truth and are not absurd."""
    from compare import synthetic as syn
    t = syn.wall_profile_truth(40 * D, D, 4 * D)
    vw = t["gamma_star"] * 20 * D
    r = _wall_fit(t, n_frames=200, noise_v=0.05 * vw, noise_common=0.1, noise_z=0.05, tau=5.0,
                  seed=12)
    v, z = r["v"], r["z"]
    assert v["status"] == "ok" and z["status"] == "ok" and v["error_status"] == "ok"
    assert v["n_blocks"] >= fits.MIN_FIT_BLOCKS and 3.0 < v["tau_frames"] < 8.0
    for val, err, truth in ((v["gamma_dot_star"], v["gamma_dot_star_err"], t["gamma_star"]),
                            (v["xi"], v["xi_err"], t["xi_v"]), (z["xi"], z["xi_err"], t["xi_z"]),
                            (z["z_star"], z["z_star_err"], t["z_star"])):
        assert 0 < err < 0.3 * abs(truth)
        assert abs(val - truth) < 3.0 * err, (val, truth, err)


@pytest.mark.slow
def test_wall_fit_error_coverage_monte_carlo():
    """Nominal 95 % intervals (t quantile, n_blocks - 1 dof) over 100 noisy replicas cover
    the truth 85-99 % of the time (measured 89-94 % at h = 40 d, xi = 4 d, tau = 5)."""
    from scipy.stats import t as tdist
    from compare import synthetic as syn
    t = syn.wall_profile_truth(40 * D, D, 4 * D)
    vw = t["gamma_star"] * 20 * D
    hits = {"g": [], "xv": [], "xz": []}
    for seed in range(100):
        r = _wall_fit(t, n_frames=200, noise_v=0.05 * vw, noise_common=0.1, noise_z=0.05,
                      tau=5.0, seed=seed)
        v, z = r["v"], r["z"]
        q = tdist.ppf(0.975, max(v["n_blocks"] - 1, 1))
        for k, val, err, tr in (("g", v["gamma_dot_star"], v["gamma_dot_star_err"], t["gamma_star"]),
                                ("xv", v["xi"], v["xi_err"], t["xi_v"]),
                                ("xz", z["xi"], z["xi_err"], t["xi_z"])):
            if np.isfinite(err):
                hits[k].append(abs(val - tr) < q * err)
    for k, h in hits.items():
        assert len(h) >= 90, k
        assert 0.85 <= np.mean(h) <= 0.99, (k, np.mean(h))


def test_wall_fit_unidentifiable_gives_nan_and_reason():
    from compare import synthetic as syn
    # xi >> h: the perturbation is a polynomial across the gap
    t = syn.wall_profile_truth(40 * D, D, 1000 * D)
    vw = t["gamma_star"] * 20 * D
    r = _wall_fit(t, n_frames=100, noise_v=0.01 * vw, noise_z=0.01, tau=2.0, seed=1)
    for k in ("v", "z"):
        f = r[k]
        assert f["status"] == "unidentifiable: xi beyond h/2", f["status"]
        assert np.isnan(f["xi"]) and np.isnan(f["xi_err"]) and np.isnan(f["xi_err_wls"])
        assert np.isfinite(f["xi_raw"])
    # ... the central slope stays defined
    assert r["v"]["gamma_dot_star"] == pytest.approx(t["gamma_star"], rel=0.02)
    assert np.isnan(r["v"]["c1"]) and np.isnan(r["v"]["c2"])
    # no wall perturbation at all, only noise: never "ok"
    t0 = syn.wall_profile_truth(40 * D, D, 5 * D, rate_excess=0.0, z_drop=0.0)
    for seed in range(5):
        r = _wall_fit(t0, n_frames=100, noise_v=0.01 * vw, noise_z=0.01, tau=2.0, seed=seed)
        assert r["v"]["status"].startswith("unidentifiable") and np.isnan(r["v"]["xi"])
        assert r["z"]["status"].startswith("unidentifiable") and np.isnan(r["z"]["xi"])
    # a gap too thin for the bins
    r = _wall_fit(syn.wall_profile_truth(4 * D, D, 2 * D), n_frames=10)
    assert r["v"]["status"].startswith("too few bins") and np.isnan(r["v"]["gamma_dot_star"])


def test_wall_fit_too_short_for_block_errors():
    """Fewer than MIN_FIT_BLOCKS blocks of 5 tau: errors NaN with the reason, values kept."""
    from compare import synthetic as syn
    t = syn.wall_profile_truth(40 * D, D, 4 * D)
    r = _wall_fit(t, n_frames=40, noise_v=0.01 * t["gamma_star"] * 20 * D, noise_z=0.01, tau=5.0,
                  seed=2)
    v = r["v"]
    assert v["error_status"].startswith("too few frame blocks")
    assert np.isnan(v["gamma_dot_star_err"]) and np.isfinite(v["gamma_dot_star"])


def test_layer_profile_errors_from_correlated_frames():
    """Per-bin error of a ratio of window sums: the correlated estimator, larger than naive."""
    from compare import synthetic as syn
    rng = np.random.default_rng(5)
    F, B = 400, 3
    m = np.full((F, B), 2.0)
    x = syn._ar1(rng, (F, B), 10.0) * 0.1 + 1.0
    val, se, neff = fits.layer_profile(m * x, m)
    naive = x.std(axis=0, ddof=1) / np.sqrt(F)
    assert np.allclose(val, x.mean(axis=0))
    assert np.all(se > 2.0 * naive) and np.all(neff < F / 4)
