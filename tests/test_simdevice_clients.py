"""The sim-device survives its clients, and powers on on the ground (issue 14, item 5).

* TCP: one client is the link at a time, the first to connect; clients that
  connect meanwhile are closed at once; any order of connecting and leaving
  leaves the device running (it used to die with EBADF in ``select`` when a
  second client replaced the first).
* A trajectory that starts in the air: the vehicle waits on the ground below
  the start, disarmed, instead of falling from there.
"""

from __future__ import annotations

import socket
import threading
import time

import numpy as np
import pytest

from st3m.errors import St3mError
from st3m.protocol import Decoder, Telemetry, encode
from st3m.protocol.messages import Arm
from st3m.simdevice import DeviceConfig, SimDevice, TcpPort
from st3m.simdevice.device import ground_start


def _connect(port: int) -> socket.socket:
    s = socket.create_connection(("127.0.0.1", port), timeout=2.0)
    s.settimeout(2.0)
    return s


def _closed_by_peer(s: socket.socket, timeout_s: float = 2.0) -> bool:
    """True if the peer closed ``s`` (EOF or reset) within ``timeout_s``; False if it still sends or waits."""
    s.settimeout(timeout_s)
    try:
        while True:
            b = s.recv(4096)
            if not b:
                return True
    except (ConnectionResetError, BrokenPipeError):
        return True
    except TimeoutError:
        return False


def _pump(port: TcpPort, seconds: float = 0.2) -> bytes:
    """Read the port for ``seconds`` (wall), as the device's loop does."""
    got = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        got.append(port.read())
        time.sleep(0.005)
    return b"".join(got)


def test_first_tcp_client_keeps_the_link_and_a_second_is_closed_at_once():
    port = TcpPort(0)
    try:
        a = _connect(port.port)
        _pump(port, 0.05)
        assert port.connected and port.clients_served == 1
        b = _connect(port.port)
        _pump(port, 0.05)
        assert _closed_by_peer(b, 1.0)  # refused: it reads end-of-file at once
        assert port.clients_refused == 1
        a.sendall(b"from-a\x00")
        assert _pump(port) == b"from-a\x00"
        port.write(b"to-a")
        assert a.recv(16) == b"to-a"
        a.close()  # the first leaves: the next to connect gets the link
        _pump(port, 0.05)
        assert not port.connected
        c = _connect(port.port)
        _pump(port, 0.05)
        c.sendall(b"from-c\x00")
        assert _pump(port) == b"from-c\x00"
        assert port.clients_served == 2
        c.close()
        b.close()
    finally:
        port.close()


@pytest.mark.parametrize(
    "script",
    [
        # (action, client): "c" connect, "x" close, "k" reset (SO_LINGER 0: RST instead of FIN)
        [("c", 0), ("c", 1), ("x", 0), ("c", 2), ("x", 1), ("x", 2)],
        [("c", 0), ("c", 1), ("x", 1), ("x", 0), ("c", 2), ("c", 3), ("x", 3), ("x", 2)],
        [("c", 0), ("k", 0), ("c", 1), ("c", 2), ("k", 1), ("k", 2), ("c", 3), ("x", 3)],
        [("c", 0), ("c", 1), ("c", 2), ("c", 3), ("x", 0), ("x", 1), ("x", 2), ("x", 3), ("c", 4)],
    ],
    ids=["replace", "second-leaves-first", "resets", "crowd"],
)
def test_device_runs_on_whatever_tcp_clients_do(vehicle, script):
    """The device idles in ``select`` between ticks (speed 4): clients come and go under it."""
    tcp = TcpPort(0)
    dev = SimDevice(vehicle, DeviceConfig(speed=4.0, duration_s=30.0, imu_noise=False), [tcp])
    dev.tick(1000)  # compiles the physics kernels (numba) before the clock matters
    stop = threading.Event()
    out: dict = {}

    def run() -> None:
        try:
            out["summary"] = dev.run(stop)
        except BaseException as exc:  # noqa: BLE001 - the test reports what killed the device
            out["error"] = exc

    th = threading.Thread(target=run, daemon=True)
    th.start()
    clients: dict[int, socket.socket] = {}
    link_owner_sent: list[int] = []
    try:
        for action, k in script:
            if action == "c":
                clients[k] = _connect(tcp.port)
                clients[k].sendall(b"\x00")  # an empty run: ignored by the firmware
            else:
                s = clients.pop(k)
                if action == "k":
                    s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, b"\x01\x00\x00\x00\x00\x00\x00\x00")
                s.close()
            time.sleep(0.15)
            assert th.is_alive(), out.get("error")
        # whoever holds the link now gets TELEMETRY
        if clients:
            for k, s in clients.items():
                s.settimeout(0.5)
                try:
                    if s.recv(4096):
                        link_owner_sent.append(k)
                except (TimeoutError, ConnectionResetError):
                    pass
        t_before = dev.t_us
        time.sleep(0.3)
        assert th.is_alive(), out.get("error")
        assert dev.t_us > t_before  # still ticking
    finally:
        stop.set()
        th.join(10.0)
        for s in clients.values():
            s.close()
    assert "error" not in out, out.get("error")
    assert out["summary"]["t_us"] > 0
    if clients:
        assert len(link_owner_sent) == 1  # exactly one client is the link
    n_connects = sum(1 for a, _ in script if a == "c")
    assert tcp.clients_served + tcp.clients_refused == n_connects


