"""The firmware core through its host binding: outputs, validation, telemetry, failsafe.

Property tests drive the device with random sequences of frames, garbage,
corrupted frames, impacts and clock steps, and check the rules of issue 6 after
every loop tick against a small model of what was sent.
"""

from __future__ import annotations

import math
import struct

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from st3m.errors import St3mError
from st3m.firmware.core import ESC_ONESHOT125, FirmwareCore, default_config
from st3m.protocol import Arm, Command, Decoder, Status, Telemetry, encode
from st3m.protocol.messages import TELEMETRY_FLAG_CMD_REJECTED, TELEMETRY_FLAG_IMU_FAULT, VehicleState

G = 9.80665
LEVEL = ((0.0, 0.0, -G), (0.0, 0.0, 0.0))
CFG = default_config()
ESC_MIN, ESC_MAX = CFG.esc_min_us, CFG.esc_max_us
HOVER, DESCENT = CFG.hover_throttle, CFG.descent_throttle
TILT_MIN, TILT_MAX = CFG.tilt_min_rad, CFG.tilt_max_rad


def f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


def servo_us(k: int, mu: float) -> float:
    return f32(CFG.servo_center_us[k] + CFG.servo_us_per_rad[k] * f32(mu))


class Rig:
    """A device plus a 1 kHz clock and a level, still IMU."""

    def __init__(self, core: FirmwareCore | None = None, t0: int = 1_000_000) -> None:
        self.core = core or FirmwareCore(now_us=t0)
        self.t = t0
        self.seq = 0
        self.out = self.tick(0)

    def send(self, msg) -> None:
        self.core.feed(encode(msg, self.seq & 0xFFFF), self.t)
        self.seq += 1

    def cmd(self, thr=(0.0, 0.0, 0.0), tilt=(0.0, 0.0)) -> None:
        self.send(Command(tuple(thr), tuple(tilt)))

    def tick(self, dt_us: int = 1000):
        self.t += dt_us
        self.core.imu(*LEVEL, self.t)
        self.out = self.core.update(self.t)
        return self.out

    def run(self, ms: int, thr=None, tilt=(0.0, 0.0)):
        for i in range(ms):
            if thr is not None and i % 10 == 0:
                self.cmd(thr, tilt)
            self.tick()
        return self.out

    def arm(self):
        self.run(30, thr=(0.0, 0.0, 0.0))
        self.send(Arm(1))
        assert self.tick().state == VehicleState.ARMED
        return self


# ---------------------------------------------------------------- known answers


def test_power_on_disarmed_with_imu_fault_until_samples():
    core = FirmwareCore(now_us=0)
    o = core.update(0)
    assert o.state == VehicleState.DISARMED
    assert o.flags & TELEMETRY_FLAG_IMU_FAULT
    assert o.esc_us == (ESC_MIN, ESC_MIN, ESC_MIN)
    assert o.servo_us == (servo_us(0, CFG.hover_tilt_rad), servo_us(1, CFG.hover_tilt_rad))
    core.imu(*LEVEL, 1000)
    assert not core.update(1000).flags & TELEMETRY_FLAG_IMU_FAULT


@pytest.mark.parametrize(
    ("thr", "esc"),
    [(0.0, 1000.0), (0.25, 1250.0), (0.5, 1500.0), (0.75, 1750.0), (1.0, 2000.0)],
)
def test_esc_mapping_known_points(thr, esc):
    r = Rig().arm()
    o = r.run(20, thr=(thr, thr, thr))
    assert o.esc_us == pytest.approx((esc, esc, esc), abs=1e-3)
    assert o.throttle == pytest.approx((thr, thr, thr))


@pytest.mark.parametrize("mu", [0.0, 0.3, -0.3, 1.0, TILT_MAX, TILT_MIN])
def test_servo_mapping_known_points_and_limits(mu):
    r = Rig().arm()
    o = r.run(20, thr=(0.2, 0.2, 0.2), tilt=(mu, mu))
    # right servo: 1500 + 381.97 mu; left mirrored: 1500 - 381.97 mu
    assert o.servo_us[0] == pytest.approx(1500.0 + 381.97 * mu, abs=0.05)
    assert o.servo_us[1] == pytest.approx(1500.0 - 381.97 * mu, abs=0.05)
    for us in o.servo_us:
        assert 900.0 <= us <= 2100.0


