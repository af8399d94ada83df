"""Benchmark of the MD pipelines (LAMMPS, LIGGGHTS): atom-steps per second and wall
time per disk per unit strain of the shear stage, for N disks and 1 or 2 MPI ranks.

Run on demand (not a test)::

    python benchmarks/bench_md.py --sizes 500 1000 2000 --ranks 1 2 --strain 0.05
    python benchmarks/bench_md.py --engine liggghts --quick

``--engine lammps|liggghts|both`` picks the pipeline(s) (default lammps);
``--quick`` is N = 500 only, one rank, strain 0.02 (a smoke-size figure).
Writes ``benchmarks/results/bench_md_<engine>.json`` (``bench_md_<engine>_quick.json``
with --quick; one record per run, with the machine: CPU count, load average
before each run). Each scene is the default scene (kappa 1e4, I_e = 0.01, e = 0.1,
R = 0.5, k = 1.7, counter-moving walls) scaled to N disks in a square-ish cell
(L = sqrt(N) d); compression is shortened (max_wall_speed 5 m/s, settle
tolerance 0.05, at most 0.4 s) because only the shear stage is timed. Its wall
time includes the pipeline's own overhead (LAMMPS: overlap sampling every 100
steps, frames, series; LIGGGHTS: the stdin round trips, frames, series), i.e.
what a user gets; ``engine_run_s`` (LAMMPS only) is the time inside LAMMPS ``run``.

Large N without the compression (``--tiled``)::

    python benchmarks/bench_md.py --tiled --engine both --tiles 8 16 32 --ranks 1 2 --steps 4000

The N = 500 bench scene is run once through the LAMMPS pipeline (compression,
shear to strain 0.05; kept in ``--source``, default ``$TMPDIR/xval_bench_md_source_n500``,
and reused); its last frame (positions, radii, velocities, spins, wall shifts,
h) is tiled k times in x (L -> k L, N = 500 k) and sheared for ``--steps``
steps by the pipelines' own shear stage (the shared ``protocol.Protocol`` with
the LAMMPS adapter under mpiexec, 1 and 2 ranks, and the LIGGGHTS adapter, 1 rank), with
the pipelines' own data file (``mapping.data_file_text`` + a Velocities
section), input text and fixes. Before timing: the tiled start's overlaps
(equal to the source frame's, none beyond the blow-up bound); over the timed
window: the grains' mean force on the top wall / (Sigma L), contact
sigma_yy / Sigma, h drift, every body in the last frame. Writes
``benchmarks/results/bench_md_<engine>_tiled.json`` (records and a per (N,
ranks) median ``table``). The k copies start identical and stay (almost)
identical, so the per-atom work equals that of the N = 500 steady state; the
contacts' tangential spring history is not carried over.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from md_reference import lammps as L  # noqa: E402
from md_reference.lammps import input as LI  # noqa: E402
from md_reference.lammps import launch as LL  # noqa: E402
from md_reference.lammps import pipeline as LP  # noqa: E402
from md_reference.mapping import (data_file_text, float_text, protocol_timings,  # noqa: E402
                                  soft_contact_parameters)
from xval.engine_api import RunOptions  # noqa: E402
from xval.engines import MD_ENGINES, engine_module  # noqa: E402
from xval.scene import DEFAULT_SCENE_PATH, SceneError, load_scene  # noqa: E402

ENGINES = {e: engine_module(e) for e in MD_ENGINES}

#: --quick: sizes, ranks, strain
QUICK = ([500], [1], 0.02)


def bench_scene(n: int, strain: float):
    """The default scene scaled to n disks (square-ish cell)."""
    length = max(10.0, math.sqrt(n))
    # loose box: the placement grid holds n disks (pitch 1.05 d_max = 1.4 d)
    ncol = int(length / 1.4)
    height = 1.4 * (math.ceil(n / ncol) + 1) + 1.5
    return load_scene(DEFAULT_SCENE_PATH, [
        f"particles.n={n}", f"geometry.length={length}", f"geometry.height={height}",
        f"run.strain={strain}", "run.output_every=0.01", "compression.max_wall_speed=5.0",
        "compression.settle_tolerance=0.05", "compression.max_time=0.4"])


def bench_one(engine: str, n: int, ranks: int, strain: float, window: bool = True) -> dict:
    """One shear run of ``engine`` on the n-disk scene -> a benchmark record
    (``window=False``: without the window record, XVAL_MD_WINDOW_EVERY=0)."""
    mod = ENGINES[engine]
    scene = bench_scene(n, strain)
    load = os.getloadavg()
    old = os.environ.get("XVAL_MD_WINDOW_EVERY")
    if not window:
        os.environ["XVAL_MD_WINDOW_EVERY"] = "0"
    try:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            res = mod.run(scene, Path(tmp) / "run", RunOptions(quiet=True, mpi=ranks))
            total = time.perf_counter() - t0
    finally:
        if old is None:
            os.environ.pop("XVAL_MD_WINDOW_EVERY", None)
        else:
            os.environ["XVAL_MD_WINDOW_EVERY"] = old
    n_atoms = n + 2 * scene.n_wall * scene.walls.rows
    engine_s = res.solver.get("shear_lammps_run_time_s")
    return {
        "engine": engine, "n": n, "n_atoms": n_atoms, "ranks": ranks,
        "strain": res.strain, "shear_steps": res.steps, "shear_wall_s": res.wall_time_s,
        "compression_steps": res.solver["compression_steps"],
        "compression_wall_s": res.compression_time_s, "total_wall_s": total,
        "atom_steps_per_s": res.steps * n_atoms / res.wall_time_s,
        "wall_s_per_disk_per_strain": res.wall_time_s / (n * res.strain),
        "engine_run_s": engine_s,
        "engine_atom_steps_per_s": res.steps * n_atoms / engine_s if engine_s else None,
        "dt": res.solver["dt"], "kappa": res.solver["kappa"],
        "machine": {"cpus": os.cpu_count(), "loadavg_before": load,
                    "platform": platform.platform()},
        "engine_version": res.versions.get("engine_version"),
        "window": bool(window), "window_samples": res.solver.get("window_samples"),
    }


def main_window(args, engines) -> int:
    """``--window``: the window record's cost, runs with and without it alternated
    (``--repeat`` pairs) on the N-disk bench scene (first of ``--sizes``), one rank;
    writes ``benchmarks/results/bench_md_window.json`` (records, and per engine the
    median shear wall time both ways and the overhead)."""
    n = args.sizes[0]
    records, table = [], []
    for engine in engines:
        if not ENGINES[engine].available():
            continue
        for rep in range(args.repeat):
            for window in (False, True):
                rec = bench_one(engine, n, 1, args.strain, window=window)
                records.append(rec)
                print(f"{engine:8s} N = {n} window {window!s:5s}: shear {rec['shear_wall_s']:.2f} s "
                      f"({rec['atom_steps_per_s']:.3g} atom-steps/s, {rec['window_samples']} samples; "
                      f"load {rec['machine']['loadavg_before'][0]:.1f})", flush=True)
        on = [r["shear_wall_s"] / r["shear_steps"] for r in records if r["engine"] == engine and r["window"]]
        off = [r["shear_wall_s"] / r["shear_steps"] for r in records if r["engine"] == engine and not r["window"]]
        if on and off:
            table.append({"engine": engine, "n": n, "s_per_step_window": float(np.median(on)),
                          "s_per_step_without": float(np.median(off)),
                          "overhead": float(np.median(on) / np.median(off) - 1.0)})
            print(f"{engine}: window record overhead {100 * table[-1]['overhead']:+.1f} % of the shear "
                  "wall time (medians per step)", flush=True)
    out = Path(args.out) if args.out else ROOT / "benchmarks" / "results" / "bench_md_window.json"
    out.write_text(json.dumps({"benchmark": "bench_md --window", "strain": args.strain,
                               "records": records, "table": table}, indent=1))
    return 0


# --------------------------------------------------------------------------
# large N from a dense start: the N = 500 steady state tiled k times in x
# --------------------------------------------------------------------------
#
# The compression stage costs 5-20 minutes per scene at N >= 4000 on a 2-core
# machine, so N = 500 k is measured from the N = 500 scene's compressed and
# sheared state (the last frame of its trajectory.h5), replicated k times along
# x (L -> k L; grains and wall disks shifted by multiples of L, velocities and
# spins copied), then sheared for a fixed number of steps by the pipelines' own
# shear stage: the shared protocol (md_reference.protocol.Protocol) with the
# LAMMPS and LIGGGHTS adapters, only the compression replaced
# by "start from this state". Input text, data file, contact law and fixes are
# the pipelines' own (setup_script / setup_text, data_file_text, shear_script /
# shear_text); the data file gets a Velocities section. The tangential spring
# history of the contacts is not carried over (it rebuilds within a few t_c).

TILED_START = "tiled x {k} from the N={n} steady state"
TILED_STATE, TILED_JOB = "tiled_state.npz", "tiled_job.json"


def source_run(source_dir: Path, n: int = 500, strain: float = 0.05) -> Path:
    """The N = n bench scene run once through the LAMMPS pipeline (compression and
    shear to ``strain``) into ``source_dir``; reused when its trajectory exists."""
    traj = source_dir / "trajectory.h5"
    if traj.exists():
        return traj
    scene = bench_scene(n, strain)
    L.run(scene, source_dir, RunOptions(quiet=True))
    (source_dir / "scene.toml").write_text(scene.to_toml())
    return traj


def tiled_state(traj_path: Path, k: int) -> dict:
    """The last frame of ``traj_path`` tiled k times in x -> arrays of the tiled
    system (grains then bottom then top wall disks) and the tiled Sample."""
    from xval.sample import Sample
    from xval.trajectory import open_trajectory
    with open_trajectory(traj_path) as tr:
        scene0 = tr.scene()
        fr = tr.frame(-1)
        L0, nb, nt = tr.length, tr.n_bottom, tr.n_top
        r_grain = tr.radius[: tr.n_grains].copy()
        rw = tr.wall_radius
    n0 = len(r_grain)
    pos0, vel0, om0 = fr.position, fr.velocity, fr.angular_velocity
    wall0 = fr.wall_position
    bot0, top0 = wall0[:nb], wall0[nb:]
    kL = k * L0
    shifts = np.arange(k) * L0

    def tile(x):
        out = np.concatenate([x + np.array([s, 0.0]) for s in shifts])
        out[:, 0] = np.mod(out[:, 0], kL)
        out[:, 0] = np.where(out[:, 0] >= kL, 0.0, out[:, 0])
        return out

    pos, bot, top = tile(pos0), tile(bot0), tile(top0)
    vel = np.tile(vel0, (k, 1))
    om = np.tile(om0, k)
    radius = np.tile(r_grain, k)
    h = float(top0[0, 1] - bot0[0, 1])
    if abs(bot0[0, 1]) > 1e-9 * scene0.d:
        raise RuntimeError(f"bottom wall moved in y ({bot0[0, 1]} m): the tiled h would be wrong")
    sample = Sample(position=pos, radius=radius, bottom_wall=bot, top_wall=top,
                    wall_radius=rw, length=kL, height=h)
    # walls: copied velocities (bottom at -v or 0; top v_x and v_y)
    wall_v = np.vstack([np.tile(fr.bottom_velocity, (k * nb, 1)), np.tile(fr.top_velocity, (k * nt, 1))])
    return {"scene0": scene0, "sample": sample, "velocity": np.vstack([vel, wall_v]),
            "omega": np.concatenate([om, np.zeros(k * (nb + nt))]), "h": h, "k": k, "n0": n0,
            "source_strain": float(fr.strain), "source_step": int(fr.step), "L0": L0}


def tiled_scene(scene0, k: int, h: float, steps: int, engine: str):
    """The source scene with L -> k L, N -> k N and run.strain giving ``steps``
    shear steps at height h (one frame at the start, one at the end)."""
    n_wall0 = scene0.n_wall
    sc = scene0.replace(**{
        "geometry.length": k * n_wall0 * scene0.wall_spacing / scene0.d,
        "particles.n": k * scene0.particles.n, "run.strain": 1.0, "run.output_every": 1.0})
    if sc.n_wall != k * n_wall0 or abs(sc.length - k * scene0.length) > 1e-12 * sc.length:
        raise RuntimeError(f"tiled scene: n_wall {sc.n_wall} != {k} x {n_wall0}")
    params = soft_contact_parameters(sc, engine)
    incr = sc.strain_increment(sc.wall_speed(h), params.dt, h)
    strain = steps * incr * (1.0 - 1e-6)
    return sc.replace(**{"run.strain": strain, "run.output_every": strain})


def velocities_section(velocity: np.ndarray, omega: np.ndarray) -> str:
    """A data-file ``Velocities`` section (atom_style sphere / granular:
    id vx vy vz wx wy wz), body-index order."""
    lines = ["", "Velocities", ""]
    for i, ((vx, vy), w) in enumerate(zip(velocity, omega)):
        lines.append(f"{i + 1} {float_text(vx)} {float_text(vy)} 0.0 0.0 0.0 {float_text(w)}")
    lines.append("")
    return "\n".join(lines)


def start_checks(state: dict, scene, engine: str) -> dict:
    """Sanity of the tiled start: its overlaps equal the source frame's (exact
    periodic copies), none beyond the pipeline's blow-up bound."""
    from md_reference.common import overlaps
    s = state["sample"]
    x = np.vstack([s.position, s.bottom_wall, s.top_wall])
    r = np.concatenate([s.radius, np.full(len(s.bottom_wall) + len(s.top_wall), s.wall_radius)])
    is_wall = np.arange(len(x)) >= s.n
    ov = overlaps(x, r, s.length, exclude_among=is_wall)
    bound = protocol_timings(scene, soft_contact_parameters(scene, engine)).overlap_bound
    return {"start_pairs_touching": int(len(ov)),
            "start_overlap_max_d": float(ov.max() / scene.d) if len(ov) else 0.0,
            "start_overlap_mean_d": float(ov.mean() / scene.d) if len(ov) else 0.0,
            "overlap_bound_d": bound / scene.d,
            "start_pairs_beyond_bound": int(np.sum(ov > bound)),
            "start_h_d": state["h"] / scene.d}


