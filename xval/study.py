"""``xval study NAME``: the source's reference shear studies (docs/spec/method.md §7), end to end.

A study is an ordinary sweep (:mod:`xval.sweep`) of the study's scenes, then the
comparison (``compare.judge``) where an MD engine ran beside NSCD, then a report
section with the figures and findings of that study (``compare.study_report``).
App layer, like :mod:`xval.sweep` and :mod:`xval.bench`: :func:`run_study` runs
the sweeps and takes the report writer as an argument (:func:`cmd_study`, the
``xval study`` command, hands it ``compare.study_report.write_study_report``).

Sweep files: ``inputs/studies/<name>_<scale>.toml``, ordinary sweep files.

Cost: one figure per study and scale, measured once and stored in
``inputs/studies/costs.json`` (:data:`COSTS`; written by
``inputs/studies/record_costs.py`` from a study's ``study.json``): core time (the
sum of the runs' wall times, each run on one core), wall time, ``--workers``, the
load and the date, and per engine the rates (start, compression per disk, shear
per disk per second of shear) fitted to that record. ``xval study --list``,
``xval study NAME --dry-run`` (the runs priced at those rates: on the measured
sweep they add up to the measured core time), ``study.json`` (``cost_note``) and
docs/results/studies.md all read it (:func:`cost_text`, :func:`dry_run_text`,
:func:`cost_table_md`); a test checks that they agree.
Scales: ``classroom`` (each study in <= 5 min on 2 cores, at least one finding with an
honest error; :attr:`Study.cannot` says which findings it cannot give), ``reduced``
(each study within about an hour on 2 cores: fewer disks,
shorter strains, fewer points; :data:`STUDIES` says what that costs in
precision), ``full`` (the source's sizes: a cluster's job, ``xval sweep FILE
--dask ...``), and ``tiny`` (for the tests only: minutes of core time, numbers
without meaning).

The thickness study readjusts the wall speed to the gap after the transient
(docs/spec/method.md §7). The engines set the wall speed once, from the gap h0 at the end
of compression, so this is done at the sweep level: a **pilot** sweep (NSCD, the
study's points sheared for :attr:`Study.pilot_strain`) measures the gap h1 after
the transient (mean over the second half of the pilot's shear stage); the
production sweep then shears each point at ``gamma_e h1 / h0`` (a
``loading.shear_rate`` axis zipped with the thickness axis), so that once the
gap has dilated to h1 the imposed rate 2 v / h equals the target gamma_e. The
same correction is applied to every engine (the runs stay on identical samples,
hence paired); the study record keeps h0, h1, the factor and the achieved
2 v / <h> of every run. What an engine would need for the source's protocol
(one run, no pilot) is :data:`ENGINE_READJUST`.

Layout of DIR::

    DIR/study.json          the study record, written last (atomic): a DIR without it is incomplete
    DIR/study.html          the study's report section (self-contained page), figures/*.png
    DIR/runs/               the study's sweep directory (sweep.json, <engine>/<point>/seed<k>/)
    DIR/compare/            the comparison report (report.html, report.json) where MD ran
    DIR/pilot/              thickness only: the pilot sweep
    DIR/study_sweep.toml    thickness only: the production sweep file (readjusted shear rates)
    DIR/.study              name and scale of the study that owns DIR

Rerunning the same command continues: complete runs are skipped, interrupted ones
resume (the sweep's rules), and the report is rebuilt.
"""
from __future__ import annotations

import json
import math
import os
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from .engines import NAMES

from .engine_api import atomic_write_text, json_text
from .runner import EXIT_OK, BadInput
from .scene import SceneError, _toml_value, read_toml_file

__all__ = ["Study", "StudyError", "STUDIES", "SCALES", "STUDY_DIR", "sweep_file", "list_text",
           "run_study", "ENGINE_READJUST", "readjusted_sweep_text", "COSTS", "load_costs", "study_cost",
           "cost_text", "cost_entry", "cost_table_md", "dry_run_text", "fit_rates"]

#: where the studies' sweep files are
STUDY_DIR = Path(__file__).resolve().parents[1] / "inputs" / "studies"
#: the scales of ``--scale`` (tiny: for the tests only)
SCALES = ("reduced", "full", "classroom", "tiny")
STUDY_MARK = ".study"
RECORD = "study.json"

#: what an engine must do so that the thickness study needs no pilot (docs/spec/method.md §7)
ENGINE_READJUST = (
    "a scene key run.readjust_strain (a strain gamma_r > 0, default off), honoured identically by "
    "every engine: shear at v = scene.wall_speed(h0) until the cumulated strain reaches gamma_r; "
    "then set v <- gamma_e <h> / 2 (bottom 'counter'; gamma_e <h> for 'fixed'), <h> the mean gap "
    "over the shear stage's strain [gamma_r / 2, gamma_r] (its time series), the bottom wall "
    "following (-v) when counter-moving; keep that v to the end, the strain accumulating with it "
    "(scene.strain_increment); write the readjusted v as summary.json's wall_speed and the "
    "first one as wall_speed_initial, with readjust_strain and the <h> used; resume from a "
    "checkpoint after gamma_r with the readjusted v")


