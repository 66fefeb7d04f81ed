"""One writer per session file: a lock file beside it, held for the writer's whole life.

``run.h5`` is written only by the process that holds ``run.h5.lock``: the lock file names the
owner (pid, host, start time) and is locked with ``fcntl.flock``, which the kernel releases when
the owner exits in any way, ``kill -9`` included. A lock file left behind by a dead owner is
therefore free and the next writer takes it over; a live owner's lock makes every other writer
(``simulate --force`` included) stop with an error naming the owner before the file is touched.
"""
from __future__ import annotations

import datetime as _dt
import fcntl
import json
import os
import socket
from pathlib import Path

from core.errors import SessionFileError


def lock_path(session_path: str | Path) -> Path:
    """The lock file of a session file: its name with ``.lock`` appended."""
    p = Path(session_path)
    return p.with_name(p.name + ".lock")


def _owner_text(info: dict | None) -> str:
    if not info:
        return "another process"
    return (f"pid {info.get('pid', '?')} on host {info.get('host', '?')} "
            f"(since {info.get('since', '?')}, {info.get('purpose', 'writing')})")


def _read_owner(fd: int) -> dict | None:
    try:
        os.lseek(fd, 0, os.SEEK_SET)
        return json.loads(os.read(fd, 4096).decode("utf-8") or "null")
    except (OSError, ValueError):
        return None


class WriterLock:
    """The held lock of one session file (see the module docstring); ``release`` ends it."""

    def __init__(self, path: Path, fd: int):
        self.path = path
        self._fd: int | None = fd

    @classmethod
    def acquire(cls, session_path: str | Path, purpose: str = "writing") -> "WriterLock":
        """Take the lock of ``session_path`` or raise :class:`SessionFileError` naming its owner."""
        path = lock_path(session_path)
        while True:
            try:
                fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as exc:
                raise SessionFileError(f"cannot create the lock file {path}: {exc.strerror}") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                owner = _read_owner(fd)
                os.close(fd)
                raise SessionFileError(
                    f"{Path(session_path)} is in use by {_owner_text(owner)}; one writer per file: "
                    "wait for it to end or stop it, or choose another file (--force never "
                    "overwrites a file in use)") from None
            try:
                same = os.stat(path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)  # the owner removed this lock file while we locked it: take a new one
        info = {"pid": os.getpid(), "host": socket.gethostname(), "purpose": purpose,
                "since": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")}
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(info).encode("utf-8"), 0)
        return cls(path, fd)

    def release(self) -> None:
        """Remove the lock file and let go of the lock (idempotent)."""
        if self._fd is None:
            return
        try:
            self.path.unlink(missing_ok=True)
        except OSError:
            pass  # a read-only folder: the unlocked file is free all the same
        os.close(self._fd)  # closing releases the flock
        self._fd = None


def owner(session_path: str | Path) -> dict | None:
    """Who holds the lock of ``session_path`` now (pid, host, since, purpose), or None."""
    path = lock_path(session_path)
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except OSError:
            return _read_owner(fd) or {}
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)


def in_use_text(session_path: str | Path) -> str | None:
    """One phrase naming the live writer of ``session_path``, or None when nobody writes it."""
    info = owner(session_path)
    return None if info is None else _owner_text(info)
