"""The one kind of background job of the GUI: a function (or a generator that yields progress)
run on Qt's global thread pool with superqt's ``create_worker`` (as napari does), whose result,
progress and error come back to the GUI thread as queued signals.

Every worker has an error path: an exception in the job is written with its traceback to the
log file (:mod:`console.log_file`) and handed to ``on_error`` as one line for the experimenter,
:func:`error_line`. Nothing in here waits: the GUI thread never blocks on a job.
"""
from __future__ import annotations

import logging
import os

os.environ.setdefault("QT_API", "pyside6")  # superqt goes through qtpy: the binding we use
from superqt.utils import create_worker  # noqa: E402

from core.errors import ConsoleError

log = logging.getLogger(__name__)


def error_line(exc: BaseException) -> str:
    """What the experimenter reads about ``exc``: our own errors as they are (they say what to
    do); anything else named as a bug, with the log file that holds its traceback."""
    if isinstance(exc, ConsoleError):
        return str(exc)
    from console.log_file import log_path

    return f"unexpected error {type(exc).__name__}: {exc} (a bug; the traceback is in {log_path()})"


def run_in_worker(job, *args, name: str, on_result=None, on_error=None, on_progress=None):
    """Start ``job(*args)`` in a worker thread and return the (started) worker.

    ``on_result(value)`` gets what it returns, ``on_progress(value)`` each value a generator
    job yields, ``on_error(line)`` the :func:`error_line` of an exception it raises (which is
    logged with its traceback under ``name`` either way). Callbacks run in the GUI thread;
    bound methods of widgets are dropped by Qt when their widget is deleted first."""
    worker = create_worker(job, *args, _start_thread=False, _ignore_errors=True)

    def failed(exc):
        if isinstance(exc, ConsoleError):
            log.warning("%s: %s", name, exc)
        else:
            log.error("%s failed", name, exc_info=(type(exc), exc, exc.__traceback__))
        if on_error is not None:
            try:
                on_error(error_line(exc))
            except RuntimeError:  # its widget was closed while the job ran
                pass

    worker.errored.connect(failed)
    if on_result is not None:
        worker.returned.connect(on_result)
    if on_progress is not None:
        worker.yielded.connect(on_progress)
    worker.start()
    return worker
