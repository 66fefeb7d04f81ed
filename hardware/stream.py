"""Shared plumbing of glove sources: the frame hand-over between a reader thread and ``read``,
and the rate and gap bookkeeping behind :class:`hardware.source.GloveStatus`.

Both exist once so that the DK1 driver, the libsgconnect backend and the replay source report
the same figures in the same way.
"""
from __future__ import annotations

import collections
import threading
from dataclasses import dataclass

from hardware.source import GloveDisconnected, GloveFrame

#: An interval between frames longer than this (seconds) counts as a gap: 5 periods at 100 Hz.
DEFAULT_GAP_S = 0.05


@dataclass(frozen=True)
class StreamFigures:
    """Rate and gap figures of a frame stream (see :class:`StreamMonitor`)."""

    frames: int
    packets_per_s: float
    gaps: int
    longest_gap_s: float


class StreamMonitor:
    """Counts frames, the rate over the last ``window_s`` seconds and gaps longer than ``gap_s``.

    ``frame(t)`` is called once per delivered frame with its time stamp (seconds, source
    clock); ``figures(now)`` reports at time ``now`` on the same clock. Thread-safe: the reader
    thread reports, the GUI thread asks.
    """

    def __init__(self, gap_s: float = DEFAULT_GAP_S, window_s: float = 1.0):
        self.gap_s = float(gap_s)
        self.window_s = float(window_s)
        self._lock = threading.Lock()
        self._recent: collections.deque[float] = collections.deque()
        self._frames = 0
        self._first_t: float | None = None
        self._last_t: float | None = None
        self._gaps = 0
        self._longest_gap = 0.0

    def frame(self, t: float) -> None:
        """Record one frame stamped ``t`` seconds."""
        with self._lock:
            if self._last_t is None:
                self._first_t = t
            else:
                interval = t - self._last_t
                if interval > self.gap_s:
                    self._gaps += 1
                    self._longest_gap = max(self._longest_gap, interval)
            self._last_t = t
            self._frames += 1
            self._recent.append(t)
            while self._recent[0] < t - self.window_s:
                self._recent.popleft()

    def figures(self, now: float | None = None) -> StreamFigures:
        """Figures at ``now`` (default: the latest frame's stamp).

        The rate counts frames stamped within the last ``window_s`` before ``now``; while the
        stream is younger than the window it is (frames - 1) / age instead.
        """
        with self._lock:
            if self._last_t is None:
                return StreamFigures(0, 0.0, 0, 0.0)
            now = self._last_t if now is None else now
            age = now - self._first_t
            if age >= self.window_s:
                rate = sum(1 for s in self._recent if s > now - self.window_s) / self.window_s
            else:
                rate = (self._frames - 1) / age if age > 0 else 0.0
            return StreamFigures(self._frames, rate, self._gaps, self._longest_gap)


class FrameBuffer:
    """The queue between a source's reader thread and the consumer's ``read(timeout)``.

    Frames come out in the order they went in. When the reader thread calls ``fail`` the
    consumer still gets every frame buffered so far, and only then the
    :class:`GloveDisconnected` (so no frame that arrived while connected is lost). At most
    ``capacity`` frames are kept; beyond that the oldest is dropped and counted, because a
    consumer that stalls for minutes must not exhaust memory.
    """

    def __init__(self, capacity: int = 60_000):
        self.capacity = int(capacity)
        self._frames: collections.deque[GloveFrame] = collections.deque()
        self._cond = threading.Condition()
        self._failure: GloveDisconnected | None = None
        self.dropped = 0

    def put(self, frame: GloveFrame) -> None:
        """Append a frame (reader thread)."""
        with self._cond:
            if len(self._frames) >= self.capacity:
                self._frames.popleft()
                self.dropped += 1
            self._frames.append(frame)
            self._cond.notify()

    def fail(self, error: GloveDisconnected) -> None:
        """Mark the stream as lost: ``get`` raises ``error`` once the buffer is empty."""
        with self._cond:
            if self._failure is None:
                self._failure = error
            self._cond.notify_all()

    def clear_failure(self) -> None:
        """Accept frames as a live stream again (after a successful reconnect)."""
        with self._cond:
            self._failure = None

    def get(self, timeout: float) -> GloveFrame | None:
        """The next frame, waiting at most ``timeout`` seconds; None if none came.

        Raises the stored :class:`GloveDisconnected` when the stream failed and every frame
        that arrived before the failure has been handed out.
        """
        with self._cond:
            if not self._frames and self._failure is None:
                self._cond.wait_for(lambda: self._frames or self._failure is not None,
                                    timeout=max(0.0, timeout))
            if self._frames:
                return self._frames.popleft()
            if self._failure is not None:
                raise self._failure
            return None
