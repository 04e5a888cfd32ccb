"""Refused ARMs on the wire (issue 14, item 6): TELEMETRY flags bits 2..4 and STATUS.rejected_commands.

The firmware core (host build) refuses ARMs for each reason; the ground
station's decoder reads the reason from the telemetry, and
``arm_refusal_reason`` turns it into the operator's one line.
"""

from __future__ import annotations

import pytest
from protocol_vectors import load_vectors, message_from_fields

from st3m.firmware.core import FirmwareCore
from st3m.protocol import (
    TELEMETRY_ARM_REFUSAL_MASK,
    ArmRefusal,
    Decoder,
    Status,
    Telemetry,
    arm_refusal_reason,
    encode,
)
from st3m.protocol.messages import Arm, Command

G = 9.80665


class _Bench:
    """A firmware core on a level, resting IMU, read back through the Python decoder."""

    def __init__(self) -> None:
        self.core = FirmwareCore(now_us=0)
        self.t = 0
        self.seq = 0
        self.dec = Decoder()
        self.tel: Telemetry | None = None
        self.status: Status | None = None

    def send(self, msg) -> None:
        self.core.feed(encode(msg, self.seq), self.t)
        self.seq += 1

    def run(self, ms: int, throttle: float | None = None, imu: bool = True) -> None:
        for _ in range(ms):
            self.t += 1000
            if imu:
                self.core.imu((0.0, 0.0, -G), (0.0, 0.0, 0.0), self.t)
            if throttle is not None and self.t % 10_000 == 0:
                self.send(Command((throttle,) * 3, (0.0, 0.0)))
            self.core.update(self.t)
            for d in self.dec.feed(self.core.read_tx()):
                if isinstance(d.message, Telemetry):
                    self.tel = d.message
                elif isinstance(d.message, Status):
                    self.status = d.message

    def arm(self, value: int = 1, throttle: float | None = None, imu: bool = True) -> int:
        self.send(Arm(value))
        self.run(20, throttle, imu)
        assert self.tel is not None
        return self.tel.arm_refusal


def test_each_refusal_reaches_the_ground_station_with_its_reason():
    b = _Bench()
    b.run(50)
    assert b.tel.arm_refusal == ArmRefusal.NONE
    assert b.arm() == ArmRefusal.LINK_STALE
    b.run(50, throttle=0.3)
    assert b.arm(throttle=0.3) == ArmRefusal.THROTTLE_NOT_IDLE
    b.run(50, throttle=0.0, imu=False)
    assert b.arm(throttle=0.0, imu=False) == ArmRefusal.IMU_FAULT
    b.run(50, throttle=0.0)
    assert b.arm(9, throttle=0.0) == ArmRefusal.BAD_VALUE
    assert b.arm(1, throttle=0.0) == ArmRefusal.NONE
    assert b.tel.state == 1  # armed
    b.run(200)  # link lost: failsafe hold
    assert b.tel.state == 2
    assert b.arm() == ArmRefusal.IN_FAILSAFE
    b.run(1100)
    # STATUS counts the refused ARMs (4) and the bad value (1)
    assert b.status is not None and b.status.rejected_commands == 5
    assert b.core.counters().arms_refused == 4


@pytest.mark.parametrize("code", list(ArmRefusal))
def test_every_reason_has_one_line(code):
    text = arm_refusal_reason(code)
    assert text and "\n" not in text and len(text) < 110


def test_reasons_say_what_to_do_and_unknown_codes_are_named():
    assert "zero throttle" in arm_refusal_reason(ArmRefusal.THROTTLE_NOT_IDLE)
    assert "failsafe" in arm_refusal_reason(4)
    assert "IMU" in arm_refusal_reason(3)
    assert "unknown" in arm_refusal_reason(6) and "6" in arm_refusal_reason(6)


def test_arm_refusal_is_bits_2_to_4_of_the_flags():
    t = Telemetry(0, (0.0,) * 3, (0.0,) * 3, (1.0, 0.0, 0.0, 0.0), 0, 0, 0xFF)
    assert t.arm_refusal == 7 and TELEMETRY_ARM_REFUSAL_MASK == 0x1C
    t = Telemetry(0, (0.0,) * 3, (0.0,) * 3, (1.0, 0.0, 0.0, 0.0), 0, 0, 0x03 | (5 << 2))
    assert t.arm_refusal == ArmRefusal.BAD_VALUE


def test_shared_vector_carries_a_refusal():
    v = next(g for g in load_vectors()["good"] if g["name"] == "telemetry_arm_refused")
    msg = message_from_fields(v["type"], v["fields"])
    assert msg.arm_refusal == ArmRefusal.THROTTLE_NOT_IDLE
