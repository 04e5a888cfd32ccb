"""The ground station never drops a vehicle: what it does when it cannot (or must not) command one.

End to end against ``st3m sim-device`` (the firmware core in the simulator):

* a ground station restarted while the vehicle is in failsafe sends it nothing
  (it would otherwise recover it to ARMED at the idle command's zero throttle);
* a controller that fails in the air, or any unexpected error, stops the
  commands, so the firmware's hold / descend / land runs, instead of ARM(0);
* a flight log that cannot be written any more is reported once and the flight goes on.
"""

from __future__ import annotations

import errno
import json
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from st3m.control.factory import make_controller
from st3m.errors import St3mError
from st3m.link.log import read_log
from st3m.link.loop import GroundStation, LinkConfig
from st3m.link.session import fly_sim
from st3m.planning.trajectories import load_trajectory
from st3m.simdevice.launch import SimDeviceProcess, free_udp_port

pytestmark = pytest.mark.slow  # end-to-end flights through the sim-device and the ground station

FLY_ALT_M = 5.0  # "in the air": well above the gear and the land detector's band


@pytest.fixture(scope="module")
def transition():
    return load_trajectory("transition")


def _records(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.open() if line.strip()]


def _states(truth: list[dict]) -> list[dict]:
    return [r for r in truth if r["k"] == "event" and r["what"] == "state"]


def _alt_at(truth: list[dict], t_us: int) -> float:
    tel = next(r for r in truth if r["k"] == "tel" and r["t_us"] >= t_us)
    return -tel["pos"][2]


class _Faulty:
    """A controller that flies like ``inner`` and then, from the first tick in the air, fails.

    ``how`` = "nan": returns NaN commands; "raise": raises RuntimeError (a bug).
    """

    def __init__(self, inner, how: str) -> None:
        self.inner, self.how = inner, how
        self.name, self.dt, self.planner = inner.name, inner.dt, inner.planner
        self.failed_at_alt: float | None = None

    def reset(self, n: int) -> None:
        self.inner.reset(n)

    def command(self, state, targets) -> np.ndarray:
        c = self.inner.command(state, targets)
        alt = -float(state.pos[0, 2])
        if self.failed_at_alt is None and alt > 8.0:
            self.failed_at_alt = alt
        if self.failed_at_alt is not None:
            if self.how == "raise":
                raise RuntimeError("simulated bug in the controller")
            return np.full_like(c, np.nan)
        return c


def _wait_flying(log: Path, proc: subprocess.Popen, alt_m: float, timeout_s: float = 90.0) -> None:
    """Wait until the flight log of ``st3m link`` (``proc``) shows the vehicle above ``alt_m``."""
    deadline = time.monotonic() + timeout_s
    seen = 0
    while time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.1)
        if not log.is_file():
            continue
        with open(log, "rb") as f:
            f.seek(seen)
            chunk = f.read()
        done = chunk.rfind(b"\n") + 1
        seen += done
        ticks = [json.loads(x) for x in chunk[:done].decode().splitlines() if x.startswith('{"k":"tick"')]
        if ticks and -ticks[-1]["pos"][2] > alt_m:
            return
    out = proc.communicate(timeout=5)[0] if proc.poll() is not None else "still running"
    raise AssertionError(f"not above {alt_m} m within {timeout_s} s: {out}")


def _wait_state(truth: Path, state: str, timeout_s: float = 30.0) -> None:
    """Wait until the sim-device's truth log (state events are flushed at once) records ``state``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if truth.is_file() and f'"state":"{state}"' in truth.read_text():
            return
        time.sleep(0.02)
    raise AssertionError(f"the vehicle never reached {state}")


def _wait_disarmed_after(truth: Path, state: str, timeout_s: float) -> None:
    """Wait until the truth log records DISARMED after ``state`` (a loaded machine runs the device slowly)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        text = truth.read_text() if truth.is_file() else ""
        i = text.find(f'"state":"{state}"')
        if i >= 0 and '"state":"DISARMED"' in text[i:]:
            return
        time.sleep(0.05)
    raise AssertionError(f"the vehicle was not DISARMED after {state} within {timeout_s} s")


