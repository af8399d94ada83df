"""What a comparison may judge: quantities measured alike, pairs run like for like.

Two tables decide what enters the overall verdict of ``xval compare``:

* :data:`QUANTITY_KINDS`: per judged quantity, whether NSCD and MD define and
  measure it the same way ("alike") or not ("descriptive", with the reason).
  Descriptive quantities are shown side by side and never enter the overall
  verdict: the frame coordination z and z_raw count an NSCD contact when an
  impulse passed during the step but an MD contact only while it overlaps,
  so they depend on each method's time resolution (NSCD dt, MD contact time
  t_c; docs/spec/method.md §5); the coordination both methods measure alike
  is z_window (pairs that carried force within a fixed strain window).
* :func:`contact_physics` / :func:`unlike`: the contact physics each run
  really ran, read from its ``engine_physics`` (what the engine reports, not
  what the scene asked): restitution and how it is applied, rotational
  inertia, the normal damping law, and for MD against MD the tangential
  dashpot. A pair whose runs differ in any of these is *unlike*: its rows are
  labelled so and left out of the overall verdict unless the user asks for
  them (``xval compare --allow-unlike``).
"""
from __future__ import annotations

import math
from typing import Any

__all__ = ["ALIKE", "DESCRIPTIVE", "QUANTITY_KINDS", "kind_of", "counts_in_verdict",
           "contact_physics", "unlike"]

ALIKE, DESCRIPTIVE = "alike", "descriptive"

_Z_FRAME = ("an NSCD contact counts when an impulse passed during the step, an MD contact "
            "only while it overlaps: the frame coordination depends on NSCD's dt and MD's "
            "contact time t_c, not only on the packing; z_window is the coordination measured "
            "alike")

#: quantity -> (kind, why). Every quantity compare judges has an entry (a test checks it).
QUANTITY_KINDS: dict[str, tuple[str, str]] = {
    "mu": (ALIKE, "-<sigma_xy>/<sigma_yy> of the contact + kinetic stress over V = L h"),
    "mu_wall": (ALIKE, "the grains' forces on the top wall"),
    "phi": (ALIKE, "free-disk area of the central band"),
    "z": (DESCRIPTIVE, _Z_FRAME),
    "z_raw": (DESCRIPTIVE, _Z_FRAME),
    "z_window": (ALIKE, "pairs that carried force at some engine step within a fixed strain "
                        "window before each frame, rattlers removed"),
    "z_window_raw": (ALIKE, "as z_window, rattlers included"),
    "I_center": (ALIKE, "from the fitted central shear rate"),
    "gamma_dot_star_ratio": (ALIKE, "gammadot*/gamma_e of the sinh profile fit"),
    "xi_v": (ALIKE, "decay length of the sinh profile fit"),
    "v_x_profile_L2": (ALIKE, "L2 distance of the steady v_x / v_wall profiles"),
    "curve_mu_0": (ALIKE, "mu(I*) fit parameter"),
    "curve_mu_b": (ALIKE, "mu(I*) fit parameter"),
    "curve_mu_at_I": (ALIKE, "mu(I*) curves at the matched I*"),
    "curve_phi_0": (ALIKE, "phi(I*) fit parameter"),
    "curve_phi_a": (ALIKE, "phi(I*) fit parameter"),
    "curve_phi_at_I": (ALIKE, "phi(I*) curves at the matched I*"),
}


def kind_of(q: str) -> tuple[str, str]:
    """(kind, reason) of a quantity; an unknown one is descriptive (it must be declared)."""
    return QUANTITY_KINDS.get(q, (DESCRIPTIVE, "not declared in compare.likeness.QUANTITY_KINDS"))


def counts_in_verdict(q: str) -> bool:
    return kind_of(q)[0] == ALIKE


#: relative difference below which two restitutions / inertia factors are the same
_REL = 1e-6


def contact_physics(summary: dict[str, Any]) -> dict[str, Any]:
    """The contact physics a run ran, from its summary's ``engine_physics``.

    Returns:
        dict: ``restitution`` (the normal restitution every impact gets [-], NaN
        when unknown; None when the engine applies it only to some impacts),
        ``restitution_law`` ("size-independent" or "size-dependent"),
        ``inertia_factor`` (I / (m r^2) [-]), ``tangential_dashpot`` (MD only:
        the tangential damping ratio; None for NSCD), ``family`` ("nscd"/"md"),
        and ``notes`` (why a value is None).
    """
    ep = summary.get("engine_physics") or {}
    engine = str(summary.get("engine", ""))
    notes = []
    inertia = ep.get("inertia_factor")
    inertia = math.nan if inertia is None else float(inertia)
    if engine == "nscd" or "activation" in ep:
        e = ep.get("restitution")
        e = math.nan if e is None else float(e)
        if e > 0 and ep.get("activation") == "gap":
            notes.append(f"NSCD e = {e:g} only at contacts closed at the mid-step configuration, "
                         "0 at contacts closing within a step (nscd.activation = \"gap\"; "
                         "use \"closed\")")
            e = None
        return {"family": "nscd", "restitution": e, "restitution_law": "size-independent",
                "inertia_factor": inertia, "tangential_dashpot": None, "notes": notes}
    e = ep.get("e_target")
    e = math.nan if e is None else float(e)
    damping = str(ep.get("normal_damping", ""))
    law = "size-dependent" if "mass_velocity" in damping or "eta_n0 for every pair" in damping \
        else "size-independent"
    td = ep.get("tangential_damping_ratio")
    return {"family": "md", "restitution": e, "restitution_law": law, "inertia_factor": inertia,
            "tangential_dashpot": None if td is None else float(td), "notes": notes}


def _differ(x, y) -> bool:
    if x is None or y is None:
        return True
    if isinstance(x, str) or isinstance(y, str):
        return x != y
    if not (math.isfinite(x) and math.isfinite(y)):
        return False  # unknown on a side: not evidence of a difference (said elsewhere)
    return abs(x - y) > _REL * max(abs(x), abs(y), 1e-12)


def unlike(summary_a: dict[str, Any], summary_b: dict[str, Any]) -> list[str]:
    """Why two runs are not like for like (empty: they are), one phrase per difference."""
    a, b = contact_physics(summary_a), contact_physics(summary_b)
    ea, eb = str(summary_a.get("engine", "a")), str(summary_b.get("engine", "b"))
    out = []
    if a["restitution"] is None or b["restitution"] is None:
        out.extend(a["notes"] + b["notes"])
    elif _differ(a["restitution"], b["restitution"]):
        out.append(f"restitution {ea} {a['restitution']:g} vs {eb} {b['restitution']:g}")
    if a["restitution_law"] != b["restitution_law"]:
        out.append(f"restitution law {ea} {a['restitution_law']} vs {eb} {b['restitution_law']}")
    if _differ(a["inertia_factor"], b["inertia_factor"]):
        out.append(f"rotational inertia {ea} {a['inertia_factor']:g} m r^2 vs "
                   f"{eb} {b['inertia_factor']:g} m r^2")
    if a["family"] == b["family"] == "md" and _differ(a["tangential_dashpot"],
                                                       b["tangential_dashpot"]):
        out.append(f"tangential dashpot {ea} {a['tangential_dashpot']} vs "
                   f"{eb} {b['tangential_dashpot']}")
    return out
