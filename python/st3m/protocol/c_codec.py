"""The C protocol codec of the firmware core, through :mod:`ctypes` (host build).

Used by the differential test (C and Python decoders must agree) and by the
benchmark. The ctypes structures mirror ``st3m_protocol.h``; float fields are
declared as ``c_uint32`` so that their bits reach Python untouched (reading a
``c_float`` would convert through the FPU and quiet a signalling NaN), and
:func:`load` checks every mirrored ``sizeof`` against the C library.
"""

from __future__ import annotations

import ctypes
from ctypes import POINTER, Structure, Union, byref, c_size_t, c_uint8, c_uint16, c_uint32

from st3m.errors import St3mError
from st3m.protocol.codec import (
    COUNTER_NAMES,
    MAX_ENCODED_LEN,
    TAG_LEN,
    Auth,
    AuthTrailer,
    Decoded,
    ErrorKind,
    f32_from_bits,
)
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

__all__ = ["CParser", "HmacKey", "c_encode", "c_hmac_sha256", "load", "RESULT_KIND", "RESULT_MESSAGE"]

RESULT_MESSAGE = 1
RESULT_KIND: dict[int, ErrorKind] = {
    2: ErrorKind.CRC,
    3: ErrorKind.LENGTH,
    4: ErrorKind.TYPE,
    5: ErrorKind.VERSION,
    6: ErrorKind.FLAGS,
    7: ErrorKind.COBS,
    8: ErrorKind.OVERSIZE,
}
"""``st3m_parse_result_t`` error codes and their :class:`ErrorKind`."""


class _Command(Structure):
    _fields_ = [("throttle", c_uint32 * 3), ("tilt", c_uint32 * 2)]


class _Arm(Structure):
    _fields_ = [("arm", c_uint8)]


class _NavUplink(Structure):
    _fields_ = [
        ("t_meas_us", c_uint32),
        ("t_ref_us", c_uint32),
        ("pos", c_uint32 * 3),
        ("vel", c_uint32 * 3),
        ("pos_sigma", c_uint32),
        ("vel_sigma", c_uint32),
        ("ref_pos", c_uint32 * 3),
        ("ref_vel", c_uint32 * 3),
        ("ref_acc", c_uint32 * 3),
        ("ref_yaw", c_uint32),
    ]


class _Telemetry(Structure):
    _fields_ = [
        ("time_us", c_uint32),
        ("accel", c_uint32 * 3),
        ("gyro", c_uint32 * 3),
        ("quat", c_uint32 * 4),
        ("last_cmd_seq", c_uint16),
        ("state", c_uint8),
        ("flags", c_uint8),
    ]


class _Status(Structure):
    _fields_ = [
        ("time_us", c_uint32),
        ("frames_ok", c_uint32),
        ("crc_errors", c_uint32),
        ("framing_errors", c_uint32),
        ("rejected_commands", c_uint32),
        ("loop_overruns", c_uint16),
        ("battery_mv", c_uint16),
        ("auth_rejected", c_uint32),
    ]


class _KeySet(Structure):
    _fields_ = [("key", c_uint8 * 32)]


class _KeyInfo(Structure):
    _fields_ = [("key_id", c_uint8 * 4), ("key_set", c_uint8)]


class _AltSensors(Structure):
    _fields_ = [
        ("baro_t_us", c_uint32),
        ("range_t_us", c_uint32),
        ("baro_alt_m", c_uint32),
        ("range_m", c_uint32),
        ("flags", c_uint8),
    ]


class _ParamGet(Structure):
    _fields_ = [("index", c_uint16)]


class _ParamSet(Structure):
    _fields_ = [("index", c_uint16), ("value", c_uint32)]


class _OutputTest(Structure):
    _fields_ = [("mask", c_uint8), ("value", c_uint32), ("duration_ms", c_uint16)]


class _ParamValue(Structure):
    _fields_ = [
        ("index", c_uint16),
        ("count", c_uint16),
        ("value", c_uint32),
        ("result", c_uint8),
        ("load_status", c_uint8),
        ("unsaved", c_uint8),
        ("reserved", c_uint8),
        ("name", c_uint8 * 20),
    ]


class _SetupAck(Structure):
    _fields_ = [
        ("request_type", c_uint8),
        ("result", c_uint8),
        ("request_seq", c_uint16),
        ("load_status", c_uint8),
    ]


class _AuthTrailer(Structure):
    _fields_ = [("session", c_uint32), ("counter", c_uint32), ("tag", c_uint8 * TAG_LEN)]