def test_restarted_station_does_not_take_over_a_vehicle_in_failsafe(vehicle, transition, tmp_path):
    udp = f"udp://127.0.0.1:{free_udp_port()}"
    truth_p, log1, log2 = tmp_path / "truth.jsonl", tmp_path / "first.jsonl", tmp_path / "second.jsonl"
    with SimDeviceProcess(["--speed", "2", "--side-channel", udp, "--truth-log", str(truth_p)]) as dev:
        cmd = [sys.executable, "-m", "st3m.cli.main", "link", "--port", dev.pty, "--controller", "pid",
               "--position-source", udp, "--yes", "--quiet", "--log", str(log1)]  # fmt: skip
        first = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            _wait_flying(log1, first, FLY_ALT_M)
        finally:
            first.kill()  # kill -9: no DISARM, no goodbye; the vehicle fails safe on its own
            first.communicate(timeout=10)
        _wait_state(truth_p, "FAILSAFE_HOLD")
        cfg = LinkConfig(port=dev.pty, position_source=udp, yes=True, status=False, log=log2)
        second = GroundStation(cfg, vehicle, make_controller("pid", vehicle), transition)
        guard = threading.Timer(8.0, second.request_stop)  # before the fix it commanded on and on
        guard.start()
        try:
            with pytest.raises(St3mError, match="did not arm") as err:
                second.run()
        finally:
            guard.cancel()
        time.sleep(1.5)  # 3 s of simulation: the failsafe holds, then descends
        dev.stop()
    assert "FAILSAFE" in str(err.value)
    truth = _records(truth_p)
    states = _states(truth)
    hold = next(i for i, r in enumerate(states) if r["state"] == "FAILSAFE_HOLD")
    # the vehicle's own failsafe, never recovered to ARMED by the second ground station
    assert [r["state"] for r in states[hold:]][:2] == ["FAILSAFE_HOLD", "FAILSAFE_DESCEND"], states
    assert "ARMED" not in [r["state"] for r in states[hold:]], states
    # it sent nothing, and its flight log says why it ended
    recs = read_log(log2)
    assert not [r for r in recs if r["k"] in ("cmd", "tick")]
    assert recs[-1]["k"] == "end" and recs[-1]["counters"]["commands_sent"] == 0
    assert recs[-1]["reason"] == "error" and "did not arm" in recs[-1]["error"]


@pytest.mark.parametrize("how", ["nan", "raise"])
def test_controller_failure_in_the_air_lets_the_failsafe_land(how, vehicle, transition, tmp_path):
    # speed 25: once the ground station stops answering, the device runs the failsafe at 25x real time
    ctrl = _Faulty(make_controller("pid", vehicle), how)
    udp = f"udp://127.0.0.1:{free_udp_port()}"
    truth_p, log = tmp_path / "truth.jsonl", tmp_path / "flight.jsonl"
    with SimDeviceProcess(["--speed", "25", "--side-channel", udp, "--truth-log", str(truth_p)]) as dev:
        cfg = LinkConfig(port=dev.pty, position_source=udp, yes=True, status=False, log=log)
        gs = GroundStation(cfg, vehicle, ctrl, transition)
        if how == "nan":
            res = gs.run()
            assert res.reason == "controller_failed", res.events
            assert "controller_failed" in res.events and "landed" in res.events
        else:
            with pytest.raises(St3mError, match="RuntimeError: simulated bug") as err:
                gs.run()
            assert "stopped commanding" in str(err.value)
            # the station is gone: the failsafe lands the vehicle (a 1 m/s descent, 25x real time when the
            # machine keeps up)
            _wait_state(truth_p, "FAILSAFE_DESCEND", timeout_s=60.0)
            _wait_disarmed_after(truth_p, "FAILSAFE_DESCEND", timeout_s=120.0)
        dev.stop()
    assert ctrl.failed_at_alt is not None
    truth = _records(truth_p)
    states = _states(truth)
    # the last ARMED: a loaded machine may stall the station for 0.5 s mid-flight (a hold it recovers from)
    armed = max(i for i, r in enumerate(states) if r["state"] == "ARMED")
    after = [r["state"] for r in states[armed:]]
    # ARMED -> the firmware's hold, descent and touchdown; not ARM(0) in the air
    assert after[:4] == ["ARMED", "FAILSAFE_HOLD", "FAILSAFE_DESCEND", "DISARMED"], after
    assert _alt_at(truth, states[armed + 1]["t_us"]) > FLY_ALT_M
    assert _alt_at(truth, states[armed + 3]["t_us"]) < 0.2  # disarmed on the ground
    recs = read_log(log)
    assert not [r for r in recs if r["k"] == "cmd" and r["type"] == "arm" and r["values"] == [0]]
    end = recs[-1]
    assert end["k"] == "end" and end["reason"] == ("controller_failed" if how == "nan" else "internal_error")
    if how == "raise":
        tb = next(r for r in recs if r["k"] == "event" and r["what"] == "internal_error")
        assert "Traceback" in tb["traceback"] and "simulated bug" in tb["traceback"]


