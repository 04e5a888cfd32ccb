"""The firmware core as a Python object: the device the Teensy runs, on the host.

:class:`FirmwareCore` wraps ``st3m_fw_t`` (``firmware/lib/st3m_core/src/st3m_fw.h``)
from the host build loaded by :func:`st3m.firmware.hostlib.load_core`. The
caller owns the clock: every call takes ``now_us`` (u32 microseconds; larger
values wrap modulo 2**32 exactly as the Teensy's ``micros()`` does), so the
sim-device drives it with simulation time and tests step it by hand::

    core = FirmwareCore()                       # defaults = st3m_vehicle_config.h
    core.feed(frames, now_us)                   # link bytes from the ground station
    core.imu(accel, gyro, now_us)               # body FRD, m/s^2 and rad/s
    out = core.update(now_us)                   # -> Outputs (pulses, state, flags)
    link_bytes = core.read_tx()                 # TELEMETRY / STATUS frames

The ctypes mirrors of the C structs live here and only here; their sizes are
checked against ``st3m_fw_sizeof()`` when the library is first bound.
"""

from __future__ import annotations

import ctypes
from collections.abc import Sequence
from dataclasses import dataclass, fields

from st3m.errors import St3mError
from st3m.firmware.config_header import config_values, hover_setpoints
from st3m.firmware.hostlib import load_core
from st3m.protocol.codec import COUNTER_NAMES
from st3m.sim.params import VehicleParams

__all__ = [
    "PORT_RADIO",
    "PORT_USB",
    "ESC_PWM400",
    "ESC_ONESHOT125",
    "FwConfig",
    "Outputs",
    "Counters",
    "FirmwareCore",
    "default_config",
    "ONBOARD_CONTROLLERS",
    "config_from_vehicle",
]

PORT_RADIO = 0
"""The link port (Serial1 to the radio on the Teensy; the pty / TCP port of the sim-device)."""
PORT_USB = 1
"""The USB serial port: the only one that takes KEY_SET / KEY_CLEAR."""
ESC_PWM400 = 0
ESC_ONESHOT125 = 1
ONBOARD_CONTROLLERS = {"st3m": 0, "track": 1, "pid": 2}
"""FwConfig.onboard_controller's values: which controller flies the mission in on-board mode
(st3m_fw.h ST3M_FW_ONBOARD_*). The firmware refuses a value whose controller the build lacks."""

_U32 = 0xFFFFFFFF
_f = ctypes.c_float
_u32 = ctypes.c_uint32


class FwConfig(ctypes.Structure):
    """Mirror of ``st3m_fw_config_t`` (units in the names; see st3m_fw.h)."""

    _fields_ = [
        ("esc_min_us", _f),
        ("esc_max_us", _f),
        ("esc_protocol", _u32),
        ("servo_center_us", _f * 2),
        ("servo_us_per_rad", _f * 2),
        ("servo_min_us", _f * 2),
        ("servo_max_us", _f * 2),
        ("tilt_min_rad", _f),
        ("tilt_max_rad", _f),
        ("hover_tilt_rad", _f),
        ("hover_throttle", _f),
        ("descent_throttle", _f),
        ("arm_max_throttle", _f),
        ("arm_requires_imu", _u32),
        ("link_timeout_us", _u32),
        ("hold_us", _u32),
        ("descend_max_us", _u32),
        ("recovery_us", _u32),
        ("recovery_max_gap_us", _u32),
        ("imu_timeout_us", _u32),
        ("telemetry_period_us", _u32),
        ("status_period_us", _u32),
        ("td_impact_m_s2", _f),
        ("td_accel_tol_m_s2", _f),
        ("td_gyro_max_rad_s", _f),
        ("td_still_us", _u32),
        ("td_lpf_tau_s", _f),
        ("level_kp_roll", _f),
        ("level_kd_roll", _f),
        ("level_kp_pitch", _f),
        ("level_kd_pitch", _f),
        ("level_max_correction", _f),
        ("ahrs_kp", _f),
        ("ahrs_ki", _f),
        ("policy_fallback", _u32),
        ("descent_rate_m_s", _f),
        ("vz_kp", _f),
        ("vz_ki", _f),
        ("onboard_damp_h_s", _f),
        ("onboard_damp_v_s", _f),
        ("onboard_damp_max_m", _f),
        ("onboard_link_timeout_us", _u32),
        ("onboard_recovery_max_gap_us", _u32),
        ("onboard_controller", _u32),
    ]