def window_checks(traj_path: Path, scene) -> dict:
    """Over the timed window (shear stage of the tiled run): the grains' mean
    force on the top wall / (Sigma L), contact sigma_yy / Sigma, h drift, and the
    last frame holds every body (no lost atoms)."""
    from xval.trajectory import open_trajectory
    with open_trajectory(traj_path) as tr:
        ser = tr.series()
        last = tr.frame(-1)
        nbody = tr.n_grains + tr.n_bottom + tr.n_top
    sh = ser["stage"] == 1
    fy = ser["wall_force_top"][sh, 1]
    syy = ser["stress_contact"][sh, 1]
    h = ser["h"][sh]
    SL = scene.pressure * scene.length
    half = len(fy) // 2
    return {"series_rows": int(sh.sum()),
            "top_force_over_sigma_L": float(fy.mean() / SL),
            "top_force_over_sigma_L_2nd_half": float(fy[half:].mean() / SL) if half else None,
            "sigma_yy_over_sigma": float(syy.mean() / scene.pressure),
            "sigma_yy_over_sigma_2nd_half": float(syy[half:].mean() / scene.pressure) if half else None,
            "h_drift_rel": float((h[-1] - h[0]) / h[0]) if len(h) else None,
            "bodies_in_last_frame": int(len(last.position) + len(last.wall_position)),
            "bodies": nbody,
            "end_velocity_finite": bool(np.all(np.isfinite(last.velocity)))}


