"""Encode st3m messages and decode a byte stream of frames (``protocol/SPEC.md``).

Wire format: body = version u8 (1) | type u8 | flags u8 | seq u16 |
payload | [session u32 | counter u32 | tag 8 bytes, when flags bit 0 (AUTH)
is set] | CRC-32 u32 (``zlib.crc32`` of everything before it), all
little-endian; the body is COBS-encoded and followed by one 0x00. The tag is
the first 8 bytes of HMAC-SHA256(key, every body byte before the tag).

The codec frames and checks integrity; it needs no key. It reports an
authenticated frame's trailer in :attr:`Decoded.auth` (with the bytes the tag
covers), and :mod:`st3m.protocol.auth` judges it with a key.

:func:`encode` builds one frame. :class:`Decoder` is the streaming receiver:
feed it chunks of any size, it returns the messages decoded from them and
counts every dropped frame by :class:`ErrorKind` in :class:`DecodeCounters`.
Its rules, and the order in which a frame's faults are judged, are exactly
those of the C parser ``st3m_parser_feed`` (checked by a differential test).

Floats travel as binary32 and are reported as sent, NaN payloads included
(CPython's own float32 conversion would set the quiet bit of a signalling NaN;
:func:`f32_bits` and :func:`f32_from_bits` keep every bit).
"""

from __future__ import annotations

import hashlib
import hmac
import struct
import zlib
from collections.abc import Callable
from dataclasses import asdict, dataclass, fields
from enum import StrEnum
from typing import Any

from st3m.errors import St3mError
from st3m.protocol import cobs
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
    "PROTOCOL_VERSION",
    "HEADER_LEN",
    "CRC_LEN",
    "FLAG_AUTH",
    "AUTH_TRAILER_LEN",
    "TAG_LEN",
    "PAYLOAD_LEN",
    "MAX_BODY_LEN",
    "MAX_ENCODED_LEN",
    "MAX_FRAME_LEN",
    "frame_len",
    "encode",
    "encode_body",
    "frame_body",
    "decode_frame",
    "Auth",
    "AuthTrailer",
    "auth_tag",
    "Decoded",
    "DecodeCounters",
    "COUNTER_NAMES",
    "Decoder",
    "ErrorKind",
    "f32_bits",
    "f32_from_bits",
]

PROTOCOL_VERSION = 1
HEADER_LEN = 5
"""version, type, flags, seq (bytes)."""
CRC_LEN = 4
FLAG_AUTH = 0x01
"""flags bit 0: the frame is authenticated (session, counter and tag before the CRC)."""
TAG_LEN = 8
"""Bytes of HMAC-SHA256 kept as the tag."""
AUTH_TRAILER_LEN = 4 + 4 + TAG_LEN
"""session u32, counter u32, tag: what AUTH adds to a body (16 bytes)."""
PAYLOAD_LEN: dict[int, int] = {
    MessageType.COMMAND: 20,
    MessageType.ARM: 1,
    MessageType.KEY_SET: 32,
    MessageType.KEY_CLEAR: 0,
    MessageType.NAV_UPLINK: 80,
    MessageType.TELEMETRY: 48,
    MessageType.STATUS: 28,
    MessageType.KEY_INFO: 5,
    MessageType.ALT_SENSORS: 17,
    MessageType.PARAM_GET: 2,
    MessageType.PARAM_SET: 6,
    MessageType.PARAM_SAVE: 0,
    MessageType.OUTPUT_TEST: 7,
    MessageType.PARAM_VALUE: 32,
    MessageType.SETUP_ACK: 5,
}
"""Payload size in bytes, by message type."""
MAX_BODY_LEN = HEADER_LEN + max(PAYLOAD_LEN.values()) + AUTH_TRAILER_LEN + CRC_LEN
"""105 bytes: the authenticated NAV_UPLINK body."""
MAX_ENCODED_LEN = cobs.max_encoded_len(MAX_BODY_LEN)
"""106 bytes: the longest valid run between delimiters; a longer run is oversize."""
MAX_FRAME_LEN = MAX_ENCODED_LEN + 1
"""107 bytes: the longest frame on the wire, delimiter included."""

