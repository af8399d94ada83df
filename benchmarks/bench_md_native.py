"""MD at its native speed: the pipeline's overhead over bare LAMMPS and bare
LIGGGHTS running the same input text with the same outputs (issue 14 item 3).

Run on demand (not a test)::

    python benchmarks/bench_md_native.py [--engine lammps|liggghts|both] [--steps 20000] [--repeat 2]

The system: the N = 500 bench scene's sheared state (benchmarks/bench_md.py
``source_run``, the last frame of a LAMMPS pipeline run; reused from
``--source``), started with its velocities, sheared for ``--steps`` steps, frames
every run.output_every = 0.01 strain (8 frames in 20000 steps at I_e = 0.01).
Four ways, alternated ``--repeat`` times (the order reversed every other time):

* ``pipeline_nowindow``: the shared protocol with the engine's adapter
  (benchmarks/bench_md.py tiled mode, k = 1): chunks (LAMMPS 100 steps, LIGGGHTS
  :func:`md_reference.liggghts.adapter.LiggghtsEngine.chunk_limit`), series, overlap
  checks, frames with the step's own forces (LAMMPS: half-step velocities
  scattered for the dump), checkpoint at the start, XVAL_MD_WINDOW_EVERY=0; its
  ``shear_wall_s``. The headline: a default run records the window before every
  10th frame only.
* ``pipeline``: the same recording the window before every frame
  (run.z_window_every = 1, the window record's worst case).
* ``bare``: one ``lmp -in`` / ``liggghts -in`` process reading the same input
  text (the pipeline's setup, compression and shear commands, its two series
  files) plus a ``dump custom`` of the atoms and a ``dump local`` of the contact
  computes every frame interval, then ``run STEPS``: LAMMPS's / LIGGGHTS's own
  "Loop time".
* ``bare_nooutput``: the same without the frame dumps.

The machine's speed drifts by up to 30 % between runs (a shared VM), so each
pipeline run also sums the engine's own "Loop time" lines of its log:
``outside_loop_*`` is the pipeline's time outside the engine's step loop over
the time inside it (within one run, free of that drift), ``loop_vs_bare_*`` the
loop's speed against the bare engine's (the noisy part, 1 when the pipeline
leaves the loop alone).

Writes ``benchmarks/results/bench_md_native.json`` (records and per engine the
medians, atom-steps/s each way, and the overheads).
"""
from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import bench_md as B  # noqa: E402
from md_reference import liggghts as G  # noqa: E402
from md_reference.lammps import input as LI  # noqa: E402
from md_reference.lammps import launch as LL  # noqa: E402
from md_reference.liggghts import input as lin  # noqa: E402
from md_reference.liggghts.launch import BINARY_ENV, liggghts_binary  # noqa: E402
from md_reference.mapping import data_file_text, protocol_timings, soft_contact_parameters  # noqa: E402

OUTPUT_EVERY = 0.01


def native_scene(state: dict, steps: int, engine: str):
    sc = B.tiled_scene(state["scene0"], 1, state["h"], steps, engine)
    return sc.replace(**{"run.output_every": OUTPUT_EVERY,
                         "run.z_window": min(sc.run.z_window, sc.run.strain)})


#: the ``pipeline`` way records the window before every frame (the default, every
#: 10th frame, records none of the 8 frames of 20000 steps): the window's worst case
WINDOW_SCENE = {"run.z_window_every": 1}


#: an engine's "Loop time" line of one run: (seconds, steps)
_LOOP_RE = re.compile(r"Loop time of ([0-9.eE+-]+) on \d+ procs? for (\d+) steps")


def _loop_time(log: Path) -> tuple[float, int]:
    m = _LOOP_RE.findall(log.read_text())
    if not m:
        raise RuntimeError(f"no 'Loop time' in {log}")
    t, n = m[-1]
    return float(t), int(n)


