"""Turn the body of a DK1 sensor packet into 20 joint angles (rad) and an IMU quaternion.

The parser is the one replaceable part of the glove layer: the DK1's exact number encoding is
not public (SenseGlove shares it under NDA). Anything that implements :class:`FrameParser`
can be handed to :class:`hardware.dk1.driver.DK1Source` (``parser=...``).

!!! UNVERIFIED !!!  The shipped :class:`TextFrameParser` implements the *documented layout*
only: sections separated by ``:``, fingers by ``|``, values by ``;``, the values written as
decimal text in radians::

    [a0;a1;a2;a3|b0;b1;b2;b3|c0;...|d0;...|e0;e1;e2;e3:qw;qx;qy;qz]

(5 fingers, thumb first, 4 linkage angles each, proximal to distal; then the IMU quaternion).
Whether a real DK1 writes decimal radians, degrees, raw encoder counts or binary is NOT known.
It has never been run against a real glove. Before a study, record the raw bytes of a real
glove (``DK1Source(record_path=...)``), replay them with ``ReplaySource`` and compare with the
vendor software; docs/glove.md describes the procedure. Until then every session made with it
says so in its ``glove`` attribute (``describe()`` includes "UNVERIFIED").
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from hardware.errors import ParseError
from hardware.source import N_JOINTS

N_FINGERS = 5
N_LINKS = 4  #: linkage angles per finger, proximal to distal
MAX_ABS_ANGLE = 2 * math.pi  #: rad; anything larger is not a linkage angle but corruption

_NUMBER = re.compile(rb"-?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


@dataclass(frozen=True)
class Packet:
    """A parsed sensor packet: ``q`` (20,) joint angles in rad, ``imu`` (4,) quaternion
    (w, x, y, z) or None when the packet carries no IMU section."""

    q: np.ndarray
    imu: np.ndarray | None


@runtime_checkable
class FrameParser(Protocol):
    """What the DK1 driver needs from a parser.

    ``parse(body)`` gets the bytes between ``[`` and ``]`` and returns a :class:`Packet`, or
    raises :class:`hardware.errors.ParseError` (and nothing else) for a body it cannot read.
    ``name`` goes into the session file; ``verified`` says whether the parser has been checked
    against a recording of a real glove.
    """

    name: str
    verified: bool

    def parse(self, body: bytes) -> Packet:  # pragma: no cover - protocol
        ...


def _number(token: bytes, where: str) -> float:
    if not _NUMBER.fullmatch(token):
        raise ParseError(f"DK1 packet: {where} is {token[:20]!r}, not a number")
    return float(token)


class TextFrameParser:
    """UNVERIFIED parser of the documented text layout (see the module docstring).

    Strict on purpose, so that corrupted packets are rejected rather than misread: exactly 5
    fingers of 4 values, an optional IMU section of 4 values, plain decimal numbers (no
    spaces, no ``inf``/``nan``), every angle within +-2 pi rad.
    """

    name = "dk1-text-v0 (UNVERIFIED)"
    verified = False

    def parse(self, body: bytes) -> Packet:
        """Parse one packet body; raise :class:`ParseError` for anything off-layout."""
        sections = body.split(b":")
        if len(sections) > 2:
            raise ParseError(f"DK1 packet: {len(sections)} ':'-sections, expected 1 or 2")
        fingers = sections[0].split(b"|")
        if len(fingers) != N_FINGERS:
            raise ParseError(f"DK1 packet: {len(fingers)} fingers, expected {N_FINGERS}")
        q = np.empty(N_JOINTS)
        for f, finger in enumerate(fingers):
            values = finger.split(b";")
            if len(values) != N_LINKS:
                raise ParseError(f"DK1 packet: finger {f} has {len(values)} values, "
                                 f"expected {N_LINKS}")
            for j, token in enumerate(values):
                q[f * N_LINKS + j] = _number(token, f"finger {f} value {j}")
        if not np.all(np.abs(q) <= MAX_ABS_ANGLE):
            raise ParseError(f"DK1 packet: an angle exceeds {MAX_ABS_ANGLE:.2f} rad")
        imu = None
        if len(sections) == 2:
            values = sections[1].split(b";")
            if len(values) != 4:
                raise ParseError(f"DK1 packet: IMU has {len(values)} values, expected 4")
            imu = np.array([_number(v, f"IMU value {k}") for k, v in enumerate(values)])
            if not np.all(np.isfinite(imu)):
                raise ParseError("DK1 packet: IMU value is not finite")
        return Packet(q, imu)

    @staticmethod
    def encode(q: np.ndarray, imu: np.ndarray | None = None) -> bytes:
        """The packet body this parser reads back as ``q`` (to 1e-6 rad) and ``imu``.

        Used by the fake DK1 and the tests; it is the inverse of :meth:`parse`, not a
        statement about what a real glove sends.
        """
        q = np.asarray(q, dtype=float).reshape(N_FINGERS, N_LINKS)
        body = "|".join(";".join(f"{v:.6f}" for v in finger) for finger in q)
        if imu is not None:
            body += ":" + ";".join(f"{v:.6f}" for v in np.asarray(imu, dtype=float))
        return body.encode("ascii")
