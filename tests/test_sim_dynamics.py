"""Known answers for the 6-DOF model."""

import math

import numpy as np
import pytest

from st3m.sim import dynamics as D
from st3m.sim.frames import quat_from_euler, rotmat
from st3m.sim.params import G
from st3m.sim.ptable import SimOptions, build_ptable
from st3m.sim.trim import cruise_trim, hover_trim, trim_state


def _run(x, cmd, P, seconds, dt=0.01, n_sub=4, wind=None):
    x = x.copy()
    for _ in range(int(round(seconds / dt))):
        D.step_inplace(x, cmd, P, dt, n_sub, wind)
    return x


def test_free_fall_follows_half_g_t_squared(vehicle):
    P = build_ptable(vehicle, SimOptions.paper())
    x = D.hover_state(1, (0.0, 0.0, -100.0))
    out = _run(x, np.zeros((1, 5)), P, 2.0)
    assert out[0, 2] == pytest.approx(-100.0 + 0.5 * G * 2.0**2, abs=1e-9)
    assert np.allclose(out[0, 0:2], 0.0)


def test_free_fall_with_drag_is_slower_than_vacuum(vehicle):
    P = build_ptable(vehicle, SimOptions(ground=False))
    out = _run(D.hover_state(1, (0, 0, -100.0)), np.zeros((1, 5)), P, 2.0)
    fallen = out[0, 2] + 100.0
    assert 0.0 < fallen < 0.5 * G * 4.0


@pytest.mark.parametrize("opts", [SimOptions.paper(), SimOptions(ground=False)], ids=["paper", "full"])
def test_hover_at_trim_stays_put(vehicle, opts):
    t = hover_trim(vehicle, opts)
    P = build_ptable(vehicle, opts)
    x0 = trim_state(vehicle, t, (0.0, 0.0, -10.0))
    out = _run(x0, t.command[None], P, 10.0)
    assert np.max(np.abs(out[0, 0:3] - x0[0, 0:3])) < 1e-6
    assert np.max(np.abs(out[0, 10:13])) < 1e-8


def test_hover_thrust_equals_weight(vehicle):
    """At the paper's trim the vertical thrust components sum to m g."""
    opts = SimOptions.paper()
    t = hover_trim(vehicle, opts)
    x = trim_state(vehicle, t)
    fm = D.forces_moments(x, build_ptable(vehicle, opts))
    f_ned = rotmat(x[0, 6:10]) @ fm[0, 0:3]
    assert f_ned[2] == pytest.approx(-vehicle.m * G, rel=1e-12)
    assert abs(f_ned[0]) < 1e-9 and abs(f_ned[1]) < 1e-9


def test_cruise_trim_is_a_real_equilibrium(vehicle):
    t = cruise_trim(vehicle, 25.0)
    opts = SimOptions(ground=False)
    x0 = trim_state(vehicle, t, (0.0, 0.0, -50.0))
    out = _run(x0, t.command[None], build_ptable(vehicle, opts), 2.0)
    # 50 m flown north at constant altitude and attitude
    assert out[0, 0] == pytest.approx(50.0, abs=1e-3)
    assert out[0, 2] == pytest.approx(-50.0, abs=1e-3)
    assert np.allclose(out[0, 6:10], x0[0, 6:10], atol=1e-6)


def test_quaternion_norm_stays_one_under_random_commands(vehicle):
    rng = np.random.default_rng(1)
    n = 32
    P = build_ptable(vehicle, SimOptions(), n)
    x = D.hover_state(n, (0, 0, -50.0))
    x[:, 10:13] = rng.normal(size=(n, 3)) * 3
    for _ in range(300):
        cmd = np.column_stack([rng.uniform(0, 1, (n, 3)), rng.uniform(-1.5, 1.5, (n, 2))])
        D.step_inplace(x, cmd, P, 0.01)
        assert np.allclose(np.linalg.norm(x[:, 6:10], axis=1), 1.0, atol=1e-12)


def test_torque_free_rotation_conserves_momentum_and_energy(vehicle):
    opts = SimOptions(motor_lag=False, servo_limits=False, drag=False, wing=False, ground=False)
    P = build_ptable(vehicle, opts)
    J = np.diag([vehicle.mass.ixx_kgm2, vehicle.mass.iyy_kgm2, vehicle.mass.izz_kgm2])
    x = D.hover_state(1, (0, 0, -1000.0))
    x[0, 6:10] = quat_from_euler(0.3, -0.2, 1.0)
    x[0, 10:13] = [2.0, -1.0, 3.0]  # near an intermediate axis: a hard case
    L0 = rotmat(x[0, 6:10]) @ J @ x[0, 10:13]
    E0 = 0.5 * x[0, 10:13] @ J @ x[0, 10:13]
    out = _run(x, np.zeros((1, 5)), P, 5.0)
    L1 = rotmat(out[0, 6:10]) @ J @ out[0, 10:13]
    E1 = 0.5 * out[0, 10:13] @ J @ out[0, 10:13]
    assert np.allclose(L1, L0, rtol=0, atol=1e-7 * np.linalg.norm(L0))
    assert E1 == pytest.approx(E0, rel=1e-7)


