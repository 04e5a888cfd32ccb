"""The ground station's on-board mode (st3m.link.onboard), stepped without a port.

Made-up TELEMETRY frames 10 ms apart and position samples on the vehicle clock,
the ST3M controller around a stand-in policy (the hover trim): every COMMAND
the supervisor would send becomes a NAV_UPLINK with the sample and the
controller's reference; ARM frames, the phases and the landing stay the
supervisor's.
"""

from __future__ import annotations

import numpy as np
import pytest

from st3m.control.factory import make_controller
from st3m.control.st3m_controller import ST3MController
from st3m.control.track import TrackController
from st3m.errors import St3mError
from st3m.link.onboard import OnboardConfig, OnboardSupervisor, check_mode, default_mode
from st3m.link.position import PositionSample
from st3m.link.supervisor import Operator, Phase, SupervisorConfig
from st3m.planning.balancepath import BalanceConfig
from st3m.planning.trajectories import Trajectory
from st3m.protocol import Decoder, encode
from st3m.protocol.messages import (
    TELEMETRY_FLAG_CMD_REJECTED,
    Arm,
    Command,
    NavUplink,
    Telemetry,
    VehicleState,
)
from st3m.sim.trim import hover_trim

G = 9.80665
D, A = VehicleState.DISARMED, VehicleState.ARMED


def _st3m(vehicle) -> ST3MController:
    trim = np.asarray(hover_trim(vehicle).command, dtype=np.float64)
    return ST3MController(vehicle, lambda obs: np.tile(trim, (np.asarray(obs).shape[0], 1)))


def _track(vehicle) -> TrackController:
    trim = np.asarray(hover_trim(vehicle).command, dtype=np.float64)
    return TrackController(vehicle, lambda obs: np.tile(trim, (np.asarray(obs).shape[0], 1)))


def _traj() -> Trajectory:
    pts = [(0, 0, 0), (0, 0, -3), (6, 0, -3), (6, 0, -3)]
    return Trajectory("hop", np.arange(len(pts)) * 3.0, np.array(pts, float), start_on_ground=True)


class Rig:
    def __init__(self, vehicle, **kw) -> None:
        self.ctrl = kw.pop("controller", None) or _st3m(vehicle)
        self.sup = OnboardSupervisor(
            SupervisorConfig(yes=True, attitude="onboard"),
            vehicle,
            self.ctrl,
            _traj(),
            BalanceConfig(lead_s=0.0),
            **kw,
        )
        self.gear = vehicle.geometry.gear_height_m
        self.t_us = 2_000_000
        self.seq = 0
        self.pos = np.array([0.0, 0.0, -self.gear])
        self.vel = np.zeros(3)
        self.state = D
        self.done = None
        self.error = None
        self.sigmas: tuple = (None, None, None)  # the source's reported (h, v, vel) accuracy

    def tel(self, state=None, sample=True, flags=0, pos=None, vel=None):
        self.t_us += 10_000
        self.seq += 1
        if state is not None:
            self.state = state
        if pos is not None:
            self.pos = np.asarray(pos, float)
        if vel is not None:
            self.vel = np.asarray(vel, float)
        # in the air the land detector's probe (thrust cut) reads half a g; on the gear, g
        f = 0.5 if self.sup.probing and -self.pos[2] > self.gear + 0.01 else 1.0
        last = (self.sup.seq - 1) & 0xFFFF  # the newest frame sent is acknowledged (no latency)
        tel = Telemetry(
            self.t_us, (0.0, 0.0, -f * G), (0.0, 0.0, 0.0), (1.0, 0, 0, 0), last, int(self.state), flags
        )
        # the sample was measured 30 ms before this frame (vehicle clock)
        s = PositionSample(self.seq, self.t_us - 30_000, True, self.pos.copy(), self.vel.copy(), 0.0,
                           *self.sigmas)  # fmt: skip
        out = self.sup.on_telemetry(self.seq, tel, s if sample else None, 0.01)
        self.done = self.done or out.done
        self.error = self.error or out.error
        return out

    def arm(self):
        for _ in range(20):
            self.tel(D)
        assert self.sup.phase is Phase.ARM
        self.tel(A)
        assert self.sup.phase is Phase.FLY


