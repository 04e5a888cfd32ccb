"""``st3m bench failsafe`` and what it stands on: the randomised sim-device world, the loopback port,
the firmware's vertical-speed estimate through the binding (issue 14, item 3)."""

from __future__ import annotations

import numpy as np
import pytest

from st3m.cli.bench_failsafe_cmd import parse_altitudes
from st3m.errors import St3mError
from st3m.firmware.core import FirmwareCore
from st3m.simdevice import LoopbackPort, SimWorld
from st3m.simdevice.failsafe_bench import bench_failsafe, fly_link_loss

G = 9.80665


def test_randomized_world_is_seeded_and_differs_from_nominal(vehicle):
    nominal = SimWorld(vehicle, imu_noise=False)
    a = SimWorld(vehicle, seed=4, imu_noise=False, randomize=True)
    b = SimWorld(vehicle, seed=4, imu_noise=False, randomize=True)
    c = SimWorld(vehicle, seed=5, imu_noise=False, randomize=True)
    assert np.array_equal(a.ptable, b.ptable) and np.array_equal(a.wind, b.wind)
    assert not np.array_equal(a.ptable, nominal.ptable) and not np.array_equal(a.ptable, c.ptable)
    assert np.linalg.norm(a.wind) > 0 and not nominal.wind.any()
    w0 = a.wind.copy()
    a.advance(100_000, (0.0,) * 5)
    assert not np.array_equal(a.wind, w0)  # the gust moves
    nominal.advance(100_000, (0.0,) * 5)
    assert not nominal.wind.any()


def test_loopback_port_moves_bytes_both_ways_and_drops_while_closed():
    p = LoopbackPort()
    p.send(b"up")
    assert p.read() == b"up" and p.read() == b""
    p.write(b"down")
    assert p.take() == b"down" and p.take() == b""
    p.close()
    p.send(b"lost")
    p.write(b"lost")
    assert p.read() == b"" and p.take() == b"" and p.dropped_bytes == 4
    p.reopen()
    assert p.filenos() == []


def test_vertical_speed_estimate_through_the_binding():
    core = FirmwareCore(now_us=0)
    t = 0
    for _ in range(400):  # 0.4 s at rest: the AHRS's rest test needs 0.5 s, calibration 1 s more
        t += 1000
        core.imu((0.0, 0.0, -G + 0.1), (0.0, 0.0, 0.0), t)
    assert core.vertical_speed() == (0.0, False)
    for _ in range(1200):
        t += 1000
        core.imu((0.0, 0.0, -G + 0.1), (0.0, 0.0, 0.0), t)
    v, ok = core.vertical_speed()
    assert ok and v == 0.0
    for _ in range(500):  # 0.5 s at 2 m/s^2 downwards (|f| = g - 2 and the bias): 1 m/s down
        t += 1000
        core.imu((0.0, 0.0, -G + 2.0 + 0.1), (0.0, 0.0, 0.0), t)
    v, ok = core.vertical_speed()
    assert ok and v == pytest.approx(1.0, abs=0.01)


@pytest.mark.parametrize("text", ["", "abc", "0.1", "2,,x", "200", "nan"])
def test_bad_altitudes_are_refused(text):
    with pytest.raises(St3mError, match="--altitudes"):
        parse_altitudes(text)


def test_altitudes_parse():
    assert parse_altitudes("2, 10,30") == (2.0, 10.0, 30.0)


def test_bad_bench_inputs(vehicle):
    with pytest.raises(St3mError, match="altitude"):
        fly_link_loss(vehicle, 0, 0.1)
    with pytest.raises(St3mError, match="cruise"):
        fly_link_loss(vehicle, 0, 5.0, cruise_m_s=-1.0)
    with pytest.raises(St3mError, match="seeds"):
        bench_failsafe(vehicle, seeds=0)


@pytest.mark.slow
def test_one_link_loss_lands_gently_and_open_loop_does_not(vehicle):
    r = fly_link_loss(vehicle, 2, 3.0)
    assert r.disarmed and r.upright and 0.3 < r.touchdown_v_m_s <= 1.5
    assert abs(r.est_v_at_loss_m_s) < 0.2
    old = fly_link_loss(vehicle, 2, 3.0, open_loop=True)
    assert old.touchdown_v_m_s > 2.0  # what the vertical-speed loop fixes