class StudyError(SceneError):
    """Bad study input: one line naming the argument and the reason (exit 2)."""


@dataclass(frozen=True)
class Study:
    """One study of docs/spec/method.md §7: what it varies, where its sweeps are, what each scale costs.

    Attributes:
        name (str): the study's name (``xval study NAME``).
        title (str): one line.
        scene (str): the scene file of ``inputs/`` it is built on.
        varies (str): the axes, in words.
        engines (dict[str, str]): per scale, which engines run and why.
        precision (dict[str, str]): per scale, what the scale costs in precision.
        pilot_strain (dict[str, float]): thickness only: strain of the pilot per scale.
        cannot (dict[str, str]): per scale, the findings it cannot give (classroom).
    """
    name: str
    title: str
    scene: str
    varies: str
    engines: dict[str, str]
    precision: dict[str, str]
    pilot_strain: dict[str, float] = field(default_factory=dict)
    cannot: dict[str, str] = field(default_factory=dict)

    @property
    def readjust(self) -> bool:
        """Whether the study readjusts the wall speed after the transient (pilot sweep)."""
        return bool(self.pilot_strain)


_MD_COST = ("LAMMPS costs per unit strain about 5x NSCD at Sigma = 1e4 Pa and 10-15x at 6e4 Pa "
            "(kappa = 1e4: dt = 0.02 t_c, t_c ~ 1/sqrt(kappa Sigma); a compression of a few hundred "
            "disks alone takes 1-3 min)")
_TINY = "tests only: 2-4 points of 40-110 disks over 0.3-0.5 strain; the numbers carry no physics"
#: why no study runs LIGGGHTS (said in every study record and page)
LIGGGHTS_WHY = ("LIGGGHTS in no study: it has no disc inertia (spheres, 2/5 m r^2: on the default scene "
                "LAMMPS with sphere inertia moved mu by -0.012 +- 0.005 and gammadot* by -10 %), so its "
                "points would differ from NSCD's disks by that model difference, not by the method; LAMMPS "
                "(disc inertia) is the MD reference, and LIGGGHTS is checked against it on the same scene "
                "(tests/integration/test_liggghts_control.py)")

