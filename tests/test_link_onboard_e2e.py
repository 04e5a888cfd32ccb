"""On-board mode end to end: the sim-device runs the core with the shipped policy, the ground uplinks.

The flight is ``st3m link --mode onboard`` against ``st3m sim-device --latency-ms 150``
(300 ms round trip, far beyond what the ground mode survives: the issue's table); it
must finish the transition without a crash, the vehicle must never have been sent a
COMMAND, and the device must have flown in ARMED (not in its failsafe).
"""

from __future__ import annotations

import json

import pytest

from st3m.cli.bench_onboard_cmd import bench_onboard
from st3m.control.factory import make_controller
from st3m.errors import St3mError
from st3m.link.log import read_log
from st3m.link.loop import LinkConfig
from st3m.link.prearm import PrearmLimits
from st3m.link.session import fly_sim
from st3m.planning.trajectories import load_trajectory
from st3m.sim.params import load_vehicle


def test_bench_onboard_refuses_bad_input():
    with pytest.raises(St3mError, match="--seeds"):
        bench_onboard(["transition"], [150.0], 0)
    with pytest.raises(St3mError, match="one-way milliseconds"):
        bench_onboard(["transition"], [-1.0], 1)


@pytest.mark.slow
def test_onboard_transition_at_300_ms_round_trip(tmp_path):
    veh = load_vehicle()
    ctrl = make_controller("st3m", veh)
    cfg = LinkConfig(port="", status=False, mode="onboard")
    res, dev = fly_sim(ctrl, load_trajectory("transition"), veh, tmp_path, link=cfg, tag="onboard",
                       device_args=["--latency-ms", "150"])  # fmt: skip
    assert res.reason == "finished", res.events
    assert not res.crash and not res.metrics["crashed"]
    assert res.counters["uplinks_sent"] > 3000
    # the only COMMANDs on board are the land detector's throttle probe, one per TELEMETRY frame from
    # the probe's start to LANDED (it acts a round trip late and must then hold 0.3 s)
    evs = [r for r in read_log(res.log) if r["k"] == "event"]
    (probe,) = [r for r in evs if r["what"] == "land_probe"]
    (landed,) = [r for r in evs if r["what"] == "land_detected"]
    n_probe = round((landed["t_us"] - probe["t_us"]) / 10_000) + 2
    assert 0 < res.counters["commands_sent"] <= n_probe, (res.counters["commands_sent"], n_probe)
    assert n_probe >= 30 + 30  # the 300 ms round trip, then the 0.3 s the probe must act
    assert res.metrics["pos_err_mean_m"] < 2.0
    recs = [json.loads(line) for line in (tmp_path / "onboard.truth.jsonl").open()]
    states = [r["state"] for r in recs if r.get("k") == "event" and r.get("what") == "state"]
    assert states == ["ARMED", "DISARMED"], states  # never in the failsafe: the uplinks kept it on board
    assert (
        dev is not None
        and dev["firmware"]["commands_ok"] <= res.counters["commands_sent"]
        and dev["firmware"]["rejected_commands"] == 0
    )


@pytest.mark.slow
def test_onboard_track_climb_turn_at_300_ms_round_trip(tmp_path):
    """The track controller on board (the sim-device's onboard_controller set by fly_sim to track)."""
    veh = load_vehicle()
    ctrl = make_controller("track", veh)
    # 300 ms is beyond what its latency table claims on board (100 ms through the radio): the
    # pre-arm latency check would refuse it, and this test flies it on purpose
    cfg = LinkConfig(port="", status=False, mode="onboard", prearm=PrearmLimits(check_latency=False))
    res, dev = fly_sim(ctrl, load_trajectory("climb-turn"), veh, tmp_path, link=cfg, tag="track",
                       device_args=["--latency-ms", "150"])  # fmt: skip
    assert res.reason == "finished", res.events
    assert not res.crash and not res.metrics["crashed"]
    assert res.counters["uplinks_sent"] > 2000
    evs = [r for r in read_log(res.log) if r["k"] == "event"]
    probes = [r for r in evs if r["what"] == "land_probe"]  # it may probe more than once
    (landed,) = [r for r in evs if r["what"] == "land_detected"]
    # the only COMMANDs: the land detector's probes, between the first and LANDED
    assert (
        probes
        and 0 < res.counters["commands_sent"] <= round((landed["t_us"] - probes[0]["t_us"]) / 10_000) + 2
    )
    assert res.metrics["pos_err_mean_m"] < 3.0  # the goal here is no crash; it tracks 2.1 m at 300 ms
    recs = [json.loads(line) for line in (tmp_path / "track.truth.jsonl").open()]
    states = [r["state"] for r in recs if r.get("k") == "event" and r.get("what") == "state"]
    assert states == ["ARMED", "DISARMED"], states
    assert dev is not None and dev["firmware"]["rejected_commands"] == 0
