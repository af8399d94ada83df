"""Soft-contact MD reference pipelines (LAMMPS, LIGGGHTS) for the xval scenes.

* :mod:`md_reference.mapping`: the one scene -> soft-contact mapping and the
  data-file / protocol helpers both pipelines share.
* :mod:`md_reference.common`: engine-neutral conversion of per-atom and
  per-contact arrays into :class:`xval.trajectory.TrajectoryWriter` frames/series,
  the shared protocol rules (settling, shear chunks), readers of the dump and
  series files, and the resume check.
* :mod:`md_reference.protocol`: the one MD protocol (compression, shear, frames,
  series, checkpoints, resume, blow-up checks, the window record) driving an
  engine adapter.
* :mod:`md_reference.lammps`: the LAMMPS pipeline (PyPI ``lammps``) and
  :mod:`md_reference.liggghts`: the LIGGGHTS pipeline, two packages laid out
  alike: ``input`` (the engine's input text), ``adapter`` (the protocol's
  engine adapter), ``io`` (readers), ``launch`` (reaching the engine),
  ``restitution`` (the two-disk check), ``pipeline`` (``check`` and ``run``),
  and for LAMMPS ``driver`` (the run's subprocess).

Imports the xval core only (ARCHITECTURE.md).
"""