STUDIES: dict[str, Study] = {s.name: s for s in (
    Study("thin_films", "thin films: mu, phi, z against h/d for two roughnesses (R = 2/3, 1/3)",
          "thin_films.toml",
          "walls.roughness_ratio (2/3, 1/3) x the film thickness h (particles.n with the loose box; "
          "full: N = 1000, L from N and h)",
          {"reduced": "NSCD only: at gamma_e = 0.5 1/s one unit of strain is 2 s of shear; "
                      + _MD_COST + ", over 8 points far beyond an hour",
           "full": "NSCD and LAMMPS at every point", "tiny": "NSCD only"},
          {"reduced": "L = 30 d instead of 62-218 d (fewer force columns side by side: larger "
                      "fluctuations, stronger finite-L effects); strain 10 with statistics over the last 6 "
                      "instead of 60 / 25: at I_e ~ 2e-3 the flow is intermittent, correlated over about "
                      "one strain, so errors are about 2x the source's and phi is often too short for an "
                      "honest error; h/d = 4, 6, 8, 12 instead of 4 ... 14",
           "full": "the source's sizes (N = 1000, strain 60, statistics over 25)", "tiny": _TINY}),
    Study("tiny_periodic", "the 40-disk periodic cell: blocking events and their period against 1/gamma_e",
          "tiny_periodic.toml", "loading.shear_rate (reduced 0.5, 1, 2, 4 1/s)",
          {"reduced": "NSCD only: 112 s of shear in all; LAMMPS (dt ~ 1.1e-6 s at Sigma = 3.5e4 Pa, "
                      "kappa = 1e4) would need ~1e8 steps", "full": "NSCD and LAMMPS", "tiny": "NSCD only"},
          {"reduced": "strain 30 (statistics over 25) instead of 60: about half as many blocking events "
                      "per rate, so the period's error is about 1.4x larger; four rates instead of five",
           "full": "the source's cell and strain", "tiny": _TINY}),
    Study("roughness_transition", "the start of shear from rest: velocity profiles and gammadot*/gamma_e "
          "against the wall roughness", "roughness_transition.toml",
          "walls.roughness_ratio R = 0.25 ... 0.65 at k = 1.7",
          {"reduced": "NSCD and LAMMPS: strain 1.5 at gamma_e = 3 1/s is 0.5 s of shear, affordable in "
                      "MD (about 10 min per LAMMPS run at 500 disks)",
           "full": "NSCD and LAMMPS", "tiny": "NSCD and LAMMPS (exercises the comparison)"},
          {"reduced": "N = 500 in L = 22 d (h ~ 20 d) instead of 6000 in 110 d (h ~ 50 d): the wall "
                      "layers are a larger share of the gap, the central half-gap for gammadot* is 10 d "
                      "wide instead of 25 d; frames every 0.006 strain instead of every 10 steps"
                      "; the compression approach speed is capped at 1 m/s instead of the scene's 0.2 m/s (the same sample in both engines, but not the scene file's: an MD compression from the loose box is otherwise most of the cost)",
           "full": "the source's sizes", "tiny": _TINY}),
    Study("roughness_sweep", "steady shear against roughness: velocity profiles, gammadot*/gamma_e against R "
          "and delta_w for two spacings k, z profiles, xi, wall-contact orientations",
          "roughness_sweep.toml", "walls.roughness_ratio R = 0.25 ... 0.65 x walls.spacing_factor k = 1.7, 1.85",
          {"reduced": "NSCD only: 10 points x strain 8 at Sigma = 6e4 Pa; " + _MD_COST
                      + " (MD meets these walls in roughness_transition)",
           "full": "NSCD and LAMMPS", "tiny": "NSCD only"},
          {"reduced": "N = 500 (h ~ 20 d) instead of 6000 (h ~ 50 d): xi of a few d is resolved over "
                      "fewer layers and the two wall zones overlap more; strain 8 with profiles from 2 "
                      "instead of 33 / 30",
           "full": "the source's sizes", "tiny": _TINY}),
    Study("shear_rate_sweep", "the shear-rate sweep at Sigma = 6e4 Pa: mu(I*), phi(I*), z(I*), xi against I*, "
          "local viscosity against z", "shear_rate_sweep.toml",
          "loading.inertial_number I_e = 0.002 ... 0.02 (gamma_e = 0.6 ... 6 1/s)",
          {"reduced": "NSCD only: the slowest point (I_e = 0.002) is 10 s of shear, ~1e7 LAMMPS steps",
           "full": "NSCD and LAMMPS", "tiny": "NSCD only"},
          {"reduced": "N = 500 instead of 6000; strain 6 (statistics over 4.5) instead of 10; at "
                      "I_e = 0.002 the flow is intermittent and its errors are the largest",
           "full": "the source's sizes", "tiny": _TINY}),
    Study("pressure_sweep", "the pressure sweep at gamma_e = 3 1/s: mu(I*), phi(I*), z(I*), xi against I*",
          "pressure_sweep.toml", "loading.pressure Sigma = 3.5e3 ... 9e4 Pa (I_e ~ 0.008 ... 0.04)",
          {"reduced": "NSCD and LAMMPS: 3.3 s of shear per point, 1-5M LAMMPS steps of 400 disks",
           "full": "NSCD and LAMMPS", "tiny": "NSCD and LAMMPS (exercises the comparison)"},
          {"reduced": "N = 400 (h ~ 17 d) instead of 6000; strain 10 (statistics over 8.5; at strain 5, "
                      "measured, I*, phi and gammadot* were too short for an honest error at every point, so "
                      "no curve could be fitted); four pressures instead of six"
                      "; the compression approach speed is capped at 1 m/s instead of the scene's 0.2 m/s (the same sample in both engines, but not the scene file's: an MD compression from the loose box is otherwise most of the cost)",
           "full": "the source's sizes", "tiny": _TINY}),
    Study("thickness", "gammadot*/gamma_e against the gap h at fixed I_e = 0.01, the wall speed readjusted "
          "to the gap after the transient", "thickness.toml",
          "the thickness h (particles.n with the loose box) at L fixed; plus the readjusted "
          "loading.shear_rate from the pilot sweep",
          {"reduced": "NSCD and LAMMPS (the pilot in NSCD only; its correction applied to both)",
           "full": "NSCD and LAMMPS", "tiny": "NSCD only"},
          {"reduced": "L = 10 d instead of 40 d, h/d = 12, 24, 48 instead of 50 ... 150: the narrow cell "
                      "correlates the flow across x; strain 5 (statistics over 3.5) instead of 10"
                      "; the compression approach speed is capped at 1 m/s instead of the scene's 0.2 m/s (the same sample in both engines, but not the scene file's: an MD compression from the loose box is otherwise most of the cost)",
           "full": "the source's sizes (up to ~7000 disks)", "tiny": _TINY},
          pilot_strain={"tiny": 0.15, "classroom": 0.5, "reduced": 1.0, "full": 2.0}),
)}

