"""Engine-agnostic analysis of xval trajectories (docs/spec/method.md §5-6).

Modules:
    observables: pure per-frame functions (stress, packing fraction,
        coordination, fabric, temperature).
    coarse: layer binning and Goldhirsch coarse-graining; the time filter.
    stats: steady-state detection, errors of correlated means (integrated
        autocorrelation time), block averaging (diagnostics), central shear rate.
    fits: wall-perturbation fits of layer-binned profiles, per-bin profile errors,
        a least-squares helper and the local viscosity.
    analysis: the trajectory driver; ``summarize`` feeds summary.json.
    universe: a trajectory as an MDAnalysis Universe (``to_universe``; needs MDAnalysis).
    verdict: equivalence tests (TOST), Welch-Satterthwaite, extrapolations, tolerances.
    curves: mu(I), phi(I), z(I) by orthogonal distance regression (the constitutive curves).
    judge: runs -> pairs on one sample -> verdicts (``xval compare``).
    report: report.json, figures and the self-contained report.html.
    plotting, html: figure and page helpers shared by the reports.
    study_report, studies: the report of one ``xval study``; one module per study.
    reference: stored MD references for regression without rerunning MD.
    bench: work-precision analysis of an ``xval bench`` sweep.

``compare`` reads only trajectory files (``xval.trajectory``) and the
summaries and indexes written from them, so it cannot tell which engine
wrote one except by the name the summary carries.
"""
