"""The DK1 driver end to end against the fake DK1 on a pseudo-terminal."""
from __future__ import annotations

import os
import threading
import time
import tty
from types import SimpleNamespace

import numpy as np
import pytest

from core.errors import ConfigError
from hardware.dk1 import driver as driver_module
from hardware.dk1.driver import DK1Frame, DK1Source, find_ports
from hardware.dk1.fake import INTACT, TRUNCATED, FakeDK1, FakeFaults
from hardware.errors import GloveNotFound
from hardware.replay import ReplaySource
from hardware.source import GloveDisconnected


def drain(source, quiet_s=0.5, limit_s=60.0):
    """Read frames until none comes for ``quiet_s``; returns (frames, seen-at times)."""
    frames, seen = [], []
    deadline = time.monotonic() + limit_s
    while time.monotonic() < deadline:
        frame = source.read(quiet_s)
        if frame is None:
            break
        frames.append(frame)
        seen.append(time.monotonic())
    return frames, seen


def wait_for(condition, limit_s=30.0):
    deadline = time.monotonic() + limit_s
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.01)


def assert_same_angles(frames, sent):
    assert len(frames) == len(sent)
    np.testing.assert_allclose(np.array([f.q for f in frames]), np.array([s.q for s in sent]),
                               atol=1e-6)


def test_10000_frames_with_5_percent_corrupted():
    n, rate = 10_000, 2000.0  # 20 x the glove's rate keeps the test at about 5 s
    faults = FakeFaults(truncate_rate=0.025, mangle_rate=0.025, garbage_rate=0.05)
    with FakeDK1(rate_hz=rate, faults=faults, keep_log=True, limit=n, seed=7) as fake:
        source = DK1Source(fake.path, mode="stream")
        source.start()
        try:
            wait_for(lambda: fake.sent == n)
            frames, _ = drain(source)
            status = source.status()
        finally:
            source.stop()
    counts = fake.counts
    assert counts.intact + counts.truncated + counts.mangled == n
    assert 400 <= counts.truncated + counts.mangled <= 600  # 5 %, within 4.5 sigma
    assert counts.garbage_bytes > 0
    # every intact frame arrived, in order; the corrupted ones were counted, none delivered
    assert_same_angles(frames, [s for s in fake.log if s.kind == INTACT])
    assert status.parse_errors == counts.mangled
    # a truncated frame shows only when the next one starts: the very last cannot be seen
    assert status.framing_errors == counts.truncated - (fake.log[-1].kind == TRUNCATED)
    assert status.stray_bytes == counts.garbage_bytes
    assert status.frames == len(frames) and status.dropped == 0
    assert all(isinstance(f, DK1Frame) and f.imu is not None for f in frames)
    # the rate holds: frames arrive at the rate they were sent
    stamps = np.array([f.t for f in frames])
    assert np.all(np.diff(stamps) >= 0)
    sent_t = [s.t for s in fake.log if s.kind == INTACT]
    sent_rate = (len(sent_t) - 1) / (sent_t[-1] - sent_t[0])
    received_rate = (len(stamps) - 1) / (stamps[-1] - stamps[0])
    assert received_rate == pytest.approx(sent_rate, rel=0.02)
    assert sent_rate > 0.5 * rate * (1 - 0.05)


def test_disconnect_and_reconnect_lose_no_frame_sent_while_connected():
    with FakeDK1(rate_hz=200.0, keep_log=True, limit=400) as fake:
        source = DK1Source(fake.path, mode="stream", backoff_s=(0.05, 0.2),
                           reconnect_timeout_s=10.0)
        source.start()
        received, disconnects = [], []

        def consume():
            while len(received) < 400:
                try:
                    frame = source.read(2.0)
                except GloveDisconnected as e:
                    disconnects.append((len(received), time.monotonic(), str(e)))
                    source.reconnect()
                    continue
                if frame is None:
                    return
                received.append(frame)

        consumer = threading.Thread(target=consume)
        consumer.start()
        wait_for(lambda: fake.sent >= 100)
        fake.disconnect(down_s=0.4)
        consumer.join(timeout=30)
        status = source.status()
        source.stop()
    assert not consumer.is_alive()
    assert fake.counts.undelivered_bytes == 0 and fake.counts.disconnects == 1
    assert len(disconnects) == 1 and "check the USB cable" in disconnects[0][2]
    # before the exception the consumer had every frame written before the unplug
    unplugged_at = next(t for t, kind in fake.events if kind == "disconnect")
    assert disconnects[0][0] == sum(s.t < unplugged_at for s in fake.log)
    assert_same_angles(received, fake.log)
    assert fake.sent == 400 and all(s.kind == INTACT for s in fake.log)
    assert status.connected and status.disconnects == 1
    assert status.longest_gap_s >= 0.4


