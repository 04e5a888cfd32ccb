"""Heading follow: psi follows the targets' motion at a bounded rate, holds when they are slow, and the
policy sees a yawed scene exactly as the north-facing one it was trained on."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from st3m.cli.main import main
from st3m.control.factory import DEFAULT_POLICY
from st3m.control.heading import DEFAULT_HEADING, HEADING_FOLLOW, HeadingFollow, HeadingReference, yaw_frame
from st3m.control.st3m_controller import ST3MController
from st3m.errors import St3mError
from st3m.sim.frames import quat_from_euler, rotmat
from st3m.sim.plant import FlightState

DT = 0.01


def _run(ref: HeadingReference, velocity, seconds):
    """Targets moving at ``velocity`` (m/s, NED) for ``seconds``: psi at the end."""
    v = np.array([velocity], dtype=float)
    for _ in range(int(round(seconds / DT))):
        ref(v)
    return ref.psi[0]


def test_turns_towards_the_motion_at_the_rate_limit_then_holds():
    ref = HeadingReference(HeadingFollow(speed_on_m_s=3.0, yaw_rate_rad_s=1.0), DT)
    ref.reset(1)
    psi = _run(ref, (0.0, 5.0, 0.0), 1.0)  # east at 5 m/s for 1 s: turns 1 rad of the 90 deg
    assert psi == pytest.approx(1.0, abs=0.02)
    psi = _run(ref, (0.0, 5.0, 0.0), 2.0)
    assert psi == pytest.approx(math.pi / 2, abs=1e-9)  # reached east, stays there
    psi = _run(ref, (2.0, -2.0, 0.0), 3.0)  # 2.8 m/s: below speed_on, hold
    assert psi == pytest.approx(math.pi / 2, abs=1e-9)
    psi = _run(ref, (0.0, 0.0, -8.0), 3.0)  # a vertical climb: hold
    assert psi == pytest.approx(math.pi / 2, abs=1e-9)


def test_turns_the_short_way_round():
    ref = HeadingReference(HeadingFollow(yaw_rate_rad_s=1.0), DT)
    ref.reset(1)
    ref.psi[:] = math.radians(170.0)
    _run(ref, (-5.0, -0.9, 0.0), 0.5)  # motion at about -170 deg: 20 deg away across +-180
    assert abs(np.angle(np.exp(1j * (ref.psi[0] - math.atan2(-0.9, -5.0))))) < 1e-9
    assert abs(ref.psi[0]) > math.radians(160.0)  # never swung through north


def test_yawed_scene_looks_like_the_north_one():
    """A vehicle yawed to psi with its target along psi sees what a north-facing one sees."""
    psi = np.array([0.7])
    q_yawed = quat_from_euler(np.array([0.1]), np.array([-0.2]), psi)
    q_north = quat_from_euler(np.array([0.1]), np.array([-0.2]), np.array([0.0]))
    d = np.array([[3.0, 1.0, -0.5]])  # the target in the north frame
    c, s = math.cos(0.7), math.sin(0.7)
    d_yawed = np.array([[c * 3.0 - s * 1.0, s * 3.0 + c * 1.0, -0.5]])
    R, dp = yaw_frame(psi, rotmat(q_yawed), d_yawed)
    assert np.allclose(R, rotmat(q_north), atol=1e-12)
    assert np.allclose(dp, d, atol=1e-12)


def test_controller_hands_the_turned_frame_to_the_policy(vehicle):
    seen = []

    def policy(obs):
        seen.append(obs.copy())
        return np.tile([0.5, 0.5, 0.5, 0.0, 0.0], (obs.shape[0], 1))

    follow = HeadingFollow(yaw_rate_rad_s=1000.0)
    ctl = ST3MController(vehicle, policy, integral=None, heading=follow, damping=None)
    north = ST3MController(vehicle, policy, integral=None, heading=None, damping=None)
    x = np.zeros((1, 18))
    x[0, 6:10] = quat_from_euler(np.zeros(1), np.zeros(1), np.full(1, math.pi / 2))[0]  # facing east
    st = FlightState.from_state(x)
    ctl.reset(1)
    ctl.command(st, np.array([[0.0, 0.0, 0.0]]))
    ctl.command(st, np.array([[0.0, 0.1, 0.0]]))  # the target moves east at 10 m/s: psi -> 90 deg
    x2 = np.zeros((1, 18))
    x2[0, 6] = 1.0  # facing north
    north.reset(1)
    north.prev_action = ctl.prev_action.copy()
    north.command(FlightState.from_state(x2), np.array([[0.1, 0.0, 0.0]]))  # target 0.1 m ahead, north
    assert np.allclose(seen[1], seen[2], atol=1e-6)


@pytest.mark.parametrize("field", ["speed_on_m_s", "yaw_rate_rad_s"])
def test_bad_parameters_are_refused(field):
    with pytest.raises(St3mError, match=field):
        HeadingFollow(**{field: -1.0})
    with pytest.raises(St3mError, match=field):
        HeadingFollow(**{field: float("inf")})


@pytest.mark.slow
@pytest.mark.skipif(not DEFAULT_POLICY.is_file(), reason="no shipped policy")
def test_heading_follow_flies_the_turn_nose_first():
    """Through the tuning turn (180 deg, north to south) the vehicle's nose follows the motion with the
    heading follow on, and stays north with it off, as trained."""
    from st3m.control.factory import make_controller
    from st3m.eval.run import evaluate
    from st3m.planning.trajectories import builtin
    from st3m.sim.params import load_vehicle

    vehicle = load_vehicle(None)
    traj = builtin("tune-turn")
    yaw_end = {}
    for on in (True, False):
        ctl = make_controller("st3m", vehicle, heading=HEADING_FOLLOW if on else None)
        _, (log,) = evaluate([ctl], traj, vehicle, seeds=2, randomize=True, seed=100)
        assert (log.crash_step < 0).all()
        yaw_end[on] = log.euler[-1, :, 2]  # rad
    south = np.abs(np.angle(np.exp(1j * (yaw_end[True] - math.pi))))
    assert (south < math.radians(30.0)).all(), np.degrees(yaw_end[True])
    assert (np.abs(yaw_end[False]) < math.radians(15.0)).all(), np.degrees(yaw_end[False])


@pytest.mark.slow
@pytest.mark.skipif(not DEFAULT_POLICY.is_file(), reason="no shipped policy")
def test_eval_json_records_the_heading_follow(capsys):
    assert DEFAULT_HEADING == HEADING_FOLLOW  # on as shipped (the sweep in st3m.control.heading)
    out = {}
    for flag in (["--no-heading"], []):
        args = ["eval", "--controller", "st3m", "--trajectory", "steps", "--seeds", "1", "--json", *flag]
        assert main(args) == 0
        out[not flag] = json.loads(capsys.readouterr().out)["results"]["st3m"]["heading_follow"]
    assert out[False] is None
    assert out[True] == {
        "speed_on_m_s": HEADING_FOLLOW.speed_on_m_s,
        "yaw_rate_rad_s": HEADING_FOLLOW.yaw_rate_rad_s,
    }
