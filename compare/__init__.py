"""Engine-agnostic analysis of xval trajectories (method.md §5-6).

Modules:
    observables: pure per-frame functions (stress, packing fraction,
        coordination, fabric, temperature).
    coarse: layer binning and Goldhirsch coarse-graining; the time filter.
    stats: steady-state detection, block averaging, central shear rate.
    fits: constitutive and wall-perturbation fits with covariances.
    analysis: the trajectory driver; ``summarize`` feeds summary.json.
    universe: a trajectory as an MDAnalysis Universe (``to_universe``; needs MDAnalysis).

``compare`` reads only trajectory files (``xval.trajectory``), so it cannot
tell which engine wrote one.
"""