class TiledProtocol:
    """The shared MD protocol with the compression replaced by a zero-step start
    at the tiled state (h = the sample's height): made on first use, so that the
    import stays light."""

    def __new__(cls, *args, **kwargs):
        from md_reference.protocol import Protocol

        class _Tiled(Protocol):
            def compress(self):
                self.run_chunk(0)   # force / compute setup at the tiled state (no steps)
                self.consume_series()
                self.state.compression_settled = True
                self.start_shear(float(self.sample.height))
        return _Tiled(*args, **kwargs)


def _lammps_tiled_driver(out: Path) -> int:
    """Body of ``bench_md.py --lammps-tiled-driver DIR`` (every MPI rank): the
    pipeline's LAMMPS driver with the tiled sample and no compression stage."""
    from md_reference.lammps import adapter as LA
    from md_reference.lammps import driver as D
    from md_reference.protocol import BlowUp
    from xval.sample import Sample

    z = np.load(out / TILED_STATE)
    sample = Sample(position=z["position"], radius=z["radius"], bottom_wall=z["bottom_wall"],
                    top_wall=z["top_wall"], wall_radius=float(z["wall_radius"]),
                    length=float(z["length"]), height=float(z["height"]))

    from md_reference.mapping import protocol_timings as _pt
    from xval.engine_api import atomic_write_text
    from xval.scene import scene_from_toml
    os.chdir(out)
    job = json.loads((out / LI.JOB_FILE).read_text())
    eng = None
    try:
        scene = scene_from_toml(job["scene_toml"])
        params = soft_contact_parameters(scene, "lammps")
        timings = _pt(scene, params)
        eng = LA.LammpsEngine(out, scene, sample, params, timings)
        proto = TiledProtocol(eng, scene, sample, params, timings, out, resume=False,
                              versions=job.get("versions", {}), quiet=True)
        st = proto.run()
        if eng.root:
            atomic_write_text(out / LI.RESULT_FILE,
                              json.dumps(D.result_dict(st, scene, proto.nbody, eng.nranks)))
        # a collective call after rank 0's last frame and result.json: without it
        # rank 1 exits first and mpiexec ends rank 0 mid-write (seen at N = 16000)
        eng.close()
        return 0
    except BaseException as e:  # noqa: BLE001
        msg = ("physical: " + str(e)) if isinstance(e, BlowUp) else D._lammps_message(e)
        if eng is None or eng.root:
            (out / LI.ERROR_FILE).write_text(msg + "\n")
        sys.stderr.write(f"bench_md tiled driver: {msg}\n")
        sys.stderr.flush()
        os._exit(1)


