"""The SenseGlove DK1 over USB serial (pyserial), as a :class:`hardware.source.GloveSource`.

What it does, in order:

1. find the port: the one given, or every port whose USB id is in ``usb_ids`` (default
   ``04d8:ef44``, the id users report for the DK1), via ``serial.tools.list_ports``;
2. open it (115200 baud, 8N1, exclusive) and send the ``{I}`` probe; a port that gives no
   ``{...}`` reply within ``probe_timeout`` seconds is not taken for a DK1;
3. start the data: ``mode="stream"`` sends ``{S}`` (and ``{s}`` when stopping),
   ``mode="poll"`` sends ``{Q}`` at ``poll_hz``, ``mode="auto"`` streams and falls back to
   polling if no packet comes within ``probe_timeout``; which one a glove needs depends on its
   firmware;
4. a reader thread frames the bytes (:class:`hardware.dk1.framer.Framer`), parses sensor
   packets with the replaceable parser (default: the UNVERIFIED
   :class:`hardware.dk1.parser.TextFrameParser`), stamps each frame with ``time.monotonic()``
   taken right after the read that delivered its last byte, and queues it; optionally every
   byte in and out is recorded with its time stamp (``record_path``, see
   :mod:`hardware.dk1.recording`);
5. a watchdog: no sensor packet for ``watchdog_s`` (2 s, the vendor's figure; for the first
   packet after the data start the longer of that and ``probe_timeout``) or a failing port
   marks the glove lost; ``read`` first hands out every frame that arrived before, then
   raises :class:`hardware.source.GloveDisconnected`; ``reconnect`` retries with exponential
   back-off.
"""
from __future__ import annotations

import errno
import math
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from queue import Empty, Queue

import numpy as np
import serial
from serial.tools import list_ports

from core.settings import setting_error
from hardware.dk1.framer import DEFAULT_MAX_LEN, SENSOR, Framer
from hardware.dk1.parser import FrameParser, TextFrameParser
from hardware.dk1.recording import FROM_GLOVE, TO_GLOVE, RawRecorder
from hardware.errors import GloveError, GloveNotFound, GloveOpenError, ParseError
from hardware.source import GloveDisconnected, GloveFrame, GloveSource, GloveStatus
from hardware.stream import DEFAULT_GAP_S, FrameBuffer, StreamMonitor

DEFAULT_USB_IDS = ("04d8:ef44",)  #: VID:PID reported by DK1 users
BAUDRATE = 115200
MODES = ("auto", "stream", "poll")

CMD_ID, CMD_STREAM_ON, CMD_STREAM_OFF, CMD_POLL = b"{I}", b"{S}", b"{s}", b"{Q}"
CMD_CONSTANTS = b"{C}"
CONSTANTS_TIMEOUT_S = 0.5  #: how long the {C} query waits (firmware that ignores it costs this)


@dataclass(frozen=True)
class DK1Frame(GloveFrame):
    """A :class:`GloveFrame` plus the IMU quaternion (w, x, y, z) when the packet had one."""

    imu: np.ndarray | None = None


def parse_usb_ids(usb_ids) -> list[tuple[int, int]]:
    """``["04d8:ef44", ...]`` as (vid, pid) integers; ConfigError naming the bad entry."""
    pairs = []
    for entry in usb_ids:
        try:
            vid, pid = (int(part, 16) for part in str(entry).split(":"))
        except ValueError:
            raise setting_error("glove.dk1.usb_ids", f"must list VID:PID in hexadecimal, for example "
                                f"'04d8:ef44', got {entry!r}") from None
        pairs.append((vid, pid))
    return pairs


def find_ports(usb_ids=DEFAULT_USB_IDS) -> list[str]:
    """Device paths of the serial ports whose USB id is one of ``usb_ids``, sorted."""
    wanted = set(parse_usb_ids(usb_ids))
    return sorted(p.device for p in list_ports.comports() if (p.vid, p.pid) in wanted)


def _positive(key: str, value) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        number = math.nan
    if not number > 0:
        raise setting_error(f"glove.dk1.{key}", f"must be a positive number of seconds or Hz, "
                            f"got {value!r}")
    return number


