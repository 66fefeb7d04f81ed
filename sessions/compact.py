"""Compress a closed session file in place: the file a lab keeps is about half the size.

While a session runs its file is written without compression: every flush rewrites the last
chunk of each column in place, which a compressed chunk cannot do (its size changes, and in SWMR
mode the space of the old version is never reused, so the file would grow with every flush),
and a chunk whose write a kill cut short is only recognised in an uncompressed one
(sessions/cut_writes.py). Once the session has closed, :func:`compact` copies the file with
every chunked numeric dataset compressed (byte shuffle, then deflate level 4, which every HDF5
reader has: MATLAB, h5py, the HDF5 1.10 tools, pynwb), keeping each dataset's Fletcher-32
checksum, chunk shape, fill value and attributes, and replaces the file with the copy in one
``os.replace``. A crash during the copy leaves the closed, uncompressed file as it was (and a
``.<name>.compacting`` file beside it, removed at the next compaction of that name).
"""
from __future__ import annotations

import os
from pathlib import Path

import h5py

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


def compact(path: str | Path, libver: tuple[str, str]) -> None:
    """Replace the closed session file ``path`` by a compressed copy of it (module docstring),
    written with the HDF5 format bounds ``libver``. Raises OSError or RuntimeError when the copy
    cannot be written (a full disk): the file is then left as it was, the partial copy removed."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.compacting")
    try:
        with h5py.File(path, "r") as source, h5py.File(tmp, "w", libver=libver) as target:
            _copy_attrs(source, target)

            def visit(name, obj):
                if isinstance(obj, h5py.Dataset):
                    _copy_dataset(obj, target, name)
                else:
                    _copy_attrs(obj, target.require_group(name))

            source.visititems(visit)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
