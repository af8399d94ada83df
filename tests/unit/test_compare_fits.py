"""compare.fits: synthetic noisy data, parameters recovered inside their error bars."""
from __future__ import annotations

import numpy as np
import pytest

from compare import fits


def _check(res, truth, k=3.0):
    for name, val in truth.items():
        err = res.error(name)
        assert np.isfinite(err) and err > 0
        assert abs(res[name] - val) < k * err, (name, res[name], val, err)


def test_mu_I_full_and_linear():
    rng = np.random.default_rng(1)
    I = np.geomspace(1e-3, 0.5, 25)
    s = np.full(len(I), 0.004)
    mu = fits.mu_I(I, 0.26, 0.62, 0.28) + s * rng.standard_normal(len(I))
    r = fits.fit_mu_I(I, mu, s)
    _check(r, {"mu0": 0.26, "mu1": 0.62, "I0": 0.28})
    assert r.dof == 22 and r.chi2 / r.dof < 2.0
    small = I < 0.03
    lin = fits.fit_mu_I_linear(I[small], 0.26 + 1.2 * I[small] + s[small] * rng.standard_normal(small.sum()),
                               s[small])
    _check(lin, {"mu0": 0.26, "b": 1.2})


def test_phi_and_z_of_I():
    rng = np.random.default_rng(2)
    I = np.linspace(0.002, 0.05, 15)
    s = np.full(len(I), 0.002)
    _check(fits.fit_phi_I(I, 0.83 - 0.4 * I + s * rng.standard_normal(len(I)), s),
           {"phi_max": 0.83, "a": 0.4})
    sz = np.full(len(I), 0.01)
    _check(fits.fit_z_I(I, 3.9 - 12.0 * I + sz * rng.standard_normal(len(I)), sz),
           {"z0": 3.9, "alpha_z": 12.0})
    zp = 3.9 - 5.0 * I ** 0.6 + sz * rng.standard_normal(len(I))
    _check(fits.fit_z_I_power(I, zp, sz), {"z0": 3.9, "alpha": 5.0, "beta": 0.6})


def test_wall_profiles_cosh_and_sinh():
    rng = np.random.default_rng(3)
    y = np.linspace(-0.3, 0.3, 61)  # m from the centre
    sz = np.full(len(y), 0.01)
    z = fits.z_cosh(y, 3.6, 0.02, 0.08) + sz * rng.standard_normal(len(y))
    _check(fits.fit_z_cosh(y, z, sz), {"z_star": 3.6, "A": 0.02, "xi": 0.08})
    sv = np.full(len(y), 2e-4)
    c1, c2, xi = 0.8, 0.3, 0.1
    v = fits.vx_sinh(y, c1, c2, xi) + sv * rng.standard_normal(len(y))
    r = fits.fit_vx_sinh(y, v, sv)
    _check(r, {"c1": c1, "c2": c2, "xi": xi})
    g, ge = r.derived["gamma_dot_star"]
    assert abs(g - (c1 + c2)) < 3 * ge
    # the form's slope at the centre is c1 + c2 (docs/spec/method.md §6 erratum)
    eps = 1e-7
    slope0 = (fits.vx_sinh(eps, c1, c2, xi) - fits.vx_sinh(-eps, c1, c2, xi)) / (2 * eps)
    assert slope0 == pytest.approx(c1 + c2, rel=1e-6)
    d = r.to_dict()
    assert d["gamma_dot_star"] == g and len(d["cov"]) == 3


def test_unweighted_fit_scales_covariance():
    rng = np.random.default_rng(4)
    I = np.linspace(0.0, 0.1, 200)
    phi = 0.8 - 0.5 * I + 0.003 * rng.standard_normal(len(I))
    r = fits.fit_phi_I(I, phi)
    _check(r, {"phi_max": 0.8, "a": 0.5})
    assert r.error("phi_max") < 0.003  # from the residuals, not a unit sigma


def test_too_few_points_gives_nan():
    r = fits.fit_z_cosh([0.0, 0.1], [3.0, 2.9])
    assert np.all(np.isnan(r.params))


def test_local_viscosity():
    assert fits.local_viscosity(3.5, 2.0, 4.0, 3.5) == pytest.approx(2.0)
    eta = fits.local_viscosity(np.array([3.0, 3.5, 3.9]), 2.0, 4.0, 3.5)
    assert np.all(np.diff(eta) > 0)  # diverges as z -> z_0
    assert eta[2] == pytest.approx(2.0 * 0.5 / 0.1)


# --------------------------------------------------------------------------
# wall-perturbation fits of layer-binned profiles (issue 11 §2)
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


def test_smoothed_profile_fit_is_biased():
    """Why the fits moved to the layer bins: the old path (Gaussian-smoothed profile, l = 1.5 d,
    truncated at the walls, 1 d margin) misses xi on exact profiles."""
    from compare import coarse, synthetic as syn
    bad = 0
    for h_d, xi_d in ((30, 3), (50, 5), (60, 8)):
        t = syn.wall_profile_truth(h_d * D, D, xi_d * D)
        grid = coarse.profile_grid(-0.5 * t["h"], 0.5 * t["h"], 1.5 * D, 4)
        p = syn.cg_wall_profile(t, grid, 1.5 * D, n_points=4000)
        sel = np.abs(grid) <= 0.5 * t["h"] - D
        with np.errstate(over="ignore"):
            rv = fits.fit_vx_sinh(grid[sel], p["v_x"][sel] - np.interp(0.0, grid, p["v_x"]))
            rz = fits.fit_z_cosh(grid[sel], p["z"][sel])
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