def test_watchdog_declares_a_silent_glove_lost_and_it_comes_back():
    with FakeDK1(rate_hz=200.0, keep_log=True) as fake:
        source = DK1Source(fake.path, mode="stream", watchdog_s=0.3, backoff_s=(0.05, 0.1))
        source.start()
        try:
            wait_for(lambda: fake.sent >= 40)
            fake.stall(1.0)
            frames = []
            with pytest.raises(GloveDisconnected, match="no packet .* for 0.3 s"):
                while True:
                    frame = source.read(5.0)
                    assert frame is not None
                    frames.append(frame)
            lost_at = time.monotonic()
            assert 0.3 <= lost_at - frames[-1].t < 0.6
            assert not source.status().connected
            source.reconnect()  # retries until the stall is over
            assert source.read(2.0) is not None
            assert source.status().connected and source.status().disconnects == 1
        finally:
            source.stop()


def test_the_first_packet_may_take_the_probe_time_later_gaps_only_the_watchdog():
    """A glove that answered the probe but never streams (a poll-only firmware asked to
    stream) is lost after probe_timeout (0.8 s), not after the shorter watchdog (0.2 s): the
    start of a stream is not a loss. Once packets flow, a stall is lost after the watchdog."""
    with FakeDK1(streaming=False) as fake:
        source = DK1Source(fake.path, mode="stream", watchdog_s=0.2, probe_timeout=0.8)
        source.start()
        started = time.monotonic()
        try:
            with pytest.raises(GloveDisconnected, match="no packet"):
                source.read(5.0)
            assert time.monotonic() - started >= 0.8 - 0.02
        finally:
            source.stop()
    with FakeDK1(rate_hz=200.0) as fake:
        source = DK1Source(fake.path, mode="stream", watchdog_s=0.2, probe_timeout=0.8)
        source.start()
        try:
            last = source.read(2.0)
            fake.stall(2.0)
            with pytest.raises(GloveDisconnected, match="no packet .* for 0.2 s"):
                while True:
                    last = source.read(5.0)
            assert time.monotonic() - last.t < 0.2 + 0.3
        finally:
            source.stop()


def test_auto_mode_falls_back_to_polling():
    with FakeDK1(streaming=False, keep_log=True) as fake:
        source = DK1Source(fake.path, mode="auto", probe_timeout=0.3, poll_hz=100.0)
        source.start()
        try:
            assert source.mode_in_use == "poll"
            t0 = time.monotonic()
            frames = []
            while time.monotonic() - t0 < 1.0:
                frame = source.read(0.5)
                assert frame is not None
                frames.append(frame)
            assert 70 <= len(frames) <= 130
            assert 70 <= source.status().packets_per_s <= 130
        finally:
            source.stop()
    assert_same_angles(frames, fake.log[:len(frames)])


def test_stop_sends_stream_off():
    with FakeDK1() as fake:
        source = DK1Source(fake.path, mode="stream")
        source.start()
        assert source.read(1.0) is not None
        assert fake.streaming
        source.stop()
        wait_for(lambda: not fake.streaming, limit_s=2.0)
        source.stop()  # twice is fine


def test_a_port_that_does_not_answer_the_probe_is_not_a_dk1():
    master, slave = os.openpty()
    tty.setraw(slave)
    try:
        source = DK1Source(os.ttyname(slave), probe_timeout=0.2)
        with pytest.raises(GloveNotFound, match=r"did not answer the \{I\} probe"):
            source.start()
    finally:
        os.close(master)
        os.close(slave)


def test_a_missing_port_says_so():
    with pytest.raises(GloveNotFound, match="does not exist"):
        DK1Source("/dev/does-not-exist-dk1").start()


def test_discovery_by_usb_id(monkeypatch):
    with FakeDK1() as fake:
        ports = [SimpleNamespace(device="/dev/ttyS0", vid=None, pid=None),
                 SimpleNamespace(device=fake.path, vid=0x04D8, pid=0xEF44)]
        monkeypatch.setattr(driver_module.list_ports, "comports", lambda: ports)
        assert find_ports() == [fake.path]
        source = DK1Source()
        source.start()
        try:
            assert source.device_path == fake.path and source.device_id == fake.device_id
            assert source.read(1.0) is not None
        finally:
            source.stop()
        with pytest.raises(GloveNotFound, match="no serial port with USB id 1234:5678"):
            DK1Source(usb_ids=["1234:5678"]).start()


