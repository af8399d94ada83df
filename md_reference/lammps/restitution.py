"""The measured restitution: two-disk collisions in LAMMPS with the run's own contact law."""
from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np

from ..mapping import (TYPE_BOTTOM, TYPE_GRAIN, TYPE_TOP, SoftContactParameters, float_text,
                       soft_contact_parameters)
from .input import ENGINE, system_commands
from .launch import open_lammps

__all__ = ["RESTITUTION_PHASES", "measure_restitution"]

_f = float_text

#: phases of the step grid at first touch averaged per pair in measure_restitution
RESTITUTION_PHASES = 8


def measure_restitution(scene, params: SoftContactParameters | None = None,
                        n_phase: int = RESTITUTION_PHASES) -> list[dict]:
    """Head-on two-disk collisions in LAMMPS with the run's commands
    (:func:`system_commands`): d_min-d_min, d-d, d_max-d_max, d_min-d_max, a d
    disk on the bottom wall (a wall disk of BOTTOM_MASS_FACTOR x its mass, no
    integrator) and on a free wall disk of the top wall's mass M_w.

    Returns:
        list[dict]: per pair kind, d1, d2 [m], m_eff [kg/m], e_target,
        e_model (the mapping's phase-averaged prediction), e_measured (mean
        over ``n_phase`` phases of the step grid at first touch), e_phase_min,
        e_phase_max [-].
    """
    params = params or soft_contact_parameters(scene, ENGINE)
    p = scene.particles
    dw = scene.d_wall
    cases = [("grain", p.d_min, p.d_min), ("grain", scene.d, scene.d), ("grain", p.d_max, p.d_max),
             ("grain", p.d_min, p.d_max), ("bottom", scene.d, dw), ("top", scene.d, dw)]
    u = 0.05 * math.sqrt(scene.pressure / params.density)
    rho = params.density
    dmax = max(p.d_max, dw)
    atoms, meffs = [], []
    for c, (kind, d1, d2) in enumerate(cases):
        # (rho pi d) d / 4, not xval.units.disk_mass's (rho pi) r^2: the two differ in
        # the last bit for some diameters, and these m_eff are in every summary
        m1 = rho * math.pi * d1 * d1 / 4
        m2 = {"grain": rho * math.pi * d2 * d2 / 4, "bottom": math.inf, "top": params.top_mass}[kind]
        meffs.append(m1 if kind == "bottom" else m1 * m2 / (m1 + m2))
        closing = u if kind == "bottom" else 2 * u
        t2 = {"grain": TYPE_GRAIN, "bottom": TYPE_BOTTOM, "top": TYPE_TOP}[kind]
        for k in range(n_phase):
            y = (2.5 * (c * n_phase + k) + 1.5) * dmax
            gap = (20.0 + (k + 0.5) / n_phase) * closing * params.dt
            x1 = 2.0 * dmax
            atoms.append((TYPE_GRAIN, d1, x1, y, u))
            atoms.append((t2, d2, x1 + 0.5 * (d1 + d2) + gap, y, 0.0 if kind == "bottom" else -u))
    ylen = (2.5 * len(cases) * n_phase + 3.0) * dmax
    lines = ["xval two-disk restitution check", "", f"{len(atoms)} atoms", "3 atom types", "",
             f"0.0 {_f(8.0 * dmax)} xlo xhi", f"0.0 {_f(ylen)} ylo yhi",
             f"{_f(-dmax)} {_f(dmax)} zlo zhi", "", "Atoms # sphere", ""]
    vel = ["", "Velocities", ""]
    for a, (t, d, x, y, v) in enumerate(atoms, start=1):
        lines.append(f"{a} {t} {_f(d)} {_f(rho)} {_f(x)} {_f(y)} 0.0")
        vel.append(f"{a} {_f(v)} 0.0 0.0 0.0 0.0 0.0")
    steps = int(math.ceil(3.0 * max(params.contact_time(m) for m in meffs) / params.dt)) + 30
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "two_disk.data"
        data.write_text("\n".join(lines + vel) + "\n")
        lmp = open_lammps(None)
        try:
            for line in system_commands(scene, params, data_file=str(data)).splitlines():
                lmp.command(line)
            lmp.command(f"set type {TYPE_TOP} mass {_f(params.top_mass)}")
            lmp.command("fix integ_top top nve/sphere")
            lmp.command("fix e2d all enforce2d")
            lmp.command(f"run {steps}")
            v = np.ctypeslib.as_array(lmp.gather_atoms("v", 1, 3)).reshape(-1, 3)[:, 0].copy()
        finally:
            lmp.close()
    out = []
    for c, (kind, d1, d2) in enumerate(cases):
        closing = u if kind == "bottom" else 2 * u
        e = [float((v[2 * q + 1] - v[2 * q]) / closing)
             for q in range(c * n_phase, (c + 1) * n_phase)]
        out.append({"kind": kind, "d1": d1, "d2": d2, "m_eff": meffs[c],
                    "e_target": params.restitution, "e_model": params.pair_restitution(meffs[c]),
                    "e_measured": float(np.mean(e)), "e_phase_min": min(e), "e_phase_max": max(e)})
    return out