#: the classroom scale (<= 5 min on 2 cores, NSCD only): what it runs, what that costs in precision,
#: and which findings it cannot give (study.json's ``cannot``, the page and --list say it)
CLASSROOM: dict[str, tuple[str, str, str]] = {
    "thin_films": ("NSCD only", "R = 2/3 only, h/d = 4, 8, 12 at L = 20 d, strain 6 (statistics from 2)",
                   "the rise and plateau of mu(h) (3 films: the hinge needs 4 with errors), the R = 1/3 walls, "
                   "MD; phi often without an honest error"),
    "tiny_periodic": ("NSCD only", "gamma_e = 2 and 4 1/s, strain 20 (statistics from 4)",
                      "the law T = a + b / gamma_e with a chi2 (2 rates: no degree of freedom left), MD"),
    "roughness_transition": ("NSCD only", "N = 200 in L = 15 d (h ~ 12 d), R = 0.25, 0.45, 0.65, strain 1.5",
                             "gammadot*/gamma_e with an honest error (1.5 strain from rest), the critical "
                             "roughness, the NSCD-LAMMPS comparison"),
    "roughness_sweep": ("NSCD only", "N = 200 in L = 15 d (h ~ 12 d), k = 1.7 only, R = 0.25, 0.45, 0.65, "
                        "strain 6 (statistics from 2)",
                        "the critical roughness (3 points: the hinge needs 4 with errors), the collapse on "
                        "delta_w (one spacing k), MD"),
    "shear_rate_sweep": ("NSCD only", "N = 300 in L = 15 d (h ~ 17 d), I_e = 0.005 ... 0.02 (not the "
                         "intermittent 0.002), strain 6 (statistics from 1.5)",
                         "the intermittent regime at I_e = 0.002, MD; phi(I*) often without honest errors"),
    "pressure_sweep": ("NSCD only", "N = 300 in L = 15 d, Sigma = 1e4, 3e4, 9e4 Pa, strain 6 (statistics "
                       "from 1.5)", "the NSCD-LAMMPS comparison (LAMMPS costs 10-15x NSCD here), "
                       "phi(I*) often without honest errors"),
    "thickness": ("NSCD only (the pilot too)", "h/d = 12 and 24 at L = 10 d, strain 5 (statistics from 1.5)",
                  "the r_inf + s d/h fit (2 gaps: no degree of freedom), the NSCD-LAMMPS comparison; "
                  "gammadot*/gamma_e often without an honest error"),
}
for _n, (_e, _p, _c) in CLASSROOM.items():
    STUDIES[_n].engines["classroom"] = _e + " (the classroom scale: <= 5 min on 2 cores)"
    STUDIES[_n].precision["classroom"] = _p
    STUDIES[_n].cannot["classroom"] = _c


def sweep_file(name: str, scale: str) -> Path:
    """The sweep file of a study at a scale."""
    return STUDY_DIR / f"{name}_{scale}.toml"


def check_args(name: str | None, scale: str) -> Study:
    """The study, after checking NAME and --scale (StudyError: one line, exit 2)."""
    if not name:
        raise StudyError("study: give a study NAME (xval study --list shows them)")
    if name not in STUDIES:
        raise StudyError(f"study: unknown study {name!r} (known: {', '.join(STUDIES)})")
    if scale not in SCALES:
        raise StudyError(f"--scale: unknown scale {scale!r} (known: classroom, reduced, full; tiny for tests)")
    if not sweep_file(name, scale).exists():
        raise StudyError(f"study {name}: no sweep file {sweep_file(name, scale)}")
    return STUDIES[name]


def list_text() -> str:
    """``xval study --list``: every study, what it varies, its engines and cost at each scale."""
    lines = []
    for s in STUDIES.values():
        lines.append(f"{s.name}: {s.title}")
        lines.append(f"    varies: {s.varies}")
        for sc in LIST_SCALES:
            if sc in s.engines:
                lines.append(f"    {sc}: {s.engines[sc]}; {cost_text(s.name, sc)}"
                             + (f"; cannot give: {s.cannot[sc]}" if sc in s.cannot else ""))
        lines.append(f"    sweep files: {STUDY_DIR.relative_to(STUDY_DIR.parents[1])}/{s.name}_"
                     "{" + ",".join(sc for sc in SCALES if sweep_file(s.name, sc).exists()) + "}.toml")
    return "\n".join(lines)


# --------------------------------------------------------------------------
# the cost record: measured once per study and scale (inputs/studies/costs.json)
# --------------------------------------------------------------------------

#: the scales ``--list`` shows (tiny is for the tests)
LIST_SCALES = ("classroom", "reduced", "full")
#: the cost record (one entry per study and scale; inputs/studies/record_costs.py writes it)
COSTS = STUDY_DIR / "costs.json"
_ENGINE_NAME = {e: e.upper() for e in NAMES}  # NSCD, LAMMPS, LIGGGHTS


def load_costs(path: Path | None = None) -> dict:
    """The cost record: ``{study: {scale: entry}}`` (empty when the file is absent)."""
    p = Path(path) if path is not None else COSTS
    if not p.exists():
        return {}
    return {k: v for k, v in json.loads(p.read_text()).items() if not k.startswith("_")}


def study_cost(name: str, scale: str, costs: dict | None = None) -> dict | None:
    """The measured cost entry of a study at a scale, or None (not measured)."""
    return ((load_costs() if costs is None else costs).get(name) or {}).get(scale)


def core_min(entry: dict) -> float:
    """The entry's core time in minutes, rounded as every place quotes it (0.1 min)."""
    return round(entry["core_s"] / 60.0, 1)


def cost_text(name: str, scale: str, costs: dict | None = None) -> str:
    """The one cost sentence of a study at a scale (``--list``, ``--dry-run``, study.json)."""
    c = study_cost(name, scale, costs)
    if c is None:
        return (f"cost not measured at this scale (xval study {name} --scale {scale} --dry-run estimates it "
                "at the rates measured at another scale of the study)")
    eng = ", ".join(f"{_ENGINE_NAME.get(e, e)} {v['runs']} runs {v['core_s'] / 60:.1f}"
                    for e, v in c["engines"].items())
    pilot = f", pilot {c['pilot_s'] / 60:.1f}" if c.get("pilot_s") else ""
    return (f"measured {c['date']}: {core_min(c):.1f} core-min ({eng}{pilot}), wall {c['wall_s'] / 60:.1f} "
            f"min with --workers {c['workers']} at load {c['load']}")


