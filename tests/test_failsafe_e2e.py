"""``kill -9`` of the ground station mid-cruise: the firmware's failsafe lands gently (issue 14, item 3).

End to end: ``st3m link`` (PID, the transition trajectory) flies a
``st3m sim-device`` with the training randomisation on; once the vehicle
cruises (fast and high), the ground station is killed with SIGKILL (no
DISARM, no goodbye). The firmware holds, descends on its IMU-only vertical
speed loop and disarms on the ground; the device's truth log says how fast
it touched down.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from pathlib import Path

import pytest

from st3m.flight.crash import CRASH_IMPACT_M_S
from st3m.simdevice.launch import SimDeviceProcess, free_udp_port

GOAL_TOUCHDOWN_M_S = 1.5


def _truth_tail(path: Path, seen: int) -> tuple[list[dict], int]:
    if not path.is_file():
        return [], seen
    with open(path, "rb") as f:
        f.seek(seen)
        chunk = f.read()
    done = chunk.rfind(b"\n") + 1
    return [json.loads(x) for x in chunk[:done].decode().splitlines() if x.strip()], seen + done


def _touchdown(records: list[dict], after_us: int, gear_h: float) -> tuple[float, dict]:
    """True vertical speed (down +) at the last TELEMETRY instant before the gear touches, and that record."""
    tel = [r for r in records if r["k"] == "tel" and r["t_us"] >= after_us]
    for prev, r in zip(tel, tel[1:], strict=False):
        if -r["pos"][2] <= gear_h + 1e-3:
            return prev["vel"][2], r
    raise AssertionError("the vehicle never touched down")


@pytest.mark.slow
@pytest.mark.parametrize("seed", [3, 11])
def test_kill_9_mid_cruise_lands_gently(vehicle, tmp_path, seed):
    udp = f"udp://127.0.0.1:{free_udp_port()}"
    truth = tmp_path / "truth.jsonl"
    log = tmp_path / "flight.jsonl"
    args = [
        "--speed",
        "25",
        "--side-channel",
        udp,
        "--truth-log",
        str(truth),
        "--seed",
        str(seed),
        "--randomize",
    ]
    records: list[dict] = []
    with SimDeviceProcess(args) as dev:
        cmd = [sys.executable, "-m", "st3m.cli.main", "link", "--port", dev.pty, "--controller", "pid",
               "--position-source", udp, "--yes", "--quiet", "--log", str(log)]  # fmt: skip
        gs = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        seen, cruising, deadline = 0, None, time.monotonic() + 240
        try:
            while time.monotonic() < deadline and cruising is None and gs.poll() is None:
                time.sleep(0.1)
                new, seen = _truth_tail(truth, seen)
                records += new
                for r in new:
                    if r["k"] == "tel" and -r["pos"][2] > 6.0 and math.hypot(*r["vel"][:2]) > 10.0:
                        cruising = r
                        break
        finally:
            gs.kill()  # kill -9
            out = gs.communicate(timeout=20)[0]
        assert cruising is not None, out
        # the device runs the failsafe on its own (25x real time once the lockstep times out)
        deadline = time.monotonic() + 120
        disarmed = False
        while time.monotonic() < deadline and not disarmed:
            time.sleep(0.2)
            new, seen = _truth_tail(truth, seen)
            records += new
            disarmed = any(r["k"] == "event" and r["what"] == "state" and r["state"] == "DISARMED"
                           and r["t_us"] > cruising["t_us"] for r in new)  # fmt: skip
        time.sleep(0.5)
        dev.stop()
    new, seen = _truth_tail(truth, seen)
    records += new
    assert disarmed, "the failsafe never disarmed"
    states = [r["state"] for r in records if r["k"] == "event" and r["what"] == "state"]
    assert states[-3:] == ["FAILSAFE_HOLD", "FAILSAFE_DESCEND", "DISARMED"], states
    v_td, at = _touchdown(records, cruising["t_us"], vehicle.geometry.gear_height_m)
    lost = f"{-cruising['pos'][2]:.1f} m, {math.hypot(*cruising['vel'][:2]):.1f} m/s"
    print(f"seed {seed}: link lost at {lost}; touchdown {v_td:.2f} m/s down")
    assert 0.0 < v_td <= GOAL_TOUCHDOWN_M_S < CRASH_IMPACT_M_S
    last = next(r for r in reversed(records) if r["k"] == "tel")
    q = last["quat"]
    assert 1.0 - 2.0 * (q[1] ** 2 + q[2] ** 2) > math.cos(math.radians(30.0))  # upright at rest
    assert -last["pos"][2] < vehicle.geometry.gear_height_m + 0.02  # on its gear