def test_oneshot125():
    cfg = default_config()
    cfg.esc_protocol = ESC_ONESHOT125
    r = Rig(FirmwareCore(cfg, now_us=1_000_000)).arm()
    assert r.out.esc_us == pytest.approx((125.0, 125.0, 125.0))
    o = r.run(20, thr=(1.0, 0.5, 0.0))
    assert o.esc_us == pytest.approx((250.0, 187.5, 125.0))


BAD_COMMANDS = [
    ((math.nan, 0.1, 0.1), (0.0, 0.0)),
    ((0.1, math.inf, 0.1), (0.0, 0.0)),
    ((0.1, 0.1, -math.inf), (0.0, 0.0)),
    ((0.1, 0.1, 0.1), (math.nan, 0.0)),
    ((0.1, 0.1, 0.1), (0.0, -math.inf)),
    ((1.01, 0.1, 0.1), (0.0, 0.0)),
    ((0.1, -0.01, 0.1), (0.0, 0.0)),
    ((0.1, 0.1, 0.1), (TILT_MAX + 0.01, 0.0)),
    ((0.1, 0.1, 0.1), (0.0, TILT_MIN - 0.01)),
]


@pytest.mark.parametrize(("thr", "tilt"), BAD_COMMANDS)
def test_bad_command_rejected_whole(thr, tilt):
    r = Rig().arm()
    r.run(20, thr=(0.3, 0.3, 0.3), tilt=(0.2, 0.2))
    before = r.core.counters().rejected_commands
    r.cmd(thr, tilt)
    o = r.tick()
    assert o.flags & TELEMETRY_FLAG_CMD_REJECTED
    assert o.throttle == pytest.approx((0.3, 0.3, 0.3))  # the previous valid command stays
    assert o.tilt == pytest.approx((0.2, 0.2))
    assert r.core.counters().rejected_commands == before + 1
    r.cmd((0.4, 0.4, 0.4))
    o = r.tick()
    assert not o.flags & TELEMETRY_FLAG_CMD_REJECTED
    assert o.throttle == pytest.approx((0.4, 0.4, 0.4))


def test_telemetry_decodes_with_python_codec():
    r = Rig().arm()
    r.core.read_tx()
    r.core.set_health(loop_overruns=3, battery_mv=15_800)
    rx = bytearray()
    for i in range(1000):
        if i % 10 == 0:
            r.cmd((0.2, 0.2, 0.2), (0.1, -0.1))
        assert r.tick().state == VehicleState.ARMED
        rx += r.core.read_tx()  # the glue drains the queue every loop
    dec = Decoder()
    msgs = dec.feed(bytes(rx))
    tel = [m.message for m in msgs if isinstance(m.message, Telemetry)]
    sts = [m.message for m in msgs if isinstance(m.message, Status)]
    assert dec.counters.framing_errors == 0 and dec.counters.crc_errors == 0
    assert len(tel) == 100 and len(sts) == 1
    assert all(b.time_us - a.time_us == 10_000 for a, b in zip(tel, tel[1:], strict=False))
    t = tel[-1]
    assert t.state == VehicleState.ARMED and t.flags == 0
    assert t.accel == pytest.approx((0.0, 0.0, -G)) and t.gyro == (0.0, 0.0, 0.0)
    assert t.quat == pytest.approx((1.0, 0.0, 0.0, 0.0))
    assert t.last_cmd_seq == (r.seq - 1) & 0xFFFF
    s = sts[0]
    assert s.loop_overruns == 3 and s.battery_mv == 15_800
    assert 100 <= s.frames_ok <= r.core.counters().frames_ok
    assert s.crc_errors == 0 and s.framing_errors == 0 and s.rejected_commands == 0
    seqs = [m.seq for m in msgs]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))


def test_failsafe_timeline():
    r = Rig().arm()
    r.run(100, thr=(0.6, 0.6, 0.6))
    r.cmd((0.6, 0.6, 0.6))
    t_last = r.t
    while r.tick().state == VehicleState.ARMED:
        pass
    assert r.t - t_last == 100_000
    assert r.out.state == VehicleState.FAILSAFE_HOLD
    assert r.out.throttle == pytest.approx((HOVER,) * 3)
    assert r.out.tilt == (CFG.hover_tilt_rad, CFG.hover_tilt_rad)
    t_hold = r.t
    while r.tick().state == VehicleState.FAILSAFE_HOLD:
        pass
    assert r.t - t_hold == 1_000_000
    assert r.out.state == VehicleState.FAILSAFE_DESCEND
    assert r.out.throttle == pytest.approx((DESCENT,) * 3)
    # descending at 0.7 g, an impact, then still on the ground: disarmed
    for _ in range(100):
        r.t += 1000
        r.core.imu((0.0, 0.0, -0.7 * G), (0.0, 0.0, 0.0), r.t)
        r.core.update(r.t)
    for _ in range(30):
        r.t += 1000
        r.core.imu((0.0, 0.0, -3.0 * G), (0.0, 0.0, 0.0), r.t)
        r.core.update(r.t)
    assert r.run(200).state == VehicleState.FAILSAFE_DESCEND
    # still for 250 ms: the spool-down probe (st3m_fw.h: half the descent throttle for 300 ms); on the
    # gear |f| stays at g, so it ends disarmed
    assert r.run(200).state == VehicleState.FAILSAFE_DESCEND
    assert r.out.throttle == pytest.approx((0.5 * DESCENT,) * 3)
    assert r.run(300).state == VehicleState.DISARMED
    assert r.out.esc_us == (ESC_MIN,) * 3


