"""Seeds for ``firmware/fuzz/fuzz_core.c``: flight scripts built from the shared vectors.

fuzz_core reads its input as a script of events (link bytes, IMU samples,
clock steps, loop ticks); the format is documented at the top of
``fuzz_core.c`` and mirrored by :class:`Script`. Each seed is a short flight
that puts one vector where it matters: every good COMMAND is sent to an armed
vehicle (the out-of-range and NaN ones must be rejected), every ARM frame to a
disarmed one, every stream vector's bytes in the middle of a flight, and a few
scenarios reach what plain mutation finds slowly: link loss through HOLD and
DESCEND, recovery, rejected frames in failsafe, the u32 clock wrap, a slow
link that fills the transmit queue, every kind of IMU sample.

``python protocol/tools/protocol_vectors.py`` writes them to
``firmware/fuzz/seeds_fuzz_core/`` (and ``--check`` finds them stale).
"""

from __future__ import annotations

import struct
from typing import Any

__all__ = ["SEEDS_DIR_NAME", "Script", "core_seed_files"]

SEEDS_DIR_NAME = "seeds_fuzz_core"

# opcodes (op & 7) and their modifier bits, as in fuzz_core.c
_COMMAND, _ARM, _GARBAGE, _CUT, _IMU, _STEP, _TICKS, _HEALTH = range(8)
_BIT3, _BIT4 = 0x08, 0x10
_IDLE = bytes([0, 0, 0, 100, 100])  # throttles 0, tilts mid-travel (about 0 rad)
_HOVER = bytes([110, 110, 120, 100, 100])  # throttles 0.55, 0.55, 0.6


