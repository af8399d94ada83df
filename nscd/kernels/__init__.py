"""Numba kernels of the NSCD engine (see nscd/README.md)."""
import numba as _numba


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


prefer_omp_layer()
