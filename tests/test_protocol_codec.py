"""Known answers and bad inputs for st3m.protocol (COBS, floats, encode, decode rules)."""

from __future__ import annotations

import math
import struct
import zlib

import pytest

from st3m.errors import St3mError
from st3m.protocol import (
    Arm,
    Command,
    DecodeCounters,
    Decoded,
    Decoder,
    ErrorKind,
    Status,
    Telemetry,
    cobs,
    decode_frame,
    encode,
    encode_body,
    f32_bits,
    f32_from_bits,
    frame_body,
)
from st3m.protocol import __all__ as public_names

CMD = Command((0.5, 0.5, 0.5), (0.0, 0.0))
TLM = Telemetry(1, (0.0, 0.0, -9.81), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), 2, 1, 0)


def _body(version=1, mtype=0x01, flags=0, seq=1, payload=bytes(20), crc=None):
    head = struct.pack("<BBBH", version, mtype, flags, seq) + payload
    return head + struct.pack("<I", zlib.crc32(head) if crc is None else crc)


def test_public_names_exist():
    import st3m.protocol as p

    for name in public_names:
        assert hasattr(p, name), name


# ----------------------------------------------------------------------- COBS


@pytest.mark.parametrize(
    "raw, enc",
    [
        (b"", b"\x01"),
        (b"\x00", b"\x01\x01"),
        (b"\x00\x00", b"\x01\x01\x01"),
        (b"\x11\x22\x00\x33", b"\x03\x11\x22\x02\x33"),
        (b"\x11\x22\x33\x44", b"\x05\x11\x22\x33\x44"),
        (b"\x11\x00\x00\x00", b"\x02\x11\x01\x01\x01"),
        (bytes(range(1, 255)), b"\xff" + bytes(range(1, 255))),
        (bytes(range(1, 256)), b"\xff" + bytes(range(1, 255)) + b"\x02\xff"),
        (bytes(range(1, 255)) + b"\x00", b"\xff" + bytes(range(1, 255)) + b"\x01\x01"),
        (b"\x00" + bytes(range(1, 256)), b"\x01\xff" + bytes(range(1, 255)) + b"\x02\xff"),
    ],
)
def test_cobs_known_answers(raw, enc):
    assert cobs.encode(raw) == enc
    assert cobs.decode(enc) == raw
    assert len(enc) <= cobs.max_encoded_len(len(raw))


@pytest.mark.parametrize(
    "bad", [b"\x05\x11\x22", b"\x03\x11\x00\x01", b"\x00", b"\x02\x11\x03\x22", b"\xff\x01"]
)
def test_cobs_rejects_invalid(bad):
    assert cobs.decode(bad) is None


# --------------------------------------------------------------------- floats


@pytest.mark.parametrize(
    "bits",
    [
        0x00000000,
        0x80000000,
        0x00000001,
        0x807FFFFF,
        0x3F800000,
        0x7F7FFFFF,
        0x7F800000,
        0xFF800000,
        0x7FC00000,
        0xFFC00001,
        0x7F800001,
        0x7FBFFFFF,
        0xFFFFFFFF,
        0x7FC12345,
    ],
)
def test_f32_bits_round_trip_exactly(bits):
    assert f32_bits(f32_from_bits(bits)) == bits


def test_f32_rounding_and_limits():
    assert f32_bits(0.1) == 0x3DCCCCCD
    assert f32_bits(-0.0) == 0x80000000
    assert f32_bits(math.inf) == 0x7F800000
    assert f32_from_bits(0x7F800001) != f32_from_bits(0x7F800001)  # a NaN
    assert math.isnan(f32_from_bits(0xFF800001)) and math.copysign(1.0, f32_from_bits(0xFF800001)) < 0
    # a double NaN whose payload lives only in the low bits stays a NaN, never inf
    low_payload_nan = struct.unpack("<d", struct.pack("<Q", 0x7FF0000000000001))[0]
    assert f32_bits(low_payload_nan) == 0x7FC00000
    with pytest.raises(OverflowError):
        f32_bits(1e39)


# --------------------------------------------------------------------- encode


def test_encode_known_frame():
    body = encode_body(CMD, 7)
    assert body[:5] == bytes([1, 1, 0, 7, 0])
    assert body[5:25] == struct.pack("<5f", 0.5, 0.5, 0.5, 0.0, 0.0)
    assert body[25:] == struct.pack("<I", zlib.crc32(body[:25]))
    frame = encode(CMD, 7)
    assert frame == frame_body(body) == cobs.encode(body) + b"\x00"
    assert frame.hex() == "0301010207010101023f0101023f0101023f0101010101010105ad6a498600"


@pytest.mark.parametrize(
    "msg, seq, match",
    [
        (CMD, -1, "sequence"),
        (CMD, 65536, "sequence"),
        (Command((0.5, 0.5), (0.0, 0.0)), 0, "3 values"),
        (Command((0.5, 0.5, 0.5), (0.0,)), 0, "2 values"),
        (Command((1e39, 0.5, 0.5), (0.0, 0.0)), 0, "binary32"),
        (Command(("a", 0.5, 0.5), (0.0, 0.0)), 0, "cannot encode"),
        (Arm(256), 0, "cannot encode"),
        (Arm(-1), 0, "cannot encode"),
        (Telemetry(2**32, (0.0,) * 3, (0.0,) * 3, (1.0, 0.0, 0.0, 0.0), 0, 0, 0), 0, "cannot encode"),
        (Telemetry(0, (0.0,) * 3, (0.0,) * 3, (1.0, 0.0, 0.0), 0, 0, 0), 0, "4 values"),
        (Telemetry(0, (0.0,) * 4, (0.0,) * 2, (1.0, 0.0, 0.0, 0.0), 0, 0, 0), 0, "3 values"),
        (Status(0, 0, 0, 0, 0, 65536, 0), 0, "cannot encode"),
        ("COMMAND", 0, "expected Command"),
    ],
)
def test_encode_rejects_bad_fields(msg, seq, match):
    with pytest.raises(St3mError, match=match):
        encode(msg, seq)


