"""The verdict of a comparison: runs -> pairs on one sample -> equivalence per quantity.

``xval compare`` hands this module run directories, sweep directories or a
stored reference; it returns a plain dict (``report.json``) with the verdict
table first. Pure Python on summaries: it reads ``summary.json`` files (and
``sweep.json`` indexes), never an engine.

* **Runs** (:func:`load_runs`): a run directory (has ``summary.json``), a sweep
  directory (has ``sweep.json``: its completed runs), or a stored reference
  (``reference.json``: summaries kept in the repository, for regression
  against MD without rerunning MD).
* **Pairs** (:func:`pair_runs`): runs on the identical sample (equal
  ``sample_hash``) and different engines: NSCD against each MD engine, and
  MD against MD. A run without a partner on its sample is refused (one line,
  exit 2) unless the pairs are named explicitly (a ``--pairs`` file, to study
  an effect on purpose, e.g. two frictions).
* **Points**: pairs are grouped by ``physics_hash`` (the sample without its
  seed): replicas of one physical system at one state point. Within a point
  the method test uses the paired differences over the samples, with each
  pair's error from the two runs' own standard errors (quenched disorder of
  the packing cancels in a paired difference); the material test, reported
  beside it when each engine has >= 2 replicas, compares the replica means
  with their scatter across samples.
* **Verdict** per quantity and point: :func:`compare.verdict.equivalence`
  with the tolerance's margin; across points, intersection-union.
"""
from __future__ import annotations

import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from .likeness import ALIKE, kind_of, unlike
from .next_step import annotate as next_steps
from .verdict import (FAIL, INCONCLUSIVE, PASS, Estimate, Tolerance, Verdict, combine,
                      equivalence, estimate_from_summary, relative_equivalence, welch_df)

__all__ = ["CompareInputError", "Run", "Pair", "load_runs", "pair_runs", "judge", "QUANTITIES"]

#: scalars judged by default (summary keys; gamma_dot_star_ratio is derived when absent)
SCALARS = ("mu", "mu_wall", "phi", "z", "z_raw", "z_window", "z_window_raw", "I_center",
           "gamma_dot_star_ratio", "xi_v")
#: the velocity profiles' L2 distance (a property of a pair, not of a run: compare.profiles)
L2_KEY = "v_x_profile_L2"
#: constitutive-curve rows: (quantity, observable, parameter index or None for matched I*, sign)
CURVE_ROWS = (("curve_mu_0", "mu", 0, 1.0), ("curve_mu_b", "mu", 1, 1.0),
              ("curve_mu_at_I", "mu", None, 1.0), ("curve_phi_0", "phi", 0, 1.0),
              ("curve_phi_a", "phi", 1, -1.0), ("curve_phi_at_I", "phi", None, 1.0))
CURVE_KEYS = tuple(r[0] for r in CURVE_ROWS)
#: every judged quantity, in table order
QUANTITIES = SCALARS + (L2_KEY,) + CURVE_KEYS

#: fewest paired samples whose scatter may stand in for runs too short for their own errors
MIN_SCATTER_SAMPLES = 3

#: engine order for "a" (tested) vs "b" (reference) in a pair
from xval.engines import ORDER as _ORDER  # noqa: E402


class CompareInputError(ValueError):
    """Input that cannot be compared: one line, exit 2."""


@dataclass
class Run:
    """One completed run as the comparison sees it.

    Attributes:
        label (str): a short unique name (path relative to its source, or the
            reference's label).
        path (str): where it came from.
        summary (dict): its summary.json.
        scene (dict): its scene as a dict of sections ({} when unknown).
    """
    label: str
    path: str
    summary: dict[str, Any]
    scene: dict[str, Any] = field(default_factory=dict)
    from_reference: bool = False

    @property
    def engine(self) -> str:
        return str(self.summary.get("engine", "?"))

    @property
    def sample_hash(self) -> str:
        return str(self.summary.get("sample_hash", ""))

    @property
    def physics_hash(self) -> str:
        return str(self.summary.get("physics_hash", ""))

    @property
    def kappa(self) -> float:
        """MD stiffness kappa = k_n / Sigma of the run (NaN for NSCD or when unknown)."""
        if self.engine == "nscd":
            return math.nan
        k = (self.summary.get("engine_physics") or {}).get("kappa")
        if k is None:
            k = (self.scene.get("md") or {}).get("stiffness")
        if k is None:
            k = (self.summary.get("solver") or {}).get("kappa")
        return math.nan if k is None else float(k)

    @property
    def dt(self) -> float:
        """NSCD time step [s] (NaN for MD or when unknown)."""
        if self.engine != "nscd":
            return math.nan
        v = (self.summary.get("engine_physics") or {}).get("dt")
        if v is None:
            v = (self.scene.get("nscd") or {}).get("dt")
        if v is None:
            v = (self.summary.get("solver") or {}).get("dt")
        return math.nan if v is None else float(v)

    def estimate(self, key: str) -> Estimate:
        s = self.summary
        if key == "gamma_dot_star_ratio" and s.get(key) is None:
            g, gm = s.get("gamma_dot_star_sinh"), s.get("gamma_dot_measured") or s.get("gamma_dot_nominal")
            ge = s.get("gamma_dot_star_sinh_err")
            if g is None or not gm:
                return Estimate(math.nan, math.nan, math.nan)
            n = s.get("gamma_dot_star_sinh_neff")
            return Estimate(g / gm, math.nan if ge is None else ge / gm,
                            math.nan if n is None else float(n))
        return estimate_from_summary(s, key)


@dataclass(frozen=True)
class Pair:
    """Two runs to compare: a (tested, e.g. NSCD) against b (reference, e.g. MD)."""
    a: Run
    b: Run
    explicit: bool = False

    @property
    def point(self) -> str:
        """Physics and both engines' settings: replicas of one comparison share it."""
        ph = self.a.physics_hash if self.a.physics_hash == self.b.physics_hash else \
            f"{self.a.physics_hash}|{self.b.physics_hash}"
        return f"{ph}/{self.a.summary.get('engine_hash', '')}/{self.b.summary.get('engine_hash', '')}"

    @property
    def engines(self) -> str:
        return f"{self.a.engine} vs {self.b.engine}"


