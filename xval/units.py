"""Units, conventions and the unit helpers every package uses (docs/spec/method.md §0).

SI per metre of thickness: lengths m, density kg/m^3, masses kg/m, inertia
kg m^2/m, forces N/m, impulses N s/m, stresses Pa, contact stiffness k_n Pa.
Stress is compression-positive: sigma = (1/V) sum f (x) l with f the force on
i and l = x_i - x_j; mu = -sigma_xy / sigma_yy. The cell is periodic in x
(length L), bounded by walls in y.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["disk_mass", "minimum_image", "shear_rate_from_inertial"]


def disk_mass(radius, density):
    """Mass of disks per metre of thickness, m = rho pi r^2 [kg/m] (float64; an
    array for an array of radii). Evaluated as ``(rho pi) r^2``: every caller gets
    the same bits for the same radius."""
    return density * math.pi * np.asarray(radius, np.float64) ** 2


def minimum_image(dx, length):
    """Minimum-image x displacement in a cell periodic in x of ``length``: ``dx -
    L round(dx / L)``, in (-L/2, L/2] up to the rounding of ties."""
    return dx - length * np.round(dx / length)


def shear_rate_from_inertial(I: float, d: float, rho: float, pressure: float) -> float:
    """gamma_dot = I / (d sqrt(rho / P)) [1/s]."""
    return I / (d * math.sqrt(rho / pressure))
