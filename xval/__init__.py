"""xval: cross-validation of non-smooth contact dynamics against soft-contact MD.

The core of this package (scene model, units, sample, trajectory format,
engine API) imports none of ``nscd``, ``md_reference``, ``compare``; only
``xval.cli`` may import everything.
"""
__version__ = "0.1.0"
