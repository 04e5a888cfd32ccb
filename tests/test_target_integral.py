"""The target integrator: removes a steady offset, holds on moving axes, bounded, NaN-safe; the shipped
controller passes the hover acceptance with it."""

from __future__ import annotations

import numpy as np
import pytest

from st3m.control.factory import DEFAULT_POLICY, make_controller
from st3m.control.target_integral import TargetIntegral, TargetIntegrator
from st3m.errors import St3mError
from st3m.eval.acceptance import hover_acceptance
from st3m.sim.params import load_vehicle

DT = 0.01
STILL = np.zeros((1, 3))  # a target that holds still


def _regulate(integ: TargetIntegrator | None, target, disturbance, gain=2.0, seconds=40.0, p0=None):
    """A proportional position loop p' = gain (chased - p) + d: without integral action it settles
    d / gain off the target."""
    target = np.atleast_2d(np.asarray(target, dtype=float))
    p = np.zeros_like(target) if p0 is None else np.array(p0, dtype=float)
    for _ in range(int(seconds / DT)):
        chased = target if integ is None else integ(target, p, STILL)
        p = p + DT * (gain * (chased - p) + disturbance)
    return p


def test_removes_the_steady_offset_of_a_proportional_loop():
    d = np.array([0.4, -0.3, 0.5])  # m/s of unknown steady push, per axis
    target = np.array([1.0, 2.0, -10.0])
    bare = _regulate(None, target, d)
    assert np.allclose(bare - target, d / 2.0, atol=1e-6)  # the known offset d / gain
    integ = TargetIntegrator(TargetIntegral(), DT)
    p = _regulate(integ, target, d)
    assert np.allclose(p, target, atol=1e-3)
    assert np.allclose(integ.bias, -d / 2.0, atol=1e-3)  # the bias cancels the offset


def test_bias_is_bounded_and_the_integration_rate_clipped():
    cfg = TargetIntegral(gain_per_s=0.5, error_clip_m=1.0, bias_max_m=0.7)
    integ = TargetIntegrator(cfg, DT)
    integ.reset(1)
    out = integ(np.array([[100.0, 0.0, 0.0]]), np.zeros((1, 3)), STILL)  # a 100 m error integrates as 1 m
    assert out[0, 0] == pytest.approx(100.0 + 0.5 * DT * 1.0)
    for _ in range(1000):
        out = integ(np.array([[100.0, 0.0, 0.0]]), np.zeros((1, 3)), STILL)
    assert integ.bias[0, 0] == pytest.approx(0.7)  # windup stops at bias_max_m
    assert out[0, 0] == pytest.approx(100.7)


def test_an_axis_holds_its_bias_while_the_target_moves_along_it():
    integ = TargetIntegrator(TargetIntegral(gain_per_s=0.3, error_clip_m=1.0, still_speed_m_s=0.5), DT)
    integ.reset(1)
    p = np.zeros((1, 3))
    for k in range(200):  # target 5 m ahead in x, moving 12 m/s north; 1 m off in z, still
        tgt = np.array([[5.0 + 12.0 * k * DT, 0.0, -1.0]])
        vel = STILL if k == 0 else np.array([[12.0, 0.0, 0.0]])  # the controller knows no speed at first
        integ(tgt, p, vel)
    assert integ.bias[0, 0] == pytest.approx(0.3 * DT * 1.0)  # only the first (unknown speed) call
    assert integ.bias[0, 2] == pytest.approx(-0.3 * DT * 1.0 * 200)  # z integrated all along


def test_a_bad_estimate_does_not_poison_the_bias():
    integ = TargetIntegrator(TargetIntegral(), DT)
    integ.reset(2)
    pos = np.array([[np.nan, 0.0, 0.0], [0.0, 0.0, 0.0]])
    integ(np.zeros((2, 3)) + 1.0, pos, np.zeros((2, 3)))
    assert np.isfinite(integ.bias).all()
    assert integ.bias[0, 0] == 0.0 and integ.bias[1, 0] > 0.0


def test_reset_and_batch_size_change_clear_the_state():
    integ = TargetIntegrator(TargetIntegral(), DT)
    integ(np.ones((3, 3)), np.zeros((3, 3)), np.zeros((3, 3)))
    assert integ.bias.shape == (3, 3) and (integ.bias > 0).all()
    integ(np.ones((2, 3)), np.ones((2, 3)), np.zeros((2, 3)))
    assert integ.bias.shape == (2, 3) and (integ.bias == 0).all()


@pytest.mark.parametrize("field", ["gain_per_s", "error_clip_m", "bias_max_m", "still_speed_m_s"])
def test_bad_parameters_are_refused(field):
    with pytest.raises(St3mError, match=field):
        TargetIntegral(**{field: -1.0})
    with pytest.raises(St3mError, match=field):
        TargetIntegral(**{field: float("nan")})


@pytest.mark.slow
@pytest.mark.skipif(not DEFAULT_POLICY.is_file(), reason="no shipped policy")
def test_shipped_controller_passes_the_hover_acceptance():
    """Issue 3's acceptance: from random starts up to 2 m / 20 deg, randomisation on, reach and hold
    within 0.2 m for 10 s in at least 95 of 100 episodes."""
    vehicle = load_vehicle(None)
    res = hover_acceptance(make_controller("st3m", vehicle), vehicle, seed=0)
    assert res["crashed"] == 0
    assert res["successes"] >= 95, res
    bare = hover_acceptance(make_controller("st3m", vehicle, integral=None), vehicle, seed=0)
    assert bare["successes"] < res["successes"]  # the integrator is what closes the gap


@pytest.mark.slow
@pytest.mark.skipif(not DEFAULT_POLICY.is_file(), reason="no shipped policy")
def test_eval_json_says_whether_the_integrator_flew(capsys):
    import json

    from st3m.cli.main import main

    for flag, expect in (([], TargetIntegral().gain_per_s), (["--no-integral"], None)):
        args = ["eval", "--controller", "st3m", "--trajectory", "steps", "--seeds", "1", "--json", *flag]
        assert main(args) == 0
        r = json.loads(capsys.readouterr().out)["results"]["st3m"]
        got = r["target_integral"]
        assert (got if got is None else got["gain_per_s"]) == expect


def test_landed_vehicle_does_not_wind_the_integrator_into_the_ground(vehicle):
    """Resting on its gear, a vehicle sits above a ground-level target: the land detector clears the bias
    instead of integrating that error (in the air the same error does integrate)."""
    from st3m.control.st3m_controller import ST3MController
    from st3m.sim.plant import FlightState

    ctl = ST3MController(vehicle, lambda obs: np.tile([0.5, 0.5, 0.5, 0.0, 0.0], (obs.shape[0], 1)))
    gear = vehicle.geometry.gear_height_m
    for altitude, integrates in ((gear, False), (10.0 + gear, True)):
        x = np.zeros((1, 18))
        x[0, 6] = 1.0
        x[0, 2] = -altitude  # resting on the gear, or 10 m up
        target = np.array([[0.0, 0.0, x[0, 2] + gear]])  # the gear's height below the vehicle
        ctl.reset(1)
        for _ in range(500):  # 5 s
            ctl.command(FlightState.from_state(x), target)
        assert (ctl.integrator.bias[0, 2] > 0.01) == integrates, ctl.integrator.bias
        assert ctl.landed(target, x[:, 0:3], np.zeros((1, 3)), np.zeros((1, 3)))[0] == (not integrates)