def _read_json(p: Path) -> dict:
    try:
        return json.loads(p.read_text())
    except json.JSONDecodeError as e:
        raise CompareInputError(f"{p}: not valid JSON ({e.msg} at line {e.lineno})") from None


def _scene_of(d: Path) -> dict:
    p = d / "scene.toml"
    if p.exists():
        try:
            return tomllib.loads(p.read_text())
        except tomllib.TOMLDecodeError:
            return {}
    return {}


def _verified(d: Path, unverified: list) -> None:
    """The run's trajectory checksums (:func:`xval.trajectory.verify_trajectory`, issue 26): a
    run whose trajectory changed since it completed is refused, never judged; one written before
    the checksums is noted in ``unverified``."""
    from xval.trajectory import TrajectoryError, verify_trajectory
    path = Path(d) / "trajectory.h5"
    if not path.exists():
        return
    try:
        if verify_trajectory(path, "rerun it (xval run --force, or the sweep again)") == "unverified":
            unverified.append(d)
    except TrajectoryError as e:
        raise CompareInputError(f"{d}: the run is complete but {e}") from None


def load_runs(paths: Iterable[str | Path]) -> list[Run]:
    """Every completed run under the given paths (module docstring).

    Raises:
        CompareInputError: a path that is none of the three kinds, or holds no
            completed run.
    """
    runs: list[Run] = []
    unverified: list[Path] = []
    for p in map(Path, paths):
        if p.is_file() and p.name == "reference.json":
            p = p.parent
        if not p.exists():
            raise CompareInputError(f"{p}: no such file or directory")
        if (p / "summary.json").exists():
            _verified(p, unverified)
            runs.append(Run(p.name, str(p), _read_json(p / "summary.json"), _scene_of(p)))
        elif (p / "sweep.json").exists():
            idx = _read_json(p / "sweep.json")
            found = 0
            for r in idx.get("runs", []):
                sp = r.get("summary")
                if r.get("status") != "done" or not sp:
                    continue
                sp = p / sp if not Path(sp).is_absolute() else Path(sp)
                if sp.exists():
                    _verified(sp.parent, unverified)
                    runs.append(Run(f"{p.name}/{sp.parent.relative_to(p)}", str(sp.parent),
                                    _read_json(sp), _scene_of(sp.parent)))
                    found += 1
            if not found:
                raise CompareInputError(f"{p}: the sweep has no completed run yet")
        elif (p / "reference.json").exists():
            ref = _read_json(p / "reference.json")
            for r in ref.get("runs", []):
                runs.append(Run(f"{p.name}:{r['label']}", f"{p}/reference.json#{r['label']}",
                                r["summary"], r.get("scene", {}), from_reference=True))
            if not ref.get("runs"):
                raise CompareInputError(f"{p}/reference.json: holds no run")
        else:
            raise CompareInputError(f"{p}: not a run directory (no summary.json), a sweep "
                                    "(no sweep.json) or a stored reference (no reference.json)")
    if unverified:
        import sys
        print(f"compare: {len(unverified)} run(s) written before trajectory checksums (e.g. "
              f"{unverified[0]}): unverified", file=sys.stderr)
    labels = [r.label for r in runs]
    if len(set(labels)) != len(labels):  # two sources with the same names: qualify by path
        for r in runs:
            r.label = r.path
    return runs


def _ordered(x: Run, y: Run) -> tuple[Run, Run]:
    return (x, y) if _ORDER.get(x.engine, 9) <= _ORDER.get(y.engine, 9) else (y, x)


def pair_runs(runs: list[Run], pairs: list[tuple[str, str]] | None = None,
              strict: bool = True) -> list[Pair]:
    """Pairs on the identical sample, or the explicitly named ones.

    Args:
        runs: from :func:`load_runs`.
        pairs: explicit (label_a, label_b) pairs (a ``--pairs`` file); then
            nothing is paired automatically.
        strict (bool): refuse a run without a partner; False leaves it out
            (the demo, where an engine may have failed at one point).

    Raises:
        CompareInputError: fewer than two runs; a run with no partner on its
            sample; an unknown label in ``pairs``.
    """
    if len(runs) < 2:
        raise CompareInputError(f"compare: need at least two runs, got {len(runs)}")
    if pairs:
        by = {r.label: r for r in runs}
        out = []
        for la, lb in pairs:
            for lab in (la, lb):
                if lab not in by:
                    raise CompareInputError(f"--pairs: unknown run {lab!r} (known: {', '.join(sorted(by))})")
            out.append(Pair(by[la], by[lb], explicit=True))
        return out
    for r in runs:
        if not r.sample_hash:
            raise CompareInputError(f"{r.path}: summary has no sample_hash (made before xval 0.1's "
                                    "pairing keys; rerun it, or name the pairs with --pairs)")
    groups: dict[str, list[Run]] = {}
    for r in runs:
        groups.setdefault(r.sample_hash, []).append(r)
    out: list[Pair] = []
    for h, rs in groups.items():
        engines = {r.engine for r in rs}
        if len(engines) < 2 and (not strict or all(r.from_reference for r in rs)):
            continue  # a stored reference is a library: its other points may go unused
        if len(engines) < 2:
            names = ", ".join(r.label for r in rs)
            raise CompareInputError(
                f"compare: no run of another engine on the sample of {names} (sample_hash {h})"
                f"{_nearest(rs[0], runs)}; runs on different samples or physics are compared "
                "only with --pairs")
        for i, x in enumerate(rs):
            for y in rs[i + 1:]:
                if x.engine != y.engine:
                    a, b = _ordered(x, y)
                    out.append(Pair(a, b))
    if not out:
        raise CompareInputError("compare: no two runs of different engines on one sample")
    return out


