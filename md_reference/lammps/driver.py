"""The LAMMPS run driver: ``python -m md_reference.lammps.driver DIR`` (under mpiexec for N ranks).

Started by :func:`md_reference.lammps.pipeline.run`, which has written ``DIR/job.json``
(scene TOML, resume flag, versions) and ``DIR/data.lammps``. It runs the one MD
protocol (:class:`md_reference.protocol.Protocol`) with the LAMMPS adapter
:class:`~md_reference.lammps.adapter.LammpsEngine` (commands through the LAMMPS Python module, in this
process, on every rank). Every rank runs this same code: the decisions (chunk
lengths, stage changes, stop) use only values every rank holds identically
(the pair list, read from memory on one rank and from a ``write_dump local``
file written by rank 0 on several; the ``fix ave/time`` files written by rank 0
and read after a collective call), so the ranks stay in step; only rank 0
writes the trajectory, progress and the result files.

Exit status 0 and ``DIR/result.json`` on success. On a LAMMPS error (including
lost atoms) or a blow-up: ``DIR/error.txt`` holds one line (the LAMMPS message;
blow-ups start with ``physical:``), the trajectory stays marked incomplete,
and the exit status is 1 (130 when interrupted).
"""
from __future__ import annotations

import json
import os
import sys
from pathlib import Path

from xval.engine_api import PhysicalFailure, atomic_write_text, install_interrupt_flag
from xval.sample import make_sample
from xval.scene import scene_from_toml

from .. import common
from ..mapping import protocol_timings, soft_contact_parameters
from ..protocol import Protocol, State
from .adapter import LammpsEngine
from .input import ENGINE, ERROR_FILE, JOB_FILE, RESULT_FILE
from .launch import finalize_mpi

__all__ = ["main", "make_protocol", "result_dict"]


def result_dict(st: State, scene, nbody: int, ranks: int) -> dict:
    """``DIR/result.json`` from the protocol's final state."""
    return {"steps": st.step - st.shear_start_step, "strain": st.strain,
            "wall_time_s": st.shear_time_s, "lammps_run_time_s": st.shear_lammps_s,
            "compression_time_s": st.compression_time_s,
            "h0": st.h0, "wall_speed": st.v,
            **common.overlap_facts(st.ov_max, st.ov_sum, st.ov_count, scene.d),
            "compression_steps": st.compression_steps,
            "compression_settled": st.compression_settled,
            "settle_rate": st.settle_rate, "settle_ke": st.settle_ke,
            "attractive_fraction": (st.n_attractive / st.n_contacts) if st.n_contacts else 0.0,
            "window_samples": st.window_samples, "window_time_s": st.window_time_s,
            "n_atoms": nbody, "ranks": ranks}


def _lammps_message(e: BaseException) -> str:
    msg = str(e).strip().strip("'\"")
    return " ".join(msg.split()) or type(e).__name__


def make_protocol(out: Path, job: dict, engine_cls=LammpsEngine) -> Protocol:
    """The protocol with the LAMMPS adapter for the run in ``out`` (job.json's scene)."""
    scene = scene_from_toml(job["scene_toml"])
    sample = make_sample(scene)
    if job.get("shared_start"):     # compression.shared: the start written by the pipeline
        from xval.compression_store import load_shared_sample
        sample = load_shared_sample(sample, out / job["shared_start"])
    params = soft_contact_parameters(scene, ENGINE)
    timings = protocol_timings(scene, params)
    eng = engine_cls(out, scene, sample, params, timings)
    return Protocol(eng, scene, sample, params, timings, out, resume=bool(job.get("resume")),
                    versions=job.get("versions", {}), quiet=bool(job.get("quiet")),
                    compression=job.get("compression"))


def main(argv: list[str] | None = None, engine_cls=LammpsEngine) -> int:
    argv = sys.argv[1:] if argv is None else argv
    install_interrupt_flag()
    out = Path(argv[0]).resolve()
    os.chdir(out)
    job = json.loads((out / JOB_FILE).read_text())
    proto = None
    rank = 0
    try:
        proto = make_protocol(out, job, engine_cls)
        rank = proto.engine.rank
        st = proto.run()
        res = result_dict(st, proto.scene, proto.nbody, proto.engine.nranks)
        res["compression"] = proto.compression_record
        if proto.root:
            atomic_write_text(out / RESULT_FILE, json.dumps(res))
        # a collective call: no rank may exit (and have mpiexec stop the others)
        # before rank 0 has written the trajectory's end and result.json
        proto.engine.close()
        return 0
    except BaseException as e:  # noqa: BLE001 - every failure becomes one line
        if isinstance(e, PhysicalFailure):
            msg = "physical: " + str(e)
        elif isinstance(e, KeyboardInterrupt):
            msg = "interrupted"
        else:
            msg = _lammps_message(e)
        if rank == 0:
            try:
                (out / ERROR_FILE).write_text(msg + "\n")
            except OSError:
                pass
            if proto is not None and proto.writer is not None:
                proto.writer.close()
        sys.stderr.write(f"\nlammps driver (rank {rank}): {msg}\n")
        sys.stderr.flush()
        finalize_mpi()    # one rank: its /dev/shm segment (md_reference.lammps.launch.finalize_mpi)
        os._exit(130 if isinstance(e, KeyboardInterrupt) else 1)


if __name__ == "__main__":
    sys.exit(main())
