"""compare.energy: the shear stage's energy balance from cumulative series."""
import math

import numpy as np
import pytest

from compare import energy


def _series(n=50, resid=0.0, el=None, dip=False):
    t = np.linspace(0.0, 1.0, n)
    drive = 3.0 * t                 # J/m, a steady drive power of 3 W/m
    ext = 0.5 * t                   # the load's work on h
    ke = 0.1 + 0.05 * np.sin(6 * t)
    el = np.zeros(n) if el is None else el
    diss = drive + ext - (ke - ke[0]) - (el - el[0]) - resid * t
    if dip:
        diss[n // 2] -= 0.2          # the contacts give energy back over one interval
    v = 0.25
    # the walls' forces from the grains: -F v summed over both walls = drive power 3
    ft = np.column_stack([np.full(n, -6.0), np.zeros(n)])
    fb = np.column_stack([np.full(n, 6.0), np.zeros(n)])
    return {"strain": t, "time": t, "work_drive": drive, "work_external": ext,
            "energy_dissipated": diss, "kinetic_energy_total": ke, "energy_elastic": el,
            "wall_force_top": ft, "wall_force_bottom": fb}, v


def test_a_closed_balance_and_the_drive_work_from_the_wall_forces():
    s, v = _series()
    b = energy.balance(s, v, -v)
    assert b["status"] == "ok"
    assert abs(b["closure"]) < 1e-14
    assert b["work_drive"] == pytest.approx(3.0) and b["work_external"] == pytest.approx(0.5)
    assert b["kinetic_change"] == pytest.approx(s["kinetic_energy_total"][-1] - 0.1)
    # -(F_top v_top + F_bot v_bot) = -(-6 * 0.25 + 6 * -0.25) = 3 W/m over 1 s
    assert b["work_drive_from_forces"] == pytest.approx(3.0)
    assert b["drive_ratio_to_forces"] == pytest.approx(1.0)
    assert b["dissipation_min_increment"] > 0


def test_an_open_balance_is_measured_relative_to_the_work_put_in():
    s, v = _series(resid=0.35)
    b = energy.balance(s, v, -v)
    assert b["residual"] == pytest.approx(0.35)
    assert b["closure"] == pytest.approx(0.35 / 3.5)


def test_elastic_energy_enters_the_balance():
    n = 50
    el = np.linspace(0.0, 0.2, n)
    s, v = _series(n=n, el=el)
    b = energy.balance(s, v, -v)
    assert b["elastic_change"] == pytest.approx(0.2)
    assert abs(b["closure"]) < 1e-14
    s["energy_elastic"] = np.zeros(n)  # dropped: the balance opens by that much
    assert energy.balance(s, v, -v)["residual"] == pytest.approx(0.2)


def test_a_dissipation_that_decreases_over_an_interval_is_reported():
    s, v = _series(dip=True)
    b = energy.balance(s, v, -v)
    assert b["dissipation_min_increment"] < 0


@pytest.mark.parametrize("drop", ["work_drive", "energy_dissipated", "kinetic_energy_total"])
def test_an_engine_without_the_columns_gets_a_reason_not_a_number(drop):
    s, v = _series()
    del s[drop]
    b = energy.balance(s, v, -v)
    assert "records no energy balance" in b["status"]
    assert math.isnan(b["closure"])
    assert energy.balance({}, v, -v)["status"] == b["status"]


def test_non_finite_and_too_short_series():
    s, v = _series()
    s["energy_dissipated"] = s["energy_dissipated"].copy()
    s["energy_dissipated"][3] = np.nan
    assert energy.balance(s, v, -v)["status"] == "non-finite energy series"
    s2, _ = _series(n=1)
    assert energy.balance(s2, v, -v)["status"] == "fewer than 2 shear series rows"


# ---- the MD estimator: a sampled dissipation rate ---------------------------------------

def _fine_process(rng, n_fine, sub, tau_slow, tau_fast, mean=100.0, s_slow=20.0, s_fast=40.0):
    """A positive rate on a fine grid: OU slow part (tau_slow fine steps) + a fast
    part correlated over tau_fast fine steps (collisions); sampled every ``sub``."""
    def ou(tau, s):
        a = math.exp(-1.0 / tau)
        x = np.empty(n_fine)
        x[0] = rng.normal(0, s)
        e = rng.normal(0, s * math.sqrt(1 - a * a), n_fine)
        for k in range(1, n_fine):
            x[k] = a * x[k - 1] + e[k]
        return x
    return mean + ou(tau_slow, s_slow) + ou(tau_fast, s_fast)


def test_quadrature_error_covers_the_trajectory_integral():
    """Coverage by simulation: the trapezoid over frames every 20 fine steps of a
    slow (tau 140 fine steps) + fast (tau 2 and 4: collisions, shorter than a frame
    interval) rate against the fine-grid integral: the quoted error's 95 % interval
    holds in at least 95 % of 300 trajectories, and the error is an upper estimate
    by less than 1.7x (mean |error| / quoted error 0.8 for an exact Gaussian
    error; measured 0.69 and 0.60: the trapezoid follows a fast part correlated
    over a good share of the interval, which the estimate counts as noise)."""
    rng = np.random.default_rng(7)
    sub, n_frames = 20, 201
    for tau_fast in (2.0, 4.0):
        hits, ratios = 0, []
        for _ in range(300):
            x = _fine_process(rng, sub * (n_frames - 1) + 1, sub, 140.0, tau_fast)
            t_fine = np.arange(len(x), dtype=float)
            truth = float(np.trapezoid(x, t_fine))
            xs, ts = x[::sub], t_fine[::sub]
            est = float(np.trapezoid(xs, ts))
            err = energy.quadrature_error(xs, ts[-1] - ts[0])
            hits += abs(est - truth) <= 1.96 * err
            ratios.append(abs(est - truth) / err)
        assert hits / 300 >= 0.95, tau_fast
        assert 0.8 / 1.7 <= float(np.mean(ratios)) <= 0.85, tau_fast


def _md_tables(rate, closure_bias=0.0, dt=1e-3):
    """A shear-stage series and energy table whose works balance the rate's
    integral, a kinetic energy change of 3 J/m, an elastic one of 2 J/m and an
    external work of 5 J/m, up to ``closure_bias`` (a fraction of the drive work)."""
    n = len(rate)
    t = 5.0 + np.arange(n) * dt       # the shear stage starts after compression
    diss = np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * dt)])
    ramp = np.linspace(0.0, 1.0, n)
    K = 0.5 + 3.0 * ramp + 0.01 * np.sin(np.arange(n))
    E = 0.02 + 2.0 * ramp
    we = 5.0 * ramp
    wd = diss + (K - K[0]) + (E - E[0]) - we
    wd = wd * (1 + closure_bias) + 7.0   # cumulative since the run's start (compression's work)
    tab = {"stage": np.ones(n), "time": t, "work_drive": wd, "work_external": we,
           "kinetic_energy_total": K, "energy_elastic": E, "dissipation_rate": rate.copy(),
           "dissipation_tangential": 0.8 * rate}
    tab["dissipation_rate"][0] = np.nan   # the shear start carries none
    tab["dissipation_tangential"][0] = np.nan
    ser = {"strain": np.linspace(0, 1, n), "time": t, "stage": np.ones(n),
           "wall_force_top": np.column_stack([-np.ones(n), np.zeros(n)]),
           "wall_force_bottom": np.column_stack([np.ones(n), np.zeros(n)]),
           "work_drive": wd}
    return ser, tab, diss