def _nearest(r: Run, runs: list[Run]) -> str:
    """", nearest: LABEL (engine) differs in key (a vs b), ..." for the other-engine run whose
    sample settings differ from r's in the fewest keys (xval.scene.sample_differences)."""
    from xval.scene import sample_differences
    others = [o for o in runs if o.engine != r.engine and o.scene and r.scene]
    if not others:
        return ""
    best = min(((o, sample_differences(r.scene, o.scene)) for o in others), key=lambda t: len(t[1]))
    o, diffs = best
    if not diffs:
        return f"; nearest: {o.label} ({o.engine}), same sample settings but another sample_hash"
    what = ", ".join(f"{k} ({a!r} vs {b!r})" for k, a, b in diffs[:4])
    more = f" and {len(diffs) - 4} more" if len(diffs) > 4 else ""
    return f"; nearest: {o.label} ({o.engine}) differs in {what}{more}"


def _paired(pairs: list[Pair], q: str) -> tuple[Estimate, Estimate, dict[str, Any]]:
    """The method test's inputs for one quantity over the samples of one point.

    Returns (a, b) estimates such that ``a - b`` is the mean paired difference
    (b carries zero error), plus the per-sample details, the scatter of the
    differences across samples and the pooled level of both engines
    (``info["level"]``, an Estimate, with ``info["level_cov"]`` its covariance
    with the difference: the reference of relative margins).

    * Each sample weighs equally: its difference is the mean over its pairs, the
      point's the mean over samples. A run in several pairs (one engine's run
      paired with two runs of the other) enters once, with the sum of its
      weights: the error is ``sqrt(sum_r c_r^2 err_r^2)`` over distinct runs r
      (c_r its net coefficient in the mean difference), Welch-Satterthwaite
      over the same terms; counting its pairs as independent would put it in
      twice with half the weight each, too small an error.
    * With >= :data:`MIN_SCATTER_SAMPLES` samples the scatter of the per-sample
      differences (``sd / sqrt(S)``, S - 1 dof) checks the runs' own errors:
      the larger is used (and said); it stands in alone when some run is too
      short for its own error.
    * A run too short for its own error contributes its conservative bound
      (``Estimate.err_bound``) to ``err_bound`` of the result.
    """
    per = []
    dropped = 0
    by_sample: dict[str, list[tuple[Pair, Estimate, Estimate]]] = {}
    for p in pairs:
        ea, eb = p.a.estimate(q), p.b.estimate(q)
        per.append({"a": ea.value, "a_err": ea.err, "b": eb.value, "b_err": eb.err,
                    "sample_hash": p.a.sample_hash})
        if not (math.isfinite(ea.value) and math.isfinite(eb.value)) and len(pairs) > 1:
            dropped += 1  # a run without a steady value cannot contribute; the others still can
            continue
        by_sample.setdefault(p.a.sample_hash, []).append((p, ea, eb))
    S = len(by_sample)
    base = {"samples": per, "dropped_samples": dropped}
    if S == 0:
        nan = Estimate(math.nan, math.nan, math.nan)
        return nan, Estimate(0.0, 0.0, math.inf), {**base, "n_samples": 0,
                                                    "diff_scatter_err": math.nan,
                                                    "error_from": "no sample with values",
                                                    "level": nan, "level_cov": 0.0,
                                                    "shared_runs": 0}
    c: dict[str, float] = {}  # net coefficient of each distinct run in the mean difference
    g: dict[str, float] = {}  # its coefficient in the pooled level
    est: dict[str, Estimate] = {}
    d_s, l_s = [], []
    for ts in by_sample.values():
        w = 1.0 / (S * len(ts))
        d_s.append(float(np.mean([ea.value - eb.value for _, ea, eb in ts])))
        l_s.append(float(np.mean([0.5 * (ea.value + eb.value) for _, ea, eb in ts])))
        for p, ea, eb in ts:
            for r, e, sign in ((p.a, ea, 1.0), (p.b, eb, -1.0)):
                c[r.label] = c.get(r.label, 0.0) + sign * w
                g[r.label] = g.get(r.label, 0.0) + 0.5 * w
                est[r.label] = e
    n_uses = {lab: 0 for lab in est}
    for ts in by_sample.values():
        for p, _, _ in ts:
            n_uses[p.a.label] += 1
            n_uses[p.b.label] += 1
    shared = sum(k > 1 for k in n_uses.values())
    d_s = np.array(d_s)
    mean = float(d_s.mean())
    terms = {lab: c[lab] ** 2 * est[lab].err ** 2 for lab in est}
    var = float(sum(terms.values()))
    den = 0.0
    df_ok = True
    for lab, t in terms.items():
        if t > 0:
            dof = est[lab].dof
            if not dof > 0:
                df_ok = False
            elif math.isfinite(dof):
                den += t * t / dof
    df = (var * var / den if den > 0 else math.inf) if df_ok and math.isfinite(var) else math.nan
    vb = float(sum(c[lab] ** 2 * (est[lab].err if math.isfinite(est[lab].err)
                                  else est[lab].err_bound) ** 2 for lab in est))
    level = Estimate(float(sum(g[lab] * est[lab].value for lab in est)),
                     math.sqrt(sum(g[lab] ** 2 * est[lab].err ** 2 for lab in est)), df + 1, df,
                     math.sqrt(sum(g[lab] ** 2 * (est[lab].err if math.isfinite(est[lab].err)
                                                  else est[lab].err_bound) ** 2 for lab in est)))
    cov = float(sum(c[lab] * g[lab] * est[lab].err ** 2 for lab in est))
    flagged = sum(not e.stationary for e in est.values())
    # one run's drift flag makes the point "not stationary" only while its own errors are
    # all there is: from MIN_SCATTER_SAMPLES samples on, the scatter of the paired
    # differences checks those errors (the larger is used), which bounds a slow drift
    # (tests/validation: 4 sample pairs, false pass 0.5-2.8 %), and with 2 x S runs each
    # flagged 5 % of the time when stationary, "any run flagged" would flag most points
    stationary = flagged == 0 or S >= MIN_SCATTER_SAMPLES
    scatter = float(d_s.std(ddof=1) / math.sqrt(S)) if S >= 2 else math.nan
    info = {**base, "n_samples": S, "diff_scatter_err": scatter, "level": level,
            "level_cov": cov, "shared_runs": shared, "drift_flagged_runs": flagged,
            "error_from": "the runs' own errors" + (
                f" ({shared} run{'s' * (shared > 1)} shared by several pairs, counted once)"
                if shared else "")}
    own = Estimate(mean, math.sqrt(var), df + 1, df, math.sqrt(vb), stationary)
    if S >= MIN_SCATTER_SAMPLES and np.all(np.isfinite(d_s)):
        honest = math.isfinite(own.err) and own.dof > 0
        if not honest:
            # some run too short for its own error: the paired differences are independent
            # across samples, so their scatter is an honest error with S - 1 degrees of freedom
            info["error_from"] = f"the scatter of the paired differences over {S} samples"
            own = Estimate(mean, scatter, float(S), float(S - 1), math.sqrt(vb), stationary)
            # the pooled level (the reference of relative margins) likewise from its scatter
            l_s = np.array(l_s)
            info["level"] = Estimate(float(l_s.mean()), float(l_s.std(ddof=1) / math.sqrt(S)),
                                     float(S), float(S - 1))
            info["level_cov"] = float(np.cov(d_s, l_s, ddof=1)[0, 1] / S)
        elif scatter > own.err:
            info["error_from"] = (f"the scatter of the paired differences over {S} samples "
                                  f"({scatter:.2g}, larger than the runs' own {own.err:.2g})")
            own = Estimate(mean, scatter, float(S), float(S - 1), math.sqrt(vb), stationary)
        else:
            info["error_from"] += (f" ({own.err:.2g}, no smaller than the scatter of the paired "
                                   f"differences over {S} samples, {scatter:.2g})")
    return own, Estimate(0.0, 0.0, math.inf), info


