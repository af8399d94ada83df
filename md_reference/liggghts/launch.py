"""How the LIGGGHTS pipeline reaches LIGGGHTS: the executable, its version, and
:class:`LiggghtsProcess`, the child process fed through its stdin.

:class:`LiggghtsProcess` runs ``liggghts`` as a child process reading its
commands from a pipe, so the Python side decides the protocol (settling,
frames, checkpoints) while LIGGGHTS integrates. Every command sent is also
appended to a transcript (``in.liggghts`` in the run directory): replayed with
``liggghts -in`` it reproduces the run. Synchronisation: after a block of
commands the driver sends ``print "XVAL_SYNC k"`` and waits for that line on
LIGGGHTS's stdout (line-buffered through ``stdbuf -oL``). A LIGGGHTS error
ends the process; its ``ERROR`` line becomes the :class:`EngineError` message.

The readers of what it writes are in :mod:`md_reference.liggghts.io`.
"""
from __future__ import annotations

import collections
import os
import re
import shutil
import subprocess
import threading
from pathlib import Path

from xval.engine_api import EngineError

__all__ = ["available", "liggghts_binary", "liggghts_version", "LiggghtsProcess", "BINARY_ENV"]

#: environment variable naming another LIGGGHTS executable
BINARY_ENV = "XVAL_LIGGGHTS"


def liggghts_binary() -> str | None:
    """Path of the LIGGGHTS executable ($XVAL_LIGGGHTS, else ``liggghts`` on PATH)."""
    b = os.environ.get(BINARY_ENV)
    if b:
        return shutil.which(b) or (b if Path(b).is_file() else None)
    return shutil.which("liggghts")


def available() -> bool:
    """True when the LIGGGHTS executable is found."""
    return liggghts_binary() is not None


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
