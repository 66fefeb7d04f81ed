"""Glove-layer exceptions: every one a :class:`core.errors.ConsoleError` whose message says
what the experimenter should do.

:class:`hardware.source.GloveDisconnected` (the glove went away during a session) derives
from :class:`GloveError` as well; it lives in :mod:`hardware.source` with the interface.
"""
from __future__ import annotations

from core.errors import ConsoleError


class GloveError(ConsoleError):
    """Base of the glove layer's errors."""


class GloveNotFound(GloveError):
    """No port looks like a DK1, or none answered the ``{I}`` probe in time."""


class GloveOpenError(GloveError):
    """A serial port exists but cannot be opened (permissions, busy, vanished)."""


class ParseError(GloveError):
    """A sensor packet could not be turned into 20 joint angles.

    Raised by frame parsers for one packet; the DK1 source counts it and carries on.
    """


class ReplayError(GloveError):
    """A recording cannot be replayed: missing, of an unknown kind, or damaged."""


class SGConnectUnavailable(GloveError):
    """The vendor library libsgconnect is not installed or does not offer what we call."""


class MatDataError(ConsoleError):
    """A ``.mat`` file is not the public Kamboj et al. participant data, or is damaged."""