def _write_tiled_inputs(out: Path, scene, state: dict, engine: str) -> None:
    s = state["sample"]
    out.mkdir(parents=True, exist_ok=True)
    np.savez(out / TILED_STATE, position=s.position, radius=s.radius, bottom_wall=s.bottom_wall,
             top_wall=s.top_wall, wall_radius=s.wall_radius, length=s.length, height=s.height)


def tiled_lammps(scene, state: dict, out: Path, ranks: int) -> dict:
    """One tiled run in LAMMPS (the pipeline's driver, ``ranks`` MPI ranks)."""
    import subprocess
    params = soft_contact_parameters(scene, "lammps")
    timings = protocol_timings(scene, params)
    s = state["sample"]
    _write_tiled_inputs(out, scene, state, "lammps")
    (out / LI.DATA_FILE).write_text(data_file_text(scene, s, params)
                                   + velocities_section(state["velocity"], state["omega"]))
    (out / LI.INPUT_FILE).write_text(LI.input_script(scene, s, params, timings))
    versions = LP._engine_versions()
    (out / LI.JOB_FILE).write_text(json.dumps({"scene_toml": scene.to_toml(), "resume": False,
                                              "quiet": True, "mpi": ranks, "versions": versions}))
    cmd = [sys.executable, str(Path(__file__).resolve()), "--lammps-tiled-driver", str(out)]
    if ranks > 1:
        cmd = [str(LL.mpiexec_path()), "-n", str(ranks)] + cmd
    env = dict(os.environ, OMP_NUM_THREADS="1")
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=str(out), env=env, stdout=subprocess.DEVNULL)
    total = time.perf_counter() - t0
    if proc.returncode != 0 or not (out / LI.RESULT_FILE).exists():
        err = out / LI.ERROR_FILE
        raise RuntimeError("LAMMPS tiled run failed: " + (err.read_text().strip() if err.exists()
                                                          else f"exit {proc.returncode}"))
    res = json.loads((out / LI.RESULT_FILE).read_text())
    return {"steps": int(res["steps"]), "strain": float(res["strain"]),
            "shear_wall_s": float(res["wall_time_s"]), "engine_run_s": float(res["lammps_run_time_s"]),
            "setup_wall_s": float(res["compression_time_s"]), "total_wall_s": total,
            "max_overlap_d": float(res["max_overlap"]), "mean_overlap_d": float(res["mean_overlap"]),
            "n_atoms_end": int(res["n_atoms"]), "ranks_reported": int(res["ranks"]),
            "dt": params.dt, "kappa": params.kappa,
            "engine_version": versions.get("engine_version")}


