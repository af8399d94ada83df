"""The LIGGGHTS pipeline: ``xval run SCENE --engine liggghts --out DIR``.

LIGGGHTS-PUBLIC 3.8.0 (Debian ``liggghts``) runs the identical scene as the
LAMMPS pipeline: the sample of :func:`xval.sample.make_sample`, the parameters
of :func:`md_reference.mapping.soft_contact_parameters`, the protocol of
:func:`md_reference.mapping.protocol_timings`, the output conversion of
:mod:`md_reference.common`.

Engine contract (``xval.engine_api``): :func:`run`, :func:`check`, :func:`available`
(this package's names, the ones the engine registry calls).

Modules (the same as the LAMMPS package's, :mod:`md_reference.lammps`, less its driver)
---------------------------------------------------------------------------------------
* :mod:`~md_reference.liggghts.input`: scene -> LIGGGHTS commands and contact tables (pure).
* :mod:`~md_reference.liggghts.adapter`: :class:`~md_reference.liggghts.adapter.LiggghtsEngine`,
  the adapter the shared protocol drives, and the frames' top-wall correction.
* :mod:`~md_reference.liggghts.io`: readers of the dumps and ``fix print`` files.
* :mod:`~md_reference.liggghts.launch`: the executable and the LIGGGHTS child process.
* :mod:`~md_reference.liggghts.restitution`: the two-disk restitution check.
* :mod:`~md_reference.liggghts.pipeline`: :func:`check` and :func:`run`.

Protocol: the shared one (:class:`md_reference.protocol.Protocol`: compression
windows with the settle rule, shear chunks, frames, series, checkpoints in both
stages, resume, blow-up checks, the window record) driving
:class:`~md_reference.liggghts.adapter.LiggghtsEngine`, the adapter that issues LIGGGHTS commands through its
stdin: ``read_data`` of the mapping's data file (grain types = mass classes),
contact tables, walls (bottom without integrator and 1e9 x its mass, so its
torques stay readable for the series' xy; top a rigid body, ``fix rigid single
force * off on off torque * off off off``, loaded by ``fix addforce``); the
compression drag; at the switch to shear the drag removed, top ``v_x = v``,
bottom at rest or ``fix move`` at ``-v``, strain = sum over steps of
``scene.strain_increment(v, dt, h)`` (``fix ave/time`` over each series window
of ``v_dgam``). Chunks continue with ``run N pre no post no`` unless a command
came since the last run (the full setup of a plain ``run`` cost 1.5-3 ms per
chunk on 600 disks) and are whole overlap samples up to about 5e5 atom-steps
(:meth:`~md_reference.liggghts.adapter.LiggghtsEngine.chunk_limit`). Series and overlaps come from ``fix print``
files, frames from a binary ``write_dump`` of the atoms (bit for bit, 0.1 ms to
read against 3 ms for the ``%.17g`` text) and a ``dump local`` of the pairs'
ids and forces (the branch vectors from the atoms' positions), the window
record's samples from a ``dump local`` every k steps while a window is open
(:func:`~md_reference.liggghts.io.parse_window_dump`).
Resume: ``read_restart`` of ``restart_<step>.liggghts`` in a new LIGGGHTS
process (``log.<k>.liggghts``); bitwise for some 10^4 steps after the restart,
then the run drifts away at 1e-14 relative (a full-precision restart, but not
all of LIGGGHTS's state is kept: measured in tests/integration/test_liggghts_run.py).

Kept in DIR: ``data.liggghts``, ``in.liggghts`` (every command sent; replays the
run with ``liggghts -in``), ``log.liggghts`` (and ``log.<k>.liggghts`` after a
resume), ``restitution/`` (the two-disk check with the run's tables). The
``fix print`` series files, frame and window dumps, restart files and
``checkpoint.json`` are deleted once the run is complete.

Measured engine differences (see the README of the report / the tests):

* LIGGGHTS integrates sphere inertia (2/5 m r^2), not disc inertia;
  ``solver["inertia"]`` says "sphere" whatever ``md.inertia`` asked.
* No tangential dashpot (LIGGGHTS would add it uncapped while a contact
  sticks; see :mod:`md_reference.liggghts.input`): the tangential force is the
  spring capped at mu |f_n| (|f_n| also in the attractive tail of a collision).
* e per size pair comes from mass classes (:func:`md_reference.liggghts.input.contact_tables`), within
  CLASS_RESTITUTION_TOLERANCE of the mapping's law, instead of per pair.
* All three are listed in ``EngineResult.not_honoured`` ({key, asked, used});
  ``engine_physics`` holds what was run, with the measured e of six pairs.
* Frames: the grains' velocities are set back to the step's half-step values
  for the pair/gran/local recomputation (:func:`md_reference.liggghts.input.frame_dump_text`); the
  top wall keeps its end-of-step v there (LIGGGHTS's fix rigid setup
  overwrites it), and its pairs are corrected to the step's own forces
  afterwards (:func:`md_reference.liggghts.adapter.top_wall_step_forces`), so
  frames agree with the series to rounding on the 40-disk test scene and within
  4.5e-5 sigma_yy on the default one (without the correction 6e-4 and 3e-4, and
  the sliding dissipation of one grain-wall contact in ten is lost).
"""
from __future__ import annotations

from .input import ENGINE
from .launch import available
from .pipeline import check, run

__all__ = ["ENGINE", "available", "check", "run"]
