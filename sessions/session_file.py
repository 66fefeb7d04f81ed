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
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from core.errors import SessionFileError

FORMAT = "curriculum-console-session"
FORMAT_VERSION = 1
MAX_CANDIDATES = 4  #: decision columns hold up to this many candidates (padded with -1 / NaN)
STR = h5py.string_dtype()


def appendable(n_joints: int) -> dict[str, tuple]:
    """Every appendable dataset: path -> (dtype, shape of one row)."""
    k = MAX_CANDIDATES
    return {
        "stream/t": ("f8", ()), "stream/q": ("f8", (n_joints,)), "stream/x": ("f8", (2,)),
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


class SessionWriter:
    """Creates a session file and appends to it while the session runs.

    ``attrs`` are the root attributes of the contract (format ones are added here);
    ``extra_fixed`` lets a component reserve more fixed-shape datasets (path -> (dtype, shape)),
    e.g. an estimator checkpoint, since none can be created once SWMR mode is on.
    """

    def __init__(self, path: str | Path, attrs: dict, n_joints: int,
                 extra_fixed: dict[str, tuple] | None = None):
        self.path = Path(path)
        try:
            self.f = h5py.File(self.path, "w", libver="latest")
        except OSError as exc:
            raise SessionFileError(f"cannot create session file {self.path}: {exc}") from None
        f = self.f
        f.attrs["format"] = FORMAT
        f.attrs["format_version"] = FORMAT_VERSION
        f.attrs["created_utc"] = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
        f.attrs["status"] = "running"
        for key, value in attrs.items():
            f.attrs[key] = value
        for name, (dtype, row) in appendable(n_joints).items():
            chunk_rows = 4096 if name.startswith("stream/") else 256
            f.create_dataset(name, shape=(0, *row), maxshape=(None, *row), dtype=dtype,
                             chunks=(chunk_rows, *row), fletcher32=dtype is not STR)
        for name, (dtype, shape) in {**fixed(n_joints), **(extra_fixed or {})}.items():
            f.create_dataset(name, shape=shape, dtype=dtype, fillvalue=np.nan)
        f.swmr_mode = True
        self._pending: dict[str, list[np.ndarray]] = {}

    def append(self, group: str, **columns) -> None:
        """Queue rows for ``group`` (e.g. "trials"): one array per column, equal lengths."""
        for col, values in columns.items():
            self._pending.setdefault(f"{group}/{col}", []).append(values)

    def write_fixed(self, name: str, value) -> None:
        """Write a fixed-shape dataset (e.g. "calibration/Phi") in place."""
        self.f[name][...] = value

    def flush(self) -> None:
        """Append every queued row and flush the file to disk."""
        for name, parts in self._pending.items():
            if not parts:
                continue
            ds = self.f[name]
            dtype_row = ds.shape[1:]
            rows = [np.asarray(p).reshape((-1, *dtype_row)) if ds.dtype != STR
                    else np.asarray(p, dtype=object).reshape(-1) for p in parts]
            data = np.concatenate(rows) if len(rows) > 1 else rows[0]
            n = ds.shape[0]
            ds.resize(n + len(data), axis=0)
            ds[n:] = data
        self._pending.clear()
        self.f.flush()

    def close(self, status: str) -> None:
        """Flush, close and record the final ``status`` ("completed" or "aborted")."""
        if self.f is None:
            return
        self.flush()
        self.f.close()
        self.f = None
        with h5py.File(self.path, "r+") as f:
            f.attrs["status"] = status


@dataclass
class SessionData:
    """A session file as read back: ``attrs``, ``tables`` (group -> column -> array, columns
    cut to equal length), ``fixed`` datasets, and ``problems`` found while reading."""

    path: Path
    attrs: dict
    tables: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    fixed: dict[str, np.ndarray] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)

    def rows(self, group: str) -> int:
        cols = self.tables.get(group, {})
        return len(next(iter(cols.values()))) if cols else 0


def _open(path: Path) -> h5py.File:
    """Open read-only. A file whose writer is running or was killed is marked "open for
    write" and must be read in SWMR mode; any other file is opened normally, because SWMR
    readers retry unreadable metadata for a long time, which would hang on a damaged file."""
    if not path.exists():
        raise SessionFileError(f"session file {path} does not exist")
    try:
        return h5py.File(path, "r")
    except (OSError, RuntimeError) as exc:  # h5py raises both for damaged superblocks
        first = exc
    if "already open for write" in str(first) or "locking" in str(first):
        try:
            return h5py.File(path, "r", swmr=True)
        except (OSError, RuntimeError) as exc:
            first = exc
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
            raise SessionFileError(f"{path} is HDF5 but not a Curriculum Console session file "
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


def _read_group(node, group: str, data: SessionData) -> None:
    """Read one group's columns into ``data``, cutting appendable columns to equal length."""
    if not isinstance(node, h5py.Group):
        return
    table = {}
    for col in list(node):
        try:
            ds = node[col]
            value = ds[()]
        except Exception as exc:  # noqa: BLE001 - report any unreadable dataset
            data.problems.append(f"{group}/{col} cannot be read ({exc})")
            continue
        if ds.maxshape and ds.maxshape[0] is None:
            if ds.dtype == STR:
                value = np.array([v.decode() if isinstance(v, bytes) else v for v in value], dtype=object)
            table[col] = value
        else:
            data.fixed[f"{group}/{col}"] = value
    if table:
        n = min(len(v) for v in table.values())
        if any(len(v) != n for v in table.values()):
            data.problems.append(f"/{group} columns have unequal lengths (a flush was cut "
                                 f"off); {n} complete rows kept")
        data.tables[group] = {k: v[:n] for k, v in table.items()}
