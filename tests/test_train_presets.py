"""`st3m train --preset NAME`: named PPO settings over TrainConfig's defaults."""

from __future__ import annotations

import json

import pytest

from st3m.cli.main import main
from st3m.errors import St3mError
from st3m.train.presets import PRESETS, preset_overrides
from st3m.train.run import TrainConfig

pytest.importorskip("stable_baselines3")


def test_every_preset_names_only_train_config_fields():
    fields = set(TrainConfig.__dataclass_fields__)
    assert "fast" in PRESETS
    for name in PRESETS:
        assert set(preset_overrides(name)) <= fields, name


def test_the_fast_preset_halves_the_epochs_at_twice_the_learning_rate():
    fast, default = preset_overrides("fast"), TrainConfig()
    assert fast["n_epochs"] * 2 == default.n_epochs
    assert fast["learning_rate"] == 2 * default.learning_rate
    assert fast["learning_rate_final"] == 2 * default.learning_rate_final
    # a copy: changing it leaves the preset as it is
    fast["n_epochs"] = 1
    assert preset_overrides("fast")["n_epochs"] == 5


def test_an_unknown_preset_is_a_clear_error(tmp_path, capsys):
    with pytest.raises(St3mError, match="unknown training preset 'quick'; use one of fast"):
        preset_overrides("quick")
    assert main(["train", "--preset", "quick", "--out", str(tmp_path / "r"), "--quiet"]) == 2
    assert "unknown training preset" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


@pytest.mark.slow  # trains
def test_train_with_a_preset_records_its_settings_and_the_given_options_win(tmp_path):
    out = tmp_path / "run"
    args = ["train", "--preset", "fast", "--timesteps", "1024", "--n-envs", "8", "--out", str(out), "--quiet"]
    assert main(args) == 0
    cfg = json.loads((out / "config.json").read_text())["config"]
    assert cfg["n_epochs"] == 5 and cfg["learning_rate"] == 1e-3 and cfg["learning_rate_final"] == 1e-4
    assert cfg["n_envs"] == 8  # --n-envs over the preset's 128


def test_a_preset_is_refused_for_a_resumed_or_track_run(tmp_path, capsys):
    out = str(tmp_path / "r")
    assert main(["train", "--preset", "fast", "--task", "track", "--out", out, "--quiet"]) == 2
    assert main(["train", "--preset", "fast", "--resume", out, "--out", out, "--quiet"]) == 2
    assert "--preset is for a new --task hover run" in capsys.readouterr().err


@pytest.mark.slow  # trains
def test_bench_train_times_a_preset_beside_the_default(made_envs):
    from st3m.train.bench import bench_train

    r = bench_train(timesteps=1024, n_envs=8, n_steps=64, check_every=1024, presets=("fast",))
    p = r["presets"]["fast"]
    assert p["config"]["n_epochs"] == 5 and r["config"]["n_epochs"] == TrainConfig().n_epochs
    assert p["speedup"] == p["steps_per_s"] / r["baseline_steps_per_s"]
    for run in (r, p, r["baseline"]):
        assert run["cpu_s"] > 0 and run["cpu_steps_per_s"] == run["timesteps"] / run["cpu_s"]
        assert [c["timesteps"] for c in run["checks"]] == [1024]
        assert 0 < run["checks"][0]["train_cpu_s"]
    assert [e.num_envs for e in made_envs] == [8, 8, 8]
    with pytest.raises(St3mError, match="unknown training preset"):
        bench_train(timesteps=1024, presets=("nope",))
