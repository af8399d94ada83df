"""HDF5 superblock flags: clearing a copied file's "open for write" status (core helper of
xval.trajectory and xval.compression_store; no xval import)."""
from __future__ import annotations

from pathlib import Path

__all__ = ["HDF5FlagsError", "clear_hdf5_open_flags"]


class HDF5FlagsError(RuntimeError):
    """A superblock whose layout or checksum is not understood (left alone)."""


def _lookup3(data: bytes, initval: int = 0) -> int:
    """Bob Jenkins' lookup3 ``hashlittle`` (HDF5's metadata checksum, H5_checksum_lookup3)."""
    M = 0xFFFFFFFF

    def rot(x, k):
        return ((x << k) | (x >> (32 - k))) & M

    n = len(data)
    a = b = c = (0xDEADBEEF + n + initval) & M
    i = 0
    while n > 12:
        a = (a + int.from_bytes(data[i:i + 4], "little")) & M
        b = (b + int.from_bytes(data[i + 4:i + 8], "little")) & M
        c = (c + int.from_bytes(data[i + 8:i + 12], "little")) & M
        a = (a - c) & M; a ^= rot(c, 4); c = (c + b) & M      # noqa: E702
        b = (b - a) & M; b ^= rot(a, 6); a = (a + c) & M      # noqa: E702
        c = (c - b) & M; c ^= rot(b, 8); b = (b + a) & M      # noqa: E702
        a = (a - c) & M; a ^= rot(c, 16); c = (c + b) & M     # noqa: E702
        b = (b - a) & M; b ^= rot(a, 19); a = (a + c) & M     # noqa: E702
        c = (c - b) & M; c ^= rot(b, 4); b = (b + a) & M      # noqa: E702
        n -= 12
        i += 12
    if n == 0:
        return c
    tail = data[i:] + bytes(12 - n)
    a = (a + int.from_bytes(tail[0:4], "little")) & M
    b = (b + int.from_bytes(tail[4:8], "little")) & M
    c = (c + int.from_bytes(tail[8:12], "little")) & M
    c ^= b; c = (c - rot(b, 14)) & M      # noqa: E702
    a ^= c; a = (a - rot(c, 11)) & M      # noqa: E702
    b ^= a; b = (b - rot(a, 25)) & M      # noqa: E702
    c ^= b; c = (c - rot(b, 16)) & M      # noqa: E702
    a ^= c; a = (a - rot(c, 4)) & M       # noqa: E702
    b ^= a; b = (b - rot(a, 14)) & M      # noqa: E702
    c ^= b; c = (c - rot(b, 24)) & M      # noqa: E702
    return c


def clear_hdf5_open_flags(path: Path) -> None:
    """Clear the "open for write" consistency flags of a copied HDF5 file.

    A trajectory in the v1.10 format (superblock version 2 or 3, xval.trajectory
    since a82bd43) copied while its writer holds it open carries the writer's
    status flags, and HDF5 refuses to open the copy for writing ("file is
    already open for write ... h5clear"). The store copies the running writer's
    file, so its copy gets the flags of a closed file: the flags byte zeroed and
    the superblock's lookup3 checksum recomputed (checked against the stored one
    first; any other layout is left alone). Superblocks 0-1 have no such flags."""
    with open(path, "r+b") as fh:
        for base in (0, 512, 1024, 2048, 4096):
            fh.seek(base)
            head = fh.read(12)
            if head[:8] != b"\x89HDF\r\n\x1a\n":
                continue
            version, size_off, flags = head[8], head[9], head[11]
            if version < 2 or flags == 0:
                return
            n = 12 + 4 * size_off
            fh.seek(base)
            block = fh.read(n + 4)
            if _lookup3(block[:n]) != int.from_bytes(block[n:n + 4], "little"):
                raise HDF5FlagsError(f"{path.name}: HDF5 superblock checksum not understood")
            new = block[:11] + b"\x00" + block[12:n]
            fh.seek(base)
            fh.write(new + _lookup3(new).to_bytes(4, "little"))
            return
