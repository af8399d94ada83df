"""The progress view: one live line on a terminal, a line per change in a log."""
from __future__ import annotations

import os
import re
import shutil
import sys
import time
from pathlib import Path

from .cost import estimate_cost, fmt_s, measured_rates
from .plan import RunSpec, Sweep

__all__ = ["SweepProgress", "read_progress", "tail"]

_PROGRESS_RE = re.compile(r"\[(\w+)\]\s+([0-9.eE+-]+)/([0-9.eE+-]+)")


def tail(path: Path, nbytes: int = 8192) -> str:
    try:
        with open(path, "rb") as fh:
            fh.seek(0, os.SEEK_END)
            size = fh.tell()
            fh.seek(max(0, size - nbytes))
            return fh.read().decode(errors="replace")
    except OSError:
        return ""


def read_progress(log: Path, session: str) -> tuple[str, float, float] | None:
    """(stage, done, total) of a running job from the progress line in its log (this session)."""
    text = tail(log, 4096)
    i = text.rfind(f"# xval sweep {session} attempt")
    if i < 0:
        return None
    m = None
    for m in _PROGRESS_RE.finditer(text, i):
        pass
    if m is None:
        return ("start", 0.0, 1.0)
    try:
        return (m.group(1), float(m.group(2)), float(m.group(3)))
    except ValueError:
        return None


class SweepProgress:
    """One live line: done / running / left, each running run's stage and strain, ETA."""

    def __init__(self, sweep: Sweep, out: Path, session: str, capacity: int, quiet: bool):
        self.sweep, self.out, self.session, self.capacity, self.quiet = sweep, out, session, capacity, quiet
        self.tty = sys.stderr.isatty()
        # a log (not a terminal) gets a line when the counts change, else every 2 minutes
        self.every = 1.0 if self.tty else 120.0
        self._last = 0.0
        self._last_head = ""
        self.rates = measured_rates(sweep.runs, out)

    def refresh_rates(self):
        self.rates = measured_rates(self.sweep.runs, self.out)

    def line(self, running: list[RunSpec]) -> str:
        st = [r.state["status"] for r in self.sweep.runs]
        done, failed = st.count("done"), st.count("failed")
        left = len(st) - done - failed - len(running)
        work = 0.0
        parts = []
        for r in running:
            est = estimate_cost(r, self.rates)
            pr = read_progress(self.out / "jobs" / f"{r.id}.log", self.session)
            frac = 0.0
            if pr is not None:
                stage, d, t = pr
                if stage == "shear" and t > 0:
                    frac = min(1.0, d / t)
                    parts.append(f"{r.id} strain {d:.3g}/{t:g}")
                else:
                    parts.append(f"{r.id} {stage}")
            work += r.cores * est * (1 - frac)
        for r in self.sweep.runs:
            if r.state["status"] in ("pending", "interrupted") and r not in running:
                work += r.cores * estimate_cost(r, self.rates)
        eta = work / max(1, self.capacity)
        head = f"sweep: {done}/{len(st)} done, {len(running)} running, {left} left"
        if failed:
            head += f", {failed} failed"
        return f"{head} | ETA {fmt_s(eta)} | " + "; ".join(parts)

    def update(self, running: list[RunSpec], force: bool = False):
        if self.quiet:
            return
        now = time.time()
        if self.tty and not force and now - self._last < self.every:
            return
        text = self.line(running)
        head = text.split(" | ", 1)[0]
        if not self.tty and head == self._last_head and now - self._last < self.every:
            return
        self._last, self._last_head = now, head
        if self.tty:
            width = shutil.get_terminal_size((160, 20)).columns - 1
            sys.stderr.write("\r" + text[:width].ljust(width))
        else:
            sys.stderr.write(text + "\n")
        sys.stderr.flush()

    def end(self):
        if not self.quiet and self.tty:
            sys.stderr.write("\n")
            sys.stderr.flush()

    def say(self, text: str):
        if not self.quiet:
            if self.tty:
                sys.stderr.write("\r" + " " * (shutil.get_terminal_size((160, 20)).columns - 1) + "\r")
            sys.stderr.write(text + "\n")
            sys.stderr.flush()