def test_touchdown_probe_finds_the_vehicle_airborne():
    """Impact and stillness in the descent, but the probe's throttle cut makes |f| fall: still flying."""
    r = Rig().arm()
    r.run(1100)
    assert r.out.state == VehicleState.FAILSAFE_DESCEND
    for g_units, ms in ((2.0, 30), (1.0, 400), (0.4, 40), (1.0, 3000)):
        for _ in range(ms):
            r.t += 1000
            r.core.imu((0.0, 0.0, -g_units * G), (0.0, 0.0, 0.0), r.t)
            out = r.core.update(r.t)
            assert out.state == VehicleState.FAILSAFE_DESCEND
        if g_units == 1.0 and ms == 400:
            assert out.throttle == pytest.approx((0.5 * DESCENT,) * 3)  # probing
    assert out.throttle == pytest.approx((DESCENT,) * 3)  # the impact is forgotten: no second probe


def test_hold_levels_a_tilted_airframe():
    """Rolled right and pitched up in FAILSAFE_HOLD: right and rear rotors push harder."""
    r = Rig().arm()
    r.run(150)
    assert r.out.state == VehicleState.FAILSAFE_HOLD
    roll, pitch = 0.2, 0.1
    f = (G * math.sin(pitch), -G * math.sin(roll) * math.cos(pitch), -G * math.cos(roll) * math.cos(pitch))
    for _ in range(3000):
        r.t += 1000
        r.core.imu(f, (0.0, 0.0, 0.0), r.t)
        o = r.core.update(r.t)
    assert o.state == VehicleState.FAILSAFE_HOLD or o.state == VehicleState.FAILSAFE_DESCEND
    t1, t2, t3 = o.throttle
    assert t2 > t3  # roll right -> right rotor (2) up
    assert t1 < 0.5 * (t2 + t3)  # nose up -> front rotor (1) down


def test_bad_config_names_the_field():
    cfg = default_config()
    cfg.hover_throttle = 1.5
    with pytest.raises(St3mError, match="hover_throttle"):
        FirmwareCore(cfg)
    cfg = default_config()
    cfg.servo_us_per_rad[0] = 0.0
    with pytest.raises(St3mError, match="servo_us_per_rad"):
        FirmwareCore(cfg)


@pytest.mark.parametrize(
    "name, bad",
    [(n, 0) for n in ("link_timeout_us", "hold_us", "descend_max_us", "recovery_us", "recovery_max_gap_us",
                      "imu_timeout_us", "telemetry_period_us", "status_period_us")]
    + [(n, -1.0) for n in ("level_kp_roll", "level_kd_roll", "level_kp_pitch", "level_kd_pitch", "ahrs_kp",
                           "ahrs_ki", "td_impact_m_s2")]
    + [("td_accel_tol_m_s2", 0.0), ("td_gyro_max_rad_s", 0.0), ("policy_fallback", 2), ("esc_protocol", 9)],
)  # fmt: skip
def test_bad_config_names_exactly_that_field(name, bad):
    """Neighbours of one type (hold_us, descend_max_us, ...) are told apart: the check names the field by
    its offset in st3m_fw_config_t, not by a position the Python mirror decodes."""
    cfg = default_config()
    setattr(cfg, name, bad)
    with pytest.raises(St3mError, match=rf"firmware config field {name} = "):
        FirmwareCore(cfg)


