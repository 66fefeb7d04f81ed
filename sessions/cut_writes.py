"""Chunks whose write a ``kill -9`` cut short: tell them from damage and take back their rows.

A session file grows by appending rows to chunked datasets (sessions/session_file.py), so every
flush rewrites the last, partly filled chunk of each column in place. Linux stops a write to a
file between pages once a fatal signal is pending, so a kill inside that write leaves the chunk
with the new bytes up to the cut and the previous version after it: its Fletcher-32 checksum
(at the chunk's end, still the previous version's) fails, although every row of an earlier
flush is intact (those bytes are the same in both versions).

The previous version is known without being stored: the rows it held, then the fill value of
every row it did not (the writer's :func:`unwritten` value, written by HDF5 for rows not yet
appended). :func:`salvage_last_chunk` looks for the row count ``m`` at which the chunk's first
``m`` rows followed by fill reproduce the stored checksum, for every ``m`` at once (Fletcher-32
is a weighted sum of 16-bit words, so each candidate is two prefix sums). A match proves the
chunk is a cut write and that its first ``m`` rows are exactly what was flushed before; the rows
of the cut flush itself are dropped (none of them is verified, and the writer flushes a trial's
samples before its trial row, so no trial row on disk refers to them). No match: the chunk is
damaged, and the caller reports its rows lost.
"""
from __future__ import annotations

import h5py
import numpy as np

_MOD = 65535


#: The bits of the float fill value: a quiet NaN whose payload ("C0C0") no computation makes
#: (numpy's NaN is 0x7FF8000000000000), so that it never stands for a NaN the console wrote.
_NAN_BITS = {8: 0x7FF80000C0C0C0C0, 4: 0x7FC0C0C0}


def unwritten(dtype) -> np.generic:
    """The fill value of an appendable numeric column: a value the console never writes (the
    NaN of ``_NAN_BITS``, or the integer type's extreme), so that rows a flush cut off by a kill
    had not reached are told from data (:func:`first_unwritten`, :func:`salvage_last_chunk`)."""
    dtype = np.dtype(dtype)
    if dtype.kind == "f":
        return np.array(_NAN_BITS[dtype.itemsize], dtype=f"u{dtype.itemsize}").view(dtype)[()]
    info = np.iinfo(dtype)
    return dtype.type(info.max if dtype.kind == "u" else info.min)


def is_unwritten(values: np.ndarray) -> np.ndarray:
    """Per row of ``values`` (rows on the first axis): whether any element holds the fill value."""
    values = np.ascontiguousarray(values)
    fill = unwritten(values.dtype)
    if values.dtype.kind == "f":
        bits = f"u{values.dtype.itemsize}"
        values, fill = values.view(bits), np.array(fill).view(bits)
    return (values.reshape(len(values), int(np.prod(values.shape[1:]))) == fill).any(axis=1)


def first_unwritten(values: np.ndarray) -> int | None:
    """The first row of an appendable column that a cut-off flush had not reached, or None.
    A kill can stop a write after its first bytes: the chunk then still reads as the previous
    version, whose rows past the earlier flush hold the fill value (module docstring)."""
    rows = np.flatnonzero(is_unwritten(values))
    return int(rows[0]) if len(rows) else None


def written_rows(ds: h5py.Dataset, values: np.ndarray) -> int | None:
    """How many leading rows of ``values`` (read from the appendable column ``ds``) a cut-off
    flush had reached, when fewer than all; None when every row was written or ``ds`` has no
    :func:`unwritten` fill to tell."""
    if ds.dtype.kind not in "fiu" or values.dtype != ds.dtype or not _unwritten_fill(ds):
        return None
    return first_unwritten(values)


def _unwritten_fill(ds: h5py.Dataset) -> bool:
    """Whether ``ds`` was created with :func:`unwritten` as its fill value (files written before
    it held 0, which cannot be told from data)."""
    fill = np.array(ds.fillvalue, dtype=ds.dtype)
    return bool(is_unwritten(fill.reshape(1)).all())


