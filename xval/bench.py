"""``xval bench SCENE --out DIR [--quick]``: run time against error (work-precision).

Orchestration only, like :mod:`xval.sweep`: the settings grid is an ordinary
``xval sweep`` over engine-only axes (so every run has the same sample and
physics hash: only solver or contact-model settings move), run on one core
(``--workers 1``) so that a run's wall time is its single-core cost. The
analysis (reference, errors, Pareto front, table) lives in :mod:`compare.bench`,
which reads only the sweep's summaries and trajectories; :func:`cmd_bench`
(the ``xval bench`` command) calls both.

Grids (factors on the scene's own ``nscd.dt``; every other value absolute):

* ``QUICK_GRID``: NSCD ``nscd.dt`` x {0.5, 2} x ``nscd.tolerance`` {1e-4, 1e-2}
  (4 points, the tightest is the NSCD reference); LAMMPS ``md.stiffness``
  {1e3, 1e4} x ``md.dt_fraction`` {0.02, 0.05} (4 points; two kappa per
  dt_fraction give the rigid-limit extrapolation). 8 runs.
* ``FULL_GRID``: ``nscd.dt`` x {0.25, 0.5, 1, 2, 4} x ``nscd.tolerance``
  {1e-4, 1e-3, 1e-2} x ``nscd.iter_max`` {10, 200} x ``nscd.extrapolate_every``
  {0 (Aitken off), 4} (60 points); ``md.stiffness`` {1e3, 3e3, 1e4, 3e4} x
  ``md.dt_fraction`` {0.01, 0.02, 0.05} on LAMMPS and LIGGGHTS (24 points);
  2 replicas: 168 runs, at least 3h20m of core time on the 300-disk default scene
  by the sweep's cost model (which ignores dt and kappa: more in practice;
  ``xval bench inputs/default.toml --out DIR --dry-run`` lists them). ``--workers
  N`` runs N at a time, but every run's wall time then shares the machine.

Measured (2-core machine, load 3-8 from other work): the quick grid on
inputs/bench/tiny.toml (60 disks, I_e = 0.05, strain 0.6) takes about 2 minutes;
on inputs/default_quick.toml with ``--replicas 2 --set run.strain=1.2 --set
run.steady_from=0.3`` (16 runs) 5-10 minutes (benchmarks/results/xval_bench_default_quick*.json).

Layout of DIR::

    DIR/bench_sweep.toml   the generated sweep file
    DIR/sweep/             the sweep directory (rerun the command to continue it)
    DIR/bench.json         points, reference, machine facts (written last, atomic)
    DIR/bench.png          error against cost (log-log), one curve per engine, Pareto front
    DIR/bench.md           settings for a target accuracy, MD/NSCD cost ratio
"""
from __future__ import annotations

import json
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

from .engine_api import atomic_write_text
from .engines import MD_ENGINES, NAMES
from .runner import EXIT_FAIL, EXIT_INTERRUPTED, EXIT_OK, BadInput, available_engines, warn
from .scene import SceneError, did_you_mean, load_scene, parameter_docs

__all__ = ["QUICK_GRID", "FULL_GRID", "BenchError", "bench_grid", "sweep_text", "machine_facts", "LoadSampler",
           "BENCH_AXES", "cmd_bench"]

#: the axes a bench may vary (engine-only keys: the sample and physics hash never change)
BENCH_AXES = ("nscd.dt", "nscd.tolerance", "nscd.iter_max", "nscd.extrapolate_every",
              "md.stiffness", "md.dt_fraction")

#: quick grid: ``nscd.dt`` values are factors on the scene's dt
QUICK_GRID: dict[str, Any] = {
    "engines": ["nscd", "lammps"],
    "replicas": 1,
    "axes": {"nscd.dt": [0.5, 2.0], "nscd.tolerance": [1e-4, 1e-2],
             "md.stiffness": [1e3, 1e4], "md.dt_fraction": [0.02, 0.05]},
}

#: full grid (documented; runnable, long)
FULL_GRID: dict[str, Any] = {
    "engines": list(NAMES),
    "replicas": 2,
    "axes": {"nscd.dt": [0.25, 0.5, 1.0, 2.0, 4.0], "nscd.tolerance": [1e-4, 1e-3, 1e-2],
             "nscd.iter_max": [10, 200], "nscd.extrapolate_every": [0, 4],
             "md.stiffness": [1e3, 3e3, 1e4, 3e4], "md.dt_fraction": [0.01, 0.02, 0.05]},
}