def _tol_verdict(d: Estimate, level: Estimate, cov: float, tol: Tolerance, q: str) -> Verdict:
    """The verdict on a difference d against the tolerance: relative margins are taken of
    the pooled ``level`` of both sides (compare.verdict.relative_equivalence, its noise in
    the error), absolute ones as they are; when both are given the larger margin applies."""
    margin = tol.margin(level.value)
    if not math.isfinite(margin) or margin <= 0:
        return Verdict(q, INCONCLUSIVE, d.value, d.err, math.nan, (math.nan, math.nan),
                       margin, tol.level, math.inf, "no margin (reference value undefined)",
                       reachable=False)
    if tol.rel is not None and (tol.abs is None or tol.rel * abs(level.value) >= tol.abs):
        return relative_equivalence(d, level, tol.rel, cov, tol.level, quantity=q)
    return equivalence(d, Estimate(0.0, 0.0, math.inf), margin, tol.level, quantity=q)


def _two_sided(ea: Estimate, eb: Estimate) -> tuple[Estimate, Estimate, float]:
    """(a - b, (a + b) / 2, their covariance) of two independent estimates."""
    df = welch_df(ea, eb)
    d = Estimate(ea.value - eb.value, math.hypot(ea.err, eb.err), df + 1, df,
                 math.hypot(ea.err if math.isfinite(ea.err) else ea.err_bound,
                            eb.err if math.isfinite(eb.err) else eb.err_bound),
                 ea.stationary and eb.stationary)
    m = Estimate(0.5 * (ea.value + eb.value), 0.5 * math.hypot(ea.err, eb.err), df + 1, df)
    return d, m, 0.5 * (ea.err ** 2 - eb.err ** 2)


def _material(pairs: list[Pair], q: str) -> dict[str, Any] | None:
    """Replica means per engine with their scatter across samples (>= 2 replicas each);
    a run shared by several pairs counts once."""
    a = list({p.a.label: p.a.estimate(q).value for p in pairs}.values())
    b = list({p.b.label: p.b.estimate(q).value for p in pairs}.values())
    if len(a) < 2 or len(b) < 2:
        return None

    def est(x):
        x = np.asarray(x, np.float64)
        return Estimate(float(x.mean()), float(x.std(ddof=1) / math.sqrt(len(x))), float(len(x)))
    return {"a": est(a), "b": est(b)}


def _why_missing(ps: list[Pair], q: str) -> str:
    """The runs' own reasons for a missing value (``<key>_status`` in summary.json), or ""."""
    key = "z_window_status" if q.startswith("z_window") else q + "_status"
    out = []
    for p in ps:
        for r in (p.a, p.b):
            if not math.isfinite(r.estimate(q).value):
                st = r.summary.get(key) or ("not in the summary (a run made before the key "
                                            "existed)" if q not in r.summary else "")
                if st and f"{r.engine}: {st}" not in out:
                    out.append(f"{r.engine}: {st}")
    return "; ".join(out)


def symmetric_cell(scene: dict[str, Any]) -> bool:
    """Whether a run's cell is symmetric under (x, y) -> (-x, -y) about its centre: the
    bottom wall moves against the top one and nothing pulls along y (no gravity). Its
    expected velocity profile is then odd, and profiles are compared on their odd parts
    (compare.profiles, "Folding")."""
    walls, loading = scene.get("walls", {}) or {}, scene.get("loading", {}) or {}
    return walls.get("bottom", "counter") == "counter" and float(loading.get("gravity", 0.0) or 0.0) == 0.0


