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
    assert (REF / "reference.json").stat().st_size < 3e6
    frames = {}
    for r in load_runs([REF]):
        lf, why = load_layer_frames(r.path)
        assert lf is not None, why
        # the steady window of a strain-2 run at output_every 0.01
        assert lf.n_frames >= 100 and lf.mass.shape == (lf.n_frames, len(lf.y_scaled))
        assert lf.v_wall == r.summary["wall_speed"]
        assert math.isfinite(r.summary["z_window"]) and r.summary["z_window_status"].startswith("ok")
        frames[r.summary["I_nominal"]] = lf
    assert len(frames) == len(doc["runs"]) == 3
    # two stored runs at different I_e: their profiles are comparable on the common coordinate
    lo, hi = sorted(frames)[0], sorted(frames)[-1]
    r = profile_l2(frames[lo], frames[hi])
    assert r["n_bins"] >= 15 and math.isfinite(r["L2_raw"]) and r["L2_raw"] > 0
    assert np.all(np.isfinite(r["diff"]))
