"""The ground station's navigation filter (st3m_nav through the host library) on TELEMETRY and samples."""

from __future__ import annotations

import math

import numpy as np
import pytest

from st3m.errors import St3mError
from st3m.link.navstate import GroundNav
from st3m.link.position import PositionSample
from st3m.protocol import Telemetry

G = 9.80665


def _tel(t_us: int, accel=(0.0, 0.0, -G), gyro=(0.0, 0.0, 0.0)) -> Telemetry:
    return Telemetry(t_us, accel, gyro, (1.0, 0.0, 0.0, 0.0), 0, 0, 0)


def _cruise(nav: GroundNav, seconds: float, v_n: float, *, clock: bool, age_ms: float, use_age: bool = True):
    """North at v_n m/s from the start (within the filter's initial velocity sigma), level.

    10 Hz samples, each measured age_ms before it reaches the ground station.
    """
    err = []
    last = None
    for k in range(int(seconds * 100)):
        t_us = 1_000_000 + k * 10_000
        tel = _tel(t_us)
        t = k * 0.01
        if k % 10 == 0 and k * 10 >= age_ms:  # a sample measured age_ms ago arrives now
            tm = t - age_ms * 1e-3
            last = PositionSample(
                k,
                int(round(1_000_000 + tm * 1e6)) if clock else None,
                clock,
                np.array([v_n * tm, 0.0, -1.0]),
                np.array([v_n, 0.0, 0.0]),
                float(k),
                0.02,
                0.02,
                0.05,
                age_ms * 1e-3 if use_age else 0.0,
            )
        nav.update(tel, last, 0.0)
        est = nav.estimate(tel)
        if est is not None and t > seconds - 2.0:
            err.append(float(np.linalg.norm(est.state.pos[0] - [v_n * t, 0.0, -1.0])))
    return np.array(err), nav


@pytest.mark.parametrize("clock", [True, False])
def test_old_samples_are_fused_at_their_measurement_time(clock):
    err, nav = _cruise(GroundNav(), 8.0, 1.5, clock=clock, age_ms=100.0)
    assert len(err) > 150
    assert err.max() < 0.03, err.max()  # 0.15 m of lag if the age were ignored
    acc = nav.accuracy(_tel(1_000_000 + 800 * 10_000))
    assert acc.fused > 50 and acc.rejected == 0 and acc.pos_h_m < 0.05 and acc.source_h_m == 0.02


def test_ignoring_the_age_lags_by_speed_times_age():
    err, _ = _cruise(GroundNav(), 8.0, 1.5, clock=False, age_ms=100.0, use_age=False)
    assert err.mean() > 0.1  # the mutation the test above guards against


def test_estimate_is_none_before_a_fix_and_after_the_coast_time():
    nav = GroundNav(coast_s=0.5, calib_s=0.0)
    tel = _tel(1_000_000)
    nav.update(tel, None, math.inf)
    assert nav.estimate(tel) is None and nav.accuracy(tel).since_fix_s == math.inf
    s = PositionSample(1, 1_000_000, True, np.array([0.0, 0.0, -1.0]), np.zeros(3), 0.0)
    for k in range(1, 100):
        nav.update(_tel(1_000_000 + k * 10_000), s, 0.0)  # the same sample: fused once
    assert nav.fed == 1
    assert nav.estimate(_tel(1_000_000 + 40 * 10_000)) is not None
    assert nav.estimate(_tel(1_000_000 + 60 * 10_000)) is None  # 0.6 s after the fix, coast 0.5 s


def test_attitude_comes_from_the_filter_with_the_gyro_bias_removed():
    nav = GroundNav()
    bias = 0.02
    s = None
    for k in range(3000):  # 30 s at rest, a roll gyro bias of 0.02 rad/s (observable through the tilt)
        t_us = 1_000_000 + k * 10_000
        if k % 10 == 0:
            s = PositionSample(
                k, t_us, True, np.array([0.0, 0.0, -1.0]), np.zeros(3), float(k), 0.02, 0.02, 0.05
            )
        tel = _tel(t_us, gyro=(bias, 0.0, 0.0))
        nav.update(tel, s, 0.0)
    est = nav.estimate(tel)
    assert abs(est.state.omega[0, 0]) < 0.2 * bias  # the filter learnt the bias
    assert abs(est.rotmat[2, 2] - 1.0) < 1e-3  # and stays level (integrating it: 34 deg in 30 s)


def test_bad_coast_time_refused():
    with pytest.raises(St3mError, match="coast time"):
        GroundNav(coast_s=0.0)