class _FwOutputs(ctypes.Structure):
    _fields_ = [
        ("esc_us", _f * 3),
        ("servo_us", _f * 2),
        ("throttle", _f * 3),
        ("tilt", _f * 2),
        ("state", ctypes.c_uint8),
        ("flags", ctypes.c_uint8),
        ("reserved", ctypes.c_uint16),
    ]


_PARSER_FIELDS = COUNTER_NAMES
_FW_COUNTER_FIELDS = (
    "framing_errors",
    "rejected_commands",
    "commands_ok",
    "arms_refused",
    "telemetry_sent",
    "status_sent",
    "tx_dropped",
    "imu_rejected",
    "policy_rejected",
    "loop_overruns",
    "auth_unauthenticated",
    "auth_no_key",
    "auth_bad_tag",
    "auth_session",
    "auth_replay",
    "key_refused",
    "keys_changed",
    "usb_frames_ok",
    "uplinks_ok",
    "uplinks_rejected",
)


class _ParserCounters(ctypes.Structure):
    _fields_ = [(n, _u32) for n in _PARSER_FIELDS]


class _FwCounters(ctypes.Structure):
    _fields_ = [("parser", _ParserCounters)] + [(n, _u32) for n in _FW_COUNTER_FIELDS]


@dataclass(frozen=True, slots=True)
class Outputs:
    """One control tick's actuator outputs.

    Attributes:
        esc_us: pulse on ESC pins 1..3, us (PWM400: esc_min..esc_max;
            OneShot125: one eighth of that).
        servo_us: pulse on the right / left tilt servo pins, us.
        throttle: throttle applied to rotors 1..3, fraction 0..1.
        tilt: tilt applied to rotors 1..2 (right, left), rad.
        state: the TELEMETRY state field (:class:`st3m.protocol.messages.VehicleState`).
        flags: the TELEMETRY flags field (``TELEMETRY_FLAG_*`` bits of
            :mod:`st3m.protocol.messages`).
    """

    esc_us: tuple[float, float, float]
    servo_us: tuple[float, float]
    throttle: tuple[float, float, float]
    tilt: tuple[float, float]
    state: int
    flags: int


@dataclass(frozen=True, slots=True)
class Counters:
    """Device counters (all u32, wrapping). Parser counters first, then the device's."""

    frames_ok: int
    crc_errors: int
    length_errors: int
    type_errors: int
    version_errors: int
    flag_errors: int
    cobs_errors: int
    oversize_errors: int
    framing_errors: int
    rejected_commands: int
    commands_ok: int
    arms_refused: int
    telemetry_sent: int
    status_sent: int
    tx_dropped: int
    imu_rejected: int
    policy_rejected: int
    loop_overruns: int
    auth_unauthenticated: int
    auth_no_key: int
    auth_bad_tag: int
    auth_session: int
    auth_replay: int
    key_refused: int
    keys_changed: int
    usb_frames_ok: int
    uplinks_ok: int
    uplinks_rejected: int

    @property
    def auth_rejected(self) -> int:
        """Frames refused by the authentication and provisioning rules (STATUS.auth_rejected)."""
        return (
            self.auth_unauthenticated
            + self.auth_no_key
            + self.auth_bad_tag
            + self.auth_session
            + self.auth_replay
            + self.key_refused
        ) & _U32


_bound: dict[bool, ctypes.CDLL] = {}
_DEVICE_SIZE = 0


