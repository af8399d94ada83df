"""xval demo end to end on a small stand-in of its design: 60 disks, 3 sample pairs, a short
strain (the real design, 300 disks x 4 samples x strain 6, is docs/results/demo-design.md)."""
from __future__ import annotations

import json

from xval.cli import main

SMALL = ["--set", "particles.n=60", "--set", "geometry.length=10", "--set", "geometry.height=15",
         "--samples", "3", "--strain", "0.6", "--set", "run.steady_from=0.2",
         "--set", "run.output_every=0.02", "--set", "md.stiffness=1000"]


def test_demo_stand_in_ends_in_a_verdict_with_its_next_steps(tmp_path, capsys):
    out = tmp_path / "demo"
    rc = main(["demo", "--out", str(out), "--quiet", *SMALL])
    io = capsys.readouterr()
    assert rc in (0, 1, 3), io.err
    text = (out / "demo.txt").read_text()
    assert text.startswith("xval demo: the default scene (60 disks, e = 0.1, disc inertia) in nscd and lammps")
    assert "mean over 3 samples" in text and "verdict: " in text
    rep = json.loads((out / "report" / "report.json").read_text())
    assert {p["engines"] for p in rep["points"]} == {"nscd vs lammps"}
    assert all(p["like_for_like"] for p in rep["points"]) and not rep["notes"]
    assert {"mu", "phi", "z_window", "I_center", "v_x_profile_L2"} <= {r["quantity"] for r in rep["table"]}
    assert rc == {"pass": 0, "fail": 1, "inconclusive": 3}[rep["verdict"]]
    if rep["verdict"] == "inconclusive":
        assert "next steps:" in text
