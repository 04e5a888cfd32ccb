"""The shared test vectors: ``protocol/vectors.json`` and the files derived from it.

``vectors.json`` is the one truth both codecs are tested against: known-good
frames of every type with their decoded fields, and streams of good and bad
bytes with the events and counters a receiver must produce. It was generated
once by this module and is then frozen: the tests fail if the codec no longer
reproduces it. Derived from it (never edited by hand):

* ``firmware/test/host/protocol_vectors.inc`` - the same vectors as C data,
  for ``firmware/test/host/test_protocol.c``;
* ``firmware/fuzz/seeds_fuzz_protocol/*.bin`` - libFuzzer seeds;
* ``firmware/fuzz/seeds_fuzz_core/*.bin`` - flight scripts for the core's
  fuzzer (``protocol/tools/core_seeds.py``).

The ``auth`` section holds authenticated frames signed with the test key
(bytes 0x00..0x1f) and streams of frames, each with the verdict of the
device's rule (``st3m_auth_check`` in C, :class:`st3m.protocol.auth.DeviceAuth`
in Python) for a device with or without that key and a given session.

Usage::

    python protocol/tools/protocol_vectors.py            # rewrite the derived files from vectors.json
    python protocol/tools/protocol_vectors.py --check    # exit 1 if any file is stale
    python protocol/tools/protocol_vectors.py --regenerate  # a protocol change: rebuild vectors.json

Floats are stored by bit pattern (``"bits": "0x7fc00001"``) with a readable
``"value"`` beside it (a number, or ``"nan"``, ``"inf"``, ``"-inf"``).
"""

from __future__ import annotations

import argparse
import json
import math
import random
import struct
import sys
import zlib
from dataclasses import fields as dc_fields
from pathlib import Path
from typing import Any

from core_seeds import SEEDS_DIR_NAME as _CORE_SEEDS_DIR_NAME
from core_seeds import core_seed_files

from st3m.errors import St3mError
from st3m.paths import FIRMWARE_DIR, PROTOCOL_DIR
from st3m.protocol import cobs
from st3m.protocol.auth import DeviceAuth, Verdict
from st3m.protocol.codec import (
    AUTH_TRAILER_LEN,
    COUNTER_NAMES,
    MAX_BODY_LEN,
    MAX_ENCODED_LEN,
    MAX_FRAME_LEN,
    PAYLOAD_LEN,
    TAG_LEN,
    Auth,
    Decoded,
    Decoder,
    encode,
    f32_bits,
    f32_from_bits,
    frame_body,
)
from st3m.protocol.keys import key_id
from st3m.protocol.messages import (
    AltSensors,
    Arm,
    Command,
    KeyClear,
    KeyInfo,
    KeySet,
    Message,
    MessageType,
    NavUplink,
    OutputTest,
    ParamGet,
    ParamSave,
    ParamSet,
    ParamValue,
    SetupAck,
    Status,
    Telemetry,
)

__all__ = [
    "VECTORS_PATH",
    "C_INCLUDE_PATH",
    "SEEDS_DIR",
    "CORE_SEEDS_DIR",
    "build_vectors",
    "load_vectors",
    "message_from_fields",
    "message_words",
    "render_json",
    "render_c_include",
    "seed_files",
    "main",
]

VECTORS_PATH = PROTOCOL_DIR / "vectors.json"
C_INCLUDE_PATH = FIRMWARE_DIR / "test" / "host" / "protocol_vectors.inc"
SEEDS_DIR = FIRMWARE_DIR / "fuzz" / "seeds_fuzz_protocol"
CORE_SEEDS_DIR = FIRMWARE_DIR / "fuzz" / _CORE_SEEDS_DIR_NAME

_CLASSES: dict[str, type] = {
    "COMMAND": Command,
    "ARM": Arm,
    "NAV_UPLINK": NavUplink,
    "TELEMETRY": Telemetry,
    "STATUS": Status,
    "KEY_SET": KeySet,
    "KEY_CLEAR": KeyClear,
    "KEY_INFO": KeyInfo,
    "ALT_SENSORS": AltSensors,
    "PARAM_GET": ParamGet,
    "PARAM_SET": ParamSet,
    "PARAM_SAVE": ParamSave,
    "OUTPUT_TEST": OutputTest,
    "PARAM_VALUE": ParamValue,
    "SETUP_ACK": SetupAck,
}
_FLOAT_FIELDS = {"throttle", "tilt", "accel", "gyro", "quat", "pos", "vel", "ref_pos", "ref_vel", "ref_acc"}
_SCALAR_FLOAT_FIELDS = {"value", "pos_sigma", "vel_sigma", "ref_yaw", "baro_alt_m", "range_m"}
_BYTES_FIELDS = {"key", "key_id", "name"}
TEST_KEY = bytes(range(32))
"""The auth vectors' key: bytes 0x00..0x1f."""
TEST_SESSION = 0x5E55_10A7
"""The auth vectors' device session S."""
_C_VERDICT = {
    Verdict.ACCEPT: "ST3M_AUTH_ACCEPT",
    Verdict.UNAUTHENTICATED: "ST3M_AUTH_REJECT_UNAUTHENTICATED",
    Verdict.NO_KEY: "ST3M_AUTH_REJECT_NO_KEY",
    Verdict.BAD_TAG: "ST3M_AUTH_REJECT_BAD_TAG",
    Verdict.SESSION: "ST3M_AUTH_REJECT_SESSION",
    Verdict.REPLAY: "ST3M_AUTH_REJECT_REPLAY",
}
_C_RESULT = {
    "message": "ST3M_PARSE_MESSAGE",
    "crc": "ST3M_PARSE_ERR_CRC",
    "length": "ST3M_PARSE_ERR_LENGTH",
    "type": "ST3M_PARSE_ERR_TYPE",
    "version": "ST3M_PARSE_ERR_VERSION",
    "flags": "ST3M_PARSE_ERR_FLAGS",
    "cobs": "ST3M_PARSE_ERR_COBS",
    "oversize": "ST3M_PARSE_ERR_OVERSIZE",
}
_F = f32_from_bits


