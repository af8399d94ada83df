"""Numba kernels of the NSCD engine (see nscd/README.md)."""
import hashlib as _hashlib
import os as _os
from pathlib import Path as _Path

import numba as _numba

_HERE = _Path(__file__).resolve().parent
#: numba's on-disk cache is keyed on each function's own file; a kernel whose
#: callee in another module changed (an inlined local law, a layout constant)
#: is loaded stale. Seen here: a segfault, and a fixed bug still firing.
_SOURCES = sorted(_HERE.glob("*.py")) + [_HERE.parent / "local_problem.py"]
_CACHE_DIRS = (_HERE / "__pycache__", _HERE.parent / "__pycache__")


def sources_digest(sources=_SOURCES) -> str | None:
    """sha256 over the kernel sources (names and bytes); None if one is unreadable."""
    h = _hashlib.sha256()
    for f in sources:
        try:
            h.update(f.name.encode() + b"\0" + f.read_bytes())
        except OSError:
            return None
    return h.hexdigest()


def use_versioned_cache(sources=_SOURCES, root=_HERE / "__pycache__",
                        legacy_dirs=_CACHE_DIRS) -> _Path | None:
    """Point numba's on-disk cache at ``root/numba-<digest of the kernel sources>``.

    numba keys a cached kernel on its own file only, so a kernel whose callee in
    another module changed would load stale (seen: segfaults, a fixed bug still
    firing). A cache directory per version of the sources makes that impossible,
    also for a process that was started before an edit and writes its (old)
    kernels after it: it writes into the old version's directory. Other
    versions' directories and the former flat cache files (``*.nbi``, ``*.nbc``
    in ``legacy_dirs``) are removed, best effort. Runs at import, before any
    kernel is loaded; it sets ``numba.config.CACHE_DIR`` for the process. With
    ``NUMBA_CACHE_DIR`` set the user's choice stands. Returns the directory, or
    None (user's cache dir, unreadable sources, read-only install).
    """
    if _os.environ.get("NUMBA_CACHE_DIR"):
        return None
    digest = sources_digest(sources)
    if digest is None:
        return None
    root = _Path(root)
    here = root / f"numba-{digest[:16]}"
    try:
        here.mkdir(parents=True, exist_ok=True)
    except OSError:  # a read-only install: numba then does not cache there either
        return None
    _numba.config.CACHE_DIR = str(here)
    import shutil as _shutil
    for old in root.glob("numba-*"):
        if old != here and old.is_dir():
            _shutil.rmtree(old, ignore_errors=True)
    for d in legacy_dirs:
        legacy = list(_Path(d).glob("*.nbi")) + list(_Path(d).glob("*.nbc"))
        for f in legacy + [_Path(d) / "xval_kernel_sources.sha256"]:
            try:
                f.unlink()
            except OSError:
                pass
    return here


def prefer_omp_layer() -> str:
    """Make numba's OpenMP threading layer the default, unless the user chose a
    layer (NUMBA_THREADING_LAYER) or a parallel function already started one.

    The threaded block sweep pays only with it (measured at 16000 disks on 2 cores:
    1.7-1.8x faster than the serial sweep with libgomp's default wait policy,
    0.9x with tbb, 0.5x with workqueue). Runs at import, before any kernel of
    this package is compiled or loaded from the cache (loading a parallel
    kernel starts the layer). Returns the configured layer.
    """
    from numba.np.ufunc import parallel as par
    if _numba.config.THREADING_LAYER == "default" and not par._is_initialized:
        try:
            from numba.np.ufunc import omppool  # noqa: F401  (is the layer loadable here?)
        except ImportError:
            return _numba.config.THREADING_LAYER
        _numba.config.THREADING_LAYER = "omp"
    return _numba.config.THREADING_LAYER


def launch_threading_layer() -> None:
    """Start numba's threading layer now, before any kernel is loaded from the cache.

    A cached kernel that is not itself parallel but calls one that is (advance ->
    nlgs_solve -> the block sweep's prange) links against the layer's symbols
    when it is loaded, and loading it does not start the layer: a process that
    never asked for the thread count (nscd.threads = 1, as every sweep job of one
    core writes) died loading such a kernel ("LLVM ERROR: Symbol not found:
    allocate_sched", or a segfault; seen in sweeps and benches, 12/2026), while a
    process that compiled the kernels itself, or asked numba.get_num_threads(),
    did not. Starting the layer costs the idle thread pool only."""
    from numba.np.ufunc import parallel as par
    par._launch_threads()


use_versioned_cache()
prefer_omp_layer()
launch_threading_layer()
