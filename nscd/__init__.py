"""Non-smooth contact dynamics (Moreau--Jean, nonlinear Gauss--Seidel) for 2D disks.

Layout (docs/spec/style.md): ``nscd.kernels`` holds the @njit pure functions (detection,
local Coulomb solves, the Gauss--Seidel sweep, the theta step and a multi-step
driver); ``nscd.solver`` the Python-side system, parameters and statistics;
``nscd.simulation`` the run loop of ``xval run --engine nscd``.
"""
