"""Velocity profiles of two runs compared as one number: an L2 distance with a block-bootstrap error.

The comparison reads per-frame layer sums (bins of d/2: grains' mass and x
momentum per bin, every steady frame) on the common coordinate of
``/profiles`` (``y_scaled = (y - y_c) / d``, ``v_x / v_wall``), from a run's
trajectory (``/profiles/frame_layer_mass``, ``frame_layer_momentum``; for a
run analysed before those were stored, recomputed from its frames on the
stored bins) or from a stored reference (``profiles.frame_layers``).

**Distance** (:func:`profile_l2`): on the bins of run b (the reference) that
hold grains in both runs, with run a's profile interpolated linearly onto
them, ``L2 = sqrt(mean_k (v_a,k - v_b,k)^2)`` of the window profiles
``v_k = sum_f p_f,k / (sum_f m_f,k v_wall)``. Noise alone makes that positive
(a run's profile error enters squared), so the tested quantity is the
debiased square ``Q = mean_k [(v_a,k - v_b,k)^2 - var_a,k - var_b,k]``, an
unbiased estimate of the true squared distance; ``L2 = sqrt(max(Q, 0))`` is
reported, ``L2_raw`` and the noise floor ``sqrt(mean_k (var_a,k +
var_b,k))`` beside it.

**Folding** (``fold=True``, for a symmetric cell: counter-moving walls, no
gravity): the expected profile of such a cell is odd about its centre,
``v(-y) = -v(y)``, in every method, so the expected difference is odd too and
its L2 equals the L2 of its odd part. The distance is then computed on the odd
parts ``(v(y) - v(-y)) / 2`` of both profiles (bins whose mirror lies inside
the range): the even part of a run's profile (a plug drift of the bulk when one
wall slips more than the other, 0.15 v_wall RMS between samples at strain 9,
zero mean) is noise that cannot bias the distance but dominates its error. The
removed even part of the difference is kept (``even_rms``) for the report.

**Error**: a moving-block bootstrap over frames (Kuensch 1989), each run on
its own (the runs are independent): blocks of ``BLOCK_TAU_FACTOR`` (5) times
the run's profile correlation time (the median over bins of the integrated
autocorrelation time of the per-bin ratio series, as the profile fits' block
jackknife uses), drawn with replacement to the run's length.
``var_*,k`` are the bootstrap variances of each bin's window profile; the
error of Q is the bootstrap standard deviation of the raw squared distance;
``Q_neff`` is the smaller run's number of independent blocks (frames / block
length), so the t interval has ``Q_neff - 1`` degrees of freedom. Fewer than
``MIN_BLOCKS`` blocks: no error (NaN, the reason in ``status``).

**Verdict** (:func:`l2_verdict`): the TOST logic of
:func:`compare.verdict.equivalence` on Q with the margin ``Delta^2``,
reported on the L2 scale (signed square roots of the difference and its
interval, margin Delta): pass when the whole interval of Q lies below
``Delta^2``, fail when it lies above, inconclusive otherwise. The per-bin
differences ``v_a - v_b`` and their bootstrap errors are returned for the
report (shown, not tested).
"""
from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .verdict import INCONCLUSIVE, Estimate, Verdict, equivalence

__all__ = ["LayerFrames", "load_layer_frames", "layer_frames_from_reference", "pack_layer_frames",
           "profile_l2", "l2_verdict", "mean_l2", "BLOCK_TAU_FACTOR", "MIN_BLOCKS", "N_BOOT"]

#: block length of the bootstrap in profile correlation times (the fits' jackknife uses the same)
BLOCK_TAU_FACTOR = 5.0
#: fewest independent blocks for a bootstrap error
MIN_BLOCKS = 5
#: bootstrap replicates
N_BOOT = 400
#: a bin enters the distance when its window mass is at least this fraction of the median bin's
MIN_BIN_MASS = 0.1


