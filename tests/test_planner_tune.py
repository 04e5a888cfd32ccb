"""st3m tune-planner: the score is the geometric mean of the ST3M / PID ratios; bad grids are refused."""

from __future__ import annotations

import json
import math

import pytest

from st3m.cli.main import main
from st3m.control.factory import DEFAULT_POLICY
from st3m.eval.tuning.planner import TABLE2_KEYS
from st3m.planning.trajectories import ST3M_TUNING


@pytest.mark.slow
@pytest.mark.skipif(not DEFAULT_POLICY.is_file(), reason="no shipped policy")
def test_score_is_the_geometric_mean_of_the_ratios(capsys):
    rc = main(["tune-planner", "--K", "10", "--lead", "0,0.6", "--seeds", "1", "--json"])
    assert rc == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["trajectories"] == list(ST3M_TUNING)  # the tuning set, never the evaluation trajectories
    assert len(rep["grid"]) == 2
    for row in rep["grid"]:
        logs = [math.log(row["per_trajectory"][n][k] / rep["pid"][n][k])
                for n in ST3M_TUNING for k in TABLE2_KEYS]  # fmt: skip
        assert row["score"] == pytest.approx(math.exp(sum(logs) / len(logs)), rel=1e-12)
    best = min(rep["grid"], key=lambda r: r["score"])
    assert rep["best"]["lead_s"] == best["lead_s"] and rep["best"]["score"] == best["score"]


@pytest.mark.parametrize(
    "args, msg",
    [
        (["--K", "ten"], "comma-separated numbers"),
        (["--K", "0"], "must be > 0"),
        (["--lead", "-1"], ">= 0"),
        (["--seeds", "0"], "--seeds"),
        (["--policy", "/nonexistent/p.onnx"], "no ST3M policy"),
    ],
)
def test_bad_grid_is_refused(args, msg, capsys):
    assert main(["tune-planner", *args]) == 2
    assert msg in capsys.readouterr().err