def fletcher_sums(data: bytes) -> tuple[int, int]:
    """The two sums of HDF5's Fletcher-32 checksum of ``data`` (H5_checksum_fletcher32: big-endian
    16-bit words, an odd last byte as a word's high byte), each modulo 65535. The filter stores
    ``sum2 << 16 | sum1``, each after an end-around-carry fold that can leave 65535 for 0."""
    words = _words(data).astype(np.int64)
    weight = np.arange(len(words), 0, -1, dtype=np.int64)
    return int(words.sum() % _MOD), int((words * weight % _MOD).sum() % _MOD)


def _words(data: bytes) -> np.ndarray:
    if len(data) % 2:
        data = data + b"\x00"
    return np.frombuffer(data, dtype=">u2")


def fletcher32(data: bytes) -> int:
    """HDF5's Fletcher-32 checksum of ``data`` exactly as its filter stores it: each folded sum
    is 0 only when every word is 0, otherwise its residue in 1..65535."""
    s1, s2 = fletcher_sums(data)
    if not _words(data).any():
        return 0
    return ((s2 - 1) % _MOD + 1) << 16 | ((s1 - 1) % _MOD + 1)


def _same(stored: int, s1: int, s2: int) -> bool:
    """Whether a stored checksum equals sums (s1, s2) modulo 65535."""
    return ((stored & 0xFFFF) % _MOD == s1 % _MOD) & ((stored >> 16) % _MOD == s2 % _MOD)


def previous_rows(chunk: bytes, fill: bytes, row_bytes: int, stored: int, max_rows: int) -> int | None:
    """The largest ``m <= max_rows`` for which ``chunk``'s first ``m`` rows followed by ``fill``'s
    rows from ``m`` on have the Fletcher-32 checksum ``stored``; None when no ``m`` has it.
    ``chunk`` and ``fill`` are the chunk's data bytes (without the checksum), of equal length."""
    m = np.arange(max_rows + 1)
    if row_bytes % 2:  # boundaries inside a word (one-byte columns, small chunks): one by one
        for k in m[::-1]:
            if _same(stored, *fletcher_sums(chunk[:k * row_bytes] + fill[k * row_bytes:])):
                return int(k)
        return None
    new, old = _words(chunk).astype(np.int64), _words(fill).astype(np.int64)
    n = len(new)
    weight = np.arange(n, 0, -1, dtype=np.int64)
    zero = np.zeros(1, dtype=np.int64)
    new1, old1 = np.concatenate([zero, np.cumsum(new)]), np.concatenate([zero, np.cumsum(old)])
    new2 = np.concatenate([zero, np.cumsum(new * weight % _MOD)])
    old2 = np.concatenate([zero, np.cumsum(old * weight % _MOD)])
    b = m * (row_bytes // 2)
    s1 = (new1[b] + old1[-1] - old1[b]) % _MOD
    s2 = (new2[b] + old2[-1] - old2[b]) % _MOD
    hits = np.flatnonzero(_same(stored, s1, s2))
    return int(m[hits[-1]]) if len(hits) else None


def salvage_last_chunk(ds: h5py.Dataset, start: int) -> np.ndarray | None:
    """The rows before the cut flush of ``ds``'s last chunk (first row ``start``) when that chunk
    is a write cut short by a kill (module docstring); None when it is damaged otherwise or
    cannot be checked (its bytes unreadable, a filter other than Fletcher-32, strings, a file
    written before fill values marked unwritten rows)."""
    if ds.dtype.kind not in "fiu" or ds.compression or ds.shuffle or not ds.fletcher32:
        return None
    if not _unwritten_fill(ds):
        return None
    offset = (start,) + (0,) * (ds.ndim - 1)
    try:
        _, raw = ds.id.read_direct_chunk(offset)
    except (OSError, RuntimeError, ValueError):
        return None
    size = int(np.prod(ds.chunks)) * ds.dtype.itemsize
    if len(raw) != size + 4:  # the data and its 4-byte checksum
        return None
    stored = int.from_bytes(raw[size:], "little")
    fill = np.full(ds.chunks, unwritten(ds.dtype), dtype=ds.dtype).tobytes()
    row_bytes = size // ds.chunks[0]
    m = previous_rows(raw[:size], fill, row_bytes, stored, min(ds.chunks[0], ds.shape[0] - start))
    if m is None:
        return None
    return np.frombuffer(raw[:m * row_bytes], dtype=ds.dtype).reshape((m, *ds.shape[1:]))
