"""Position sample v1 with its optional accuracy fields: decoding, one-line errors, the side channel."""

from __future__ import annotations

import json
import socket
import time

import numpy as np
import pytest

from st3m.link.position import DEFAULT_SIGMA, SampleError, UdpPositionSource, decode_sample, parse_sample
from st3m.simdevice.launch import free_udp_port
from st3m.simdevice.sidechannel import SideChannel, encode_sample
from st3m.simdevice.source_quality import SourceImpairer, impair_source, preset

BASE = {"v": 1, "seq": 3, "t_us": 1000, "clock": "vehicle", "pos_ned": [1, 2, -3], "vel_ned": [0.5, 0, 0]}


def _enc(**kw) -> bytes:
    d = dict(BASE)
    for k, v in kw.items():
        if v is None:
            d.pop(k, None)
        else:
            d[k] = v
    return json.dumps(d).encode()


def test_accuracy_fields_are_read_and_default_when_absent():
    s = decode_sample(_enc(sigma_h_m=0.5, sigma_v_m=0.8, sigma_vel_m_s=0.1, age_ms=100), 7.0)
    assert (s.sigma_h_m, s.sigma_v_m, s.sigma_vel_m_s, s.age_s) == (0.5, 0.8, 0.1, 0.1)
    assert s.sigmas() == (0.5, 0.8, 0.1) and s.vehicle_clock and s.t_us == 1000 and s.received == 7.0
    plain = decode_sample(_enc(), 0.0)
    assert plain.sigma_h_m is None and plain.age_s == 0.0 and plain.sigmas() == DEFAULT_SIGMA
    partial = decode_sample(_enc(sigma_v_m=2.0), 0.0)
    assert partial.sigmas() == (DEFAULT_SIGMA[0], 2.0, DEFAULT_SIGMA[2])
    assert plain.corr_time_s is None and decode_sample(_enc(corr_time_s=5), 0.0).corr_time_s == 5.0


@pytest.mark.parametrize(
    "kw, says",
    [
        ({"sigma_h_m": 0}, "sigma_h_m must be > 0"),
        ({"sigma_v_m": -1}, "sigma_v_m must be > 0"),
        ({"sigma_vel_m_s": "fast"}, "sigma_vel_m_s must be a finite number"),
        ({"sigma_h_m": 1e9}, "sigma_h_m must be > 0 and <= 1000"),
        ({"sigma_h_m": True}, "sigma_h_m must be a finite number"),
        ({"age_ms": -5}, "age_ms must be >= 0"),
        ({"age_ms": 60_000}, "age_ms must be >= 0 and <= 10000"),
        ({"corr_time_s": -1}, "corr_time_s must be >= 0"),
        ({"corr_time_s": 1e6}, "corr_time_s must be >= 0 and <= 3600"),
        ({"corr_time_s": "long"}, "corr_time_s must be a finite number"),
        ({"v": 2}, "format version v must be 1"),
        ({"pos_ned": None}, "pos_ned is missing"),
        ({"pos_ned": [1, 2]}, "pos_ned must be a list of 3 numbers"),
        ({"vel_ned": None}, "vel_ned is missing"),
        ({"vel_ned": [1, "x", 2]}, "vel_ned must hold numbers"),
        ({"t_us": -1}, "t_us must be an integer >= 0"),
        ({"t_us": 1.5}, "t_us must be an integer >= 0"),
    ],
)
def test_bad_fields_are_refused_with_one_line_naming_the_field(kw, says):
    with pytest.raises(SampleError, match=says) as e:
        decode_sample(_enc(**kw), 0.0)
    assert "\n" not in str(e.value)
    assert parse_sample(_enc(**kw), 0.0) is None


def test_non_finite_and_non_json_are_refused():
    with pytest.raises(SampleError, match="pos_ned must be finite"):
        decode_sample(b'{"v": 1, "pos_ned": [NaN, 0, 0], "vel_ned": [0, 0, 0]}', 0.0)
    with pytest.raises(SampleError, match="not UTF-8 JSON"):
        decode_sample(b"\xff\xfe", 0.0)
    with pytest.raises(SampleError, match="JSON object"):
        decode_sample(b"[1, 2]", 0.0)


def test_source_keeps_the_reason_of_the_last_invalid_datagram():
    url = f"udp://127.0.0.1:{free_udp_port()}"
    src = UdpPositionSource(url)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        tx.sendto(_enc(sigma_h_m=-1), ("127.0.0.1", int(url.rsplit(":", 1)[1])))
        tx.sendto(_enc(sigma_h_m=0.3), ("127.0.0.1", int(url.rsplit(":", 1)[1])))
        for _ in range(100):
            if src.poll() is not None:
                break
            time.sleep(0.01)
        assert src.invalid == 1 and "sigma_h_m must be > 0" in src.last_invalid
        assert src.latest is not None and src.latest.sigma_h_m == 0.3
    finally:
        tx.close()
        src.close()


def test_encoded_accuracy_round_trips():
    data = encode_sample(5, 2_000_000, [1, 2, 3], [0, 0, 1], (0.5, 0.8, 0.1, 100.0))
    s = decode_sample(data, 0.0)
    assert s.sigmas() == (0.5, 0.8, 0.1) and s.age_s == pytest.approx(0.1) and s.t_us == 2_000_000
    assert decode_sample(encode_sample(5, 1, [0, 0, 0], [0, 0, 0]), 0.0).sigma_h_m is None


def test_streaming_impairer_delivers_what_impair_source_gives_at_arrival():
    t = np.arange(0.0, 6.0, 0.01)
    pos = np.c_[t * 2.0, np.zeros_like(t), -t]
    vel = np.c_[np.full_like(t, 2.0), np.zeros_like(t), -np.ones_like(t)]
    q = preset("gps")
    batch = impair_source(t, pos, vel, q, seed=9)
    imp = SourceImpairer(q, seed=9)
    got = []
    for k in range(len(t)):
        for s in imp.push(float(t[k]), pos[k], vel[k]):
            assert s.t_arrival_s <= t[k] + 1e-9 < s.t_arrival_s + 0.01  # delivered at the first tick after
            got.append(s)
    assert len(got) == len([s for s in batch if s.t_arrival_s <= t[-1] + 1e-9])
    assert all(np.array_equal(a.pos_ned, b.pos_ned) for a, b in zip(got, batch, strict=False))
    with pytest.raises(Exception, match="must increase"):
        imp.push(1.0, pos[0], vel[0])


def test_side_channel_sends_impaired_samples_with_their_accuracy_and_time():
    port = free_udp_port()
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", port))
    rx.settimeout(2.0)
    side = SideChannel(f"udp://127.0.0.1:{port}", preset("gps"), seed=1)
    try:
        for k in range(40):  # 0.4 s at 100 Hz, vehicle still at 10 m up
            side.publish(k * 10_000, [0.0, 0.0, -10.0], [0.0, 0.0, 0.0])
        got = []
        rx.setblocking(False)
        while True:
            try:
                got.append(decode_sample(rx.recv(2048), 0.0))
            except BlockingIOError:
                break
        # measured at 0, 0.1, 0.2 (0.3 arrives at 0.4 s, after the last tick at 0.39)
        assert [s.t_us for s in got] == [0, 100_000, 200_000]
        assert all(s.sigmas() == (0.5, 0.8, 0.1) and s.age_s == pytest.approx(0.1) for s in got)
        assert all(s.corr_time_s == 5.0 for s in got)  # the preset's correlation time
        assert any(abs(s.pos[2] + 10.0) > 1e-3 for s in got)  # the error is there
        assert side.sent == 3
    finally:
        side.close()
        rx.close()