@dataclass(frozen=True)
class LayerFrames:
    """Per-frame layer sums of one run's steady window on the common coordinate.

    Attributes:
        y_scaled ((B,) float64): bin centres (y - y_c) / d [-].
        mass ((F, B) float64): grains' mass per bin and frame (any unit: only ratios enter).
        momentum ((F, B) float64): sum of m v_x per bin and frame, same mass unit times [m/s].
        v_wall (float): the top wall's speed [m/s].
        strain ((F,) float64): strain of each frame [-].
        source (str): where the sums came from (for the report).
    """
    y_scaled: np.ndarray
    mass: np.ndarray
    momentum: np.ndarray
    v_wall: float
    strain: np.ndarray
    source: str = ""

    @property
    def n_frames(self) -> int:
        return int(self.mass.shape[0])

    def profile(self, rows: np.ndarray | None = None) -> np.ndarray:
        """v_x / v_wall per bin of the frames ``rows`` (all when None); NaN in empty bins."""
        m = self.mass if rows is None else self.mass[rows]
        p = self.momentum if rows is None else self.momentum[rows]
        sm = m.sum(axis=0)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(sm > 0, p.sum(axis=0) / (sm * self.v_wall), np.nan)

    def tau_frames(self, bins: np.ndarray) -> float:
        """Median over ``bins`` of the per-bin integrated autocorrelation time [frames] (>= 1)."""
        from .fits import layer_profile
        _, _, neff = layer_profile(self.momentum[:, bins], self.mass[:, bins])
        ok = np.isfinite(neff) & (neff > 0)
        if not ok.any():
            return math.nan
        return max(1.0, float(np.median(self.n_frames / neff[ok])))


# --------------------------------------------------------------------------
# loading
# --------------------------------------------------------------------------

def _attrs(group) -> dict[str, Any]:
    out = {}
    for k, v in group.attrs.items():
        try:
            out[k] = json.loads(v)
        except (TypeError, ValueError):
            out[k] = v
    return out


def load_layer_frames(path: str | Path) -> tuple[LayerFrames | None, str]:
    """The steady window's per-frame layer sums of a run, or None and why not.

    Args:
        path: a run directory (``trajectory.h5``) or a run kept in a stored
            reference (``.../reference.json#label``).

    Returns:
        tuple: (LayerFrames or None, "" or the reason it is None).
    """
    if "#" in str(path):
        file, _, label = str(path).partition("#")
        try:
            doc = json.loads(Path(file).read_text())
        except (OSError, json.JSONDecodeError) as e:
            return None, f"{file}: unreadable ({e})"
        for r in doc.get("runs", []):
            if r.get("label") == label:
                return layer_frames_from_reference((r.get("profiles") or {}).get("frame_layers"))
        return None, f"{file}: no run {label!r}"
    from xval.trajectory import TrajectoryError, open_trajectory
    p = Path(path) / "trajectory.h5"
    if not p.exists():
        return None, "no trajectory.h5 (summaries only)"
    try:
        with open_trajectory(p, allow_incomplete=True) as t:
            if "profiles" not in t.f or "y_scaled" not in t.f["profiles"]:
                return None, "no /profiles with the common coordinate (run analysed before they existed)"
            g = t.f["profiles"]
            at = _attrs(g)
            if not at.get("steady"):
                return None, "not steady"
            start = at.get("steady_from")
            v_wall = at.get("v_wall")
            if start is None or not v_wall:
                return None, "no steady start or wall speed in /profiles"
            ys = g["y_scaled"][()]
            strain = g["frame_strain"][()]
            win = strain >= float(start)
            if "frame_layer_mass" in g and "frame_layer_momentum" in g:
                m = g["frame_layer_mass"][()][win]
                px = g["frame_layer_momentum"][()][win]
                src = f"{p}: /profiles/frame_layer_*"
            else:  # analysed before the per-frame sums were stored: bin the frames again
                m, px = _bin_frames(t, g["layer_y"][()], float(at["layer_width"]), win)
                src = f"{p}: recomputed from the frames on the stored bins"
            return LayerFrames(ys, m, px, float(v_wall), strain[win], src), ""
    except (TrajectoryError, OSError, KeyError) as e:
        return None, f"{p}: {e}"


