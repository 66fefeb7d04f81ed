"""Publishing a running session on the Lab Streaming Layer (pylsl, extra ``lsl``).

Three outlets (docs/lsl.md):

- ``<name>-Glove`` (type ``MoCap``): every glove frame's joint angles, ``n_joints`` channels of
  float64 at the nominal 100 Hz, with a label, the unit ``radians`` and the type
  ``JointAngle`` per channel in the stream's ``desc/channels``;
- ``<name>-Cursor`` (type ``Position``): the cursor (x, y) in game units, from each frame once
  the mapping is known (calibration done);
- ``<name>-Markers`` (type ``Markers``, irregular rate, one string channel): the game's events
  as JSON, e.g. ``{"event": "trial_start", "target": [0.5, 4.5]}``, ``{"event": "capture",
  "trial": 3, "block": 0, ...}``, ``"timeout"`` (the trial ran out of ``protocol.max_trial_s``),
  and every session event under its kind in the session file (``break``, ``pause``,
  ``resume``, ``disconnect``, ``aborted``, ...), and ``session_end`` when the runner is done.

Time stamps are the glove frames' own, mapped to the LSL clock: ``lsl = t + offset``, the
offset fixed at the first frame. A source that stamps frames with ``time.monotonic()`` (the
DK1, a real-time replay, an LSL glove; recognised by a first stamp within
:data:`MONOTONIC_WITHIN_S` of ``monotonic()``) maps exactly: ``offset = local_clock() -
monotonic()`` (liblsl's clock is the same monotonic clock on Linux, so it is about 0). Any
other clock (the simulated participant counts from 0, the virtual clock runs as fast as the CPU)
is anchored at its first frame or event, whichever comes first: ``offset = local_clock() - t_first``. A trial-start marker carries the
trial's first frame's stamp, a capture or timeout marker its last frame's, an event the stamp
of the frame read last.

Hooked in without touching the runner's internals: :meth:`LslPublisher.wrap` puts a thin glove
source in front of the real one (it sees every frame the runner reads, the task and the
mapping), and :meth:`LslPublisher.subscriptions` are among the runner's subscribers.
"""
from __future__ import annotations

import json
import threading
import time

import numpy as np

from hardware.lsl_config import load_pylsl
from hardware.source import GloveSource
from sessions.events import LogEntry, PhaseChanged, TrialFinished
from sessions.session_file import recorded

FINGERS = ("thumb", "index", "middle", "ring", "pinky")
NOMINAL_RATE_HZ = 100.0  #: the DK1's frame rate, the glove stream's nominal rate
MONOTONIC_WITHIN_S = 5.0  #: a first stamp this close to time.monotonic() is on that clock
MAX_LATENCIES = 1_000_000  #: push latencies kept for the statistics (about 3 h at 100 Hz)


def joint_labels(n: int) -> list[str]:
    """Channel labels: 5 fingers x 4 linkage angles, proximal to distal ("index_2"); other
    counts are numbered ("joint_07")."""
    if n == len(FINGERS) * 4:
        return [f"{f}_{k}" for f in FINGERS for k in range(1, 5)]
    return [f"joint_{k:02d}" for k in range(n)]


def _channels(info, labels, unit, kind):
    chans = info.desc().append_child("channels")
    for label in labels:
        ch = chans.append_child("channel")
        ch.append_child_value("label", label)
        ch.append_child_value("unit", unit)
        ch.append_child_value("type", kind)


class PublishingSource(GloveSource):
    """A glove source in front of ``inner`` that hands every frame it reads to ``publisher``.

    Everything else (start, stop, reconnect, status, the simulated participant's ``truth``)
    goes to ``inner`` unchanged.
    """

    def __init__(self, inner: GloveSource, publisher: "LslPublisher"):
        self.inner = inner
        self.publisher = publisher
        self.name = inner.name

    @property
    def virtual_clock(self):
        return self.inner.virtual_clock

    @property
    def n_joints(self):
        return self.inner.n_joints

    @property
    def has_truth(self):
        return self.inner.has_truth

    def truth(self):
        return self.inner.truth()

    def __getattr__(self, attr):  # truth(), path, ... of the wrapped source
        return getattr(self.inner, attr)

    def start(self):
        self.inner.start()

    def stop(self):
        self.inner.stop()

    def reconnect(self):
        self.inner.reconnect()

    def status(self):
        return self.inner.status()

    def describe(self):
        return self.inner.describe()

    def read(self, timeout):
        frame = self.inner.read(timeout)
        if frame is not None:
            self.publisher.frame(frame.t, frame.q, self.inner.virtual_clock)
        return frame

    def set_task(self, task):
        if task.trial_start and task.target is not None:
            self.publisher.trial_starting(task.target)
        self.inner.set_task(task)

    def set_mapping(self, mapping):
        self.publisher.mapping = mapping
        self.inner.set_mapping(mapping)