def test_encode_keeps_out_of_range_values_for_the_firmware_to_judge():
    msg = Command((-1.0, 7.0, math.inf), (math.nan, 100.0))
    (d,) = Decoder().feed(encode(msg, 3))
    assert d.message.throttle == (-1.0, 7.0, math.inf)
    assert math.isnan(d.message.tilt[0]) and d.message.tilt[1] == 100.0
    (a,) = Decoder().feed(encode(Arm(9), 3))
    assert a.message == Arm(9)


# --------------------------------------------------------------- decode rules


@pytest.mark.parametrize(
    "run, kind",
    [
        (b"\x05\x11", ErrorKind.COBS),
        (cobs.encode(b""), ErrorKind.LENGTH),
        (cobs.encode(bytes(range(1, 9))), ErrorKind.LENGTH),
        (cobs.encode(_body(crc=0)), ErrorKind.CRC),
        (cobs.encode(_body(version=2)), ErrorKind.VERSION),
        (cobs.encode(_body(flags=2)), ErrorKind.FLAGS),
        (cobs.encode(_body(flags=1)), ErrorKind.LENGTH),  # AUTH without its 16-byte trailer
        (cobs.encode(_body(mtype=0x06)), ErrorKind.TYPE),
        (cobs.encode(_body(payload=bytes(19))), ErrorKind.LENGTH),
        (cobs.encode(_body(mtype=0x81, payload=bytes(20))), ErrorKind.LENGTH),
        (b"\x01" * 107, ErrorKind.OVERSIZE),
    ],
)
def test_decode_frame_kinds(run, kind):
    assert decode_frame(run) is kind


@pytest.mark.parametrize(
    "body, kind",
    [
        # CRC before everything else: a corrupt frame is a CRC error whatever its header says
        (_body(version=2, flags=2, mtype=0x06, payload=bytes(3), crc=1), ErrorKind.CRC),
        (_body(version=2, flags=2, mtype=0x06, payload=bytes(3)), ErrorKind.VERSION),
        (_body(flags=2, mtype=0x06, payload=bytes(3)), ErrorKind.FLAGS),
        (_body(mtype=0x06, payload=bytes(3)), ErrorKind.TYPE),
    ],
)
def test_fault_order_is_crc_version_flags_type_length(body, kind):
    assert decode_frame(cobs.encode(body)) is kind


def test_good_frame_decodes_via_decode_frame():
    d = decode_frame(encode(TLM, 99)[:-1])
    assert (
        isinstance(d, Decoded)
        and d.seq == 99
        and d.message
        == TLM.__class__(
            **{
                "time_us": 1,
                "accel": (0.0, 0.0, f32_from_bits(f32_bits(-9.81))),
                "gyro": (0.0, 0.0, 0.0),
                "quat": (1.0, 0.0, 0.0, 0.0),
                "last_cmd_seq": 2,
                "state": 1,
                "flags": 0,
            }
        )
    )


def test_decoder_counts_each_kind_and_recovers():
    frame = encode(CMD, 5)
    stream = (
        b"\x00\x00"  # empty runs: ignored
        + frame_body(_body(crc=0))
        + frame_body(_body(version=0))
        + frame_body(_body(flags=0x80))
        + frame_body(_body(mtype=0xFF))
        + frame_body(_body(payload=bytes(21)))
        + b"\x07\x01\x00"
        + b"\x22" * 130
        + b"\x00"
        + frame
    )
    dec = Decoder()
    items = dec.feed_events(stream)
    assert items[:-1] == [
        ErrorKind.CRC,
        ErrorKind.VERSION,
        ErrorKind.FLAGS,
        ErrorKind.TYPE,
        ErrorKind.LENGTH,
        ErrorKind.COBS,
        ErrorKind.OVERSIZE,
    ]
    assert items[-1] == Decoded(5, CMD)
    assert dec.counters == DecodeCounters(
        frames_ok=1,
        crc_errors=1,
        length_errors=1,
        type_errors=1,
        version_errors=1,
        flag_errors=1,
        cobs_errors=1,
        oversize_errors=1,
    )
    assert dec.counters.framing_errors == 6
    assert dec.counters.count(ErrorKind.CRC) == 1


def test_decoder_memory_is_bounded_and_oversize_counts_once():
    dec = Decoder()
    for _ in range(1000):
        assert dec.feed(b"\x11" * 1000) == []
        assert len(dec._pending) <= 106
    assert dec.counters.oversize_errors == 1
    assert dec.feed(b"\x00" + encode(CMD, 1)) == [Decoded(1, CMD)]
    assert dec.counters.oversize_errors == 1


def test_decoder_accepts_bytearray_and_memoryview_and_reset_drops_partial():
    frame = encode(CMD, 2)
    dec = Decoder()
    assert dec.feed(bytearray(frame[:10])) == []
    dec.reset()
    assert dec.feed(memoryview(frame)) == [Decoded(2, CMD)]
    assert dec.counters.frames_ok == 1 and dec.counters.framing_errors == 0


def test_decoding_does_not_depend_on_earlier_frames():
    frames = [encode(CMD, s) for s in (0, 1, 0xFFFF, 0)]
    dec = Decoder()
    assert [d.seq for d in dec.feed(b"".join(frames))] == [0, 1, 0xFFFF, 0]
