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

from .units import disk_mass

__all__ = ["settle_speed_coefficient", "settle_ke_scale",
           "JAMMED_PACKING_FRACTION", "jammed_gap", "compression_time_estimate",
           "unsettled_message"]

#: packing fraction of the settled sample assumed by :func:`jammed_gap` (the default
#: scene settles at phi 0.80-0.82 between its rough walls, every engine)
JAMMED_PACKING_FRACTION = 0.82


def settle_speed_coefficient(scene) -> float:
    """v(h) / h [1/s] of the settle rule: the shear stage's wall speed at gap h over h
    (scene.wall_speed(1.0)), at the run's own I_e unless
    compression.settle_inertial_number = I_s is given: then gamma_s h / 2 with a
    counter-moving bottom wall, gamma_s h with a fixed one, gamma_s = I_s / (d
    sqrt(rho_s / Sigma)), the same for every I_e."""
    i_s = scene.compression.settle_inertial_number
    if i_s is None:
        return scene.wall_speed(1.0)
    from .units import shear_rate_from_inertial
    g = shear_rate_from_inertial(float(i_s), scene.d, scene.particles.density, scene.pressure)
    return 0.5 * g if scene.walls.bottom == "counter" else g


def settle_ke_scale(scene, sample, density: float, h: float) -> float:
    """Kinetic-energy scale of the settle rule: 1/2 M v(h)^2 [J/m], M the grains'
    mass, v(h) the shear stage's wall speed at gap h (at
    compression.settle_inertial_number when given; :func:`settle_speed_coefficient`).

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
    has the same scale (no elastic energy needed). Taken at the run's own I_e
    the compressed packing depends on I_e wherever the KE part decides (LAMMPS
    on the default scene: 500000 steps at 0.01, 455000 at 0.05, h0 11.15 d
    either way; NSCD: never, 17695 steps from I 0.004 to 0.05,
    benchmarks/results/bench_compression_*.json); compression.settle_inertial_number
    fixes it for a sweep, whose inertial numbers then share one compression.
    v is proportional to h, so the scale at h is
    ``settle_ke_scale(scene, sample, density, 1.0) * h**2`` (NSCD passes that
    coefficient to its kernel, which knows h at every step).

    Args:
        scene (xval.scene.Scene): the scene.
        sample (xval.sample.Sample): its sample (grain radii).
        density (float): grain density rho_s [kg/m^3].
        h (float): the present gap [m].
    """
    m = float(np.sum(disk_mass(sample.radius, density)))
    v = settle_speed_coefficient(scene) * h
    return 0.5 * m * v ** 2


def jammed_gap(scene, sample) -> float:
    """The gap h at which the sample fills the cell at :data:`JAMMED_PACKING_FRACTION`
    [m]: grain area / (phi L) plus the wall disks' reach into the gap (one wall
    radius on each side)."""
    area = float(np.sum(math.pi * np.asarray(sample.radius, np.float64) ** 2))
    return area / (JAMMED_PACKING_FRACTION * sample.length) + 2.0 * float(sample.wall_radius)


def compression_time_estimate(scene, sample, h: float | None = None) -> float:
    """Physical time [s] the capped wall needs to close the gap from ``h`` (default:
    the loose box, sample.height) to :func:`jammed_gap`, at compression.max_wall_speed
    (the cap; the approach is slower near the end, so this is a lower bound), plus
    the 0.01 s settle window."""
    h = float(sample.height) if h is None else float(h)
    return max(0.0, h - jammed_gap(scene, sample)) / scene.max_wall_speed + 0.01


def unsettled_message(engine: str, scene, h: float, rate: float, ke: float,
                      sample=None, elapsed: float | None = None) -> str:
    """The one line of a compression that reached compression.max_time unsettled.

    With the ``sample`` (and the physical time ``elapsed`` of the compression so
    far, default max_time) it states the time the wall would still need at
    least: the distance left to :func:`jammed_gap` at the speed cap
    (:func:`compression_time_estimate`), or that the packing is dense and only
    its motion had not died down."""
    c = scene.compression
    need = ""
    if sample is not None:
        t = scene.compression_max_time if elapsed is None else float(elapsed)
        left = h - jammed_gap(scene, sample)
        if left > 0.0:
            more = compression_time_estimate(scene, sample, h)
            need = (f"; the wall still has about {left / scene.d:.3g} d to travel at "
                    f"{scene.max_wall_speed:g} m/s at most: compression.max_time >= "
                    f"{t + more:.3g} s is needed")
        else:
            need = "; the packing is dense, its motion had not died down"
    return (f"{engine}: compression did not settle within compression.max_time = {scene.compression_max_time:g} s"
            f"{'' if c.max_time is not None else ' (derived)'} "
            f"(h = {h / scene.d:.4g} d, |dh/dt|/h = {rate:.2e} 1/s, KE/(M v(h)^2/2) = {ke:.2e}; "
            f"tolerance {c.settle_tolerance:g}{need}): raise compression.max_time or "
            f"compression.max_wall_speed, or set run.unsettled = \"shear\"")