# --------------------------------------------------------------------------- fields


def _float_json(x: float) -> dict[str, Any]:
    bits = f32_bits(x)
    value: float | str = x if math.isfinite(x) else ("nan" if x != x else ("inf" if x > 0 else "-inf"))
    return {"bits": f"0x{bits:08x}", "value": value}


def _fields_json(msg: Message) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for f in dc_fields(msg):
        v = getattr(msg, f.name)
        if f.name in _FLOAT_FIELDS:
            out[f.name] = [_float_json(x) for x in v]
        elif f.name in _SCALAR_FLOAT_FIELDS:
            out[f.name] = _float_json(v)
        elif f.name in _BYTES_FIELDS:
            out[f.name] = bytes(v).hex()
        else:
            out[f.name] = v
    return out


def message_from_fields(type_name: str, fields: dict[str, Any]) -> Message:
    """Rebuild a message from a vector's ``fields`` (floats from their bits)."""
    kwargs: dict[str, Any] = {}
    for name, v in fields.items():
        if name in _FLOAT_FIELDS:
            kwargs[name] = tuple(_F(int(x["bits"], 16)) for x in v)
        elif name in _SCALAR_FLOAT_FIELDS:
            kwargs[name] = _F(int(v["bits"], 16))
        elif name in _BYTES_FIELDS:
            kwargs[name] = bytes.fromhex(v)
        else:
            kwargs[name] = v
    return _CLASSES[type_name](**kwargs)


def message_words(msg: Message) -> list[int]:
    """The message's fields as u32 words in wire order (floats as their bits).

    This is how the C test compares a decoded ``st3m_msg_t`` with a vector.
    Byte-string fields (a key, a key id) give one word per byte.
    """
    words: list[int] = []
    for f in dc_fields(msg):
        v = getattr(msg, f.name)
        if f.name in _FLOAT_FIELDS:
            words.extend(f32_bits(x) for x in v)
        elif f.name in _SCALAR_FLOAT_FIELDS:
            words.append(f32_bits(v))
        elif f.name in _BYTES_FIELDS:
            words.extend(bytes(v))
        else:
            words.append(v)
    return words


# --------------------------------------------------------------------------- good frames