def tiled_liggghts(scene, state: dict, out: Path, ranks: int) -> dict:
    """One tiled run in LIGGGHTS (the pipeline's _Run with the tiled sample and
    the compression stage replaced by a zero-step start)."""
    from md_reference.liggghts import input as lin
    from md_reference.liggghts.adapter import LiggghtsEngine
    from md_reference.liggghts.pipeline import _result
    from md_reference.liggghts.restitution import measure_restitution
    from xval.trajectory import STAGE_COMPRESSION
    s = state["sample"]
    vel, om = state["velocity"], state["omega"]

    from md_reference.mapping import protocol_timings as _pt
    from xval.engine_api import base_versions

    def run_tiled():
        params = soft_contact_parameters(scene, "liggghts")
        timings = _pt(scene, params)
        tables = lin.contact_tables(scene, s, params)
        e_check = measure_restitution(scene, out / "restitution", params=params, tables=tables,
                                        sample=s)
        out.mkdir(parents=True, exist_ok=True)
        (out / "data.liggghts").write_text(data_file_text(
            scene, s, params, types=lin.atom_types(tables, s), n_types=tables.n_types)
            + velocities_section(vel, om))
        eng = LiggghtsEngine(out, scene, s, params, timings, tables, mpi=ranks)
        proto = TiledProtocol(eng, scene, s, params, timings, out, resume=False,
                              versions=base_versions(), quiet=True)
        try:
            st = proto.run()
            eng.close()
        except BaseException:
            eng.kill()
            raise
        return _result(scene, params, timings, tables, st, proto.versions, e_check, ranks=ranks,
                         chunk_max=eng.chunk_limit(timings))

    params = soft_contact_parameters(scene, "liggghts")
    t0 = time.perf_counter()
    res = run_tiled()
    total = time.perf_counter() - t0
    return {"steps": res.steps, "strain": res.strain, "shear_wall_s": res.wall_time_s,
            "engine_run_s": None, "setup_wall_s": res.compression_time_s, "total_wall_s": total,
            "max_overlap_d": res.max_overlap, "mean_overlap_d": res.mean_overlap,
            "n_atoms_end": None, "ranks_reported": ranks, "dt": params.dt, "kappa": params.kappa,
            "engine_version": res.versions.get("engine_version")}


