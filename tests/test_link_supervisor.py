"""The ground station's supervisor, stepped without a port: every phase transition and what it sends.

The rig feeds made-up TELEMETRY frames (10 ms apart on the vehicle clock) and
position samples; ``fly_perfectly`` puts the vehicle exactly on each target
(the ground stops it: an impact in the accelerometer when it meets it, and
half a g while the land detector's probe cuts the thrust in the air), so the
flight's shape depends on the supervisor alone.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from st3m.link.landing import LandConfig
from st3m.link.position import PositionSample
from st3m.link.supervisor import Operator, Phase, Supervisor, SupervisorConfig
from st3m.planning.balancepath import BalanceConfig
from st3m.planning.trajectories import Trajectory
from st3m.protocol.codec import ErrorKind
from st3m.protocol.messages import (
    TELEMETRY_ARM_REFUSAL_SHIFT,
    Arm,
    ArmRefusal,
    Command,
    Status,
    Telemetry,
    VehicleState,
    arm_refusal_reason,
)
from st3m.sim.trim import hover_trim

G = 9.80665
D, A, FH, FD = (
    VehicleState.DISARMED,
    VehicleState.ARMED,
    VehicleState.FAILSAFE_HOLD,
    VehicleState.FAILSAFE_DESCEND,
)


class Hover:
    """A controller that always commands the hover trim (or NaN: a failed one)."""

    name = "hover"
    dt = 0.01

    def __init__(self, vehicle, nan: bool = False) -> None:
        self.cmd = np.asarray(hover_trim(vehicle).command, dtype=np.float64)
        self.nan = nan
        self.calls = 0
        self.resets = 0

    def reset(self, n: int) -> None:
        self.resets += 1

    def command(self, state, targets):
        self.calls += 1
        return np.full(5, np.nan) if self.nan else self.cmd.copy()


def _traj(end_in_air: bool) -> Trajectory:
    pts = [(0, 0, 0), (0, 0, -3), (2, 0, -3)] + ([] if end_in_air else [(2, 0, 0), (2, 0, 0)])
    return Trajectory("hop", np.arange(len(pts)) * 3.0, np.array(pts, float), start_on_ground=True)


class Rig:
    def __init__(self, vehicle, traj=None, controller=None, **cfg) -> None:
        self.gear = vehicle.geometry.gear_height_m
        self.ctrl = controller or Hover(vehicle)
        cfg.setdefault("yes", True)
        # the rig puts the vehicle on each target with a still IMU: the raw path, not the navigation
        # filter (which trusts its IMU; tests/test_link_navstate.py feeds it a consistent one)
        cfg.setdefault("attitude", "onboard")
        self.sup = Supervisor(
            SupervisorConfig(**cfg), vehicle, self.ctrl, traj or _traj(False), BalanceConfig(lead_s=0.0)
        )
        self.t_us = 1_000_000
        self.seq = 0
        self.frames: list = []
        self.events: list[str] = []
        self.msgs: list[str] = []
        self.done: str | None = None
        self.error: str | None = None
        self.ask = False
        self.state = D
        self.pos = np.array([0.0, 0.0, -self.gear])
        self.vel = np.zeros(3)

    def _take(self, out):
        self.frames += [f.msg for f in out.frames]
        self.events += [e.what for e in out.events]
        self.msgs += [e.msg for e in out.events]
        self.done = self.done or out.done
        self.error = self.error or out.error
        self.ask = self.ask or out.ask
        return out

    def tel(
        self,
        state=None,
        pos=None,
        vel=None,
        dt_us=10_000,
        age=0.01,
        sample=True,
        quat=(1.0, 0, 0, 0),
        flags=0,
        accel=(0.0, 0.0, -G),
        ack=None,
    ):
        """One TELEMETRY frame; it acknowledges ``ack`` (default: the newest frame sent, no latency)."""
        self.t_us += dt_us
        self.seq += 1
        if state is not None:
            self.state = state
        if pos is not None:
            self.pos = np.asarray(pos, float)
        if vel is not None:
            self.vel = np.asarray(vel, float)
        last = (self.sup.seq - 1) & 0xFFFF if ack is None else ack
        tel = Telemetry(self.t_us, tuple(accel), (0.0, 0.0, 0.0), quat, last, int(self.state), flags)
        s = (
            PositionSample(self.seq, self.t_us, True, self.pos.copy(), self.vel.copy(), 0.0)
            if sample
            else None
        )
        return self._take(self.sup.on_telemetry(self.seq, tel, s, age))

    def op(self, op: Operator):
        return self._take(self.sup.on_operator(op))

    def arm(self):
        """WAIT -> ARM -> FLY with the default healthy vehicle on its gear at the start."""
        for _ in range(20):
            self.tel(D)
        assert self.sup.phase is Phase.ARM, self.msgs
        self.tel(A)
        assert self.sup.phase is Phase.FLY

    def fly_perfectly(self, until, max_frames=5000, ground_z=None, **kw):
        """Put the vehicle on each target (velocity: the target's motion) until ``until()`` or max_frames.

        The ground (true z ``ground_z``, default resting on the gear at 0) stops it: the frame it
        meets the ground reads a 3 g impact; in the air while the supervisor probes, 0.5 g.
        """
        prev = None
        floor = -self.gear if ground_z is None else ground_z
        on_ground = self.pos[2] >= floor - 1e-9
        for _ in range(max_frames):
            if until():
                return
            tgt = self.sup.last_target if self.sup.last_target is not None else self.pos
            pos = tgt.copy()
            pos[2] = min(pos[2], floor)
            vel = np.zeros(3) if prev is None else (pos - prev) / 0.01
            prev = pos.copy()
            now_on = pos[2] >= floor - 1e-9
            f = 1.0
            if now_on and not on_ground:
                f = 3.0
            elif not now_on and self.sup.probing:
                f = 0.5
            on_ground = now_on
            kw.setdefault("accel", (0.0, 0.0, -G))
            self.tel(pos=pos, vel=vel, **{**kw, "accel": (0.0, 0.0, -f * G)})
        raise AssertionError(
            f"not reached in {max_frames} frames: phase {self.sup.phase}, events {self.events}"
        )


def _arms(frames, value):
    return [f for f in frames if isinstance(f, Arm) and f.arm == value]


# ---------------------------------------------------------------------------- before the flight


def test_healthy_vehicle_is_armed_after_the_healthy_frames(vehicle):
    r = Rig(vehicle)
    for _ in range(19):
        out = r.tel(D)
        assert [type(f.msg) for f in out.frames] == [Command]  # every frame: one idle COMMAND
        assert out.frames[0].msg.throttle == (0.0, 0.0, 0.0)
    assert r.sup.phase is Phase.WAIT and not _arms(r.frames, 1)
    r.tel(D)
    assert r.sup.phase is Phase.ARM and "healthy" in r.events and len(_arms(r.frames, 1)) == 0
    out = r.tel(D)
    assert [type(f.msg) for f in out.frames] == [Arm, Command] and out.frames[0].msg.arm == 1
    seqs = [f.seq for f in out.frames]
    assert seqs == sorted(seqs) and len(set(seqs)) == 2
    r.tel(A)
    assert r.sup.phase is Phase.FLY and "armed" in r.events and r.ctrl.calls == 1


@pytest.mark.parametrize("state", [A, FH, FD])
def test_a_vehicle_not_disarmed_on_connect_gets_nothing(vehicle, state):
    r = Rig(vehicle)
    out = r.tel(state)
    assert out.frames == [] and r.done == "error" and "will not take over" in r.error
    assert state.name in r.error and r.sup.phase is Phase.DONE


@pytest.mark.parametrize(
    "kw, key",
    [
        ({"pos": (30.0, 0.0, -0.1)}, "start"),
        ({"vel": (0.0, 1.0, 0.0)}, "at_rest"),
        ({"age": 2.0}, "position_stale"),
        ({"sample": False}, "position_missing"),
        ({"quat": (0.0, 1.0, 0.0, 0.0)}, "attitude"),  # upside down
    ],
)
def test_unsafe_vehicle_is_never_armed(vehicle, kw, key):
    r = Rig(vehicle)
    for _ in range(100):
        r.tel(D, **kw)
    assert r.sup.phase is Phase.WAIT and not _arms(r.frames, 1)
    assert key in [x.key for x in r.sup.refusals]
    assert r.events.count("prearm") == 1  # said once (the reasons did not change)
    assert "pre-arm 0/20" in r.sup.status_text()


def test_one_bad_frame_restarts_the_healthy_count(vehicle):
    r = Rig(vehicle)
    for _ in range(15):
        r.tel(D)
    r.tel(D, vel=(1.0, 0, 0))
    for _ in range(19):
        r.tel(D, vel=(0, 0, 0))
    assert r.sup.phase is Phase.WAIT
    r.tel(D)
    assert r.sup.phase is Phase.ARM


def test_confirm_asks_and_the_answer_decides(vehicle):
    r = Rig(vehicle, yes=False)
    for _ in range(20):
        r.tel(D)
    assert r.sup.phase is Phase.CONFIRM and r.ask
    r.tel(D)
    assert not _arms(r.frames, 1)
    r.op(Operator.CONFIRM_YES)
    assert r.sup.phase is Phase.ARM
    r2 = Rig(vehicle, yes=False)
    for _ in range(20):
        r2.tel(D)
    r2.op(Operator.CONFIRM_NO)
    assert r2.done == "declined" and not _arms(r2.frames, 1)


def test_confirmed_but_unhealthy_waits_again(vehicle):
    r = Rig(vehicle, yes=False)
    for _ in range(20):
        r.tel(D)
    r.tel(D, pos=(5.0, 0.0, -0.1))  # carried away while the operator was asked
    r.op(Operator.CONFIRM_YES)
    assert r.sup.phase is Phase.WAIT and "unhealthy" in r.events


def test_arming_gives_up_after_the_timeout(vehicle):
    r = Rig(vehicle, arm_timeout_frames=30)
    for _ in range(20):
        r.tel(D)
    for _ in range(31):
        r.tel(D)
    assert r.done == "error" and "refused to arm" in r.error
    assert len(_arms(r.frames, 1)) == 4  # every 10th frame: 0, 10, 20, 30


def test_a_rising_rejected_count_while_arming_is_reported(vehicle):
    r = Rig(vehicle)
    r._take(r.sup.on_status(0, Status(0, 10, 0, 0, 4, 0, 0)))
    for _ in range(21):
        r.tel(D)
    r._take(r.sup.on_status(1, Status(0, 20, 0, 0, 6, 0, 0)))
    assert "arm_rejected" in r.events and "rejected 2 frame(s)" in r.msgs[-1]


def test_the_vehicles_arm_refusal_reason_is_reported_once_and_in_the_timeout(vehicle):
    stale = int(ArmRefusal.LINK_STALE) << TELEMETRY_ARM_REFUSAL_SHIFT
    idle = int(ArmRefusal.THROTTLE_NOT_IDLE) << TELEMETRY_ARM_REFUSAL_SHIFT
    r = Rig(vehicle, arm_timeout_frames=30)
    for _ in range(20):
        r.tel(D, flags=stale)  # a refusal left from before this station armed: not news
    assert r.sup.phase is Phase.ARM and "arm_refused" not in r.events
    for _ in range(5):
        r.tel(D, flags=idle)
    assert r.events.count("arm_refused") == 1
    assert r.msgs[r.events.index("arm_refused")] == "the vehicle refused ARM: " + arm_refusal_reason(
        ArmRefusal.THROTTLE_NOT_IDLE
    )
    for _ in range(30):
        r.tel(D, flags=idle)
    assert r.done == "error" and arm_refusal_reason(ArmRefusal.THROTTLE_NOT_IDLE) in r.error


def test_interrupt_before_arming_quits_and_while_arming_disarms(vehicle):
    r = Rig(vehicle)
    r.tel(D)
    r.op(Operator.INTERRUPT)
    assert r.done == "interrupted" and not _arms(r.frames, 0)
    r = Rig(vehicle)
    for _ in range(21):
        r.tel(D)
    r.op(Operator.INTERRUPT)
    assert r.sup.phase is Phase.DISARM and len(_arms(r.frames, 0)) == 1
    r.tel(D)
    assert r.done == "interrupted"


# ---------------------------------------------------------------------------- in the air


def _cruising(vehicle, **kw) -> Rig:
    r = Rig(vehicle, **kw)
    r.arm()
    r.fly_perfectly(lambda: r.sup.flight_t > 4.0)
    assert -r.pos[2] > 2.0  # in the air
    return r


def test_first_interrupt_lands_then_disarms_on_touchdown(vehicle):
    r = _cruising(vehicle)
    n = len(r.frames)
    r.op(Operator.INTERRUPT)
    assert r.sup.phase is Phase.LAND and "landing" in r.events and "Ctrl-C again" in r.msgs[-1]
    assert len(r.frames) == n  # nothing sent by the interrupt itself
    r.fly_perfectly(lambda: r.sup.phase is not Phase.LAND)
    assert r.sup.phase is Phase.DISARM
    landed = len(r.frames)
    # commands all the way down, never ARM(0) while in the air
    assert not _arms(r.frames[: landed - 1], 0) and isinstance(r.frames[-1], Arm) and r.frames[-1].arm == 0
    assert -r.pos[2] <= r.gear + 0.15
    r.tel(D)
    assert r.done == "interrupted" and "disarmed" in r.events
    assert r.sup.touchdown_m_s is not None and r.sup.touchdown_m_s <= 0.5  # the reference's 0.4 m/s
    assert r.sup.crash is None
    assert {t["phase"] for t in r.sup.ticks} >= {"fly", "land"}


def test_second_interrupt_stops_commanding_and_never_disarms(vehicle):
    r = _cruising(vehicle)
    r.op(Operator.INTERRUPT)
    r.fly_perfectly(lambda: r.sup.flight_t > 5.0)
    r.op(Operator.INTERRUPT)
    assert r.sup.phase is Phase.WATCH and "stopped_commanding" in r.events
    n = len(r.frames)
    for _ in range(50):
        r.tel(A)
    r.tel(FH)
    r.tel(FD, pos=(0, 0, -1.0), vel=(0, 0, 1.0))
    assert len(r.frames) == n  # nothing at all, ARM(0) least of all
    r.tel(D, pos=(0, 0, -r.gear), vel=(0, 0, 0))
    assert r.done == "interrupted" and "landed" in r.events and not _arms(r.frames, 0)


def test_third_interrupt_quits_watching(vehicle):
    r = _cruising(vehicle)
    r.op(Operator.INTERRUPT)
    r.op(Operator.INTERRUPT)
    r.op(Operator.INTERRUPT)
    assert r.done == "interrupted" and not _arms(r.frames, 0)


def test_kill_stops_the_motors_and_watches_the_fall(vehicle):
    r = _cruising(vehicle)
    r.op(Operator.KILL)
    assert r.sup.phase is Phase.DISARM and isinstance(r.frames[-1], Arm) and r.frames[-1].arm == 0
    assert "EMERGENCY MOTOR STOP" in r.msgs[-1] and "falls" in r.msgs[-1]
    r.tel(A)
    assert isinstance(r.frames[-1], Arm) and r.frames[-1].arm == 0  # until DISARMED
    r.tel(D, pos=(0, 0, -2.0), vel=(0, 0, 6.0))
    assert r.sup.phase is Phase.WATCH and r.done is None
    r.tel(D, pos=(0, 0, -r.gear - 0.02), vel=(0, 0, 7.0))  # hits the ground at 7 m/s
    assert r.sup.crash is not None and "ground impact" in r.sup.crash[1]
    r.tel(D, pos=(0, 0, -r.gear), vel=(0, 0, 0))
    assert r.done == "killed" and r.sup.touchdown_m_s == pytest.approx(7.0)


def test_kill_on_interrupt_makes_ctrl_c_the_motor_stop(vehicle):
    r = _cruising(vehicle, kill_on_interrupt=True)
    r.op(Operator.INTERRUPT)
    assert r.sup.phase is Phase.DISARM and r.frames[-1] == Arm(0)


def test_land_word_lands_and_means_nothing_on_the_ground(vehicle):
    r = _cruising(vehicle)
    r.op(Operator.LAND)
    assert r.sup.phase is Phase.LAND
    r2 = Rig(vehicle)
    r2.tel(D)
    r2.op(Operator.LAND)
    r2.op(Operator.KILL)
    assert r2.sup.phase is Phase.WAIT and r2.events[-2:] == ["land_ignored", "kill_ignored"]


def test_a_trajectory_ending_in_the_air_holds_until_told_to_land(vehicle):
    r = Rig(vehicle, traj=_traj(True), yes=False)
    for _ in range(20):
        r.tel(D)
    r.op(Operator.CONFIRM_YES)
    r.tel(D)
    r.tel(A)
    r.fly_perfectly(lambda: r.sup.phase is not Phase.FLY)
    assert r.sup.phase is Phase.HOLD and "hold" in r.events and "finished" in r.events
    t_hold = r.sup.flight_t
    r.fly_perfectly(lambda: r.sup.flight_t > t_hold + 30.0)  # 30 s later: still holding, still commanding
    assert r.sup.phase is Phase.HOLD and r.pos.tolist() == pytest.approx([2.0, 0.0, -3.0], abs=0.05)
    assert isinstance(r.frames[-1], Command) and not _arms(r.frames, 0)
    r.op(Operator.LAND)
    r.fly_perfectly(lambda: r.sup.phase is not Phase.LAND)
    r.tel(D)
    assert r.done == "finished" and r.pos.tolist() == pytest.approx([2.0, 0.0, -r.gear], abs=0.2)


def test_with_yes_a_trajectory_ending_in_the_air_lands(vehicle):
    r = Rig(vehicle, traj=_traj(True), yes=True)
    r.arm()
    r.fly_perfectly(lambda: r.sup.phase is not Phase.FLY)
    assert r.sup.phase is Phase.LAND and "hold" not in r.events
    r.fly_perfectly(lambda: r.sup.phase is not Phase.LAND)
    r.tel(D)
    assert r.done == "finished"


def test_a_ground_ending_trajectory_disarms_on_the_ground(vehicle):
    r = Rig(vehicle)
    r.arm()
    r.fly_perfectly(lambda: r.sup.phase is not Phase.FLY)
    # the plan ran to its end (it met the ground, the impact is kept): sink on from there
    assert r.sup.phase is Phase.LAND and "landing" in r.events
    r.fly_perfectly(lambda: r.sup.phase is not Phase.LAND)
    # impact, stillness, the probe (throttles at half the trim)
    assert r.sup.phase is Phase.DISARM and "landed_detected" in r.events
    probes = [
        f for f in r.frames if isinstance(f, Command) and f.throttle == pytest.approx(r.sup.touch.probe())
    ]
    assert len(probes) >= 25  # 0.3 s of probe at 100 Hz
    assert not _arms(r.frames[:-1], 0) and -r.pos[2] == pytest.approx(r.gear)
    r.tel(D)
    assert r.done == "finished"


@pytest.mark.parametrize("offset_m", [-1.0, 1.0])
def test_a_landing_on_an_estimate_a_metre_off_disarms_on_the_true_ground(vehicle, offset_m):
    """The estimate's ground 1 m above (-1) or below (+1) the true one, as a GPS may have it."""
    r = _cruising(vehicle)
    r.op(Operator.INTERRUPT)
    ground = -r.gear + offset_m
    r.fly_perfectly(lambda: r.sup.phase is not Phase.LAND, ground_z=ground, max_frames=8000)
    assert r.sup.phase is Phase.DISARM and "landed_detected" in r.events
    assert r.pos[2] == pytest.approx(ground)  # on the true ground, not where the estimate puts it
    assert not _arms(r.frames[:-1], 0)
    # the reference went on below the estimated ground when that was above the true one
    if offset_m > 0:
        assert max(t["target"][2] for t in r.sup.ticks if t["target"] is not None) > -r.gear
    r.tel(D)
    assert r.done == "interrupted" and r.sup.crash is None


def test_a_gust_low_in_the_landing_is_probed_and_found_airborne(vehicle):
    """An over-g at 3 m in the landing's descent: the probe's lost thrust says airborne; it lands later."""
    r = _cruising(vehicle)
    r.op(Operator.INTERRUPT)
    r.fly_perfectly(lambda: -r.pos[2] < 3.0)
    for _ in range(3):
        r.tel(pos=r.pos, vel=np.zeros(3), accel=(0.0, 0.0, -2.5 * G))  # the gust
    r.fly_perfectly(lambda: r.sup.touch.info()["probes"] >= 1 and not r.sup.probing, max_frames=50)
    info = r.sup.touch.info()
    assert info["impacts"] >= 1 and info["probes_airborne"] == info["probes"] == 1
    assert r.sup.phase is Phase.LAND and -r.pos[2] > 2.5 and not _arms(r.frames, 0)
    assert isinstance(r.frames[-1], Command) and r.frames[-1].throttle != pytest.approx(r.sup.touch.probe())
    r.fly_perfectly(lambda: r.sup.phase is not Phase.LAND)
    assert r.sup.phase is Phase.DISARM and -r.pos[2] == pytest.approx(r.gear)


def test_a_still_vehicle_on_the_gear_before_takeoff_is_never_landed(vehicle):
    """Armed on the ground, before the reference climbs: no probe, no DISARM (the flight has not been up)."""
    r = Rig(vehicle)
    r.arm()
    for _ in range(80):  # 0.8 s of the takeoff's first second on the ground, still
        r.tel(pos=(0, 0, -r.gear), vel=np.zeros(3))
    assert r.sup.phase is Phase.FLY and r.sup.touch.info()["probes"] == 0 and not _arms(r.frames, 0)


def test_hard_ground_impact_is_a_crash_and_disarms(vehicle):
    r = _cruising(vehicle)
    r.tel(pos=(0, 0, -r.gear - 0.03), vel=(0, 0, 3.0))
    assert r.sup.crash is not None and r.sup.reason == "crashed" and r.sup.phase is Phase.DISARM
    r.tel(D)
    assert r.done == "crashed"


def test_inverted_in_the_air_stops_commanding_not_the_motors(vehicle):
    r = _cruising(vehicle, attitude="onboard")  # the aided filter would not believe a sudden flip
    r.tel(quat=(0.0, 1.0, 0.0, 0.0))
    assert r.sup.crash is not None and "inverted" in r.sup.crash[1]
    assert r.sup.phase is Phase.WATCH and not _arms(r.frames, 0)


def test_a_failed_controller_stops_commanding_and_the_failsafe_lands(vehicle):
    r = Rig(vehicle, controller=Hover(vehicle, nan=True))
    r.arm()
    for _ in range(60):
        r.tel(pos=(0, 0, -5.0))
    assert r.sup.phase is Phase.WATCH and "controller_failed" in r.events
    assert r.sup.counters["bad_commands"] == 51
    n = len(r.frames)
    r.tel(FH)
    r.tel(D, pos=(0, 0, -r.gear))
    assert len(r.frames) == n and r.done == "controller_failed" and "landed" in r.events


def test_a_vehicle_disarmed_in_flight_ends_the_flight(vehicle):
    r = _cruising(vehicle)
    r.tel(D)
    assert r.done == "vehicle_disarmed"


def test_failsafe_in_flight_is_reported_once_and_commanded_on(vehicle):
    r = _cruising(vehicle)
    for _ in range(3):
        out = r.tel(FH)
    assert r.events.count("failsafe") == 1 and isinstance(out.frames[-1].msg, Command)


def test_stale_position_in_flight_sends_nothing(vehicle):
    r = _cruising(vehicle)
    out = r.tel(age=1.0)
    assert out.frames == [] and r.sup.counters["stale_position"] == 1
    out = r.tel(sample=False)
    assert out.frames == []


def test_lost_frames_are_caught_up(vehicle):
    r = _cruising(vehicle)
    calls = r.ctrl.calls
    r.tel(dt_us=50_000)  # four frames lost
    assert r.ctrl.calls - calls == 5 and r.sup.counters["caught_up_ticks"] == 4
    resets = r.ctrl.resets
    r.tel(dt_us=2_000_000)  # a 2 s gap: reset instead
    assert r.ctrl.resets == resets + 1


def test_corrupted_frames_repeat_the_last_command_in_flight_only(vehicle):
    r = Rig(vehicle)
    r.tel(D)
    assert r.sup.on_bad_frame(ErrorKind.CRC).frames == []
    r = _cruising(vehicle)
    outs = [r.sup.on_bad_frame(ErrorKind.CRC) for _ in range(5)]
    assert [len(o.frames) for o in outs] == [1, 1, 1, 0, 0]
    assert outs[0].frames[0].msg == r.sup.last_cmd


def test_time_limit_stops_commanding(vehicle):
    r = Rig(vehicle, max_flight_s=1.0)
    r.arm()
    r.fly_perfectly(lambda: r.done is not None)
    assert r.done == "time_limit" and not _arms(r.frames, 0)


def test_leave_in_the_air_sends_nothing_on_the_gear_disarms(vehicle):
    r = _cruising(vehicle)
    out, what = r.sup.leave("internal_error")
    assert out.frames == [] and "stopped commanding" in what
    r = Rig(vehicle)
    r.arm()
    r.tel(pos=(0, 0, -r.gear))
    out, what = r.sup.leave("internal_error")
    assert [f.msg for f in out.frames] == [Arm(0)] * 3 and what == "DISARM was sent"


def test_landing_config_reaches_the_landing(vehicle):
    r = _cruising(vehicle, landing=LandConfig(final_m_s=0.2, slow_height_m=3.0))
    r.op(Operator.INTERRUPT)
    r.fly_perfectly(lambda: r.sup.phase is not Phase.LAND)
    assert r.sup.touchdown_m_s <= 0.25
    assert math.isfinite(r.sup.flight_t)


def test_checked_command_refuses_what_is_not_a_command(vehicle):
    from st3m.link.control_tick import checked_command
    from st3m.sim.actions import ActionMap

    amap = ActionMap.from_vehicle(vehicle)
    lo, hi = amap.command_low, amap.command_high
    mid = (lo + hi) / 2
    c = checked_command(mid, amap)
    assert c is not None and c.throttle == tuple(float(x) for x in mid[:3])
    assert checked_command(np.append(mid, 0.0), amap) is None
    assert checked_command(np.where(np.arange(5) == 2, np.nan, mid), amap) is None
    assert checked_command(np.where(np.arange(5) == 0, hi[0] + 0.01, mid), amap) is None
    edge = checked_command(np.where(np.arange(5) == 0, hi[0] + 5e-7, mid), amap)
    assert edge is not None and edge.throttle[0] == float(hi[0])  # clipped into the range


def test_a_plan_meeting_the_ground_a_metre_early_runs_on_then_lands_at_once(vehicle):
    """The estimate a metre low: the plan's descent meets the true ground 1 m above its end."""
    r = Rig(vehicle)
    r.arm()
    ground = -r.gear - 1.0
    r.fly_perfectly(lambda: r.sup.phase is not Phase.FLY, ground_z=ground)
    assert r.sup.phase is Phase.LAND and r.sup.touch.info()["probes"] == 0  # no probe while the plan flies
    t_land = r.sup.flight_t
    r.fly_perfectly(lambda: r.sup.phase is not Phase.LAND, ground_z=ground)
    assert r.sup.phase is Phase.DISARM and r.pos[2] == pytest.approx(ground)
    assert r.sup.flight_t - t_land < 0.5  # the impact was kept: the probe began at once