def _good_messages() -> list[tuple[str, int, Message, str]]:
    """(name, seq, message, note) of every known-good vector."""
    nan_q, nan_neg = _F(0x7FC00000), _F(0xFFC00001)
    inf, flt_max = math.inf, _F(0x7F7FFFFF)
    pi_4, pi_2 = _F(0x3F490FDB), _F(0x3FC90FDB)
    return [
        ("command_hover", 1, Command((0.55, 0.55, 0.6), (0.0, 0.0)), "typical hover command"),
        ("command_transition", 2, Command((0.62, 0.62, 0.48), (pi_4, pi_4)), "tilt pi/4"),
        ("command_zero", 0, Command((0.0, 0.0, 0.0), (0.0, 0.0)), "all zero: many COBS groups"),
        ("command_seq_ffff", 0xFFFF, Command((1.0, 1.0, 1.0), (pi_2, -pi_2)), "seq wraps next"),
        ("command_seq_0100", 0x0100, Command((0.25, 0.5, 0.75), (0.1, -0.1)), "zero in seq"),
        (
            "command_nan_quiet",
            3,
            Command((nan_q, 0.5, 0.5), (0.0, nan_neg)),
            "quiet NaNs, one negative with payload 1: reported as sent",
        ),
        (
            "command_nan_payloads",
            4,
            Command((_F(0x7FC12345), _F(0x7F800001), _F(0x7FBFFFFF)), (_F(0xFFFFFFFF), _F(0xFF800001))),
            "NaN payloads incl. signalling NaNs (quiet bit clear): every bit kept",
        ),
        (
            "command_infinities",
            5,
            Command((inf, -inf, flt_max), (-flt_max, 0.5)),
            "infinities and the largest finite binary32",
        ),
        (
            "command_signed_zero",
            6,
            Command((-0.0, 0.0, -0.0), (-0.0, 0.0)),
            "-0.0 is 0x80000000, distinct from +0.0",
        ),
        (
            "command_denormals",
            7,
            Command((_F(0x00000001), _F(0x80000001), _F(0x007FFFFF)), (_F(0x00800000), _F(0x00400000))),
            "smallest denormals (+/-), largest denormal, smallest normal, a mid denormal",
        ),
        (
            "command_out_of_range",
            8,
            Command((-1.0, 2.0, 1e30), (100.0, -3.5)),
            "out of range values are the firmware's to reject, the codec reports them",
        ),
        (
            "nav_uplink_hover",
            30,
            NavUplink(
                8_120_000,
                8_120_000,
                (0.01, -0.002, -9.98),
                (0.12, 0.0, -0.05),
                0.02,
                0.05,
                (0.0, 0.0, -10.0),
                (0.0, 0.0, 0.0),
                (0.0, 0.0, 0.0),
                0.0,
            ),
            "on-board mode: a mocap sample and the hover target at 10 m",
        ),
        (
            "nav_uplink_cruise_nan",
            0xFFFF,
            NavUplink(
                0xFFFFFFFF,
                0x00000100,
                (120.5, -3.25, -30.0),
                (12.0, 0.5, -0.25),
                0.7,
                nan_q,
                (125.0, -3.0, -30.0),
                (12.0, 0.5, 0.0),
                (0.5, -0.1, 0.0),
                pi_4,
            ),
            "clock wrap, a NaN sigma (the firmware refuses it; the codec reports it)",
        ),
        ("arm_arm", 10, Arm(1), "arm"),
        ("arm_disarm", 11, Arm(0), "disarm"),
        ("arm_other_value", 12, Arm(0x5A), "values other than 0/1 are decoded as sent"),
        (
            "telemetry_hover",
            1234,
            Telemetry(
                12_345_678,
                (0.01, -0.02, -9.81),
                (0.001, -0.002, 0.0005),
                (0.9998477, 0.0, 0.0174524, 0.0),
                1233,
                1,
                0,
            ),
            "armed, level hover",
        ),
        (
            "telemetry_zero",
            0,
            Telemetry(0, (0.0,) * 3, (0.0,) * 3, (0.0,) * 4, 0, 0, 0),
            "all zero: the longest run of COBS groups",
        ),
        (
            "telemetry_extremes",
            0xFFFF,
            Telemetry(
                0xFFFFFFFF,
                (inf, -inf, flt_max),
                (nan_q, nan_q, nan_q),
                (1.0, -0.0, _F(1), 0.0),
                0xFFFF,
                3,
                3,
            ),
            "max integers, NaN gyro, failsafe-descend, both flags",
        ),
        (
            "telemetry_arm_refused",
            77,
            Telemetry(
                2_000_000,
                (0.0, 0.0, -9.80665),
                (0.0, 0.0, 0.0),
                (1.0, 0.0, 0.0, 0.0),
                76,
                0,
                0x08,
            ),
            "disarmed, the last ARM refused: flags bits 2..4 = 2 (throttle not idle)",
        ),
        (
            "status_typical",
            60,
            Status(60_000_000, 6000, 3, 1, 2, 0, 11_100, 4),
            "one minute in, 11.1 V, 4 frames refused by the auth rules",
        ),
        ("status_zero", 0, Status(0, 0, 0, 0, 0, 0, 0, 0), "all zero"),
        (
            "status_max",
            0xFFFF,
            Status(0xFFFFFFFF, 0xFFFFFFFF, 0xFFFFFFFF, 0xFFFFFFFF, 0xFFFFFFFF, 0xFFFF, 0xFFFF, 0xFFFFFFFF),
            "every counter at its maximum",
        ),
        ("key_set_test_key", 20, KeySet(TEST_KEY), "KEY_SET with the test key 0x00..0x1f"),
        ("key_set_zero", 21, KeySet(bytes(32)), "KEY_SET with an all-zero key: many COBS groups"),
        ("key_clear", 22, KeyClear(), "KEY_CLEAR: no payload, a 9-byte body"),
        ("key_info_set", 23, KeyInfo(bytes.fromhex(key_id(TEST_KEY)), 1), "KEY_INFO: the test key's id"),
        ("key_info_none", 24, KeyInfo(bytes(4), 0), "KEY_INFO: no key set"),
        (
            "alt_sensors_both",
            25,
            AltSensors(12_000_000, 12_004_000, 103.25, 1.53125, 0x0F),
            "ALT_SENSORS: baro and range finder fitted, both readings good",
        ),
        (
            "alt_sensors_no_range",
            26,
            AltSensors(0xFFFFFFFF, 0, -2.5, nan_neg, 0x03),
            "ALT_SENSORS: a baro only; the range a negative NaN (not fitted)",
        ),
        ("param_get_0", 30, ParamGet(0), "PARAM_GET of parameter 0"),
        ("param_get_ffff", 31, ParamGet(0xFFFF), "PARAM_GET of an index no vehicle has"),
        ("param_set_esc_max", 32, ParamSet(1, 1900.0), "PARAM_SET esc_max_us 1900"),
        ("param_set_nan", 33, ParamSet(17, nan_neg), "PARAM_SET with a NaN payload (the vehicle refuses it)"),
        ("param_save", 34, ParamSave(), "PARAM_SAVE: no payload, a 9-byte body"),
        (
            "output_test_escs",
            35,
            OutputTest(0x07, 1.0, 3000),
            "OUTPUT_TEST: all ESCs at full throttle for 3 s",
        ),
        ("output_test_servo", 36, OutputTest(0x08, 1700.0, 500), "OUTPUT_TEST: servo 1 at 1700 us for 0.5 s"),
        ("output_test_stop", 37, OutputTest(0, 0.0, 0), "OUTPUT_TEST: stop (mask 0), all zero"),
        (
            "param_value_esc_max",
            38,
            ParamValue(1, 20, 1900.0, 0, 0, 1, 0, b"esc_max_us".ljust(20, b"\0")),
            "PARAM_VALUE: esc_max_us 1900, unsaved",
        ),
        (
            "param_value_unknown",
            39,
            ParamValue(0xFFFF, 20, 0.0, 2, 5, 0, 0, bytes(20)),
            "PARAM_VALUE: unknown index, the stored image had a bad CRC",
        ),
        (
            "param_value_long_name",
            40,
            ParamValue(4, 20, -318.31, 3, 0, 0, 0, b"servo_us_per_rad_1".ljust(20, b"\0")),
            "PARAM_VALUE: an 18-character name, refused (out of range)",
        ),
        ("setup_ack_save", 41, SetupAck(0x12, 0, 34, 0), "SETUP_ACK of a PARAM_SAVE: stored"),
        (
            "setup_ack_refused",
            42,
            SetupAck(0x13, 1, 0xFFFF, 3),
            "SETUP_ACK of an OUTPUT_TEST: refused, armed",
        ),
    ]


# --------------------------------------------------------------------------- bad frames


def _body(version: int, mtype: int, flags: int, seq: int, payload: bytes, crc: int | None = None) -> bytes:
    head = struct.pack("<BBBH", version, mtype, flags, seq) + payload
    return head + struct.pack("<I", zlib.crc32(head) if crc is None else crc)


