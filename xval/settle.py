"""The compression settle rule's kinetic-energy scale, shared by every engine.

Compression ends when the gap has stopped moving and the grains are quiet:
``|dh/dt| / h`` and ``KE_tr / settle_ke_scale(h)`` both below
``compression.settle_tolerance``, with KE_tr the grains' *translational*
kinetic energy. The MD pipelines test it per window of steps
(:func:`md_reference.common.settle_check`, the window's largest KE_tr), NSCD
per step over a window of 0.01 s (every step of it below the tolerance), so
the criterion is the same number compared with the same scale.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["settle_ke_scale", "unsettled_message"]


def settle_ke_scale(scene, sample, density: float, h: float) -> float:
    """Kinetic-energy scale of the settle rule: 1/2 M v^2 [J/m], M the grains' mass,
    v = scene.wall_speed(h) the wall speed the shear stage would start with at h.

    The rule compares the grains' *translational* kinetic energy with it
    (rotation is left out: a rattler without contacts keeps its spin for ever,
    and on the default scene that rotational energy, 2.5e-3 J/m, alone held
    the ratio above 1e-3 up to compression.max_time). The former scale, N
    Sigma_c d^2, is kappa times the packing's elastic energy (930 x this one on
    the default scene), so a KE criterion on it never decided anything. Against
    1/2 M v^2 the rule asks that the grains' residual motion carry at most
    ``settle_tolerance`` of the kinetic energy of the coming shear flow: a quiet
    start at any I_e. It decides: the default scene's compression used to end
    (by the h rate alone) with a translational KE of 6.4e-3 of this scale; now
    the KE rule ends it, at 500000 steps in LAMMPS (was 455000; last window
    8.9e-4) and 480000 in LIGGGHTS (was 460000; 9.2e-4). A rigid-body engine
    has the same scale (no elastic energy needed). v is proportional to h, so
    the scale at h is ``settle_ke_scale(scene, sample, density, 1.0) * h**2``
    (NSCD passes that coefficient to its kernel, which knows h at every step).

    Args:
        scene (xval.scene.Scene): the scene.
        sample (xval.sample.Sample): its sample (grain radii).
        density (float): grain density rho_s [kg/m^3].
        h (float): the present gap [m].
    """
    m = float(np.sum(density * math.pi * np.asarray(sample.radius, np.float64) ** 2))
    return 0.5 * m * scene.wall_speed(h) ** 2


def unsettled_message(engine: str, scene, h: float, rate: float, ke: float) -> str:
    """The one line of a compression that reached compression.max_time unsettled."""
    c = scene.compression
    return (f"{engine}: compression did not settle within compression.max_time = {c.max_time:g} s "
            f"(h = {h / scene.d:.4g} d, |dh/dt|/h = {rate:.2e} 1/s, KE/(M v(h)^2/2) = {ke:.2e}; "
            f"tolerance {c.settle_tolerance:g}): raise compression.max_time or "
            f"compression.max_wall_speed, or set run.unsettled = \"shear\"")