def fit_rates(plan, engines: dict[str, dict]) -> dict[str, dict[str, float]]:
    """Per-engine cost rates that reproduce a measured study on its plan.

    The rates of :mod:`xval.sweep.cost` (start [s], compression [s per disk], shear
    [s per disk per second of shear]) solved from the engine's measured totals: the
    compression total over the disks of the runs that compress (one per compression
    group), the shear total over sum n T, and the rest (core - shear - compression)
    over the runs. Priced at these rates the plan costs the measured core time.

    Args:
        plan: the study's sweep plan (:func:`xval.sweep.load_sweep`).
        engines: per engine ``runs, core_s, shear_s, compression_s`` (measured).
    """
    from .compression_store import compression_group
    out = {}
    for e, m in engines.items():
        runs = [r for r in plan.runs if r.engine == e]
        seen, n_comp, nt = set(), 0.0, 0.0
        for r in runs:
            g = compression_group(r.scene, r.engine, r.cores if r.engine != "nscd" else 1)
            if g not in seen:
                n_comp += r.scene.particles.n
            seen.add(g)
            nt += r.scene.particles.n * r.scene.run.strain / r.scene.shear_rate
        if not runs or n_comp == 0 or nt == 0:
            continue
        rest = max(0.0, m["core_s"] - m["shear_s"] - m["compression_s"])
        out[e] = {"start_s": rest / max(1, m["runs"]), "compression_s_per_disk": m["compression_s"] / n_comp,
                  "shear_s_per_disk_per_s": m["shear_s"] / nt}
    return out


def _plans(study: Study, scale: str, tmp: Path):
    """The plans a study runs at a scale: [(label, plan)], the thickness pilot first."""
    from . import sweep as sw
    src = sweep_file(study.name, scale)
    plans = []
    if study.readjust:
        pf = tmp / "pilot_sweep.toml"
        pf.write_text(pilot_sweep_text(src, study.pilot_strain[scale]))
        plans.append(("pilot", sw.load_sweep(pf, [])))
    plans.append(("runs", sw.load_sweep(src, [])))
    return plans


def dry_run_text(name: str | None, scale: str, workers: int | None = None) -> str:
    """``xval study NAME --dry-run``: the study's runs priced at its measured rates; runs nothing.

    The rates are the cost record's (:data:`COSTS`) for this study and scale; where the
    scale was not measured, another measured scale's of the same study, else the sweep's
    default rates (said). On the measured sweep the total is the measured core time.
    """
    import os
    import tempfile
    from .compression_store import compression_group
    from .sweep.cost import DEFAULT_RATES, estimate_split, fmt_s
    study = check_args(name, scale)
    workers = workers or len(os.sched_getaffinity(0))
    costs = load_costs()
    entry = study_cost(study.name, scale, costs)
    src_scale = scale if entry else next((sc for sc in ("reduced", "classroom", "full", "tiny")
                                          if study_cost(study.name, sc, costs)), None)
    rates = {e: dict(v) for e, v in DEFAULT_RATES.items()}
    if src_scale:
        rates.update(study_cost(study.name, src_scale, costs).get("rates", {}))
        said = (f"rates measured at scale {src_scale} ({cost_text(study.name, src_scale, costs)})"
                + ("" if src_scale == scale else "; this scale itself is not measured"))
    else:
        said = "default rates of xval.sweep.cost (this study has no measured cost)"
    with tempfile.TemporaryDirectory() as tmp:
        plans = _plans(study, scale, Path(tmp))
    w = max([3] + [len(f"{lab}/{r.id}") for lab, p in plans for r in p.runs])
    lines = [f"study {study.name}, scale {scale}: the runs priced at the {said}",
             f"{'run':{w}s} {'n':>6s} {'strain':>7s} {'comp':>7s} {'shear':>7s} {'est':>8s}"]
    total = 0.0
    part = {}
    for lab, plan in plans:
        groups: set[str] = set()
        for r in plan.runs:
            start, comp, shear = estimate_split(r, rates)
            g = compression_group(r.scene, r.engine, r.cores if r.engine != "nscd" else 1)
            if g in groups:
                comp = 0.0
            groups.add(g)
            est = start + comp + shear
            total += est * r.cores
            part[lab] = part.get(lab, 0.0) + est * r.cores
            lines.append(f"{lab + '/' + r.id:{w}s} {r.scene.particles.n:6d} {r.scene.run.strain:7.3g} "
                         f"{fmt_s(comp):>7s} {fmt_s(shear):>7s} {fmt_s(est):>8s}")
    nrun = sum(len(p.runs) for _, p in plans)
    pil = f" (the pilot {part['pilot'] / 60:.1f}, the study's runs {part['runs'] / 60:.1f})" if "pilot" in part else ""
    lines.append(f"{nrun} runs: about {total / 60:.1f} core-min{pil}, {fmt_s(total / workers)} on {workers} cores"
                 + (f"; {cost_text(study.name, scale, costs)}" if entry else ""))
    return "\n".join(lines)


