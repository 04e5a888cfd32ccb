"""`st3m bench train-profile`'s time split of a PPO iteration (figures printed, never asserted)."""

from __future__ import annotations

import pytest

pytest.importorskip("stable_baselines3")


@pytest.mark.slow  # trains
def test_profile_splits_all_of_the_iterations_time():
    from stable_baselines3 import PPO

    from st3m.train.profile import profile_train

    train_fn, collect_fn = PPO.train, PPO.collect_rollouts
    r = profile_train(timesteps=1024, n_envs=8, n_steps=64, n_epochs=2, batch_size=256)
    assert r["timesteps"] == 1024
    assert r["config"] == {"n_envs": 8, "n_steps": 64, "batch_size": 256, "n_epochs": 2,
                           "learning_rate": 5e-4, "torch_threads": 1}  # fmt: skip
    for kind in ("wall", "cpu"):
        s = r[kind]
        assert s["task_s"] > 0 and s["rollout_overhead_s"] > 0 and s["update_s"] > 0
        assert s["task_s"] + s["rollout_overhead_s"] + s["update_s"] == pytest.approx(s["total_s"])
        fractions = s["task_fraction"] + s["rollout_overhead_fraction"] + s["update_fraction"]
        assert fractions == pytest.approx(1.0)
    assert r["steps_per_s"] == pytest.approx(1024 / r["wall"]["total_s"])
    # SB3's methods are put back: later trainings are not timed
    assert PPO.train is train_fn and PPO.collect_rollouts is collect_fn


def test_profile_refuses_no_steps():
    from st3m.errors import St3mError
    from st3m.train.profile import profile_train

    with pytest.raises(St3mError, match="timesteps must be >= 1"):
        profile_train(timesteps=0)
