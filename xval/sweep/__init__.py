"""``xval sweep``: families of runs, on a local process pool or a Dask cluster, resumable.

Modules: :mod:`.plan` (the sweep file -> validated runs), :mod:`.cost` (estimated
wall times, the dry run), :mod:`.index` (the sweep directory: index, table, each
run's mode), :mod:`.progress` (the progress line), :mod:`.execution` (jobs, the
local pool and Dask, Ctrl-C), :mod:`.command` (``xval sweep``).

Orchestration only: every run is an ordinary ``xval run`` in its own process
(``python -m xval.cli run ...``), so a job owns its numba threads or MPI ranks,
stops cleanly on SIGINT and continues with ``--resume``. No engine is imported
here (the up-front validation calls :func:`xval.runner.check_engine`, which does).

Sweep file (TOML; paths relative to the file)::

    [sweep]
    name = "mu_of_I"                  # optional label [file stem]
    base = "../default_quick.toml"    # the base scene, or inline [base.<section>] tables
    engines = ["nscd", "lammps"]
    replicas = 2                      # seeds base_seed + 0, 1, ... (or seeds = [3, 8])
    set = ["run.strain=0.5"]          # optional overrides of the base (as --set)

    [engine.lammps]
    mpi = 2                           # MPI ranks of each lammps job (xval run --mpi)

    [[axis]]
    key = "loading.inertial_number"   # any dotted scene key but scene.name / scene.seed
    values = [0.005, 0.02]

    [[axis]]
    key = "md.stiffness"              # engine-only axis: [md] keys reach the MD engines,
    values = [1e3, 1e4]               # [nscd] keys NSCD; the physics hash is unchanged

Axes combine as a product; axes sharing ``zip = "group"`` are zipped (equal
lengths) and the group enters the product as one factor.

Layout of DIR::

    DIR/<engine>/<point>/seed<k>/     an ordinary run directory (xval run --resume works)
    DIR/jobs/<engine>/<point>/seed<k>.toml|.log   the run's input scene, its output log
    DIR/sweep.partial.json            the index while a sweep runs / after an interruption
    DIR/sweep.json                    the index, written last (atomic) once every run was tried
    DIR/summaries.csv                 one row per run: settings, status, the summary's scalars
    DIR/sweep.toml                    the sweep file as given
    DIR/.sweep/                       lock and stop files (a session's stop file goes when it ends)

Faults (issue 26): DIR/.sweep/lock (flock, pid inside) admits one sweep at a time and is
taken before ``--force`` removes anything (everything but the lock file goes); each run
directory has its own lock, DIR/<run>/.xval-run.lock, held by the ``xval run`` writing it
(:func:`xval.runner.lock_run`), so a directory never has two writers. A job's ``xval run``
stops itself (SIGINT to its session, SIGKILL after STOP_GRACE_S) when the process that
started it dies (:func:`xval.runner.watch_parent`): a sweep killed with SIGKILL leaves no
job running on the local pool; on Dask the job's parent is the worker, so the jobs of a
killed sweep run on and are adopted: the rerun's job waits for the run's lock, then
verifies the finished result (reported done, not rerun) or resumes. A task Dask retries
after losing a worker resumes too (:func:`.execution.run_job` picks the mode from what
the directory holds). The index records a run when it starts (status, attempts, host,
worker, scheduler).

``sweep.json`` exists only after a sweep invocation tried every run:
``complete`` is true when every run is done, false when some failed (listed
in ``failed``). While running, or after Ctrl-C, the index is
``sweep.partial.json`` (``complete: false``) and there is no ``sweep.json``.
"""
from __future__ import annotations

from .command import cmd_sweep
from .cost import DEFAULT_RATES, dry_run, estimate_cost, measured_rates
from .execution import STOP_GRACE_S, run_job, run_sweep
from .index import INDEX, PARTIAL_INDEX, TABLE, build_index, plan_modes, prepare_dir, write_table
from .plan import FORBIDDEN_AXIS_KEYS, FORMAT, Axis, RunSpec, Sweep, SweepError, load_sweep
from .progress import SweepProgress, read_progress

__all__ = ["SweepError", "load_sweep", "Sweep", "RunSpec", "Axis", "run_sweep", "run_job", "dry_run",
           "estimate_cost", "measured_rates", "DEFAULT_RATES", "INDEX", "PARTIAL_INDEX", "TABLE", "FORMAT",
           "FORBIDDEN_AXIS_KEYS", "STOP_GRACE_S", "SweepProgress", "read_progress", "build_index",
           "plan_modes", "prepare_dir", "write_table", "cmd_sweep"]