class _U(Union):
    _fields_ = [
        ("command", _Command),
        ("arm", _Arm),
        ("nav_uplink", _NavUplink),
        ("telemetry", _Telemetry),
        ("status", _Status),
        ("key_set", _KeySet),
        ("key_info", _KeyInfo),
        ("alt_sensors", _AltSensors),
        ("param_get", _ParamGet),
        ("param_set", _ParamSet),
        ("output_test", _OutputTest),
        ("param_value", _ParamValue),
        ("setup_ack", _SetupAck),
    ]


class _Msg(Structure):
    _fields_ = [("type", c_uint8), ("flags", c_uint8), ("seq", c_uint16), ("u", _U), ("auth", _AuthTrailer)]


class _Counters(Structure):
    _fields_ = [(name, c_uint32) for name in COUNTER_NAMES]


class _Parser(Structure):
    _fields_ = [
        ("counters", _Counters),
        ("buf", c_uint8 * MAX_ENCODED_LEN),
        ("len", c_uint8),
        ("discarding", c_uint8),
        ("body_len", c_uint8),
    ]


class _Event(Structure):
    _fields_ = [("offset", c_size_t), ("result", c_uint8), ("msg", _Msg)]


_lib: ctypes.CDLL | None = None


def load() -> ctypes.CDLL:
    """The host core with the protocol signatures declared and layouts checked."""
    global _lib
    if _lib is not None:
        return _lib
    from st3m.firmware.hostlib import load_core

    lib = load_core()
    lib.st3m_parser_init.argtypes = [POINTER(_Parser)]
    lib.st3m_parser_init.restype = None
    lib.st3m_parser_feed.argtypes = [POINTER(_Parser), c_uint8, POINTER(_Msg)]
    lib.st3m_parser_feed.restype = ctypes.c_int
    lib.st3m_parser_framing_errors.argtypes = [POINTER(_Parser)]
    lib.st3m_parser_framing_errors.restype = c_uint32
    lib.st3m_encode.argtypes = [POINTER(_Msg), ctypes.c_char_p, c_size_t]
    lib.st3m_encode.restype = c_size_t
    lib.st3m_parser_body.argtypes = [POINTER(_Parser), POINTER(c_size_t)]
    lib.st3m_parser_body.restype = ctypes.POINTER(c_uint8)
    lib.st3m_parse_buffer.argtypes = [
        POINTER(_Parser),
        ctypes.c_char_p,
        c_size_t,
        POINTER(_Event),
        c_size_t,
        POINTER(c_size_t),
    ]
    lib.st3m_parse_buffer.restype = c_size_t
    lib.st3m_encode_signed.argtypes = [POINTER(_Msg), ctypes.c_void_p, ctypes.c_char_p, c_size_t]
    lib.st3m_encode_signed.restype = c_size_t
    lib.st3m_hmac_key_init.argtypes = [ctypes.c_void_p, ctypes.c_char_p, c_size_t]
    lib.st3m_hmac_key_init.restype = None
    cp = ctypes.c_char_p
    lib.st3m_hmac_sha256_raw.argtypes = [cp, c_size_t, cp, c_size_t, cp]
    lib.st3m_hmac_sha256_raw.restype = None
    for fn in ("st3m_sizeof_msg", "st3m_sizeof_parser", "st3m_sizeof_parse_event"):
        getattr(lib, fn).argtypes = []
        getattr(lib, fn).restype = c_size_t
    sizes = {
        "st3m_msg_t": (lib.st3m_sizeof_msg(), ctypes.sizeof(_Msg)),
        "st3m_parser_t": (lib.st3m_sizeof_parser(), ctypes.sizeof(_Parser)),
        "st3m_parse_event_t": (lib.st3m_sizeof_parse_event(), ctypes.sizeof(_Event)),
    }
    bad = {k: v for k, v in sizes.items() if v[0] != v[1]}
    if bad:
        raise St3mError(
            f"ctypes mirror of st3m_protocol.h is out of date (C size, ctypes size): {bad}; "
            "update st3m/protocol/c_codec.py"
        )
    _lib = lib
    return lib


def _floats(arr) -> tuple[float, ...]:
    return tuple(f32_from_bits(b) for b in arr)