_MIN_BODY_LEN = HEADER_LEN + CRC_LEN
_HEADER = struct.Struct("<BBBH")
_CRC = struct.Struct("<I")
_F32 = struct.Struct("<f")
_U32 = struct.Struct("<I")
_F64 = struct.Struct("<d")
_U64 = struct.Struct("<Q")
_SESSION_COUNTER = struct.Struct("<II")


class ErrorKind(StrEnum):
    """Why a frame was dropped; each kind has its own counter."""

    COBS = "cobs"
    LENGTH = "length"
    CRC = "crc"
    VERSION = "version"
    FLAGS = "flags"
    TYPE = "type"
    OVERSIZE = "oversize"


_COUNTER_OF: dict[ErrorKind, str] = {
    ErrorKind.COBS: "cobs_errors",
    ErrorKind.LENGTH: "length_errors",
    ErrorKind.CRC: "crc_errors",
    ErrorKind.VERSION: "version_errors",
    ErrorKind.FLAGS: "flag_errors",
    ErrorKind.TYPE: "type_errors",
    ErrorKind.OVERSIZE: "oversize_errors",
}


# --------------------------------------------------------------------------- floats


def f32_bits(x: float) -> int:
    """The binary32 bit pattern (u32) that :func:`encode` sends for ``x``.

    Finite values round to nearest binary32; a NaN keeps its sign and the top
    23 bits of its payload (a payload that would become zero gets the quiet
    bit, so a NaN never turns into an infinity). Raises ``OverflowError`` for a
    finite value beyond the binary32 range.
    """
    if x != x:
        d = _U64.unpack(_F64.pack(x))[0]
        mant = (d >> 29) & 0x7FFFFF
        return ((d >> 32) & 0x80000000) | 0x7F800000 | (mant or 0x400000)
    return _U32.unpack(_F32.pack(x))[0]


def f32_from_bits(bits: int) -> float:
    """The float holding binary32 ``bits`` exactly (NaN payloads kept bit for bit)."""
    if bits & 0x7F800000 == 0x7F800000 and bits & 0x7FFFFF:
        d = ((bits & 0x80000000) << 32) | (0x7FF << 52) | ((bits & 0x7FFFFF) << 29)
        return _F64.unpack(_U64.pack(d))[0]
    return _F32.unpack(_U32.pack(bits & 0xFFFFFFFF))[0]


# --------------------------------------------------------------------------- layouts


@dataclass(frozen=True, slots=True)
class _Layout:
    """How one message type maps to its payload struct."""

    type: MessageType
    payload: struct.Struct  # floats as f32
    payload_bits: struct.Struct  # the same with floats as u32 bit patterns
    floats: slice  # which unpacked fields are floats
    flatten: Callable[[Any], tuple]
    build: Callable[[tuple], Message]

    @property
    def body_len(self) -> int:
        return HEADER_LEN + self.payload.size + CRC_LEN


def _need(name: str, value: tuple, n: int) -> tuple:
    if len(value) != n:
        raise St3mError(f"{name} needs {n} values, got {len(value)}: {value!r}")
    return value


def _flat_command(m: Command) -> tuple:
    return (*_need("Command.throttle", m.throttle, 3), *_need("Command.tilt", m.tilt, 2))


def _flat_nav_uplink(m: NavUplink) -> tuple:
    return (
        m.t_meas_us,
        m.t_ref_us,
        *_need("NavUplink.pos", m.pos, 3),
        *_need("NavUplink.vel", m.vel, 3),
        m.pos_sigma,
        m.vel_sigma,
        *_need("NavUplink.ref_pos", m.ref_pos, 3),
        *_need("NavUplink.ref_vel", m.ref_vel, 3),
        *_need("NavUplink.ref_acc", m.ref_acc, 3),
        m.ref_yaw,
    )


def _build_nav_uplink(f: tuple) -> NavUplink:
    return NavUplink(f[0], f[1], f[2:5], f[5:8], f[8], f[9], f[10:13], f[13:16], f[16:19], f[19])


def _flat_telemetry(m: Telemetry) -> tuple:
    return (
        m.time_us,
        *_need("Telemetry.accel", m.accel, 3),
        *_need("Telemetry.gyro", m.gyro, 3),
        *_need("Telemetry.quat", m.quat, 4),
        m.last_cmd_seq,
        m.state,
        m.flags,
    )