def _l2_point(ps: list[Pair], tol: Tolerance, frames_of) -> tuple[Verdict, dict[str, Any]]:
    """The profile L2 distance over the samples of one point (compare.profiles); on the
    profiles' odd parts where both cells are symmetric (:func:`symmetric_cell`)."""
    from .profiles import l2_verdict, mean_l2, profile_l2, scatter_l2
    res, per = [], []
    folded = all(symmetric_cell(p.a.scene) and symmetric_cell(p.b.scene) for p in ps)
    for p in ps:
        fa, wa = frames_of(p.a)
        fb, wb = frames_of(p.b)
        if fa is None or fb is None:
            r = {"Q": math.nan, "Q_err": math.nan, "L2": math.nan, "L2_raw": math.nan,
                 "status": f"{p.a.label if fa is None else p.b.label}: {wa or wb}"}
        else:
            r = profile_l2(fa, fb, fold=folded)
        res.append(r)
        per.append({"a": r.get("L2"), "a_err": math.nan, "b": None, "b_err": None,
                    "sample_hash": p.a.sample_hash})
    q, info = mean_l2(res)
    error_from = "a moving-block bootstrap over each run's frames"
    # with >= MIN_SCATTER_SAMPLES samples their scatter checks (or stands in for) the bootstrap:
    # the larger error is used, as for the scalars
    qs, sinfo = scatter_l2(res, MIN_SCATTER_SAMPLES)
    if math.isfinite(qs.value) and math.isfinite(qs.err) and (
            not (math.isfinite(q.value) and math.isfinite(q.err)) or qs.err > q.err):
        q = qs
        info = {**info, "n_samples": sinfo["n_samples"], "dropped_samples": sinfo["dropped_samples"]}
        error_from = (f"the scatter of the paired profile differences over {sinfo['n_samples']} "
                      "samples (jackknife)")
    margin = tol.margin(1.0)  # v_x / v_wall is O(1): rel and abs are both of v_wall
    why = "; ".join(info["reasons"]) if not info["n_samples"] else ""
    v = l2_verdict(q, margin, tol.level, quantity=L2_KEY, reason=why)
    if error_from.startswith("the scatter"):
        v = Verdict(**{**v.to_dict(), "ci": v.ci,
                       "reason": v.reason.replace("block bootstrap", "scatter of the samples")})
    if folded:
        v = Verdict(**{**v.to_dict(), "ci": v.ci,
                       "reason": v.reason.replace("(test on", "(odd parts of the profiles: a symmetric cell; test on")})
    keep = ("L2", "L2_raw", "noise_floor", "Q", "Q_err", "Q_neff", "y_scaled", "diff", "diff_err",
            "n_bins", "n_frames", "tau_frames", "block_frames", "folded", "even_rms", "status")
    return v, {"samples": per, "n_samples": info["n_samples"],
               "dropped_samples": info["dropped_samples"], "diff_scatter_err": math.nan,
               "error_from": error_from, "folded": folded,
               "profiles": [{k: r.get(k) for k in keep} | {"a": p.a.label, "b": p.b.label}
                            for r, p in zip(res, ps)]}


def _frames_loader():
    from .profiles import load_layer_frames
    cache: dict[str, Any] = {}

    def get(r: Run):
        if r.path not in cache:
            cache[r.path] = load_layer_frames(r.path)
        return cache[r.path]
    return get


def judge(pairs: list[Pair], tolerances: dict[str, Tolerance],
          quantities: Iterable[str] = QUANTITIES, allow_unlike: bool = False) -> dict[str, Any]:
    """Verdicts per quantity, per engine pair and point, and overall (intersection-union).

    Returns:
        dict: ``verdict`` (overall "pass"/"fail"/"inconclusive"), ``table``
        (rows: quantity, engines, status, margin, points), ``points`` (per
        point and quantity: the method verdict, the material verdict where
        replicas allow, per-sample values), ``pairs``, ``settings``
        (engine_physics and not_honoured of every run), ``restitution`` notes.
    """
    qs_all = [q for q in quantities if q in tolerances]
    qs = [q for q in qs_all if q not in CURVE_KEYS]
    scalar_qs = [q for q in qs if q != L2_KEY]
    frames_of = _frames_loader()
    groups: dict[tuple[str, str], list[Pair]] = {}
    for p in pairs:
        groups.setdefault((p.engines, p.point), []).append(p)
    points: list[dict[str, Any]] = []
    by_q_eng: dict[tuple[str, str], list[tuple[str, Verdict]]] = {}
    unlike_of: dict[str, set[str]] = {}  # engine pair -> why some of its pairs are unlike
    steady_of: dict[str, bool] = {}  # engine pair -> every run of its pairs steady
    for (eng, point), ps in groups.items():
        why_unlike = sorted({w for p in ps for w in unlike(p.a.summary, p.b.summary)})
        unlike_of.setdefault(eng, set()).update(why_unlike)
        steady_of[eng] = steady_of.get(eng, True) and all(
            r.summary.get("steady") is not False for p in ps for r in (p.a, p.b))
        entry = {"engines": eng, "point": point, "labels": [[p.a.label, p.b.label] for p in ps],
                 "I_nominal": ps[0].a.summary.get("I_nominal"), "kappa": ps[0].b.kappa,
                 "like_for_like": not why_unlike, "unlike": why_unlike, "quantities": {}}
        for q in qs:
            tol = tolerances[q]
            if q == L2_KEY:
                v, info = _l2_point(ps, tol, frames_of)
                entry["quantities"][q] = {"method": v.to_dict(), "material": None, **info,
                                          "used": "method (L2 of the paired runs' profiles, "
                                                  f"error from {info['error_from']})"}
                by_q_eng.setdefault((q, eng), []).append((point, v))
                continue
            a, b, info = _paired(ps, q)
            level, cov = info.pop("level"), info.pop("level_cov")
            info["level"] = asdict_estimate(level)
            margin = tol.margin(level.value)
            v = _tol_verdict(a, level, cov, tol, q)
            if "larger than the runs' own" in info["error_from"]:
                v = Verdict(**{**v.to_dict(), "ci": v.ci,
                               "reason": f"{v.reason}; error from {info['error_from']}"})
            if not math.isfinite(v.diff):
                why = _why_missing(ps, q)
                if why:
                    v = Verdict(**{**v.to_dict(), "ci": v.ci, "reason": f"{v.reason}: {why}"})
            m = _material(ps, q)
            mv = None
            if m is not None and math.isfinite(margin) and margin > 0:
                mv = equivalence(m["a"], m["b"], margin, tol.level, quantity=q).to_dict()
            entry["quantities"][q] = {"method": v.to_dict(), "material": mv, **info,
                                      "used": "method (paired differences on identical samples, "
                                              f"error from {info['error_from']})"}
            by_q_eng.setdefault((q, eng), []).append((point, v))
        points.append(entry)
    rigid = _rigid_limits(groups, scalar_qs, tolerances)
    curves = _curves(groups, [q for q in qs_all if q in CURVE_KEYS], tolerances)
    for c in curves:
        for q, pvs in c["verdicts"].items():
            by_q_eng.setdefault((q, c["engines"]), []).extend(
                (c["family"] + "/" + pt, Verdict(**{**v, "ci": tuple(v["ci"])})) for pt, v in pvs)
    for r in rigid:
        if tolerances[r["quantity"]].applies == "rigid_limit" and r["verdict"] is not None:
            # the family's per-kappa verdicts give way to the one rigid-limit verdict
            key = (r["quantity"], r["engines"])
            keep = [(pt, v) for pt, v in by_q_eng.get(key, [])
                    if not pt.startswith(r["family"] + "/")]
            by_q_eng[key] = keep + [(r["family"] + "/rigid-limit",
                                     Verdict(**{**r["verdict"], "ci": tuple(r["verdict"]["ci"])}))]
    table = []
    order = {q: k for k, q in enumerate(qs_all)}
    for (q, eng), pvs in sorted(by_q_eng.items(), key=lambda kv: (order.get(kv[0][0], 99), kv[0][1])):
        vs = [v for _, v in pvs]
        st = combine(vs)
        worst = _worst(vs)
        kind, kind_why = kind_of(q)
        why_unlike = sorted(unlike_of.get(eng, ()))
        # not measurable: no point has a value although every run is steady (e.g. a fit
        # parameter the profiles do not identify): shown as "no data", not in the verdict
        no_data = (not any(math.isfinite(v.diff) for v in vs)) and steady_of.get(eng, False)
        table.append({"quantity": q, "engines": eng, "status": st, "points": len(vs),
                      "kind": kind, "kind_reason": kind_why, "like_for_like": not why_unlike,
                      "unlike": why_unlike, "no_data": no_data,
                      "in_verdict": kind == ALIKE and (not why_unlike or allow_unlike) and not no_data,
                      "counts": {k: sum(v.status == k for v in vs) for k in (PASS, FAIL, INCONCLUSIVE)},
                      "margin": worst["margin"],
                      "tolerance": {"abs": tolerances[q].abs, "rel": tolerances[q].rel,
                                    "level": tolerances[q].level, "applies": tolerances[q].applies},
                      "worst": worst})
    overall = combine(Verdict("", r["status"], 0, 0, 0, (0, 0), 1, 0.9, 1, "")
                      for r in table if r["in_verdict"])
    if not any(r["in_verdict"] for r in table):
        overall_why = ("no like-for-like pair: every pair differs in its contact physics "
                       "(see each row's 'unlike'); rerun them alike, or --allow-unlike")
    else:
        overall_why = ""
    runs = {}
    for p in pairs:
        for r in (p.a, p.b):
            runs[r.label] = {"engine": r.engine, "path": r.path, "sample_hash": r.sample_hash,
                             "physics_hash": r.physics_hash,
                             "engine_hash": r.summary.get("engine_hash"),
                             "engine_physics": r.summary.get("engine_physics", {}),
                             "not_honoured": r.summary.get("not_honoured", []),
                             "wall_time_s": r.summary.get("wall_time_s"),
                             "strain": r.summary.get("strain"),
                             "n_particles": r.summary.get("n_particles"),
                             "energy_balance": _energy_brief(r.summary.get("energy_balance")),
                             "version": r.summary.get("version", {})}
    out = {"verdict": overall, "verdict_reason": overall_why, "allow_unlike": allow_unlike,
           "table": table, "points": points, "rigid_limit": rigid,
           "dt_limit": _dt_limits(groups, scalar_qs, tolerances), "curves": curves,
           "pairs": [{"a": p.a.label, "b": p.b.label, "explicit": p.explicit,
                      "settings_differ": settings_differences(p)} for p in pairs],
           "runs": runs, "notes": _notes(pairs)}
    next_steps(out, {r.label: r.summary for p in pairs for r in (p.a, p.b)})
    return out