def _streams(good: dict[str, bytes]) -> list[tuple[str, str, list[bytes]]]:
    """(name, description, chunks) of every stream vector."""
    cmd = good["command_hover"]
    tlm = good["telemetry_hover"]
    cmd_body = cobs.decode(cmd[:-1])
    assert cmd_body is not None
    rng = random.Random(20240501)
    s: list[tuple[str, str, list[bytes]]] = []

    def one(name: str, desc: str, *chunks: bytes) -> None:
        s.append((name, desc, list(chunks)))

    one("all_good_back_to_back", "every good frame once, in one chunk", b"".join(good.values()))
    one("two_frames_back_to_back", "COMMAND then TELEMETRY, no gap", cmd + tlm)
    one("leading_and_repeated_delimiters", "empty runs are not frames", b"\x00\x00" + cmd + b"\x00\x00")

    # split across chunks
    one(
        "split_command_4_chunks",
        "one frame in 4 chunks, the delimiter alone",
        cmd[:1],
        cmd[1:8],
        cmd[8:-1],
        cmd[-1:],
    )
    one("split_telemetry_bytewise", "one byte per chunk", *[tlm[i : i + 1] for i in range(len(tlm))])
    both = cmd + tlm
    one("split_straddling_frames", "chunk edges inside and across frames", both[:20], both[20:45], both[45:])

    # CRC
    bad = bytearray(cmd_body)
    bad[-1] ^= 0x01
    one("crc_flipped_crc_bit", "lowest bit of the CRC's last byte flipped", frame_body(bytes(bad)))
    bad = bytearray(cmd_body)
    bad[7] ^= 0x40
    one("crc_flipped_payload_bit", "a payload bit flipped, CRC kept", frame_body(bytes(bad)))
    one("crc_then_good", "a bad frame does not hurt the next one", frame_body(bytes(bad)) + cmd)
    one("crc_zero", "CRC field all zero", frame_body(_body(1, 0x01, 0, 1, bytes(20), crc=0)))

    # wrong lengths, every type, CRC correct
    for t in MessageType:
        n = PAYLOAD_LEN[t]
        for m, tag in ((n - 1, "short"), (n + 1, "long")):
            if m < 0:
                continue
            desc = f"{t.name} with a {m}-byte payload (needs {n}), CRC correct"
            if len(cobs.encode(_body(1, t, 0, 9, bytes(m)))) > MAX_ENCODED_LEN:
                desc += ": its run is longer than any valid frame, so oversize, not length"
            one(f"length_{t.name.lower()}_{tag}", desc, frame_body(_body(1, t, 0, 9, bytes(range(1, m + 1)))))
    one("length_empty_body", "run 0x01 decodes to an empty body", b"\x01\x00")
    one("length_runt_8_bytes", "8-byte body: shorter than header + CRC", frame_body(bytes(range(1, 9))))
    one(
        "length_header_and_crc_only",
        "9-byte body, COMMAND with no payload",
        frame_body(_body(1, 0x01, 0, 1, b"")),
    )

    # unknown type, wrong version, flags
    for t in (0x00, 0x06, 0x14, 0x80, 0x85, 0x92, 0xFF):  # the first free id after each range, and the ends
        one(
            f"type_unknown_{t:02x}",
            f"type 0x{t:02x}, 20-byte payload, CRC correct",
            frame_body(_body(1, t, 0, 1, bytes(20))),
        )
    for v in (0, 2, 0xFF):
        one(
            f"version_{v}",
            f"version {v}, otherwise a good COMMAND",
            frame_body(_body(v, 0x01, 0, 1, cmd_body[5:-4])),
        )
    for f in (0x02, 0x03, 0x80):
        one(
            f"flags_{f:02x}",
            f"flags 0x{f:02x} set, otherwise a good COMMAND (with a 16-byte trailer when bit 0 is set)",
            frame_body(_body(1, 0x01, f, 1, cmd_body[5:-4] + (bytes(16) if f & 1 else b""))),
        )
    one(
        "flags_auth_without_trailer",
        "AUTH flag on a v1-sized COMMAND (no session, counter, tag): length",
        frame_body(_body(1, 0x01, 0x01, 1, cmd_body[5:-4])),
    )
    one(
        "flags_auth_tag_only",
        "AUTH flag with only an 8-byte tag after the payload: length",
        frame_body(_body(1, 0x01, 0x01, 1, cmd_body[5:-4] + bytes(range(0xA0, 0xA8)))),
    )

    # COBS
    one("cobs_code_past_end", "code 0x05 with only 2 bytes after it", b"\x05\x11\x22\x00")
    last_code = _code_positions(cmd[:-1])[-1]
    overrun = bytearray(cmd)
    overrun[last_code] = len(cmd) - last_code  # one past the end of the run
    one("cobs_last_code_past_end", "a good frame whose last code byte overruns by one", bytes(overrun))
    one(
        "cobs_code_ff_in_short_run", "code 0xFF needs 254 data bytes", b"\xff" + bytes(range(1, 40)) + b"\x00"
    )
    one(
        "delimiter_inside_frame",
        "a 0x00 injected mid-frame splits it into two bad runs",
        cmd[:12] + b"\x00" + cmd[12:],
    )

    # truncated
    one("truncated_end_of_stream", "a frame cut off, no delimiter: nothing to report yet", cmd[:20])
    one(
        "truncated_then_delimiter",
        "last 5 bytes lost, then the delimiter, then a good frame",
        cmd[:-6] + b"\x00" + cmd,
    )
    one(
        "truncated_merges_with_next",
        "a frame lost its tail and delimiter: it merges with the next frame, the one after is good",
        cmd[:15] + cmd + tlm,
    )

    # oversize
    top = MAX_ENCODED_LEN
    one(
        f"max_run_{top}_not_oversize",
        f"{top} bytes 0x01: as long as a frame may be, judged (not oversize)",
        b"\x01" * top + b"\x00" + cmd,
    )
    one(
        f"oversize_{top + 1}",
        f"{top + 1} non-zero bytes: oversize, then a good frame",
        b"\x01" * (top + 1) + b"\x00" + cmd,
    )
    one(
        "oversize_1000",
        "1000 non-zero bytes count once",
        bytes(rng.randrange(1, 256) for _ in range(1000)) + b"\x00" + cmd,
    )
    one("oversize_across_chunks", "a long run spread over chunks", b"\x33" * 40, b"\x44" * 40, b"\x00" + cmd)
    one("oversize_no_delimiter", "a long run with no end yet counts at once", b"\x55" * 90)

    # garbage before a good frame
    one("garbage_mid_frame_start", "receiver starts mid-frame: a tail, then a good frame", tlm[-13:] + cmd)
    garbage = bytearray(rng.randrange(1, 256) for _ in range(48))
    for i in (5, 6, 19, 33):
        garbage[i] = 0
    garbage = bytes(garbage)
    one(
        "garbage_random_with_zeros",
        "48 random bytes (zeros among them), then a 0x00 and a good frame",
        garbage + b"\x00" + cmd,
    )
    one("garbage_ascii", "a text banner before the first frame", b"st3m boot v1\r\n\x00" + cmd)
    return s


