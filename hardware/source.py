"""The interface every glove source implements, and the frame it yields."""
from __future__ import annotations

import inspect
from dataclasses import dataclass, field

import numpy as np

from core.errors import ConfigError
from hardware.errors import GloveError

N_JOINTS = 20  #: the DK1 gives 5 fingers x 4 linkage angles


@dataclass(frozen=True)
class GloveFrame:
    """One glove sample: ``t`` in seconds (source clock, float64), ``q`` joint angles in rad."""

    t: float
    q: np.ndarray


@dataclass(frozen=True)
class Task:
    """What the participant is asked to do now; sent to the source when it changes.

    A real glove ignores it (the person reads the screen); the simulated participant acts on it.
    ``phase`` is "calibration", "familiarization", "training", "break" or "idle";
    ``posture`` names the posture to form (calibration); ``target`` is the target centre in
    game units (training); ``trial_start`` marks the start of a new trial.
    """

    phase: str
    posture: str | None = None
    target: tuple[float, float] | None = None
    trial_start: bool = False
    info: dict = field(default_factory=dict)


@dataclass(frozen=True)
class GloveStatus:
    """A snapshot of a source's health, for the status bar and the session's event log.

    ``frames`` counts frames delivered since ``start``; ``packets_per_s`` is the rate over the
    last second of the source clock; ``gaps`` counts intervals between consecutive frames
    longer than the source's gap threshold (``longest_gap_s`` the longest, seconds).
    ``parse_errors`` are packets the frame parser rejected, ``framing_errors`` frames the byte
    framer discarded (truncated, overlong, mismatched brackets), ``stray_bytes`` bytes seen
    outside any frame, ``dropped`` frames discarded because the reader of the source fell
    behind, ``disconnects`` how often the glove was lost. ``detail`` is free text (port,
    device id, mode). Sources without a byte stream leave the counters they lack at 0.
    """

    connected: bool
    frames: int = 0
    packets_per_s: float = 0.0
    gaps: int = 0
    longest_gap_s: float = 0.0
    parse_errors: int = 0
    framing_errors: int = 0
    stray_bytes: int = 0
    dropped: int = 0
    disconnects: int = 0
    detail: str = ""


class GloveDisconnected(GloveError):
    """The source lost its glove (unplugged, no packets for the watchdog period)."""


class GloveSource:
    """Base class of glove sources.

    ``read(timeout)`` returns the next frame, or None when none arrived within ``timeout``
    seconds; it raises :class:`GloveDisconnected` when the glove is gone (the runner pauses
    the session and may call ``reconnect``). ``virtual_clock`` is True for sources that
    produce frames as fast as they are read (deterministic simulation).
    """

    name = "glove"
    virtual_clock = False
    n_joints = N_JOINTS

    @classmethod
    def from_config(cls, table: dict, section: str, **fixed):
        """Construct from a configuration table (e.g. ``[glove.dk1]``) plus ``fixed`` keyword
        arguments; an unknown or ill-typed key is a ConfigError naming ``section.key``."""
        accepted = inspect.signature(cls).parameters
        for key in table:
            if key not in accepted or key in fixed:
                known = ", ".join(k for k in accepted if k not in fixed)
                raise ConfigError(f"{section}.{key}: unknown setting (known: {known})")
        for key, param in accepted.items():
            if param.default is param.empty and key not in table and key not in fixed:
                raise ConfigError(f"{section}.{key}: missing; this setting is required")
        try:
            return cls(**table, **fixed)
        except TypeError as e:
            raise ConfigError(f"{section}: {e}") from None

    def start(self) -> None:
        """Open the device or begin producing frames."""

    def stop(self) -> None:
        """Release the device; safe to call twice."""

    def read(self, timeout: float) -> GloveFrame | None:  # pragma: no cover - interface
        raise NotImplementedError

    def set_task(self, task: Task) -> None:
        """Tell the source what the participant is asked to do (only simulations act on it)."""

    def set_mapping(self, mapping) -> None:
        """Tell the source the participant's new joint-to-cursor mapping (a
        :class:`core.calibration.Mapping`); only the simulated participant uses it."""

    def reconnect(self) -> None:
        """Try to get the glove back after :class:`GloveDisconnected`; raise it again if not."""
        raise GloveDisconnected(f"{self.name} cannot reconnect")

    def status(self) -> GloveStatus:
        """Health of the source now; sources with a byte stream override it."""
        return GloveStatus(connected=True)

    def describe(self) -> str:
        """A short description for the session file's ``glove`` attribute."""
        return self.name
