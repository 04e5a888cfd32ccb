"""Both codecs' shared truth: protocol/vectors.json, checked against the Python codec.

The file is frozen: if the codec stops reproducing it byte for byte, or the
derived C include / fuzz seeds drift from it, these tests fail.
"""

from __future__ import annotations

import math
import struct

import protocol_vectors as V
import pytest

from st3m.protocol import (
    MAX_BODY_LEN,
    MAX_ENCODED_LEN,
    MAX_FRAME_LEN,
    Decoded,
    Decoder,
    MessageType,
    encode,
    f32_bits,
    frame_len,
)

VEC = V.load_vectors()
GOOD = {g["name"]: g for g in VEC["good"]}


def _bits_of(msg) -> list[int]:
    return V.message_words(msg)


def test_file_is_frozen_and_reproduced_by_the_codec():
    assert V.render_json(V.build_vectors()) == V.VECTORS_PATH.read_text()


def test_derived_files_are_fresh():
    assert V.C_INCLUDE_PATH.read_text() == V.render_c_include(VEC)
    seeds = V.seed_files(VEC)
    on_disk = {p.name: p.read_bytes() for p in V.SEEDS_DIR.glob("*.bin")}
    assert on_disk == seeds
    assert V.main(["--check"]) == 0


def test_sizes_match_the_spec():
    s = VEC["sizes"]
    assert (s["max_body"], s["max_encoded_run"], s["max_frame"]) == (105, 106, 107)
    assert (MAX_BODY_LEN, MAX_ENCODED_LEN, MAX_FRAME_LEN) == (105, 106, 107)
    assert s["frame"] == {
        "COMMAND": 31,
        "ARM": 12,
        "KEY_SET": 43,
        "KEY_CLEAR": 11,
        "NAV_UPLINK": 91,
        "TELEMETRY": 59,
        "STATUS": 39,
        "KEY_INFO": 16,
        "ALT_SENSORS": 28,
        "PARAM_GET": 13,
        "PARAM_SET": 17,
        "PARAM_SAVE": 11,
        "OUTPUT_TEST": 18,
        "PARAM_VALUE": 43,
        "SETUP_ACK": 16,
    }
    assert s["frame_authenticated"]["COMMAND"] == 47 and s["frame_authenticated"]["TELEMETRY"] == 75
    assert s["frame_authenticated"]["NAV_UPLINK"] == 107
    assert {t.name: frame_len(t) for t in MessageType} == s["frame"]


def test_every_type_has_good_vectors_and_float_edge_cases_are_covered():
    assert {g["type"] for g in VEC["good"]} == {t.name for t in MessageType}
    bits = {
        int(x["bits"], 16)
        for g in VEC["good"]
        if g["type"] == "COMMAND"
        for v in g["fields"].values()
        for x in v
    }
    assert 0x7FC00000 in bits  # quiet NaN
    assert 0x7F800001 in bits  # signalling NaN
    assert {0x7F800000, 0xFF800000} <= bits  # +-inf
    assert 0x80000000 in bits  # -0.0
    assert {0x00000001, 0x007FFFFF, 0x80000001} <= bits  # denormals


@pytest.mark.parametrize("name", sorted(GOOD))
def test_good_vector_decodes_to_its_fields_and_reencodes(name):
    g = GOOD[name]
    frame = bytes.fromhex(g["frame"])
    assert len(frame) == frame_len(g["type_id"])
    assert frame[-1] == 0 and 0 not in frame[:-1]
    dec = Decoder()
    out = dec.feed(frame)
    assert len(out) == 1 and out[0].seq == g["seq"]
    msg = out[0].message
    assert msg.TYPE == g["type_id"] and msg.TYPE.name == g["type"]
    want = V.message_from_fields(g["type"], g["fields"])
    assert _bits_of(msg) == _bits_of(want)  # bit patterns: NaN payloads included
    assert encode(want, g["seq"]) == frame
    assert encode(msg, g["seq"]) == frame
    assert dec.counters.frames_ok == 1 and dec.counters.framing_errors == 0
    # the body and its CRC as written in the file
    body = bytes.fromhex(g["body"])
    assert body[:3] == bytes([1, g["type_id"], 0])
    assert struct.unpack_from("<H", body, 3)[0] == g["seq"]


@pytest.mark.parametrize("name", sorted(GOOD))
def test_readable_values_agree_with_bits(name):
    for v in GOOD[name]["fields"].values():
        if not isinstance(v, list):
            continue
        for x in v:
            value = x["value"]
            f = {"nan": math.nan, "inf": math.inf, "-inf": -math.inf}.get(value, value)
            if value == "nan":
                b = int(x["bits"], 16)
                assert b & 0x7F800000 == 0x7F800000 and b & 0x7FFFFF
            else:
                assert f32_bits(float(f)) == int(x["bits"], 16)


def _expected(stream):
    out = []
    for ev in stream["events"]:
        if ev["result"] == "message":
            g = GOOD[ev["vector"]]
            out.append(("message", g["seq"], _bits_of(V.message_from_fields(g["type"], g["fields"]))))
        else:
            out.append((ev["result"],))
    return out


def _got(items):
    return [("message", e.seq, _bits_of(e.message)) if isinstance(e, Decoded) else (str(e),) for e in items]


STREAMS = {s["name"]: s for s in VEC["streams"]}


@pytest.mark.parametrize("name", sorted(STREAMS))
def test_stream_events_and_counters(name):
    s = STREAMS[name]
    dec = Decoder()
    items = []
    for c in s["chunks"]:
        items += dec.feed_events(bytes.fromhex(c))
    assert _got(items) == _expected(s)
    assert dec.counters.as_dict() == s["counters"]
    # feed() returns the messages only, same counters
    dec2 = Decoder()
    msgs = [m for c in s["chunks"] for m in dec2.feed(bytes.fromhex(c))]
    assert _got(msgs) == [e for e in _expected(s) if e[0] == "message"]
    assert dec2.counters == dec.counters


@pytest.mark.parametrize("name", sorted(STREAMS))
def test_stream_event_offsets_bytewise(name):
    s = STREAMS[name]
    data = b"".join(bytes.fromhex(c) for c in s["chunks"])
    dec = Decoder()
    at = [i for i in range(len(data)) for _ in dec.feed_events(data[i : i + 1])]
    assert at == [ev["at"] for ev in s["events"]]


def test_bad_vector_catalogue_is_complete():
    kinds = {ev["result"] for s in VEC["streams"] for ev in s["events"]}
    assert kinds == {"message", "crc", "length", "type", "version", "flags", "cobs", "oversize"}
    names = set(STREAMS)
    for t in MessageType:  # each wrong length of each type (KEY_CLEAR has no payload to shorten)
        assert f"length_{t.name.lower()}_long" in names
        assert f"length_{t.name.lower()}_short" in names or t in (
            MessageType.KEY_CLEAR,
            MessageType.PARAM_SAVE,
        )
    assert STREAMS["truncated_end_of_stream"]["events"] == []
    assert STREAMS["oversize_1000"]["counters"]["oversize_errors"] == 1
    assert len(STREAMS["split_telemetry_bytewise"]["chunks"]) == 59
