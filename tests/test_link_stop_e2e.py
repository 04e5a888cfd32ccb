"""How a flight ends, end to end: ``st3m link`` (or the GroundStation) against ``st3m sim-device``.

* Ctrl-C mid-cruise: the ground station lands the vehicle (its controller
  flying a landing reference), upright and gently, and DISARMs it on the
  ground: ARMED -> DISARMED with no failsafe between.
* Ctrl-C twice: the ground station stops commanding and never sends ARM(0):
  the firmware's failsafe (hold, descend, disarm) ends the flight.
* A trajectory that ends in the air: the vehicle holds at its last point
  until the operator says ``land``.
* Pre-arm checks against a real device: far from the start, moving, a stale
  position source: never armed, with the reason.
"""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from st3m.control.factory import make_controller
from st3m.link.land_bench import truth_touchdown
from st3m.link.log import read_log
from st3m.link.loop import GroundStation, LinkConfig
from st3m.link.supervisor import Phase
from st3m.planning.trajectories import Trajectory, load_trajectory
from st3m.simdevice.launch import SimDeviceProcess, free_udp_port

pytestmark = pytest.mark.slow


def _records(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.open() if line.strip()]


def _states(truth: list[dict]) -> list[dict]:
    return [r for r in truth if r["k"] == "event" and r["what"] == "state"]


class _LogTail:
    """The new whole lines of a growing flight log."""

    def __init__(self, path: Path) -> None:
        self.path, self.seen = path, 0

    def ticks(self) -> list[dict]:
        if not self.path.is_file():
            return []
        with open(self.path, "rb") as f:
            f.seek(self.seen)
            chunk = f.read()
        done = chunk.rfind(b"\n") + 1
        self.seen += done
        return [json.loads(x) for x in chunk[:done].decode().splitlines() if x.startswith('{"k":"tick"')]


def _wait_tick(tail: _LogTail, proc: subprocess.Popen, cond, timeout_s: float = 180.0) -> dict:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.05)
        for t in tail.ticks():
            if cond(t):
                return t
    out = proc.communicate(timeout=5)[0] if proc.poll() is not None else "still running"
    raise AssertionError(f"condition not met within {timeout_s} s: {out}")


def _link(dev: SimDeviceProcess, udp: str, log: Path, *extra: str) -> subprocess.Popen:
    cmd = [
        sys.executable,
        "-m",
        "st3m.cli.main",
        "link",
        "--port",
        dev.pty,
        "--controller",
        "pid",
        "--position-source",
        udp,
        "--yes",
        "--quiet",
        "--log",
        str(log),
        *extra,
    ]
    # a terminal's Ctrl-C: SIGINT at its default disposition in the child, even when this test
    # runs in a background job (whose children inherit SIGINT ignored)
    return subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )


def _cruising(t: dict) -> bool:
    return t["t"] > 16.0 and t["vel"][0] > 8.0 and -t["pos"][2] > 8.0


def test_ctrl_c_mid_cruise_lands_upright_and_disarms(vehicle, tmp_path):
    udp = f"udp://127.0.0.1:{free_udp_port()}"
    truth_p, log = tmp_path / "truth.jsonl", tmp_path / "flight.jsonl"
    with SimDeviceProcess(["--speed", "max", "--side-channel", udp, "--truth-log", str(truth_p)]) as dev:
        gs = _link(dev, udp, log)
        at = _wait_tick(_LogTail(log), gs, _cruising)
        gs.send_signal(signal.SIGINT)
        out, _ = gs.communicate(timeout=240)
        time.sleep(0.3)
        dev.stop()
    assert gs.returncode == 130, out
    recs = read_log(log)
    said = " ".join(r["msg"] for r in recs if r["k"] == "event")
    assert "LANDING HERE" in said and "Ctrl-C again" in said and "kill" in said
    truth = _records(truth_p)
    t_int = at["t_us"]
    states = _states(truth)
    after = [s["state"] for s in states if s["t_us"] >= t_int]
    # the ground station's DISARM after its landing: no failsafe, no DISARM in the air
    assert after == ["DISARMED"], states
    assert states[-1]["previous"] == "ARMED"
    td = truth_touchdown(truth, vehicle.geometry.gear_height_m, t_int)
    assert td["vz"] is not None and td["vz"] <= 1.5, td
    assert td["upright"] and td["final_state"] == "DISARMED"
    disarmed = next(r for r in truth if r["k"] == "tel" and r["t_us"] >= states[-1]["t_us"])
    assert -disarmed["pos"][2] < vehicle.geometry.gear_height_m + 0.15  # on its gear when disarmed
    arm0 = [r for r in recs if r["k"] == "cmd" and r["type"] == "arm" and r["values"] == [0]]
    land = [r for r in recs if r["k"] == "tick" and r.get("phase") == "land"]
    assert land and arm0 and arm0[0]["w"] > land[-1]["w"] - 1.0  # ARM(0) only at the end of the landing
    end = recs[-1]
    assert end["k"] == "end" and end["reason"] == "interrupted" and end["crash"] == ""
    assert end["touchdown_m_s"] <= 1.5 and end["metrics"]["crashed"] is False