def bare_lammps(scene, state: dict, out: Path, steps: int, frames: bool) -> dict:
    p = soft_contact_parameters(scene, "lammps")
    tm = protocol_timings(scene, p)
    s = state["sample"]
    out.mkdir(parents=True, exist_ok=True)
    (out / "data.lammps").write_text(data_file_text(scene, s, p)
                                     + B.velocities_section(state["velocity"], state["omega"]))
    spf = tm.steps_per_frame(scene, state["h"])
    text = (LI.setup_script(scene, s, p, tm, series_file="series_0.txt", strain_file="invh_0.txt")
            + LI.compression_script(tm) + LI.shear_script(scene, scene.wall_speed(state["h"]), tm))
    if frames:
        text += (f"dump fa all custom {spf} atoms.dump id x y vx vy omegaz c_img fx fy tqz\n"
                 "dump_modify fa format float %.17g\n"
                 f"dump fc all local {spf} contacts.dump c_pid[1] c_pid[2] c_pf[1] c_pf[2] c_pf[3] "
                 "c_pf[4] c_pf[5] c_pf[6] c_pf[7]\n"
                 "dump_modify fc format float %.17g\n")
    text += f"run {steps}\n"
    (out / "in.bare").write_text(text)
    env = dict(os.environ, OMP_NUM_THREADS="1")
    LL.load_mpi_library()
    lib = Path(LL.mpiexec_path()).parent.parent / "lib"
    env["LD_LIBRARY_PATH"] = str(lib) + (":" + env["LD_LIBRARY_PATH"] if env.get("LD_LIBRARY_PATH") else "")
    t0 = time.perf_counter()
    r = subprocess.run([str(LL.lmp_executable()), "-in", "in.bare", "-log", "log.bare", "-screen", "none",
                        "-nocite"], cwd=out, env=env, capture_output=True, text=True)
    total = time.perf_counter() - t0
    if r.returncode != 0:
        raise RuntimeError(f"bare LAMMPS failed: {(r.stdout + r.stderr)[-500:]}")
    loop, n = _loop_time(out / "log.bare")
    return {"wall_s": loop, "steps": n, "process_s": total, "steps_per_frame": spf}


def bare_liggghts(scene, state: dict, out: Path, steps: int, frames: bool,
                  binary: str | None = None) -> dict:
    """``binary`` (default the LIGGGHTS executable): what runs ``in.bare``."""
    p = soft_contact_parameters(scene, "liggghts")
    tm = protocol_timings(scene, p)
    s = state["sample"]
    tb = lin.contact_tables(scene, s, p)
    out.mkdir(parents=True, exist_ok=True)
    (out / "data.liggghts").write_text(data_file_text(scene, s, p, types=lin.atom_types(tb, s),
                                                      n_types=tb.n_types)
                                       + B.velocities_section(state["velocity"], state["omega"]))
    spf = tm.steps_per_frame(scene, state["h"])
    files = dict(series_file="series.txt", overlap_file="overlaps.txt")
    text = (lin.setup_text(scene, p, tm, tb, source="read_data data.liggghts", sample=s)
            + lin.compression_text(scene, tm, **files)
            + lin.shear_text(scene, tm, scene.wall_speed(state["h"]), series_file="series.1.txt",
                             overlap_file="overlaps.1.txt"))
    if frames:   # the run's frame outputs (md_reference.liggghts.input.frame_dump_text), every frame interval
        c = lin.PAIR_LOCAL_COLUMNS
        cols = " ".join(f"c_cpl[{c[k]}]" for k in lin.FRAME_PAIR_COLUMNS)
        text += (f"dump fa all custom {spf} frame_atoms.bin {' '.join(lin.FRAME_ATOM_COLUMNS)}\n"
                 f"dump fc all local {spf} frame_contacts.dump {cols}\n"
                 f'dump_modify fc format "{" ".join(["%.17g"] * len(lin.FRAME_PAIR_COLUMNS))}"\n')
    text += f"run {steps}\n"
    (out / "in.bare").write_text(text)
    t0 = time.perf_counter()
    r = subprocess.run([binary or liggghts_binary(), "-in", "in.bare", "-log", "log.bare",
                        "-echo", "none"], cwd=out, capture_output=True, text=True)
    total = time.perf_counter() - t0
    if r.returncode != 0:
        raise RuntimeError(f"bare LIGGGHTS failed: {(r.stdout + r.stderr)[-500:]}")
    loop, n = _loop_time(out / "log.bare")
    return {"wall_s": loop, "steps": n, "process_s": total, "steps_per_frame": spf}