def _flat_status(m: Status) -> tuple:
    return (
        m.time_us,
        m.frames_ok,
        m.crc_errors,
        m.framing_errors,
        m.rejected_commands,
        m.loop_overruns,
        m.battery_mv,
        m.auth_rejected,
    )


def _flat_key_set(m: KeySet) -> tuple:
    if not isinstance(m.key, bytes | bytearray) or len(m.key) != 32:
        raise St3mError("KeySet.key must be 32 bytes (a key from `st3m key new`)")
    return (bytes(m.key),)


def _flat_key_info(m: KeyInfo) -> tuple:
    if not isinstance(m.key_id, bytes | bytearray) or len(m.key_id) != 4:
        raise St3mError("KeyInfo.key_id must be 4 bytes (the first 4 of SHA-256(key))")
    return (bytes(m.key_id), m.key_set)


def _flat_param_value(m: ParamValue) -> tuple:
    if not isinstance(m.name, bytes | bytearray) or len(m.name) > 20:
        raise St3mError("ParamValue.name must be at most 20 bytes (ASCII)")
    return (m.index, m.count, m.value, m.result, m.load_status, m.unsaved, m.reserved, bytes(m.name))


_LAYOUTS = (
    _Layout(
        MessageType.COMMAND,
        struct.Struct("<5f"),
        struct.Struct("<5I"),
        slice(0, 5),
        _flat_command,
        lambda f: Command((f[0], f[1], f[2]), (f[3], f[4])),
    ),
    _Layout(
        MessageType.ARM,
        struct.Struct("<B"),
        struct.Struct("<B"),
        slice(0, 0),
        lambda m: (m.arm,),
        lambda f: Arm(f[0]),
    ),
    _Layout(
        MessageType.NAV_UPLINK,
        struct.Struct("<2I18f"),
        struct.Struct("<2I18I"),
        slice(2, 20),
        _flat_nav_uplink,
        _build_nav_uplink,
    ),
    _Layout(
        MessageType.TELEMETRY,
        struct.Struct("<I10fHBB"),
        struct.Struct("<I10IHBB"),
        slice(1, 11),
        _flat_telemetry,
        lambda f: Telemetry(f[0], f[1:4], f[4:7], f[7:11], f[11], f[12], f[13]),
    ),
    _Layout(
        MessageType.STATUS,
        struct.Struct("<5I2HI"),
        struct.Struct("<5I2HI"),
        slice(0, 0),
        _flat_status,
        lambda f: Status(*f),
    ),
    _Layout(
        MessageType.KEY_SET,
        struct.Struct("<32s"),
        struct.Struct("<32s"),
        slice(0, 0),
        _flat_key_set,
        lambda f: KeySet(f[0]),
    ),
    _Layout(
        MessageType.KEY_CLEAR,
        struct.Struct("<"),
        struct.Struct("<"),
        slice(0, 0),
        lambda m: (),
        lambda f: KeyClear(),
    ),
    _Layout(
        MessageType.KEY_INFO,
        struct.Struct("<4sB"),
        struct.Struct("<4sB"),
        slice(0, 0),
        _flat_key_info,
        lambda f: KeyInfo(f[0], f[1]),
    ),
    _Layout(
        MessageType.ALT_SENSORS,
        struct.Struct("<2I2fB"),
        struct.Struct("<2I2IB"),
        slice(2, 4),
        lambda m: (m.baro_t_us, m.range_t_us, m.baro_alt_m, m.range_m, m.flags),
        lambda f: AltSensors(*f),
    ),
    _Layout(
        MessageType.PARAM_GET,
        struct.Struct("<H"),
        struct.Struct("<H"),
        slice(0, 0),
        lambda m: (m.index,),
        lambda f: ParamGet(f[0]),
    ),
    _Layout(
        MessageType.PARAM_SET,
        struct.Struct("<Hf"),
        struct.Struct("<HI"),
        slice(1, 2),
        lambda m: (m.index, m.value),
        lambda f: ParamSet(f[0], f[1]),
    ),
    _Layout(
        MessageType.PARAM_SAVE,
        struct.Struct("<"),
        struct.Struct("<"),
        slice(0, 0),
        lambda m: (),
        lambda f: ParamSave(),
    ),
    _Layout(
        MessageType.OUTPUT_TEST,
        struct.Struct("<BfH"),
        struct.Struct("<BIH"),
        slice(1, 2),
        lambda m: (m.mask, m.value, m.duration_ms),
        lambda f: OutputTest(f[0], f[1], f[2]),
    ),
    _Layout(
        MessageType.PARAM_VALUE,
        struct.Struct("<HHf4B20s"),
        struct.Struct("<HHI4B20s"),
        slice(2, 3),
        _flat_param_value,
        lambda f: ParamValue(*f),
    ),
    _Layout(
        MessageType.SETUP_ACK,
        struct.Struct("<BBHB"),
        struct.Struct("<BBHB"),
        slice(0, 0),
        lambda m: (m.request_type, m.result, m.request_seq, m.load_status),
        lambda f: SetupAck(*f),
    ),
)
_BY_TYPE: dict[int, _Layout] = {lay.type.value: lay for lay in _LAYOUTS}
_BY_CLASS: dict[type, _Layout] = {
    Command: _BY_TYPE[MessageType.COMMAND],
    Arm: _BY_TYPE[MessageType.ARM],
    NavUplink: _BY_TYPE[MessageType.NAV_UPLINK],
    Telemetry: _BY_TYPE[MessageType.TELEMETRY],
    Status: _BY_TYPE[MessageType.STATUS],
    KeySet: _BY_TYPE[MessageType.KEY_SET],
    KeyClear: _BY_TYPE[MessageType.KEY_CLEAR],
    KeyInfo: _BY_TYPE[MessageType.KEY_INFO],
    AltSensors: _BY_TYPE[MessageType.ALT_SENSORS],
    ParamGet: _BY_TYPE[MessageType.PARAM_GET],
    ParamSet: _BY_TYPE[MessageType.PARAM_SET],
    ParamSave: _BY_TYPE[MessageType.PARAM_SAVE],
    OutputTest: _BY_TYPE[MessageType.OUTPUT_TEST],
    ParamValue: _BY_TYPE[MessageType.PARAM_VALUE],
    SetupAck: _BY_TYPE[MessageType.SETUP_ACK],
}
assert all(_BY_TYPE[t].payload.size == n for t, n in PAYLOAD_LEN.items())