def _mean_estimate(es: list[Estimate]) -> Estimate:
    """Mean of independent estimates with its error; count = the smallest."""
    n = len(es)
    v = np.array([e.value for e in es])
    err = math.sqrt(sum(e.err ** 2 for e in es)) / n
    return Estimate(float(v.mean()), err, min(e.neff for e in es))


def _families(groups, vary: str):
    """Families of points that differ only in one side's resolution parameter.

    Args:
        vary: "b" (the reference's kappa: families share physics and the tested
            engine's settings) or "a" (the tested NSCD's dt: families share
            physics and the reference's settings).

    Yields:
        (engines, family key, [(parameter, pairs), ...] sorted by parameter) for
        families with >= 2 distinct parameter values.
    """
    fams: dict[tuple[str, str], list[tuple[float, list[Pair]]]] = {}
    for (eng, point), ps in groups.items():
        x = ps[0].b.kappa if vary == "b" else ps[0].a.dt
        if not math.isfinite(x):
            continue
        ph, ha, hb = point.split("/")
        fam = f"{ph}/{ha}" if vary == "b" else f"{ph}/*/{hb}"
        fams.setdefault((eng, fam), []).append((x, ps))
    for (eng, fam), members in fams.items():
        if len({x for x, _ in members}) >= 2:
            yield eng, fam, sorted(members, key=lambda m: m[0])


def _family_data(members, q: str, vary: str):
    """Per parameter value the varying side's mean (over replicas) and the fixed side's mean;
    a run in several pairs counts once on either side."""
    xs, val, err, neff = [], [], [], []
    fixed: dict[str, Estimate] = {}
    for x, ps in members:
        e = _mean_estimate(list({(p.b if vary == "b" else p.a).label:
                                 (p.b if vary == "b" else p.a).estimate(q) for p in ps}.values()))
        xs.append(x)
        val.append(e.value)
        err.append(e.err)
        neff.append(e.neff)
        for p in ps:
            r = p.a if vary == "b" else p.b
            fixed[r.label] = r.estimate(q)
    return xs, val, err, neff, _mean_estimate(list(fixed.values()))


def _limit_verdict(tested: Estimate, ref: Estimate, tol: Tolerance, q: str, margin_of: float):
    """The limit's verdict; a relative margin is of the pooled level of both sides
    (``margin_of`` is kept for the callers, the pooled level replaces it)."""
    d, m, cov = _two_sided(tested, ref)
    margin = tol.margin(m.value)
    if math.isfinite(tested.value) and math.isfinite(ref.value) and math.isfinite(margin) and margin > 0:
        return _tol_verdict(d, m, cov, tol, q).to_dict()
    return None


