"""The console's log: standard-library :mod:`logging` into a rotating file in the user's data
folder, so that what went wrong in a worker, a plugin or a command can be read afterwards.

The folder is ``platformdirs.user_log_dir("curriculum-console")`` (on Linux
``~/.local/state/curriculum-console/log``), or the folder named by the environment variable
:data:`LOG_DIR_ENV` (the tests point it at a temporary folder, so the suite never writes into
the real home). The file is :data:`LOG_NAME`, rotated at :data:`MAX_BYTES` with
:data:`BACKUPS` older files kept beside it. The GUI's Help menu shows its path.
"""
from __future__ import annotations

import logging
import logging.handlers
import os
from pathlib import Path

LOG_DIR_ENV = "CURRICULUM_CONSOLE_LOG_DIR"  #: overrides the log folder (tests, lab machines)
LOG_NAME = "curriculum-console.log"
MAX_BYTES = 1_000_000  #: size (bytes) at which the file is rotated
BACKUPS = 3  #: rotated files kept (``.log.1`` ... ``.log.3``)
FORMAT = "%(asctime)s %(levelname)s %(threadName)s %(name)s: %(message)s"


def log_path() -> Path:
    """Where the log file is (or will be) written."""
    folder = os.environ.get(LOG_DIR_ENV)
    if not folder:
        import platformdirs

        folder = platformdirs.user_log_dir("curriculum-console", appauthor=False)
    return Path(folder).expanduser() / LOG_NAME


def _handler_for(path: Path):
    for handler in logging.getLogger().handlers:
        if isinstance(handler, logging.handlers.RotatingFileHandler) and Path(handler.baseFilename) == path:
            return handler
    return None


def setup_logging(level: int = logging.INFO) -> Path | None:
    """Send the records of every module (root logger, ``level`` and above) to the rotating
    log file; once per file, however often it is called. Returns the file's path, or None
    when the folder cannot be created or written (the console then runs without a log: a
    read-only home must not stop an experiment)."""
    path = log_path().resolve()
    root = logging.getLogger()
    if _handler_for(path) is None:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            handler = logging.handlers.RotatingFileHandler(path, maxBytes=MAX_BYTES,
                                                           backupCount=BACKUPS, encoding="utf-8")
        except OSError:
            return None
        handler.setFormatter(logging.Formatter(FORMAT))
        handler.setLevel(level)
        root.addHandler(handler)
    if root.getEffectiveLevel() > level:
        root.setLevel(level)
    return path
