"""A second DK1 backend through SenseGlove's own library, libsgconnect (SGConnect), via ctypes.

Used only where the library is installed (``ctypes.util.find_library("SGConnect")`` or an
explicit ``library_path``); otherwise constructing the source raises
:class:`hardware.errors.SGConnectUnavailable` and the serial driver is the way in.

The library's plain C interface (public header ``SGConnect.h``) that this uses:
``int Init()``, ``int Dispose()``, ``bool ScanningActive()``, ``int ActiveDevices()`` and
``int GetSensorString(const char* deviceAddress, char* output)``, the latest raw sensor string
of a device. SGConnect does the serial work; this source polls the string at ``poll_hz``,
hands it to the same replaceable frame parser as the serial driver and stamps each frame
with ``time.monotonic()`` at the poll.

Not verified against an installed library: the format of ``deviceAddress`` (use what
SenseCom shows), the meaning of the return codes (negative or an empty string is taken as
"no data"), and whether the raw string is the bracketed packet the parser expects. The
output buffer has no declared size in the C API; 64 KiB is allocated.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import threading
import time

from core.settings import setting_error
from hardware.dk1.driver import DK1Frame
from hardware.dk1.parser import FrameParser, TextFrameParser
from hardware.errors import GloveNotFound, ParseError, SGConnectUnavailable
from hardware.source import GloveDisconnected, GloveFrame, GloveSource, GloveStatus
from hardware.stream import DEFAULT_GAP_S, FrameBuffer, StreamMonitor

LIBRARY_NAMES = ("SGConnect", "sgconnect")
OUTPUT_BYTES = 65536


def find_sgconnect() -> str | None:
    """Path or soname of libsgconnect as ctypes finds it, None when not installed."""
    for name in LIBRARY_NAMES:
        found = ctypes.util.find_library(name)
        if found:
            return found
    return None


class SGConnectLibrary:
    """The loaded library with the argument and result types of the functions we call."""

    _SIGNATURES = {
        "Init": ([], ctypes.c_int),
        "Dispose": ([], ctypes.c_int),
        "ScanningActive": ([], ctypes.c_bool),
        "ActiveDevices": ([], ctypes.c_int),
        "GetSensorString": ([ctypes.c_char_p, ctypes.c_char_p], ctypes.c_int),
    }

    def __init__(self, library_path: str | None = None):
        path = library_path or find_sgconnect()
        if path is None:
            raise SGConnectUnavailable(
                "libsgconnect is not installed (ctypes finds no 'SGConnect' library); install "
                "SenseGlove's SGConnect or use the serial driver (DK1Source)")
        try:
            self._lib = ctypes.CDLL(path)
        except OSError as e:
            raise SGConnectUnavailable(f"cannot load libsgconnect from {path} ({e}); "
                                       "reinstall it or use the serial driver (DK1Source)") from e
        for symbol, (args, result) in self._SIGNATURES.items():
            try:
                fn = getattr(self._lib, symbol)
            except AttributeError:
                raise SGConnectUnavailable(
                    f"{path} has no function {symbol}; it is not an SGConnect with the C "
                    "interface this console needs; use the serial driver (DK1Source)") from None
            fn.argtypes, fn.restype = args, result
        self._out = ctypes.create_string_buffer(OUTPUT_BYTES)

    def init(self) -> int:
        """Start SGConnect's device scanning in this process; > 0 means we started it."""
        return self._lib.Init()

    def dispose(self) -> int:
        """Stop the scanning this process started."""
        return self._lib.Dispose()

    def scanning_active(self) -> bool:
        """True if some process (SenseCom, or us) is already scanning for gloves."""
        return bool(self._lib.ScanningActive())

    def active_devices(self) -> int:
        """Number of devices SGConnect currently sees."""
        return self._lib.ActiveDevices()

    def sensor_string(self, device_address: str) -> bytes | None:
        """The latest raw sensor string of the device, None when there is none."""
        code = self._lib.GetSensorString(device_address.encode("utf-8"), self._out)
        value = self._out.value
        return value if code >= 0 and value else None


