"""st3m sweep: the space's parsing and checks, the choice of the best trial, and a tiny local sweep."""

import csv
import json
import math

import pytest

from st3m.cli.main import main
from st3m.errors import St3mError
from st3m.train.sweep_space import make_space, parse_assignment, parse_range

TINY = ["timesteps=1024", "n_envs=8", "n_steps=128", "batch_size=512", "n_epochs=1", "k_max=0",
        "checkpoint_every=0"]  # fmt: skip


def test_values_are_typed_by_the_trainconfig_field():
    assert parse_assignment("learning_rate=1e-3,5e-4") == ("learning_rate", [1e-3, 5e-4])
    assert parse_assignment("n_envs=1e3, 64") == ("n_envs", [1000, 64])
    assert parse_assignment("randomize=false,yes") == ("randomize", [False, True])
    assert parse_assignment("tanh_kernel=torch") == ("tanh_kernel", ["torch"])
    assert parse_range("n_epochs=3:10", "uniform") == ("n_epochs", ("uniform", 3, 10))


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ({"grids": ["lr=1e-3"]}, "unknown TrainConfig field 'lr'"),
        ({"grids": ["n_envs=abc"]}, "n_envs is a TrainConfig int field; 'abc'"),
        ({"grids": ["n_envs=1.5"]}, "n_envs is a TrainConfig int field"),
        ({"grids": ["n_envs=64,0"]}, "n_envs must be >= 1, got 0"),
        ({"choices": ["gamma=0.99,1.5"]}, "gamma must be in (0, 1], got 1.5"),
        ({"choices": ["tanh_kernel=relu"]}, "relu"),
        ({"sets": ["learning_rate=inf"], "seeds": 2}, "learning_rate is a TrainConfig float field"),
        ({"uniforms": ["learning_rate=1e-3:1e-4"]}, "lo must be below hi"),
        ({"uniforms": ["tanh_kernel=a:b"]}, "needs a numeric field"),
        ({"loguniforms": ["learning_rate=0:1e-3"]}, "lo must be > 0"),
        ({"grids": ["seed=1,2"], "seeds": 2}, "give the seeds once"),
        ({"grids": ["seed=1"], "choices": ["seed=2"]}, "given by both --grid and --choice"),
        ({"grids": ["n_envs=8", "n_envs=16"]}, "given twice in --grid"),
        ({"grids": ["n_envs"]}, "expected field=value"),
        ({"sets": ["vehicle=/no/such.toml"], "seeds": 2}, "not found"),
    ],
)
def test_bad_spaces_are_refused_in_one_line(args, message):
    with pytest.raises(St3mError) as exc:
        make_space(**args)
    assert message in str(exc.value) and "\n" not in str(exc.value)


def test_a_space_knows_what_it_varies():
    space = make_space(sets=["n_envs=64"], grids=["learning_rate=1e-3,5e-4"], seeds=3,
                       loguniforms=["clip_range=0.1:0.3"])  # fmt: skip
    assert space.fixed == {"n_envs": 64}
    assert space.grid == {"learning_rate": [1e-3, 5e-4], "seed": [0, 1, 2]}
    assert space.varied() == ["learning_rate", "seed", "clip_range"] and space.n_grid() == 6


def test_the_best_trial_is_chosen_as_tune_planner_chooses():
    from st3m.train.sweep import best_row

    rows = [
        {"trial_id": "a", "status": "finished", "score": 0.7, "crashed": 1},
        {"trial_id": "b", "status": "finished", "score": 0.9, "crashed": 0},
        {"trial_id": "c", "status": "error", "score": None, "crashed": None},
        {"trial_id": "d", "status": "finished", "score": 1.1, "crashed": 0},
    ]
    assert best_row(rows)["trial_id"] == "b"  # a crash on the tuning set disqualifies
    assert best_row([rows[0], rows[2]])["trial_id"] == "a"  # unless every trial crashed
    assert best_row([rows[2]]) is None