def test_config_mirror_is_checked_against_the_c_struct(monkeypatch):
    import ctypes

    import st3m.firmware.core as core

    lib = core._lib()
    core._check_config_mirror(lib)  # the shipped mirror matches st3m_fw.h
    shipped = list(core.FwConfig._fields_)
    fields = list(shipped)
    i, j = [n for n, _ in fields].index("hold_us"), [n for n, _ in fields].index("descend_max_us")
    fields[i], fields[j] = fields[j], fields[i]  # two u32 fields swapped: same size, same types
    swapped = type("FwConfig", (ctypes.Structure,), {"_fields_": fields})
    monkeypatch.setattr(core, "FwConfig", swapped)
    with pytest.raises(St3mError, match=f"mismatch at field {i}: st3m_fw.h has hold_us"):
        core._check_config_mirror(lib)
    short = type("FwConfig", (ctypes.Structure,), {"_fields_": shipped[:-1]})
    monkeypatch.setattr(core, "FwConfig", short)
    n = len(shipped)
    with pytest.raises(St3mError, match=f"st3m_fw.h has {n} fields, FwConfig {n - 1}"):
        core._check_config_mirror(lib)
    monkeypatch.undo()
    core._check_config_mirror(lib)  # restore the offset table


def test_imu_input_validation():
    core = FirmwareCore()
    with pytest.raises(St3mError):
        core.imu((0.0, 0.0), (0.0, 0.0, 0.0), 0)
    core.imu((math.nan, 0.0, -G), (0.0, 0.0, 0.0), 1000)
    assert core.counters().imu_rejected == 1
    assert core.update(1000).flags & TELEMETRY_FLAG_IMU_FAULT


# ------------------------------------------------------------ property tests

IDLE = 0.05

