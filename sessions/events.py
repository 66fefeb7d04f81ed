"""What a running session announces, as typed events, and the bus that delivers them.

The runner publishes one frozen dataclass per happening (a subclass of :class:`SessionEvent`);
anyone interested subscribes to a type with ``runner.subscribe(EventType, callback)`` and gets
that type's events (and its subclasses'; ``SessionEvent`` gets all). Callbacks run in the
runner's thread, in the order they subscribed; the GUI moves them to its own thread
(:mod:`console.gui.bridge`). A callback that raises does not stop the session: the bus reports
it once per event through ``on_error`` and goes on.
"""
from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Callable, TypeVar

import numpy as np

from core.calibration import Mapping
from core.curriculum import Decision, TrialSummary


@dataclass(frozen=True)
class SessionEvent:
    """Base class of the runner's events."""


@dataclass(frozen=True)
class PhaseChanged(SessionEvent):
    """The protocol entered ``phase``: "calibration", "familiarization", "training", "break",
    "idle" or, once the file is closed, "done"."""

    phase: str


@dataclass(frozen=True)
class TrialFinished(SessionEvent):
    """A completed training trial (interrupted ones are repeated and not announced): its
    summary, its score and, for the simulated participant, the true W_hat (2 x 4) and FME
    right after it (None with a real glove)."""

    summary: TrialSummary
    score: int
    true_w_hat: np.ndarray | None = None
    true_fme: float | None = None


@dataclass(frozen=True)
class EstimateReady(SessionEvent):
    """The estimator's /estimates row of ``trial`` (written to the file just before)."""

    trial: int
    row: dict


@dataclass(frozen=True)
class DecisionMade(SessionEvent):
    """The decision trial ``trial`` was played with; planning_ms: the plugin's time (NaN for a
    fallback), waited_ms: how long the game waited for it."""

    trial: int
    decision: Decision
    planning_ms: float
    waited_ms: float


@dataclass(frozen=True)
class LogEntry(SessionEvent):
    """A line of the session's event log (/events): session time t (s), kind, message."""

    t: float
    kind: str
    message: str


@dataclass(frozen=True)
class Calibrated(SessionEvent):
    """The session's joint-to-cursor mapping is known (calibrated, or given)."""

    mapping: Mapping


@dataclass(frozen=True)
class GloveState(SessionEvent):
    """The glove was lost (``connected`` False) or is back; ``detail`` says what happened."""

    connected: bool
    detail: str


E = TypeVar("E", bound=SessionEvent)


class EventBus:
    """Subscriptions by event type; ``publish`` calls every matching callback in turn."""

    def __init__(self, on_error: Callable[[str], None]):
        self._on_error = on_error
        self._subs: tuple[tuple[type, Callable], ...] = ()
        self._lock = threading.Lock()

    def subscribe(self, kind: type[E], callback: Callable[[E], None]) -> Callable[[], None]:
        """Call ``callback(event)`` for every event that is a ``kind``; returns a function that
        ends the subscription. May be called from any thread, also while a session runs."""
        if not (isinstance(kind, type) and issubclass(kind, SessionEvent)):
            raise TypeError(f"subscribe takes a SessionEvent type, got {kind!r}")
        entry = (kind, callback)
        with self._lock:
            self._subs = (*self._subs, entry)

        def unsubscribe() -> None:
            with self._lock:
                self._subs = tuple(s for s in self._subs if s is not entry)
        return unsubscribe

    def publish(self, event: SessionEvent) -> None:
        for kind, callback in self._subs:
            if isinstance(event, kind):
                try:
                    callback(event)
                except Exception as exc:  # noqa: BLE001 - a broken subscriber must not stop a session
                    self._on_error(f"subscriber failed on {type(event).__name__}: {type(exc).__name__}: {exc}")
