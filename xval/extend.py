"""Extend a finished run to a longer strain, as if it had been asked that long.

The command line (docs/spec/interfaces.md)::

    xval run SCENE --engine E --out DIR --resume --set run.strain=S

where DIR holds a run of SCENE at a smaller strain (complete, or an
interrupted extension), and from Python :func:`extend_run` ``(run_dir, strain,
options)``. The only scene change a ``--resume`` allows is run.strain growing:
every other input of the two hashes (the physical sections and the engine's
section) must be the run's, else one line names the first key that differs
(exit 2); a strain at or below the run's is refused likewise.

An extension, in this order (each step atomic, so that an interrupted one
never leaves a summary.json that looks complete; a second ``--resume`` with the
same command line finishes it):

1. ``DIR/extension.json`` records the strains the run was complete at
   (``extended_from_strain``), the strain asked, and whether the extension
   repeats a straight run bit for bit (:func:`extension_exactness`);
2. ``summary.json`` is moved aside to ``summary.before_extension.json``;
3. the trajectory's header (scene TOML, scene hash, derived values) and
   ``DIR/scene.toml`` become the longer scene's, as a run asked that long has;
4. the engine resumes from its final checkpoint (NSCD: ``nscd_checkpoint.npz``,
   kept at the end of every run; LAMMPS / LIGGGHTS: the last checkpoint,
   kept in ``DIR/final_checkpoint/``) and appends frames, series, window
   records and engine tables; the wall speed is the run's stored one;
5. ``summary.json`` is written by an atomic rename, with ``extended_from_strain``
   (list of the earlier strains) and ``extension`` ({exact, how}).

Bit for bit: NSCD always (the end frame off the frame grid is dropped, the
window records the run held are restored); LAMMPS when the run's strain lies on
the frame grid (k run.output_every: then its chunks and checkpoints are those of
the longer run, which re-runs the shear since the last checkpoint); LIGGGHTS
never (its read_restart reorders the atoms: the extension is statistically the
same run, said in ``extension``).
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
from pathlib import Path

from .engine_api import EngineError, RunOptions, atomic_write_text, json_text
from .engines import engine_module
from .scene import PHYSICAL_SECTIONS, SceneError, scene_from_toml

__all__ = ["EXTENSION_FILE", "SUMMARY_BEFORE", "stored_scene", "changed_key", "resume_plan",
           "extension_exactness", "extend_scene", "extend_run"]

#: the extension record in the run directory
EXTENSION_FILE = "extension.json"
#: where the summary of the run at its earlier strain goes during an extension
SUMMARY_BEFORE = "summary.before_extension.json"


def stored_scene(out: Path):
    """(scene, engine) of the run in ``out``, from its trajectory's header; None
    when there is no readable trajectory."""
    import h5py
    path = Path(out) / "trajectory.h5"
    if not path.exists():
        return None
    try:
        with h5py.File(path, "r") as f:
            x = f["xval"].attrs
            text, engine = str(x["scene_toml"]), str(x["engine"])
    except (OSError, KeyError):
        return None
    return scene_from_toml(text), engine


def _flat(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flat(v, key + "."))
        else:
            out[key] = v
    return out


def changed_key(old, new, engine: str) -> tuple[str, object, object] | None:
    """The first key (dotted path, value in ``old``, value in ``new``) among the
    inputs of the two hashes (the physical sections and the engine's section:
    [nscd] for nscd, [md] for the MD engines) that differs, run.strain aside;
    None when only run.strain differs (or nothing)."""
    sections = list(PHYSICAL_SECTIONS) + ["nscd" if engine == "nscd" else "md"]
    a, b = old.to_dict(), new.to_dict()
    fa = _flat({s: a[s] for s in sections})
    fb = _flat({s: b[s] for s in sections})
    for k in sorted(set(fa) | set(fb)):
        if k == "run.strain":
            continue
        if fa.get(k) != fb.get(k):
            return k, fa.get(k), fb.get(k)
    return None


def _read_record(out: Path) -> dict | None:
    p = Path(out) / EXTENSION_FILE
    return json.loads(p.read_text()) if p.exists() else None


def resume_plan(out: Path, scene, engine: str) -> str:
    """What ``xval run ... --resume`` does with DIR ``out``: "resume" (continue an
    interrupted run, or start: nothing to compare), "extend" (run.strain grows
    past the run's, or an interrupted extension) or "complete" (the run is
    complete at this strain).

    Raises:
        SceneError: another engine, a scene that differs beyond run.strain (the
            key named), or a strain at or below the run's.
    """
    out = Path(out)
    got = stored_scene(out)
    if got is None:
        return "resume"
    old, old_engine = got
    if old_engine != engine:
        raise SceneError(f"--engine {engine}: {out} holds a run of engine {old_engine}")
    diff = changed_key(old, scene, engine)
    if diff is not None:
        key, a, b = diff
        raise SceneError(f"--resume: {out} holds a run with {key} = {a!r}, the scene asks {b!r}; "
                         "only run.strain may change (grow) on a resume; --force starts over")
    s_old, s_new = float(old.run.strain), float(scene.run.strain)
    complete = (out / "summary.json").exists()
    if s_new < s_old or (s_new == s_old and complete):
        if complete:
            raise SceneError(f"--out {out}: the run is already complete at strain {s_old:g} "
                             f"(summary.json exists); extending it needs run.strain > {s_old:g} "
                             f"(got {s_new:g}); --force starts over")
        raise SceneError(f"--set run.strain={s_new:g}: the run in {out} goes to strain {s_old:g}; "
                         f"resume it with run.strain = {s_old:g} or extend it past that")
    if s_new > s_old:
        return "extend"
    return "extend" if _read_record(out) is not None else "resume"


def _on_grid(strain: float, every: float) -> bool:
    k = round(strain / every)
    return k >= 1 and abs(strain - k * every) <= 1e-9 * max(every, abs(strain))


def extension_exactness(out: Path, engine: str, old) -> tuple[bool, str]:
    """Whether extending the finished run in ``out`` (its scene ``old``) repeats a
    run asked that long bit for bit, and how it continues (one sentence)."""
    out = Path(out)
    if engine == "nscd":
        import numpy as np
        from nscd.simulation import CHECKPOINT_NAME
        ck = out / CHECKPOINT_NAME
        if not ck.exists():
            return True, "no checkpoint kept: the run starts over to the longer strain"
        with np.load(ck) as z:
            has_window = "meta_window_i" in z.files
        if has_window:
            return True, "continued from the final checkpoint (system state and window records)"
        return False, ("continued from a final checkpoint without window records: the frames "
                       f"whose window reaches back past strain {old.run.strain:g} record no pairs")
    from md_reference.common import CHECKPOINT_FILE, FINAL_CHECKPOINT_DIR
    if not ((out / FINAL_CHECKPOINT_DIR / CHECKPOINT_FILE).exists() or (out / CHECKPOINT_FILE).exists()):
        return True, "no checkpoint kept: the run starts over to the longer strain"
    if engine == "liggghts":
        return False, ("continued from the last checkpoint; LIGGGHTS's read_restart reorders the "
                       "atoms, so the shear from there is statistically, not bitwise, a straight run's")
    if not _on_grid(float(old.run.strain), float(old.run.output_every)):
        return False, (f"continued from the last checkpoint; strain {old.run.strain:g} is off the "
                       f"frame grid (run.output_every {old.run.output_every:g}), so the run's last "
                       "chunk and checkpoint were not a longer run's")
    return True, "the shear since the last checkpoint re-run from it (the run's own schedule)"


def _restamp(path: Path, scene) -> None:
    """The trajectory header of ``scene`` (what TrajectoryWriter.create derives from
    the scene: its TOML, hash and derived values); not complete."""
    import h5py
    from .trajectory import _set_attr
    with h5py.File(path, "r+") as f:
        x = f["xval"]
        _set_attr(x, "complete", False)
        x.attrs["scene_toml"] = scene.to_toml()
        x.attrs["scene_hash"] = scene.scene_hash()
        x.attrs["derived"] = json.dumps(scene.derived(), sort_keys=True)
        f.flush()


def extend_scene(out: Path, scene, engine: str, options: RunOptions) -> dict:
    """Extend (or finish extending) the run in ``out`` to ``scene`` (the run's scene
    with a longer run.strain; :func:`resume_plan` said "extend"); returns the
    summary written.

    Raises:
        SceneError: bad input (the engine's checks); EngineError: engine missing.
    """
    out = Path(out)
    mod = engine_module(engine)
    if mod is None or (hasattr(mod, "available") and not mod.available()):
        raise EngineError(f"engine {engine!r} is not available")
    if hasattr(mod, "check"):
        mod.check(scene, options)
    old, _ = stored_scene(out)
    rec = _read_record(out) or {"extended_from_strain": [], "exact": True, "how": []}
    summary_path = out / "summary.json"
    if summary_path.exists():            # complete at the run's strain: this extends it
        s_old = float(old.run.strain)
        if not rec["extended_from_strain"] or rec["extended_from_strain"][-1] != s_old:
            rec["extended_from_strain"].append(s_old)
            exact, how = extension_exactness(out, engine, old)
            rec["exact"] = bool(rec["exact"] and exact)
            rec["how"].append(f"from strain {s_old:g}: {how}")
    rec["to_strain"] = float(scene.run.strain)
    atomic_write_text(out / EXTENSION_FILE, json_text(rec))
    if summary_path.exists():
        os.replace(summary_path, out / SUMMARY_BEFORE)
    _restamp(out / "trajectory.h5", scene)
    atomic_write_text(out / "scene.toml", scene.to_toml())
    opts = dataclasses.replace(options, resume=True)
    result = mod.run(scene, out, opts)
    import time
    from compare.analysis import summarize
    t_an = time.perf_counter()
    summary = summarize(out / "trajectory.h5", scene, result, engine=engine)
    # as xval.runner.run_scene writes them
    summary["analysis_time_s"] = time.perf_counter() - t_an
    summary["compression"] = dict(getattr(result, "compression", None) or {})
    summary["extended_from_strain"] = list(rec["extended_from_strain"])
    summary["extension"] = {"exact": bool(rec["exact"]), "how": "; ".join(rec["how"])}
    atomic_write_text(summary_path, json_text(summary))
    return summary


def extend_run(run_dir, strain: float, options: RunOptions | None = None) -> dict:
    """Extend the run in ``run_dir`` to shear strain ``strain`` (its own scene and
    engine otherwise), as ``xval run SCENE --engine E --out run_dir --resume --set
    run.strain=strain`` does; returns the new summary.

    Raises:
        SceneError: no run in ``run_dir``, or ``strain`` not past the run's.
    """
    out = Path(run_dir)
    got = stored_scene(out)
    if got is None:
        raise SceneError(f"extend: {out} holds no run to extend (no readable trajectory.h5)")
    old, engine = got
    if not (isinstance(strain, (int, float)) and math.isfinite(strain)):
        raise SceneError(f"extend: strain must be a number, got {strain!r}")
    scene = old.replace(**{"run.strain": float(strain)})
    plan = resume_plan(out, scene, engine)
    if plan != "extend":
        raise SceneError(f"extend: {out} is at strain {old.run.strain:g} and not complete; "
                         "resume it first (xval run ... --resume)")
    return extend_scene(out, scene, engine, options or RunOptions(quiet=True))
