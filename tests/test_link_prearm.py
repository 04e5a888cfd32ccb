"""Pre-arm checks and the landing reference: pure functions, known answers, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from st3m.errors import St3mError
from st3m.link.landing import LandConfig, Touchdowns, landing_trajectory, resting, with_takeoff
from st3m.link.position import PositionSample
from st3m.link.prearm import PrearmLimits, arm_point, prearm_reasons
from st3m.planning.trajectories import load_trajectory
from st3m.protocol.messages import TELEMETRY_FLAG_CMD_REJECTED, TELEMETRY_FLAG_IMU_FAULT, Telemetry

G = 9.80665
GEAR = 0.1
START = np.zeros(3)


def _quat_about_x(deg: float) -> tuple[float, float, float, float]:
    h = math.radians(deg) / 2
    return (math.cos(h), math.sin(h), 0.0, 0.0)


def _tel(quat=(1.0, 0.0, 0.0, 0.0), accel=None, gyro=(0.0, 0.0, 0.0), flags=0, t_us=5_000_000) -> Telemetry:
    if accel is None:  # what the accelerometer reads at rest in that attitude: -(R^T e_z) g
        q0, q1, q2, q3 = quat
        accel = tuple(
            -G * x for x in (2 * (q1 * q3 - q0 * q2), 2 * (q2 * q3 + q0 * q1), 1 - 2 * (q1 * q1 + q2 * q2))
        )
    return Telemetry(t_us, accel, gyro, quat, 0, 0, flags)


def _sample(pos=(0.0, 0.0, -GEAR), vel=(0.0, 0.0, 0.0), t_us=5_000_000, clock=True) -> PositionSample:
    return PositionSample(1, t_us, clock, np.array(pos, float), np.array(vel, float), 0.0)


def _keys(tel=None, sample="default", age=0.01, start=START, battery=None, limits=None):
    tel = _tel() if tel is None else tel
    s = _sample() if sample == "default" else sample
    return [r.key for r in prearm_reasons(tel, s, age, start, GEAR, battery, limits)]


def test_a_level_vehicle_at_rest_at_the_start_may_arm():
    assert _keys() == []
    assert _keys(tel=_tel(flags=TELEMETRY_FLAG_CMD_REJECTED)) == []  # a rejected command is not an IMU fault


@pytest.mark.parametrize(
    "tel, key, says",
    [
        (_tel(flags=TELEMETRY_FLAG_IMU_FAULT), "imu", "IMU reports a fault"),
        (_tel(quat=_quat_about_x(180.0)), "attitude", "inverted"),
        (_tel(quat=_quat_about_x(20.0)), "attitude", "tilted 20.0 deg"),
        (_tel(quat=_quat_about_x(-16.0)), "attitude", "tilted 16.0 deg"),
        (_tel(gyro=(0.0, 0.5, 0.0)), "rates", "rotating at 0.50 rad/s"),
        (_tel(quat=(0.5, 0.0, 0.0, 0.0)), "estimator", "not a unit quaternion"),
        (_tel(quat=(math.nan, 0.0, 0.0, 0.0), accel=(0.0, 0.0, -G)), "estimator", "not a unit quaternion"),
        # level estimate, but the accelerometer's gravity is 10 deg off: the filter has not converged
        (
            _tel(accel=(0.0, G * math.sin(math.radians(10)), -G * math.cos(math.radians(10)))),
            "estimator",
            "has not converged (10.0 deg",
        ),
        (_tel(accel=(0.0, 0.0, -G - 3.0)), "at_rest", "3.0 m/s^2 off gravity"),
    ],
)
def test_each_attitude_check_refuses_with_its_reason(tel, key, says):
    r = prearm_reasons(tel, _sample(), 0.01, START, GEAR)
    assert [x.key for x in r] == [key], r
    assert says in r[0].reason and "\n" not in r[0].reason


def test_within_the_limits_is_accepted():
    assert _keys(tel=_tel(quat=_quat_about_x(14.0))) == []
    assert _keys(tel=_tel(gyro=(0.1, 0.1, 0.0))) == []
    assert _keys(sample=_sample(pos=(0.9, 0.0, -GEAR))) == []
    assert _keys(sample=_sample(vel=(0.2, 0.0, 0.0))) == []


@pytest.mark.parametrize(
    "sample, age, key, says",
    [
        (None, math.inf, "position_missing", "no position sample"),
        (_sample(), 0.8, "position_stale", "0.80 s old (limit 0.5 s)"),
        (_sample(t_us=4_500_000), 0.01, "position_lag", "500 ms from the telemetry"),
        (_sample(pos=(1.5, 0.0, -GEAR)), 0.01, "start", "1.50 m from the trajectory's start"),
        (_sample(pos=(192.0, 0.0, -GEAR)), 0.01, "start", "192.00 m from"),
        (_sample(pos=(0.0, 0.0, -10.0)), 0.01, "start", "m from the trajectory's start"),  # in the air
        (_sample(vel=(0.0, 2.0, 0.0)), 0.01, "at_rest", "moving at 2.00 m/s"),
    ],
)
def test_each_position_check_refuses_with_its_reason(sample, age, key, says):
    r = prearm_reasons(_tel(), sample, age, START, GEAR)
    assert [x.key for x in r] == [key], r
    assert says in r[0].reason


def test_a_sample_without_the_vehicle_clock_is_judged_by_its_wall_age_only():
    assert _keys(sample=_sample(t_us=None, clock=False)) == []
    assert _keys(sample=_sample(t_us=0, clock=False)) == []


def test_the_start_radius_is_configurable():
    s = _sample(pos=(1.5, 0.0, -GEAR))
    assert _keys(sample=s, limits=PrearmLimits(start_radius_m=2.0)) == []
    assert _keys(sample=s, limits=PrearmLimits(start_radius_m=1.4)) == ["start"]


def test_an_air_start_arms_on_the_ground_below_it():
    start = np.array([3.0, 4.0, -10.0])
    assert arm_point(start, GEAR).tolist() == [3.0, 4.0, -GEAR]
    assert _keys(sample=_sample(pos=(3.0, 4.0, -GEAR)), start=start) == []
    r = prearm_reasons(_tel(), _sample(pos=(0.0, 0.0, -GEAR)), 0.01, start, GEAR)
    assert [x.key for x in r] == ["start"] and "5.00 m from the ground below the trajectory's start" in r[
        0
    ].reason


def test_battery_is_checked_only_when_reported():
    assert _keys(battery=None) == [] and _keys(battery=0) == []
    assert _keys(battery=11_100) == []
    r = prearm_reasons(_tel(), _sample(), 0.01, START, GEAR, 9_800)
    assert [x.key for x in r] == ["battery"] and "9.80 V" in r[0].reason
    assert _keys(battery=9_800, limits=PrearmLimits(min_battery_mv=9_000)) == []


def test_several_failures_are_all_reported():
    tel = _tel(quat=_quat_about_x(180.0), flags=TELEMETRY_FLAG_IMU_FAULT)
    keys = _keys(tel=tel, sample=_sample(pos=(50.0, 0.0, -GEAR), vel=(3.0, 0.0, 0.0)))
    assert keys == ["imu", "attitude", "start", "at_rest"]


def test_no_telemetry_is_one_reason():
    r = prearm_reasons(None, _sample(), 0.01, START, GEAR)
    assert [x.key for x in r] == ["telemetry"]


@pytest.mark.parametrize(
    "kw", [{"max_tilt_deg": 0}, {"start_radius_m": math.nan}, {"min_battery_mv": -1}, {"max_speed_m_s": -0.1}]
)
def test_bad_limits_are_refused(kw):
    with pytest.raises(St3mError, match=next(iter(kw))):
        PrearmLimits(**kw)


# ---------------------------------------------------------------------------- landing reference


def test_landing_brakes_then_descends_slowly_to_the_ground():
    c = LandConfig()
    tr = landing_trajectory(np.array([10.0, 0.0, -9.0]), np.array([12.0, 0.0, 0.0]), c)
    # stops 12^2 / (2 * 2) = 36 m ahead, then lands straight down there, sinking on to 1.5 m below
    assert tr.end.tolist() == pytest.approx([46.0, 0.0, c.floor_m])
    assert tr.start.tolist() == pytest.approx([10.0, 0.0, -9.0])
    t = np.arange(0.0, tr.duration, 0.01)
    v = tr.velocity(t)
    h = -tr.at(t)[:, 2]
    assert (h >= -c.floor_m - 1e-12).all() and h.max() == pytest.approx(9.0)
    below = h < -0.05  # clear of the kink at the ground, where the velocity blends 0.4 and 0.3
    assert v[below, 2].max() <= c.sink_m_s + 1e-6  # below the estimated ground: 0.3 m/s
    assert v[:, 2].max() <= c.descent_m_s + 1e-6  # never faster down than the descent speed
    low = h < c.slow_height_m - 0.05
    assert v[low, 2].max() <= c.final_m_s + 1e-6  # the last 2 m at 0.4 m/s
    brake = t <= 6.0
    assert np.abs(np.diff(v[brake, 0]) / 0.01).max() <= c.decel_m_s2 + 0.05
    # duration: 6 s braking, 1.5 s hold, 7 m at 1 m/s, 2 m at 0.4 m/s, 1.5 m at 0.3 m/s, 3 s at the floor
    assert tr.duration == pytest.approx(6.0 + 1.5 + 7.0 + 5.0 + 5.0 + 3.0)


def test_landing_from_rest_on_the_ground_is_short_and_stays_down():
    tr = landing_trajectory(np.array([1.0, 2.0, -0.1]), np.zeros(3))
    assert tr.end.tolist() == pytest.approx([1.0, 2.0, 1.5])
    assert (tr.pos[:, 2] <= 1.5 + 1e-12).all() and tr.duration < 11.0
    flat = landing_trajectory(np.array([1.0, 2.0, -0.1]), np.zeros(3), LandConfig(floor_m=0.0))
    assert flat.end.tolist() == pytest.approx([1.0, 2.0, 0.0]) and (flat.pos[:, 2] <= 0).all()


def test_landing_refuses_non_finite_state_and_bad_config():
    with pytest.raises(St3mError, match="finite"):
        landing_trajectory(np.array([0.0, 0.0, math.nan]), np.zeros(3))
    with pytest.raises(St3mError, match="final_m_s"):
        LandConfig(final_m_s=2.5)
    with pytest.raises(St3mError, match="decel_m_s2"):
        LandConfig(decel_m_s2=0.0)
    with pytest.raises(St3mError, match="sink_m_s"):
        LandConfig(sink_m_s=3.0)
    with pytest.raises(St3mError, match="floor_m"):
        LandConfig(floor_m=-1.0)


def test_with_takeoff_climbs_from_the_ground_below_an_air_start():
    steps = load_trajectory("steps")
    tr = with_takeoff(steps)
    assert tr.start_on_ground and tr.start.tolist() == [0.0, 0.0, 0.0]
    assert tr.end.tolist() == steps.end.tolist()
    shift = tr.duration - steps.duration
    assert tr.at(shift + 5.0).tolist() == pytest.approx(steps.at(5.0).tolist())
    assert -tr.at(np.arange(0, shift, 0.01))[:, 2].min() == pytest.approx(10.0)
    transition = load_trajectory("transition")
    assert with_takeoff(transition) is transition


def test_touchdowns_measure_each_contact():
    td = Touchdowns(GEAR)
    # resting at start: no contact until it has been in the air
    assert td.update(0.0, np.array([0, 0, -GEAR]), np.zeros(3)) is None
    td.update(1.0, np.array([0, 0, -5.0]), np.array([0, 0, 1.0]))
    td.update(1.9, np.array([0, 0, -GEAR - 0.1]), np.array([0, 0, 1.2]))
    assert td.update(2.0, np.array([0, 0, -GEAR - 0.02]), np.array([0, 0, 0.3])) == pytest.approx(1.2)
    td.update(3.0, np.array([0, 0, -2.0]), np.array([0, 0, -1.0]))
    assert td.update(3.5, np.array([0, 0, -GEAR]), np.array([0, 0, 3.0])) == pytest.approx(3.0)
    assert td.speeds == pytest.approx([1.2, 3.0]) and td.worst == pytest.approx(3.0)


def test_resting_means_on_the_gear_and_slow():
    assert resting(np.array([0, 0, -GEAR]), np.zeros(3), GEAR)
    assert not resting(np.array([0, 0, -GEAR - 0.3]), np.zeros(3), GEAR)
    assert not resting(np.array([0, 0, -GEAR]), np.array([0.6, 0, 0]), GEAR)


def test_truth_touchdown_reads_the_first_contact_after_the_interrupt():
    from st3m.link.land_bench import truth_touchdown

    def tel(t, z, vz, q=(1.0, 0.0, 0.0, 0.0)):
        return {"k": "tel", "t_us": t, "pos": [0, 0, z], "vel": [0, 0, vz], "quat": list(q)}

    truth = [
        tel(0, -GEAR, 0.0),
        tel(10, -5.0, 0.0),
        tel(20, -GEAR - 0.2, 2.5),
        tel(30, -GEAR, 0.5),
        tel(40, -6.0, 0.0),
        tel(50, -GEAR - 0.1, 0.9),
        tel(60, -GEAR - 0.03, 0.6),
        tel(70, -GEAR, 0.0),
        {"k": "event", "t_us": 5, "what": "state", "state": "ARMED", "previous": "DISARMED"},
        {"k": "event", "t_us": 70, "what": "state", "state": "DISARMED", "previous": "ARMED"},
    ]
    td = truth_touchdown(truth, GEAR, after_us=35)
    assert td["vz"] == pytest.approx(0.9) and td["t_us"] == 60  # the contact after 35, not the one at 30
    assert td["upright"] and td["final_state"] == "DISARMED" and not td["failsafe"]
    assert truth_touchdown(truth, GEAR)["vz"] == pytest.approx(2.5)
    flipped = truth[:-2] + [tel(80, -GEAR, 0.0, (0.0, 1.0, 0.0, 0.0))]
    assert not truth_touchdown(flipped, GEAR, after_us=35)["upright"]
