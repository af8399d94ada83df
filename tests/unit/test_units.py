"""xval.units: the one disk mass and minimum image, bit for bit the forms they replaced."""
from __future__ import annotations

import math

import numpy as np

from xval.units import disk_mass, minimum_image


def test_disk_mass_is_rho_pi_r2_in_that_order():
    rng = np.random.default_rng(5)
    r = rng.uniform(0.004, 0.011, 1000)
    rho = 2900.0
    assert np.array_equal(disk_mass(r, rho), rho * math.pi * r ** 2)       # the replaced inline form
    assert float(disk_mass(0.0075, rho)) == rho * math.pi * 0.0075 ** 2
    assert disk_mass(r, rho).dtype == np.float64 and disk_mass([0.01], rho).shape == (1,)


def test_wall_disk_mass_keeps_its_bits(make_scene):
    # scene.wall_disk_mass was rho pi d_w^2 / 4: equal to (rho pi) (d_w / 2)^2 exactly
    for d_min in map(float, np.linspace(0.004, 0.03, 53)):
        s = make_scene(f"particles.d_min={d_min!r}", f"particles.d_max={2 * d_min!r}")
        old = s.particles.density * math.pi * s.d_wall ** 2 / 4.0
        assert s.wall_disk_mass == old


def test_minimum_image():
    L = 0.25
    dx = np.array([0.0, 0.1, 0.2, -0.2, 0.37, -0.6])
    m = minimum_image(dx, L)
    assert np.all(np.abs(m) <= L / 2 + 1e-15)
    assert np.allclose(np.round((dx - m) / L), (dx - m) / L)               # shifted by whole periods
    assert np.array_equal(m, dx - L * np.round(dx / L))
