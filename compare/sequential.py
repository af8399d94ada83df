"""Group-sequential equivalence: judge, extend the runs, judge again, with the error held.

Testing again after extending inconclusive runs (the natural loop of
``xval decide``) at the fixed 90 % interval each time passes a true difference
equal to the margin 12-17 % of the time after up to three extensions. The looks
here share the 5 % of each one-sided test by an alpha-spending function (Lan &
DeMets 1983): at information fraction t (the statistics so far over the most
planned, ``t = n_k / n_max``) the cumulative one-sided alpha spent is

* O'Brien–Fleming type: ``alpha(t) = 2 (1 - Phi(z_{1 - alpha/2} / sqrt(t)))``
  (little at early looks, nearly all of alpha at the last);
* Pocock type: ``alpha(t) = alpha ln(1 + (e - 1) t)``.

The boundary z_k of look k solves ``P(Z_1 < z_1, ..., Z_k < z_k) = 1 - alpha(t_k)``
for the score process of the difference (``corr(Z_i, Z_j) = sqrt(t_i / t_j)``,
t_i <= t_j; :func:`boundaries`, multivariate normal integrals). The TOST at look
k is the ordinary one (compare.verdict.equivalence) at the interval level
``1 - 2 (1 - Phi(z_k))``: **pass** when that interval lies inside the margin,
**fail** when it lies outside (the fail side spends its own alpha by the same
function), else **extend** by the factor that would decide at the measured
difference (Verdict.scale_to_decide, made at least :data:`MIN_STEP`, the total
capped at ``max_factor``) or stop **unreachable** when even ``max_factor``
would not. The last look (``t = 1``) spends what is left.

Measured (tests/validation/test_sequential.py; benchmarks/results/sequential_power.json):
AR(1) runs of both engines starting at 40 tau (margin 2.2 standard errors of
the difference at the first look), extended up to three times within 8x, 2000
trials per cell. False pass over all looks at a true difference of +-1 margin:
1.6 % / 1.5 % stopping when unreachable (the default), 3.9 % / 3.9 % extending
to the plan's end, 8.6 % for the old loop (90 % at every look). Pass rate at a
true difference of 0 / 0.5 / 0.75 margins: 82 / 46 / 14 % (stopping; 3.2x the
first look's statistics on average), 95 / 84 % (to the plan's end; 4.5x and
6.3x); fail at 1.5 margins 47 % (stopping).
"""
from __future__ import annotations

import math
from functools import lru_cache
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy import stats as sps
from scipy.optimize import brentq
from scipy.signal import fftconvolve

from .verdict import FAIL, PASS, Estimate, Verdict, equivalence

__all__ = ["Design", "spent", "boundaries", "look_level", "sequential_verdict", "Step",
           "next_step", "MIN_STEP", "KINDS"]

KINDS = ("obf", "pocock")
#: smallest extension factor of one step (a smaller one would add a look without information)
MIN_STEP = 1.5


@dataclass(frozen=True)
class Design:
    """A group-sequential plan.

    Attributes:
        looks (int): K, the most looks (the first judgement and up to K - 1 extensions).
        alpha (float): one-sided size of each of the two tests (0.05: TOST at 90 %).
        kind (str): "pocock" (the default: it leaves the early looks a real chance
            to decide; at t = 1/8 its one-sided level is 0.0097, O'Brien–Fleming's
            1e-8) or "obf".
        max_factor (float): the statistics at the last look over those of the first
            (the information at t = 1); extensions beyond it are "unreachable".
        stop_unreachable (bool): stop when the factor the measured difference needs is
            beyond the plan (saves the runs; the default); False extends to the plan's
            end instead (the measured difference is noisy at early looks: more power,
            the whole budget spent on differences that sit on the margin).
    """
    looks: int = 4
    alpha: float = 0.05
    kind: str = "pocock"
    max_factor: float = 8.0
    stop_unreachable: bool = True

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"Design.kind: {self.kind!r} is not one of {', '.join(KINDS)}")
        if not (self.looks >= 1 and 0 < self.alpha < 0.5 and self.max_factor >= 1):
            raise ValueError("Design: looks >= 1, 0 < alpha < 0.5, max_factor >= 1")


def spent(t: float, alpha: float, kind: str = "obf") -> float:
    """Cumulative one-sided alpha spent at information fraction t (module docstring)."""
    t = min(max(float(t), 0.0), 1.0)
    if t == 0.0:
        return 0.0
    if kind == "obf":
        return float(2.0 * sps.norm.sf(sps.norm.isf(alpha / 2.0) / math.sqrt(t)))
    if kind == "pocock":
        return float(alpha * math.log(1.0 + (math.e - 1.0) * t))
    raise ValueError(f"spent: unknown kind {kind!r}")


#: grid of the score process (Armitage-McPherson-Rowe recursion): spacing and half width
_H, _L = 0.002, 9.0


def boundaries(t: Sequence[float], alpha: float = 0.05, kind: str = "obf") -> list[float]:
    return list(_boundaries(tuple(float(x) for x in t), float(alpha), kind))