def test_double_ctrl_c_stops_commanding_and_never_disarms(vehicle, tmp_path):
    udp = f"udp://127.0.0.1:{free_udp_port()}"
    truth_p, log = tmp_path / "truth.jsonl", tmp_path / "flight.jsonl"
    with SimDeviceProcess(["--speed", "max", "--side-channel", udp, "--truth-log", str(truth_p)]) as dev:
        gs = _link(dev, udp, log)
        tail = _LogTail(log)
        _wait_tick(tail, gs, _cruising)
        gs.send_signal(signal.SIGINT)
        second = _wait_tick(tail, gs, lambda t: t.get("phase") == "land" and t["vel"][0] < 6.0)
        gs.send_signal(signal.SIGINT)
        out, _ = gs.communicate(timeout=240)  # it watches the failsafe land, then ends
        time.sleep(0.3)
        dev.stop()
    assert gs.returncode == 130, out
    recs = read_log(log)
    assert "stopped commanding" in " ".join(r["msg"] for r in recs if r["k"] == "event")
    assert not [r for r in recs if r["k"] == "cmd" and r["type"] == "arm" and r["values"] == [0]]
    stop = next(r for r in recs if r["k"] == "event" and r["what"] == "stopped_commanding")
    ticks = [r for r in recs if r["k"] == "tick"]
    late = [r for r in ticks if r["w"] > stop["w"]]
    assert late and all(r["cmd"] is None for r in late)  # watched, not commanded
    last_cmd_us = max(r["t_us"] for r in ticks if r["cmd"] is not None)
    assert last_cmd_us >= second["t_us"]
    truth = _records(truth_p)
    states = [s for s in _states(truth) if s["t_us"] >= last_cmd_us]
    assert [s["state"] for s in states][:3] == ["FAILSAFE_HOLD", "FAILSAFE_DESCEND", "DISARMED"], states
    hold = next(r for r in truth if r["k"] == "tel" and r["t_us"] >= states[0]["t_us"])
    assert -hold["pos"][2] > 3.0  # the failsafe took over in the air: the station did not cut the motors


def _ticks_between(recs, t0, t1):
    return [r for r in recs if r["k"] == "tick" and t0 <= r["t"] <= t1]


def test_a_trajectory_ending_in_the_air_holds_until_land(vehicle, tmp_path):
    csv = tmp_path / "up.csv"
    csv.write_text("t,x,y,z\n0,0,0,0\n6,0,0,-4\n12,3,0,-4\n")
    traj = load_trajectory(str(csv))
    udp = f"udp://127.0.0.1:{free_udp_port()}"
    truth_p, log = tmp_path / "truth.jsonl", tmp_path / "flight.jsonl"
    hold_for = 8.0
    seen: dict = {}
    with SimDeviceProcess(
        ["--speed", "max", "--side-channel", udp, "--truth-log", str(truth_p), "--trajectory", str(csv)]
    ) as dev:
        cfg = LinkConfig(port=dev.pty, position_source=udp, status=False, log=log)
        gs = GroundStation(cfg, vehicle, make_controller("pid", vehicle), traj, confirm=lambda: True)

        def operator() -> None:
            while gs.phase is not Phase.HOLD and gs.phase is not Phase.DONE:
                time.sleep(0.01)
            seen["hold_t"] = gs.sup.flight_t
            while gs.sup.flight_t < seen["hold_t"] + hold_for and gs.phase is Phase.HOLD:
                time.sleep(0.01)
            seen["phase"] = gs.phase
            gs.operator("land")

        th = threading.Thread(target=operator, daemon=True)
        th.start()
        res = gs.run()
        th.join(5)
        dev.stop()
    assert seen["phase"] is Phase.HOLD, seen  # still holding 8 s after the end: not coasting, not landing
    assert res.reason == "finished", res.events
    assert res.events.index("hold") < res.events.index("landing") < res.events.index("disarmed")
    recs = read_log(log)
    held = _ticks_between(recs, seen["hold_t"] + 1.0, seen["hold_t"] + hold_for)
    assert held and all(t["cmd"] is not None for t in held)
    err = max(np.linalg.norm(np.array(t["pos"]) - traj.end) for t in held)
    assert err < 0.5, err
    truth = _records(truth_p)
    names = [s["state"] for s in _states(truth)]
    assert not [s for s in names if s.startswith("FAILSAFE")], names
    assert names[-2:] == ["ARMED", "DISARMED"]
    assert res.touchdown_m_s is not None and res.touchdown_m_s <= 1.5 and not res.crash