# ---------------------------------------------------------------------------- pre-arm honesty

from st3m.link.navstate import NavAccuracy  # noqa: E402
from st3m.link.prearm_nav import NavLimits, accuracy_text, nav_reasons  # noqa: E402

GOOD = NavAccuracy(0.07, 0.1, 0.04, 1.7, 0.5, 0.8, 0.1, 50, 0, 0.1)


def test_a_converged_filter_on_a_gps_may_arm():
    assert nav_reasons(GOOD) == []
    assert accuracy_text(GOOD) == "nav 0.07/0.10 m src 0.50/0.80 m"
    assert accuracy_text(None) == "nav -"


@pytest.mark.parametrize(
    "change, key, says",
    [
        ({"fused": 5}, "nav_converging", "5/20 position samples fused"),
        ({"since_fix_s": 2.0}, "nav_converging", "no position fused for 2.0 s"),
        ({"since_fix_s": math.inf}, "nav_converging", "no position fused for inf s"),
        ({"tilt_deg": 5.0}, "nav_converging", "tilt sigma 5.0 deg > 3 deg"),
        ({"pos_h_m": 0.9}, "nav_converging", "position sigma 0.90 m > 0.5 m"),
        ({"vel_m_s": math.nan}, "nav_converging", "velocity sigma nan"),
        ({"source_h_m": 2.5}, "source_accuracy", "horizontal sigma of 2.50 m (limit 1 m"),
        ({"source_v_m": 3.0}, "source_accuracy", "vertical sigma of 3.00 m (limit 1.6 m"),
        ({"source_vel_m_s": 1.0}, "source_accuracy", "velocity sigma of 1.00 m/s"),
    ],
)
def test_each_failed_navigation_check_is_one_line_with_its_figure(change, key, says):
    import dataclasses

    r = nav_reasons(dataclasses.replace(GOOD, **change), NavLimits(), "udp://x")
    assert [x.key for x in r] == [key], r
    assert says in r[0].reason and "\n" not in r[0].reason


def test_no_filter_output_and_bad_limits():
    assert [r.key for r in nav_reasons(None)] == ["nav_converging"]
    with pytest.raises(St3mError, match="max_source_h_m"):
        NavLimits(max_source_h_m=-1.0)
    with pytest.raises(St3mError, match="min_fused"):
        NavLimits(min_fused=0)


def _supervise(sigma_h: float, frames: int):
    """The supervisor with the filter (aided), a vehicle at rest on its gear, 10 Hz samples of sigma_h."""
    from st3m.control.factory import make_controller
    from st3m.link.phases import Phase, SupervisorConfig
    from st3m.link.supervisor import Supervisor
    from st3m.planning.balancepath import BalanceConfig
    from st3m.planning.trajectories import load_trajectory
    from st3m.sim.params import load_vehicle

    veh = load_vehicle()
    gear = veh.geometry.gear_height_m
    traj = load_trajectory("transition")
    sup = Supervisor(
        SupervisorConfig(yes=True), veh, make_controller("pid", veh), traj, BalanceConfig(lead_s=0.0)
    )
    s = None
    events = []
    for k in range(frames):
        t_us = 1_000_000 + k * 10_000
        if k % 10 == 0:
            s = PositionSample(
                k, t_us, True, np.array([0.0, 0.0, -gear]), np.zeros(3), 0.0, sigma_h, 0.8, 0.1
            )
        out = sup.on_telemetry(
            k, Telemetry(t_us, (0.0, 0.0, -G), (0.0, 0.0, 0.0), (1.0, 0, 0, 0), 0, 0, 0), s, 0.0
        )
        events += [e.msg for e in out.events]
        if sup.phase is not Phase.WAIT:
            return sup, k, events
    return sup, None, events


def test_the_supervisor_waits_for_convergence_and_refuses_a_poor_source():
    sup, k, events = _supervise(0.5, 1000)
    assert k is not None and 200 <= k <= 800, (k, events)  # 20 samples at 10 Hz, then 20 healthy frames
    assert any("the navigation filter has not started" in e for e in events)
    assert "nav " in sup.status_text() and "src 0.50/0.80 m" in sup.status_text()
    sup, k, events = _supervise(2.0, 1000)
    assert k is None and any("horizontal sigma of 2.00 m" in e for e in events), events


