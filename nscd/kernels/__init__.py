"""numba kernels of the NSCD engine: arrays and scalars in, arrays out."""
