"""Helpers of the teaching notebooks (docs/teaching/): :mod:`examples.teaching` (the lessons'
computations on the real engines) and :mod:`examples.notebooks` (build, run, render)."""
