"""Haptics of the DK1 (force feedback brakes and buzz motors), as an interface that does
nothing.

The byte encoding of the DK1's haptic commands is not public and has not been verified
against a glove, and sending wrong bytes to brakes on a participant's fingers is not a risk
worth taking. So the only implementation, :class:`InertHaptics`, checks its arguments and
sends nothing; every call returns False ("not sent"). A verified implementation would write
through :class:`hardware.dk1.driver.DK1Source`'s port and set ``verified = True``.
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

from hardware.dk1.parser import N_FINGERS
from hardware.errors import GloveError


class Haptics(Protocol):
    """Per-finger haptic output, thumb first. Levels are fractions 0..1 of the maximum."""

    verified: bool

    def force_feedback(self, levels: Sequence[float]) -> bool:
        """Set the brake level of each finger; True if a command was sent."""
        ...

    def buzz(self, levels: Sequence[float], duration_s: float) -> bool:
        """Vibrate each finger at a level for ``duration_s`` seconds; True if sent."""
        ...


def _check_levels(levels: Sequence[float]) -> None:
    if len(levels) != N_FINGERS or not all(0.0 <= float(v) <= 1.0 for v in levels):
        raise GloveError(f"haptics: give {N_FINGERS} levels between 0 and 1 (thumb first), "
                         f"got {list(levels)}")


class InertHaptics:
    """Haptics that send nothing, because the DK1's haptic encoding is UNVERIFIED."""

    verified = False
    reason = "DK1 haptic command encoding not verified; no haptic command is sent"

    def force_feedback(self, levels: Sequence[float]) -> bool:
        """Check ``levels``; send nothing; return False."""
        _check_levels(levels)
        return False

    def buzz(self, levels: Sequence[float], duration_s: float) -> bool:
        """Check ``levels`` and ``duration_s`` (> 0 s); send nothing; return False."""
        _check_levels(levels)
        if not float(duration_s) > 0:
            raise GloveError(f"haptics: buzz duration must be positive seconds, got {duration_s}")
        return False
