"""Raw byte recordings of a serial glove, so that a capture from a real DK1 can be replayed
through any frame parser (see :class:`hardware.replay.ReplaySource`) and a parser verified.

File layout (``.dk1raw``), read without executing anything:

- line 1: ``CCDK1RAW 1`` (magic and format version), ``\\n``;
- line 2: one JSON object (UTF-8) with ``created_utc`` and ``clock`` ("time.monotonic"), ``\\n``;
- then records, each a little-endian header ``<d B I`` (time stamp in seconds on
  ``time.monotonic``, direction, payload length in bytes) followed by the payload.
  Direction 0: bytes read from the glove; 1: bytes written to it; 2: a note (UTF-8 text such
  as "connected /dev/ttyACM0 id=..." or "disconnected: ...").

Every record is flushed as it is written, so a recording survives the process being killed; a
record cut short at the end of the file is ignored when reading.
"""
from __future__ import annotations

import datetime
import json
import struct
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from hardware.errors import GloveOpenError, ReplayError

MAGIC = b"CCDK1RAW 1\n"
FROM_GLOVE, TO_GLOVE, NOTE = 0, 1, 2
_HEADER = struct.Struct("<dBI")


@dataclass(frozen=True)
class RawRecord:
    """One recorded chunk: ``t`` seconds (time.monotonic), ``direction``, ``data`` bytes."""

    t: float
    direction: int
    data: bytes


class RawRecorder:
    """Appends records to a ``.dk1raw`` file; thread-safe (reader thread and writers)."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        try:
            self._file = open(self.path, "wb")
        except OSError as e:
            raise GloveOpenError(f"cannot create the raw recording {self.path}: {e.strerror}; "
                                 "choose a writable path") from e
        header = {"created_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(),
                  "clock": "time.monotonic"}
        self._file.write(MAGIC + json.dumps(header).encode() + b"\n")
        self._file.flush()
        self._lock = threading.Lock()

    def write(self, t: float, direction: int, data: bytes) -> None:
        """Record ``data`` seen at ``t`` seconds going ``direction``."""
        with self._lock:
            if self._file.closed:
                return
            self._file.write(_HEADER.pack(t, direction, len(data)) + data)
            self._file.flush()

    def note(self, t: float, text: str) -> None:
        """Record a note (connection events)."""
        self.write(t, NOTE, text.encode("utf-8"))

    def close(self) -> None:
        """Close the file; later writes are ignored. Safe to call twice."""
        with self._lock:
            self._file.close()


def read_raw_recording(path: str | Path) -> tuple[dict, Iterator[RawRecord]]:
    """Open a ``.dk1raw`` file: its JSON header and an iterator over its records.

    Raises :class:`ReplayError` if the file is missing or not a raw recording.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as e:
        raise ReplayError(f"cannot read the raw recording {path}: {e.strerror}") from e
    if not data.startswith(MAGIC):
        raise ReplayError(f"{path} is not a DK1 raw recording (it does not start with "
                          f"{MAGIC.strip().decode()}); record one with DK1Source(record_path=...)")
    end_of_header = data.find(b"\n", len(MAGIC))
    try:
        header = json.loads(data[len(MAGIC):end_of_header])
    except ValueError as e:
        raise ReplayError(f"{path}: the header line is damaged ({e})") from e

    def records() -> Iterator[RawRecord]:
        pos = end_of_header + 1
        while pos + _HEADER.size <= len(data):
            t, direction, n = _HEADER.unpack_from(data, pos)
            pos += _HEADER.size
            if pos + n > len(data):
                return  # cut short when the recording process died
            yield RawRecord(t, direction, data[pos:pos + n])
            pos += n

    return header, records()