def _code_positions(run: bytes) -> list[int]:
    """Indices of the COBS code bytes of a valid run."""
    pos, i = [], 0
    while i < len(run):
        pos.append(i)
        i += run[i]
    return pos


# --------------------------------------------------------------------------- auth


def _auth_good_messages() -> list[tuple[str, int, Message, int, int, str]]:
    """(name, seq, message, session, counter, note) of every authenticated good vector."""
    s = TEST_SESSION
    hover = Command((0.55, 0.55, 0.6), (0.0, 0.0))
    return [
        ("command_hover", 1, hover, s, 1, "the ground's first command of the session"),
        ("arm_arm", 2, Arm(1), s, 2, "arm, counter 2"),
        ("arm_disarm", 3, Arm(0), s, 3, "disarm, counter 3"),
        (
            "telemetry_hover",
            1234,
            Telemetry(
                12_345_678, (0.01, -0.02, -9.81), (0.001, -0.002, 0.0005), (1.0, 0.0, 0.0, 0.0), 3, 1, 0
            ),
            s,
            7,
            "the device's telemetry, its own counter 7",
        ),
        ("status_typical", 60, Status(60_000_000, 6000, 3, 1, 2, 0, 11_100, 4), s, 8, "the device's status"),
        (
            "command_max_session_counter",
            0xFFFF,
            Command((1.0, 1.0, 1.0), (0.0, 0.0)),
            0xFFFFFFFF,
            0xFFFFFFFF,
            "largest session and counter: all-0xff trailer bytes",
        ),
        ("command_zero_session", 0, Command((0.0,) * 3, (0.0,) * 2), 0, 0, "session 0, counter 0: zeros"),
    ]


def _with_crc(body_wo_crc: bytes) -> bytes:
    return frame_body(body_wo_crc + struct.pack("<I", zlib.crc32(body_wo_crc)))


def _retagged(frame: bytes, xor: bytes) -> bytes:
    """``frame`` with its tag xored by ``xor`` (8 bytes) and the CRC made right again."""
    body = cobs.decode(frame[:-1])
    assert body is not None
    t = len(body) - 4 - TAG_LEN
    tag = bytes(a ^ b for a, b in zip(body[t : t + TAG_LEN], xor, strict=True))
    return _with_crc(body[:t] + tag)


def _auth_streams() -> list[tuple[str, str, bool, list[bytes]]]:
    """(name, description, key set, frames) of every auth stream: the device's rule judges each frame."""
    k, s = TEST_KEY, TEST_SESSION
    other_key = bytes(range(1, 33))
    hover = Command((0.55, 0.55, 0.6), (0.0, 0.0))
    full = Command((1.0, 1.0, 1.0), (0.0, 0.0))

    def c(msg: Message, counter: int, session: int = s, key: bytes = k, seq: int = 1) -> bytes:
        return encode(msg, seq, Auth(key, session, counter))

    return [
        (
            "accept_in_order",
            "COMMAND, ARM, COMMAND with counters 1, 2, 5: all accepted (gaps are fine)",
            True,
            [c(hover, 1), c(Arm(1), 2, seq=2), c(hover, 5, seq=3)],
        ),
        (
            "bad_tag",
            "a tag with one bit flipped, then the last byte, then all bytes (CRC right): bad_tag; then good",
            True,
            [
                _retagged(c(full, 1), bytes([1, 0, 0, 0, 0, 0, 0, 0])),
                _retagged(c(full, 1), bytes([0, 0, 0, 0, 0, 0, 0, 0x80])),
                _retagged(c(full, 1), bytes([0xFF] * 8)),
                c(hover, 1),
            ],
        ),
        (
            "wrong_key",
            "signed with another key: bad_tag",
            True,
            [c(full, 1, key=other_key), c(Arm(1), 2, key=other_key)],
        ),
        (
            "replayed_counter",
            "a frame accepted, then the same frame again, then another frame with the same counter: replay",
            True,
            [c(hover, 1), c(hover, 1), c(full, 1, seq=9), c(hover, 2, seq=2)],
        ),
        (
            "old_counter",
            "counter 5 accepted, then 3 and 5 (never above the last accepted): replay, then 6 accepted",
            True,
            [c(hover, 5), c(full, 3), c(full, 5), c(hover, 6)],
        ),
        (
            "wrong_session",
            "a good tag for another session (an earlier boot, a neighbour's 0): session; then S accepted",
            True,
            [c(full, 1, session=s ^ 1), c(Arm(1), 9, session=0), c(hover, 1)],
        ),
        (
            "unauthenticated_with_key",
            "v1 COMMAND and ARM to a device with a key: unauthenticated",
            True,
            [encode(full, 1), encode(Arm(1), 2), c(hover, 1)],
        ),
        (
            "authenticated_without_key",
            "a device without a key: authenticated frames are no_key, v1 frames are accepted",
            False,
            [c(hover, 1), c(Arm(1), 2), encode(hover, 3), encode(Arm(1), 4)],
        ),
    ]


