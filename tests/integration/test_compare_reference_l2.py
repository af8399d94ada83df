"""The shipped MD reference carries what the profile L2 and the coordination measured alike need."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from compare.judge import load_runs
from compare.profiles import load_layer_frames, profile_l2

REF = Path(__file__).resolve().parents[2] / "compare" / "data" / "reference" / "default_lammps"


def test_reference_has_per_frame_layer_profiles_and_z_window():
    doc = json.loads((REF / "reference.json").read_text())
    assert (REF / "reference.json").stat().st_size < 8e6
    runs = load_runs([REF])
    assert len(runs) == len(doc["runs"]) == 8
    r = runs[0]
    lf, why = load_layer_frames(r.path)
    assert lf is not None, why
    # the steady window of a strain-9 run at output_every 0.01
    assert lf.n_frames >= 800 and lf.mass.shape == (lf.n_frames, len(lf.y_scaled))
    assert lf.v_wall == r.summary["wall_speed"]
    assert math.isfinite(r.summary["z_window"]) and r.summary["z_window_status"].startswith("ok")
    # the stored run's two halves are comparable on the common coordinate
    half = lf.n_frames // 2
    first, second = (type(lf)(lf.y_scaled, lf.mass[s], lf.momentum[s], lf.v_wall, lf.strain[s])
                     for s in (slice(0, half), slice(half, None)))
    res = profile_l2(first, second)
    assert res["n_bins"] >= 15 and math.isfinite(res["L2_raw"]) and res["L2_raw"] > 0
    assert np.all(np.isfinite(res["diff"]))
