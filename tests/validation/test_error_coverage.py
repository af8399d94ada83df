"""Coverage of the quoted standard errors (issue 11 §1).

* AR(1) Monte Carlo over n = 100 ... 10^4 samples and tau = 1 ... 50
  (``validate``): over the series not flagged too short, nominal 95 %
  intervals ``mean +- t_0.975(n_eff - 1) err`` cover the true mean 90 - 98 %
  of the time wherever n >= 20 tau; the guard flags most series with
  n < 10 tau. The old blocking error is run on the same series for contrast.
* Replicas of one NSCD sample (``slow``): the default quick scene sheared at
  inertial numbers perturbed by k 1e-6 (chaos decorrelates the runs); the
  spread of the replicas' means from ``compare.analysis.summarize`` against
  their reported errors (chi-square).

Run: ``.venv/bin/python -m pytest tests/validation/test_error_coverage.py -m "validate or slow" -s``
(``-s`` prints the tables).
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import lfilter
from scipy.stats import chi2
from scipy.stats import t as student_t

from compare import stats

NS = (100, 300, 1000, 3000, 10000)
TAUS = (1, 3, 10, 20, 50)


def _ar1(tau: float, n: int, reps: int, rng) -> np.ndarray:
    """(reps, n) stationary AR(1) series of unit innovations, tau = (1 + phi) / (1 - phi)."""
    phi = (tau - 1.0) / (tau + 1.0)
    e = rng.standard_normal((reps, n))
    e[:, 0] /= math.sqrt(1 - phi * phi)
    return lfilter([1.0], [1.0, -phi], e, axis=1)


def _cell(estimate, X) -> tuple[float, float, int]:
    """(coverage of the unflagged series, flag rate, unflagged count); the true mean is 0."""
    hit, flagged = [], 0
    for x in X:
        m, se, neff = estimate(x)
        if not math.isfinite(se):
            flagged += 1
            continue
        hit.append(abs(m) <= student_t.ppf(0.975, max(neff - 1.0, 1.0)) * se)
    return (float(np.mean(hit)) if hit else math.nan), flagged / len(X), len(hit)


def _new(x):
    r = stats.mean_error(x)
    return r.mean, r.se, r.n_eff


def _old(x):
    b = stats.blocking(x)
    return b.mean, b.se, float(len(x))


@pytest.mark.validate
def test_ar1_coverage_grid():
    rng = np.random.default_rng(2026)
    rows = []
    print("\n     n  tau | new: flag   cov  (unflagged) | old blocking: cov")
    for n in NS:
        reps = 1000 if n <= 3000 else 500
        for tau in TAUS:
            X = _ar1(tau, n, reps, rng)
            cov, flag, used = _cell(_new, X)
            cov_old, _, _ = _cell(_old, X)
            rows.append((n, tau, flag, cov, used, cov_old))
            print(f"{n:6d} {tau:4d} | {flag:9.3f} {cov:6.3f} ({used:4d})      | {cov_old:6.3f}")
    for n, tau, flag, cov, used, cov_old in rows:
        if n >= 20 * tau:
            # the band holds the true coverage: allow 2 Monte Carlo standard errors
            mc = 2 * math.sqrt(0.95 * 0.05 / used)
            assert 0.90 - mc <= cov <= 0.98 + mc, (n, tau, cov, flag)
        if n <= 5 * tau:
            assert flag >= 0.95, (n, tau, flag)
        elif n < 10 * tau:
            assert flag >= 0.85, (n, tau, flag)
        # series too short by the truth: a confident wrong interval (not flagged, not
        # covering) is no more frequent over all of them than the nominal 5 %
        if n < 20 * tau and math.isfinite(cov):
            assert (1 - flag) * (1 - cov) <= 0.05, (n, tau, cov, flag)
    # the old plateau rule undercovers at the run lengths the engines give
    old_short = [r[5] for r in rows if r[0] <= 300 and r[1] >= 10]
    assert max(old_short) < 0.85


@pytest.mark.validate
def test_ratio_coverage_correlated_ar1():
    """mu = -<sxy> / <syy> from correlated AR(1) stresses (tau 20, correlation 0.7):
    the delta-method error on u covers the known ratio at 1000 and 4000 samples."""
    rng = np.random.default_rng(11)
    R0 = 0.3
    for n in (1000, 4000):
        a = _ar1(20.0, n, 400, rng)
        b = 0.7 * a + math.sqrt(1 - 0.49) * _ar1(20.0, n, 400, rng)
        syy = 1e4 * (1 + 0.08 * a)
        sxy = -R0 * 1e4 * (1 + 0.08 * b)
        hit = []
        for x, y in zip(sxy, syy):
            r, se, e = stats.ratio_mean(-x, y)
            if e.too_short:
                continue
            hit.append(abs(r - R0) <= student_t.ppf(0.975, e.n_eff - 1) * se)
        print(f"\nratio n={n}: coverage {np.mean(hit):.3f} over {len(hit)} series")
        assert len(hit) > 300 and 0.90 <= np.mean(hit) <= 0.98


# ---- replicas of one NSCD sample ------------------------------------------------

REPLICAS = 8
REPLICA_KEYS = ("mu", "mu_wall", "z", "sigma_yy", "phi", "gamma_dot_center", "z_raw")


@pytest.fixture(scope="module")
def replicas(tmp_path_factory):
    import nscd.simulation as sim
    from compare.analysis import summarize
    from xval.engine_api import RunOptions
    from xval.scene import load_scene

    from ..conftest import INPUTS

    out = []
    for k in range(REPLICAS):
        base = load_scene(INPUTS / "default_quick.toml")
        ie = base.loading.inertial_number * (1 + k * 1e-6)
        scene = load_scene(INPUTS / "default_quick.toml",
                           [f"loading.inertial_number={ie!r}", "run.strain=2.5",
                            "run.output_every=0.01", "run.steady_from=0.5",
                            "nscd.checkpoint_every=10"])
        d = tmp_path_factory.mktemp(f"rep{k}")
        res = sim.run(scene, d, RunOptions(quiet=True))
        out.append(summarize(d / "trajectory.h5", scene, res, "nscd"))
    return out


@pytest.mark.slow
def test_replica_spread_matches_reported_errors(replicas):
    """chi^2 = sum_r ((m_r - M) / err_r)^2 (M the weighted mean) follows chi^2(R - 1)
    when the errors are honest; p below 0.1 % means the errors are too small."""
    pooled, dof = 0.0, 0
    print()
    for key in REPLICA_KEYS:
        m = np.array([s[key] for s in replicas])
        e = np.array([s[key + "_err"] for s in replicas])
        ok = np.isfinite(m) & np.isfinite(e) & (e > 0)
        short = sum(key in s["too_short"] for s in replicas)
        if ok.sum() < 4:
            print(f"{key:18s} too short in {short} of {len(replicas)} runs: no check")
            continue
        w = 1 / e[ok] ** 2
        M = float(np.sum(w * m[ok]) / w.sum())
        c2 = float(np.sum(w * (m[ok] - M) ** 2))
        k = int(ok.sum()) - 1
        p = float(chi2.sf(c2, k))
        print(f"{key:18s} spread sd {np.std(m[ok], ddof=1):.4g}  mean err {np.mean(e[ok]):.4g}  "
              f"chi2 {c2:.2f} / {k}  p = {p:.3f}  (too short in {short})")
        assert p > 1e-3, key
        pooled += c2
        dof += k
    assert dof >= 2 * (REPLICAS - 1)
    p = float(chi2.sf(pooled, dof))
    print(f"pooled chi2 {pooled:.2f} / {dof}  p = {p:.3f}")
    assert p > 1e-3
    # contrast (not asserted): the old blocking error, from blocking_curves
    for key in ("phi", "z", "gamma_dot_center"):
        m = np.array([s[key] for s in replicas])
        e = np.array([s["blocking_curves"][key]["se"][s["blocking_curves"][key]["level"]]
                      for s in replicas])
        w = 1 / e ** 2
        c2 = float(np.sum(w * (m - np.sum(w * m) / w.sum()) ** 2))
        print(f"old blocking {key:18s} chi2 {c2:.2f} / {len(m) - 1}  "
              f"p = {float(chi2.sf(c2, len(m) - 1)):.2g}")
