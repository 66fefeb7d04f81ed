"""Reading the glove while the calibration wizard is open (no Qt: a plain worker thread).

The wizard shows the live joint angles and records one posture at a time, so it needs glove
frames before the session runner runs. :class:`GloveMonitor` owns the source during that time:
its thread starts the source, reads frames, keeps the latest ones for the live display and,
on request, records a posture (``settle_s`` not recorded while the hand forms it, then
``hold_s`` recorded, timed on the frames' own clock like the runner's calibration). The GUI
thread only posts commands and reads :meth:`GloveMonitor.state`; it never waits for the glove.

A virtual-clock source (the simulated participant without ``realtime``) yields frames as fast
as they are read: the monitor paces it at 100 Hz for the live view and records postures
without pacing, so a simulated calibration takes no wall time.
"""
from __future__ import annotations

import queue
import threading
import time
from collections import deque
from dataclasses import dataclass

import numpy as np

from hardware.source import GloveDisconnected, GloveSource, Task

LIVE_WINDOW = 50  #: frames (0.5 s at 100 Hz) over which "holding still" is judged
VIRTUAL_PERIOD_S = 0.01  #: pacing of a virtual-clock source for the live view
RECONNECT_PAUSE_S = 0.5


@dataclass(frozen=True)
class MonitorState:
    """What the wizard shows. ``q``: latest joint angles (rad) or None before the first frame;
    ``hold_rms``: RMS deviation (rad) of the last ``LIVE_WINDOW`` frames from their median,
    the same measure calibration uses to reject a posture that was not held;
    ``recording``: posture being recorded, ``stage`` "settle" or "hold", ``remaining_s`` of
    that stage and ``progress`` 0..1 of the whole recording; ``error``: the last glove problem
    as a message for the experimenter (cleared by the next good recording)."""

    q: np.ndarray | None
    hold_rms: float | None
    recording: str | None
    stage: str | None
    remaining_s: float
    progress: float
    error: str | None


class GloveMonitor:
    """The calibration-time glove reader; ``start`` once, ``stop`` before the runner starts."""

    def __init__(self, source: GloveSource, settle_s: float, hold_s: float, read_timeout_s: float):
        self.source = source
        self.settle_s = float(settle_s)
        self.hold_s = float(hold_s)
        self.read_timeout_s = float(read_timeout_s)
        self._commands: queue.Queue = queue.Queue()
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._recent: deque = deque(maxlen=LIVE_WINDOW)
        self._finished: dict[str, np.ndarray] = {}
        self._rec_name = None
        self._rec_t0 = None
        self._rec_samples: list = []
        self._stage = None
        self._remaining = 0.0
        self._progress = 0.0
        self._error = None
        self._thread = threading.Thread(target=self._loop, name="glove-monitor", daemon=True)

    # -- from the GUI thread ------------------------------------------------------------------
    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout: float = 5.0) -> None:
        """End the thread (the source is stopped in it); safe to call twice."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout)

    @property
    def running(self) -> bool:
        """False once the thread has ended (stopped, or the glove could not be started)."""
        return self._thread.is_alive()

    def show(self, posture: str) -> None:
        """The participant is asked to form ``posture`` (only a simulation acts on it)."""
        self._commands.put(("show", posture))

    def record(self, posture: str) -> None:
        """Record ``posture`` now; the samples arrive in :meth:`take_recorded`."""
        self._commands.put(("record", posture))

    def take_recorded(self) -> dict[str, np.ndarray]:
        """Recordings finished since the last call: posture -> samples (T, n)."""
        with self._lock:
            done, self._finished = self._finished, {}
        return done

    def state(self) -> MonitorState:
        with self._lock:
            recent = np.array(self._recent) if self._recent else None
            rms = None
            if recent is not None and len(recent) >= 2:
                rms = float(np.sqrt(np.mean((recent - np.median(recent, axis=0)) ** 2)))
            return MonitorState(q=None if recent is None else recent[-1], hold_rms=rms,
                                recording=self._rec_name, stage=self._stage,
                                remaining_s=self._remaining, progress=self._progress,
                                error=self._error)

    # -- the monitor thread ---------------------------------------------------------------------
    def _loop(self) -> None:
        try:
            self.source.start()
        except Exception as exc:  # noqa: BLE001 - shown to the experimenter, thread ends
            self._set_error(f"the glove could not be started: {exc}")
            return
        try:
            while not self._stop.is_set():
                self._handle_commands()
                if self.source.virtual_clock and self._rec_name is None:
                    time.sleep(VIRTUAL_PERIOD_S)
                try:
                    frame = self.source.read(self.read_timeout_s)
                except GloveDisconnected as exc:
                    self._lost(exc)
                    continue
                if frame is not None:
                    self._take(frame)
        finally:
            self.source.stop()

    def _set_error(self, message):
        with self._lock:
            self._error = message

    def _handle_commands(self):
        while True:
            try:
                what, name = self._commands.get_nowait()
            except queue.Empty:
                return
            self.source.set_task(Task("calibration", posture=name))
            if what == "record":
                with self._lock:
                    self._rec_name, self._rec_t0, self._rec_samples = name, None, []
                    self._stage, self._progress = "settle", 0.0
                    self._remaining = self.settle_s

    def _take(self, frame):
        with self._lock:
            self._recent.append(frame.q)
            if self._rec_name is None:
                return
            if self._rec_t0 is None:
                self._rec_t0 = frame.t
            elapsed = frame.t - self._rec_t0
            total = self.settle_s + self.hold_s
            if elapsed >= total - 1e-9:
                self._finished[self._rec_name] = np.array(self._rec_samples)
                self._rec_name = self._stage = None
                self._progress, self._remaining, self._error = 1.0, 0.0, None
                return
            if elapsed >= self.settle_s - 1e-9:
                self._rec_samples.append(frame.q)
                self._stage, self._remaining = "hold", total - elapsed
            else:
                self._remaining = self.settle_s - elapsed
            self._progress = elapsed / total

    def _lost(self, exc):
        """Glove gone: drop a recording in progress, say so, retry until it is back."""
        with self._lock:
            lost = self._rec_name
            self._rec_name = self._stage = None
            self._recent.clear()
            self._error = (f"glove disconnected ({exc})" +
                           (f"; the recording of {lost} was dropped, record it again" if lost else ""))
        while not self._stop.is_set():
            try:
                self.source.reconnect()
                self._set_error("glove reconnected" + (f"; record {lost} again" if lost else ""))
                return
            except GloveDisconnected:
                time.sleep(RECONNECT_PAUSE_S)
