"""The HDF5 session file (layout in docs/session-file.md), written as the session runs.

Integrity: every appendable numeric dataset carries a Fletcher-32 checksum per chunk, so bytes damaged
on disk are reported as such instead of being read back as numbers.

Crash safety: the file is created with every dataset it will ever hold (chunked, resizable
along the first axis), then switched to HDF5's single-writer/multiple-reader (SWMR) mode, in
which the library orders its metadata writes so that the file on disk is always consistent.
Rows are buffered in memory and appended at each :meth:`SessionWriter.flush` (the runner
flushes after every trial and every second outside trials), so after ``kill -9`` the file
opens and holds everything up to the last flush. Columns of one table are appended one after
another, so a kill inside a flush can leave one table's columns of unequal length; readers
take the shortest (:func:`read_table`). Root attributes cannot change in SWMR mode: ``status``
reads "running" until :meth:`SessionWriter.close` reopens the file to set the final status.
"""
from __future__ import annotations

import datetime as _dt
import errno
import functools
import logging
import os
import shutil
import tempfile
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from core.errors import NotASessionFile, SessionFileError
from sessions.compact import compact
from sessions.cut_writes import salvage_last_chunk, unwritten, written_rows
from sessions.file_lock import WriterLock, in_use_text

FORMAT = "curriculum-console-session"
FORMAT_VERSION = 1
#: HDF5 format bound: objects readable by HDF5 1.10 and later (MATLAB, HDFView, Debian's tools)
#: with SWMR. Never "latest": under HDF5 2.x that writes objects only 2.x can read.
LIBVER = ("v110", "v110")
MAX_CANDIDATES = 4  #: decision columns hold up to this many candidates (padded with -1 / NaN)
STR = h5py.string_dtype()
log = logging.getLogger(__name__)


#: Free space (bytes) a session keeps in reserve on its disk: when a flush would leave less, the
#: session writes that flush and stops ("interrupted"), so that closing the file cannot fail.
RESERVE_BYTES = 16 * 2**20


class DiskFullError(SessionFileError):
    """The disk of a session file is (nearly) full; everything flushed so far is kept."""


def free_bytes(path: str | Path) -> int:
    """Free bytes for an unprivileged writer on the file system holding ``path``'s folder."""
    return shutil.disk_usage(Path(path).parent).free


def check_free_space(path: str | Path, needed: int) -> None:
    """Refuse to start a session file at ``path`` when its disk has less than ``needed`` bytes
    plus the reserve free (one line saying how much is missing)."""
    free = free_bytes(path)
    if free < needed + RESERVE_BYTES:
        raise DiskFullError(f"only {free / 2**20:.0f} MiB free for {path}; the session needs about "
                            f"{(needed + RESERVE_BYTES) / 2**20:.0f} MiB: free some space or "
                            "choose --out on another disk")


def recorded(values) -> np.ndarray:
    """Joint angles or cursor positions rounded to the float32 the file stores them in, as
    float64. The session computes with exactly what it records (the filter's input, the reach
    error, the LSL streams), so that a session file replays its session bit for bit."""
    return np.asarray(values, dtype=np.float32).astype(np.float64)


@functools.lru_cache(maxsize=None)
def row_bytes(n_joints: int, group: str) -> int:
    """Bytes of one row of ``group`` as stored (strings counted as 64 bytes); cached, since
    every flush asks for it (it walks the whole layout)."""
    total = 0
    for name, (dtype, row) in appendable(n_joints).items():
        if name.startswith(group + "/"):
            size = 64 if dtype is STR else np.dtype(dtype).itemsize
            total += size * int(np.prod(row, dtype=int))
    return total


