"""CLI conventions: flags show as flags, st3m eval flies many seeds in bounded memory with progress,
its table fits 80 columns, and st3m reproduce says what it needs and the command that makes it."""

from __future__ import annotations

import json

import pytest
import typer
from typer.testing import CliRunner

from st3m.cli.main import app, main


def _all_commands() -> list[list[str]]:
    root = typer.main.get_command(app)
    out = []
    for name, cmd in root.commands.items():
        if hasattr(cmd, "commands"):  # a group (typer's own click: not a click.Group)
            out += [[name, sub] for sub in cmd.commands]
        else:
            out.append([name])
    return out


def test_no_flag_shows_a_value():
    # before: `--yes <bool>`, `--json <bool>`, even `--help <bool>` in every command's help
    runner = CliRunner()
    cmds = _all_commands()
    assert ["link"] in cmds and ["bench", "policy"] in cmds and len(cmds) > 15
    for argv in [[], *cmds]:
        r = runner.invoke(app, [*argv, "--help"], env={"COLUMNS": "120"})
        assert r.exit_code == 0, (argv, r.output)
        assert "<bool>" not in r.output, argv
    r = runner.invoke(app, ["link", "--help"], env={"COLUMNS": "120"})
    assert "--yes " in r.output and "<path>" in r.output  # options with values keep their type


# ---------------------------------------------------------------- st3m eval: chunks and progress
@pytest.fixture
def hover_csv(tmp_path):
    p = tmp_path / "hover.csv"
    p.write_text("t,x,y,z\n0,0,0,-5\n1,0,0,-5\n")
    return p


def test_evaluate_flies_in_chunks_and_keeps_only_metrics(monkeypatch, hover_csv):
    import st3m.eval.run as run
    from st3m.control.factory import make_controller
    from st3m.planning.trajectories import load_trajectory
    from st3m.sim.params import load_vehicle

    v, traj = load_vehicle(), load_trajectory(str(hover_csv))
    pid = make_controller("pid", v)
    two, _ = run.evaluate([pid], traj, v, seeds=2, randomize=True, seed=3)
    monkeypatch.setattr(run, "EVAL_CHUNK", 2)
    sizes, firsts, ticks = [], [], []
    real_fly = run.fly

    def fly(*a, **k):
        sizes.append(k["n"])
        return real_fly(*a, **k)

    monkeypatch.setattr(run, "fly", fly)
    res, logs = run.evaluate(
        [pid],
        traj,
        v,
        seeds=5,
        randomize=True,
        seed=3,
        progress=lambda d, t: ticks.append((d, t)),
        on_flight=lambda log, first: firsts.append((first, log.pos.shape[1])),
    )
    assert sizes == [2, 2, 1]  # never more vehicles at once than a chunk
    assert firsts == [(0, 2), (2, 2), (4, 1)]
    assert len(res["pid"]["per_seed"]) == 5 and res["pid"]["n_seeds"] == 5
    assert logs[0].pos.shape[1] == 2  # the first chunk only: memory does not grow with the seeds
    # the first chunk is the old single batch: same draws, same metrics
    assert res["pid"]["per_seed"][:2] == two["pid"]["per_seed"]
    # later chunks are other draws, not copies of the first
    assert res["pid"]["per_seed"][2] != res["pid"]["per_seed"][0]
    done = [d for d, _ in ticks]
    assert done == sorted(done) and done[-1] == pytest.approx(5) and {t for _, t in ticks} == {5}


def test_chunk_seed():
    from st3m.eval.run import chunk_seed

    assert chunk_seed(7, 0) == 7
    assert chunk_seed(7, 1) == chunk_seed(7, 1) != chunk_seed(8, 1)
    assert len({chunk_seed(0, j) for j in range(50)}) == 50


def test_eval_json_stays_json_with_the_progress_bar(hover_csv, capsys):
    argv = ["eval", "--controller", "pid", "--seeds", "2", "--trajectory", str(hover_csv), "--json"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["results"]["pid"]["n_seeds"] == 2


def test_table_fits_80_columns_without_cutting(monkeypatch, capsys):
    # before: "contro…" and "crash…" at 80 columns
    from st3m.cli.eval_cmd import _print_table

    monkeypatch.setenv("COLUMNS", "80")
    r = {"pitch_mean_abs_deg": 12.34, "pitch_max_abs_deg": 123.45, "pos_err_max_m": 12.345,
         "pos_err_mean_m": 1.234, "rate_rms_rad_s": 1.234, "time_to_finish_s": 42.5, "n_finished": 5,
         "n_seeds": 5, "n_crashed": 0}  # fmt: skip
    _print_table({"st3m": r, "pid": r}, "climb-turn", 5, True)
    out = capsys.readouterr().out
    assert "…" not in out
    assert max(map(len, out.splitlines())) <= 80
    for word in ("controller", "pitch", "RMS", "finish", "done", "crashed", "123.45", "12.345", "5/5"):
        assert word in out, word


# ---------------------------------------------------------------- st3m reproduce says what it needs
def test_reproduce_names_the_runs_and_the_command(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)  # no runs/ here
    assert main(["reproduce", "--out", str(tmp_path / "docs")]) == 2
    err = capsys.readouterr().err
    assert "runs/st3m/progress.csv not found" in err and "not shipped" in err
    assert "st3m train --timesteps 8000000" in err and "--out runs/st3m" in err
    assert not (tmp_path / "docs").exists()
    r = CliRunner().invoke(app, ["reproduce", "--help"], env={"COLUMNS": "200"})
    assert "not shipped" in r.output and "runs/st3m" in r.output and "st3m train" in r.output
