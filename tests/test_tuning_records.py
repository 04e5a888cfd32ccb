"""Tuning records: the committed ones match what ships, and a record round-trips through TOML."""

from __future__ import annotations

import tomllib
from dataclasses import asdict

import pytest

from st3m.cli.main import main
from st3m.control.factory import DEFAULT_POLICY
from st3m.control.heading import HEADING_FOLLOW
from st3m.control.st3m_controller import ST3MController
from st3m.control.target_damping import DEFAULT_DAMPING
from st3m.control.target_integral import DEFAULT_INTEGRAL
from st3m.errors import St3mError
from st3m.eval.tuning.planner import planner_record
from st3m.eval.tuning.record import RECORDS_DIR, read_record, record_toml, toml_value
from st3m.eval.tuning.sweeps import SWEEPS, sweep_record
from st3m.sim.params import load_vehicle

SHIPPED = {"heading": HEADING_FOLLOW, "damping": DEFAULT_DAMPING, "integral": DEFAULT_INTEGRAL}


@pytest.mark.parametrize("name", ["heading", "damping", "integral", "planner"])
def test_committed_record_has_provenance(name):
    rec = read_record(RECORDS_DIR / f"{name}.toml")
    prov = rec["provenance"]
    for key in ("command", "commit", "date", "vehicle", "vehicle_sha256"):
        assert prov[key], key
    assert len(prov["vehicle_sha256"]) == 64 and len(prov["commit"]) == 40


@pytest.mark.parametrize("name", ["heading", "damping", "integral"])
def test_the_shipped_row_is_what_the_controller_flies(name):
    rows = [r for r in read_record(RECORDS_DIR / f"{name}.toml")["rows"] if r.get("shipped")]
    assert len(rows) == 1
    shipped = asdict(SHIPPED[name])
    assert {k: rows[0][k] for k in shipped} == shipped
    assert rows[0]["config"] == read_record(RECORDS_DIR / f"{name}.toml")["result"]["best"]
    assert SWEEPS[name].label(SHIPPED[name]) == rows[0]["config"]


def test_the_planner_record_is_what_the_controller_flies():
    res = read_record(RECORDS_DIR / "planner.toml")["result"]
    assert (res["K_m"], res["lead_s"]) == (ST3MController.planner.K_m, ST3MController.planner.lead_s)


def test_record_round_trips_through_toml():
    prov = {"command": 'st3m x --name "a b"', "seeds": 5, "ok": True, "path": "C:\\tmp"}
    result = {"best": "k 1", "pid": {"tune-turn": [1.0, 2.5, 0.25]}}
    rows = [{"config": "off", "score": 2.0, "tune-turn": [3.34, 8.43, 3.46]}, {"config": "k 1", "k": 1.0}]
    data = tomllib.loads(record_toml("a title", prov, result, rows))
    assert data == {"provenance": prov, "result": result, "rows": rows}


def test_record_refuses_values_toml_cannot_hold():
    with pytest.raises(St3mError, match="cannot hold"):
        toml_value(object())


def test_sweep_choice_is_the_best_score_that_passes():
    sweep = SWEEPS["damping"]
    rows = [
        {"config": "a", "score": 1.5, "crashed": 0, "held": 80},  # best score, fails the acceptance
        {"config": "b", "score": 1.8, "crashed": 0, "held": 99},
        {"config": "c", "score": 1.7, "crashed": 1, "held": 99},  # crashed on a tuning trajectory
        {"config": "d", "score": 1.9, "crashed": 0, "held": 100},
    ]
    assert sweep_record(sweep, rows)["best"] == "b"
    with pytest.raises(St3mError, match="no setting"):
        sweep_record(sweep, rows[:1])


def test_planner_record_from_a_report():
    m = {"pitch_mean_abs_deg": 4.0, "pos_err_max_m": 2.0, "pos_err_mean_m": 1.0}
    row = {"K_m": 10.0, "lead_s": 0.4, "score": 1.5, "crashed": 0, "per_trajectory": {"tune-turn": m}}
    rep = {
        "pid": {"tune-turn": m},
        "seeds": 1,
        "seed": 100,
        "trajectories": ["tune-turn"],
        "grid": [row],
        "best": {"K_m": 10.0, "lead_s": 0.4, "score": 1.5},
    }
    data = tomllib.loads(planner_record(rep, load_vehicle(None), "p.onnx"))
    assert data["result"]["lead_s"] == 0.4 and data["rows"][0]["tune-turn"] == [4.0, 2.0, 1.0]
    assert data["provenance"]["vehicle_sha256"] == load_vehicle(None).sha256


@pytest.mark.skipif(not DEFAULT_POLICY.is_file(), reason="no shipped policy")
def test_record_path_is_checked_before_the_flights(tmp_path, capsys):
    (tmp_path / "file").write_text("a file, not a folder")
    bad = str(tmp_path / "file" / "r.toml")
    assert main(["tune-planner", "--lead", "0.4", "--out", bad]) == 2
    assert "cannot create the folder" in capsys.readouterr().err
    assert main(["tune-sweep", "heading", "--out", bad]) == 2
    assert "cannot create the folder" in capsys.readouterr().err