class Script:
    """A fuzz_core input under construction (methods return self to chain).

    Parameters: ``oneshot`` ESCs on OneShot125; ``no_imu_to_arm`` sets
    arm_requires_imu = 0; ``drain16`` the link drains 16 * drain16 bytes per
    tick (0: all, 1..7); ``policy`` the on-board policy flies FAILSAFE_HOLD
    (its output set by :meth:`policy_output`); ``start_us`` the clock at
    power-on (u32).
    """

    def __init__(
        self,
        oneshot: bool = False,
        no_imu_to_arm: bool = False,
        drain16: int = 0,
        policy: bool = False,
        start_us: int = 0,
    ) -> None:
        if not 0 <= drain16 <= 7 or not 0 <= start_us < 2**32:
            raise ValueError("drain16 must be 0..7 and start_us a u32")
        hdr = int(oneshot) | (int(no_imu_to_arm) << 1) | (drain16 << 2) | (int(policy) << 5)
        self.data = bytearray([hdr]) + struct.pack("<I", start_us)

    def _op(self, op: int, *payload: bytes) -> Script:
        self.data.append(op)
        for p in payload:
            self.data += p
        return self

    def command(self, fields: bytes = _IDLE) -> Script:
        """A COMMAND frame from 5 field selector bytes (fuzz_core.c field())."""
        return self._op(_COMMAND, fields)

    def command_bits(self, bits: list[int]) -> Script:
        """A COMMAND frame with these 5 binary32 patterns (selector 255: raw)."""
        return self._op(_COMMAND, b"".join(b"\xff" + struct.pack("<I", w) for w in bits))

    def arm(self, value: int = 1) -> Script:
        return self._op(_ARM, bytes([value]))

    def link(self, data: bytes) -> Script:
        """Raw link bytes, in GARBAGE events of at most 255 bytes."""
        for i in range(0, len(data), 255):
            chunk = data[i : i + 255]
            self._op(_GARBAGE, bytes([len(chunk)]), chunk)
        return self

    def cut(self, mode: int, where: int, fields: bytes = _HOVER) -> Script:
        """A COMMAND cut (0), bit-flipped (1), short of a byte (2) or split by a 0x00 (3)."""
        return self._op(_CUT, fields, bytes([mode, where]))

    def imu(self, mode: int = 0, payload: bytes = bytes(6)) -> Script:
        return self._op(_IMU, bytes([mode]), payload)

    def step_us(self, us: int) -> Script:
        """A clock step: us below 65536 exactly, else in 32 us units (at most 2 s)."""
        if us < 65536:
            return self._op(_STEP, struct.pack("<H", us))
        return self._op(_STEP | _BIT3, struct.pack("<H", min(us, 2_000_000) // 32))

    def ticks(self, n: int, cmd_every: int = 0, imu: bool = True) -> Script:
        """n (1..256) loop ticks 1 ms apart, the last COMMAND resent every cmd_every ticks."""
        return self._op(_TICKS | (_BIT3 if imu else 0), bytes([n - 1, cmd_every]))

    def fly(self, ms: int, cmd_every: int = 10, imu: bool = True) -> Script:
        while ms > 0:
            self.ticks(min(ms, 256), cmd_every, imu)
            ms -= 256
        return self

    def health(self, overruns: int, battery_mv: int) -> Script:
        return self._op(_HEALTH, bytes([overruns]), struct.pack("<H", battery_mv))

    def policy_output(self, fields: bytes, obs_fails: bool = False) -> Script:
        """The harness policy's output from now on (5 field bytes); its observation may fail."""
        return self._op(_HEALTH | _BIT3 | (_BIT4 if obs_fails else 0), fields)

    def armed(self, fields: bytes = _HOVER) -> Script:
        """Power-on to an armed hover: IMU, idle COMMAND, ARM, 100 ms of flight."""
        return self.imu().command().arm().command(fields).fly(100)


def _words(g: dict[str, Any]) -> list[int]:
    f = g["fields"]
    return [int(x["bits"], 16) for x in f["throttle"] + f["tilt"]]


def core_seed_files(vectors: dict[str, Any]) -> dict[str, bytes]:
    """fuzz_core seeds from ``protocol/vectors.json`` (name -> script bytes)."""
    seeds: dict[str, Script] = {}
    for g in vectors["good"]:
        frame = bytes.fromhex(g["frame"])
        if g["type"] == "COMMAND":
            # armed, then this COMMAND for 50 ms, then silence: HOLD, DESCEND
            s = Script().armed().command_bits(_words(g)).fly(50).fly(150, cmd_every=0)
            seeds[f"command_{g['name']}"] = s.step_us(1_000_000).ticks(5).step_us(2_000_000).ticks(5)
        elif g["type"] == "ARM":
            seeds[f"arm_{g['name']}"] = Script().imu().command().link(frame).fly(20).arm(0)
        else:  # a vehicle ignores what it would send itself
            seeds[f"echo_{g['name']}"] = Script().armed().link(frame).fly(20)
    for st in vectors["streams"]:
        s = Script().armed()
        for chunk in st["chunks"]:
            s.link(bytes.fromhex(chunk)).fly(3)
        seeds[f"stream_{st['name']}"] = s.fly(150, cmd_every=0)

    nan = _words(next(g for g in vectors["good"] if g["name"] == "command_nan_quiet"))
    lost = Script().armed().fly(150, cmd_every=0).fly(1000, cmd_every=0)
    for _ in range(11):  # FAILSAFE_DESCEND's time limit (20 s) ends in DISARMED
        lost.step_us(2_000_000)
    seeds["scenario_hold_descend_disarm"] = lost.ticks(3)
    impact = struct.pack("<6f", 0.0, 0.0, -60.0, 0.0, 0.0, 0.0)  # 6 g for 3 ms: a touchdown's jolt
    landing = Script().armed().fly(150, cmd_every=0).fly(1000, cmd_every=0)
    for _ in range(3):
        landing.step_us(1000).imu(5, impact)
    seeds["scenario_touchdown"] = landing.fly(700, cmd_every=0)
    # the same jolt 1-3 ms before the descent begins (HOLD at 191 ms, DESCEND at 1191 ms): it must not count
    early = Script().armed().fly(150, cmd_every=0).fly(937, cmd_every=0)
    for _ in range(3):
        early.step_us(1000).imu(5, impact)
    seeds["scenario_impact_just_before_descent"] = early.fly(900, cmd_every=0)
    seeds["scenario_rejected_in_hold"] = (
        Script().armed().fly(120, 0).command_bits(nan).fly(500, 0).command_bits(nan).fly(600, 0)
    )
    seeds["scenario_recovery"] = Script().armed().fly(150, cmd_every=0).fly(300, cmd_every=10).fly(50)
    seeds["scenario_clock_wrap"] = Script(start_us=2**32 - 300_000).armed().fly(400).fly(1300, cmd_every=0)
    slow = Script(drain16=1).armed().fly(20).command()
    for _ in range(30):  # 59 bytes of TELEMETRY every 10 ms, 16 drained per tick: the queue fills
        slow.step_us(20_000)
    seeds["scenario_slow_link"] = slow.fly(50)
    full = bytes([200, 200, 200, 200, 0])  # full throttle, tilts at their limits
    no_imu = Script(oneshot=True, no_imu_to_arm=True)
    seeds["scenario_oneshot_no_imu_to_arm"] = no_imu.command().arm().command(full).fly(50)
    seeds["scenario_arm_refused"] = (
        Script()
        .command(_HOVER)
        .arm()
        .imu()
        .arm()
        .command()
        .step_us(150_000)
        .arm()
        .command()
        .step_us(30_000)
        .arm()
    )
    nan_fields = bytes([110, 251, 110, 100, 100])
    seeds["scenario_policy_fallback"] = (
        Script(policy=True)
        .armed()
        .policy_output(bytes([120, 100, 100, 130, 70]))
        .fly(150, cmd_every=0)
        .policy_output(nan_fields)
        .fly(20, cmd_every=0)
        .policy_output(_HOVER, obs_fails=True)
        .fly(20, cmd_every=0)
        .policy_output(_HOVER)
        .fly(40, cmd_every=0, imu=False)  # the IMU goes stale (20 ms): the levelling loop holds
        .fly(30, cmd_every=0)
    )
    imu = Script().armed()
    for mode, payload in (
        (1, bytes([40, 200, 7, 3, 250, 128])),
        (2, b"\x04"),
        (3, b"\x06\x05"),
        (4, b""),
        (5, struct.pack("<6f", 0.1, 0.2, -9.7, 0.01, 0.0, -0.01)),
        (6, b"\x10\xf0\x05"),
    ):
        imu.imu(mode, payload).ticks(2, imu=False)
    seeds["scenario_imu_kinds"] = imu.fly(30, imu=False).imu(4, b"").ticks(30, imu=False)
    cuts = Script().armed()
    for mode in range(4):
        cuts.cut(mode, 7 + 5 * mode).fly(5)
    seeds["scenario_cuts"] = cuts.health(3, 11_100).step_us(1_000_000).ticks(3)
    return {f"{name}.bin": bytes(s.data) for name, s in sorted(seeds.items())}
