"""AR(1) simulations of the verdict's error rates (issue 23 item 3, item 4's loop).

Shared by the validation tier (tests/validation/test_verdict_errors.py,
test_sequential.py: >= 2000 trials per cell) and the fast default-tier subset
(tests/unit/test_compare_verdict.py). Every series goes through the project's
own estimator (compare.stats.mean_error) and verdict (compare.verdict).
"""
from __future__ import annotations

import math

import numpy as np
from scipy.signal import lfilter

from compare import stats
from compare.sequential import Design, next_step, sequential_verdict
from compare.verdict import FAIL, PASS, Estimate, equivalence, relative_equivalence


def ar1(tau: float, n: int, reps: int, rng) -> np.ndarray:
    """(reps, n) stationary AR(1) series of unit marginal sd, tau = (1 + phi) / (1 - phi)."""
    phi = (tau - 1.0) / (tau + 1.0)
    e = rng.standard_normal((reps, n)) * math.sqrt(1 - phi * phi)
    e[:, 0] /= math.sqrt(1 - phi * phi)
    return lfilter([1.0], [1.0, -phi], e, axis=1)


def drift(kind: str, n: int, reps: int, rng) -> np.ndarray:
    """Slow drifts in units of the marginal sd: "sin" (0.3 sin(pi s + phase), half a period over
    the run, random phase: the truth is the long-run mean 0), "rw" (a random walk from 0 whose
    end has sd 0.2: the truth is its start), "linear" (a line through 0 at the start, 0.3 at
    the end), "none"."""
    s = np.arange(n) / n
    if kind == "none":
        return np.zeros((reps, n))
    if kind == "sin":
        return 0.3 * np.sin(np.pi * s[None, :] + rng.uniform(0, 2 * np.pi, (reps, 1)))
    if kind == "rw":
        return np.cumsum(rng.standard_normal((reps, n)), axis=1) / math.sqrt(n) * 0.2
    if kind == "linear":
        return np.broadcast_to(0.3 * s, (reps, n)).copy()
    raise ValueError(kind)


def estimate(x: np.ndarray, stationarity: bool = True, own_dof: bool = True) -> Estimate:
    """The Estimate a run's summary would give (compare.analysis put(): *_err, *_neff, *_dof,
    *_sd, not_stationary); ``own_dof=False`` drops *_dof (the old n_eff - 1 rule),
    ``stationarity=False`` the drift flag."""
    from compare.verdict import BOUND_MIN_NEFF
    e = stats.mean_error(x)
    return Estimate(e.mean, e.se, e.n_eff, e.dof_window if own_dof else math.nan,
                    e.sd if e.n_eff >= BOUND_MIN_NEFF else math.nan,
                    not (stationarity and e.drift_p < stats.DRIFT_ALPHA))


def welch_coverage(tau: float, ratio: float, trials: int, rng, level: float = 0.90):
    """Two independent AR(1) runs of ``ratio`` tau each, true difference 0: per rule
    ("own dof", "n_eff - 1") the coverage of the Welch interval and the one-sided miss
    (interval entirely below 0: a false pass at a true difference of the margin on that
    side), over the pairs where neither run is flagged too short."""
    n = int(round(ratio * tau))
    A, B = ar1(tau, n, trials, rng), ar1(tau, n, trials, rng)
    res = {"own dof": [], "n_eff - 1": []}
    for a, b in zip(A, B):
        for rule, own in (("own dof", True), ("n_eff - 1", False)):
            ea, eb = estimate(a, False, own), estimate(b, False, own)
            if not (math.isfinite(ea.err) and math.isfinite(eb.err)):
                continue
            v = equivalence(ea, eb, 1e9, level)
            res[rule].append((v.ci[0] <= 0 <= v.ci[1], v.ci[1] < 0))
    out = {}
    for rule, r in res.items():
        r = np.array(r, bool).reshape(-1, 2)
        out[rule] = {"used": len(r), "coverage": float(r[:, 0].mean()),
                     "one_sided_miss": float(r[:, 1].mean())}
    return out


def relative_false_pass(trials: int, rng, rel: float = 0.25, cv: float = 0.08,
                        level: float = 0.90):
    """Two runs whose true values differ by exactly the relative margin (of their mean level
    m: a - b = rel m), each with a relative error cv; per side (a above b, a below b) the
    pass rate of the old rule (margin rel |b|, one noisy run) and the pooled one."""
    out = {}
    for side in (+1, -1):
        old = new = 0
        for _ in range(trials):
            # the old rule at its own margin: a - b = rel b
            b0 = 1.0
            a0 = b0 * (1 + side * rel)
            ea = Estimate(a0 + rng.normal(0, cv * a0), cv * a0, 50.0)
            eb = Estimate(b0 + rng.normal(0, cv * b0), cv * b0, 50.0)
            old += equivalence(ea, eb, rel * abs(eb.value), level).status == PASS
            # the pooled rule at its own margin: a - b = rel (a + b) / 2
            a0, b0 = 1 + side * rel / 2, 1 - side * rel / 2
            ea = Estimate(a0 + rng.normal(0, cv * a0), cv * a0, 50.0)
            eb = Estimate(b0 + rng.normal(0, cv * b0), cv * b0, 50.0)
            d = Estimate(ea.value - eb.value, math.hypot(ea.err, eb.err), 99.0, 98.0)
            lv = Estimate(0.5 * (ea.value + eb.value), 0.5 * math.hypot(ea.err, eb.err), 99.0)
            cov = 0.5 * (ea.err ** 2 - eb.err ** 2)
            new += relative_equivalence(d, lv, rel, cov, level).status == PASS
        out["a above b" if side > 0 else "a below b"] = {"old": old / trials, "pooled": new / trials}
    return out


