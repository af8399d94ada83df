"""Readers of what LIGGGHTS writes: atom dumps (text or binary), ``dump local``
files, the ``fix print`` series and the window record's dump (the formats are
LAMMPS's: the parsing is shared, :mod:`md_reference.common`)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from xval.engine_api import EngineError
from xval.units import minimum_image

from ..common import SeriesReader as CommonSeriesReader
from ..common import read_dump
from .input import WINDOW_COLUMNS

__all__ = ["read_atom_dump", "read_binary_dump", "read_local_dump", "SeriesReader",
           "parse_window_dump"]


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


def parse_window_dump(text: str, length: float, nbody: int) -> list[tuple[int, np.ndarray]]:
    """Samples of the window dump (:func:`md_reference.liggghts.input.window_dump_text`) ->
    [(step, keys)] of the force-carrying pairs: f . (x_1 - x_2) > 0 (minimum
    image in x), keys lo * nbody + hi of the body indices (atom id - 1)."""
    out = []
    ncol = len(WINDOW_COLUMNS)
    for block in text.split("ITEM: TIMESTEP\n")[1:]:
        head, _, body = block.partition("ITEM: ENTRIES")
        step = int(head.split("\n", 1)[0])
        body = body.split("\n", 1)[1] if "\n" in body else ""
        a = np.array(body.split(), dtype=np.float64)
        a = a.reshape(-1, ncol) if a.size else np.zeros((0, ncol))
        bx = a[:, 2] - a[:, 4]
        bx = minimum_image(bx, length)
        fn = a[:, 6] * bx + a[:, 7] * (a[:, 3] - a[:, 5])
        sel = fn > 0
        i = a[sel, 0].astype(np.int64) - 1
        j = a[sel, 1].astype(np.int64) - 1
        out.append((step, np.minimum(i, j) * nbody + np.maximum(i, j)))
    return out
