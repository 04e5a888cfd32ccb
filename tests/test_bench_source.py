"""st3m bench source: the truth-judged tracking error and the goals (known answers; the flights are slow)."""

from __future__ import annotations

import json
import math

import pytest

from st3m.cli.bench_source_cmd import attitude_errors, bench_source, judge, truth_attitude, truth_tracking
from st3m.errors import St3mError


def _write(path, recs):
    path.write_text("".join(json.dumps(r, separators=(",", ":")) + "\n" for r in recs))


def test_tracking_error_is_the_truth_against_the_reference_on_fly_ticks(tmp_path):
    truth = [{"k": "tel", "t_us": 10 * k, "pos": [float(k), 0.0, 0.0]} for k in range(5)]
    ticks = [
        {"k": "tick", "t_us": 10, "phase": "fly", "ref": [0.0, 0.0, 0.0], "pos": [1.0, 0.0, 0.0]},  # 1 m
        {"k": "tick", "t_us": 20, "phase": "fly", "ref": [2.0, 3.0, 0.0], "pos": [9.0, 9.0, 9.0]},  # 3 m
        {"k": "tick", "t_us": 30, "phase": "land", "ref": [0.0, 0.0, 0.0], "pos": [0.0, 0.0, 0.0]},  # not fly
        {"k": "tick", "t_us": 99, "phase": "fly", "ref": [0.0, 0.0, 0.0], "pos": [0.0, 0.0, 0.0]},  # no truth
    ]
    _write(tmp_path / "t.jsonl", truth)
    _write(tmp_path / "l.jsonl", ticks)
    mean, mx, n = truth_tracking(tmp_path / "l.jsonl", tmp_path / "t.jsonl")
    assert (mean, mx, n) == (2.0, 3.0, 2)  # the estimate's pos is never used
    _write(tmp_path / "e.jsonl", [])
    assert math.isnan(truth_tracking(tmp_path / "e.jsonl", tmp_path / "t.jsonl")[0])


def test_goals_of_each_source_class():
    agg = {"crashes": 0, "touchdown_max_m_s": 1.2, "track_mean_m": 1.0, "att_rms_deg": 1.5}
    g = judge("gps", 0.5, agg, 0.3)  # limit 1.5 * 0.5 + 0.3 = 1.05
    assert (
        g["track_mean_m"] == (pytest.approx(1.05), 1.0, True) and g["touchdown_m_s"][2] and g["no_crash"][2]
    )
    assert not judge("gps", 0.5, {**agg, "track_mean_m": 1.1}, 0.3)["track_mean_m"][2]
    assert not judge("gps", 0.5, {**agg, "touchdown_max_m_s": 1.6}, 0.3)["touchdown_m_s"][2]
    assert not judge("gps", 0.5, {**agg, "touchdown_max_m_s": None}, 0.3)["touchdown_m_s"][2]
    m = judge("mocap", 0.005, {**agg, "track_mean_m": 0.32}, 0.3)  # limit 0.33
    assert (
        m["track_mean_m"][2]
        and not judge("mocap", 0.005, {**agg, "track_mean_m": 0.34}, 0.3)["track_mean_m"][2]
    )


def test_attitude_goal_is_2_deg_rms():
    agg = {"crashes": 0, "touchdown_max_m_s": 1.2, "track_mean_m": 1.0, "att_rms_deg": 1.5}
    assert judge("gps", 0.5, agg, 0.3)["att_rms_deg"] == (2.0, 1.5, True)
    assert not judge("mocap", 0.005, {**agg, "att_rms_deg": 2.5}, 0.3)["att_rms_deg"][2]


def _q(roll, pitch, yaw):
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return [cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy]  # fmt: skip


def test_attitude_error_known_answers(tmp_path):
    d = math.radians
    tot, tilt, yaw = attitude_errors(_q(0, 0, d(10)), _q(0, 0, 0))  # heading only
    assert (math.degrees(tot), math.degrees(tilt), math.degrees(yaw)) == pytest.approx((10, 0, 10), abs=1e-9)
    tot, tilt, yaw = attitude_errors(_q(d(3), 0, d(90)), _q(0, 0, d(90)))  # roll only, any heading
    assert (math.degrees(tot), math.degrees(tilt), yaw) == pytest.approx((3, 3, 0), abs=1e-6)
    assert attitude_errors([-1, 0, 0, 0], [1, 0, 0, 0])[0] == 0.0  # q and -q are one attitude
    truth = [{"k": "tel", "t_us": 10 * k, "quat": _q(0, 0, 0)} for k in range(4)]
    ticks = [
        {"k": "tick", "t_us": 10, "phase": "fly", "quat": _q(0, 0, d(3))},
        {"k": "tick", "t_us": 20, "phase": "fly", "quat": _q(d(4), 0, 0)},
        {"k": "tick", "t_us": 30, "phase": "land", "quat": _q(d(40), 0, 0)},  # not fly
    ]
    _write(tmp_path / "t.jsonl", truth)
    _write(tmp_path / "l.jsonl", ticks)
    a = truth_attitude(tmp_path / "l.jsonl", tmp_path / "t.jsonl")
    assert a["att_rms_deg"] == pytest.approx(math.sqrt((9 + 16) / 2), abs=1e-6)
    assert a["att_max_deg"] == pytest.approx(4.0, abs=1e-6)
    assert a["tilt_rms_deg"] == pytest.approx(math.sqrt(16 / 2), abs=1e-6)
    assert a["yaw_rms_deg"] == pytest.approx(math.sqrt(9 / 2), abs=1e-6)


def test_bad_options_are_refused_before_flying():
    with pytest.raises(St3mError, match="--seeds"):
        bench_source(["pid"], ["transition"], ["gps"], 0)
    with pytest.raises(St3mError, match="--source is one of"):
        bench_source(["pid"], ["transition"], ["sonar"], 1)
