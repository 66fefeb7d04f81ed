"""The HDF5 superblock's write flags: read them, and clear them in place as ``h5clear -s`` does.

A writer in SWMR mode sets two "file consistency" flags in the version 2/3 superblock (write
access, SWMR write access) and clears them when it closes; a killed writer leaves them set, and
every reader but an SWMR one refuses the file. :func:`clear_write_flags` sets the flags byte to
0 and rewrites the superblock's checksum (Bob Jenkins' lookup3 hash, the one HDF5 uses for its
metadata), byte for byte as ``h5clear -s``; the stored checksum is verified with the same hash
first, so a damaged superblock is reported and left alone.
"""
from __future__ import annotations

import os
import struct
from pathlib import Path

from core.errors import SessionFileError

SIGNATURE = b"\x89HDF\r\n\x1a\n"
FLAGS_OFFSET = 11  #: byte of the file consistency flags in a version 2/3 superblock
_M = 0xFFFFFFFF


def _rot(x: int, k: int) -> int:
    return ((x << k) | (x >> (32 - k))) & _M


def lookup3(data: bytes, initval: int = 0) -> int:
    """Bob Jenkins' lookup3 ``hashlittle`` of ``data`` (HDF5's metadata checksum)."""
    n = len(data)
    a = b = c = (0xDEADBEEF + n + initval) & _M
    if n == 0:
        return c
    pos = 0
    while n - pos > 12:
        x, y, z = struct.unpack_from("<3I", data, pos)
        a, b, c = (a + x) & _M, (b + y) & _M, (c + z) & _M
        a = ((a - c) & _M) ^ _rot(c, 4); c = (c + b) & _M
        b = ((b - a) & _M) ^ _rot(a, 6); a = (a + c) & _M
        c = ((c - b) & _M) ^ _rot(b, 8); b = (b + a) & _M
        a = ((a - c) & _M) ^ _rot(c, 16); c = (c + b) & _M
        b = ((b - a) & _M) ^ _rot(a, 19); a = (a + c) & _M
        c = ((c - b) & _M) ^ _rot(b, 4); b = (b + a) & _M
        pos += 12
    x, y, z = struct.unpack("<3I", data[pos:].ljust(12, b"\0"))
    a, b, c = (a + x) & _M, (b + y) & _M, (c + z) & _M
    c ^= b; c = (c - _rot(b, 14)) & _M
    a ^= c; a = (a - _rot(c, 11)) & _M
    b ^= a; b = (b - _rot(a, 25)) & _M
    c ^= b; c = (c - _rot(b, 16)) & _M
    a ^= c; a = (a - _rot(c, 4)) & _M
    b ^= a; b = (b - _rot(a, 14)) & _M
    c ^= b; c = (c - _rot(b, 24)) & _M
    return c


def _superblock(fh, path: Path) -> tuple[int, int]:
    """(offset of the superblock, length of the bytes its checksum covers)."""
    size = os.fstat(fh.fileno()).st_size
    offset = 0
    while offset + 48 <= size:  # HDF5 looks at 0, 512, 1024, 2048, ...
        fh.seek(offset)
        head = fh.read(12)
        if head[:8] == SIGNATURE:
            version, offsets = head[8], head[9]
            if version not in (2, 3):
                raise SessionFileError(f"{path}: superblock version {version} has no write flags "
                                       "to clear; it was not written by a SWMR writer")
            return offset, 12 + 4 * offsets
        offset = 512 if offset == 0 else offset * 2
    raise SessionFileError(f"{path} is not an HDF5 file (no superblock found); it may be "
                           "truncated or overwritten, check the copy on the recording machine")


def write_flags(path: str | Path) -> int:
    """The superblock's file consistency flags (0 when the file was closed cleanly), after
    checking the superblock's checksum."""
    path = Path(path)
    with open(path, "rb") as fh:
        offset, covered = _superblock(fh, path)
        fh.seek(offset)
        block = fh.read(covered + 4)
    if len(block) < covered + 4 or lookup3(block[:covered]) != struct.unpack("<I", block[covered:])[0]:
        raise SessionFileError(f"{path}: the HDF5 superblock's checksum does not match, the file's "
                               "header is damaged; nothing was changed")
    return block[FLAGS_OFFSET]


def clear_write_flags(path: str | Path) -> bool:
    """Clear the write flags in place, as ``h5clear -s`` does; False if none were set."""
    path = Path(path)
    if write_flags(path) == 0:
        return False
    with open(path, "r+b") as fh:
        offset, covered = _superblock(fh, path)
        fh.seek(offset)
        block = bytearray(fh.read(covered))
        block[FLAGS_OFFSET] = 0
        fh.seek(offset)
        fh.write(bytes(block) + struct.pack("<I", lookup3(bytes(block))))
        fh.flush()
        os.fsync(fh.fileno())
    return True
