"""The byte framer: resynchronisation, length cap, counts, and (hypothesis) that on any stream
it raises nothing and delivers every intact frame in order."""
from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from core.errors import ConfigError
from hardware.dk1.framer import REPLY, SENSOR, Frame, Framer

MAX_LEN = 64  # small, so that random garbage often makes overlong frames

bodies = st.binary(max_size=MAX_LEN - 2).map(lambda b: b.translate(None, b"[]{}"))
intact_frames = st.tuples(st.sampled_from([SENSOR, REPLY]), bodies).map(lambda kb: Frame(*kb))
garbage = st.binary(max_size=3 * MAX_LEN)  # may hold brackets of any kind


def wire(frame: Frame) -> bytes:
    return (b"[%s]" if frame.kind == SENSOR else b"{%s}") % frame.body


def chunked(data: bytes, cuts: list[int]) -> list[bytes]:
    points = sorted({c % (len(data) + 1) for c in cuts} | {0, len(data)})
    return [data[a:b] for a, b in zip(points, points[1:])]


def feed_all(framer: Framer, chunks: list[bytes]) -> list[Frame]:
    out = []
    for chunk in chunks:
        out += framer.feed(chunk)
    return out


def is_subsequence(wanted: list[Frame], got: list[Frame]) -> bool:
    it = iter(got)
    return all(any(g == w for g in it) for w in wanted)


@settings(max_examples=400, deadline=None)
@given(st.lists(st.tuples(garbage, intact_frames), max_size=12), garbage,
       st.lists(st.integers(min_value=0), max_size=20))
def test_every_intact_frame_survives_any_garbage(pairs, tail, cuts):
    stream = b"".join(g + wire(f) for g, f in pairs) + tail
    framer = Framer(MAX_LEN)
    got = feed_all(framer, chunked(stream, cuts))  # must not raise
    intact = [f for _, f in pairs]
    assert is_subsequence(intact, got)
    assert framer.counts.frames == len(got)
    assert all(len(f.body) + 2 <= MAX_LEN and not set(f.body) & set(b"[]{}") for f in got)


@settings(max_examples=200, deadline=None)
@given(st.lists(intact_frames, max_size=20), st.lists(st.integers(min_value=0), max_size=20))
def test_clean_stream_is_delivered_exactly(frames, cuts):
    framer = Framer(MAX_LEN)
    got = feed_all(framer, chunked(b"".join(wire(f) for f in frames), cuts))
    assert got == frames
    assert framer.counts.errors == 0 and framer.counts.stray_bytes == 0


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=4 * MAX_LEN), st.lists(st.integers(min_value=0), max_size=20))
def test_chunking_changes_nothing(stream, cuts):
    whole, pieces = Framer(MAX_LEN), Framer(MAX_LEN)
    assert whole.feed(stream) == feed_all(pieces, chunked(stream, cuts))
    assert whole.counts == pieces.counts


def test_stray_bytes_are_skipped_and_counted():
    framer = Framer()
    assert framer.feed(b"xx[1;2]yy{ok}") == [Frame(SENSOR, b"1;2"), Frame(REPLY, b"ok")]
    assert framer.counts.stray_bytes == 4


def test_whitespace_between_frames_is_not_stray():
    framer = Framer()
    assert len(framer.feed(b"[a]\r\n[b] \t")) == 2
    assert framer.counts.stray_bytes == 0


def test_a_new_opening_bracket_ends_a_truncated_frame():
    framer = Framer()
    assert framer.feed(b"[1;2;3") == []
    assert framer.feed(b"[4;5]") == [Frame(SENSOR, b"4;5")]
    assert framer.counts.truncated == 1


def test_length_cap_drops_the_frame_and_its_tail_but_not_the_next():
    framer = Framer(max_len=16)
    assert framer.feed(b"[" + b"a" * 20 + b"]zz[ok]") == [Frame(SENSOR, b"ok")]
    assert framer.counts.overlong == 1
    assert framer.counts.stray_bytes == 0  # the tail belongs to the overlong frame


def test_a_frame_of_exactly_max_len_is_kept():
    framer = Framer(max_len=16)
    assert framer.feed(b"[" + b"a" * 14 + b"]") == [Frame(SENSOR, b"a" * 14)]


def test_wrong_closing_bracket_drops_the_frame():
    framer = Framer()
    assert framer.feed(b"[abc}[ok]") == [Frame(SENSOR, b"ok")]
    assert framer.counts.mismatched == 1


def test_reset_forgets_a_partial_frame():
    framer = Framer()
    framer.feed(b"[half")
    framer.reset()
    assert framer.feed(b"rest]") == []


def test_absurd_cap_is_a_config_error():
    with pytest.raises(ConfigError, match="glove.dk1.max_frame_len"):
        Framer(max_len=1)