def appendable(n_joints: int) -> dict[str, tuple]:
    """Every appendable dataset: path -> (dtype, shape of one row)."""
    k = MAX_CANDIDATES
    return {
        # joint angles (rad) and cursor (game units) as float32: a resolution of about 1e-7,
        # far below the glove's angle noise (3e-3 rad); time stays float64 (us after hours)
        "stream/t": ("f8", ()), "stream/q": ("f4", (n_joints,)), "stream/x": ("f4", (2,)),
        "stream/trial": ("i4", ()),
        "calibration/q": ("f8", (n_joints,)), "calibration/labels": (STR, ()),
        "trials/trial": ("i4", ()), "trials/block": ("i4", ()), "trials/target": ("f8", (2,)), "trials/start": ("f8", (2,)),
        "trials/t_start": ("f8", ()), "trials/duration": ("f8", ()), "trials/captured": ("u1", ()),
        "trials/re": ("f8", ()), "trials/sot": ("f8", ()), "trials/score": ("i4", ()),
        "trials/interrupted": ("u1", ()),
        "estimates/trial": ("i4", ()), "estimates/w_hat_mean": ("f8", (2, 4)),
        "estimates/w_hat_std": ("f8", (2, 4)), "estimates/fme_mean": ("f8", ()),
        "estimates/fme_lo": ("f8", ()), "estimates/fme_hi": ("f8", ()), "estimates/ess": ("f8", ()),
        "decisions/trial": ("i4", ()), "decisions/chosen": ("i4", ()),
        "decisions/candidates": ("i4", (k,)), "decisions/q_values": ("f8", (k,)),
        "decisions/probabilities": ("f8", (k,)), "decisions/planning_ms": ("f8", ()),
        "decisions/waited_ms": ("f8", ()), "decisions/fallback": ("u1", ()),
        "truth/w_hat": ("f8", (2, 4)), "truth/fme": ("f8", ()),
        "events/t": ("f8", ()), "events/kind": (STR, ()), "events/message": (STR, ()),
    }


def fixed(n_joints: int) -> dict[str, tuple]:
    """Datasets of known shape written once (NaN until then): path -> (dtype, shape)."""
    return {
        "calibration/Phi": ("f8", (4, n_joints)), "calibration/W": ("f8", (2, 4)),
        "calibration/C": ("f8", (2, n_joints)), "calibration/q_mean": ("f8", (n_joints,)),
        "calibration/unit": ("f8", ()), "calibration/eigenvalues": ("f8", (n_joints,)),
        "calibration/explained": ("f8", ()),
    }


def _append_rows(ds: h5py.Dataset, n: int, data: np.ndarray) -> None:
    """Grow the numeric dataset ``ds`` from ``n`` rows and write ``data`` (same dtype, C order)
    into the new rows, with h5py's low-level calls (its slicing layer costs more than the write)."""
    shape = (n + len(data), *data.shape[1:])
    ds.id.set_extent(shape)
    file_space = ds.id.get_space()
    file_space.select_hyperslab((n,) + (0,) * (data.ndim - 1), data.shape)
    ds.id.write(h5py.h5s.create_simple(data.shape), file_space, data)


#: Seconds the writer waits for a reader's lock on the file to go (see _while_locked_by_a_reader).
LOCK_WAIT_S = 5.0


def _while_locked_by_a_reader(action, path: Path, step: str):
    """Run ``action`` (creating the file at ``path``, or switching it to SWMR mode; ``step``
    names it in the error), retrying while another process holds HDF5's advisory lock on the
    file, for at most :data:`LOCK_WAIT_S`.

    Any program that opens an HDF5 file (h5py, h5dump, HDFView, the console's own ``inspect``
    and review window) takes a shared lock on it for the moment of its open. Creating the file
    and switching it to SWMR mode each need the exclusive lock, and HDF5 does not wait for it:
    a reader that polls a starting session (the live review, a lab's monitoring script) made the
    session fail at its first second. Both steps can be repeated after such a failure (HDF5
    undoes a failed switch; a repeated create truncates the file it already truncated). A lock
    still held after the wait raises SessionFileError saying what to do; other errors propagate.
    """
    deadline = time.monotonic() + LOCK_WAIT_S
    while True:
        try:
            return action()
        except (OSError, RuntimeError) as exc:
            if "unable to lock file" not in str(exc):  # HDF5's lock error (errno 11)
                raise
            if time.monotonic() > deadline:
                raise SessionFileError(
                    f"cannot {step} session file {path}: {exc}; another program keeps the file "
                    "locked (a viewer such as HDFView or h5dump, or a script that opened it): "
                    "close it, or choose another --out") from None
        time.sleep(0.002)