def _rigid_limits(groups, qs, tolerances) -> list[dict[str, Any]]:
    """kappa -> infinity: for each family of pairs (same physics, same tested engine settings)
    whose reference runs span >= 2 stiffnesses, extrapolate the reference per quantity with
    a + b/kappa and a + b/sqrt(kappa) and test the tested engine against the limit.

    The tested side is the mean over its distinct runs (replicas) with their own errors;
    each kappa's reference value is the mean over its runs.
    """
    from .verdict import best_extrapolation
    out = []
    for eng, fam, members in _families(groups, "b"):
        for q in qs:
            kap, val, err, neff, a = _family_data(members, q, "b")
            best, fits = best_extrapolation(kap, val, err, neff=neff)
            two = len(kap) == 2
            out.append({"engines": eng, "family": fam, "quantity": q, "kappa": kap,
                        "values": val, "errors": err, "tested": asdict_estimate(a),
                        "best_form": best.form, "forms_distinguishable": not two,
                        "fits": {f: r.to_dict() for f, r in fits.items()},
                        "verdict": _limit_verdict(a, best.limit, tolerances[q], q, best.limit.value),
                        "note": ("two stiffnesses: both forms fit exactly; the limit shown is "
                                 f"{best.form}'s") if two else
                        f"{best.form} fits best (chi2 {best.chi2:.3g} on {best.dof} dof)"})
    return out


def _dt_limits(groups, qs, tolerances) -> list[dict[str, Any]]:
    """dt -> 0 on the NSCD side: for pairs with one reference setting and NSCD runs at >= 2
    time steps, fit ``a + b dt`` to the NSCD values and test the limit against the reference.

    Reported beside the per-dt verdicts (never replacing them): NSCD z grows
    logarithmically in dt (docs/spec/method.md §5), so a poor linear fit (p < 0.01) is flagged.
    """
    from .verdict import extrapolate
    out = []
    for eng, fam, members in _families(groups, "a"):
        for q in qs:
            dts, val, err, neff, b = _family_data(members, q, "a")
            fit = extrapolate(dts, val, err, "dt", neff=neff)
            linear = not (math.isfinite(fit.p_value) and fit.p_value < 0.01)
            out.append({"engines": eng, "family": fam, "quantity": q, "dt": dts, "values": val,
                        "errors": err, "reference": asdict_estimate(b), "fit": fit.to_dict(),
                        "verdict": _limit_verdict(fit.limit, b, tolerances[q], q, b.value),
                        "linear_in_dt": linear,
                        "note": "" if linear else
                        f"not linear in dt (p = {fit.p_value:.2g}): the limit is not trustworthy"})
    return out


def _curve_family(p: Pair) -> str:
    """Pairs whose physics differs only in the shear rate, with the same engine settings:
    the points of one constitutive curve per engine."""
    import hashlib
    sc = p.a.scene or p.b.scene
    if sc:
        d = {k: sc.get(k) for k in ("particles", "walls", "geometry", "compression")}
        d["loading"] = {k: v for k, v in (sc.get("loading") or {}).items()
                        if k not in ("inertial_number", "shear_rate")}
        ph = hashlib.sha256(json.dumps(d, sort_keys=True, default=repr).encode()).hexdigest()[:16]
    else:
        ph = "?"
    return f"{ph}/{p.a.summary.get('engine_hash', '')}/{p.b.summary.get('engine_hash', '')}"


def _curve_estimate(fit, k: int | None, sign: float, I: float | None = None) -> Estimate:
    """A parameter (k) or the curve's value at I, with its error and effective count.

    The count: the fit's residual dof + 1 when the residual scatter set the errors
    (chi2 / dof > 1), else the smallest of the points' counts.
    """
    if not fit.success or not np.all(np.isfinite(fit.beta)):
        return Estimate(math.nan, math.nan, math.nan)
    scaled = fit.dof > 0 and fit.chi2 / fit.dof > 1.0
    neff = float(fit.dof + 1) if scaled else fit.neff
    if k is not None:
        return Estimate(sign * float(fit.beta[k]), float(math.sqrt(fit.cov[k, k])), neff)
    y, se = fit.predict(I)
    return Estimate(float(y[0]), float(se[0]), neff)