thr_s = st.floats(0.0, 1.0, width=32)
tilt_s = st.floats(-1.5, 1.5, width=32)
bad_val = st.sampled_from([math.nan, math.inf, -math.inf, 2.0, -2.0, 1e30])
event = st.one_of(
    st.tuples(st.just("cmd"), st.tuples(thr_s, thr_s, thr_s), st.tuples(tilt_s, tilt_s)),
    st.tuples(st.just("idle"), st.just(None), st.just(None)),
    st.tuples(st.just("bad"), st.integers(0, 4), bad_val),
    st.tuples(st.just("arm"), st.sampled_from([0, 1, 1, 1, 2]), st.just(None)),
    st.tuples(st.just("garbage"), st.binary(min_size=1, max_size=80), st.just(None)),
    st.tuples(st.just("corrupt"), st.integers(0, 30), st.integers(1, 255)),
    st.tuples(st.just("impact"), st.just(None), st.just(None)),
    st.tuples(st.just("none"), st.just(None), st.just(None)),
)
step = st.tuples(
    event,
    st.one_of(st.just(1000), st.integers(1, 20_000), st.integers(20_000, 400_000)),
    st.integers(0, 12),  # quiet 1 ms ticks after the event
)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(step, min_size=1, max_size=120))
def test_random_sequences_obey_the_rules(steps):
    core = FirmwareCore(now_us=0)
    t = 0
    seq = 0
    last_valid_t: int | None = None  # time of the last valid COMMAND delivered
    last_valid: tuple | None = None  # (throttle, tilt) as float32
    first_valid_since_fs: int | None = None
    arm_sent = False
    prev = core.update(0)
    assert prev.state == VehicleState.DISARMED

    def tick(dt: int) -> None:
        nonlocal t, prev
        t += dt
        core.imu(*LEVEL, t)
        out = core.update(t)
        check(prev, out)
        prev = out

    def check(before, out) -> None:
        for us in out.esc_us:
            assert ESC_MIN <= us <= ESC_MAX
        for k, us in enumerate(out.servo_us):
            assert CFG.servo_min_us[k] <= us <= CFG.servo_max_us[k]
        if out.state == VehicleState.DISARMED or not arm_sent:
            assert out.esc_us == (ESC_MIN,) * 3
        if not arm_sent:
            assert out.state == VehicleState.DISARMED
        if out.state == VehicleState.ARMED:
            # no failsafe yet: the last valid command is less than 100 ms old
            assert last_valid_t is not None and t - last_valid_t < 100_000
            assert out.throttle == last_valid[0] and out.tilt == last_valid[1]
        if before.state == VehicleState.ARMED and out.state not in (
            VehicleState.ARMED,
            VehicleState.DISARMED,
        ):
            assert out.state == VehicleState.FAILSAFE_HOLD
            assert t - last_valid_t >= 100_000
        in_fs = before.state in (VehicleState.FAILSAFE_HOLD, VehicleState.FAILSAFE_DESCEND)
        if in_fs and out.state == VehicleState.ARMED:
            assert first_valid_since_fs is not None
            assert last_valid_t - first_valid_since_fs >= 200_000
        if out.state == VehicleState.FAILSAFE_HOLD:
            assert out.throttle == pytest.approx((HOVER,) * 3, abs=1e-6)
            assert out.tilt == (CFG.hover_tilt_rad,) * 2
        if out.state == VehicleState.FAILSAFE_DESCEND:
            assert out.throttle == pytest.approx((DESCENT,) * 3, abs=1e-6)
            assert out.tilt == (CFG.hover_tilt_rad,) * 2
        if out.state == VehicleState.DISARMED:
            assert out.throttle == (0.0, 0.0, 0.0)
            assert out.tilt == (CFG.hover_tilt_rad,) * 2

    for (kind, a, b), dt, quiet in steps:
        t += dt
        core.imu(*LEVEL, t)
        in_fs_before = prev.state in (VehicleState.FAILSAFE_HOLD, VehicleState.FAILSAFE_DESCEND)
        if kind in ("cmd", "idle"):
            thr, tilt = (a, b) if kind == "cmd" else ((0.0, 0.0, 0.0), (0.0, 0.0))
            core.feed(encode(Command(thr, tilt), seq & 0xFFFF), t)
            valid = all(0.0 <= x <= 1.0 for x in thr) and all(TILT_MIN <= x <= TILT_MAX for x in tilt)
            if valid:
                last_valid_t = t
                last_valid = (tuple(f32(x) for x in thr), tuple(f32(x) for x in tilt))
                if in_fs_before and first_valid_since_fs is None:
                    first_valid_since_fs = t
        elif kind == "bad":
            vals = [0.0, 0.0, 0.0, 0.0, 0.0]
            vals[a] = b
            core.feed(encode(Command(tuple(vals[:3]), tuple(vals[3:])), seq & 0xFFFF), t)
        elif kind == "arm":
            core.feed(encode(Arm(a), seq & 0xFFFF), t)
            if a == 1:
                arm_sent = True
        elif kind == "garbage":
            core.feed(a + b"\x00", t)
        elif kind == "corrupt":
            frame = bytearray(encode(Command((0.9, 0.9, 0.9), (0.5, 0.5)), seq & 0xFFFF))
            i = a % (len(frame) - 1)
            frame[i] ^= b
            core.feed(bytes(frame) + b"\x00", t)
        elif kind == "impact":
            core.imu((0.0, 0.0, -4.0 * G), (0.0, 0.0, 0.0), t)
        seq += 1
        out = core.update(t)
        check(prev, out)
        if out.state not in (VehicleState.FAILSAFE_HOLD, VehicleState.FAILSAFE_DESCEND):
            first_valid_since_fs = None
        prev = out
        for _ in range(quiet):
            tick(1000)
            if prev.state not in (VehicleState.FAILSAFE_HOLD, VehicleState.FAILSAFE_DESCEND):
                first_valid_since_fs = None
        dec = Decoder()
        for d in dec.feed(core.read_tx()):
            assert isinstance(d.message, Telemetry | Status)
        assert dec.counters.crc_errors == 0 and dec.counters.framing_errors == 0


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(1_000, 30_000), min_size=5, max_size=60), st.integers(0, 2**32 - 1))
def test_failsafe_no_later_than_timeout_plus_one_tick(ticks, t0):
    """Loop ticks of any length, clock starting anywhere (wrap included)."""
    core = FirmwareCore(now_us=t0)
    t = t0
    for _ in range(40):
        t += 1000
        core.imu(*LEVEL, t & 0xFFFFFFFF)
        if _ % 10 == 0:
            core.feed(encode(Command((0.0, 0.0, 0.0), (0.0, 0.0)), _), t & 0xFFFFFFFF)
        core.update(t & 0xFFFFFFFF)
    core.feed(encode(Arm(1), 99), t & 0xFFFFFFFF)
    core.feed(encode(Command((0.3, 0.3, 0.3), (0.0, 0.0)), 100), t & 0xFFFFFFFF)
    assert core.update(t & 0xFFFFFFFF).state == VehicleState.ARMED
    t_last = t
    entered = None
    for dt in ticks:
        t += dt
        core.imu(*LEVEL, t & 0xFFFFFFFF)
        o = core.update(t & 0xFFFFFFFF)
        if o.state != VehicleState.ARMED:
            entered = t
            assert o.state == VehicleState.FAILSAFE_HOLD
            break
        assert t - t_last < 100_000
    if entered is not None:
        assert entered - t_last >= 100_000
        assert entered - t_last < 100_000 + 30_000  # within one tick of the deadline
    else:
        assert t - t_last < 100_000
