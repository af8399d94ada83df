"""Soft-contact MD reference pipelines (LAMMPS, LIGGGHTS) for the xval scenes.

* :mod:`md_reference.mapping`: the one scene -> soft-contact mapping and the
  data-file / protocol helpers both pipelines share.
* :mod:`md_reference.common`: engine-neutral conversion of per-atom and
  per-contact arrays into :class:`xval.trajectory.TrajectoryWriter` frames/series.
* :mod:`md_reference.lammps`: the LAMMPS pipeline (PyPI ``lammps``).
* :mod:`md_reference.liggghts`: the LIGGGHTS pipeline.

Imports the xval core only (ARCHITECTURE.md).
"""
