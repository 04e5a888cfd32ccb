"""st3m bench source: the truth-judged tracking error and the goals (known answers; the flights are slow)."""

from __future__ import annotations

import json
import math

import pytest

from st3m.cli.bench_source_cmd import bench_source, judge, truth_tracking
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
    agg = {"crashes": 0, "touchdown_max_m_s": 1.2, "track_mean_m": 1.0}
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


def test_bad_options_are_refused_before_flying():
    with pytest.raises(St3mError, match="--seeds"):
        bench_source(["pid"], ["transition"], ["gps"], 0)
    with pytest.raises(St3mError, match="--source is one of"):
        bench_source(["pid"], ["transition"], ["sonar"], 1)
