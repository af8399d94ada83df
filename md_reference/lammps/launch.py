"""How the LAMMPS pipeline reaches LAMMPS: the PyPI ``lammps`` module with the
mpich package's MPI library, its ``mpiexec`` and ``lmp``."""
from __future__ import annotations

import atexit
import ctypes
import os
import sys
from pathlib import Path

from xval.engine_api import EngineError

__all__ = ["available", "load_mpi_library", "open_lammps", "finalize_mpi", "lammps_version",
           "mpiexec_path", "lmp_executable"]

_MPI_LOADED: ctypes.CDLL | None = None


def _mpi_library_candidates() -> list[Path]:
    """Where libmpi.so.12 of the PyPI mpich package may be."""
    cands: list[Path] = []
    try:
        from importlib import metadata
        files = metadata.files("mpich") or []
        for f in files:
            if f.name.startswith("libmpi.so.12"):
                cands.append(Path(f.locate()).resolve())
    except Exception:  # noqa: BLE001 - no mpich distribution metadata
        pass
    for prefix in {sys.prefix, sys.base_prefix, os.path.dirname(os.path.dirname(sys.executable))}:
        cands.append(Path(prefix) / "lib" / "libmpi.so.12")
    for d in os.environ.get("LD_LIBRARY_PATH", "").split(":"):
        if d:
            cands.append(Path(d) / "libmpi.so.12")
    seen, out = set(), []
    for c in cands:
        if c not in seen and c.exists():
            seen.add(c)
            out.append(c)
    return out


def load_mpi_library() -> None:
    """Load libmpi.so.12 (mpich package) with RTLD_GLOBAL so ``import lammps`` finds it.

    Idempotent. Falls back to the system loader (``libmpi.so.12`` by name).

    Raises:
        OSError: no loadable libmpi.so.12.
    """
    global _MPI_LOADED
    if _MPI_LOADED is not None:
        return
    errors = []
    for path in _mpi_library_candidates() + [Path("libmpi.so.12")]:
        try:
            _MPI_LOADED = ctypes.CDLL(str(path), mode=ctypes.RTLD_GLOBAL)
            return
        except OSError as e:
            errors.append(f"{path}: {e}")
    raise OSError("libmpi.so.12 not found (install the mpich package): " + "; ".join(errors))


def _import_lammps():
    load_mpi_library()
    import lammps  # noqa: F401
    return lammps


def available() -> bool:
    """True when the PyPI ``lammps`` module imports with its MPI library."""
    try:
        _import_lammps()
        return True
    except Exception:  # noqa: BLE001 - any import failure means not available
        return False


def open_lammps(log_file: str | Path | None = None, screen: bool = False):
    """A LAMMPS instance (this process, MPI_COMM_WORLD) with exceptions on errors.

    Args:
        log_file: LAMMPS log file, or None for no log.
        screen: echo LAMMPS output to stdout.
    """
    lmp_mod = _import_lammps()
    args = ["-nocite", "-log", str(log_file) if log_file else "none"]
    if not screen:
        args += ["-screen", "none"]
    lmp = lmp_mod.lammps(cmdargs=args)
    if not _FINALIZE and lmp.extract_setting("world_size") == 1:
        _FINALIZE.append(lmp.lib.lammps_mpi_finalize)
        atexit.register(finalize_mpi)
    return lmp


#: the MPI finalize this process calls at exit (one rank only: a singleton MPI
#: process that exits without MPI_Finalize leaves its 1 MB shared-memory segment
#: in /dev/shm, one per LAMMPS run; under mpiexec the launcher cleans up, and a
#: collective finalize on an error path could hang)
_FINALIZE: list = []


def finalize_mpi() -> None:
    """MPI_Finalize of a one-rank process that opened LAMMPS (at exit, or before
    an ``os._exit``); nothing otherwise, and nothing the second time."""
    while _FINALIZE:
        _FINALIZE.pop()()


def lammps_version() -> str:
    """The LAMMPS version string, e.g. '22 Jul 2025 - Update 4' ('' if unavailable)."""
    try:
        lmp = open_lammps()
        try:
            return str(lmp.version())
        finally:
            lmp.close()
    except Exception:  # noqa: BLE001
        return ""


def mpiexec_path() -> Path:
    """The mpiexec of the mpich package (next to this Python)."""
    for d in (Path(sys.executable).parent, Path(sys.prefix) / "bin"):
        p = d / "mpiexec"
        if p.exists():
            return p
    raise EngineError("mpiexec of the mpich package not found (pip install mpich)")


def lmp_executable() -> Path:
    """The ``lmp`` executable shipped in the lammps package folder."""
    lmp_mod = _import_lammps()
    return Path(lmp_mod.__file__).parent / "lmp"