def test_sampled_balance_closes_and_sees_a_missing_term():
    """The MD balance: a balanced table closes within its error, every term as built
    (the dissipation is the trapezoid of the rate, the shear start's missing rate
    taken from its neighbour); 10 % of the work unaccounted for is many errors out;
    the error is the quadrature's over the stage; the tangential share."""
    rng = np.random.default_rng(3)
    rate = 100 + rng.normal(0, 5, 400)
    ser, tab, diss = _md_tables(rate)
    b = energy.balance(ser, 1.0, -1.0, samples=tab)
    assert b["status"] == "ok" and b["estimator"] == "sampled dissipation rate"
    dur = tab["time"][-1] - tab["time"][0]
    filled = rate.copy()
    filled[0] = rate[1]
    assert b["dissipated"] == pytest.approx(np.trapezoid(filled, tab["time"]), rel=1e-12)
    assert b["kinetic_change"] == pytest.approx(3.0, abs=0.02)
    assert b["elastic_change"] == pytest.approx(2.0, rel=1e-12)
    assert b["work_external"] == pytest.approx(5.0, rel=1e-12)
    w_in = b["work_drive"] + b["work_external"]
    assert b["closure_err"] == pytest.approx(energy.quadrature_error(rate[1:], dur) / w_in, rel=1e-12)
    assert abs(b["closure_n_err"]) < 3 and abs(b["closure"]) < 3 * b["closure_err"] + 2e-3
    assert b["tangential_share"] == pytest.approx(0.8, rel=1e-6)
    assert 0 < b["dissipation_min_increment"] < 1
    assert b["interval_strain"] == pytest.approx([0.0, 1.0])
    from compare import stats
    assert b["dissipated_err_ensemble"] == pytest.approx(stats.mean_error(rate[1:]).se * dur, rel=1e-12)
    # the drive work (series) against the wall forces' integral: power 2 W/m over the stage
    wd = ser["work_drive"]
    assert b["drive_ratio_to_forces"] == pytest.approx((wd[-1] - wd[0]) / (2.0 * dur), rel=1e-9)
    ser, tab, _ = _md_tables(rate, closure_bias=0.1)
    b = energy.balance(ser, 1.0, -1.0, samples=tab)
    assert b["closure"] > 0.05 and abs(b["closure_n_err"]) > 10
    # NSCD series (energy_dissipated present) keep the exact path even with a table
    assert energy.balance({}, 1.0, -1.0, samples=tab)["status"] != "ok"


def test_quadrature_error_needs_five_samples():
    assert math.isnan(energy.quadrature_error(np.ones(4), 1.0))
    assert energy.quadrature_error(np.array([1.0, 2.0, 1.0, 2.0, 1.0]), 2.0) > 0
