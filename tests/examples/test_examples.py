"""The teaching examples (examples/, docs/teaching.md) at reduced size, each asserting its physics.

Every example runs once per module (``run(tmp, quick=True)``, real engines: the NSCD
kernels and the PyPI LAMMPS); the tests read its returned numbers. Default tier.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from md_reference.probes import lammps_available

pytestmark = [pytest.mark.needs_lammps,
              pytest.mark.skipif(not lammps_available(), reason="PyPI lammps (with mpich) not importable")]

RHO, G = 2900.0, 9.81


@pytest.fixture(scope="module")
def ex1(tmp_path_factory):
    from examples import ex1_collision
    return ex1_collision.run(tmp_path_factory.mktemp("ex1"), quick=True)


@pytest.fixture(scope="module")
def ex2(tmp_path_factory):
    from examples import ex2_contact_laws
    return ex2_contact_laws.run(tmp_path_factory.mktemp("ex2"), quick=True)


@pytest.fixture(scope="module")
def ex3(tmp_path_factory):
    from examples import ex3_indeterminacy
    return ex3_indeterminacy.run(tmp_path_factory.mktemp("ex3"), quick=True)


@pytest.fixture(scope="module")
def ex4(tmp_path_factory):
    from examples import ex4_dt_stiffness
    return ex4_dt_stiffness.run(tmp_path_factory.mktemp("ex4"), quick=True)


@pytest.fixture(scope="module")
def ex5(tmp_path_factory):
    from examples import ex5_dense_flow
    return ex5_dense_flow.run(tmp_path_factory.mktemp("ex5"), quick=True)


def _figure(res):
    p = Path(res["figure"])
    assert p.exists() and p.stat().st_size > 20_000


# --------------------------------------------------------------------------- 1: one collision
def test_md_impulse_converges_to_the_nscd_impulse_as_kappa_grows(ex1):
    """Disk on a support under gravity: the MD impulse exceeds the rigid one by about
    gravity's impulse m g t_c, which falls as kappa^-1/2 (a factor 3-6 per decade)."""
    err = ex1["J_rel_err"]
    assert all(a > b for a, b in zip(err, err[1:])), err
    for a, b in zip(err, err[1:]):
        assert 2.5 < a / b < 6.0, err
    assert err[-1] < 0.012
    tc = ex1["t_c"]
    for a, b in zip(tc, tc[1:]):   # t_c ~ kappa^-1/2
        assert a / b == pytest.approx(math.sqrt(10.0), rel=0.06)
    m = RHO * math.pi * 0.0075 ** 2
    # NSCD: one impulse, the closed form's up to gravity's impulse over one step
    assert abs(ex1["J_nscd"] - ex1["J_exact"]) <= m * G * ex1["nscd_dt"]
    assert ex1["e_md_head_on"][-1] == pytest.approx(0.5, rel=0.03)
    _figure(ex1)


def test_oblique_impacts_nscd_closed_form_md_tangential_elasticity(ex1):
    """NSCD = Newton + Coulomb closed form; MD's rebound spin differs where the rigid law
    sticks (the tangential spring returns energy) and is close where it slides."""
    V = 0.1
    for r in ex1["oblique"]:
        assert np.allclose(r["v_nscd"], r["v_exact"], atol=2e-3 * V)
        assert r["w_nscd"] == pytest.approx(r["w_exact"], rel=1e-3)
    stick = [r for r in ex1["oblique"] if r["stick"]]
    slide = [r for r in ex1["oblique"] if not r["stick"]]
    assert stick and slide
    for r in stick:
        assert abs(r["w_md"] / r["w_exact"] - 1) > 0.2, r
    for r in slide:
        assert abs(r["w_md"] / r["w_exact"] - 1) < 0.1, r


def test_restitution_is_an_input_in_nscd_and_a_calibrated_output_in_md(ex1):
    for e, rows in ex1["restitution"].items():
        for r in rows:
            assert r["e_nscd"] == pytest.approx(float(e), abs=1e-9)
            assert r["e_md"] == pytest.approx(float(e), rel=0.05), r