def _parse_cost_findings(findings: list[str]) -> dict[str, dict]:
    """Per-engine totals from an older record's ``cost, ENGINE: R runs, X core-min in all
    (shear S, compression C).`` lines (minutes to 0.1)."""
    import re
    out = {}
    for f in findings:
        m = re.match(r"cost, (\w+): (\d+) runs, ([\d.]+) core-min in all \(shear ([\d.]+), "
                     r"compression ([\d.]+)\)", f)
        if m:
            out[m.group(1)] = {"runs": int(m.group(2)), "core_s": 60 * float(m.group(3)),
                               "shear_s": 60 * float(m.group(4)), "compression_s": 60 * float(m.group(5))}
    return out


def cost_entry(rec: dict, load: str | None = None, date: str | None = None, note: str = "") -> dict:
    """The cost record entry of one study run, from its ``study.json``.

    Args:
        rec: the study record (``study``, ``scale``, ``cost`` or the ``cost, ...`` findings,
            ``study_wall_s``, ``workers``, ``load``, ``date``).
        load: the machine's load while it ran (overrides the record's).
        date: the day it was measured (overrides the record's).
        note: what else to say (e.g. the scene it ran before a change).
    """
    import tempfile
    study = check_args(rec["study"], rec["scale"])
    cost = rec.get("cost") or {}
    engines = cost.get("engines") or _parse_cost_findings(rec.get("findings", []))
    if not engines:
        raise StudyError(f"study {study.name}: the record has no cost of its runs")
    with tempfile.TemporaryDirectory() as tmp:
        plan = _plans(study, rec["scale"], Path(tmp))[-1][1]
    core = sum(v["core_s"] for v in engines.values()) + float(cost.get("pilot_s") or 0.0)
    ld = load or rec.get("load")
    if isinstance(ld, dict):
        ld = f"{ld['start']:.1f}-{ld['end']:.1f}" if ld["start"] <= ld["end"] else f"{ld['end']:.1f}-{ld['start']:.1f}"
    e = {"date": date or rec.get("date") or "?", "core_s": round(core, 1),
         "wall_s": round(float(rec.get("study_wall_s") or rec.get("sweep_wall_s") or math.nan), 1),
         "workers": rec.get("workers"), "load": ld or "?",
         "engines": {k: {kk: (round(vv, 1) if isinstance(vv, float) else vv) for kk, vv in v.items()}
                     for k, v in sorted(engines.items())},
         "rates": {k: {kk: float(f"{vv:.4g}") for kk, vv in v.items()}
                   for k, v in fit_rates(plan, engines).items()}}
    if cost.get("pilot_s"):
        e["pilot_s"] = round(float(cost["pilot_s"]), 1)
    if note:
        e["note"] = note
    return e


def cost_table_md(costs: dict | None = None) -> str:
    """The cost table of docs/results/studies.md, from the record (a test checks the page has it)."""
    costs = load_costs() if costs is None else costs
    rows = ["| study | scale | runs, core-min per engine | core-min in all | wall time | workers, load | measured |",
            "| --- | --- | --- | --- | --- | --- | --- |"]
    for name in STUDIES:
        for sc in LIST_SCALES + ("tiny",):
            c = study_cost(name, sc, costs)
            if c is None:
                continue
            eng = "; ".join(f"{_ENGINE_NAME.get(e, e)} {v['runs']} runs {v['core_s'] / 60:.1f}"
                            for e, v in c["engines"].items())
            if c.get("pilot_s"):
                eng += f"; pilot {c['pilot_s'] / 60:.1f}"
            rows.append(f"| {name} | {sc} | {eng} | **{core_min(c):.1f}** | {c['wall_s'] / 60:.1f} min | "
                        f"{c['workers']}, {c['load']} | {c['date']} |")
    return "\n".join(rows)


# --------------------------------------------------------------------------
# sweep files written by a study (the thickness pilot and production)
# --------------------------------------------------------------------------

def _emit(doc: dict) -> str:
    """A sweep document as TOML (tables of scalars and lists, [[axis]] arrays)."""
    out = []

    def table(name, t):
        scal = {k: v for k, v in t.items() if not isinstance(v, dict)}
        subs = {k: v for k, v in t.items() if isinstance(v, dict)}
        if scal or not subs:
            out.append(f"[{name}]")
            out.extend(f"{k} = {_val(v)}" for k, v in scal.items())
            out.append("")
        for k, v in subs.items():
            table(f"{name}.{k}", v)

    for k, v in doc.items():
        if k == "axis":
            continue
        table(k, v)
    for ax in doc.get("axis", []):
        out.append("[[axis]]")
        out.extend(f"{k} = {_val(v)}" for k, v in ax.items())
        out.append("")
    return "\n".join(out)


def _val(v) -> str:
    if isinstance(v, list):
        return "[" + ", ".join(_val(x) for x in v) + "]"
    if isinstance(v, float):
        return repr(v)
    return _toml_value(v)


def _study_doc(path: Path) -> dict:
    _, doc = read_toml_file(path, "study sweep file", StudyError)
    sw = doc["sweep"]
    if isinstance(sw.get("base"), str):  # the written file lives elsewhere: absolute base path
        sw["base"] = str((path.parent / sw["base"]).resolve())
    return doc