class BenchError(SceneError):
    """Bad bench input (one line, exit 2)."""


def _parse_axis(item: str) -> tuple[str, list]:
    """``KEY=V1,V2,...`` -> (key, values); values parsed as numbers where they are."""
    if "=" not in item:
        raise BenchError(f"--axis {item!r}: expected KEY=V1,V2,...")
    key, text = (x.strip() for x in item.split("=", 1))
    if key not in BENCH_AXES:
        raise BenchError(f"--axis {key}: not a bench axis{did_you_mean(key, BENCH_AXES)} "
                         f"(known: {', '.join(BENCH_AXES)})")
    vals: list = []
    for t in text.split(","):
        t = t.strip()
        try:
            v: Any = int(t) if key in ("nscd.iter_max", "nscd.extrapolate_every") else float(t)
        except ValueError:
            raise BenchError(f"--axis {key}: value {t!r} is not a number") from None
        vals.append(v)
    if not vals:
        raise BenchError(f"--axis {key}: no values")
    return key, vals


def bench_grid(scene_path: str | Path, quick: bool, overrides: list[str] = (),
               axes: list[str] = (), engines: list[str] | None = None) -> dict[str, Any]:
    """The grid of one bench: engines, replicas and absolute axis values on this scene.

    Args:
        scene_path: the scene file.
        quick: the quick grid (else the full one).
        overrides: ``--set`` items on the scene.
        axes: ``--axis KEY=V1,V2`` items replacing a grid axis (absolute values, also dt).
        engines: engines to use (None: the grid's).

    Returns:
        dict: {"engines", "replicas", "axes": {key: [values]}, "scene_dt"}.

    Raises:
        SceneError: a scene that does not load, a bad axis (exit 2).
    """
    scene = load_scene(scene_path, list(overrides))
    g = QUICK_GRID if quick else FULL_GRID
    out_axes = {}
    for k, v in g["axes"].items():
        out_axes[k] = [f * scene.nscd.dt for f in v] if k == "nscd.dt" else list(v)
    docs = parameter_docs()
    for item in axes:
        k, v = _parse_axis(item)
        if k not in docs:
            raise BenchError(f"--axis {k}: unknown scene key")
        out_axes[k] = v
    eng = list(engines) if engines else list(g["engines"])
    return {"engines": eng, "replicas": g["replicas"], "axes": out_axes, "scene_dt": scene.nscd.dt,
            "grid": "quick" if quick else "full"}


def _toml(v) -> str:
    return json.dumps(v)


def sweep_text(scene_path: str | Path, grid: dict[str, Any], overrides: list[str] = ()) -> str:
    """The ``xval sweep`` file of this bench (base = the scene, the grid's axes)."""
    lines = ["# generated by xval bench: engine-only axes, every run on the same sample",
             "[sweep]", 'name = "bench"', f"base = {_toml(str(Path(scene_path).resolve()))}",
             f"engines = {_toml(grid['engines'])}", f"replicas = {grid['replicas']}",
             f"set = {_toml(list(overrides))}", ""]
    for k, vals in grid["axes"].items():
        section = k.split(".")[0]
        if section == "nscd" and "nscd" not in grid["engines"]:
            continue
        if section == "md" and not any(e in grid["engines"] for e in MD_ENGINES):
            continue
        lines += ["[[axis]]", f"key = {_toml(k)}", f"values = [{', '.join(repr(v) for v in vals)}]", ""]
    return "\n".join(lines)


def machine_facts() -> dict[str, Any]:
    """Cores, load average, platform, CPU model: what a cost figure depends on."""
    cpu = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cores_available": len(os.sched_getaffinity(0)), "cpu_count": os.cpu_count(),
            "cpu_model": cpu, "platform": platform.platform(), "python": platform.python_version(),
            "loadavg": list(os.getloadavg()), "time": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}


