"""A glove source that reads joint angles from a Lab Streaming Layer stream (extra ``lsl``).

A lab can drive the game from another glove or a motion-capture hand model that publishes its
joint angles on LSL. The stream must fit the game: ``N_JOINTS`` (20) numeric channels of joint
angles in radians, in the DK1's order (5 fingers x 4 linkage angles, proximal to distal), at a
nominal rate of 100 Hz (the learner model and the capture rule count samples at 100 Hz; within
:data:`RATE_TOLERANCE`). A stream that does not fit is refused when the source starts, with a
message that says what to change.

Frame time stamps are the samples' LSL stamps mapped to this machine's LSL clock (the
inlet's ``time_correction``), which on Linux is ``time.monotonic()``. No sample for
``watchdog_s`` seconds, or the stream lost, is a :class:`GloveDisconnected`; ``reconnect``
looks for the stream again. Discovery follows ``[lsl] scope`` (machine by default,
:mod:`hardware.lsl_config`).
"""
from __future__ import annotations

import time

import numpy as np

from hardware.errors import GloveError
from hardware.lsl_config import load_pylsl
from hardware.source import N_JOINTS, GloveDisconnected, GloveFrame, GloveSource, GloveStatus
from hardware.stream import DEFAULT_GAP_S, StreamMonitor

GAME_RATE_HZ = 100.0  #: the rate the game and the learner model assume
RATE_TOLERANCE = 0.05  #: a nominal rate within 5 % of 100 Hz is accepted
CORRECTION_EVERY_S = 5.0  #: how often the clock offset to the stream's source is refreshed


class LslStreamError(GloveError):
    """An LSL stream cannot drive the game (not found, wrong channel count, format or rate)."""


def check_stream(name: str, channels: int, rate: float, numeric: bool = True) -> None:
    """Raise :class:`LslStreamError` when a stream of ``channels`` at nominal ``rate`` Hz cannot
    be the glove. Shared by the LSL source and the replay of an .xdf recording."""
    if channels != N_JOINTS:
        raise LslStreamError(
            f"the stream {name!r} has {channels} channels; the glove needs {N_JOINTS} joint angles "
            "(rad, 5 fingers x 4 linkages, proximal to distal): publish exactly those")
    if not numeric:
        raise LslStreamError(f"the stream {name!r} carries strings; the glove needs numbers (rad)")
    if not rate > 0:
        raise LslStreamError(f"the stream {name!r} has an irregular rate; the glove needs a "
                             f"regular {GAME_RATE_HZ:g} Hz stream")
    if abs(rate - GAME_RATE_HZ) > RATE_TOLERANCE * GAME_RATE_HZ:
        raise LslStreamError(
            f"the stream {name!r} runs at {rate:g} Hz; the game counts samples at {GAME_RATE_HZ:g} Hz "
            f"(within {RATE_TOLERANCE:.0%}): resample it to {GAME_RATE_HZ:g} Hz before publishing")


class LslGloveSource(GloveSource):
    """Joint angles from the LSL stream named ``stream`` (``[glove.lsl] stream``).

    ``resolve_timeout_s``: how long ``start``/``reconnect`` look for it; ``watchdog_s``: no
    sample for this long means the glove is lost; ``scope``: LSL discovery scope.
    """

    name = "lsl"
    label = "Lab Streaming Layer stream of joint angles"
    session_arguments = ("scope",)
    settings_help = {"stream": "name of the LSL stream of joint angles (rad)"}

    @classmethod
    def from_session(cls, table, section, config, resources):
        return cls.from_config(table, section, scope=config["lsl.scope"])

    def __init__(self, stream: str, *, resolve_timeout_s: float = 5.0, watchdog_s: float = 2.0,
                 scope: str = "machine", gap_s: float = DEFAULT_GAP_S):
        self.stream = str(stream)
        self.resolve_timeout_s = float(resolve_timeout_s)
        self.watchdog_s = float(watchdog_s)
        self.scope = scope
        self._gap_s = gap_s
        self._inlet = None
        self._info = None
        self._lost = 0

    def _open(self):
        lsl = load_pylsl(self.scope)
        found = lsl.resolve_byprop("name", self.stream, minimum=1, timeout=self.resolve_timeout_s)
        if not found:
            raise LslStreamError(f"no LSL stream named {self.stream!r} found within "
                                 f"{self.resolve_timeout_s:g} s (scope {self.scope}); start its "
                                 "publisher or check [glove.lsl] stream")
        info = found[0]
        check_stream(self.stream, info.channel_count(), info.nominal_srate(),
                     info.channel_format() != lsl.cf_string)
        self._lsl = lsl
        self._inlet = lsl.StreamInlet(info, max_buflen=30, recover=False)
        self._inlet.open_stream(timeout=self.resolve_timeout_s)
        self._info = info
        self._correction = self._inlet.time_correction(timeout=self.resolve_timeout_s)
        self._corrected_at = time.monotonic()
        self._last_sample = time.monotonic()
        self._monitor = StreamMonitor(self._gap_s)

    def start(self) -> None:
        """Find the stream, check it fits, and open an inlet."""
        if self._inlet is None:
            self._open()

    def stop(self) -> None:
        if self._inlet is not None:
            self._inlet.close_stream()
            self._inlet = None

    def read(self, timeout: float) -> GloveFrame | None:
        if self._inlet is None:
            raise GloveDisconnected(f"the LSL stream {self.stream!r} is not open")
        try:
            sample, stamp = self._inlet.pull_sample(timeout=timeout)
        except self._lsl.util.LostError:
            self._lost += 1
            self._inlet = None
            raise GloveDisconnected(f"the LSL stream {self.stream!r} was lost") from None
        now = time.monotonic()
        if sample is None:
            if now - self._last_sample > self.watchdog_s:
                self._lost += 1
                self.stop()
                raise GloveDisconnected(f"no sample from the LSL stream {self.stream!r} for "
                                        f"{self.watchdog_s:g} s")
            return None
        if now - self._corrected_at > CORRECTION_EVERY_S:
            self._correction = self._inlet.time_correction()
            self._corrected_at = now
        self._last_sample = now
        t = float(stamp + self._correction)
        self._monitor.frame(t)
        return GloveFrame(t, np.asarray(sample, dtype=float))

    def reconnect(self) -> None:
        """Look for the stream again; GloveDisconnected while it is not back."""
        try:
            self._open()
        except LslStreamError as exc:
            raise GloveDisconnected(str(exc)) from None

    def status(self) -> GloveStatus:
        if self._inlet is None:
            return GloveStatus(connected=False, disconnects=self._lost, detail=f"LSL {self.stream}")
        fig = self._monitor.figures(self._lsl.local_clock())
        return GloveStatus(connected=True, frames=fig.frames, packets_per_s=fig.packets_per_s,
                           gaps=fig.gaps, longest_gap_s=fig.longest_gap_s, disconnects=self._lost,
                           detail=f"LSL {self.stream} from {self._info.hostname()}")

    def describe(self) -> str:
        return f"LSL stream {self.stream}"