def _lib(policy: bool = False) -> ctypes.CDLL:
    """The host core (``policy``: its build with the shipped policy) with argument types declared
    and struct layouts checked."""
    global _DEVICE_SIZE
    if policy in _bound:
        return _bound[policy]
    lib = load_core(policy)
    _check_config_mirror(lib)
    lib.st3m_fw_sizeof.argtypes = [ctypes.c_int]
    lib.st3m_fw_sizeof.restype = ctypes.c_size_t
    for which, cls in ((1, FwConfig), (2, _FwOutputs), (3, _FwCounters)):
        c_size = lib.st3m_fw_sizeof(which)
        if c_size != ctypes.sizeof(cls):
            raise St3mError(
                f"firmware core layout mismatch: C sizeof = {c_size}, ctypes {cls.__name__} = "
                f"{ctypes.sizeof(cls)}; update python/st3m/firmware/core.py to match st3m_fw.h"
            )
    size = lib.st3m_fw_sizeof(0)
    vp, u32 = ctypes.c_void_p, ctypes.c_uint32
    sigs = {
        "st3m_fw_default_config": ([ctypes.POINTER(FwConfig)], None),
        "st3m_fw_config_check": ([ctypes.POINTER(FwConfig)], ctypes.c_int),
        "st3m_fw_init": ([vp, ctypes.POINTER(FwConfig), u32], ctypes.c_bool),
        "st3m_fw_rx": ([vp, ctypes.c_char_p, ctypes.c_size_t, u32], None),
        "st3m_fw_rx_port": ([vp, ctypes.c_int, ctypes.c_char_p, ctypes.c_size_t, u32], None),
        "st3m_fw_auth_begin": ([vp, u32, ctypes.c_char_p], None),
        "st3m_fw_tx_port": ([vp, ctypes.c_int, ctypes.c_char_p, ctypes.c_size_t], ctypes.c_size_t),
        "st3m_fw_take_key_image": ([vp, ctypes.c_char_p], ctypes.c_bool),
        "st3m_fw_key_info": ([vp, ctypes.c_char_p, ctypes.POINTER(u32)], ctypes.c_bool),
        "st3m_fw_imu_sample": ([vp, ctypes.POINTER(_f), ctypes.POINTER(_f), u32], None),
        "st3m_fw_set_health": ([vp, u32, ctypes.c_uint16], None),
        "st3m_fw_alt_present": ([vp, ctypes.c_bool, ctypes.c_bool], None),
        "st3m_fw_baro_sample": ([vp, _f, ctypes.c_bool, u32], None),
        "st3m_fw_range_sample": ([vp, _f, ctypes.c_bool, u32], None),
        "st3m_fw_update": ([vp, u32, ctypes.POINTER(_FwOutputs)], ctypes.c_uint8),
        "st3m_fw_tx": ([vp, ctypes.c_char_p, ctypes.c_size_t], ctypes.c_size_t),
        "st3m_fw_tx_pending": ([vp], ctypes.c_size_t),
        "st3m_fw_get_counters": ([vp, ctypes.POINTER(_FwCounters)], None),
        "st3m_fw_get_quat": ([vp, ctypes.POINTER(_f)], None),
        "st3m_fw_get_vz": ([vp, ctypes.POINTER(_f)], ctypes.c_bool),
        "st3m_fw_onboard_available": ([vp], ctypes.c_bool),
        "st3m_fw_onboard_active": ([vp], ctypes.c_bool),
        "st3m_fw_set_pid_config": ([vp, ctypes.c_void_p], ctypes.c_bool),
    }
    for name, (args, res) in sigs.items():
        fn = getattr(lib, name)
        fn.argtypes = args
        fn.restype = res
    _DEVICE_SIZE = int(size)
    _bound[policy] = lib
    return lib


def default_config() -> FwConfig:
    """The C defaults: ``st3m_vehicle_config.h`` plus the protocol/safety constants."""
    cfg = FwConfig()
    _lib().st3m_fw_default_config(ctypes.byref(cfg))
    return cfg


def config_from_vehicle(
    vehicle: VehicleParams, hover_throttle: float | None = None, hover_tilt: float | None = None
) -> FwConfig:
    """Defaults with the vehicle-derived fields taken from ``vehicle`` at run time.

    Uses the same values as the generated header
    (:func:`st3m.firmware.config_header.config_values`; hover throttle and tilt
    from :func:`~st3m.firmware.config_header.hover_setpoints`, the trim, unless
    given), so the simulated device flies a vehicle file exactly as a Teensy
    built from its regenerated header.
    """
    if hover_throttle is None or hover_tilt is None:
        h, mu = hover_setpoints(vehicle)
        hover_throttle = h if hover_throttle is None else hover_throttle
        hover_tilt = mu if hover_tilt is None else hover_tilt
    v = config_values(vehicle, hover_throttle, hover_tilt)
    cfg = default_config()
    for name in (
        "esc_min_us",
        "esc_max_us",
        "tilt_min_rad",
        "tilt_max_rad",
        "hover_tilt_rad",
        "hover_throttle",
        "descent_throttle",
        "descend_max_us",
        "level_kp_roll",
        "level_kd_roll",
        "level_kp_pitch",
        "level_kd_pitch",
        "level_max_correction",
        "descent_rate_m_s",
        "vz_kp",
        "vz_ki",
    ):
        setattr(cfg, name, v[name])
    for k in (0, 1):
        cfg.servo_center_us[k] = v[f"servo_center_us_{k + 1}"]
        cfg.servo_us_per_rad[k] = v[f"servo_us_per_rad_{k + 1}"]
        cfg.servo_min_us[k] = v["servo_min_us"]
        cfg.servo_max_us[k] = v["servo_max_us"]
    return cfg