class LoadSampler:
    """Samples the machine's load while a bench runs: ``(time [s since the epoch], load1,
    runnable)`` every ``every`` seconds, runnable = the instantaneous count of runnable
    threads of /proc/loadavg less the sampler itself (a run shares its core when this
    exceeds the cores). Use as a context manager; ``samples`` holds the readings."""

    def __init__(self, every: float = 1.0):
        import threading
        self.every = every
        self.samples: list[tuple[float, float, int]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True, name="bench-load")

    def _read(self) -> tuple[float, float, int] | None:
        try:
            f = Path("/proc/loadavg").read_text().split()
            return time.time(), float(f[0]), max(0, int(f[3].split("/")[0]) - 1)
        except (OSError, ValueError, IndexError):
            try:
                return time.time(), os.getloadavg()[0], -1
            except OSError:
                return None

    def _run(self) -> None:
        while not self._stop.is_set():
            s = self._read()
            if s is not None:
                self.samples.append(s)
            self._stop.wait(self.every)

    def __enter__(self) -> "LoadSampler":
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(timeout=5)


def cmd_bench(args) -> int:
    """``xval bench``: a sweep over solver / contact-model settings on one scene,
    then cost and error of every setting against one reference (compare.bench). Exit 0 when
    every run completed, 1 when some failed (the analysis uses the rest), 2 bad input."""
    import tempfile
    from . import sweep as sw
    from compare.bench import BenchInputError, analyse, write_outputs
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise BadInput(f"--out {out}: exists and is not a directory")
    if args.workers < 1:
        raise BadInput("--workers: must be >= 1")
    engines = None
    if args.engines:
        engines = [e.strip() for e in args.engines.split(",") if e.strip()]
        for e in engines:
            if e not in NAMES:
                raise BadInput(f"--engines: unknown engine {e!r}{did_you_mean(e, NAMES)} (known: {', '.join(NAMES)})")
    if args.replicas is not None and args.replicas < 1:
        raise BadInput("--replicas: must be >= 1")
    grid = bench_grid(args.scene, args.quick, args.set or [], args.axis or [], engines)
    if args.replicas is not None:
        grid["replicas"] = args.replicas
    grid["engines"] = available_engines(grid["engines"], "bench", strict=bool(engines))
    if "nscd" not in grid["engines"] and args.reference == "nscd":
        raise BadInput("--reference nscd: the bench has no nscd engine")
    text = sweep_text(args.scene, grid, args.set or [])
    with tempfile.TemporaryDirectory() as td:  # validate the whole grid before DIR is touched
        tmp = Path(td) / "bench_sweep.toml"
        tmp.write_text(text)
        checked = sw.load_sweep(tmp, [], workers=args.workers)
    if args.dry_run:  # the runs and their estimated cost; nothing written
        warn(checked.warnings)
        print(sw.dry_run(checked, out / "sweep", args.workers, force=args.force))
        return EXIT_OK
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench.json").unlink(missing_ok=True)  # never a stale result beside a new sweep
    atomic_write_text(out / "bench_sweep.toml", text)
    plan = sw.load_sweep(out / "bench_sweep.toml", [], workers=args.workers)
    before = machine_facts()
    t0 = time.perf_counter()
    with LoadSampler() as load:
        rc = sw.run_sweep(plan, out / "sweep", args.workers, force=args.force, quiet=args.quiet)
    if rc == EXIT_INTERRUPTED:
        raise KeyboardInterrupt
    after = machine_facts()
    try:
        rep = analyse(out / "sweep", reference=args.reference, load_samples=load.samples)
    except BenchInputError as e:
        print(f"xval bench: {e}", file=sys.stderr)
        return EXIT_FAIL
    rep["scene"] = str(Path(args.scene).resolve())
    rep["grid"] = grid
    rep["machine"] = {**{k: v for k, v in before.items() if k != "loadavg"},
                      "loadavg_before": before["loadavg"], "loadavg_after": after["loadavg"],
                      "workers": args.workers, "sweep_wall_s": time.perf_counter() - t0,
                      "load1_during": [min((x[1] for x in load.samples), default=None),
                                       max((x[1] for x in load.samples), default=None)]}
    write_outputs(rep, out)
    if not args.quiet:
        print((out / "bench.md").read_text())
    print(f"bench: {len(rep['points'])} settings; {out / 'bench.json'}", file=sys.stderr)
    return EXIT_OK if rc == EXIT_OK else EXIT_FAIL