def _build_auth() -> dict[str, Any]:
    good = []
    for name, seq, msg, session, counter, note in _auth_good_messages():
        frame = encode(msg, seq, Auth(TEST_KEY, session, counter))
        body = cobs.decode(frame[:-1])
        assert body is not None
        t = len(body) - 4 - TAG_LEN
        good.append(
            {
                "name": name,
                "note": note,
                "type": msg.TYPE.name,
                "type_id": int(msg.TYPE),
                "seq": seq,
                "session": session,
                "counter": counter,
                "fields": _fields_json(msg),
                "signed": body[:t].hex(),
                "tag": body[t : t + TAG_LEN].hex(),
                "body": body.hex(),
                "frame": frame.hex(),
            }
        )
    streams = []
    for name, desc, key_set, frames in _auth_streams():
        dev = DeviceAuth(TEST_KEY if key_set else None, TEST_SESSION)
        judged = []
        for f in frames:
            decoded = Decoder().feed(f)
            if len(decoded) != 1:
                raise St3mError(f"auth stream {name}: a frame did not decode: {f.hex()}")
            judged.append({"frame": f.hex(), "verdict": str(dev.check(decoded[0]))})
        streams.append(
            {"name": name, "description": desc, "key_set": key_set, "session": TEST_SESSION, "frames": judged}
        )
    return {
        "key": TEST_KEY.hex(),
        "key_id": key_id(TEST_KEY),
        "session": TEST_SESSION,
        "trailer_len": AUTH_TRAILER_LEN,
        "rule": "a device with the key accepts a frame only if its tag verifies, its session is the "
        "device's and its counter is above the last accepted; without a key, authenticated frames "
        "are no_key and v1 frames are accepted",
        "good": good,
        "streams": streams,
    }


# --------------------------------------------------------------------------- build


def _events_bytewise(data: bytes, names: dict[bytes, str]) -> tuple[list[dict[str, Any]], Decoder]:
    dec = Decoder()
    events: list[dict[str, Any]] = []
    for i in range(len(data)):
        for ev in dec.feed_events(data[i : i + 1]):
            if isinstance(ev, Decoded):
                frame = encode(ev.message, ev.seq)
                if frame not in names:
                    raise St3mError(f"stream decoded a message that is not a good vector: {ev!r}")
                events.append({"at": i, "result": "message", "vector": names[frame]})
            else:
                events.append({"at": i, "result": str(ev)})
    return events, dec


def build_vectors() -> dict[str, Any]:
    """Generate the vectors from the Python codec (deterministic)."""
    good_list = []
    frames: dict[str, bytes] = {}
    for name, seq, msg, note in _good_messages():
        frame = encode(msg, seq)
        frames[name] = frame
        good_list.append(
            {
                "name": name,
                "note": note,
                "type": msg.TYPE.name,
                "type_id": int(msg.TYPE),
                "seq": seq,
                "fields": _fields_json(msg),
                "body": cobs.decode(frame[:-1]).hex(),  # type: ignore[union-attr]
                "frame": frame.hex(),
            }
        )
    names = {f: n for n, f in frames.items()}
    streams = []
    for name, desc, chunks in _streams(frames):
        events, dec = _events_bytewise(b"".join(chunks), names)
        streams.append(
            {
                "name": name,
                "description": desc,
                "chunks": [c.hex() for c in chunks],
                "events": events,
                "counters": dec.counters.as_dict(),
            }
        )
    return {
        "protocol": "st3m wire format v1 with authenticated frames, see protocol/SPEC.md",
        "generator": "python -m st3m.protocol.vectors --regenerate (then frozen)",
        "conventions": {
            "hex": "bytes are lowercase hex strings",
            "floats": "bits = binary32 pattern (compare these); value is for reading",
            "events": "at = index in the concatenated chunks of the byte that produced the "
            "event (the closing 0x00, or for oversize the first byte past the longest valid run)",
        },
        "sizes": {
            "max_body": MAX_BODY_LEN,
            "max_encoded_run": MAX_ENCODED_LEN,
            "max_frame": MAX_FRAME_LEN,
            "frame": {t.name: len(encode_default(t)) for t in MessageType},
            "frame_authenticated": {t.name: len(encode_default(t)) + AUTH_TRAILER_LEN for t in MessageType},
        },
        "good": good_list,
        "streams": streams,
        "auth": _build_auth(),
    }