def _config_table(lib: ctypes.CDLL) -> list[tuple[str, int, int]]:
    """The C core's table of ``st3m_fw_config_t`` fields: (name, offset, size) in declaration order."""
    fn = lib.st3m_fw_config_field
    fn.argtypes = [ctypes.c_size_t, ctypes.POINTER(ctypes.c_char_p), ctypes.POINTER(ctypes.c_size_t),
                   ctypes.POINTER(ctypes.c_size_t)]  # fmt: skip
    fn.restype = ctypes.c_bool
    name, off, size = ctypes.c_char_p(), ctypes.c_size_t(), ctypes.c_size_t()
    rows = []
    while fn(len(rows), ctypes.byref(name), ctypes.byref(off), ctypes.byref(size)):
        rows.append((name.value.decode("ascii"), off.value, size.value))
    return rows


def _mirror_rows() -> list[tuple[str, int, int]]:
    return [(n, getattr(FwConfig, n).offset, getattr(FwConfig, n).size) for n, _ in FwConfig._fields_]


def _check_config_mirror(lib: ctypes.CDLL) -> None:
    """Refuse a ctypes :class:`FwConfig` that differs from ``st3m_fw_config_t`` in st3m_fw.h: every field's
    name, offset and size, in order (two swapped fields of one type are caught by their names)."""
    c_rows, py_rows = _config_table(lib), _mirror_rows()
    for i, (c, py) in enumerate(zip(c_rows, py_rows, strict=False)):
        if c != py:
            raise St3mError(
                f"firmware config layout mismatch at field {i}: st3m_fw.h has {c[0]} (offset {c[1]}, "
                f"{c[2]} bytes), FwConfig has {py[0]} (offset {py[1]}, {py[2]} bytes); update FwConfig "
                "in python/st3m/firmware/core.py to match st3m_fw_config_t"
            )
    if len(c_rows) != len(py_rows):
        raise St3mError(
            f"firmware config layout mismatch: st3m_fw.h has {len(c_rows)} fields, FwConfig "
            f"{len(py_rows)}; update FwConfig in python/st3m/firmware/core.py to match st3m_fw_config_t"
        )
    global _FIELD_AT_OFFSET
    _FIELD_AT_OFFSET = {off: name for name, off, _ in c_rows}


_FIELD_AT_OFFSET: dict[int, str] = {}


def _check_config(cfg: FwConfig, policy: bool = False) -> None:
    """Refuse a config the core built with (``policy``) or without the shipped policies refuses."""
    bad = _lib(policy).st3m_fw_config_check(ctypes.byref(cfg))
    if bad:
        # the check answers ST3M_FW_CONFIG_BAD(field): the field's byte offset plus one
        name = _FIELD_AT_OFFSET.get(bad - 1)
        if name is None:
            raise St3mError(f"st3m_fw_config_check returned {bad}, which names no field of st3m_fw_config_t")
        value = getattr(cfg, name)
        if isinstance(value, ctypes.Array):
            value = list(value)
        if name == "onboard_controller" and value not in ONBOARD_CONTROLLERS.values():
            raise St3mError(
                f"firmware config onboard_controller = {value!r}: it is one of "
                + ", ".join(f"{v} ({k})" for k, v in ONBOARD_CONTROLLERS.items())
            )
        if name == "onboard_controller":
            names = {v: k for k, v in ONBOARD_CONTROLLERS.items()}
            raise St3mError(
                f"firmware config onboard_controller = {names.get(value, value)!r}: this build of the "
                "core does not carry that controller (the track policy needs the policy build, "
                "ST3M_WITH_TRACK_POLICY); choose one it carries"
            )
        raise St3mError(
            f"firmware config field {name} = {value!r} is invalid "
            f"(see st3m_fw_config_check in firmware/lib/st3m_core/src/st3m_fw.c for its range)"
        )


