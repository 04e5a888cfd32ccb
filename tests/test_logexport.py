"""Flight logs for other tools: CSV, MCAP with Foxglove's schemas (read back with the mcap reader),
`st3m eval --log` in the same format, and `st3m plot` of several flights on one figure."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from st3m.cli.main import main
from st3m.flight.logexport import CHANNELS, CSV_COLUMNS, SCHEMAS, tick_rows, write_csv, write_mcap

mcap_reader = pytest.importorskip("mcap.reader")

ROLL = math.radians(30.0)
Q_ROLL = [math.cos(ROLL / 2), math.sin(ROLL / 2), 0.0, 0.0]  # 30 deg roll, body -> NED


def link_records(n: int = 5) -> list[dict]:
    """A small flight log as `st3m link` writes it: meta, an event, STATUS every 2 ticks, ticks, end."""
    recs = [{"k": "meta", "w": 0.0, "version": 1, "controller": "pid", "trajectory": "hover",
             "ref_duration": 1.0, "ref_end": [0.0, 0.0, -5.0], "port": "socket://x"},
            {"k": "event", "w": 0.001, "what": "armed", "msg": "vehicle armed"}]  # fmt: skip
    for i in range(n):
        w = 0.1 + 0.01 * i
        if i % 2 == 0:
            recs.append({"k": "status", "w": w, "seq": i, "t_us": 10_000 * i,  # 2 frames per 20 ms
                         "frames_ok": 100 + i, "crc_errors": i // 2, "framing_errors": 0,
                         "rejected_commands": 0, "loop_overruns": 0, "battery_mv": 12000})  # fmt: skip
        recs.append({"k": "tick", "w": w, "t": 0.01 * i, "tel_seq": i, "t_us": 10_000 * i,
                     "pos": [3.0, 4.0, -5.0 - i], "vel": [1.0, 0.0, 0.0], "quat": Q_ROLL,
                     "omega": [0.1, 0.2, 0.3], "target": [0.0, 0.0, -5.0], "ref": [0.0, 0.0, -5.0 - i],
                     "done": False, "cmd_seq": i, "cmd": [0.5, 0.5, 0.5, 0.1, -0.1],
                     "state": "ARMED"})  # fmt: skip
    recs.append({"k": "tick", "w": 0.2, "t": 0.06, "pos": None, "vel": None, "quat": None, "omega": None,
                 "target": None, "ref": None, "cmd": None})  # fmt: skip
    recs.append({"k": "end", "w": 0.3, "reason": "finished", "error": None, "metrics": {}})
    return recs


# ---------------------------------------------------------------- CSV
def test_csv_known_answers(tmp_path):
    p = tmp_path / "f.csv"
    assert write_csv(link_records(), p) == 6
    rows = list(csv.DictReader(p.open()))
    assert tuple(rows[0]) == CSV_COLUMNS
    r0, r1 = rows[0], rows[1]
    assert float(r0["roll_deg"]) == pytest.approx(30.0) and float(r0["pitch_deg"]) == pytest.approx(0.0)
    assert float(r0["err_m"]) == pytest.approx(5.0)  # (3, 4, 0) from the reference
    assert r0["frames_ok"] == "100" and r1["frames_ok"] == "100"  # the latest STATUS, carried forward
    assert rows[2]["crc_errors"] == "1"
    assert r0["throttle_1"] == "0.5" and float(r0["tilt_2_rad"]) == pytest.approx(-0.1)
    assert rows[-1]["pos_n_m"] == "" and rows[-1]["roll_deg"] == ""  # not measured: empty, not "nan"


def test_tick_rows_before_any_status_have_no_counters():
    recs = [r for r in link_records() if r["k"] != "status"]
    assert all(row["frames_ok"] is None for row in tick_rows(recs))


# ---------------------------------------------------------------- MCAP
def _props(schema: dict) -> set:
    return set(schema.get("properties", {}))


def _conforms(msg, schema: dict, where: str) -> None:
    """Every object has exactly the properties its schema names (recursively), numbers are numbers."""
    if schema.get("type") == "object" and "properties" in schema:
        assert isinstance(msg, dict) and set(msg) <= _props(schema), (where, set(msg) - _props(schema))
        for k, v in msg.items():
            _conforms(v, schema["properties"][k], f"{where}.{k}")
    elif schema.get("type") == "array":
        for i, v in enumerate(msg):
            _conforms(v, schema["items"], f"{where}[{i}]")
    elif schema.get("type") == "number":
        assert msg is None or isinstance(msg, int | float), where
    elif schema.get("type") == "integer":
        assert isinstance(msg, int), where


# the fields Foxglove's panels read, per well-known schema (docs.foxglove.dev message schemas)
FOXGLOVE_FIELDS = {
    "foxglove.FrameTransform": {"timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"},
    "foxglove.PoseInFrame": {"timestamp", "frame_id", "pose"},
    "foxglove.PosesInFrame": {"timestamp", "frame_id", "poses"},
    "foxglove.Log": {"timestamp", "level", "message", "name", "file", "line"},
}


def test_mcap_reads_back_with_foxglove_schemas(tmp_path):
    p = tmp_path / "f.mcap"
    counts = write_mcap(link_records(), p)
    with p.open("rb") as f:
        reader = mcap_reader.make_reader(f)
        summary = reader.get_summary()
        seen: dict[str, list] = {}
        for schema, channel, message in reader.iter_messages():
            assert channel.message_encoding == "json"
            assert schema.encoding == "jsonschema"
            assert schema.name == CHANNELS[channel.topic]
            js = json.loads(schema.data)
            assert js["title"] == schema.name and js == SCHEMAS[schema.name]
            msg = json.loads(message.data)
            _conforms(msg, js, channel.topic)
            if schema.name in FOXGLOVE_FIELDS:
                assert set(msg) == FOXGLOVE_FIELDS[schema.name], channel.topic
                ts = msg["timestamp"]
                assert ts["sec"] * 1_000_000_000 + ts["nsec"] == message.log_time
            seen.setdefault(channel.topic, []).append((message.log_time, msg))
        meta = list(reader.iter_metadata())
    assert {c.topic for c in summary.channels.values()} == set(counts) == set(CHANNELS)
    assert meta[0].name == "st3m.meta" and meta[0].metadata["controller"] == "pid"
    # /tf: world -> ned once (180 deg about north), then ned -> body per tick with the attitude
    tf = [m for _, m in seen["/tf"]]
    assert (tf[0]["parent_frame_id"], tf[0]["child_frame_id"]) == ("world", "ned")
    assert tf[0]["rotation"] == {"x": 1.0, "y": 0.0, "z": 0.0, "w": 0.0}
    assert (tf[1]["parent_frame_id"], tf[1]["child_frame_id"]) == ("ned", "body")
    assert tf[1]["rotation"] == pytest.approx({"x": Q_ROLL[1], "y": 0.0, "z": 0.0, "w": Q_ROLL[0]})
    assert len(tf) == 1 + 5  # the tick without a pose has no transform
    t0, pose0 = seen["/pose"][0]
    assert t0 == 100_000_000 and pose0["frame_id"] == "ned"
    assert pose0["pose"]["position"] == {"x": 3.0, "y": 4.0, "z": -5.0}
    assert len(seen["/reference"]) == 1 and len(seen["/reference"][0][1]["poses"]) == 5
    assert seen["/state"][0][1]["euler_deg"]["roll"] == pytest.approx(30.0)
    assert seen["/state"][0][1]["altitude_m"] == 5.0
    assert seen["/command"][0][1]["tilt_1_deg"] == pytest.approx(math.degrees(0.1))
    link = [m for _, m in seen["/link"]]
    assert "frames_ok_per_s" not in link[0] and link[1]["frames_ok_per_s"] == pytest.approx(100.0)
    events = [m for _, m in seen["/events"]]
    assert [e["name"] for e in events] == ["armed", "finished"] and events[0]["level"] == 2


def test_mcap_without_status_has_no_link_channel(tmp_path):
    recs = [r for r in link_records() if r["k"] != "status"]
    assert "/link" not in write_mcap(recs, tmp_path / "f.mcap")


# ---------------------------------------------------------------- st3m log export
@pytest.fixture
def log_file(tmp_path):
    p = tmp_path / "flight.jsonl"
    p.write_text("".join(json.dumps(r) + "\n" for r in link_records()))
    return p


def test_log_export_cli(log_file, capsys):
    assert main(["log", "export", str(log_file)]) == 2
    assert "give --csv and/or --mcap" in capsys.readouterr().err
    assert main(["log", "export", str(log_file), "--csv", "--mcap"]) == 0
    out = capsys.readouterr().out
    assert "flight.csv (6 ticks)" in out and "flight.mcap" in out
    assert log_file.with_suffix(".mcap").stat().st_size > 500
    # existing outputs: refused before anything is written, replaced with --force
    before = log_file.with_suffix(".csv").read_text()
    log_file.with_suffix(".csv").write_text("old")
    assert main(["log", "export", str(log_file), "--csv"]) == 2
    assert "already exists; pass --force" in capsys.readouterr().err
    assert log_file.with_suffix(".csv").read_text() == "old"
    assert main(["log", "export", str(log_file), "--csv", "--force"]) == 0
    assert log_file.with_suffix(".csv").read_text() == before


def test_log_export_into_a_folder_and_damage(log_file, tmp_path, capsys):
    with log_file.open("a") as f:
        f.write("not json\n")
        f.write(json.dumps({"k": "tick", "w": 1.0, "t": 1.0}) + "\n")
    out = tmp_path / "exports"
    assert main(["log", "export", str(log_file), "--csv", "--out", str(out)]) == 0
    cap = capsys.readouterr()
    assert "skipped 1 damaged record" in cap.err and (out / "flight.csv").is_file()


def test_log_export_missing_log(tmp_path, capsys):
    assert main(["log", "export", str(tmp_path / "nope.jsonl"), "--csv"]) == 2
    assert "not found" in capsys.readouterr().err


# ---------------------------------------------------------------- st3m eval --log and st3m plot
@pytest.fixture
def hover_csv(tmp_path):
    p = tmp_path / "hover.csv"
    p.write_text("t,x,y,z\n0,0,0,-5\n1,0,0,-5\n")
    return p


def test_eval_log_writes_each_flight_in_the_link_format(tmp_path, hover_csv, capsys):
    from st3m.flight.metrics import flight_metrics
    from st3m.link.log import read_log, to_flight_log

    d = tmp_path / "logs"
    argv = ["eval", "--controller", "pid", "--seeds", "2", "--randomize", "--trajectory", str(hover_csv),
            "--log", str(d), "--json"]  # fmt: skip
    assert main(argv) == 0
    res = json.loads(capsys.readouterr().out)["results"]["pid"]
    assert sorted(p.name for p in d.iterdir()) == ["pid-hover-seed0.jsonl", "pid-hover-seed1.jsonl"]
    for i in range(2):
        recs = read_log(d / f"pid-hover-seed{i}.jsonl")
        assert recs[0]["source"] == "st3m eval" and recs[0]["seed_index"] == i and recs[-1]["k"] == "end"
        m = flight_metrics(to_flight_log(recs))[0]  # the link reader's metrics of it: the eval's own
        for k in ("pos_err_max_m", "pos_err_mean_m", "pitch_max_abs_deg", "rate_rms_rad_s"):
            assert m[k] == pytest.approx(res["per_seed"][i][k], rel=1e-6, abs=1e-9), k
    # a second run is refused before flying, and --force replaces
    assert main(argv) == 2
    assert "already exists; pass --force" in capsys.readouterr().err
    assert main([*argv, "--force"]) == 0


def test_plot_overlays_flights(tmp_path, log_file, hover_csv, capsys):
    from st3m.flight.plot import flight_series

    d = tmp_path / "logs"
    assert main(["eval", "--controller", "pid", "--seeds", "1", "--trajectory", str(hover_csv),
                 "--log", str(d), "--json"]) == 0  # fmt: skip
    png = tmp_path / "both.png"
    assert main(["plot", str(log_file), str(d / "pid-hover-seed0.jsonl"), "--out", str(png)]) == 0
    assert png.stat().st_size > 30_000
    s = flight_series(link_records())
    assert np.allclose(s["link_rate_hz"], 100.0) and np.allclose(s["link_errors"], [1.0, 2.0])
    assert np.allclose(s["link_t"], [0.02, 0.04])  # the vehicle's clock mapped to flight time