def _hover_yaw_error(nav: GroundNav, bias_z: float, seconds: float) -> float:
    """Rest for `seconds` with a yaw-rate bias; the yaw error (deg) of the estimate at the end."""
    s = None
    for k in range(int(seconds * 100)):
        t_us = 1_000_000 + k * 10_000
        if k % 10 == 0:
            s = PositionSample(
                k, t_us, True, np.array([0.0, 0.0, -1.0]), np.zeros(3), float(k), 0.5, 0.8, 0.1
            )
        tel = _tel(t_us, gyro=(0.0, 0.0, bias_z))
        nav.update(tel, s, 0.0)
    R = nav.estimate(tel).rotmat
    return math.degrees(abs(math.atan2(R[1, 0], R[0, 0])))


def test_rest_calibration_removes_the_unobservable_yaw_rate_bias():
    cal = GroundNav()
    assert _hover_yaw_error(cal, 0.01, 12.0) < 0.1
    assert cal.calibrated and cal.gyro_offset[2] == pytest.approx(0.01)
    # the filter starts with the calibration's gyro-bias sigma (noise-free samples: its floor)
    assert cal.gyro_bias_sigma == pytest.approx(0.002)
    assert cal.nav.covariance()[14, 14] <= 0.002**2 + 1e-12
    raw = GroundNav(calib_s=0.0, calib_max_s=0.0)  # the mutation: no calibration
    assert _hover_yaw_error(raw, 0.01, 12.0) > 5.0  # 0.01 rad/s for 12 s: 6.9 deg


def test_a_vehicle_never_still_starts_uncalibrated_after_the_limit():
    nav = GroundNav(calib_s=0.5, calib_max_s=1.0)
    for k in range(150):
        nav.update(_tel(1_000_000 + k * 10_000, gyro=(0.3, 0.0, 0.0)), None, math.inf)
    assert nav.nav is not None and not nav.calibrated and not nav.gyro_offset.any()
    assert [r.key for r in nav_reasons(GroundNav().accuracy(_tel(0)))] == ["nav_converging"]


