"""The C parser (host build of the firmware core, via ctypes) and the Python
decoder agree: on every vector, byte offset for byte offset, and on a large
random corpus of valid frames mixed with garbage, bit flips, truncations,
long runs and well-formed frames with a bad header."""

from __future__ import annotations

import random
import struct
import zlib

import protocol_vectors as V
import pytest

from st3m.protocol import (
    Arm,
    Command,
    Decoded,
    Decoder,
    Status,
    Telemetry,
    encode,
    f32_from_bits,
    frame_body,
    frame_len,
)

c_codec = pytest.importorskip("st3m.protocol.c_codec")

VEC = V.load_vectors()


def _key(item):
    if isinstance(item, Decoded):
        return ("message", item.seq, type(item.message).__name__, tuple(V.message_words(item.message)))
    return (str(item),)


def _py_events_bytewise(data: bytes):
    dec = Decoder()
    out = [(i, _key(e)) for i in range(len(data)) for e in dec.feed_events(data[i : i + 1])]
    return out, dec.counters.as_dict()


def _c_events(data: bytes):
    p = c_codec.CParser()
    out = [(at, _key(e)) for at, e in p.feed_events(data)]
    return out, p.counters, p.framing_errors


@pytest.mark.parametrize("stream", VEC["streams"], ids=lambda s: s["name"])
def test_c_and_python_agree_on_every_stream_vector(stream):
    data = b"".join(bytes.fromhex(c) for c in stream["chunks"])
    py, py_counters = _py_events_bytewise(data)
    c, c_counters, framing = _c_events(data)
    assert c == py
    assert c_counters == py_counters == stream["counters"]
    assert framing == sum(v for k, v in c_counters.items() if k not in ("frames_ok", "crc_errors"))


@pytest.mark.parametrize("good", VEC["good"], ids=lambda g: g["name"])
def test_c_encoder_reproduces_every_good_vector(good):
    msg = V.message_from_fields(good["type"], good["fields"])
    frame = bytes.fromhex(good["frame"])
    assert c_codec.c_encode(msg, good["seq"]) == frame
    assert c_codec.c_encode(msg, good["seq"], buf_size=len(frame)) == frame
    assert c_codec.c_encode(msg, good["seq"], buf_size=len(frame) - 1) == b""
    (at, d), *rest = c_codec.CParser().feed_events(frame)
    assert not rest and at == len(frame) - 1 and _key(d) == _key(Decoded(good["seq"], msg))


def _rand_f32(rng: random.Random) -> float:
    return f32_from_bits(rng.getrandbits(32)) if rng.random() < 0.5 else rng.uniform(-2.0, 2.0)


def _rand_msg(rng: random.Random):
    k = rng.randrange(4)
    f = lambda n: tuple(_rand_f32(rng) for _ in range(n))  # noqa: E731
    u = rng.getrandbits
    if k == 0:
        return Command(f(3), f(2))
    if k == 1:
        return Arm(u(8))
    if k == 2:
        return Telemetry(u(32), f(3), f(3), f(4), u(16), u(8), u(8))
    return Status(u(32), u(32), u(32), u(32), u(32), u(16), u(16), u(32))


def _corpus(rng: random.Random, n_items: int) -> bytes:
    parts = []
    for _ in range(n_items):
        r = rng.random()
        frame = encode(_rand_msg(rng), rng.getrandbits(16))
        if r < 0.45:  # valid frame
            parts.append(frame)
        elif r < 0.60:  # 1..3 bit flips
            f = bytearray(frame)
            for _ in range(rng.randint(1, 3)):
                bit = rng.randrange(len(f) * 8)
                f[bit // 8] ^= 1 << (bit % 8)
            parts.append(bytes(f))
        elif r < 0.70:  # truncated, with or without its delimiter
            cut = rng.randrange(1, len(frame))
            parts.append(frame[:cut] + (b"\x00" if rng.random() < 0.5 else b""))
        elif r < 0.80:  # garbage, sometimes with zeros
            n = rng.randrange(1, 90)
            parts.append(bytes(rng.randrange(0 if rng.random() < 0.5 else 1, 256) for _ in range(n)))
        elif r < 0.85:  # long runs
            parts.append(bytes(rng.randrange(1, 256) for _ in range(rng.randrange(55, 200))) + b"\x00")
        else:  # well-formed (CRC correct) but a bad header or length
            version = 1 if rng.random() < 0.6 else rng.getrandbits(8)
            mtype = rng.choice([0x01, 0x02, 0x81, 0x82, rng.getrandbits(8)])
            flags = 0 if rng.random() < 0.6 else rng.getrandbits(8)
            n = frame_len(mtype) - 11 if mtype in (0x01, 0x02, 0x81, 0x82) else 20
            n = max(0, n + rng.choice([0, 0, -1, 1, -3, 5]))
            head = struct.pack("<BBBH", version, mtype, flags, rng.getrandbits(16)) + rng.randbytes(n)
            parts.append(frame_body(head + struct.pack("<I", zlib.crc32(head))))
    return b"".join(parts)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_c_and_python_agree_on_a_random_corpus(seed):
    rng = random.Random(seed)
    data = _corpus(rng, 6000)
    dec = Decoder()
    py = [_key(e) for e in dec.feed_events(data)]
    p = c_codec.CParser()
    c = [_key(e) for _, e in p.feed_events(data)]
    assert c == py
    assert p.counters == dec.counters.as_dict()
    kinds = {k[0] for k in py}
    assert kinds == {"message", "crc", "length", "type", "version", "flags", "cobs", "oversize"}
    assert dec.counters.frames_ok > 2000


def test_c_and_python_encoders_agree_on_random_messages():
    rng = random.Random(7)
    for _ in range(3000):
        msg, seq = _rand_msg(rng), rng.getrandbits(16)
        assert c_codec.c_encode(msg, seq) == encode(msg, seq)