def _message(m: _Msg) -> Message:
    u = m.u
    if m.type == MessageType.COMMAND:
        return Command(_floats(u.command.throttle), _floats(u.command.tilt))  # type: ignore[arg-type]
    if m.type == MessageType.ARM:
        return Arm(u.arm.arm)
    if m.type == MessageType.NAV_UPLINK:
        n = u.nav_uplink
        return NavUplink(
            n.t_meas_us,
            n.t_ref_us,
            _floats(n.pos),  # type: ignore[arg-type]
            _floats(n.vel),  # type: ignore[arg-type]
            f32_from_bits(n.pos_sigma),
            f32_from_bits(n.vel_sigma),
            _floats(n.ref_pos),  # type: ignore[arg-type]
            _floats(n.ref_vel),  # type: ignore[arg-type]
            _floats(n.ref_acc),  # type: ignore[arg-type]
            f32_from_bits(n.ref_yaw),
        )
    if m.type == MessageType.TELEMETRY:
        t = u.telemetry
        return Telemetry(
            t.time_us,
            _floats(t.accel),  # type: ignore[arg-type]
            _floats(t.gyro),  # type: ignore[arg-type]
            _floats(t.quat),  # type: ignore[arg-type]
            t.last_cmd_seq,
            t.state,
            t.flags,
        )
    if m.type == MessageType.STATUS:
        s = u.status
        return Status(
            s.time_us,
            s.frames_ok,
            s.crc_errors,
            s.framing_errors,
            s.rejected_commands,
            s.loop_overruns,
            s.battery_mv,
            s.auth_rejected,
        )
    if m.type == MessageType.KEY_SET:
        return KeySet(bytes(u.key_set.key))
    if m.type == MessageType.KEY_CLEAR:
        return KeyClear()
    if m.type == MessageType.KEY_INFO:
        return KeyInfo(bytes(u.key_info.key_id), u.key_info.key_set)
    if m.type == MessageType.ALT_SENSORS:
        a = u.alt_sensors
        return AltSensors(
            a.baro_t_us, a.range_t_us, f32_from_bits(a.baro_alt_m), f32_from_bits(a.range_m), a.flags
        )
    if m.type == MessageType.PARAM_GET:
        return ParamGet(u.param_get.index)
    if m.type == MessageType.PARAM_SET:
        return ParamSet(u.param_set.index, f32_from_bits(u.param_set.value))
    if m.type == MessageType.PARAM_SAVE:
        return ParamSave()
    if m.type == MessageType.OUTPUT_TEST:
        t = u.output_test
        return OutputTest(t.mask, f32_from_bits(t.value), t.duration_ms)
    if m.type == MessageType.PARAM_VALUE:
        v = u.param_value
        return ParamValue(
            v.index,
            v.count,
            f32_from_bits(v.value),
            v.result,
            v.load_status,
            v.unsaved,
            v.reserved,
            bytes(v.name),
        )
    if m.type == MessageType.SETUP_ACK:
        a = u.setup_ack
        return SetupAck(a.request_type, a.result, a.request_seq, a.load_status)
    raise St3mError(f"C parser returned a message of unknown type {m.type:#04x}")


def _decoded(m: _Msg) -> Decoded:
    if not m.flags:
        return Decoded(m.seq, _message(m))
    # The C parser reports the trailer; the bytes the tag covers are rebuilt by
    # the C encoder (the codec is exact), so a Python verifier can judge them.
    a = m.auth
    raw = _encode_msg(m, 160)
    from st3m.protocol import cobs

    body = cobs.decode(raw[:-1]) if raw else None
    signed = body[: -(TAG_LEN + 4)] if body else b""
    return Decoded(m.seq, _message(m), AuthTrailer(a.session, a.counter, bytes(a.tag), signed))


class CParser:
    """A caller-owned ``st3m_parser_t`` driven from Python."""

    def __init__(self) -> None:
        self._lib = load()
        self._p = _Parser()
        self._lib.st3m_parser_init(byref(self._p))

    def feed_events(self, data: bytes, max_events: int = 4096) -> list[tuple[int, Decoded | ErrorKind]]:
        """Feed ``data``; returns ``(offset, Decoded or ErrorKind)`` for every event."""
        out: list[tuple[int, Decoded | ErrorKind]] = []
        events = (_Event * max_events)()
        consumed = c_size_t(0)
        pos = 0
        while pos < len(data):
            chunk = data[pos:]
            n = self._lib.st3m_parse_buffer(
                byref(self._p), chunk, len(chunk), events, max_events, byref(consumed)
            )
            for ev in events[:n]:
                item = _decoded(ev.msg) if ev.result == RESULT_MESSAGE else RESULT_KIND[ev.result]
                out.append((pos + ev.offset, item))
            pos += consumed.value
        return out

    def count(self, data: bytes) -> int:
        """Feed ``data`` without storing events (one C call); returns the number of events."""
        return self._lib.st3m_parse_buffer(byref(self._p), data, len(data), None, 0, None)

    @property
    def counters(self) -> dict[str, int]:
        c = self._p.counters
        return {name: getattr(c, name) for name, _ in _Counters._fields_}

    @property
    def framing_errors(self) -> int:
        return self._lib.st3m_parser_framing_errors(byref(self._p))


def _encode_msg(m: _Msg, buf_size: int) -> bytes:
    buf = ctypes.create_string_buffer(max(buf_size, 1))
    n = load().st3m_encode(byref(m), buf, buf_size)
    return buf.raw[:n]