def test_lost_telemetry_frames_are_predicted_through():
    """1 m/s north, every other run of 9 frames lost: the estimate keeps up with the vehicle clock."""
    nav = GroundNav(calib_s=0.0)
    errs = []
    s = None
    for k in range(1000):
        t_us = 1_000_000 + k * 10_000
        t = k * 0.01
        if k % 10 == 0:
            s = PositionSample(k, t_us, True, np.array([1.0 * t, 0.0, -1.0]), np.array([1.0, 0, 0]), float(k),
                               0.02, 0.02, 0.05)  # fmt: skip
        if k > 300 and (k // 10) % 2 == 1 and k % 10 != 0:  # 90 ms gaps
            continue
        nav.update(_tel(t_us), s, 0.0)
        est = nav.estimate(_tel(t_us))
        if est is not None and k > 500:
            errs.append(abs(est.state.pos[0, 0] - t))
    assert max(errs) < 0.03, max(errs)  # skipping the gaps would lag by 1 m/s x 90 ms per gap


def test_a_filter_that_gates_out_every_sample_goes_stale():
    """The source jumps 30 m and stays there: every sample is rejected, the estimate ends after coast_s."""
    nav = GroundNav(coast_s=1.0, calib_s=0.0)
    s = None
    valid = []
    for k in range(600):
        t_us = 1_000_000 + k * 10_000
        if k % 10 == 0:
            north = 0.0 if k < 300 else 30.0
            s = PositionSample(
                k, t_us, True, np.array([north, 0.0, -1.0]), np.zeros(3), float(k), 0.05, 0.05, 0.1
            )
        nav.update(_tel(t_us), s, 0.0)
        valid.append(nav.estimate(_tel(t_us)) is not None)
    acc = nav.accuracy(_tel(1_000_000 + 599 * 10_000))
    assert acc.rejected > 20 and all(valid[50:300])
    # the last accepted sample was measured at 2.9 s: valid until 3.9 s, stale after
    assert valid[385] and not any(valid[395:])
    assert acc.since_fix_s == pytest.approx(6.0 - 0.01 - 2.9, abs=0.02)


def _resting(nav: GroundNav, seconds: float, alt_flags: int | None, corr_time_s: float | None = None):
    """On the ground (truth z = 0), DISARMED; the GPS height 0.8 m off, the baro offset 5 m."""
    from st3m.protocol import AltSensors

    est = None
    for k in range(int(seconds * 100)):
        t_us = 1_000_000 + k * 10_000
        tel = _tel(t_us)
        ts = 1_000_000 + (k // 10) * 100_000  # 10 Hz
        s = PositionSample(
            k // 10, ts, True, np.array([0.0, 0.0, 0.8]), np.zeros(3), k // 10, 0.5, 0.8, 0.1, 0.0,
            corr_time_s,
        )  # fmt: skip
        nav.update(tel, s, 0.0)
        if alt_flags is not None and k % 10 == 5:
            nav.update_alt(AltSensors(t_us, t_us, 5.0, 0.05, alt_flags))
        est = nav.estimate(tel)
    return est


def test_a_baro_ties_the_height_to_the_ground_the_vehicle_rests_on():
    gps_only = _resting(GroundNav(), 20.0, None)
    assert gps_only.state.pos[0, 2] == pytest.approx(0.8, abs=0.3)  # on the GPS's height
    nav = GroundNav()
    with_baro = _resting(nav, 20.0, 0x03)  # baro present and valid, no range finder
    assert abs(with_baro.state.pos[0, 2]) < 0.05
    d = nav.nav.diag()
    assert d["baro_valid"] == 1 and d["fused_baro"] > 150 and d["fused_hgt"] > 150 and d["fused_rng"] == 0
    assert d["full"] == 0 and d["late"] == 0
    assert nav.nav.state()[16] == pytest.approx(5.0, abs=0.05)  # the baro's offset
    assert nav.alt_fed == [nav.alt_fed[0], 0]
    hs = nav.height_sensors()  # the readings of the 2 s gyro calibration are not fed (no filter yet)
    assert hs["baro"] == "ok" and hs["range"] == "none" and hs["baro_fed"] == 180 and hs["range_fed"] == 0
    assert GroundNav().height_sensors()["baro"] == "none"  # no ALT_SENSORS: absent
    rng = GroundNav(rest_height_m=None)  # no resting height: the range finder alone pins it
    with_range = _resting(rng, 20.0, 0x0C)
    assert abs(with_range.state.pos[0, 2]) < 0.05 and rng.nav.diag()["fused_rng"] > 100


def test_a_reported_correlation_time_puts_the_gps_error_in_its_bias_state():
    nav = GroundNav()
    est = _resting(nav, 20.0, 0x03, corr_time_s=5.0)
    assert abs(est.state.pos[0, 2]) < 0.05  # the height is the resting one
    bp = nav.nav.state()[17:20]
    assert bp[2] == pytest.approx(0.8, abs=0.1)  # ... and the GPS's 0.8 m is its bias, not the height
    assert nav.nav.covariance()[2, 18] < 0.0
    white = GroundNav()
    _resting(white, 20.0, 0x03)  # no correlation time reported: fused as white, no bias state
    assert np.all(white.nav.state()[17:20] == 0.0)


def test_bad_height_sensor_sigmas_refused():
    with pytest.raises(St3mError, match="baro sigma"):
        GroundNav(baro_sigma_m=0.0)


def test_samples_ahead_of_the_delayed_telemetry_wait_for_its_clock():
    """North at 2 m/s^2 to 12 m/s, then cruise; TELEMETRY crosses a radio 80 ms late, the position
    source does not: each 100 Hz sample is measured 80 ms after the newest frame. Fused as measured
    now they would be up to 0.96 m ahead of the filter and gated out; waiting for the frame of
    their time they fuse."""

    def north(t: float) -> tuple[float, float, float]:  # position, velocity, acceleration
        return (t * t, 2.0 * t, 2.0) if t < 6.0 else (36.0 + 12.0 * (t - 6.0), 12.0, 0.0)

    nav = GroundNav(calib_s=0.0)
    errs = []
    for k in range(1000):
        t_us = 1_000_000 + k * 10_000
        t = k * 0.01
        p, v, _ = north(t + 0.08)  # the newest sample, measured 80 ms after this frame
        s = PositionSample(k, t_us + 80_000, True, np.array([p, 0.0, -1.0]), np.array([v, 0, 0]),
                           float(k), 0.02, 0.02, 0.05)  # fmt: skip
        tel = _tel(t_us, accel=(north(t)[2], 0.0, -G))
        nav.update(tel, s, 0.0)
        est = nav.estimate(tel)
        if est is not None and t > 7.0:
            errs.append(abs(est.state.pos[0, 0] - north(t)[0]))
    acc = nav.accuracy(_tel(1_000_000 + 999 * 10_000))
    assert len(errs) > 250 and max(errs) < 0.05, max(errs)
    assert acc.rejected == 0 and acc.fused > 100
