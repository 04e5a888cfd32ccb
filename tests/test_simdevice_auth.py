"""The sim-device provisioned with a key: signed telemetry, only authenticated commands applied."""

from __future__ import annotations

import pytest

from st3m.errors import St3mError
from st3m.protocol import Arm, Command, Decoder, Telemetry, encode
from st3m.protocol.auth import GroundAuth, Verdict
from st3m.protocol.codec import Auth
from st3m.protocol.messages import VehicleState
from st3m.simdevice import DeviceConfig, LoopbackPort, SimDevice

KEY = bytes(range(32))
S = 0x1234_5678


def _device(vehicle, key=KEY, session=S):
    port = LoopbackPort()
    cfg = DeviceConfig(speed=float("inf"), imu_noise=False, key=key, session=session)
    return SimDevice(vehicle, cfg, [port]), port


def _run(dev, port, t, ms, dec, ground, send):
    """ms ticks; after each, the ground reads the downlink and send(ground) may answer. Returns t."""
    out = []
    for _ in range(ms):
        t += 1000
        dev.tick(t)
        for d in dec.feed(port.take()):
            out.append(d)
            if ground is not None and isinstance(d.message, Telemetry):
                ground.check(d, t)
                if ground.ready:
                    send(t)
    return t, out


def test_telemetry_is_signed_with_the_session_and_verifies(vehicle):
    dev, port = _device(vehicle)
    g = GroundAuth(KEY)
    dec = Decoder()
    _, frames = _run(dev, port, 0, 200, dec, None, None)
    tel = [d for d in frames if isinstance(d.message, Telemetry)]
    assert len(tel) >= 19
    assert all(d.auth is not None and d.auth.session == S for d in frames)
    assert [g.check(d, i * 10_000) for i, d in enumerate(tel)] == [Verdict.ACCEPT] * len(tel)
    assert g.session == S
    counters = [d.auth.counter for d in frames]
    assert counters == sorted(set(counters)) and counters[0] == 1


def test_only_authenticated_commands_fly(vehicle):
    dev, port = _device(vehicle)
    g = GroundAuth(KEY)
    dec = Decoder()
    seq = [0]

    def cmd(thr):
        def send(t):
            seq[0] += 1
            port.send(encode(Command((thr,) * 3, (0.0, 0.0)), seq[0] & 0xFFFF, g.sign()))

        return send

    t, _ = _run(dev, port, 0, 1600, dec, g, cmd(0.0))  # IMU settles; commands at idle
    # an attacker's unauthenticated ARM, and one signed for another session: refused
    port.send(encode(Arm(1), 1) + encode(Arm(1), 2, Auth(KEY, S ^ 1, 1)))
    t, _ = _run(dev, port, t, 20, dec, g, cmd(0.0))
    assert dev.state == VehicleState.DISARMED
    port.send(encode(Arm(1), 7, g.sign()))
    t, _ = _run(dev, port, t, 20, dec, g, cmd(0.0))
    assert dev.state == VehicleState.ARMED
    s = dev.summary()
    assert s["authenticated"] and s["session"] == S
    assert s["firmware"]["auth_unauthenticated"] == 1 and s["firmware"]["auth_session"] == 1
    assert s["firmware"]["auth_rejected"] == 2


def test_session_is_random_by_default_and_checked(vehicle):
    a, _ = _device(vehicle, session=None)
    b, _ = _device(vehicle, session=None)
    assert a.session != b.session and 0 < a.session <= 0xFFFFFFFF
    with pytest.raises(St3mError, match="32 bytes"):
        DeviceConfig(key=b"short")
    with pytest.raises(St3mError, match="non-zero"):
        DeviceConfig(key=KEY, session=0)


def test_only_a_fresh_authenticated_frame_releases_the_lockstep(vehicle):
    dev, _ = _device(vehicle)
    cmd = Command((0.0, 0.0, 0.0), (0.0, 0.0))
    frame = encode(cmd, 1, Auth(KEY, S, 9))
    assert dev._answers(0, frame) is True
    assert dev._answers(1, frame) is False  # the same frame again (a replay, from any port)
    assert dev._answers(0, encode(cmd, 2, Auth(KEY, S, 8))) is False  # an older counter
    assert dev._answers(0, encode(cmd, 3, Auth(bytes(32), S, 10))) is False  # another key
    assert dev._answers(0, encode(cmd, 4, Auth(KEY, S, 10))) is True
