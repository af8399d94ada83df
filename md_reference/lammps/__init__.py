"""The LAMMPS pipeline: the identical scene run with soft contacts in LAMMPS (PyPI ``lammps``).

Engine contract (``xval.engine_api``): :func:`run`, :func:`check`, :func:`available`
(this package's names, the ones the engine registry calls).

Modules (the LIGGGHTS package, :mod:`md_reference.liggghts`, has the same ones)
--------------------------------------------------------------------------------
* :mod:`~md_reference.lammps.input`: scene -> LAMMPS commands (pure functions).
* :mod:`~md_reference.lammps.adapter`: :class:`~md_reference.lammps.adapter.LammpsEngine`,
  the adapter the shared protocol (:mod:`md_reference.protocol`) drives.
* :mod:`~md_reference.lammps.io`: readers of the contact dumps.
* :mod:`~md_reference.lammps.launch`: the LAMMPS module, its MPI library, ``mpiexec``, ``lmp``.
* :mod:`~md_reference.lammps.restitution`: the two-disk restitution check.
* :mod:`~md_reference.lammps.pipeline`: :func:`check` and :func:`run`.
* :mod:`~md_reference.lammps.driver` (LAMMPS only): the run's subprocess,
  ``python -m md_reference.lammps.driver DIR``.

How a run goes
--------------
1. :func:`run` builds the sample (``xval.sample.make_sample``), maps the scene
   (:func:`md_reference.mapping.soft_contact_parameters`), writes into DIR the
   data file ``data.lammps`` (:func:`md_reference.mapping.data_file_text`), the
   input script ``in.lammps`` (:func:`~md_reference.lammps.input.input_script`: every command the run
   issues, in order) and ``job.json``, then starts the driver
   (:mod:`md_reference.lammps.driver`) in a subprocess: ``python -m
   md_reference.lammps.driver DIR``, or under ``mpiexec -n N`` (the mpich
   package's) for ``--mpi N``. LAMMPS writes ``log.lammps`` into DIR.
2. The driver runs the shared MD protocol (:class:`md_reference.protocol.Protocol`)
   with the LAMMPS adapter (:class:`md_reference.lammps.adapter.LammpsEngine`),
   which issues the commands through the LAMMPS Python module in chunks:
   compression (windows of ``settle_window`` steps, until |dh/dt| / h and the
   grains' translational KE / (1/2 M v(h)^2) stay below
   compression.settle_tolerance for two windows (:func:`md_reference.common.settle_check`),
   or compression.max_time), then shear at v = scene.wall_speed(h0) until
   run.strain. Time series come from two ``fix ave/time`` files (instantaneous
   values every series_every steps; the exact per-step mean of 1/h over each
   block, which gives the strain sum(f v dt / h) exactly); frames are written
   when the strain passes each multiple of run.output_every (at the first
   series_every boundary past it; the frame's own strain is recorded).
3. It writes ``DIR/trajectory.h5`` (rank 0) and ``DIR/result.json``; on a LAMMPS
   error, lost atoms or a blow-up it writes ``DIR/error.txt`` (one line) and
   exits non-zero; :func:`run` raises :class:`xval.engine_api.EngineError`
   (:class:`~xval.engine_api.PhysicalFailure` for blow-ups) with that line. The
   trajectory then stays marked incomplete.
4. Checkpoints: ``restart_<step>.lmp`` (LAMMPS ``write_restart``) plus
   ``checkpoint.json`` every :data:`md_reference.protocol.CHECKPOINT_STRAIN` of shear strain and every
   :data:`md_reference.protocol.CHECKPOINT_COMPRESSION_STEPS` compression steps (at the first chunk
   end past them: a schedule of the simulation, never of the wall clock — the
   run after a checkpoint does a full setup, which reorders the force sums, so a
   clock-driven schedule would make a run depend on the machine's speed);
   ``--resume`` restarts from them (``read_restart``, the same fixes again,
   trajectory reopened at the checkpoint's frame and series counts).

LAMMPS recipe (facts from docs/spec/md_engines.md, verified by the tests)
-------------------------------------------------------------------------
* ``dimension 2``, ``atom_style sphere``, ``boundary p f p``; masses reset with
  ``set type T density/disc`` (read_data gives 3D sphere masses); grains
  ``fix nve/sphere disc`` (plain ``nve/sphere``, 2/5 m r^2, for md.inertia =
  "sphere").
* ``pair_style granular``: ``hooke k_n e_in tangential linear_history k_t 0.5 mu
  damping coeff_restitution`` with the integrator-calibrated e_in of
  :mod:`md_reference.mapping` (or ``hooke k_n eta_n0 ... damping
  mass_velocity``); no ``limit_damping`` (see the mapping: the attractive tail
  is kept, such pairs are written inactive and counted,
  ``solver.attractive_fraction``); grain-wall pairs get walls.friction.
* Top wall: ``fix rigid single force * off on off torque * off off off`` (v_x
  kept, free in y; rigid mass M_w = sum of its disks' masses) with ``fix
  addforce`` of -Sigma L / n_t per disk (its global vector: the grains' force
  on the wall). Compression speed cap: ``fix viscous`` on the top wall whose
  terminal speed under the compaction load is max_wall_speed (it vanishes at
  rest; removed for the shear). At the start of shear: ``velocity top set v
  NULL 0``.
* Bottom wall: no integrator and BOTTOM_MASS_FACTOR x its disk mass
  (effectively infinite), ``fix move linear -v 0 0`` when counter-moving. Its
  force array stays readable (``compute reduce``: the grains' force on it).
* Wall-wall pairs excluded (``neigh_modify exclude type``).
* Series: ``fix ave/time`` of h (rigid-body ycm), v_y, wall forces, KE
  (translational + rotational with the inertia used), and the contact stress:
  pair virial (``compute pressure NULL pair``) x area / (L h); its xy is
  LAMMPS's sum l_x f_y, turned into the trajectory's sum f_x l_y by adding the
  sum of all contact torques (sum_c (l x f)_z = -sum_bodies tau_z).
* Contacts per frame: ``compute property/local patom1 patom2`` + ``compute
  pair/local fx fy p1 p2 p10 p11 force`` (``cutoff radius``), written with
  ``write_dump local`` at full precision. pair/local recomputes the forces
  from the stored velocities; for the dump the owned atoms are set back to the
  half-step velocities the step used (the ghosts still hold them), so the
  frame's forces are the step's own and its contact stress equals the series'
  to rounding (1e-15 relative; with the end-of-step velocities the dashpots
  would put it 0.4-0.8 % of sigma_yy off). See
  :meth:`md_reference.lammps.adapter.LammpsEngine.frame`.
* Overlaps: from LAMMPS's own pair list (``compute pid`` + ``compute pdist``)
  every ``sample_every`` steps (md.thermo_every rounded up to a multiple of
  series_every); statistics over the shear stage
  (:data:`md_reference.common.OVERLAP_SAMPLING`); a blow-up (overlap above
  ``overlap_bound``, KE above :data:`md_reference.protocol.KE_RUNAWAY_FACTOR` x
  its scale, NaN) stops the run in either stage.
* ``EngineResult.engine_physics``: the inertia, dt, kappa, damping actually run
  and the restitution measured on two-disk collisions with the run's commands
  (:func:`md_reference.lammps.restitution.measure_restitution`); ``not_honoured`` is empty.
"""
from __future__ import annotations

from .input import ENGINE
from .launch import available
from .pipeline import check, run

__all__ = ["ENGINE", "available", "check", "run"]