class SessionWriter:
    """Creates a session file and appends to it while the session runs.

    ``attrs`` are the root attributes of the contract (format ones are added here);
    ``extra_fixed`` lets a component reserve more fixed-shape datasets (path -> (dtype, shape)),
    e.g. an estimator checkpoint, since none can be created once SWMR mode is on;
    ``extra_appendable`` more appendable columns (path -> (dtype, shape of one row, attrs)),
    e.g. the co-adapted filter's /estimates/params_mean with its parameter names.
    """

    def __init__(self, path: str | Path, attrs: dict, n_joints: int,
                 extra_fixed: dict[str, tuple] | None = None,
                 extra_appendable: dict[str, tuple] | None = None):
        self.path = Path(path)
        if not self.path.parent.is_dir():
            raise SessionFileError(f"cannot create session file {self.path}: folder "
                                   f"{self.path.parent} does not exist")
        self._lock = WriterLock.acquire(self.path)  # before anything can truncate the file
        try:
            self.f = _while_locked_by_a_reader(lambda: h5py.File(self.path, "w", libver=LIBVER),
                                               self.path, "create")
        except OSError as exc:
            self._lock.release()
            raise SessionFileError(f"cannot create session file {self.path}: {exc}") from None
        except SessionFileError:
            self._lock.release()
            raise
        fixed_shapes = {**fixed(n_joints), **(extra_fixed or {})}
        try:
            columns = self._lay_out(attrs, n_joints, fixed_shapes, extra_appendable)
        except BaseException:  # nothing of a session is in the file yet: free it for a retry
            self.f.close()
            self._lock.release()
            raise
        f = self.f
        # the open datasets, looked up once, and their row counts and row shapes kept here: a
        # lookup by path, and h5py's shape property in SWMR mode, cost as much as a small write
        self._datasets = {name: f[name] for name in columns}
        self._fixed = {name: (f[name], np.dtype(dtype), shape) for name, (dtype, shape) in fixed_shapes.items()}
        self._rows = dict.fromkeys(self._datasets, 0)
        self._row_shape = {name: row for name, (_, row, _) in columns.items()}
        # the stored dtype of each numeric column (h5py's dtype property costs a lookup each time)
        self._dtype = {name: np.dtype(dtype) for name, (dtype, _, _) in columns.items() if dtype is not STR}
        self._n_joints = n_joints
        self._pending: dict[str, list[np.ndarray]] = {}
        self._pending_rows: dict[str, int] = {}
        self._pending_fixed: dict[str, np.ndarray] = {}

    def _lay_out(self, attrs: dict, n_joints: int, fixed_shapes: dict[str, tuple],
                 extra_appendable: dict | None) -> dict[str, tuple]:
        """Write the root attributes, create every dataset the session will hold, and switch
        the file to SWMR mode; returns the appendable columns (path -> (dtype, row, attrs))."""
        f = self.f
        f.attrs["format"] = FORMAT
        f.attrs["format_version"] = FORMAT_VERSION
        f.attrs["created_utc"] = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
        f.attrs["status"] = "running"
        f.attrs["session_id"] = uuid.uuid4().hex  # a resumed session passes its original's
        for key, value in attrs.items():
            f.attrs[key] = value
        columns = {**{k: (*v, {}) for k, v in appendable(n_joints).items()}, **(extra_appendable or {})}
        for name, (dtype, row, ds_attrs) in columns.items():
            chunk_rows = 4096 if name.startswith("stream/") else 256
            numeric = dtype is not STR
            ds = f.create_dataset(name, shape=(0, *row), maxshape=(None, *row), dtype=dtype,
                                  chunks=(chunk_rows, *row), fletcher32=numeric,
                                  fillvalue=unwritten(dtype) if numeric else None)
            for key, value in ds_attrs.items():  # attributes cannot be created in SWMR mode
                ds.attrs[key] = value
            del ds  # SWMR mode closes the open objects: none of ours may be left holding one
        for name, (dtype, shape) in fixed_shapes.items():
            f.create_dataset(name, shape=shape, dtype=dtype, fillvalue=np.nan)
        _while_locked_by_a_reader(lambda: setattr(f, "swmr_mode", True), self.path, "start writing")
        return columns

    def append(self, group: str, **columns) -> None:
        """Queue rows for ``group`` (e.g. "trials"): one array per column, equal lengths."""
        for col, values in columns.items():
            self._pending.setdefault(f"{group}/{col}", []).append(values)
        self._pending_rows[group] = self._pending_rows.get(group, 0) + len(next(iter(columns.values())))

    def write_fixed(self, name: str, value) -> None:
        """Write a fixed-shape dataset (e.g. "calibration/Phi") in place at the next flush,
        after that flush's rows: a checkpoint on disk never runs ahead of the rows it follows."""
        _, dtype, shape = self._fixed[name]
        self._pending_fixed[name] = np.ascontiguousarray(np.broadcast_to(np.asarray(value, dtype), shape))

    def _pending_bytes(self) -> int:
        return sum(rows * row_bytes(self._n_joints, group) for group, rows in self._pending_rows.items())

    def _write_queued(self, name: str, grown: dict[str, int]) -> None:
        """Append the rows queued for dataset ``name``; ``grown`` records its row count before."""
        parts = self._pending[name]
        if not parts:
            return
        ds = self._datasets[name]
        n = self._rows[name]
        row = self._row_shape[name]
        dtype = self._dtype.get(name)  # None: a text column
        rows = [np.asarray(p, dtype=object).reshape(-1) if dtype is None
                else np.asarray(p).reshape((-1, *row)) for p in parts]
        data = np.concatenate(rows) if len(rows) > 1 else rows[0]
        grown[name] = n
        if dtype is None:
            ds.resize(n + len(data), axis=0)
            ds[n:] = data
        else:
            _append_rows(ds, n, np.ascontiguousarray(data, dtype=dtype))
        self._rows[name] = n + len(data)

    def flush(self, stop_when_low: bool = True) -> None:
        """Append every queued row and flush the file to disk, all or nothing: if anything
        fails or is interrupted on the way, the datasets already grown are cut back and the
        rows stay queued, so a later flush writes each row exactly once.

        Free space is checked first: rows that do not fit are not written (DiskFullError);
        when the flush leaves less than RESERVE_BYTES free, it is written and then
        DiskFullError stops the session (unless ``stop_when_low`` is False, as when closing).
        """
        needed = self._pending_bytes() + 2 * 2**20  # the rows, new chunks and metadata
        free = free_bytes(self.path)
        if free < needed:
            raise DiskFullError(f"the disk of {self.path} is full ({free / 2**20:.1f} MiB free); "
                                "the session stopped; everything flushed before is kept, the "
                                f"last {self._pending_rows.get('trials', 0)} queued trial row(s) "
                                "did not fit")
        grown: dict[str, int] = {}
        # the trial rows last, after a flush of everything else: a trial row on disk means its
        # samples were written in full before it (a kill can cut one write short, see read_chunks)
        trial_rows = [name for name in self._pending if name.startswith("trials/")]
        others = [name for name in self._pending if name not in trial_rows]
        try:
            for name in others:
                self._write_queued(name, grown)
            if others and trial_rows:
                self.f.flush()
            for name in trial_rows:
                self._write_queued(name, grown)
        except BaseException:
            for name, n in grown.items():
                self._datasets[name].id.set_extent((n, *self._row_shape[name]))
                self._rows[name] = n
            raise
        self._pending.clear()
        self._pending_rows.clear()
        for name, value in self._pending_fixed.items():
            self._fixed[name][0].id.write(h5py.h5s.ALL, h5py.h5s.ALL, value)
        self._pending_fixed.clear()
        self.f.flush()
        if stop_when_low and free - needed < RESERVE_BYTES:
            raise DiskFullError(f"the disk of {self.path} is nearly full ({free_bytes(self.path) / 2**20:.0f} "
                                "MiB free); the session stopped with every completed trial kept: "
                                "free some space, then resume it")

    def close(self, status: str, attrs: dict | None = None) -> None:
        """Flush, close, record the final ``status`` ("completed", "aborted", "interrupted" or
        "failed") and any root ``attrs`` known only now (a glove's id once it was connected),
        compress the file (sessions/compact.py; left uncompressed if that fails, e.g. on a full
        disk, or would leave less than the reserve free) and release the file's writer lock."""
        if self.f is None:
            return
        try:
            try:
                self.flush(stop_when_low=False)
            except DiskFullError:
                pass  # the rows since the last flush do not fit; what was flushed is kept
            self._datasets.clear()
            self._fixed.clear()
            self.f.close()
            self.f = None
            with h5py.File(self.path, "r+", locking=False) as f:
                f.attrs["status"] = status
                for key, value in (attrs or {}).items():
                    f.attrs[key] = value
            try:
                if free_bytes(self.path) < self.path.stat().st_size + RESERVE_BYTES:
                    raise OSError(errno.ENOSPC, "too little free space beside it for the compressed copy")
                compact(self.path, LIBVER)
            except (OSError, RuntimeError, MemoryError) as exc:
                log.warning("%s was left uncompressed (%r); it is complete and reads normally",
                            self.path, exc)
        finally:
            self._lock.release()


