"""``recover``: make a crashed session file open in every HDF5 reader, in place.

A killed writer leaves the HDF5 write flags set, and every reader but an SWMR one refuses the
file ("file is already open for write (may use h5clear)");
:func:`sessions.superblock.clear_write_flags` clears them in place as ``h5clear -s`` does.

:func:`recover` then opens the file normally, reads every chunk of every dataset (each numeric
chunk has a Fletcher-32 checksum, see sessions/session_file.py) and names the damaged ones, cuts
the columns of a table that a kill left unequal back to the complete rows, marks a "running"
status "interrupted", and records a ``recovered`` event. A backup copy of the file as it was is
kept beside it unless the caller declines.
"""
from __future__ import annotations

import shutil
import time
from pathlib import Path

import h5py
import numpy as np

from core.errors import NotASessionFile, SessionFileError
from sessions.file_lock import WriterLock
from sessions.cut_writes import fletcher32, unwritten, written_rows
from sessions.session_file import FORMAT, read_chunks
from sessions.superblock import clear_write_flags, write_flags


def backup_name(path: Path) -> Path:
    """A free name for the backup copy: ``run.h5`` -> ``run.before-recover.h5`` (or -2, -3 ...)."""
    candidate = path.with_name(f"{path.stem}.before-recover{path.suffix}")
    n = 2
    while candidate.exists():
        candidate = path.with_name(f"{path.stem}.before-recover-{n}{path.suffix}")
        n += 1
    return candidate


def _mend_chunks(ds: h5py.Dataset) -> list[str]:
    """Lines naming the chunks of ``ds`` that fail their checksum. A flush that a kill cut off is
    mended (sessions/cut_writes.py): a last chunk whose write was cut short is written again with
    the rows flushed before it and a checksum that holds, and rows never written are removed."""
    name = ds.name
    try:
        values, lost, salvaged = read_chunks(ds)
    except (OSError, RuntimeError):
        return [f"damaged: {name} cannot be read"]
    lines = [f"damaged: {name} rows {start}-{stop - 1} fail their checksum (the other rows read "
             "normally)" for start, stop in lost]
    if salvaged is not None:
        start = (ds.shape[0] - 1) // ds.chunks[0] * ds.chunks[0]  # the last chunk's first row
        chunk = np.full(ds.chunks, unwritten(ds.dtype), dtype=ds.dtype)
        chunk[:salvaged - start] = values[start:salvaged]
        data = chunk.tobytes()
        ds.id.write_direct_chunk((start,) + (0,) * (ds.ndim - 1),
                                 data + fletcher32(data).to_bytes(4, "little"))
        ds.resize(salvaged, axis=0)
        lines.append(f"mended: {name}: its last chunk, cut off by the crash while it was written, "
                     f"was written again with the {salvaged} rows flushed before")
    written = written_rows(ds, values)
    if written is not None:
        ds.resize(written, axis=0)
        lines.append(f"mended: {name}: rows from {written} on, never written by the flush the crash "
                     "cut off, were removed")
    return lines


def _check_and_equalise(f: h5py.File) -> list[str]:
    """Lines naming damaged chunks; cuts unequal appendable columns to the shortest."""
    lines = []
    for group in list(f):
        node = f[group]
        if not isinstance(node, h5py.Group):
            continue
        appendable = {}
        for col in list(node):
            ds = node[col]
            lines += _mend_chunks(ds)
            if ds.maxshape and ds.maxshape[0] is None:
                appendable[col] = ds
        if appendable:
            n = min(ds.shape[0] for ds in appendable.values())
            longer = [c for c, ds in appendable.items() if ds.shape[0] > n]
            for col in longer:
                appendable[col].resize(n, axis=0)
            if longer:
                lines.append(f"/{group}: the rows of a flush cut off by the crash were removed "
                             f"({', '.join(longer)} cut to the {n} complete rows)")
    return lines


def _record_event(f: h5py.File, message: str) -> None:
    ev = f.get("events")
    if ev is None or not all(c in ev for c in ("t", "kind", "message")):
        return
    t_last = f["stream/t"][-1] if "stream/t" in f and f["stream/t"].shape[0] else 0.0
    for col, value in (("t", float(t_last)), ("kind", "recovered"), ("message", message)):
        ds = ev[col]
        ds.resize(ds.shape[0] + 1, axis=0)
        ds[-1] = value


def recover(path: str | Path, backup: bool = True) -> list[str]:
    """Recover a crashed session file in place (see the module docstring); lines to print.

    Raises :class:`SessionFileError` when the file is missing, in use by a live writer, not a
    session file, or damaged so that HDF5 cannot open it even with its flags cleared.
    """
    path = Path(path)
    if not path.exists():
        raise SessionFileError(f"session file {path} does not exist")
    lock = WriterLock.acquire(path, purpose="recover")
    try:
        flags = write_flags(path)
        lines = []
        copy = None
        if flags and backup:
            copy = backup_name(path)
            shutil.copy2(path, copy)
            lines.append(f"backup of the file as it was: {copy}")
        cleared = clear_write_flags(path) if flags else False
        try:
            f = h5py.File(path, "r+", locking=False)
        except (OSError, RuntimeError) as exc:
            raise SessionFileError(f"{path} does not open even with its write flags cleared ({exc}); "
                                   f"it is damaged beyond this tool{'; the backup is ' + str(copy) if copy else ''}") from None
        with f:
            if f.attrs.get("format") != FORMAT:
                raise NotASessionFile(f"{path} is HDF5 but not a Curriculum Console session file")
            lines += _check_and_equalise(f)
            status = f.attrs.get("status")
            status = status.decode() if isinstance(status, bytes) else status
            if status == "running":
                f.attrs["status"] = "interrupted"
                lines.append("status: running -> interrupted (the session did not finish; "
                             "resume it with simulate --resume or the GUI)")
            if cleared or status == "running":
                _record_event(f, "recovered: write flags cleared, status set to interrupted"
                              f" at {time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime())}")
        if cleared:
            lines.insert(0, f"{path}: write flags cleared; the file now opens in any HDF5 1.10+ reader")
        elif status != "running":
            lines.insert(0, f"{path}: closed cleanly (status {status}); nothing to recover")
        return lines
    finally:
        lock.release()