def bench_tiled(engine: str, state: dict, ranks: int, steps: int, keep: Path | None = None) -> dict:
    """One timed shear of the tiled system -> a benchmark record."""
    k = state["k"]
    scene = tiled_scene(state["scene0"], k, state["h"], steps, engine)
    n = scene.particles.n
    n_atoms = n + 2 * scene.n_wall * scene.walls.rows
    checks = start_checks(state, scene, engine)
    load = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        out = (keep if keep is not None else Path(tmp)) / f"{engine}_N{n}_r{ranks}"
        fn = tiled_lammps if engine == "lammps" else tiled_liggghts
        r = fn(scene, state, out, ranks)
        checks.update(window_checks(out / "trajectory.h5", scene))
    load_after = os.getloadavg()
    eng = r["engine_run_s"]
    return {
        "engine": engine, "n": n, "n_atoms": n_atoms, "ranks": ranks,
        "start": TILED_START.format(k=k, n=state["n0"]), "tiles": k,
        "source": {"n": state["n0"], "strain": state["source_strain"], "step": state["source_step"]},
        "strain": r["strain"], "shear_steps": r["steps"], "shear_wall_s": r["shear_wall_s"],
        "setup_wall_s": r["setup_wall_s"], "total_wall_s": r["total_wall_s"],
        "atom_steps_per_s": r["steps"] * n_atoms / r["shear_wall_s"],
        "wall_s_per_disk_per_strain": r["shear_wall_s"] / (n * r["strain"]),
        "engine_run_s": eng,
        "engine_atom_steps_per_s": r["steps"] * n_atoms / eng if eng else None,
        "engine_wall_s_per_disk_per_strain": eng / (n * r["strain"]) if eng else None,
        "max_overlap_d": r["max_overlap_d"], "mean_overlap_d": r["mean_overlap_d"],
        "checks": checks, "dt": r["dt"], "kappa": r["kappa"],
        "machine": {"cpus": os.cpu_count(), "loadavg_before": load, "loadavg_after": load_after,
                    "platform": platform.platform(),
                    "note": "2 cores shared with other work (see load averages)"},
        "engine_version": r["engine_version"],
    }