@dataclass
class SessionData:
    """A session file as read back: ``attrs``, ``tables`` (group -> column -> array, columns
    cut to equal length), ``fixed`` datasets, and ``problems`` found while reading;
    ``tail_cuts``: those of the problems that are only a last flush cut off by a kill, whose
    rows are dropped while every row before is kept (nothing else is missing)."""

    path: Path
    attrs: dict
    tables: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    fixed: dict[str, np.ndarray] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)
    tail_cuts: list[str] = field(default_factory=list)

    def tail_cut(self, message: str) -> None:
        """Record a problem that is a cut-off last flush (in problems and in tail_cuts)."""
        self.problems.append(message)
        self.tail_cuts.append(message)

    def rows(self, group: str) -> int:
        cols = self.tables.get(group, {})
        return len(next(iter(cols.values()))) if cols else 0


def _open_cleared_copy(path: Path) -> h5py.File:
    """Open a killed writer's file without SWMR: a temporary copy with its write flags cleared
    (as ``recover`` would clear them), unlinked at once (the open file keeps its data). SWMR
    readers retry unreadable metadata for minutes, so a damaged killed file would hang them;
    a normal reader fails at once. The original is not touched."""
    from sessions.superblock import clear_write_flags

    fd, name = tempfile.mkstemp(suffix=".h5", prefix="cc-read-")
    os.close(fd)
    try:
        shutil.copyfile(path, name)
        clear_write_flags(name)
        return h5py.File(name, "r", locking=False)
    finally:
        os.unlink(name)


