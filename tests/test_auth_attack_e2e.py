"""End to end: an attacker without the key on the sim-device's TCP port while `st3m link --key` flies.

The sim-device runs provisioned with a key; the ground station flies the
transition over the pty with it. An attacker connected to the TCP port hears
the radio (it is given the ground station's uplink bytes as they are sent)
and injects, every 20 ms of wall time: unauthenticated ARM and full-throttle
COMMAND frames, frames with random tags, frames of this flight replayed (a
few hundred ms old), and frames recorded in an earlier flight against an
earlier boot of the device (another session). Required: 0 of them accepted,
the flight's metrics within the noise of the unattacked flight, and the
rejections counted in STATUS.
"""

from __future__ import annotations

import os
import random
import socket
import threading
import time
from pathlib import Path

import pytest

from st3m.control.factory import make_controller
from st3m.link.loop import GroundStation, LinkConfig
from st3m.link.port import LinkPort
from st3m.link.session import device_summary, free_udp_port
from st3m.planning.trajectories import load_trajectory
from st3m.protocol import Arm, Command, encode
from st3m.protocol.codec import Auth
from st3m.protocol.keys import new_key, write_key_file
from st3m.simdevice.launch import SimDeviceProcess

pytestmark = pytest.mark.slow


class _Tap:
    """The ground station's uplink as the attacker hears it: every frame written to the port."""

    def __init__(self) -> None:
        self.frames: list[tuple[float, bytes]] = []
        self.lock = threading.Lock()

    def hear(self, data: bytes) -> None:
        now = time.monotonic()
        with self.lock:
            for f in data.split(b"\x00"):
                if f:
                    self.frames.append((now, f + b"\x00"))


def _fly(tmp: Path, key: bytes, vehicle, tap: _Tap, attack=None):
    """One flight of the PID through the transition; returns (result, device summary, ground station)."""
    keyfile = write_key_file(tmp / f"k{len(list(tmp.iterdir()))}.key", key)
    udp = f"udp://127.0.0.1:{free_udp_port()}"
    truth = tmp / f"truth{time.monotonic_ns()}.jsonl"
    args = ["--speed", "max", "--side-channel", udp, "--seed", "3", "--trajectory", "transition",
            "--truth-log", str(truth), "--key", str(keyfile), "--tcp", "0"]  # fmt: skip
    orig_write = LinkPort.write

    def tapped(self, data: bytes) -> None:
        tap.hear(data)
        orig_write(self, data)

    with SimDeviceProcess(args) as dev:
        stop = threading.Event()
        th = None
        if attack is not None:
            th = threading.Thread(target=attack, args=(dev.ready["tcp"], stop), daemon=True)
            th.start()
        LinkPort.write = tapped  # type: ignore[method-assign]
        try:
            cfg = LinkConfig(port=dev.pty, position_source=udp, yes=True, status=False, key=key,
                             log=tmp / f"flight{time.monotonic_ns()}.jsonl")  # fmt: skip
            ctrl = make_controller("pid", vehicle)
            gs = GroundStation(cfg, vehicle, ctrl, load_trajectory("transition"))
            res = gs.run()
        finally:
            LinkPort.write = orig_write  # type: ignore[method-assign]
            stop.set()
            if th is not None:
                th.join(5)
        dev.stop()
    return res, device_summary(truth), gs


def test_attacker_without_the_key_changes_nothing(tmp_path, vehicle):
    key = new_key()
    earlier = _Tap()
    ref, ref_dev, _ = _fly(tmp_path, key, vehicle, earlier)  # unattacked; a recording of its session
    assert ref.reason == "finished" and ref_dev["firmware"]["auth_rejected"] == 0
    old_frames = [f for _, f in earlier.frames]
    assert len(old_frames) > 1000

    live = _Tap()
    sent = {"unauth": 0, "random_tag": 0, "replay": 0, "old_session": 0}
    rng = random.Random(7)

    def attack(url: str, stop: threading.Event) -> None:
        host, port = url.removeprefix("socket://").rsplit(":", 1)
        s = socket.create_connection((host, int(port)))
        s.setblocking(False)
        full = Command((1.0, 1.0, 1.0), (0.0, 0.0))
        try:
            while not stop.is_set():
                burst = [encode(Arm(1), rng.randrange(65536)), encode(full, rng.randrange(65536)),
                         encode(Arm(0), rng.randrange(65536))]  # fmt: skip
                sent["unauth"] += 3
                fake = Auth(os.urandom(32), rng.randrange(1, 2**32), rng.randrange(1, 2**32))
                burst.append(encode(full, rng.randrange(65536), fake))  # a tag of a key it guesses
                sent["random_tag"] += 1
                with live.lock:
                    heard = [f for t, f in live.frames if time.monotonic() - t > 0.3][-3:]
                burst += heard
                sent["replay"] += len(heard)
                burst += rng.sample(old_frames, 2)
                sent["old_session"] += 2
                try:
                    s.sendall(b"".join(burst))
                except (BlockingIOError, OSError):
                    pass
                try:
                    s.recv(65536)  # the downlink it also hears; drained
                except (BlockingIOError, OSError):
                    pass
                stop.wait(0.02)
        finally:
            s.close()

    res, dev, gs = _fly(tmp_path, key, vehicle, live, attack)
    fw = dev["firmware"]
    assert res.reason == "finished" and not res.crash
    assert sum(sent.values()) > 500
    # 0 attack frames applied: every COMMAND the device applied was one the station sent
    assert fw["commands_ok"] <= res.counters["commands_sent"]
    # each kind refused as what it is (a frame cut by a full socket buffer is a CRC/framing error instead)
    for counter, kind in (("auth_unauthenticated", "unauth"), ("auth_bad_tag", "random_tag"),
                          ("auth_replay", "replay"), ("auth_session", "old_session")):  # fmt: skip
        assert fw[counter] >= 0.9 * sent[kind] > 0, (counter, fw[counter], sent[kind])
    assert "second_sender" not in res.events
    # counted in STATUS, as the ground station received it
    st = gs.sup.last_status
    assert st is not None and 0.5 * fw["auth_rejected"] <= st.auth_rejected <= fw["auth_rejected"]
    # within the noise of the unattacked flight
    a, b = ref.metrics, res.metrics
    assert abs(a["pos_err_mean_m"] - b["pos_err_mean_m"]) < 0.05
    assert abs(a["pos_err_max_m"] - b["pos_err_max_m"]) < 0.15
    assert abs(a["pitch_max_abs_deg"] - b["pitch_max_abs_deg"]) < 3.0
    assert abs(a["rate_rms_rad_s"] - b["rate_rms_rad_s"]) < 0.025
    print(f"\nattack frames sent {sent}; device {fw}; ref {a}; attacked {b}; STATUS.auth_rejected "
          f"{st.auth_rejected}")  # fmt: skip