def tiled_table(records: list[dict]) -> list[dict]:
    """Per (N, ranks): the median over repeats of the rates (and their spread)."""
    groups: dict = {}
    for r in records:
        groups.setdefault((r["n"], r["ranks"]), []).append(r)
    rows = []
    for (n, ranks), rs in sorted(groups.items()):
        a = [r["atom_steps_per_s"] for r in rs]
        e = [r["engine_atom_steps_per_s"] for r in rs if r.get("engine_atom_steps_per_s")]
        rows.append({"n": n, "ranks": ranks, "runs": len(rs),
                     "atom_steps_per_s": float(np.median(a)),
                     "atom_steps_per_s_range": [min(a), max(a)],
                     "wall_s_per_disk_per_strain": float(np.median(
                         [r["wall_s_per_disk_per_strain"] for r in rs])),
                     "engine_atom_steps_per_s": float(np.median(e)) if e else None,
                     "engine_wall_s_per_disk_per_strain": float(np.median(
                         [r["engine_wall_s_per_disk_per_strain"] for r in rs]))
                     if e else None,
                     "loadavg_before": [r["machine"]["loadavg_before"][0] for r in rs]})
    return rows


def main_tiled(args, engines) -> int:
    results = ROOT / "benchmarks" / "results"
    src = Path(args.source or (Path(tempfile.gettempdir()) / "xval_bench_md_source_n500"))
    traj = source_run(src)
    code = 0
    for engine in engines:
        if not ENGINES[engine].available():
            print(f"bench_md: {engine} not available", file=sys.stderr)
            code = 3
            continue
        out = (Path(args.out) / f"bench_md_{engine}_tiled.json" if args.out
               else results / f"bench_md_{engine}_tiled.json")
        out.parent.mkdir(parents=True, exist_ok=True)
        records = json.loads(out.read_text())["records"] if (args.append and out.exists()) else []
        ranks_list = args.ranks if engine == "lammps" else [1]
        for rep, k, ranks in [(rep, k, ranks) for rep in range(args.repeat) for k in args.tiles
                              for ranks in ranks_list]:
            state = tiled_state(traj, k)
            try:
                rec = bench_tiled(engine, state, ranks, args.steps)
                rec["repeat"] = rep
            except (RuntimeError, SceneError) as e:
                print(f"bench_md: {engine} tiled x {k} ranks {ranks} failed: {e}", file=sys.stderr)
                code = 1
                continue
            records.append(rec)
            c = rec["checks"]
            alone = (f"engine alone {rec['engine_atom_steps_per_s']:.3g}; "
                     if rec["engine_atom_steps_per_s"] else "")
            print(f"{engine:8s} N = {rec['n']:6d} ranks {ranks} (tiled x {k}): "
                  f"{rec['atom_steps_per_s']:.3g} atom-steps/s, {rec['wall_s_per_disk_per_strain']:.3g} "
                  f"s per disk per strain ({alone}{rec['shear_steps']} steps in "
                  f"{rec['shear_wall_s']:.1f} s; F_top/(Sigma L) {c['top_force_over_sigma_L']:.3f}, "
                  f"syy/Sigma {c['sigma_yy_over_sigma']:.3f}, max overlap "
                  f"{rec['max_overlap_d']:.3g} d; load {rec['machine']['loadavg_before'][0]:.1f})",
                  flush=True)
            out.write_text(json.dumps({"benchmark": "bench_md", "engine": engine, "mode": "tiled",
                                       "start": "tiled x k from the N=500 steady state",
                                       "steps": args.steps, "table": tiled_table(records),
                                       "records": records}, indent=1))
    return code


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--engine", choices=[*MD_ENGINES, "both"], default="lammps")
    ap.add_argument("--quick", action="store_true",
                    help="N = 500 only, one rank, strain 0.02 (overrides --sizes/--ranks/--strain)")
    ap.add_argument("--sizes", type=int, nargs="+", default=[500, 1000, 2000, 4000, 8000, 16000])
    ap.add_argument("--ranks", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--strain", type=float, default=0.05)
    ap.add_argument("--out", default=None,
                    help="JSON file (one engine) or folder (both); default benchmarks/results/")
    ap.add_argument("--tiled", action="store_true",
                    help="N = 500 k from the tiled N = 500 steady state (--tiles, --steps)")
    ap.add_argument("--tiles", type=int, nargs="+", default=[8, 16, 32])
    ap.add_argument("--steps", type=int, default=4000, help="--tiled: shear steps timed")
    ap.add_argument("--source", default=None, help="--tiled: folder of the N = 500 source run")
    ap.add_argument("--repeat", type=int, default=1, help="--tiled: passes over all cases")
    ap.add_argument("--append", action="store_true", help="--tiled: add to the existing JSON")
    ap.add_argument("--window", action="store_true",
                    help="cost of the window record: runs with and without it (--sizes[0], --repeat)")
    ap.add_argument("--lammps-tiled-driver", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.lammps_tiled_driver:
        return _lammps_tiled_driver(Path(args.lammps_tiled_driver).resolve())
    if args.window:
        return main_window(args, list(MD_ENGINES) if args.engine == "both" else [args.engine])
    if args.tiled:
        return main_tiled(args, list(MD_ENGINES) if args.engine == "both" else [args.engine])
    if args.quick:
        args.sizes, args.ranks, args.strain = QUICK
    engines = list(MD_ENGINES) if args.engine == "both" else [args.engine]
    results = ROOT / "benchmarks" / "results"
    code = 0
    for engine in engines:
        if not ENGINES[engine].available():
            print(f"bench_md: {engine} not available", file=sys.stderr)
            code = 3
            continue
        name = f"bench_md_{engine}{'_quick' if args.quick else ''}.json"
        if args.out is None:
            out = results / name
        else:
            out = Path(args.out) / name if args.engine == "both" else Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        records = []
        for n in args.sizes:
            for ranks in args.ranks:
                try:
                    rec = bench_one(engine, n, ranks, args.strain)
                except SceneError as e:  # e.g. --mpi without mpirun for LIGGGHTS
                    print(f"bench_md: {engine} N = {n} ranks {ranks} skipped: {e}", file=sys.stderr)
                    continue
                records.append(rec)
                alone = (f"engine alone {rec['engine_atom_steps_per_s']:.3g}; "
                         if rec["engine_atom_steps_per_s"] else "")
                print(f"{engine:8s} N = {n:6d} ranks {ranks}: {rec['atom_steps_per_s']:.3g} atom-steps/s, "
                      f"{rec['wall_s_per_disk_per_strain']:.3g} s per disk per strain ({alone}shear "
                      f"{rec['shear_steps']} steps in {rec['shear_wall_s']:.1f} s; load "
                      f"{rec['machine']['loadavg_before'][0]:.1f})", flush=True)
                out.write_text(json.dumps({"benchmark": "bench_md", "engine": engine,
                                           "quick": bool(args.quick), "records": records}, indent=1))
    return code


if __name__ == "__main__":
    sys.exit(main())