def _open(path: Path) -> h5py.File:
    """Open read-only. A file marked "open for write" is read in SWMR mode while its writer
    runs (it holds the writer lock) and through a cleared copy after the writer was killed
    (:func:`_open_cleared_copy`); any other file is opened normally."""
    if not path.exists():
        raise SessionFileError(f"session file {path} does not exist")
    try:
        return h5py.File(path, "r")
    except (OSError, RuntimeError) as exc:  # h5py raises both for damaged superblocks
        first = exc
    if "already open for write" in str(first) or "lock" in str(first):
        writer = in_use_text(path)
        try:
            if writer is not None:
                return h5py.File(path, "r", swmr=True)
            return _open_cleared_copy(path)
        except (OSError, RuntimeError) as exc:
            if writer is not None:  # created but not yet in SWMR mode: the first second of a session
                raise SessionFileError(f"{path} is being written {writer} and cannot be read yet; "
                                       "try again in a moment") from None
            first = exc
        except SessionFileError as exc:  # the superblock itself is damaged
            raise SessionFileError(f"{path} is not a readable HDF5 file: {exc}") from None
    raise SessionFileError(f"{path} is not a readable HDF5 file ({first}); it may be truncated "
                           "or overwritten, check the copy on the recording machine") from None


def read_session(path: str | Path) -> SessionData:
    """Read everything a session file holds, tolerating a file cut off by a crash.

    Raises :class:`SessionFileError` when the file is missing, not HDF5 or not a session file.
    """
    path = Path(path)
    with _open(path) as f:
        attrs, problems = {}, []
        try:
            names = list(f.attrs.keys())
        except (OSError, RuntimeError, KeyError) as exc:
            raise SessionFileError(f"{path}: the root attributes cannot be read ({exc}); the file "
                                   "is damaged beyond repair by this tool") from None
        for k in names:
            try:
                v = f.attrs[k]
            except (OSError, RuntimeError, KeyError) as exc:
                problems.append(f"root attribute {k} cannot be read ({exc})")
                continue
            attrs[k] = v.decode() if isinstance(v, bytes) else v
        if attrs.get("format") != FORMAT:
            if "format" not in attrs and problems:
                raise SessionFileError(f"{path}: damaged, its format attribute cannot be read")
            raise NotASessionFile(f"{path} is HDF5 but not a Curriculum Console session file "
                                   f"(format attribute {attrs.get('format')!r})")
        data = SessionData(path, attrs, problems=problems)
        try:
            groups = list(f)
        except (OSError, RuntimeError, KeyError) as exc:
            data.problems.append(f"the file's groups cannot be listed ({exc})")
            groups = []
        for group in groups:
            try:
                _read_group(f[group], group, data)
            except (OSError, RuntimeError, KeyError, ValueError) as exc:
                data.problems.append(f"/{group} cannot be read ({exc})")
    return data


