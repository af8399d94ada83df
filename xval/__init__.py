"""xval: cross-validation of non-smooth contact dynamics against soft-contact MD.

The core of this package (scene model, units, sample, trajectory format,
engine registry, engine API, settle rule) imports none of ``nscd``,
``md_reference``, ``compare``, nor the app layer (cli, runner, demo,
comparison, sweep, study, bench), which may import everything
(ARCHITECTURE.md; tests/unit/test_layering.py).
"""
__version__ = "0.1.0"
