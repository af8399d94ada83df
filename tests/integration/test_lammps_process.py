"""A LAMMPS process leaves nothing behind: mpich's shared-memory segment.

A one-rank (singleton) mpich process that exits without MPI_Finalize leaves
its 1 MB segment ``/dev/shm/mpich_shm_*`` in RAM; one per LAMMPS run adds up
to gigabytes over a sweep or a test session. :func:`md_reference.lammps.launch.open_lammps`
registers the finalize at exit, and the driver's error path (``os._exit``)
calls :func:`md_reference.lammps.launch.finalize_mpi` first.
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from md_reference import lammps as L

pytestmark = [pytest.mark.needs_lammps,
              pytest.mark.skipif(not L.available(), reason="PyPI lammps (with mpich) not importable")]

ROOT = Path(__file__).resolve().parents[2]

#: opens LAMMPS, prints the mpich segments this process maps, then exits the given way
_CHILD = """
import os, sys
from md_reference.lammps.launch import finalize_mpi, open_lammps
lmp = open_lammps()
lmp.command("units si")
print("\\n".join(sorted({ln.split()[-1] for ln in open("/proc/self/maps") if "/mpich_shm" in ln})))
sys.stdout.flush()
lmp.close()
if sys.argv[1] == "error":
    finalize_mpi()
    os._exit(1)
"""


@pytest.mark.parametrize("how", ["normal", "error"])
def test_a_lammps_process_removes_its_shared_memory_segment(how):
    p = subprocess.run([sys.executable, "-c", _CHILD, how], cwd=ROOT, capture_output=True,
                       text=True, timeout=120)
    segments = [s for s in p.stdout.split() if s.startswith("/dev/shm/")]
    assert segments, f"no mpich segment mapped (stderr: {p.stderr[-500:]})"
    assert p.returncode == (1 if how == "error" else 0), p.stderr[-500:]
    left = [s for s in segments if Path(s).exists()]
    assert not left, f"left behind after a {how} exit: {left}"
