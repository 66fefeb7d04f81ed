"""The shipped (unverified) DK1 text parser, alone and behind the framer."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import hardware.dk1.parser as parser_module
from hardware.dk1.fake import _MANGLE_BYTES
from hardware.dk1.framer import SENSOR, Framer
from hardware.dk1.parser import FrameParser, TextFrameParser
from hardware.errors import ParseError
from hardware.source import N_JOINTS

angles = st.lists(st.floats(-2 * math.pi, 2 * math.pi), min_size=N_JOINTS, max_size=N_JOINTS)
quaternions = st.lists(st.floats(-1, 1), min_size=4, max_size=4)
PARSER = TextFrameParser()


def body(q=None, imu=(1.0, 0.0, 0.0, 0.0)) -> bytes:
    q = np.linspace(-1, 1, N_JOINTS) if q is None else q
    return TextFrameParser.encode(np.asarray(q), None if imu is None else np.asarray(imu))


def test_is_loudly_marked_unverified():
    assert PARSER.verified is False
    assert "UNVERIFIED" in PARSER.name
    assert "UNVERIFIED" in parser_module.__doc__
    assert isinstance(PARSER, FrameParser)


@settings(max_examples=300, deadline=None)
@given(angles, quaternions)
def test_round_trip(q, imu):
    packet = PARSER.parse(body(q, imu))
    assert packet.q.shape == (N_JOINTS,)
    np.testing.assert_allclose(packet.q, q, atol=1e-6)
    np.testing.assert_allclose(packet.imu, imu, atol=1e-6)


def test_documented_layout_order():
    raw = b"|".join(b";".join(b"%d.%d" % (f, j) for j in range(4)) for f in range(5))
    packet = PARSER.parse(raw + b":1;0;0;0")
    assert packet.q[0] == 0.0 and packet.q[3] == 0.3 and packet.q[4] == 1.0
    assert packet.q[19] == 4.3  # fifth finger, most distal link
    np.testing.assert_array_equal(packet.imu, [1, 0, 0, 0])


def test_imu_section_is_optional():
    assert PARSER.parse(body(imu=None)).imu is None


@pytest.mark.parametrize("bad, why", [
    (b"", "fingers"),
    (body().replace(b"|", b";", 1), "fingers"),
    (body().split(b":")[0] + b"|1;2;3;4", "fingers"),
    (body().replace(b";", b"", 1), "values"),
    (body().replace(b"0.", b"0x", 1), "not a number"),
    (body().replace(b"-1.000000", b"nan", 1), "not a number"),
    (body().replace(b"-1.000000", b"inf", 1), "not a number"),
    (body().replace(b"-1.000000", b" -1.0", 1), "not a number"),
    (body().replace(b"-1.000000", b"7.0", 1), "exceeds"),
    (body().replace(b"-1.000000", b"1e999", 1), "exceeds"),
    (body() + b":1;2", "sections"),
    (body().rsplit(b";", 1)[0], "IMU has 3"),
    (body().replace(b":1.000000", b":1e999"), "not finite"),
    ("é".encode() + body(), "not a number"),
])
def test_rejects_what_is_off_layout(bad, why):
    with pytest.raises(ParseError, match=why):
        PARSER.parse(bad)


@settings(max_examples=500, deadline=None)
@given(st.binary(max_size=300))
def test_any_bytes_parse_or_raise_parse_error(raw):
    try:
        packet = PARSER.parse(raw)
    except ParseError:
        return
    assert packet.q.shape == (N_JOINTS,) and np.all(np.abs(packet.q) <= 2 * math.pi)


@settings(max_examples=300, deadline=None)
@given(angles, st.lists(st.tuples(st.integers(min_value=0), st.sampled_from(_MANGLE_BYTES)),
                        min_size=1, max_size=3))
def test_mangled_packets_never_parse(q, hits):
    """The fake's "mangled" fault is always detected, so the tests can count it exactly."""
    raw = bytearray(body(q))
    for pos, byte in hits:
        raw[pos % len(raw)] = byte
    with pytest.raises(ParseError):
        PARSER.parse(bytes(raw))


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(angles, st.binary(max_size=40), st.booleans()), max_size=10),
       st.lists(st.integers(min_value=0), max_size=10))
def test_framer_and_parser_on_a_corrupted_stream(items, cuts):
    """Packets, some with random bytes written over them, with random garbage between:
    nothing but ParseError is raised, and every untouched packet comes out, in order."""
    stream, intact = b"", []
    for q, junk, corrupt in items:
        packet = b"[" + body(q) + b"]"
        if corrupt and junk:
            at = len(junk) % len(packet)
            packet = packet[:at] + junk + packet[at + len(junk):]
        else:
            intact.append(np.asarray(q))
        stream += junk + packet
    points = sorted({c % (len(stream) + 1) for c in cuts} | {0, len(stream)})
    framer, parsed = Framer(), []
    for a, b in zip(points, points[1:]):
        for frame in framer.feed(stream[a:b]):
            if frame.kind == SENSOR:
                try:
                    parsed.append(PARSER.parse(frame.body).q)
                except ParseError:
                    pass
    it = iter(parsed)
    assert all(any(np.allclose(p, q, atol=1e-6) for p in it) for q in intact)