@pytest.mark.parametrize("kwargs, key", [
    ({"usb_ids": ["zz"]}, "usb_ids"), ({"mode": "fast"}, "mode"),
    ({"watchdog_s": 0}, "watchdog_s"), ({"parser": object()}, "parser"),
])
def test_bad_settings_name_their_key(kwargs, key):
    with pytest.raises(ConfigError, match=f"glove.dk1.{key}"):
        DK1Source("/dev/null", **kwargs)


def test_raw_recording_replays_to_the_same_frames(tmp_path):
    capture = tmp_path / "capture.dk1raw"
    faults = FakeFaults(mangle_rate=0.05, truncate_rate=0.05, garbage_rate=0.1)
    with FakeDK1(rate_hz=500.0, faults=faults, limit=500) as fake:
        source = DK1Source(fake.path, mode="stream", record_path=capture)
        source.start()
        wait_for(lambda: fake.sent == 500)
        frames, _ = drain(source)
        status = source.status()
        source.stop()
    replay = ReplaySource(capture)
    assert len(replay.times) == len(frames) > 400
    np.testing.assert_allclose(replay.angles, [f.q for f in frames])
    np.testing.assert_allclose(replay.times, [f.t - frames[0].t for f in frames], atol=1e-9)
    assert replay.parse_errors == status.parse_errors > 0
    assert replay.framing_errors == status.framing_errors > 0
    assert replay.describe().startswith("replay of capture.dk1raw (dk1raw, ")


@pytest.mark.parametrize("table, message", [
    ({"watchdog": 1.0}, "unknown key 'glove.dk1.watchdog'"),
    ({"watchdog_s": "fast"}, "'glove.dk1.watchdog_s' must be a finite number"),
    ({"watchdog_s": 0}, "'glove.dk1.watchdog_s' must be a positive number"),
    ({"backoff_s": [0.1]}, "'glove.dk1.backoff_s' must be a list of 2 numbers"),
])
def test_from_config_names_the_bad_key(table, message):
    with pytest.raises(ConfigError, match=message):
        DK1Source.from_config(table, "glove.dk1")


def test_from_config_builds_a_working_source():
    with FakeDK1() as fake:
        source = DK1Source.from_config({"port": fake.path, "mode": "stream",
                                        "backoff_s": [0.1, 1.0]}, "glove.dk1")
        source.start()
        try:
            assert source.backoff_s == (0.1, 1.0) and source.read(1.0) is not None
        finally:
            source.stop()


def test_every_candidate_port_is_tried_and_each_failure_reported(monkeypatch):
    master, slave = os.openpty()
    tty.setraw(slave)
    silent = os.ttyname(slave)
    try:
        with FakeDK1() as fake:
            ports = [SimpleNamespace(device=p, vid=0x04D8, pid=0xEF44)
                     for p in (silent, fake.path)]
            monkeypatch.setattr(driver_module.list_ports, "comports", lambda: ports)
            source = DK1Source(probe_timeout=0.2)
            source.start()
            assert source.device_path == fake.path  # the silent port was skipped
            source.stop()
            ports[1] = SimpleNamespace(device="/dev/does-not-exist-dk1", vid=0x04D8, pid=0xEF44)
            with pytest.raises(GloveNotFound) as failure:
                DK1Source(probe_timeout=0.2).start()
            message = str(failure.value)
            assert f"{silent} did not answer" in message and "does not exist" in message
    finally:
        os.close(master)
        os.close(slave)


def test_the_description_records_id_port_mode_and_constants():
    with FakeDK1(rate_hz=100.0) as fake:
        source = DK1Source(fake.path, mode="stream")
        source.start()
        try:
            assert source.describe() == (f"SenseGlove DK1 {fake.device_id} on {fake.path}, stream "
                                         f"mode, parser {source.parser.name}, constants "
                                         f"{fake.constants!r}")
        finally:
            source.stop()
    with FakeDK1(rate_hz=100.0) as fake:
        fake.constants = ""  # a firmware that ignores {C}: still connects, and says so
        source = DK1Source(fake.path, mode="stream")
        source.start()
        try:
            assert source.describe().endswith("no answer to {C}")
            assert source.read(2.0) is not None
        finally:
            source.stop()
