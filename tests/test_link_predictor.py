"""The Smith-predictor-style estimator: identity at zero delay, known constant-command answers."""

from __future__ import annotations

import numpy as np
import pytest

from st3m.errors import St3mError
from st3m.link.predictor import PredictorConfig, SmithPredictor, horizon_us
from st3m.sim import dynamics as D
from st3m.sim.params import load_vehicle
from st3m.sim.plant import FlightState
from st3m.sim.ptable import SimOptions, build_ptable

G = 9.80665


def _state(z: float = -10.0) -> FlightState:
    return FlightState(
        np.array([[1.0, 2.0, z]]), np.zeros((1, 3)), np.array([[1.0, 0, 0, 0]]), np.zeros((1, 3))
    )


def _feed(p: SmithPredictor, cmd, t_end_us: int, dt_us: int = 10_000) -> None:
    for t in range(0, t_end_us + 1, dt_us):
        p.sent(t, cmd)


def test_horizon_from_rtt() -> None:
    assert horizon_us(None, 10_000, 300_000) == 0
    assert horizon_us(0, 10_000, 300_000) == 0
    assert horizon_us(4_000, 10_000, 300_000) == 0
    assert horizon_us(100_000, 10_000, 300_000) == 100_000
    assert horizon_us(104_000, 10_000, 300_000) == 100_000  # whole periods
    assert horizon_us(900_000, 10_000, 300_000) == 300_000


def test_zero_delay_is_identity() -> None:
    p = SmithPredictor(load_vehicle())
    _feed(p, np.zeros(5), 500_000)
    assert p.set_rtt(0) == 0
    s = _state()
    assert p.predict(s, 500_000) is s


def test_free_fall_known_answer() -> None:
    """Zero throttle for 100 ms from rest, level, 10 m up: z grows by g t^2 / 2, nothing else moves."""
    p = SmithPredictor(load_vehicle())
    _feed(p, np.zeros(5), 1_000_000)
    assert p.set_rtt(100_000) == 100_000
    out = p.predict(_state(), 1_000_000)
    assert out.pos[0, 2] - (-10.0) == pytest.approx(0.5 * G * 0.1**2, rel=0.03)
    assert out.pos[0, :2] == pytest.approx([1.0, 2.0], abs=1e-6)
    assert out.vel_body[0, 2] == pytest.approx(G * 0.1, rel=0.03)


def test_matches_the_plant_under_constant_command() -> None:
    """The prediction is the sim's plant stepped over the horizon from the settled actuators."""
    veh = load_vehicle()
    cmd = np.array([0.55, 0.6, 0.6, 0.2, 0.2])
    p = SmithPredictor(veh, PredictorConfig(n_sub=4))
    _feed(p, cmd, 2_000_000)
    p.set_rtt(50_000)
    out = p.predict(_state(), 2_000_000)
    pt = build_ptable(veh, SimOptions())
    x = np.zeros((1, D.STATE_DIM))
    x[0, 0:3] = [1.0, 2.0, -10.0]
    x[0, 6] = 1.0
    x[0, 13:16] = cmd[:3] * pt[0, 6]  # settled rotors: the warm-up has run for 15 motor time constants
    x[0, 16:18] = cmd[3:]
    for _ in range(5):
        x, _ = D.step(x, cmd[None, :], pt, 0.01, 4)
    assert out.pos[0] == pytest.approx(x[0, 0:3], abs=2e-3)
    assert out.quat[0] == pytest.approx(x[0, 6:10], abs=1e-3)


def test_commands_in_flight_are_used_in_order() -> None:
    """Zero throttle until 1 s, then full throttle: with a 100 ms horizon at t = 1.05 s, the
    first 50 ms still fall under zero throttle, the last 50 ms climb: the vehicle falls less."""
    veh = load_vehicle()
    p = SmithPredictor(veh)
    _feed(p, np.zeros(5), 990_000)
    for t in range(1_000_000, 1_050_001, 10_000):
        p.sent(t, np.array([1.0, 1.0, 1.0, 0.0, 0.0]))
    p.set_rtt(100_000)
    falling = SmithPredictor(veh)
    _feed(falling, np.zeros(5), 1_050_000)
    falling.set_rtt(100_000)
    a = p.predict(_state(), 1_050_000).pos[0, 2]
    b = falling.predict(_state(), 1_050_000).pos[0, 2]
    assert a < b


def test_hysteresis_and_bad_config() -> None:
    p = SmithPredictor(load_vehicle())
    assert p.set_rtt(None) == 0
    assert p.set_rtt(10_000) == 10_000  # the first measurement is taken at once
    assert p.set_rtt(50_000) == 50_000
    assert p.set_rtt(60_000) == 50_000  # 10 ms move: held
    assert p.set_rtt(70_000) == 70_000
    with pytest.raises(St3mError):
        PredictorConfig(dt_s=0.0)
