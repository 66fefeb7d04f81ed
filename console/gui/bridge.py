"""Carrying the session runner's news into the GUI thread.

The runner calls its listeners from its own thread, and Qt widgets may only be touched from
the GUI thread. :class:`RunnerBridge` lives in the GUI thread and re-emits every listener
call as a Qt signal; connected with ``Qt.QueuedConnection`` to slots of GUI objects, each one
is delivered by the GUI event loop. :class:`SessionThread` runs ``runner.run()`` in a plain
Python thread and reports how it ended through the same bridge.
"""
from __future__ import annotations

import threading
import traceback
from dataclasses import dataclass

import numpy as np
from PySide6.QtCore import QObject, Signal

from core.curriculum import TrialSummary
from core.errors import ConsoleError


@dataclass(frozen=True)
class TrialNews:
    """A finished training trial for the GUI: the runner's summary and score, plus the
    simulated participant's true skill right after it (None with a real glove)."""

    summary: TrialSummary
    score: int
    true_fme: float | None = None
    true_w_hat: np.ndarray | None = None


class RunnerBridge(QObject):
    """Qt signals for a runner's listener calls (payloads as documented in
    :class:`sessions.runner.SessionRunner`), plus the end of ``run``.

    ``truth`` is the glove source's ``truth()`` when it has one (the simulated participant);
    it is called in the runner thread right after each trial, where the participant's state
    belongs to that trial, and travels with the trial's news.
    """

    phase = Signal(str)
    trial = Signal(object)        # TrialNews
    estimate = Signal(object)     # (k, row dict)
    event = Signal(object)        # (t, kind, message)
    calibration = Signal(object)  # core.calibration.Mapping
    decision = Signal(object)     # (k, Decision, planning_ms, waited_ms)
    finished = Signal(str)        # "completed" or "aborted"
    failed = Signal(str)          # an error that ended the session, as one line

    def __init__(self, truth=None, parent=None):
        super().__init__(parent)
        self._truth = truth

    def listener(self, kind: str, payload) -> None:
        """The runner's listener; runs in the runner thread and only emits."""
        if kind == "trial":
            summary, score = payload
            fme = w_hat = None
            if self._truth is not None:
                w_hat, fme = self._truth()
            self.trial.emit(TrialNews(summary, int(score), fme, w_hat))
        elif kind in ("phase", "estimate", "event", "calibration", "decision"):
            getattr(self, kind).emit(payload)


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
