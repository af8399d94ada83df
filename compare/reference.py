"""Stored references: an MD sweep's summaries and profiles kept in the repository.

``xval compare`` accepts a directory holding ``reference.json`` in place of MD
run directories, so an NSCD change is judged against MD without rerunning
MD (the CI use). A reference holds, per run: a label, the summary (every key
of summary.json, hashes included, so pairing on ``sample_hash`` works as for
live runs), the scene as a dict, and the steady profiles on the common
coordinate ((y - y_c) / d, v_x / v_wall, with per-bin errors where the run
stored them) and ``frame_layers``, the steady window's per-frame layer sums
(``compare.profiles.pack_layer_frames``, 6 significant digits) from which the
profile L2 distance and its bootstrap error are computed against a live run.
``scripts/make_reference.py`` regenerates the shipped one.
"""
from __future__ import annotations

import json
import math
import tomllib
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from xval.engine_api import atomic_write_text, json_text

__all__ = ["pack_reference", "PROFILE_KEYS", "read_reference_profile"]

#: profile datasets kept in a reference (those present in the run's /profiles)
PROFILE_KEYS = ("y_scaled", "v_x_scaled", "v_x_scaled_err", "layer_y", "layer_v_x", "layer_v_x_err",
                "layer_phi", "layer_phi_err", "layer_z", "layer_z_err", "y", "v_x", "phi", "z")


def _finite_list(a) -> list:
    return [None if not math.isfinite(float(x)) else float(x) for x in np.ravel(a)]


def _profiles(run_dir: Path) -> dict[str, Any]:
    from xval.trajectory import open_trajectory
    p = run_dir / "trajectory.h5"
    if not p.exists():
        return {}
    with open_trajectory(p, allow_incomplete=True) as t:
        pr = t.profiles()
        out = {k: _finite_list(pr[k]) for k in PROFILE_KEYS if k in pr and np.ndim(pr[k]) == 1}
        for k in ("h0", "wall_speed", "d_nominal"):
            v = t.attr(k)
            if v is not None:
                out[k] = float(v)
    from .profiles import load_layer_frames, pack_layer_frames
    lf, _ = load_layer_frames(run_dir)
    if lf is not None:  # the steady window's per-frame layer sums: the profile L2's bootstrap
        out["frame_layers"] = pack_layer_frames(lf)
    return out


def pack_reference(sweep_dir: str | Path | list, out_dir: str | Path, command: str,
                   description: str = "", engine: str | None = None) -> Path:
    """Pack every completed run of one or more sweep directories into ``out_dir/reference.json``.

    Args:
        sweep_dir: a finished ``xval sweep`` directory (``sweep.json``), or a list of them
            (their runs are kept in order; a label seen twice is an error).
        out_dir: where the reference goes (created).
        command (str): the command that regenerates it (recorded).
        description (str): one paragraph for the report.
        engine (str | None): keep only this engine's runs (a sweep of several engines).

    Returns:
        Path: the written ``reference.json``.
    """
    dirs = [Path(d) for d in (sweep_dir if isinstance(sweep_dir, (list, tuple)) else [sweep_dir])]
    out_dir = Path(out_dir)
    runs, sweep_files = [], []
    for sd in dirs:
        idx = json.loads((sd / "sweep.json").read_text())
        for r in idx.get("runs", []):
            if r.get("status") != "done" or not r.get("summary"):
                continue
            if engine is not None and r.get("engine", engine) != engine:
                continue
            sp = Path(r["summary"])
            sp = sp if sp.is_absolute() else sd / sp
            rd = sp.parent
            summary = json.loads(sp.read_text())
            scene = tomllib.loads((rd / "scene.toml").read_text()) if (rd / "scene.toml").exists() else {}
            label = str(rd.relative_to(sd)).replace("/", ":")
            if any(x["label"] == label for x in runs):
                raise ValueError(f"{sd}: run {label!r} is already packed from another sweep directory")
            runs.append({"label": label, "summary": summary, "scene": scene,
                         "profiles": _profiles(rd)})
        if (sd / "sweep.toml").exists():
            sweep_files.append((sd / "sweep.toml").read_text())
    if not runs:
        raise ValueError(f"{', '.join(map(str, dirs))}: no completed run to pack")
    doc = {"kind": "xval-reference", "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
           "command": command, "description": description,
           "sweep_file": "\n".join(sweep_files), "runs": runs}
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "reference.json"
    atomic_write_text(path, json_text(doc, indent=1))
    return path


def read_reference_profile(path: str) -> tuple[np.ndarray, np.ndarray, np.ndarray | None] | None:
    """(y scaled, v_x scaled, err or None) of a run stored in a reference (``.../reference.json#label``)."""
    file, _, label = str(path).partition("#")
    try:
        doc = json.loads(Path(file).read_text())
    except (OSError, json.JSONDecodeError):
        return None
    for r in doc.get("runs", []):
        if r.get("label") != label:
            continue
        pr = r.get("profiles") or {}

        def arr(k):
            return None if k not in pr else np.array([np.nan if v is None else v for v in pr[k]], np.float64)
        if "y_scaled" in pr and "v_x_scaled" in pr:
            return arr("y_scaled"), arr("v_x_scaled"), arr("v_x_scaled_err")
        if "y" in pr and "v_x" in pr and pr.get("h0") and pr.get("wall_speed"):
            d = pr.get("d_nominal") or r["summary"].get("d_nominal") or 1.0
            return (arr("y") - 0.5 * pr["h0"]) / d, arr("v_x") / pr["wall_speed"], None
    return None