class _Positions:
    """A position source of the test's own at 100 Hz: no clock, or the vehicle's stuck at ``t_us``."""

    def __init__(self, port: int, pos, vel, t_us: int | None = None) -> None:
        self.port, self.pos, self.vel, self.t_us = port, list(pos), list(vel), t_us
        self.stop = threading.Event()
        self.th = threading.Thread(target=self._run, daemon=True)
        self.th.start()

    def _run(self) -> None:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            i = 0
            while not self.stop.wait(0.01):
                d = {"v": 1, "seq": i, "pos_ned": self.pos, "vel_ned": self.vel}
                if self.t_us is not None:  # stamped on the vehicle clock, stuck at t_us
                    d.update(t_us=self.t_us, clock="vehicle")
                s.sendto(json.dumps(d).encode(), ("127.0.0.1", self.port))
                i += 1

    def close(self) -> None:
        self.stop.set()
        self.th.join(2)


@pytest.mark.parametrize("case", ["far", "moving", "stale", "missing"])
def test_arming_is_refused_with_the_reason(case, vehicle, tmp_path):
    gear = vehicle.geometry.gear_height_m
    traj = load_trajectory("transition")
    if case == "far":  # the device's vehicle rests at the transition's start, 5 m from this one's
        traj = Trajectory("far", traj.t, traj.pos + np.array([5.0, 0.0, 0.0]), start_on_ground=True)
    port = free_udp_port()
    udp = f"udp://127.0.0.1:{port}"
    says = {
        "far": "5.00 m from the trajectory's start",
        "moving": "moving at 0.80 m/s",
        "stale": "ms from the telemetry (vehicle clock",
        "missing": "no position sample from",
    }[case]
    truth_p, log = tmp_path / "truth.jsonl", tmp_path / "flight.jsonl"
    side = udp if case == "far" else f"udp://127.0.0.1:{free_udp_port()}"  # else: not to the station
    with SimDeviceProcess(["--speed", "1", "--side-channel", side, "--truth-log", str(truth_p)]) as dev:
        src = None
        if case == "moving":
            src = _Positions(port, [0.0, 0.0, -gear], [0.8, 0.0, 0.0])
        elif case == "stale":
            src = _Positions(port, [0.0, 0.0, -gear], [0.0, 0.0, 0.0], t_us=1000)  # a source stuck at 1 ms
        cfg = LinkConfig(port=dev.pty, position_source=udp, yes=True, status=False, log=log)
        gs = GroundStation(cfg, vehicle, make_controller("pid", vehicle), traj)
        guard = threading.Timer(4.0, gs.request_stop)
        guard.start()
        try:
            res = gs.run()
        finally:
            guard.cancel()
            if src is not None:
                src.close()
        dev.stop()
    assert res.reason == "interrupted" and "armed" not in res.events
    recs = read_log(log)
    assert not [r for r in recs if r["k"] == "cmd" and r["type"] == "arm"]  # never asked to arm
    msgs = [r["msg"] for r in recs if r["k"] == "event" and r["what"] == "prearm"]
    assert any(says in m for m in msgs), msgs
    assert "ARMED" not in [s["state"] for s in _states(_records(truth_p))]