def _curves(groups, qs, tolerances) -> list[dict[str, Any]]:
    """mu(I*) and phi(I*) per engine over the points of a curve family (compare.curves), compared
    through the parameters (mu_0, b; phi_0, a) and point by point at matched I*.

    Each engine's curve is an ODR fit of its runs' (I_center, y) with errors in both
    (runs as points: replicas are independent samples). Matched I*: at each point (one
    I_e) the mean of both engines' I_center there; both curves are read at it
    (CurveFit.predict, the full parameter covariance), so the engines' different I* for
    one I_e do not enter the difference. Verdicts: compare.verdict.equivalence on
    each engine's estimate (Welch-Satterthwaite from the counts of _curve_estimate).
    """
    from .curves import fit_curve, parameter_difference
    if not qs:
        return []
    fams: dict[tuple[str, str], list[list[Pair]]] = {}
    for (eng, point), ps in groups.items():
        fams.setdefault((eng, _curve_family(ps[0])), []).append(ps)
    out = []
    for (eng, fam), members in fams.items():
        if len(members) < 2:
            continue
        fits, data = {}, {}
        for obs_key in sorted({r[1] for r in CURVE_ROWS if r[0] in qs}):
            for side in ("a", "b"):
                runs = {getattr(p, side).label: getattr(p, side) for ps in members for p in ps}
                e_I = [r.estimate("I_center") for r in runs.values()]
                e_y = [r.estimate(obs_key) for r in runs.values()]
                neff = [min(a.neff, b.neff) for a, b in zip(e_I, e_y)]
                fits[(obs_key, side)] = fit_curve([e.value for e in e_I], [e.value for e in e_y],
                                                  [e.err for e in e_I], [e.err for e in e_y], neff=neff)
                data[(obs_key, side)] = {"runs": list(runs), "I": [e.value for e in e_I],
                                         "I_err": [e.err for e in e_I], "y": [e.value for e in e_y],
                                         "y_err": [e.err for e in e_y]}
        verdicts: dict[str, list[tuple[str, dict]]] = {}
        params: dict[str, dict[str, Any]] = {}
        matched = []
        for q, obs_key, k, sign in CURVE_ROWS:
            if q not in qs:
                continue
            tol = tolerances[q]
            fa, fb = fits[(obs_key, "a")], fits[(obs_key, "b")]
            if k is not None:
                ea, eb = _curve_estimate(fa, k, sign), _curve_estimate(fb, k, sign)
                verdicts[q] = [("parameters", _curve_verdict(ea, eb, tol, q, fa, fb))]
                params[q] = {"a": asdict_estimate(ea), "b": asdict_estimate(eb)}
                continue
            pts = []
            for ps in members:
                Is = [x.estimate("I_center").value for p in ps for x in (p.a, p.b)]
                Is = [v for v in Is if math.isfinite(v)]
                if not Is:
                    continue
                Im = float(np.mean(Is))
                ea, eb = _curve_estimate(fa, None, 1.0, Im), _curve_estimate(fb, None, 1.0, Im)
                v = _curve_verdict(ea, eb, tol, q, fa, fb)
                pts.append((f"I*={Im:.4g}", v))
                matched.append({"quantity": q, "I": Im, "I_nominal": ps[0].a.summary.get("I_nominal"),
                                "a": asdict_estimate(ea), "b": asdict_estimate(eb), "verdict": v})
            if pts:
                verdicts[q] = pts
        pdiff = {}
        for obs_key in sorted({r[1] for r in CURVE_ROWS if r[0] in qs}):
            fa, fb = fits[(obs_key, "a")], fits[(obs_key, "b")]
            pdiff[obs_key] = (parameter_difference(fa, fb) if fa.success and fb.success
                              and np.all(np.isfinite(fa.beta)) and np.all(np.isfinite(fb.beta)) else None)
        out.append({"engines": eng, "family": fam, "points": len(members),
                    "fits": {f"{o}:{side}": f.to_dict() for (o, side), f in fits.items()},
                    "data": {f"{o}:{side}": d for (o, side), d in data.items()},
                    "parameters": params, "parameter_difference": pdiff, "matched": matched,
                    "verdicts": verdicts})
    return out


def _curve_verdict(ea: Estimate, eb: Estimate, tol: Tolerance, q: str, fa, fb) -> dict[str, Any]:
    d, m, cov = _two_sided(ea, eb)
    margin = tol.margin(m.value if math.isfinite(m.value) else eb.value)
    if not (math.isfinite(ea.value) and math.isfinite(eb.value)):
        why = "; ".join(x for x in (fa.reason, fb.reason) if x) or "a curve fit failed"
        return Verdict(q, INCONCLUSIVE, math.nan, math.nan, math.nan, (math.nan, math.nan),
                       margin, tol.level, math.inf, f"no curve: {why}", reachable=False).to_dict()
    return _tol_verdict(d, m, cov, tol, q).to_dict()


def asdict_estimate(e: Estimate) -> dict[str, float]:
    return {"value": e.value, "err": e.err, "neff": e.neff}


def _worst(vs: list[Verdict]) -> dict[str, Any]:
    """The point that decides the family's verdict (a fail, else the widest |CI| / margin)."""
    rank = {FAIL: 0, INCONCLUSIVE: 1, PASS: 2}

    def key(v):
        extent = max(abs(v.ci[0]), abs(v.ci[1])) / v.margin if math.isfinite(v.ci[0]) else math.inf
        return (rank[v.status], -extent)
    w = min(vs, key=key)
    if w.status == FAIL and len(vs) > 1 and combine(vs) != FAIL:
        # a point that fails alone but not after Holm's correction over the family's points
        alpha = (1.0 - w.level) / 2.0
        return {**w.to_dict(), "reason": f"{w.reason}; alone p = {w.p_fail:.2g}, but over "
                                         f"{len(vs)} points Holm needs p <= {alpha / len(vs):.2g} "
                                         "for a family fail: inconclusive"}
    return w.to_dict()


def _energy_brief(eb: dict | None) -> dict:
    """The run's energy balance for the verdict's run table: closure (residual / work
    put in), its standard error (MD: the sampled dissipation's; NSCD: 0), estimator
    and status."""
    eb = eb or {}
    return {k: eb.get(k) for k in ("status", "estimator", "closure", "closure_err", "closure_n_err",
                                   "tangential_share")}


def settings_differences(p: Pair) -> list[dict[str, Any]]:
    """Every engine_physics key on which the two runs differ (both sides' values)."""
    ea = p.a.summary.get("engine_physics", {}) or {}
    eb = p.b.summary.get("engine_physics", {}) or {}
    out = []
    for k in sorted(set(ea) | set(eb)):
        if ea.get(k) != eb.get(k):
            out.append({"key": k, p.a.engine + ":" + p.a.label: ea.get(k),
                        p.b.engine + ":" + p.b.label: eb.get(k)})
    return out


def _notes(pairs: list[Pair]) -> list[str]:
    """Like-for-like warnings: pairs whose contact physics differ, keys an engine did not honour."""
    notes = []
    seen = set()
    for p in pairs:
        for r in (p.a, p.b):
            for nh in r.summary.get("not_honoured", []) or []:
                t = (r.engine, nh.get("key"))
                if t not in seen:
                    seen.add(t)
                    notes.append(f"{r.engine} did not honour {nh.get('key')}: asked "
                                 f"{nh.get('asked')!r}, used {nh.get('used')!r}")
        why = unlike(p.a.summary, p.b.summary)
        t = ("unlike", p.a.engine, p.b.engine, tuple(why))
        if why and t not in seen:
            seen.add(t)
            notes.append(f"{p.a.engine} vs {p.b.engine} is not like for like ({'; '.join(why)}): "
                         "its rows are left out of the overall verdict unless --allow-unlike "
                         "(NSCD: particles.restitution = md.restitution with nscd.activation = "
                         "\"closed\"; LIGGGHTS: pair it with runs of sphere inertia)")
    return notes
