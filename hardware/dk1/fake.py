"""A fake SenseGlove DK1 on a pseudo-terminal, for tests, benchmarks and ``fake-dk1``.

It behaves like the DK1 as far as the public facts go: it answers the ``{I}`` probe with its
id, streams ``[...]`` packets at ``rate_hz`` after ``{S}`` until ``{s}``, and sends one packet
per ``{Q}``. The packets are written with :meth:`TextFrameParser.encode`, i.e. in the layout
the shipped (unverified) parser expects. The angles come from any *frame generator*: a
function of the seconds since the fake started returning 20 joint angles in rad
(:func:`hand_wave` by default; :func:`frames_from` turns any glove source, such as a replay or
the simulated participant, into one).

The device appears under a stable path (``path``, a symbolic link, like udev's
``/dev/serial/by-id`` names) pointing at the current pseudo-terminal, so that a disconnect
(the pseudo-terminal closed, the link removed) and a reconnect (a new pseudo-terminal, the
link re-pointed) look to the driver like the glove being unplugged and plugged in again.

Faults, on request (``inject_garbage``, ``truncate_next``, ``mangle_next``, ``stall``,
``disconnect``) or at random rates (:class:`FakeFaults`):

- garbage: random non-bracket bytes before a packet (never right after a truncated packet,
  where they would only lengthen that packet);
- truncated: a packet cut short, its closing bracket never sent;
- mangled: 1 to 3 bytes inside a packet replaced by characters that are no part of a number;
- stall: nothing read or written for a while;
- disconnect: waits until the driver has read every byte sent (at most 1 s, counting what
  is left as ``undelivered_bytes``), then closes the pseudo-terminal; it comes back after
  ``down_s`` or on ``reconnect()``.

With ``keep_log=True`` every packet written is kept as a :class:`SentFrame` (time stamp taken
right after its last byte was written, on ``time.monotonic``), so that tests can check what
arrived against what was sent; ``events`` lists (time, "stall" | "disconnect" | "reconnect").
``limit`` stops sending packets after that many (of any kind), for runs of a known length.
"""
from __future__ import annotations

import fcntl
import math
import os
import select
import shutil
import struct
import tempfile
import termios
import threading
import time
import tty
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from core.errors import ConfigError
from hardware.dk1.framer import REPLY, Framer
from hardware.dk1.parser import TextFrameParser
from hardware.errors import GloveError
from hardware.source import N_JOINTS, GloveSource

FrameGenerator = Callable[[float], np.ndarray]  #: seconds since start -> 20 angles (rad)

INTACT, TRUNCATED, MANGLED = "intact", "truncated", "mangled"
_MANGLE_BYTES = b"#@!?~xz%&*"  # none of them can be part of a number or a separator
_GARBAGE_BYTES = bytes(b for b in range(256) if b not in b"[]{} \t\r\n")
_DRAIN_TIMEOUT_S = 1.0


def hand_wave(t: float) -> np.ndarray:
    """A slowly opening and closing hand: joint j at 0.6 + 0.4 sin(2 pi f_j t + j) rad, with
    f_j between 0.2 and 0.6 Hz. The default frame generator."""
    j = np.arange(N_JOINTS)
    return 0.6 + 0.4 * np.sin(2 * np.pi * (0.2 + 0.02 * j) * t + j)


def frames_from(source: GloveSource) -> FrameGenerator:
    """A frame generator that hands out the angles of ``source``'s frames one per call.

    ``source`` should run on the virtual clock (a replay with ``realtime=False``, the simulated
    participant) and is started here; the fake's own clock sets the pace.
    """
    source.start()

    def generate(_t: float) -> np.ndarray:
        frame = source.read(1.0)
        if frame is None:
            raise GloveError(f"{source.describe()} gave no frame to stream")
        return frame.q

    return generate


def _rate(key: str, value: float) -> float:
    if not 0.0 <= value <= 1.0:
        raise ConfigError(f"fake-dk1 {key}: {value} is not a probability between 0 and 1")
    return value