def test_mode_choice_and_refusals(vehicle):
    st3m = _st3m(vehicle)
    pid = make_controller("pid", vehicle)
    track = _track(vehicle)
    assert default_mode(st3m) == "onboard" and default_mode(pid) == "ground"
    # auto flies on board only what a default vehicle carries (onboard_controller st3m)
    assert default_mode(track) == "ground" and check_mode("onboard", track) == "onboard"
    assert check_mode("ground", pid) == "ground" and check_mode("onboard", st3m) == "onboard"
    assert check_mode("onboard", pid) == "onboard"  # the PID's C port (st3m_pid) flies on board

    class Other:  # a controller the firmware has no on-board version of
        name = "other"

    with pytest.raises(St3mError, match="no on-board version.*--mode ground"):
        check_mode("onboard", Other())
    with pytest.raises(St3mError, match="--mode must be one of onboard, ground"):
        check_mode("air", st3m)
    with pytest.raises(St3mError, match="pos_sigma_m"):
        OnboardConfig(pos_sigma_m=0.0)


def test_the_uplink_carries_the_sources_reported_accuracy(vehicle):
    from st3m.link.onboard import uplink_sigmas

    r = Rig(vehicle)
    r.sigmas = (0.5, 0.8, 0.1)  # a GPS: the larger of horizontal and vertical for every axis
    m = r.tel(D).frames[0].msg
    assert isinstance(m, NavUplink)
    assert (m.pos_sigma, m.vel_sigma) == pytest.approx((0.8, 0.1))
    r.sigmas = (0.3, 0.1, None)  # velocity not reported: the configured fallback
    m = r.tel(D).frames[0].msg
    assert (m.pos_sigma, m.vel_sigma) == pytest.approx((0.3, 0.05))
    cfg = OnboardConfig(pos_sigma_m=0.2, vel_sigma_m_s=0.3)
    bare = PositionSample(1, 0, True, np.zeros(3), np.zeros(3), 0.0)
    assert uplink_sigmas(bare, cfg) == (0.2, 0.3)  # nothing reported: the fallback
    only_v = PositionSample(1, 0, True, np.zeros(3), np.zeros(3), 0.0, None, 1.5, None)
    assert uplink_sigmas(only_v, cfg) == (1.5, 0.3)
    lost = PositionSample(1, 0, True, np.zeros(3), np.zeros(3), 0.0, 150.0, 400.0, 1e-46)
    assert uplink_sigmas(lost, cfg) == (100.0, 1e-4)  # clamped to what the vehicle takes, (0, 100]


def test_the_delay_predictor_is_refused_on_board(vehicle, tmp_path):
    from st3m.link.loop import GroundStation, LinkConfig

    cfg = LinkConfig(port=str(tmp_path / "no-port"), mode="onboard", predict=True)
    with pytest.raises(St3mError, match="drop --predict or fly --mode ground"):
        GroundStation(cfg, vehicle, _st3m(vehicle), _traj())