def pipeline(engine: str, scene, state: dict, out: Path, window: bool) -> dict:
    old = os.environ.get("XVAL_MD_WINDOW_EVERY")
    if not window:
        os.environ["XVAL_MD_WINDOW_EVERY"] = "0"
    try:
        fn = B.tiled_lammps if engine == "lammps" else B.tiled_liggghts
        r = fn(scene, state, out, 1)
    finally:
        if old is None:
            os.environ.pop("XVAL_MD_WINDOW_EVERY", None)
        else:
            os.environ["XVAL_MD_WINDOW_EVERY"] = old
    from xval.trajectory import open_trajectory
    with open_trajectory(out / "trajectory.h5") as t:
        nfr = int(np.sum(t.stage == 1))
    loop, n = _loop_sum(out / ("log.lammps" if engine == "lammps" else "log.liggghts"))
    return {"wall_s": r["shear_wall_s"], "steps": r["steps"], "engine_run_s": r["engine_run_s"],
            "engine_loop_s": loop, "engine_loop_steps": n, "frames": nfr}


def _loop_sum(log: Path) -> tuple[float, int]:
    """The engine's own "Loop time" summed over every run of the shear (the tiled
    start has no compression run), and their steps: the same run's time inside
    the engine's step loop, so the pipeline's time outside it is measured free of
    the drift between runs."""
    m = _LOOP_RE.findall(log.read_text())
    return sum(float(t) for t, k in m if int(k) > 0), sum(int(k) for _, k in m)


#: the step loop of both LAMMPS generations (LIGGGHTS 3: libliggghts.so.3 exports it)
LOOP_FUNCTION = "LAMMPS_NS::Verlet::run(int)"


def _callgrind_wrapper(d: Path, binary: str) -> Path:
    """An executable that runs ``binary`` under callgrind counting the
    instructions of :data:`LOOP_FUNCTION` only, into ``cg.<pid>.out`` in the
    process's working directory."""
    w = d / "liggghts_callgrind"
    w.write_text("#!/bin/sh\n"
                 f"exec valgrind --tool=callgrind --toggle-collect='{LOOP_FUNCTION}' "
                 f'--callgrind-out-file="$PWD/cg.%p.out" {binary} "$@"\n')
    w.chmod(0o755)
    return w


def _instructions(d: Path) -> int:
    """The loop instructions of the callgrind outputs in ``d`` (its own process)."""
    counts = []
    for f in d.glob("cg.*.out"):
        m = re.search(r"^summary:\s*(\d+)", f.read_text(), re.M)
        if m:
            counts.append(int(m.group(1)))
    if len(counts) != 1:
        raise RuntimeError(f"{d}: {len(counts)} callgrind outputs")
    return counts[0]


