"""The interface every glove source implements, and the frame it yields."""
from __future__ import annotations

import inspect
import typing
from dataclasses import dataclass, field, replace

import numpy as np

from core.settings import REQUIRED, Setting, from_hint, validate_table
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


@dataclass(frozen=True)
class GloveSetting:
    """One setting of a glove source's configuration table (``[glove.<name>]``): its name,
    type (a constructor annotation: str, Path, bool, int, float, tuple[float, ...], unions),
    default (:data:`core.settings.REQUIRED` when it has none) and a line of help. Checked by
    the one settings schema (:meth:`as_setting`, :mod:`core.settings`)."""

    name: str
    type: object
    default: object
    help: str = ""

    @property
    def required(self) -> bool:
        return self.default is REQUIRED

    def as_setting(self) -> Setting:
        """This declaration as a :class:`core.settings.Setting`; an annotation a config file
        cannot give (an object such as a frame parser) is refused with its type named."""
        setting = from_hint(self.type, self.default) if self.type is not object else Setting("any", self.default)
        if setting is None:
            name = " or ".join(getattr(h, "__name__", str(h)) for h in
                               (typing.get_args(self.type) or (self.type,)) if h is not type(None))
            setting = Setting("any", self.default, rule=lambda v, name=name: (
                f"must be a {name} object, which a config file cannot give"))
        return replace(setting, help=self.help)

    def describe_type(self) -> str:
        return self.as_setting().describe()


class GloveDisconnected(GloveError):
    """The source lost its glove (unplugged, no packets for the watchdog period). ``final``:
    the source cannot come back (a replay played to its end), so the session ends."""

    final = False


class GloveSource:
    """Base class of glove sources.

    ``read(timeout)`` returns the next frame, or None when none arrived within ``timeout``
    seconds; it raises :class:`GloveDisconnected` when the glove is gone (the runner pauses
    the session and may call ``reconnect``). ``virtual_clock`` is True for sources that
    produce frames as fast as they are read (deterministic simulation). ``has_truth`` is True
    for sources that know the participant's hidden state (the simulated participant): then
    :meth:`truth` gives it.
    """

    name = "glove"
    label = "glove"  #: what the setup shows for this source
    virtual_clock = False
    has_truth = False
    n_joints = N_JOINTS
    rate_hz = 100.0  #: nominal frame rate (Hz); a file's size is estimated from it
    #: help for the constructor's keyword settings, by name (the settings table's documentation)
    settings_help: dict[str, str] = {}
    #: constructor arguments a session supplies itself (not settable in the table)
    session_arguments: tuple[str, ...] = ()
    #: the setting that names the device (listed by :meth:`list_devices` in the GUI), if any,
    #: and what the GUI offers for leaving it out (when it has a default)
    device_setting: str | None = None
    no_device_text = "automatic"
    #: settings that name a file (the GUI offers a file dialog), and that dialog's filter
    file_settings: tuple[str, ...] = ()
    file_filter = "All files (*)"

    @classmethod
    def settings(cls) -> tuple[GloveSetting, ...]:
        """The source's configuration table, declared by its constructor (names, types,
        defaults) and :attr:`settings_help`; arguments a session supplies are left out."""
        hints = typing.get_type_hints(cls.__init__)
        out = []
        for key, param in inspect.signature(cls).parameters.items():
            if key in cls.session_arguments or param.kind in (param.VAR_POSITIONAL, param.VAR_KEYWORD):
                continue
            default = REQUIRED if param.default is param.empty else param.default
            out.append(GloveSetting(key, hints.get(key, object), default, cls.settings_help.get(key, "")))
        return tuple(out)

    @classmethod
    def list_devices(cls) -> list[str]:
        """Devices this source could open now (serial ports, streams, ...); none by default."""
        return []

    @classmethod
    def from_session(cls, table: dict, section: str, config, resources):
        """The source of a session configured with ``glove.source`` = this one: ``table`` is
        its ``[glove.<name>]`` table, ``config`` the SessionConfig, ``resources`` gives
        ``preset(name)`` and ``postures()``. By default: :meth:`from_config` of the table."""
        return cls.from_config(table, section)

    @classmethod
    def from_config(cls, table: dict, section: str, **fixed):
        """Construct from a configuration table (e.g. ``[glove.dk1]``) plus ``fixed`` keyword
        arguments, checked against :meth:`settings` with :func:`core.settings.validate_table`:
        an unknown, missing or ill-typed key is a SettingError naming ``section.key``."""
        schema = {s.name: s.as_setting() for s in cls.settings() if s.name not in fixed}
        values = validate_table(table, schema, section + ".", defaults=False)
        return cls(**values, **fixed)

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

    def truth(self) -> tuple[np.ndarray, float]:
        """The participant's true (W_hat (2 x 4), FME) now; only where ``has_truth``."""
        raise NotImplementedError(f"{self.name} does not know the participant's true state")