def test_uplinks_replace_commands_before_and_during_the_flight(vehicle):
    r = Rig(vehicle)
    out = r.tel(D)
    (f,) = out.frames
    m = f.msg
    assert isinstance(m, NavUplink)  # the idle COMMAND of WAIT
    assert m.t_meas_us == r.t_us - 30_000 and m.t_ref_us == r.t_us
    assert m.pos == tuple(r.pos) and m.vel == (0.0, 0.0, 0.0)
    assert m.ref_pos == tuple(r.pos) and m.ref_vel == (0.0, 0.0, 0.0)  # on the ground: hold where it is
    assert (m.pos_sigma, m.vel_sigma) == (0.02, 0.05)
    # it goes on the wire and back unchanged (f32 values)
    (d,) = Decoder().feed(encode(m, f.seq))
    assert isinstance(d.message, NavUplink) and d.message.t_meas_us == m.t_meas_us
    r.arm()
    assert r.sup.counters["commands_sent"] == 0 and r.sup.counters["uplinks_sent"] >= 21
    # fly: the vehicle on its target each frame; the uplink's reference is the controller's
    refs, psis, tgts = [], [], []
    for _ in range(500):
        tgt = r.sup.last_target.copy()
        out = r.tel(pos=tgt, vel=np.zeros(3))
        ups = [f.msg for f in out.frames if isinstance(f.msg, NavUplink)]
        assert len(ups) == 1 and not [f for f in out.frames if isinstance(f.msg, Command)]
        up = ups[0]
        raw = r.ctrl.prev_target[0]
        np.testing.assert_allclose(up.ref_pos, raw + r.ctrl.integrator.bias[0], atol=1e-9)
        assert up.ref_yaw == pytest.approx(float(r.ctrl.heading_ref.psi[0]))
        refs.append(up)
        tgts.append(raw.copy())
        psis.append(up.ref_yaw)
    # the preview's velocity is the raw target's motion over the vehicle clock (10 ms a frame)
    tg = np.array(tgts)
    v = np.array([u.ref_vel for u in refs])
    np.testing.assert_allclose(v[1:], (tg[1:] - tg[:-1]) / 0.01, atol=1e-6)
    assert np.abs(v[:, 0]).max() > 0.5  # the hop moves north: it was previewed
    assert max(abs(p) for p in psis) < 0.1  # north: the heading frame stays near 0


def test_no_fresh_sample_sends_the_command(vehicle):
    r = Rig(vehicle)
    out = r.tel(D, sample=False)
    assert [type(f.msg) for f in out.frames] == [Command]
    assert r.sup.counters["uplink_fallback_commands"] == 1


def test_in_flight_no_command_ever_leaves(vehicle):
    """A COMMAND would switch the vehicle to ground mode: in flight a corrupted frame, and a frame
    the ground has no estimate for, are answered with the last uplink again."""
    from st3m.protocol.codec import ErrorKind

    r = Rig(vehicle)
    r.arm()
    for _ in range(50):
        r.tel(pos=r.sup.last_target.copy(), vel=np.zeros(3))
    last = r.sup._last_uplink
    out = r.sup.on_bad_frame(ErrorKind.CRC)
    (f,) = out.frames
    assert f.msg == last and f.why == "resend" and r.sup.counters["rx_crc_errors"] == 1
    n_cmd = r.sup.counters["commands_sent"]
    for _ in range(5):  # no sample, so no estimate on the ground: the last uplink again
        out = r.tel(sample=False)
        (f,) = out.frames
        assert f.msg == last and f.why == "repeat"
    assert r.sup.counters["uplinks_repeated"] == 5
    assert r.sup.counters["commands_sent"] == n_cmd == 0
    for _ in range(3):  # at most max_resends in a row
        r.sup.on_bad_frame(ErrorKind.COBS)
    assert r.sup.on_bad_frame(ErrorKind.CRC).frames == []


def test_while_probing_the_probe_command_goes_again_never_an_uplink(vehicle):
    """An uplink would put the vehicle back on its own thrust in mid-probe, and its hover would
    look like the gear to the land detector: while probing, corrupted frames and frames without an
    estimate are answered with the probe's COMMAND."""
    from st3m.protocol.codec import ErrorKind
    from st3m.protocol.messages import Command

    r = Rig(vehicle)
    r.arm()
    for _ in range(20):
        r.tel(pos=r.sup.last_target.copy(), vel=np.zeros(3))
    probe = Command(r.sup.touch.probe(), (0.0, 0.0))
    r.sup.probing, r.sup.last_cmd = True, probe
    (f,) = r.sup.on_bad_frame(ErrorKind.CRC).frames
    assert f.msg == probe and f.why == "resend"
    (f,) = r.tel(sample=False).frames
    assert f.msg == probe and f.why == "repeat"


