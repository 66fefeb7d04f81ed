"""Joint angles in from LSL (a live stream on this machine) and from an XDF recording."""
from __future__ import annotations

import struct
import threading
import time
import uuid

import numpy as np
import pytest

from hardware.errors import ReplayError
from hardware.lsl_source import LslGloveSource, LslStreamError
from hardware.replay import ReplaySource
from hardware.source import GloveDisconnected

pytest.importorskip("pylsl", reason="the lsl extra is not installed: pip install -e .[lsl]")


@pytest.fixture(scope="module")
def lsl():
    from hardware.lsl_config import load_pylsl

    return load_pylsl("machine")


def outlet(lsl, channels=20, rate=100.0, fmt=None):
    name = f"hand-{uuid.uuid4().hex[:8]}"
    info = lsl.StreamInfo(name, "MoCap", channels, rate, fmt or lsl.cf_double64, name)
    return name, lsl.StreamOutlet(info)


def test_frames_arrive_with_their_values_and_stamps(lsl):
    name, out = outlet(lsl)
    src = LslGloveSource(name, resolve_timeout_s=5)
    src.start()
    assert src.describe() == f"LSL stream {name}"
    sent = np.random.default_rng(1).uniform(-0.5, 1.5, (50, 20))
    base = lsl.local_clock()
    stamps = base + 0.01 * np.arange(50)
    connected = threading.Event()

    def push():  # until the inlet has caught on: LSL delivers what is pushed after it connects
        while not connected.is_set():
            out.push_sample(np.zeros(20), base - 1.0)
            time.sleep(0.01)
        for q, t in zip(sent, stamps):
            out.push_sample(q, t)

    pusher = threading.Thread(target=push)
    pusher.start()
    frames = []
    deadline = time.monotonic() + 20
    while len(frames) < 50 and time.monotonic() < deadline:
        f = src.read(0.5)
        if f is not None:
            connected.set()
            if f.t >= base - 0.5:
                frames.append(f)
    connected.set()
    pusher.join()
    assert len(frames) == 50
    np.testing.assert_array_equal(np.array([f.q for f in frames]), sent)
    # the same machine: the clock correction is (near) zero, the stamps are the pushed ones
    np.testing.assert_allclose([f.t for f in frames], stamps, atol=1e-3)
    assert src.status().connected and src.status().frames >= 50
    del out  # the publisher goes away: the glove is lost
    with pytest.raises(GloveDisconnected):
        for _ in range(100):
            src.read(0.1)
    src.stop()


@pytest.mark.parametrize("channels, rate, fmt, message", [
    (19, 100.0, None, "has 19 channels; the glove needs 20 joint angles"),
    (20, 250.0, None, "runs at 250 Hz; the game counts samples at 100 Hz"),
    (20, 0.0, None, "has an irregular rate"),
    (20, 100.0, "string", "carries strings"),
])
def test_a_stream_that_does_not_fit_is_refused_with_what_to_change(lsl, channels, rate, fmt, message):
    name, out = outlet(lsl, channels, rate, lsl.cf_string if fmt == "string" else None)
    with pytest.raises(LslStreamError, match=message):
        LslGloveSource(name, resolve_timeout_s=5).start()
    del out


def test_a_stream_not_found_says_so(lsl):
    with pytest.raises(LslStreamError, match="no LSL stream named 'nobody-here' found within 0.5 s"):
        LslGloveSource("nobody-here", resolve_timeout_s=0.5).start()


# --- XDF ---------------------------------------------------------------------------------------

def _chunk(tag: int, body: bytes) -> bytes:
    n = len(body) + 2
    return struct.pack("<BI", 4, n) + struct.pack("<H", tag) + body


def write_xdf(path, streams):
    """A minimal XDF file (the format LabRecorder writes): ``streams`` is a list of
    (name, rate, time stamps, samples (T, n) float64)."""
    out = b"XDF:" + _chunk(1, b"<?xml version='1.0'?><info><version>1.0</version></info>")
    for sid, (name, rate, t, x) in enumerate(streams, start=1):
        head = (f"<?xml version='1.0'?><info><name>{name}</name><type>MoCap</type>"
                f"<channel_count>{x.shape[1]}</channel_count><nominal_srate>{rate}</nominal_srate>"
                "<channel_format>double64</channel_format></info>").encode()
        out += _chunk(2, struct.pack("<I", sid) + head)
        body = struct.pack("<I", sid) + struct.pack("<BI", 4, len(t))
        for ts, row in zip(t, x):
            body += struct.pack("<B", 8) + struct.pack("<d", ts) + row.astype("<f8").tobytes()
        out += _chunk(3, body)
        foot = (f"<?xml version='1.0'?><info><first_timestamp>{t[0]}</first_timestamp>"
                f"<last_timestamp>{t[-1]}</last_timestamp><sample_count>{len(t)}</sample_count></info>").encode()
        out += _chunk(6, struct.pack("<I", sid) + foot)
    path.write_bytes(out)


def test_an_xdf_recording_plays_as_the_glove(tmp_path):
    pytest.importorskip("pyxdf", reason="pyxdf (extra lsl) is not installed")
    rng = np.random.default_rng(2)
    t = 1000.0 + 0.01 * np.arange(200)
    q = rng.uniform(-1, 1, (200, 20))
    markers = rng.uniform(0, 1, (5, 3))
    path = tmp_path / "rec.xdf"
    write_xdf(path, [("EMG", 100.0, 1000.0 + np.arange(5.0), markers), ("Hand", 100.0, t, q)])
    src = ReplaySource(path)
    assert src.kind == "xdf" and len(src.times) == 200
    frames = [src.read(0.1) for _ in range(200)]
    np.testing.assert_array_equal(np.array([f.q for f in frames]), q)
    np.testing.assert_allclose([f.t for f in frames], t - t[0], atol=1e-9)
    assert ReplaySource(path, stream="Hand").kind == "xdf"


def test_an_xdf_stream_that_does_not_fit_is_refused(tmp_path):
    pytest.importorskip("pyxdf", reason="pyxdf (extra lsl) is not installed")
    t = 0.01 * np.arange(50)
    path = tmp_path / "bad.xdf"
    write_xdf(path, [("Hand19", 100.0, t, np.zeros((50, 19))), ("Hand250", 250.0, t, np.zeros((50, 20)))])
    with pytest.raises(LslStreamError, match="'Hand250' runs at 250 Hz"):
        ReplaySource(path)
    with pytest.raises(LslStreamError, match="'Hand19' has 19 channels"):
        ReplaySource(path, stream="Hand19")
    with pytest.raises(ReplayError, match="no stream named 'Glove'; it holds 'Hand19' \\(19 channels, 100 Hz\\)"):
        ReplaySource(path, stream="Glove")
