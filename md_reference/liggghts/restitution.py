"""The measured restitution: two-disk collisions in LIGGGHTS with the run's own contact tables."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from xval.sample import make_sample

from xval.units import disk_mass

from ..mapping import soft_contact_parameters
from . import input as lin
from .input import ENGINE
from .io import read_atom_dump
from .launch import LiggghtsProcess

__all__ = ["RESTITUTION_PHASES", "measure_restitution"]

#: phases of the step grid at first touch averaged in the restitution check [-]
RESTITUTION_PHASES = 8


def _restitution_pairs(scene, sample, params, tables, which=None) -> list[dict]:
    p = scene.particles
    rw = sample.wall_radius
    if which is None:
        which = [("grain", p.d_min, p.d_min), ("grain", scene.d, scene.d),
                 ("grain", p.d_max, p.d_max), ("grain", p.d_min, p.d_max),
                 ("bottom", scene.d, None), ("top", scene.d, None)]
    pairs = []
    for kind, d1, d2 in which:
        r1 = 0.5 * d1
        m1 = float(disk_mass(r1, params.density))
        t1 = int(lin.type_of_mass(tables, m1))
        if kind == "grain":
            r2 = 0.5 * d2
            m2 = float(disk_mass(r2, params.density))
            t2, rho2, frozen, meff = int(lin.type_of_mass(tables, m2)), params.density, False, m1 * m2 / (m1 + m2)
        elif kind == "bottom":
            r2, t2, rho2, frozen, meff = rw, lin.LIG_TYPE_BOTTOM, params.density, True, m1
        else:  # the rigid top wall: one free disk carrying its mass M_w
            M = params.top_mass
            r2, t2, rho2, frozen = rw, lin.LIG_TYPE_TOP, M / (math.pi * rw ** 2), False
            meff = m1 * M / (m1 + M)
        pairs.append({"kind": kind, "r1": r1, "r2": r2, "type1": t1, "type2": t2,
                      "rho1": params.density, "rho2": rho2, "frozen": frozen, "m_eff": meff,
                      "v0": 0.05 * math.sqrt(scene.pressure / params.density)})
    return pairs


def measure_restitution(scene, workdir: Path, which=None, params=None, tables=None,
                        sample=None) -> list[dict]:
    """Run head-on two-disk collisions in LIGGGHTS with the scene's contact tables.

    Args:
        scene (xval.scene.Scene): the scene.
        workdir (Path): where the data, input and log are written (kept).
        which (list[tuple] | None): pairs as ("grain", d1, d2), ("bottom", d1, None)
            or ("top", d1, None) [m]; default d_min-d_min, d-d, d_max-d_max,
            d_min-d_max, d-bottom wall, d-top wall.

    Returns:
        list[dict]: per pair kind, d1, d2 [m], m_eff [kg/m], e_target, e_analytic
        (the mapping's phase-averaged prediction), e_measured (mean over
        :data:`RESTITUTION_PHASES` phases of the step grid at first touch),
        e_phase_min, e_phase_max [-].

    Raises:
        EngineError: LIGGGHTS failed.
    """
    params = params or soft_contact_parameters(scene, ENGINE)
    sample = sample or make_sample(scene)
    tables = tables or lin.contact_tables(scene, sample, params)
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    base = _restitution_pairs(scene, sample, params, tables, which)
    n_report = len(base)
    if not any(p["kind"] == "bottom" for p in base):  # LIGGGHTS needs atom type 1 present
        base += _restitution_pairs(scene, sample, params, tables, [("bottom", scene.d, None)])
    # every pair at RESTITUTION_PHASES phases of the step grid at first touch
    pairs = []
    for p in base:
        u0 = p["v0"] * (1.0 if p["frozen"] else 2.0)
        for k in range(RESTITUTION_PHASES):
            pairs.append(dict(p, gap=(k + 0.5) / RESTITUTION_PHASES * u0 * params.dt))
    tc = max(params.contact_time(p["m_eff"]) for p in pairs)
    steps = int(math.ceil(2.0 * tc / params.dt)) + 12
    rmax = max(max(p["r1"], p["r2"]) for p in pairs)
    box = (2 * len(pairs) + 2) * 2.5 * rmax
    (workdir / "two_disk.data").write_text(lin.two_disk_data_text(pairs, box, tables.n_types))
    (workdir / "in.two_disk").write_text(
        lin.two_disk_text(params, tables, pairs, "two_disk.data", steps, "final.dump"))
    with LiggghtsProcess(workdir, workdir / "transcript.liggghts", workdir / "log.liggghts") as proc:
        proc.run("include in.two_disk")
    _, a = read_atom_dump(workdir / "final.dump")
    order = np.argsort(a["id"])
    vx = a["vx"][order]
    out = []
    for b in range(n_report):
        p = base[b]
        u0 = p["v0"] * (1.0 if p["frozen"] else 2.0)
        e = []
        for k in range(b * RESTITUTION_PHASES, (b + 1) * RESTITUTION_PHASES):
            e.append(float((vx[2 * k + 1] - vx[2 * k]) / u0))
        out.append({"kind": p["kind"], "d1": 2 * p["r1"], "d2": 2 * p["r2"], "m_eff": p["m_eff"],
                    "e_target": params.restitution, "e_analytic": params.pair_restitution(p["m_eff"]),
                    "e_measured": float(np.mean(e)), "e_phase_min": min(e), "e_phase_max": max(e)})
    return out