def drift_rates(kind: str, ratio: float, tau: float, trials: int, rng, margin_se: float = 4.0):
    """Drifting runs (both of a pair, independently) against the truth, with and without the
    drift flag: the miss rate of 95 % intervals of one run (a confident wrong interval:
    neither flagged nor covering), the flag rate, and the TOST false pass at a true
    difference equal to a margin of ``margin_se`` standard errors of the difference."""
    n = int(round(ratio * tau))
    X = ar1(tau, n, 2 * trials, rng) + drift(kind, n, 2 * trials, rng)
    se_d = math.sqrt(2.0 * tau / n)
    margin = margin_se * se_d
    miss = {True: 0, False: 0}
    flagged = 0
    fp = {True: 0, False: 0}
    used = 0
    for i in range(trials):
        a, b = X[2 * i], X[2 * i + 1] + margin
        for test in (True, False):
            ea, eb = estimate(a, test), estimate(b, test)
            if test and not ea.stationary:
                flagged += 1
            if math.isfinite(ea.err):
                if test:
                    used += 1
                v = equivalence(ea, Estimate(0.0, 0.0, math.inf), 1e9, 0.95)
                miss[test] += ea.stationary and not (v.ci[0] <= 0 <= v.ci[1])
            fp[test] += equivalence(ea, eb, margin).status == PASS
    return {"kind": kind, "n_over_tau": ratio, "flagged": flagged / trials,
            "confident_miss_with_test": miss[True] / trials,
            "confident_miss_without": miss[False] / trials,
            "false_pass_with_test": fp[True] / trials, "false_pass_without": fp[False] / trials,
            "margin_in_se_of_difference": margin_se}


def holm_false_fail(points: int, trials: int, rng, level: float = 0.90):
    """Every point's true difference sits on the margin (no point truly fails): the rate of a
    family "fail" by the old union rule (any point fails) and by compare.verdict.combine."""
    from compare.verdict import combine
    union = holm = 0
    for _ in range(trials):
        vs = [equivalence(Estimate(1.0 + rng.normal(0, 0.2), 0.2, 40.0), Estimate(0.0, 0.0, math.inf),
                          1.0, level) for _ in range(points)]
        union += any(v.status == FAIL for v in vs)
        holm += combine(vs) == FAIL
    return {"points": points, "union": union / trials, "holm": holm / trials}


def shared_run_coverage(trials: int, rng, level: float = 0.90, tau: float = 4.0, n: int = 400):
    """One sample, two runs of engine A (a1, a2) paired with one run of engine B: the coverage
    of the point's interval from compare.judge._paired (the shared run counted once) and
    from the old rule (the two pairs as independent samples), true difference 0."""
    from compare.judge import Pair, Run, _paired
    hit = {"shared once": 0, "as independent": 0}
    for _ in range(trials):
        X = ar1(tau, n, 3, rng)
        es = [stats.mean_error(x) for x in X]
        sums = []
        for k, e in enumerate(es):
            sums.append({"engine": "nscd" if k < 2 else "lammps", "sample_hash": "s1",
                         "physics_hash": "p", "q": e.mean, "q_err": e.se, "q_neff": e.n_eff,
                         "q_dof": e.dof_window})
        ra, rb, rc = (Run(f"r{k}", f"r{k}", s) for k, s in enumerate(sums))
        d, z, info = _paired([Pair(ra, rc), Pair(rb, rc)], "q")
        v = equivalence(d, z, 1e9, level)
        hit["shared once"] += v.ci[0] <= 0 <= v.ci[1]
        # old: mean of the two pair differences with var (va + vc + vb + vc) / 4
        va, vb, vc = (e.se ** 2 for e in es)
        se_old = math.sqrt((va + vb + 2 * vc) / 4)
        dof = min(e.dof_window for e in es)
        old = equivalence(Estimate(d.value, se_old, dof + 1, dof), z, 1e9, level)
        hit["as independent"] += old.ci[0] <= 0 <= old.ci[1]
    return {k: v / trials for k, v in hit.items()}