def test_the_search_space_goes_to_tune_as_grids_choices_and_ranges():
    pytest.importorskip("ray.tune")
    from ray.tune.search.sample import Categorical, Float, Integer

    from st3m.train.sweep import _param_space

    space = make_space(grids=["seed=0,1"], choices=["n_epochs=3,4"], uniforms=["n_steps=32:64"],
                       loguniforms=["learning_rate=1e-4:1e-3"])  # fmt: skip
    ps = _param_space(space, "random")
    assert ps["seed"] == {"grid_search": [0, 1]}
    assert isinstance(ps["n_epochs"], Categorical) and ps["n_epochs"].categories == [3, 4]
    assert isinstance(ps["n_steps"], Integer) and (ps["n_steps"].lower, ps["n_steps"].upper) == (32, 65)
    assert isinstance(ps["learning_rate"], Float) and ps["learning_rate"].lower == 1e-4


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--grid", "lrate=1e-3"], "unknown TrainConfig field 'lrate'"),
        (["--grid", "n_epochs=ten"], "n_epochs is a TrainConfig int field"),
        ([], "nothing to sweep"),
        (["--set", "seed=3"], "every field is fixed"),
        (["--seeds", "2", "--search", "optuna"], "use --choice, not --grid or --seeds"),
        (["--seeds", "2", "--search", "bayes"], "unknown search 'bayes'"),
        (["--seeds", "2", "--name", "a/b"], "--name must be a plain folder name"),
        (["--resume", "--seeds", "2"], "--resume finishes the sweep with its own space"),
    ],
)
def test_the_command_refuses_bad_input_in_one_line(tmp_path, capsys, argv, message):
    assert main(["sweep", "--out", str(tmp_path / "sweeps"), *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
    assert not (tmp_path / "sweeps" / "sweep").exists()


def test_the_command_refuses_an_unwritable_folder_and_a_missing_sweep(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    assert main(["sweep", "--seeds", "2", "--out", str(blocker / "sweeps")]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err
    assert main(["sweep", "--resume", "--out", str(tmp_path), "--name", "none"]) == 2
    assert "no sweep to resume" in capsys.readouterr().err


@pytest.mark.slow  # two trainings and their tuning flights: minutes
def test_a_tiny_two_trial_local_sweep(tmp_path, capsys):
    pytest.importorskip("ray.tune")
    sets = [a for s in TINY for a in ("--set", s)]
    argv = ["sweep", *sets, "--seeds", "2", "--score-seeds", "1", "--report-every", "512",
            "--max-concurrent", "1", "--out", str(tmp_path), "--name", "tiny"]  # fmt: skip
    assert main(argv) == 0
    out = capsys.readouterr().out
    exp = tmp_path / "tiny"
    rows = list(csv.DictReader(open(exp / "results.csv")))
    assert sorted(r["seed"] for r in rows) == ["0", "1"]
    assert all(r["status"] == "finished" and math.isfinite(float(r["score"])) for r in rows)
    assert all(int(r["timesteps"]) >= 1024 for r in rows)
    rep = json.loads((exp / "results.json").read_text())
    best = rep["best"]
    assert best["score"] == min(t["score"] for t in rep["trials"] if t["crashed"] == best["crashed"])
    assert "tuning score" in out and "export it: st3m export" in out  # reports as it goes, then the table
    for r in rows:  # a run folder per trial, with TensorBoard logs and the score of its own policy
        run = exp / "runs" / r["trial_id"]
        assert any((run / "tb").rglob("events.out.tfevents.*"))
        assert json.loads((run / "tuning_score.json").read_text())["score"] == pytest.approx(
            float(r["score"])
        )
    # the best run exports with st3m export
    assert (
        main(["export", "--onnx", "--model", best["run"], "--out", str(tmp_path / "x"), "--no-acceptance"])
        == 0
    )
    assert (tmp_path / "x" / "policy.onnx").is_file()
    capsys.readouterr()
    # resuming a finished sweep keeps its trials and trains nothing again
    mtimes = {r["trial_id"]: (exp / "runs" / r["trial_id"] / "final_model.zip").stat().st_mtime for r in rows}
    assert main(["sweep", "--resume", "--out", str(tmp_path), "--name", "tiny", "--json"]) == 0
    again = json.loads(capsys.readouterr().out)
    assert {t["trial_id"]: t["score"] for t in again["trials"]} == {
        t["trial_id"]: t["score"] for t in rep["trials"]
    }
    assert mtimes == {t: (exp / "runs" / t / "final_model.zip").stat().st_mtime for t in mtimes}
