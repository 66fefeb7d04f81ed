"""Compress a closed session file in place: the file a lab keeps is about half the size.

While a session runs its file is written without compression: every flush rewrites the last
chunk of each column in place, which a compressed chunk cannot do (its size changes, and in SWMR
mode the space of the old version is never reused, so the file would grow with every flush),
and a chunk whose write a kill cut short is only recognised in an uncompressed one
(sessions/cut_writes.py). Once the session has closed, :func:`compact` copies the file with
every chunked numeric dataset compressed (byte shuffle, then deflate level 4, which every HDF5
reader has: MATLAB, h5py, the HDF5 1.10 tools, pynwb), keeping each dataset's Fletcher-32
checksum, chunk shape, fill value and attributes, and replaces the file with the copy in one
``os.replace``, but only once the copy is known to be whole:

- the copy is built in memory (HDF5's core driver; about half the file's size) and written out
  by Python, so a full disk is a plain OSError. HDF5 writing to a full disk itself reports the
  errors of a file's last writes nowhere (h5py swallows errors at close), and it leaves its
  library in a state that can crash the process later;
- it is synced to the disk (``fsync``: a power cut after the rename cannot leave an empty file
  under the session's name);
- it is read back from the disk equal to the original, every dataset and attribute.

Before these checks, a copy whose last writes had failed replaced a complete session with a
file no reader opens. A crash during the copy leaves the closed, uncompressed file as it was
(and a ``.<name>.compacting`` file beside it, removed at the next compaction of that name).
"""
from __future__ import annotations

import errno
import os
from pathlib import Path

import h5py
import numpy as np

COMPRESSION = {"compression": "gzip", "compression_opts": 4, "shuffle": True}
BLOCK_ROWS = 2**16  #: rows copied at a time, so that a long session's stream never sits in memory whole


def _copy_attrs(source, target) -> None:
    for key, value in source.attrs.items():
        target.attrs[key] = value


def _copy_dataset(ds: h5py.Dataset, group: h5py.Group, name: str) -> None:
    """Copy ``ds`` into ``group`` as ``name``, compressed when it is chunked and numeric."""
    options = {}
    if ds.chunks is not None:
        options = {"chunks": ds.chunks, "maxshape": ds.maxshape, "fletcher32": ds.fletcher32}
        if ds.dtype.kind in "fiub":
            options |= COMPRESSION | {"fillvalue": ds.fillvalue}
    elif ds.fillvalue is not None and ds.dtype.kind in "fiu":
        options = {"fillvalue": ds.fillvalue}
    copy = group.create_dataset(name, shape=ds.shape, dtype=ds.dtype, **options)
    if ds.ndim == 0:
        copy[()] = ds[()]
    else:
        for start in range(0, ds.shape[0], BLOCK_ROWS):
            copy[start:start + BLOCK_ROWS] = ds[start:start + BLOCK_ROWS]
    _copy_attrs(ds, copy)


def _same(a, b) -> bool:
    """Equal values (NaN equal to NaN) and, for arrays, equal dtypes and shapes."""
    a, b = np.asarray(a), np.asarray(b)
    if a.dtype != b.dtype or a.shape != b.shape:
        return False
    return bool(np.array_equal(a, b, equal_nan=a.dtype.kind in "fc"))


def _same_attrs(source, copy) -> bool:
    return (set(source.attrs) == set(copy.attrs)
            and all(_same(source.attrs[k], copy.attrs[k]) for k in source.attrs))


def _verify(source: h5py.File, copy_path: Path) -> None:
    """Raise OSError unless the file at ``copy_path`` holds every dataset, group and attribute
    of ``source`` with equal values (read in blocks of :data:`BLOCK_ROWS` rows)."""
    problems = []

    with h5py.File(copy_path, "r") as copy:
        def check(name, obj):
            other = copy.get(name)
            if other is None or not _same_attrs(obj, other):
                problems.append(name)
            elif isinstance(obj, h5py.Dataset):
                if obj.ndim == 0 or obj.shape[0] == 0:
                    same = _same(obj[()], other[()])
                else:
                    same = all(_same(obj[i:i + BLOCK_ROWS], other[i:i + BLOCK_ROWS])
                               for i in range(0, obj.shape[0], BLOCK_ROWS))
                if not same:
                    problems.append(name)

        if not _same_attrs(source, copy):
            problems.append("/")
        source.visititems(check)
    if problems:
        raise OSError(errno.EIO, f"the compressed copy does not read back equal to the original "
                                 f"({', '.join(problems[:3])}); the original was kept")


def _fsync(path: Path) -> None:
    """Wait until ``path`` (a file, or a folder after a rename in it) is on the disk; a folder
    cannot be opened for that on Windows, where it is skipped."""
    if os.name == "nt" and path.is_dir():
        return
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def compact(path: str | Path, libver: tuple[str, str]) -> None:
    """Replace the closed session file ``path`` by a compressed copy of it (module docstring),
    written with the HDF5 format bounds ``libver``. Raises OSError or RuntimeError when the copy
    cannot be written (a full disk) or does not read back equal: the file is then left as it
    was, the partial copy removed."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.compacting")
    try:
        with h5py.File(path, "r") as source:
            with h5py.File(tmp, "w", driver="core", backing_store=False, libver=libver) as target:
                _copy_attrs(source, target)

                def visit(name, obj):
                    if isinstance(obj, h5py.Dataset):
                        _copy_dataset(obj, target, name)
                    else:
                        _copy_attrs(obj, target.require_group(name))

                source.visititems(visit)
                target.flush()
                image = target.id.get_file_image()
            with open(tmp, "wb") as out:
                out.write(image)
                out.flush()
                os.fsync(out.fileno())
            del image
            _verify(source, tmp)
        os.replace(tmp, path)
        _fsync(path.parent)
    finally:
        tmp.unlink(missing_ok=True)