@dataclass(frozen=True)
class FakeFaults:
    """Random faults: per-packet probabilities, and periodic stalls and disconnects (s)."""

    garbage_rate: float = 0.0  #: stray bytes before a packet
    truncate_rate: float = 0.0  #: packet cut short
    mangle_rate: float = 0.0  #: bytes inside a packet corrupted
    garbage_max_bytes: int = 32  #: garbage runs are 1 to this many bytes
    stall_every_s: float | None = None  #: a stall this often (None: never)
    stall_s: float = 3.0  #: how long a stall lasts
    disconnect_every_s: float | None = None  #: a disconnect this often (None: never)
    down_s: float = 2.0  #: how long the fake stays unplugged

    def __post_init__(self):
        _rate("--garbage-rate", self.garbage_rate)
        _rate("--truncate-rate", self.truncate_rate)
        _rate("--mangle-rate", self.mangle_rate)
        if self.truncate_rate + self.mangle_rate > 1.0:
            raise ConfigError("fake-dk1: --truncate-rate plus --mangle-rate must not exceed 1")
        for key, value in (("--stall-every", self.stall_every_s), ("--stall-s", self.stall_s),
                           ("--disconnect-every", self.disconnect_every_s),
                           ("--down-s", self.down_s)):
            if value is not None and not value > 0:
                raise ConfigError(f"fake-dk1 {key}: must be a positive number of seconds")
        if self.garbage_max_bytes < 1:
            raise ConfigError("fake-dk1 --garbage-max-bytes: must be at least 1")


@dataclass(frozen=True)
class SentFrame:
    """A packet the fake wrote: sequence number, kind, write time (s), angles (rad)."""

    seq: int
    kind: str
    t: float
    q: np.ndarray


@dataclass
class FakeCounts:
    """What the fake has done since it started."""

    intact: int = 0
    truncated: int = 0
    mangled: int = 0
    garbage_bytes: int = 0
    stalls: int = 0
    disconnects: int = 0
    undelivered_bytes: int = 0  #: bytes still unread when the pseudo-terminal was closed
    commands: int = 0