def test_arm_and_disarm_frames_are_unchanged_and_landing_is_uplinked(vehicle):
    r = Rig(vehicle)
    for _ in range(21):
        out = r.tel(D)
    assert any(isinstance(f.msg, Arm) and f.msg.arm == 1 for f in out.frames)
    r.tel(A)
    for _ in range(400):
        r.tel(pos=r.sup.last_target.copy(), vel=np.zeros(3))
    r.sup.on_operator(Operator.INTERRUPT)
    assert r.sup.phase is Phase.LAND
    downs = []
    probes = 0
    for _ in range(2500):
        pos = r.sup.last_target.copy()
        pos[2] = min(pos[2], -r.gear)  # the ground holds it (a still IMU: no impact, the gentle case)
        out = r.tel(pos=pos, vel=np.zeros(3))
        ups = [f.msg for f in out.frames if isinstance(f.msg, NavUplink)]
        cmds = [f.msg for f in out.frames if isinstance(f.msg, Command)]
        if r.sup.phase is not Phase.LAND:
            break
        if r.sup.probing:  # the land detector's throttle probe goes as a COMMAND
            assert not ups and len(cmds) == 1 and cmds[0].throttle == pytest.approx(r.sup.touch.probe())
            probes += 1
            continue
        assert len(ups) == 1 and not cmds
        downs.append(ups[0].ref_pos[2])
    assert downs[-1] > downs[0] + 2.0  # the landing reference goes down (NED)
    assert probes >= 29 and r.sup.phase in (Phase.DISARM, Phase.DONE)
    out = r.tel()
    assert any(isinstance(f.msg, Arm) and f.msg.arm == 0 for f in out.frames) or r.sup.phase is Phase.DONE


def test_a_vehicle_refusing_uplinks_is_reported_before_arming(vehicle):
    r = Rig(vehicle)
    for _ in range(40):
        r.tel(D, flags=TELEMETRY_FLAG_CMD_REJECTED)
        if r.done:
            break
    assert r.done == "error" and "refuses NAV_UPLINK" in r.error and "--mode ground" in r.error
    assert r.sup.phase is Phase.DONE


def test_track_uplinks_its_target_and_its_motion(vehicle):
    """The track controller on board: the reference is this tick's target (no integrator, no heading
    frame: the vehicle's builder keeps both), its velocity and acceleration the target's motion."""
    r = Rig(vehicle, controller=_track(vehicle))
    r.tel(D)
    r.arm()
    assert r.sup.counters["commands_sent"] == 0
    ups, tgts = [], []
    for _ in range(500):
        out = r.tel(pos=r.sup.last_target.copy(), vel=np.zeros(3))
        (up,) = [f.msg for f in out.frames if isinstance(f.msg, NavUplink)]
        assert not [f for f in out.frames if isinstance(f.msg, Command)]
        tgt = r.ctrl.mem.ref[0]
        np.testing.assert_allclose(up.ref_pos, tgt, atol=1e-5)  # f32 on the wire
        np.testing.assert_allclose(up.ref_acc, r.ctrl.mem.a[0], atol=1e-5)  # its memory's a_ref
        assert up.ref_yaw == 0.0
        ups.append(up)
        tgts.append(tgt.copy())
    tg = np.array(tgts)
    v = np.array([u.ref_vel for u in ups])
    a = np.array([u.ref_acc for u in ups])
    np.testing.assert_allclose(v[1:], (tg[1:] - tg[:-1]) / 0.01, atol=1e-6)
    assert np.abs(v[:, 0]).max() > 0.5  # the hop moves north: it was previewed
    # smooth: never the raw difference of differences' corner spikes
    raw = np.abs(np.diff(v[1:, 0])) / 0.01
    assert raw.max() > 3 * np.abs(a[:, 0]).max() > 0


def test_harness_sets_the_vehicles_onboard_controller(vehicle):
    """fly_sim starts the sim-device with the on-board controller of the flight (the vehicle decides)."""
    from st3m.link.loop import LinkConfig
    from st3m.link.session import onboard_device_args

    on = LinkConfig(port="", mode="onboard")
    assert onboard_device_args(_track(vehicle), on, None) == ["--onboard-controller", "track"]
    assert onboard_device_args(_st3m(vehicle), on, []) == ["--onboard-controller", "st3m"]
    assert onboard_device_args(_track(vehicle), LinkConfig(port=""), None) == []  # ground mode
    assert onboard_device_args(_track(vehicle), on, ["--onboard-controller", "st3m"]) == []  # chosen
