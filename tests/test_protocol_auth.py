"""Authenticated frames: both codecs against the ``auth`` vectors, the device and ground rules, bit flips."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from protocol_vectors import TEST_KEY, load_vectors, message_from_fields

from st3m.errors import St3mError
from st3m.protocol import cobs
from st3m.protocol.auth import DeviceAuth, GroundAuth, Verdict, tag_verifies
from st3m.protocol.c_codec import CParser, c_encode, c_hmac_sha256
from st3m.protocol.codec import Auth, Decoded, Decoder, auth_tag, encode
from st3m.protocol.keys import key_id
from st3m.protocol.messages import Arm, Command, Telemetry

AUTH = load_vectors()["auth"]
GOOD = {g["name"]: g for g in AUTH["good"]}
S = AUTH["session"]


def test_section_header():
    assert bytes.fromhex(AUTH["key"]) == bytes(range(32)) == TEST_KEY
    assert AUTH["key_id"] == key_id(TEST_KEY) == "630dcd29"
    names = {s["name"] for s in AUTH["streams"]}
    assert {
        "bad_tag",
        "replayed_counter",
        "wrong_session",
        "unauthenticated_with_key",
        "authenticated_without_key",
    } <= names
    verdicts = {f["verdict"] for s in AUTH["streams"] for f in s["frames"]}
    assert verdicts == {v.value for v in Verdict}


@pytest.mark.parametrize("g", AUTH["good"], ids=lambda g: g["name"])
def test_good_frames_both_codecs(g):
    msg = message_from_fields(g["type"], g["fields"])
    a = Auth(TEST_KEY, g["session"], g["counter"])
    frame = bytes.fromhex(g["frame"])
    assert encode(msg, g["seq"], a) == frame
    assert c_encode(msg, g["seq"], auth=a) == frame
    (d,) = Decoder().feed(frame)
    assert d.auth is not None
    assert (d.seq, d.auth.session, d.auth.counter) == (g["seq"], g["session"], g["counter"])
    assert d.auth.tag.hex() == g["tag"] and d.auth.signed.hex() == g["signed"]
    assert tag_verifies(TEST_KEY, d)
    # The tag is HMAC-SHA256 truncated to 8 bytes, by hashlib and by the C core alike.
    assert auth_tag(TEST_KEY, d.auth.signed) == c_hmac_sha256(TEST_KEY, d.auth.signed)[:8] == d.auth.tag
    ((_, cd),) = CParser().feed_events(frame)
    assert cd == d


@pytest.mark.parametrize("s", AUTH["streams"], ids=lambda s: s["name"])
def test_device_rule_streams(s):
    dev = DeviceAuth(TEST_KEY if s["key_set"] else None, s["session"])
    for f in s["frames"]:
        (d,) = Decoder().feed(bytes.fromhex(f["frame"]))
        assert dev.check(d) == Verdict(f["verdict"]), f


def test_device_rule_state():
    dev = DeviceAuth(TEST_KEY, S)
    cmd = Command((0.1,) * 3, (0.0, 0.0))
    (d1,) = Decoder().feed(encode(cmd, 1, Auth(TEST_KEY, S, 10)))
    assert dev.check(d1) == Verdict.ACCEPT and dev.rx_counter == 10
    (d0,) = Decoder().feed(encode(cmd, 1, Auth(TEST_KEY, S ^ 1, 11)))
    assert dev.check(d0) == Verdict.SESSION and dev.rx_counter == 10  # a rejection changes nothing
    with pytest.raises(St3mError, match="non-zero"):
        DeviceAuth(TEST_KEY, 0)
    with pytest.raises(St3mError, match="32 bytes"):
        DeviceAuth(b"short", S)


def _telemetry(counter: int, session: int = S, key: bytes = TEST_KEY) -> Decoded:
    t = Telemetry(0, (0.0,) * 3, (0.0,) * 3, (1.0, 0.0, 0.0, 0.0), 0, 0, 0)
    (d,) = Decoder().feed(encode(t, counter & 0xFFFF, Auth(key, session, counter)))
    return d


def test_ground_learns_session_and_counts():
    g = GroundAuth(TEST_KEY)
    assert not g.ready
    with pytest.raises(St3mError, match="no session"):
        g.sign()
    assert g.check(_telemetry(1, key=bytes(32)), 0) == Verdict.BAD_TAG
    assert not g.ready
    assert g.check(_telemetry(5), 0) == Verdict.ACCEPT and g.session == S
    assert g.sign() == Auth(TEST_KEY, S, 1) and g.sign().counter == 2
    assert g.check(_telemetry(5), 10_000) == Verdict.REPLAY
    assert g.check(_telemetry(4), 10_000) == Verdict.REPLAY
    assert g.check(_telemetry(6), 10_000) == Verdict.ACCEPT
    (v1,) = Decoder().feed(encode(Arm(1), 1))
    assert g.check(v1, 10_000) == Verdict.UNAUTHENTICATED


def test_ground_switches_session_only_after_silence():
    g = GroundAuth(TEST_KEY, switch_after_us=300_000)
    assert g.check(_telemetry(1), 0) == Verdict.ACCEPT
    g.sign()
    g.sign()
    # A verifying frame of another session while the live one talks: a replay of an old boot.
    assert g.check(_telemetry(50, session=S + 7), 100_000) == Verdict.SESSION
    assert g.check(_telemetry(2), 200_000) == Verdict.ACCEPT
    # The live session falls silent (reboot): the new one is adopted, own counter restarts at 1.
    assert g.check(_telemetry(1, session=S + 9), 600_000) == Verdict.ACCEPT
    assert g.session == S + 9 and g.sign().counter == 1


@st.composite
def _auth_frames(draw):
    kind = draw(st.sampled_from(["command", "arm", "telemetry"]))
    f32 = st.floats(width=32, allow_nan=False)
    if kind == "command":
        msg = Command(tuple(draw(f32) for _ in range(3)), tuple(draw(f32) for _ in range(2)))
    elif kind == "arm":
        msg = Arm(draw(st.integers(0, 255)))
    else:
        msg = Telemetry(
            draw(st.integers(0, 2**32 - 1)),
            tuple(draw(f32) for _ in range(3)),
            tuple(draw(f32) for _ in range(3)),
            tuple(draw(f32) for _ in range(4)),
            draw(st.integers(0, 0xFFFF)),
            draw(st.integers(0, 3)),
            draw(st.integers(0, 255)),
        )
    session = draw(st.integers(1, 2**32 - 1))
    counter = draw(st.integers(1, 2**32 - 1))
    return encode(msg, draw(st.integers(0, 0xFFFF)), Auth(TEST_KEY, session, counter)), session


@settings(max_examples=300, deadline=None)
@given(_auth_frames(), st.data())
def test_any_single_bit_flip_is_rejected(frame_session, data):
    """A flip anywhere on the wire (COBS, header, payload, trailer, CRC, delimiter) is never accepted."""
    frame, session = frame_session
    dev = DeviceAuth(TEST_KEY, session)
    (good,) = Decoder().feed(frame)
    assert dev.check(good) == Verdict.ACCEPT
    dev.rx_counter = 0
    bit = data.draw(st.integers(0, 8 * len(frame) - 1))
    bad = bytearray(frame)
    bad[bit // 8] ^= 1 << (bit % 8)
    for d in Decoder().feed(bytes(bad) + b"\x00"):
        assert dev.check(d) != Verdict.ACCEPT


def test_every_bit_flip_of_a_command_is_rejected():
    """Exhaustively for one authenticated COMMAND (376 flips), C parser + Python rule and Python alone."""
    frame = bytes.fromhex(GOOD["command_hover"]["frame"])
    body = cobs.decode(frame[:-1])
    assert body is not None
    for bit in range(8 * len(frame)):
        bad = bytearray(frame)
        bad[bit // 8] ^= 1 << (bit % 8)
        for decoded in (
            Decoder().feed(bytes(bad) + b"\x00"),
            [d for _, d in CParser().feed_events(bytes(bad) + b"\x00") if isinstance(d, Decoded)],
        ):
            dev = DeviceAuth(TEST_KEY, S)
            assert all(dev.check(d) != Verdict.ACCEPT for d in decoded), bit