def read_chunks(ds: h5py.Dataset) -> tuple[np.ndarray, list[tuple[int, int]], int | None]:
    """A dataset read chunk by chunk: (values, lost row ranges [start, stop), salvaged).

    Rows of a chunk that fails its checksum are NaN, and an integer or boolean column with lost
    rows comes back as float64 so that they can be (a stand-in such as -1 or 0 would read as a
    real value: "outside a trial", "not interrupted"); strings lost are "".

    The dataset's last chunk failing may be a write cut off by ``kill -9`` (sessions/cut_writes.py):
    when its checksum proves it, the column is cut to the rows flushed before that write and
    ``salvaged`` is their number (None otherwise), and no rows of it are reported lost.
    """
    if ds.chunks is None or not ds.shape:
        return ds[()], [], None
    out = np.zeros(ds.shape, dtype=object if ds.dtype == STR else ds.dtype)
    lost = []
    rows = ds.chunks[0]
    for start in range(0, ds.shape[0], rows):
        stop = min(start + rows, ds.shape[0])
        try:
            out[start:stop] = ds[start:stop]
        except (OSError, RuntimeError):
            lost.append((start, stop))
    salvaged = None
    if lost and lost[-1][1] == ds.shape[0]:
        kept = salvage_last_chunk(ds, lost[-1][0])
        if kept is not None:
            start = lost.pop()[0]
            out = out[:start + len(kept)]
            out[start:] = kept
            salvaged = len(out)
    if lost:
        if ds.dtype == STR:
            fill = ""
        else:
            out, fill = out.astype(np.float64), np.nan
        for start, stop in lost:
            out[start:stop] = fill
    return out, lost, salvaged


def _read_group(node, group: str, data: SessionData) -> None:
    """Read one group's columns into ``data``, cutting appendable columns to equal length; a
    column with damaged chunks keeps its good ones (the lost rows are named in problems)."""
    if not isinstance(node, h5py.Group):
        return
    table = {}
    for col in list(node):
        try:
            ds = node[col]
            value = ds[()]
        except Exception:  # noqa: BLE001 - a damaged chunk: keep the others
            try:
                value, lost, salvaged = read_chunks(ds)
            except Exception as exc:  # noqa: BLE001 - report any unreadable dataset
                data.problems.append(f"{group}/{col} cannot be read ({exc})")
                continue
            if lost:
                ranges = ", ".join(f"{a}-{b - 1}" for a, b in lost)
                data.problems.append(f"{group}/{col}: rows {ranges} are lost (a chunk fails its "
                                     "checksum); the other rows are read normally")
            if salvaged is not None:
                data.tail_cut(f"{group}/{col}: the last write was cut off by a kill; the "
                              f"{salvaged} rows flushed before it are kept (verified by the "
                              "chunk's checksum), the rows of that flush are dropped")
        if ds.maxshape and ds.maxshape[0] is None:
            written = written_rows(ds, value)
            if written is not None:
                data.tail_cut(f"{group}/{col}: rows from {written} on were never written (a "
                              "flush cut off by a kill); the rows before are kept")
                value = value[:written]
            if ds.dtype == STR:
                value = np.array([v.decode() if isinstance(v, bytes) else v for v in value], dtype=object)
            table[col] = value
        else:
            data.fixed[f"{group}/{col}"] = value
    if table:
        n = min(len(v) for v in table.values())
        if any(len(v) != n for v in table.values()):
            data.tail_cut(f"/{group} columns have unequal lengths (a flush was cut "
                          f"off); {n} complete rows kept")
        data.tables[group] = {k: v[:n] for k, v in table.items()}
