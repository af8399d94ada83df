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
