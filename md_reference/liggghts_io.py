"""Driving the LIGGGHTS executable, and reading what it writes.

:class:`LiggghtsProcess` runs ``liggghts`` as a child process reading its
commands from a pipe, so the Python side decides the protocol (settling,
frames, checkpoints) while LIGGGHTS integrates. Every command sent is also
appended to a transcript (``in.liggghts`` in the run directory): replayed with
``liggghts -in`` it reproduces the run. Synchronisation: after a block of
commands the driver sends ``print "XVAL_SYNC k"`` and waits for that line on
LIGGGHTS's stdout (line-buffered through ``stdbuf -oL``). A LIGGGHTS error
ends the process; its ``ERROR`` line becomes the :class:`EngineError` message.

Readers: :func:`read_atom_dump` (``write_dump custom``, text or binary:
:func:`read_binary_dump`), :func:`read_local_dump`
(``dump local``), :class:`SeriesReader` (the ``fix print`` files, read
incrementally): thin LIGGGHTS-shaped wrappers of the parsers in
:mod:`md_reference.common` that the LAMMPS pipeline uses too.
"""
from __future__ import annotations

import collections
import os
import re
import shutil
import subprocess
import threading
from pathlib import Path

import numpy as np

from xval.engine_api import EngineError

from .common import SeriesReader as CommonSeriesReader
from .common import read_dump

__all__ = ["liggghts_binary", "LiggghtsProcess", "read_atom_dump", "read_binary_dump",
           "read_local_dump",
           "SeriesReader", "liggghts_version"]

#: environment variable naming another LIGGGHTS executable
BINARY_ENV = "XVAL_LIGGGHTS"


def liggghts_binary() -> str | None:
    """Path of the LIGGGHTS executable ($XVAL_LIGGGHTS, else ``liggghts`` on PATH)."""
    b = os.environ.get(BINARY_ENV)
    if b:
        return shutil.which(b) or (b if Path(b).is_file() else None)
    return shutil.which("liggghts")


def liggghts_version(lines) -> str:
    """The version string from LIGGGHTS's banner line, or "?"."""
    for line in lines:
        m = re.search(r"LIGGGHTS \(Version ([^,)]*)", line)
        if m:
            return m.group(1).strip()
    return "?"