def _bin_frames(t, layer_y: np.ndarray, width: float, win: np.ndarray):
    """Per-frame mass and momentum per bin of the shear frames selected by ``win``.

    The bins are the stored ones (centres ``layer_y``, width ``width``), the
    grains' masses ``pi r^2`` (the density cancels in v_x = p / m).
    """
    from xval.trajectory import STAGE_SHEAR
    from .coarse import layer_mean
    edges = np.append(layer_y - 0.5 * width, layer_y[-1] + 0.5 * width)
    r = np.asarray(t.radius[: t.n_grains], np.float64)
    mass = math.pi * r * r
    idx = np.nonzero(np.asarray(t.stage) == STAGE_SHEAR)[0][win]
    m = np.empty((len(idx), len(layer_y)))
    px = np.empty_like(m)
    g = t.f["particles/grains"]
    for q, k in enumerate(idx):
        pos = g["position/value"][k]
        vel = g["velocity/value"][k]
        lv, lm = layer_mean(edges, pos[:, 1], vel[:, 0], mass)
        m[q], px[q] = lm, np.nan_to_num(lv) * lm
    return m, px


def _sig(a: np.ndarray, digits: int = 6) -> list:
    """Nested lists with ``digits`` significant digits, None for NaN (compact JSON)."""
    a = np.asarray(a, np.float64)
    if a.ndim > 1:
        return [_sig(r, digits) for r in a]
    return [None if not math.isfinite(x) else float(f"{x:.{digits}g}") for x in a]


def pack_layer_frames(lf: LayerFrames) -> dict[str, Any]:
    """A stored reference's ``frame_layers`` entry (6 significant digits; mass per frame
    normalised by the frame's total, so the numbers are O(1))."""
    tot = lf.mass.sum(axis=1, keepdims=True)
    tot = np.where(tot > 0, tot, 1.0)
    return {"y_scaled": _sig(lf.y_scaled), "strain": _sig(lf.strain), "v_wall": lf.v_wall,
            "mass": _sig(lf.mass / tot), "momentum": _sig(lf.momentum / tot)}


def layer_frames_from_reference(fl: dict[str, Any] | None) -> tuple[LayerFrames | None, str]:
    """Inverse of :func:`pack_layer_frames` (None and a reason when the entry is absent)."""
    if not fl:
        return None, "the stored reference has no per-frame layer profiles (regenerate it: scripts/make_reference.py)"

    def arr(k):
        return np.array([[np.nan if v is None else v for v in row] for row in fl[k]], np.float64) \
            if isinstance(fl[k][0], list) else np.array([np.nan if v is None else v for v in fl[k]])
    m = np.nan_to_num(arr("mass"))
    return LayerFrames(arr("y_scaled"), m, np.nan_to_num(arr("momentum")), float(fl["v_wall"]),
                       arr("strain"), "stored reference"), ""


# --------------------------------------------------------------------------
# the distance
# --------------------------------------------------------------------------

