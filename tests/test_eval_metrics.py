"""Evaluation: metrics on synthetic flights with known errors; flights; ST3M wrapper; CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

from st3m.cli.main import main
from st3m.control.pid import DualLoopPID, load_gains
from st3m.control.st3m_controller import ST3MController
from st3m.envs.observation import build_observation
from st3m.eval.sim import fly
from st3m.flight.log import FlightLog
from st3m.flight.metrics import METRIC_KEYS, flight_metrics, summarize
from st3m.flight.world import DT
from st3m.planning.balancepath import PlannerSettings
from st3m.planning.trajectories import Trajectory
from st3m.sim.frames import rotmat
from st3m.sim.params import load_vehicle
from st3m.sim.plant import FlightState


def _synthetic(n_t=1001, crash_at=-1):
    """A flight along x at 1 m/s, the vehicle 0.5 m east of the reference, pitch 10 deg * sin, known rates."""
    t = np.arange(1, n_t + 1) * DT
    ref = np.stack([t, np.zeros_like(t), np.full_like(t, -10.0)], 1)
    pos = ref.copy()
    pos[:, 1] = 0.5
    pos[t > 5.0, 1] = 2.0  # a 2 m excursion during the second half
    euler = np.zeros((n_t, 3))
    euler[:, 1] = np.radians(10.0) * np.sin(2 * np.pi * t)
    omega = np.zeros((n_t, 3))
    omega[:, 0] = 0.3
    omega[:, 2] = 0.4  # |omega| = 0.5 rad/s everywhere
    vel = np.zeros((n_t, 3))
    vel[:, 0] = 1.0
    vel[t > 8.0, 0] = 0.0
    return FlightLog(
        controller="synthetic",
        trajectory="line",
        t=t,
        pos=pos[:, None, :],
        vel=vel[:, None, :],
        euler=euler[:, None, :],
        omega=omega[:, None, :],
        target=pos[:, None, :],
        ref=ref,
        command=np.zeros((n_t, 1, 5)),
        planner_done=(t > 8.0)[:, None],
        crash_step=np.array([crash_at]),
        crash_reason=[""],
        ref_duration=10.0,
        ref_end=np.array([8.5, 2.0, -10.0]),
    )


def test_metrics_known_by_construction():
    m = flight_metrics(_synthetic())[0]
    assert set(m) == set(METRIC_KEYS)
    n_in = 1000  # samples with t <= 10 s
    frac_far = np.sum(np.arange(1, n_in + 1) * DT > 5.0) / n_in
    assert m["pos_err_mean_m"] == pytest.approx(0.5 * (1 - frac_far) + 2.0 * frac_far)
    assert m["pos_err_max_m"] == pytest.approx(2.0)
    assert m["pitch_max_abs_deg"] == pytest.approx(10.0, abs=1e-3)
    assert m["pitch_mean_abs_deg"] == pytest.approx(10.0 * 2 / np.pi, rel=1e-3)  # mean |sin| = 2/pi
    assert m["rate_rms_rad_s"] == pytest.approx(0.5)
    # within 0.5 m of (8.5, 2, -10) at under 0.5 m/s with the planner done: x in [8.0, 9.0], t > 8
    assert m["time_to_finish_s"] == pytest.approx(8.01)
    assert m["crashed"] is False


def test_metrics_stop_at_a_crash():
    m = flight_metrics(_synthetic(crash_at=300))[0]  # crash at t = 3.01 s: before the 2 m excursion
    assert m["crashed"] is True
    assert m["pos_err_max_m"] == pytest.approx(0.5)
    assert m["time_to_finish_s"] is None
    s = summarize([m, flight_metrics(_synthetic())[0]])
    assert s["crashed"] is True and s["n_crashed"] == 1 and s["n_finished"] == 1
    assert s["pos_err_max_m"] == pytest.approx(1.25)


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle()


def _short_transition():
    b = [(0.0, 0, 0, 0), (1.0, 0, 0, 0)]
    t = np.arange(0, 12.0, 0.01)
    alt = np.clip((t - 1.0) / 4.0, 0, 1)
    alt = 3 * alt**2 - 2 * alt**3
    pos = np.stack(
        [
            np.zeros_like(t),
            np.zeros_like(t),
            -5.0 * alt * (t < 8) - 5.0 * (t >= 8) * (1 - np.clip((t - 8) / 3, 0, 1)),
        ],
        1,
    )
    del b
    return Trajectory("hop", t, pos, start_on_ground=True)


@pytest.mark.slow
def test_pid_flight_takes_off_and_lands(vehicle):
    log = fly(
        DualLoopPID(vehicle, load_gains()[0]), _short_transition(), vehicle, n=2, randomize=True, seed=3
    )
    m = flight_metrics(log)
    for mi in m:
        assert not mi["crashed"]
        assert mi["pos_err_max_m"] < 1.5
        assert mi["time_to_finish_s"] is not None
    assert np.min(log.pos[:, :, 2]) < -4.0  # it flew
    assert log.pos[-1, :, 2].max() > -0.1  # and landed


def test_a_falling_controller_crashes(vehicle):
    class Off:
        name, dt, planner = "off", DT, PlannerSettings()

        def reset(self, n):
            pass

        def command(self, state, targets):
            return np.zeros((state.pos.shape[0], 5))

    tr = Trajectory("hover", np.array([0.0, 5.0]), np.array([[0, 0, -10.0], [0, 0, -10.0]]))
    m = flight_metrics(fly(Off(), tr, vehicle, n=1, tail_s=0.0))[0]
    assert m["crashed"]  # 10 m free fall: impact at ~14 m/s


def test_st3m_wrapper_builds_the_observation_and_keeps_prev_action(vehicle):
    seen = []

    def policy(obs):
        seen.append(obs.copy())
        return np.tile([0.6, 0.4, 0.5, 0.1, -0.1], (obs.shape[0], 1))

    c = ST3MController(vehicle, policy, integral=None, heading=None, damping=None)  # the bare policy
    c.reset(2)
    x = np.zeros((2, 18))
    x[:, 6] = 1.0
    x[:, 3] = [1.0, 2.0]
    st = FlightState.from_state(x)
    tg = np.array([[1.0, 0, 0], [0, 2.0, 0]])
    c.command(st, tg)
    c.command(st, tg)
    expect0 = build_observation(
        rotmat(x[:, 6:10]), x[:, 3:6], x[:, 10:13], tg, np.tile(c.trim_action, (2, 1))
    )
    assert np.array_equal(seen[0], expect0)
    a = c.amap.to_action(np.array([0.6, 0.4, 0.5, 0.1, -0.1]))
    assert np.allclose(seen[1][:, 15:20], a, atol=1e-6)


@pytest.mark.slow
def test_cli_eval_json_and_plot(tmp_path, capsys):
    png = tmp_path / "fig7.png"
    rc = main(
        ["eval", "--controller", "pid", "--trajectory", "steps", "--seeds", "1", "--json", "--plot", str(png)]
    )
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    r = out["results"]["pid"]
    for k in METRIC_KEYS:
        assert k in r
    assert png.stat().st_size > 10_000


def test_cli_eval_missing_policy(tmp_path, capsys):
    rc = main(["eval", "--controller", "st3m", "--policy", str(tmp_path / "none.onnx")])
    assert rc == 2
    assert "st3m train" in capsys.readouterr().err
