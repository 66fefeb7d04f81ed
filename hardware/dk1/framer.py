"""Cut the DK1's serial byte stream into frames: ``[...]`` sensor packets, ``{...}`` replies.

The DK1 wraps sensor packets in square brackets and command replies in braces (public
sources, see docs/glove.md). The framer knows nothing about what is inside; it only

- resynchronises after stray bytes: bytes outside a frame are skipped (and counted, except
  whitespace, which firmware may put between frames);
- treats an opening bracket inside a frame as the start of a new frame, so a frame cut short
  (a byte lost, a packet truncated) costs that frame only;
- caps the frame length (``max_len`` bytes including both brackets), so a lost closing
  bracket cannot make it buffer without bound; the bytes up to the next opening bracket are
  dropped with the overlong frame;
- drops a frame closed by the wrong bracket (``[...}``).

It never raises on any input. Every frame that reaches it intact, meaning its opening
bracket, a body without brackets and its matching closing bracket, at most ``max_len`` bytes
in all, is delivered, whatever garbage surrounds it. The assumption that bodies contain no
bracket bytes holds for the text encoding the shipped parser expects; a binary encoding
would need a length-prefixed framer instead (see docs/glove.md).
"""
from __future__ import annotations

import re
from dataclasses import dataclass

from core.settings import setting_error

SENSOR = "sensor"  #: kind of a ``[...]`` frame
REPLY = "reply"  #: kind of a ``{...}`` frame

_KIND_OF_OPENER = {ord("["): (SENSOR, ord("]")), ord("{"): (REPLY, ord("}"))}
_OPENER = re.compile(rb"[\[{]")
_BRACKET = re.compile(rb"[\[\]{}]")
_WHITESPACE = b" \t\r\n"

DEFAULT_MAX_LEN = 1024  #: bytes; a DK1 text packet of 24 numbers is about 200


@dataclass(frozen=True)
class Frame:
    """One complete frame: ``kind`` is SENSOR or REPLY, ``body`` the bytes between brackets."""

    kind: str
    body: bytes


@dataclass
class FramerCounts:
    """What the framer has seen since it was made (or reset)."""

    frames: int = 0  #: frames delivered
    truncated: int = 0  #: frames cut short by a new opening bracket
    overlong: int = 0  #: frames longer than max_len, dropped
    mismatched: int = 0  #: frames closed by the wrong bracket, dropped
    stray_bytes: int = 0  #: non-whitespace bytes outside any frame, skipped

    @property
    def errors(self) -> int:
        """Frames dropped for any reason."""
        return self.truncated + self.overlong + self.mismatched


class Framer:
    """Incremental framer: ``feed(bytes)`` returns the frames completed by those bytes.

    Keeps a partial frame between calls, so data may arrive in chunks of any size.
    """

    def __init__(self, max_len: int = DEFAULT_MAX_LEN):
        if int(max_len) < 2:
            raise setting_error("glove.dk1.max_frame_len", f"must be at least {DEFAULT_MAX_LEN // 4} "
                                f"bytes (a packet is about 200), got {max_len!r}")
        self.max_len = int(max_len)
        self.counts = FramerCounts()
        self._kind: str | None = None  # kind of the open frame, None between frames
        self._close = 0  # closing byte of the open frame
        self._body = bytearray()
        self._discarding = False  # dropping the tail of an overlong frame

    def reset(self) -> None:
        """Forget a partial frame (after reopening the port); counts are kept."""
        self._kind = None
        self._body.clear()
        self._discarding = False

    def _open(self, opener: int) -> None:
        self._kind, self._close = _KIND_OF_OPENER[opener]
        self._body.clear()
        self._discarding = False

    def feed(self, data: bytes) -> list[Frame]:
        """Consume ``data``; return the frames it completed, in order."""
        frames: list[Frame] = []
        i, n = 0, len(data)
        while i < n:
            if self._kind is None:
                m = _OPENER.search(data, i)
                end = m.start() if m else n
                if not self._discarding:
                    self.counts.stray_bytes += len(data[i:end].translate(None, _WHITESPACE))
                if m is None:
                    break
                self._open(data[end])
                i = end + 1
                continue
            m = _BRACKET.search(data, i)
            end = m.start() if m else n
            if len(self._body) + (end - i) + 2 > self.max_len:
                self.counts.overlong += 1
                self._kind = None
                self._body.clear()
                self._discarding = True
                i = end
                continue
            self._body += data[i:end]
            if m is None:
                break
            b = data[end]
            i = end + 1
            if b == self._close:
                frames.append(Frame(self._kind, bytes(self._body)))
                self.counts.frames += 1
                self._kind = None
            elif b in _KIND_OF_OPENER:
                self.counts.truncated += 1
                self._open(b)
            else:
                self.counts.mismatched += 1
                self._kind = None
        return frames