def pilot_sweep_text(path: Path, strain: float) -> str:
    """The thickness pilot: the study's sweep in NSCD only, sheared for ``strain``."""
    doc = _study_doc(path)
    sw = doc["sweep"]
    sw["name"] = sw.get("name", path.stem) + "_pilot"
    sw["engines"] = ["nscd"]
    sets = [s for s in sw.get("set", []) if not s.split("=")[0].strip() in ("run.strain", "run.steady_from")]
    sw["set"] = sets + [f"run.strain={strain!r}", f"run.steady_from={strain / 2!r}"]
    doc.pop("engine", None)
    return "# the thickness study's pilot sweep (xval.study): the gap after the transient\n" + _emit(doc)


def readjusted_sweep_text(path: Path, rates: list[float], group: str = "h") -> str:
    """The production sweep: the study's file plus a ``loading.shear_rate`` axis zipped with ``group``.

    Args:
        path: the study's sweep file.
        rates ((P,) float): the readjusted gamma_e' = gamma_e h1 / h0 of each zip index [1/s].
        group: the zip group of the thickness axes.
    """
    doc = _study_doc(path)
    axes = doc.get("axis", [])
    n = [len(a["values"]) for a in axes if a.get("zip") == group]
    if not n or len(rates) != n[0]:
        raise StudyError(f"{path}: readjusted rates ({len(rates)}) do not match the zip group {group!r}")
    vals = []
    for r in rates:  # distinct values (a zip axis may not repeat one)
        v = float(f"{r:.6g}")
        while v in vals:
            v = float(f"{v * (1 + 1e-6):.7g}")
        vals.append(v)
    axes.append({"key": "loading.shear_rate", "values": vals, "zip": group})
    doc["axis"] = axes
    return ("# the thickness study's production sweep (xval.study): the shear rate of every point "
            "readjusted to the gap after the transient (the pilot's h1 / h0)\n" + _emit(doc))


def _pilot_gap(run_dir: Path) -> dict[str, float]:
    """h0 (end of compression) and h1 (mean gap over the second half of the pilot's shear) [m]."""
    import numpy as np
    from .trajectory import open_trajectory
    s = json.loads((run_dir / "summary.json").read_text())
    with open_trajectory(run_dir / "trajectory.h5") as t:
        ser = t.series()
    st = np.asarray(ser["stage"])
    strain = np.asarray(ser["strain"], np.float64)[st == 1]
    h = np.asarray(ser["h"], np.float64)[st == 1]
    if len(h) < 4:
        raise StudyError(f"{run_dir}: the pilot has {len(h)} shear samples; raise its strain")
    sel = strain >= 0.5 * strain[-1]
    return {"h0": float(s["h0"]), "h1": float(np.mean(h[sel])), "h1_sd": float(np.std(h[sel])),
            "wall_speed": float(s.get("wall_speed") or math.nan), "strain": float(strain[-1])}


def _readjust(study: Study, scale: str, out: Path, workers: int, quiet: bool, sw) -> tuple[Path, dict, int]:
    """Run the pilot and write the production sweep file; returns (file, record, rc)."""
    src = sweep_file(study.name, scale)
    strain = study.pilot_strain[scale]
    pf = out / "pilot_sweep.toml"
    atomic_write_text(pf, pilot_sweep_text(src, strain))
    plan = sw.load_sweep(pf, [], workers=workers)
    rc = sw.run_sweep(plan, out / "pilot", workers, quiet=quiet)
    if rc == 130:
        raise KeyboardInterrupt
    groups = [a for a in plan.axes if a.zip == "h"]
    if not groups:
        raise StudyError(f"{src}: the thickness study needs a zip group 'h'")
    npts = len(groups[0].values)
    rec: dict[str, Any] = {"pilot_strain": strain, "pilot_sweep": str(pf), "points": []}
    rates = []
    for i in range(npts):
        key = {a.key: a.values[i] for a in groups}
        runs = [r for r in plan.runs if all(r.settings.get(k) == v for k, v in key.items())]
        gaps = []
        for r in runs:
            if (out / "pilot" / r.id / "summary.json").exists():
                gaps.append(_pilot_gap(out / "pilot" / r.id))
        if not gaps:
            raise StudyError(f"study {study.name}: the pilot of point {key} failed; "
                             f"see {out / 'pilot' / 'sweep.json'}")
        g0 = runs[0].scene.shear_rate
        factor = sum(g["h1"] / g["h0"] for g in gaps) / len(gaps)
        rates.append(g0 * factor)
        rec["points"].append({"settings": key, "gamma_e": g0, "factor": factor,
                              "gamma_e_readjusted": g0 * factor, "pilot_runs": gaps})
    text = readjusted_sweep_text(src, rates)
    prod = out / "study_sweep.toml"
    atomic_write_text(prod, text)
    return prod, rec, rc


# --------------------------------------------------------------------------
# the study
# --------------------------------------------------------------------------

def _read_json(p: Path) -> dict:
    try:
        return json.loads(Path(p).read_text())
    except (OSError, ValueError):
        return {}


