"""Readers of what LAMMPS writes for the pipeline: the contact dump (the
parsing is shared with LIGGGHTS, :mod:`md_reference.common`)."""
from __future__ import annotations

import numpy as np

from ..common import contacts_from_pairs, read_dump

__all__ = ["read_local_dump", "read_contacts", "contacts_from_columns"]


def read_local_dump(path) -> "np.ndarray":
    """Entries of a ``dump local`` / ``write_dump local`` file, (C, ncol) float64
    (:func:`md_reference.common.read_dump`)."""
    return read_dump(path)[2]


def read_contacts(path, n_grains: int) -> dict:
    """A :func:`md_reference.lammps.input.contact_dump_command` file -> the
    trajectory's ``contacts`` dict (i, j body indices, total force on i, branch
    x_i - x_j, active = f_n > 0)."""
    return contacts_from_columns(read_local_dump(path), n_grains)


def contacts_from_columns(c: "np.ndarray", n_grains: int) -> dict:
    """Rows of :func:`md_reference.lammps.input.contact_dump_command`'s columns
    (from the file or from the computes in memory) -> the trajectory's
    ``contacts`` dict."""
    return contacts_from_pairs(c[:, 0], c[:, 1], c[:, 2:4] + c[:, 4:6], c[:, 6:8], n_grains,
                               normal_force=c[:, 8])