# --------------------------------------------------------------------------- 2: contact laws
def test_md_normal_law_is_a_spring_tending_to_signorini(ex2):
    for r in ex2["normal"]:
        assert r["slope"] == pytest.approx(r["k_n"], rel=5e-3)
        assert r["force_at_open_gap_max"] == 0.0
        assert r["max_force_per_sigma_d"] == pytest.approx(5.0, rel=0.1)
    # the overlap at a given force falls as 1 / kappa
    ok = [r["overlap_at_fmax_per_d"] * r["kappa"] for r in ex2["normal"]]
    assert max(ok) / min(ok) < 1.03
    _figure(ex2)


def test_md_tangential_law_is_elastic_then_coulomb_with_hysteresis(ex2):
    t = ex2["tangential"]
    assert t["slope"] == pytest.approx(t["k_t"], rel=0.02)
    assert t["plateau_over_mu_fn"] == pytest.approx(1.0, abs=1e-6)
    assert t["normal_force_spread"] < 1e-6 * t["normal_force"]
    # back at zero displacement after a loop the force is the full cap: history, not a function
    assert abs(t["force_at_zero_slip_after_reversal"]) == pytest.approx(t["mu"] * t["normal_force"], rel=0.01)


def test_nscd_graphs_are_signorini_and_coulomb(ex2):
    s, c = ex2["signorini"], ex2["coulomb"]
    assert s["min_un"] >= -1e-12 and s["min_rn"] >= 0.0 and s["max_complementarity"] < 1e-12
    assert c["max_cone_excess"] <= 1e-12 and c["stick_count"] > 5 and c["slide_sign_ok"]


# --------------------------------------------------------------------------- 3: indeterminacy
def test_nscd_force_sets_spread_on_the_admissible_set_with_the_same_resultant(ex3):
    W = ex3["weight_disk"]
    lo, hi = ex3["segment"]
    mu, a = 0.29, 0.5
    T1 = []
    for r in ex3["two_supports_nscd"]:
        assert r["support_force"][0] == pytest.approx(0.0, abs=1e-9 * W)
        assert r["support_force"][1] == pytest.approx(W, rel=1e-9)
        assert r["max_speed"] < 1e-12
        N, T = r["N"], r["T"]
        assert N[0] == pytest.approx(N[1], abs=1e-9 * W)
        assert T[0] == pytest.approx(-T[1], abs=1e-9 * W)       # torque balance
        assert N[0] == pytest.approx(W / (2 * math.cos(a)) + T[0] * math.tan(a), abs=1e-9 * W)
        assert all(abs(t) <= mu * n * (1 + 1e-9) for n, t in zip(N, T))
        T1.append(T[0])
    assert np.ptp(T1) > 0.1 * W, T1        # warm starts and orders select different sets
    assert min(T1) >= lo - 1e-9 and max(T1) <= hi + 1e-9


def test_md_force_set_is_fixed_by_the_stiffness_ratio_not_by_kappa(ex3):
    W = ex3["weight_disk"]
    mu, a = 0.29, 0.5
    by = {}
    for r in ex3["two_supports_md"]:
        assert r["max_speed"] < 1e-8
        assert r["support_force"][1] == pytest.approx(W, rel=1e-6)
        assert abs(r["support_force"][0]) < 1e-6 * W
        N, T = r["N"], r["T"]
        assert N[0] == pytest.approx(W / (2 * math.cos(a)) + T[0] * math.tan(a), abs=1e-3 * W)
        assert all(abs(t) <= mu * n * (1 + 1e-6) for n, t in zip(N, T))
        by[(r["kappa"], r["kt_ratio"])] = T[0]
    assert by[(1e3, 0.5)] == pytest.approx(by[(1e4, 0.5)], abs=1e-3 * W)      # kappa scales out
    assert abs(by[(1e4, 0.25)] - by[(1e4, 1.0)]) > 0.05 * W                    # k_t / k_n selects


def test_pile_resultant_is_the_weight_in_both_methods(ex3):
    sets = []
    for r in ex3["pile_nscd"] + ex3["pile_md"]:
        assert r["support_force"][1] == pytest.approx(r["weight"], rel=1e-6)
        assert abs(r["support_force"][0]) < 1e-6 * r["weight"]
    for r in ex3["pile_nscd"]:
        sets.append({tuple(p): f for p, f in zip(r["pairs"], r["normal"])})
    pairs = set().union(*sets)
    W = ex3["pile_nscd"][0]["weight"]
    spread = max(np.ptp([s.get(p, 0.0) for s in sets]) for p in pairs)
    assert spread > 0.1 * W
    _figure(ex3)


