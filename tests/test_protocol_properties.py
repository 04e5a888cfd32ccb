"""Property tests of the Python codec (hypothesis).

Hypothesis searches the input space (any float bit pattern, any seq, any
garbage, any chunking) and shrinks a failure to a minimal example, which
hand-picked cases cannot do for a parser that must never turn noise into a
motor command.
"""

from __future__ import annotations

import itertools

import protocol_vectors as V
from hypothesis import given, settings
from hypothesis import strategies as st

from st3m.protocol import (
    Arm,
    Command,
    Decoded,
    Decoder,
    Status,
    Telemetry,
    encode,
    f32_from_bits,
)

u8 = st.integers(0, 0xFF)
u16 = st.integers(0, 0xFFFF)
u32 = st.integers(0, 0xFFFFFFFF)
# any binary32 value, NaN payloads and signalling NaNs included
f32 = st.one_of(st.floats(width=32), u32.map(f32_from_bits))


def _t(n):
    return st.tuples(*([f32] * n))


messages = st.one_of(
    st.builds(Command, _t(3), _t(2)),
    st.builds(Arm, u8),
    st.builds(Telemetry, u32, _t(3), _t(3), _t(4), u16, u8, u8),
    st.builds(Status, u32, u32, u32, u32, u32, u16, u16),
)


def _same(a: Decoded, seq: int, msg) -> bool:
    return (
        a.seq == seq and type(a.message) is type(msg) and V.message_words(a.message) == V.message_words(msg)
    )


def _no_message(data: bytes) -> bool:
    return Decoder().feed(data + b"\x00") == []


@settings(max_examples=500, deadline=None)
@given(messages, u16)
def test_round_trip_every_message(msg, seq):
    frame = encode(msg, seq)
    assert frame[-1] == 0 and 0 not in frame[:-1]
    (d,) = Decoder().feed(frame)
    assert _same(d, seq, msg)
    assert encode(d.message, d.seq) == frame


@settings(max_examples=300, deadline=None)
@given(messages, u16, st.data())
def test_single_bit_errors_are_detected(msg, seq, data):
    frame = bytearray(encode(msg, seq))
    bit = data.draw(st.integers(0, len(frame) * 8 - 1))
    frame[bit // 8] ^= 1 << (bit % 8)
    assert _no_message(bytes(frame))


@settings(max_examples=300, deadline=None)
@given(messages, u16, st.data())
def test_double_bit_errors_are_detected(msg, seq, data):
    frame = bytearray(encode(msg, seq))
    n = len(frame) * 8
    a = data.draw(st.integers(0, n - 1))
    b = data.draw(st.integers(0, n - 1).filter(lambda x: x != a))
    for bit in (a, b):
        frame[bit // 8] ^= 1 << (bit % 8)
    assert _no_message(bytes(frame))


def test_every_single_bit_error_of_every_vector_is_detected():
    for g in V.load_vectors()["good"]:
        frame = bytes.fromhex(g["frame"])
        for bit in range(len(frame) * 8):
            f = bytearray(frame)
            f[bit // 8] ^= 1 << (bit % 8)
            assert _no_message(bytes(f)), (g["name"], bit)


def test_every_double_bit_error_of_a_command_frame_is_detected():
    frame = bytes.fromhex(next(g for g in V.load_vectors()["good"] if g["name"] == "command_hover")["frame"])
    n = len(frame) * 8
    for a, b in itertools.combinations(range(n), 2):
        f = bytearray(frame)
        f[a // 8] ^= 1 << (a % 8)
        f[b // 8] ^= 1 << (b % 8)
        assert _no_message(bytes(f)), (a, b)


@settings(max_examples=500, deadline=None)
@given(st.binary(max_size=300), messages, u16)
def test_garbage_prefix_is_skipped_at_the_next_delimiter(garbage, msg, seq):
    out = Decoder().feed(garbage + b"\x00" + encode(msg, seq))
    assert out and _same(out[-1], seq, msg)


@settings(max_examples=500, deadline=None)
@given(st.binary(max_size=300), messages, u16)
def test_garbage_without_delimiter_costs_at_most_the_next_frame(garbage, msg, seq):
    frame = encode(msg, seq)
    out = Decoder().feed(garbage + frame + frame)
    assert out and _same(out[-1], seq, msg)


@st.composite
def streams(draw):
    parts = []
    for _ in range(draw(st.integers(1, 12))):
        if draw(st.booleans()):
            parts.append(encode(draw(messages), draw(u16)))
        else:
            parts.append(draw(st.binary(max_size=80)))
    return b"".join(parts)


@settings(max_examples=300, deadline=None)
@given(streams(), st.data())
def test_random_chunking_changes_nothing(stream, data):
    whole = Decoder()
    want = whole.feed_events(stream)
    cuts = sorted(data.draw(st.lists(st.integers(0, len(stream)), max_size=20)))
    chunked = Decoder()
    got = []
    for lo, hi in itertools.pairwise([0, *cuts, len(stream)]):
        got += chunked.feed_events(stream[lo:hi])
    assert [str(e) if not isinstance(e, Decoded) else (e.seq, V.message_words(e.message)) for e in got] == [
        str(e) if not isinstance(e, Decoded) else (e.seq, V.message_words(e.message)) for e in want
    ]
    assert chunked.counters == whole.counters
