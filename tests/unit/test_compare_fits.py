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
    # the form's slope at the centre is c1 + c2 (method.md §6 erratum)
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
