"""The on-board PID (``st3m_pid``, C, float32) against :class:`st3m.control.pid.DualLoopPID` (float64).

Parity is checked on the recorded states of ``tests/data/tick_replay.npz`` (a transition flight's take-off,
acceleration to 12 m/s, braking and touchdown: every branch of the transition schedule, the land
detector) through the ground station's own control stage, and on randomised states. Tolerances:
one period differs by float32 rounding only (6e-8 relative on each term, a few 1e-7 on a command at
hover; the target's difference over 10 ms and random extreme attitudes raise it to 1e-5; a rear rotor
near zero thrust makes the mixer's 2x2 solve ill-conditioned, its determinant is -S (l3^2 + c^2), and
gave 1.6e-4 rad of tilt once in 600 random periods); over 1600 recorded periods the integrators and
the target-velocity filter carry that rounding forward and the attitude loop amplifies it (kp 108
rad/s^2 per rad), measured at 5e-5 at most (the tilts, at 12 m/s), so the bound is 2e-4: 0.02 % of
the throttle range, 0.01 deg of tilt. One term broken (the velocity feed-forward off) moves the
commands by more than 100x that.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from st3m.control.pid import DualLoopPID, load_gains
from st3m.errors import St3mError
from st3m.firmware import pid_header
from st3m.firmware.pid import CorePID, PIDConfig, c_default_pid_config, c_pid_config_valid, config_struct
from st3m.link.replay import RecordedTicks, replay_commands
from st3m.planning.trajectories import load_trajectory
from st3m.sim.params import load_vehicle
from st3m.sim.plant import FlightState

DATA = Path(__file__).parent / "data" / "tick_replay.npz"
TOL_STEP = 2e-5  # one period from a random state: float32 rounding (99 % of them)
TOL_STEP_MAX = 1e-3  # a rear rotor near zero thrust: the mixer's 2x2 solve divides by S (its determinant)
TOL_FLIGHT = 2e-4  # 1600 recorded periods: the rounding carried by the integrators (module docstring)


@pytest.fixture(scope="module")
def ticks():
    d = np.load(DATA)
    return RecordedTicks(d["t"], d["pos"], d["vel_body"], d["quat"], d["omega"])


class _Twin(DualLoopPID):
    """The Python controller flying, the C one fed the same states and targets alongside."""

    def __init__(self, vehicle, gains, c_gains=None):
        super().__init__(vehicle, gains)
        self.c = CorePID(vehicle, c_gains if c_gains is not None else gains)
        self.c_cmds: list[np.ndarray] = []

    def reset(self, n):
        super().reset(n)
        self.c.reset(n)

    def command(self, state, targets):
        py = super().command(state, targets)
        self.c_cmds.append(self.c.command(state, targets)[0])
        return py


def _flight_diff(vehicle, ticks, c_gains=None) -> np.ndarray:
    g = load_gains()[0]
    twin = _Twin(vehicle, g, c_gains)
    py, _ = replay_commands(twin, load_trajectory("transition"), ticks)
    c = np.array(twin.c_cmds[-len(py) :])
    assert c.shape == py.shape == (1600, 5)
    return np.abs(c - py)


def test_parity_on_recorded_flight(vehicle, ticks):
    err = _flight_diff(vehicle, ticks)
    assert err.max() <= TOL_FLIGHT, f"tick {int(err.max(axis=1).argmax())} differs by {err.max():.3g}"


def test_parity_fails_with_one_term_broken(vehicle, ticks):
    """The comparison can fail: the C PID without its velocity feed-forward is another controller."""
    g = dataclasses.replace(load_gains()[0], vel_ff=0.0)
    assert _flight_diff(vehicle, ticks, c_gains=g).max() > 100 * TOL_FLIGHT


def test_parity_on_random_states(vehicle):
    rng = np.random.default_rng(21)
    g = load_gains()[0]
    diffs = []
    for _ in range(200):
        py, c = DualLoopPID(vehicle, g), CorePID(vehicle, g)
        q = np.concatenate([[1.0], rng.normal(scale=0.3, size=3)])
        q /= np.linalg.norm(q)
        st = FlightState(
            pos=rng.normal(scale=5.0, size=(1, 3)) + [0.0, 0.0, -8.0],
            vel_body=rng.normal(scale=4.0, size=(1, 3)) + [rng.uniform(0, 14), 0.0, 0.0],
            quat=q[None],
            omega=rng.normal(scale=0.5, size=(1, 3)),
        )
        tgt = st.pos + rng.normal(scale=2.0, size=(1, 3))
        for _ in range(3):  # the second and third periods exercise the target-velocity filter
            tgt = tgt + rng.normal(scale=0.05, size=(1, 3))
            diffs.append(float(np.abs(py.command(st, tgt) - c.command(st, tgt)).max()))
    assert np.quantile(diffs, 0.99) <= TOL_STEP
    assert max(diffs) <= TOL_STEP_MAX


def test_header_agrees_with_the_gains_file(vehicle):
    """pid_gains.toml (or the vehicle file) edited without regenerating st3m_pid_config.h fails here."""
    why = pid_header.stale_reason(vehicle)
    assert why is None, f"{why}; regenerate it with `st3m firmware-config`"
    have = c_default_pid_config()  # what the compiled core holds
    want = pid_header.pid_config_values(vehicle)
    for k, w in want.items():
        assert have[k] == pytest.approx(w, rel=2e-7, abs=1e-7), k


def test_stale_header_is_detected(vehicle, tmp_path):
    g = load_gains()[0]
    p = pid_header.write_header(vehicle, g, tmp_path / "h.h")
    assert pid_header.stale_reason(vehicle, g, p) is None
    other = dataclasses.replace(g, pos_z_ki=g.pos_z_ki * 1.001)
    assert "pos_z_ki" in pid_header.stale_reason(vehicle, other, p)
    p.write_text(p.read_text().replace("#define ST3M_PC_LANDED_HEIGHT_M", "#define ST3M_PC_X"))
    assert "fields" in pid_header.stale_reason(vehicle, g, p)
    assert "does not exist" in pid_header.stale_reason(vehicle, g, tmp_path / "nope.h")


def test_config_struct_and_validity(vehicle):
    c = config_struct(vehicle)
    assert c_pid_config_valid(c)
    bad = PIDConfig.from_buffer_copy(c)
    bad.v_trans_hi_m_s = bad.v_trans_lo_m_s
    assert not c_pid_config_valid(bad)
    bad = PIDConfig.from_buffer_copy(c)
    bad.mass_kg = float("nan")
    assert not c_pid_config_valid(bad)


def test_bad_input_is_refused(vehicle):
    c = CorePID(vehicle)
    with pytest.raises(St3mError, match="non-finite"):
        c.step([0, 0, float("nan")], [0, 0, 0], [1, 0, 0, 0], [0, 0, 0], [0, 0, -1])
    with pytest.raises(St3mError, match="one vehicle"):
        c.reset(2)
    out = c.step([0, 0, -0.05], [0, 0, 0], [1, 0, 0, 0], [0, 0, 0], [0, 0, 0])
    assert c.landed and out[:3].tolist() == [0.0, 0.0, 0.0]


def test_cli_firmware_config_writes_and_checks_the_pid_header(tmp_path):
    from st3m.cli.main import main

    out, pid_out = tmp_path / "v.h", tmp_path / "p.h"
    assert main(["firmware-config", "--out", str(out), "--pid-out", str(pid_out)]) == 0
    assert pid_header.stale_reason(load_vehicle(), path=pid_out) is None
    assert main(["firmware-config", "--out", str(out), "--pid-out", str(pid_out), "--check"]) == 0
    pid_out.write_text(
        pid_out.read_text().replace("ST3M_PC_VEL_FF               0.", "ST3M_PC_VEL_FF               1.")
    )
    assert main(["firmware-config", "--out", str(out), "--pid-out", str(pid_out), "--check"]) == 1
    assert main(["firmware-config", "--check"]) == 0  # the committed headers
