"""Play a recording as a glove: in real time, or on the virtual clock as fast as it is read.

Three kinds of recording, told apart by their first bytes:

- **the public .mat data** (Kamboj et al. 2024, ``../shared/data``): ``data_save.data_all``
  holds 8 x 60 trials of ``q`` (19 x T, rad) and ``time`` (s from each trial's start). Trials
  are played block by block in order; each trial's clock restarts at 0 in the file, so trial
  k+1 is shifted to begin ``MAT_TRIAL_STEP_S`` after trial k's last sample. Repeated time
  stamps and gaps (up to 0.16 s in that file) are kept as recorded. That glove had 19 usable
  joints; the DK1 has 20, so joint index 19 (the last) is padded with 0.0 rad and joints
  0..18 keep the file's order. Which DK1 linkage is the missing one is not documented in the
  data, so a mapping calibrated on a replay sees the padded joint as constant;
- **one of our HDF5 session files**: ``/stream/t`` (s) and ``/stream/q`` (rad), read with
  h5py; a file cut off by a crash is read up to its shorter column;
- **an XDF recording** (``.xdf``, LabRecorder's format, read with pyxdf; extra ``lsl``): the
  stream named ``stream``, or else the only stream with ``N_JOINTS`` channels, played with its
  recorded time stamps; it must have 20 numeric channels (rad) at a nominal 100 Hz, checked as
  for a live LSL glove (:func:`hardware.lsl_source.check_stream`);
- **a raw DK1 byte recording** (``.dk1raw``, :mod:`hardware.dk1.recording`): the bytes
  received from the glove go through the framer and a frame parser (``parser=``, default the
  shipped unverified one), each frame stamped with its chunk's recorded time. This is how a
  parser is checked against a capture from a real glove.

Frame time stamps: on the virtual clock ``t`` is the recording's time in seconds since its
first sample (plus the length of earlier passes with ``loop=True``); in real time ``t`` is the
``time.monotonic()`` instant at which the frame was due, as for a live glove. ``speed``
scales real-time playback (2.0 plays twice as fast).
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from core.settings import setting_error
from hardware.dk1.framer import SENSOR, Framer
from hardware.dk1.parser import FrameParser, TextFrameParser
from hardware.dk1.recording import FROM_GLOVE, MAGIC as RAW_MAGIC, read_raw_recording
from hardware.errors import MatDataError, ParseError, ReplayError
from hardware.public_mat import read_public_mat
from hardware.source import N_JOINTS, GloveDisconnected, GloveFrame, GloveSource, GloveStatus
from hardware.stream import DEFAULT_GAP_S, StreamMonitor

MAT_TRIAL_STEP_S = 0.01  #: s between one .mat trial's last sample and the next one's first
MAT_JOINTS = 19  #: joints in the public .mat data
_HDF5_MAGIC = b"\x89HDF\r\n\x1a\n"
_MAT_MAGIC = b"MATLAB 5.0"
_XDF_MAGIC = b"XDF:"


class ReplayFinished(GloveDisconnected):
    """The recording has been played to its end (and ``loop`` is off); ``final``: it cannot
    come back, so a session ends instead of waiting for a reconnect."""

    final = True


def _load_mat(path: Path) -> tuple[np.ndarray, np.ndarray]:
    try:
        data = read_public_mat(path)
    except MatDataError as e:
        raise ReplayError(str(e)) from None
    if data.n_joints != MAT_JOINTS:
        raise ReplayError(f"{path}: {data.n_joints} joints, not the {MAT_JOINTS} of the Kamboj et al. data")
    times, angles, offset = [], [], 0.0
    for trial in data.trials:  # block by block
        t, q = trial.t, trial.q
        if len(t) == 0:
            continue
        times.append(t - t[0] + offset)
        angles.append(q)
        offset = times[-1][-1] + MAT_TRIAL_STEP_S
    if not times:
        raise ReplayError(f"{path} holds no samples")
    q = np.concatenate(angles)
    padded = np.zeros((len(q), N_JOINTS))
    padded[:, :MAT_JOINTS] = q
    return np.concatenate(times), padded


def _load_session(path: Path) -> tuple[np.ndarray, np.ndarray]:
    import h5py

    try:
        # never in SWMR mode: SWMR readers retry damaged metadata for minutes
        with h5py.File(path, "r", locking=False) as f:
            t = f["stream/t"][()]
            q = f["stream/q"][()].astype(float)  # stored as float32; frames carry float64
    except OSError as e:
        if "already open for write" not in str(e):
            raise ReplayError(f"{path} cannot be read as HDF5 ({e}); it may be damaged") from e
        raise ReplayError(f"{path} was not closed (a killed or running session); run "
                          f"`curriculum-console recover {path}` first, then replay it") from None
    except KeyError:
        raise ReplayError(f"{path} is HDF5 but has no /stream/t and /stream/q; replay a "
                          "session file of this console") from None
    except OSError as e:
        raise ReplayError(f"{path} cannot be read as HDF5 ({e}); it may be damaged") from e
    n = min(len(t), len(q))
    if n == 0:
        raise ReplayError(f"{path} holds no stream samples")
    if q.ndim != 2 or q.shape[1] != N_JOINTS:
        raise ReplayError(f"{path}: /stream/q has shape {q.shape}, expected (n, {N_JOINTS})")
    return np.asarray(t[:n], dtype=float) - float(t[0]), np.asarray(q[:n], dtype=float)


def _load_xdf(path: Path, stream: str | None) -> tuple[np.ndarray, np.ndarray]:
    from core.errors import require
    from hardware.lsl_source import check_stream

    pyxdf = require("pyxdf", "lsl", "replay of an .xdf recording")
    try:
        streams, _ = pyxdf.load_xdf(str(path), dejitter_timestamps=False)
    except Exception as e:  # noqa: BLE001 - pyxdf raises many kinds for a damaged file
        raise ReplayError(f"{path} cannot be read as XDF ({type(e).__name__}: {e})") from None

    def field(s, key, default=""):
        value = s["info"].get(key, [default])
        return value[0] if isinstance(value, list) and value else value

    def describe(s):
        return (f"{field(s, 'name')!r} ({field(s, 'channel_count')} channels, "
                f"{float(field(s, 'nominal_srate', 0)):g} Hz)")

    if stream is not None:
        chosen = [s for s in streams if field(s, "name") == stream]
        if not chosen:
            raise ReplayError(f"{path} has no stream named {stream!r}; it holds "
                              + (", ".join(describe(s) for s in streams) or "no streams"))
    else:
        chosen = [s for s in streams if int(field(s, "channel_count", 0)) == N_JOINTS]
        if len(chosen) != 1:
            what = "no stream" if not chosen else f"{len(chosen)} streams"
            raise ReplayError(f"{path} holds {what} with {N_JOINTS} channels among "
                              + (", ".join(describe(s) for s in streams) or "no streams")
                              + "; name the joint-angle stream in [glove.replay] stream")
    s = chosen[0]
    name = field(s, "name")
    check_stream(name, int(field(s, "channel_count", 0)), float(field(s, "nominal_srate", 0)),
                 field(s, "channel_format") != "string")
    t = np.asarray(s["time_stamps"], dtype=float)
    q = np.asarray(s["time_series"], dtype=float).reshape(len(t), -1)
    if len(t) == 0:
        raise ReplayError(f"{path}: the stream {name!r} holds no samples")
    return t - t[0], q


def _load_raw(path: Path, parser: FrameParser) -> tuple[np.ndarray, np.ndarray, int, int]:
    _, records = read_raw_recording(path)
    framer = Framer()
    times, angles, parse_errors = [], [], 0
    for record in records:
        if record.direction != FROM_GLOVE:
            continue
        for frame in framer.feed(record.data):
            if frame.kind != SENSOR:
                continue
            try:
                packet = parser.parse(frame.body)
            except ParseError:
                parse_errors += 1
                continue
            times.append(record.t)
            angles.append(packet.q)
    if not times:
        raise ReplayError(f"{path} holds no sensor packet that {parser.name} can parse "
                          f"({parse_errors} rejected); try another parser")
    t = np.asarray(times)
    return t - t[0], np.asarray(angles), parse_errors, framer.counts.errors


class ReplaySource(GloveSource):
    """A recording played as a glove (see the module docstring for the kinds and clocks).

    ``path``: .mat, session .h5, .xdf or .dk1raw file; ``stream``: the XDF stream to play.
    ``realtime``: pace frames by their time stamps (else the virtual clock). ``speed``: real-time playback factor. ``loop``: start
    over at the end instead of raising :class:`ReplayFinished`. ``parser``: for raw
    recordings. ``gap_s``: gap threshold of :meth:`status` in seconds of recording time.
    """

    name = "replay"
    label = "Replay of a recording (.mat, session .h5, .xdf, .dk1raw)"
    session_arguments = ("realtime",)
    file_settings = ("path",)
    file_filter = "Recordings (*.mat *.h5 *.xdf *.dk1raw)"
    settings_help = {"path": "the recording to replay as the glove", "speed": "playback speed (1 = as recorded)",
                     "loop": "start again at the end instead of ending the session",
                     "stream": "the XDF stream to play (by name)"}

    @classmethod
    def from_session(cls, table, section, config, resources):
        return cls.from_config(table, section, realtime=bool(config["glove.realtime"]))

    def __init__(self, path: str | Path, *, realtime: bool = False, speed: float = 1.0,
                 loop: bool = False, parser: FrameParser | None = None,
                 gap_s: float = DEFAULT_GAP_S, stream: str | None = None):
        if not speed > 0:
            raise setting_error("glove.replay.speed", f"must be positive, got {speed!r}")
        self.path = Path(path)
        self.realtime = realtime
        self.virtual_clock = not realtime
        self.speed = float(speed)
        self.loop = loop
        self.parser = parser if parser is not None else TextFrameParser()
        self.parse_errors = 0  #: packets of a raw recording the parser rejected
        self.framing_errors = 0  #: frames of a raw recording the framer dropped
        try:
            with open(self.path, "rb") as f:
                head = f.read(len(RAW_MAGIC))
        except OSError as e:
            raise ReplayError(f"cannot open the recording {self.path}: {e.strerror}") from e
        if head.startswith(_MAT_MAGIC):
            self.kind = "mat"
            self.times, self.angles = _load_mat(self.path)
        elif head.startswith(_HDF5_MAGIC):
            self.kind = "session"
            self.times, self.angles = _load_session(self.path)
        elif head.startswith(_XDF_MAGIC):
            self.kind = "xdf"
            self.times, self.angles = _load_xdf(self.path, stream)
        elif head == RAW_MAGIC:
            self.kind = "dk1raw"
            self.times, self.angles, self.parse_errors, self.framing_errors = _load_raw(
                self.path, self.parser)
        else:
            raise ReplayError(f"{self.path} is none of: the public .mat data, a session file "
                              "(.h5), an XDF recording (.xdf), a raw DK1 recording (.dk1raw)")
        steps = np.diff(self.times)
        self._pass_s = float(self.times[-1] + (np.median(steps) if len(steps) else 0.0))
        self._gap_s = gap_s
        self.start()

    def start(self) -> None:
        """Rewind to the first frame; real-time pacing starts now."""
        self._i = 0
        self._passes = 0
        self._wall0 = time.monotonic()
        self._monitor = StreamMonitor(self._gap_s)

    def read(self, timeout: float) -> GloveFrame | None:
        """The next frame; in real time waits until it is due (None if that is more than
        ``timeout`` s away). Raises :class:`ReplayFinished` at the end unless ``loop``."""
        if self._i == len(self.times):
            if not self.loop:
                raise ReplayFinished(f"the replay of {self.path.name} has ended after "
                                     f"{len(self.times)} frames; start a new session to go on")
            self._i = 0
            self._passes += 1
        t = float(self.times[self._i]) + self._passes * self._pass_s
        if self.realtime:
            due = self._wall0 + t / self.speed
            wait = due - time.monotonic()
            if wait > timeout:
                time.sleep(max(0.0, timeout))
                return None
            if wait > 0:
                time.sleep(wait)
            t = due
        frame = GloveFrame(t, self.angles[self._i].copy())
        self._i += 1
        self._monitor.frame(t)
        return frame

    def reconnect(self) -> None:
        """A finished replay cannot come back: raises :class:`ReplayFinished` again."""
        raise ReplayFinished(f"the replay of {self.path.name} has ended")

    def status(self) -> GloveStatus:
        """Frames played, rate and gaps (of the recording's own time stamps)."""
        fig = self._monitor.figures(time.monotonic() if self.realtime else None)
        return GloveStatus(
            connected=self.loop or self._i < len(self.times), frames=fig.frames,
            packets_per_s=fig.packets_per_s, gaps=fig.gaps, longest_gap_s=fig.longest_gap_s,
            parse_errors=self.parse_errors, framing_errors=self.framing_errors,
            detail=f"{self.kind} {self.path.name} frame {self._i}/{len(self.times)}")

    def describe(self) -> str:
        """E.g. 'replay of kamboj2024_subject01.mat (mat, 144387 frames, virtual clock)'."""
        clock = f"real time x{self.speed:g}" if self.realtime else "virtual clock"
        return f"replay of {self.path.name} ({self.kind}, {len(self.times)} frames, {clock})"