def test_armed_link_client_is_not_displaced_by_a_second(vehicle):
    """A second client cannot reach the firmware while the first holds the link."""
    tcp = TcpPort(0)
    dev = SimDevice(vehicle, DeviceConfig(speed=np.inf, imu_noise=False), [tcp])
    try:
        a = _connect(tcp.port)
        t = 0
        for _ in range(20):
            t += 1000
            dev.tick(t)
        b = _connect(tcp.port)
        for _ in range(20):
            t += 1000
            dev.tick(t)
        assert _closed_by_peer(b, 1.0)
        b.close()
        dec = Decoder()
        a.settimeout(1.0)
        msgs = [d.message for d in dec.feed(a.recv(65536))]
        assert any(isinstance(m, Telemetry) for m in msgs)
        a.sendall(encode(Arm(1), 0))  # reaches the firmware (refused: no COMMAND yet, but counted)
        for _ in range(5):
            t += 1000
            dev.tick(t)
        assert dev.core.counters().frames_ok == 1
        a.close()
    finally:
        dev.close()


def test_ground_start_is_below_the_start():
    assert ground_start((3.0, -2.0, -10.0)) == (3.0, -2.0, 0.0)
    assert ground_start((0.0, 0.0, 0.0)) == (0.0, 0.0, 0.0)
    with pytest.raises(St3mError, match="finite"):
        ground_start((0.0, float("nan"), -1.0))


def test_a_start_in_the_air_waits_on_the_ground_disarmed(vehicle, tmp_path):
    """``--trajectory steps`` starts at 10 m: the vehicle rests on the ground below it, it does not fall."""
    from st3m.planning.trajectories import load_trajectory

    steps = load_trajectory("steps")
    assert steps.start[2] < -5.0  # the premise: this trajectory starts in the air
    truth = tmp_path / "truth.jsonl"
    dev = SimDevice(vehicle, DeviceConfig(speed=np.inf, duration_s=3.0, imu_noise=False), [],
                    truth_log=truth, start=tuple(steps.start))  # fmt: skip
    summary = dev.run()
    assert summary["state"] == "DISARMED"
    p, v = dev.world.position_velocity()
    gear = vehicle.geometry.gear_height_m
    assert np.allclose(p[:2], steps.start[:2]) and abs(p[2] + gear) < 0.01
    assert np.linalg.norm(v) < 0.01  # at rest at the end
    import json

    recs = [json.loads(line) for line in truth.open()]
    placed = next(r for r in recs if r["k"] == "event" and r["what"] == "placed")
    assert placed["requested"] == pytest.approx(list(steps.start)) and placed["pos"][2] == 0.0
    speeds = [np.linalg.norm(r["vel"]) for r in recs if r["k"] == "tel"]
    assert max(speeds) < 0.1  # the gear settling (about 1 mm of sag); a fall from 10 m hits at 14 m/s


def test_sim_device_cli_says_where_an_air_start_waits(capsys):
    from st3m.cli.main import main

    main(["sim-device", "--trajectory", "steps", "--speed", "max", "--duration", "0.2"])
    out = capsys.readouterr().out
    assert "waits on the ground below its start" in out and "10.0 m up" in out
