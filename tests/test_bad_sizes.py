"""Malformed sizes fail in one line before anything is written; an unready policy is exported with a warning.

A trajectory CSV with a header and no rows (eval, link and sim-device share the one loader);
`st3m train --timesteps 0/-5` and `--n-envs 0/-3`; `st3m export` of a run that never reached K or that
fails the hover acceptance.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from st3m.cli.export_cmd import curriculum_warning
from st3m.cli.main import main
from st3m.errors import St3mError
from st3m.planning.trajectories import Trajectory, load_trajectory


@pytest.fixture
def header_only(tmp_path):
    p = tmp_path / "empty.csv"
    p.write_text("t,x,y,z\n")
    return p


# ---------------------------------------------------------------- header-only trajectory
@pytest.mark.parametrize("rows,n", [("", 0), ("0,0,0,-5\n", 1), ("\n\n", 0)])
def test_header_without_rows_is_refused_by_the_loader(tmp_path, rows, n):
    # before: IndexError in _starts_on_ground (index 0 is out of bounds for axis 0 with size 0)
    p = tmp_path / "t.csv"
    p.write_text("t,x,y,z\n" + rows)
    with pytest.raises(St3mError, match=rf"{n} data row\(s\) under the header; .* at least two rows"):
        Trajectory.from_csv(p)
    with pytest.raises(St3mError, match="at least two rows"):
        load_trajectory(str(p))


@pytest.mark.parametrize(
    "argv",
    [
        ["eval", "--controller", "pid", "--seeds", "1"],
        ["link", "--port", "socket://127.0.0.1:1", "--controller", "pid"],
        ["sim-device", "--duration", "1"],
    ],
    ids=["eval", "link", "sim-device"],
)
def test_header_only_csv_in_each_command(header_only, argv, capsys):
    assert main([*argv, "--trajectory", str(header_only)]) == 2
    err = capsys.readouterr().err
    assert "0 data row(s) under the header" in err and "IndexError" not in err


# ---------------------------------------------------------------- st3m train sizes
@pytest.mark.parametrize("opt,val", [("--timesteps", "0"), ("--timesteps", "-5"), ("--n-envs", "0"),
                                     ("--n-envs", "-3")])  # fmt: skip
def test_train_refuses_bad_sizes_before_writing(tmp_path, monkeypatch, capsys, opt, val):
    # before: --timesteps 0 saved an untrained model ("export it"); --n-envs 0 IndexError with an empty
    # run folder left; --n-envs -3 ValueError (negative dimensions)
    def no_work(*a, **k):
        raise AssertionError("training started")

    monkeypatch.setattr("st3m.train.run.train", no_work)
    out = tmp_path / "run"
    args = ["train", "--out", str(out), "--quiet", "--timesteps", "100", "--n-envs", "2", opt, val]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert opt in err and ">= 1" in err.replace("greater than or equal to", ">=")
    assert not out.exists()


def test_train_refused_out_leaves_no_folder(tmp_path, capsys):
    (tmp_path / "f").write_text("x")
    assert main(["train", "--out", str(tmp_path / "f" / "run"), "--timesteps", "10"]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err


# ---------------------------------------------------------------- st3m export: not ready to fly
def _run(tmp_path: Path, curriculum: dict | None, steps: int = 24_576) -> Path:
    d = tmp_path / "run"
    d.mkdir()
    cfg = {"run_id": "x", "timesteps_done": steps}
    if curriculum is not None:
        cfg["curriculum"] = curriculum
    (d / "config.json").write_text(json.dumps(cfg))
    return d


def test_curriculum_warning_when_k_never_reached_K(tmp_path):
    d = _run(tmp_path, {"k": 2, "k_max": 10, "history": [[1000, 1], [2000, 2]]})
    w = curriculum_warning(d)
    assert w is not None and "k = 2 m of K = 10 m after 24,576 steps" in w and "--resume" in w
    assert curriculum_warning(d / "final_model.zip") == w  # a model inside the run folder: the same


def test_no_curriculum_warning_at_K_or_without_a_record(tmp_path):
    assert curriculum_warning(_run(tmp_path, {"k": 10, "k_max": 10})) is None
    assert curriculum_warning(tmp_path / "elsewhere" / "model.zip") is None  # a bare zip records nothing
    (tmp_path / "run" / "config.json").write_text("{not json")
    assert curriculum_warning(tmp_path / "run") is None


@pytest.mark.slow
def test_export_warns_for_an_untrained_run(tmp_path, capsys):
    sb3 = pytest.importorskip("stable_baselines3")
    pytest.importorskip("onnx")
    import shutil

    from st3m.envs.vec import HoverVecEnv
    from st3m.sim.params import DEFAULT_VEHICLE, load_vehicle
    from st3m.train.policy import policy_kwargs

    d = _run(tmp_path, {"k": 0, "k_max": 10, "history": []}, steps=2048)
    m = sb3.PPO("MlpPolicy", HoverVecEnv(load_vehicle(), 2, seed=0), policy_kwargs=policy_kwargs(),
                seed=0, device="cpu")  # fmt: skip
    m.save(d / "final_model.zip")
    shutil.copy(DEFAULT_VEHICLE, d / "vehicle.toml")
    out = tmp_path / "out"
    assert main(["export", "--onnx", "--model", str(d), "--out", str(out), "--json"]) == 0
    cap = capsys.readouterr()
    res = json.loads(cap.out)
    assert res["acceptance"]["passed"] is False and res["acceptance"]["successes"] < 95
    assert "warning: run" in cap.err and "k = 0 m of K = 10 m" in cap.err
    assert "fails the hover acceptance" in cap.err
    assert (out / "policy.onnx").is_file()  # a warning, not a refusal