def test_batched_equals_single_runs(vehicle):
    rng = np.random.default_rng(7)
    n = 64
    P = build_ptable(vehicle, SimOptions(), n)
    P[:, 0] *= rng.uniform(0.9, 1.1, n)  # different masses per row
    x = D.hover_state(n, (0, 0, -5.0))
    x[:, 0:3] += rng.normal(size=(n, 3))
    x[:, 3:6] = rng.normal(size=(n, 3)) * 5
    x[:, 6:10] = quat_from_euler(*rng.uniform(-0.5, 0.5, (3, n)))
    x[:, 10:13] = rng.normal(size=(n, 3))
    x[:, 13:16] = 1300.0
    wind = rng.normal(size=(n, 3))
    cmds = [np.column_stack([rng.uniform(0, 1, (n, 3)), rng.uniform(-1, 1, (n, 2))]) for _ in range(50)]
    xb = x.copy()
    for c in cmds:
        D.step_inplace(xb, c, P, 0.01, 4, wind)
    for i in range(n):
        xi = x[i : i + 1].copy()
        for c in cmds:
            D.step_inplace(xi, c[i : i + 1], P[i : i + 1], 0.01, 4, wind[i : i + 1])
        np.testing.assert_array_equal(xi[0], xb[i])


def test_motor_lag_is_first_order(vehicle):
    P = build_ptable(vehicle, SimOptions(ground=False))
    x = D.hover_state(1, (0, 0, -100.0))
    tau = vehicle.rotor.motor_tau_s
    out = _run(x, np.array([[1.0, 1.0, 1.0, 0.0, 0.0]]), P, tau, dt=tau / 12, n_sub=1)
    expect = vehicle.rotor.omega_max_rad_s * (1 - math.exp(-1.0))
    assert out[0, 13] == pytest.approx(expect, rel=1e-9)


def test_servo_slew_and_travel_limits(vehicle):
    P = build_ptable(vehicle, SimOptions(ground=False))
    x = D.hover_state(1, (0, 0, -100.0))
    cmd = np.array([[0.5, 0.5, 0.5, 10.0, -10.0]])  # far beyond the travel
    out = _run(x, cmd, P, 0.1)
    assert out[0, 16] == pytest.approx(vehicle.servo.rate * 0.1, rel=1e-9)
    out = _run(x, cmd, P, 2.0)
    assert out[0, 16] == pytest.approx(vehicle.servo.mu_max)
    assert out[0, 17] == pytest.approx(vehicle.servo.mu_min)


def test_resting_on_the_ground_then_take_off_and_land(vehicle):
    P = build_ptable(vehicle, SimOptions())
    x = D.hover_state(1, (0, 0, -vehicle.geometry.gear_height_m - 0.05))  # dropped from 5 cm
    x = _run(x, np.zeros((1, 5)), P, 3.0)
    assert np.all(np.isfinite(x))
    assert abs(x[0, 2] + vehicle.geometry.gear_height_m) < 0.005  # sits on its gear
    assert np.linalg.norm(x[0, 3:6]) < 1e-3
    _, sf = D.step(x, np.zeros((1, 5)), P, 0.01)
    assert np.allclose(sf[0], [0.0, 0.0, -G], atol=1e-3)  # accelerometer at rest reads -g (FRD)
    t = hover_trim(vehicle, SimOptions())
    climb = t.command.copy()
    climb[:3] *= 1.1
    x = _run(x, climb[None], P, 2.0)
    assert -x[0, 2] > 1.0  # took off
    descend = t.command.copy()
    descend[:3] *= 0.97
    x = _run(x, descend[None], P, 12.0)
    assert np.all(np.isfinite(x))
    assert -x[0, 2] < vehicle.geometry.gear_height_m + 0.01  # landed, no blow-up


def test_bad_shapes_are_rejected(vehicle):
    P = build_ptable(vehicle)
    with pytest.raises(ValueError, match="command must have shape"):
        D.step(D.hover_state(1), np.zeros((1, 4)), P, 0.01)
    with pytest.raises(ValueError, match="ptable must have shape"):
        D.step(D.hover_state(2), np.zeros((2, 5)), P, 0.01)