def frame_len(msg_type: int, auth: bool = False) -> int:
    """Bytes on the wire for one frame of ``msg_type`` (authenticated if ``auth``), delimiter included."""
    try:
        body = _BY_TYPE[msg_type].body_len + (AUTH_TRAILER_LEN if auth else 0)
    except KeyError:
        raise St3mError(f"unknown st3m message type {msg_type:#04x}") from None
    return cobs.max_encoded_len(body) + 1


@dataclass(frozen=True, slots=True)
class Auth:
    """What makes a frame authenticated: the key that signs it, the session and the counter.

    Attributes:
        key: the 32-byte link key.
        session: u32, the device's boot session S.
        counter: u32, the sender's counter in that session (1, 2, ...).
    """

    key: bytes
    session: int
    counter: int


def auth_tag(key: bytes, signed: bytes) -> bytes:
    """The tag: the first 8 bytes of HMAC-SHA256(key, signed)."""
    return hmac.new(key, signed, hashlib.sha256).digest()[:TAG_LEN]


# --------------------------------------------------------------------------- encode


def encode_body(msg: Message, seq: int, auth: Auth | None = None) -> bytes:
    """The frame body of ``msg`` (header, payload, [auth trailer], CRC), before COBS."""
    lay = _BY_CLASS.get(type(msg))
    if lay is None:
        raise St3mError(f"cannot encode {type(msg).__name__}: expected Command, Arm, Telemetry or Status")
    if not 0 <= seq <= 0xFFFF:
        raise St3mError(f"sequence number must be 0..65535 (wrap it with & 0xFFFF), got {seq}")
    fields = lay.flatten(msg)
    try:
        floats = fields[lay.floats]
        if floats and (s := sum(floats)) != s:  # some NaN (or inf - inf): keep its bits
            bits = tuple(f32_bits(x) for x in floats)
            fields = fields[: lay.floats.start] + bits + fields[lay.floats.stop :]
            payload = lay.payload_bits.pack(*fields)
        else:
            payload = lay.payload.pack(*fields)
    except (struct.error, OverflowError, TypeError) as exc:
        raise St3mError(
            f"cannot encode {msg!r}: {exc} (integers must fit their field, floats the binary32 range)"
        ) from None
    if auth is None:
        head = _HEADER.pack(PROTOCOL_VERSION, lay.type, 0, seq) + payload
    else:
        if not (0 <= auth.session <= 0xFFFFFFFF and 0 <= auth.counter <= 0xFFFFFFFF):
            raise St3mError(f"session and counter must be u32, got {auth.session}, {auth.counter}")
        signed = (
            _HEADER.pack(PROTOCOL_VERSION, lay.type, FLAG_AUTH, seq)
            + payload
            + _SESSION_COUNTER.pack(auth.session, auth.counter)
        )
        head = signed + auth_tag(auth.key, signed)
    return head + _CRC.pack(zlib.crc32(head))


