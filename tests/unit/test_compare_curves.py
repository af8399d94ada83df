"""Constitutive curve fits with errors in both variables (ODR), and their comparison."""
from __future__ import annotations

import math

import numpy as np
import pytest

from compare.curves import LINEAR_I_MAX, fit_curve, parameter_difference

I_PTS = np.array([0.003, 0.006, 0.01, 0.02, 0.03, 0.045])


def _draw(rng, I, f, sI, sy, rho):
    e = np.empty((len(I), 2))
    for k in range(len(I)):
        C = [[sI[k] ** 2, rho * sI[k] * sy[k]], [rho * sI[k] * sy[k], sy[k] ** 2]]
        e[k] = rng.multivariate_normal([0, 0], C)
    return I + e[:, 0], f(I) + e[:, 1]


def test_exact_line_is_recovered():
    y = 0.26 + 1.5 * I_PTS
    r = fit_curve(I_PTS, y, 1e-6 * I_PTS, np.full(6, 1e-7))
    assert r.success and r.method == "explicit-ODR" and r.n == 6 and r.dof == 4
    assert r.beta == pytest.approx([0.26, 1.5], rel=1e-6)
    assert r.param("c1").value == pytest.approx(1.5, rel=1e-6)


@pytest.mark.parametrize("rho", [0.0, 0.7])
def test_parameter_errors_cover_the_truth(rho):
    """Errors in I (10 %) and y, correlated within a point: 95 % intervals cover ~95 %."""
    rng = np.random.default_rng(5)
    sI, sy = 0.1 * I_PTS, np.full(6, 0.004)
    hits = np.zeros(2)
    trials = 300
    for _ in range(trials):
        x, y = _draw(rng, I_PTS, lambda I: 0.26 + 1.5 * I, sI, sy, rho)
        r = fit_curve(x, y, sI, sy, rho=np.full(6, rho) if rho else None)
        assert r.method == ("implicit-ODR" if rho else "explicit-ODR")
        hits += np.abs(r.beta - [0.26, 1.5]) <= 1.96 * np.sqrt(np.diag(r.cov))
    cover = hits / trials
    assert np.all(cover >= 0.90) and np.all(cover <= 0.99), cover


def test_the_correlation_changes_the_fit():
    rng = np.random.default_rng(2)
    sI, sy = 0.1 * I_PTS, np.full(6, 0.004)
    x, y = _draw(rng, I_PTS, lambda I: 0.26 + 1.5 * I, sI, sy, 0.8)
    a = fit_curve(x, y, sI, sy)
    b = fit_curve(x, y, sI, sy, rho=np.full(6, 0.8))
    assert not np.allclose(a.beta, b.beta, rtol=1e-4)
    assert not np.allclose(a.cov, b.cov, rtol=1e-2)


def test_points_above_the_linear_range_are_left_out():
    I = np.append(I_PTS, [0.1, 0.2])
    y = 0.26 + 1.5 * I
    y[-2:] += 0.5  # far off the line: must not enter
    r = fit_curve(I, y, 0.05 * I, np.full(len(I), 1e-4))
    assert r.n == 6 and r.beta == pytest.approx([0.26, 1.5], rel=1e-4)
    assert LINEAR_I_MAX == 0.05


def test_mu_of_I_form():
    I = np.geomspace(1e-3, 0.3, 9)
    law = lambda I: 0.25 + (0.6 - 0.25) / (1 + 0.08 / I)  # noqa: E731
    rng = np.random.default_rng(4)
    sy = np.full(len(I), 2e-3)
    y = law(I) + rng.normal(0, sy)
    r = fit_curve(I, y, 0.02 * I, sy, form="mu_I")
    assert r.success
    for name, want in (("mu_0", 0.25), ("mu_1", 0.6), ("I_0", 0.08)):
        e = r.param(name)
        assert abs(e.value - want) < 3 * e.err, (name, e)


def _within(fit, truth, k=3.0):
    for name, want in truth.items():
        e = fit.param(name)
        assert np.isfinite(e.err) and e.err > 0 and abs(e.value - want) < k * e.err, (name, e, want)


def test_phi_and_z_linear_and_z_power_forms():
    """phi_max - a I and z_0 - alpha_z I as the linear form (c0, c1 = -a), and
    z_0 - alpha I^beta (docs/spec/method.md §6) recovered inside 3 errors."""
    rng = np.random.default_rng(2)
    I = np.linspace(0.002, 0.05, 15)
    sI, s = 1e-3 * I, np.full(len(I), 0.002)
    phi = fit_curve(I, 0.83 - 0.4 * I + s * rng.standard_normal(len(I)), sI, s)
    _within(phi, {"c0": 0.83, "c1": -0.4})
    sz = np.full(len(I), 0.01)
    z = fit_curve(I, 3.9 - 12.0 * I + sz * rng.standard_normal(len(I)), sI, sz)
    _within(z, {"c0": 3.9, "c1": -12.0})
    zp = fit_curve(I, 3.9 - 5.0 * I ** 0.6 + sz * rng.standard_normal(len(I)), sI, sz, form="power")
    assert zp.success and zp.n == 15 and zp.dof == 12 and zp.names == ("z_0", "alpha", "beta")
    _within(zp, {"z_0": 3.9, "alpha": 5.0, "beta": 0.6})
    # the power law is not a line: the linear form misses it (chi2 far above its dof)
    lin = fit_curve(I, 3.9 - 5.0 * I ** 0.6, sI, np.full(len(I), 1e-3))
    assert lin.chi2 > 50 * lin.dof


def test_predict_error_is_the_propagated_covariance():
    rng = np.random.default_rng(1)
    sI, sy = 0.1 * I_PTS, np.full(6, 0.004)
    x, y = _draw(rng, I_PTS, lambda I: 0.8 - 0.9 * I, sI, sy, 0.0)
    r = fit_curve(x, y, sI, sy)
    q = np.array([0.0, 0.01, 0.04])
    val, se = r.predict(q)
    C = r.cov
    assert val == pytest.approx(r.beta[0] + r.beta[1] * q, rel=1e-12)
    assert se == pytest.approx(np.sqrt(C[0, 0] + 2 * q * C[0, 1] + q * q * C[1, 1]), rel=1e-5)


def test_too_few_points():
    r = fit_curve([0.01], [0.3], [0.001], [0.01])
    assert not r.success and math.isnan(r.beta[0]) and "usable points" in r.reason
    with pytest.raises(ValueError):
        fit_curve(I_PTS, I_PTS, I_PTS, I_PTS, form="cubic")


def test_parameter_difference_tells_same_from_different_curves():
    rng = np.random.default_rng(9)
    sI, sy = 0.05 * I_PTS, np.full(6, 0.003)
    same_p, diff_p = [], []
    for _ in range(200):
        fa = fit_curve(*_draw(rng, I_PTS, lambda I: 0.26 + 1.5 * I, sI, sy, 0), sI, sy)
        fb = fit_curve(*_draw(rng, I_PTS, lambda I: 0.26 + 1.5 * I, sI, sy, 0), sI, sy)
        fc = fit_curve(*_draw(rng, I_PTS, lambda I: 0.28 + 1.5 * I, sI, sy, 0), sI, sy)
        same_p.append(parameter_difference(fa, fb)["p_value"])
        diff_p.append(parameter_difference(fa, fc)["p_value"])
    same_p, diff_p = np.array(same_p), np.array(diff_p)
    assert 0.01 <= np.mean(same_p < 0.05) <= 0.10  # the size of the test
    assert np.mean(diff_p < 0.05) > 0.9  # a 0.02 offset in mu_0 is seen