def _prepare(out: Path, study: Study, scale: str, force: bool) -> None:
    if out.exists() and not out.is_dir():
        raise StudyError(f"--out {out}: exists and is not a directory")
    mark = out / STUDY_MARK
    if out.exists() and any(out.iterdir()):
        if not mark.exists():
            raise StudyError(f"--out {out}: exists and is not a study directory; use another --out")
        try:
            got = json.loads(mark.read_text())
        except (OSError, ValueError):
            got = {}
        if got != {"name": study.name, "scale": scale}:
            if not force:
                raise StudyError(f"--out {out}: holds study {got.get('name')} at scale {got.get('scale')}; "
                                 "use another --out, or --force to start over")
    if force and out.exists():
        shutil.rmtree(out)


def run_study(name: str | None, out: str | Path, scale: str = "reduced", workers: int | None = None,
              quiet: bool = False, force: bool = False,
              report: Callable[..., dict] | None = None, command: str = "") -> int:
    """Run one study into ``out``: sweep(s), comparison, report section, ``study.json`` last.

    Args:
        name: a key of :data:`STUDIES`.
        out: the study directory (rerun to continue it).
        scale: "reduced", "full" or "tiny" (tests).
        workers: cores of the local pool [-] (None: all).
        quiet: no progress output.
        force: start the directory over.
        report: ``report(info, runs_dir, out) -> dict``, e.g.
            ``compare.study_report.write_study_report`` (None: no report).
        command: the command line, for the record.

    Returns:
        int: 0 every run done and the report written; 1 some run failed (the report uses
        the rest); 130 interrupted.

    Raises:
        StudyError: bad NAME, scale or DIR (exit 2; nothing written).
    """
    import os
    from . import sweep as sw
    study = check_args(name, scale)
    out = Path(out)
    if workers is not None and workers < 1:
        raise StudyError("--workers: must be >= 1")
    workers = workers or len(os.sched_getaffinity(0))
    src = sweep_file(study.name, scale)
    plan = sw.load_sweep(src, [], workers=workers)  # the whole study is validated first
    _prepare(out, study, scale, force)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / STUDY_MARK, json.dumps({"name": study.name, "scale": scale}))
    (out / RECORD).unlink(missing_ok=True)  # never a stale record beside a new run
    t0 = time.perf_counter()
    load0 = os.getloadavg()[0]
    date = time.strftime("%Y-%m-%d", time.gmtime())
    pilot = None
    rc_pilot = 0
    if study.readjust:
        prod, pilot, rc_pilot = _readjust(study, scale, out, workers, quiet, sw)
        plan = sw.load_sweep(prod, [], workers=workers)
    rc = sw.run_sweep(plan, out / "runs", workers, quiet=quiet)
    if rc == 130:
        raise KeyboardInterrupt
    wall = time.perf_counter() - t0
    info = {"study": study.name, "title": study.title, "scale": scale, "scene": study.scene,
            "varies": study.varies, "engines": plan.engines,
            "engines_why": study.engines[scale] + "; " + LIGGGHTS_WHY,
            "precision": study.precision[scale], "cost_note": cost_text(study.name, scale),
            "cannot": study.cannot.get(scale, ""),
            "sweep_file": str(src), "sweep_rc": rc, "pilot_rc": rc_pilot, "readjust": pilot,
            "engine_readjust_needed": ENGINE_READJUST if study.readjust else None,
            "workers": workers, "sweep_wall_s": wall, "command": command, "date": date,
            "load": {"start": load0, "end": os.getloadavg()[0]}}
    if report is None:
        rec = info
    else:
        rec = report(info, out / "runs", out)
    rec = {**info, **rec, "study_wall_s": time.perf_counter() - t0}
    if pilot is not None and isinstance(rec.get("cost"), dict):  # the pilot's runs (one core each)
        idx = _read_json(out / "pilot" / "sweep.json")
        rec["cost"]["pilot_s"] = sum(float(r.get("wall_s") or 0.0) for r in idx.get("runs", []))
    atomic_write_text(out / RECORD, json_text(rec))
    if not quiet:
        for line in rec.get("findings", []):
            print(f"  {line}")
        if rec.get("page"):
            print(f"study {study.name} ({scale}): {rec['page']}")
    bad = rc != 0 or rc_pilot != 0
    if bad:
        print(f"xval study {study.name}: some runs failed (see {out / 'runs' / 'sweep.json'}); "
              "the report uses the others", file=sys.stderr)
    return 1 if bad else 0


def cmd_study(args) -> int:
    """``xval study``: one study of docs/spec/method.md §7, its report by compare.study_report."""
    import shlex
    from compare.study_report import write_study_report
    if args.list:
        print(list_text())
        return EXIT_OK
    if getattr(args, "dry_run", False):
        print(dry_run_text(args.name, args.scale, args.workers))
        return EXIT_OK
    if not args.out:
        check_args(args.name, args.scale)  # a bad NAME or scale is named first
        raise BadInput("study: --out DIR is required")
    cmd = shlex.join(["xval", "study", args.name or "", "--out", args.out, "--scale", args.scale])
    # bad input is a SceneError (exit 2), nothing written
    return run_study(args.name, args.out, args.scale, args.workers, args.quiet, args.force,
                     report=write_study_report, command=cmd)


if __name__ == "__main__":  # python -m xval.study: rewrite docs/results/study-*.md from the records
    from compare.study_report import write_results_pages
    for _p in write_results_pages(Path(__file__).resolve().parents[1], STUDIES, cost_text):
        print(f"wrote {_p}")
