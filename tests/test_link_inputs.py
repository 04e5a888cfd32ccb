"""The ground station and the sim-device on bad input: clear errors, honest timestamps, reported garbage.

Fast tests: a fake vehicle on a pty (frames or garbage written by the test), a
UDP socket, the CLI on arguments it must refuse. No simulator.
"""

from __future__ import annotations

import io
import os
import socket
import threading
import time
import tty
from pathlib import Path

import pytest

from st3m.cli.main import main
from st3m.control.factory import make_controller
from st3m.errors import St3mError
from st3m.link import supervisor as st3m_supervisor
from st3m.link.log import LogWriter, read_log
from st3m.link.loop import GroundStation, LinkConfig, LinkResult
from st3m.link.position import UdpPositionSource
from st3m.link.status import StatusLine
from st3m.planning.trajectories import load_trajectory
from st3m.protocol import Command, Decoder, Telemetry, encode
from st3m.simdevice.launch import free_udp_port
from st3m.simdevice.sidechannel import encode_sample


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


class _Lines(io.StringIO):
    def isatty(self) -> bool:
        return False


class FakeVehicle:
    """The far end of a pty: writes ``frame(i)`` every 10 ms and decodes what the ground station sends."""

    def __init__(self, frame) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)
        os.set_blocking(master, False)
        self.master, self.slave, self.path = master, slave, os.ttyname(slave)
        self.frame = frame
        self.received: list = []
        self._dec = Decoder()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        i = 0
        while not self._stop.wait(0.01):
            try:
                os.write(self.master, self.frame(i))
            except (BlockingIOError, OSError):
                pass
            i += 1
            try:
                data = os.read(self.master, 4096)
            except (BlockingIOError, OSError):
                continue
            self.received += [d.message for d in self._dec.feed(data)]

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2)
        os.close(self.master)
        os.close(self.slave)


def _telemetry(i: int, state: int) -> bytes:
    tel = Telemetry(10_000 * i, (0.0, 0.0, -9.81), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), 0, state, 0)
    return encode(tel, i & 0xFFFF)


def _station(port: str, vehicle, stream=None, **kw) -> GroundStation:
    cfg = LinkConfig(port=port, position_source=f"udp://127.0.0.1:{free_udp_port()}", yes=True, **kw)
    traj = load_trajectory("transition")
    return GroundStation(cfg, vehicle, make_controller("pid", vehicle), traj, status=StatusLine(True, stream))


@pytest.mark.parametrize("state", [1, 2, 3])
def test_a_vehicle_not_disarmed_at_connect_gets_nothing(state, vehicle, tmp_path):
    fake = FakeVehicle(lambda i: _telemetry(i, state))
    try:
        gs = _station(fake.path, vehicle, _Lines(), log=tmp_path / "f.jsonl")
        guard = threading.Timer(3.0, gs.request_stop)
        guard.start()
        try:
            with pytest.raises(St3mError, match="will not take over a vehicle it did not arm") as err:
                gs.run()
        finally:
            guard.cancel()
        time.sleep(0.1)
    finally:
        fake.close()
    name = {1: "ARMED", 2: "FAILSAFE_HOLD", 3: "FAILSAFE_DESCEND"}[state]
    assert name in str(err.value)
    assert fake.received == []  # not one COMMAND, not one ARM


def test_a_disarmed_vehicle_gets_idle_commands(vehicle):
    # the same fake, DISARMED: the ground station does answer (the test above can fail)
    fake = FakeVehicle(lambda i: _telemetry(i, 0))
    try:
        gs = _station(fake.path, vehicle, _Lines())
        threading.Timer(0.5, gs.request_stop).start()
        res = gs.run()
    finally:
        fake.close()
    assert res.reason == "interrupted"
    cmds = [m for m in fake.received if isinstance(m, Command)]
    assert cmds and all(c.throttle == (0.0, 0.0, 0.0) for c in cmds)


def test_garbage_on_the_port_is_reported(vehicle):
    # bytes keep arriving, none of them a valid frame: a wrong baud rate or the wrong device
    junk = bytes(range(1, 250)) * 2 + b"\x00"
    fake = FakeVehicle(lambda i: junk)
    out = _Lines()
    try:
        gs = _station(fake.path, vehicle, out)
        threading.Timer(1.5, gs.request_stop).start()
        res = gs.run()
    finally:
        fake.close()
    assert res.reason == "interrupted"
    assert "silent" in res.events
    text = out.getvalue()
    assert "no valid telemetry for 0.5 s" in text and "wrong baud rate or port?" in text, text
    n = res.counters["rx_crc_errors"] + res.counters["rx_framing_errors"]
    assert n > 0


def test_position_age_counts_from_arrival_not_from_poll():
    port = free_udp_port()
    src = UdpPositionSource(f"udp://127.0.0.1:{port}")
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            tx.sendto(encode_sample(1, 0, [0.0, 0.0, -1.0], [0.0, 0.0, 0.0]), ("127.0.0.1", port))
            t_sent = time.monotonic()
        wait = 0.3
        time.sleep(wait)
        s = src.poll()
        age = src.age_s()
        waited = time.monotonic() - t_sent
    finally:
        src.close()
    assert s is not None and s.pos[2] == -1.0
    assert age >= wait - 1e-3, age  # it sat in the socket buffer for the whole wait
    assert age <= waited + 0.05, (age, waited)


