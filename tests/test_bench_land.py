"""st3m bench land: the figures of one flight from made-up truth and flight logs (known answers)."""

from __future__ import annotations

import pytest

from st3m.cli.bench_land_cmd import bench_land, judge_flight
from st3m.errors import St3mError

GEAR = 0.06


def _tel(t_us: int, h: float, vz: float) -> dict:
    return {
        "k": "tel",
        "t_us": t_us,
        "pos": [0.0, 0.0, -(h + GEAR)],
        "vel": [0.0, 0.0, vz],
        "quat": [1, 0, 0, 0],
    }


def _state(t_us: int, state: str, previous: str) -> dict:
    return {"k": "event", "t_us": t_us, "what": "state", "state": state, "previous": previous}


def _flight(disarm_h: float = 0.0):
    """1 s at 2 m, down 2 cm a tick (vz read 0.6 m/s), 5 cm up at 1.98 s: the contact; DISARMED at 3.2 s."""
    truth = [_state(0, "ARMED", "DISARMED")]
    truth += [_tel(10_000 * k, 2.0, 0.0) for k in range(100)]  # 1 s at 2 m
    truth += [
        _tel(1_000_000 + 10_000 * k, max(2.0 - 0.02 * k, 0.0), 0.6 if k < 100 else 0.0) for k in range(200)
    ]
    truth.append(_state(3_200_000, "DISARMED", "ARMED"))
    if disarm_h:
        truth.append(_tel(3_200_000, disarm_h, 0.0))
    link = [
        {"k": "event", "what": "land_probe", "t_us": 1_500_000},  # at 1 m: found airborne
        {"k": "event", "what": "land_probe", "t_us": 2_600_000},  # on the ground
        {"k": "event", "what": "land_detected", "t_us": 2_900_000},
    ]
    return truth, link


def test_one_flight_known_figures():
    truth, link = _flight()
    r = judge_flight(truth, link, GEAR)
    assert r["touchdown_m_s"] == pytest.approx(0.6)
    assert r["contact_to_disarm_s"] == pytest.approx(3.2 - 1.98)  # contact: the first sample within 5 cm
    assert (r["probes"], r["probes_in_air"], r["false_landed"], r["ended"]) == (2, 1, 0, "detector")


def test_a_landed_verdict_in_the_air_is_a_false_detection():
    truth, link = _flight()
    link[-1]["t_us"] = 1_600_000  # the truth is at 0.8 m then
    assert judge_flight(truth, link, GEAR)["false_landed"] == 1
    truth, link = _flight(disarm_h=0.5)  # disarmed half a metre up
    assert judge_flight(truth, link, GEAR)["false_landed"] == 1


def test_a_flight_that_never_lands():
    truth = [_state(0, "ARMED", "DISARMED")] + [_tel(10_000 * k, 2.0, 0.0) for k in range(100)]
    r = judge_flight(truth, [], GEAR)
    assert r["touchdown_m_s"] is None and r["contact_to_disarm_s"] is None and r["ended"] == "none"


def test_bad_options_are_refused_before_flying():
    with pytest.raises(St3mError, match="--seeds"):
        bench_land(["pid"], ["transition"], ["gps"], 0)
    with pytest.raises(St3mError, match="--source is one of"):
        bench_land(["pid"], ["transition"], ["sonar"], 1)
    with pytest.raises(St3mError, match="--mode"):
        bench_land(["st3m"], ["transition"], ["gps"], 1, mode="air")