def frame_body(body: bytes) -> bytes:
    """Put any body on the wire: COBS-encode it and append the 0x00 delimiter."""
    return cobs.encode(body) + b"\x00"


def encode(msg: Message, seq: int, auth: Auth | None = None) -> bytes:
    """One complete frame for ``msg`` with sequence number ``seq`` (0..65535).

    With ``auth`` the frame is authenticated (flags bit 0, session, counter,
    tag). Raises :class:`~st3m.errors.St3mError` for a field out of its range.
    """
    return cobs.encode(encode_body(msg, seq, auth)) + b"\x00"


# --------------------------------------------------------------------------- decode


@dataclass(frozen=True, slots=True)
class AuthTrailer:
    """The authenticated part of a received frame (not yet judged: see :mod:`st3m.protocol.auth`).

    Attributes:
        session: u32 session S the sender put in the frame.
        counter: u32 counter the sender put in the frame.
        tag: the 8 tag bytes as received.
        signed: every body byte before the tag (what the tag must cover).
    """

    session: int
    counter: int
    tag: bytes
    signed: bytes


@dataclass(frozen=True, slots=True)
class Decoded:
    """One received message, the sender's sequence number (u16) and, if authenticated, its trailer."""

    seq: int
    message: Message
    auth: AuthTrailer | None = None


def decode_frame(run: bytes) -> Decoded | ErrorKind:
    """Judge one COBS run (the bytes between two delimiters, neither included).

    Faults are checked in this order, and the first one found is the answer:
    OVERSIZE (run longer than ``MAX_ENCODED_LEN``), COBS, LENGTH (body shorter
    than header + CRC), CRC, VERSION, FLAGS (a bit other than AUTH), TYPE,
    LENGTH (body not the size of its type, with the 16-byte trailer when
    AUTH is set). An empty run is not a frame: pass only non-empty runs.
    """
    if len(run) > MAX_ENCODED_LEN:
        return ErrorKind.OVERSIZE
    body = cobs.decode(run)
    if body is None:
        return ErrorKind.COBS
    return _decode_body(body)


def _decode_body(body: bytes) -> Decoded | ErrorKind:
    n = len(body)
    if n < _MIN_BODY_LEN:
        return ErrorKind.LENGTH
    if zlib.crc32(body[:-4]) != _CRC.unpack_from(body, n - 4)[0]:
        return ErrorKind.CRC
    if body[0] != PROTOCOL_VERSION:
        return ErrorKind.VERSION
    flags = body[2]
    if flags & ~FLAG_AUTH:
        return ErrorKind.FLAGS
    lay = _BY_TYPE.get(body[1])
    if lay is None:
        return ErrorKind.TYPE
    if n != lay.body_len + (AUTH_TRAILER_LEN if flags else 0):
        return ErrorKind.LENGTH
    fields = lay.payload.unpack_from(body, HEADER_LEN)
    floats = fields[lay.floats]
    if floats and (s := sum(floats)) != s:  # a NaN: rebuild floats from their bits
        fl = lay.floats
        exact = tuple(f32_from_bits(b) for b in lay.payload_bits.unpack_from(body, HEADER_LEN)[fl])
        fields = fields[: fl.start] + exact + fields[fl.stop :]
    if flags:
        t = n - CRC_LEN - TAG_LEN
        session, counter = _SESSION_COUNTER.unpack_from(body, t - 8)
        trailer = AuthTrailer(session, counter, body[t : t + TAG_LEN], body[:t])
        return Decoded(body[3] | body[4] << 8, lay.build(fields), trailer)
    return Decoded(body[3] | body[4] << 8, lay.build(fields))


