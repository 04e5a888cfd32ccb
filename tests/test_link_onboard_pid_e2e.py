"""The dual-loop PID on board, end to end: ``st3m link --mode onboard --controller pid`` against
``st3m sim-device --onboard-controller pid --latency-ms 150`` (a 300 ms round trip: the ground mode
crashes at 50). A short hop (take-off to 3 m, 4 m north, land) keeps it quick; the full trajectories
are what ``st3m bench link --sweep-latency --controllers pid`` flies.
"""

from __future__ import annotations

import json
import math

import pytest

from st3m.control.factory import make_controller
from st3m.link.loop import LinkConfig
from st3m.link.prearm import PrearmLimits
from st3m.link.session import fly_sim, onboard_device_args
from st3m.planning.trajectories import load_trajectory
from st3m.sim.params import load_vehicle


def _hop_csv(path) -> str:
    """t,x,y,z: 2 s on the ground, up 3 m in 4 s, 4 m north in 4 s, hold 2 s, down in 4 s, rest 2 s."""

    def s(u: float) -> float:  # smoothstep, 0..1
        u = min(max(u, 0.0), 1.0)
        return u * u * (3.0 - 2.0 * u)

    rows = ["t,x,y,z"]
    for i in range(0, 181):
        t = 0.1 * i
        z = -3.0 * (s((t - 2.0) / 4.0) - s((t - 12.0) / 4.0))
        x = 4.0 * s((t - 6.0) / 4.0)
        rows.append(f"{t:.1f},{x:.4f},0,{z + 0.0:.4f}")
    path.write_text("\n".join(rows) + "\n")
    return str(path)


def test_harness_sets_the_vehicles_onboard_controller(vehicle):
    pid = make_controller("pid", vehicle)
    on, ground = LinkConfig(port="", mode="onboard"), LinkConfig(port="", mode="ground")
    assert onboard_device_args(pid, on) == ["--onboard-controller", "pid"]
    assert onboard_device_args(pid, ground) == [] and onboard_device_args(pid, None) == []
    assert onboard_device_args(pid, on, ["--onboard-controller", "st3m"]) == []  # the caller chose


@pytest.mark.slow
def test_pid_on_board_at_300_ms_round_trip(tmp_path):
    veh = load_vehicle()
    ctrl = make_controller("pid", veh)
    cfg = LinkConfig(port="", status=False, mode="onboard", prearm=PrearmLimits(check_latency=False))
    traj = load_trajectory(_hop_csv(tmp_path / "hop.csv"))
    res, dev = fly_sim(ctrl, traj, veh, tmp_path, link=cfg, tag="pid", device_args=["--latency-ms", "150"])
    assert res.reason == "finished", res.events
    assert not res.crash and not res.metrics["crashed"]
    assert res.metrics["pos_err_mean_m"] < 0.5
    assert res.counters["uplinks_sent"] > 1000
    recs = [json.loads(line) for line in (tmp_path / "pid.truth.jsonl").open()]
    states = [r["state"] for r in recs if r.get("k") == "event" and r.get("what") == "state"]
    assert states == ["ARMED", "DISARMED"], states  # never in the failsafe
    # the PID flew, not the ST3M policy: ARMED on the gear before the reference climbs, its land
    # detector idles the rotors (exactly 0), then it lifts the vehicle with the hover thrust
    armed = [r for r in recs if r.get("k") == "tel" and r["state"] == 1]
    assert armed and all(r["applied"][:3] == [0.0, 0.0, 0.0] for r in armed[:5])
    assert max(max(r["applied"][:3]) for r in armed) > 0.4
    assert dev is not None and dev["firmware"]["rejected_commands"] == 0
    assert math.isfinite(res.metrics["pos_err_max_m"])


def test_onboard_controller_option_and_config(capsys):
    from st3m.cli.main import main
    from st3m.errors import St3mError
    from st3m.firmware.core import ONBOARD_CONTROLLERS, FirmwareCore, default_config
    from st3m.simdevice import DeviceConfig

    assert main(["sim-device", "--onboard-controller", "nope", "--duration", "1"]) == 2
    assert "--onboard-controller is one of st3m, track, pid" in capsys.readouterr().err
    with pytest.raises(St3mError, match="--onboard-controller"):
        DeviceConfig(onboard_controller="PID")
    cfg = default_config()
    assert FirmwareCore(cfg).onboard_available() is False  # ST3M without the policy build
    cfg.onboard_controller = ONBOARD_CONTROLLERS["pid"]
    assert FirmwareCore(cfg).onboard_available() is True  # the PID is always built
    cfg.onboard_controller = ONBOARD_CONTROLLERS["track"]
    with pytest.raises(St3mError, match="onboard_controller"):
        FirmwareCore(cfg)


def test_core_takes_a_pid_config_and_refuses_a_bad_one(vehicle):
    from st3m.errors import St3mError
    from st3m.firmware.core import FirmwareCore
    from st3m.firmware.pid import PIDConfig, config_struct

    core = FirmwareCore()
    good = config_struct(vehicle)
    core.set_pid_config(good)
    bad = PIDConfig.from_buffer_copy(good)
    bad.mass_kg = 0.0
    with pytest.raises(St3mError, match="st3m_fw_set_pid_config refused"):
        core.set_pid_config(bad)