def _vec3(v: Sequence[float], what: str) -> ctypes.Array:
    if len(v) != 3:
        raise St3mError(f"{what} must have 3 components (body FRD), got {len(v)}")
    return (_f * 3)(*(float(x) for x in v))


class FirmwareCore:
    """One firmware device (``st3m_fw_t``) in this process, powered on at ``now_us``.

    Args:
        config: a :class:`FwConfig` (default: :func:`default_config`). An
            invalid config raises :class:`St3mError` naming the field.
        now_us: the clock at power-on, us.
        policy: run the core built with the shipped exported policy (``ST3M_WITH_POLICY``,
            ``make -C firmware host-lib-policy``): the link-loss fallback and the on-board
            mode (NAV_UPLINK) can then fly it.
    """

    def __init__(self, config: FwConfig | None = None, now_us: int = 0, *, policy: bool = False) -> None:
        lib = _lib(policy)
        self._lib = lib
        cfg = default_config() if config is None else config
        _check_config(cfg, policy)
        self._config = FwConfig.from_buffer_copy(cfg)
        # u64 words: 8-byte alignment for the C struct
        self._mem = (ctypes.c_uint64 * ((_DEVICE_SIZE + 7) // 8))()
        self._dev = ctypes.cast(self._mem, ctypes.c_void_p)
        self._out = _FwOutputs()
        self._counters = _FwCounters()
        self._txbuf = ctypes.create_string_buffer(4096)
        if not lib.st3m_fw_init(self._dev, ctypes.byref(self._config), now_us & _U32):
            raise St3mError("st3m_fw_init rejected the configuration")

    @property
    def config(self) -> FwConfig:
        """A copy of the configuration in use."""
        return FwConfig.from_buffer_copy(self._config)

    def feed(self, data: bytes | bytearray | memoryview, now_us: int, port: int = 0) -> None:
        """Bytes received at ``now_us`` on ``port`` (:data:`PORT_RADIO`, the link, or :data:`PORT_USB`)."""
        b = bytes(data)
        if b:
            self._lib.st3m_fw_rx_port(self._dev, int(port), b, len(b), now_us & _U32)

    def auth_begin(self, session: int, key: bytes | None) -> None:
        """This boot's session S (non-zero u32) and the stored key (32 bytes) or None (v1)."""
        if not 0 < session <= _U32:
            raise St3mError(f"a session is a non-zero u32, got {session}")
        if key is not None and len(key) != 32:
            raise St3mError("a link key is 32 bytes; make one with `st3m key new --out FILE`")
        self._lib.st3m_fw_auth_begin(self._dev, session, None if key is None else bytes(key))

    def key_info(self) -> tuple[bool, bytes, int]:
        """(key set, key id (4 bytes), session S)."""
        kid = ctypes.create_string_buffer(4)
        s = ctypes.c_uint32(0)
        ok = self._lib.st3m_fw_key_info(self._dev, kid, ctypes.byref(s))
        return bool(ok), kid.raw, int(s.value)

    def read_usb_tx(self) -> bytes:
        """Queued answers on the USB port (KEY_INFO frames)."""
        n = self._lib.st3m_fw_tx_port(self._dev, PORT_USB, self._txbuf, len(self._txbuf))
        return self._txbuf.raw[:n]

    def take_key_image(self) -> bytes | None:
        """After KEY_SET / KEY_CLEAR: the 44-byte image to store (st3m_keystore.h), once; else None."""
        img = ctypes.create_string_buffer(44)
        return img.raw if self._lib.st3m_fw_take_key_image(self._dev, img) else None

    def imu(self, accel: Sequence[float], gyro: Sequence[float], now_us: int) -> None:
        """One IMU sample: specific force (m/s^2) and angular rate (rad/s), body FRD."""
        self._lib.st3m_fw_imu_sample(self._dev, _vec3(accel, "accel"), _vec3(gyro, "gyro"), now_us & _U32)

    def update(self, now_us: int) -> Outputs:
        """Advance to ``now_us``, queue due telemetry/status, return the outputs."""
        o = self._out
        self._lib.st3m_fw_update(self._dev, now_us & _U32, ctypes.byref(o))
        return Outputs(
            esc_us=(o.esc_us[0], o.esc_us[1], o.esc_us[2]),
            servo_us=(o.servo_us[0], o.servo_us[1]),
            throttle=(o.throttle[0], o.throttle[1], o.throttle[2]),
            tilt=(o.tilt[0], o.tilt[1]),
            state=int(o.state),
            flags=int(o.flags),
        )

    def read_tx(self) -> bytes:
        """All queued transmit bytes (whole TELEMETRY / STATUS frames)."""
        chunks = []
        cap = len(self._txbuf)
        while True:
            n = self._lib.st3m_fw_tx(self._dev, self._txbuf, cap)
            if n == 0:
                break
            chunks.append(self._txbuf.raw[:n])
        return b"".join(chunks)

    @property
    def tx_pending(self) -> int:
        return int(self._lib.st3m_fw_tx_pending(self._dev))

    def alt_present(self, baro: bool, rangefinder: bool) -> None:
        """Which height sensors the glue found at boot (st3m_altsens.h); absent ones are never fused."""
        self._lib.st3m_fw_alt_present(self._dev, bool(baro), bool(rangefinder))

    def baro_sample(self, alt_m: float, valid: bool, now_us: int) -> None:
        """A barometer reading: altitude up above its reference, m, with the glue's verdict."""
        self._lib.st3m_fw_baro_sample(self._dev, float(alt_m), bool(valid), now_us & _U32)

    def range_sample(self, range_m: float, valid: bool, now_us: int) -> None:
        """A downward range-finder reading: slant range, m, with the glue's verdict (in range)."""
        self._lib.st3m_fw_range_sample(self._dev, float(range_m), bool(valid), now_us & _U32)

    def set_health(self, loop_overruns: int, battery_mv: int) -> None:
        """Values the STATUS frame reports (the Teensy glue's loop overruns, battery)."""
        self._lib.st3m_fw_set_health(self._dev, loop_overruns & _U32, battery_mv & 0xFFFF)

    def counters(self) -> Counters:
        c = self._counters
        self._lib.st3m_fw_get_counters(self._dev, ctypes.byref(c))
        vals = [getattr(c.parser, n) for n in _PARSER_FIELDS] + [getattr(c, n) for n in _FW_COUNTER_FIELDS]
        return Counters(*(int(v) for v in vals))

    def vertical_speed(self) -> tuple[float, bool]:
        """(vertical speed estimate m/s NED (down +), valid) of the failsafe's loop (``st3m_vz.h``)."""
        v = _f()
        ok = self._lib.st3m_fw_get_vz(self._dev, ctypes.byref(v))
        return float(v.value), bool(ok)

    def onboard_available(self) -> bool:
        """Whether this core can fly the on-board mode with its ``onboard_controller`` (ST3M: a policy
        and the st3m-obs-v1 builder are set; PID: always)."""
        return bool(self._lib.st3m_fw_onboard_available(self._dev))

    def set_pid_config(self, config: ctypes.Structure) -> None:
        """The on-board PID's gains and vehicle constants (a :class:`st3m.firmware.pid.PIDConfig`, e.g.
        from :func:`st3m.firmware.pid.config_struct`); the default is the generated st3m_pid_config.h."""
        if not self._lib.st3m_fw_set_pid_config(self._dev, ctypes.addressof(config)):
            raise St3mError(
                "st3m_fw_set_pid_config refused the PID config; check the gains and vehicle files"
            )

    def onboard_active(self) -> bool:
        """Whether the on-board mode is selected (the last valid COMMAND / NAV_UPLINK was an uplink)."""
        return bool(self._lib.st3m_fw_onboard_active(self._dev))

    def quat(self) -> tuple[float, float, float, float]:
        """Attitude estimate (w, x, y, z), body to NED."""
        q = (_f * 4)()
        self._lib.st3m_fw_get_quat(self._dev, q)
        return (q[0], q[1], q[2], q[3])


assert [f.name for f in fields(Counters)] == list(_PARSER_FIELDS + _FW_COUNTER_FIELDS)