# --------------------------------------------------------------------------- 4: dt and kappa
def test_md_restitution_needs_dt_small_against_t_c(ex4):
    e = ex4["e_target"]
    by = {r["dt_over_tc"]: r for r in ex4["md_dt"]}
    for f in (0.02, 0.1):
        assert by[f]["e_mean"] == pytest.approx(e, rel=0.03)
        assert all(abs(x / e - 1) < 0.1 for x in by[f]["e"])
    assert by[0.6]["e_mean"] > 1.0   # energy gain near the Verlet limit 2 / pi


def test_nscd_collision_outcome_is_dt_independent_and_overlap_scales_with_dt(ex4):
    for r in ex4["nscd_dt"]:
        assert r["v_error"] < 1e-12
        assert all(0.05 < x <= 0.5 + 1e-9 for x in r["overlap_over_vdt"])   # (1 - theta) V dt bound
    ref = ex4["nscd_dt"][0]["overlap_over_vdt"]
    for r in ex4["nscd_dt"][1:]:
        assert np.allclose(r["overlap_over_vdt"], ref, rtol=1e-6)


def test_bench_and_stress_matrix_read_back(ex4):
    b = ex4["bench"]
    assert b is not None, "the stored bench JSON (benchmarks/results/xval_bench_default_quick.json) is missing"
    md = {r["setting"]: r for r in b["lammps"]}
    assert 5.0 < md[1e3]["max_overlap_per_d"] / md[1e4]["max_overlap_per_d"] < 15.0  # overlap ~ 1/kappa
    ns = b["nscd"]
    assert ns[-1]["max_overlap_per_d"] > ns[0]["max_overlap_per_d"]  # NSCD overlap grows with dt
    assert all(r["cost"] > 0 for r in ns + b["lammps"])
    s = ex4["stress"]
    if s is not None and len([r for r in s["nscd_dt"] if r["outcome"] == "stable"]) >= 2:
        ov = [r["max_overlap"] for r in s["nscd_dt"] if r["outcome"] == "stable"]
        assert ov == sorted(ov)
    _figure(ex4)


def test_stress_series_from_a_matrix_file(tmp_path):
    """The reader of the stress matrix's JSON (rows with case, engine, sets, outcome)."""
    from examples.ex4_dt_stiffness import stress_series
    rows = [{"case": "a", "engine": "nscd", "sets": [], "outcome": "stable", "max_overlap": 0.002},
            {"case": "b", "engine": "nscd", "sets": ["nscd.dt=5e-4"], "outcome": "stable", "max_overlap": 0.01},
            {"case": "c", "engine": "nscd", "sets": ["nscd.dt=1e-2"], "outcome": "refused (exit 2)", "max_overlap": None},
            {"case": "d", "engine": "nscd", "sets": ["nscd.dt=5e-4", "particles.friction=0"], "outcome": "stable",
             "max_overlap": 0.5},
            {"case": "e", "engine": "lammps", "sets": ["md.stiffness=1e2"], "outcome": "stable", "max_overlap": 0.05},
            {"case": "f", "engine": "lammps", "sets": ["md.dt_fraction=0.11"], "outcome": "refused (exit 2)",
             "max_overlap": None}]
    s = stress_series(rows)
    assert [r["x"] for r in s["nscd_dt"]] == [1e-4, 5e-4, 1e-2]
    assert [r["case"] for r in s["md_kappa"]] == ["e"] and [r["case"] for r in s["md_dtf"]] == ["f"]


# --------------------------------------------------------------------------- 5: dense flow
def test_dense_flow_both_engines_same_sample_same_kind_of_network(ex5):
    runs = ex5["runs"]
    a, b = runs["nscd"], runs["lammps"]
    assert a["sample_hash"] == b["sample_hash"]
    for r in (a, b):
        assert 0.2 < r["mu"] < 0.5
        assert 0.75 < r["phi"] < 0.85
        assert 2.3 < r["z"] < 3.5
        assert 100.0 < r["theta_f_deg"] < 170.0       # chains lean against the shear
        assert r["contacts_last_frame"] > 50
    assert abs(a["phi"] - b["phi"]) < 0.03
    assert abs(a["mu"] - b["mu"]) < 0.1
    _figure(ex5)
