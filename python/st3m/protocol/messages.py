"""The st3m messages, one frozen dataclass each (``protocol/SPEC.md``).

Fields mirror the C structs in ``firmware/lib/st3m_core/src/st3m_protocol.h``.
Floats are IEEE-754 binary32 on the wire; here they are Python floats holding
the exact binary32 value that was sent (NaN payloads included: compare NaN
fields by bit pattern, e.g. with :func:`st3m.protocol.codec.f32_bits`, since
``nan != nan`` makes dataclass equality false for them).

The codec only frames messages. It does not judge values: a throttle of 7.0,
a NaN tilt or ``Arm(arm=9)`` are encoded and decoded faithfully, and the
firmware's command validation decides what to do with them.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import ClassVar

__all__ = [
    "MessageType",
    "Command",
    "Arm",
    "NavUplink",
    "Telemetry",
    "Status",
    "KeySet",
    "KeyClear",
    "KeyInfo",
    "AltSensors",
    "ALT_FLAG_BARO_PRESENT",
    "ALT_FLAG_BARO_VALID",
    "ALT_FLAG_RANGE_PRESENT",
    "ALT_FLAG_RANGE_VALID",
    "ParamGet",
    "ParamSet",
    "ParamSave",
    "OutputTest",
    "ParamValue",
    "SetupAck",
    "SetupResult",
    "OUTPUT_TEST_ESC_MASK",
    "OUTPUT_TEST_SERVO_MASK",
    "OUTPUT_TEST_MAX_MS",
    "PARAM_NAME_LEN",
    "Message",
    "VehicleState",
    "TELEMETRY_FLAG_CMD_REJECTED",
    "TELEMETRY_FLAG_IMU_FAULT",
    "TELEMETRY_ARM_REFUSAL_SHIFT",
    "TELEMETRY_ARM_REFUSAL_MASK",
    "ArmRefusal",
    "arm_refusal_reason",
]


class MessageType(IntEnum):
    """Message type byte (offset 1 of the frame body)."""

    COMMAND = 0x01
    ARM = 0x02
    KEY_SET = 0x03
    KEY_CLEAR = 0x04
    NAV_UPLINK = 0x05
    PARAM_GET = 0x10
    PARAM_SET = 0x11
    PARAM_SAVE = 0x12
    OUTPUT_TEST = 0x13
    TELEMETRY = 0x81
    STATUS = 0x82
    KEY_INFO = 0x83
    ALT_SENSORS = 0x84
    PARAM_VALUE = 0x90
    SETUP_ACK = 0x91


class VehicleState(IntEnum):
    """Values of :attr:`Telemetry.state`."""

    DISARMED = 0
    ARMED = 1
    FAILSAFE_HOLD = 2
    FAILSAFE_DESCEND = 3


TELEMETRY_FLAG_CMD_REJECTED = 0x01
""":attr:`Telemetry.flags` bit 0: the last COMMAND received was rejected."""
TELEMETRY_FLAG_IMU_FAULT = 0x02
""":attr:`Telemetry.flags` bit 1: the IMU reports a fault."""
TELEMETRY_ARM_REFUSAL_SHIFT = 2
""":attr:`Telemetry.flags` bits 2..4 hold the :class:`ArmRefusal` of the last refused ARM."""
TELEMETRY_ARM_REFUSAL_MASK = 0x1C
""":attr:`Telemetry.flags` mask of the :class:`ArmRefusal` field (bits 2..4)."""


class ArmRefusal(IntEnum):
    """Why the vehicle refused the last ARM (TELEMETRY flags bits 2..4; ``protocol/SPEC.md``).

    NONE until an ARM is refused, and again once an ARM (or a DISARM) is accepted.
    """

    NONE = 0
    LINK_STALE = 1  # no valid COMMAND in the last link timeout (100 ms)
    THROTTLE_NOT_IDLE = 2  # the last COMMAND's throttles are above the arming limit
    IMU_FAULT = 3  # no fresh, plausible IMU samples
    IN_FAILSAFE = 4  # the vehicle is in failsafe: valid COMMANDs recover it, ARM does not
    BAD_VALUE = 5  # the ARM value was neither 0 nor 1


_ARM_REFUSAL_TEXT = {
    ArmRefusal.NONE: "no ARM refused",
    ArmRefusal.LINK_STALE: "no valid COMMAND reached the vehicle in the last 100 ms: send commands, then ARM",
    ArmRefusal.THROTTLE_NOT_IDLE: "the commanded throttles are not idle: command zero throttle, then ARM",
    ArmRefusal.IMU_FAULT: "the vehicle's IMU is faulty or silent (the IMU-fault flag): check the sensor",
    ArmRefusal.IN_FAILSAFE: "the vehicle is in failsafe: valid COMMANDs recover it, ARM does not",
    ArmRefusal.BAD_VALUE: "the ARM value was neither 0 nor 1",
}


def arm_refusal_reason(code: int) -> str:
    """One line for the operator: why the vehicle refused an ARM, and what to do.

    ``code`` is an :class:`ArmRefusal` value (``Telemetry.arm_refusal``); a code
    this version does not know (6, 7: reserved) is named as such.
    """
    try:
        return _ARM_REFUSAL_TEXT[ArmRefusal(int(code))]
    except ValueError:
        return f"refusal code {int(code)} (unknown to this ground station: update st3m)"


@dataclass(frozen=True, slots=True)
class Command:
    """COMMAND (0x01), ground -> vehicle at 100 Hz; 20-byte payload.

    Attributes:
        throttle: throttle of rotors 1, 2, 3 as a fraction of full throttle
            (nominally 0..1; dimensionless), 3 x f32.
        tilt: tilt angle mu of rotors 1 and 2 from vertical (rad), 2 x f32.
    """

    TYPE: ClassVar[MessageType] = MessageType.COMMAND
    throttle: tuple[float, float, float]
    tilt: tuple[float, float]


@dataclass(frozen=True, slots=True)
class Arm:
    """ARM (0x02), ground -> vehicle on demand; 1-byte payload.

    Attributes:
        arm: u8, 1 = arm, 0 = disarm (other values are decoded as sent and
            rejected by the firmware).
    """

    TYPE: ClassVar[MessageType] = MessageType.ARM
    arm: int


@dataclass(frozen=True, slots=True)
class Telemetry:
    """TELEMETRY (0x81), vehicle -> ground at 100 Hz; 48-byte payload.

    Attributes:
        time_us: vehicle clock (us), u32, wraps after about 71.6 minutes.
        accel: specific force in body FRD axes (m/s^2), 3 x f32.
        gyro: angular rate in body axes (rad/s), 3 x f32.
        quat: attitude quaternion w, x, y, z, body to NED, on-board estimate
            (dimensionless), 4 x f32.
        last_cmd_seq: sequence number of the last COMMAND applied, u16.
        state: u8, a :class:`VehicleState` value (0 disarmed, 1 armed,
            2 failsafe-hold, 3 failsafe-descend).
        flags: u8, bit 0 last command rejected, bit 1 IMU fault, bits 2..4 the
            :class:`ArmRefusal` of the last refused ARM (:attr:`arm_refusal`).
    """

    TYPE: ClassVar[MessageType] = MessageType.TELEMETRY
    time_us: int
    accel: tuple[float, float, float]
    gyro: tuple[float, float, float]
    quat: tuple[float, float, float, float]
    last_cmd_seq: int
    state: int
    flags: int

    @property
    def arm_refusal(self) -> int:
        """The :class:`ArmRefusal` code in bits 2..4 of :attr:`flags` (0: none)."""
        return (int(self.flags) & TELEMETRY_ARM_REFUSAL_MASK) >> TELEMETRY_ARM_REFUSAL_SHIFT


@dataclass(frozen=True, slots=True)
class Status:
    """STATUS (0x82), vehicle -> ground at 1 Hz; 24-byte payload.

    All counters are u32 (u16 where noted) and wrap.

    Attributes:
        time_us: vehicle clock (us), u32.
        frames_ok: frames the vehicle's parser accepted (count).
        crc_errors: frames dropped for a CRC mismatch (count).
        framing_errors: frames dropped for any other reason: COBS, oversize,
            length, type, version, flags (count; ``st3m_parser_framing_errors``).
        rejected_commands: well-formed COMMAND/ARM frames the firmware
            rejected (count).
        loop_overruns: control loop iterations that missed their deadline
            (count), u16.
        battery_mv: battery voltage (mV), u16.
        auth_rejected: COMMAND, ARM, KEY_SET and KEY_CLEAR frames refused by
            the authentication and provisioning rules (no or bad tag, wrong
            session, replayed counter, tag without a key, KEY_* off USB or
            while armed), count, u32. Not in ``rejected_commands``.
    """

    TYPE: ClassVar[MessageType] = MessageType.STATUS
    time_us: int
    frames_ok: int
    crc_errors: int
    framing_errors: int
    rejected_commands: int
    loop_overruns: int
    battery_mv: int
    auth_rejected: int = 0


@dataclass(frozen=True, slots=True)
class KeySet:
    """KEY_SET (0x03), ground -> vehicle over USB only, while disarmed; 32-byte payload.

    Attributes:
        key: the 32-byte link key (``st3m key new``). The vehicle stores it and
            answers with :class:`KeyInfo`.
    """

    TYPE: ClassVar[MessageType] = MessageType.KEY_SET
    key: bytes


@dataclass(frozen=True, slots=True)
class KeyClear:
    """KEY_CLEAR (0x04), ground -> vehicle over USB only, while disarmed; empty payload.

    The vehicle forgets its key (back to unauthenticated v1) and answers with :class:`KeyInfo`.
    """

    TYPE: ClassVar[MessageType] = MessageType.KEY_CLEAR


@dataclass(frozen=True, slots=True)
class KeyInfo:
    """KEY_INFO (0x83), vehicle -> ground, the answer to KEY_SET / KEY_CLEAR; 5-byte payload.

    Attributes:
        key_id: the first 4 bytes of SHA-256(key) (zeros when no key is set).
        key_set: u8, 1 when a key is set, 0 when not.
    """

    TYPE: ClassVar[MessageType] = MessageType.KEY_INFO
    key_id: bytes
    key_set: int


ALT_FLAG_BARO_PRESENT = 0x01
""":attr:`AltSensors.flags`: a barometer answered at boot."""
ALT_FLAG_BARO_VALID = 0x02
""":attr:`AltSensors.flags`: ``baro_alt_m`` is a good reading."""
ALT_FLAG_RANGE_PRESENT = 0x04
""":attr:`AltSensors.flags`: a range finder answered at boot."""
ALT_FLAG_RANGE_VALID = 0x08
""":attr:`AltSensors.flags`: ``range_m`` is in range."""


@dataclass(frozen=True, slots=True)
class AltSensors:
    """ALT_SENSORS (0x84), vehicle -> ground, 10 Hz when a height sensor is fitted; 17-byte payload.

    The newest barometer and downward range-finder readings (``protocol/SPEC.md``, "ALT_SENSORS").

    Attributes:
        baro_t_us / range_t_us: u32, vehicle clock when each was read, us.
        baro_alt_m: f32, altitude up above the baro's own reference, m.
        range_m: f32, slant range along body +z to the ground, m.
        flags: u8, ``ALT_FLAG_*`` (present at boot, valid reading), bits 4..7 zero.
    """

    TYPE: ClassVar[MessageType] = MessageType.ALT_SENSORS
    baro_t_us: int
    range_t_us: int
    baro_alt_m: float
    range_m: float
    flags: int

    @property
    def baro_ok(self) -> bool:
        """A baro is fitted and this reading is good."""
        m = ALT_FLAG_BARO_PRESENT | ALT_FLAG_BARO_VALID
        return self.flags & m == m

    @property
    def range_ok(self) -> bool:
        """A range finder is fitted and this reading is in range."""
        m = ALT_FLAG_RANGE_PRESENT | ALT_FLAG_RANGE_VALID
        return self.flags & m == m


@dataclass(frozen=True, slots=True)
class NavUplink:
    """NAV_UPLINK (0x05), ground -> vehicle in on-board mode, at the position source's rate; 80-byte payload.

    What the on-board policy needs and the IMU cannot give (``protocol/SPEC.md``, "NAV_UPLINK").
    Times are the vehicle's clock (TELEMETRY ``time_us``), u32 us.

    Attributes:
        t_meas_us: when the position source measured ``pos`` and ``vel`` (vehicle clock), u32.
        t_ref_us: the vehicle time the reference is for, u32; the vehicle extrapolates it to
            its own time with ``ref_vel`` and ``ref_acc`` (the preview).
        pos: position estimate NED (m), 3 x f32.
        vel: velocity estimate NED (m/s), 3 x f32.
        pos_sigma: 1-sigma of each position axis (m), f32 > 0.
        vel_sigma: 1-sigma of each velocity axis (m/s), f32 > 0.
        ref_pos: the target the on-board policy chases at ``t_ref_us`` (m NED), 3 x f32.
        ref_vel: the target's velocity (m/s NED), 3 x f32.
        ref_acc: the target's acceleration (m/s^2 NED), 3 x f32.
        ref_yaw: the heading frame the policy sees the world in (rad, about NED down), f32.
    """

    TYPE: ClassVar[MessageType] = MessageType.NAV_UPLINK
    t_meas_us: int
    t_ref_us: int
    pos: tuple[float, float, float]
    vel: tuple[float, float, float]
    pos_sigma: float
    vel_sigma: float
    ref_pos: tuple[float, float, float]
    ref_vel: tuple[float, float, float]
    ref_acc: tuple[float, float, float]
    ref_yaw: float


class SetupResult(IntEnum):
    """:attr:`ParamValue.result` and :attr:`SetupAck.result` (``ST3M_SETUP_*``)."""

    OK = 0
    REFUSED_ARMED = 1  # the vehicle is not DISARMED
    UNKNOWN_PARAM = 2  # no parameter with that index
    OUT_OF_RANGE = 3  # the value fails the parameter / config check: nothing changed
    STORE_FAILED = 4  # the storage did not take the image
    BAD_REQUEST = 5  # OUTPUT_TEST: bad mask, value or duration
    NO_STORE = 6  # PARAM_SAVE on a device without storage


OUTPUT_TEST_ESC_MASK = 0x07
""":attr:`OutputTest.mask` bits 0..2: ESCs 1..3."""
OUTPUT_TEST_SERVO_MASK = 0x18
""":attr:`OutputTest.mask` bits 3..4: tilt servos 1..2."""
OUTPUT_TEST_MAX_MS = 5000
"""Longest :attr:`OutputTest.duration_ms` the vehicle takes."""
PARAM_NAME_LEN = 20
"""Bytes of :attr:`ParamValue.name` (ASCII, NUL-padded)."""


@dataclass(frozen=True, slots=True)
class ParamGet:
    """PARAM_GET (0x10), ground -> vehicle over USB only, while disarmed; 2-byte payload.

    Attributes:
        index: u16, the parameter's index (0-based); answered with :class:`ParamValue`.
    """

    TYPE: ClassVar[MessageType] = MessageType.PARAM_GET
    index: int


@dataclass(frozen=True, slots=True)
class ParamSet:
    """PARAM_SET (0x11), ground -> vehicle over USB only, while disarmed; 6-byte payload.

    Attributes:
        index: u16, the parameter's index.
        value: f32, the new value in the parameter's unit (integers as floats).
            A value that fails the vehicle's check changes nothing; the
            :class:`ParamValue` answer says which.
    """

    TYPE: ClassVar[MessageType] = MessageType.PARAM_SET
    index: int
    value: float


@dataclass(frozen=True, slots=True)
class ParamSave:
    """PARAM_SAVE (0x12), ground -> vehicle over USB only, while disarmed; empty payload.

    The vehicle writes its parameters to its storage (EEPROM) and answers with :class:`SetupAck`.
    """

    TYPE: ClassVar[MessageType] = MessageType.PARAM_SAVE


@dataclass(frozen=True, slots=True)
class OutputTest:
    """OUTPUT_TEST (0x13), ground -> vehicle over USB only, while disarmed; 7-byte payload.

    Drives outputs directly for a bounded time (props off): the motor test
    and the ESC range calibration. Answered with :class:`SetupAck`.

    Attributes:
        mask: u8, outputs to drive: bits 0..2 ESCs 1..3, bits 3..4 tilt servos
            1..2 (ESCs and servos not together); 0 stops a running test.
        value: f32, ESCs: throttle fraction 0..1 (through the ESC range);
            servos: pulse width 500..2500 us.
        duration_ms: u16, 1..5000 ms; then the outputs return to idle by themselves.
    """

    TYPE: ClassVar[MessageType] = MessageType.OUTPUT_TEST
    mask: int
    value: float
    duration_ms: int


@dataclass(frozen=True, slots=True)
class ParamValue:
    """PARAM_VALUE (0x90), vehicle -> ground over USB, the answer to PARAM_GET / PARAM_SET; 32-byte payload.

    Attributes:
        index: u16, the parameter asked about.
        count: u16, how many parameters the vehicle has.
        value: f32, its value now (after the set, or unchanged when refused).
        result: u8, a :class:`SetupResult`.
        load_status: u8, how the stored image loaded at power-on (0 ok, 1 blank,
            2 bad magic, 3 other version, 4 bad length, 5 bad CRC, 6 bad
            values: the vehicle runs on its compiled defaults); 0 after a save.
        unsaved: u8, 1 when the parameters differ from the stored ones.
        reserved: u8, 0.
        name: 20 bytes, the parameter's name, ASCII, NUL-padded (empty for an unknown index).
    """

    TYPE: ClassVar[MessageType] = MessageType.PARAM_VALUE
    index: int
    count: int
    value: float
    result: int
    load_status: int
    unsaved: int
    reserved: int
    name: bytes

    @property
    def name_str(self) -> str:
        """:attr:`name` without its padding."""
        return bytes(self.name).split(b"\0", 1)[0].decode("ascii", "replace")


@dataclass(frozen=True, slots=True)
class SetupAck:
    """SETUP_ACK (0x91), vehicle -> ground over USB, the answer to PARAM_SAVE / OUTPUT_TEST; 5-byte payload.

    Attributes:
        request_type: u8, the type answered.
        result: u8, a :class:`SetupResult`.
        request_seq: u16, the request's seq.
        load_status: u8, as in :class:`ParamValue`.
    """

    TYPE: ClassVar[MessageType] = MessageType.SETUP_ACK
    request_type: int
    result: int
    request_seq: int
    load_status: int


Message = (
    Command
    | Arm
    | NavUplink
    | AltSensors
    | Telemetry
    | Status
    | KeySet
    | KeyClear
    | KeyInfo
    | ParamGet
    | ParamSet
    | ParamSave
    | OutputTest
    | ParamValue
    | SetupAck
)
"""Any st3m message."""
