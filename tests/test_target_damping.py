"""The velocity damping on the target: the shift's known value, the damping ratio it adds to a chaser
(closed form), no shift in steady tracking, NaN-safe, refused parameters; the ST3M controller applies it
and the eval JSON records it."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from st3m.control.factory import DEFAULT_POLICY
from st3m.control.st3m_controller import ST3MController
from st3m.control.target_damping import DEFAULT_DAMPING, TargetDamping, damped_targets
from st3m.errors import St3mError
from st3m.sim.plant import FlightState


def test_shift_is_the_gain_times_the_velocity_error_clipped():
    cfg = TargetDamping(gain_h_s=0.5, gain_v_s=0.2, shift_max_m=1.0)
    t = np.array([[10.0, -3.0, -8.0]])
    vel = np.array([[2.0, 1.0, 0.5]])
    tv = np.array([[1.0, 5.0, 0.0]])
    got = damped_targets(cfg, t, vel, tv)
    # north: 0.5 (1 - 2) = -0.5; east: 0.5 (5 - 1) = 2 -> clipped to 1; down: 0.2 (0 - 0.5) = -0.1
    assert np.allclose(got, [[9.5, -2.0, -8.1]])


def test_steady_tracking_shifts_nothing():
    v = np.array([[12.0, 0.0, -1.0], [0.0, 0.0, 0.0]])
    t = np.array([[5.0, 1.0, -10.0], [0.0, 0.0, -10.0]])
    assert np.array_equal(damped_targets(DEFAULT_DAMPING, t, v, v), t)


def test_a_non_finite_velocity_shifts_nothing_on_its_axis():
    cfg = TargetDamping(gain_h_s=1.0, gain_v_s=1.0)
    got = damped_targets(cfg, np.zeros((1, 3)), np.array([[np.nan, 0.5, np.inf]]), np.zeros((1, 3)))
    assert np.array_equal(got, [[0.0, -0.5, 0.0]])


def _overshoot(damping: TargetDamping | None, kp=4.0, c=0.4, seconds=20.0, dt=1e-3) -> float:
    """A lightly damped chaser p'' = kp (chased - p) - c p' stepping from 0 to a still target at 1 m."""
    p, v, peak = 0.0, 0.0, 0.0
    target = np.array([[1.0, 0.0, 0.0]])
    for _ in range(int(seconds / dt)):
        chased = target if damping is None else damped_targets(damping, target, [[v, 0, 0]], np.zeros((1, 3)))
        a = kp * (chased[0, 0] - p) - c * v
        v += a * dt
        p += v * dt
        peak = max(peak, p)
    return peak - 1.0


@pytest.mark.parametrize("kd", [0.0, 0.25, 0.5])
def test_damping_adds_kp_kd_to_the_chasers_damping(kd):
    """The shift -k_d v in a position loop of gain kp adds kp k_d to its damping: the step overshoot is
    exp(-pi zeta / sqrt(1 - zeta^2)) with zeta = (c + kp k_d) / (2 sqrt(kp))."""
    kp, c = 4.0, 0.4
    zeta = (c + kp * kd) / (2 * math.sqrt(kp))
    expected = math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2))
    got = _overshoot(TargetDamping(gain_h_s=kd, shift_max_m=10.0), kp, c)
    assert got == pytest.approx(expected, rel=0.02)
    if kd > 0:
        assert got < _overshoot(None, kp, c)


@pytest.mark.parametrize("field", ["gain_h_s", "gain_v_s", "shift_max_m"])
def test_bad_parameters_are_refused(field):
    for bad in (-0.1, float("nan"), float("inf")):
        with pytest.raises(St3mError, match=field):
            TargetDamping(**{field: bad})


def test_controller_shows_the_policy_the_damped_target(vehicle):
    seen = []

    def policy(obs):
        seen.append(obs.copy())
        return np.tile([0.5, 0.5, 0.5, 0.0, 0.0], (obs.shape[0], 1))

    cfg = TargetDamping(gain_h_s=0.5, gain_v_s=0.25)
    ctl = ST3MController(vehicle, policy, integral=None, heading=None, damping=cfg)
    bare = ST3MController(vehicle, policy, integral=None, heading=None, damping=None)
    x = np.zeros((1, 18))
    x[0, 6] = 1.0  # level, facing north: body frame = NED
    x[0, 3:6] = [2.0, 0.0, 0.4]  # moving north at 2 m/s and sinking at 0.4 m/s
    st = FlightState.from_state(x)
    target = np.array([[3.0, 1.0, -1.0]])
    for c in (ctl, bare):
        c.reset(1)
        c.command(st, target)  # a still target (first tick: velocity unknown, taken as 0)
    dp_damped, dp_bare = seen[0][0, 12:15] / 0.25, seen[1][0, 12:15] / 0.25  # 0.25 sc10(dp), dp small
    shift = np.arctanh(dp_damped / 10.0) * 10.0 - np.arctanh(dp_bare / 10.0) * 10.0
    assert np.allclose(shift, [-1.0, 0.0, -0.1], atol=1e-5)


@pytest.mark.slow
@pytest.mark.skipif(not DEFAULT_POLICY.is_file(), reason="no shipped policy")
def test_eval_json_records_the_damping(capsys):
    from dataclasses import asdict

    from st3m.cli.main import main

    out = {}
    for flag in (["--no-damping"], []):
        args = ["eval", "--controller", "st3m", "--trajectory", "steps", "--seeds", "1", "--json", *flag]
        assert main(args) == 0
        out[not flag] = json.loads(capsys.readouterr().out)["results"]["st3m"]["target_damping"]
    assert out[False] is None
    assert out[True] == asdict(DEFAULT_DAMPING)
