"""Units and conventions (docs/spec/method.md §0), in one place.

SI per metre of thickness: lengths m, density kg/m^3, masses kg/m, inertia
kg m^2/m, forces N/m, impulses N s/m, stresses Pa, contact stiffness k_n Pa.
Stress is compression-positive: sigma = (1/V) sum f (x) l with f the force on
i and l = x_i - x_j; mu = -sigma_xy / sigma_yy.
"""
from __future__ import annotations

import math

import numpy as np


def disk_mass(radius, density):
    """m = rho pi r^2 [kg/m]."""
    return density * math.pi * np.asarray(radius) ** 2


def disk_inertia(radius, density):
    """I = m r^2 / 2 = m d^2 / 8 [kg m^2 / m]."""
    r = np.asarray(radius)
    return 0.5 * disk_mass(r, density) * r ** 2


def sphere_like_inertia(radius, density):
    """I = 2/5 m r^2 with the disk mass (LIGGGHTS' rotational inertia) [kg m^2 / m]."""
    r = np.asarray(radius)
    return 0.4 * disk_mass(r, density) * r ** 2


def minimum_image(dx, length):
    """Minimum-image x displacement in a periodic cell of ``length``."""
    return dx - length * np.round(dx / length)
