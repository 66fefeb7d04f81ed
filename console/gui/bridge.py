"""Carrying the session runner's news into the GUI thread.

The runner publishes typed events (:mod:`sessions.events`) from its own thread, and Qt widgets
may only be touched from the GUI thread. :class:`RunnerBridge` lives in the GUI thread,
subscribes to every event of the runner and re-emits each through one generic signal, queued,
so that the GUI event loop delivers it to the GUI's own subscribers
(``bridge.subscribe(EventType, slot)``, the same API as the runner's). A new live view is then
one class that subscribes. :class:`SessionThread` runs ``runner.run()`` in a plain Python
thread and reports how it ended through the same bridge.
"""
from __future__ import annotations

import threading
import traceback
from typing import Callable

from PySide6.QtCore import QObject, Qt, Signal

from core.errors import ConsoleError
from sessions.events import SessionEvent


class RunnerBridge(QObject):
    """Every event of ``runner`` (any object with ``subscribe``, e.g. a SessionRunner) as the
    ``news`` signal, delivered in the GUI thread to the slots given to :meth:`subscribe`; plus
    the end of ``run`` (``finished``, ``failed``)."""

    news = Signal(object)      # a sessions.events.SessionEvent
    finished = Signal(str)     # "completed" or "aborted"
    failed = Signal(str)       # an error that ended the session, as one line

    def __init__(self, runner=None, parent=None):
        super().__init__(parent)
        self._slots: list[tuple[type, Callable]] = []
        self.news.connect(self._deliver, Qt.QueuedConnection)
        if runner is not None:
            runner.subscribe(SessionEvent, self.news.emit)  # runs in the runner thread: only emits

    def subscribe(self, kind: type[SessionEvent], slot: Callable) -> None:
        """Call ``slot(event)`` in the GUI thread for every event that is a ``kind``."""
        self._slots.append((kind, slot))

    def _deliver(self, event: SessionEvent) -> None:
        for kind, slot in list(self._slots):
            if isinstance(event, kind):
                try:
                    slot(event)
                except Exception:  # noqa: BLE001 - one broken view must not starve the others
                    traceback.print_exc()


class SessionThread:
    """Runs ``runner.run()`` off the GUI thread; the end arrives as ``bridge.finished`` or,
    for an error that stopped the session, ``bridge.failed`` (the runner has closed the file
    by then, keeping everything recorded). ``before`` is called first in the same thread:
    stopping the wizard's glove monitor may wait for a glove read, which the GUI must not."""

    def __init__(self, runner, bridge: RunnerBridge, before=None):
        self.runner = runner
        self.bridge = bridge
        self.before = before
        self._thread = threading.Thread(target=self._run, name="session-runner", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def is_alive(self) -> bool:
        return self._thread.is_alive()

    def join(self, timeout: float | None = None) -> bool:
        """Wait for the session to end; True when it has."""
        self._thread.join(timeout)
        return not self._thread.is_alive()

    def _run(self) -> None:
        try:
            if self.before is not None:
                self.before()
            status = self.runner.run()
        except ConsoleError as exc:
            self.bridge.failed.emit(str(exc))
        except Exception as exc:  # noqa: BLE001 - a bug must reach the experimenter, not vanish
            traceback.print_exc()
            self.bridge.failed.emit(f"unexpected error {type(exc).__name__}: {exc} "
                                    "(a bug; the traceback is on the terminal)")
        else:
            self.bridge.finished.emit(status)