def test_status_text_on_a_terminal_is_printed_as_text():
    out = _Tty()
    st = StatusLine(True, out)
    st.event("controller output [nan, nan, 0.5, 0.1, 0.1] is not a valid command")
    st.event("a path [/tmp/x] and [bold]")
    st.show("FLY [nan] m")
    st.close()
    text = out.getvalue()
    assert "[nan, nan, 0.5, 0.1, 0.1]" in text
    assert "[/tmp/x] and [bold]" in text
    assert "FLY [nan] m" in text


def test_vanished_port_writes_the_log_end(vehicle, tmp_path):
    log = tmp_path / "f.jsonl"
    gs = _station(str(tmp_path / "nothing"), vehicle, _Lines(), log=log, connect_timeout_s=0.2)
    with pytest.raises(St3mError, match="cannot open"):
        gs.run()
    recs = read_log(log)
    assert [r["k"] for r in recs] == ["meta", "end"]
    assert recs[-1]["reason"] == "error" and "cannot open" in recs[-1]["error"]


def test_log_writer_reports_a_write_error_once(tmp_path):
    got = []
    w = LogWriter("/dev/full", on_error=got.append)  # every flush fails: ENOSPC
    for i in range(5):
        w.write("tick", i=i, pad="x" * 30_000)
        w.flush()
    w.close()
    assert len(got) == 1 and "/dev/full" in got[0] and "No space left" in got[0], got
    assert w.failed


@pytest.mark.parametrize(
    "argv, says",
    [
        (["--latency-ms", "nan"], "--latency-ms"),
        (["--latency-ms", "inf"], "--latency-ms"),
        (["--latency-ms", "-1"], "--latency-ms"),
        (["--cut-at", "nan"], "--cut-at"),
        (["--cut-at", "1", "--cut-for", "nan"], "--cut-for"),
        (["--tcp", "70000"], "--tcp"),
        (["--tcp", "-1"], "--tcp"),
        (["--side-channel", "udp://127.0.0.1:99999"], "udp://HOST:PORT"),
        (["--side-channel", "udp://127.0.0.1:0"], "udp://HOST:PORT"),
        (["--source", "radar", "--side-channel", "udp://127.0.0.1:14999"], "--source is one of truth, gps"),
        (["--source", "gps"], "give --side-channel"),
        (["--onboard-controller", "ppo"], "--onboard-controller is one of st3m, track, pid"),
    ],
)
def test_sim_device_refuses_bad_options(argv, says, capsys):
    rc = main(["sim-device", "--duration", "0.01", *argv])  # --duration: were it accepted, it ends
    err = capsys.readouterr().err
    assert rc == 2, err
    assert says in err and "Traceback" not in err


@pytest.mark.parametrize(
    "argv, says",
    [
        (["--position-source", "udp://127.0.0.1:99999"], "udp://HOST:PORT"),
        (["--log", "/proc/no-such/dir/f.jsonl"], "cannot write the flight log"),
        (["--attitude", "sideways"], "--attitude"),
    ],
)
def test_link_refuses_bad_options(argv, says, capsys, tmp_path):
    rc = main(["link", "--port", str(tmp_path / "none"), "--controller", "pid", "--yes", *argv])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert says in err


def test_link_attitude_option_reaches_the_ground_station(monkeypatch, tmp_path):
    import st3m.link

    seen = {}

    class Fake:
        def __init__(self, cfg, *a, **kw):
            seen["attitude"] = cfg.attitude

        def run(self):
            return LinkResult("finished", None, {}, {}, None)

    monkeypatch.setattr(st3m.link, "GroundStation", Fake)
    for att in ("onboard", "aided"):
        assert main(["link", "--port", str(tmp_path / "p"), "--controller", "pid", "--attitude", att]) == 0
        assert seen["attitude"] == att
    assert main(["link", "--port", str(tmp_path / "p"), "--controller", "pid"]) == 0
    assert seen["attitude"] == "aided"  # the documented default


def test_log_path_in_a_missing_directory_is_created(tmp_path):
    w = LogWriter(Path(tmp_path / "a" / "b" / "f.jsonl"))
    w.write("meta", x=1)
    w.close()
    assert (tmp_path / "a" / "b" / "f.jsonl").read_text().startswith('{"k":"meta"')


def test_sigterm_is_an_interrupt_and_the_handlers_are_restored(vehicle):
    import signal

    before = signal.getsignal(signal.SIGTERM)
    fake = FakeVehicle(lambda i: _telemetry(i, 0))
    try:
        gs = _station(fake.path, vehicle, _Lines())

        def term() -> None:
            while gs.counters["telemetry"] < 5:
                time.sleep(0.01)
            os.kill(os.getpid(), signal.SIGTERM)  # while run() has its handler installed

        threading.Thread(target=term, daemon=True).start()
        guard = threading.Timer(10.0, gs.request_stop)
        guard.start()
        try:
            res = gs.run()
        finally:
            guard.cancel()
    finally:
        fake.close()
    assert res.reason == "interrupted"
    assert signal.getsignal(signal.SIGTERM) is before


def test_unknown_operator_words_are_reported_not_acted_on(vehicle):
    out = _Lines()
    gs = _station("/nonexistent", vehicle, out)
    gs.operator("lnad")
    gs.operator("")
    gs.operator(" KILL \n")
    assert "unknown command 'lnad': type 'land' or 'kill'" in out.getvalue()
    assert list(gs._ops) == [st3m_supervisor.Operator.KILL]