def encode_default(t: MessageType) -> bytes:
    """A frame of type ``t`` with all-zero fields (for the size table)."""
    msg = {
        MessageType.COMMAND: Command((0.0,) * 3, (0.0,) * 2),
        MessageType.ARM: Arm(0),
        MessageType.NAV_UPLINK: NavUplink(
            0, 0, (0.0,) * 3, (0.0,) * 3, 0.0, 0.0, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3, 0.0
        ),
        MessageType.TELEMETRY: Telemetry(0, (0.0,) * 3, (0.0,) * 3, (0.0,) * 4, 0, 0, 0),
        MessageType.STATUS: Status(0, 0, 0, 0, 0, 0, 0, 0),
        MessageType.KEY_SET: KeySet(bytes(32)),
        MessageType.KEY_CLEAR: KeyClear(),
        MessageType.KEY_INFO: KeyInfo(bytes(4), 0),
        MessageType.ALT_SENSORS: AltSensors(0, 0, 0.0, 0.0, 0),
        MessageType.PARAM_GET: ParamGet(0),
        MessageType.PARAM_SET: ParamSet(0, 0.0),
        MessageType.PARAM_SAVE: ParamSave(),
        MessageType.OUTPUT_TEST: OutputTest(0, 0.0, 0),
        MessageType.PARAM_VALUE: ParamValue(0, 0, 0.0, 0, 0, 0, 0, bytes(20)),
        MessageType.SETUP_ACK: SetupAck(0, 0, 0, 0),
    }[t]
    return encode(msg, 0)


def render_json(vectors: dict[str, Any]) -> str:
    return json.dumps(vectors, indent=1, allow_nan=False) + "\n"


def load_vectors(path: Path | None = None) -> dict[str, Any]:
    """Read ``protocol/vectors.json``."""
    p = VECTORS_PATH if path is None else path
    try:
        return json.loads(p.read_text())
    except FileNotFoundError:
        raise St3mError(
            f"{p} is missing: run `python protocol/tools/protocol_vectors.py --regenerate`"
        ) from None


# --------------------------------------------------------------------------- derived files


def _c_bytes(data: bytes, indent: str = "    ") -> str:
    rows = [", ".join(f"0x{b:02x}" for b in data[i : i + 12]) for i in range(0, len(data), 12)]
    return (",\n" + indent).join(rows)


def render_c_include(vectors: dict[str, Any]) -> str:
    """``protocol_vectors.inc``: the vectors as C data for test_protocol.c."""
    good = vectors["good"]
    index = {g["name"]: i for i, g in enumerate(good)}
    max_words = max(len(message_words(message_from_fields(g["type"], g["fields"]))) for g in good)
    out = [
        "/* Generated by `python protocol/tools/protocol_vectors.py` from protocol/vectors.json: "
        "do not edit. */",
        "/* Included by test_protocol.c after st3m_protocol.h. */",
        "",
        f"#define ST3M_VEC_MAX_WORDS {max_words}",
        "",
        "typedef struct {",
        "    const char *name;",
        "    uint8_t type;",
        "    uint16_t seq;",
        "    size_t n_words; /* fields in wire order as u32, floats as their bits */",
        "    uint32_t words[ST3M_VEC_MAX_WORDS];",
        "    size_t frame_len;",
        "    uint8_t frame[ST3M_PROTO_MAX_FRAME];",
        "} st3m_vec_good_t;",
        "",
        "typedef struct {",
        "    size_t at;     /* index of the byte that produced the event */",
        "    uint8_t result; /* st3m_parse_result_t */",
        "    int good;      /* index in st3m_vec_good for a MESSAGE, else -1 */",
        "} st3m_vec_event_t;",
        "",
        "typedef struct {",
        "    const char *name;",
        "    const uint8_t *data;",
        "    size_t len;",
        "    const st3m_vec_event_t *events;",
        "    size_t n_events;",
        "    uint32_t counters[8]; /* frames_ok, crc, length, type, version, flag, cobs, oversize */",
        "} st3m_vec_stream_t;",
        "",
        "static const st3m_vec_good_t st3m_vec_good[] = {",
    ]
    for g in good:
        words = message_words(message_from_fields(g["type"], g["fields"]))
        frame = bytes.fromhex(g["frame"])
        out.append(f'    {{"{g["name"]}", 0x{g["type_id"]:02x}u, {g["seq"]}u, {len(words)}u,')
        out.append("     {" + (", ".join(f"0x{w:08x}u" for w in words) or "0") + "},")
        out.append(f"     {len(frame)}u,")
        out.append("     {" + _c_bytes(frame, "      ") + "}},")
    out += ["};", f"#define ST3M_VEC_N_GOOD {len(good)}u", ""]
    for i, st in enumerate(vectors["streams"]):
        data = b"".join(bytes.fromhex(c) for c in st["chunks"])
        out.append(f"/* {st['name']}: {st['description']} */")
        out.append(f"static const uint8_t st3m_vec_stream_{i}_data[] = {{\n    {_c_bytes(data)}}};")
        if st["events"]:
            out.append(f"static const st3m_vec_event_t st3m_vec_stream_{i}_events[] = {{")
            for ev in st["events"]:
                gi = index[ev["vector"]] if ev["result"] == "message" else -1
                out.append(f"    {{{ev['at']}u, {_C_RESULT[ev['result']]}, {gi}}},")
            out.append("};")
    out.append("")
    out.append("static const st3m_vec_stream_t st3m_vec_streams[] = {")
    for i, st in enumerate(vectors["streams"]):
        n = len(st["events"])
        ev = f"st3m_vec_stream_{i}_events" if n else "NULL"
        counters = ", ".join(f"{st['counters'][c]}u" for c in COUNTER_NAMES)
        out.append(
            f'    {{"{st["name"]}", st3m_vec_stream_{i}_data, sizeof st3m_vec_stream_{i}_data, '
            f"{ev}, {n}u, {{{counters}}}}},"
        )
    out += ["};", f"#define ST3M_VEC_N_STREAMS {len(vectors['streams'])}u", ""]
    out += _render_c_auth(vectors["auth"], max_words)
    return "\n".join(out)


