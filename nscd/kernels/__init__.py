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
_STAMP = "xval_kernel_sources.sha256"


def drop_stale_cache(sources=_SOURCES, cache_dirs=_CACHE_DIRS, stamp=_STAMP) -> bool:
    """Remove numba's cached kernels (``*.nbi``, ``*.nbc``) from ``cache_dirs``
    when any of ``sources`` changed since the cache was stamped, then stamp it.

    Runs at import, before any kernel is loaded. With ``NUMBA_CACHE_DIR`` set
    the cache lives elsewhere and is not touched. Returns whether it removed.
    """
    if _os.environ.get("NUMBA_CACHE_DIR"):
        return False
    h = _hashlib.sha256()
    for f in sources:
        try:
            h.update(f.name.encode() + b"\0" + f.read_bytes())
        except OSError:
            return False
    digest = h.hexdigest()
    first = _Path(cache_dirs[0]) / stamp
    try:
        if first.read_text().strip() == digest:
            return False
    except OSError:
        pass
    removed = False
    for d in cache_dirs:
        for f in list(_Path(d).glob("*.nbi")) + list(_Path(d).glob("*.nbc")):
            try:
                f.unlink()
                removed = True
            except OSError:
                pass
    try:
        first.parent.mkdir(exist_ok=True)
        tmp = first.with_name(f"{stamp}.{_os.getpid()}.tmp")
        tmp.write_text(digest + "\n")
        _os.replace(tmp, first)
    except OSError:  # a read-only install: numba then does not cache here either
        pass
    return removed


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


drop_stale_cache()
prefer_omp_layer()