class DK1Source(GloveSource):
    """A SenseGlove DK1 on a serial port.

    ``port``: device path (``/dev/ttyACM0``, or the fake's link); None finds it by
    ``usb_ids``. ``mode``: "auto", "stream" or "poll". ``parser``: a
    :class:`hardware.dk1.parser.FrameParser`. Times in seconds, ``poll_hz`` in Hz;
    ``backoff_s`` is the first and the longest wait between reconnection attempts, which go
    on for ``reconnect_timeout_s``. ``gap_s``: intervals longer than this count as gaps in
    :meth:`status`. ``buffer_frames`` caps the frames held for a reader that falls behind.
    """

    name = "dk1"
    label = "SenseGlove DK1"
    device_setting = "port"
    no_device_text = "find the DK1 by its USB id"
    settings_help = {"port": "serial port (e.g. /dev/ttyACM0); found by USB id when not given",
                     "mode": "streaming or polling (auto: ask the glove)"}

    @classmethod
    def list_devices(cls) -> list[str]:
        """Serial ports with a DK1's USB id."""
        return find_ports()

    def __init__(self, port: str | None = None, *, usb_ids=DEFAULT_USB_IDS,
                 mode: str = "auto", parser: FrameParser | None = None,
                 probe_timeout: float = 1.0, watchdog_s: float = 2.0, poll_hz: float = 100.0,
                 record_path: str | Path | None = None, max_frame_len: int = DEFAULT_MAX_LEN,
                 gap_s: float = DEFAULT_GAP_S, reconnect_timeout_s: float = 10.0,
                 backoff_s: tuple[float, float] = (0.25, 4.0), buffer_frames: int = 60_000):
        if mode not in MODES:
            raise setting_error("glove.dk1.mode", f"must be one of {', '.join(MODES)}, got {mode!r}")
        self.port = port
        self.usb_ids = tuple(usb_ids)
        parse_usb_ids(self.usb_ids)
        self.mode = mode
        self.parser = parser if parser is not None else TextFrameParser()
        if not isinstance(self.parser, FrameParser):
            raise setting_error("glove.dk1.parser", "must have a parse(body) method, a name and a "
                                "verified flag (see hardware.dk1.parser.FrameParser)")
        self.probe_timeout = _positive("probe_timeout", probe_timeout)
        self.watchdog_s = _positive("watchdog_s", watchdog_s)
        self.poll_period = 1.0 / _positive("poll_hz", poll_hz)
        self.reconnect_timeout_s = _positive("reconnect_timeout_s", reconnect_timeout_s)
        if len(backoff_s) != 2:
            raise setting_error("glove.dk1.backoff_s", f"must be [first, longest] seconds, got "
                                f"{backoff_s!r}")
        self.backoff_s = (_positive("backoff_s", backoff_s[0]), _positive("backoff_s", backoff_s[1]))
        self.record_path = Path(record_path) if record_path is not None else None
        self._framer = Framer(max_frame_len)
        self._monitor = StreamMonitor(gap_s)
        self._buffer = FrameBuffer(buffer_frames)
        self._recorder: RawRecorder | None = None
        self._replies: Queue[bytes] = Queue()
        self._write_lock = threading.Lock()
        self._state_lock = threading.Lock()  # orders "connected" against the reader failing
        self._open_failure: str | None = None  # the reader failed before the port was up
        self._serial: serial.Serial | None = None
        self._thread: threading.Thread | None = None
        self._stop_reader = threading.Event()
        self._first_packet = threading.Event()
        self._parse_errors = 0
        self._disconnects = 0
        self._connected = False
        self._polling = False
        self._armed_at: float | None = None  # watchdog armed since (monotonic s)
        self.device_path: str | None = None  #: the port in use
        self.device_id: str | None = None  #: the glove's answer to {I}
        self.constants: str | None = None  #: its answer to {C} ("" when it gave none)
        self.mode_in_use: str | None = None  #: "stream" or "poll" once started

    # -- GloveSource -------------------------------------------------------------------
    def start(self) -> None:
        """Find, open and probe the glove and start its data; GloveError if that fails."""
        if self.record_path is not None and self._recorder is None:
            self._recorder = RawRecorder(self.record_path)
        self._connect()

    def stop(self) -> None:
        """Stop the data, close the port and the recording; safe to call twice."""
        self._close_connection()
        if self._recorder is not None:
            self._recorder.close()

    def read(self, timeout: float) -> GloveFrame | None:
        """The next :class:`DK1Frame` within ``timeout`` s, or None.

        Raises :class:`GloveDisconnected` once the glove is lost and every frame that arrived
        before has been read.
        """
        return self._buffer.get(timeout)

    def reconnect(self) -> None:
        """Reopen the glove, retrying with exponential back-off for ``reconnect_timeout_s``.

        Raises :class:`GloveDisconnected` (with the last reason) if it does not come back.
        """
        self._close_connection()
        deadline = time.monotonic() + self.reconnect_timeout_s
        delay = self.backoff_s[0]
        while True:
            try:
                self._connect()
            except GloveError as e:
                if time.monotonic() + delay > deadline:
                    raise GloveDisconnected(
                        f"the DK1 did not come back within {self.reconnect_timeout_s:g} s "
                        f"({e}); check its USB cable and power, then resume again") from e
                time.sleep(delay)
                delay = min(2 * delay, self.backoff_s[1])
            else:
                self._buffer.clear_failure()
                return

    def status(self) -> GloveStatus:
        """Connection state, packets/s over the last second, errors and gaps so far."""
        fig = self._monitor.figures(time.monotonic())
        counts = self._framer.counts
        return GloveStatus(
            connected=self._connected, frames=fig.frames, packets_per_s=fig.packets_per_s,
            gaps=fig.gaps, longest_gap_s=fig.longest_gap_s, parse_errors=self._parse_errors,
            framing_errors=counts.errors, stray_bytes=counts.stray_bytes,
            dropped=self._buffer.dropped, disconnects=self._disconnects,
            detail=f"{self.device_path} id={self.device_id} mode={self.mode_in_use}")

    def describe(self) -> str:
        """E.g. 'SenseGlove DK1 <id> on /dev/ttyACM0, stream mode, parser dk1-text-v0 (UNVERIFIED)'."""
        constants = (f"constants {self.constants!r}" if self.constants else
                     "no answer to {C}" if self.constants == "" else "constants not asked yet")
        return (f"SenseGlove DK1 {self.device_id} on {self.device_path}, {self.mode_in_use} "
                f"mode, parser {self.parser.name}, {constants}")

    # -- connection --------------------------------------------------------------------
    def _connect(self) -> None:
        if self.port is not None:
            candidates = [self.port]
        else:
            candidates = find_ports(self.usb_ids)
            if not candidates:
                seen = ", ".join(f"{p.device} ({p.vid or 0:04x}:{p.pid or 0:04x})"
                                 for p in list_ports.comports()) or "none"
                raise GloveNotFound(
                    f"no serial port with USB id {', '.join(self.usb_ids)} (ports seen: "
                    f"{seen}); plug the DK1 in, or give its port or USB id in the settings")
        failures: list[GloveError] = []
        for path in candidates:
            try:
                self._open(path)
                return
            except GloveError as e:
                self._close_connection()
                failures.append(e)
        if len(failures) == 1:
            raise failures[0]
        raise GloveNotFound("; ".join(str(e) for e in failures))

    def _open(self, path: str) -> None:
        try:
            ser = serial.Serial(path, BAUDRATE, timeout=min(0.05, self.poll_period / 2),
                                exclusive=True)
        except (serial.SerialException, OSError) as e:
            code = getattr(e, "errno", None)
            if code in (errno.EACCES, errno.EPERM):
                raise GloveOpenError(
                    f"no permission to open {path}: add your user to the 'dialout' group "
                    "(sudo usermod -aG dialout $USER) and log in again") from e
            if code in (errno.EBUSY, errno.EAGAIN):
                raise GloveOpenError(f"{path} is in use by another program (SenseCom?); "
                                     "close it and try again") from e
            if code == errno.ENOENT:
                raise GloveNotFound(f"{path} does not exist; is the DK1 plugged in?") from e
            raise GloveOpenError(f"cannot open {path} ({e}); unplug and replug the DK1") from e
        self._serial = ser
        self.device_path = path
        self._framer.reset()
        self._first_packet.clear()
        self._polling = False
        self._armed_at = None
        self._open_failure = None
        self._stop_reader.clear()
        self._thread = threading.Thread(target=self._read_loop, args=(ser,),
                                        name=f"dk1-reader {path}", daemon=True)
        self._thread.start()
        self.device_id = self._probe(path)
        self.constants = self._ask(CMD_CONSTANTS, min(CONSTANTS_TIMEOUT_S, self.probe_timeout))
        self._start_data()
        with self._state_lock:
            if self._open_failure is not None:
                raise GloveOpenError(f"{self._open_failure}; unplug and replug the DK1")
            self._connected = True
        self._note(f"connected {path} id={self.device_id} mode={self.mode_in_use}")

    def _probe(self, path: str) -> str:
        while True:  # forget stale replies
            try:
                self._replies.get_nowait()
            except Empty:
                break
        self._send(CMD_ID)
        try:
            reply = self._replies.get(timeout=self.probe_timeout)
        except Empty:
            raise GloveNotFound(
                f"{path} did not answer the {{I}} probe within {self.probe_timeout:g} s: it is "
                "not a DK1, the glove is busy (close SenseCom), or its firmware does not "
                "answer {I}; unplug and replug it") from None
        return reply.decode("ascii", "replace")

    def _ask(self, command: bytes, timeout: float) -> str:
        """Send ``command`` and return its ``{...}`` reply, or "" when none comes in time
        (provenance only: a firmware that does not know the command is not an error)."""
        self._send(command)
        try:
            return self._replies.get(timeout=timeout).decode("ascii", "replace")
        except Empty:
            return ""

    def _arm_watchdog(self) -> None:
        """Arm the watchdog as the data start (see :meth:`_silence_allowed`)."""
        self._armed_at = time.monotonic()

    def _silence_allowed(self, last_packet: float, armed: float) -> float:
        """Seconds without a packet before the glove counts as lost: the first packet after
        the data start may take the longer of ``probe_timeout`` and ``watchdog_s`` (a glove
        starting its stream, a busy machine), every later gap ``watchdog_s``."""
        return self.watchdog_s if last_packet >= armed else max(self.watchdog_s, self.probe_timeout)

    def _start_data(self) -> None:
        self._arm_watchdog()
        if self.mode == "poll":
            self._polling = True
            self.mode_in_use = "poll"
            return
        self._send(CMD_STREAM_ON)
        self.mode_in_use = "stream"
        if self.mode == "auto" and not self._first_packet.wait(self.probe_timeout):
            self._send(CMD_STREAM_OFF)
            self._arm_watchdog()
            self._polling = True
            self.mode_in_use = "poll"

    def _close_connection(self) -> None:
        ser, self._serial = self._serial, None
        if ser is None:
            return
        if self._connected and self.mode_in_use == "stream":
            try:
                self._send_on(ser, CMD_STREAM_OFF)
            except GloveError:
                pass  # the port is gone already; nothing to stop
        self._connected = False
        self._stop_reader.set()
        ser.cancel_read()
        if self._thread is not None:
            self._thread.join()
        ser.close()

    def _send(self, command: bytes) -> None:
        ser = self._serial
        if ser is None:
            raise GloveOpenError("the DK1 port is closed; start or reconnect the glove first")
        self._send_on(ser, command)

    def _send_on(self, ser: serial.Serial, command: bytes) -> None:
        with self._write_lock:
            try:
                ser.write(command)
            except (serial.SerialException, OSError) as e:
                raise GloveOpenError(f"cannot write to {self.device_path} ({e}); "
                                     "unplug and replug the DK1") from e
        if self._recorder is not None:
            self._recorder.write(time.monotonic(), TO_GLOVE, command)

    def _note(self, text: str) -> None:
        if self._recorder is not None:
            self._recorder.note(time.monotonic(), text)

    # -- reader thread -----------------------------------------------------------------
    def _read_loop(self, ser: serial.Serial) -> None:
        next_poll = time.monotonic()
        last_packet = 0.0
        while not self._stop_reader.is_set():
            try:
                if self._polling and time.monotonic() >= next_poll:
                    self._send_on(ser, CMD_POLL)
                    next_poll = max(next_poll + self.poll_period, time.monotonic())
                chunk = ser.read(1)
                if chunk:
                    waiting = ser.in_waiting
                    if waiting:
                        chunk += ser.read(waiting)
            except (serial.SerialException, OSError, GloveError) as e:
                if not self._stop_reader.is_set():
                    self._lost(f"the DK1 on {self.device_path} stopped answering ({e})")
                return
            now = time.monotonic()
            if chunk:
                if self._recorder is not None:
                    self._recorder.write(now, FROM_GLOVE, chunk)
                if self._deliver(chunk, now):
                    last_packet = now
            armed = self._armed_at
            if armed is not None:
                allowed = self._silence_allowed(last_packet, armed)
                if now - max(last_packet, armed) > allowed:
                    self._lost(f"no packet from the DK1 on {self.device_path} for {allowed:g} s")
                    return

    def _deliver(self, chunk: bytes, now: float) -> bool:
        """Frame, parse and queue ``chunk`` read at ``now``; True if it held a packet."""
        got_packet = False
        for frame in self._framer.feed(chunk):
            if frame.kind != SENSOR:
                self._replies.put(frame.body)
                continue
            try:
                packet = self.parser.parse(frame.body)
            except ParseError:
                self._parse_errors += 1
                continue
            self._buffer.put(DK1Frame(now, packet.q, packet.imu))
            self._monitor.frame(now)
            got_packet = True
        if got_packet:
            self._first_packet.set()
        return got_packet

    def _lost(self, reason: str) -> None:
        with self._state_lock:
            if not self._connected:  # still opening: _open reports it
                self._open_failure = reason
                return
            self._connected = False
        self._disconnects += 1
        self._note(f"disconnected: {reason}")
        self._buffer.fail(GloveDisconnected(
            f"{reason}; check the USB cable, then resume (the console reconnects)"))