def short_run_bound(ratio: float, tau: float, trials: int, rng, level: float = 0.90):
    """Runs shorter than 20 tau (too short for their own error): the coverage of the
    conservative interval diff +- z sqrt(sd_a^2 + sd_b^2) (normal quantile; compare.verdict's
    gross-difference rule), and how often such pairs at a true difference of 1 margin fail."""
    n = max(int(round(ratio * tau)), 4)
    A, B = ar1(tau, n, trials, rng), ar1(tau, n, trials, rng)
    cover = fails = 0
    z = 1.6448536269514722
    for a, b in zip(A, B):
        ea, eb = estimate(a, False), estimate(b, False)
        bound = math.hypot(ea.err_bound, eb.err_bound)
        cover += abs(ea.value - eb.value) <= z * bound
        margin = 0.5  # in marginal sd; a true difference of exactly the margin must not fail
        v = equivalence(Estimate(ea.value + margin, math.nan, math.nan, err_bound=ea.err_bound),
                        Estimate(eb.value, math.nan, math.nan, err_bound=eb.err_bound), margin, level)
        fails += v.status == FAIL
    return {"n_over_tau": ratio, "bound_coverage": cover / trials, "false_fail": fails / trials}


def sequential_loop(true_diff_over_margin: float, trials: int, rng, design: Design | None = None,
                    tau: float = 5.0, n0_over_tau: float = 40.0, margin: float = 0.5,
                    naive: bool = False):
    """The extend-and-retest loop on AR(1) runs (unit marginal sd, margin in that unit).

    Both runs start at n0 samples; after an inconclusive look they are extended by the
    factor compare.sequential.next_step gives (the same series continued: prefixes of
    one long series), up to ``looks - 1`` times within ``max_factor`` x n0. ``naive``:
    every look at the fixed 90 % interval (the old loop), same extension rule.
    Returns the rates of pass, fail and inconclusive, and the mean statistics used.
    """
    design = design or Design()
    n0 = int(round(n0_over_tau * tau))
    nmax = int(round(n0 * design.max_factor))
    counts = {"pass": 0, "fail": 0, "inconclusive": 0}
    looks_used, stat_used = [], []
    for _ in range(trials):
        A = ar1(tau, nmax, 1, rng)[0]
        B = ar1(tau, nmax, 1, rng)[0] - true_diff_over_margin * margin
        n = n0
        fr: list[float] = []
        while True:
            ea, eb = estimate(A[:n]), estimate(B[:n])
            fr.append(n / nmax)
            if naive:
                v = equivalence(ea, eb, margin, 0.90)
            else:
                v = sequential_verdict(ea, eb, margin, design, fr)
            st = next_step(v, design, fr)
            if st.action in ("pass", "fail"):
                counts[st.action] += 1
                break
            if st.action == "stop":
                counts["inconclusive"] += 1
                break
            n = min(int(round(n * st.factor)), nmax)
        looks_used.append(len(fr))
        stat_used.append(n / n0)
    return {"true_diff_over_margin": true_diff_over_margin,
            **{k: v / trials for k, v in counts.items()},
            "mean_looks": float(np.mean(looks_used)), "mean_statistics_factor": float(np.mean(stat_used)),
            "trials": trials}


def drift_replicas(kind: str, ratio: float, tau: float, trials: int, rng, samples: int = 4,
                   margin_se: float = 4.0):
    """Drifting runs on ``samples`` sample pairs (every run drifts on its own): the point's
    verdict from compare.judge._paired (the runs' own errors checked against the scatter of
    the paired differences, the larger used) at a true difference equal to a margin of
    ``margin_se`` own standard errors of the point; the false pass with and without the
    scatter check."""
    from compare.judge import Pair, Run, _paired
    n = int(round(ratio * tau))
    se_pt = math.sqrt(2.0 * tau / n / samples)
    margin = margin_se * se_pt
    fp = {"with scatter check": 0, "own errors only": 0}
    for _ in range(trials):
        X = ar1(tau, n, 2 * samples, rng) + drift(kind, n, 2 * samples, rng)
        pairs = []
        for k in range(samples):
            runs = []
            for j, eng in enumerate(("nscd", "lammps")):
                x = X[2 * k + j] + (margin if j else 0.0)
                e = stats.mean_error(x)
                s = {"engine": eng, "sample_hash": f"s{k}", "physics_hash": "p", "q": e.mean,
                     "q_err": e.se, "q_neff": e.n_eff, "q_dof": e.dof_window, "q_sd": e.sd,
                     "not_stationary": ["q"] if e.drift_p < stats.DRIFT_ALPHA else []}
                runs.append(Run(f"{eng}{k}", f"{eng}{k}", s))
            pairs.append(Pair(runs[0], runs[1]))
        d, z, info = _paired(pairs, "q")
        fp["with scatter check"] += equivalence(d, z, margin).status == PASS
        # own errors only: the same point without the check
        # (drift flags kept: both rules see the same not-stationary runs)
        own = Estimate(d.value, math.sqrt(sum(
            (p.a.estimate("q").err ** 2 + p.b.estimate("q").err ** 2) for p in pairs)) / samples,
            math.nan, min(min(p.a.estimate("q").dof, p.b.estimate("q").dof) for p in pairs) * 2,
            math.nan, d.stationary)
        fp["own errors only"] += equivalence(own, z, margin).status == PASS
    return {"kind": kind, "n_over_tau": ratio, "samples": samples, "margin_in_own_se": margin_se,
            **{k: v / trials for k, v in fp.items()}}