def _render_c_auth(auth: dict[str, Any], max_words: int) -> list[str]:
    """The ``auth`` section as C data (needs st3m_auth.h for the verdicts)."""
    key = bytes.fromhex(auth["key"])
    out = [
        "/* ---- auth: test key, session, authenticated good frames, device-rule streams ---- */",
        f"static const uint8_t st3m_vec_auth_key[32] = {{\n    {_c_bytes(key)}}};",
        f"#define ST3M_VEC_AUTH_SESSION 0x{auth['session']:08x}u",
        "",
        "typedef struct {",
        "    const char *name;",
        "    uint8_t type;",
        "    uint16_t seq;",
        "    uint32_t session, counter;",
        "    uint8_t tag[8];",
        "    size_t n_words;",
        "    uint32_t words[ST3M_VEC_MAX_WORDS];",
        "    size_t frame_len;",
        "    uint8_t frame[ST3M_PROTO_MAX_FRAME];",
        "} st3m_vec_auth_good_t;",
        "",
        "typedef struct {",
        "    size_t len;",
        "    uint8_t frame[ST3M_PROTO_MAX_FRAME];",
        "    uint8_t verdict; /* st3m_auth_verdict_t */",
        "} st3m_vec_auth_frame_t;",
        "",
        "typedef struct {",
        "    const char *name;",
        "    int key_set;",
        "    uint32_t session;",
        "    const st3m_vec_auth_frame_t *frames;",
        "    size_t n_frames;",
        "} st3m_vec_auth_stream_t;",
        "",
        "static const st3m_vec_auth_good_t st3m_vec_auth_good[] = {",
    ]
    for g in auth["good"]:
        words = message_words(message_from_fields(g["type"], g["fields"]))
        assert len(words) <= max_words
        frame = bytes.fromhex(g["frame"])
        out.append(
            f'    {{"{g["name"]}", 0x{g["type_id"]:02x}u, {g["seq"]}u, 0x{g["session"]:08x}u, '
            f"0x{g['counter']:08x}u,"
        )
        out.append("     {" + _c_bytes(bytes.fromhex(g["tag"])) + f"}}, {len(words)}u,")
        out.append("     {" + (", ".join(f"0x{w:08x}u" for w in words) or "0") + "},")
        out.append(f"     {len(frame)}u,")
        out.append("     {" + _c_bytes(frame, "      ") + "}},")
    out += ["};", f"#define ST3M_VEC_AUTH_N_GOOD {len(auth['good'])}u", ""]
    for i, st in enumerate(auth["streams"]):
        out.append(f"/* {st['name']}: {st['description']} */")
        out.append(f"static const st3m_vec_auth_frame_t st3m_vec_auth_stream_{i}[] = {{")
        for f in st["frames"]:
            fr = bytes.fromhex(f["frame"])
            verdict = _C_VERDICT[Verdict(f["verdict"])]
            out.append(f"    {{{len(fr)}u, {{{_c_bytes(fr, '      ')}}}, {verdict}}},")
        out.append("};")
    out.append("static const st3m_vec_auth_stream_t st3m_vec_auth_streams[] = {")
    for i, st in enumerate(auth["streams"]):
        out.append(
            f'    {{"{st["name"]}", {1 if st["key_set"] else 0}, 0x{st["session"]:08x}u, '
            f"st3m_vec_auth_stream_{i}, {len(st['frames'])}u}},"
        )
    out += ["};", f"#define ST3M_VEC_AUTH_N_STREAMS {len(auth['streams'])}u", ""]
    return out


def seed_files(vectors: dict[str, Any]) -> dict[str, bytes]:
    """libFuzzer seeds: every good frame, and every stream's bytes."""
    seeds = {f"good_{g['name']}.bin": bytes.fromhex(g["frame"]) for g in vectors["good"]}
    for st in vectors["streams"]:
        seeds[f"stream_{st['name']}.bin"] = b"".join(bytes.fromhex(c) for c in st["chunks"])
    for g in vectors["auth"]["good"]:
        seeds[f"auth_good_{g['name']}.bin"] = bytes.fromhex(g["frame"])
    for st in vectors["auth"]["streams"]:
        seeds[f"auth_stream_{st['name']}.bin"] = b"".join(bytes.fromhex(f["frame"]) for f in st["frames"])
    return seeds


def _expected_files(vectors: dict[str, Any]) -> dict[Path, bytes]:
    files = {C_INCLUDE_PATH: render_c_include(vectors).encode()}
    files.update({SEEDS_DIR / n: b for n, b in seed_files(vectors).items()})
    files.update({CORE_SEEDS_DIR / n: b for n, b in core_seed_files(vectors).items()})
    return files


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python protocol/tools/protocol_vectors.py", description=__doc__.split("\n")[0]
    )
    ap.add_argument("--check", action="store_true", help="exit 1 if any file is stale")
    ap.add_argument("--regenerate", action="store_true", help="rebuild vectors.json from the codec")
    args = ap.parse_args(argv)
    fresh = render_json(build_vectors())
    if args.regenerate:
        VECTORS_PATH.write_text(fresh)
    current = VECTORS_PATH.read_text() if VECTORS_PATH.is_file() else ""
    vectors = json.loads(current) if current else json.loads(fresh)
    files = _expected_files(vectors)
    if args.check:
        stale = [p for p, b in files.items() if not p.is_file() or p.read_bytes() != b]
        on_disk = {p for d in (SEEDS_DIR, CORE_SEEDS_DIR) if d.is_dir() for p in d.glob("*.bin")}
        extra = sorted(on_disk - set(files))
        if current != fresh:
            stale.insert(0, VECTORS_PATH)
        for p in stale + extra:
            print(f"stale: {p}", file=sys.stderr)
        return 1 if stale or extra else 0
    if not current:
        VECTORS_PATH.write_text(fresh)
    SEEDS_DIR.mkdir(parents=True, exist_ok=True)
    CORE_SEEDS_DIR.mkdir(parents=True, exist_ok=True)
    for p, b in files.items():
        p.write_bytes(b)
    return 0


if __name__ == "__main__":
    sys.exit(main())