def loop_instructions(scene, state: dict, steps: int, tmp: Path) -> dict:
    """LIGGGHTS's step-loop instructions, bare (frame dumps as in ``bare``) and in
    the pipeline (``pipeline_nowindow``), counted by callgrind: what the pipeline
    adds to the engine's own loop, free of the machine's speed (valgrind: about 60x
    slower)."""
    import shutil
    if shutil.which("valgrind") is None:
        raise SystemExit("--instructions needs valgrind (apt-get install valgrind)")
    binary = liggghts_binary()
    wrapper = _callgrind_wrapper(tmp, binary)
    bare = tmp / "bare_cg"
    bare_liggghts(scene, state, bare, steps, frames=True, binary=str(wrapper))
    old = os.environ.get(BINARY_ENV)
    os.environ[BINARY_ENV] = str(wrapper)
    try:
        pipe = tmp / "pipeline_cg"
        r = pipeline("liggghts", scene, state, pipe, window=False)
    finally:
        if old is None:
            os.environ.pop(BINARY_ENV, None)
        else:
            os.environ[BINARY_ENV] = old
    ib, ip = _instructions(bare), _instructions(pipe)
    nb = _loop_sum(bare / "log.bare")[1]
    return {"engine": "liggghts", "steps_bare": nb, "steps_pipeline": r["engine_loop_steps"],
            "loop_instructions_bare": ib, "loop_instructions_pipeline": ip,
            "loop_instructions_per_step_ratio": (ip / r["engine_loop_steps"]) / (ib / nb)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--engine", choices=[*B.MD_ENGINES, "both"], default="both")
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--source", default=None, help="folder of the N = 500 source run")
    ap.add_argument("--instructions", action="store_true",
                    help="also count LIGGGHTS's loop instructions bare and in the pipeline "
                         "(callgrind, one run each, about 60x slower)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "bench_md_native.json"))
    args = ap.parse_args(argv)
    engines = list(B.MD_ENGINES) if args.engine == "both" else [args.engine]
    src = Path(args.source or Path(tempfile.gettempdir()) / "xval_bench_md_source_n500")
    traj = B.source_run(src)
    state = B.tiled_state(traj, 1)
    n_atoms = len(state["velocity"])
    records, table = [], []
    for engine in engines:
        if not B.ENGINES[engine].available() or args.repeat < 1:
            continue
        scene = native_scene(state, args.steps, engine)
        bare_fn = bare_lammps if engine == "lammps" else bare_liggghts
        for rep in range(args.repeat):
            ways = ("bare", "pipeline_nowindow", "bare_nooutput", "pipeline")
            for way in (ways if rep % 2 == 0 else ways[::-1]):   # order effects cancel
                with tempfile.TemporaryDirectory() as tmp:
                    out = Path(tmp) / way
                    load = os.getloadavg()[0]
                    if way.startswith("bare"):
                        r = bare_fn(scene, state, out, args.steps, frames=(way == "bare"))
                    elif way == "pipeline":
                        r = pipeline(engine, scene.replace(**WINDOW_SCENE), state, out, window=True)
                    else:
                        r = pipeline(engine, scene, state, out, window=False)
                rec = {"engine": engine, "way": way, "rep": rep, "n_atoms": n_atoms, **r,
                       "atom_steps_per_s": n_atoms * r["steps"] / r["wall_s"], "load": load}
                records.append(rec)
                print(f"{engine:8s} {way:18s} {r['steps']} steps {r['wall_s']:.2f} s "
                      f"{rec['atom_steps_per_s']:.3g} atom-steps/s (load {load:.1f})", flush=True)
        med = {w: float(np.median([r["wall_s"] / r["steps"] for r in records
                                   if r["engine"] == engine and r["way"] == w]))
               for w in ("bare", "bare_nooutput", "pipeline", "pipeline_nowindow")}
        row = {"engine": engine, "n_atoms": n_atoms, "steps": args.steps,
               **{f"atom_steps_per_s_{w}": n_atoms / v for w, v in med.items()},
               "overhead_pipeline_vs_bare": med["pipeline"] / med["bare"] - 1.0,
               "overhead_pipeline_nowindow_vs_bare": med["pipeline_nowindow"] / med["bare"] - 1.0,
               "overhead_window_record": med["pipeline"] / med["pipeline_nowindow"] - 1.0,
               "cost_of_frame_dumps_bare": med["bare"] / med["bare_nooutput"] - 1.0}
        for w in ("pipeline", "pipeline_nowindow"):
            rs = [r for r in records if r["engine"] == engine and r["way"] == w]
            # the time outside the engine's loop, within each run, and the loop's speed
            # against the bare engine's (1.0 when the pipeline leaves the loop alone)
            row[f"outside_loop_{w}"] = float(np.median([r["wall_s"] / r["engine_loop_s"] - 1.0
                                                        for r in rs]))
            row[f"loop_vs_bare_{w}"] = float(np.median([r["engine_loop_s"] / r["engine_loop_steps"]
                                                        for r in rs])) / med["bare"]
        table.append(row)
        print(json.dumps(row, indent=1), flush=True)
    instructions = None
    if args.instructions and G.available():
        with tempfile.TemporaryDirectory() as tmp:
            instructions = loop_instructions(native_scene(state, args.steps, "liggghts"), state,
                                             args.steps, Path(tmp))
        print(json.dumps(instructions, indent=1), flush=True)
    Path(args.out).write_text(json.dumps({"benchmark": "bench_md_native", "records": records,
                                          "table": table, "instructions": instructions,
                                          "cpus": os.cpu_count()}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