@lru_cache(maxsize=4096)
def _boundaries(t: tuple[float, ...], alpha: float, kind: str) -> tuple[float, ...]:
    """One-sided z boundaries at increasing information fractions t (the last may be 1).

    The score ``S_k = Z_k sqrt(t_k)`` is Brownian motion in t; the density of S_k on
    the paths that have not crossed is carried look to look on a grid (Armitage,
    McPherson & Rowe 1969) and each boundary solves ``P(no crossing up to k) =
    1 - alpha(t_k)`` (brentq). Lan-DeMets O'Brien-Fleming, one-sided 0.025 at four
    equal looks: 4.33, 2.96, 2.36, 2.01 (the published values).

    Raises:
        ValueError: fractions not increasing in (0, 1].
    """
    t = [float(x) for x in t]
    if not t or any(not 0 < x <= 1 for x in t) or any(b <= a for a, b in zip(t, t[1:])):
        raise ValueError(f"boundaries: fractions must increase in (0, 1], got {t}")
    x = np.arange(-_L, _L + _H / 2, _H)
    out: list[float] = [float(sps.norm.isf(spent(t[0], alpha, kind)))]
    f = sps.norm.pdf(x / math.sqrt(t[0])) / math.sqrt(t[0])  # density of S_1
    b = out[0] * math.sqrt(t[0])
    for k in range(1, len(t)):
        fm = np.where(x < b, f, 0.0) * _H  # mass of the paths still going on
        cont = float(fm.sum())
        target = 1.0 - spent(t[k], alpha, kind)
        sd = math.sqrt(t[k] - t[k - 1])
        if cont - target <= 1e-10:  # nothing left to spend at this look
            out.append(math.inf)
            b = math.inf
        else:
            def below(c):
                return float(np.sum(fm * sps.norm.cdf((c * math.sqrt(t[k]) - x) / sd))) - target
            z = float(brentq(below, -3.0, 15.0, xtol=1e-7))
            out.append(z)
            b = z * math.sqrt(t[k])
        if k + 1 < len(t):  # density of S_k of the paths still going on, for the next look
            sd_next = math.sqrt(t[k] - t[k - 1])
            kern = sps.norm.pdf(np.arange(-len(x) + 1, len(x)) * _H / sd_next) / sd_next
            f = fftconvolve(fm, kern)[len(x) - 1: 2 * len(x) - 1]
    return tuple(out)


def look_level(design: Design, fractions: Sequence[float]) -> float:
    """Interval level of the TOST at the last of the looks so far.

    Args:
        design: the plan.
        fractions: information fraction of every look so far (statistics over
            ``max_factor`` x those of the first look; the design's last look is 1).
    """
    fr = list(fractions)
    if len(fr) >= design.looks:
        fr = fr[: design.looks - 1] + [1.0]
    fr = [min(x, 1.0) for x in fr]
    if any(b <= a for a, b in zip(fr, fr[1:])):
        raise ValueError(f"look_level: the looks' fractions must increase, got {fr}")
    z = boundaries(fr, design.alpha, design.kind)[-1]
    return 1.0 - 2.0 * float(sps.norm.sf(z)) if math.isfinite(z) else 1.0 - 1e-12


def sequential_verdict(a: Estimate, b: Estimate, margin: float, design: Design,
                       fractions: Sequence[float], quantity: str = "") -> Verdict:
    """The verdict at the latest look: compare.verdict.equivalence at the boundary's level."""
    level = look_level(design, fractions)
    v = equivalence(a, b, margin, level, quantity)
    k = len(fractions)
    return Verdict(**{**v.to_dict(), "ci": v.ci,
                      "reason": f"look {min(k, design.looks)} of {design.looks} "
                                f"({design.kind} spending, interval level {level:.4g}): {v.reason}"})


@dataclass(frozen=True)
class Step:
    """What to do after a look.

    Attributes:
        action (str): "pass", "fail" (decided), "extend", or "stop" (the last look
            was inconclusive, or the factor needed is beyond ``max_factor``).
        factor (float): multiply the statistics (strain of the steady window, or
            sample pairs) by this (1 unless "extend").
        reachable (bool): False when the difference sits so close to the margin
            that ``max_factor`` would not decide it.
        reason (str): one line.
    """
    action: str
    factor: float
    reachable: bool
    reason: str


def next_step(v: Verdict, design: Design, fractions: Sequence[float]) -> Step:
    """Decide, extend or stop after the look whose verdict is v.

    The factor is the verdict's ``scale_to_decide`` (the statistics that would
    decide at the measured difference and scatter, at the next look's level
    roughly), at least :data:`MIN_STEP`, and such that the total stays within
    ``max_factor`` of the first look's statistics.
    """
    if v.status in (PASS, FAIL):
        return Step(v.status, 1.0, True, v.reason)
    k = len(fractions)
    now = fractions[-1] * design.max_factor  # statistics so far over the first look's
    room = design.max_factor / now
    if k >= design.looks:
        return Step("stop", 1.0, False, f"inconclusive at the last of {design.looks} looks")
    if room < MIN_STEP:
        return Step("stop", 1.0, False, f"inconclusive with the planned statistics spent "
                                        f"({design.max_factor:g}x the first look's)")
    f = v.scale_to_decide
    if math.isfinite(v.diff) and (not math.isfinite(v.diff_err) or v.cause == "not stationary"):
        f = min(2.0, room)
        why = "not stationary" if v.cause == "not stationary" else "too short for an honest error"
        return Step("extend", f, True, f"{why}: extend {f:.3g}x")
    if not math.isfinite(f) or f > room * (1 + 1e-9):
        why = (f"not reachable: deciding needs about {f:.3g}x the statistics, "
               f"{room:.3g}x are left in the plan ({design.max_factor:g}x the first look's)")
        if design.stop_unreachable or not math.isfinite(f):
            return Step("stop", 1.0, False, why)
        return Step("extend", room, False, why + f"; extending {room:.3g}x to the plan's end")
    # the factor rounded up to a quarter (runs are extended by plain factors; the
    # looks' fractions then repeat, and their boundaries are cached)
    f = min(math.ceil(max(f, MIN_STEP) * 4.0 - 1e-9) / 4.0, room)
    return Step("extend", f, True, f"extend the statistics {f:.3g}x (look {k + 1} of {design.looks})")
