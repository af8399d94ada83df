"""Runnable teaching examples (docs/teaching.md): each ``exN_*.py`` has ``run(out, quick)``
returning its measured numbers and writing its figures into ``out``."""