def _boot_profiles(rng, lf: LayerFrames, bins: np.ndarray, blen: int, n_boot: int) -> np.ndarray:
    """(n_boot, len(bins)) window profiles of moving-block bootstrap resamples.

    Each resample is ``round(n / blen)`` blocks of ``blen`` consecutive frames with
    starts drawn uniformly; block sums come from cumulative sums, so a resample
    costs one sum over its blocks.
    """
    n = lf.n_frames
    nblk = max(1, int(round(n / blen)))
    m = np.vstack([np.zeros(len(bins)), np.cumsum(lf.mass[:, bins], axis=0)])
    p = np.vstack([np.zeros(len(bins)), np.cumsum(lf.momentum[:, bins], axis=0)])
    bm, bp = m[blen:] - m[:-blen], p[blen:] - p[:-blen]       # (n - blen + 1, k) block sums
    starts = rng.integers(0, n - blen + 1, size=(n_boot, nblk))
    sm, sp = bm[starts].sum(axis=1), bp[starts].sum(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(sm > 0, sp / (sm * lf.v_wall), np.nan)


def _used_bins(lf: LayerFrames) -> np.ndarray:
    tm = lf.mass.sum(axis=0)
    pos = tm[tm > 0]
    if not len(pos):
        return np.zeros(len(tm), bool)
    return tm >= MIN_BIN_MASS * float(np.median(pos))


def _fold_matrix(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(keep, F): the bins of ``y`` whose mirror -y lies in y's range, and the matrix F
    (keep.sum(), len(y)) giving the odd part ``(v(y) - v(-y)) / 2`` there (v(-y) by linear
    interpolation on y, which must be increasing)."""
    keep = (-y >= y[0]) & (-y <= y[-1])
    yk = y[keep]
    pos = np.clip(np.searchsorted(y, -yk, side="right") - 1, 0, len(y) - 2)
    t = (-yk - y[pos]) / (y[pos + 1] - y[pos])
    R = np.zeros((len(yk), len(y)))
    R[np.arange(len(yk)), pos] = 1.0 - t
    R[np.arange(len(yk)), pos + 1] = t
    eye = np.zeros((len(yk), len(y)))
    eye[np.arange(len(yk)), np.nonzero(keep)[0]] = 1.0
    return keep, 0.5 * (eye - R)


def profile_l2(a: LayerFrames, b: LayerFrames, n_boot: int = N_BOOT, seed: int = 0,
               fold: bool = False) -> dict[str, Any]:
    """L2 distance of two runs' v_x / v_wall profiles with its block-bootstrap error (module docstring).

    Args:
        a (LayerFrames): the tested run (interpolated onto b's bins).
        b (LayerFrames): the reference run.
        n_boot (int): bootstrap replicates.
        seed (int): random seed of the resampling (results are reproducible).
        fold (bool): compare the odd parts about the centre (a symmetric cell: module docstring).

    Returns:
        dict: ``L2``, ``L2_raw``, ``noise_floor``, ``Q`` (debiased squared
        distance), ``Q_err``, ``Q_neff``, ``y_scaled`` (the bins used),
        ``diff`` (v_a - v_b per bin), ``diff_err``, ``tau_frames`` and
        ``block_frames`` per run, ``n_frames``, ``status`` ("ok" or why the
        error is missing).
    """
    ua, ub = _used_bins(a), _used_bins(b)
    ya, yb = a.y_scaled, b.y_scaled
    out: dict[str, Any] = {"L2": math.nan, "L2_raw": math.nan, "noise_floor": math.nan,
                           "Q": math.nan, "Q_err": math.nan, "Q_neff": math.nan, "y_scaled": [],
                           "diff": [], "diff_err": [], "n_bins": 0, "n_frames": [a.n_frames, b.n_frames],
                           "tau_frames": [math.nan, math.nan], "block_frames": [0, 0],
                           "n_boot": n_boot, "folded": bool(fold), "even_rms": math.nan, "status": ""}
    okA = ua & np.isfinite(ya)
    if okA.sum() < 2 or not ub.any():
        out["status"] = "too few bins with grains"
        return out
    lo, hi = float(np.min(ya[okA])), float(np.max(ya[okA]))
    sel = ub & np.isfinite(yb) & (yb >= lo) & (yb <= hi)
    if sel.sum() < 3:
        out["status"] = "the profiles share fewer than 3 bins"
        return out
    # a's bins around each of b's bins: interpolation weights on a's used bins
    ia = np.nonzero(okA)[0]
    order = ia[np.argsort(ya[ia])]
    yq = yb[sel]
    # linear interpolation as a matrix W (k, len(order)): v_a(yq) = W @ v_a[order]
    xs = ya[order]
    pos = np.clip(np.searchsorted(xs, yq, side="right") - 1, 0, len(xs) - 2)
    t = (yq - xs[pos]) / (xs[pos + 1] - xs[pos])
    W = np.zeros((len(yq), len(xs)))
    W[np.arange(len(yq)), pos] = 1.0 - t
    W[np.arange(len(yq)), pos + 1] = t

    def interp(v):  # (..., len(order)) -> (..., k)
        return v @ W.T
    va = interp(a.profile()[order])
    vb = b.profile()[np.nonzero(sel)[0]]
    d = va - vb
    F = None
    if fold:
        ord_q = np.argsort(yq)
        keep, F0 = _fold_matrix(yq[ord_q])
        if keep.sum() < 3:
            out["status"] = "fewer than 3 bins have their mirror inside the profile (no fold possible)"
            return out
        # F acts on values in yq's own order
        F = np.zeros((F0.shape[0], len(yq)))
        F[:, ord_q] = F0
        ev = d[ord_q][keep] - F @ d  # the even part of the difference, removed
        out["even_rms"] = float(np.sqrt(np.mean(ev ** 2)))
        d = F @ d
        yq = yq[ord_q][keep]
    out.update(y_scaled=yq.tolist(), n_bins=len(d), diff=d.tolist(),
               L2_raw=float(np.sqrt(np.mean(d ** 2))))
    taus, blens, nblk = [], [], []
    for lf, bins in ((a, order), (b, np.nonzero(sel)[0])):
        tau = lf.tau_frames(bins)
        tau = 1.0 if not math.isfinite(tau) else tau
        bl = max(1, int(math.ceil(BLOCK_TAU_FACTOR * tau)))
        taus.append(tau)
        blens.append(bl)
        nblk.append(lf.n_frames / bl)
    out.update(tau_frames=taus, block_frames=blens)
    if min(nblk) < MIN_BLOCKS:
        out["status"] = (f"too short for a bootstrap error: {min(nblk):.1f} < {MIN_BLOCKS} blocks of "
                         f"{BLOCK_TAU_FACTOR:g} tau (tau {max(taus):.3g} frames; L2_raw "
                         f"{out['L2_raw']:.3g}, noise not removed)")
        out["diff_err"] = [math.nan] * len(d)
        return out
    rng = np.random.default_rng(seed)
    ba = interp(_boot_profiles(rng, a, order, blens[0], n_boot))
    bb = _boot_profiles(rng, b, np.nonzero(sel)[0], blens[1], n_boot)
    if F is not None:
        ba, bb = ba @ F.T, bb @ F.T
    with np.errstate(invalid="ignore"):
        var = np.nanvar(ba, axis=0, ddof=1) + np.nanvar(bb, axis=0, ddof=1)
        d2 = np.nanmean((ba - bb) ** 2, axis=1)
    q = float(np.mean(d ** 2 - var))
    out.update(Q=q, Q_err=float(np.std(d2[np.isfinite(d2)], ddof=1)), Q_neff=float(min(nblk)),
               L2=math.sqrt(max(q, 0.0)), noise_floor=float(np.sqrt(np.mean(var))),
               diff_err=np.sqrt(var).tolist(), status="ok")
    return out


def mean_l2(results: list[dict[str, Any]]) -> tuple[Estimate, dict[str, Any]]:
    """Mean debiased squared distance over the samples of one point, with its error.

    Samples without an error are left out (counted); the count is Welch-Satterthwaite's.
    """
    use = [r for r in results if math.isfinite(r.get("Q", math.nan)) and math.isfinite(r.get("Q_err", math.nan))]
    info = {"n_samples": len(use), "dropped_samples": len(results) - len(use),
            "reasons": sorted({r.get("status", "") for r in results if r not in use})}
    if not use:
        return Estimate(math.nan, math.nan, math.nan), info
    n = len(use)
    w = np.array([r["Q_err"] ** 2 for r in use]) / n ** 2
    dof = np.array([r["Q_neff"] - 1.0 for r in use])
    var = float(w.sum())
    den = float(np.sum(w * w / dof)) if np.all(dof > 0) else math.nan
    neff = (var * var / den + 1.0) if den and den > 0 else math.nan
    return Estimate(float(np.mean([r["Q"] for r in use])), math.sqrt(var), neff), info


def _ssqrt(x: float) -> float:
    return math.copysign(math.sqrt(abs(x)), x) if math.isfinite(x) else math.nan


def l2_verdict(q: Estimate, margin: float, level: float = 0.90,
               quantity: str = "v_x_profile_L2", reason: str = "") -> Verdict:
    """TOST on the debiased squared distance Q against ``margin^2``, reported on the L2 scale.

    Args:
        q (Estimate): Q with its error and effective count (:func:`mean_l2`).
        margin (float): Delta, the margin of L2 (v_x / v_wall units, RMS over bins).
        level (float): confidence level.
        quantity (str): the name in the table.
        reason (str): why Q is missing, for an inconclusive verdict.

    Returns:
        Verdict: diff = sqrt(max(Q, 0)) signed, ci the signed square roots of
        Q's interval, margin Delta; status and scale_to_decide from the test on Q.
    """
    if not math.isfinite(q.value):
        return Verdict(quantity, INCONCLUSIVE, math.nan, math.nan, math.nan, (math.nan, math.nan),
                       margin, level, math.inf, reason or "no profile distance")
    v = equivalence(q, Estimate(0.0, 0.0, math.inf), margin * margin, level, quantity=quantity)
    lo, hi = (_ssqrt(c) for c in v.ci)
    why = {"pass": f"L2 CI{level:.0%} [{lo:.3g}, {hi:.3g}] below {margin:.3g}",
           "fail": f"L2 CI{level:.0%} [{lo:.3g}, {hi:.3g}] above {margin:.3g}"}.get(v.status)
    if why is None:
        why = (f"L2 CI{level:.0%} [{lo:.3g}, {hi:.3g}] straddles {margin:.3g}"
               + (f"; about {max(v.scale_to_decide, 1.5):.2g}x the strain would decide it"
                  if math.isfinite(v.scale_to_decide) else "; no honest error"))
    # the interval's half-width on the L2 scale in units of its t quantile: an "error" of L2
    t = (v.ci[1] - v.ci[0]) / (2.0 * q.err) if q.err > 0 and math.isfinite(v.ci[0]) else math.nan
    se = 0.5 * (hi - lo) / t if math.isfinite(t) and t > 0 else math.nan
    # every other field (p_pass, p_fail for Holm, reachable, cause) stays the test's on Q
    return dataclasses.replace(v, diff=_ssqrt(q.value), diff_err=se, ci=(lo, hi), margin=margin,
                               reason=why + " (test on the debiased L2^2, block bootstrap)")


def scatter_l2(results: list[dict[str, Any]], min_samples: int = 3) -> tuple[Estimate, dict[str, Any]]:
    """Debiased squared profile distance from the scatter of the samples' paired differences.

    For runs too short for a bootstrap error (the profiles are correlated over
    0.1-2 strain), the samples of one point still give an honest error: with
    Delta_s(y) the paired profile difference of sample s (interpolated onto the
    first sample's bins over the range every sample covers), D(y) its mean over
    the S samples and s^2(y) its sample variance, ``Q = mean_y (D^2 - s^2 / S)``
    is unbiased for the squared L2 of the expected difference whatever each
    run's noise (it cancels in the scatter, as in the scalar paired test), and
    its error is the jackknife over samples (S - 1 degrees of freedom).

    Returns:
        (Estimate, info): Q with its error and count S; NaN below ``min_samples``
        samples with a difference profile.
    """
    use = [r for r in results if len(r.get("diff") or []) >= 3 and len(r.get("y_scaled") or []) >= 3]
    info = {"n_samples": len(use), "dropped_samples": len(results) - len(use), "reasons": []}
    S = len(use)
    if S < min_samples:
        info["reasons"] = [f"{S} sample(s) with a profile difference, {min_samples} needed for their scatter"]
        return Estimate(math.nan, math.nan, math.nan), info
    lo = max(float(np.min(r["y_scaled"])) for r in use)
    hi = min(float(np.max(r["y_scaled"])) for r in use)
    y0 = np.asarray(use[0]["y_scaled"], np.float64)
    grid = y0[(y0 >= lo) & (y0 <= hi)]
    if len(grid) < 3:
        info["reasons"] = ["the samples' profiles share fewer than 3 bins"]
        return Estimate(math.nan, math.nan, math.nan), info
    D = np.array([np.interp(grid, np.asarray(r["y_scaled"], np.float64), np.asarray(r["diff"], np.float64))
                  for r in use])  # (S, B)

    def q_of(x: np.ndarray) -> float:
        n = len(x)
        return float(np.mean(x.mean(axis=0) ** 2 - x.var(axis=0, ddof=1) / n))
    q = q_of(D)
    jack = np.array([q_of(np.delete(D, s, axis=0)) for s in range(S)]) if S >= 3 else np.array([q])
    se = float(math.sqrt((S - 1) / S * np.sum((jack - jack.mean()) ** 2)))
    info.update(n_bins=int(len(grid)), y_scaled=grid.tolist(), mean_diff=D.mean(axis=0).tolist())
    return Estimate(q, se, float(S), float(S - 1)), info