@dataclass(slots=True)
class DecodeCounters:
    """What a :class:`Decoder` has seen; every counter only grows.

    Same names and meaning as ``st3m_parser_counters_t`` in C.
    """

    frames_ok: int = 0
    crc_errors: int = 0
    length_errors: int = 0
    type_errors: int = 0
    version_errors: int = 0
    flag_errors: int = 0
    cobs_errors: int = 0
    oversize_errors: int = 0

    @property
    def framing_errors(self) -> int:
        """Frames dropped for a reason other than CRC (what STATUS.framing_errors reports)."""
        return (
            self.length_errors
            + self.type_errors
            + self.version_errors
            + self.flag_errors
            + self.cobs_errors
            + self.oversize_errors
        )

    def count(self, kind: ErrorKind) -> int:
        """The counter of one error kind."""
        return getattr(self, _COUNTER_OF[kind])

    def as_dict(self) -> dict[str, int]:
        return asdict(self)


# The counter names, in the order of ``st3m_parser_counters_t`` (the C mirrors use this).
COUNTER_NAMES = tuple(f.name for f in fields(DecodeCounters))


class Decoder:
    """Streaming receiver: feed arbitrary chunks, get the messages they complete.

    State between calls is only the bytes of the unfinished frame (at most
    ``MAX_ENCODED_LEN``) and whether an oversize run is being discarded, so
    memory is bounded whatever arrives. Decoding one frame never depends on
    earlier frames.
    """

    def __init__(self) -> None:
        self.counters = DecodeCounters()
        self._pending = b""
        self._discarding = False

    def reset(self) -> None:
        """Forget any unfinished frame (the counters are kept)."""
        self._pending = b""
        self._discarding = False

    def feed(self, chunk: bytes | bytearray | memoryview) -> list[Decoded]:
        """Process ``chunk``; returns the messages completed by it, in order."""
        out: list[Decoded] = []
        self._feed(chunk, out, False)
        return out

    def feed_events(self, chunk: bytes | bytearray | memoryview) -> list[Decoded | ErrorKind]:
        """Like :meth:`feed`, but also lists each dropped frame's :class:`ErrorKind` in order."""
        out: list[Decoded | ErrorKind] = []
        self._feed(chunk, out, True)
        return out

    def _error(self, kind: ErrorKind, out: list, keep: bool) -> None:
        name = _COUNTER_OF[kind]
        setattr(self.counters, name, getattr(self.counters, name) + 1)
        if keep:
            out.append(kind)

    def _feed(self, chunk: bytes | bytearray | memoryview, out: list, keep: bool) -> None:
        if type(chunk) is not bytes:
            chunk = bytes(chunk)
        data = self._pending + chunk if self._pending else chunk
        find = data.find
        pos = 0
        if self._discarding:
            end = find(0)
            if end < 0:
                return
            self._discarding = False
            pos = end + 1
        decode_run = cobs.decode
        decode_body = _decode_body
        ok = 0
        try:
            while (end := find(0, pos)) >= 0:
                if end != pos:
                    if end - pos > MAX_ENCODED_LEN:
                        self._error(ErrorKind.OVERSIZE, out, keep)
                    else:
                        body = decode_run(data[pos:end])
                        r = ErrorKind.COBS if body is None else decode_body(body)
                        if r.__class__ is Decoded:
                            out.append(r)
                            ok += 1
                        else:
                            self._error(r, out, keep)
                pos = end + 1
        finally:
            self.counters.frames_ok += ok
        tail = data[pos:]
        if len(tail) > MAX_ENCODED_LEN:
            self._error(ErrorKind.OVERSIZE, out, keep)
            self._discarding = True
            tail = b""
        self._pending = tail