class FakeDK1:
    """A fake DK1; ``start()`` returns the device path to open (see the module docstring).

    ``rate_hz``: packets per second while streaming. ``link_path``: where the device link
    goes (default: a fresh temporary directory). ``streaming``: False makes a firmware that
    ignores ``{S}`` and only answers ``{Q}``. ``imu``: the quaternion sent with every packet.
    ``limit``: send no more than this many packets (None: no limit).
    """

    def __init__(self, generator: FrameGenerator = hand_wave, *, rate_hz: float = 100.0,
                 faults: FakeFaults = FakeFaults(), seed: int = 0,
                 link_path: str | Path | None = None, device_id: str = "DK1-FAKE-0001",
                 streaming: bool = True, keep_log: bool = False, limit: int | None = None,
                 imu: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)):
        if not rate_hz > 0:
            raise ConfigError(f"fake-dk1 --rate: must be positive, got {rate_hz}")
        self.generator = generator
        self.period = 1.0 / float(rate_hz)
        self.faults = faults
        self.device_id = device_id
        self.constants = "fake constants: 5 fingers x 4 links, rad"  #: answer to {C} ("" = none)
        self.supports_streaming = streaming
        self.keep_log = keep_log
        self.imu = np.asarray(imu, dtype=float)
        self.limit = limit
        self.log: list[SentFrame] = []
        self.events: list[tuple[float, str]] = []
        self.counts = FakeCounts()
        self._rng = np.random.default_rng(seed)
        self._own_dir: Path | None = None
        if link_path is None:
            self._own_dir = Path(tempfile.mkdtemp(prefix="fake-dk1-"))
            link_path = self._own_dir / "ttyDK1"
        self.path = str(link_path)
        if not Path(self.path).parent.is_dir():
            raise ConfigError(f"fake-dk1 --link: folder {Path(self.path).parent} does not exist; "
                              "create it or choose another path")
        if os.path.lexists(self.path) and not os.path.islink(self.path):
            raise ConfigError(f"fake-dk1 --link: {self.path} exists and is not a link; "
                              "choose another path")
        if os.path.islink(self.path) and os.path.exists(self.path):
            raise ConfigError(f"fake-dk1 --link: {self.path} is a link to {os.readlink(self.path)}, "
                              "which exists; it is left alone: choose another path (a dangling "
                              "link, e.g. of a fake that was killed, is replaced)")
        self._master: int | None = None
        self._slave: int | None = None
        self._commands = Framer()
        self._streaming = False
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._t0 = 0.0
        self._seq = 0
        self._last_truncated = False
        # requests from other threads, applied by the fake's own thread
        self._want_garbage = 0
        self._want_kind: str | None = None
        self._stall_until = 0.0
        self._want_disconnect: float | None = None  # seconds to stay down (inf: until asked)
        self._reconnect_at: float | None = None
        self.failure: BaseException | None = None  #: what stopped the fake's thread, if any

    # -- control -----------------------------------------------------------------------
    def start(self) -> str:
        """Create the pseudo-terminal and begin serving; returns the device path."""
        q = np.asarray(self.generator(0.0), dtype=float)
        if q.shape != (N_JOINTS,):
            raise ConfigError(f"fake-dk1: the frame generator returned shape {q.shape}; it "
                              f"must return {N_JOINTS} joint angles in rad")
        self._open_pty()
        self._t0 = time.monotonic()
        self._thread = threading.Thread(target=self._run, name="fake-dk1", daemon=True)
        self._thread.start()
        return self.path

    def stop(self) -> None:
        """Stop serving, close the pseudo-terminal, remove the link; safe to call twice.

        Raises :class:`GloveError` if the fake's thread had failed.
        """
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        self._close_pty(drain=False)
        if self._own_dir is not None:
            shutil.rmtree(self._own_dir, ignore_errors=True)
            self._own_dir = None
        if self.failure is not None:
            raise GloveError(f"the fake DK1 failed: {self.failure}") from self.failure

    def __enter__(self) -> FakeDK1:
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    @property
    def pty_name(self) -> str | None:
        """The current pseudo-terminal (``/dev/pts/N``), None while unplugged."""
        slave = self._slave
        return os.ttyname(slave) if slave is not None else None

    @property
    def sent(self) -> int:
        """Packets written so far, of any kind."""
        return self._seq

    @property
    def streaming(self) -> bool:
        """True between ``{S}`` and ``{s}``."""
        return self._streaming

    def inject_garbage(self, n_bytes: int) -> None:
        """Send ``n_bytes`` random non-bracket bytes before the next packet."""
        with self._lock:
            self._want_garbage += int(n_bytes)

    def truncate_next(self) -> None:
        """Cut the next packet short."""
        self._want_kind = TRUNCATED

    def mangle_next(self) -> None:
        """Corrupt bytes inside the next packet."""
        self._want_kind = MANGLED

    def stall(self, seconds: float) -> None:
        """Neither read nor write for ``seconds``."""
        now = time.monotonic()
        self._stall_until = now + float(seconds)
        self.counts.stalls += 1
        self.events.append((now, "stall"))

    def disconnect(self, down_s: float | None = None) -> None:
        """Unplug: close the pseudo-terminal; come back after ``down_s`` s (None: on
        :meth:`reconnect`)."""
        self._want_disconnect = math.inf if down_s is None else float(down_s)

    def reconnect(self) -> None:
        """Plug back in now (after :meth:`disconnect`)."""
        self._reconnect_at = time.monotonic()

    # -- pseudo-terminal ---------------------------------------------------------------
    def _open_pty(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)  # no echo, no line editing, bytes pass unchanged
        os.set_blocking(master, False)
        tmp = self.path + ".new"
        if os.path.lexists(tmp):
            os.unlink(tmp)
        os.symlink(os.ttyname(slave), tmp)
        os.replace(tmp, self.path)
        self._master, self._slave = master, slave
        self._streaming = False
        self._commands.reset()
        self._reconnect_at = None

    def _unread_bytes(self) -> int:
        buf = fcntl.ioctl(self._slave, termios.TIOCINQ, b"\0\0\0\0")
        return struct.unpack("i", buf)[0]

    def _close_pty(self, drain: bool) -> None:
        if self._master is None:
            return
        if drain:
            deadline = time.monotonic() + _DRAIN_TIMEOUT_S
            time.sleep(0.02)  # let the kernel move written bytes to the reader's side
            while self._unread_bytes() and time.monotonic() < deadline:
                time.sleep(0.005)
            self.counts.undelivered_bytes += self._unread_bytes()
        os.close(self._master)
        os.close(self._slave)
        self._master = self._slave = None
        self._streaming = False
        if os.path.islink(self.path):
            os.unlink(self.path)

    # -- the fake's thread -------------------------------------------------------------
    def _run(self) -> None:
        try:
            self._serve()
        except (OSError, GloveError, ValueError) as e:
            self.failure = e

    def _serve(self) -> None:
        faults = self.faults
        next_stall = self._t0 + faults.stall_every_s if faults.stall_every_s else math.inf
        next_unplug = (self._t0 + faults.disconnect_every_s if faults.disconnect_every_s
                       else math.inf)
        next_t = time.monotonic()
        while not self._stop.is_set():
            now = time.monotonic()
            if now >= next_stall:
                self.stall(faults.stall_s)
                next_stall += faults.stall_every_s
            if now >= next_unplug:
                self._want_disconnect = faults.down_s
                next_unplug += faults.disconnect_every_s
            if self._want_disconnect is not None and self._master is not None:
                self._close_pty(drain=True)
                self.counts.disconnects += 1
                self.events.append((time.monotonic(), "disconnect"))
                self._reconnect_at = time.monotonic() + self._want_disconnect
                self._want_disconnect = None
            if self._master is None:
                if self._reconnect_at is not None and now >= self._reconnect_at:
                    self._open_pty()
                    self.events.append((time.monotonic(), "reconnect"))
                else:
                    time.sleep(0.005)
                continue
            if now < self._stall_until:
                time.sleep(min(0.005, self._stall_until - now))
                next_t = time.monotonic()
                continue
            wait = max(0.0, next_t - now) if self._streaming else 0.02
            self._serve_commands(wait)
            if self._streaming and time.monotonic() >= next_t:
                self._emit()
                next_t += self.period
                if time.monotonic() - next_t > 0.5:  # far behind (a hiccup): no burst
                    next_t = time.monotonic()

    def _serve_commands(self, wait: float) -> None:
        ready, _, _ = select.select([self._master], [], [], wait)
        if not ready:
            return
        try:
            data = os.read(self._master, 4096)
        except BlockingIOError:
            return
        for frame in self._commands.feed(data):
            if frame.kind != REPLY:
                continue
            self.counts.commands += 1
            if frame.body == b"I":
                self._write(b"{" + self.device_id.encode("ascii") + b"}")
            elif frame.body == b"C" and self.constants:
                self._write(b"{" + self.constants.encode("ascii") + b"}")
            elif frame.body == b"S" and self.supports_streaming:
                self._streaming = True
            elif frame.body == b"s":
                self._streaming = False
            elif frame.body == b"Q":
                self._emit()

    def _emit(self) -> None:
        """Write one packet, with whatever fault is due (none once ``limit`` is reached)."""
        if self.limit is not None and self._seq >= self.limit:
            return
        q = np.asarray(self.generator(time.monotonic() - self._t0), dtype=float)
        body = TextFrameParser.encode(q, self.imu)
        rng = self._rng
        with self._lock:
            n_garbage, self._want_garbage = self._want_garbage, 0
        if n_garbage == 0 and rng.random() < self.faults.garbage_rate:
            n_garbage = int(rng.integers(1, self.faults.garbage_max_bytes + 1))
        if n_garbage and not self._last_truncated:
            garbage = bytes(rng.choice(np.frombuffer(_GARBAGE_BYTES, np.uint8), n_garbage))
            if not self._write(garbage):
                return
            self.counts.garbage_bytes += n_garbage
        kind, self._want_kind = self._want_kind, None
        if kind is None:
            draw = rng.random()
            kind = (TRUNCATED if draw < self.faults.truncate_rate else
                    MANGLED if draw < self.faults.truncate_rate + self.faults.mangle_rate else
                    INTACT)
        if kind == TRUNCATED:
            data = b"[" + body[:int(rng.integers(0, len(body)))]
        elif kind == MANGLED:
            mangled = bytearray(body)
            for pos in rng.choice(len(body), size=int(rng.integers(1, 4)), replace=False):
                mangled[pos] = _MANGLE_BYTES[int(rng.integers(len(_MANGLE_BYTES)))]
            data = b"[" + bytes(mangled) + b"]"
        else:
            data = b"[" + body + b"]"
        if not self._write(data):
            return
        t = time.monotonic()
        setattr(self.counts, kind, getattr(self.counts, kind) + 1)
        self._last_truncated = kind == TRUNCATED
        if self.keep_log:
            self.log.append(SentFrame(self._seq, kind, t, q))
        self._seq += 1

    def _write(self, data: bytes) -> bool:
        """Write all of ``data``; False if stopping or unplugging interrupted it."""
        view = memoryview(data)
        while view:
            if self._stop.is_set() or self._want_disconnect is not None:
                return False
            _, ready, _ = select.select([], [self._master], [], 0.05)
            if ready:
                try:
                    view = view[os.write(self._master, view):]
                except BlockingIOError:
                    continue
        return True
