"""xval decide end to end on a tiny like-for-like scene (slow: a few minutes): looks, an
extension round, the state on disk, and a kill -9 in the middle of a round resumed."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
TINY = (ROOT / "inputs" / "bench" / "tiny.toml").read_text()


def _scene(tmp: Path) -> Path:
    text = (TINY.replace("restitution = 0.0", "restitution = 0.1")
            .replace("[nscd]\ndt = 1e-4\ntolerance = 1e-3", '[nscd]\ndt = 1e-4\ntolerance = 1e-3\nactivation = "closed"')
            .replace("strain = 0.6", "strain = 1.0"))
    (tmp / "tiny_like.toml").write_text(text)
    (tmp / "sweep.toml").write_text('[sweep]\nname = "decide_test"\nbase = "tiny_like.toml"\n'
                                    'engines = ["nscd", "lammps"]\nreplicas = 2\n')
    return tmp / "sweep.toml"


def _decide(sweep: Path, out: Path, budget: float) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "xval.cli", "decide", str(sweep), "--out", str(out),
                             "--budget", str(budget), "--quiet"], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)


@pytest.mark.slow
def test_decide_extends_then_judges_and_survives_kill_9(tmp_path):
    sweep = _scene(tmp_path)
    out = tmp_path / "dec"
    p = _decide(sweep, out, budget=6)
    # wait until the first extension round has started, then kill the whole process group
    t0 = time.time()
    while time.time() - t0 < 600:
        st = json.loads((out / "decide.json").read_text()) if (out / "decide.json").exists() else {}
        if len(st.get("rounds", [])) >= 2 and st["rounds"][-1]["state"] == "running":
            break
        if p.poll() is not None:
            break
        time.sleep(1)
    if p.poll() is None:
        os.killpg(p.pid, signal.SIGKILL)
        p.wait()
    st = json.loads((out / "decide.json").read_text())
    assert st["format"] == "xval-decide/1" and st["rounds"][0]["state"] == "done"
    # rerun: the interrupted round's jobs resume, the looks go on, a verdict comes out
    p = _decide(sweep, out, budget=6)
    so, se = p.communicate(timeout=900)
    st = json.loads((out / "decide.json").read_text())
    assert p.returncode == {"pass": 0, "fail": 1, "inconclusive": 3}[st["verdict"]], se
    assert all(r["state"] == "done" for r in st["rounds"]) and len(st["rounds"]) >= 2
    (pt,) = st["points"].values()
    assert len(pt["fractions"]) >= 2 and pt["fractions"] == sorted(pt["fractions"])
    assert set(pt["decided"]) | set(pt["open"]) >= {"mu", "phi", "z_window"}
    text = (out / "decide.txt").read_text()
    assert text.startswith(f"decide: verdict {st['verdict']}") and "look" in text
    # every extended run really continued: its summary records the strain it came from
    extended = [j for r in st["rounds"][1:] for j in r["jobs"] if j["kind"] == "extend"]
    for j in extended:
        s = json.loads((Path(j["out"]) / "summary.json").read_text())
        assert s["strain"] >= j["strain"] * (1 - 1e-6) and s.get("extended_from_strain")
