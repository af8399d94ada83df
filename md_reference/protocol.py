"""Protocol rules both MD pipelines (LAMMPS, LIGGGHTS) share, beyond the mapping.

The two drivers (:class:`md_reference.lammps_driver.Driver`,
``md_reference.liggghts._Run``) talk to their engines differently (library
calls under MPI vs. a stdin pipe), but what they decide must be the same. The
rules live here; the drivers call them:

* :func:`runaway_ke_scale` / :data:`KE_RUNAWAY_FACTOR` / :func:`ke_runaway`:
  when a run is stopped as blown up by its kinetic energy (was 100 x one scale
  in LAMMPS, 10 x another in LIGGGHTS).
* :func:`top_offset`: the top wall's centre of mass above its first row, so h
  is the distance between the two first rows in both engines.
* :data:`CHECKPOINT_STRAIN` / :func:`shear_checkpoint_due`: restart checkpoints
  of the shear stage at the first chunk end 0.1 strain past the last one (was
  every round(0.1 / output_every) frames in LIGGGHTS).
* The settle rule (:func:`md_reference.common.settle_check` with
  :func:`md_reference.common.settle_ke_scale`), the overlap statistics
  (:class:`md_reference.common.OverlapStats`) and the chunking
  (:func:`md_reference.common.chunk_steps`) are in :mod:`md_reference.common`.

Differences that remain (engine adapters, see each module): LAMMPS checkpoints
the compression too (every :data:`CHECKPOINT_COMPRESSION_STEPS`), LIGGGHTS
resumes only in the shear stage; the test hooks (LAMMPS: environment variables
read by the driver subprocess; LIGGGHTS: module attributes); LAMMPS runs
between checkpoints with ``run N pre no`` (no new setup), LIGGGHTS does a full
setup at every chunk.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["KE_RUNAWAY_FACTOR", "runaway_ke_scale", "ke_runaway", "top_offset",
           "CHECKPOINT_STRAIN", "CHECKPOINT_COMPRESSION_STEPS", "shear_checkpoint_due"]

#: a run is stopped as blown up when the grains' KE exceeds this many runaway_ke_scale
KE_RUNAWAY_FACTOR = 100.0

#: shear strain between restart checkpoints [-]
CHECKPOINT_STRAIN = 0.1
#: compression steps between restart checkpoints (LAMMPS only) [-]
CHECKPOINT_COMPRESSION_STEPS = 200_000


def runaway_ke_scale(scene, sample, density: float) -> float:
    """The natural kinetic-energy scale of a run, N Sigma d^2 + 1/2 M v_max^2 [J/m]:
    the elastic energy scale kappa times over, plus the grains moving at the
    larger of the compression speed cap and the shear wall speed at the loose
    height (M the grains' mass)."""
    m = float(np.sum(density * math.pi * np.asarray(sample.radius, np.float64) ** 2))
    v = max(scene.max_wall_speed, scene.wall_speed(sample.height))
    return scene.particles.n * scene.pressure * scene.d ** 2 + 0.5 * m * v * v


def ke_runaway(ke_max: float, scale: float) -> bool:
    """True when ``ke_max`` [J/m] exceeds :data:`KE_RUNAWAY_FACTOR` x ``scale``
    (or is not finite)."""
    return not math.isfinite(ke_max) or ke_max > KE_RUNAWAY_FACTOR * scale


def top_offset(sample) -> float:
    """y of the top wall's centre of mass minus the y of its first row [m]
    (0 for one row): h = ycm(top) - top_offset."""
    return float(np.asarray(sample.top_wall, np.float64)[:, 1].mean() - sample.height)


def shear_checkpoint_due(strain: float, last_strain: float,
                         every: float = CHECKPOINT_STRAIN) -> bool:
    """A shear checkpoint is due at a chunk end once the strain has grown by
    ``every`` since the last one [-]."""
    return strain - last_strain >= every * (1 - 1e-9)
