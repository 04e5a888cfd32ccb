"""Inputs and output paths are checked before the work, and computed results are never lost.

`st3m eval --plot`, `st3m tune-pid --out`, `st3m plot --out` and `st3m reproduce` with a bad path
or a mistyped run folder; the eval table with metrics that summarize could not average; `st3m plot`
on a damaged flight log (skip and count, refuse only when nothing usable remains).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from st3m.cli.main import main
from st3m.control.pid import load_gains


@pytest.fixture
def hover_csv(tmp_path):
    p = tmp_path / "hover.csv"
    p.write_text("t,x,y,z\n0,0,0,-5\n2,0,0,-5\n")
    return p


def _no_work(*a, **k):
    raise AssertionError("the work started although its output path was bad")


# ---------------------------------------------------------------- st3m eval
@pytest.mark.slow
def test_eval_plot_into_a_missing_folder_creates_it(tmp_path, hover_csv, capsys):
    # before: the flight ran, then FileNotFoundError in savefig and the table was never printed
    png = tmp_path / "nodir" / "deeper" / "x.png"
    rc = main(
        ["eval", "--controller", "pid", "--seeds", "1", "--trajectory", str(hover_csv), "--plot", str(png)]
    )
    assert rc == 0
    out = capsys.readouterr().out
    assert "hover: 1 seed(s)" in out and "pid" in out and "plot written to" in out
    assert png.stat().st_size > 10_000


@pytest.mark.parametrize("bad", ["file/x.png", "x.txt", "."])
def test_eval_bad_plot_path_is_refused_before_flying(tmp_path, hover_csv, monkeypatch, capsys, bad):
    (tmp_path / "file").write_text("a file, not a folder")
    monkeypatch.setattr("st3m.eval.run.evaluate", _no_work)
    rc = main(["eval", "--controller", "pid", "--trajectory", str(hover_csv), "--plot", str(tmp_path / bad)])
    assert rc == 2
    err = capsys.readouterr().err
    assert "choose another path" in err or ".png" in err or "is a folder" in err


def test_eval_table_prints_missing_metrics_as_a_dash(tmp_path, hover_csv, monkeypatch, capsys):
    # summarize turns non-finite means into None; before, the table's f"{None:.2f}" raised TypeError
    res = {
        "pid": {
            "pitch_mean_abs_deg": None,
            "pitch_max_abs_deg": math.nan,
            "pos_err_max_m": None,
            "pos_err_mean_m": 1.5,
            "rate_rms_rad_s": None,
            "time_to_finish_s": None,
            "n_finished": 0,
            "n_seeds": 1,
            "n_crashed": 1,
        }
    }
    monkeypatch.setattr("st3m.eval.run.evaluate", lambda *a, **k: (res, []))
    assert main(["eval", "--controller", "pid", "--seeds", "1", "--trajectory", str(hover_csv)]) == 0
    out = capsys.readouterr().out
    row = next(line for line in out.splitlines() if "pid" in line)
    assert "1.500" in row and row.count("-") >= 5 and "1/1" in row


# ---------------------------------------------------------------- st3m tune-pid
@pytest.mark.slow
def test_tune_pid_out_into_a_missing_folder_creates_it(tmp_path, capsys):
    # before: the whole search ran, then FileNotFoundError and the tuned gains were lost
    dest = tmp_path / "nodir" / "g.toml"
    rc = main(
        ["tune-pid", "--budget", "4", "--population", "4", "--no-randomize", "--out", str(dest), "--json"]
    )
    assert rc == 0
    gains, prov = load_gains(dest)
    assert json.loads(capsys.readouterr().out)["gains"] == gains.to_dict()
    assert prov["budget"] == 4


def test_tune_pid_bad_out_is_refused_before_the_search(tmp_path, monkeypatch, capsys):
    (tmp_path / "file").write_text("a file, not a folder")
    monkeypatch.setattr("st3m.eval.tuning.pid.tune_pid", _no_work)
    rc = main(["tune-pid", "--budget", "4", "--population", "4", "--out", str(tmp_path / "file" / "g.toml")])
    assert rc == 2
    assert "cannot create the folder" in capsys.readouterr().err
    rc = main(["tune-pid", "--budget", "4", "--population", "4", "--out", str(tmp_path)])
    assert rc == 2 and "is a folder" in capsys.readouterr().err


def test_tune_pid_prints_the_gains_when_the_write_fails_after_the_search(tmp_path, monkeypatch, capsys):
    from st3m.control.pid import PIDGains

    dest = tmp_path / "gone" / "g.toml"
    rep = {"cost": 1.25, "budget": 4, "randomize": False, "tuning_trajectories": ["t"], "wall_time_s": 1.0,
           "final_draws": 8}  # fmt: skip

    def search(*a, **k):  # the folder disappears during the search (a file takes its place)
        dest.parent.rmdir()
        dest.parent.write_text("in the way")
        return PIDGains(), rep

    monkeypatch.setattr("st3m.eval.tuning.pid.tune_pid", search)
    rc = main(["tune-pid", "--budget", "4", "--population", "4", "--out", str(dest)])
    assert rc == 2
    cap = capsys.readouterr()
    assert "printed on stdout" in cap.err
    p = tmp_path / "saved.toml"
    p.write_text(cap.out[cap.out.index("# Dual-loop PID gains") :])
    assert load_gains(p)[0] == PIDGains() and load_gains(p)[1]["cost"] == 1.25


# ---------------------------------------------------------------- st3m plot
def _tick(i: int) -> dict:
    t = 0.01 * (i + 1)
    return {
        "k": "tick", "w": t, "t": t, "tel_seq": i, "t_us": 10_000 * i,
        "pos": [0.0, 0.0, -5.0 + 0.1 * math.sin(t)], "vel": [0.0, 0.0, 0.0], "vel_body": [0.0, 0.0, 0.0],
        "quat": [1.0, 0.0, 0.0, 0.0], "omega": [0.0, 0.0, 0.0], "target": [0.0, 0.0, -5.0],
        "ref": [0.0, 0.0, -5.0], "done": i > 150, "cmd_seq": i, "cmd": [0.5, 0.5, 0.5, 0.0, 0.0],
        "state": 2,
    }  # fmt: skip


def _write_log(path, lines: list[bytes]) -> None:
    path.write_bytes(b"".join(line + b"\n" for line in lines))


def _good_lines(n: int = 200) -> list[bytes]:
    meta = {"k": "meta", "w": 0.0, "version": 1, "controller": "pid", "trajectory": "hover",
            "ref_duration": 2.0, "ref_end": [0.0, 0.0, -5.0], "gear_height_m": 0.06}  # fmt: skip
    return [json.dumps(meta).encode()] + [json.dumps(_tick(i)).encode() for i in range(n)]


def test_plot_skips_and_counts_damaged_records(tmp_path, capsys):
    lines = _good_lines()
    no_t = _tick(50)
    del no_t["t"]
    short_pos = _tick(60) | {"pos": [0.0, 0.0]}
    lines[11] = b'{"k": "tick", "t": 0.1, "pos": [0.0, \xff\xfe]}'  # not UTF-8 (line 12)
    lines[51] = json.dumps(no_t).encode()  # a tick without "t"
    lines[61] = json.dumps(short_pos).encode()  # pos of 2 elements
    lines[71] = lines[71][:40]  # JSON cut in the middle of the log
    lines[81] = b"[1, 2, 3]"  # JSON, not a record
    log = tmp_path / "flight.jsonl"
    _write_log(log, lines)
    png = tmp_path / "nodir" / "x.png"
    rc = main(["plot", str(log), "--out", str(png)])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert "skipped 5 damaged record(s), the first at line 12" in cap.err
    assert "pos_err_max_m" in cap.out and png.stat().st_size > 10_000


def test_read_log_and_to_flight_log_keep_the_good_ticks(tmp_path):
    from st3m.link.log import LogDamage, read_log, to_flight_log

    lines = _good_lines(20)
    lines[5] = b"\x80\x81"
    log = tmp_path / "f.jsonl"
    _write_log(log, lines)
    with log.open("ab") as f:
        f.write(b'{"k": "tick", "t": 0.3')  # and a crash's truncated last line (no newline): not damage
    d = LogDamage()
    fl = to_flight_log(read_log(log, d), damage=d)
    assert (d.count, d.first_line) == (1, 6)
    assert fl.t.size == 19 and np.allclose(fl.t[:4], [0.01, 0.02, 0.03, 0.04])
    assert fl.ref_duration == 2.0 and np.allclose(fl.ref_end, [0, 0, -5])


def test_plot_refuses_a_log_with_nothing_usable(tmp_path, capsys):
    lines = _good_lines(3)
    lines[1:] = [json.dumps(_tick(i) | {"quat": [1.0, 0.0]}).encode() for i in range(3)]
    log = tmp_path / "bad.jsonl"
    _write_log(log, lines)
    assert main(["plot", str(log), "--out", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err
    assert "no usable control ticks" in err and "skipped 3 damaged record(s), the first at line 2" in err
    assert not (tmp_path / "x.png").exists()
    _write_log(log, [b"\xff not a meta record"] + _good_lines(3)[1:])
    assert main(["plot", str(log)]) == 2
    assert "does not start with a meta record (skipped 1 damaged record(s)" in capsys.readouterr().err


def test_plot_bad_out_is_refused_before_reading(tmp_path, monkeypatch, capsys):
    log = tmp_path / "f.jsonl"
    _write_log(log, _good_lines(5))
    monkeypatch.setattr("st3m.link.log.read_log", _no_work)
    (tmp_path / "file").write_text("x")
    assert main(["plot", str(log), "--out", str(tmp_path / "file" / "x.png")]) == 2
    assert "cannot create the folder" in capsys.readouterr().err


# ---------------------------------------------------------------- st3m reproduce
def test_reproduce_with_a_mistyped_run_fails_before_measuring(tmp_path, monkeypatch, capsys):
    # before: Table II was measured for minutes, then progress.csv was found missing
    monkeypatch.setattr("st3m.eval.reproduce.table2", _no_work)
    rc = main(["reproduce", "--progressive", str(tmp_path / "typo"), "--out", str(tmp_path / "docs")])
    assert rc == 2
    assert "typo/progress.csv not found" in capsys.readouterr().err


def test_reproduce_refuses_a_damaged_progress_file_before_measuring(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr("st3m.eval.reproduce.table2", _no_work)
    run = tmp_path / "run"
    run.mkdir()
    (run / "progress.csv").write_text("timesteps,wall_s,k,mean_return\n8192,1.0,0,oops\n")
    assert main(["reproduce", "--progressive", str(run), "--out", str(tmp_path / "docs")]) == 2
    assert "column mean_return has a value that is not a number" in capsys.readouterr().err
    (run / "progress.csv").write_text("timesteps,k\n8192,0\n")
    assert main(["reproduce", "--progressive", str(run), "--out", str(tmp_path / "docs")]) == 2
    assert "lacks column(s) wall_s, mean_return" in capsys.readouterr().err