class LslPublisher:
    """The three outlets of one session. ``name`` prefixes the stream names; ``source_id``
    identifies this console to recorders (stable across restarts, so LabRecorder reconnects);
    ``scope`` as in :mod:`hardware.lsl_config`. Create it before the session starts. When the
    runner reports the phase "done" it sends a ``session_end`` marker and keeps its outlets
    open, so that recorders receive every sample still in flight (liblsl drops what is unsent
    when an outlet closes); its owner closes it (:meth:`close`: the GUI when it leaves the
    session, the command line at exit)."""

    def __init__(self, n_joints: int, *, name: str = "CurriculumConsole",
                 source_id: str = "curriculum-console", scope: str = "machine",
                 participant: str = ""):
        self.lsl = pylsl = load_pylsl(scope)
        self.scope = scope
        glove = pylsl.StreamInfo(f"{name}-Glove", "MoCap", n_joints, NOMINAL_RATE_HZ,
                                 pylsl.cf_double64, f"{source_id}-glove")
        _channels(glove, joint_labels(n_joints), "radians", "JointAngle")
        cursor = pylsl.StreamInfo(f"{name}-Cursor", "Position", 2, NOMINAL_RATE_HZ,
                                  pylsl.cf_double64, f"{source_id}-cursor")
        _channels(cursor, ["x", "y"], "game units", "Position")
        markers = pylsl.StreamInfo(f"{name}-Markers", "Markers", 1, pylsl.IRREGULAR_RATE,
                                   pylsl.cf_string, f"{source_id}-markers")
        for info in (glove, cursor, markers):
            info.desc().append_child_value("participant", participant)
            info.desc().append_child_value("software", "curriculum-console")
        self.outlets = {"glove": pylsl.StreamOutlet(glove), "cursor": pylsl.StreamOutlet(cursor),
                        "markers": pylsl.StreamOutlet(markers)}
        self.infos = {"glove": glove, "cursor": cursor, "markers": markers}
        self.mapping = None
        self.offset: float | None = None  #: LSL clock minus glove clock (s)
        self.sent = {"glove": 0, "cursor": 0, "markers": 0}
        self.latencies: list[float] = []  #: s from a frame's mapped stamp to the end of its push
        self._lock = threading.Lock()
        self._last_lsl = None
        self._trial_target = None  # target of a trial whose first frame is still to come
        self._trial_first = self._trial_last = None
        self._closed = False
        self._virtual = False  # the wrapped source's virtual_clock (events are stamped like frames)

    # -- the glove side (runner thread, through PublishingSource) ----------------------------
    def wrap(self, source: GloveSource) -> PublishingSource:
        self._virtual = bool(source.virtual_clock)
        return PublishingSource(source, self)

    def _stamp(self, t: float, virtual: bool) -> float:
        if self.offset is None:
            now, mono = self.lsl.local_clock(), time.monotonic()
            on_monotonic = not virtual and abs(t - mono) < MONOTONIC_WITHIN_S
            self.offset = now - mono if on_monotonic else now - t
        return t + self.offset

    def frame(self, t: float, q: np.ndarray, virtual: bool) -> None:
        """Push one glove frame (and its cursor, once the mapping is known)."""
        with self._lock:
            if self._closed:
                return
            stamp = self._stamp(t, virtual)
            self._last_lsl = stamp
            if self._trial_target is not None:
                self._trial_first = stamp
                self._marker({"event": "trial_start", "target": list(self._trial_target)}, stamp)
                self._trial_target = None
            self._trial_last = stamp
            # the values the session file stores (float32 precision, sent as float64)
            self.outlets["glove"].push_sample(recorded(q), stamp)
            self.sent["glove"] += 1
            if self.mapping is not None:
                self.outlets["cursor"].push_sample(recorded(self.mapping.cursor(q)), stamp)
                self.sent["cursor"] += 1
            if len(self.latencies) < MAX_LATENCIES:
                self.latencies.append(self.lsl.local_clock() - stamp)

    def trial_starting(self, target) -> None:
        """A trial begins with the next frame (its marker is stamped with that frame)."""
        with self._lock:
            self._trial_target = (float(target[0]), float(target[1]))

    def _marker(self, payload: dict, stamp: float) -> None:
        self.outlets["markers"].push_sample([json.dumps(payload)], stamp)
        self.sent["markers"] += 1

    # -- the runner's news ----------------------------------------------------------------
    def subscriptions(self) -> tuple:
        """(event type, callback) pairs for the runner: trial ends, the session's log lines
        and its end become markers."""
        return ((TrialFinished, self._trial_finished), (LogEntry, self._logged),
                (PhaseChanged, self._phase))

    def _trial_finished(self, event: TrialFinished) -> None:
        summary = event.summary
        with self._lock:
            if self._closed or self._trial_last is None:
                return
            self._marker({"event": "capture" if summary.captured else "timeout",
                          "trial": summary.index, "block": summary.block,
                          "target_index": summary.target, "duration": summary.duration,
                          "re": summary.re, "sot": summary.sot, "score": int(event.score)},
                         self._trial_last)

    def _logged(self, event: LogEntry) -> None:
        with self._lock:
            if self._closed:
                return
            # an event before the first frame anchors the clock as a frame would, so that
            # every marker and sample is exactly t + offset
            self._marker({"event": event.kind, "message": event.message},
                         self._stamp(event.t, self._virtual))

    def _phase(self, event: PhaseChanged) -> None:
        if event.phase == "done":
            with self._lock:
                if not self._closed and self._last_lsl is not None:
                    self._marker({"event": "session_end"}, self._last_lsl)

    def close(self) -> None:
        """Close the outlets (recorders see the streams end); safe to call twice."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            outlets, self.outlets = self.outlets, {}
        outlets.clear()  # pylsl destroys an outlet with its last reference

    def status_text(self) -> str:
        """One line for a status bar, e.g. "LSL on (machine): 3 streams, 1234 frames"."""
        state = "closed" if self._closed else "on"
        return f"LSL {state} ({self.scope}): 3 streams, {self.sent['glove']} frames"


def from_config(config, n_joints: int) -> LslPublisher:
    """The publisher of a session configured with ``[lsl] enabled = true``."""
    return LslPublisher(n_joints, scope=config["lsl.scope"], participant=config["session.participant"])


def attach(session, publisher: LslPublisher) -> None:
    """Publish ``session`` (a :class:`sessions.simulate.Session`): the runner reads its glove
    through the publisher and tells it its news. Call before the session runs."""
    session.runner.source = publisher.wrap(session.runner.source)
    for kind, callback in publisher.subscriptions():
        session.runner.subscribe(kind, callback)