class LiggghtsProcess:
    """One LIGGGHTS process fed through stdin.

    Args:
        workdir (Path): working directory (relative file names resolve here).
        transcript (Path): file the commands are appended to.
        log (Path): LIGGGHTS log file (``-log``).
        binary (str | None): the executable; default :func:`liggghts_binary`.
        mpi (int): ranks (``mpirun -np`` when > 1).
    """

    def __init__(self, workdir: Path, transcript: Path, log: Path, binary: str | None = None,
                 mpi: int = 1):
        binary = binary or liggghts_binary()
        if binary is None:
            raise EngineError("LIGGGHTS executable not found (install the Debian package "
                              f"liggghts or set ${BINARY_ENV})")
        cmd = [binary, "-echo", "log", "-log", str(Path(log).resolve())]
        env = None
        if mpi > 1:
            mpirun = shutil.which("mpirun")
            if mpirun is None:
                raise EngineError("--mpi: mpirun not found")
            cmd = [mpirun, "-np", str(mpi)] + cmd  # stdin goes to rank 0
            env = dict(os.environ)
            if hasattr(os, "geteuid") and os.geteuid() == 0:  # OpenMPI refuses root otherwise
                env.update(OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
        if shutil.which("stdbuf"):
            cmd = ["stdbuf", "-oL"] + cmd
        self.workdir = Path(workdir).resolve()
        self.transcript = open(transcript, "a")
        self.tail: collections.deque[str] = collections.deque(maxlen=200)
        self.banner: list[str] = []
        self.errors: list[str] = []
        self._lines: collections.deque[str] = collections.deque()
        self._cv = threading.Condition()
        self._eof = False
        self._sync = 0
        self.proc = subprocess.Popen(cmd, cwd=self.workdir, env=env, stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, encoding="utf-8", errors="replace", bufsize=1)
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    # ---- output ---------------------------------------------------------
    def _read(self) -> None:
        for line in self.proc.stdout:
            line = line.rstrip("\n")
            with self._cv:
                if len(self.banner) < 5:
                    self.banner.append(line)
                self.tail.append(line)
                if "ERROR" in line:
                    self.errors.append(line.strip())
                if line.startswith("XVAL_SYNC"):
                    self._lines.append(line)
                self._cv.notify_all()
        with self._cv:
            self._eof = True
            self._cv.notify_all()

    def failure(self) -> EngineError:
        """The error to raise for a LIGGGHTS that stopped (its first ERROR line)."""
        self.proc.wait()
        if self.errors:
            msg = self.errors[0]
        else:
            last = [ln for ln in self.tail if ln.strip()]
            msg = last[-1] if last else "no output"
            msg = f"exited with code {self.proc.returncode}: {msg}"
        return EngineError(f"LIGGGHTS: {msg}")

    # ---- input ----------------------------------------------------------
    def send(self, text: str) -> None:
        """Send commands (one or more lines) and record them in the transcript."""
        if not text.endswith("\n"):
            text += "\n"
        self.transcript.write(text)
        self.transcript.flush()
        try:
            self.proc.stdin.write(text)
            self.proc.stdin.flush()
        except (BrokenPipeError, OSError):
            raise self.failure() from None

    def sync(self) -> None:
        """Block until LIGGGHTS has executed everything sent so far.

        Raises:
            EngineError: LIGGGHTS stopped (its ERROR line in the message).
        """
        self._sync += 1
        tag = f"XVAL_SYNC {self._sync}"
        self.send(f'print "{tag}"')
        with self._cv:
            while True:
                while self._lines:
                    if self._lines.popleft().strip() == tag:
                        return
                if self._eof:
                    break
                self._cv.wait()
        raise self.failure()

    def run(self, text: str) -> None:
        """``send`` then ``sync``."""
        self.send(text)
        self.sync()

    def close(self) -> int:
        """Quit LIGGGHTS normally and wait; returns its exit code."""
        if self.proc.poll() is None:
            try:
                self.proc.stdin.close()  # end of input: LIGGGHTS finishes normally
            except (BrokenPipeError, OSError):
                pass
        try:
            rc = self.proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            self.kill()
            rc = self.proc.wait()
        self._reader.join(timeout=5)
        self.transcript.close()
        return rc

    def kill(self) -> None:
        """Stop the child process (this one only)."""
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        if not self.transcript.closed:
            self.transcript.close()

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.close()
        else:
            self.kill()
        return False


# --------------------------------------------------------------------------
# readers (the formats are LAMMPS's: the parsing is shared, md_reference.common)
# --------------------------------------------------------------------------

def read_atom_dump(path: Path, columns: tuple[str, ...] | None = None
                   ) -> tuple[int, dict[str, np.ndarray]]:
    """A ``write_dump ... custom`` file -> (step, {column: array}).

    Args:
        path (Path): a text dump, or a binary one (name ending ``.bin``:
            :func:`read_binary_dump`).
        columns (tuple[str, ...] | None): the column names of a binary dump
            (its file does not hold them).
    """
    path = Path(path)
    if path.suffix == ".bin":
        if columns is None:
            raise ValueError("a binary dump needs its column names")
        step, a = read_binary_dump(path)
        if a.shape[1] != len(columns):
            raise EngineError(f"dump {path}: {a.shape[1]} columns, expected {len(columns)}")
        cols = list(columns)
    else:
        step, cols, a = read_dump(path)
    return step, {c: a[:, k] for k, c in enumerate(cols)}


#: the header of a binary ``dump custom`` of this LAMMPS generation (LIGGGHTS 3):
#: step, count (bigint); triclinic, 6 boundary flags (int); 6 box bounds (double);
#: size_one, the number of chunks that follow (int); each chunk: its length (int),
#: then that many doubles
_BIN_HEADER = np.dtype([("step", "<i8"), ("n", "<i8"), ("triclinic", "<i4"),
                        ("boundary", "<i4", 6), ("box", "<f8", 6), ("size_one", "<i4"),
                        ("nchunks", "<i4")])


def read_binary_dump(path: Path) -> tuple[int, np.ndarray]:
    """A binary ``dump custom`` / ``write_dump custom`` file (its name ends ``.bin``;
    orthogonal box, one snapshot) -> (step, (n, size_one) float64 rows), the
    values bit for bit (the text dumps need ``%.17g`` and cost 20x the time to
    write and read).

    Raises:
        EngineError: a triclinic box, or a file shorter or longer than its header says.
    """
    buf = Path(path).read_bytes()
    if len(buf) < _BIN_HEADER.itemsize:
        raise EngineError(f"dump {path}: {len(buf)} bytes, shorter than its header")
    h = np.frombuffer(buf, _BIN_HEADER, count=1)[0]
    if int(h["triclinic"]):
        raise EngineError(f"dump {path}: triclinic box (not written by this pipeline)")
    off, parts = _BIN_HEADER.itemsize, []
    for _ in range(int(h["nchunks"])):
        m = int(np.frombuffer(buf, "<i4", count=1, offset=off)[0]) if off + 4 <= len(buf) else -1
        if m < 0 or off + 4 + 8 * m > len(buf):
            off = -1                              # a chunk the file does not hold
            break
        parts.append(np.frombuffer(buf, "<f8", count=m, offset=off + 4))
        off += 4 + 8 * m
    size_one, n = int(h["size_one"]), int(h["n"])
    a = np.concatenate(parts) if parts else np.zeros(0)
    if off != len(buf) or a.size != n * size_one:
        raise EngineError(f"dump {path}: {len(buf)} bytes and {a.size} values do not match "
                          f"its header ({n} rows of {size_one})")
    return int(h["step"]), a.reshape(n, size_one)


def read_local_dump(path: Path, ncol: int) -> tuple[int, np.ndarray]:
    """A ``dump local`` file -> (step, (C, ncol) array)."""
    step, _, a = read_dump(Path(path))
    return step, a[:, :ncol] if len(a) else np.zeros((0, ncol))


class SeriesReader(CommonSeriesReader):
    """Incremental reader of a ``fix print`` file: rows ``TAG v1 v2 ...``
    (:class:`md_reference.common.SeriesReader` with the tag).

    Args:
        path (Path): the file.
        tag (str): first token of the rows to keep.
    """

    def __init__(self, path: Path, tag: str):
        super().__init__(path, tag=tag, engine="LIGGGHTS")
