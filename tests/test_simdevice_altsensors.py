"""The sim-device's optional baro and range finder: ALT_SENSORS on the downlink, absent when not fitted."""

from __future__ import annotations

import numpy as np

from st3m.protocol import AltSensors, Decoder
from st3m.simdevice import DeviceConfig, LoopbackPort, SimDevice


def _alt_frames(vehicle, baro: bool, rangefinder: bool, seconds: float = 1.0) -> list[AltSensors]:
    port = LoopbackPort()
    cfg = DeviceConfig(speed=float("inf"), imu_noise=False, baro=baro, rangefinder=rangefinder, session=1)
    dev = SimDevice(vehicle, cfg, [port])
    dec = Decoder()
    out = []
    t = 0
    for _ in range(int(seconds * 1000)):
        t += 1000
        dev.tick(t)
        out += [d.message for d in dec.feed(port.take()) if isinstance(d.message, AltSensors)]
    return out


def test_no_height_sensor_no_alt_sensors(vehicle):
    assert _alt_frames(vehicle, False, False) == []


def test_on_the_ground_the_baro_reads_its_offset_and_the_range_finder_its_mount(vehicle):
    frames = _alt_frames(vehicle, True, True, seconds=2.0)
    assert 18 <= len(frames) <= 21  # 10 Hz
    assert all(f.baro_ok and f.range_ok for f in frames[1:])
    ranges = np.array([f.range_m for f in frames[1:]])
    gear = vehicle.geometry.gear_height_m
    assert abs(ranges.mean() - (gear + 0.05)) < 0.02  # level on the ground: gear + mount, 2 cm noise
    baro = np.array([f.baro_alt_m for f in frames[1:]])
    assert baro.std() < 0.4  # 0.15 m noise around the (drawn) offset
    assert len({f.baro_t_us for f in frames}) == len(frames)  # a new reading each time


def test_a_baro_only_vehicle_reports_no_range_finder(vehicle):
    frames = _alt_frames(vehicle, True, False)
    assert frames and all(f.baro_ok and not f.range_ok and f.flags & 0x04 == 0 for f in frames)
    assert all(np.isnan(f.range_m) for f in frames)