def c_encode(msg: Message, seq: int, buf_size: int = 128, auth: Auth | None = None) -> bytes:
    """Encode with the C encoder (``st3m_encode``); ``b""`` when it returns 0.

    With ``auth`` the frame is authenticated: the C side writes session and
    counter, and the tag computed by the C HMAC (``st3m_encode_signed``).
    """
    from st3m.protocol.codec import f32_bits

    lib = load()
    m = _Msg()
    m.type = int(msg.TYPE)
    m.seq = seq
    if isinstance(msg, Command):
        m.u.command.throttle[:] = [f32_bits(x) for x in msg.throttle]
        m.u.command.tilt[:] = [f32_bits(x) for x in msg.tilt]
    elif isinstance(msg, Arm):
        m.u.arm.arm = msg.arm
    elif isinstance(msg, NavUplink):
        n = m.u.nav_uplink
        n.t_meas_us, n.t_ref_us = msg.t_meas_us, msg.t_ref_us
        for name in ("pos", "vel", "ref_pos", "ref_vel", "ref_acc"):
            getattr(n, name)[:] = [f32_bits(x) for x in getattr(msg, name)]
        n.pos_sigma, n.vel_sigma = f32_bits(msg.pos_sigma), f32_bits(msg.vel_sigma)
        n.ref_yaw = f32_bits(msg.ref_yaw)
    elif isinstance(msg, Telemetry):
        t = m.u.telemetry
        t.time_us = msg.time_us
        t.accel[:] = [f32_bits(x) for x in msg.accel]
        t.gyro[:] = [f32_bits(x) for x in msg.gyro]
        t.quat[:] = [f32_bits(x) for x in msg.quat]
        t.last_cmd_seq, t.state, t.flags = msg.last_cmd_seq, msg.state, msg.flags
    elif isinstance(msg, Status):
        s = m.u.status
        for name in (f[0] for f in _Status._fields_):
            setattr(s, name, getattr(msg, name))
    elif isinstance(msg, KeySet):
        m.u.key_set.key[:] = list(msg.key)
    elif isinstance(msg, KeyInfo):
        m.u.key_info.key_id[:] = list(msg.key_id)
        m.u.key_info.key_set = msg.key_set
    elif isinstance(msg, AltSensors):
        a = m.u.alt_sensors
        a.baro_t_us, a.range_t_us, a.flags = msg.baro_t_us, msg.range_t_us, msg.flags
        a.baro_alt_m, a.range_m = f32_bits(msg.baro_alt_m), f32_bits(msg.range_m)
    elif isinstance(msg, ParamGet):
        m.u.param_get.index = msg.index
    elif isinstance(msg, ParamSet):
        m.u.param_set.index, m.u.param_set.value = msg.index, f32_bits(msg.value)
    elif isinstance(msg, OutputTest):
        t = m.u.output_test
        t.mask, t.value, t.duration_ms = msg.mask, f32_bits(msg.value), msg.duration_ms
    elif isinstance(msg, ParamValue):
        v = m.u.param_value
        v.index, v.count, v.value = msg.index, msg.count, f32_bits(msg.value)
        v.result, v.load_status, v.unsaved, v.reserved = (
            msg.result,
            msg.load_status,
            msg.unsaved,
            msg.reserved,
        )
        v.name[:] = list(bytes(msg.name).ljust(20, b"\0"))
    elif isinstance(msg, SetupAck):
        a = m.u.setup_ack
        a.request_type, a.result, a.request_seq, a.load_status = (
            msg.request_type,
            msg.result,
            msg.request_seq,
            msg.load_status,
        )
    if auth is None:
        return _encode_msg(m, buf_size)
    m.auth.session, m.auth.counter = auth.session, auth.counter
    key = _hmac_key(auth.key)
    buf = ctypes.create_string_buffer(max(buf_size, 1))
    n = lib.st3m_encode_signed(byref(m), byref(key), buf, buf_size)
    return buf.raw[:n]


class HmacKey(Structure):
    """Mirror of ``st3m_hmac_key_t`` (the precomputed inner and outer SHA-256 states)."""

    _fields_ = [("inner", c_uint32 * 8), ("outer", c_uint32 * 8)]


def _hmac_key(key: bytes) -> HmacKey:
    lib = load()
    k = HmacKey()
    lib.st3m_hmac_key_init(byref(k), key, len(key))
    return k


def c_hmac_sha256(key: bytes, msg: bytes) -> bytes:
    """HMAC-SHA256 by the firmware core's C implementation (``st3m_hmac_sha256_raw``)."""
    lib = load()
    out = ctypes.create_string_buffer(32)
    lib.st3m_hmac_sha256_raw(key, len(key), msg, len(msg), out)
    return out.raw