class SGConnectSource(GloveSource):
    """The DK1 through libsgconnect. ``device_address`` as SenseCom shows it; times in s."""

    name = "dk1-sgconnect"
    label = "SenseGlove DK1 through the vendor's libsgconnect"
    settings_help = {"device_address": "the glove's address as SenseCom shows it",
                     "library_path": "libsgconnect to load (found on the library path when not given)"}

    def __init__(self, device_address: str, *, library_path: str | None = None,
                 parser: FrameParser | None = None, poll_hz: float = 100.0,
                 watchdog_s: float = 2.0, reconnect_timeout_s: float = 10.0,
                 gap_s: float = DEFAULT_GAP_S, buffer_frames: int = 60_000):
        if not poll_hz > 0 or not watchdog_s > 0 or not reconnect_timeout_s > 0:
            given = {"poll_hz": poll_hz, "watchdog_s": watchdog_s, "reconnect_timeout_s": reconnect_timeout_s}
            bad = next(k for k, v in given.items() if not v > 0)
            raise setting_error(f"glove.sgconnect.{bad}", f"must be positive, got {given[bad]!r}")
        self.lib = SGConnectLibrary(library_path)
        self.device_address = device_address
        self.parser = parser if parser is not None else TextFrameParser()
        self.poll_period = 1.0 / poll_hz
        self.watchdog_s = watchdog_s
        self.reconnect_timeout_s = reconnect_timeout_s
        self._monitor = StreamMonitor(gap_s)
        self._buffer = FrameBuffer(buffer_frames)
        self._stop_poll = threading.Event()
        self._thread: threading.Thread | None = None
        self._connected = threading.Event()
        self._owns_scanner = False
        self._parse_errors = 0
        self._disconnects = 0

    def start(self) -> None:
        """Start SGConnect's scanning unless SenseCom runs it already, then poll; raise
        GloveNotFound if no packet comes within ``watchdog_s``."""
        if not self.lib.scanning_active():
            self._owns_scanner = self.lib.init() > 0
        self._start_polling()
        if not self._connected.wait(self.watchdog_s):
            self.stop()
            raise GloveNotFound(
                f"SGConnect gives no sensor data for device {self.device_address!r} "
                f"({self.lib.active_devices()} devices active); check the address SenseCom "
                "shows and that the glove is connected there")

    def _start_polling(self) -> None:
        self._stop_poll.clear()
        self._thread = threading.Thread(target=self._poll_loop, name="dk1-sgconnect",
                                        daemon=True)
        self._thread.start()

    def _stop_polling(self) -> None:
        self._stop_poll.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None

    def stop(self) -> None:
        """Stop polling; dispose of the scanning if this process started it."""
        self._stop_polling()
        if self._owns_scanner:
            self.lib.dispose()
            self._owns_scanner = False

    def read(self, timeout: float) -> GloveFrame | None:
        """Next frame within ``timeout`` s or None; GloveDisconnected as for the DK1 driver."""
        return self._buffer.get(timeout)

    def reconnect(self) -> None:
        """Poll again and wait up to ``reconnect_timeout_s`` for a packet."""
        self._stop_polling()
        self._buffer.clear_failure()
        self._start_polling()
        if not self._connected.wait(self.reconnect_timeout_s):
            self._stop_polling()
            raise GloveDisconnected(
                f"SGConnect has no data for {self.device_address} after "
                f"{self.reconnect_timeout_s:g} s; check the glove in SenseCom, then resume")

    def status(self) -> GloveStatus:
        """As :meth:`hardware.dk1.driver.DK1Source.status`, without framing counts."""
        fig = self._monitor.figures(time.monotonic())
        return GloveStatus(
            connected=self._connected.is_set(), frames=fig.frames,
            packets_per_s=fig.packets_per_s, gaps=fig.gaps, longest_gap_s=fig.longest_gap_s,
            parse_errors=self._parse_errors, dropped=self._buffer.dropped,
            disconnects=self._disconnects, detail=f"sgconnect {self.device_address}")

    def describe(self) -> str:
        """E.g. 'SenseGlove DK1 via libsgconnect <address>, parser ...'."""
        return f"SenseGlove DK1 via libsgconnect {self.device_address}, parser {self.parser.name}"

    def _poll_loop(self) -> None:
        last_ok = time.monotonic()
        next_poll = last_ok
        while not self._stop_poll.wait(max(0.0, next_poll - time.monotonic())):
            next_poll = max(next_poll + self.poll_period, time.monotonic())
            raw = self.lib.sensor_string(self.device_address)
            now = time.monotonic()
            if raw is not None:
                try:
                    packet = self.parser.parse(raw.strip().removeprefix(b"[").removesuffix(b"]"))
                except ParseError:
                    self._parse_errors += 1
                else:
                    last_ok = now
                    self._connected.set()
                    self._buffer.put(DK1Frame(now, packet.q, packet.imu))
                    self._monitor.frame(now)
            if now - last_ok > self.watchdog_s:
                if self._connected.is_set():
                    self._connected.clear()
                    self._disconnects += 1
                    self._buffer.fail(GloveDisconnected(
                        f"no data from {self.device_address} via SGConnect for "
                        f"{self.watchdog_s:g} s; check the USB cable, then resume"))
                return