class _FullDisk:
    """A file that takes ``limit`` bytes, then fails every write as a full disk / file size limit does."""

    def __init__(self, f, limit: int) -> None:
        self.f, self.limit, self.n, self.errors = f, limit, 0, 0

    def write(self, s: str) -> int:
        if self.n + len(s) > self.limit:
            self.errors += 1
            raise OSError(errno.EFBIG, "File too large")
        self.n += len(s)
        return self.f.write(s)

    def flush(self) -> None:
        self.f.flush()

    def close(self) -> None:
        self.f.close()


def test_log_write_error_mid_flight_is_reported_once_and_the_flight_goes_on(vehicle, transition, tmp_path):
    udp = f"udp://127.0.0.1:{free_udp_port()}"
    log = tmp_path / "flight.jsonl"
    with SimDeviceProcess(["--speed", "max", "--side-channel", udp]) as dev:
        out = []

        class Lines:
            def write(self, s):
                out.append(s)

            def flush(self):
                pass

            def isatty(self):
                return False

        from st3m.link.status import StatusLine

        cfg = LinkConfig(port=dev.pty, position_source=udp, yes=True, log=log)
        status = StatusLine(True, Lines())
        gs = GroundStation(cfg, vehicle, make_controller("pid", vehicle), transition, status=status)
        disk = _FullDisk(gs.log._f, 400_000)  # about 6 s into the flight
        gs.log._f = disk
        res = gs.run()
        dev.stop()
    assert disk.errors == 1  # logging stopped at the first error
    assert res.reason == "finished", res.events
    assert res.events.count("log_failed") == 1
    text = "".join(out)
    assert text.count("File too large") == 1 and str(log) in text
    recs = read_log(log)  # what was written before the error is a readable log
    ticks = [r for r in recs if r["k"] == "tick"]
    assert ticks and ticks[-1]["t"] < res.metrics["time_to_finish_s"]


def test_demo_path_flies_a_csv_trajectory(vehicle, tmp_path):
    csv = tmp_path / "hop.csv"
    csv.write_text("t,x,y,z\n0,0,0,0\n5,0,0,-3\n10,2,0,-3\n15,2,0,0\n")
    traj = load_trajectory(str(csv))
    res, dev = fly_sim(make_controller("pid", vehicle), traj, vehicle, tmp_path / "out", tag="hop",
                       link=LinkConfig(port="", status=False))  # fmt: skip
    assert res.reason == "finished", res.events
    assert dev is not None and dev["state"] == "DISARMED"
    meta = read_log(res.log)[0]
    assert meta["trajectory"] == "hop" and meta["ref_end"] == [2.0, 0.0, 0.0]
