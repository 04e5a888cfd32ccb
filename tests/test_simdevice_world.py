"""The sim-device's world and link impairments, without processes (fast)."""

from __future__ import annotations

import numpy as np

from st3m.flight.world import DT, N_SUB, World
from st3m.sim import dynamics as D
from st3m.sim.params import load_vehicle
from st3m.simdevice.impair import Channel, Impairments
from st3m.simdevice.world import PHYS_DT_US, SimWorld


def test_world_substeps_are_the_eval_integration_bit_for_bit():
    v = load_vehicle()
    ev = World(v, 1)
    ev.place(np.zeros(3), on_ground=True)
    sw = SimWorld(v, (0.0, 0.0, 0.0), on_ground=True, imu_noise=False)
    assert np.array_equal(ev.state, sw.state)
    rng = np.random.default_rng(3)
    t = 0
    for _ in range(150):  # 1.5 s: take off from the ground under varying commands
        cmd = np.concatenate([rng.uniform(0.55, 0.7, 3), rng.uniform(-0.1, 0.1, 2)])
        ev.step(cmd[None, :])
        t += int(DT * 1e6)
        sw.advance(t, cmd)
    assert PHYS_DT_US * N_SUB == int(DT * 1e6)
    assert np.array_equal(ev.state, sw.state)
    assert -sw.state[0, 2] > 0.1  # it did leave the ground


def test_world_starts_at_rest_on_the_ground_and_imu_reads_gravity():
    v = load_vehicle()
    sw = SimWorld(v, (0.0, 0.0, 0.0), on_ground=True, imu_noise=False)
    for k in range(1, 200):
        sw.advance(k * 1000, (0.0, 0.0, 0.0, 0.0, 0.0))
    acc, gyr = sw.imu_sample(sw.t_us)
    assert np.allclose(acc, [0.0, 0.0, -9.80665], atol=0.05)
    assert np.allclose(gyr, 0.0, atol=1e-6)
    p, vel = sw.position_velocity()
    assert abs(p[2] + v.geometry.gear_height_m) < 0.05 and np.linalg.norm(vel) < 1e-3


def test_imu_interpolates_between_substeps():
    v = load_vehicle()
    sw = SimWorld(v, (0.0, 0.0, -10.0), on_ground=False, imu_noise=False)
    sw.advance(PHYS_DT_US, (0.9, 0.2, 0.2, 0.0, 0.0))
    a0 = sw._sf_prev[0].copy()
    a1 = sw.sf[0].copy()
    mid, _ = sw.imu_sample(PHYS_DT_US // 2)
    assert np.allclose(mid, 0.5 * (a0 + a1))


def test_channel_latency_drop_and_corruption_counts():
    frame = bytes(range(1, 31)) + b"\x00"
    ch = Channel(Impairments(latency_us=5000), np.random.default_rng(0))
    ch.push(frame[:10], 0)
    fates = ch.push(frame[10:], 100)
    assert len(fates) == 1 and not fates[0].dropped
    assert ch.pop_due(5099) == b"" and ch.pop_due(5100) == frame
    ch = Channel(Impairments(drop=0.5), np.random.default_rng(1))
    fates = [f for _ in range(2000) for f in ch.push(frame, 0)]
    dropped = sum(f.dropped for f in fates)
    assert 850 < dropped < 1150 and ch.frames_dropped == dropped
    ch = Channel(Impairments(corrupt=0.01), np.random.default_rng(2))
    out = b""
    for _ in range(2000):
        ch.push(frame, 0)
        out += ch.pop_due(0)
    n_bad = sum(a != b for a, b in zip(out, frame * 2000, strict=True))
    assert n_bad == ch.bytes_corrupted and 450 < n_bad < 800


def test_cut_window():
    imp = Impairments(cut_at_us=1_000_000, cut_for_us=500_000)
    assert not imp.cut(999_999) and imp.cut(1_000_000) and imp.cut(1_499_999) and not imp.cut(1_500_000)
    assert Impairments(cut_at_us=5).cut(10**9)


def test_dynamics_import_is_the_eval_kernel():
    # the world calls the one batched kernel (no second copy of the physics)
    import st3m.simdevice.world as w

    assert w.D.step_inplace is D.step_inplace
